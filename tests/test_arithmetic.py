"""Arithmetic settings as a factor of a sweep's draws."""

import subprocess
import sys

import pytest

from course_lib.core import arithmetic


def test_draw_keys_round_trip():
    assert arithmetic.draw_key(3) == "3" and arithmetic.parse_draw("3") == (3, "default")
    assert arithmetic.draw_key(3, "generic") == "3@generic"
    assert arithmetic.parse_draw("3@generic") == (3, "generic") and arithmetic.parse_draw(4)[0] == 4


@pytest.mark.parametrize("bad", ["x", "3@", "-1", "3@nope", "3@generic@x"])
def test_bad_draws_are_refused(bad):
    with pytest.raises(ValueError, match="draw|arithmetic"):
        arithmetic.parse_draw(bad)


def test_unknown_arithmetic_is_refused():
    with pytest.raises(ValueError, match="arithmetic must be one of"):
        arithmetic.env("fast")


def test_generic_arithmetic_reaches_torch_in_a_fresh_process():
    code = "from course_lib.core import arithmetic; print(arithmetic.active())"
    env = {**__import__("os").environ, **arithmetic.env("generic")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert "'aten_cpu_capability': 'DEFAULT'" in out.stdout, out.stderr
    assert "'MKL_CBWR': 'COMPATIBLE'" in out.stdout
