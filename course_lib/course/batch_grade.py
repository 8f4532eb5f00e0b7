"""Grade a class: execute each submitted notebook headlessly and report every exercise's check.

``python -m course_lib grade SUBMISSIONS [--out grades.csv]`` reads ``SUBMISSIONS/<student>/
.../<NN_name>.ipynb`` (nbgrader's ``submitted/<student>/<assignment>/`` layout works too) and
writes one CSV row per student and exercise: status, points and the first failing case.

Student code runs only in a Jupyter kernel started by nbclient, a process of its own. As
nbgrader's autograde does, each exercise's grade cell is restored from the source notebook in
``solutions/`` (its hidden test included, as release writes it) before the run, so an edited
check cell grades the same; a deleted one is reported. A grade cell scores its points when it
runs without an error, as in nbgrader: its hidden test (:mod:`course_lib.course.hidden`) grades
the answer in a fresh process, so nothing the notebook did to course_lib's modules changes the
verdict, and the hidden test's message (the first failing case) fills the CSV. The run has a
per-notebook and a per-cell time limit, and each check case a per-case limit
(``COURSE_LIB_CASE_TIMEOUT`` in the kernel and the hidden test's process, see
:mod:`course_lib.course.grading`). A notebook that raises, loops or kills its kernel is reported
as such and the run goes on.
"""

from __future__ import annotations

import csv
import os
import tempfile
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

import nbformat

from course_lib.core import paths, validate
from course_lib.course.grading import CASE_TIMEOUT_ENV
from course_lib.course.release import exercise_key, mark

ERROR = "error"  # the grade cell raised before its hidden test (e.g. the answer is undefined)
DELETED = "check cell deleted"
TIMED_OUT = "notebook timed out"
KERNEL_DIED = "kernel died"
NO_SOURCE = "no source notebook"
UNREADABLE = "unreadable notebook"
# s per cell, here and in nbgrader (the checkout's nbgrader_config.py sets Execute.timeout to it):
# nbgrader's default of 30 s stops Chapter 06's policy evaluation on a busy 2-core machine
CELL_TIMEOUT = 300.0
FIELDS = (
    "student",
    "notebook",
    "exercise",
    "status",
    "points",
    "max_points",
    "failing_case",
    "detail",
)


@dataclass(frozen=True)
class GradeCell:
    """One exercise's grade cell in a source notebook (its hidden test included)."""

    grade_id: str
    key: str  # course_lib.course.grading.EXERCISES key, e.g. "01.check_matrix_to_rpy"
    points: float
    source: str


@dataclass
class Row:
    student: str
    notebook: str
    exercise: str
    status: str
    points: float
    max_points: float
    failing_case: str = ""
    detail: str = ""


def grade_cells(nb: nbformat.NotebookNode) -> list[GradeCell]:
    """The exercise grade cells of a notebook marked by release, in order."""
    cells = []
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        if meta.get("grade") and not meta.get("solution"):
            gid = meta["grade_id"]
            cells.append(GradeCell(gid, exercise_key(gid), float(meta["points"]), cell.source))
    return cells


def _error_of(cell: nbformat.NotebookNode) -> tuple[str, str] | None:
    """(exception name, message) of the error a cell ended with, None if it ran cleanly."""
    for out in cell.get("outputs", []):
        if out.get("output_type") == "error":
            return str(out.get("ename")), str(out.get("evalue"))
    return None


_HIDDEN_STATES = ("failed", "not implemented yet", "error")  # hidden.verdict_line's first word


def verdict(cell: nbformat.NotebookNode) -> tuple[str, str, str]:
    """(status, failing case, detail) of a grade cell that ran: passed without an error; the
    hidden test's verdict when it failed; :data:`ERROR` when the cell raised before it."""
    error = _error_of(cell)
    if error is None:
        return "passed", "", ""
    name, message = error
    if name == "AssertionError":
        for state in _HIDDEN_STATES:
            if message.startswith(state):
                return state, message[len(state) :].lstrip(": "), "hidden test"
    return ERROR, "", f"{name}: {message}"[:300]


def execute(
    nb: nbformat.NotebookNode,
    workdir: Path,
    notebook_timeout: float,
    case_timeout: float,
    cell_timeout: float = CELL_TIMEOUT,
) -> tuple[str, int, str]:
    """Run every cell of ``nb`` in a fresh kernel (outputs filled in place); errors in cells do
    not stop the run, a time limit (the notebook's, or one cell's ``cell_timeout``) does.

    Returns (how it ended, index of the first cell not completed, the limit that stopped it):
    ``""`` and the number of cells when every cell ran, else :data:`TIMED_OUT` (with "15 s" or
    "the 300 s limit per cell") or :data:`KERNEL_DIED`.
    """
    from nbclient import NotebookClient
    from nbclient.exceptions import CellTimeoutError, DeadKernelError

    client = NotebookClient(
        nb,
        timeout=int(notebook_timeout),
        allow_errors=True,
        kernel_name="python3",
        shutdown_kernel="immediate",
        resources={"metadata": {"path": str(workdir)}},
    )
    env = {**os.environ, CASE_TIMEOUT_ENV: str(case_timeout), "MPLBACKEND": "Agg"}
    deadline = time.monotonic() + notebook_timeout
    whole, per_cell = f"{notebook_timeout:g} s", f"the {cell_timeout:g} s limit per cell"
    index = 0
    try:
        with client.setup_kernel(env=env):
            for index, cell in enumerate(nb.cells):
                left = deadline - time.monotonic()
                if left <= 0:
                    return TIMED_OUT, index, whole
                client.timeout = max(1, int(min(left, cell_timeout)))
                try:
                    client.execute_cell(cell, index)
                except CellTimeoutError:
                    return TIMED_OUT, index, whole if left < cell_timeout else per_cell
    except DeadKernelError:
        return KERNEL_DIED, index, ""
    return "", len(nb.cells), ""


