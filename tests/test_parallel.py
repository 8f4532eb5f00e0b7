"""course_lib.parallel and the parallel grasp tests: the same results as the serial loop."""

import numpy as np
import pytest

from course_lib import parallel
from course_lib.cells.jaco import grasp_map


def _square(v: int) -> int:
    return v * v


_OFFSET = 0


def _set_offset(offset: int) -> None:
    global _OFFSET
    _OFFSET = offset


def _plus_offset(v: int) -> int:
    return v + _OFFSET


def test_map_ordered_keeps_the_input_order_and_runs_the_initializer_in_each_worker():
    items = list(range(23))
    assert parallel.map_ordered(_square, items, workers=2, chunksize=3) == [v * v for v in items]
    got = parallel.map_ordered(_plus_offset, items, 2, _set_offset, (100,))
    assert got == [v + 100 for v in items]


def test_map_ordered_and_default_workers_reject_bad_counts(monkeypatch):
    with pytest.raises(ValueError, match="workers"):
        parallel.map_ordered(_square, [1], workers=0)
    with pytest.raises(ValueError, match="chunksize"):
        parallel.map_ordered(_square, [1], workers=1, chunksize=0)
    monkeypatch.setenv(parallel.ENV, "two")
    with pytest.raises(ValueError, match=parallel.ENV):
        parallel.default_workers()
    monkeypatch.setenv(parallel.ENV, "3")
    assert parallel.default_workers() == 3


def test_parallel_grasp_map_equals_the_serial_one(hand_cell):
    """Six grasp tests across a zone and the bowl's centre: two worker processes return the
    serial map bit for bit (outcomes, lifts, hand-camera points), in grid order."""
    x, y = [-0.065, 0.0, 0.065], [0.0, 0.01]
    serial = grasp_map(hand_cell, x, y, workers=1)
    spread = grasp_map(hand_cell, x, y, workers=2)
    assert serial.success.any() and not serial.success.all()  # both outcomes occur
    assert len(np.unique(serial.lift)) == serial.lift.size  # a reordering would show
    np.testing.assert_array_equal(spread.success, serial.success)
    np.testing.assert_array_equal(spread.lift, serial.lift)
    np.testing.assert_array_equal(spread.hand, serial.hand)
