"""The long-range controller (LR §VII) on a geometric stand-in cell: collection, fit, moves."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from jaco_fake import FakeCell

from course_lib.lr import long_range
from course_lib.lr.long_range import LRCConfig

SMALL = LRCConfig(n_pairs=300, rows=8)


@pytest.fixture(scope="module")
def trained():
    pairs = long_range.collect_pairs(FakeCell(), SMALL)
    train, held = pairs.split(0.25, np.random.default_rng(0))
    return long_range.train_lrc(train, SMALL), train, held


@pytest.mark.parametrize(
    "field, value",
    [
        ("n_pairs", 3),
        ("hidden", ()),
        ("epochs", 0),
        ("height", 0.3),
        ("area", (0.35, -0.2)),
        ("rows", 1),
        ("hold_offset", (np.nan, 0.0)),
        ("settle_tolerance", 0.0),
        ("max_move_time", -1.0),
    ],
)
def test_config_rejects_invalid_fields(field, value):
    with pytest.raises(ValueError, match=field):
        LRCConfig(**{field: value})


def test_paper_defaults():
    c = LRCConfig()
    assert (c.n_pairs, c.hidden, c.epochs, c.height) == (758, (20, 20), 300, 0.10)


def test_sweep_path_is_an_even_lawn_mower_over_the_area():
    cfg = LRCConfig()
    path = long_range.sweep_path(cfg)
    assert path.shape == (758, 2)
    np.testing.assert_allclose(path[0], [-0.15, -0.10])
    assert np.all(np.abs(path[:, 0]) <= 0.15 + 1e-12) and np.all(np.abs(path[:, 1]) <= 0.10 + 1e-12)
    hops = np.linalg.norm(np.diff(path, axis=0), axis=1)
    length = cfg.rows * 0.30 + 0.20  # rows along x plus the steps across y
    assert np.isclose(hops.max(), length / 757) and np.isclose(np.median(hops), hops.max())
    assert np.all(hops > 0.5 * hops.max())  # even spacing along the path; corners cut a little
    assert len(np.unique(np.round(path[:, 1], 6))) >= cfg.rows  # every row visited


def test_collection_records_visible_pairs_and_counts_misses():
    cell = FakeCell()
    pairs = long_range.collect_pairs(cell, SMALL, n=50)
    assert len(pairs) == 50 and pairs.missed == 0
    assert np.all(np.abs(pairs.table) <= 1.0)
    cell.table_blind = True
    # reset() inside collect_pairs keeps the blindness: nothing is recorded, all are misses
    blind = long_range.collect_pairs(cell, SMALL, n=20)
    assert len(blind) == 0 and blind.missed == 20


def test_lrc_predicts_held_out_pairs(trained):
    model, train, held = trained
    assert model.history[-1] < 0.05 * model.history[0]  # Rprop converged
    err = long_range.prediction_error(model, held)
    assert np.median(err) < 0.005 and err.max() < 0.02, err  # metres
    # an untrained network of the same shape is far worse: the check can fail
    untrained = long_range.train_lrc(train, dataclasses.replace(SMALL, epochs=1))
    assert np.median(long_range.prediction_error(untrained, held)) > 5 * np.median(err)


def test_save_and_load_round_trip(trained, tmp_path):
    model, _, held = trained
    path = tmp_path / "lrc.npz"
    model.save(path, seed=0)
    again = long_range.LongRangeController.load(path)
    np.testing.assert_array_equal(again.predict(held.table), model.predict(held.table))
    assert again.config == model.config and again.metadata["seed"] == 0


def test_arrays_round_trip_for_the_workbook(trained):
    model, _, held = trained
    again = long_range.LongRangeController.from_arrays(model.arrays(chapter="07"))
    np.testing.assert_array_equal(again.predict(held.table), model.predict(held.table))
    assert again.metadata["chapter"] == "07"
    broken = {k: v for k, v in model.arrays().items() if k != "p0"}
    with pytest.raises(Exception, match="p0"):
        long_range.LongRangeController.from_arrays(broken)


def test_a_numpy_rprop_step_trains_the_lrc_as_torch_does(trained):
    from course_lib.course.checks import ch05

    model, train, held = trained
    ours = long_range.train_lrc(train, SMALL, step=ch05.reference_rprop_step)
    np.testing.assert_allclose(ours.history, model.history, rtol=1e-4)
    err = long_range.prediction_error(ours, held)
    assert np.median(err) < 0.005, err
    with pytest.raises(ValueError, match="step"):
        long_range.train_lrc(train, SMALL, step=lambda *a: (a[0],))


def test_carry_pairs_is_collect_pairs_after_its_reset():
    a = long_range.collect_pairs(FakeCell(), SMALL, n=40)
    cell = FakeCell()
    path = long_range.sweep_path(SMALL, 40)
    cell.reset(tool_xyz=(*path[0], SMALL.height), bowl_xy=path[0])
    b = long_range.carry_pairs(cell, path, SMALL.height, np.asarray(SMALL.area) / 2)
    np.testing.assert_array_equal(a.table, b.table)
    np.testing.assert_array_equal(a.tool, b.tool)


def test_predict_rejects_bad_points(trained):
    model = trained[0]
    with pytest.raises(ValueError, match="non-finite"):
        model.predict(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        model.predict(np.zeros(3))


@given(st.lists(st.floats(-1, 1), min_size=2, max_size=2))
def test_hand_distance_is_the_max_norm(p):
    assert long_range.hand_distance(np.array(p)) == max(abs(p[0]), abs(p[1]))


def test_hand_distance_of_invisible_object_is_infinite():
    assert long_range.hand_distance(None) == float("inf")


def test_lrc_moves_bring_the_object_into_the_activation_area(trained):
    model = trained[0]
    rng = np.random.default_rng(1)
    n = 20
    bowls = np.column_stack([rng.uniform(-0.15, 0.15, n), rng.uniform(-0.06, 0.06, n)])
    starts = np.column_stack(
        [rng.uniform(-0.17, 0.17, n), rng.uniform(-0.1, 0.1, n), rng.uniform(0.05, 0.2, n)]
    )
    results = long_range.evaluate_lrc(FakeCell(), model, bowls, starts)
    assert all(r.settled for r in results)
    assert max(r.hand_distance for r in results) < 0.9


def test_table_fault_holds_the_arm_still(trained):
    model = trained[0]
    cell = FakeCell()
    cell.reset(tool_xyz=(0.1, 0.05, 0.15), bowl_xy=(-0.1, 0.0))
    cell.table_blind = True
    result = long_range.run_lrc_move(cell, model)
    assert not result.settled and result.table_faults == len(result.trace) > 0
    np.testing.assert_allclose(cell.tool_position, [0.1, 0.05, 0.15])


def test_affine_fit_recovers_an_affine_map():
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, (50, 2))
    A, b = np.array([[0.1, 0.02], [-0.03, 0.08]]), np.array([0.01, -0.02])
    A_fit, b_fit = long_range.affine_fit(x, x @ A.T + b)
    np.testing.assert_allclose(A_fit, A, atol=1e-12)
    np.testing.assert_allclose(b_fit, b, atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        long_range.affine_fit(x, x[:, :1])


def test_worst_direction_against_an_explicit_svd():
    # a camera that resolves x at 8 units/m and y only at 2 units/m
    d, ratio = long_range.worst_direction(np.diag([8.0, 2.0]))
    np.testing.assert_allclose(d, [0.0, 1.0])
    assert ratio == pytest.approx(0.25)
    R = np.array([[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]])
    d, ratio = long_range.worst_direction(R @ np.diag([8.0, 2.0]) @ R.T)
    np.testing.assert_allclose(abs(d @ R[:, 1]), 1.0)
    assert ratio == pytest.approx(0.25)


def test_fake_table_camera_resolves_depth_worst():
    pairs = long_range.collect_pairs(FakeCell(), SMALL, n=100)
    d, ratio = long_range.worst_direction(long_range.image_jacobian(pairs))
    assert abs(d[1]) > 0.9 and ratio < 0.9  # the fake camera looks along +y


def test_activation_extent_matches_the_fake_cameras_closed_form():
    # fake hand camera at z = 0.1: ι = (offset − (0.02, 0.01)) / 0.1; |ι| ≤ 0.9 ⟺ offset − c ∈ ±0.09
    ext = long_range.activation_extent(FakeCell(), height=0.10, reach=(0.15, 0.10), tol=1e-4)
    assert ext["+x"] == pytest.approx(0.11, abs=1e-3) and ext["-x"] == pytest.approx(0.07, abs=1e-3)
    assert ext["+y"] == pytest.approx(0.10, abs=1e-3) and ext["-y"] == pytest.approx(0.08, abs=1e-3)


def _students_rprop_step(params, grad, prev_grad, step, etas, step_sizes):
    same = grad * prev_grad
    step = np.where(same > 0, np.minimum(step * etas[1], step_sizes[1]), step)
    step = np.where(same < 0, np.maximum(step * etas[0], step_sizes[0]), step)
    grad = np.where(same < 0, 0.0, grad)
    return params - step * np.sign(grad), grad, step


def test_a_kept_rprop_step_trains_the_lrc_and_the_lrc_is_kept(trained, tmp_path, monkeypatch):
    from course_lib.course import workbook

    monkeypatch.setenv(workbook.WORK_ENV, str(tmp_path))
    model, train, held = trained
    workbook.save_function("rprop_step", _students_rprop_step, chapter="05")
    step = workbook.load_function("rprop_step", fallback=None)
    assert step is not _students_rprop_step  # the kept source, run afresh
    ours = long_range.train_lrc(train, SMALL, step=step)
    np.testing.assert_allclose(ours.history, model.history, rtol=1e-4)
    workbook.save_arrays("lrc", chapter="07", **ours.arrays())
    again = long_range.LongRangeController.from_arrays(workbook.load_arrays("lrc"))
    np.testing.assert_array_equal(again.predict(held.table), ours.predict(held.table))
