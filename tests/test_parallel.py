"""course_lib.core.parallel and the parallel grasp tests: the same results as the serial loop."""

import numpy as np
import pytest
import torch

from course_lib.core import parallel
from course_lib.lr.grasp_map import grasp_map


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


def test_workers_share_the_threads_instead_of_each_taking_them_all():
    assert [parallel.thread_share(t, 2) for t in (1, 2, 3, 4)] == [1, 1, 1, 2]
    assert parallel.thread_share(2, 1) == 2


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


def test_parallel_src_evaluation_equals_the_serial_one(hand_cell):
    """The committed SRC from three starts: src_protocol.evaluate on two workers of one torch
    thread returns short_range.evaluate's runs at two threads (outcomes, steps, hand and tool
    paths, lifts) in start order."""
    from course_lib.core import paths, saved_policies
    from course_lib.lr import short_range, src_protocol, success

    q = saved_policies.load_policy(paths.DATA / "lr_src_policy.npz")
    predictor = success.load_predictor(paths.DATA / "lr_predictor.npz")
    assert predictor.heights == src_protocol.SRCProtocol().heights  # stored with σ
    controller = short_range.ShortRangeController(q, predictor)
    starts = [
        ((-0.03, 0.02, 0.1), (0.0, 0.0)),
        ((0.06, -0.04, 0.1), (0.05, 0.0)),
        ((-0.01, 0.05, 0.1), (-0.05, 0.0)),
    ]
    threads = torch.get_num_threads()
    torch.set_num_threads(2)  # the serial runs at 2 threads, each worker at its share, 1
    try:
        serial = short_range.evaluate(hand_cell, controller, starts)
        spread = src_protocol.evaluate(hand_cell, controller, starts, "test", workers=2)
    finally:
        torch.set_num_threads(threads)
    assert len({len(r.tool) for r in serial.runs}) > 1  # different paths: a reordering would show
    assert len(spread.runs) == len(serial.runs)
    for a, b in zip(serial.runs, spread.runs, strict=True):
        assert (a.outcome, a.steps) == (b.outcome, b.steps)
        np.testing.assert_array_equal(a.hand, b.hand)
        np.testing.assert_array_equal(a.tool, b.tool)
        assert a.lift == b.lift or (np.isnan(a.lift) and np.isnan(b.lift))
    np.testing.assert_array_equal(np.array(spread.starts), np.array(serial.starts, float))
