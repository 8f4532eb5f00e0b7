"""Chapters 07–08 at full size: the long-range controller (LR §VII, Fig. 6) and the combined
system with pursuit and robustness (LR §VIII).

``python -m course_lib reproduce lr-combined`` collects the 758 LRC pairs, trains the LRC,
evaluates it over a grid of object positions (Fig. 6), then runs grasp attempts of the combined
system (LRC → SRC → grasp) and of the oracle from random starts, on a turntable, with the table
camera rotated after training and with image noise. It writes the LRC weights and pairs and the
results to the report's artifacts folder (``course_lib/data/``, which the chapters load, with
``--update-artifacts``) and a report section.

The attempts are independent, each from a reset: they are drawn first and then run on worker
processes (:func:`run_jobs`, :mod:`course_lib.core.parallel`; ``COURSE_LIB_WORKERS``), with the
serial run's results.

The SRC and the success predictor are those in the artifacts folder (this run's ``lr-src``) or
else the ones Chapter 06 committed (``course_lib/data/``); without either, a scripted stand-in
that reads the true bowl position is used and the JSON says so (``src_kind``).
"""

from __future__ import annotations

import json
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from course_lib.core import parallel, paths, seeding
from course_lib.lr import combined, long_range
from course_lib.lr.activation import ACTIVATION
from course_lib.lr.types import Cell, HandObservation

LRC_WEIGHTS = paths.DATA / "lrc_weights.npz"
LRC_PAIRS = paths.DATA / "lrc_pairs.npz"
RESULTS = paths.DATA / "lr_combined_results.json"
COMMAND = "python -m course_lib reproduce lr-combined"

PAPER = {
    "lrc_pairs": 758,
    "lrc_max_hand_distance": 0.8006,  # LR Fig. 6: the peak of the distribution
    "combined_mean_time_s": 4.06,  # LR §VIII
    "human_mean_time_s": 4.35,  # LR §VIII: a human with a three-axis joystick
    "pursuit_radius_m": 0.10,  # LR §VIII-A, 2.1 cm/s
    "robust_max_camera_error_deg": 3.5,  # LR §VIII-B
}


@dataclass(frozen=True)
class Protocol:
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
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be ≥ 1, got {getattr(self, name)}")
        if self.noise_trials < 0:
            raise ValueError(f"noise_trials must be ≥ 0, got {self.noise_trials}")
        if len(self.grid) != 2 or min(self.grid) < 2:
            raise ValueError(f"grid must be two counts ≥ 2, got {self.grid}")
        if not 0 <= self.grid_y <= 0.10 or not 0 <= self.bowl_y <= 0.10:
            raise ValueError("grid_y and bowl_y must be in [0, 0.10] m (the area's half-width)")
        if list(self.errors_deg) != sorted(self.errors_deg):
            raise ValueError(f"errors_deg must be ascending, got {self.errors_deg}")


