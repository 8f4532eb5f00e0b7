"""Every registered exercise check passes the reference and rejects each wrong answer."""

import pytest

from course_lib.course.checks import load_all
from course_lib.course.grading import FAILED, NOT_IMPLEMENTED, PASSED, not_implemented

EXERCISES = load_all()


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
