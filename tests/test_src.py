"""The short-range controller's glue (course_lib.lr.short_range) on the Jaco cell, with stand-in
parts."""

import numpy as np
import pytest
import torch

from course_lib.core import q_mlp
from course_lib.lr import short_range, success

torch.set_num_threads(1)


class ZonePredictor(success.SuccessPredictor):
    """σ = 1 inside a small disc of the hand image, else 0 (a stand-in for the learned σ)."""

    def __init__(self, centre=(-0.55, -0.2), radius=0.12):
        super().__init__()
        self.centre, self.radius = np.asarray(centre), radius

    def __call__(self, points):
        p = np.atleast_2d(np.asarray(points, float))
        s = (np.linalg.norm(p - self.centre, axis=1) <= self.radius).astype(float)
        return float(s[0]) if np.ndim(points) == 1 else s


def test_state_bounds_contain_the_states_met_over_the_area(hand_cell):
    low, high = short_range.state_bounds(hand_cell)
    rng = np.random.default_rng(0)
    for tool in short_range.start_poses(hand_cell, (0.0, 0.0), 5, rng):
        obs = hand_cell.reset(tool_xyz=tool, bowl_xy=(0.0, 0.0))
        for a in ([1, 0, 0], [0, -1, 1], [-1, 1, -1]):
            obs = hand_cell.step(a)
            if obs.hand is not None:
                s = obs.src_state()
                assert np.all(s >= low) and np.all(s <= high), (s, low, high)


def test_run_src_stops_safely_and_grasps_where_sigma_fires(hand_cell):
    q = q_mlp.QFunction(q_mlp.directions_3d(), *short_range.state_bounds(hand_cell))
    stay = short_range.ShortRangeController(q, ZonePredictor(radius=0.0))
    q.load_weights({k: v * 0 for k, v in q.weights().items()})  # Q ≡ 0.5: ties → action 0
    timeout = short_range.run_src(hand_cell, stay, (-0.07, 0.0, 0.10), (0.0, 0.0), max_steps=3)
    assert timeout.outcome in ("timeout", "lost") and timeout.steps <= 3
    assert timeout.hand.shape[1] == 2 and timeout.tool.shape[1] == 3
    # σ fires at the start: the controller closes the fingers at once, and physics decides
    obs = hand_cell.reset(tool_xyz=(-0.075, 0.0, 0.10), bowl_xy=(0.0, 0.0))
    grasp_now = short_range.ShortRangeController(q, ZonePredictor(obs.hand, 0.05))
    run = short_range.run_src(hand_cell, grasp_now, (-0.075, 0.0, 0.10), (0.0, 0.0))
    assert run.steps == 0 and run.outcome in ("grasped", "dropped")
    assert run.success == (run.outcome == "grasped")


def test_controller_refuses_a_missing_bowl(hand_cell):
    q = q_mlp.QFunction(q_mlp.directions_3d(), *short_range.state_bounds(hand_cell))
    controller = short_range.ShortRangeController(q, ZonePredictor())
    obs = hand_cell.reset(tool_xyz=(0.0, 0.0, 0.10), bowl_xy=(0.0, 0.0))
    obs.hand = None
    assert controller.should_grasp(obs) is False
    with pytest.raises(ValueError, match="not visible"):
        controller(obs)


def test_sigma_counts_only_at_the_heights_it_was_tested_at(hand_cell):
    q = q_mlp.QFunction(q_mlp.directions_3d(), *short_range.state_bounds(hand_cell))
    obs = hand_cell.reset(tool_xyz=(-0.075, 0.0, 0.10), bowl_xy=(0.0, 0.0))
    sigma = ZonePredictor(obs.hand, 0.05)
    controller = short_range.ShortRangeController(q, sigma)
    assert controller.should_grasp(obs) is True
    sigma.heights = (0.08, 0.12)
    assert controller.should_grasp(obs) is True
    sigma.heights = (0.12, 0.16)
    assert controller.should_grasp(obs) is False
    with pytest.raises(ValueError, match="heights"):
        sigma.heights = (0.16, 0.12)


def test_the_controller_moves_within_the_predictor_s_heights(hand_cell):
    """A Q-function whose greedy action climbs: at the top of σ's heights the controller keeps
    a_x, a_y and drops a_z, as the training environment does (``env.hold_height``)."""
    q = q_mlp.QFunction(q_mlp.directions_3d(), *short_range.state_bounds(hand_cell))
    values = np.ones(27)
    values[9 * 2 + 3 * 1 + 2] = 0.0  # action (1, 0, 1) is the greedy one everywhere
    q.all_actions = lambda states: np.tile(values, (len(np.atleast_2d(states)), 1))
    sigma = ZonePredictor(radius=0.0)
    controller = short_range.ShortRangeController(q, sigma)
    obs = hand_cell.reset(tool_xyz=(0.0, 0.0, 0.118), bowl_xy=(0.0, 0.0))
    assert controller(obs).tolist() == [1, 0, 1]  # no heights: climbs
    sigma.heights = (0.08, 0.12)
    assert controller(obs).tolist() == [1, 0, 0]
    obs = hand_cell.reset(tool_xyz=(0.0, 0.0, 0.10), bowl_xy=(0.0, 0.0))
    assert controller(obs).tolist() == [1, 0, 1]
    with pytest.raises(ValueError, match="step"):
        short_range.ShortRangeController(q, sigma, step=0.0)
