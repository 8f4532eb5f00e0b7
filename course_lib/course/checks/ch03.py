"""Chapter 03 checks: network shift (WH §II-C, eqs. 5–6), stable points, the n-D ρ boundary.

Shifted mappings are checked by their values at probe points against the closed forms
f'(S) − f'(S_g) and f'(S − S_g + S'_ref), on a 1-D and a 2-D mapping.
"""

from __future__ import annotations

import numpy as np

from course_lib.core import servo
from course_lib.course import grading
from course_lib.course.grading import Case
from course_lib.wh import toy_worlds

CHAPTER = "03"


def _f1(s):
    """A 1-D learned-like mapping: 1.1·atan(s/400) − 0.17 (S'_ref = 400·tan(0.17/1.1))."""
    return 1.1 * np.arctan(np.asarray(s, float) / 400.0) - 0.17


S_REF_1 = 400.0 * np.tan(0.17 / 1.1)
A2 = np.array([[0.002, 0.0005], [-0.0003, 0.004]])


def _f2(s):
    """A 2-D mapping: A·tanh-squashed sensors, zero at (50, 80)."""
    s = np.asarray(s, float)
    return np.tanh((s - np.array([50.0, 80.0])) / 200.0) @ (200.0 * A2.T)


S_REF_2 = np.array([50.0, 80.0])
PROBES_1 = [np.array([v]) for v in (-250.0, 0.0, 40.0, 199.0)]
PROBES_2 = [np.array(v) for v in ((0.0, 60.0), (120.0, 95.0), (-80.0, 140.0))]


def _probe(shift):
    """Turn a shift-maker into a function of (mapping, goal, ..., S) for the cases."""

    def evaluate(*args):
        *make_args, s = args
        return np.asarray(shift(*make_args)(s), float)

    return evaluate


# ---------------------------------------------------------------- 1. output shift (eq. 6)


def _drawn(n: int, seed: int) -> list[tuple]:
    """(mapping, goal, probes) drawn with grading.case_rng: cases the visible check fixes."""
    rng = grading.case_rng(seed)
    return [
        (_f1, rng.uniform(-200, 200, 1), list(rng.uniform(-300, 300, (n, 1)))),
        (_f2, rng.uniform(-100, 150, 2), list(rng.uniform(-150, 200, (n, 2)))),
    ]


