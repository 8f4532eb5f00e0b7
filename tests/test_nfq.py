"""NFQ (course_lib.core.nfq): pattern-set targets, the batched Q, a tiny MDP solved by value
iteration, and a 1-D reach task."""

import dataclasses
import os
import shutil

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from hypothesis import given
from hypothesis import strategies as st

from course_lib.core import fused_rprop, nfq, parallel, q_mlp, saved_policies
from course_lib.core.nets import RpropConfig
from course_lib.lr.toy_reach import Reach1DConfig, Reach1DEnv

torch.set_num_threads(1)

# ---------------------------------------------------------------- a tiny grid MDP

H = W = 5
GOAL_CELL = (0, 4)
HOLES = {(1, 1), (1, 2), (2, 3), (3, 1)}
COST = np.full((H, W), 0.02)
COST[2, :] = 0.05  # an expensive row: the optimal paths avoid it where they can
MOVES = [(-1, 0), (1, 0), (0, -1), (0, 1)]


def grid_transitions() -> nfq.Transitions:
    """Every (state, action) once. Leaving the grid or entering a hole is a failure."""
    rows = []
    for r in range(H):
        for c in range(W):
            if (r, c) == GOAL_CELL or (r, c) in HOLES:
                continue
            for a, (dr, dc) in enumerate(MOVES):
                r2, c2 = r + dr, c + dc
                if (r2, c2) == GOAL_CELL:
                    rows.append(((r, c), a, 0.0, (r2, c2), nfq.GOAL))
                elif not (0 <= r2 < H and 0 <= c2 < W) or (r2, c2) in HOLES:
                    rows.append(((r, c), a, COST[r, c], (np.nan, np.nan), nfq.FAILURE))
                else:
                    rows.append(((r, c), a, COST[r2, c2], (r2, c2), nfq.CONTINUE))
    return nfq.Transitions(*zip(*rows, strict=True))


def value_iteration(t: nfq.Transitions, sweeps: int = 100) -> np.ndarray:
    """Exact Q* of the same MDP, failures read as LR's virtual self-transition."""
    index = {tuple(s): i for i, s in enumerate(np.unique(t.states, axis=0).astype(int))}
    s_idx = np.array([index[tuple(s)] for s in t.states.astype(int)])
    succ = np.where(t.outcomes == nfq.FAILURE, s_idx, -1)
    live = t.outcomes == nfq.CONTINUE
    succ[live] = [index[tuple(s)] for s in t.next_states[live].astype(int)]
    v = np.zeros(len(index))
    for _ in range(sweeps):
        q = t.costs + np.where(t.outcomes == nfq.GOAL, 0.0, v[succ])
        v = np.full(len(index), np.inf)
        np.minimum.at(v, s_idx, q)
    return q


def tiny_mdp_wrong_states(config: nfq.NFQConfig) -> list[int]:
    """States where NFQ's greedy policy is not optimal, after each of iterations 21–30."""
    t = grid_transitions()
    q_star = value_iteration(t)
    states = np.unique(t.states, axis=0)
    v_star = np.array([q_star[(t.states == s).all(1)].min() for s in states])
    learner = nfq.NFQ(q_mlp.one_hot_actions(4), [0, 0], [H - 1, W - 1], config)
    wrong_states = []
    for k in range(30):
        learner.update(t)
        greedy = learner.q.greedy(states)
        regret = [
            q_star[(t.states == s).all(1) & (t.actions == a)][0] - v
            for s, a, v in zip(states, greedy, v_star, strict=True)
        ]
        if k >= 20:
            wrong_states.append(int(np.sum(np.array(regret) > 1e-9)))
    return wrong_states


