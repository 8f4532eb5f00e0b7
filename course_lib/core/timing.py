"""Wall-clock timing for the benchmarks (``python -m course_lib bench``)."""

from __future__ import annotations

import time
from collections.abc import Callable


def timeit(
    fn: Callable[[], object],
    repeat: int,
    warmup: int = 1,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Median time of ``fn`` in milliseconds over ``repeat`` calls (wall time by default)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = clock()
        fn()
        times.append((clock() - t0) * 1e3)
    times.sort()
    return times[len(times) // 2]
