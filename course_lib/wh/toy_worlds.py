"""Toy sensor–motion worlds with closed-form mappings, and small learned (inexact) mappings.

- :class:`PanCamera` (Chapter 02): the 1-D world of WH Fig. 1. A camera pans by an angle x
  (rad) from the reference pose and sees a blob at image coordinate s = F·tan(β − x) (px). The
  exact mapping f(s) = atan(s/F) − β is the motion still needed to reach the reference; its
  inverse is g(M) = F·tan(β + M). Both are smooth and monotonic on the sensed range.
- :class:`PlanarCamera` (Chapter 03): the same idea in 2-D. The camera translates sideways (x)
  and in depth (z) in front of a bar of width W; it senses the bar's image centre u and image
  width w. The exact mapping is again closed-form, so shifts can be checked against it.
- :func:`fit_mapping`: a small MLP (``course_lib.core.nets``) trained by conjugate gradient (as in
  WH §III) on a few noisy samples: the learned mapping f' of WH §II-B, inexact by design.
- :func:`distorted_targets`: training targets with a dip added, so that the learned mapping's
  derivative has the wrong sign somewhere — the counter-example to differential similarity.

Positions and motions share coordinates: moving by ΔM from position x reaches x + ΔM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from course_lib.core import nets, validate
from course_lib.core.servo import SensorFault


def _positive(obj: object, *names: str) -> None:
    for name in names:
        validate.positive(getattr(obj, name), name)


def _noise(shape: tuple[int, ...], std: float, rng: np.random.Generator | None) -> np.ndarray:
    if std == 0 or rng is None:
        return np.zeros(shape)
    return rng.normal(0.0, std, shape)


def _finite(x: np.ndarray | float, name: str) -> np.ndarray:
    return validate.array(x, name)


class OutOfView(SensorFault, ValueError):
    """The target is behind the camera or past the bar: a pose that gives no reading. A
    ValueError for a position given by hand; a :class:`~course_lib.core.servo.SensorFault` that
    ends a servo run which moved there (a run diverging at a large gain ρ) as a failure."""


@dataclass(frozen=True)
class PanCamera:
    """1-D world: pan angle x (rad) → blob image coordinate s = F·tan(β − x) (px)."""

    focal: float = 400.0  # F, focal length in pixels
    bearing: float = 0.2  # β, blob bearing at the reference pose (rad): S_ref = F·tan β
    half_width: float = 320.0  # image half width (px): the sensed range is |s| ≤ this
    work_range: float = 0.4  # training motions drawn from |x| ≤ this (rad), cf. WH §III
    noise: float = 0.0  # standard deviation of the sensing noise (px)

    def __post_init__(self) -> None:
        _positive(self, "focal", "half_width", "work_range")
        validate.real(
            self.bearing,
            "bearing",
            low=-math.pi / 2,
            high=math.pi / 2,
            open_low=True,
            open_high=True,
        )
        validate.real(self.noise, "noise", low=0.0)
        if self.bearing + self.work_range >= math.atan(self.half_width / self.focal) or (
            self.bearing - self.work_range <= -math.atan(self.half_width / self.focal)
        ):
            raise ValueError(
                f"bearing ± work_range must keep the blob inside the image (half_width): "
                f"got bearing {self.bearing}, work_range {self.work_range}, "
                f"half_width {self.half_width}, focal {self.focal}"
            )

    @property
    def s_ref(self) -> float:
        """The reference sensor value S_ref = g(0) = F·tan β."""
        return self.focal * math.tan(self.bearing)

    @property
    def sensed_range(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([-self.half_width]), np.array([self.half_width])

    def sense(self, x: np.ndarray | float, rng: np.random.Generator | None = None) -> np.ndarray:
        """s = F·tan(β − x) (+ noise when ``rng`` is given and ``noise`` > 0)."""
        x = _finite(x, "position")
        if np.any(np.abs(self.bearing - x) >= math.pi / 2):
            raise OutOfView("position turns the blob behind the camera (|β − x| ≥ π/2)")
        return self.focal * np.tan(self.bearing - x) + _noise(x.shape, self.noise, rng)

    def sensor(self, rng: np.random.Generator | None = None):
        """A sense function for :func:`course_lib.core.servo.recursive_motion`."""
        return lambda x: self.sense(x, rng)

    def exact_mapping(self, s: np.ndarray | float) -> np.ndarray:
        """f(s) = atan(s/F) − β: the motion from the pose that sees s back to the reference."""
        return np.arctan(_finite(s, "S") / self.focal) - self.bearing

    def inverse(self, m: np.ndarray | float) -> np.ndarray:
        """g(M) = F·tan(β + M): the sensor value where M is still needed (g = f⁻¹)."""
        return self.focal * np.tan(self.bearing + _finite(m, "M"))

    def df(self, s: np.ndarray | float) -> np.ndarray:
        """f′(s) = F / (F² + s²)."""
        s = _finite(s, "S")
        return self.focal / (self.focal**2 + s**2)

    def dg(self, m: np.ndarray | float) -> np.ndarray:
        """g′(M) = F / cos²(β + M)."""
        return self.focal / np.cos(self.bearing + _finite(m, "M")) ** 2

    def position_of(self, s: np.ndarray | float) -> np.ndarray:
        """The noiseless pose that sees s: x = β − atan(s/F) = −f(s)."""
        return -self.exact_mapping(s)

    def samples(self, k: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """WH §II-A training data: k random motions from the reference, the sensors after each.

        Returns S (k, 1) and the target M (k, 1): the motion back to the reference, −x.
        """
        x = _uniform(k, np.array([self.work_range]), rng)
        return self.sense(x, rng), -x


@dataclass(frozen=True)
class PlanarCamera:
    """2-D world: camera at (x, z) (m) sees a bar of width W: S = (u, w) in pixels.

    u = F·(X − x)/(Z − z) is the bar's image centre and w = F·W/(Z − z) its image width; at the
    reference (x, z) = (0, 0). The exact mapping is f(u, w) = (u·W/w − X, F·W/w − Z).
    """

    focal: float = 400.0  # F (px)
    target_x: float = 0.04  # X: the bar's lateral offset at the reference (m)
    target_z: float = 0.30  # Z: the bar's depth at the reference (m)
    width: float = 0.06  # W: the bar's width (m)
    work_range: tuple[float, float] = (0.08, 0.10)  # training motions |x|, |z| ≤ these (m)
    half_width: float = 320.0  # image half width (px): the sensed range of u and w
    noise: float = 0.0  # standard deviation of the sensing noise (px)

    def __post_init__(self) -> None:
        _positive(self, "focal", "target_z", "width", "half_width")
        validate.real(self.target_x, "target_x")
        validate.reals(self.work_range, "work_range", 2, low=0.0, open_low=True)
        if self.work_range[1] >= self.target_z:
            raise ValueError("work_range depth must stay in front of the bar (< target_z)")
        validate.real(self.noise, "noise", low=0.0)

    @property
    def s_ref(self) -> np.ndarray:
        return self.sense(np.zeros(2))

    @property
    def sensed_range(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([-self.half_width, 1.0]), np.array([self.half_width, 2 * self.half_width])

    def sense(self, p: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """(u, w) at camera position(s) p = (x, z), shape (..., 2)."""
        p = _finite(p, "position")
        if p.shape[-1:] != (2,):
            raise ValueError(f"position must have 2 entries (x, z), got shape {p.shape}")
        depth = self.target_z - p[..., 1]
        if np.any(depth <= 0):
            raise OutOfView("position is at or beyond the bar's depth (z ≥ target_z)")
        u = self.focal * (self.target_x - p[..., 0]) / depth
        w = self.focal * self.width / depth
        return np.stack([u, w], axis=-1) + _noise(p.shape, self.noise, rng)

    def sensor(self, rng: np.random.Generator | None = None):
        return lambda p: self.sense(p, rng)

    def exact_mapping(self, s: np.ndarray) -> np.ndarray:
        """f(u, w) = (u·W/w − X, F·W/w − Z): the motion back to the reference."""
        s = _finite(s, "S")
        if s.shape[-1:] != (2,) or np.any(s[..., 1] <= 0):
            raise ValueError("S must be (..., 2) with a positive image width w")
        u, w = s[..., 0], s[..., 1]
        return np.stack(
            [u * self.width / w - self.target_x, self.focal * self.width / w - self.target_z], -1
        )

    def inverse(self, m: np.ndarray) -> np.ndarray:
        """g(M) = sense(−M): the sensors where M is still needed."""
        return self.sense(-_finite(m, "M"))

    def samples(self, k: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """k random motions (x, z) from the reference; S (k, 2) after each, target M = −p."""
        p = _uniform(k, np.array(self.work_range), rng)
        return self.sense(p, rng), -p


def _uniform(k: int, half: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    k = validate.count(k, "k (number of samples)", low=1)
    if not isinstance(rng, np.random.Generator):
        raise validate.ArgumentTypeError("rng must be a numpy.random.Generator")
    return rng.uniform(-half, half, (int(k), half.size))


# ---------------------------------------------------------------- learned mappings


@dataclass(frozen=True)
class FitConfig:
    """How the learned mapping f' is trained (a small version of WH §III's 12×100×6 CG net)."""

    hidden: int = 3  # sigmoid hidden units (WH §III: 100 for 12 inputs)
    iterations: int = 100  # conjugate-gradient iterations (WH §III: 280)
    seed: int = 0  # weight initialisation

    def __post_init__(self) -> None:
        validate.count(self.hidden, "hidden", low=1)
        validate.count(self.iterations, "iterations")
        validate.count(self.seed, "seed")


class LearnedMapping:
    """f'(S): an MLP on standardised inputs, outputs scaled by each component's largest |M|.

    Call it on one vector (n,) → (m,) or on rows (k, n) → (k, m). :meth:`jacobian` is exact
    (autograd), so derivative signs can be read off without finite differences.
    """

    def __init__(self, model: nn.Module, s_mean, s_scale, m_scale):
        self.model = model
        self.s_mean = np.asarray(s_mean, float)
        self.s_scale = np.asarray(s_scale, float)
        self.m_scale = np.asarray(m_scale, float)
        self.n, self.m = self.s_mean.size, self.m_scale.size

    def _input(self, s) -> tuple[torch.Tensor, bool]:
        s = np.asarray(s, dtype=float)
        single = s.ndim <= 1
        rows = s.reshape(1, -1) if single else s
        if rows.ndim != 2 or rows.shape[1] != self.n:
            raise ValueError(f"S must have {self.n} entries per row, got shape {s.shape}")
        x = (rows - self.s_mean) / self.s_scale
        return nets.as_tensor(x, "S"), single

    def __call__(self, s) -> np.ndarray:
        x, single = self._input(s)
        with torch.no_grad():
            out = self.model(x).numpy() * self.m_scale
        return out[0] if single else out

    def jacobian(self, s) -> np.ndarray:
        """∂f'/∂S at one S: shape (m, n)."""
        x, single = self._input(s)
        if not single:
            raise ValueError("jacobian takes one sensor vector")
        jac = torch.autograd.functional.jacobian(lambda t: self.model(t)[0], x)[:, 0, :]
        return jac.numpy() * self.m_scale[:, None] / self.s_scale[None, :]


