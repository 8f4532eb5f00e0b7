"""Every registered exercise check passes the reference and rejects each wrong answer; its visible
output never shows an expected value; its hidden test (course_lib.course.hidden) draws cases the
notebook never showed and fails the shortcuts: the reference itself, an answer that only calls
it, the library's or SciPy's one-liner where the exercise is the derivation, constants."""

import hashlib
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from course_lib.course import grading, hidden
from course_lib.course.checks import load_all
from course_lib.course.grading import FAILED, NOT_IMPLEMENTED, PASSED, not_implemented

EXERCISES = load_all()
SEED = 20261224  # a hidden test's draw, fixed here so that a failure reproduces

# Exercises whose answer is one number that no parameter changes (a universal constant of the
# linearisation, a count at the prose's one setting): a copied value cannot be told from a
# prediction. Their hidden test recomputes the value independently and rejects the wrong ones
# (none today: every predict exercise takes a parameter).
SINGLE_VALUE: set[str] = set()


def _scipy_rpy(R):
    return Rotation.from_matrix(np.asarray(R, float)).as_euler("xyz")  # yaw = 0 at gimbal lock


def _scipy_quaternion(R):
    x, y, z, w = Rotation.from_matrix(np.asarray(R, float)).as_quat(canonical=True)
    return np.array([w, x, y, z])


def _brentq(mapping, low, high):
    from scipy.optimize import brentq

    return brentq(mapping, low, high, xtol=1e-12)


def _center_of_mass(patch, bright):
    from scipy import ndimage

    row, col = ndimage.center_of_mass(np.clip(bright - np.asarray(patch, float), 0, None))
    return np.array([col, row])


def _library(path):
    """An answer that forwards to the callable at ``path`` (resolved when it runs)."""

    def forward(*args, **kwargs):
        owner, attr, _ = hidden._resolve(path)
        return getattr(owner, attr)(*args, **kwargs)

    return forward


# one-liners that the hidden test must fail, beyond the generic ones below
SHORTCUTS = {
    "01.check_matrix_to_rpy": [lambda: _scipy_rpy],
    "01.check_matrix_to_quaternion": [lambda: _scipy_quaternion],
    "02.check_stable_pattern": [lambda: _brentq],
    "03.check_predicted_steps": [
        lambda: (
            lambda rho: _library("course_lib.course.checks.ch03.reference_steps_to_converge")(
                1.0, rho, 0.5 / 1e-6
            )
        )
    ],
    "04.check_blob_centroid": [lambda: _center_of_mass],
    "04.check_observed_directions": [
        lambda: lambda j, rtol: int(np.linalg.matrix_rank(np.asarray(j), rtol=rtol))
    ],
}


def test_every_chapter_registers_checks():
    assert EXERCISES, "no exercise checks registered"


@pytest.mark.parametrize("key", sorted(EXERCISES))
def test_reference_passes(key):
    ex = EXERCISES[key]
    assert ex.check(ex.reference(), quiet=True).status == PASSED


@pytest.mark.parametrize("key", sorted(EXERCISES))
def test_wrong_answers_fail(key):
    ex = EXERCISES[key]
    for i, wrong in enumerate(ex.wrong):
        assert ex.check(wrong(), quiet=True).status == FAILED, f"wrong answer #{i} passed"


@pytest.mark.parametrize("key", sorted(EXERCISES))
def test_unimplemented_is_reported(key):
    ex = EXERCISES[key]
    assert ex.check(not_implemented, quiet=True).status == NOT_IMPLEMENTED


def _cases(monkeypatch, ex, seed):
    """The cases the check of ``ex`` runs, visibly (seed None) or in a hidden test."""
    seen = []
    original = grading._run_case

    def record(func, case, compare):
        seen.append(case)
        return original(func, case, compare)

    monkeypatch.setattr(grading, "_run_case", record)
    monkeypatch.setattr(grading, "_hidden_seed", seed)
    ex.check(lambda *args, **kwargs: None, quiet=True)  # runs every case (None fails them)
    monkeypatch.setattr(grading, "_hidden_seed", None)
    monkeypatch.setattr(grading, "_run_case", original)
    assert seen, f"{ex.key}: no case ran"
    return seen


def _fingerprint(x):
    if isinstance(x, np.ndarray):
        return hashlib.sha1(np.ascontiguousarray(x, dtype=float).tobytes()).hexdigest()
    if isinstance(x, tuple | list):
        return tuple(_fingerprint(v) for v in x)
    if isinstance(x, dict):
        return tuple(sorted((k, _fingerprint(v)) for k, v in x.items()))
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    if callable(x):  # a function: its name and what it closes over
        cells = [c.cell_contents for c in getattr(x, "__closure__", None) or ()]
        inner = (getattr(x, "__defaults__", None), [v for v in cells if not callable(v)])
        return (getattr(x, "__qualname__", type(x).__name__), _fingerprint(inner))
    try:
        hash(x)
        return x
    except TypeError:
        return repr(x)


