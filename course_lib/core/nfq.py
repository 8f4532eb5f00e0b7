"""Neural Fitted Q Iteration (Riedmiller 2005; LR §V, §VI-A, §VI-C), independent of any robot.

NFQ stores every transition (s, a, c, s') it has seen and, at each iteration k, fits a Q-MLP to
the whole pattern set

    input (s, a)  →  target  c + γ · min_b Q_k(s', b)          (Riedmiller 2005, Fig. 1)

with full-batch Rprop. Two kinds of transition end that recursion:

- into a goal state (S⁺): terminal, target = c (LR's cost is 0 there, LR §VI-A);
- into a failure state (S⁻): LR §VI-A replaces the observed transition by a *virtual* one from
  the predecessor state to itself, target = c + γ · min_b Q_k(s, b). Riedmiller 2005 instead
  makes failure terminal with a high cost; set :attr:`NFQConfig.failure_cost` for that variant.

Rprop: ``torch.optim.Rprop`` is iRprop− and starts from a step of ``lr`` (torch's default 0.01);
the papers' Rprop starts at Δ0 = 0.1, so :class:`NFQConfig` sets ``rprop.lr = 0.1`` deliberately.
The Q-MLP is float32 (the targets need no more) and the minimum over actions is one batched
forward pass over every (state, action) pair.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import torch

from course_lib.core import artifacts, fused_rprop
from course_lib.core.nets import RpropConfig, mlp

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
        if not self.hidden or any(int(h) < 1 for h in self.hidden):
            raise ValueError(f"hidden must be ≥ 1 positive layer widths, got {self.hidden}")
        if self.output not in ("sigmoid", None):
            raise ValueError(f"output must be 'sigmoid' or None (linear), got {self.output!r}")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must lie in (0, 1], got {self.gamma}")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must lie in [0, 1], got {self.epsilon}")
        if self.hint_to_goal < 0:
            raise ValueError(f"hint_to_goal must be ≥ 0, got {self.hint_to_goal}")
        for name in ("episodes", "offline_updates", "max_steps", "keep_policies"):
            if getattr(self, name) < (1 if name in ("max_steps", "keep_policies") else 0):
                raise ValueError(f"{name} must be ≥ 1, got {getattr(self, name)}")
        if self.failure_cost is not None and not np.isfinite(self.failure_cost):
            raise ValueError(f"failure_cost must be finite or None, got {self.failure_cost}")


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
        self.states = np.atleast_2d(np.asarray(self.states, dtype=np.float64))
        self.next_states = np.atleast_2d(np.asarray(self.next_states, dtype=np.float64))
        self.actions = np.asarray(self.actions, dtype=int).reshape(-1)
        self.costs = np.asarray(self.costs, dtype=np.float64).reshape(-1)
        self.outcomes = np.asarray(self.outcomes, dtype=np.int8).reshape(-1)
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


def one_hot_actions(n: int) -> np.ndarray:
    """Action encodings for an action set without geometry: the n unit vectors."""
    if n < 1:
        raise ValueError(f"n must be ≥ 1, got {n}")
    return np.eye(n)


def directions_3d() -> np.ndarray:
    """LR §VI-A's 27 actions {−1, 0, 1}³; row i is action i = 9(a_x + 1) + 3(a_y + 1) + (a_z + 1),
    the order of :mod:`course_lib.lr.env` (13 is "stay")."""
    g = np.array([-1.0, 0.0, 1.0])
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


class GreedyQ:
    """What every Q-function here offers a controller: ``actions``, the state scaling
    ``low``/``high``, ``all_actions(states)`` and the greedy policy derived from it."""

    actions: np.ndarray
    low: np.ndarray
    high: np.ndarray
    metadata: dict

    @property
    def state_dim(self) -> int:
        return len(self.low)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    def all_actions(self, states: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def greedy(self, states: np.ndarray) -> np.ndarray:
        """argmin_b Q(s, b) per state (LR §V): the greedy policy's action indices."""
        return np.argmin(self.all_actions(states), axis=1)


