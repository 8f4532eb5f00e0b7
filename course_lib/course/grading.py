"""Checks for the exercises: run a student's function (or value) on cases with known answers.

A check never raises on a student's mistake. It prints one line per case and returns a
:class:`CheckResult`; later cells call :meth:`CheckResult.choose` to use the student's work when
it passed and the library's reference (with a visible note) when it did not.

Every chapter's checks are registered with :func:`exercise` so that the test suite can show each
one failing on a deliberately wrong implementation and passing on the reference, and so that the
hidden tests (:mod:`course_lib.course.hidden`) can grade it afresh. A visible check says which
case failed and how (its input, what the answer returned or raised), never the expected value:
a "predict" exercise's answer or the reference's output stays out of the notebook. Cases drawn
with :func:`case_rng` are fixed in the visible check and drawn anew in a hidden test. With the
environment variable ``COURSE_LIB_CASE_TIMEOUT`` set (seconds), a case that runs longer fails as
timed out, and the check stops there.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from course_lib.core import validate

PASSED = "passed"
FAILED = "failed"
NOT_IMPLEMENTED = "not implemented yet"

_SYMBOL = {PASSED: "✔", FAILED: "✘", NOT_IMPLEMENTED: "…"}
CASE_TIMEOUT_ENV = "COURSE_LIB_CASE_TIMEOUT"
# set only by a hidden test's process (course_lib.course.hidden): the seed of its drawn cases
_hidden_seed: int | None = None
_student_depth = 0  # > 0 while a check runs the student's answer


def case_rng(seed: int) -> np.random.Generator:
    """The random generator a check draws its cases from: seeded with ``seed`` in the visible
    check, and with a draw made at grade time (that the notebook cannot know) in a hidden test."""
    if _hidden_seed is None:
        return np.random.default_rng(seed)
    return np.random.default_rng([_hidden_seed, seed])


def is_hidden() -> bool:
    """Whether the checks run inside a hidden test (cases drawn at grade time)."""
    return _hidden_seed is not None


def in_student_code() -> bool:
    """Whether a check is running the student's answer right now (the hidden test's forbidden
    callables raise only then, so the check itself may still compute its expected values)."""
    return _student_depth > 0


class CaseTimeout(BaseException):
    """A case ran past the time limit (a BaseException: a student's ``except Exception`` in a
    loop must not swallow it)."""


@dataclass(frozen=True)
class Case:
    """One input with its known answer. ``args`` are passed positionally to the function."""

    args: tuple
    expected: Any
    label: str = ""
    kwargs: dict = field(default_factory=dict)


@dataclass
class CaseResult:
    case: Case
    status: str
    received: Any = None
    message: str = ""


@dataclass
class CheckResult:
    """The verdict of one check: ``status`` is passed, failed or not implemented yet."""

    name: str
    cases: list[CaseResult]

    @property
    def status(self) -> str:
        states = {c.status for c in self.cases}
        if states == {PASSED}:
            return PASSED
        if NOT_IMPLEMENTED in states:
            return NOT_IMPLEMENTED
        return FAILED

    @property
    def passed(self) -> bool:
        return self.status == PASSED

    def choose(self, student: Any, reference: Any, reference_name: str = "") -> Any:
        """Return ``student`` if this check passed, else ``reference`` with a visible note."""
        if self.passed:
            print(f"[{self.name}] using your implementation.")
            return student
        where = reference_name or getattr(reference, "__qualname__", "the reference")
        print(f"[{self.name}] {self.status}: falling back to course_lib's {where}.")
        return reference

    def __repr__(self) -> str:
        return f"CheckResult({self.name!r}, {self.status}, {len(self.cases)} cases)"


def _short(x: Any, limit: int = 160) -> str:
    if isinstance(x, np.ndarray):
        text = np.array2string(x, precision=4, suppress_small=True, threshold=12)
    elif isinstance(x, float):
        text = f"{x:.6g}"
    else:
        text = repr(x)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def close(rtol: float = 1e-6, atol: float = 1e-8) -> Callable[[Any, Any], bool]:
    """Comparison: same shape and numerically close (NaN never matches)."""
    validate.real(rtol, "rtol", low=0.0)
    validate.real(atol, "atol", low=0.0)

    def compare(received: Any, expected: Any) -> bool:
        try:
            r = np.asarray(received, dtype=float)
            e = np.asarray(expected, dtype=float)
        except (TypeError, ValueError):
            return False
        return r.shape == e.shape and bool(np.all(np.isfinite(r))) and np.allclose(r, e, rtol, atol)

    return compare


def equal(received: Any, expected: Any) -> bool:
    """Comparison: exact equality (for labels, booleans, integers)."""
    try:
        result = received == expected
        return bool(np.all(result)) if isinstance(result, np.ndarray) else bool(result)
    except Exception:
        return False


def case_timeout() -> float | None:
    """Seconds a case may run (``COURSE_LIB_CASE_TIMEOUT``), or None for no limit."""
    text = os.environ.get(CASE_TIMEOUT_ENV, "").strip()
    if not text:
        return None
    try:
        seconds = float(text)
    except ValueError:
        raise ValueError(f"{CASE_TIMEOUT_ENV}: expected seconds, got {text!r}") from None
    return validate.positive(seconds, f"{CASE_TIMEOUT_ENV} (seconds a case may run)")


@contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """Raise :class:`CaseTimeout` in the block after ``seconds`` (SIGALRM: main thread only)."""
    if seconds is None or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum: int, frame: Any) -> None:
        raise CaseTimeout(f"timed out after {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _call_student(func: Callable, case: Case) -> Any:
    global _student_depth
    _student_depth += 1
    try:
        return func(*case.args, **case.kwargs)
    finally:
        _student_depth -= 1


def _run_case(func: Callable, case: Case, compare: Callable[[Any, Any], bool]) -> CaseResult:
    limit = case_timeout()  # outside the try: a bad setting is the grader's error
    try:
        with time_limit(limit):
            received = _call_student(func, case)
    except CaseTimeout as exc:
        return CaseResult(case, FAILED, message=str(exc))
    except NotImplementedError:
        return CaseResult(case, NOT_IMPLEMENTED, message="raises NotImplementedError")
    except Exception as exc:  # a student's bug must not crash the notebook
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" (line {tb[-1].lineno})" if tb else ""
        return CaseResult(case, FAILED, message=f"raised {type(exc).__name__}: {exc}{where}")
    try:
        ok = compare(received, case.expected)
    except Exception as exc:
        return CaseResult(case, FAILED, received, f"could not be compared: {exc}")
    if ok:
        return CaseResult(case, PASSED, received)
    why = f"returned {_short(received)}: {_why(received, case)}"
    return CaseResult(case, FAILED, received, why)


def _why(received: Any, case: Case) -> str:
    """What property of a rejected answer failed, without showing the expected value."""
    if received is None:
        return "a value was expected (did the function return?)"
    try:
        r, e = np.asarray(received, dtype=float), np.asarray(case.expected, dtype=float)
    except (TypeError, ValueError):
        return "not the expected answer"
    if r.shape != e.shape:
        return f"shape {r.shape}, expected shape {e.shape}"
    if not np.all(np.isfinite(r)) and np.all(np.isfinite(e)):
        return "not finite (NaN or inf)"
    return "wrong value"


def _print(result: CheckResult, show_inputs: bool) -> None:
    n_ok = sum(c.status == PASSED for c in result.cases)
    print(f"{_SYMBOL[result.status]} {result.name}: {result.status} ({n_ok}/{len(result.cases)})")
    if result.status == NOT_IMPLEMENTED:
        return
    for i, cr in enumerate(result.cases, 1):
        if cr.status == PASSED:
            continue
        label = cr.case.label or f"case {i}"
        print(f"    ✘ {label}")
        if show_inputs:
            print(f"      input:    {_short(cr.case.args)}")
        print(f"      {cr.message}")


def check_function(
    name: str,
    func: Callable,
    cases: Sequence[Case],
    compare: Callable[[Any, Any], bool] | None = None,
    show_inputs: bool = True,
    quiet: bool = False,
) -> CheckResult:
    """Run ``func`` on every case and print a verdict. Stops at the first NotImplementedError."""
    validate.text(name, "name")
    if isinstance(cases, str | bytes) or not isinstance(cases, Sequence) or not cases:
        raise ValueError(f"cases must be a non-empty sequence of Case, got {cases!r}")
    for i, case in enumerate(cases):
        if not isinstance(case, Case):
            raise validate.ArgumentTypeError(f"cases[{i}] must be a Case, got {case!r}")
    compare = validate.function(compare or close(), "compare", "(received, expected) -> bool")
    results: list[CaseResult] = []
    if not callable(func):
        results.append(CaseResult(cases[0], FAILED, func, f"expected a function, got {func!r}"))
    else:
        for case in cases:
            cr = _run_case(func, case, compare)
            results.append(cr)
            if cr.status == NOT_IMPLEMENTED or cr.message.startswith("timed out"):
                break
    result = CheckResult(name, results)
    if not quiet:
        _print(result, show_inputs)
    return result


def check_value(
    name: str,
    value: Callable[[], Any] | Any,
    expected: Any,
    compare: Callable[[Any, Any], bool] | None = None,
    label: str = "",
    quiet: bool = False,
) -> CheckResult:
    """Check one answer. Pass a zero-argument function to let NotImplementedError be caught."""
    func = value if callable(value) else (lambda: value)
    return check_function(name, func, [Case((), expected, label)], compare, False, quiet)


def relative_error(tol: float) -> Callable[[Any, Any], bool]:
    """Comparison for predicted quantities: |received − expected| ≤ tol·|expected|; a received
    value that is no number (None, a list, a string) simply fails."""
    validate.real(tol, "tol", low=0.0)

    def compare(received: Any, expected: Any) -> bool:
        if isinstance(received, str | bytes):
            return False  # a number in a string ('2.0') is no number, though float() reads it
        try:
            r = float(received)
        except (TypeError, ValueError):
            return False
        e = float(expected)
        return math.isfinite(r) and abs(r - e) <= tol * abs(e)

    return compare


# ---------------------------------------------------------------- registry of exercises


@dataclass(frozen=True)
class Exercise:
    """A check together with an answer it must accept and answers it must reject.

    ``check`` takes the student's function (or value) and returns a :class:`CheckResult`;
    ``reference`` must pass; every element of ``wrong`` must fail. ``forbid`` names (dotted
    paths) the callables an answer must not call, beside the reference itself: in the hidden
    test they raise while the answer runs (e.g. SciPy's one-liner where the exercise is the
    derivation).
    """

    chapter: str
    name: str
    check: Callable[..., CheckResult]
    reference: Callable[[], Any]
    wrong: tuple[Callable[[], Any], ...]
    forbid: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        return f"{self.chapter}.{self.name}"


EXERCISES: dict[str, Exercise] = {}


def exercise(
    chapter: str,
    reference: Callable[[], Any],
    wrong: Sequence[Callable[[], Any]],
    forbid: Sequence[str] = (),
):
    """Register a check. ``reference`` and each of ``wrong`` are factories giving the answer;
    ``forbid``: dotted paths of callables the answer must not call (see :class:`Exercise`)."""

    def decorate(check: Callable[..., CheckResult]) -> Callable[..., CheckResult]:
        key = f"{chapter}.{check.__name__}"
        if not wrong:
            raise ValueError(f"exercise {key}: give at least one wrong implementation")
        EXERCISES[key] = Exercise(
            chapter, check.__name__, check, reference, tuple(wrong), tuple(forbid)
        )
        return check

    return decorate


def verdicts(results: dict[str, CheckResult]) -> dict[str, dict]:
    """Check results as plain data: status, cases passed, and the first failing case."""
    out = {}
    for key, result in results.items():
        failing = [(i, c) for i, c in enumerate(result.cases, 1) if c.status != PASSED]
        where = ""
        if failing:
            i, bad = failing[0]
            where = f"{bad.case.label or f'case {i}'}: {bad.message}"
        out[key] = {
            "status": result.status,
            "cases_passed": sum(c.status == PASSED for c in result.cases),
            "cases": len(result.cases),
            "failing_case": where,
        }
    return out


def not_implemented(*args: Any, **kwargs: Any) -> Any:
    """A stand-in for an unimplemented exercise (what the student notebook starts with)."""
    raise NotImplementedError()


@dataclass
class Summary:
    results: list[CheckResult]

    def assert_all_passed(self) -> None:
        bad = [r for r in self.results if not r.passed]
        if bad:
            raise AssertionError(
                "checks not passed: " + ", ".join(f"{r.name} ({r.status})" for r in bad)
            )


def summary(*results: CheckResult) -> Summary:
    """Print one line per exercise check of this notebook."""
    print("Exercise summary")
    for r in results:
        print(f"  {_SYMBOL[r.status]} {r.name}: {r.status}")
    return Summary(list(results))
