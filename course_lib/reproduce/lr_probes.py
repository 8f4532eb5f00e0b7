"""Probes that can fail: LR Fig. 6 against a worse LRC, and a hand-over test that discriminates.

Two of LR's results come out right in this cell without testing anything:

- **Fig. 6** (LR §VII). The LRC errs by millimetres while the hand camera's activation area
  reaches 13–16 cm from the tool, so after every LRC move the bowl sits at the floor the camera's
  skew sets (0.22–0.28 of 0.9). The probe evaluates Fig. 6 with an LRC made worse in two ways:
  a fixed **bias** added to its targets (``long_range.OffsetLRC``, 8 directions, up to 20 cm) and a
  **reduced training set** (random subsets of the 758 sweep pairs, down to 5), and reports where
  the 0.9 bound is reached.
- **The hand-over** (LR §VIII; our ``CombinedConfig.settle_first``). "Settle first" and "take
  over at once" grasp the same bowls from the same starts. The probe runs both, paired, where the
  rule matters: a nominal cell, an LRC bias larger than the activation area, and Gaussian noise on
  the table camera's point (which keeps the LRC's target, hence "settled", jittering), over
  several replicate seeds with Wilson intervals and the paired difference in time per grasp.

The SRC is Chapter 06's committed one (``lr_combined.short_range``); each replicate trains its
own LRC on the full sweep. Random draws come from the named streams of :data:`STREAMS`.
``python -m course_lib reproduce lr-probes`` writes ``lr_probes.json``.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from course_lib.core import paths, seeding, validate
from course_lib.lr import combined, long_range
from course_lib.lr.activation import ACTIVATION, in_activation_area
from course_lib.lr.types import Cell
from course_lib.reproduce import lr_combined as lrx

RESULTS = paths.DATA / "lr_probes.json"
COMMAND = "python -m course_lib reproduce lr-probes"
STREAMS = {
    "fig6 starts": 1,  # the tool's start for each Fig. 6 bowl position (shared by every probe)
    "lrc weights": 2,  # sub-stream (pairs, draw): initial weights of each LRC
    "subsets": 3,  # sub-stream (pairs, draw): which sweep pairs a reduced LRC is trained on
    "hand-over draws": 4,  # sub-stream (replicate): starts, bowls and bias directions
    "table noise": 5,  # sub-stream (replicate, attempt): the table camera's jitter
    "heldout pairs": 6,  # tool positions of the pairs that measure each LRC's error
}
CONDITIONS = ("nominal", "lrc bias", "table noise")
MODES = {"settle first": True, "take over at once": False}


@dataclass(frozen=True)
class ProbeProtocol:
    """Sizes of the probes (ours; LR test neither a worse LRC nor the hand-over rule)."""

    grid: tuple[int, int] = (5, 3)  # bowl positions x × y of each probe's Fig. 6 (15)
    grid_y: float = 0.08  # m: as the full Fig. 6 (lr_combined.EvaluationProtocol.grid_y)
    biases: tuple[float, ...] = (0.0, 0.04, 0.08, 0.12, 0.16, 0.20)  # m: LRC bias
    bias_directions: int = 8  # fixed bias directions, every 360°/n
    train_sizes: tuple[int, ...] = (758, 200, 50, 20, 10, 5)  # LRC training pairs (LR: 758)
    train_draws: int = 3  # subsets (and weight seeds) per size
    activation_reach: float = 0.25  # m: the activation-area scan's furthest tool offset
    replicates: int = 3  # hand-over: independent seeds (LRC weights and situations)
    attempts: int = 20  # hand-over: paired attempts per replicate and condition
    handover_bias: float = 0.18  # m: beyond the activation area's 13–16 cm
    table_noise: float = 0.3  # normalised image units of table-camera jitter (σ)
    bowl_y: float = 0.05  # m, as lr_combined.EvaluationProtocol.bowl_y
    start_z_min: float = 0.08  # m, as lr_combined.EvaluationProtocol.start_z_min

    def __post_init__(self) -> None:
        if len(self.grid) != 2:
            raise ValueError(f"grid must be two counts ≥ 2, got {self.grid}")
        validate.counts(self.grid, "grid", 2, low=2)
        validate.real(self.grid_y, "grid_y", low=0.0, high=0.10)
        validate.reals(self.biases, "biases", len(self.biases), low=0.0, high=0.30)
        if list(self.biases) != sorted(self.biases) or not self.biases:
            raise ValueError(f"biases must be ascending and not empty, got {self.biases}")
        validate.count(self.bias_directions, "bias_directions", low=1)
        validate.counts(self.train_sizes, "train_sizes", len(self.train_sizes), low=2, high=758)
        for name in ("train_draws", "replicates", "attempts"):
            validate.count(getattr(self, name), name, low=1)
        validate.positive(self.activation_reach, "activation_reach")
        validate.real(self.handover_bias, "handover_bias", low=0.0, high=0.30)
        validate.real(self.table_noise, "table_noise", low=0.0, high=1.0)
        validate.real(self.bowl_y, "bowl_y", low=0.0, high=0.10)
        validate.real(self.start_z_min, "start_z_min", low=0.05, high=0.25)


REDUCED = ProbeProtocol(
    grid=(2, 2),
    biases=(0.0, 0.16),
    bias_directions=2,
    train_sizes=(758, 5),
    train_draws=1,
    replicates=1,
    attempts=2,
)


def _progress(items, desc: str):
    from tqdm import tqdm

    return tqdm(items, desc=desc, file=sys.stderr, leave=False, mininterval=2.0)


def directions(n: int) -> np.ndarray:
    """``n`` unit vectors in the table plane, every 360°/n from +x, shape (n, 2)."""
    a = 2 * np.pi * np.arange(validate.count(n, "n", low=1)) / n
    return np.column_stack([np.cos(a), np.sin(a)])


def activation_radius(
    cell: Cell,
    bowl_xy: tuple[float, float] = (0.0, 0.0),
    n_directions: int = 8,
    height: float = 0.10,
    reach: float = 0.25,
    step: float = 0.005,
    limit: float = ACTIVATION,
) -> list[float | None]:
    """How far the *tool* may stand from the bowl, per direction, with max_i |ι_i^H| ≤ ``limit``.

    The bowl stays at ``bowl_xy``; the tool steps outwards at ``height`` in ``step`` increments;
    the first offset outside the activation area is returned per direction (from +x,
    anticlockwise), or None where the travel box or ``reach`` ends first. This is the size of
    LRC error Fig. 6 tolerates (cf. ``long_range.activation_extent``, which moves the bowl instead).
    """
    lo, hi = cell.config.travel_low, cell.config.travel_high
    out: list[float | None] = []
    for u in directions(n_directions):
        found = None
        for r in np.arange(step, reach + 1e-9, step):
            xy = np.asarray(bowl_xy, float) + r * u
            if np.any(xy < lo[:2]) or np.any(xy > hi[:2]):
                break
            obs = cell.reset(tool_xyz=(*xy, height), bowl_xy=bowl_xy)
            if not in_activation_area(obs.hand, limit):
                found = float(r)
                break
        out.append(found)
    return out


def _fig6(cell: Cell, model: Any, grid: np.ndarray, starts: np.ndarray) -> dict:
    """LR Fig. 6's measurement for one (possibly perturbed) LRC over ``grid``."""
    moves = long_range.evaluate_lrc(cell, model, grid, starts)
    d = np.array([m.hand_distance for m in moves])
    tool = np.array([m.trace[-1][:2] for m in moves])
    return {
        "hand_distance": [float(v) if np.isfinite(v) else None for v in d],
        "tool_xy": tool.round(5).tolist(),
        "tool_to_bowl_m": np.linalg.norm(tool - grid, axis=1).round(5).tolist(),
        "settled": [bool(m.settled) for m in moves],
    }