REDUCED = Protocol(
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


def _progress(items, desc: str, enabled: bool = True, **kwargs):
    from tqdm import tqdm

    return tqdm(items, desc=desc, file=sys.stderr, leave=False, disable=not enabled, **kwargs)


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


def bowl_grid(cell: Cell, protocol: Protocol) -> np.ndarray:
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


# ---------------------------------------------------------------- the SRC and the predictor


@dataclass
class ShortRange:
    """The short-range controller the combined system hands over to, and where it came from."""

    controller: combined.ShortRangePolicy  # actions, and the one decision to grasp
    kind: str  # "learned (…)" or "scripted stand-in (…)"
    files: dict = field(default_factory=dict)  # artifact name → sha256 (learned only)


def rim_grasp_point(cell: Cell, height: float = 0.10) -> np.ndarray:
    """A tool position known to grasp the bowl where it is now (reads the true bowl position).

    The rim point 6 cm from the bowl's centre along the fingers' closing axis, on the side facing
    the area's centre along x (the far side is out of the tool's reach near the area's ends) —
    or, for a bowl within 2 cm of the centre, on the tool's side, so the choice cannot flip while
    the hand turns — at ``height``: the LRC's 10 cm, safely above the rim, from where the grasp
    test descends.
    """
    bowl = np.asarray(cell.bowl_position[:2], float)
    axis = np.asarray(cell.tool_rotation[:2, 0], float)
    axis *= np.sign(axis[0]) / np.linalg.norm(axis)  # the closing axis is close to +x
    if abs(bowl[0]) >= 0.02:
        side = -np.sign(bowl[0])
    else:
        side = 1.0 if cell.tool_position[0] >= bowl[0] else -1.0
    xy = bowl + side * 0.06 * axis
    lo, hi = cell.config.area_low, cell.config.area_high
    return np.clip(np.array([*xy, height]), lo, hi)


class ScriptedSRC:
    """A stand-in SRC that steps towards :func:`rim_grasp_point` (it cheats: true positions)."""

    def __init__(self, cell: Cell):
        self.cell = cell

    def __call__(self, obs: HandObservation) -> np.ndarray:
        err = rim_grasp_point(self.cell) - obs.tool
        return np.where(np.abs(err) > 0.0025, np.sign(err), 0).astype(int)

    def should_grasp(self, obs: HandObservation) -> bool:
        """Within 5 mm of the rim grasp point."""
        err = rim_grasp_point(self.cell)[:2] - self.cell.tool_position[:2]
        return bool(np.linalg.norm(err) < 0.005)

    def sigma(self, obs: HandObservation) -> float | None:
        return float(self.should_grasp(obs))


def scripted_short_range(cell: Cell) -> ShortRange:
    """The scripted stand-in, for when no learned SRC is available."""
    return ShortRange(ScriptedSRC(cell), "scripted stand-in (reads the true bowl position)")


def learned_short_range(root: Path | None = None) -> ShortRange | None:
    """Chapter 06's SRC policy and success predictor, or None if not available: those in
    ``root`` (written by this run's ``reproduce lr-src``) if both are there, else the committed
    ones in ``course_lib/data``."""
    try:
        from course_lib.lr import short_range
    except ImportError:
        return None
    policy, predictor = short_range.POLICY_PATH, short_range.PREDICTOR_PATH
    if root is not None and (root / policy.name).exists() and (root / predictor.name).exists():
        policy, predictor = root / policy.name, root / predictor.name
    if not (policy.exists() and predictor.exists()):
        return None
    controller = short_range.load_src(policy, predictor)
    files = {p.name: _sha256(p) for p in (policy, predictor)}
    kind = f"learned (NFQ policy and predictor: {policy.name}, {predictor.name})"
    if policy != short_range.POLICY_PATH:
        kind += f" from {policy.parent}"
    return ShortRange(controller, kind, files)


def _sha256(path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def short_range(cell: Cell, root: Path | None = None) -> ShortRange:
    """The learned SRC when Chapter 06's artifacts exist (see :func:`learned_short_range`),
    else the scripted stand-in."""
    return learned_short_range(root) or scripted_short_range(cell)


def descent_time(cell: Cell) -> float:
    """Seconds the cell's grasp test spends descending from the current height before closing."""
    cfg = cell.config
    hop = cfg.grasp_speed * cfg.control_period
    return (
        float(np.ceil(max(cell.tool_position[2] - cfg.grasp_height, 0.0) / hop - 1e-9))
        * cfg.control_period
    )


# ---------------------------------------------------------------- experiments


def train_and_evaluate_lrc(
    cell: Cell,
    protocol: Protocol = Protocol(),
    config: long_range.LRCConfig | None = None,
    seed: int = 0,
) -> tuple[long_range.LongRangeController, long_range.Pairs, dict]:
    """LR §VII: collect the pairs on the sweep, train, test on held-out pairs and on the grid."""
    config = replace(config or long_range.LRCConfig(), seed=seed)
    t0 = time.perf_counter()
    pairs = long_range.collect_pairs(cell, config, progress=lambda x: _progress(x, "LRC pairs"))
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
        cell, model, grid, starts, progress=lambda x: _progress(x, "LRC moves")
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
        "fraction_below_0_9": float(np.mean(dist < ACTIVATION)),
        "move_time_s": [m.time for m in moves],
        "settled_fraction": float(np.mean([m.settled for m in moves])),
    }
    return model, pairs, results


def _attempt_summary(attempts: list[combined.Attempt]) -> dict:
    ok = [a for a in attempts if a.success]
    k, n = len(ok), len(attempts)
    lo, hi = combined.success_interval(k, n)
    reasons: dict[str, int] = {}
    for a in attempts:
        reasons[a.reason] = reasons.get(a.reason, 0) + 1
    return {
        "trials": n,
        "successes": k,
        "success_rate": k / n,
        "success_ci95": [lo, hi],
        "mean_time_s": float(np.mean([a.time for a in ok])) if ok else None,
        "times_s": [a.time for a in ok],
        "outcomes": [[a.reason, round(a.time, 3)] for a in attempts],
        "reasons": reasons,
        # the SRC took over at least once (LR §VIII-B test the LRC by SRC activation)
        "activation_rate": float(
            np.mean([a.src_frames > 0 or a.reason != "timeout" for a in attempts])
        ),
        "lrc_frames": int(sum(a.lrc_frames for a in attempts)),
        "src_frames": int(sum(a.src_frames for a in attempts)),
        "hold_frames": int(sum(a.hold_frames for a in attempts)),
    }


@dataclass(frozen=True)
class AttemptJob:
    """One attempt, everything it needs besides the cell and the controllers: it starts from a
    reset, so it runs alike in this process and in a worker (:func:`run_jobs`)."""

    start: np.ndarray  # tool (x, y, z), area frame
    bowl: np.ndarray | combined.Turntable  # a point, or a turntable path
    oracle: bool = False  # the scripted oracle instead of the combined system
    config: combined.CombinedConfig = combined.CombinedConfig()
    camera: tuple[np.ndarray, float] | None = None  # table-camera rotation (axis, degrees)
    # what the controllers see, from a generator seeded noise_seed (e.g. ImageNoise.observer)
    observer: Callable[[np.random.Generator], combined.Observer] | None = None
    noise_seed: tuple[int, ...] = (0,)


def run_job(
    cell: Cell,
    model: long_range.LongRangeController | None,
    src: combined.ShortRangePolicy,
    job: AttemptJob,
) -> combined.Attempt:
    """Reset the cell to the job's start (camera turned if asked, and turned back), run it."""
    path = job.bowl if isinstance(job.bowl, combined.Turntable) else None
    if job.camera is not None:
        combined.rotate_table_camera(cell, *job.camera)
    try:
        bowl = job.bowl
        cell.reset(
            tool_xyz=job.start,
            bowl_xy=bowl(0.0) if isinstance(bowl, combined.Turntable) else bowl,
        )
        if job.oracle:
            return combined.run_oracle(cell, rim_grasp_point, closing_delay=descent_time)
        if model is None:
            raise ValueError("a combined-system attempt needs an LRC (None only for the oracle)")
        see = None
        if job.observer is not None:
            see = job.observer(np.random.default_rng(list(job.noise_seed)))
        return combined.run_attempt(
            cell,
            model,
            src,
            bowl_path=path,
            observer=see,
            closing_delay=descent_time,
            config=job.config,
        )
    finally:
        if job.camera is not None:
            cell.reset_table_camera()


def run_jobs(
    cell: Cell,
    model: long_range.LongRangeController | None,
    short: ShortRange,
    jobs: list[AttemptJob],
    desc: str = "attempts",
    progress: bool = True,
    workers: int | None = 1,
) -> list[combined.Attempt]:
    """:func:`run_job` for each job, in order, on ``workers`` processes (None: the default
    count), each with a cell of this config, a copy of the controllers and this process's torch
    thread count; every job starts from a reset, so the attempts are the serial ones."""
    workers = parallel.default_workers() if workers is None else workers
    if workers == 1 or len(jobs) <= 1:
        return [run_job(cell, model, short.controller, j) for j in _progress(jobs, desc, progress)]
    scripted = isinstance(short.controller, ScriptedSRC)  # it reads its own cell: rebuilt there
    return parallel.map_ordered(
        _worker_job,
        jobs,
        workers,
        initializer=_open_worker,
        initargs=(
            cell.config,
            cell.render_table,
            model,
            None if scripted else short.controller,
            torch.get_num_threads(),
        ),
        progress=lambda r, **kw: _progress(r, desc, progress, **kw),
    )


_WORKER: dict = {}  # an attempt worker's cell and controllers


def _open_worker(config, render_table: bool, model, src, threads: int) -> None:
    from course_lib.lr.cell import JacoCell

    torch.set_num_threads(threads)
    cell = JacoCell(config, render_table)
    _WORKER.update(cell=cell, model=model, src=ScriptedSRC(cell) if src is None else src)


def _worker_job(job: AttemptJob) -> combined.Attempt:
    return run_job(_WORKER["cell"], _WORKER["model"], _WORKER["src"], job)


def _bowl_points(bowls) -> list:
    return [b if isinstance(b, combined.Turntable) else np.asarray(b, float) for b in bowls]


def grasp_attempts(
    cell: Cell,
    model: long_range.LongRangeController,
    short: ShortRange,
    starts: np.ndarray,
    bowls: np.ndarray | list[combined.Turntable],
    observer: Callable[[np.random.Generator], combined.Observer] | None = None,
    noise_seed: tuple[int, ...] = (0,),
    desc: str = "attempts",
    progress: bool = True,
    config: combined.CombinedConfig | None = None,
    workers: int | None = 1,
) -> list[combined.Attempt]:
    """Combined-system attempts from each start; a bowl entry is a point or a turntable path.

    ``observer`` (e.g. :meth:`combined.ImageNoise.observer`) gets attempt ``i`` its own generator
    seeded ``[*noise_seed, i]``, so noise draws do not depend on how long other attempts ran.
    ``workers`` as in :func:`run_jobs`.
    """
    return run_jobs(
        cell,
        model,
        short,
        attempt_jobs(starts, bowls, observer, noise_seed, config),
        desc,
        progress,
        workers,
    )


def attempt_jobs(
    starts: np.ndarray,
    bowls: np.ndarray | list[combined.Turntable],
    observer: Callable[[np.random.Generator], combined.Observer] | None = None,
    noise_seed: tuple[int, ...] = (0,),
    config: combined.CombinedConfig | None = None,
    camera: tuple[np.ndarray, float] | None = None,
    oracle: bool = False,
) -> list[AttemptJob]:
    """The jobs of :func:`grasp_attempts` (``oracle``: of :func:`oracle_attempts`)."""
    config = config or combined.CombinedConfig()
    return [
        AttemptJob(np.asarray(t, float), b, oracle, config, camera, observer, (*noise_seed, i))
        for i, (t, b) in enumerate(zip(starts, _bowl_points(bowls), strict=True))
    ]


def oracle_attempts(
    cell: Cell,
    starts: np.ndarray,
    bowls: np.ndarray,
    progress: bool = True,
    workers: int | None = 1,
) -> list[combined.Attempt]:
    """The scripted oracle from the same starts and object positions."""
    jobs = attempt_jobs(starts, bowls, oracle=True)
    return run_jobs(cell, None, scripted_short_range(cell), jobs, "oracle", progress, workers)


def combined_experiments(
    cell: Cell,
    model: long_range.LongRangeController,
    short: ShortRange,
    protocol: Protocol,
    seed: int,
    workers: int | None = None,
) -> dict:
    """LR §VIII: random attempts vs the oracle, pursuit per radius, camera errors, image noise.

    All attempts are drawn first (in the order of the streams) and then run as one batch on
    ``workers`` processes (None: the default count); each starts from a reset.
    """
    groups: dict[str, list[AttemptJob]] = {}
    rng = seeding.Streams(seed, STREAMS).rng("attempts")
    starts = random_starts(cell, protocol.attempts, rng, protocol.start_z_min)
    bowls = random_bowls(cell, protocol.attempts, protocol.bowl_y, rng)
    groups["combined"] = attempt_jobs(starts, bowls)
    groups["oracle"] = attempt_jobs(starts, bowls, oracle=True)
    groups["immediate"] = attempt_jobs(
        starts, bowls, config=combined.CombinedConfig(settle_first=False)
    )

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
        name: _attempt_summary([next(attempts) for _ in group]) for name, group in groups.items()
    }

    res: dict[str, Any] = {
        "starts": starts.tolist(),
        "bowls": bowls.tolist(),
        "combined": done["combined"],
        "oracle": done["oracle"],
        "immediate": done["immediate"],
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
    res["robust_max_camera_error_deg"] = _finite(
        combined.largest_safe_error(protocol.errors_deg, rates)
    )
    active = [robust[f"{d:g}"]["activation_rate"] for d in protocol.errors_deg]
    res["robust_max_camera_error_deg_activation"] = _finite(
        combined.largest_safe_error(protocol.errors_deg, active)
    )
    res["noise"] = {f"{s:g}": done[f"noise {s:g}"] for s in protocol.noise_sigmas}
    return res


def versions() -> dict:
    import mujoco
    import torch

    import course_lib

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
        "course_lib": course_lib.__version__,
    }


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
        "combined_success_rate_immediate_handover": round(comb["immediate"]["success_rate"], 4),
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