@pytest.mark.parametrize("key", sorted(EXERCISES))
def test_visible_output_never_shows_an_expected_value(key, capsys):
    """A failed case prints its label, input and what the answer returned, not what was due."""
    ex = EXERCISES[key]
    for wrong in ex.wrong:
        result = ex.check(wrong(), quiet=False)
        out = capsys.readouterr().out
        assert "expected:" not in out
        for cr in result.cases:
            due, got = grading._short(cr.case.expected), grading._short(cr.received)
            if cr.status != PASSED and due != got and len(due) > 3:
                assert due not in cr.message, (cr.case.label, cr.message)


@pytest.mark.parametrize("key", sorted(EXERCISES))
def test_hidden_cases_are_not_the_visible_ones(key, monkeypatch):
    """Copying the visible check's cases and their values (what a failed check printed before)
    does not pass the hidden test: some hidden case is one the notebook never ran."""
    ex = EXERCISES[key]
    visible = {_fingerprint((c.args, c.kwargs, c.expected)) for c in _cases(monkeypatch, ex, None)}
    drawn = [_fingerprint((c.args, c.kwargs, c.expected)) for c in _cases(monkeypatch, ex, SEED)]
    fresh = [f for f in drawn if f not in visible]
    if key in SINGLE_VALUE:
        assert not fresh, f"{key} takes parameters now: drop it from SINGLE_VALUE"
    else:
        assert fresh, f"{key}: the hidden test runs only the visible cases"


@pytest.mark.parametrize("key", sorted(EXERCISES))
def test_hidden_test_passes_the_reference_and_fails_the_wrong_answers(key):
    ex = EXERCISES[key]
    assert hidden.grade(key, ex.reference(), SEED, swap=False).passed
    for i, wrong in enumerate(ex.wrong):
        assert not hidden.grade(key, wrong(), SEED).passed, f"wrong answer #{i} passed"


def _forwarding(ex):
    """Answers that only call the library: one per forbidden callable."""
    return [(path, _library(path)) for path in hidden.forbidden(ex)]


@pytest.mark.parametrize("key", sorted(EXERCISES))
def test_hidden_test_fails_an_answer_that_calls_the_library(key):
    """The reference, when it has a name an answer can call, and every forbidden callable."""
    ex = EXERCISES[key]
    paths, ref = hidden.forbidden(ex), ex.reference()
    if not paths:  # the reference is a formula (a lambda) and nothing else is the answer
        assert key in SINGLE_VALUE or getattr(ref, "__name__", "") == "<lambda>", key
        return
    if len(paths) > len(ex.forbid):  # the reference is importable, hence forbidden
        assert not hidden.grade(key, ref, SEED).passed, "the reference itself passed"
        answer = lambda *a, **k: ref(*a, **k)  # noqa: E731
        assert not hidden.grade(key, answer, SEED).passed, "an answer calling the reference passed"
    for path, answer in _forwarding(ex):
        if path.startswith(("scipy.", "numpy.")):
            continue  # SciPy's own conventions differ: its one-liners are in SHORTCUTS
        assert not hidden.grade(key, answer, SEED).passed, f"an answer calling {path} passed"


@pytest.mark.parametrize("key", sorted(SHORTCUTS))
def test_hidden_test_fails_the_one_liners(key):
    for i, shortcut in enumerate(SHORTCUTS[key]):
        result = hidden.grade(key, shortcut(), SEED)
        assert not result.passed, f"shortcut #{i} passed"


@pytest.mark.parametrize("key", sorted(SHORTCUTS))
def test_one_liners_are_real_shortcuts(key):
    """The one-liners are right where the library is not forbidden, so the hidden test fails
    them for calling it (not for being wrong)."""
    for i, shortcut in enumerate(SHORTCUTS[key]):
        assert hidden.grade(key, shortcut(), SEED, swap=False).passed, f"shortcut #{i} is wrong"


@pytest.mark.parametrize("key", sorted(EXERCISES))
def test_hidden_test_fails_a_constant(key, monkeypatch):
    """The first visible case's expected value, returned whatever the input."""
    ex = EXERCISES[key]
    first = _cases(monkeypatch, ex, None)[0].expected
    result = hidden.grade(key, lambda *a, **k: first, SEED)
    assert result.passed == (key in SINGLE_VALUE), result