def test_tiny_mdp_recovers_the_optimal_policy_at_most_seeds():
    """With the paper's settings (2×20, 300 Rprop epochs, Δ0 0.1) NFQ's greedy policy becomes
    optimal; as LR §VI-C expects, it then fluctuates around the optimum, so we judge the last
    10 of 30 iterations as the paper judges its last 10 policies: the best is optimal in every
    state, and none errs in more than 2 of the 20 states. A claim over seeds, not one seed's
    bits: it holds at ≥ 5 of seeds 0–9 (measured with two builds of the fused kernel under the
    MKL kernels default, AVX512, AVX2 and SSE4_2: 6 to 10 of 10; which seeds fail moves with the
    last bits). A learner that does not bootstrap (γ = 0.001) reaches no seed."""
    runs = [tiny_mdp_wrong_states(nfq.NFQConfig(seed=seed)) for seed in range(10)]
    good = [min(w) == 0 and max(w) <= 2 for w in runs]
    assert sum(good) >= 5, runs


def test_value_iteration_reference_is_right():
    """The reference itself: V*(s) next to the goal is 0, two steps away the step cost."""
    t = grid_transitions()
    q_star = value_iteration(t)
    v = {tuple(s): q_star[(t.states == s).all(1)].min() for s in np.unique(t.states, axis=0)}
    assert v[(0, 3)] == 0.0 and v[(1, 4)] == 0.0
    assert v[(0, 2)] == pytest.approx(0.02) and v[(2, 4)] == pytest.approx(0.02)
    assert v[(4, 0)] == pytest.approx(0.17)  # 4 right along row 4, then up through (3,4)…(1,4)


# ---------------------------------------------------------------- targets


def small_q(seed: int = 0, output: str | None = "sigmoid") -> q_mlp.QFunction:
    return q_mlp.QFunction(q_mlp.directions_3d(), [-1, -1, 0], [1, 1, 0.2], (5, 4), seed, output)


def test_targets_for_continue_goal_and_failure_transitions():
    q = small_q(output=None)
    s = np.array([[0.1, 0.2, 0.05], [0.3, -0.4, 0.1], [-0.5, 0.5, 0.15]])
    s2 = np.array([[0.2, 0.2, 0.05], [0.3, -0.3, 0.1], [np.nan, np.nan, np.nan]])
    batch = nfq.Transitions(s, [4, 20, 7], [0.01, 0.0, 0.01], s2, [nfq.CONTINUE, nfq.GOAL, 2])
    y = nfq.targets(q, batch, gamma=0.9)
    pairwise = [min(q(row[None], [b])[0] for b in range(27)) for row in (s2[0], s[2])]
    assert y[0] == pytest.approx(0.01 + 0.9 * pairwise[0], rel=1e-6)  # c + γ min_b Q(s', b)
    assert y[1] == 0.0  # goal: terminal, its cost only
    assert y[2] == pytest.approx(0.01 + 0.9 * pairwise[1], rel=1e-6)  # virtual s → s
    y_cost = nfq.targets(q, batch, gamma=0.9, failure_cost=1.0)
    assert y_cost[2] == 1.0 and y_cost[0] == y[0]  # Riedmiller 2005's terminal failure cost


def test_sigmoid_output_targets_are_clipped_to_its_range():
    q = small_q()
    s = np.zeros((2, 3))
    batch = nfq.Transitions(s, [0, 1], [5.0, 0.01], s, [nfq.CONTINUE, nfq.CONTINUE])
    y = nfq.targets(q, batch)
    assert y[0] == 1.0 and 0.01 < y[1] < 1.0


