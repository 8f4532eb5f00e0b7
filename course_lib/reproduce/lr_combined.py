"""Chapters 07–08 at full size: the long-range controller (LR §VII, Fig. 6) and the combined
system with pursuit and robustness (LR §VIII).

``python -m course_lib reproduce lr-combined`` collects the 758 LRC pairs, trains the LRC,
evaluates it over a grid of object positions (Fig. 6), then runs grasp attempts of the combined
system (LRC → SRC → grasp) and of the oracle from random starts, on a turntable, with the table
camera rotated after training and with image noise. It writes the LRC weights and pairs and the
results to the report's artifacts folder (``course_lib/data/``, which the chapters load, with
``--update-artifacts``) and a report section.

The attempts are independent, each from a reset: they are drawn first and then run on worker
processes (``attempts.run_jobs``, :mod:`course_lib.core.parallel`; ``COURSE_LIB_WORKERS``), with
the serial run's results.

The experiments live in :mod:`course_lib.lr.evaluation` (protocol, starts, the LRC's Fig. 6, the
combined system's sweeps), :mod:`course_lib.lr.attempts` (one attempt as a job, serial or on
workers, and their summary) and :mod:`course_lib.lr.handover` (the SRC handed over to, the
oracle's grasp point). This module writes the section.

The SRC and the success predictor are those in the artifacts folder (this run's ``lr-src``) or
else the ones Chapter 06 committed (``course_lib/data/``); without either, a scripted stand-in
that reads the true bowl position is used and the JSON says so (``src_kind``).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict

import numpy as np

from course_lib.core import artifacts, papers
from course_lib.lr import long_range
from course_lib.lr.evaluation import (
    EvaluationProtocol,
    combined_experiments,
    train_and_evaluate_lrc,
)
from course_lib.lr.figures import figure_fig6, figure_pursuit, figure_robustness, figure_times
from course_lib.lr.handover import ShortRange, short_range
from course_lib.lr.handover_rule import AT_ONCE, SETTLE, by_rule
from course_lib.lr.results import COMBINED_COMMAND as COMMAND
from course_lib.lr.results import COMBINED_RESULTS as RESULTS
from course_lib.lr.results import LRC_PAIRS, LRC_WEIGHTS

PACKAGES = ("numpy", "torch", "mujoco", "course_lib")  # whose versions the artifacts record


def headline(lrc_res: dict, comb: dict, short: ShortRange, seconds: float) -> dict:
    """The headline figures ``--json`` prints, by the names the sweep summary uses."""
    r10 = comb["pursuit"].get("0.100")
    return {
        "lrc_pairs": lrc_res["pairs"],
        "lrc_heldout_median_error_m": round(lrc_res["heldout_median_error_m"], 4),
        "lrc_max_hand_distance": round(lrc_res["max_hand_distance"], 4),
        "lrc_fraction_below_0_9": round(lrc_res["fraction_below_0_9"], 4),
        "lrc_positions": len(lrc_res["hand_distance"]),
        "src_kind": short.kind,
        "combined_attempts": comb["combined"]["trials"],
        "combined_success_rate": round(comb["combined"]["success_rate"], 4),
        "combined_mean_time_s": _round(comb["combined"]["mean_time_s"]),
        "combined_success_rate_immediate_handover": round(
            by_rule(comb)[AT_ONCE]["success_rate"], 4
        ),
        "combined_success_rate_settle_first": round(by_rule(comb)[SETTLE]["success_rate"], 4),
        "oracle_success_rate": round(comb["oracle"]["success_rate"], 4),
        "oracle_mean_time_s": _round(comb["oracle"]["mean_time_s"]),
        "pursuit_success_rate_r10cm": round(r10["success_rate"], 4) if r10 else None,
        "pursuit_success_by_radius": {
            k: round(v["success_rate"], 4) for k, v in comb["pursuit"].items()
        },
        "robust_max_camera_error_deg": comb["robust_max_camera_error_deg"],
        "robust_max_camera_error_deg_activation": comb["robust_max_camera_error_deg_activation"],
        "robust_activation_by_error_deg": {
            k: round(v["activation_rate"], 4) for k, v in comb["robust"].items()
        },
        "robust_success_by_error_deg": {
            k: round(v["success_rate"], 4) for k, v in comb["robust"].items()
        },
        "noise_success_by_sigma": {
            k: round(v["success_rate"], 4) for k, v in comb["noise"].items()
        },
        "seconds": round(seconds, 1),
    }


def _round(x: float | None, nd: int = 3) -> float | None:
    return None if x is None else round(float(x), nd)


def run(
    seed: int,
    report,
    protocol: EvaluationProtocol | None = None,
    lrc_config: long_range.LRCConfig | None = None,
) -> dict:
    """The section at full size (``protocol``, ``lrc_config``: reduced in tests)."""
    from course_lib.lr.cell import JacoCell

    t0 = time.perf_counter()
    protocol = protocol or EvaluationProtocol()
    with JacoCell() as cell:
        model, pairs, lrc_res = train_and_evaluate_lrc(cell, protocol, lrc_config, seed=seed)
        short = short_range(cell, report.artifacts)
        comb = combined_experiments(cell, model, short, protocol, seed)
    seconds = time.perf_counter() - t0
    figures = headline(lrc_res, comb, short, seconds)

    meta = artifacts.provenance(seed, COMMAND, *PACKAGES)
    model.save(
        report.artifact(LRC_WEIGHTS.name),
        heldout_median_error_m=lrc_res["heldout_median_error_m"],
        **meta,
    )
    np.savez(
        report.artifact(LRC_PAIRS.name),
        table=pairs.table,
        tool=pairs.tool,
        metadata=json.dumps(meta),
    )
    results = {
        "headline": figures,
        "paper": papers.LR,
        "protocol": asdict(protocol),
        "lrc": lrc_res,
        "combined": comb,
        "short_range": short.kind,
        "short_range_sha256": short.files,
        **meta,
    }
    report.artifact(RESULTS.name).write_text(json.dumps(results, indent=1, default=float) + "\n")

    report.text(
        "The long-range controller (LRC) maps the table camera's image of the bowl to a tool "
        "position (LR §VII); the combined system hands over from it to the short-range "
        f"controller (SRC) inside the hand camera's activation area (LR §IV-A, §VIII). SRC used: "
        f"**{short.kind}**."
    )
    noise = ", ".join(f"σ={k}: {v}" for k, v in figures["noise_success_by_sigma"].items())
    top = max(protocol.errors_deg)
    report.table(
        ["figure", "paper", "ours"],
        [
            ["LRC training pairs", papers.LR["lrc_pairs"], figures["lrc_pairs"]],
            [
                "LRC held-out median error (cm)",
                "–",
                round(100 * lrc_res["heldout_median_error_m"], 2),
            ],
            [
                "affine baseline held-out median error (cm)",
                "–",
                round(100 * lrc_res["affine_heldout_median_error_m"], 2),
            ],
            [
                "max_i \\|ι_i^H\\| after the LRC move, worst of the grid",
                f"{papers.LR['lrc_max_hand_distance']} (peak)",
                figures["lrc_max_hand_distance"],
            ],
            ["fraction of grid positions below 0.9", "1.0", figures["lrc_fraction_below_0_9"]],
            [
                f"combined success rate ({figures['combined_attempts']} attempts)",
                "not stated (every shown grasp succeeds)",
                figures["combined_success_rate"],
            ],
            [
                "same, the SRC waiting for the LRC's move to arrive (ablation)",
                "–",
                figures["combined_success_rate_settle_first"],
            ],
            [
                "combined mean time to finger closure (s)",
                papers.LR["combined_mean_time_s"],
                figures["combined_mean_time_s"],
            ],
            ["human with joystick (s)", papers.LR["human_mean_time_s"], "–"],
            ["oracle (true position) mean time (s)", "–", figures["oracle_mean_time_s"]],
            [
                "pursuit success at r = 10 cm (2.1 cm/s)",
                "reliable",
                figures["pursuit_success_rate_r10cm"],
            ],
            [
                f"largest camera error with ≥ 95 % success (°, tested 0–{top:g})",
                papers.LR["robust_max_camera_error_deg"],
                figures["robust_max_camera_error_deg"],
            ],
            [
                f"largest camera error with ≥ 95 % SRC activation (°, tested 0–{top:g})",
                papers.LR["robust_max_camera_error_deg"],
                figures["robust_max_camera_error_deg_activation"],
            ],
            ["success under image noise", "compensated", noise],
        ],
        caption="LR §VII–VIII against this simulation",
    )
    report.figure(
        figure_fig6(lrc_res),
        "fig6",
        "LR Fig. 6 recreated: the object's distance from the hand-image centre after the LRC move",
    )
    report.figure(
        figure_times(comb),
        "times",
        f"Time per grasp (LR §VIII: {papers.LR['combined_mean_time_s']} s; "
        f"human {papers.LR['human_mean_time_s']} s)",
    )
    report.figure(figure_pursuit(comb), "pursuit", "Pursuit of a bowl on a turntable (LR §VIII-A)")
    report.figure(
        figure_robustness(comb), "robustness", "Table-camera rotation and image noise (LR §VIII-B)"
    )
    return figures
