"""make test-kernels' guard (tests/kernel_guard.py): the Makefile's arithmetic moves torch's bits
on this processor, and a setting that changes nothing is refused."""

import re
from pathlib import Path

import kernel_guard
import pytest

from course_lib.core import arithmetic

MAKEFILE = Path(__file__).resolve().parents[1] / "Makefile"


def kernel_env() -> list[str]:
    """The settings of ``make test-kernels`` (its Makefile's KERNEL_ENV line)."""
    line = re.search(r"^KERNEL_ENV := (.+)$", MAKEFILE.read_text(), re.M)
    assert line, "the Makefile defines KERNEL_ENV"
    return line[1].split()


def test_the_makefiles_arithmetic_is_the_sweeps_generic_one():
    assert kernel_env() == [f"{k}={v}" for k, v in arithmetic.env("generic").items()]


def test_the_makefiles_arithmetic_moves_torchs_bits_and_an_idle_setting_does_not():
    base, moved = kernel_guard.compare(kernel_guard.parse(kernel_env()))
    assert base != moved
    idle = kernel_guard.compare({"COURSE_LIB_UNUSED_SETTING": "1"})  # torch ignores it
    assert idle[0] == idle[1]


def test_the_guard_stops_test_kernels_when_the_bits_do_not_move(monkeypatch, capsys):
    monkeypatch.setattr(kernel_guard, "probe", lambda env: "0123456789ab")
    assert kernel_guard.main(["MKL_ENABLE_INSTRUCTIONS=SSE4_2"]) == 1
    assert "would rerun the same arithmetic" in capsys.readouterr().err
    hashes = iter(["0123456789ab", "ba9876543210"])
    monkeypatch.setattr(kernel_guard, "probe", lambda env: next(hashes))
    assert kernel_guard.main(["MKL_CBWR=COMPATIBLE"]) == 0
    assert "probe 0123456789ab (default) -> ba9876543210" in capsys.readouterr().out


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="NAME=VALUE"):
        kernel_guard.parse(["MKL_CBWR"])
    assert kernel_guard.main([]) == 2
