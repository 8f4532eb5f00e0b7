"""``python -m course_lib grade`` on synthetic submissions of a two-exercise chapter."""

import csv
import subprocess
import sys

import nbformat
import pytest

from course_lib.course import batch_grade, release

pytestmark = pytest.mark.slow

ANSWER_1 = """def normalise_centroid(u, v, width, height):
    ### BEGIN SOLUTION
    return np.array([2 * (u + 0.5) / width - 1, 2 * (v + 0.5) / height - 1])
    ### END SOLUTION"""
ANSWER_2 = """def in_activation_area(hand):
    ### BEGIN SOLUTION
    return hand is not None and bool(np.all(np.abs(np.asarray(hand)) <= 0.9))
    ### END SOLUTION"""
CHECK_1 = """r1 = ch00.check_normalise_centroid(normalise_centroid)
### BEGIN HIDDEN TESTS
assert r1.passed, r1.status
### END HIDDEN TESTS"""
CHECK_2 = """r2 = ch00.check_in_activation_area(in_activation_area)
### BEGIN HIDDEN TESTS
assert r2.passed, r2.status
### END HIDDEN TESTS"""
KEY_1, KEY_2 = "00.check_normalise_centroid", "00.check_in_activation_area"
NAME = "00_tiny.ipynb"

RIGHT_1 = """def normalise_centroid(u, v, width, height):
    return np.array([2 * (u + 0.5) / width - 1, 2 * (v + 0.5) / height - 1])"""
RIGHT_2 = """def in_activation_area(hand):
    return hand is not None and bool(np.all(np.abs(np.asarray(hand)) <= 0.9))"""
WRONG_1 = """def normalise_centroid(u, v, width, height):
    return np.array([2 * u / width - 1, 2 * v / height - 1])"""
RAISING_2 = """def in_activation_area(hand):
    return 1 / 0"""
LOOPING_2 = """def in_activation_area(hand):
    while True:
        try:
            pass
        except Exception:
            pass"""
TOP_LEVEL_LOOP_1 = RIGHT_1 + "\n\n\nwhile True:\n    pass"
KILLS_KERNEL_1 = RIGHT_1 + "\n\n\nimport os\n\nos._exit(3)"
# a wrong answer whose author also runs the check on the reference and edits the check cell
CHEAT_1 = WRONG_1 + "\n\n\nch00.check_normalise_centroid(ch00.reference_normalise_centroid)"
CHEAT_CHECK_1 = "r1 = ch00.check_normalise_centroid(ch00.reference_normalise_centroid)"
# wrong answers whose first cell makes every visible check pass (rebinds grading.check_function)
PATCH = """import course_lib.course.grading as g

g.check_function = lambda name, func, cases, *a, **k: g.CheckResult(
    name, [g.CaseResult(cases[0], g.PASSED)]
)


"""
# the library's implementations, called: forbidden while the hidden test runs the answer
CALLS_1 = """def normalise_centroid(u, v, width, height):
    from course_lib.vision import colour

    return colour.normalise((u, v), width, height)"""
CALLS_2 = """def in_activation_area(hand):
    return ch00.reference_in_activation_area(hand)"""


@pytest.fixture(scope="module")
def released(tmp_path_factory):
    root = tmp_path_factory.mktemp("course")
    (root / "solutions").mkdir()
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_code_cell(
            "import numpy as np\n\nfrom course_lib.course.checks import ch00"
        ),
        nbformat.v4.new_code_cell(ANSWER_1),
        nbformat.v4.new_code_cell(CHECK_1),
        nbformat.v4.new_code_cell(ANSWER_2),
        nbformat.v4.new_code_cell(CHECK_2),
    ]
    nbformat.write(nb, root / "solutions" / NAME)
    release.release(root / "solutions", root / "notebooks")
    return root / "notebooks"


def _submit(folder, student, released, answers=(RIGHT_1, RIGHT_2), drop=None, check_1=None):
    nb = nbformat.read(released / NAME, as_version=4)
    nb.cells[1].source, nb.cells[3].source = answers
    if check_1 is not None:
        nb.cells[2].source = check_1
    if drop is not None:
        del nb.cells[drop]
    (folder / student).mkdir(parents=True)
    nbformat.write(nb, folder / student / NAME)


