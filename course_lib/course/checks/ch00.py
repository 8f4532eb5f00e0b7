"""Chapter 00 checks: the Jaco cell's sensors and actions (LR §III, §IV-A, §VI-A).

Every expected answer is known in closed form: centroids of synthetic masks, the [−1, 1] scaling
of pixel coordinates, the sign pattern of a displacement, the activation-area test.
"""

from __future__ import annotations

import numpy as np

from course_lib.course import grading
from course_lib.course.grading import Case
from course_lib.lr.activation import in_activation_area
from course_lib.lr.cell import action_towards
from course_lib.vision import colour

CHAPTER = "00"


def _close_or_none(received, expected) -> bool:
    """Both None, or both numbers and close."""
    if expected is None or received is None:
        return expected is None and received is None
    return grading.close(atol=1e-9)(received, expected)


# ---------------------------------------------------------------- 1. normalise a centroid


def reference_normalise_centroid(u, v, width, height):
    """Pixel (u, v), centres at index + 0.5 → (ι_x, ι_y) with the image edges at ±1."""
    return colour.normalise((u, v), width, height)


def _normalise_cases() -> list[Case]:
    specs = [
        ((39.5, 29.5, 80, 60), "the image centre"),
        ((0.0, 0.0, 80, 60), "the top-left pixel"),
        ((79.0, 59.0, 80, 60), "the bottom-right pixel"),
        ((12.25, 40.0, 80, 60), "a sub-pixel centroid"),
        ((100.0, 30.0, 160, 120), "a wider image"),
        ((10.0, 90.0, 120, 160), "a portrait image"),
    ]
    rng = grading.case_rng(1)
    for k in range(3):
        w, h = (int(n) for n in rng.integers(20, 400, 2))
        specs.append(((rng.uniform(0, w - 1), rng.uniform(0, h - 1), w, h), f"random pixel {k}"))
    return [Case(args, reference_normalise_centroid(*args), label) for args, label in specs]


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_normalise_centroid,
    forbid=("course_lib.vision.colour.normalise",),
    wrong=[
        lambda: lambda u, v, w, h: np.array([2 * u / w - 1, 2 * v / h - 1]),  # pixel corners
        lambda: lambda u, v, w, h: np.array([2 * (u + 0.5) / h - 1, 2 * (v + 0.5) / w - 1]),
        lambda: lambda u, v, w, h: np.array([(u + 0.5) / w, (v + 0.5) / h]),  # [0, 1], not ±1
        lambda: lambda u, v, w, h: np.array([2 * u / (w - 1) - 1, 2 * v / (h - 1) - 1]),
    ],
)
def check_normalise_centroid(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(u, v, width, height)`` → (ι_x, ι_y) in [−1, 1] (LR §VI-A)."""
    return grading.check_function(
        "normalise_centroid", answer, _normalise_cases(), grading.close(atol=1e-9), quiet=quiet
    )


# ---------------------------------------------------------------- 2. centre of gravity, or None


def reference_centre_of_gravity(mask, min_pixels):
    """Mean (column, row) of the set pixels, None if fewer than ``min_pixels`` are set."""
    return colour.centre_of_gravity(mask, min_pixels)


def _mask(h=12, w=16, *boxes):
    m = np.zeros((h, w), np.uint8)
    for r0, r1, c0, c1 in boxes:
        m[r0:r1, c0:c1] = 255
    return m


def _cog_cases() -> list[Case]:
    specs = [
        ((_mask(12, 16, (2, 5, 3, 9)), 1), "a rectangle"),
        ((_mask(12, 16, (0, 2, 0, 2), (10, 12, 14, 16)), 1), "two blobs: their joint centre"),
        ((_mask(12, 16, (1, 9, 2, 3), (8, 9, 2, 10)), 1), "an L shape"),
        ((_mask(12, 16), 1), "an empty mask: not visible"),
        ((_mask(12, 16, (5, 6, 5, 8)), 4), "3 pixels, 4 needed: not visible"),
        ((_mask(12, 16, (5, 7, 5, 7)), 4), "exactly 4 pixels: visible"),
        ((_mask(6, 30, (0, 6, 25, 30)), 1), "a wide mask, right edge"),
    ]
    rng = grading.case_rng(2)
    for k in range(3):
        h, w = (int(n) for n in rng.integers(8, 40, 2))
        boxes = [(*np.sort(rng.integers(0, h, 2)), *np.sort(rng.integers(0, w, 2))) for _ in "ab"]
        specs.append(
            (
                (
                    _mask(h, w, *[(r0, r1 + 1, c0, c1 + 1) for r0, r1, c0, c1 in boxes]),
                    int(rng.integers(1, 6)),
                ),
                f"random mask {k}",
            )
        )
    return [Case(args, reference_centre_of_gravity(*args), label) for args, label in specs]


def _cog_zero_when_empty(mask, min_pixels):
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()]) if len(xs) >= min_pixels else np.zeros(2)


def _cog_ignores_minimum(mask, min_pixels):
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()]) if len(xs) else None


def _cog_row_column(mask, min_pixels):
    ys, xs = np.nonzero(mask)
    return np.array([ys.mean(), xs.mean()]) if len(xs) >= min_pixels else None


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_centre_of_gravity,
    forbid=("course_lib.vision.colour.centre_of_gravity",),
    wrong=[
        lambda: _cog_zero_when_empty,  # "not visible" reported as a number
        lambda: _cog_ignores_minimum,  # a few stray pixels count as the bowl
        lambda: _cog_row_column,  # (row, column) instead of (u, v)
    ],
)
def check_centre_of_gravity(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(mask, min_pixels)`` → (u, v) of the set pixels in pixels, or None."""
    return grading.check_function(
        "centre_of_gravity", answer, _cog_cases(), _close_or_none, show_inputs=False, quiet=quiet
    )


# ---------------------------------------------------------------- 3. an action towards a target


def reference_action_towards(tool, target, step):
    """a_i = sign(target_i − tool_i), 0 within half a step (m)."""
    return action_towards(tool, target, step)


def _action_cases() -> list[Case]:
    s = 0.005
    specs: list[tuple] = [
        (((0, 0, 0.1), (0.1, 0, 0.1), s), "far along +x"),
        (((0.05, 0.02, 0.1), (-0.1, 0.08, 0.05), s), "−x, +y, −z"),
        (((0, 0, 0.1), (0.001, -0.002, 0.1), s), "within half a step: stay"),
        (((0, 0, 0.1), (0.004, -0.004, 0.104), s), "more than half a step on every axis"),
        (((0.1, -0.05, 0.2), (0.1, -0.05, 0.2), s), "at the target"),
        (((0, 0, 0.1), (0.03, 0.0, 0.1), 0.1), "a larger step: stay"),
    ]
    rng = grading.case_rng(3)
    for k in range(4):
        tool, step = rng.uniform(-0.2, 0.2, 3), float(rng.uniform(0.002, 0.02))
        specs.append(((tool, tool + rng.uniform(-2, 2, 3) * step, step), f"random pose {k}"))
    return [Case(args, reference_action_towards(*args), label) for args, label in specs]


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_action_towards,
    forbid=("course_lib.lr.cell.action_towards",),
    wrong=[
        lambda: lambda tool, target, step: np.sign(np.subtract(target, tool)).astype(int),
        lambda: lambda tool, target, step: -action_towards(tool, target, step),  # away
        lambda: lambda tool, target, step: np.clip(np.subtract(target, tool) / step, -1, 1),
    ],
)
def check_action_towards(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(tool, target, step)`` → an action in {−1, 0, 1}³ (LR §VI-A)."""
    return grading.check_function(
        "action_towards", answer, _action_cases(), grading.equal, quiet=quiet
    )


# ---------------------------------------------------------------- 4. the SRC's activation area


def reference_in_activation_area(hand):
    """True iff the bowl is seen and −0.9 ≤ ι_i^H ≤ 0.9 on both axes (LR §IV-A)."""
    return in_activation_area(hand)


def _activation_cases() -> list[Case]:
    specs = [
        (np.array([0.0, 0.0]), "the image centre"),
        (np.array([0.9, -0.9]), "on the border: inside"),
        (np.array([0.95, 0.1]), "x too far out"),
        (np.array([0.2, -0.93]), "y too far out"),
        (None, "not visible"),
        (np.array([-0.5, 0.89]), "inside"),
    ]
    rng = grading.case_rng(4)
    specs += [(rng.uniform(-1.1, 1.1, 2), f"random image point {k}") for k in range(6)]
    return [Case((hand,), reference_in_activation_area(hand), label) for hand, label in specs]


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_in_activation_area,
    forbid=("course_lib.lr.activation.in_activation_area",),
    wrong=[
        lambda: lambda hand: hand is not None,  # anywhere in view
        lambda: lambda hand: hand is not None and bool(np.all(np.abs(hand) < 0.9)),  # border out
        lambda: lambda hand: hand is not None and bool(np.abs(hand[0]) <= 0.9),  # x only
    ],
)
def check_in_activation_area(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(hand)`` → whether the short-range controller may take over (LR §IV-A)."""
    return grading.check_function(
        "in_activation_area", answer, _activation_cases(), grading.equal, quiet=quiet
    )


# ---------------------------------------------------------------- 5. damped least squares


def reference_dls_step(J, e, damping):
    """Δq = Jᵀ(J Jᵀ + λ² I)⁻¹ e: the damped least-squares step of the cell's IK."""
    J, e = np.asarray(J, float), np.asarray(e, float)
    return J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(len(J)), e)


