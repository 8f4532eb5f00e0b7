"""Argument checks shared by the public entry points: one owner per check, one message style.

Every check returns the value normalised (a Python ``float`` or ``int``, a float64 array, a tuple)
or raises an error whose message starts with the argument's name and says what is allowed:

- :class:`ArgumentTypeError` for a value of the wrong kind (a string or ``None`` where a number
  is asked, a ``bool`` or a float where a count is asked). It is both a ``TypeError`` and a
  ``ValueError`` (as numpy's ``AxisError`` is both an ``IndexError`` and a ``ValueError``), so
  callers that catch ``ValueError`` for bad input keep working;
- ``ValueError`` for a value of the right kind that is wrong: NaN or infinite, out of its
  range, an array of the wrong shape.

Checking at the entry point keeps the errors out of numpy, torch and MuJoCo, whose messages do
not name the argument, and stops values such as NaN or 2.5 steps from being silently accepted.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np


class ArgumentTypeError(TypeError, ValueError):
    """A value of the wrong kind for its argument (a string where a number is asked...)."""


def _describe(value: Any) -> str:
    text = repr(value)
    return f"{text if len(text) <= 60 else text[:57] + '...'} ({type(value).__name__})"


def _range_text(low: float | None, high: float | None, open_low: bool, open_high: bool) -> str:
    lo, hi = (None if v is None else f"{v:g}" for v in (low, high))
    if lo is not None and hi is not None:
        return f"in {'(' if open_low else '['}{lo}, {hi}{')' if open_high else ']'}"
    if lo is not None:
        return f"{'>' if open_low else '≥'} {lo}"
    if hi is not None:
        return f"{'<' if open_high else '≤'} {hi}"
    return ""


def real(
    value: Any,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    open_low: bool = False,
    open_high: bool = False,
    finite: bool = True,
) -> float:
    """``value`` as a float: a real number (not a bool or a string), finite unless
    ``finite=False``, within [low, high] (``open_low``/``open_high``: exclusive ends)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ArgumentTypeError(f"{name} must be a real number, got {_describe(value)}")
    x = float(value)
    where = _range_text(low, high, open_low, open_high)
    if math.isnan(x) or (finite and math.isinf(x)):
        raise ValueError(f"{name} must be a finite number{' ' + where if where else ''}, got {x}")
    too_low = low is not None and (x <= low if open_low else x < low)
    too_high = high is not None and (x >= high if open_high else x > high)
    if too_low or too_high:
        raise ValueError(f"{name} must be {where}, got {x}")
    return x


def positive(value: Any, name: str) -> float:
    """A finite real number > 0."""
    return real(value, name, low=0.0, open_low=True)


