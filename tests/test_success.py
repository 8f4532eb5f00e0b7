"""The grasp-success predictor and its cost (course_lib.lr.success, LR §VI-A,B)."""

import dataclasses

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from course_lib.lr import success

torch.set_num_threads(1)


def two_zones(points: np.ndarray) -> np.ndarray:
    """Synthetic ground truth shaped like LR Fig. 3: two off-centre rim zones."""
    x, y = points[:, 0], points[:, 1]
    left = ((x + 0.55) / 0.18) ** 2 + ((y + 0.2) / 0.3) ** 2 <= 1
    right = ((x - 0.5) / 0.18) ** 2 + ((y + 0.4) / 0.3) ** 2 <= 1
    return left | right


@pytest.fixture(scope="module")
def trained():
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, (189, 2))
    pred = success.SuccessPredictor()
    history = pred.fit(points, two_zones(points))
    return pred, history


def test_predictor_learns_two_zones_from_189_labels_over_seeds():
    """A claim over seeds 0–4, each a fresh draw of 189 labels and initial weights. Measured
    (default and SSE4_2 kernels alike): accuracy 0.925–0.975 (median 0.954), precision at 0.95
    0.55–0.84 (median 0.69), recall 0.61–0.88 (median 0.68); seed 4 misses the zone centre."""
    figures = []
    for seed in range(5):
        points = np.random.default_rng(seed).uniform(-1, 1, (189, 2))
        pred = success.SuccessPredictor()
        history = pred.fit(points, two_zones(points))
        assert len(history) == 1000 and history[-1] < 0.25 * history[0]
        test = np.random.default_rng(100 + seed).uniform(-1, 1, (2000, 2))
        sigma, truth = pred(test), two_zones(test)
        precision, recall = success.precision_recall(sigma, truth, 0.95)
        centre_apart = pred((-0.55, -0.2)) > 0.5 > pred((0.0, 0.0))  # a zone's centre vs image's
        figures.append((success.accuracy(sigma, truth), precision, recall, centre_apart))
    accuracy, precision, recall, apart = np.array(figures, dtype=float).T
    assert np.median(accuracy) > 0.93 and accuracy.min() > 0.9, accuracy
    # 16 positives among 189 and 1000 epochs: σ saturates and its zones overreach a little
    assert np.median(precision) > 0.6 and np.median(recall) > 0.6, (precision, recall)
    assert apart.sum() >= 4, apart


def synthetic_tests(rng: np.random.Generator):
    """``collect(n, accept)`` for :func:`success.fit_checked` on :func:`two_zones`: uniform
    points (the first 189 are the draws of the test above), labelled by the zones."""

    def collect(n, accept):
        points = []
        while len(points) < n:
            p = rng.uniform(-1, 1, 2)
            if accept is None or accept(p):
                points.append(p)
        points, zeros = np.array(points), np.zeros((n, 3))
        return success.GraspTests(points, two_zones(points), zeros, zeros[:, :2], zeros[:, 0])

    return collect


@pytest.mark.slow
def test_checking_where_sigma_claims_success_makes_sigma_precise_over_seeds():
    """189 uniform labels, then 150 where the first σ ≥ 0.5, refit (seeds 0–4). Measured
    (default kernel): precision at 0.95 0.96–0.99 (189 uniform labels alone: 0.55–0.84, the
    test above), recall 0.76–0.89."""
    figures = []
    for seed in range(5):
        config = success.SuccessConfig(checks=150)
        pred, tests, history = success.fit_checked(
            config, synthetic_tests(np.random.default_rng(seed))
        )
        assert len(tests) == 339 and len(history) == 1000
        test = np.random.default_rng(100 + seed).uniform(-1, 1, (2000, 2))
        figures.append(success.precision_recall(pred(test), two_zones(test), 0.95))
    precision, recall = np.array(figures).T
    assert precision.min() > 0.9 and np.median(precision) > 0.95, precision
    assert np.median(recall) > 0.65, recall


