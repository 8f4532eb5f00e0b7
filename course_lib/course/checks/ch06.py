"""Chapter 06 checks: NFQ's pattern set, LR's virtual self-transition, the greedy action.

The cases are small arrays whose answers follow from Riedmiller 2005's pattern set and
LR §VI-A's definitions by hand; the library's :func:`course_lib.core.nfq.targets` is the reference.
"""

from __future__ import annotations

import numpy as np

from course_lib.core import nfq, q_mlp
from course_lib.course import grading
from course_lib.course.grading import Case
from course_lib.lr.env import action_to_direction

CHAPTER = "06"


# ---------------------------------------------------------------- 1. the pattern set's targets


def reference_pattern_targets(q_next, costs, outcomes, gamma):
    """Targets c + γ·min_b Q(s', b) (CONTINUE), c (GOAL); ``q_next`` holds Q(s', ·) per row
    (for a FAILURE row LR's virtual successor is s itself, so it holds Q(s, ·))."""
    y = np.asarray(costs, float) + gamma * np.asarray(q_next, float).min(axis=1)
    goal = np.asarray(outcomes) == nfq.GOAL
    y[goal] = np.asarray(costs, float)[goal]
    return y


def _target_cases() -> list[Case]:
    rng = grading.case_rng(6)
    q_next = rng.uniform(0.05, 0.6, (6, 27))
    costs = np.array([0.01, 0.01, 0.0, 0.01, 0.0, 0.01])
    outcomes = np.array([nfq.CONTINUE, nfq.FAILURE, nfq.GOAL, nfq.CONTINUE, nfq.GOAL, 2])
    cases = []
    for gamma in (1.0, 0.9):
        expected = reference_pattern_targets(q_next, costs, outcomes, gamma)
        cases.append(Case((q_next, costs, outcomes, gamma), expected, f"γ = {gamma}"))
    small = np.array([[0.3, 0.2, 0.5], [0.4, 0.1, 0.9]])
    cases.append(
        Case((small, [0.01, 0.01], [nfq.CONTINUE, nfq.FAILURE], 1.0), [0.21, 0.11], "by hand")
    )
    return cases


