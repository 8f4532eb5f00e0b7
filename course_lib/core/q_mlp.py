"""The Q-MLP of NFQ (Riedmiller 2005; LR §V, §VI-C): Q(s, a) over a discrete action set, its
full-batch Rprop fit, and the greedy policy of one Q-function or of the mean of several.

Rprop: ``torch.optim.Rprop`` is iRprop− and starts from a step of ``lr`` (torch's default 0.01);
the papers' Rprop starts at Δ0 = 0.1, so :class:`course_lib.core.nfq.NFQConfig` sets
``rprop.lr = 0.1`` deliberately. The Q-MLP is float32 (the targets need no more) and the minimum
over actions is one batched forward pass over every (state, action) pair.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np
import torch

from course_lib.core import fused_rprop, validate
from course_lib.core.nets import RpropConfig, mlp


def one_hot_actions(n: int) -> np.ndarray:
    """Action encodings for an action set without geometry: the n unit vectors."""
    return np.eye(validate.count(n, "n", low=1))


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
        self.actions = np.atleast_2d(validate.array(actions, "actions"))
        self.low = validate.array(low, "low").reshape(-1)
        self.high = validate.array(high, "high").reshape(-1)
        if self.low.shape != self.high.shape or not np.all(self.high > self.low):
            raise ValueError("low and high must have one entry per state component, high > low")
        self.hidden = validate.counts(hidden, "hidden", low=1, min_length=1)
        validate.seed(seed)
        if output not in ("sigmoid", None):
            raise ValueError(f"output must be 'sigmoid' or None (linear), got {output!r}")
        self.output = output
        sizes = [self.state_dim + self.actions.shape[1], *self.hidden, 1]
        self.model = mlp(sizes, hidden="sigmoid", output=output, seed=seed).float()
        self._actions_t = torch.as_tensor(self.actions, dtype=torch.float32)
        self.metadata = {}  # filled by load_policy

    def scale(self, states: np.ndarray) -> torch.Tensor:
        """States mapped onto [−1, 1] per component, as a float32 tensor."""
        s = np.atleast_2d(validate.array(states, "states"))
        if s.ndim != 2 or s.shape[1] != self.state_dim:
            raise ValueError(f"states must have {self.state_dim} columns, got shape {s.shape}")
        return torch.as_tensor(2.0 * (s - self.low) / (self.high - self.low) - 1.0).float()

    def inputs(self, states: np.ndarray, actions: np.ndarray) -> torch.Tensor:
        """The network inputs (scaled s, encoding of a) for paired states and action indices."""
        a = validate.array(actions, "actions").reshape(-1)
        if np.any(a != np.round(a)):
            raise ValueError(f"actions must be action indices (whole numbers), got {actions!r}")
        a = a.astype(int)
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

    def fit(
        self, x: torch.Tensor, y: torch.Tensor, config: RpropConfig, threads: int | None = None
    ) -> np.ndarray:
        """Full-batch Rprop (``torch.optim.Rprop``) on the mean squared error; returns the loss
        before each epoch.

        The fused C kernel of :mod:`course_lib.core.fused_rprop` runs the whole fit where a C
        compiler is available (about 3× faster on 10⁴ patterns, on ``threads`` threads: None is
        ``fused_rprop.default_threads()``; the same bits at any count); else :meth:`_fit_torch`.
        ``tests/test_nfq.py`` checks both against autograd and ``torch.optim.Rprop``.
        """
        inputs = self.state_dim + self.actions.shape[1]
        x = torch.as_tensor(validate.array(_numpy(x), "x", (None, inputs)), dtype=torch.float32)
        y = torch.as_tensor(validate.array(_numpy(y), "y").reshape(-1), dtype=torch.float32)
        if len(x) < 1 or len(y) != len(x):
            raise ValueError(f"x and y must hold the same ≥ 1 patterns, got {len(x)} and {len(y)}")
        if not isinstance(config, RpropConfig):
            raise validate.ArgumentTypeError(f"config must be an RpropConfig, got {config!r}")
        if threads is not None:
            threads = validate.count(threads, "threads", low=1)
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
            threads,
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


def _numpy(value: object) -> object:
    """A tensor as a numpy array (detached); anything else unchanged."""
    return value.detach().numpy() if isinstance(value, torch.Tensor) else value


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