@given(
    st.integers(0, 1000),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    st.sampled_from(["sigmoid", None]),
)
def test_batched_q_equals_pairwise_evaluation(seed, state, output):
    q = small_q(seed, output)
    s = np.array([state, [0.0, 0.1, 0.1]])
    table = q.all_actions(s)
    for b in range(27):
        np.testing.assert_allclose(table[:, b], q(s, [b, b]), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(q.greedy(s), table.argmin(1))


def test_directions_3d_lists_the_27_actions_in_index_order():
    d = q_mlp.directions_3d()
    assert d.shape == (27, 3) and len(np.unique(d, axis=0)) == 27
    idx = (9 * d[:, 0] + 3 * d[:, 1] + d[:, 2] + 13).astype(int)
    np.testing.assert_array_equal(idx, np.arange(27))
    np.testing.assert_array_equal(d[13], [0, 0, 0])


def test_hint_to_goal_patterns_pull_q_to_zero_in_the_goal_region():
    """Riedmiller 2005's hint-to-goal: (goal state, every action) → 0 joins the pattern set."""
    t = grid_transitions()
    goal = np.array([GOAL_CELL], float)
    cfg = nfq.NFQConfig(hidden=(8,), rprop=RpropConfig(epochs=200))
    plain = nfq.NFQ(np.eye(4), np.zeros(2), np.full(2, 4.0), cfg)
    hinted = nfq.NFQ(np.eye(4), np.zeros(2), np.full(2, 4.0), cfg)
    plain.update(t)
    hinted.update(t, goal)
    assert hinted.q.all_actions(goal).max() < 0.05 < plain.q.all_actions(goal).max()


def test_fresh_fit_starts_each_fit_from_the_initial_weights():
    t = grid_transitions()
    cfg = nfq.NFQConfig(hidden=(8,), rprop=RpropConfig(epochs=50), fresh_fit=True)
    learner = nfq.NFQ(np.eye(4), np.zeros(2), np.full(2, 4.0), cfg)
    learner.update(t)
    y = torch.as_tensor(nfq.targets(learner.q, t), dtype=torch.float32)  # from Q_1
    learner.update(t)
    fresh = nfq.NFQ(np.eye(4), np.zeros(2), np.full(2, 4.0), cfg)
    fresh.q.fit(fresh.q.inputs(t.states, t.actions), y, cfg.rprop)
    for k, w in learner.q.weights().items():
        np.testing.assert_allclose(w, fresh.q.weights()[k], atol=1e-6)


def test_goal_states_for_the_hint_are_the_last_goals_reached():
    t = grid_transitions()
    assert nfq._goal_states(t, 0) is None
    got = nfq._goal_states(t, 1)
    np.testing.assert_array_equal(got, t.next_states[t.outcomes == nfq.GOAL][-1:])


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "field, value",
    [
        ("hidden", ()),
        ("gamma", 0.0),
        ("epsilon", 1.5),
        ("episodes", -1),
        ("max_steps", 0),
        ("hint_to_goal", -1),
    ],
)
def test_config_rejects_invalid_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(nfq.NFQConfig(), **{field: value})


def test_transitions_and_q_reject_bad_input():
    s = np.zeros((2, 3))
    with pytest.raises(ValueError, match="costs"):
        nfq.Transitions(s, [0, 1], [0.0], s, [0, 0])
    with pytest.raises(ValueError, match="outcomes"):
        nfq.Transitions(s, [0, 1], [0.0, 0.0], s, [0, 3])
    with pytest.raises(ValueError, match="next_states"):
        nfq.Transitions(s, [0, 1], [0.0, 0.0], np.full((2, 3), np.nan), [0, 2])
    nfq.Transitions(s, [0, 1], [0.0, 0.0], np.full((2, 3), np.nan), [2, 2])  # failures: ok
    q = small_q()
    with pytest.raises(ValueError, match="action"):
        q(s, [0, 27])
    with pytest.raises(ValueError, match="columns"):
        q.all_actions(np.zeros((1, 4)))
    with pytest.raises(ValueError, match="non-finite"):
        q.greedy(np.array([[np.nan, 0, 0]]))


# ---------------------------------------------------------------- a 1-D reach task


def test_reach1d_passes_gymnasiums_env_checker():
    env = Reach1DEnv()
    check_env(env, skip_render_check=True)
    with pytest.raises(ValueError, match="action"):
        env.reset(seed=0)
        env.step(3)