def test_a_higher_threshold_is_more_cautious(trained):
    """Raising θ can only shrink the set of states predicted to succeed (LR §IV-B's caution)."""
    pred, _ = trained
    test = np.random.default_rng(2).uniform(-1, 1, (2000, 2))
    sigma = pred(test)
    counts = [np.sum(sigma >= t) for t in (0.5, 0.8, 0.95, 0.99)]
    assert counts == sorted(counts, reverse=True)


@given(st.floats(0, 1), st.floats(0.01, 0.99))
def test_cost_is_zero_exactly_at_or_above_the_threshold(sigma, theta):
    c = success.cost(sigma, theta, 0.01)
    assert c == (0.0 if sigma >= theta else 0.01)


def test_precision_and_recall_by_hand():
    sigma = np.array([0.99, 0.97, 0.96, 0.5, 0.2, 0.99])
    real = np.array([True, True, False, True, False, True])
    precision, recall = success.precision_recall(sigma, real, 0.95)
    assert precision == pytest.approx(3 / 4) and recall == pytest.approx(3 / 4)
    p_none, _ = success.precision_recall(sigma, real, 0.999)
    assert np.isnan(p_none)
    assert success.accuracy(sigma, real) == pytest.approx(5 / 6)


def test_save_and_load_round_trip(tmp_path, trained):
    pred, _ = trained
    path = pred.save(tmp_path / "p.npz", {"seed": 0})
    loaded = success.load_predictor(path)
    pts = np.random.default_rng(3).uniform(-1, 1, (50, 2))
    np.testing.assert_array_equal(loaded(pts), pred(pts))
    assert loaded.metadata["seed"] == 0 and loaded.config == pred.config


def test_an_ensemble_is_the_mean_of_its_nets_and_round_trips(tmp_path):
    """σ of k nets = the mean of k single nets seeded seed … seed + k − 1, trained alike."""
    rng = np.random.default_rng(4)
    points = rng.uniform(-1, 1, (120, 2))
    labels = two_zones(points)
    config = success.SuccessConfig(epochs=200, ensemble=3, seed=5)
    ensemble = success.SuccessPredictor(config)
    ensemble.fit(points, labels)
    singles = []
    for i in range(3):
        single = success.SuccessPredictor(dataclasses.replace(config, ensemble=1, seed=5 + i))
        single.fit(points, labels)
        singles.append(single)
    test = rng.uniform(-1, 1, (300, 2))
    np.testing.assert_allclose(ensemble(test), np.mean([s(test) for s in singles], axis=0))
    assert not np.allclose(singles[0](test), singles[1](test))  # the nets do differ
    loaded = success.load_predictor(ensemble.save(tmp_path / "e.npz"))
    np.testing.assert_array_equal(loaded(test), ensemble(test))
    assert loaded.config.ensemble == 3


@pytest.mark.parametrize(
    "field, value",
    [
        ("hidden", 0),
        ("epochs", 0),
        ("threshold", 1.0),
        ("step_cost", 0.0),
        ("ensemble", 0),
        ("checks", -1),
        ("check_level", 1.0),
    ],
)
def test_config_rejects_invalid_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(success.SuccessConfig(), **{field: value})


def test_bad_points_and_labels_raise():
    pred = success.SuccessPredictor()
    with pytest.raises(ValueError, match="points"):
        pred(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        pred((np.nan, 0.0))
    with pytest.raises(ValueError, match="success"):
        pred.fit(np.zeros((3, 2)), [0, 1, 2])


def test_grasp_tests_keep_only_the_poses_accept_takes(hand_cell):
    """``accept`` filters poses by their hand point before the (slow) grasp test is made."""
    rng = np.random.default_rng(0)
    right = success.collect_grasp_tests(hand_cell, 3, rng, accept=lambda p: p[0] > 0.3)
    assert len(right) == 3 and np.all(right.points[:, 0] > 0.3), right.points
    with pytest.raises(ValueError, match="accept"):
        success.collect_grasp_tests(hand_cell, 1, rng, accept=0.5)
