"""SB3's DQN as NFQ's peer (course_lib.lr.dqn_baseline, reproduce lr-dqn): the wiring to the SRC
task, the budget bookkeeping of one run, and the SRC-style success evaluation."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

from course_lib.lr import dqn_baseline, dqn_protocol, short_range, success
from course_lib.lr import results as lr_results
from course_lib.lr.config import JacoConfig
from course_lib.lr.env import direction_to_action
from course_lib.reproduce import lr_dqn

torch.set_num_threads(1)
HEIGHTS = (0.08, 0.12)


@pytest.fixture(scope="module")
def predictor():
    return success.load_predictor(short_range.PREDICTOR_PATH)


@pytest.fixture(scope="module")
def task(predictor):
    env, base, scaling = dqn_baseline.make_env(predictor, max_steps=100)
    yield env, base, scaling
    env.close()


class NoGoal(success.SuccessPredictor):
    """σ ≡ 0: no state is a goal, so an episode ends only by losing the bowl or by its limit."""

    def __call__(self, points):
        return 0.0 if np.ndim(points) == 1 else np.zeros(len(points))


class CountSteps(gym.Wrapper):
    """Counts the transitions the learner takes (the robot time it uses)."""

    steps = 0

    def step(self, action):
        self.steps += 1
        return self.env.step(action)


def test_losing_the_bowl_bootstraps_from_the_last_state_in_view():
    """LR §VI-A's virtual self-transition: SB3 must see a timeout, not a terminal state."""
    env = dqn_baseline.make_env(NoGoal())[0]
    vec = DummyVecEnv([lambda: env])
    start = {"tool_xyz": (-0.08, 0.0, 0.1), "bowl_xy": (-0.15, 0.0)}
    state = vec.env_method("reset", options=start)[0][0]
    away = direction_to_action((1, 0, 0))
    for _ in range(40):
        new, _, done, infos = vec.step(np.array([away]))
        if done[0]:
            break
        state = new[0]
    info = infos[0]
    assert done[0] and info["outcome"] == "lost" and info["TimeLimit.truncated"]
    np.testing.assert_array_equal(info["terminal_observation"], state)
    env.close()


def test_state_scaling_is_nfq_s(task):
    _, base, scaling = task
    low, high = short_range.state_bounds(base.cell)
    np.testing.assert_allclose(scaling(low), -1.0, atol=1e-6)
    np.testing.assert_allclose(scaling(high), 1.0, atol=1e-6)
    far = base.observation_space.high + 1.0  # clipped as the environment clips
    np.testing.assert_allclose(scaling(far), scaling(base.observation_space.high))
    assert task[0].observation_space.contains(scaling(base.observation_space.sample()))


def test_one_run_keeps_each_budget_and_evaluates_like_the_src(task, predictor):
    env, base, scaling = task
    counted = CountSteps(env)
    seen = {}
    run = dqn_baseline.train_dqn(
        counted, [152, 60], seed=3, at_budget=lambda n, net, ep: seen.update({n: counted.steps})
    )
    assert run.budgets == [60, 152] and sorted(run.q_nets) == [60, 152]
    assert seen == {60: 60, 152: 152} and counted.steps == 152  # kept at exactly n transitions
    assert run.robot_time_s(152) == pytest.approx(15.2)
    assert run.hyperparameters["exploration_steps"] == 15
    assert sum(run.outcomes[60].values()) <= sum(run.outcomes[152].values())
    # learning starts at transition 100 (SB3's default): the copy at 60 is the initial network
    w60, w150 = (torch.cat([p.flatten() for p in run.q_nets[n].parameters()]) for n in (60, 152))
    assert not torch.equal(w60, w150)

    assert predictor.heights == HEIGHTS  # the gate stored with the committed σ
    src = dqn_baseline.controller(run, 152, scaling, predictor)
    obs = base.cell.reset(tool_xyz=(0.0, 0.0, 0.1), bowl_xy=(0.0, 0.0))
    with torch.no_grad():
        q = run.q_nets[152](torch.as_tensor(scaling(obs.src_state())[None]))[0].numpy()
    assert src.action_index(obs) == int(np.argmax(q))  # greedy on DQN's Q: argmax of reward
    starts = [((0.0, 0.0, 0.1), (0.0, 0.0)), ((0.05, 0.02, 0.1), (0.05, 0.0))]
    ev = short_range.evaluate(base.cell, src, starts)
    assert len(ev.runs) == 2 and {r.outcome for r in ev.runs} <= set(short_range.OUTCOMES)
    assert ev.rate == sum(r.outcome == "grasped" for r in ev.runs) / 2
    with pytest.raises(ValueError, match="budget"):
        dqn_baseline.controller(run, 100, scaling, predictor)


