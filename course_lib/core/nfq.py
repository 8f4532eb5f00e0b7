"""Neural Fitted Q Iteration (Riedmiller 2005; LR §V, §VI-A, §VI-C), independent of any robot.

NFQ stores every transition (s, a, c, s') it has seen and, at each iteration k, fits a Q-MLP to
the whole pattern set

    input (s, a)  →  target  c + γ · min_b Q_k(s', b)          (Riedmiller 2005, Fig. 1)

with full-batch Rprop. Two kinds of transition end that recursion:

- into a goal state (S⁺): terminal, target = c (LR's cost is 0 there, LR §VI-A);
- into a failure state (S⁻): LR §VI-A replaces the observed transition by a *virtual* one from
  the predecessor state to itself, target = c + γ · min_b Q_k(s, b). Riedmiller 2005 instead
  makes failure terminal with a high cost; set :attr:`NFQConfig.failure_cost` for that variant.

The Q-MLP and its Rprop fit are :mod:`course_lib.core.q_mlp`'s (``nfq.QFunction``, ``nfq.MeanQ``
and ``nfq.one_hot_actions`` are the same names, as Chapter 06 uses them); saved policies are
read and written by :mod:`course_lib.core.saved_policies`.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from course_lib.core import validate
from course_lib.core.nets import RpropConfig

# nfq.MeanQ and nfq.one_hot_actions as Chapter 06 names them
from course_lib.core.q_mlp import MeanQ as MeanQ
from course_lib.core.q_mlp import QFunction, directions_3d
from course_lib.core.q_mlp import one_hot_actions as one_hot_actions
from course_lib.core.threads import set_count as set_torch_threads

if TYPE_CHECKING:
    import gymnasium as gym

CONTINUE, GOAL, FAILURE = 0, 1, 2  # what a transition's successor state s' is


@dataclass(frozen=True)
class NFQConfig:
    """NFQ settings; defaults are LR §VI-C's."""

    hidden: tuple[int, ...] = (20, 20)  # LR §VI-C: two hidden layers of 20 sigmoid units
    output: str | None = "sigmoid"  # Riedmiller 2005: Q in (0, 1), targets clipped to [0, 1]
    rprop: RpropConfig = RpropConfig(epochs=300)  # LR §VI-C: 300 Rprop epochs per update, Δ0 0.1
    gamma: float = 1.0  # no discounting: the per-step cost already prefers short paths
    epsilon: float = 0.2  # LR §VI-C: exploration rate of the ε-greedy episodes
    episodes: int = 300  # LR §VI-C: interaction episodes, each followed by one update
    offline_updates: int = 1000  # LR §VI-C: updates on the stored data after interaction
    keep_policies: int = 10  # LR §VI-C: the last policies kept for evaluation
    max_steps: int = 100  # step limit of one episode (ours; 10 s at LR's 100 ms period)
    failure_cost: float | None = None  # None: LR's virtual self-transition; else terminal cost
    hint_to_goal: int = 0  # Riedmiller 2005's hint-to-goal: goal states added with target 0
    fresh_fit: bool = False  # fit each Q_{k+1} from the initial weights instead of from Q_k
    seed: int = 0  # initial weights of the Q-MLP

    def __post_init__(self) -> None:
        validate.counts(self.hidden, "hidden", low=1, min_length=1)
        if self.output not in ("sigmoid", None):
            raise ValueError(f"output must be 'sigmoid' or None (linear), got {self.output!r}")
        if not isinstance(self.rprop, RpropConfig):
            raise validate.ArgumentTypeError(f"rprop must be an RpropConfig, got {self.rprop!r}")
        validate.real(self.gamma, "gamma", low=0.0, high=1.0, open_low=True)
        validate.real(self.epsilon, "epsilon", low=0.0, high=1.0)
        validate.count(self.hint_to_goal, "hint_to_goal")
        for name in ("episodes", "offline_updates"):
            validate.count(getattr(self, name), name)
        for name in ("max_steps", "keep_policies"):
            validate.count(getattr(self, name), name, low=1)
        if self.failure_cost is not None:
            validate.real(self.failure_cost, "failure_cost (a cost ≥ 0, or None)", low=0.0)
        validate.flag(self.fresh_fit, "fresh_fit")
        validate.seed(self.seed)


