"""Small multilayer perceptrons and the two batch optimisers of the papers.

- :func:`train_rprop`: full-batch Rprop (LR §V) through ``torch.optim.Rprop``. torch's Rprop is
  iRprop− and starts from a step of ``lr`` (torch's default 0.01); the papers' Rprop
  (Riedmiller & Braun) starts at Δ0 = 0.1, so :class:`RpropConfig` sets ``lr=0.1`` deliberately.
- :func:`train_cg`: conjugate gradient (WH §III) with SciPy's ``minimize(method="CG")`` driven
  by torch gradients on the flattened parameter vector.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from scipy.optimize import minimize
from torch import nn

from course_lib.core import validate

ACTIVATIONS: dict[str, Callable[[], nn.Module]] = {
    "sigmoid": nn.Sigmoid,
    "tanh": nn.Tanh,
    "relu": nn.ReLU,
}


def mlp(
    sizes: Sequence[int],
    hidden: str = "sigmoid",
    output: str | None = None,
    seed: int | None = None,
) -> nn.Sequential:
    """An MLP with layer sizes ``sizes`` (e.g. ``[12, 100, 6]``), float64, seeded init."""
    sizes = validate.counts(sizes, "sizes", low=1)
    if len(sizes) < 2:
        raise ValueError(f"sizes must list ≥ 2 layer widths (input and output), got {list(sizes)}")
    validate.choice(hidden, "hidden", sorted(ACTIVATIONS))
    if output is not None:
        validate.choice(output, "output", sorted(ACTIVATIONS))
    seed = 0 if seed is None else validate.count(seed, "seed")
    gen = torch.Generator().manual_seed(seed)
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        lin = nn.Linear(int(a), int(b), dtype=torch.float64)
        bound = 1.0 / np.sqrt(a)  # torch's default init, drawn from our generator
        with torch.no_grad():
            lin.weight.uniform_(-bound, bound, generator=gen)
            lin.bias.uniform_(-bound, bound, generator=gen)
        layers.append(lin)
        if i < len(sizes) - 2:
            layers.append(ACTIVATIONS[hidden]())
    if output is not None:
        layers.append(ACTIVATIONS[output]())
    return nn.Sequential(*layers)


def as_tensor(
    x: np.ndarray | torch.Tensor, name: str = "input", shape: tuple | None = None
) -> torch.Tensor:
    """float64 tensor of finite real numbers, of ``shape`` if given (``validate.array``)."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return torch.as_tensor(validate.array(x, name, shape))


def _widths(model: nn.Module) -> tuple[int | None, int | None]:
    """(inputs, outputs) of a model whose first and last layers are ``nn.Linear``, else None."""
    if not isinstance(model, nn.Module):
        raise validate.ArgumentTypeError(f"model must be a torch nn.Module, got {model!r}")
    linear = [m for m in model.modules() if isinstance(m, nn.Linear)]
    return (linear[0].in_features, linear[-1].out_features) if linear else (None, None)


def _data(model: nn.Module, x, y) -> tuple[torch.Tensor, torch.Tensor]:
    """x (n, inputs) and y (n, outputs) as tensors; ValueError naming the mismatch.

    A target of shape (n,) against an (n, 1) output would broadcast to (n, n) and train on
    the wrong loss, so y must match the model's output exactly."""
    n_in, n_out = _widths(model)
    xt = as_tensor(x, "x", (None, n_in))
    yt = as_tensor(y, "y", (None, n_out))
    if xt.shape[0] != yt.shape[0]:
        raise ValueError(f"x has {xt.shape[0]} rows but y has {yt.shape[0]}")
    if xt.shape[0] == 0:
        raise ValueError("x and y hold no patterns: a fit needs at least one")
    return xt, yt


@dataclass(frozen=True)
class RpropConfig:
    """Rprop settings; defaults are Riedmiller & Braun's (LR §V cites them)."""

    epochs: int = 300
    lr: float = 0.1  # Δ0; torch's default would be 0.01
    etas: tuple[float, float] = (0.5, 1.2)  # η−, η+
    step_sizes: tuple[float, float] = (1e-6, 50.0)  # Δmin, Δmax

    def __post_init__(self) -> None:
        validate.count(self.epochs, "epochs")
        validate.positive(self.lr, "lr (initial step Δ0)")
        minus, plus = validate.reals(self.etas, "etas", 2, low=0.0, open_low=True)
        if not minus < 1.0 < plus:
            raise ValueError(f"etas must be (η−, η+) with 0 < η− < 1 < η+, got {self.etas}")
        low, high = validate.reals(self.step_sizes, "step_sizes", 2, low=0.0, open_low=True)
        if not low <= high:
            raise ValueError(
                f"step_sizes must be (Δmin, Δmax) with Δmin ≤ Δmax, got {self.step_sizes}"
            )


