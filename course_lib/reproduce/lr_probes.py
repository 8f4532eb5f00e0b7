"""LR Fig. 6 against a worse LRC, and the hand-over rules (Chapters 07–08): runs the probes of
:mod:`course_lib.lr.probes` and writes ``lr_probes.json`` and the report section; the figures
the chapters draw from the committed results.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from typing import Any

from course_lib.core import artifacts, papers, seeding
from course_lib.core.threads import set_count as set_torch_threads
from course_lib.lr import handover, long_range
from course_lib.lr.activation import ACTIVATION
from course_lib.lr.evaluation import heldout_pairs
from course_lib.lr.figures import figure_fig6_probes, figure_handover
from course_lib.lr.probes import (
    CONDITIONS,
    MODES,
    STREAMS,
    LRCCache,
    ProbeProtocol,
    activation_radius,
    directions,
    fig6_probes,
    handover_probe,
)
from course_lib.lr.results import PROBES_COMMAND as COMMAND
from course_lib.lr.results import PROBES_RESULTS as RESULTS
from course_lib.reproduce.lr_combined import PACKAGES


def headline(fig6: dict, hand: dict, seconds: float) -> dict:
    """The figures ``--json`` prints and a sweep aggregates."""
    pooled = hand["pooled"]
    out: dict[str, Any] = {
        "fig6_max_by_bias_cm": {k: _r(v["max"]) for k, v in fig6["bias_cm"].items()},
        "fig6_below_0_9_by_bias_cm": {
            k: _r(v["fraction_below_0_9"]) for k, v in fig6["bias_cm"].items()
        },
        "fig6_max_by_pairs": {k: _r(v["max"]) for k, v in fig6["train_pairs"].items()},
        "fig6_below_0_9_by_pairs": {
            k: _r(v["fraction_below_0_9"]) for k, v in fig6["train_pairs"].items()
        },
        "lrc_heldout_max_error_m_by_pairs": {
            k: _r(v["heldout_max_error_m"]) for k, v in fig6["train_pairs"].items()
        },
        "bound_first_reached_at_bias_cm": fig6["bound_first_reached_at_bias_cm"],
        "smallest_offset_outside_m": _r(fig6["smallest_offset_outside_m"]),
        "handover": {
            c: {
                **{m: _r(pooled[c][m]["success_rate"]) for m in MODES},
                "time_settle_minus_at_once_s": _r(pooled[c]["time_settle_minus_at_once"]["mean_s"]),
            }
            for c in CONDITIONS
        },
        "seconds": round(seconds, 1),
    }
    return out


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(float(x), nd)


def _range_row(v: dict) -> list:
    """A Fig. 6 range's table cells: positions, min, median, max, fraction below 0.9."""
    return [v["positions"], *(_r(v[k], 3) for k in ("min", "median", "max", "fraction_below_0_9"))]


def run(seed: int, report, protocol: ProbeProtocol | None = None) -> dict:
    """Both probes (``protocol``: reduced in tests); writes :data:`RESULTS`' name."""

    from course_lib.lr.cell import JacoCell

    t0 = time.perf_counter()
    p = protocol or ProbeProtocol()
    set_torch_threads(1)
    streams = seeding.Streams(seed, STREAMS)
    config = long_range.LRCConfig()
    with JacoCell() as cell:
        pairs = long_range.collect_pairs(cell, config)
        held = heldout_pairs(cell, config, 150, streams.rng("heldout pairs"))
        lrcs = LRCCache(pairs, held, streams)
        radius = activation_radius(cell, reach=p.activation_reach)
        t_fig6 = time.perf_counter()
        fig6 = fig6_probes(cell, lrcs, p, streams)
        t_fig6 = time.perf_counter() - t_fig6
        short = handover.short_range(cell, report.artifacts)
        t_hand = time.perf_counter()
        hand = handover_probe(cell, lrcs, short, p, streams)
        t_hand = time.perf_counter() - t_hand
    seconds = time.perf_counter() - t0
    figures = headline(fig6, hand, seconds)
    results = {
        "headline": figures,
        "protocol": asdict(p),
        "activation_radius_m": {
            "bowl_xy": [0.0, 0.0],
            "directions": directions(8).round(6).tolist(),
            "first_outside_m": radius,
        },
        "fig6": fig6,
        "handover": hand,
        "short_range": short.kind,
        "short_range_sha256": short.files,
        "seconds": {"total": seconds, "fig6": t_fig6, "handover": t_hand},
        **artifacts.provenance(seed, COMMAND, *PACKAGES),
    }
    report.artifact(RESULTS.name).write_text(json.dumps(results, indent=1) + "\n")

    report.text(
        "Two probes that can fail. LR Fig. 6 with an LRC made worse — a fixed bias "
        "on its targets, or fewer training pairs — and the two hand-over rules of the combined "
        f"system, paired, where the rule matters. SRC used: **{short.kind}**."
    )
    radius_txt = ", ".join("–" if r is None else f"{100 * r:.1f}" for r in radius)
    report.text(
        "Tool offset from a bowl at the centre at which the bowl leaves the activation area, "
        f"per direction from +x (cm; – : not within the travel box): {radius_txt}."
    )
    report.table(
        ["perturbation", "positions", "min", "median", "max", "fraction < 0.9"],
        [[f"bias {k} cm", *_range_row(v)] for k, v in fig6["bias_cm"].items()]
        + [
            [
                f"{k} pairs (LRC max held-out error {100 * v['heldout_max_error_m']:.1f} cm)",
                *_range_row(v),
            ]
            for k, v in fig6["train_pairs"].items()
        ],
        caption=f"LR Fig. 6 (max_i |ι_i^H| after the LRC move; LR: peak "
        f"{papers.LR['lrc_max_hand_distance']}, all < {ACTIVATION})",
    )
    rows: list[list[Any]] = []
    for c in CONDITIONS:
        for m in MODES:
            v = hand["pooled"][c][m]
            lo, hi = v["success_ci95"]
            rows.append([c, m, f"{v['successes']}/{v['trials']}", f"{lo:.2f}–{hi:.2f}",
                         ", ".join(f"{x:.2f}" for x in v["by_replicate"])])  # fmt: skip
        t = hand["pooled"][c]["time_settle_minus_at_once"]
        ci = t["ci95_s"]
        rows.append([c, "time: settle − at once (s)", t["pairs"], "–" if ci is None else
                     f"{ci[0]:.2f}–{ci[1]:.2f}", _r(t["mean_s"], 3)])  # fmt: skip
    report.table(
        ["condition", "hand-over", "grasped", "95 % CI", "per replicate"],
        rows,
        caption=f"Hand-over rules, {p.replicates} replicates × {p.attempts} paired attempts",
    )
    report.figure(figure_fig6_probes(fig6), "fig6_probes", "Fig. 6 against a worse LRC")
    report.figure(figure_handover(hand), "handover", "Settle first vs take over at once")
    return figures