def test_nfq_budget_is_the_median_robot_time_over_nfq_s_seeds():
    summary = {"lr-src": {"figures": {"interaction_time_s": {"median": 981.05}}}}
    assert dqn_protocol.nfq_budget(summary) in (9810, 9811)
    summary["lr-src"]["figures"]["interaction_time_s"]["median"] = 1200.0
    assert dqn_protocol.nfq_budget(summary) == 12000


def test_bad_input_names_the_argument(task):
    with pytest.raises(ValueError, match="exploration_steps"):
        dqn_baseline.DQNConfig(exploration_steps=0)
    with pytest.raises(ValueError, match="budgets"):
        dqn_baseline.train_dqn(task[0], [], seed=0)
    with pytest.raises(ValueError, match="exploration_steps"):
        dqn_baseline.train_dqn(task[0], [10], seed=0, config=dqn_baseline.DQNConfig(20))
    with pytest.raises(ValueError, match="multiples"):
        dqn_protocol.DQNProtocol(multiples=(3, 1))
    with pytest.raises(ValueError, match="budget"):
        dqn_protocol.DQNProtocol(budget=0)
    with pytest.raises(ValueError, match="high"):
        dqn_baseline.StateScaling(np.ones(2), np.ones(2), np.zeros(2), np.ones(2))


def test_summary_lists_budgets_a_seed_did_not_reach():
    def seed(k, reached):
        rates = {"1x": 0.5 + 0.1 * k, "3x": 0.7}
        return {
            "seed": k,
            "processor": "cpu",
            "nfq_budget_transitions": 100,
            "budget_transitions": {"1x": 100, "3x": 300},
            "success_rate": {b: rates[b] for b in reached},
        }

    s = lr_dqn.summarise([seed(0, ["1x", "3x"]), seed(1, ["1x"])], "cmd")
    assert s["budgets"]["3x"] == {"transitions": 300, "robot_time_min": 0.5}
    assert s["success_rate"]["1x"]["values"] == {"0": 0.5, "1": 0.6}
    assert s["success_rate"]["1x"]["median"] == pytest.approx(0.55)
    assert s["success_rate"]["3x"]["values"] == {"0": 0.7, "1": None}
    assert s["success_rate"]["3x"]["n"] == 1 and s["not_reached"] == {"1x": [], "3x": ["1"]}
    other = {**seed(2, ["1x"]), "budget_transitions": {"1x": 50}}
    with pytest.raises(ValueError, match="results"):
        lr_dqn.summarise([seed(0, ["1x"]), other], "cmd")
    with pytest.raises(ValueError, match="results"):
        lr_dqn.summarise([], "cmd")


@pytest.mark.parametrize("path", [lr_results.DQN_SUMMARY, lr_results.DQN_DEFAULTS_SUMMARY])
def test_committed_summary_follows_from_its_seeds_records(path):
    s = lr_results.load_dqn_summary(path)
    for k, b in s["budgets"].items():
        assert b["transitions"] == int(k.removesuffix("x")) * s["nfq_budget_transitions"]
        for seed, run in s["seeds"].items():
            c = run["checkpoints"].get(k)
            assert s["success_rate"][k]["values"][seed] == (c and c["success_rate"])
            assert (c is None) == (seed in s["not_reached"][k])
            if c is not None:
                assert sum(c["outcomes"].values()) == run["eval_starts"]
                assert c["success_rate"] == round(c["outcomes"]["grasped"] / run["eval_starts"], 4)
    again = lr_dqn.summarise(list(s["seeds"].values()), s["command"])
    assert {k: again[k] for k in s} == s  # the aggregate (NFQ's curve too) from the seeds' records


