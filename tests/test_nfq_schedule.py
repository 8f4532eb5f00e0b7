"""The schedule around a student's NFQ iteration, the step-rule trainer, and the arrays kept
between chapters (Chapters 05–06's chain)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from course_lib.core import nfq, nfq_schedule
from course_lib.core.nets import RpropConfig, mlp, train_rprop
from course_lib.core.step_training import train_with_step
from course_lib.course.checks import ch05, ch06
from course_lib.lr import reduced_src, short_range, success
from course_lib.lr.toy_reach import Reach1DConfig, Reach1DEnv


def _toy_config(**kw) -> nfq.NFQConfig:
    return nfq.NFQConfig(
        rprop=RpropConfig(30), episodes=6, offline_updates=4, max_steps=30, keep_policies=3, **kw
    )


@pytest.mark.parametrize("kw", [{}, {"hint_to_goal": 5, "fresh_fit": True}])
def test_the_schedule_with_the_library_iteration_is_nfq_train(kw):
    env = Reach1DEnv(Reach1DConfig(step=0.15, width=0.1, max_steps=30))
    cfg = _toy_config(**kw)
    learner = nfq.NFQ(nfq.one_hot_actions(3), [-1], [1], cfg)
    expected = nfq.train(env, learner, seed=4)
    q = nfq.QFunction(nfq.one_hot_actions(3), [-1], [1], cfg.hidden, cfg.seed, cfg.output)
    calls = []
    got = nfq_schedule.run(
        env, q, ch06.reference_nfq_iteration, cfg, seed=4, on_update=lambda k, _: calls.append(k)
    )
    assert calls == list(range(1, cfg.episodes + cfg.offline_updates + 1))
    assert len(got.transitions) == len(expected.transitions)
    assert [e["outcome"] for e in got.episodes] == [e["outcome"] for e in expected.episodes]
    for a, b in zip(got.policies, expected.policies, strict=True):
        assert all(np.array_equal(a[k], b[k]) for k in a)


def test_the_schedule_refuses_an_iteration_that_returns_nothing():
    env = Reach1DEnv(Reach1DConfig(step=0.15, width=0.1, max_steps=30))
    cfg = _toy_config()
    q = nfq.QFunction(nfq.one_hot_actions(3), [-1], [1], cfg.hidden, cfg.seed, cfg.output)
    with pytest.raises(ValueError, match="stored transitions"):
        nfq_schedule.run(env, q, lambda q, data, episode, fit, gamma: None, cfg)
    with pytest.raises(ValueError, match="targets has"):
        nfq_schedule.run(
            env, q, lambda q, d, e, fit, g: fit(e.states, e.actions, np.zeros(1)) or d, cfg
        )


def test_train_with_the_reference_step_is_torch_rprop():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1, 1, (40, 2)), (rng.uniform(size=(40, 1)) < 0.5).astype(float)
    a = mlp([2, 6, 1], "sigmoid", "sigmoid", seed=2)
    b = mlp([2, 6, 1], "sigmoid", "sigmoid", seed=2)
    config = RpropConfig(epochs=60)
    h_torch = train_rprop(a, x, y, config)
    h_step = train_with_step(b, x, y, ch05.reference_rprop_step, config)
    np.testing.assert_allclose(h_step, h_torch, rtol=1e-12, atol=1e-15)
    for p, q in zip(a.parameters(), b.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-12, atol=1e-12)


def test_train_with_step_names_a_broken_rule():
    model = mlp([2, 3, 1], "sigmoid", "sigmoid", seed=0)
    x, y = np.zeros((4, 2)), np.zeros((4, 1))
    with pytest.raises(ValueError, match="three arrays"):
        train_with_step(model, x, y, lambda w, g, p, s, e, z: (w[:1], g, s), RpropConfig(2))
    with pytest.raises(ValueError, match="non-finite"):
        train_with_step(model, x, y, lambda w, g, p, s, e, z: (w * np.nan, g, s), RpropConfig(2))
    with pytest.raises(ValueError, match="return"):
        train_with_step(model, x, y, lambda *a: None, RpropConfig(2))


def test_a_predictor_survives_its_arrays():
    pred = success.SuccessPredictor(success.SuccessConfig(ensemble=2, epochs=3), (0.08, 0.12))
    rng = np.random.default_rng(1)
    pred.fit(rng.uniform(-1, 1, (10, 2)), np.arange(10) % 2)
    back = success.from_arrays(pred.arrays())
    points = rng.uniform(-1, 1, (7, 2))
    np.testing.assert_array_equal(back(points), pred(points))
    assert back.heights == (0.08, 0.12) and back.config == pred.config
    with pytest.raises(ValueError, match="predictor_json"):
        success.from_arrays({"w0_0.weight": np.zeros((30, 2))})


def test_a_policy_survives_its_arrays():
    members = [nfq.QFunction(nfq.one_hot_actions(3), [-1.0], [1.0], (4,), seed=s) for s in range(3)]
    policy = nfq.MeanQ(members)
    back = reduced_src.policy_from_arrays(reduced_src.policy_arrays(policy))
    s = np.linspace(-1, 1, 9)[:, None]
    np.testing.assert_array_equal(back.all_actions(s), policy.all_actions(s))
    with pytest.raises(ValueError, match="policy_json"):
        reduced_src.policy_from_arrays({})


def test_the_reduced_protocol_refuses_bad_sizes():
    with pytest.raises(ValueError, match="episodes"):
        reduced_src.ReducedSRC(episodes=0)
    with pytest.raises(ValueError, match="bowl_x"):
        reduced_src.ReducedSRC(bowl_x=0.5)


def test_a_member_is_one_net_of_the_ensemble():
    pred = success.SuccessPredictor(success.SuccessConfig(ensemble=3, epochs=2))
    points = np.random.default_rng(2).uniform(-1, 1, (5, 2))
    members = [pred.member(i) for i in range(3)]
    np.testing.assert_allclose(np.mean([m(points) for m in members], axis=0), pred(points))
    assert members[1].config.seed == pred.config.seed + 1
    with pytest.raises(ValueError, match="i must be"):
        pred.member(3)


def test_a_tiny_reduced_run_trains_evaluates_and_keeps_its_policy():
    sigma = success.load_predictor(short_range.PREDICTOR_PATH)
    small = nfq.NFQConfig(rprop=RpropConfig(5), max_steps=8, hint_to_goal=5, fresh_fit=True)
    p = reduced_src.ReducedSRC(
        episodes=2, offline_updates=1, keep_policies=2, eval_starts=2, nfq=small
    )
    live = reduced_src.train(sigma, ch06.reference_nfq_iteration, p)
    assert len(live.result.episodes) == 2 and len(live.result.policies) == 2
    assert live.controller.q.members and 0 <= live.goals_reached <= 2
    ev = reduced_src.evaluate(live, p)
    assert len(ev.runs) == 2 and all(r.outcome in short_range.OUTCOMES for r in ev.runs)
    back = reduced_src.policy_from_arrays(reduced_src.policy_arrays(live.controller.q))
    s = live.result.transitions.states[:3]
    np.testing.assert_array_equal(back.all_actions(s), live.controller.q.all_actions(s))
