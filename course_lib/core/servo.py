"""Recursive motion with a (possibly inexact) sensor-to-motion mapping, and network shift.

WH §II-B: read the sensors S, recall the motion M = f'(S) from the learned mapping, send only a
scaled portion ΔM = ρ·M, read the sensors again, repeat until the recalled motion vanishes. The
loop stops at the learned mapping's zero S'_ref (the *stable sensory pattern*), wherever that is.
WH §II-C: shifting the mapping's input (eq. 5) or output (eq. 6) moves that zero to a chosen goal
S_g without retraining.

Everything here is generic over mappings Rⁿ → Rᵐ (the 1-D world of Chapter 02 and the 12-D → 6-D
robot cell of Chapter 04 use the same loop). Conventions:

- ``mapping(S)`` returns the motion still needed to reach the mapping's stable position;
- ``sense(position)`` returns S at a position; ``move(position, ΔM)`` returns the new position;
- for the linearised analysis, g is the exact mapping's inverse (S = g(M): the pattern seen where
  M is still needed), so an executed step ΔM changes S by −J_g·ΔM and, near the fixed point,
  the still-needed motion contracts by the matrix I − ρ·J_f·J_g (eqs. 1–4).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from course_lib.core import validate

Vector = np.ndarray
MotionMap = Callable[[Vector], Any]  # a mapping: sensor pattern → motion (WH §II)


class SensorFault(Exception):
    """Raised by a sense function when a reading is unusable (lost blob, dead range finder...)."""


def as_vector(x: Any, name: str, size: int | None = None) -> Vector:
    """A finite 1-D float array (scalars become length 1); ValueError naming ``name`` otherwise."""
    v = np.atleast_1d(validate.array(x, name, finite=False))
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D vector, got shape {v.shape}")
    if size is not None and v.size != size:
        raise ValueError(f"{name} must have {size} entries, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} contains non-finite values: {v}")
    return v


@dataclass(frozen=True)
class StepRule:
    """ΔM = ρ·M (WH §II-B), then each part of M scaled down to its cap if larger (WH §III).

    WH §III caps the rotation angle at 0.5° and the translation at 0.8 mm per step: with
    ``parts=((0, 1, 2), (3, 4, 5))`` and ``caps=(c_rot, c_trans)`` each part's Euclidean norm is
    capped separately. The cap makes the effective scale factor depend on the magnitude of M.
    """

    rho: float = 1.0  # scale factor ρ of ΔM = ρ·M (WH §II-B), > 0
    caps: tuple[float, ...] = ()  # largest norm of each part per step (WH §III), each > 0
    parts: tuple[tuple[int, ...], ...] = ()  # indices of M in each part; one per cap

    def __post_init__(self) -> None:
        validate.positive(self.rho, "rho")
        if len(self.caps) != len(self.parts):
            raise ValueError(
                f"caps and parts must have the same length, got {len(self.caps)} caps "
                f"and {len(self.parts)} parts"
            )
        for i, cap in enumerate(self.caps):
            validate.positive(cap, f"caps[{i}]")
        seen: set[int] = set()
        for i, part in enumerate(self.parts):
            validate.counts(part, f"parts[{i}]")
            if len(part) == 0:
                raise ValueError(f"parts[{i}] must be non-empty indices ≥ 0, got {part}")
            if seen & set(part):
                raise ValueError(f"parts[{i}] overlaps an earlier part: {part}")
            seen |= set(part)

    def __call__(self, recalled: Vector) -> Vector:
        m = as_vector(recalled, "recalled motion")
        delta = self.rho * m
        for i, (cap, part) in enumerate(zip(self.caps, self.parts, strict=True)):
            if max(part) >= m.size:
                raise ValueError(f"parts[{i}] = {part} indexes beyond a motion of size {m.size}")
            idx = list(part)
            norm = float(np.linalg.norm(delta[idx]))
            if norm > cap:
                delta[idx] *= cap / norm
        return delta


@dataclass
class Trajectory:
    """The record of one recursive-motion run.

    Row i of ``sensors``/``recalled`` belongs to station i (``positions[i]``). Their length is
    ``steps + 1``, or ``steps`` when the last station gave no usable reading (sensor fault or a
    non-finite recall), in which case ``positions`` still lists the station where the run stopped.
    """

    sensors: np.ndarray  # (k+1, n) sensor vector at each station
    recalled: np.ndarray  # (k+1, m) recalled motion f(S) at each station
    executed: np.ndarray  # (k, m) motion sent at each step
    positions: list = field(default_factory=list)  # position at each station (what move returns)
    converged: bool = False
    steps: int = 0
    reason: str = ""  # converged, step limit, diverged, left the sensed range, sensor fault: ...


def _sensed_range(sensed_range: Any) -> tuple[Vector, Vector] | None:
    if sensed_range is None:
        return None
    if len(sensed_range) != 2:
        raise ValueError("sensed_range must be a pair (low, high)")
    low = as_vector(sensed_range[0], "sensed_range low")
    high = as_vector(sensed_range[1], "sensed_range high", low.size)
    if np.any(low >= high):
        raise ValueError(f"sensed_range needs low < high everywhere, got {low} and {high}")
    return low, high


def recursive_motion(
    mapping: MotionMap,
    sense: Callable[[Any], Any],
    start: Any,
    move: Callable[[Any, Vector], Any] | None = None,
    step: Callable[[Vector], Any] = StepRule(),
    tol: float | Callable[[Vector], bool] = 1e-6,
    max_steps: int = 500,
    sensed_range: tuple[Any, Any] | None = None,
    diverge_factor: float = 1e3,
) -> Trajectory:
    """The recursive scheme of WH §II-B: sense, recall, send a scaled portion, repeat.

    Converged when ‖f(S)‖ < ``tol`` (or ``tol(recalled)`` is true). Otherwise the run stops, with
    the reason recorded, on ``max_steps``; on divergence (‖M‖ > ``diverge_factor``·‖M₁‖, or a
    non-finite recall or step); when S leaves ``sensed_range`` = (low, high); or when ``sense``
    raises :class:`SensorFault` (or returns non-finite values). ``move`` defaults to
    position + ΔM.
    """
    for name, fn in (("mapping", mapping), ("sense", sense), ("step", step)):
        validate.function(fn, name)
    additive = move is None
    if move is None:
        start = as_vector(start, "start")

        def move(position: Vector, delta: Vector) -> Vector:
            return position + delta

    else:
        validate.function(move, "move", "(position, ΔM) -> new position")
    if callable(tol):
        done = tol
    else:
        tol = validate.real(tol, "tol (a number, or a callable)", low=0.0, open_low=True)

        def done(recalled: Vector) -> bool:
            return float(np.linalg.norm(recalled)) < tol

    max_steps = validate.count(max_steps, "max_steps")
    validate.real(diverge_factor, "diverge_factor", low=1.0, open_low=True)
    bounds = _sensed_range(sensed_range)

    sensors: list[Vector] = []
    recalled: list[Vector] = []
    executed: list[Vector] = []
    positions: list[Any] = [start]
    size_s: int | None = bounds[0].size if bounds else None
    size_m: int | None = None
    first_norm = 0.0
    converged, reason = False, "step limit"
    position = start
    while True:
        try:
            raw = np.atleast_1d(np.asarray(sense(position), dtype=float))
        except SensorFault as exc:
            reason = f"sensor fault: {exc}"
            break
        if not np.all(np.isfinite(raw)):
            reason = "sensor fault: non-finite reading"
            break
        s = as_vector(raw, "sensor reading", size_s)
        size_s = s.size
        m = np.atleast_1d(np.asarray(mapping(s), dtype=float))
        if not np.all(np.isfinite(m)):
            reason = "diverged"
            break
        m = as_vector(m, "recalled motion", size_m)
        if additive and m.size != start.size:
            raise ValueError(
                f"mapping returned a motion of {m.size} entries for a start of {start.size}: "
                "with move=None the motion is added to the position, so the sizes must match"
            )
        size_m = m.size
        sensors.append(s)
        recalled.append(m)
        norm = float(np.linalg.norm(m))
        if len(recalled) == 1:
            first_norm = norm
        if bounds is not None and (np.any(s < bounds[0]) or np.any(s > bounds[1])):
            reason = "left the sensed range"
            break
        if done(m):
            converged, reason = True, "converged"
            break
        if first_norm > 0 and norm > diverge_factor * first_norm:
            reason = "diverged"
            break
        if len(executed) >= max_steps:
            reason = "step limit"
            break
        delta = np.atleast_1d(np.asarray(step(m), dtype=float))
        if delta.shape != m.shape:
            raise ValueError(f"step returned shape {delta.shape} for a motion of shape {m.shape}")
        if not np.all(np.isfinite(delta)):
            reason = "diverged"
            break
        executed.append(delta)
        position = move(position, delta)
        positions.append(position)

    return Trajectory(
        sensors=np.array(sensors).reshape(len(sensors), size_s or 0),
        recalled=np.array(recalled).reshape(len(recalled), size_m or 0),
        executed=np.array(executed).reshape(len(executed), size_m or 0),
        positions=positions,
        converged=converged,
        steps=len(executed),
        reason=reason,
    )


# ---------------------------------------------------------------- network shift (WH §II-C)


def _sensor_rows(s: Any, n: int) -> np.ndarray:
    """One sensor vector (n,) or rows of them (k, n), finite; a scalar counts as (1,)."""
    a = np.asarray(s, dtype=float)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim > 2 or a.shape[-1] != n:
        raise ValueError(f"S must have {n} entries (or rows of {n}), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("S contains non-finite values")
    return a


def input_shift(mapping: MotionMap, s_goal: Any, s_ref_learned: Any) -> Callable[[Any], Vector]:
    """f''(S) = f'(S − S_g + S'_ref) (eq. 5): the stable pattern moves from S'_ref to S_g.

    The returned mapping takes one S (n,) or rows (k, n), as ``mapping`` does.
    """
    validate.function(mapping, "mapping", "S -> motion")
    s_goal = as_vector(s_goal, "s_goal")
    s_ref_learned = as_vector(s_ref_learned, "s_ref_learned", s_goal.size)
    offset = s_ref_learned - s_goal

    def shifted(s: Any) -> Vector:
        return np.asarray(mapping(_sensor_rows(s, s_goal.size) + offset), float)

    return shifted


def output_shift(mapping: MotionMap, s_goal: Any) -> Callable[[Any], Vector]:
    """f''(S) = f'(S) − f'(S_g) (eq. 6): the stable pattern moves to S_g."""
    validate.function(mapping, "mapping", "S -> motion")
    s_goal = as_vector(s_goal, "s_goal")
    m0 = as_vector(mapping(s_goal), "f'(s_goal)")

    def shifted(s: Any) -> Vector:
        return np.asarray(mapping(_sensor_rows(s, s_goal.size)), float) - m0

    return shifted


# ---------------------------------------------------------------- linearised stability (eqs. 1–4)


def jacobian(func: Callable[[Any], Any], x: Any, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian ∂func/∂x (rows: outputs, columns: inputs)."""
    validate.function(func, "func", "x -> values")
    x = as_vector(x, "x")
    validate.positive(eps, "eps")
    h = eps * np.maximum(1.0, np.abs(x))
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h[j]
        up = np.atleast_1d(np.asarray(func(x + e), dtype=float))
        down = np.atleast_1d(np.asarray(func(x - e), dtype=float))
        cols.append((up - down) / (2 * h[j]))
    return np.stack(cols, axis=1)