def count(value: Any, name: str, *, low: int = 0, high: int | None = None) -> int:
    """``value`` as an int: an integer (Python or numpy, not a bool or a float) in [low, high]."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise ArgumentTypeError(f"{name} must be an integer, got {_describe(value)}")
    n = int(value)
    if n < low or (high is not None and n > high):
        raise ValueError(
            f"{name} must be an integer {_range_text(low, high, False, False)}, got {n}"
        )
    return n


def seed(value: Any, name: str = "seed") -> int:
    """A random seed: an integer ≥ 0 (numpy's and torch's seeds cannot be negative)."""
    return count(value, name, low=0, high=2**63 - 1)


def flag(value: Any, name: str) -> bool:
    """``value`` as a bool: only ``True`` or ``False`` (a string such as ``'no'`` is truthy)."""
    if not isinstance(value, bool | np.bool_):
        raise ArgumentTypeError(f"{name} must be True or False, got {_describe(value)}")
    return bool(value)


def text(value: Any, name: str) -> str:
    """A non-empty string."""
    if not isinstance(value, str):
        raise ArgumentTypeError(f"{name} must be a string, got {_describe(value)}")
    if not value:
        raise ValueError(f"{name} must be a non-empty string")
    return value


def _sequence(value: Any, name: str, length: int | None, min_length: int, what: str) -> None:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        size = f"{length} " if length is not None else ""
        raise ArgumentTypeError(
            f"{name} must be a sequence of {size}{what}, got {_describe(value)}"
        )
    if length is not None and len(value) != length:
        raise ValueError(f"{name} must have {length} entries, got {len(value)}: {value!r}")
    if len(value) < min_length:
        raise ValueError(f"{name} must have at least {min_length} entries, got {value!r}")


def reals(
    value: Any,
    name: str,
    length: int | None,
    *,
    low: float | None = None,
    high: float | None = None,
    open_low: bool = False,
    open_high: bool = False,
    min_length: int = 0,
) -> tuple[float, ...]:
    """A sequence of ``length`` real numbers (any number ≥ ``min_length`` if ``length`` is
    None), each checked as :func:`real` (``name[i]``)."""
    _sequence(value, name, length, min_length, "numbers")
    return tuple(
        real(v, f"{name}[{i}]", low=low, high=high, open_low=open_low, open_high=open_high)
        for i, v in enumerate(value)
    )


def counts(
    value: Any,
    name: str,
    length: int | None = None,
    *,
    low: int = 0,
    high: int | None = None,
    min_length: int = 0,
) -> tuple[int, ...]:
    """A sequence of integers (``length`` of them, if given), each checked as :func:`count`."""
    _sequence(value, name, length, min_length, "integers")
    return tuple(count(v, f"{name}[{i}]", low=low, high=high) for i, v in enumerate(value))


def array(
    value: Any,
    name: str,
    shape: tuple[Any, ...] | None = None,
    *,
    finite: bool = True,
) -> np.ndarray:
    """``value`` as a float64 array of real numbers (no strings, bools, ``None`` or objects).

    ``shape`` lists each axis's size, ``None`` for any size; a leading ``...`` allows any number
    of batch axes before the listed ones: ``(..., 3, 3)`` is a stack of 3×3 matrices.
    """
    try:
        raw = np.asarray(value)
    except ValueError as exc:  # ragged nested sequences
        raise ArgumentTypeError(f"{name} must be an array of numbers, got {value!r}") from exc
    if raw.dtype.kind not in "iuf":
        raise ArgumentTypeError(
            f"{name} must hold real numbers, got {_describe(value)} of dtype {raw.dtype}"
        )
    a = raw.astype(np.float64, copy=False)
    if shape is not None and not _matches(a.shape, shape):
        want = ", ".join("..." if s is Ellipsis else ("n" if s is None else str(s)) for s in shape)
        want += "," if len(shape) == 1 else ""
        raise ValueError(f"{name} must have shape ({want}), got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains non-finite values (NaN or infinite)")
    return a


def _matches(actual: tuple[int, ...], shape: tuple[Any, ...]) -> bool:
    if shape and shape[0] is Ellipsis:
        tail = shape[1:]
        if len(actual) < len(tail):
            return False
        actual = actual[len(actual) - len(tail) :]
        shape = tail
    return len(actual) == len(shape) and all(
        s is None or a == s for a, s in zip(actual, shape, strict=True)
    )


def broadcast(name_a: str, a: tuple[int, ...], name_b: str, b: tuple[int, ...]) -> tuple[int, ...]:
    """The broadcast of shapes ``a`` and ``b``, or ValueError naming both when they do not fit."""
    try:
        return np.broadcast_shapes(a, b)
    except ValueError:
        raise ValueError(
            f"{name_a} (shape {a}) and {name_b} (shape {b}) do not broadcast"
        ) from None


def choice(value: Any, name: str, options: Sequence[Any]) -> Any:
    """``value`` if it is one of ``options`` (compared by equality, types included)."""
    for option in options:
        if type(value) is type(option) and value == option:
            return value
    raise ValueError(f"{name} must be one of {list(options)!r}, got {value!r}")


def function(value: Any, name: str, signature: str = "") -> Callable[..., Any]:
    """``value`` if it is callable; ``signature`` describes what it should take and return."""
    if not callable(value):
        what = f" ({signature})" if signature else ""
        raise ArgumentTypeError(f"{name} must be callable{what}, got {_describe(value)}")
    return value


def keys(value: Any, name: str, allowed: Sequence[str]) -> dict:
    """A dict (``None`` counts as empty) whose keys are all in ``allowed``."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ArgumentTypeError(f"{name} must be a dict or None, got {_describe(value)}")
    unknown = sorted(set(value) - set(allowed), key=str)
    if unknown:
        raise ValueError(f"{name} has unknown keys {unknown}; allowed: {sorted(allowed)}")
    return value
