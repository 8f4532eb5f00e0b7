"""Chapter 02 checks: recursive motion with an inexact mapping (WH §II-B, Fig. 1, eqs. 1–4).

The cases use closed-form worlds and mappings (plain float functions), so every expected answer
is known exactly: a pan camera s = F·tan(β − x) and mappings whose zeros and slopes have
formulas.
"""

from __future__ import annotations

import math

import numpy as np

from course_lib.core import servo
from course_lib.course import grading
from course_lib.course.grading import Case
from course_lib.wh.toy_worlds import PanCamera

CHAPTER = "02"
F, BETA = 400.0, 0.2


def _pan_sense(x: float) -> float:
    return F * math.tan(BETA - x)


def _atan_mapping(a: float, b: float):
    """a·atan(s/F) − b: zero at F·tan(b/a), slope a·F/(F² + s²)."""
    return lambda s: a * math.atan(s / F) - b


def _linear(c: float, s0: float):
    return lambda s: c * (s - s0)


# ---------------------------------------------------------------- 1. the recursive loop


def reference_recursive_motion(mapping, sense, x0, rho, tol, max_steps):
    """Sensor values at every station of course_lib's loop (1-D floats in and out)."""
    run = servo.recursive_motion(
        lambda s: mapping(float(s[0])),
        lambda x: sense(float(x[0])),
        [x0],
        step=servo.StepRule(rho=rho),
        tol=tol,
        max_steps=max_steps,
    )
    return run.sensors[:, 0]


def _loop(update, record_last=True, honour_limit=True):
    def motion(mapping, sense, x0, rho, tol, max_steps):
        x, out = x0, []
        for n in range(10 * max_steps + 10):
            s = sense(x)
            m = mapping(s)
            if abs(m) < tol or (honour_limit and n >= max_steps):
                if record_last:
                    out.append(s)
                break
            out.append(s)
            x = update(x, m, rho)
        return np.array(out)

    return motion


