"""Checks for Chapter 07: the long-range controller (LR §VII)."""

from __future__ import annotations

import numpy as np

from course_lib.course.grading import Case, check_function, exercise
from course_lib.lr import long_range

CHAPTER = "07"


def _same_distance(received, expected) -> bool:
    try:
        r = float(received)
    except (TypeError, ValueError):
        return False
    return r == expected if np.isinf(expected) else bool(np.isclose(r, expected, atol=1e-12))


@exercise(
    CHAPTER,
    reference=lambda: long_range.hand_distance,
    wrong=[
        lambda: lambda h: float(np.linalg.norm(h)) if h is not None else float("inf"),
        lambda: lambda h: 0.0 if h is None else float(np.max(np.abs(h))),
        lambda: lambda h: float("inf") if h is None else float(np.max(h)),
    ],
)
def check_hand_distance(hand_distance, quiet=False):
    """max_i |ι_i^H| (LR §VII), infinite when the hand camera sees nothing."""
    cases = [
        Case((np.array([0.3, -0.5]),), 0.5, "max of the absolute values"),
        Case((np.array([-0.8, 0.1]),), 0.8, "a negative coordinate counts by its size"),
        Case((np.array([0.6, 0.6]),), 0.6, "not the Euclidean norm"),
        Case((None,), float("inf"), "not visible: infinitely far, never admissible"),
    ]
    return check_function("hand_distance", hand_distance, cases, _same_distance, quiet=quiet)


def _affine_cases() -> list[Case]:
    rng = np.random.default_rng(7)
    cases = []
    for label, A, b in [
        ("an affine map with an offset", [[0.2, 0.05], [-0.02, 0.4]], [0.03, -0.01]),
        ("a rotation-like map", [[0.0, -0.3], [0.25, 0.0]], [0.0, 0.1]),
    ]:
        x = rng.uniform(-1, 1, (40, 2))
        A, b = np.asarray(A), np.asarray(b)
        y = x @ A.T + b
        cases.append(Case((x, y), (A, b), label))
    return cases


def _same_affine(received, expected) -> bool:
    try:
        A, b = (np.asarray(v, dtype=float) for v in received)
    except (TypeError, ValueError):
        return False
    return (
        A.shape == (2, 2)
        and b.shape == (2,)
        and np.allclose(A, expected[0], atol=1e-9)
        and np.allclose(b, expected[1], atol=1e-9)
    )


def _no_offset(x, y):
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    return coef.T, np.zeros(2)


def _transposed(x, y):
    A, b = long_range.affine_fit(x, y)
    return A.T, b


@exercise(
    CHAPTER,
    reference=lambda: long_range.affine_fit,
    wrong=[lambda: _no_offset, lambda: _transposed],
)
def check_affine_fit(affine_fit, quiet=False):
    """Least-squares τ ≈ A ι^T + b: the linear baseline the MLP is compared with."""
    return check_function(
        "affine_fit", affine_fit, _affine_cases(), _same_affine, show_inputs=False, quiet=quiet
    )


def _same_axis(received, expected) -> bool:
    try:
        d = np.asarray(received[0] if isinstance(received, tuple) else received, dtype=float)
    except (TypeError, ValueError, IndexError):
        return False
    return d.shape == (2,) and np.isclose(np.linalg.norm(d), 1.0) and abs(d @ expected) > 1 - 1e-9


def _best_direction(J):
    _, _, vt = np.linalg.svd(np.asarray(J, float))
    return vt[0]


def _shortest_column(J):
    J = np.asarray(J, float)
    return np.eye(2)[int(np.argmin(np.linalg.norm(J, axis=0)))]


@exercise(
    CHAPTER,
    reference=lambda: lambda J: long_range.worst_direction(J)[0],
    wrong=[lambda: _best_direction, lambda: _shortest_column],
)
def check_worst_direction(worst_direction, quiet=False):
    """The unit table direction along which the image point moves least per metre."""
    R = np.array([[np.cos(0.4), -np.sin(0.4)], [np.sin(0.4), np.cos(0.4)]])
    sheared = np.array([[8.0, 6.0], [0.0, 2.0]])
    cases = [
        Case((np.diag([8.0, 2.0]),), np.array([0.0, 1.0]), "depth along y resolved 4x worse"),
        Case((np.diag([1.0, 5.0]),), np.array([1.0, 0.0]), "x the worse axis"),
        Case((R @ np.diag([8.0, 2.0]) @ R.T,), R[:, 1], "a camera turned by 0.4 rad"),
        Case((sheared,), np.linalg.svd(sheared)[2][-1], "a sheared view: not a column of J"),
    ]
    return check_function("worst_direction", worst_direction, cases, _same_axis, quiet=quiet)
