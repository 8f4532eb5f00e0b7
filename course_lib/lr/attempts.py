"""Grasp attempts of the combined system and of the oracle (LR §VIII), each a job that starts from
a reset, run in order in this process or on worker processes with the same results, and the
summary of a set of attempts (success rate with its Wilson interval, times, outcomes)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from course_lib.core import parallel
from course_lib.core.progress import bar
from course_lib.core.threads import set_count as set_torch_threads
from course_lib.lr import combined, long_range
from course_lib.lr.handover import (
    ScriptedSRC,
    ShortRange,
    descent_time,
    rim_grasp_point,
    scripted_short_range,
)
from course_lib.lr.types import Cell


def summarise_attempts(attempts: list[combined.Attempt]) -> dict:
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
    count), each with a cell of this config, a copy of the controllers and its share of this
    process's torch threads (:func:`~course_lib.core.parallel.thread_share`); every job starts
    from a reset, so the attempts are the serial ones."""
    workers = parallel.default_workers() if workers is None else workers
    if workers == 1 or len(jobs) <= 1:
        return [
            run_job(cell, model, short.controller, j)
            for j in bar(jobs, desc, enabled=progress, leave=False)
        ]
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
            parallel.thread_share(torch.get_num_threads(), workers),
        ),
        progress=lambda r, **kw: bar(r, desc, enabled=progress, leave=False, **kw),
    )


_WORKER: dict = {}  # an attempt worker's cell and controllers


def _open_worker(config, render_table: bool, model, src, threads: int) -> None:
    from course_lib.lr.cell import JacoCell

    set_torch_threads(threads)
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
