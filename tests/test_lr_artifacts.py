"""The committed results of ``reproduce lr-src`` still hold in today's cell and library.

- the predictor reproduces its stored held-out accuracy and precision on the stored tests;
- a few stored grasp tests give the same label again (the cell's physics has not drifted);
- the committed SRC, rerun from stored final-evaluation starts, grasps as often as it did.
"""

import numpy as np
import pytest
import torch

from course_lib.core import q_mlp, saved_policies
from course_lib.lr import results as lr_results
from course_lib.lr import short_range, success
from course_lib.lr.env import action_to_direction

torch.set_num_threads(1)


def test_artifacts_are_committed():
    for path in (
        lr_results.SRC_RESULTS,
        lr_results.GRASP_TESTS,
        short_range.POLICY_PATH,
        short_range.PREDICTOR_PATH,
    ):
        assert path.exists(), f"{path.name} missing: run `python -m course_lib reproduce lr-src`"


@pytest.fixture(scope="module")
def results():
    return lr_results.load_src()


def test_predictor_reproduces_its_stored_heldout_figures(results):
    predictor = success.load_predictor(short_range.PREDICTOR_PATH)
    train, held, meta = success.load_grasp_tests(lr_results.GRASP_TESTS)
    figures = results["figures"]
    assert (
        len(train)
        == figures["predictor_samples"]
        == predictor.config.samples + predictor.config.checks
    )
    sigma = predictor(held.points)
    assert success.accuracy(sigma, held.success) == pytest.approx(
        figures["predictor_heldout_accuracy"], abs=1e-4
    )
    precision, _ = success.precision_recall(sigma, held.success, predictor.config.threshold)
    assert precision == pytest.approx(figures["predictor_precision_at_threshold"], abs=1e-4)
    assert meta["seed"] == predictor.metadata["seed"] == results["metadata"]["seed"]


def test_stored_grasp_tests_give_the_same_labels(hand_cell):
    train, _, _ = success.load_grasp_tests(lr_results.GRASP_TESTS)
    picks = np.r_[np.flatnonzero(train.success)[:3], np.flatnonzero(~train.success)[:3]]
    for i in picks:
        obs = hand_cell.reset(tool_xyz=train.tool[i], bowl_xy=train.bowl[i])
        np.testing.assert_allclose(obs.hand, train.points[i], atol=1e-6)
        assert hand_cell.grasp_test().success == train.success[i]


def test_committed_src_still_grasps_from_stored_starts(hand_cell, results):
    controller = short_range.load_src()
    assert controller.q.metadata["src_success_rate"] == results["figures"]["src_success_rate"]
    assert controller.q.metadata["policy"] == results["figures"]["src_policy"]
    if results["figures"]["src_policy"].startswith("mean"):
        assert isinstance(controller.q, q_mlp.MeanQ)
    stored = results["final"][::15][:7]  # one start per bowl position
    rerun = [short_range.run_src(hand_cell, controller, r["start"], r["bowl"]) for r in stored]
    before = sum(r["outcome"] == "grasped" for r in stored)
    after = sum(r.success for r in rerun)
    assert after >= before - 1, ([r["outcome"] for r in stored], [r.outcome for r in rerun])


def test_policy_actions_are_the_environment_s_directions():
    q = saved_policies.load_policy(short_range.POLICY_PATH)
    for i in range(27):
        np.testing.assert_array_equal(q.actions[i], action_to_direction(i))