class QFunction(GreedyQ):
    """Q(s, a) as an MLP on (scaled state, action encoding) with sigmoid hidden layers.

    ``actions`` (n_actions × k) are the encodings fed to the network; ``low``/``high`` map each
    state component linearly onto [−1, 1] (fixed, so the network's input means the same in
    every iteration).
    """

    def __init__(
        self,
        actions: np.ndarray,
        low: np.ndarray,
        high: np.ndarray,
        hidden: Sequence[int] = (20, 20),
        seed: int = 0,
        output: str | None = "sigmoid",
    ):
        self.actions = np.atleast_2d(np.asarray(actions, dtype=np.float64))
        self.low = np.asarray(low, dtype=np.float64).reshape(-1)
        self.high = np.asarray(high, dtype=np.float64).reshape(-1)
        if self.low.shape != self.high.shape or not np.all(self.high > self.low):
            raise ValueError("low and high must have one entry per state component, high > low")
        if not (np.isfinite(self.low).all() and np.isfinite(self.high).all()):
            raise ValueError("low and high must be finite")
        self.hidden = tuple(int(h) for h in hidden)
        self.output = output
        sizes = [self.state_dim + self.actions.shape[1], *self.hidden, 1]
        self.model = mlp(sizes, hidden="sigmoid", output=output, seed=seed).float()
        self._actions_t = torch.as_tensor(self.actions, dtype=torch.float32)
        self.metadata = {}  # filled by load_policy

    def scale(self, states: np.ndarray) -> torch.Tensor:
        """States mapped onto [−1, 1] per component, as a float32 tensor."""
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        if s.shape[1] != self.state_dim:
            raise ValueError(f"states must have {self.state_dim} columns, got {s.shape[1]}")
        if not np.isfinite(s).all():
            raise ValueError("states contain non-finite values")
        return torch.as_tensor(2.0 * (s - self.low) / (self.high - self.low) - 1.0).float()

    def inputs(self, states: np.ndarray, actions: np.ndarray) -> torch.Tensor:
        """The network inputs (scaled s, encoding of a) for paired states and action indices."""
        a = np.asarray(actions, dtype=int).reshape(-1)
        if np.any((a < 0) | (a >= self.n_actions)):
            raise ValueError(f"action indices must lie in [0, {self.n_actions})")
        return torch.cat([self.scale(states), self._actions_t[a]], dim=1)

    def all_actions(self, states: np.ndarray) -> np.ndarray:
        """Q(s, b) for every state and every action b: shape (n_states, n_actions).

        One pass: the first layer is linear, so W·(s, b) = W_s·s + W_b·b is formed by
        broadcasting the (n_states × h) and (n_actions × h) halves instead of tiling inputs.
        """
        with torch.no_grad():
            return self._all_actions(self.scale(states)).numpy().astype(np.float64)

    def _all_actions(self, s: torch.Tensor) -> torch.Tensor:
        first, rest = cast(torch.nn.Linear, self.model[0]), self.model[1:]
        w_s, w_a = first.weight[:, : self.state_dim], first.weight[:, self.state_dim :]
        pre = (s @ w_s.T)[:, None, :] + (self._actions_t @ w_a.T + first.bias)[None, :, :]
        return rest(pre).squeeze(-1)

    def __call__(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Q(s_i, a_i) for paired rows."""
        with torch.no_grad():
            return self.model(self.inputs(states, actions)).numpy()[:, 0].astype(np.float64)

    def fit(self, x: torch.Tensor, y: torch.Tensor, config: RpropConfig) -> np.ndarray:
        """Full-batch Rprop (``torch.optim.Rprop``) on the mean squared error; returns the loss
        before each epoch.

        The fused C kernel of :mod:`course_lib.core.fused_rprop` runs the whole fit where a C
        compiler is available (about 3× faster on 10⁴ patterns); else :meth:`_fit_torch`.
        ``tests/test_nfq.py`` checks both against autograd and ``torch.optim.Rprop``.
        """
        lib = fused_rprop.library()
        if lib is None:
            return self._fit_torch(x, y, config)
        layers = [m for m in self.model if isinstance(m, torch.nn.Linear)]
        params = [p for layer in layers for p in (layer.weight, layer.bias)]
        flat = torch.nn.utils.parameters_to_vector(params).detach().numpy().copy()
        sizes = [layers[0].in_features, *(layer.out_features for layer in layers)]
        history = fused_rprop.fit(
            lib,
            sizes,
            flat,
            x.detach().numpy(),
            y.detach().numpy(),
            config.epochs,
            self.output == "sigmoid",
            config.lr,
            config.etas,
            config.step_sizes,
        )
        with torch.no_grad():
            torch.nn.utils.vector_to_parameters(torch.from_numpy(flat), params)
        return history.astype(np.float64)

    def _fit_torch(self, x: torch.Tensor, y: torch.Tensor, config: RpropConfig) -> np.ndarray:
        """:meth:`fit` as torch operations: the gradient back-propagated by hand (LR §V)
        through the sigmoid layers, feature-major (units × patterns), and Rprop stepping one
        flat vector holding every weight."""
        layers = [m for m in self.model if isinstance(m, torch.nn.Linear)]
        params = [p for layer in layers for p in (layer.weight, layer.bias)]
        flat = torch.cat([p.detach().reshape(-1) for p in params]).requires_grad_()
        flat.grad = torch.zeros_like(flat)
        w, g, at = [], [], 0
        for p in params:  # views of the flat vector and of its gradient, shaped like p
            w.append(flat.detach()[at : at + p.numel()].view(p.shape))
            g.append(flat.grad[at : at + p.numel()].view(p.shape))
            at += p.numel()
        opt = torch.optim.Rprop([flat], config.lr, config.etas, config.step_sizes)
        xt, yt = x.T.contiguous(), y.reshape(1, -1)
        n, last, patterns = len(layers), len(layers) - 1, xt.shape[1]
        sigmoid_out = self.output == "sigmoid"
        # every intermediate lives in a buffer allocated once: fresh 10⁴-column tensors each
        # epoch cost page faults (system time); the arithmetic, and so the result, is the same
        acts = [xt, *(torch.empty(layer.out_features, patterns) for layer in layers)]
        deltas = [torch.empty(layer.out_features, patterns) for layer in layers]
        err = torch.empty(1, patterns)
        d_sigmoid = torch.ops.aten.sigmoid_backward.grad_input  # δ·a·(1 − a) in one pass
        history = torch.empty(config.epochs)
        with torch.no_grad():
            for epoch in range(config.epochs):
                for i in range(n):  # forward: a_{l+1} = σ(W_l a_l + b_l), units × patterns
                    torch.addmm(w[2 * i + 1][:, None], w[2 * i], acts[i], out=acts[i + 1])
                    if i < last or sigmoid_out:
                        torch.sigmoid(acts[i + 1], out=acts[i + 1])
                torch.sub(acts[-1], yt, out=err)
                history[epoch] = err.pow(2).mean()
                delta = torch.mul(err, 2.0 / patterns, out=deltas[last])  # ∂E/∂output
                if sigmoid_out:
                    d_sigmoid(delta, acts[-1], grad_input=delta)
                for i in range(last, -1, -1):  # backward
                    torch.mm(delta, acts[i].T, out=g[2 * i])
                    torch.sum(delta, 1, out=g[2 * i + 1])
                    if i:
                        below = torch.mm(w[2 * i].T, delta, out=deltas[i - 1])
                        delta = d_sigmoid(below, acts[i], grad_input=below)
                opt.step()
            torch.nn.utils.vector_to_parameters(flat.detach(), params)
        return history.numpy().astype(np.float64)

    def weights(self) -> dict[str, np.ndarray]:
        """A copy of the parameters as float32 arrays (what a saved policy holds)."""
        return {k: v.detach().numpy().copy() for k, v in self.model.state_dict().items()}

    def load_weights(self, weights: dict[str, np.ndarray]) -> None:
        self.model.load_state_dict({k: torch.as_tensor(np.asarray(v)) for k, v in weights.items()})


class MeanQ(GreedyQ):
    """Acts greedily on the mean of several Q-functions' values (ours, not LR's).

    The policies of consecutive NFQ iterations can differ a lot (LR §VI-D: performance
    "fluctuating around the optimum"); averaging the last few Q-functions' values before the
    argmin smooths that out, as Averaged-DQN (Anschel et al. 2017) does for its targets.
    """

    def __init__(self, members: Sequence[QFunction]):
        if not members:
            raise ValueError("MeanQ needs at least one Q-function")
        first = members[0]
        for m in members[1:]:
            pairs = ((m.actions, first.actions), (m.low, first.low), (m.high, first.high))
            if not all(np.array_equal(a, b) for a, b in pairs):
                raise ValueError("MeanQ's members must share actions and state scaling")
        self.members = list(members)
        self.actions, self.low, self.high = first.actions, first.low, first.high
        self.metadata = {}

    def all_actions(self, states: np.ndarray) -> np.ndarray:
        """The members' mean Q(s, b), shape (n_states, n_actions)."""
        return np.mean([m.all_actions(states) for m in self.members], axis=0)