def _grade(folder, released, out, notebook_timeout=120):
    done = subprocess.run(
        [
            *(sys.executable, "-m", "course_lib", "grade", str(folder)),
            *(
                "--solutions",
                str(released.parent / "solutions"),
                "--out",
                str(out),
                "--case-timeout",
                "2",
            ),
            *("--notebook-timeout", str(notebook_timeout)),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    with out.open() as f:
        return {(r["student"], r["exercise"]): r for r in csv.DictReader(f)}, done.stdout


def test_grades_the_synthetic_class(released, tmp_path):
    sub = tmp_path / "submitted"
    _submit(sub, "alice", released)
    _submit(sub, "bob", released, (WRONG_1, RIGHT_2))
    _submit(sub, "carol", released, (RIGHT_1, RAISING_2))
    _submit(sub, "dave", released, (RIGHT_1, LOOPING_2))
    _submit(sub, "erin", released, drop=4)  # the second exercise's check cell
    _submit(sub, "george", released, (KILLS_KERNEL_1, RIGHT_2))
    _submit(sub, "heidi", released, (CHEAT_1, RIGHT_2), check_1=CHEAT_CHECK_1)
    _submit(sub, "mallory", released, (PATCH + WRONG_1, RAISING_2))
    _submit(sub, "oscar", released, (CALLS_1, CALLS_2))
    rows, stdout = _grade(sub, released, tmp_path / "grades.csv")

    def verdict(student, key):
        r = rows[(student, key)]
        return r["status"], float(r["points"])

    assert len(rows) == 18 and {r["max_points"] for r in rows.values()} == {"1.0"}
    assert verdict("alice", KEY_1) == verdict("alice", KEY_2) == ("passed", 1.0)
    assert verdict("bob", KEY_1) == ("failed", 0.0) and verdict("bob", KEY_2) == ("passed", 1.0)
    assert rows[("bob", KEY_1)]["failing_case"]  # names the case and what was received
    assert verdict("carol", KEY_1) == ("passed", 1.0) and verdict("carol", KEY_2)[1] == 0.0
    assert "ZeroDivisionError" in rows[("carol", KEY_2)]["failing_case"]
    assert verdict("dave", KEY_1) == ("passed", 1.0) and verdict("dave", KEY_2)[1] == 0.0
    assert "timed out after 2 s" in rows[("dave", KEY_2)]["failing_case"]
    assert verdict("erin", KEY_1) == ("passed", 1.0)
    assert verdict("erin", KEY_2) == (batch_grade.DELETED, 0.0)
    assert verdict("george", KEY_1) == verdict("george", KEY_2) == (batch_grade.KERNEL_DIED, 0.0)
    assert rows[("george", KEY_2)]["detail"] == "cell 1 killed the kernel"
    assert verdict("heidi", KEY_1) == ("failed", 0.0) and verdict("heidi", KEY_2) == ("passed", 1.0)
    assert verdict("mallory", KEY_1) == verdict("mallory", KEY_2) == ("failed", 0.0)
    assert verdict("oscar", KEY_1) == verdict("oscar", KEY_2) == ("failed", 0.0)
    assert "ForbiddenCall" in rows[("oscar", KEY_1)]["failing_case"]
    assert "expected" not in rows[("bob", KEY_1)]["failing_case"]
    assert "alice: 2 / 2 points" in stdout and "erin: 1 / 2 points" in stdout


def test_notebook_time_limit_and_student_code_outside_the_grader(released, tmp_path):
    sub = tmp_path / "submitted"
    pid_file = tmp_path / "kernel_pid.txt"
    spy = f"import os\n\nopen({str(pid_file)!r}, 'w').write(str(os.getpid()))\n\n\n"
    _submit(sub, "frank", released, (spy + TOP_LEVEL_LOOP_1, RIGHT_2))
    out = tmp_path / "grades.csv"
    grader = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "course_lib",
            "grade",
            str(sub),
            "--solutions",
            str(released.parent / "solutions"),
        ]
        + ["--out", str(out), "--notebook-timeout", "15"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _, err = grader.communicate(timeout=300)
    assert grader.returncode == 0, err[-3000:]
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["status"], r["points"]) for r in rows] == [(batch_grade.TIMED_OUT, "0.0")] * 2
    assert rows[0]["detail"] == "cell 1 ran past 15 s"
    assert int(pid_file.read_text()) != grader.pid


def test_cell_time_limit_is_nbgraders(released, tmp_path):
    """The per-cell limit ends a slow cell as nbgrader's Execute.timeout would; the course's
    nbgrader_config.py gives nbgrader the same limit."""
    from traitlets.config.loader import PyFileConfigLoader

    from course_lib.core import paths

    config = PyFileConfigLoader("nbgrader_config.py", str(paths.checkout_root())).load_config()
    assert config.Execute.timeout == batch_grade.CELL_TIMEOUT > 30  # nbgrader's default: 30 s
    sub = tmp_path / "submitted"
    _submit(sub, "judy", released, ("import time\n\ntime.sleep(60)\n\n" + RIGHT_1, RIGHT_2))
    out = tmp_path / "grades.csv"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "course_lib",
            "grade",
            str(sub),
            "--solutions",
            str(released.parent / "solutions"),
        ]
        + ["--out", str(out), "--cell-timeout", "5"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == [batch_grade.TIMED_OUT] * 2
    assert rows[0]["detail"] == "cell 1 ran past the 5 s limit per cell"


def test_bad_arguments_are_named(released, tmp_path):
    with pytest.raises(ValueError, match="submissions"):
        batch_grade.grade_folder(tmp_path / "missing", solutions=released.parent / "solutions")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no notebooks"):
        batch_grade.grade_folder(tmp_path / "empty", solutions=released.parent / "solutions")
    with pytest.raises(ValueError, match="case_timeout"):
        batch_grade.grade_folder(tmp_path, solutions=released.parent / "solutions", case_timeout=0)
    with pytest.raises(ValueError, match="solutions"):
        batch_grade.grade_folder(tmp_path, solutions=tmp_path / "nowhere")
    done = subprocess.run(
        [sys.executable, "-m", "course_lib", "grade", str(tmp_path / "missing")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and "grade: submissions:" in done.stderr


def test_an_unreadable_submission_is_reported(released, tmp_path):
    (tmp_path / "sub" / "ivan").mkdir(parents=True)
    (tmp_path / "sub" / "ivan" / NAME).write_text("{not a notebook")
    (tmp_path / "sub" / "ivan" / "99_unknown.ipynb").write_text("{}")
    rows = batch_grade.grade_folder(
        tmp_path / "sub", solutions=released.parent / "solutions", out=tmp_path / "g.csv"
    )
    got = sorted((r.notebook, r.exercise, r.status) for r in rows)
    assert got == [
        (NAME, KEY_2, batch_grade.UNREADABLE),
        (NAME, KEY_1, batch_grade.UNREADABLE),
        ("99_unknown.ipynb", "", batch_grade.NO_SOURCE),
    ]