def iteration_matrix(rho: float, jf: Any, jg: Any) -> np.ndarray:
    """I − ρ·J_f·J_g: how the still-needed motion changes per step near the fixed point (eqs. 1–4).

    ``jf`` = ∂f'/∂S (m×n) at the stable pattern, ``jg`` = ∂g/∂M (n×m) of the exact inverse there.
    In 1-D this is the number 1 − ρ·f′(S)·g′(M).
    """
    validate.positive(rho, "rho")
    jf = np.atleast_2d(validate.array(jf, "J_f", finite=False))
    jg = np.atleast_2d(validate.array(jg, "J_g", finite=False))
    if jf.ndim != 2 or jg.ndim != 2:
        raise ValueError(f"J_f {jf.shape} and J_g {jg.shape} must be matrices")
    if jf.shape[1] != jg.shape[0] or jf.shape[0] != jg.shape[1]:
        raise ValueError(f"J_f {jf.shape} and J_g {jg.shape} do not compose to a square matrix")
    if not (np.all(np.isfinite(jf)) and np.all(np.isfinite(jg))):
        raise ValueError("J_f and J_g must be finite")
    return np.eye(jf.shape[0]) - rho * jf @ jg


def spectral_radius(rho: float, jf: Any, jg: Any) -> float:
    """Largest |eigenvalue| of I − ρ·J_f·J_g; the run converges locally iff it is < 1."""
    return float(np.max(np.abs(np.linalg.eigvals(iteration_matrix(rho, jf, jg)))))