def targets(q: QFunction, batch: Transitions, gamma: float = 1.0, failure_cost=None) -> np.ndarray:
    """The NFQ pattern set's targets for every stored transition (Riedmiller 2005, Fig. 1).

    CONTINUE: c + γ min_b Q(s', b); GOAL: c (terminal); FAILURE: c + γ min_b Q(s, b), LR §VI-A's
    virtual self-transition — or, with ``failure_cost`` set, the terminal target ``failure_cost``.
    With a sigmoid output the targets are clipped to its range [0, 1] (Riedmiller 2005).
    """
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


def train(
    env: gym.Env,
    learner: NFQ,
    seed: int = 0,
    classify: Callable[[bool, dict], int] = outcome_from_info,
    progress: Callable[..., Any] | None = None,
) -> TrainingResult:
    """LR §VI-C's schedule: alternate greedy and ε-greedy episodes, one NFQ update after each;
    then ``offline_updates`` updates on the stored data, keeping the last ``keep_policies``.

    With ``hint_to_goal`` = n > 0, each update also gets the last n goal states reached
    (successors of GOAL transitions) as hint-to-goal patterns (Riedmiller 2005).

    ``progress`` wraps the episode and offline-update ranges (e.g. ``tqdm.tqdm``).
    """
    cfg = learner.config
    rng = np.random.default_rng(seed)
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
        log.append(
            {
                "episode": i,
                "greedy": eps == 0.0,
                "steps": ep.steps,
                "cost": ep.cost,
                "outcome": ep.outcome,
                "transitions": len(data),
            }
        )
    goals = _goal_states(data, cfg.hint_to_goal)
    for _ in wrap(range(cfg.offline_updates), desc="NFQ offline updates"):
        learner.update(data, goals)
        kept.append(learner.q.weights())
    return TrainingResult(learner, data, list(kept), log)