def test_dqn_draws_its_own_stream_beside_lr_src_s():
    """lr-dqn reuses lr-src's streams (the same σ and starts at a seed) and adds one of its own:
    a shared number would make its exploration the draws of one of lr-src's streams."""
    from course_lib.core import seeding
    from course_lib.reproduce import lr_src

    streams = seeding.Streams(0, dqn_protocol.STREAMS)
    assert streams.int_seed("dqn") not in {streams.int_seed(k) for k in lr_src.STREAMS}
    assert {k: dqn_protocol.STREAMS[k] for k in lr_src.STREAMS} == lr_src.STREAMS


def test_dqn_trains_in_the_src_s_cell_config():
    predictor = success.SuccessPredictor(heights=(0.08, 0.12))
    _, base, _ = dqn_baseline.make_env(predictor, 5, JacoConfig(bowl_uniform=True))
    bowls = {round(base.reset(seed=s)[1]["bowl"][0], 4) for s in range(8)}
    base.close()
    assert len(bowls) == 8  # uniform bowl positions, not LR's three


def test_starts_in_goal_counts_the_starts_where_any_policy_grasps():
    """σ ≡ 0: no start is a goal; σ ≡ 1: every start is; the committed σ: those where it fires
    at the start, counted one by one."""
    from course_lib.lr.cell import JacoCell

    class Always(NoGoal):
        def __call__(self, points):
            return 1.0 if np.ndim(points) == 1 else np.ones(len(points))

    p = dqn_protocol.DQNProtocol()
    n = len(p.src.final_bowls) * p.src.final_starts
    with JacoCell(render_table=False) as cell:
        never, always = NoGoal(heights=HEIGHTS), Always(heights=HEIGHTS)
        assert dqn_protocol.starts_in_goal(cell, 0, never, p) == 0
        assert dqn_protocol.starts_in_goal(cell, 0, always, p) == n
        sigma = success.load_predictor(short_range.PREDICTOR_PATH)
        sigma.heights = HEIGHTS
        by_hand = sum(
            sigma.grasp_now(cell.reset(tool_xyz=t, bowl_xy=b))
            for t, b in dqn_protocol.final_starts(cell, 0, p.src)
        )
        assert 0 < dqn_protocol.starts_in_goal(cell, 0, sigma, p) == by_hand < n


def test_hyperparameters_reach_sb3s_dqn(task, monkeypatch):
    """Each DQNConfig field is what SB3's DQN runs with; the gradient steps counted by hand:
    rollouts of train_freq = 2 transitions end at 2, 4, …, 40; SB3 trains after each one that
    ends past learning_starts = 10 (12, 14, …, 40: 15 rollouts), gradient_steps = 3 each."""
    import stable_baselines3

    made = []

    class Spy(stable_baselines3.DQN):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(stable_baselines3, "DQN", Spy)
    config = dqn_baseline.DQNConfig(
        exploration_steps=20, learning_rate=3e-4, learning_starts=10, batch_size=16, train_freq=2,
        gradient_steps=3, target_update_interval=7, exploration_final_eps=0.1, buffer_size=500,
        gamma=0.9,
    )  # fmt: skip
    run = dqn_baseline.train_dqn(task[0], [40], seed=0, config=config)
    (model,) = made
    assert (model.learning_rate, model.learning_starts, model.batch_size) == (3e-4, 10, 16)
    assert (model.train_freq.frequency, model.gradient_steps) == (2, 3)
    assert model.target_update_interval == 7 and model.buffer_size == 500
    assert (model.exploration_final_eps, model.gamma) == (0.1, 0.9)
    assert model.exploration_fraction == pytest.approx(0.5)  # 20 of 40 transitions
    assert model._n_updates == 15 * 3
    assert run.hyperparameters["target_update_interval"] == 7