def _output_cases() -> list[Case]:
    cases = []
    for f, goal, probes in (
        (_f1, np.array([150.0]), PROBES_1),
        (_f2, np.array([90.0, 70.0]), PROBES_2),
        *_drawn(2, 31),
    ):
        for s in [goal, *probes]:
            cases.append(Case((f, goal, s), f(s) - f(goal), f"{f.__name__}, S = {s.tolist()}"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: servo.output_shift,
    wrong=[
        lambda: lambda f, g: lambda s: f(s) + f(g),  # sign of the shift
        lambda: lambda f, g: lambda s: f(np.asarray(s) - g),  # shifts the input instead
        lambda: lambda f, g: lambda s: f(g),  # the constant M0
    ],
)
def check_output_shift(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(mapping, s_goal)`` → f'' with f''(S) = f'(S) − f'(S_g) (eq. 6)."""
    return grading.check_function(
        "output_shift",
        _probe(answer),
        _output_cases(),
        grading.close(atol=1e-12),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 2. input shift (eq. 5)


def _input_cases() -> list[Case]:
    cases = []
    refs = {_f1: np.array([S_REF_1]), _f2: S_REF_2}
    for f, goal, ref, probes in (
        (_f1, np.array([150.0]), np.array([S_REF_1]), PROBES_1),
        (_f2, np.array([90.0, 70.0]), S_REF_2, PROBES_2),
        *((f, g, refs[f], p) for f, g, p in _drawn(2, 32)),
    ):
        for s in [goal, *probes]:
            cases.append(
                Case((f, goal, ref, s), f(s - goal + ref), f"{f.__name__}, S = {s.tolist()}")
            )
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: servo.input_shift,
    wrong=[
        lambda: lambda f, g, r: lambda s: f(np.asarray(s) + g - r),  # shifted the wrong way
        lambda: lambda f, g, r: lambda s: f(np.asarray(s) - g),  # forgets S'_ref
        lambda: lambda f, g, r: servo.output_shift(f, g),  # eq. 6 instead of eq. 5
    ],
)
def check_input_shift(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(mapping, s_goal, s_ref_learned)`` → f'' with f''(S) = f'(S − S_g + S'_ref)."""
    return grading.check_function(
        "input_shift",
        _probe(answer),
        _input_cases(),
        grading.close(atol=1e-12),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 3. the stable points of a curve


def reference_stable_points(mapping, low, high):
    """Zero crossings of a 1-D mapping on [low, high] where its slope is > 0, sorted.

    In our worlds g′ > 0, so these are the points that attract a run for small ρ.
    """
    zeros = toy_worlds.zero_crossings(lambda s: mapping(np.asarray(s)[..., 0]), low, high)
    h = 1e-6
    return np.array([z for z in zeros if mapping(z + h) - mapping(z - h) > 0])


def _all_zeros(mapping, low, high):
    return toy_worlds.zero_crossings(lambda s: mapping(np.asarray(s)[..., 0]), low, high)


def _unstable_zeros(mapping, low, high):
    h = 1e-6
    return np.array([z for z in _all_zeros(mapping, low, high) if mapping(z + h) < mapping(z - h)])


def _coarse_zeros(mapping, low, high):  # sign changes on a 101-point grid, not refined
    s = np.linspace(low, high, 101)
    v = mapping(s)
    return s[1:][(v[:-1] < 0) & (v[1:] > 0)]


def _stable_point_cases() -> list[Case]:
    return [
        Case(
            (lambda s: (s - 1) * (s + 2) * (s - 3.5), -5.0, 5.0),
            np.array([-2.0, 3.5]),
            "(s − 1)(s + 2)(s − 3.5)",
        ),
        Case((np.sin, -4.0, 10.0), np.array([0.0, 2 * np.pi]), "sin on [−4, 10]"),
        Case((_f1, -320.0, 320.0), np.array([S_REF_1]), "monotonic: one stable point"),
        Case((lambda s: s**2 + 1, -5.0, 5.0), np.array([]), "no zero crossing"),
        Case((lambda s: 0.3 - s, -5.0, 5.0), np.array([]), "one zero, wrong slope"),
        *_drawn_cubics(),
    ]


def _drawn_cubics() -> list[Case]:
    """c·(s − r1)(s − r2)(s − r3) with drawn roots: stable where the slope is > 0."""
    rng = grading.case_rng(33)
    cases = []
    for k, c in enumerate((1.0, -1.0)):
        r = np.sort(rng.uniform(-4, 4, 3))
        r[1] = max(r[1], r[0] + 0.5)  # apart enough for any grid-based search
        r[2] = max(r[2], r[1] + 0.5)
        stable = r[[0, 2]] if c > 0 else r[[1]]

        def cubic(s, r=r, c=c):
            return c * (s - r[0]) * (s - r[1]) * (s - r[2])

        cases.append(Case((cubic, -5.0, 6.0), stable, f"a cubic with drawn roots ({k + 1})"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_stable_points,
    wrong=[lambda: _all_zeros, lambda: _unstable_zeros, lambda: _coarse_zeros],
)
def check_stable_points(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(mapping, low, high)`` → sorted zero crossings with a positive slope, to 1e-6."""
    return grading.check_function(
        "stable_points",
        answer,
        _stable_point_cases(),
        grading.close(rtol=0, atol=1e-6),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 4. the n-D ρ boundary


def _rho_cases() -> list[Case]:
    rot = np.array([[1.0, -1.0], [1.0, 1.0]])  # eigenvalues 1 ± i
    jf = np.array([[0.5, 0.1, 0.0], [0.0, 0.2, 0.3]])
    jg = np.array([[2.0, 0.0], [0.5, 1.0], [0.0, 3.0]])
    return [
        Case((np.array([[0.5]]), np.array([[2.0]])), 2.0, "1-D: 2/(f′g′)"),
        Case((np.diag([1.0, 4.0]), np.eye(2)), 0.5, "diagonal"),
        Case((rot, np.eye(2)), 1.0, "complex eigenvalues 1 ± i"),
        Case((jf, jg), servo.largest_stable_rho(jf, jg), "2×3 times 3×2"),
        Case((np.diag([1.0, -1.0]), np.eye(2)), 0.0, "a wrong sign: no stable ρ"),
        *_drawn_jacobians(),
    ]


def _drawn_jacobians() -> list[Case]:
    rng = grading.case_rng(34)
    cases = []
    for k in range(3):
        jf = rng.normal(size=(2, 3))
        jg = np.linalg.pinv(jf) @ (np.eye(2) + 0.6 * rng.normal(size=(2, 2)))
        cases.append(Case((jf, jg), servo.largest_stable_rho(jf, jg), f"drawn 2×3, 3×2 ({k + 1})"))
    return cases


def _by_modulus(jf, jg):
    mu = np.linalg.eigvals(np.asarray(jf) @ np.asarray(jg))
    return float(2 / np.max(np.abs(mu)))


def _by_real_part(jf, jg):
    mu = np.linalg.eigvals(np.asarray(jf) @ np.asarray(jg))
    return float(2 / np.max(mu.real)) if np.all(mu.real > 0) else 0.0


@grading.exercise(
    CHAPTER,
    reference=lambda: servo.largest_stable_rho,
    wrong=[lambda: _by_modulus, lambda: _by_real_part],
)
def check_largest_stable_rho(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(jf, jg)`` → sup ρ with every |1 − ρ·μ| < 1 (μ: eigenvalues of J_f·J_g)."""
    return grading.check_function(
        "largest_stable_rho",
        answer,
        _rho_cases(),
        grading.close(rtol=1e-9),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 5. steps from the loop gain


def reference_steps_to_converge(k, rho, ratio):
    """Steps n until the linearised error |1 − ρk|^n has shrunk by ``ratio`` (≥ 1); inf if never.

    Chapter 02's linearisation: near the goal each step multiplies the recalled motion by
    1 − ρk, so n = ⌈ln(ratio) / −ln|1 − ρk|⌉, one step when ρk = 1, none when ratio ≤ 1.
    """
    q = abs(1.0 - rho * k)
    if ratio <= 1:
        return 0
    if q == 0:
        return 1
    if q >= 1:
        return float("inf")
    return int(np.ceil(np.log(ratio) / -np.log(q)))


def _simulated_steps(k, rho, ratio, limit=100_000):
    """The same count by running e_{n+1} = (1 − ρk) e_n from e_0 = 1 (an independent form)."""
    e, n = 1.0, 0
    while abs(e) * ratio > 1.0:
        if n >= limit:
            return float("inf")
        e, n = (1.0 - rho * k) * e, n + 1
    return n


def _steps_cases() -> list[Case]:
    specs: list[tuple] = [
        ((1.0, 0.5, 1e3), "the exact slope at ρ = 0.5: halving"),
        ((1.4, 1.0, 1e3), "overshoot: 1 − ρk < 0 still converges, alternating"),
        ((0.8, 0.3, 5e5), "a cautious step"),
        ((1.0, 1.0, 1e6), "ρk = 1: one step"),
        ((2.5, 1.0, 1e3), "ρk > 2: diverges"),
        ((1.2, 0.2, 1.0), "nothing to shrink"),
        ((0.05, 0.7, 50.0), "a tiny loop gain: many steps"),
    ]
    rng = grading.case_rng(35)
    for k in range(4):
        args = (rng.uniform(0.3, 2.0), rng.uniform(0.1, 1.2), float(10 ** rng.uniform(1, 6)))
        specs.append((tuple(float(a) for a in args), f"drawn gain and ratio ({k + 1})"))
    return [Case(args, _simulated_steps(*args), label) for args, label in specs]


def _same_count(received, expected) -> bool:
    try:
        r = float(received)
    except (TypeError, ValueError):
        return False
    return r == expected


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_steps_to_converge,
    wrong=[
        lambda: lambda k, rho, r: int(np.floor(np.log(r) / -np.log(abs(1 - rho * k)))),
        lambda: lambda k, rho, r: int(np.ceil(np.log(r) / -np.log(rho * k))),  # ρk, not 1 − ρk
        lambda: lambda k, rho, r: int(np.ceil(np.log(r) / abs(np.log(abs(1 - rho * k) + 1e-300)))),
        lambda: lambda k, rho, r: int(np.ceil(np.log(r) / (rho * k))),  # e^{−ρk}, continuous time
    ],
)
def check_steps_to_converge(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(k, rho, ratio)`` → the steps until |1 − ρk|^n ≤ 1/ratio; inf when |1 − ρk| ≥ 1."""
    return grading.check_function(
        "steps_to_converge", answer, _steps_cases(), _same_count, quiet=quiet
    )


@grading.exercise(
    CHAPTER,
    reference=lambda: lambda rho: int(np.ceil(np.log(0.5 / 1e-6) / -np.log(abs(1 - rho)))),
    wrong=[
        lambda: lambda rho: 19,  # the count at ρ = 0.5, for every ρ
        lambda: lambda rho: int(np.ceil(np.log(0.5 / 1e-6) / -np.log(rho))),  # ρ, not 1 − ρ
        lambda: lambda rho: int(np.ceil(np.log(0.5 / 1e-6) / rho)),  # e^{−ρ}, continuous time
    ],
    forbid=("course_lib.course.checks.ch03.reference_steps_to_converge",),
)
def check_predicted_steps(answer, quiet: bool = False) -> grading.CheckResult:
    """Predict, then run: ``answer(rho)`` → steps at k = 1 from a 0.5 rad motion down to 1e-6 rad,
    at the prose's ρ = 0.5, at ρ = 0.2 and at drawn scale factors."""
    rhos = [0.5, 0.2, *np.round(grading.case_rng(36).uniform(0.1, 1.9, 2), 3)]
    cases = [Case((float(r),), _simulated_steps(1.0, r, 0.5 / 1e-6), f"ρ = {r:g}") for r in rhos]
    return grading.check_function(
        "predicted_steps", answer, cases, _same_count, show_inputs=False, quiet=quiet
    )