def _goal_states(data: Transitions, n: int) -> np.ndarray | None:
    """The last ``n`` goal states reached in ``data`` (None when n = 0)."""
    return data.next_states[data.outcomes == GOAL][-n:] if n else None


# ---------------------------------------------------------------- saved policies


def save_policy(path: str | Path, q: QFunction | MeanQ, metadata: dict | None = None) -> Path:
    """Write a Q-function (weights, action encodings, state scaling, metadata) as ``.npz``;
    a :class:`MeanQ` stores each member's weights (``w0_…``, ``w1_…``, …)."""
    members = q.members if isinstance(q, MeanQ) else [q]
    first = members[0]
    if any((m.hidden, m.output) != (first.hidden, first.output) for m in members):
        raise ValueError("a saved MeanQ's members must share hidden sizes and output")
    meta = {"hidden": list(first.hidden), "output": first.output, **(metadata or {})}
    if isinstance(q, MeanQ):
        meta["members"] = len(members)
        weights = {f"w{i}_{k}": v for i, m in enumerate(members) for k, v in m.weights().items()}
    else:
        weights = {f"w_{k}": v for k, v in q.weights().items()}
    arrays = {"actions": first.actions, "low": first.low, "high": first.high, **weights}
    return artifacts.save_npz(path, arrays, meta)


def load_policy(path: str | Path) -> QFunction | MeanQ:
    """Load a Q-function written by :func:`save_policy` (plain arrays, no pickle); an
    ArtifactError names the file when it is not one (a predictor, NaN weights, a bad zip).

    The result's ``greedy`` is the policy; ``.metadata`` holds what was saved.
    """
    with artifacts.open_npz(path, "Q-function policy", ["metadata", "actions", "low", "high"]) as f:
        meta = artifacts.metadata(f, ["hidden", "output"])
        prefixes = [f"w{i}_" for i in range(meta["members"])] if "members" in meta else ["w_"]
        members = []
        for prefix in prefixes:
            q = QFunction(f["actions"], f["low"], f["high"], meta["hidden"], output=meta["output"])
            weights = {
                k[len(prefix) :]: artifacts.array(f, k) for k in f.files if k.startswith(prefix)
            }
            q.load_weights(weights)
            members.append(q)
    policy: QFunction | MeanQ = MeanQ(members) if "members" in meta else members[0]
    policy.metadata = meta
    return policy


def config_dict(config: NFQConfig) -> dict:
    """The config as plain JSON-serialisable values (for artifacts' metadata)."""
    return json.loads(json.dumps(asdict(config)))


def bench(transitions: int = 15_000) -> dict[str, float]:
    """``python -m course_lib bench``: one NFQ iteration (pattern set + 300 Rprop epochs) on
    ``transitions`` random transitions of the SRC's shape (6-D state, 27 actions), 1 thread."""
    import time

    torch.set_num_threads(1)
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
