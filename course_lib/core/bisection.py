"""Bisection of a yes/no boundary on one real parameter.

Used where the question is "how far can a parameter go before a test fails" and the test is a
whole simulation (a servo run converging, the bowl staying in the activation area): a predicate,
not a function with a sign, so SciPy's root finders do not apply directly.
"""

from __future__ import annotations

from collections.abc import Callable

from course_lib.core import validate


def bisect(
    inside: Callable[[float], bool],
    low: float,
    high: float,
    *,
    iterations: int | None = None,
    tol: float | None = None,
) -> float:
    """The boundary between ``low`` (where ``inside`` holds) and ``high`` (where it does not).

    Halves [low, high] ``iterations`` times, or until it is at most ``tol`` wide (give exactly
    one), and returns the midpoint. The caller vouches for ``inside(low)`` and not
    ``inside(high)``; they are not evaluated here.
    """
    validate.function(inside, "inside", "float -> bool")
    if (iterations is None) == (tol is None):
        raise ValueError(f"give exactly one of iterations and tol, got {iterations!r} and {tol!r}")
    low, high = validate.real(low, "low"), validate.real(high, "high")
    if iterations is not None:
        for _ in range(validate.count(iterations, "iterations")):
            mid = 0.5 * (low + high)
            low, high = (mid, high) if inside(mid) else (low, mid)
    else:
        tol = validate.positive(tol, "tol")
        while abs(high - low) > tol:
            mid = 0.5 * (low + high)
            low, high = (mid, high) if inside(mid) else (low, mid)
    return 0.5 * (low + high)