def fit_mapping(s: np.ndarray, m: np.ndarray, config: FitConfig = FitConfig()) -> LearnedMapping:
    """Train f' on samples (S_i, M_i) by conjugate gradient (WH §II-A, §III)."""
    if not isinstance(config, FitConfig):
        raise validate.ArgumentTypeError(f"config must be a FitConfig, got {config!r}")
    s, m = _finite(s, "S"), _finite(m, "M")
    s, m = (s.reshape(-1, 1) if s.ndim == 1 else s), (m.reshape(-1, 1) if m.ndim == 1 else m)
    if s.ndim != 2 or m.ndim != 2 or s.shape[0] != m.shape[0] or s.shape[0] < 2:
        raise ValueError(f"S and M need the same number (≥ 2) of rows, got {s.shape}, {m.shape}")
    s_mean, s_scale = s.mean(axis=0), s.std(axis=0)
    m_scale = np.abs(m).max(axis=0)
    if np.any(s_scale == 0) or np.any(m_scale == 0):
        raise ValueError("every sensor and motion component must vary across the samples")
    model = nets.mlp([s.shape[1], config.hidden, m.shape[1]], seed=config.seed)
    nets.train_cg(model, (s - s_mean) / s_scale, m / m_scale, iterations=config.iterations)
    return LearnedMapping(model, s_mean, s_scale, m_scale)