def _range(hand: list[float | None]) -> dict:
    """min, median, max and the fraction below 0.9 of Fig. 6 distances (None: not visible)."""
    d = np.array([np.inf if v is None else v for v in hand])
    return {
        "positions": len(d),
        "min": float(d.min()),
        "median": float(np.median(d)),
        "max": float(d.max()) if np.all(np.isfinite(d)) else None,
        "fraction_below_0_9": float(np.mean(d < ACTIVATION)),
        "not_visible": int(np.sum(~np.isfinite(d))),
    }


class _LRCs:
    """The LRCs of one run, trained once each: (pairs, draw) → controller, held-out error."""

    def __init__(self, pairs: long_range.Pairs, held: long_range.Pairs, streams: seeding.Streams):
        self.pairs, self.held, self.streams = pairs, held, streams
        self.cache: dict[tuple[int, int], tuple[long_range.LongRangeController, np.ndarray]] = {}

    def get(self, n: int, draw: int) -> tuple[long_range.LongRangeController, np.ndarray]:
        if (n, draw) not in self.cache:
            if n >= len(self.pairs):
                idx = np.arange(len(self.pairs))
            else:
                rng = self.streams.rng("subsets", n, draw)
                idx = np.sort(rng.choice(len(self.pairs), n, replace=False))
            config = long_range.LRCConfig(seed=self.streams.int_seed("lrc weights", n, draw))
            sub = long_range.Pairs(self.pairs.table[idx], self.pairs.tool[idx])
            model = long_range.train_lrc(sub, config)
            self.cache[n, draw] = (model, long_range.prediction_error(model, self.held))
        return self.cache[n, draw]