def grade_notebook(
    submission: Path,
    source: nbformat.NotebookNode,
    student: str,
    notebook_timeout: float = 600.0,
    case_timeout: float = 30.0,
    cell_timeout: float = CELL_TIMEOUT,
) -> list[Row]:
    """One row per exercise of ``source`` (a solution notebook) for one student's submission."""
    expected = {g.grade_id: g for g in grade_cells(mark(nbformat.from_dict(source)))}
    try:
        nb = nbformat.read(submission, as_version=4)
    except Exception as exc:  # a corrupt or foreign file: its rows say so, the run goes on
        return [
            Row(student, submission.name, g.key, UNREADABLE, 0.0, g.points, "", str(exc)[:200])
            for g in expected.values()
        ]
    present: dict[str, int] = {}
    for i, cell in enumerate(nb.cells):
        gid = cell.metadata.get("nbgrader", {}).get("grade_id")
        if gid in expected and gid not in present:
            cell.source = expected[gid].source  # the grade cell with its hidden test
            present[gid] = i
    with tempfile.TemporaryDirectory(prefix="course_lib_grade_") as tmp:
        ended, stopped_at, limit = execute(
            nb, Path(tmp), notebook_timeout, case_timeout, cell_timeout
        )
    how = f"ran past {limit}" if ended == TIMED_OUT else "killed the kernel"
    rows = []
    for g in expected.values():
        row = Row(student, submission.name, g.key, ERROR, 0.0, g.points)
        at = present.get(g.grade_id)
        if at is None:
            row.status, row.detail = DELETED, f"no cell with nbgrader grade_id {g.grade_id}"
        elif at >= stopped_at:
            row.status, row.detail = ended, f"cell {stopped_at} {how}"
        else:
            row.status, row.failing_case, row.detail = verdict(nb.cells[at])
            row.points = g.points if row.status == "passed" else 0.0
        rows.append(row)
    return rows


def submissions(folder: Path) -> list[tuple[str, Path]]:
    """(student, notebook) for every ``.ipynb`` below ``folder``; the student is the first
    folder under it."""
    found = []
    for path in sorted(folder.rglob("*.ipynb")):
        rel = path.relative_to(folder)
        if ".ipynb_checkpoints" in rel.parts:
            continue
        if len(rel.parts) < 2:
            raise ValueError(f"submissions: {path} is not inside a student's folder")
        found.append((rel.parts[0], path))
    return found


def grade_folder(
    folder: str | Path,
    solutions: str | Path | None = None,
    out: str | Path = "grades.csv",
    notebook_timeout: float = 600.0,
    case_timeout: float = 30.0,
    cell_timeout: float | None = None,
) -> list[Row]:
    """Grade every submission below ``folder`` with the grade cells of the source notebooks
    (default: the checkout's ``solutions/``), write the CSV file ``out`` and return its rows.
    Limits in seconds: per notebook, per check case, per cell (None: :data:`CELL_TIMEOUT`)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"submissions: {folder} is not a folder")
    cell_timeout = CELL_TIMEOUT if cell_timeout is None else cell_timeout
    limits = (("notebook_timeout", notebook_timeout), ("case_timeout", case_timeout))
    for name, value in (*limits, ("cell_timeout", cell_timeout)):
        validate.positive(value, f"{name} (seconds)")
    source_dir = paths.solutions(solutions)
    found = submissions(folder)
    if not found:
        raise ValueError(f"submissions: no notebooks (*.ipynb) below {folder}")
    rows: list[Row] = []
    for student, path in found:
        source = source_dir / path.name
        if not source.is_file():
            rows.append(Row(student, path.name, "", NO_SOURCE, 0.0, 0.0, "", str(source)))
            continue
        nb = nbformat.read(source, as_version=4)
        rows += grade_notebook(path, nb, student, notebook_timeout, case_timeout, cell_timeout)
    write_csv(rows, Path(out))
    return rows


def write_csv(rows: list[Row], out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(asdict(r) for r in rows)


def summary(rows: list[Row]) -> str:
    """Points per student and how many exercises ended in each status."""
    totals: dict[str, list[float]] = {}
    for r in rows:
        got, top = totals.setdefault(r.student, [0.0, 0.0])
        totals[r.student] = [got + r.points, top + r.max_points]
    lines = [f"{s}: {got:g} / {top:g} points" for s, (got, top) in totals.items()]
    counts = Counter(r.status for r in rows)
    lines.append(", ".join(f"{n} {status}" for status, n in counts.most_common()))
    return "\n".join(lines)
