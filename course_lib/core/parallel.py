"""Independent jobs on worker processes, results in input order.

Grasp-test grids, evaluation starts and combined attempts are independent of one another: each
starts from a fresh reset, so a worker process with its own simulator returns what the serial
loop would. :func:`map_ordered` runs them on a ``concurrent.futures.ProcessPoolExecutor`` with
*spawn* workers (each opens its own MuJoCo/EGL context; a forked OpenGL or OpenMP state is
unsafe), or in this process when one worker is asked for.

The worker count defaults to ``COURSE_LIB_WORKERS`` if set, else to the cores this process may
use; a caller that already runs in parallel (a seed sweep's task) sets it to 1.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

ENV = "COURSE_LIB_WORKERS"


def default_workers() -> int:
    """``COURSE_LIB_WORKERS`` if set, else the number of cores this process may run on."""
    text = os.environ.get(ENV)
    if text is not None:
        try:
            n = int(text)
        except ValueError:
            raise ValueError(f"{ENV} must be a whole number ≥ 1, got {text!r}") from None
        if n < 1:
            raise ValueError(f"{ENV} must be a whole number ≥ 1, got {text!r}")
        return n
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def free_cores() -> int:
    """The cores a process run alone should use: ``COURSE_LIB_WORKERS`` if set, else this
    process's cores less those the other processes keep busy (the 1-minute load average), at
    least 1. Threads beyond the free cores wait for each other (measured on 2 cores at a load of
    15: a Chapter 01 learning run took 11–13 s on 1 torch thread, 186–222 s on 2)."""
    if os.environ.get(ENV) is not None or not hasattr(os, "getloadavg"):
        return default_workers()
    cores = default_workers()
    return max(1, min(cores, round(cores - os.getloadavg()[0])))


def thread_share(threads: int, workers: int) -> int:
    """Torch threads for each of ``workers`` processes started by one that has ``threads``: an
    even share, at least 1. Workers whose threads together exceed the cores stall each other
    (measured: an lr-src evaluation on 2 workers of 2 threads each, on 2 cores, ran 8 times
    slower than on 2 workers of 1)."""
    return max(1, threads // workers)


def map_ordered(
    fn: Callable[[T], R],
    items: Iterable[T],
    workers: int | None = None,
    initializer: Callable[..., Any] | None = None,
    initargs: Sequence[Any] = (),
    chunksize: int = 1,
    progress: Callable[..., Iterable[R]] | None = None,
) -> list[R]:
    """``[fn(item) for item in items]``, on ``workers`` spawned processes (None: the default).

    ``fn`` and ``initializer`` must be module-level functions; ``initializer(*initargs)`` runs
    once in each worker (and once here for a single worker) to build its simulator.
    ``progress`` wraps the stream of results (e.g. ``tqdm``, called with ``total=``).
    """
    items = list(items)
    workers = default_workers() if workers is None else workers
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"workers must be a whole number ≥ 1, got {workers!r}")
    if not isinstance(chunksize, int) or chunksize < 1:
        raise ValueError(f"chunksize must be a whole number ≥ 1, got {chunksize!r}")
    wrap = progress or (lambda results, **_: results)
    workers = min(workers, max(1, len(items)))
    if workers == 1:
        if initializer is not None:
            initializer(*initargs)
        return list(wrap((fn(item) for item in items), total=len(items)))
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, context, initializer, tuple(initargs)) as pool:
        return list(wrap(pool.map(fn, items, chunksize=chunksize), total=len(items)))
