"""The sensor → motion mappings of WH §III (step 2): the 12×100×6 MLP trained by conjugate
gradient on normalised samples and their noisy copies, and the linear least-squares baseline."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import cast

import numpy as np
import torch

from course_lib.core import nets, validate
from course_lib.wh.cell import WHCell
from course_lib.wh.protocol import WHConfig


@dataclass(frozen=True)
class Normaliser:
    """Inputs to zero mean and unit spread; outputs divided by each component's maximum."""

    s_mean: np.ndarray
    s_std: np.ndarray
    m_max: np.ndarray  # WH §III: each motion component normalised by its own maximum

    @classmethod
    def fit(cls, S: np.ndarray, M: np.ndarray) -> Normaliser:
        return cls(S.mean(0), S.std(0), np.abs(M).max(0))

    def inputs(self, S: np.ndarray) -> np.ndarray:
        return (S - self.s_mean) / self.s_std

    def outputs(self, M: np.ndarray) -> np.ndarray:
        return M / self.m_max


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


@dataclass(frozen=True)
class NetworkMapping:
    """f'(S): the trained 12×100×6 MLP in numpy (fast enough for the servo loop), SI output."""

    norm: Normaliser
    w1: np.ndarray  # (hidden, 12)
    b1: np.ndarray
    w2: np.ndarray  # (6, hidden)
    b2: np.ndarray

    @classmethod
    def from_model(cls, model: torch.nn.Sequential, norm: Normaliser) -> NetworkMapping:
        lin1, lin2 = cast(torch.nn.Linear, model[0]), cast(torch.nn.Linear, model[2])
        w = [p.detach().numpy().copy() for p in (lin1.weight, lin1.bias, lin2.weight, lin2.bias)]
        return cls(norm, *w)

    def __call__(self, S: np.ndarray) -> np.ndarray:
        h = _sigmoid(self.norm.inputs(np.asarray(S, float)) @ self.w1.T + self.b1)
        return (h @ self.w2.T + self.b2) * self.norm.m_max

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "w1": self.w1,
            "b1": self.b1,
            "w2": self.w2,
            "b2": self.b2,
            "s_mean": self.norm.s_mean,
            "s_std": self.norm.s_std,
            "m_max": self.norm.m_max,
        }

    @classmethod
    def from_arrays(cls, a: Mapping[str, np.ndarray]) -> NetworkMapping:
        """The mapping from :meth:`arrays`' entries; ValueError naming a missing, non-finite or
        mis-shaped entry."""
        missing = [k for k in ("w1", "b1", "w2", "b2", "s_mean", "s_std", "m_max") if k not in a]
        if missing:
            raise ValueError(f"the network's arrays lack {missing} (they hold {sorted(a)})")
        w1 = validate.array(a["w1"], "w1", (None, None))
        hidden, inputs = w1.shape
        w2 = validate.array(a["w2"], "w2", (None, hidden))
        outputs = len(w2)
        b1 = validate.array(a["b1"], "b1", (hidden,))
        b2 = validate.array(a["b2"], "b2", (outputs,))
        s_mean = validate.array(a["s_mean"], "s_mean", (inputs,))
        s_std = validate.array(a["s_std"], "s_std", (inputs,))
        m_max = validate.array(a["m_max"], "m_max", (outputs,))
        if np.any(s_std <= 0) or np.any(m_max <= 0):
            raise ValueError("s_std and m_max must be > 0 (they divide)")
        return cls(Normaliser(s_mean, s_std, m_max), w1, b1, w2, b2)


@dataclass(frozen=True)
class LinearMapping:
    """Baseline (a): M = A·S + b fitted by least squares to the same samples, SI output."""

    norm: Normaliser
    weights: np.ndarray  # (13, 6): normalised [S, 1] → normalised M

    @classmethod
    def fit(cls, S: np.ndarray, M: np.ndarray, norm: Normaliser) -> LinearMapping:
        X = np.c_[norm.inputs(S), np.ones(len(S))]
        return cls(norm, np.linalg.lstsq(X, norm.outputs(M), rcond=None)[0])

    def __call__(self, S: np.ndarray) -> np.ndarray:
        x = self.norm.inputs(np.asarray(S, float))
        return (x @ self.weights[:-1] + self.weights[-1]) * self.norm.m_max


def rms_percent(mapping: Callable, S: np.ndarray, M: np.ndarray, norm: Normaliser) -> float:
    """RMS error in % of each component's maximum (WH §III: 4 % after training)."""
    validate.function(mapping, "mapping", "S -> M")
    if not isinstance(norm, Normaliser):
        raise validate.ArgumentTypeError(f"norm must be a Normaliser, got {norm!r}")
    S, M = validate.array(S, "S", (None, None)), validate.array(M, "M", (len(S), None))
    err = norm.outputs(np.asarray([mapping(s) for s in S])) - norm.outputs(M)
    return float(np.sqrt(np.mean(err**2)) * 100)


def sensor_spread(cell: WHCell, readings: int) -> np.ndarray:
    """Standard deviation of each of the 12 sensor values over ``readings`` looks at rest at the
    current pose: the sensors' noise, measured without any model of it."""
    S = np.array([cell.sense() for _ in range(validate.count(readings, "readings", low=2))])
    return S.std(0, ddof=1)


def jittered(
    S: np.ndarray, M: np.ndarray, noise_std: np.ndarray, copies: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """The samples followed by ``copies`` noisy copies of them: S + N(0, noise_std²) per value,
    M unchanged. Training on them penalises the mapping's slope along each input in proportion
    to that input's noise variance (Bishop 1995, "Training with noise is equivalent to Tikhonov
    regularization")."""
    S, M = np.asarray(S, float), np.asarray(M, float)
    std = validate.array(noise_std, "noise_std", (S.shape[1],))
    if np.any(std < 0):
        raise ValueError(f"noise_std must be ≥ 0, got {std}")
    copies = validate.count(copies, "copies", low=0)
    noisy = [S + rng.normal(size=S.shape) * std for _ in range(copies)]
    return np.concatenate([S, *noisy]), np.tile(M, (copies + 1, 1))


def training_set(
    S: np.ndarray,
    M: np.ndarray,
    config: WHConfig,
    noise_std: np.ndarray,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """What the mappings are fitted to: the samples and ``config.jitter_copies`` noisy copies
    with ``config.jitter_scale`` × the sensors' spread at rest ``noise_std`` (:func:`jittered`)."""
    return jittered(S, M, config.jitter_scale * np.asarray(noise_std), config.jitter_copies, rng)


def train(
    S: np.ndarray, M: np.ndarray, config: WHConfig, seed: int
) -> tuple[NetworkMapping, np.ndarray, Normaliser]:
    """12×100×6 MLP trained by CG (WH §III); returns (mapping, loss per iteration, normaliser)."""
    norm = Normaliser.fit(S, M)
    model = nets.mlp([12, config.hidden, 6], hidden="sigmoid", seed=seed)
    history = nets.train_cg(model, norm.inputs(S), norm.outputs(M), config.iterations)
    return NetworkMapping.from_model(model, norm), history, norm
