"""Damped-least-squares inverse kinematics, the one IK of both cells (WH's and LR's).

Each iteration solves the normal equations of the damped problem,
``Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e``, for the 6-D pose error ``e`` and its Jacobian ``J`` (Chapter 04
derives it; Nakamura & Hanafusa 1986, Wampler 1986): λ keeps the step bounded near
singularities, where plain Gauss–Newton would jump. What ``e`` and ``J`` are (the tool's
position and orientation in the world, or relative to a turning link) is the cell's business:
it passes a ``residual`` that runs MuJoCo's kinematics at ``q`` and returns both.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from course_lib.core import validate

Residual = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # q → (error e, Jacobian J)
Step = Callable[[np.ndarray, np.ndarray, float], np.ndarray]  # (J, e, λ) → Δq


def damped_least_squares(
    residual: Residual,
    q0: np.ndarray,
    *,
    damping: float,
    iterations: int,
    tol: float,
    low: np.ndarray,
    high: np.ndarray,
    max_step: float | None = None,
    step: Step | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles from ``q0`` by damped least squares; returns (q, the last error e).

    ``damping`` is λ² (the cells state λ); iteration stops once max |e| < ``tol`` or after
    ``iterations`` steps. ``max_step`` (rad) scales a step down so no joint moves more than that
    per iteration; each step is clipped to the joint limits ``low`` … ``high``. ``step(J, e, λ)``
    replaces the built-in step (Chapter 00's exercise drives the Jaco with the student's).
    """
    validate.function(residual, "residual", "q -> (error e, Jacobian J)")
    q = validate.array(q0, "q0", (None,)).copy()
    low = validate.array(low, "low", q.shape, finite=False)  # ±inf: a joint without limits
    high = validate.array(high, "high", q.shape, finite=False)
    if np.any(np.isnan(low) | np.isnan(high) | (low > high)):
        raise ValueError(f"low must not exceed high (joint limits), got {low} and {high}")
    damping = validate.real(damping, "damping (λ²)", low=0.0)
    iterations = validate.count(iterations, "iterations")
    tol = validate.positive(tol, "tol")
    if max_step is not None:
        max_step = validate.positive(max_step, "max_step (rad)")
    if step is not None:
        validate.function(step, "step", "(J, e, λ) -> Δq")
    e = np.zeros(6)
    for _ in range(iterations):
        e, jac = residual(q)
        if np.abs(e).max() < tol:
            break
        if step is None:
            dq = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(len(e)), e)
        else:
            dq = np.asarray(step(jac, e, float(np.sqrt(damping))), dtype=float).reshape(q.shape)
        if max_step is not None:
            dq *= min(1.0, max_step / np.abs(dq).max())
        q = np.clip(q + dq, low, high)
    return q, e