def fig6_probes(cell: Cell, lrcs: _LRCs, protocol: ProbeProtocol, streams: seeding.Streams) -> dict:
    """Fig. 6 over the probe grid: the committed-size LRC biased, and LRCs on fewer pairs."""
    p = protocol
    grid = lrx.bowl_grid(cell, lrx.EvaluationProtocol(grid=p.grid, grid_y=p.grid_y))
    starts = lrx.random_starts(cell, len(grid), streams.rng("fig6 starts"), p.start_z_min)
    full = len(lrcs.pairs)
    model, _ = lrcs.get(full, 0)
    lo, hi = cell.config.travel_low, cell.config.travel_high
    units = directions(p.bias_directions)

    bias: dict[str, Any] = {}
    for b in _progress(p.biases, "Fig. 6, LRC bias"):
        runs = []
        for u in units[:1] if b == 0 else units:
            probe = long_range.OffsetLRC(model, b * u, lo, hi)
            run = _fig6(cell, probe, grid, starts)
            run["direction"] = u.round(6).tolist()
            runs.append(run)
        hand = [v for r in runs for v in r["hand_distance"]]
        bias[f"{100 * b:g}"] = {
            **_range(hand),
            "max_by_direction": [_range(r["hand_distance"])["max"] for r in runs],
            "runs": runs,
        }

    sizes: dict[str, Any] = {}
    for n in _progress(p.train_sizes, "Fig. 6, fewer pairs"):
        runs = []
        for k in range(p.train_draws):
            model_k, err = lrcs.get(min(n, full), k)
            run = _fig6(cell, model_k, grid, starts)
            run["heldout_median_error_m"] = float(np.median(err))
            run["heldout_max_error_m"] = float(err.max())
            runs.append(run)
        hand = [v for r in runs for v in r["hand_distance"]]
        sizes[str(min(n, full))] = {
            **_range(hand),
            "heldout_max_error_m": max(r["heldout_max_error_m"] for r in runs),
            "runs": runs,
        }

    crossed = [k for k, v in bias.items() if v["fraction_below_0_9"] < 1.0]
    offsets = np.array([d for v in bias.values() for r in v["runs"] for d in r["tool_to_bowl_m"]])
    hands = np.array(
        [
            np.inf if d is None else d
            for v in bias.values()
            for r in v["runs"]
            for d in r["hand_distance"]
        ]
    )
    outside = offsets[hands > ACTIVATION]
    inside = offsets[hands <= ACTIVATION]
    return {
        "grid_bowl_xy": grid.tolist(),
        "grid_start_xyz": starts.tolist(),
        "bias_cm": bias,
        "train_pairs": sizes,
        "bound_first_reached_at_bias_cm": float(crossed[0]) if crossed else None,
        "smallest_offset_outside_m": float(outside.min()) if len(outside) else None,
        "largest_offset_inside_m": float(inside.max()) if len(inside) else None,
    }


def _summary(attempts: list[combined.Attempt]) -> dict:
    k, n = sum(a.success for a in attempts), len(attempts)
    lo, hi = combined.success_interval(k, n)
    reasons: dict[str, int] = {}
    for a in attempts:
        reasons[a.reason] = reasons.get(a.reason, 0) + 1
    ok = [a.time for a in attempts if a.success]
    return {
        "trials": n,
        "successes": int(k),
        "success_rate": k / n,
        "success_ci95": [lo, hi],
        "mean_time_s": float(np.mean(ok)) if ok else None,
        "reasons": reasons,
        "outcomes": [[a.reason, round(a.time, 3)] for a in attempts],
    }


