"""1-D recursive-motion runs driven by a given loop: Chapter 02's ``recursive_motion``.

The chapter's exercise writes the loop of WH §II-B for plain floats; it returns the sensor value at
every station. :func:`run_with_loop` runs such a loop in the PanCamera world and records the run
as the :class:`course_lib.core.servo.Trajectory` that the figures and the analysis read, so that
the student's loop, not the library's, produces Chapter 02's and 03's 1-D runs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from course_lib.core import servo, validate
from course_lib.wh import toy_worlds as m1

Loop = Callable[[Callable, Callable, float, float, float, int], object]


def run_with_loop(
    loop: Loop,
    mapping: Callable,
    world: m1.PanCamera,
    start: float,
    rho: float,
    tol: float = 1e-6,
    max_steps: int = 3000,
) -> servo.Trajectory:
    """Run ``loop(mapping, sense, x0, rho, tol, max_steps)`` on scalar ``mapping`` and ``world``.

    ``mapping`` takes a sensor vector of length 1 (a learned or shifted mapping). The record
    holds the loop's sensor values, the recall at each, the steps ρ·M between them and the
    positions they reach; converged when the last recall is below ``tol``, else "step limit".
    """
    validate.function(loop, "loop", "(mapping, sense, x0, rho, tol, max_steps) -> sensor values")
    validate.positive(rho, "rho")
    validate.positive(tol, "tol")
    validate.count(max_steps, "max_steps", low=1)

    def recall(s: float) -> float:
        return float(np.asarray(mapping(np.atleast_1d(float(s))), dtype=float).ravel()[0])

    def sense(x: float) -> float:
        return float(np.asarray(world.sense(np.atleast_1d(float(x))), dtype=float).ravel()[0])

    sensors = np.asarray(loop(recall, sense, float(start), rho, tol, max_steps), dtype=float)
    if sensors.ndim != 1 or sensors.size < 1:
        raise ValueError(f"the loop must return the sensor value at each station, got {sensors!r}")
    recalled = np.array([recall(s) for s in sensors])
    executed = rho * recalled[:-1]
    positions, x = [np.array([float(start)])], float(start)
    for dm in executed:
        x = x + dm
        positions.append(np.array([x]))
    converged = bool(abs(recalled[-1]) < tol)
    return servo.Trajectory(
        sensors=sensors[:, None],
        recalled=recalled[:, None],
        executed=executed[:, None],
        positions=positions,
        converged=converged,
        steps=len(executed),
        reason="converged" if converged else "step limit",
    )


def library_loop(
    mapping: Callable[[float], float],
    sense: Callable[[float], float],
    x0: float,
    rho: float,
    tol: float,
    max_steps: int,
) -> np.ndarray:
    """The library's loop in Chapter 02's form (floats in, the sensor value at every station out):
    :func:`course_lib.core.servo.recursive_motion` with ΔM = ρ·M and no caps."""
    run = servo.recursive_motion(
        lambda s: mapping(float(s[0])),
        lambda x: sense(float(x[0])),
        [x0],
        step=servo.StepRule(rho=rho),
        tol=tol,
        max_steps=max_steps,
    )
    return run.sensors[:, 0]