@dataclass
class Transitions:
    """The stored experience: row i is (states[i], actions[i], costs[i], next_states[i]).

    ``outcomes[i]`` says what ``next_states[i]`` is: :data:`CONTINUE`, :data:`GOAL` or
    :data:`FAILURE` (for a failure, ``next_states[i]`` is ignored: there may be no observation).
    """

    states: np.ndarray
    actions: np.ndarray
    costs: np.ndarray
    next_states: np.ndarray
    outcomes: np.ndarray

    @classmethod
    def empty(cls, state_dim: int) -> Transitions:
        z = np.zeros((0, state_dim))
        return cls(z, np.zeros(0, int), np.zeros(0), z.copy(), np.zeros(0, np.int8))

    def __len__(self) -> int:
        return len(self.actions)

    def __post_init__(self) -> None:
        self.states = np.atleast_2d(validate.array(self.states, "states", finite=False))
        self.next_states = np.atleast_2d(
            validate.array(self.next_states, "next_states", finite=False)
        )
        self.actions = _indices(self.actions, "actions")
        self.costs = validate.array(self.costs, "costs", finite=False).reshape(-1)
        self.outcomes = _indices(self.outcomes, "outcomes").astype(np.int8)
        n = len(self.actions)
        for name in ("states", "next_states", "costs", "outcomes"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} rows, actions has {n}")
        if self.states.shape != self.next_states.shape:
            raise ValueError(
                f"states {self.states.shape} and next_states {self.next_states.shape} differ"
            )
        if not np.all(np.isin(self.outcomes, (CONTINUE, GOAL, FAILURE))):
            raise ValueError("outcomes must be CONTINUE (0), GOAL (1) or FAILURE (2)")
        live = self.outcomes != FAILURE
        if not (np.isfinite(self.states).all() and np.isfinite(self.costs).all()):
            raise ValueError("states and costs must be finite")
        if not np.isfinite(self.next_states[live]).all():
            raise ValueError("next_states must be finite except for failure transitions")

    def extend(self, other: Transitions) -> Transitions:
        """A new set holding these transitions followed by ``other``'s."""
        return Transitions(
            *(
                np.concatenate([getattr(self, k), getattr(other, k)])
                for k in ("states", "actions", "costs", "next_states", "outcomes")
            )
        )


