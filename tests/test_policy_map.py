"""Pictures of the SRC's policy: the grid's greedy actions and values, the measured image
Jacobian, the arrows' directions and the kept-policy bars, on fakes with known answers."""

from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np
import pytest

from course_lib.lr import policy_map as pm
from course_lib.lr.env import action_to_direction

GOAL = np.array([0.5, -0.2])  # off-centre and asymmetric: a transposed grid fails
ACTIONS = np.array([action_to_direction(i) for i in range(27)], float)


class TowardsGoal:
    """Q(s, b) = distance to GOAL after a move of 0.1·(a_x, a_y), plus 0.01·|a_z + 1|."""

    actions = ACTIONS

    def all_actions(self, states):
        s = np.asarray(states, float)
        moved = s[:, None, :2] + 0.1 * ACTIONS[None, :, :2]
        return np.linalg.norm(moved - GOAL, axis=-1) + 0.01 * np.abs(ACTIONS[None, :, 2] + 1)


def test_the_grid_holds_greedy_actions_and_values_row_by_image_y():
    m = pm.policy_map(TowardsGoal(), 1.7, 0.1, n=9)
    ix, iy = np.meshgrid(m.axis, m.axis)
    far = np.abs(ix - GOAL[0]) > 0.15
    np.testing.assert_array_equal(m.directions[..., 0][far], np.sign(GOAL[0] - ix[far]))
    far = np.abs(iy - GOAL[1]) > 0.15
    np.testing.assert_array_equal(m.directions[..., 1][far], np.sign(GOAL[1] - iy[far]))
    assert np.all(m.directions[..., 2] == -1)
    values = TowardsGoal().all_actions(
        np.column_stack([ix.ravel(), iy.ravel(), np.full((81, 2), (1.7, 0.1)), np.zeros((81, 2))])
    )
    np.testing.assert_allclose(m.value.ravel(), values.min(axis=1))
    np.testing.assert_array_equal(ACTIONS[m.greedy], m.directions)


class FakeCell:
    """The hand image moves by J·(a_x, a_y) per control period from (0.1, −0.2)."""

    J = np.array([[0.05, 0.01], [0.0, -0.02]])

    def reset(self, tool_xyz, bowl_xy):
        self.hand = np.array([0.1, -0.2])
        return SimpleNamespace(hand=self.hand.copy(), theta0=1.75)

    def step(self, action):
        return SimpleNamespace(hand=self.hand + self.J @ np.asarray(action, float)[:2])


def test_image_motion_is_the_cells_jacobian_and_the_arrows_follow_it():
    theta0, jac = pm.image_motion(FakeCell(), (0.0, 0.0), 0.1)
    assert theta0 == 1.75
    np.testing.assert_allclose(jac, FakeCell.J, atol=1e-12)
    m = pm.policy_map(TowardsGoal(), theta0, 0.1, n=5)
    fig = pm.plot_policy_maps([m], [jac], lambda p: np.zeros(len(p)))
    quiver = next(c for c in fig.axes[0].collections if hasattr(c, "U"))
    expected = m.directions[..., :2].reshape(-1, 2) @ jac.T
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(np.column_stack([quiver.U, quiver.V]), expected, atol=1e-12)
    plt.close(fig)


def test_kept_policy_bars_show_each_member_and_the_mean():
    fig = pm.plot_kept_policies([3, 8, 5], 7, 8, highlight=1)
    heights = [p.get_height() for p in fig.axes[0].patches]
    plt.close(fig)
    assert heights == [3, 8, 5, 7]


def test_bad_input():
    with pytest.raises(ValueError, match="n must be"):
        pm.policy_map(TowardsGoal(), 1.7, 0.1, n=1)
    with pytest.raises(ValueError, match="finite"):
        pm.policy_map(TowardsGoal(), np.nan, 0.1)
    with pytest.raises(ValueError, match="one Jacobian per map"):
        pm.plot_policy_maps([], [], None)
    with pytest.raises(ValueError, match="tested"):
        pm.plot_kept_policies([3, 9], 7, 8)
    with pytest.raises(ValueError, match="successes"):
        pm.plot_kept_policies([], 7, 8)
