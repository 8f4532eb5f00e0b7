"""LR §VII–VIII's evaluation at full size: the protocol's sizes, its random starts and object
positions, the LRC trained and tested over a grid (Fig. 6), and the combined system's attempts
against the oracle, on a turntable, with camera errors and with image noise."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from course_lib.core import seeding, validate
from course_lib.core.progress import bar
from course_lib.lr import combined, long_range
from course_lib.lr.activation import inside
from course_lib.lr.attempts import (
    AttemptJob,
    attempt_jobs,
    run_jobs,
    summarise_attempts,
)
from course_lib.lr.handover import ShortRange
from course_lib.lr.handover_rule import rule_name
from course_lib.lr.types import Cell


@dataclass(frozen=True)
class EvaluationProtocol:
    """Sizes of the evaluation (ours; the paper gives no counts beyond the 758 pairs)."""

    heldout_pairs: int = 150  # random tool positions, not on the sweep path
    grid: tuple[int, int] = (13, 9)  # object positions in x × y for Fig. 6 (117 ≥ 100)
    grid_y: float = 0.08  # m: object y within ±grid_y (x within the cell's ±0.15)
    attempts: int = 100  # random (start, object) pairs for the combined system and the oracle
    bowl_y: float = 0.05  # m: object y within ±bowl_y ("roughly centred", LR §III)
    start_z_min: float = (
        0.08  # m: starts above the 5.2 cm rim, so no start puts the fingers in the bowl
    )
    radii: tuple[float, ...] = (0.0, 0.025, 0.05, 0.075, 0.10)  # turntable radii (LR §VIII-A)
    pursuit_trials: int = 20  # attempts per radius
    errors_deg: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 3.5, 4.0, 5.0, 7.5, 10.0, 15.0)  # LR: 0–5°
    directions: int = 8  # camera rotation axes evenly spaced in the image plane
    error_trials: int = 3  # attempts per direction and size
    noise_sigmas: tuple[float, ...] = (0.0, 0.02, 0.05, 0.10)  # image units of jitter
    noise_trials: int = 20  # attempts per noise level

    def __post_init__(self) -> None:
        for name in ("heldout_pairs", "attempts", "pursuit_trials", "directions", "error_trials"):
            validate.count(getattr(self, name), name, low=1)
        validate.count(self.noise_trials, "noise_trials")
        validate.counts(self.grid, "grid", 2, low=2)
        for name in ("grid_y", "bowl_y"):  # the area's half-width
            validate.real(
                getattr(self, name), f"{name} (m, the area's half-width)", low=0, high=0.10
            )
        validate.real(self.start_z_min, "start_z_min (m)", low=0.0, high=0.5)
        validate.reals(
            self.radii, "radii (m, LR §VIII-A's turntable: ≤ 0.10)", None, low=0.0, high=0.10
        )
        validate.reals(self.errors_deg, "errors_deg", None, low=0.0, high=90.0)
        if list(self.errors_deg) != sorted(self.errors_deg):
            raise ValueError(f"errors_deg must be ascending, got {self.errors_deg}")
        validate.reals(self.noise_sigmas, "noise_sigmas (image units)", None, low=0.0, high=2.0)


REDUCED = EvaluationProtocol(
    heldout_pairs=40,
    grid=(5, 3),
    attempts=6,
    radii=(0.0, 0.10),
    pursuit_trials=2,
    errors_deg=(0.0, 3.5),
    directions=2,
    error_trials=1,
    noise_sigmas=(0.05,),
    noise_trials=2,
)


# Each experiment draws from a stream of its own (seeding.Streams), so changing one experiment's
# count leaves the others' draws; attempt i of noise level j draws from sub-stream (j, i).
STREAMS = {"heldout": 1, "lrc_starts": 2, "attempts": 3, "pursuit": 4, "camera": 5, "noise": 6}


def random_starts(cell: Cell, n: int, rng: np.random.Generator, z_min: float = 0.08) -> np.ndarray:
    """Tool starts uniform over the working area above ``z_min``, shape (n, 3) (LR §VIII)."""
    lo = np.array(cell.config.area_low, dtype=float)
    lo[2] = max(lo[2], z_min)
    return rng.uniform(lo, cell.config.area_high, (n, 3))


def random_bowls(cell: Cell, n: int, half_y: float, rng: np.random.Generator) -> np.ndarray:
    """Object positions: x over the cell's ±0.15 m, y within ±half_y, shape (n, 2)."""
    r = cell.config.bowl_range
    return np.column_stack([rng.uniform(-r, r, n), rng.uniform(-half_y, half_y, n)])


