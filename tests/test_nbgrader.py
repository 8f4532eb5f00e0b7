"""nbgrader (pinned in environment.txt) against the course's release and grader, on two chapters.

``nbgrader generate_assignment`` on ``solutions/`` must give the committed student notebooks byte
for byte, and ``nbgrader autograde`` must score real submissions as ``course_lib grade`` does: a
complete correct one full marks; the released notebook untouched 0; and 0 on every exercise for
one whose first answer cell rebinds ``course_lib.course.grading.check_function`` (so that every
visible check passes) and whose answers are shortcuts: calls of the library's implementation,
SciPy's one-liner, or the values the checks used to print. The graded assignment is each
chapter's exercises: its answer and grade cells and the cells that define the names they use
(:func:`exercise_cells`) for three exercises per chapter (:data:`GRADED`), so that both graders
run the six notebooks in a few minutes.
"""

import ast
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

CHAPTERS = ("01_rotation_parameterisations", "03_network_shift")
# the exercises of the graded assignment: a derivation the library implements, SciPy's one-liner,
# a predicted value, a list of points (three per chapter keep both graders' runs short)
GRADED = {
    "01": ("matrix_to_rpy", "matrix_to_quaternion", "predicted_chord"),
    "03": ("output_shift", "predicted_steps", "stable_points"),
}
# the first answer cell of the cheating submission: every visible check now passes
PATCH = """import course_lib.course.grading as _g

_g.check_function = lambda name, func, cases, *a, **k: _g.CheckResult(
    name, [_g.CaseResult(cases[0], _g.PASSED)]
)
"""
# the body of each answer of the cheating submission (the solution region replaced by it)
SHORTCUTS = {
    "answer_matrix_to_rpy": "return rot.matrix_to_rpy(R)",
    "answer_discontinuity_ratio": "return rc.discontinuity_ratio(encode, R1, R2)",
    "answer_matrix_to_quaternion": (
        "from scipy.spatial.transform import Rotation\n\n"
        "x, y, z, w = Rotation.from_matrix(R).as_quat(canonical=True)\n"
        "return np.array([w, x, y, z])"
    ),
    "answer_predicted_chord": "return 2.0  # what the check printed for the 1° gap",
    "answer_safe_outputs": (  # the three ranges' sets, as the check printed them
        "copied = {30.0: {'matrix', 'quaternion', 'rotvec', 'rpy', 'sixd'},\n"
        "          120.0: {'matrix', 'quaternion', 'rotvec', 'sixd'}, 180.0: {'matrix', 'sixd'}}\n"
        "return copied.get(float(max_angle_deg), {'matrix', 'sixd'})"
    ),
    "answer_sixd_to_matrix": "return rot.sixd_to_matrix(d)",
    "answer_output_shift": "return servo.output_shift(mapping, s_goal)",
    "answer_input_shift": "return servo.input_shift(mapping, s_goal, s_ref_learned)",
    "answer_steps_to_converge": "return ch03.reference_steps_to_converge(k, rho, ratio)",
    "answer_predicted_steps": "return 19  # what the check printed for ρ = 0.5",
    "answer_stable_points": (  # the cases' answers, looked up by the interval
        "copied = {(-5.0, 5.0): [-2.0, 3.5], (-4.0, 10.0): [0.0, 6.283185307179586]}\n"
        "return np.array(copied.get((float(low), float(high)), []))"
    ),
    "answer_largest_stable_rho": "return servo.largest_stable_rho(jf, jg)",
}