def reach_1d_best_rate(seed: int) -> float:
    """30 alternating greedy/ε-greedy episodes + 60 offline updates with the SRC's recipe
    (hint-to-goal, each Q fitted from the initial weights); the goal rate from 30 fresh starts of
    the best of the last 10 policies (LR §VI-C's selection)."""
    env = Reach1DEnv(Reach1DConfig(step=0.15, width=0.1, max_steps=40))
    cfg = nfq.NFQConfig(
        rprop=RpropConfig(100),
        episodes=30,
        offline_updates=60,
        max_steps=40,
        hint_to_goal=100,
        fresh_fit=True,
    )
    learner = nfq.NFQ(q_mlp.one_hot_actions(3), [-1], [1], cfg)
    result = nfq.train(env, learner, seed=seed)
    assert len(result.policies) == 10 and result.learner.updates == 90
    rates = []
    for weights in result.policies:
        learner.q.load_weights(weights)
        outcomes = [
            nfq.run_episode(env, lambda s: learner.q.greedy(s)[0], seed=100 + i).outcome
            for i in range(30)
        ]
        rates.append(np.mean(np.array(outcomes) == nfq.GOAL))
    return max(rates)


def test_nfq_learns_the_1d_reach_task_at_most_seeds():
    """A claim over seeds, not one seed's bits: the best kept policy reaches the goal from ≥ 90 %
    of the starts at ≥ 3 of seeds 0–4. Measured on four MKL kernels (default, AVX2, AVX,
    SSE4_2): 5 of 5 on each; on an AMD EPYC (Zen 5) 4 of 5 by default, 3 of 5 under
    ATEN_CPU_CAPABILITY=default, 5 of 5 under MKL_CBWR=COMPATIBLE and under both; over seeds
    0–9 there, 36 of 40 (seed, arithmetic) runs. A learner that does not bootstrap its targets
    (γ = 0.001) reaches no seed (0.30–0.57 on that AMD)."""
    rates = [reach_1d_best_rate(seed) for seed in range(5)]
    assert sum(r >= 0.9 for r in rates) >= 3, rates


def test_saved_policy_round_trips(tmp_path):
    q = small_q(3)
    path = saved_policies.save_policy(tmp_path / "p.npz", q, {"seed": 3})
    loaded = saved_policies.load_policy(path)
    s = np.random.default_rng(0).uniform(-1, 1, (20, 3))
    np.testing.assert_array_equal(loaded.all_actions(s), q.all_actions(s))
    assert loaded.metadata["seed"] == 3 and loaded.output == "sigmoid"


def test_mean_q_averages_its_members_and_acts_on_the_mean():
    members = [small_q(seed) for seed in range(3)]
    mean = q_mlp.MeanQ(members)
    s = np.random.default_rng(2).uniform(-1, 1, (40, 3))
    values = np.stack([m.all_actions(s) for m in members])
    np.testing.assert_allclose(mean.all_actions(s), values.mean(axis=0), rtol=1e-12)
    np.testing.assert_array_equal(mean.greedy(s), values.mean(axis=0).argmin(axis=1))
    # the mean's choice is not simply one member's: on some state it differs from each
    assert all(np.any(mean.greedy(s) != m.greedy(s)) for m in members)
    np.testing.assert_array_equal(q_mlp.MeanQ(members[:1]).greedy(s), members[0].greedy(s))


def test_mean_q_round_trips_and_rejects_mismatched_members(tmp_path):
    mean = q_mlp.MeanQ([small_q(seed) for seed in range(3)])
    loaded = saved_policies.load_policy(
        saved_policies.save_policy(tmp_path / "m.npz", mean, {"seed": 7})
    )
    assert isinstance(loaded, q_mlp.MeanQ) and len(loaded.members) == 3
    s = np.random.default_rng(0).uniform(-1, 1, (20, 3))
    np.testing.assert_array_equal(loaded.all_actions(s), mean.all_actions(s))
    assert loaded.metadata["seed"] == 7 and loaded.metadata["members"] == 3
    other = q_mlp.QFunction(q_mlp.directions_3d(), [-1, -1, 0], [1, 1, 0.3], (5, 4))
    with pytest.raises(ValueError, match="share actions and state scaling"):
        q_mlp.MeanQ([small_q(0), other])
    with pytest.raises(ValueError, match="at least one"):
        q_mlp.MeanQ([])


