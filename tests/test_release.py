import json
import subprocess
import sys

import nbformat
import pytest

from course_lib.core import paths
from course_lib.course import hidden, release

SOLUTION = '''def f(x):
    """Square."""
    ### BEGIN SOLUTION
    return x**2
    ### END SOLUTION'''
BEGIN, END = "### BEGIN HIDDEN TESTS", "### END HIDDEN TESTS"
CHECK = """r1 = ch09.check_square(f)
### BEGIN HIDDEN TESTS
assert r1.passed
### END HIDDEN TESTS"""


def _nb(tmp_path):
    sol, stu = tmp_path / "solutions", tmp_path / "notebooks"
    sol.mkdir()
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("# T"),
        nbformat.v4.new_code_cell(SOLUTION),
        nbformat.v4.new_code_cell(CHECK),
    ]
    nb.cells[1].outputs = [nbformat.v4.new_output("stream", text="x")]
    nb.cells[1].execution_count = 3
    nbformat.write(nb, sol / "01_t.ipynb")
    return sol, stu


def test_regions_replaced_and_hidden_tests_removed():
    out = release.strip_regions(SOLUTION + "\n" + CHECK, "code")
    assert "    # YOUR CODE HERE\n    raise NotImplementedError()" in out
    assert "return x**2" not in out and "assert r1" not in out and "HIDDEN" not in out
    assert out.startswith("def f(x):") and out.endswith("r1 = ch09.check_square(f)")


def test_unbalanced_markers_raise():
    with pytest.raises(release.ReleaseError, match="never closed"):
        release.strip_regions("### BEGIN SOLUTION\nx = 1", "code")
    with pytest.raises(release.ReleaseError, match="without BEGIN"):
        release.strip_regions("x = 1\n### END SOLUTION", "code")


def test_round_trip_and_stale_detection(tmp_path):
    sol, stu = _nb(tmp_path)
    assert release.stale(sol, stu)  # nothing generated yet
    release.release(sol, stu)
    assert release.stale(sol, stu) == []
    student = nbformat.read(stu / "01_t.ipynb", as_version=4)
    assert student.cells[1].outputs == [] and student.cells[1].execution_count is None
    assert student.metadata.kernelspec.name == "python3"
    assert "raise NotImplementedError()" in student.cells[1].source
    assert student.cells[2].source == "r1 = ch09.check_square(f)"
    # the solution was normalised in place, and releasing twice changes nothing
    assert nbformat.read(sol / "01_t.ipynb", as_version=4).cells[1].outputs == []
    assert release.release(sol, stu) == []
    # editing a solution makes the student notebook stale, and it is named
    nb = nbformat.read(sol / "01_t.ipynb", as_version=4)
    nb.cells[0].source = "# Changed"
    nbformat.write(nb, sol / "01_t.ipynb")
    assert any("01_t.ipynb" in s for s in release.stale(sol, stu))
    # an orphan student notebook is reported
    release.release(sol, stu)
    (stu / "99_orphan.ipynb").write_text((stu / "01_t.ipynb").read_text())
    assert release.stale(sol, stu) == ["notebooks/99_orphan.ipynb (no solution source)"]


def test_release_check_command_is_clean():
    done = subprocess.run(
        [sys.executable, "-m", "course_lib", "release", "--check"], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr


def test_committed_notebooks_carry_no_outputs():
    files = sorted(paths.solutions().glob("*.ipynb")) + sorted(paths.notebooks().glob("*.ipynb"))
    for path in files:
        nb = json.loads(path.read_text())
        assert nb["metadata"]["kernelspec"]["name"] == "python3", path
        for cell in nb["cells"]:
            if cell["cell_type"] == "code":
                assert cell["outputs"] == [] and cell["execution_count"] is None, path


def test_every_solution_has_a_student_version():
    sols = {p.name for p in paths.solutions().glob("*.ipynb")}
    assert sols == {p.name for p in paths.notebooks().glob("*.ipynb")}


def _cells(*sources):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(s) for s in sources]
    return nb


def test_mark_writes_nbgrader_metadata_and_keeps_points():
    nb = _cells("import numpy as np", SOLUTION, CHECK)
    nb.cells[2].metadata["nbgrader"] = {"points": 3}
    release.mark(nb)
    assert "nbgrader" not in nb.cells[0].metadata
    sol, grade = nb.cells[1].metadata.nbgrader, nb.cells[2].metadata.nbgrader
    assert sol["solution"] and not sol["grade"] and sol["grade_id"] == "answer_f"
    assert grade["grade"] and grade["locked"] and not grade["solution"]
    assert grade["grade_id"] == "ch09_check_square" and grade["points"] == 3.0
    assert release.exercise_key(grade["grade_id"]) == "09.check_square"


@pytest.mark.parametrize(
    "sources, message",
    [
        ((SOLUTION + "\n" + CHECK,), "split them"),
        (("r1 = ch09.check_square()",), "one positional argument"),
        (("### BEGIN HIDDEN TESTS\nassert True\n### END HIDDEN TESTS",), "outside"),
        ((CHECK, CHECK), "repeat"),
        (("r1 = ch09.check_a(f)\nr2 = ch09.check_b(f)",), "2 checks"),
    ],
)
def test_mark_refuses_what_nbgrader_would_not_grade(sources, message):
    with pytest.raises(release.ReleaseError, match=message):
        release.mark(_cells(*sources))


def test_release_writes_each_grade_cells_hidden_test():
    nb = _cells(SOLUTION, CHECK, "r2 = ch09.check_cube(lambda x: x**3)\nprint(r2)")
    release.mark(nb)
    code = hidden.cell_code("09.check_square", "f")
    assert nb.cells[1].source == f"r1 = ch09.check_square(f)\n{BEGIN}\n{code}\n{END}"
    assert "assert r1.passed" not in nb.cells[1].source  # the old region is replaced
    cube = hidden.cell_code("09.check_cube", "lambda x: x**3")
    assert nb.cells[2].source.endswith(f"print(r2)\n{BEGIN}\n{cube}\n{END}")  # appended
    before = [c.source for c in nb.cells]
    release.mark(nb)
    assert [c.source for c in nb.cells] == before  # idempotent
    student = release.student_version(nb)
    assert student.cells[2].source == "r2 = ch09.check_cube(lambda x: x**3)\nprint(r2)"


def test_checksum_is_nbgraders():
    from nbgrader.utils import compute_checksum

    student = release.student_version(_cells("x = 1", SOLUTION, CHECK))
    graded = [c for c in student.cells if "nbgrader" in c.metadata]
    assert len(graded) == 2
    for cell in graded:
        assert cell.metadata.nbgrader["checksum"] == compute_checksum(cell)
    assert student.cells[1].metadata == {
        "deletable": False,
        "nbgrader": student.cells[1].metadata.nbgrader,
    }
    assert student.cells[2].metadata.editable is False


def test_release_check_refuses_an_empty_solutions_folder(tmp_path):
    (tmp_path / "solutions").mkdir()
    done = subprocess.run(
        [sys.executable, "-m", "course_lib", "release", "--check"]
        + ["--solutions", str(tmp_path / "solutions")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and "solutions: no notebooks" in done.stderr
    with pytest.raises(ValueError, match="solutions"):
        release.stale(tmp_path / "missing")
