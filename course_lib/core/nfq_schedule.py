"""LR §VI-C's training schedule around an NFQ iteration written elsewhere (Chapter 06's student).

:func:`run` alternates greedy and ε-greedy episodes on a Gymnasium environment (ε-greedy on the
current Q-function), hands each episode's transitions to ``iteration(q, data, episode, fit,
gamma) -> data``, then calls it ``offline_updates`` times more with ``episode=None``, and keeps
the weights of the last ``keep_policies`` Q-functions. The iteration stores the episode, builds
NFQ's pattern set from Q_k and calls ``fit(states, actions, targets)``, which makes Q_{k+1}:
Rprop on those patterns, from the initial weights with ``fresh_fit`` and with the last
``hint_to_goal`` goal states added at target 0 for every action (the course's two departures,
:mod:`course_lib.core.nfq`), on the fused kernel (``QFunction.fit``) or, given ``step``, with
an Rprop step rule on numpy arrays (Chapter 05's, :mod:`course_lib.core.step_training`).

With :func:`nfq_iteration` (the library's iteration) :func:`run` makes the same draws and the
same fits as :func:`course_lib.core.nfq.train`: the same bits (``tests/test_nfq_schedule.py``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from course_lib.core import nfq, validate
from course_lib.core.q_mlp import QFunction
from course_lib.core.step_training import StepRule, train_with_step

if TYPE_CHECKING:
    import gymnasium as gym

Fit = Callable[[np.ndarray, np.ndarray, np.ndarray], Any]
Iteration = Callable[..., nfq.Transitions]


def nfq_iteration(
    q: QFunction,
    data: nfq.Transitions,
    episode: nfq.Transitions | None,
    fit: Fit,
    gamma: float = 1.0,
    failure_cost: float | None = None,
) -> nfq.Transitions:
    """One NFQ iteration (Riedmiller 2005, Fig. 1): store ``episode`` (None: an offline update),
    the pattern set from Q_k = ``q`` (:func:`course_lib.core.nfq.targets`: LR's virtual
    self-transition, or with ``failure_cost`` a terminal failure), ``fit`` to it; returns the
    stored transitions."""
    data = data if episode is None else data.extend(episode)
    fit(data.states, data.actions, nfq.targets(q, data, gamma, failure_cost))
    return data


@dataclass
class ScheduleResult:
    """What :func:`run` returns: the Q-function, every stored transition, the kept weights (the
    last ``keep_policies`` Q-functions, oldest first) and one log row per episode."""

    q: QFunction
    transitions: nfq.Transitions
    policies: list[dict[str, np.ndarray]]
    episodes: list[dict]


def _fitter(
    q: QFunction,
    config: nfq.NFQConfig,
    initial: dict[str, torch.Tensor],
    goals: list[np.ndarray | None],
    step: StepRule | None,
) -> Fit:
    """The ``fit(states, actions, targets)`` handed to an iteration (see the module's doc)."""

    def fit(states: np.ndarray, actions: np.ndarray, targets: np.ndarray) -> np.ndarray:
        y = validate.array(targets, "targets").reshape(-1)
        x = q.inputs(states, actions)
        if len(y) != len(x):
            raise ValueError(f"targets has {len(y)} values for {len(x)} (state, action) pairs")
        if config.fresh_fit:
            q.model.load_state_dict(initial)
        g = goals[0]
        if g is not None and len(g):
            a = np.tile(np.arange(q.n_actions), len(g))
            x = torch.cat([x, q.inputs(np.repeat(g, q.n_actions, axis=0), a)])
            y = np.concatenate([y, np.zeros(len(a))])
        yt = torch.as_tensor(y, dtype=torch.float32)
        if step is None:
            return q.fit(x, yt, config.rprop)
        return train_with_step(q.model, x, yt.reshape(-1, 1), step, config.rprop)

    return fit


def run(
    env: gym.Env,
    q: QFunction,
    iteration: Iteration,
    config: nfq.NFQConfig,
    seed: int = 0,
    step: StepRule | None = None,
    on_update: Callable[[int, QFunction], Any] | None = None,
    progress: Callable[..., Any] | None = None,
) -> ScheduleResult:
    """``config``'s schedule (LR §VI-C: ``episodes`` alternating greedy / ε-greedy episodes,
    each followed by one call of ``iteration``, then ``offline_updates`` calls on the stored
    data) with ``iteration(q, data, episode, fit, gamma) -> data``; ``on_update(k, q)`` after
    the k-th call (1, 2, …); ``progress`` wraps the two loops (e.g. ``tqdm.tqdm``).
    ValueError if the iteration does not return the stored transitions (an
    :class:`~course_lib.core.nfq.Transitions`)."""
    validate.function(iteration, "iteration", "(q, data, episode, fit, gamma) -> data")
    if not isinstance(q, QFunction):
        raise validate.ArgumentTypeError(f"q must be an nfq.QFunction, got {q!r}")
    if not isinstance(config, nfq.NFQConfig):
        raise validate.ArgumentTypeError(f"config must be an NFQConfig, got {config!r}")
    rng = np.random.default_rng(validate.seed(seed))
    wrap = progress or (lambda r, **_: r)
    initial = {k: v.clone() for k, v in q.model.state_dict().items()}
    goals: list[np.ndarray | None] = [None]
    fit = _fitter(q, config, initial, goals, step)
    data = nfq.Transitions.empty(q.state_dim)
    kept: deque[dict[str, np.ndarray]] = deque(maxlen=config.keep_policies)
    log: list[dict] = []
    updates = 0

    def call(episode: nfq.Transitions | None) -> nfq.Transitions:
        nonlocal updates
        out = iteration(q, data, episode, fit, config.gamma)
        if not isinstance(out, nfq.Transitions):
            raise ValueError(
                f"the iteration must return the stored transitions, got {type(out).__name__}"
            )
        updates += 1
        kept.append(q.weights())
        if on_update is not None:
            on_update(updates, q)
        return out

    def act(s: np.ndarray, eps: float) -> int:
        if eps > 0.0 and rng.random() < eps:
            return int(rng.integers(q.n_actions))
        return int(q.greedy(s)[0])

    for i in wrap(range(config.episodes), desc="NFQ episodes"):
        eps = 0.0 if i % 2 == 0 else config.epsilon  # LR §VI-C: greedy and ε-greedy alternate

        def policy(s: np.ndarray, eps: float = eps) -> int:
            return act(s, eps)

        ep = nfq.run_episode(env, policy, seed=int(rng.integers(2**31)), max_steps=config.max_steps)
        goals[0] = _goal_states(data.extend(ep.transitions), config.hint_to_goal)
        data = call(ep.transitions)
        log.append(nfq.episode_record(i, eps == 0.0, ep, len(data)))
    goals[0] = _goal_states(data, config.hint_to_goal)
    for _ in wrap(range(config.offline_updates), desc="NFQ offline updates"):
        data = call(None)
    return ScheduleResult(q, data, list(kept), log)


def _goal_states(data: nfq.Transitions, n: int) -> np.ndarray | None:
    """The last ``n`` goal states reached in ``data`` (None when n = 0)."""
    return data.next_states[data.outcomes == nfq.GOAL][-n:] if n else None