def _indices(value: Any, name: str) -> np.ndarray:
    """``value`` as a flat int array of whole numbers ≥ 0 (0.7 is no action index)."""
    a = validate.array(value, name).reshape(-1)
    if np.any(a != np.round(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be whole numbers ≥ 0, got {np.asarray(value)!r}")
    return a.astype(int)


def targets(q: QFunction, batch: Transitions, gamma: float = 1.0, failure_cost=None) -> np.ndarray:
    """The NFQ pattern set's targets for every stored transition (Riedmiller 2005, Fig. 1).

    CONTINUE: c + γ min_b Q(s', b); GOAL: c (terminal); FAILURE: c + γ min_b Q(s, b), LR §VI-A's
    virtual self-transition — or, with ``failure_cost`` set, the terminal target ``failure_cost``.
    With a sigmoid output the targets are clipped to its range [0, 1] (Riedmiller 2005).
    """
    if not isinstance(batch, Transitions):
        raise validate.ArgumentTypeError(f"batch must be a Transitions, got {type(batch).__name__}")
    validate.real(gamma, "gamma", low=0.0, high=1.0, open_low=True)
    if failure_cost is not None:
        validate.real(failure_cost, "failure_cost (a finite cost, or None)")
    if len(batch) == 0:
        return np.zeros(0)
    successor = np.where((batch.outcomes == FAILURE)[:, None], batch.states, batch.next_states)
    v_next = q.all_actions(successor).min(axis=1)
    y = batch.costs + gamma * v_next
    y[batch.outcomes == GOAL] = batch.costs[batch.outcomes == GOAL]
    if failure_cost is not None:
        y[batch.outcomes == FAILURE] = failure_cost
    return np.clip(y, 0.0, 1.0) if q.output == "sigmoid" else y


class NFQ:
    """The learner: a Q-function, the NFQ update, and ε-greedy action selection."""

    def __init__(
        self,
        actions: np.ndarray,
        low: np.ndarray,
        high: np.ndarray,
        config: NFQConfig = NFQConfig(),
    ):
        if not isinstance(config, NFQConfig):
            raise validate.ArgumentTypeError(f"config must be an NFQConfig, got {config!r}")
        self.config = config
        self.q = QFunction(actions, low, high, config.hidden, config.seed, config.output)
        self._initial = {k: v.clone() for k, v in self.q.model.state_dict().items()}
        self.updates = 0

    def update(self, batch: Transitions, goal_states: np.ndarray | None = None) -> np.ndarray:
        """One NFQ iteration: build the pattern set from Q_k, fit Q_{k+1} with Rprop.

        ``goal_states`` (Riedmiller 2005's hint-to-goal heuristic): every (goal state, action)
        pair joins the pattern set with target 0, the cost-to-go inside the goal region.
        With ``config.fresh_fit`` the fit starts from the initial weights, not from Q_k: over
        many warm-started fits of 300 Rprop epochs (Δmax 50) the weights can grow until the
        sigmoids saturate and Q ties over all actions, leaving the greedy action arbitrary.
        """
        if len(batch) == 0:
            raise ValueError("cannot update on an empty transition set")
        y = targets(self.q, batch, self.config.gamma, self.config.failure_cost)
        x = self.q.inputs(batch.states, batch.actions)
        if self.config.fresh_fit:
            self.q.model.load_state_dict(self._initial)
        if goal_states is not None and len(goal_states):
            g = np.atleast_2d(goal_states)
            a = np.tile(np.arange(self.q.n_actions), len(g))
            x = torch.cat([x, self.q.inputs(np.repeat(g, self.q.n_actions, axis=0), a)])
            y = np.concatenate([y, np.zeros(len(a))])
        history = self.q.fit(x, torch.as_tensor(y, dtype=torch.float32), self.config.rprop)
        self.updates += 1
        return history

    def act(self, state: np.ndarray, rng: np.random.Generator, epsilon: float = 0.0) -> int:
        """ε-greedy: a uniformly random action with probability ε, else argmin_b Q(s, b)."""
        epsilon = validate.real(epsilon, "epsilon", low=0.0, high=1.0)
        if epsilon > 0.0 and rng.random() < epsilon:
            return int(rng.integers(self.q.n_actions))
        return int(self.q.greedy(state)[0])


# ---------------------------------------------------------------- episodes on an environment


def outcome_from_info(terminated: bool, info: dict) -> int:
    """Default classification of a step: not terminated → CONTINUE; ``info['outcome']`` of
    'failure' or 'lost' (the Jaco task's bowl out of view) → FAILURE; other terminations → GOAL."""
    if not terminated:
        return CONTINUE
    if info.get("outcome") in ("failure", "lost"):
        return FAILURE
    return GOAL


@dataclass
class Episode:
    """One episode's transitions and summary."""

    transitions: Transitions
    outcome: int  # outcome of the last step (CONTINUE if the step limit ended it)
    steps: int
    cost: float
    info: dict = field(default_factory=dict)


def run_episode(
    env: gym.Env,
    policy: Callable[[np.ndarray], int],
    seed: int | None = None,
    max_steps: int = 100,
    classify: Callable[[bool, dict], int] = outcome_from_info,
) -> Episode:
    """Run one episode of a Gymnasium environment; cost = −reward."""
    validate.function(policy, "policy", "state -> action index")
    max_steps = validate.count(max_steps, "max_steps", low=1)
    seed = None if seed is None else validate.seed(seed)
    obs, _ = env.reset(seed=seed)
    rows: list[tuple] = []
    outcome, total = CONTINUE, 0.0
    info: dict[str, Any] = {}
    for _ in range(max_steps):
        obs = np.asarray(obs, dtype=np.float64)
        a = int(policy(obs))
        nxt, reward, terminated, truncated, info = env.step(a)
        outcome = classify(bool(terminated), info)
        nxt_row = np.full_like(obs, np.nan) if outcome == FAILURE else np.asarray(nxt, float)
        rows.append((obs, a, -float(reward), nxt_row, outcome))
        total += -float(reward)
        obs = nxt
        if terminated or truncated:
            break
    columns = (np.asarray(col) for col in zip(*rows, strict=True))
    return Episode(Transitions(*columns), outcome, len(rows), total, info)


@dataclass
class TrainingResult:
    """What :func:`train` returns: the learner, all data, the kept policies, the episode log."""

    learner: NFQ
    transitions: Transitions
    policies: list[dict[str, np.ndarray]]  # weights of the last ``keep_policies`` Q-functions
    episodes: list[dict]  # per episode: greedy, steps, cost, outcome, transitions so far


def episode_record(index: int, greedy: bool, ep: Episode, transitions: int) -> dict:
    """One line of a training log: the episode, its kind, its length, cost and outcome, and the
    transitions stored after it."""
    return {
        "episode": index,
        "greedy": greedy,
        "steps": ep.steps,
        "cost": ep.cost,
        "outcome": ep.outcome,
        "transitions": transitions,
    }


def train(
    env: gym.Env,
    learner: NFQ,
    seed: int = 0,
    classify: Callable[[bool, dict], int] = outcome_from_info,
    progress: Callable[..., Any] | None = None,
    after_episode: Callable[[int, NFQ, list[dict]], Any] | None = None,
) -> TrainingResult:
    """LR §VI-C's schedule: alternate greedy and ε-greedy episodes, one NFQ update after each;
    then ``offline_updates`` updates on the stored data, keeping the last ``keep_policies``.
    ``after_episode(episodes so far, learner, log)`` is called after each episode's update (a
    learning curve's checkpoints); it must not change the learner.

    With ``hint_to_goal`` = n > 0, each update also gets the last n goal states reached
    (successors of GOAL transitions) as hint-to-goal patterns (Riedmiller 2005).

    ``progress`` wraps the episode and offline-update ranges (e.g. ``tqdm.tqdm``).
    """
    if not isinstance(learner, NFQ):
        raise validate.ArgumentTypeError(f"learner must be an NFQ, got {learner!r}")
    cfg = learner.config
    rng = np.random.default_rng(validate.seed(seed))
    wrap = progress or (lambda r, **_: r)
    data = Transitions.empty(learner.q.state_dim)
    log: list[dict] = []
    kept: deque[dict[str, np.ndarray]] = deque(maxlen=cfg.keep_policies)
    for i in wrap(range(cfg.episodes), desc="NFQ episodes"):
        eps = 0.0 if i % 2 == 0 else cfg.epsilon  # LR §VI-C: greedy and ε-greedy alternate

        def policy(s: np.ndarray, eps: float = eps) -> int:
            return learner.act(s, rng, eps)

        ep = run_episode(
            env,
            policy,
            seed=int(rng.integers(2**31)),
            max_steps=cfg.max_steps,
            classify=classify,
        )
        data = data.extend(ep.transitions)
        learner.update(data, _goal_states(data, cfg.hint_to_goal))
        kept.append(learner.q.weights())
        log.append(episode_record(i, eps == 0.0, ep, len(data)))
        if after_episode is not None:
            after_episode(i + 1, learner, log)
    goals = _goal_states(data, cfg.hint_to_goal)
    for _ in wrap(range(cfg.offline_updates), desc="NFQ offline updates"):
        learner.update(data, goals)
        kept.append(learner.q.weights())
    return TrainingResult(learner, data, list(kept), log)


def _goal_states(data: Transitions, n: int) -> np.ndarray | None:
    """The last ``n`` goal states reached in ``data`` (None when n = 0)."""
    return data.next_states[data.outcomes == GOAL][-n:] if n else None


def config_dict(config: NFQConfig) -> dict:
    """The config as plain JSON-serialisable values (for artifacts' metadata)."""
    return json.loads(json.dumps(asdict(config)))


def bench(transitions: int = 15_000) -> dict[str, float]:
    """``python -m course_lib bench``: one NFQ iteration (pattern set + 300 Rprop epochs) on
    ``transitions`` random transitions of the SRC's shape (6-D state, 27 actions), 1 thread."""
    import time

    set_torch_threads(1)
    rng = np.random.default_rng(0)
    low, high = np.array([-1, -1, -1, 0.05, -0.1, -0.1]), np.array([1, 1, 1, 0.25, 0.1, 0.1])
    s = rng.uniform(low, high, (transitions, 6))
    outcomes = rng.choice([CONTINUE, GOAL, FAILURE], transitions, p=[0.9, 0.05, 0.05])
    costs = np.full(transitions, 0.01)
    batch = Transitions(s, rng.integers(27, size=transitions), costs, s[::-1].copy(), outcomes)
    learner = NFQ(directions_3d(), low, high)
    t0 = time.perf_counter()
    targets(learner.q, batch)
    t1 = time.perf_counter()
    learner.update(batch)
    t2 = time.perf_counter()
    return {"nfq_iteration_s": t2 - t1, "nfq_targets_ms": 1e3 * (t1 - t0)}