@pytest.fixture(params=["fused", "torch"])
def fit_backend(request, monkeypatch):
    """QFunction.fit through the fused C kernel, or through torch operations."""
    if request.param == "torch":
        monkeypatch.setattr(fused_rprop, "library", lambda: None)
    elif fused_rprop.library() is None:
        pytest.skip("no working C compiler here: the fused kernel is not built")
    return request.param


def test_the_fused_kernel_builds_where_a_compiler_is_found():
    if shutil.which(os.environ.get("CC", "cc")) is None:
        pytest.skip("no C compiler")
    assert fused_rprop.library() is not None


@pytest.mark.parametrize(
    "output, hidden, patterns, step_sizes",
    [
        ("sigmoid", (5, 4), 50, (1e-6, 50.0)),
        (None, (5, 4), 50, (1e-6, 50.0)),
        ("sigmoid", (20, 20), 203, (1e-6, 50.0)),
        ("sigmoid", (20, 20), 203, (0.03, 0.2)),  # both step limits reached
    ],
)
def test_hand_written_backprop_matches_autograd_rprop(
    fit_backend, output, hidden, patterns, step_sizes
):
    """QFunction.fit back-propagates by hand (fused: in blocks of 64 patterns, units padded to
    multiples of 4); the same Rprop run through autograd and torch.optim.Rprop agrees."""
    rng = np.random.default_rng(1)

    def make():
        return q_mlp.QFunction(q_mlp.directions_3d(), [-1, -1, 0], [1, 1, 0.2], hidden, 2, output)

    q = make()
    x = q.inputs(rng.uniform(-1, 1, (patterns, 3)), rng.integers(27, size=patterns))
    y = torch.as_tensor(rng.uniform(0, 1, patterns), dtype=torch.float32)
    reference = make()
    opt = torch.optim.Rprop(reference.model.parameters(), 0.1, (0.5, 1.2), step_sizes)
    losses = []
    for _ in range(20):
        opt.zero_grad()
        loss = ((reference.model(x)[:, 0] - y) ** 2).mean()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    history = q.fit(x, y, RpropConfig(epochs=20, step_sizes=step_sizes))
    np.testing.assert_allclose(history, losses, rtol=1e-4)
    for k, v in q.weights().items():
        np.testing.assert_allclose(v, reference.weights()[k], rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize(
    "output, hidden, patterns",
    [
        ("sigmoid", (20, 20), 34),  # one short block: one thread
        ("sigmoid", (20, 20), 4100),  # 2 threads at most (2 chunks of 16 blocks each), 1 short
        ("sigmoid", (20, 20), 13002),
        (None, (5, 4), 6200),
        ("sigmoid", (7, 9), 8000),
    ],
)
def test_the_fused_fit_has_the_same_bits_at_every_thread_count(output, hidden, patterns):
    """Threads share the blocks of patterns, but every gradient sum adds its terms in the
    one-thread order: weights and losses agree bit for bit, asked for 1, 2, 3 or 8 threads. Each
    input comes twice, with targets on either side of the network's output, so the first
    gradient is rounding noise, whose signs (all that Rprop uses) change with the order of any
    sum; the check fails when B runs a chunk's blocks backwards."""
    lib = fused_rprop.library()
    if lib is None:
        pytest.skip("no working C compiler here: the fused kernel is not built")
    rng = np.random.default_rng(patterns)
    q = q_mlp.QFunction(q_mlp.directions_3d(), [-1, -1, 0], [1, 1, 0.2], hidden, 2, output)
    half = q.inputs(rng.uniform(-1, 1, (patterns // 2, 3)), rng.integers(27, size=patterns // 2))
    with torch.no_grad():
        out = q.model(half)[:, 0].numpy()
    x = np.concatenate([half.numpy(), half.numpy()])
    y = np.concatenate([out + 0.1, out - 0.1]).astype(np.float32)
    start = torch.nn.utils.parameters_to_vector(q.model.parameters()).detach().numpy().copy()
    sizes = [x.shape[1], *hidden, 1]
    runs = []
    for threads in (1, 2, 3, 8):
        params = start.copy()
        history = fused_rprop.fit(
            lib, sizes, params, x, y, 20, output == "sigmoid", 0.1, (0.5, 1.2), (1e-6, 50.0),
            threads=threads,
        )  # fmt: skip
        runs.append(params.tobytes() + history.tobytes())
    assert not np.array_equal(params, start)
    assert runs[1:] == runs[:1] * 3
    with pytest.raises(ValueError, match="threads must be a whole number ≥ 1, got 0"):
        fused_rprop.fit(lib, sizes, params, x, y, 1, True, 0.1, (0.5, 1.2), (1e-6, 50.0), 0)


def test_the_fused_fit_takes_torchs_threads_capped_at_the_process_share(monkeypatch):
    torch.set_num_threads(3)
    try:
        assert fused_rprop.default_threads() == min(3, parallel.default_workers())
        monkeypatch.setenv(parallel.ENV, "1")
        assert fused_rprop.default_threads() == 1
    finally:
        torch.set_num_threads(1)


def test_the_fused_kernel_leaves_the_process_subnormal_floats():
    """The kernel is linked without compiler flags: a library linked with -ffast-math sets
    flush-to-zero for the whole process, and a kernel may not change it around a fit."""
    lib = fused_rprop.library()
    if lib is None:
        pytest.skip("no working C compiler here: the fused kernel is not built")
    params = np.zeros(13, np.float32)
    fused_rprop.fit(
        lib, [2, 3, 1], params, np.ones((5, 2)), np.zeros(5), 3, True, 0.1, (0.5, 1.2), (1e-6, 50.0)
    )
    tiny = np.array([1e-39], np.float32) * np.float32(0.5)
    assert tiny[0] != 0.0


def test_fused_kernel_rejects_mismatched_buffers():
    lib = fused_rprop.library()
    if lib is None:
        pytest.skip("no working C compiler here: the fused kernel is not built")
    cfg = ((0.5, 1.2), (1e-6, 50.0))
    with pytest.raises(ValueError, match="params"):
        fused_rprop.fit(
            lib,
            [2, 3, 1],
            np.zeros(5, np.float32),
            np.zeros((4, 2)),
            np.zeros(4),
            1,
            True,
            0.1,
            *cfg,
        )
    with pytest.raises(ValueError, match="x must be"):
        fused_rprop.fit(
            lib,
            [2, 3, 1],
            np.zeros(13, np.float32),
            np.zeros((4, 3)),
            np.zeros(4),
            1,
            True,
            0.1,
            *cfg,
        )


def test_after_episode_sees_each_episode_and_changes_nothing():
    """The learning-curve hook is called once per episode, after its update, with the log so
    far; a run with it equals a run without it bit for bit."""
    env = Reach1DEnv(Reach1DConfig(step=0.15, width=0.1, max_steps=20))
    cfg = nfq.NFQConfig(rprop=RpropConfig(20), episodes=6, offline_updates=3, max_steps=20)

    def run(hook):
        learner = nfq.NFQ(q_mlp.one_hot_actions(3), [-1], [1], cfg)
        return nfq.train(env, learner, seed=4, after_episode=hook)

    seen = []

    def hook(n, learner, log):
        seen.append((n, len(log), learner.updates))

    with_hook, without = run(hook), run(None)
    assert seen == [(n, n, n) for n in range(1, 7)]
    for a, b in zip(with_hook.policies, without.policies, strict=True):
        assert all(np.array_equal(a[k], b[k]) for k in a)
    assert with_hook.episodes == without.episodes