def _finite(x: float) -> float | None:
    """JSON has no NaN: an undefined figure (e.g. no error size passed) is ``null``."""
    return None if x is None or not np.isfinite(x) else float(x)


def _round(x: float | None, nd: int = 3) -> float | None:
    return None if x is None else round(float(x), nd)


# ---------------------------------------------------------------- figures


def figure_fig6(lrc_res: dict):
    """LR Fig. 6 recreated: max_i |ι_i^H| after the LRC move over the object grid; histogram."""
    import matplotlib.pyplot as plt

    xy = np.asarray(lrc_res["grid_bowl_xy"])
    d = np.array([np.nan if v is None else v for v in lrc_res["hand_distance"]])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.6), gridspec_kw={"width_ratios": [1.6, 1]})
    sc = ax.scatter(
        100 * xy[:, 0], 100 * xy[:, 1], c=d, cmap="viridis", vmin=0, vmax=1, s=90, marker="s"
    )
    lost = ~np.isfinite(d)
    if lost.any():
        ax.scatter(
            100 * xy[lost, 0], 100 * xy[lost, 1], marker="x", c="r", s=60, label="not visible"
        )
        ax.legend(loc="upper right", fontsize=8)
    fig.colorbar(sc, ax=ax, label=r"$\max_i |\iota_i^H|$ after the LRC move")
    ax.set(xlabel="object x (cm, long side)", ylabel="object y (cm)", aspect="equal")
    ax.set_title("(a) distance from the hand-image centre", fontsize=10)
    bx.hist(d[np.isfinite(d)], bins=np.linspace(0, 1, 21), color="0.4")
    bx.axvline(ACTIVATION, color="r", ls="--", label=f"activation limit {ACTIVATION}")
    bx.axvline(PAPER["lrc_max_hand_distance"], color="C1", ls=":", label="paper's peak 0.8006")
    bx.set(xlabel=r"$\max_i |\iota_i^H|$", ylabel="object positions")
    bx.set_title("(b) histogram", fontsize=10)
    bx.legend(fontsize=8)
    fig.tight_layout()
    return fig


