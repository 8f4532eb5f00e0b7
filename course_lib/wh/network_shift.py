"""Network shift: reaching other goals with a mapping learned for one (WH §II-C; Chapter 03).

The input shift (eq. 5) and the output shift (eq. 6) counted in steps over many goals and starts,
the largest stable ρ of each from the eigenvalues of J_f''·J_g, and the 2-D PlanarCamera case.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from course_lib.core import servo
from course_lib.core.progress import bar
from course_lib.wh import toy_worlds as m1
from course_lib.wh.convergence import bisect_rho


def shift_step_counts(
    mapping: Callable,
    sense: Callable,
    s_ref_learned: np.ndarray,
    goals: np.ndarray,
    starts: np.ndarray,
    step: Callable,
    tol: float = 1e-6,
    max_steps: int = 3000,
    sensed_range: tuple | None = None,
    progress: bool = False,
    input_shift: Callable = servo.input_shift,
    output_shift: Callable = servo.output_shift,
) -> dict[str, Any]:
    """Steps each shift needs for every (goal, start) pair; NaN where a run did not converge.

    ``goals`` are sensor vectors (G, n); ``starts`` positions (K, ·). Also returns the largest
    sensor error at the stop of converged runs. ``input_shift(f, S_g, S'_ref)`` and
    ``output_shift(f, S_g)`` build the shifted mappings (Chapter 03 passes the student's).
    """
    goals = np.atleast_2d(np.asarray(goals, float))
    starts = np.asarray(starts, float)
    starts = starts.reshape(len(starts), -1)
    out = {k: np.full((len(goals), len(starts)), np.nan) for k in ("eq5", "eq6")}
    err = {"eq5": 0.0, "eq6": 0.0}
    for i, s_goal in enumerate(bar(goals, "goals", enabled=progress)):
        shifted = {
            "eq5": input_shift(mapping, s_goal, s_ref_learned),
            "eq6": output_shift(mapping, s_goal),
        }
        for j, start in enumerate(starts):
            for key, f2 in shifted.items():
                run = servo.recursive_motion(
                    f2,
                    sense,
                    start,
                    step=step,
                    tol=tol,
                    max_steps=max_steps,
                    sensed_range=sensed_range,
                )
                if run.converged:
                    out[key][i, j] = run.steps
                    err[key] = max(err[key], float(np.max(np.abs(run.sensors[-1] - s_goal))))
    return {**out, "error_eq5": err["eq5"], "error_eq6": err["eq6"]}


def summarise_steps(counts: dict[str, np.ndarray]) -> dict[str, float]:
    """Median and mean steps per shift, the converged fraction, and how often eq. 5 wins."""
    a, b = counts["eq5"], counts["eq6"]
    both = np.isfinite(a) & np.isfinite(b)
    return {
        "median_eq5": float(np.nanmedian(a)) if np.isfinite(a).any() else math.nan,
        "median_eq6": float(np.nanmedian(b)) if np.isfinite(b).any() else math.nan,
        "mean_eq5": float(np.nanmean(a)) if np.isfinite(a).any() else math.nan,
        "mean_eq6": float(np.nanmean(b)) if np.isfinite(b).any() else math.nan,
        "converged_eq5": float(np.isfinite(a).mean()),
        "converged_eq6": float(np.isfinite(b).mean()),
        "eq5_fewer": float((a[both] < b[both]).mean()) if both.any() else math.nan,
    }


def shift_rho_limits(
    mapping: Callable,
    sense: Callable,
    s_ref_learned: np.ndarray,
    goal_positions: np.ndarray,
    input_shift: Callable = servo.input_shift,
    output_shift: Callable = servo.output_shift,
) -> dict[str, np.ndarray]:
    """Largest stable ρ of each shift at each goal, from the eigenvalues of J_f''·J_g there.

    In 1-D this is 2/k with the loop gain k = f''′(S_g)·g′: for eq. 5, f''′(S_g) = f'′(S'_ref);
    for eq. 6, f''′(S_g) = f'′(S_g). The shifts as in :func:`shift_step_counts`.
    """
    goal_positions = np.asarray(goal_positions, float)
    goal_positions = goal_positions.reshape(len(goal_positions), -1)
    out: dict[str, list[float]] = {"eq5": [], "eq6": []}
    for p in goal_positions:
        s_goal = np.atleast_1d(np.asarray(sense(p), float))
        for key, f2 in (
            ("eq5", input_shift(mapping, s_goal, s_ref_learned)),
            ("eq6", output_shift(mapping, s_goal)),
        ):
            out[key].append(servo.largest_stable_rho(*servo.sensed_jacobians(f2, sense, p)))
    return {k: np.array(v) for k, v in out.items()}


@dataclass
class Learned2D:
    world: m1.PlanarCamera
    f: m1.LearnedMapping
    s: np.ndarray
    m: np.ndarray
    s_ref_learned: np.ndarray  # measured at the end of a run with the unshifted mapping (eq. 5)
    measuring_steps: int  # the steps that measurement cost


def learned_2d(seed: int = 0, rho: float = 0.5, tol: float = 1e-6) -> Learned2D:
    """PlanarCamera, a 2-4-2 MLP on 30 noisy samples; S'_ref measured by one recursive run."""
    world = m1.PlanarCamera(noise=1.0)
    f, s, m = m1.learn(world, 30, seed, m1.FitConfig(hidden=4, iterations=200, seed=seed))
    run = servo.recursive_motion(
        f, world.sensor(), np.zeros(2), step=servo.StepRule(rho=rho), tol=tol, max_steps=3000
    )
    if not run.converged:
        raise ValueError(f"measuring S'_ref failed: {run.reason}")
    return Learned2D(world, f, s, m, run.sensors[-1], run.steps)


def goal_grid(world: m1.PlanarCamera, per_axis: int = 4, shrink: float = 0.8) -> np.ndarray:
    """Goal positions on a grid inside the training range (fraction ``shrink`` of it)."""
    hx, hz = (shrink * r for r in world.work_range)
    xs, zs = np.meshgrid(np.linspace(-hx, hx, per_axis), np.linspace(-hz, hz, per_axis))
    return np.stack([xs.ravel(), zs.ravel()], axis=1)


def observed_rho_limit_2d(
    mapping: Callable, world: m1.PlanarCamera, goal: np.ndarray, low: float, high: float,
    iterations: int = 8, max_steps: int = 1500,
) -> float:  # fmt: skip
    """Bisection on ρ for a 2-D run started 2 mm from ``goal`` (converging low, failing high)."""

    def converges(rho: float) -> bool:
        run = servo.recursive_motion(
            mapping, world.sensor(), goal + np.array([0.002, -0.002]),
            step=servo.StepRule(rho=rho), tol=1e-7, max_steps=max_steps,
        )  # fmt: skip
        return run.converged

    return bisect_rho(converges, low, high, iterations)
