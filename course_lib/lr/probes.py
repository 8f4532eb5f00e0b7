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

The SRC is Chapter 06's committed one (``handover.short_range``); each replicate trains its own
LRC on the full sweep. Random draws come from the named streams of :data:`STREAMS`.
:mod:`course_lib.reproduce.lr_probes` runs both probes and writes the report section.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from course_lib.core import papers, seeding, validate
from course_lib.core.progress import bar
from course_lib.lr import combined, evaluation, handover, handover_rule, long_range
from course_lib.lr.activation import ACTIVATION, in_activation_area, inside
from course_lib.lr.types import Cell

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
    grid_y: float = 0.08  # m: as the full Fig. 6 (evaluation.EvaluationProtocol.grid_y)
    biases: tuple[float, ...] = (0.0, 0.04, 0.08, 0.12, 0.16, 0.20)  # m: LRC bias
    bias_directions: int = 8  # fixed bias directions, every 360°/n
    train_sizes: tuple[int, ...] = (papers.LRC_PAIRS, 200, 50, 20, 10, 5)  # LRC pairs
    train_draws: int = 3  # subsets (and weight seeds) per size
    activation_reach: float = 0.25  # m: the activation-area scan's furthest tool offset
    replicates: int = 3  # hand-over: independent seeds (LRC weights and situations)
    attempts: int = 20  # hand-over: paired attempts per replicate and condition
    handover_bias: float = 0.18  # m: beyond the activation area's 13–16 cm
    table_noise: float = 0.3  # normalised image units of table-camera jitter (σ)
    bowl_y: float = 0.05  # m, as evaluation.EvaluationProtocol.bowl_y
    start_z_min: float = 0.08  # m, as evaluation.EvaluationProtocol.start_z_min

    def __post_init__(self) -> None:
        validate.counts(self.grid, "grid", 2, low=2)
        validate.real(self.grid_y, "grid_y", low=0.0, high=0.10)
        validate.reals(self.biases, "biases", len(self.biases), low=0.0, high=0.30)
        if list(self.biases) != sorted(self.biases) or not self.biases:
            raise ValueError(f"biases must be ascending and not empty, got {self.biases}")
        validate.count(self.bias_directions, "bias_directions", low=1)
        validate.counts(
            self.train_sizes,
            "train_sizes",
            len(self.train_sizes),
            low=2,
            high=papers.LRC_PAIRS,
        )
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
    train_sizes=(papers.LRC_PAIRS, 5),
    train_draws=1,
    replicates=1,
    attempts=2,
)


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
        "fraction_below_0_9": float(np.mean(inside(d))),
        "not_visible": int(np.sum(~np.isfinite(d))),
    }


class LRCCache:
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


def fig6_probes(
    cell: Cell, lrcs: LRCCache, protocol: ProbeProtocol, streams: seeding.Streams
) -> dict:
    """Fig. 6 over the probe grid: the committed-size LRC biased, and LRCs on fewer pairs."""
    p = protocol
    grid = evaluation.bowl_grid(cell, evaluation.EvaluationProtocol(grid=p.grid, grid_y=p.grid_y))
    starts = evaluation.random_starts(cell, len(grid), streams.rng("fig6 starts"), p.start_z_min)
    full = len(lrcs.pairs)
    model, _ = lrcs.get(full, 0)
    lo, hi = cell.config.travel_low, cell.config.travel_high
    units = directions(p.bias_directions)

    bias: dict[str, Any] = {}
    for b in bar(p.biases, "Fig. 6, LRC bias", leave=False):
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
    for n in bar(p.train_sizes, "Fig. 6, fewer pairs", leave=False):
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
    outside = offsets[~inside(hands)]
    within = offsets[inside(hands)]
    return {
        "grid_bowl_xy": grid.tolist(),
        "grid_start_xyz": starts.tolist(),
        "bias_cm": bias,
        "train_pairs": sizes,
        "bound_first_reached_at_bias_cm": float(crossed[0]) if crossed else None,
        "smallest_offset_outside_m": float(outside.min()) if len(outside) else None,
        "largest_offset_inside_m": float(within.max()) if len(within) else None,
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


def sign_test(a: list, b: list) -> dict:
    """Paired outcomes: attempts grasped under only one rule, and the exact two-sided sign test
    (McNemar's exact test) of "neither rule grasps more often" on them
    (:func:`course_lib.lr.handover_rule.discordant`)."""
    only_a, only_b, p = handover_rule.discordant(a, b)
    return {"only_settle_first": only_a, "only_at_once": only_b, "p_two_sided": p}


def handover_probe(
    cell: Cell,
    lrcs: LRCCache,
    short: handover.ShortRange,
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
        starts = evaluation.random_starts(cell, p.attempts, rng, p.start_z_min)
        bowls = evaluation.random_bowls(cell, p.attempts, p.bowl_y, rng)
        angle = rng.uniform(0, 2 * np.pi, p.attempts)  # each attempt's bias direction
        units = np.column_stack([np.cos(angle), np.sin(angle)])
        rep: dict[str, Any] = {"starts": starts.tolist(), "bowls": bowls.tolist()}
        for condition in CONDITIONS:
            rep[condition] = {}
            for mode, settle in MODES.items():
                config = combined.CombinedConfig(settle_first=settle)
                attempts = []
                for i in bar(range(p.attempts), f"rep {r}, {condition}, {mode}", leave=False):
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
                            closing_delay=handover.descent_time,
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
        pooled[condition]["time_settle_minus_at_once"] = handover_rule.paired_time(a, b)
        pooled[condition]["outcome_differs"] = int(
            sum(x[0] != y[0] for x, y in zip(a, b, strict=True))
        )
        pooled[condition]["grasped_by_one_rule"] = sign_test(a, b)
    return {"replicates": reps, "pooled": pooled}