def learn(
    world: PanCamera | PlanarCamera, k: int, seed: int, config: FitConfig = FitConfig()
) -> tuple[LearnedMapping, np.ndarray, np.ndarray]:
    """Draw k noisy samples of ``world`` (rng seeded by ``seed``) and fit f'; returns (f', S, M)."""
    s, m = world.samples(k, np.random.default_rng(seed))
    return fit_mapping(s, m, config), s, m


def distorted_targets(
    s: np.ndarray, m: np.ndarray, center: float, width: float, depth: float
) -> np.ndarray:
    """M_i + depth·exp(−½((S_i − center)/width)²): a bump that bends the learned curve back.

    With depth·0.61/width larger than the mapping's slope, the fitted f' has a derivative of
    the wrong sign on one flank of the bump (1-D sensors only).
    """
    if not (math.isfinite(width) and width > 0 and math.isfinite(center) and math.isfinite(depth)):
        raise ValueError(f"width must be finite and > 0 (got {width}); center, depth finite")
    s, m = _finite(s, "S"), _finite(m, "M")
    if s.shape != m.shape or s.ndim != 2 or s.shape[1] != 1:
        raise ValueError(f"S and M must both be (k, 1), got {s.shape} and {m.shape}")
    return m + depth * np.exp(-0.5 * ((s - center) / width) ** 2)


def zero_crossings(func, low: float, high: float, points: int = 2001) -> np.ndarray:
    """All sign changes of a 1-D mapping on [low, high], each refined by SciPy's brentq."""
    from scipy.optimize import brentq

    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ValueError(f"need finite low < high, got {low}, {high}")

    def scalar(x: float) -> float:
        return float(np.asarray(func(np.array([x]))).ravel()[0])

    grid = np.linspace(low, high, points)
    values = np.asarray(func(grid[:, None]), float).reshape(-1)
    roots = []
    for a, b, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:], strict=True):
        if fa == 0:
            roots.append(a)
        elif fa * fb < 0:
            if scalar(a) * scalar(b) < 0:
                roots.append(brentq(scalar, a, b, xtol=1e-12))
            else:  # batched and single evaluation differ in the last bit at a grid point
                roots.append(a if abs(fa) < abs(fb) else b)
    return np.array(roots)