def largest_stable_rho(jf: Any, jg: Any) -> float:
    """Sup of the ρ with |1 − ρ·μ| < 1 for every eigenvalue μ of J_f·J_g: min 2·Re μ / |μ|².

    In 1-D: 2 / (f′·g′). Zero when some Re μ ≤ 0 (a derivative of the wrong sign): then no
    scale factor makes the stable pattern attract.
    """
    iteration_matrix(1.0, jf, jg)  # validates shapes and values before they are multiplied
    product = np.atleast_2d(np.asarray(jf, float)) @ np.atleast_2d(np.asarray(jg, float))
    mu = np.linalg.eigvals(product)
    if np.any(mu.real <= 0):
        return 0.0
    return float(np.min(2 * mu.real / np.abs(mu) ** 2))


def sensed_jacobians(
    mapping: MotionMap, sense: Callable[[Vector], Any], position: Any, eps: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """(J_f, J_g) at ``position`` for an additive world (move = position + ΔM).

    J_f = ∂f'/∂S at S = sense(position); J_g = −∂sense/∂position (moving by ΔM uses up ΔM of
    the still-needed motion, so S changes by −J_g·ΔM).
    """
    position = as_vector(position, "position")
    s = as_vector(sense(position), "sense(position)")
    return jacobian(mapping, s, eps), -jacobian(sense, position, eps)