def train_rprop(
    model: nn.Module,
    x: np.ndarray | torch.Tensor,
    y: np.ndarray | torch.Tensor,
    config: RpropConfig = RpropConfig(),
    loss: str = "mse",
    weight: np.ndarray | torch.Tensor | None = None,
) -> np.ndarray:
    """Full-batch Rprop on (x, y); returns the loss before each epoch (length ``epochs``).

    x is (n, inputs), y (n, outputs) exactly; ``weight`` (per pattern or per entry) must
    broadcast to y's shape."""
    if not isinstance(config, RpropConfig):
        raise validate.ArgumentTypeError(f"config must be an RpropConfig, got {config!r}")
    validate.choice(loss, "loss", ["mse", "bce"])
    xt, yt = _data(model, x, y)
    if loss == "bce" and not bool(((yt >= 0) & (yt <= 1)).all()):
        raise ValueError("y must lie in [0, 1] for loss='bce'")
    wt = None if weight is None else as_tensor(weight, "weight")
    if wt is not None and np.broadcast_shapes(wt.shape, yt.shape) != tuple(yt.shape):
        raise ValueError(f"weight (shape {tuple(wt.shape)}) must broadcast to y {tuple(yt.shape)}")
    opt = torch.optim.Rprop(model.parameters(), config.lr, config.etas, config.step_sizes)
    history = np.empty(config.epochs)
    for epoch in range(config.epochs):
        opt.zero_grad()
        out = model(xt)
        if epoch == 0 and out.shape != yt.shape:
            raise ValueError(
                f"y has shape {tuple(yt.shape)} but the model outputs {tuple(out.shape)}"
            )
        if loss == "mse":
            err = (out - yt) ** 2
        else:
            err = nn.functional.binary_cross_entropy(
                out.clamp(1e-7, 1 - 1e-7), yt, reduction="none"
            )
        value = (err * wt).mean() if wt is not None else err.mean()
        value.backward()
        opt.step()
        history[epoch] = value.item()
    return history


def train_cg(
    model: nn.Module,
    x: np.ndarray | torch.Tensor,
    y: np.ndarray | torch.Tensor,
    iterations: int = 280,
    callback: Callable[[int, float], None] | None = None,
) -> np.ndarray:
    """Conjugate gradient (SciPy) on the mean squared error; returns the loss per iteration.

    x is (n, inputs), y (n, outputs) exactly, as for :func:`train_rprop`."""
    iterations = validate.count(iterations, "iterations")
    if callback is not None:
        validate.function(callback, "callback", "(iteration, loss) -> None")
    xt, yt = _data(model, x, y)
    with torch.no_grad():
        out_shape = tuple(model(xt[:1]).shape)
    if out_shape[1:] != tuple(yt.shape[1:]):
        raise ValueError(
            f"y has {tuple(yt.shape)[1:]} per row but the model outputs {out_shape[1:]}"
        )
    params = list(model.parameters())
    history: list[float] = []

    def fun(theta: np.ndarray) -> tuple[float, np.ndarray]:
        torch.nn.utils.vector_to_parameters(torch.as_tensor(theta), params)
        for p in params:
            p.grad = None
        value = ((model(xt) - yt) ** 2).mean()
        value.backward()
        grad = torch.cat([p.grad.reshape(-1) for p in params if p.grad is not None])
        return value.item(), grad.numpy().copy()

    def record(theta: np.ndarray) -> None:
        value, _ = fun(theta)
        history.append(value)
        if callback is not None:
            callback(len(history), value)

    theta0 = torch.nn.utils.parameters_to_vector(params).detach().numpy().copy()
    result = minimize(
        fun,
        theta0,
        jac=True,
        method="CG",
        callback=record,
        options={"maxiter": iterations, "gtol": 1e-12},
    )
    torch.nn.utils.vector_to_parameters(torch.as_tensor(result.x), params)
    return np.asarray(history)


def predict(model: nn.Module, x: np.ndarray) -> np.ndarray:
    """Forward pass on numpy input (n, inputs) (no gradient), numpy output."""
    xt = as_tensor(x, "x", (None, _widths(model)[0]))
    with torch.no_grad():
        return model(xt).numpy()
