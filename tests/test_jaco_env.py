"""The short-range grasping task as a Gymnasium environment (LR §VI-A, §VI-C)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import course_lib  # noqa: F401  (registers course_lib/JacoGrasp-v0)
from course_lib.lr.cell import Observation
from course_lib.lr.env import (
    STAY,
    JacoGraspEnv,
    PredictorCost,
    action_to_direction,
    direction_to_action,
    hold_height,
)


@pytest.fixture(scope="module")
def env():
    e = JacoGraspEnv()
    yield e
    e.close()


def test_gymnasium_env_checker_passes():
    e = gym.make("course_lib/JacoGrasp-v0", render_mode="rgb_array")
    check_env(e.unwrapped)
    e.close()


def test_action_index_direction_mapping_is_a_bijection():
    directions = [tuple(action_to_direction(i)) for i in range(27)]
    assert len(set(directions)) == 27
    assert all(set(d) <= {-1, 0, 1} for d in directions)
    assert all(direction_to_action(d) == i for i, d in enumerate(directions))
    assert tuple(action_to_direction(STAY)) == (0, 0, 0)
    assert tuple(action_to_direction(9 * 2 + 3 * 1 + 1)) == (1, 0, 0)
    for bad in (-1, 27, 1.0, True):
        with pytest.raises(ValueError, match="action"):
            action_to_direction(bad)


def test_step_before_reset_and_bad_actions_raise(env):
    fresh = JacoGraspEnv()
    with pytest.raises(gym.error.ResetNeeded):
        fresh.step(STAY)
    fresh.close()
    env.reset(seed=0)
    for bad in (27, -1, 2.5, "x", (1, 0, 0)):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)


def test_start_poses_follow_lr_vi_c(env):
    """Tool uniform over 35 × 20 cm at 10 cm; bowl at one of three positions 15 cm apart."""
    tools, bowls = [], []
    for seed in range(12):
        state, info = env.reset(seed=seed)
        assert env.observation_space.contains(state)
        assert np.all(np.abs(state[:2]) <= 0.9)  # the SRC's activation area (LR §IV-A)
        tools.append(info["tool"])
        bowls.append(round(float(info["bowl"][0]), 3))
    tools = np.array(tools)
    np.testing.assert_allclose(tools[:, 2], 0.10, atol=1e-3)
    assert np.all(np.abs(tools[:, 0]) <= 0.175 + 1e-3) and np.all(np.abs(tools[:, 1]) <= 0.1 + 1e-3)
    assert set(bowls) <= {-0.15, 0.0, 0.15} and len(set(bowls)) >= 2
    a, _ = env.reset(seed=3)
    b, _ = env.reset(seed=3)
    np.testing.assert_array_equal(a, b)


def test_state_is_lr_vi_a(env):
    state, info = env.reset(seed=5)
    obs = env.cell.observe()
    np.testing.assert_allclose(state[:2], obs.hand, atol=1e-6)
    assert state[2] == pytest.approx(env.cell.theta0, abs=1e-6)
    assert state[3] == pytest.approx(env.cell.tool_position[2], abs=1e-6)
    state, *_ = env.step(direction_to_action((1, -1, 0)))
    np.testing.assert_allclose(state[4:], (0.05, -0.05), atol=0.01)


def test_goal_terminates_with_zero_cost():
    e = JacoGraspEnv(cost=PredictorCost(success=lambda point: 1.0))
    e.reset(seed=0)
    _, reward, terminated, truncated, info = e.step(STAY)
    assert (reward, terminated, truncated, info["outcome"]) == (0.0, True, False, "goal")
    with pytest.raises(gym.error.ResetNeeded):
        e.step(STAY)  # the episode is over
    e.close()


def test_a_height_range_gates_the_predictor_s_goal():
    """With ``heights`` σ ≥ θ is a goal only while τ_z lies within the range (ours)."""
    cost = PredictorCost(success=lambda point: 1.0, heights=(0.08, 0.12))
    for z, goal in [(0.10, True), (0.08, True), (0.12, True), (0.079, False), (0.15, False)]:
        obs = Observation(np.zeros(2), None, 0.0, np.array([0.0, 0.0, z]), np.zeros(2))
        assert cost(obs) == ((0.0, True) if goal else (0.01, False)), z
    for bad in [(0.12, 0.08), (0.0, 0.1), (0.1,)]:
        with pytest.raises(ValueError, match="heights"):
            PredictorCost(heights=bad)


@pytest.mark.parametrize(
    "z, a_z, kept",
    [
        (0.10, 1, 1),  # inside: moves
        (0.1149, 1, 0),  # would land at 0.1199, within half a step of the top
        (0.112, 1, 1),  # lands at 0.117 ≤ 0.1175
        (0.113, 1, 0),  # would land at 0.118, within half a step of the top
        (0.088, -1, -1),  # lands at 0.083 ≥ 0.0825
        (0.087, -1, 0),
        (0.113, -1, -1),  # moving away from the edge it is near: kept
        (0.20, 1, 0),  # above the range: no further up
        (0.20, -1, -1),  # … but back down
        (0.05, -1, 0),
        (0.05, 1, 1),
        (0.113, 0, 0),
    ],
)
def test_hold_height_keeps_the_tool_within_the_predictor_s_heights(z, a_z, kept):
    out = hold_height(np.array([1, -1, a_z]), z, (0.08, 0.12), 0.005)
    assert out.tolist() == [1, -1, kept]
    assert hold_height(np.array([1, -1, a_z]), z, None, 0.005).tolist() == [1, -1, a_z]


def test_the_env_holds_the_tool_within_the_cost_s_heights():
    """Always climbing, the tool stops half a step below the top of the cost's heights; a cost
    without heights lets it climb on (ours: the SRC moves where σ's verdict counts)."""
    up = direction_to_action((0, 0, 1))
    for heights, top in [((0.08, 0.12), 0.12), (None, 0.2)]:
        e = JacoGraspEnv(cost=PredictorCost(heights=heights), max_steps=40)
        e.reset(options={"tool_xyz": (0.0, 0.0, 0.10), "bowl_xy": (0.0, 0.0)})
        z = []
        for _ in range(30):
            state, *_ = e.step(up)
            z.append(state[3])
        e.close()
        if heights:
            assert max(z) <= top and max(z) > top - 0.006, max(z)
        else:
            assert max(z) > top, max(z)


def test_default_cost_is_a_step_cost_until_truncation():
    e = JacoGraspEnv(max_steps=3)
    e.reset(seed=1)
    out = [e.step(STAY) for _ in range(3)]
    assert [r for _, r, *_ in out] == [-0.01] * 3
    assert [tr for *_, tr, _ in out] == [False, False, True]
    assert out[-1][4]["outcome"] == "timeout" and not out[-1][2]
    e.close()


def test_losing_the_bowl_is_a_failure_with_a_self_transition(env):
    state, _ = env.reset(options={"tool_xyz": (-0.08, 0.0, 0.1), "bowl_xy": (-0.15, 0.0)})
    away = direction_to_action((1, 0, 0))
    for _ in range(40):
        new, reward, terminated, truncated, info = env.step(away)
        if terminated:
            break
        state = new
    assert terminated and info["outcome"] == "lost" and reward == -0.01
    np.testing.assert_array_equal(new, state)  # the last state with the bowl in view


def test_non_finite_observations_and_costs_raise(env, monkeypatch):
    env.reset(seed=2)
    obs = env.cell.observe()
    obs.velocity = np.array([np.nan, 0.0])
    monkeypatch.setattr(env.cell, "step", lambda action: obs)
    with pytest.raises(RuntimeError, match="non-finite"):
        env.step(STAY)
    monkeypatch.undo()
    e = JacoGraspEnv(cost=lambda o: (float("nan"), False))
    e.reset(seed=0)
    with pytest.raises(ValueError, match="cost"):
        e.step(STAY)
    e.close()


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="cost"):
        JacoGraspEnv(cost=0.01)
    with pytest.raises(ValueError, match="max_steps"):
        JacoGraspEnv(max_steps=0)
    with pytest.raises(TypeError, match="threshold"):
        PredictorCost(threshold=0.9)  # θ is σ's own (SuccessConfig.threshold), not the cost's