def _paired_time(a: list, b: list) -> dict:
    """Time per grasp, ``a`` minus ``b``, over attempts both grasped; t-interval of the mean."""
    from scipy import stats

    diff = np.array([x[1] - y[1] for x, y in zip(a, b, strict=True) if x[0] == y[0] == "grasped"])
    out: dict[str, Any] = {"pairs": len(diff), "mean_s": float(diff.mean()) if len(diff) else None}
    if len(diff) >= 2 and np.ptp(diff) > 0:
        ci = stats.ttest_1samp(diff, 0.0).confidence_interval(0.95)
        out["ci95_s"] = [float(ci.low), float(ci.high)]
    else:
        out["ci95_s"] = None
    return out


def sign_test(a: list, b: list) -> dict:
    """Paired outcomes: attempts grasped under only one rule, and the exact two-sided sign test
    (McNemar's exact test) of "neither rule grasps more often" on them."""
    from scipy.stats import binomtest

    only_a = sum(x[0] == "grasped" != y[0] for x, y in zip(a, b, strict=True))
    only_b = sum(y[0] == "grasped" != x[0] for x, y in zip(a, b, strict=True))
    n = only_a + only_b
    return {
        "only_settle_first": int(only_a),
        "only_at_once": int(only_b),
        "p_two_sided": float(binomtest(only_b, n).pvalue) if n else None,
    }


def handover_probe(
    cell: Cell,
    lrcs: _LRCs,
    short: lrx.ShortRange,
    protocol: ProbeProtocol,
    streams: seeding.Streams,
) -> dict:
    """Settle first vs take over at once, paired over the same situations, per condition."""
    p = protocol
    lo, hi = cell.config.travel_low, cell.config.travel_high
    full = len(lrcs.pairs)
    reps = []
    for r in range(p.replicates):
        model, _ = lrcs.get(full, r)
        rng = streams.rng("hand-over draws", r)
        starts = lrx.random_starts(cell, p.attempts, rng, p.start_z_min)
        bowls = lrx.random_bowls(cell, p.attempts, p.bowl_y, rng)
        angle = rng.uniform(0, 2 * np.pi, p.attempts)  # each attempt's bias direction
        units = np.column_stack([np.cos(angle), np.sin(angle)])
        rep: dict[str, Any] = {"starts": starts.tolist(), "bowls": bowls.tolist()}
        for condition in CONDITIONS:
            rep[condition] = {}
            for mode, settle in MODES.items():
                config = combined.CombinedConfig(settle_first=settle)
                attempts = []
                for i in _progress(range(p.attempts), f"rep {r}, {condition}, {mode}"):
                    cell.reset(tool_xyz=starts[i], bowl_xy=bowls[i])
                    controller: Any = model
                    see = None
                    if condition == "lrc bias":
                        controller = long_range.OffsetLRC(model, p.handover_bias * units[i], lo, hi)
                    if condition == "table noise":
                        noise = combined.ImageNoise(p.table_noise, cameras=("table",))
                        see = noise.observer(streams.rng("table noise", r, i))
                    attempts.append(
                        combined.run_attempt(
                            cell,
                            controller,
                            short.controller,
                            config=config,
                            observer=see,
                            closing_delay=lrx.descent_time,
                        )
                    )
                rep[condition][mode] = _summary(attempts)
        rep["bias_directions"] = units.round(6).tolist()
        reps.append(rep)

    pooled: dict[str, Any] = {}
    for condition in CONDITIONS:
        pooled[condition] = {}
        for mode in MODES:
            k = sum(rep[condition][mode]["successes"] for rep in reps)
            n = sum(rep[condition][mode]["trials"] for rep in reps)
            pooled[condition][mode] = {
                "successes": k,
                "trials": n,
                "success_rate": k / n,
                "success_ci95": list(combined.success_interval(k, n)),
                "by_replicate": [rep[condition][mode]["success_rate"] for rep in reps],
            }
        a = [o for rep in reps for o in rep[condition]["settle first"]["outcomes"]]
        b = [o for rep in reps for o in rep[condition]["take over at once"]["outcomes"]]
        pooled[condition]["time_settle_minus_at_once"] = _paired_time(a, b)
        pooled[condition]["outcome_differs"] = int(
            sum(x[0] != y[0] for x, y in zip(a, b, strict=True))
        )
        pooled[condition]["grasped_by_one_rule"] = sign_test(a, b)
    return {"replicates": reps, "pooled": pooled}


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


