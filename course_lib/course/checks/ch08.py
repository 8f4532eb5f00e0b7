"""Checks for Chapter 08: the combined system, pursuit and robustness (LR §VIII)."""

from __future__ import annotations

import numpy as np

from course_lib.course.grading import Case, check_function, equal, exercise
from course_lib.lr import combined

CHAPTER = "08"


def _euclid_mode(hand, table):
    if hand is not None and np.linalg.norm(hand) <= 0.9:
        return "src"
    return "lrc" if table is not None else "hold"


def _blind_lrc(hand, table):
    if hand is not None and np.max(np.abs(hand)) <= 0.9:
        return "src"
    return "lrc"


def _strict(hand, table):
    if hand is not None and np.max(np.abs(hand)) < 0.9:
        return "src"
    return "lrc" if table is not None else "hold"


@exercise(
    CHAPTER,
    reference=lambda: combined.choose_mode,
    wrong=[lambda: _euclid_mode, lambda: _blind_lrc, lambda: _strict],
)
def check_choose_mode(choose_mode, quiet=False):
    """Which controller acts: "src", "lrc" or "hold" (LR §IV-A, Fig. 2)."""
    t = np.array([0.1, 0.2])
    cases = [
        Case((np.array([0.2, -0.3]), t), "src", "well inside the activation area"),
        Case((np.array([0.8, 0.8]), t), "src", "a corner of the area (max norm ≤ 0.9)"),
        Case((np.array([0.9, -0.9]), None), "src", "on the border counts (≤ 0.9)"),
        Case((np.array([0.95, 0.0]), t), "lrc", "seen, but too close to the image border"),
        Case((None, t), "lrc", "only the table camera sees it"),
        Case((np.array([0.95, 0.0]), None), "hold", "near the border and no table point"),
        Case((None, None), "hold", "neither camera sees it: stand still"),
    ]
    return check_function("choose_mode", choose_mode, cases, equal, quiet=quiet)


def _turntable(t, radius, omega=0.21, phase=0.0):
    return combined.Turntable(radius, angular_speed=omega, phase=phase).position(t)


def _constant_speed(t, radius, omega=0.21, phase=0.0):
    w = 0.021 / radius if radius > 0 else 0.0  # every radius at 2.1 cm/s: not a turntable
    return radius * np.array([np.cos(w * t + phase), np.sin(w * t + phase)])


def _swapped(t, radius, omega=0.21, phase=0.0):
    a = omega * t + phase
    return radius * np.array([np.sin(a), np.cos(a)])


@exercise(
    CHAPTER,
    reference=lambda: _turntable,
    wrong=[lambda: _constant_speed, lambda: _swapped],
)
def check_turntable(turntable, quiet=False):
    """The bowl's (x, y) on a turntable centred at the origin (LR §VIII-A)."""
    cases = [
        Case((0.0, 0.10), np.array([0.10, 0.0]), "t = 0: at angle 0"),
        Case((np.pi / 2 / 0.21, 0.10), np.array([0.0, 0.10]), "a quarter turn later"),
        Case((10.0, 0.05), 0.05 * np.array([np.cos(2.1), np.sin(2.1)]), "r = 5 cm after 10 s"),
        Case((3.0, 0.08, 0.21, 1.0), 0.08 * np.array([np.cos(1.63), np.sin(1.63)]), "with a phase"),
    ]
    return check_function("turntable", turntable, cases, quiet=quiet)


def _same_or_nan(received, expected) -> bool:
    try:
        r = float(received)
    except (TypeError, ValueError):
        return False
    return bool(np.isnan(r)) if np.isnan(expected) else bool(np.isclose(r, expected))


def _any_passing(errors, rates, level=0.95):
    ok = np.asarray(errors)[np.asarray(rates) >= level]
    return float(ok.max()) if len(ok) else float("nan")


def _first_failing(errors, rates, level=0.95):
    bad = np.flatnonzero(np.asarray(rates) < level)
    return float(errors[bad[0]]) if len(bad) else float(errors[-1])


@exercise(
    CHAPTER,
    reference=lambda: combined.largest_safe_error,
    wrong=[lambda: _any_passing, lambda: _first_failing],
)
def check_largest_safe_error(largest_safe_error, quiet=False):
    """The largest error up to which every tested size kept ≥ 95 % success (LR §VIII-B)."""
    e = np.array([0.0, 1.0, 2.0, 3.0, 3.5, 4.0, 5.0])
    cases = [
        Case((e, np.array([1, 1, 1, 0.97, 0.95, 0.80, 0.60])), 3.5, "the paper's answer"),
        Case((e, np.array([1, 1, 0.9, 1, 1, 1, 1])), 1.0, "a dip counts, a recovery does not"),
        Case((e, np.ones(7)), 5.0, "never failed: the largest size tested"),
        Case((e, np.array([0.5, 1, 1, 1, 1, 1, 1])), float("nan"), "fails without any error: nan"),
    ]
    return check_function(
        "largest_safe_error", largest_safe_error, cases, _same_or_nan, quiet=quiet
    )
