"""torch's intra-op thread count: the one place the library sets it.

A fit's last bits depend on the count (torch splits sums by thread), so a protocol that must
repeat bit for bit names its count and sets it here; workers take a share of their parent's
(:func:`course_lib.core.parallel.thread_share`).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from course_lib.core import validate


def set_count(n: int) -> int:
    """Set torch's intra-op thread count to ``n`` (≥ 1); returns the previous count."""
    import torch

    n = validate.count(n, "threads", low=1)
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    return before


@contextmanager
def count(n: int) -> Iterator[int]:
    """``with threads.count(2): ...`` runs the block at ``n`` threads, then restores the count."""
    before = set_count(n)
    try:
        yield n
    finally:
        set_count(before)