def figure_times(comb: dict):
    """Time from first motion to finger closure: combined system, oracle, the paper's figures."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4))
    bins = np.linspace(
        0, max([*comb["combined"]["times_s"], *comb["oracle"]["times_s"], 6.0]) + 0.5, 30
    ).tolist()
    ax.hist(comb["combined"]["times_s"], bins=bins, alpha=0.7, label="combined (LRC → SRC)")
    ax.hist(comb["oracle"]["times_s"], bins=bins, alpha=0.7, label="oracle (true position)")
    ax.axvline(PAPER["combined_mean_time_s"], color="k", ls="--", label="paper 4.06 s")
    ax.axvline(PAPER["human_mean_time_s"], color="k", ls=":", label="human, joystick 4.35 s")
    ax.set(xlabel="time from first motion to finger closure (simulated s)", ylabel="grasps")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def rate_plot(ax, keys: list[str], summaries: list[dict], scale: float = 1.0) -> None:
    """Success rate per setting (``keys`` as numbers × ``scale``) with 95 % Wilson intervals."""
    x = np.array([float(k) for k in keys]) * scale
    rate = np.array([s["success_rate"] for s in summaries])
    ci = np.array([s["success_ci95"] for s in summaries])
    ax.errorbar(x, rate, yerr=[rate - ci[:, 0], ci[:, 1] - rate], marker="o", capsize=3)
    ax.axhline(0.95, color="r", ls="--", lw=1, label="95 %")
    ax.set_ylim(-0.02, 1.05)
    ax.set_ylabel("success rate (95 % Wilson CI)")


def figure_pursuit(comb: dict):
    """Success rate per turntable radius (LR §VIII-A, Fig. 7's setting)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.4))
    keys = list(comb["pursuit"])
    rate_plot(ax, keys, [comb["pursuit"][k] for k in keys], scale=100)
    ax.set_xlabel("turntable radius (cm); 10 cm ≈ 2.1 cm/s")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def figure_robustness(comb: dict):
    """Success rate per table-camera rotation and per image-noise level (LR §VIII-B)."""
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.4))
    keys = list(comb["robust"])
    rate_plot(ax, keys, [comb["robust"][k] for k in keys])
    x = [float(k) for k in keys]
    ax.plot(
        x, [comb["robust"][k]["activation_rate"] for k in keys], "s--", ms=4, label="SRC activated"
    )
    ax.axvline(PAPER["robust_max_camera_error_deg"], color="C1", ls=":", label="paper: 3.5°")
    ax.set_xlabel("table-camera rotation after training (°, 8 directions)")
    ax.legend(fontsize=8)
    keys = list(comb["noise"])
    rate_plot(bx, keys, [comb["noise"][k] for k in keys])
    bx.set_xlabel("image noise σ (normalised image units, both cameras)")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------- the section