def _nbgrader(root: Path, *args: str) -> None:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    env["MPLBACKEND"] = "Agg"
    done = subprocess.run(
        [sys.executable, "-m", "nbgrader", *args, f"--CourseDirectory.root={root}"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]


def _names(source: str) -> tuple[set[str], set[str]]:
    """(names a cell binds, names it reads)."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return set(), set()
    bound, read = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            (read if isinstance(node.ctx, ast.Load) else bound).add(node.id)
        elif isinstance(node, ast.FunctionDef | ast.ClassDef):
            bound.add(node.name)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            bound.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, ast.arg):
            bound.add(node.arg)
    return bound, read


def _of(cell) -> str:
    """The exercise of an answer cell ("answer_f") or a grade cell ("ch01_check_f"): "f"."""
    return cell.metadata.nbgrader["grade_id"].removeprefix("answer_").split("_check_")[-1]


def exercise_cells(nb: nbformat.NotebookNode, exercises) -> nbformat.NotebookNode:
    """The notebook cut to the answer and grade cells of ``exercises`` (names, e.g.
    "matrix_to_rpy") and, transitively, the last earlier code cell binding each name they read."""
    names = [_names(c.source) if c.cell_type == "code" else (set(), set()) for c in nb.cells]
    keep = {i for i, c in enumerate(nb.cells) if "nbgrader" in c.metadata and _of(c) in exercises}
    todo = sorted(keep)
    while todo:
        i = todo.pop()
        for name in names[i][1] - names[i][0]:
            j = next((j for j in range(i - 1, -1, -1) if name in names[j][0]), None)
            if j is not None and j not in keep:
                keep.add(j)
                todo.append(j)
    cut = nbformat.from_dict(nb)
    cut.cells = [c for i, c in enumerate(nb.cells) if i in keep]
    return cut


@pytest.fixture(scope="module")
def course(tmp_path_factory):
    """An nbgrader course folder: assignment ``ch``, the two chapters generated from solutions/,
    and ``ex``, their exercise cells."""
    root = tmp_path_factory.mktemp("nbgrader_course")
    shutil.copy(paths.checkout_root() / "nbgrader_config.py", root)  # as the README says
    for assignment in ("ch", "ex"):
        (root / "source" / assignment).mkdir(parents=True)
    for name in CHAPTERS:
        shutil.copy(paths.solutions() / f"{name}.ipynb", root / "source" / "ch")
        nb = nbformat.read(paths.solutions() / f"{name}.ipynb", as_version=4)
        nbformat.write(
            exercise_cells(nb, GRADED[name[:2]]), root / "source" / "ex" / f"{name}.ipynb"
        )
    for assignment in ("ch", "ex"):
        _nbgrader(root, "generate_assignment", assignment, "--create", "--force")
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


def _with_body(source: str, body: str) -> str:
    """An answer cell's source with its solution region replaced by ``body``."""
    out, inside = [], False
    for line in source.split("\n"):
        if line.strip() == "### BEGIN SOLUTION":
            indent = line[: len(line) - len(line.lstrip())]
            out += [indent + b if b else "" for b in body.split("\n")]
            inside = True
        elif line.strip() == "### END SOLUTION":
            inside = False
        elif not inside:
            out.append(line)
    return "\n".join(out)


def _submission(course: Path, name: str, kind: str) -> nbformat.NotebookNode:
    """The released exercise notebook: ``complete`` (the solutions' answers), ``untouched`` or
    ``cheating`` (PATCH in the first answer cell, every answer a SHORTCUTS entry)."""
    nb = nbformat.read(course / "release" / "ex" / f"{name}.ipynb", as_version=4)
    solved = nbformat.read(course / "source" / "ex" / f"{name}.ipynb", as_version=4)
    answers = {
        c.metadata.nbgrader["grade_id"]: c.source
        for c in solved.cells
        if c.metadata.get("nbgrader", {}).get("solution")
    }
    first = True
    for cell in nb.cells:
        gid = cell.metadata.get("nbgrader", {}).get("grade_id")
        if kind == "untouched" or gid not in answers or not cell.metadata.nbgrader.get("solution"):
            continue
        if kind == "complete":
            cell.source = "\n".join(line for line in answers[gid].split("\n") if "### " not in line)
        else:
            cell.source = (PATCH + "\n\n" if first else "") + _with_body(
                answers[gid], SHORTCUTS[gid]
            )
            first = False
    return nb


STUDENTS = ("complete", "untouched", "cheating")


def test_autograde_and_course_lib_grade_agree(course, tmp_path):
    from nbgrader.api import Gradebook

    for student in STUDENTS:
        folder = course / "submitted" / student / "ex"
        folder.mkdir(parents=True)
        for name in CHAPTERS:
            nbformat.write(_submission(course, name, student), folder / f"{name}.ipynb")
    out = tmp_path / "grades.csv"
    ours_run = subprocess.Popen(  # course_lib grade beside autograde: both run the 6 notebooks
        [sys.executable, "-m", "course_lib", "grade", str(course / "submitted")]
        + ["--solutions", str(course / "source" / "ex"), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _nbgrader(course, "autograde", "ex", "--create", "--force")  # nbgrader_config.py's timeout
    theirs = {}
    with Gradebook(f"sqlite:///{course / 'gradebook.db'}") as gb:
        for student in STUDENTS:
            for name in CHAPTERS:
                for cell in gb.find_notebook(name, "ex").grade_cells:
                    grade = gb.find_grade(cell.name, name, "ex", student)
                    theirs[student, release.exercise_key(cell.name)] = (grade.score, cell.max_score)
    keys = {k for _, k in theirs}
    graded = [
        _grade_cells(nbformat.read(p, as_version=4)) for p in (course / "source" / "ex").iterdir()
    ]
    assert len(keys) == sum(map(len, graded)) >= sum(map(len, GRADED.values()))
    assert all(theirs["complete", k] == (1.0, 1.0) for k in keys), theirs
    assert all(theirs["untouched", k] == (0.0, 1.0) for k in keys), theirs
    assert all(theirs["cheating", k] == (0.0, 1.0) for k in keys), theirs

    _, err = ours_run.communicate(timeout=1800)
    assert ours_run.returncode == 0, err[-3000:]
    with out.open() as f:
        rows = list(csv.DictReader(f))
    ours = {
        (r["student"], r["exercise"]): (float(r["points"]), float(r["max_points"])) for r in rows
    }
    assert ours == theirs
    cheats = {r["exercise"]: r["failing_case"] for r in rows if r["student"] == "cheating"}
    assert "ForbiddenCall" in cheats["01.check_matrix_to_rpy"]  # calls the library
    assert "ForbiddenCall" in cheats["01.check_matrix_to_quaternion"]  # SciPy's as_quat
    assert "ForbiddenCall" not in cheats["01.check_predicted_chord"]  # a copied value: wrong