# ---------------------------------------------------------------- figures


def figure_fig6_probes(fig6: dict):
    """Fig. 6's range (min–max, median) against the LRC's bias and against its training pairs."""
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 3.6))
    for axis, key, scale, label in [
        (ax, "bias_cm", 1.0, "injected LRC bias (cm, 8 fixed directions)"),
        (bx, "train_pairs", 1.0, "LRC training pairs (random subsets of the sweep)"),
    ]:
        items = fig6[key]
        x = np.array([float(k) for k in items]) * scale
        med = np.array([v["median"] for v in items.values()])
        lo = np.array([v["min"] for v in items.values()])
        hi = np.array([np.inf if v["max"] is None else v["max"] for v in items.values()])
        hi_plot = np.minimum(hi, 1.2)
        axis.errorbar(
            x, med, yerr=[med - lo, hi_plot - med], fmt="o", capsize=4, label="median, min–max"
        )
        axis.axhline(ACTIVATION, color="r", ls="--", label=f"activation limit {ACTIVATION}")
        axis.axhline(
            lrx.PAPER["lrc_max_hand_distance"], color="C1", ls=":", label="LR's peak 0.8006"
        )
        axis.set(xlabel=label, ylabel=r"$\max_i |\iota_i^H|$ after the LRC move", ylim=(0, 1.25))
        if key == "train_pairs":
            axis.set_xscale("log")
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return fig


def figure_handover(hand: dict):
    """Success (pooled, Wilson 95 %) of the two hand-over rules per condition."""
    import matplotlib.pyplot as plt

    pooled = hand["pooled"]
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    for j, mode in enumerate(MODES):
        rate = np.array([pooled[c][mode]["success_rate"] for c in CONDITIONS])
        ci = np.array([pooled[c][mode]["success_ci95"] for c in CONDITIONS])
        x = np.arange(len(CONDITIONS)) + (j - 0.5) * 0.2
        ax.errorbar(
            x, rate, yerr=[rate - ci[:, 0], ci[:, 1] - rate], fmt="o", capsize=4, label=mode
        )
    ax.set_xticks(range(len(CONDITIONS)), CONDITIONS)
    ax.set(ylabel="success rate (95 % Wilson CI)", ylim=(0, 1.05))
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------- the section


def load_results() -> dict:
    """The committed results (:data:`RESULTS`)."""
    return json.loads(RESULTS.read_text())


def run(seed: int, report, protocol: ProbeProtocol | None = None) -> dict:
    """Both probes (``protocol``: reduced in tests); writes :data:`RESULTS`' name."""
    import torch

    from course_lib.lr.cell import JacoCell

    t0 = time.perf_counter()
    p = protocol or ProbeProtocol()
    torch.set_num_threads(1)
    streams = seeding.Streams(seed, STREAMS)
    config = long_range.LRCConfig()
    with JacoCell() as cell:
        pairs = long_range.collect_pairs(cell, config)
        held = lrx.heldout_pairs(cell, config, 150, streams.rng("heldout pairs"))
        lrcs = _LRCs(pairs, held, streams)
        radius = activation_radius(cell, reach=p.activation_reach)
        t_fig6 = time.perf_counter()
        fig6 = fig6_probes(cell, lrcs, p, streams)
        t_fig6 = time.perf_counter() - t_fig6
        short = lrx.short_range(cell, report.artifacts)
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
        "seed": seed,
        "command": f"{COMMAND} --seed {seed}",
        "versions": lrx.versions(),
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
        [
            [
                f"bias {k} cm",
                v["positions"],
                _r(v["min"], 3),
                _r(v["median"], 3),
                _r(v["max"], 3),
                _r(v["fraction_below_0_9"], 3),
            ]
            for k, v in fig6["bias_cm"].items()
        ]
        + [
            [
                f"{k} pairs (LRC max held-out error {100 * v['heldout_max_error_m']:.1f} cm)",
                v["positions"],
                _r(v["min"], 3),
                _r(v["median"], 3),
                _r(v["max"], 3),
                _r(v["fraction_below_0_9"], 3),
            ]
            for k, v in fig6["train_pairs"].items()
        ],  # fmt: skip
        caption="LR Fig. 6 (max_i |ι_i^H| after the LRC move; LR: peak 0.8006, all < 0.9)",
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