def load_results() -> dict:
    """The committed results of the last full run (:data:`RESULTS`)."""
    return json.loads(RESULTS.read_text())


def run(
    seed: int,
    report,
    protocol: Protocol | None = None,
    lrc_config: long_range.LRCConfig | None = None,
) -> dict:
    """The section at full size (``protocol``, ``lrc_config``: reduced in tests)."""
    from course_lib.lr.cell import JacoCell

    t0 = time.perf_counter()
    protocol = protocol or Protocol()
    with JacoCell() as cell:
        model, pairs, lrc_res = train_and_evaluate_lrc(cell, protocol, lrc_config, seed=seed)
        short = short_range(cell, report.artifacts)
        comb = combined_experiments(cell, model, short, protocol, seed)
    seconds = time.perf_counter() - t0
    figures = headline(lrc_res, comb, short, seconds)

    meta = {"seed": seed, "command": f"{COMMAND} --seed {seed}", "versions": versions()}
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
        "paper": PAPER,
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
            ["LRC training pairs", 758, figures["lrc_pairs"]],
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
                "0.8006 (peak)",
                figures["lrc_max_hand_distance"],
            ],
            ["fraction of grid positions below 0.9", "1.0", figures["lrc_fraction_below_0_9"]],
            [
                f"combined success rate ({figures['combined_attempts']} attempts)",
                "not stated (every shown grasp succeeds)",
                figures["combined_success_rate"],
            ],
            [
                "same, SRC taking over as soon as the bowl is in the activation area",
                "–",
                figures["combined_success_rate_immediate_handover"],
            ],
            ["combined mean time to finger closure (s)", 4.06, figures["combined_mean_time_s"]],
            ["human with joystick (s)", 4.35, "–"],
            ["oracle (true position) mean time (s)", "–", figures["oracle_mean_time_s"]],
            [
                "pursuit success at r = 10 cm (2.1 cm/s)",
                "reliable",
                figures["pursuit_success_rate_r10cm"],
            ],
            [
                f"largest camera error with ≥ 95 % success (°, tested 0–{top:g})",
                3.5,
                figures["robust_max_camera_error_deg"],
            ],
            [
                f"largest camera error with ≥ 95 % SRC activation (°, tested 0–{top:g})",
                3.5,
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
    report.figure(figure_times(comb), "times", "Time per grasp (LR §VIII: 4.06 s; human 4.35 s)")
    report.figure(figure_pursuit(comb), "pursuit", "Pursuit of a bowl on a turntable (LR §VIII-A)")
    report.figure(
        figure_robustness(comb), "robustness", "Table-camera rotation and image noise (LR §VIII-B)"
    )
    return figures
