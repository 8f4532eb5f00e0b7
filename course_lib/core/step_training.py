"""Full-batch training of a torch MLP driven by any Rprop-style step rule on numpy arrays.

Chapter 05's student writes one Rprop step, ``step(params, grad, prev_grad, step_sizes_now,
etas, step_sizes) -> (params, grad_to_remember, step_sizes_now)``; :func:`train_with_step`
runs it on a network, epoch by epoch: torch computes the full-batch gradient of the squared
error, the rule moves every weight. With the reference step it follows
:func:`course_lib.core.nets.train_rprop` (``torch.optim.Rprop``) to rounding.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from course_lib.core import validate
from course_lib.core.nets import RpropConfig, as_tensor

StepRule = Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]
DEFAULT = RpropConfig()  # Riedmiller & Braun's constants, 300 epochs


def train_with_step(
    model: nn.Module,
    x: np.ndarray | torch.Tensor,
    y: np.ndarray | torch.Tensor,
    step: StepRule,
    config: RpropConfig = DEFAULT,
) -> np.ndarray:
    """``config.epochs`` epochs of ``step`` on the mean squared error of ``model`` on (x, y);
    returns the loss before each epoch. The step starts from Δ0 = ``config.lr`` for every
    weight and a remembered gradient of 0, as ``torch.optim.Rprop`` does; ``config``'s
    ``etas`` and ``step_sizes`` are passed to it. ValueError if the rule returns arrays of the
    wrong shape or non-finite weights."""
    validate.function(step, "step", "(params, grad, prev_grad, step, etas, step_sizes) -> 3 arrays")
    if not isinstance(config, RpropConfig):
        raise validate.ArgumentTypeError(f"config must be an RpropConfig, got {config!r}")
    params = [p for p in model.parameters()]
    if not params:
        raise validate.ArgumentTypeError("model has no parameters to train")
    dtype = params[0].dtype
    xt, yt = as_tensor(x, "x").to(dtype), as_tensor(y, "y").to(dtype)
    flat = torch.nn.utils.parameters_to_vector(params).detach().numpy().astype(float)
    prev, delta = np.zeros_like(flat), np.full_like(flat, config.lr)
    history = np.empty(config.epochs)
    for epoch in range(config.epochs):
        for p in params:
            p.grad = None
        out = model(xt)
        if out.shape != yt.shape:
            raise ValueError(
                f"y has shape {tuple(yt.shape)} but the model outputs {tuple(out.shape)}"
            )
        loss = ((out - yt) ** 2).mean()
        loss.backward()
        history[epoch] = loss.item()
        grads = [torch.zeros_like(p) if p.grad is None else p.grad for p in params]
        grad = torch.cat([g.reshape(-1) for g in grads]).numpy().astype(float)
        result = step(flat, grad, prev, delta, config.etas, config.step_sizes)
        if not (isinstance(result, tuple | list) and len(result) == 3):
            raise ValueError("step must return (params, grad_to_remember, step)")
        flat, prev, delta = (np.asarray(v, dtype=float).reshape(-1) for v in result)
        if not (flat.shape == prev.shape == delta.shape == grad.shape):
            raise ValueError(f"step must return three arrays of {grad.size} weights each")
        if not np.isfinite(flat).all():
            raise ValueError(f"step produced non-finite weights at epoch {epoch}")
        with torch.no_grad():
            torch.nn.utils.vector_to_parameters(torch.as_tensor(flat, dtype=dtype), params)
    return history