def _svd_filter(J, e, damping):
    """The same step from the SVD: each direction scaled by s/(s² + λ²) (an independent form)."""
    U, s, Vt = np.linalg.svd(np.asarray(J, float), full_matrices=False)
    return Vt.T @ (s / (s**2 + damping**2) * (U.T @ np.asarray(e, float)))


def _dls_cases() -> list[Case]:
    rng = grading.case_rng(3)
    square = rng.normal(size=(6, 6))
    singular = square.copy()
    singular[5] = singular[4]  # two equal rows: one direction the arm cannot move in
    wide = rng.normal(size=(3, 7))  # a redundant arm: 7 joints, 3 task coordinates
    near = np.diag([1.0, 1e-3])
    specs = [
        ((square, rng.normal(size=6), 0.01), "a well-conditioned 6×6 Jacobian, the cell's λ"),
        ((square, rng.normal(size=6), 0.5), "heavy damping"),
        ((singular, rng.normal(size=6), 0.01), "a singular Jacobian"),
        ((wide, rng.normal(size=3), 0.1), "a redundant 3×7 Jacobian"),
        ((near, np.array([0.0, 1.0]), 0.01), "near a singularity: the step stays bounded"),
    ]
    return [Case(args, _svd_filter(*args), label) for args, label in specs]


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_dls_step,
    wrong=[
        lambda: lambda J, e, lam: np.linalg.pinv(J) @ e,  # no damping
        lambda: lambda J, e, lam: J.T @ np.linalg.solve(J @ J.T + lam * np.eye(len(J)), e),  # λ
        lambda: lambda J, e, lam: np.asarray(J).T @ e,  # the gradient step
        lambda: lambda J, e, lam: np.linalg.solve(J + lam * np.eye(len(J)), e),  # J + λI
    ],
)
def check_dls_step(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(J, e, damping)`` → Jᵀ(J Jᵀ + λ² I)⁻¹ e, compared with the SVD form."""
    return grading.check_function(
        "dls_step", answer, _dls_cases(), grading.close(rtol=1e-7, atol=1e-9), False, quiet
    )


@grading.exercise(
    CHAPTER,
    reference=lambda: lambda s: s / (s**2 + 0.01**2),
    wrong=[
        lambda: lambda s: 9.9,  # the value at s = 0.001, for every s
        lambda: lambda s: 1.0 / s,  # undamped
        lambda: lambda s: s / (s**2 + 0.01),  # λ, not λ²
    ],
    forbid=("course_lib.course.checks.ch00.reference_dls_step",),
)
def check_predicted_dls(answer, quiet: bool = False) -> grading.CheckResult:
    """Predict, then run: ``answer(s)`` → Δq_2 for J = diag(1, s), e = (0, 1), λ = 0.01, at the
    prose's s = 0.001, at s = 0.1 and (hidden) at drawn s."""
    drawn = 10 ** grading.case_rng(5).uniform(-4, 0, 2)
    cases = [
        Case((float(s),), float(_svd_filter(np.diag([1.0, s]), np.array([0.0, 1.0]), 0.01)[1]),
             f"s = {s:.3g}")
        for s in (1e-3, 0.1, *drawn)
    ]  # fmt: skip
    return grading.check_function(
        "predicted_dls", answer, cases, grading.relative_error(0.01), show_inputs=False, quiet=quiet
    )
