"""nbgrader (pinned in environment.txt) against the course's release and grader, on two chapters.

``nbgrader generate_assignment`` on ``solutions/`` must give the committed student notebooks byte
for byte, and ``nbgrader autograde`` must score a submission as ``course_lib grade`` does: the one
wrong exercise 0, every other exercise its full points.
"""

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from course_lib.core import paths
from course_lib.course import checks, grading, release

pytestmark = pytest.mark.slow

CHAPTERS = ("02_mapping_convergence", "03_network_shift")
WRONG = ("answer_output_shift", "def output_shift(mapping, s_goal):\n    return mapping")
WRONG_KEY = "03.check_output_shift"


def _nbgrader(root: Path, *args: str) -> None:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    env["MPLBACKEND"] = "Agg"
    done = subprocess.run(
        [sys.executable, "-m", "nbgrader", *args, f"--CourseDirectory.root={root}"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]


@pytest.fixture(scope="module")
def course(tmp_path_factory):
    """An nbgrader course folder with the two chapters generated from solutions/."""
    root = tmp_path_factory.mktemp("nbgrader_course")
    (root / "source" / "ch").mkdir(parents=True)
    for name in CHAPTERS:
        shutil.copy(paths.solutions() / f"{name}.ipynb", root / "source" / "ch")
    _nbgrader(root, "generate_assignment", "ch", "--create", "--force")
    return root


def _exercises(name: str) -> int:
    """The chapter's exercises as course_lib's checks register them (not read from the notebook)."""
    checks.load_all()
    return sum(e.chapter == name[:2] for e in grading.EXERCISES.values())


def _grade_cells(nb):
    return {
        c.metadata.nbgrader["grade_id"]: c.metadata.nbgrader
        for c in nb.cells
        if c.metadata.get("nbgrader", {}).get("grade")
    }


def test_generate_assignment_gives_the_committed_student_notebooks(course):
    for name in CHAPTERS:
        theirs = (course / "release" / "ch" / f"{name}.ipynb").read_text()
        assert theirs == (paths.notebooks() / f"{name}.ipynb").read_text(), name  # byte for byte
        nb = nbformat.read(paths.notebooks() / f"{name}.ipynb", as_version=4)
        assert len(_grade_cells(nb)) == _exercises(name)  # one per registered exercise


def test_gradebook_has_one_grade_cell_per_exercise(course):
    from nbgrader.api import Gradebook

    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gb:
        assignment = gb.find_assignment("ch")
        for name in CHAPTERS:
            notebook = gb.find_notebook(name, "ch")
            assert len(notebook.grade_cells) == len(
                _grade_cells(nbformat.read(paths.solutions() / f"{name}.ipynb", as_version=4))
            )
        assert assignment.max_score == sum(map(_exercises, CHAPTERS))  # 1 point each


def _submission(name: str) -> nbformat.NotebookNode:
    """The student notebook with every answer filled in from solutions/, one of them wrong."""
    nb = nbformat.read(paths.notebooks() / f"{name}.ipynb", as_version=4)
    solved = nbformat.read(paths.solutions() / f"{name}.ipynb", as_version=4)
    answers = {
        c.metadata.nbgrader["grade_id"]: c.source
        for c in solved.cells
        if c.metadata.get("nbgrader", {}).get("solution")
    }
    if name.startswith("03"):
        answers[WRONG[0]] = WRONG[1]
    for cell in nb.cells:
        gid = cell.metadata.get("nbgrader", {}).get("grade_id")
        if gid in answers and cell.metadata.nbgrader.get("solution"):
            lines = answers[gid].split("\n")
            cell.source = "\n".join(line for line in lines if "### " not in line)
    return nb


def test_autograde_and_course_lib_grade_agree(course, tmp_path):
    from nbgrader.api import Gradebook

    folder = course / "submitted" / "alice" / "ch"
    folder.mkdir(parents=True)
    for name in CHAPTERS:
        nbformat.write(_submission(name), folder / f"{name}.ipynb")
    _nbgrader(course, "autograde", "ch", "--create", "--force", "--Execute.timeout=600")
    nbgrader_points = {}
    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gb:
        for name in CHAPTERS:
            for cell in gb.find_notebook(name, "ch").grade_cells:
                grade = gb.find_grade(cell.name, name, "ch", "alice")
                nbgrader_points[release.exercise_key(cell.name)] = (grade.score, cell.max_score)
    assert nbgrader_points[WRONG_KEY] == (0.0, 1.0)
    assert all(s == m for k, (s, m) in nbgrader_points.items() if k != WRONG_KEY), nbgrader_points

    out = tmp_path / "grades.csv"
    done = subprocess.run(
        [sys.executable, "-m", "course_lib", "grade", str(course / "submitted"), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    with out.open() as f:
        ours = {
            r["exercise"]: (float(r["points"]), float(r["max_points"])) for r in csv.DictReader(f)
        }
    assert ours == nbgrader_points