def _motion_cases() -> list[Case]:
    def linear_sense(x):
        return 3.0 - 2.0 * x

    specs = [
        ("linear world, mapping zero at 3.2", _linear(0.4, 3.2), linear_sense, 0.5, 0.5, 1e-8, 200),
        ("pan camera, 10 % too steep", _atan_mapping(1.1, 0.17), _pan_sense, 0.3, 0.3, 1e-9, 500),
        ("pan camera, far side", _atan_mapping(0.9, 0.2), _pan_sense, -0.4, 0.7, 1e-9, 500),
        ("step limit of 5", _atan_mapping(1.1, 0.17), _pan_sense, 0.3, 0.05, 1e-9, 5),
        ("start at the stable point", _linear(0.4, 3.0), linear_sense, 0.0, 0.5, 1e-8, 50),
    ]  # fmt: skip
    rng = grading.case_rng(21)
    for k in range(2):
        a, b = rng.uniform(0.8, 1.2), rng.uniform(0.05, 0.3)
        x0, rho = rng.uniform(-0.4, 0.6), rng.uniform(0.05, 0.9)
        specs.append((f"pan camera, drawn ({k + 1})", _atan_mapping(a, b), _pan_sense, x0, rho,
                      1e-9, int(rng.integers(5, 300))))  # fmt: skip
    return [Case(tuple(args), reference_recursive_motion(*args), label) for label, *args in specs]


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_recursive_motion,
    forbid=("course_lib.core.servo.recursive_motion",),
    wrong=[
        lambda: _loop(lambda x, m, rho: x + m),  # sends the whole motion: ρ ignored
        lambda: _loop(lambda x, m, rho: x - rho * m),  # moves against the recalled motion
        lambda: _loop(lambda x, m, rho: x + rho * m, record_last=False),  # drops the last station
        lambda: _loop(lambda x, m, rho: x + rho * m, honour_limit=False),  # no step limit
    ],
)
def check_recursive_motion(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(mapping, sense, x0, rho, tol, max_steps)`` → the sensor value at every station."""
    return grading.check_function(
        "recursive_motion",
        answer,
        _motion_cases(),
        grading.close(atol=1e-9),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 2. the stable pattern S'_ref


def reference_stable_pattern(mapping, low, high):
    """The zero of a monotonic 1-D mapping on [low, high], by SciPy's brentq."""
    from scipy.optimize import brentq

    return brentq(mapping, low, high, xtol=1e-12)


def _grid_zero(mapping, low, high):
    s = np.linspace(low, high, 1001)
    return float(s[np.argmin([abs(mapping(x)) for x in s])])


def _short_bisection(mapping, low, high, halvings=8):
    for _ in range(halvings):
        mid = 0.5 * (low + high)
        low, high = (low, mid) if mapping(low) * mapping(mid) <= 0 else (mid, high)
    return 0.5 * (low + high)


def _stable_cases() -> list[Case]:
    return [
        Case((_atan_mapping(1.1, 0.17), -320.0, 320.0), F * math.tan(0.17 / 1.1), "a·atan − b"),
        Case((lambda s: s**3 + s - 2, -5.0, 5.0), 1.0, "s³ + s − 2"),
        Case((_linear(0.4, 3.2), 0.0, 10.0), 3.2, "0.4·(s − 3.2)"),
        Case((lambda s: math.tanh(s - 0.3), -50.0, 20.0), 0.3, "tanh(s − 0.3): flat far out"),
        *_drawn_zeros(),
    ]


def _drawn_zeros() -> list[Case]:
    rng = grading.case_rng(22)
    a, b, c = rng.uniform(0.8, 1.2), rng.uniform(0.05, 0.3), rng.uniform(-10, 10)
    roots = np.roots([1.0, 0.0, 1.0, -c])  # s³ + s − c rises: one real root
    cubic_root = float(roots[np.argmin(np.abs(roots.imag))].real)
    return [
        Case((_atan_mapping(a, b), -320.0, 320.0), F * math.tan(b / a), "a drawn a·atan − b"),
        Case((lambda s, c=c: s**3 + s - c, -5.0, 5.0), cubic_root, "a drawn s³ + s − c"),
    ]


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_stable_pattern,
    forbid=tuple(
        f"scipy.optimize.{name}"
        for name in ("brentq", "brenth", "bisect", "ridder", "toms748", "newton", "root_scalar")
    ),
    wrong=[
        lambda: lambda mapping, low, high: 0.5 * (low + high),
        lambda: _grid_zero,  # 1001-point grid: not precise enough
        lambda: _short_bisection,  # 8 halvings only
        lambda: lambda mapping, low, high: F * math.tan(BETA),  # the exact S_ref, not S'_ref
    ],
)
def check_stable_pattern(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(mapping, low, high)`` → S with mapping(S) = 0, to 1e-6."""
    return grading.check_function(
        "stable_pattern",
        answer,
        _stable_cases(),
        grading.close(rtol=0, atol=1e-6),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 3. the largest stable ρ


def reference_rho_limit(mapping, world: PanCamera) -> float:
    """ρ* = 2 / (f'′(S'_ref)·g′(M*)) with M* = f(S'_ref) (linearised eqs. 1–4)."""
    low, high = (float(b[0]) for b in world.sensed_range)
    s_star = reference_stable_pattern(mapping, low, high)
    df = servo.jacobian(lambda s: mapping(float(s[0])), [s_star])[0, 0]
    dg = float(world.dg(world.exact_mapping(s_star)))
    return 2.0 / (df * dg)


def _rho_wrong(numerator: float = 2.0, at_reference: bool = False, with_dg: bool = True):
    def rho(mapping, world):
        low, high = (float(b[0]) for b in world.sensed_range)
        s_star = reference_stable_pattern(mapping, low, high)
        df = servo.jacobian(lambda s: mapping(float(s[0])), [s_star])[0, 0]
        dg = float(world.dg(0.0 if at_reference else world.exact_mapping(s_star)))
        return numerator / (df * (dg if with_dg else 1.0))

    return rho


def _rho_cases() -> list[Case]:
    pan, wide = PanCamera(), PanCamera(focal=300.0, bearing=0.1, half_width=300.0)
    cases = []
    for a, b in ((1.1, 0.17), (0.8, 0.25), (1.0, 0.2)):
        cases.append(Case((_atan_mapping(a, b), pan), 2.0 / a, f"{a}·atan(s/F) − {b}"))
    for world, c, s0, label in ((pan, 0.002, 200.0, "F = 400"), (wide, 0.003, -150.0, "F = 300")):
        f_ = world.focal
        cases.append(Case((_linear(c, s0), world), 2 * f_ / (c * (f_**2 + s0**2)), label))
    rng = grading.case_rng(23)
    a, b = rng.uniform(0.8, 1.2), rng.uniform(0.05, 0.3)
    cases.append(Case((_atan_mapping(a, b), pan), 2.0 / a, "a drawn a·atan(s/F) − b"))
    c, s0 = rng.uniform(0.001, 0.004), rng.uniform(-200, 200)
    cases.append(Case((_linear(c, s0), pan), 2 * F / (c * (F**2 + s0**2)), "a drawn line"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_rho_limit,
    wrong=[
        lambda: _rho_wrong(numerator=1.0),  # the one-step ρ, not the boundary
        lambda: _rho_wrong(at_reference=True),  # g′ at the true reference, not at S'_ref
        lambda: _rho_wrong(with_dg=False),  # forgets the world's slope g′
    ],
)
def check_rho_limit(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(mapping, world)`` → the largest stable scale factor, relative error ≤ 1e-4."""
    return grading.check_function(
        "rho_limit",
        answer,
        _rho_cases(),
        grading.close(rtol=1e-4, atol=0),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 4. predict the fastest ρ


@grading.exercise(
    CHAPTER,
    reference=lambda: lambda k: 1.0 / k,
    wrong=[
        lambda: lambda k: 0.5,  # the fraction ρ_fastest/ρ* = 0.5, whatever k is
        lambda: lambda k: 2.0 / k,  # the boundary ρ*, not the fastest ρ
        lambda: lambda k: 0.5 / k,  # half of the one-step value
        lambda: lambda k: k,  # the loop gain itself
    ],
)
def check_predicted_fastest(answer, quiet: bool = False) -> grading.CheckResult:
    """Predict, then run: ``answer(k)`` → the scale factor that needs the fewest steps near
    S'_ref when the loop gain there is k = f'·g' (linearisation: one step, 1 − ρk = 0), at the
    notebook's k and at drawn ones."""
    gains = [2.0, 0.8, *np.round(grading.case_rng(24).uniform(0.3, 4.0, 2), 3)]
    cases = [Case((float(k),), 1.0 / k, f"k = {k:g}") for k in gains]
    return grading.check_function(
        "predicted_fastest",
        answer,
        cases,
        grading.relative_error(0.01),
        show_inputs=False,
        quiet=quiet,
    )