def bowl_grid(cell: Cell, protocol: EvaluationProtocol) -> np.ndarray:
    """The Fig. 6 grid of object positions, shape (nx·ny, 2)."""
    r = cell.config.bowl_range
    xs = np.linspace(-r, r, protocol.grid[0])
    ys = np.linspace(-protocol.grid_y, protocol.grid_y, protocol.grid[1])
    return np.array([(x, y) for y in ys for x in xs])


def heldout_pairs(
    cell: Cell, config: long_range.LRCConfig, n: int, rng: np.random.Generator
) -> long_range.Pairs:
    """Pairs at random tool positions over the swept range (not on the sweep path), the bowl
    carried below the tool as in :func:`course_lib.lr.long_range.collect_pairs`."""
    half = np.asarray(config.area, dtype=float) / 2
    table, tool, missed = [], [], 0
    for _ in range(n):
        xy = rng.uniform(-half, half)
        obs = cell.reset(tool_xyz=(*xy, config.height), bowl_xy=xy + config.hold_offset)
        if obs.table is None:
            missed += 1
            continue
        table.append(obs.table)
        tool.append(obs.tool[:2])
    return long_range.Pairs(np.array(table).reshape(-1, 2), np.array(tool).reshape(-1, 2), missed)


def train_and_evaluate_lrc(
    cell: Cell,
    protocol: EvaluationProtocol = EvaluationProtocol(),
    config: long_range.LRCConfig | None = None,
    seed: int = 0,
) -> tuple[long_range.LongRangeController, long_range.Pairs, dict]:
    """LR §VII: collect the pairs on the sweep, train, test on held-out pairs and on the grid."""
    config = replace(config or long_range.LRCConfig(), seed=seed)
    t0 = time.perf_counter()
    pairs = long_range.collect_pairs(
        cell, config, progress=lambda x: bar(x, "LRC pairs", leave=False)
    )
    t_collect = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = long_range.train_lrc(pairs, config)
    t_train = time.perf_counter() - t0
    held = heldout_pairs(
        cell, config, protocol.heldout_pairs, seeding.Streams(seed, STREAMS).rng("heldout")
    )
    err = long_range.prediction_error(model, held)
    A, b = long_range.affine_fit(pairs.table, pairs.tool)
    err_affine = np.linalg.norm(held.table @ A.T + b - held.tool, axis=1)
    direction, ratio = long_range.worst_direction(long_range.image_jacobian(pairs))

    grid = bowl_grid(cell, protocol)
    starts = random_starts(
        cell, len(grid), seeding.Streams(seed, STREAMS).rng("lrc_starts"), protocol.start_z_min
    )
    moves = long_range.evaluate_lrc(
        cell, model, grid, starts, progress=lambda x: bar(x, "LRC moves", leave=False)
    )
    dist = np.array([m.hand_distance for m in moves])
    finite = dist[np.isfinite(dist)]
    results = {
        "pairs": len(pairs),
        "pairs_missed": pairs.missed,
        "collect_s": t_collect,
        "train_s": t_train,
        "train_loss": model.history.tolist(),
        "heldout_pairs": len(held),
        "heldout_median_error_m": float(np.median(err)),
        "heldout_max_error_m": float(err.max()),
        "heldout_tool_xy": held.tool.tolist(),
        "heldout_error_m": err.tolist(),
        "affine_heldout_median_error_m": float(np.median(err_affine)),
        "worst_direction": direction.tolist(),
        "resolution_ratio": ratio,
        "grid_bowl_xy": grid.tolist(),
        "grid_start_xyz": starts.tolist(),
        "hand_distance": [float(d) if np.isfinite(d) else None for d in dist],
        "max_hand_distance": float(dist.max()) if len(finite) == len(dist) else float("inf"),
        "fraction_below_0_9": float(np.mean(inside(dist))),
        "move_time_s": [m.time for m in moves],
        "settled_fraction": float(np.mean([m.settled for m in moves])),
    }
    return model, pairs, results


def finite_or_none(x: float) -> float | None:
    """JSON has no NaN: an undefined figure (e.g. no error size passed) is ``null``."""
    return None if x is None or not np.isfinite(x) else float(x)


