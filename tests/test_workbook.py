"""The student's kept work: functions by source, arrays by npz, and visible fallbacks."""

import numpy as np
import pytest

from course_lib.course import workbook


def double(x):
    return 2 * x


def fallback(x):
    return -x


@pytest.fixture(autouse=True)
def work(tmp_path, monkeypatch):
    monkeypatch.setenv(workbook.WORK_ENV, str(tmp_path))
    return tmp_path


def test_function_round_trip(capsys):
    workbook.save_function("step", double, chapter="05")
    fn = workbook.load_function("step", fallback)
    assert fn is not double and fn(3) == 6
    assert "Chapter 05" in capsys.readouterr().out


def test_missing_function_falls_back_visibly(capsys):
    assert workbook.load_function("absent", fallback) is fallback
    assert "not found" in capsys.readouterr().out


def test_broken_source_falls_back(work, capsys):
    workbook.save_function("step", double, chapter="05")
    (work / "step.py").write_text("def double(x):\n    return undefined_name(\n")
    assert workbook.load_function("step", fallback) is fallback
    assert "does not load" in capsys.readouterr().out


def test_arrays_round_trip():
    workbook.save_arrays("sigma", chapter="05", w1=np.arange(6.0).reshape(2, 3))
    got = workbook.load_arrays("sigma")
    assert got is not None and set(got) == {"w1"}
    np.testing.assert_array_equal(got["w1"], np.arange(6.0).reshape(2, 3))
    assert workbook.load_arrays("other") is None


@pytest.mark.parametrize("name", ["", "a b", "../x", 3])
def test_bad_names_are_refused(name):
    with pytest.raises(ValueError, match="identifier"):
        workbook.save_arrays(name, chapter="05", w=np.zeros(1))