def test_tuned_protocol_takes_exactly_the_searched_values():
    params = {
        "target_update_interval": 500, "learning_rate": 1e-3, "learning_starts": 0,
        "train_freq": 1, "gradient_steps": 2, "batch_size": 64, "exploration": 0.25,
        "exploration_final_eps": 0.02,
    }  # fmt: skip
    p = dqn_protocol.tuned(params, budget=100, multiples=(1, 3))
    assert p.dqn.target_update_interval == 500 and p.exploration == 0.25 and p.budget == 100
    assert dqn_protocol.params_of(p) == params
    assert dqn_protocol.params_of(dqn_protocol.DQNProtocol())["target_update_interval"] == 10_000
    with pytest.raises(ValueError, match="params"):
        dqn_protocol.tuned({k: v for k, v in params.items() if k != "batch_size"})
    with pytest.raises(ValueError, match="params"):
        dqn_protocol.tuned({**params, "tau": 0.5})
    with pytest.raises(ValueError, match="exploration_steps"):
        dqn_protocol.DQNProtocol(dqn=dqn_baseline.DQNConfig(exploration_steps=10))
    with pytest.raises(ValueError, match="target_update_interval"):
        dqn_baseline.DQNConfig(target_update_interval=0)
    with pytest.raises(ValueError, match="learning_rate"):
        dqn_baseline.DQNConfig(learning_rate=0.0)
    with pytest.raises(ValueError, match="exploration_final_eps"):
        dqn_baseline.DQNConfig(exploration_final_eps=1.5)


def test_nfq_curve_tests_nfq_at_its_checkpoints_on_dqn_s_starts():
    """A reduced NFQ run: its greedy Q tested after episodes 2 and 4, lr-src's SRC at the end,
    each on the same starts as DQN's; robot time counted from the episodes' steps."""
    import dataclasses

    from course_lib.lr import src_protocol

    base = src_protocol.SRCProtocol()
    src = src_protocol.SRCProtocol(
        nfq=dataclasses.replace(base.nfq, episodes=6, offline_updates=2, keep_policies=3),
        final_starts=2, selected_from=3,
    )  # fmt: skip
    p = dqn_protocol.DQNProtocol(budget=50, multiples=(1,), src=src, nfq_checkpoints=(2, 4))
    saved = []
    curve = lr_dqn.nfq_curve(0, p, saved.append)
    points = curve["points"]
    assert [pt["episodes"] for pt in points] == [2, 4, 6] and curve["complete"]
    assert [pt["offline_updates"] for pt in points] == [0, 0, 2]
    steps = [pt["transitions"] for pt in points]
    assert steps == sorted(steps) and steps[0] > 0
    n = len(src.final_bowls) * src.final_starts
    for pt in points:
        assert pt["success_rate"] * n == pytest.approx(round(pt["success_rate"] * n), abs=1e-3)
        assert pt["robot_time_min"] == round(pt["transitions"] * 0.1 / 60, 2)
    assert len(saved) == 4  # at each point, then complete
    with pytest.raises(ValueError, match="nfq_checkpoints"):
        dqn_protocol.DQNProtocol(src=src, nfq_checkpoints=(7,))
    with pytest.raises(ValueError, match="nfq_checkpoints"):
        dqn_protocol.DQNProtocol(nfq_checkpoints=(100, 50))


def test_summary_gives_nfq_s_curve_over_the_seeds_that_ran_it():
    def seed(k, rates):
        points = [
            {"episodes": e, "success_rate": r, "robot_time_min": e / 10} for e, r in rates.items()
        ]
        return {
            "seed": k, "processor": "cpu", "nfq_budget_transitions": 100,
            "budget_transitions": {"1x": 100}, "success_rate": {"1x": 0.1},
            "nfq_curve": {"points": points},
        }  # fmt: skip

    s = lr_dqn.summarise([seed(0, {50: 0.2, 300: 0.9}), seed(1, {50: 0.4})], "cmd")
    assert s["nfq_curve"]["50"]["success_rate"]["median"] == pytest.approx(0.3)
    assert s["nfq_curve"]["300"]["success_rate"]["values"] == {"0": 0.9, "1": None}
    assert s["nfq_curve"]["300"]["robot_time_min"]["n"] == 1