def combined_experiments(
    cell: Cell,
    model: long_range.LongRangeController,
    short: ShortRange,
    protocol: EvaluationProtocol,
    seed: int,
    workers: int | None = None,
) -> dict:
    """LR §VIII: random attempts vs the oracle and two ablations on the same attempts (the other
    hand-over rule, no height condition), pursuit per radius, camera errors, image noise.

    All attempts are drawn first (in the order of the streams) and then run as one batch on
    ``workers`` processes (None: the default count); each starts from a reset.
    """
    groups: dict[str, list[AttemptJob]] = {}
    rng = seeding.Streams(seed, STREAMS).rng("attempts")
    starts = random_starts(cell, protocol.attempts, rng, protocol.start_z_min)
    bowls = random_bowls(cell, protocol.attempts, protocol.bowl_y, rng)
    groups["combined"] = attempt_jobs(starts, bowls)
    groups["oracle"] = attempt_jobs(starts, bowls, oracle=True)
    ablation = combined.CombinedConfig(settle_first=not combined.CombinedConfig().settle_first)
    groups["ablation"] = attempt_jobs(starts, bowls, config=ablation)  # the other hand-over rule
    any_height = combined.CombinedConfig(height_condition=False)  # ablation of the height rule
    groups["any_height"] = attempt_jobs(starts, bowls, config=any_height)

    # Paired designs: every radius, error size and noise level sees the same situations.
    rng = seeding.Streams(seed, STREAMS).rng("pursuit")
    n = protocol.pursuit_trials
    starts_p = random_starts(cell, n, rng, protocol.start_z_min)
    phases = rng.uniform(0, 2 * np.pi, n)
    for r in protocol.radii:
        groups[f"pursuit {r:.3f}"] = attempt_jobs(
            starts_p, [combined.Turntable(r, phase=p) for p in phases]
        )

    rng = seeding.Streams(seed, STREAMS).rng("camera")
    axes = combined.error_axes(protocol.directions)
    n = protocol.error_trials
    starts_r = random_starts(cell, len(axes) * n, rng, protocol.start_z_min).reshape(
        len(axes), n, 3
    )
    bowls_r = random_bowls(cell, len(axes) * n, protocol.bowl_y, rng).reshape(len(axes), n, 2)
    for deg in protocol.errors_deg:
        groups[f"robust {deg:g}"] = [
            job
            for k, axis in enumerate(axes)
            for job in attempt_jobs(starts_r[k], bowls_r[k], camera=(axis, float(deg)))
        ]

    rng = seeding.Streams(seed, STREAMS).rng("noise")
    n = protocol.noise_trials
    starts_n = random_starts(cell, n, rng, protocol.start_z_min)
    bowls_n = random_bowls(cell, n, protocol.bowl_y, rng)
    for j, sigma in enumerate(protocol.noise_sigmas):
        groups[f"noise {sigma:g}"] = attempt_jobs(
            starts_n, bowls_n, combined.ImageNoise(sigma).observer, (seed, STREAMS["noise"], j)
        )

    jobs = [job for group in groups.values() for job in group]
    attempts = iter(run_jobs(cell, model, short, jobs, "combined attempts", workers=workers))
    done = {
        name: summarise_attempts([next(attempts) for _ in group]) for name, group in groups.items()
    }

    res: dict[str, Any] = {
        "starts": starts.tolist(),
        "bowls": bowls.tolist(),
        "combined": {**done["combined"], "rule": rule_name(combined.CombinedConfig().settle_first)},
        "oracle": done["oracle"],
        "ablation": {**done["ablation"], "rule": rule_name(ablation.settle_first)},
        "any_height": {**done["any_height"], "rule": "no height condition"},
    }
    pursuit = {}
    for r in protocol.radii:
        summary = done[f"pursuit {r:.3f}"]
        summary["bowl_speed_m_s"] = combined.Turntable(r).speed
        pursuit[f"{r:.3f}"] = summary
    res["pursuit"] = pursuit
    robust = {f"{deg:g}": done[f"robust {deg:g}"] for deg in protocol.errors_deg}
    res["robust"] = robust
    rates = [robust[f"{d:g}"]["success_rate"] for d in protocol.errors_deg]
    res["robust_max_camera_error_deg"] = finite_or_none(
        combined.largest_safe_error(protocol.errors_deg, rates)
    )
    active = [robust[f"{d:g}"]["activation_rate"] for d in protocol.errors_deg]
    res["robust_max_camera_error_deg_activation"] = finite_or_none(
        combined.largest_safe_error(protocol.errors_deg, active)
    )
    res["noise"] = {f"{s:g}": done[f"noise {s:g}"] for s in protocol.noise_sigmas}
    return res
