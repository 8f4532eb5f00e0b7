import numpy as np
import pytest

from course_lib.course import grading
from course_lib.course.grading import FAILED, NOT_IMPLEMENTED, PASSED, Case

CASES = [Case((2.0,), 4.0, "two"), Case((np.array([1.0, 3.0]),), np.array([1.0, 9.0]))]


def test_passed_failed_not_implemented(capsys):
    assert grading.check_function("square", lambda x: x**2, CASES).status == PASSED
    bad = grading.check_function("square", lambda x: x * 2, CASES)
    assert bad.status == FAILED and [c.status for c in bad.cases] == [PASSED, FAILED]
    out = capsys.readouterr().out
    assert "input" in out and "returned [2. 6.]: wrong value" in out
    assert "9" not in out  # the expected value is never shown
    assert (
        grading.check_function("square", grading.not_implemented, CASES).status == NOT_IMPLEMENTED
    )


def test_student_exception_does_not_propagate():
    result = grading.check_function("square", lambda x: 1 / 0, CASES, quiet=True)
    assert result.status == FAILED and "ZeroDivisionError" in result.cases[0].message


def test_wrong_shape_and_nan_fail():
    assert grading.check_value("v", np.array([1.0, 1.0]), 1.0, quiet=True).status == FAILED
    assert grading.check_value("v", float("nan"), float("nan"), quiet=True).status == FAILED
    assert grading.check_value("v", "text", 1.0, quiet=True).status == FAILED


def test_not_callable_is_failed():
    assert grading.check_function("f", 3.0, CASES, quiet=True).status == FAILED


def test_choose_falls_back_with_note(capsys):
    result = grading.check_function("square", grading.not_implemented, CASES, quiet=True)

    def reference(x):
        return x**2

    assert result.choose(grading.not_implemented, reference) is reference
    assert "falling back" in capsys.readouterr().out
    ok = grading.check_function("square", reference, CASES, quiet=True)
    assert ok.choose(reference, None) is reference


def test_summary_asserts():
    ok = grading.check_value("a", 1.0, 1.0, quiet=True)
    bad = grading.check_value("b", 2.0, 1.0, quiet=True)
    grading.summary(ok).assert_all_passed()
    try:
        grading.summary(ok, bad).assert_all_passed()
    except AssertionError as exc:
        assert "b (failed)" in str(exc)
    else:
        raise AssertionError("summary passed a failed check")


def test_relative_error():
    cmp = grading.relative_error(0.05)
    assert cmp(1.04, 1.0) and not cmp(1.06, 1.0) and not cmp(float("nan"), 1.0)


def test_case_timeout_fails_the_case_and_stops(monkeypatch):
    def loops(x):
        while True:
            try:
                pass
            except Exception:  # a student's catch-all must not swallow the time limit
                pass

    monkeypatch.setenv(grading.CASE_TIMEOUT_ENV, "0.2")
    result = grading.check_function("square", loops, CASES, quiet=True)
    assert result.status == FAILED and len(result.cases) == 1
    assert result.cases[0].message == "timed out after 0.2 s"
    assert grading.check_function("square", lambda x: x**2, CASES, quiet=True).passed
    monkeypatch.setenv(grading.CASE_TIMEOUT_ENV, "soon")
    with pytest.raises(ValueError, match=grading.CASE_TIMEOUT_ENV):
        grading.check_function("square", lambda x: x**2, CASES, quiet=True)


def test_registered_checks_and_their_verdicts(monkeypatch):
    monkeypatch.setattr(grading, "EXERCISES", {})

    @grading.exercise("99", reference=lambda: lambda x: x**2, wrong=[lambda: lambda x: x])
    def check_square(answer, quiet=True):
        return grading.check_function("square", answer, CASES, quiet=quiet)

    assert list(grading.EXERCISES) == ["99.check_square"]
    assert grading.EXERCISES["99.check_square"].key == "99.check_square"
    assert grading.verdicts({"sq": check_square(lambda x: x**2)}) == {
        "sq": {"status": PASSED, "cases_passed": 2, "cases": 2, "failing_case": ""}
    }
    failing = grading.verdicts({"sq": check_square(lambda x: x * 2)})["sq"]["failing_case"]
    assert failing == "case 2: returned [2. 6.]: wrong value"


def test_failures_say_what_failed_without_the_expected_value(capsys):
    cases = [Case((1.0,), np.array([0.25, 0.5]), "a pair")]
    for answer, why in [
        (lambda x: np.zeros(3), "shape (3,), expected shape (2,)"),
        (lambda x: np.array([np.nan, 0.5]), "not finite"),
        (lambda x: None, "did the function return?"),
        (lambda x: "text", "not the expected answer"),
    ]:
        result = grading.check_function("pair", answer, cases)
        assert why in result.cases[0].message
    out = capsys.readouterr().out
    assert "0.25" not in out and "expected:" not in out


def test_case_rng_is_fixed_in_the_visible_check_and_drawn_in_a_hidden_test(monkeypatch):
    visible = grading.case_rng(5).uniform(size=3)
    assert np.array_equal(visible, grading.case_rng(5).uniform(size=3)) and not grading.is_hidden()
    monkeypatch.setattr(grading, "_hidden_seed", 123)
    assert grading.is_hidden()
    assert not np.array_equal(visible, grading.case_rng(5).uniform(size=3))