def _targets_wrong(goal_bootstraps=False, failure_terminal=False, use_max=False, no_gamma=False):
    def targets(q_next, costs, outcomes, gamma):
        q = np.asarray(q_next, float)
        c, o = np.asarray(costs, float), np.asarray(outcomes)
        best = q.max(axis=1) if use_max else q.min(axis=1)
        y = c + (1.0 if no_gamma else gamma) * best
        if not goal_bootstraps:
            y[o == nfq.GOAL] = c[o == nfq.GOAL]
        if failure_terminal:
            y[o == nfq.FAILURE] = c[o == nfq.FAILURE]
        return y

    return targets


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_pattern_targets,
    forbid=("course_lib.core.nfq.targets",),
    wrong=[
        lambda: _targets_wrong(goal_bootstraps=True),  # the goal is not terminal
        lambda: _targets_wrong(failure_terminal=True),  # failure ends at its step cost
        lambda: _targets_wrong(use_max=True),  # max instead of min: costs, not rewards
        lambda: _targets_wrong(no_gamma=True),  # γ forgotten
    ],
)
def check_pattern_targets(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(q_next, costs, outcomes, gamma)`` → one target per transition."""
    return grading.check_function(
        "pattern_targets", answer, _target_cases(), grading.close(), show_inputs=False, quiet=quiet
    )


# ---------------------------------------------------------------- 2. the virtual self-transition


def reference_virtual_successors(states, next_states, outcomes):
    """The successor NFQ bootstraps from: s' for CONTINUE/GOAL, s itself for FAILURE (LR)."""
    s, s2 = np.asarray(states, float), np.asarray(next_states, float)
    fail = (np.asarray(outcomes) == nfq.FAILURE)[:, None]
    return np.where(fail, s, s2)


def _successor_cases() -> list[Case]:
    s = np.array([[0.1, 0.2], [0.3, -0.1], [0.5, 0.5], [-0.7, 0.0]])
    s2 = np.array([[0.12, 0.2], [np.nan, np.nan], [0.52, 0.5], [np.nan, np.nan]])
    o = np.array([nfq.CONTINUE, nfq.FAILURE, nfq.GOAL, nfq.FAILURE])
    expected = np.array([[0.12, 0.2], [0.3, -0.1], [0.52, 0.5], [-0.7, 0.0]])
    return [
        Case((s, s2, o), expected, "two failures among four"),
        Case((s[:1], s2[:1], o[:1]), s2[:1], "no failure: nothing changes"),
        *_drawn_successors(),
    ]


def _drawn_successors() -> list[Case]:
    rng = grading.case_rng(61)
    s = rng.uniform(-1, 1, (8, 3))
    o = rng.choice([nfq.CONTINUE, nfq.FAILURE, nfq.GOAL], 8)
    s2 = rng.uniform(-1, 1, (8, 3))
    s2[o == nfq.FAILURE] = np.nan  # the failure state is not observed
    expected = np.where((o == nfq.FAILURE)[:, None], s, s2)
    return [Case((s, s2, o), expected, "eight drawn transitions")]


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_virtual_successors,
    wrong=[
        lambda: lambda s, s2, o: np.asarray(s2, float),  # keeps the (missing) failure state
        lambda: lambda s, s2, o: np.asarray(s, float),  # every transition a self-transition
        lambda: lambda s, s2, o: np.nan_to_num(np.asarray(s2, float)),  # failure → zeros
        lambda: lambda s, s2, o: np.roll(reference_virtual_successors(s, s2, o), 1, axis=0),
    ],
)
def check_virtual_successors(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(states, next_states, outcomes)`` → the successor each target bootstraps from."""
    return grading.check_function(
        "virtual_successors", answer, _successor_cases(), grading.close(), quiet=quiet
    )


# ---------------------------------------------------------------- 3. the greedy direction


def reference_greedy_direction(q_values):
    """argmin_b Q(s, b) as the Jaco direction (a_x, a_y, a_z) (``jaco_env`` action order)."""
    return action_to_direction(int(np.argmin(q_values)))


def _greedy_cases() -> list[Case]:
    rng = grading.case_rng(7)
    cases = []
    for k, best in enumerate((0, 13, 5, 21, 26, *rng.integers(0, 27, 2))):
        q = rng.uniform(0.2, 0.5, 27)
        q[best] = 0.1
        cases.append(Case((q,), action_to_direction(int(best)), f"Q-values {k + 1}"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_greedy_direction,
    forbid=("course_lib.lr.env.action_to_direction",),
    wrong=[
        lambda: lambda q: action_to_direction(int(np.argmax(q))),  # argmax: rewards, not costs
        lambda: lambda q: q_mlp.directions_3d()[np.argmin(q)][::-1],  # z fastest read as x
        lambda: lambda q: np.array([int(np.argmin(q)) // 9, 0, 0]),  # index, not direction
    ],
)
def check_greedy_direction(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(q_values)`` (27 values) → the greedy direction in {−1, 0, 1}³."""
    return grading.check_function(
        "greedy_direction", answer, _greedy_cases(), grading.close(), quiet=quiet
    )


# ---------------------------------------------------------------- 4. the ε-greedy episode


def reference_epsilon_greedy_episode(env, q_values, epsilon, rng, seed, max_steps):
    """One episode with LR §VI-C's exploration: with probability ε (one ``rng.random()`` draw
    per step) a uniform action ``rng.integers(n)``, else argmin_b Q(s, b); returns the actions,
    the summed cost and the last step's outcome (``nfq.outcome_from_info``)."""

    def policy(s):
        q = np.asarray(q_values(s), float)
        if epsilon > 0.0 and rng.random() < epsilon:
            return int(rng.integers(len(q)))
        return int(np.argmin(q))

    ep = nfq.run_episode(env, policy, seed=seed, max_steps=max_steps)
    return np.asarray(ep.transitions.actions, int), float(ep.cost), int(ep.outcome)


def _toward_goal(s):
    """Q(x, a) = distance to the toy's goal after the move: greedy walks to x = 0.4."""
    return np.abs(float(np.asarray(s).ravel()[0]) + 0.15 * (np.arange(3) - 1) - 0.4)


def _leftward(s):
    """Q that always prefers 'left': greedy leaves the view (a failure)."""
    return np.array([0.0, 0.5, 1.0])


def _episode_cases() -> list[Case]:
    from course_lib.lr.toy_reach import Reach1DConfig

    cfg = Reach1DConfig(step=0.15, width=0.1, max_steps=40)
    spec: list[tuple] = [
        (_toward_goal, 0.0, 0, 3, 40, "greedy on a Q that walks to the goal"),
        (_leftward, 0.0, 0, 8, 40, "greedy on a Q that leaves the view"),
        (_toward_goal, 0.2, 1, 11, 40, "ε = 0.2 (LR)"),
        (_toward_goal, 0.5, 2, 12, 40, "ε = 0.5"),
        (_leftward, 0.2, 3, 18, 40, "ε = 0.2, leaving the view"),
        (_toward_goal, 1.0, 4, 8, 6, "ε = 1: every action random, 6-step limit"),
    ]
    rng = grading.case_rng(62)
    for k, eps in enumerate((0.2, 0.5)):
        seeds = (int(n) for n in rng.integers(0, 10_000, 2))
        spec.append((_toward_goal, eps, *seeds, 40, f"ε = {eps}, drawn seeds ({k + 1})"))
    cases = []
    for q, eps, rng_seed, env_seed, steps, label in spec:
        args = (cfg, q, eps, rng_seed, env_seed, steps)
        cases.append(Case(args, _run_on_toy(reference_epsilon_greedy_episode, *args), label))
    return cases


def _run_on_toy(answer, cfg, q, eps, rng_seed, env_seed, steps):
    """A fresh toy environment and generator per case, so every run sees the same draws."""
    from course_lib.lr.toy_reach import Reach1DEnv

    return answer(Reach1DEnv(cfg), q, eps, np.random.default_rng(rng_seed), env_seed, steps)


def _same_episode(received, expected) -> bool:
    try:
        actions, cost, outcome = received
        a = np.asarray(actions)
        e_actions, e_cost, e_outcome = expected
        return (
            a.shape == e_actions.shape
            and bool(np.all(a == e_actions))
            and bool(np.isclose(float(cost), e_cost, rtol=1e-9, atol=1e-12))
            and int(outcome) == e_outcome
        )
    except (TypeError, ValueError):
        return False


def _episode_wrong(argmax=False, explore_if_above=False, reward=False, no_stop=False, goal=False):
    def episode(env, q_values, epsilon, rng, seed, max_steps):
        obs, _ = env.reset(seed=seed)
        actions, total, outcome = [], 0.0, nfq.CONTINUE
        for _ in range(max_steps):
            q = np.asarray(q_values(obs), float)
            u = rng.random() if epsilon > 0.0 else 1.0
            explore = (u >= epsilon) if explore_if_above and epsilon > 0.0 else (u < epsilon)
            a = int(rng.integers(len(q))) if explore else int(q.argmax() if argmax else q.argmin())
            obs, r, terminated, truncated, info = env.step(a)
            actions.append(a)
            total += r if reward else -r
            outcome = nfq.GOAL if (goal and terminated) else nfq.outcome_from_info(terminated, info)
            if (terminated and not no_stop) or truncated or obs is None:
                break
            if no_stop and terminated:
                obs, _ = env.reset(seed=seed)  # carries on as if nothing had ended
        return np.asarray(actions, int), total, outcome

    return episode


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_epsilon_greedy_episode,
    forbid=("course_lib.core.nfq.run_episode",),
    wrong=[
        lambda: _episode_wrong(argmax=True),  # greedy on rewards: argmax of a cost
        lambda: _episode_wrong(explore_if_above=True),  # explores with probability 1 − ε
        lambda: _episode_wrong(reward=True),  # sums rewards, not costs
        lambda: _episode_wrong(no_stop=True),  # does not stop when the episode terminates
        lambda: _episode_wrong(goal=True),  # every termination read as the goal
    ],
)
def check_epsilon_greedy_episode(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(env, q_values, epsilon, rng, seed, max_steps)`` → (actions, cost, outcome)."""
    func = answer if not callable(answer) else (lambda *args: _run_on_toy(answer, *args))
    return grading.check_function(
        "epsilon_greedy_episode",
        func,
        _episode_cases(),
        _same_episode,
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 5. one NFQ iteration


def reference_nfq_iteration(q, data, episode, fit, gamma):
    """One NFQ iteration (Riedmiller 2005, Fig. 1; LR §VI-A,C): store the new episode's
    transitions (``episode`` None: an offline update), build the pattern set from Q_k = ``q``
    over *every* stored transition (failures bootstrap from their own state, goals are
    terminal, targets clipped to the sigmoid's [0, 1]) and hand it to
    ``fit(states, actions, targets)``; return the stored transitions."""
    data = data if episode is None else data.extend(episode)
    succ = reference_virtual_successors(data.states, data.next_states, data.outcomes)
    y = reference_pattern_targets(q.all_actions(succ), data.costs, data.outcomes, gamma)
    fit(data.states, data.actions, np.clip(y, 0.0, 1.0))
    return data


def _transitions(rng, n: int, failures: int, goals: int) -> nfq.Transitions:
    """``n`` random 1-D transitions of the toy's shape with some failures and goals."""
    s = rng.uniform(-0.9, 0.9, (n, 1))
    outcomes = np.full(n, nfq.CONTINUE)
    which = rng.permutation(n)
    outcomes[which[:failures]] = nfq.FAILURE
    outcomes[which[failures : failures + goals]] = nfq.GOAL
    s2 = np.clip(s + rng.choice([-0.15, 0.0, 0.15], (n, 1)), -1, 1)
    s2[outcomes == nfq.FAILURE] = np.nan
    costs = np.where(outcomes == nfq.GOAL, 0.0, 0.01)
    return nfq.Transitions(s, rng.integers(3, size=n), costs, s2, outcomes)


def _iteration_spec(seed: int, stored: int, new: int | None, gamma: float, scale: float):
    """A case's inputs, rebuilt fresh for every run: a Q-function whose outputs ``scale``
    (> 1 pushes targets above the sigmoid's range), stored data and a new episode (or None)."""

    class Scaled(q_mlp.QFunction):
        def all_actions(self, states):
            return scale * super().all_actions(states)

    rng = grading.case_rng(seed)
    q = Scaled(q_mlp.one_hot_actions(3), np.array([-1.0]), np.array([1.0]), (5,), seed=seed)
    data = _transitions(rng, stored, 2, 1) if stored else nfq.Transitions.empty(1)
    episode = None if new is None else _transitions(rng, new, 1, 1)
    return q, data, episode, gamma


def _run_iteration(answer, seed, stored, new, gamma, scale):
    """Run ``answer`` with a fit that records its pattern set; returns what was stored and
    every fit's (states, actions, targets)."""
    q, data, episode, gamma = _iteration_spec(seed, stored, new, gamma, scale)
    fits: list[tuple] = []

    def fit(states, actions, targets):
        fits.append(tuple(np.array(v, float) for v in (states, actions, targets)))

    out = answer(q, data, episode, fit, gamma)
    stored_rows = (len(out), np.asarray(out.states, float), np.asarray(out.actions, float))
    return stored_rows, fits


def _iteration_cases() -> list[Case]:
    spec = [
        (1, 6, 5, 1.0, 1.0, "stored data and a new episode"),
        (2, 0, 7, 1.0, 1.0, "the first iteration: nothing stored yet"),
        (3, 9, None, 1.0, 1.0, "an offline update (episode None)"),
        (4, 5, 4, 0.9, 1.0, "γ = 0.9"),
        (5, 6, 3, 1.0, 3.0, "targets above 1 (clipped)"),
    ]
    return [
        Case(args[:5], _run_iteration(reference_nfq_iteration, *args[:5]), args[5]) for args in spec
    ]


def _same_iteration(received, expected) -> bool:
    try:
        (n, states, actions), fits = received
        (e_n, e_states, e_actions), e_fits = expected
        if n != e_n or not (
            np.array_equal(states, e_states) and np.array_equal(actions, e_actions)
        ):
            return False
        if len(fits) != len(e_fits):
            return False
        return all(
            a.shape == b.shape and np.allclose(a, b, rtol=1e-6, atol=1e-9)
            for got, want in zip(fits, e_fits, strict=True)
            for a, b in zip(got, want, strict=True)
        )
    except (TypeError, ValueError):
        return False


def _iteration_wrong(forget=False, terminal_failure=False, no_clip=False, no_store=False):
    def iteration(q, data, episode, fit, gamma):
        new = data if episode is None else data.extend(episode)
        rows = new if not forget or episode is None else episode
        o = rows.outcomes
        succ = np.where((o == nfq.FAILURE)[:, None], rows.states, rows.next_states)
        y = rows.costs + gamma * q.all_actions(np.nan_to_num(succ)).min(axis=1)
        y[o == nfq.GOAL] = rows.costs[o == nfq.GOAL]
        if terminal_failure:
            y[o == nfq.FAILURE] = rows.costs[o == nfq.FAILURE]
        fit(rows.states, rows.actions, y if no_clip else np.clip(y, 0.0, 1.0))
        return data if no_store else new

    return iteration


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_nfq_iteration,
    forbid=(
        "course_lib.core.nfq.targets",
        "course_lib.core.nfq_schedule.nfq_iteration",
        "course_lib.core.nfq.NFQ.update",
    ),
    wrong=[
        lambda: _iteration_wrong(forget=True),  # fits on the new episode only: no reuse
        lambda: _iteration_wrong(terminal_failure=True),  # failure ends at its step cost
        lambda: _iteration_wrong(no_clip=True),  # targets outside the sigmoid's range
        lambda: _iteration_wrong(no_store=True),  # the episode is never stored
    ],
)
def check_nfq_iteration(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(q, data, episode, fit, gamma)`` → the stored transitions, after one call of
    ``fit(states, actions, targets)`` on NFQ's pattern set."""
    func = answer if not callable(answer) else (lambda *args: _run_iteration(answer, *args))
    return grading.check_function(
        "nfq_iteration", func, _iteration_cases(), _same_iteration, show_inputs=False, quiet=quiet
    )
