"""Grade a class: execute each submitted notebook headlessly and report every exercise's check.

``python -m course_lib grade SUBMISSIONS [--out grades.csv]`` reads ``SUBMISSIONS/<student>/
.../<NN_name>.ipynb`` (nbgrader's ``submitted/<student>/<assignment>/`` layout works too) and
writes one CSV row per student and exercise: status, points and the first failing case.

Student code runs only in a Jupyter kernel started by nbclient, a process of its own. As
nbgrader's autograde does, each exercise's check cell is restored from the released notebook
before the run, so an edited check cell grades the same; a deleted one is reported. The run has
a per-notebook time limit, and each check case a per-case limit (``COURSE_LIB_CASE_TIMEOUT`` in
the kernel, see :mod:`course_lib.course.grading`). The verdicts come from the checks
themselves (:func:`course_lib.course.grading.verdicts`), read back from the kernel after the
last cell. A notebook that raises, loops or kills its kernel is reported as such and the run
goes on.
"""

from __future__ import annotations

import csv
import json
import os
import secrets
import tempfile
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

import nbformat

from course_lib.core import paths, validate
from course_lib.course.grading import CASE_TIMEOUT_ENV
from course_lib.course.release import exercise_key

ERROR = "error"  # the check cell raised before a verdict (e.g. the answer is undefined)
DELETED = "check cell deleted"
TIMED_OUT = "notebook timed out"
KERNEL_DIED = "kernel died"
NO_RELEASE = "no released notebook"
UNREADABLE = "unreadable notebook"
REPORT_TIMEOUT = 60  # s for the last cell, which reads the verdicts back (after an interrupt too)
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
    """One exercise's check cell in a released notebook."""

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
    """The exercise check cells of a released notebook, in order."""
    cells = []
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        if meta.get("grade") and not meta.get("solution"):
            gid = meta["grade_id"]
            cells.append(GradeCell(gid, exercise_key(gid), float(meta["points"]), cell.source))
    return cells


# Cells the grader adds around each check cell: the verdict kept is the one that check cell
# produced, not one left by an earlier call of the same check elsewhere in the notebook.
_BEFORE = "import course_lib.course.grading as _g\n_g.RESULTS.pop({key!r}, None)"
_AFTER = "globals().setdefault('_graded', {{}})[{key!r}] = _g.RESULTS.pop({key!r}, None)"
_REPORT = (
    "import json as _json\nimport course_lib.course.grading as _g\n"
    "_kept = {{k: v for k, v in globals().get('_graded', {{}}).items() if v is not None}}\n"
    "print({marker!r} + _json.dumps(_g.verdicts(_kept)))"
)


def _code(source: str) -> nbformat.NotebookNode:
    return nbformat.v4.new_code_cell(source)


def _read_verdicts(cell: nbformat.NotebookNode, marker: str) -> dict[str, dict] | None:
    for out in cell.get("outputs", []):
        if out.get("output_type") == "stream" and out.get("name") == "stdout":
            for line in out.get("text", "").splitlines():
                if line.startswith(marker):
                    return json.loads(line[len(marker) :])
    return None


def _error_of(cell: nbformat.NotebookNode) -> str:
    for out in cell.get("outputs", []):
        if out.get("output_type") == "error":
            return f"{out.get('ename')}: {out.get('evalue')}"
    return ""


def execute(
    nb: nbformat.NotebookNode,
    workdir: Path,
    notebook_timeout: float,
    case_timeout: float,
    cell_timeout: float = CELL_TIMEOUT,
) -> tuple[str, int]:
    """Run every cell of ``nb`` in a fresh kernel (outputs filled in place); errors in cells do
    not stop the run. On a time limit (the notebook's, or one cell's ``cell_timeout``) the
    kernel is interrupted and the last cell (the one reading the verdicts back) still runs.

    Returns (how it ended, index of the first cell not completed): ``""`` and the last cell's
    index when every cell ran, else :data:`TIMED_OUT` or :data:`KERNEL_DIED`.
    """
    from nbclient import NotebookClient
    from nbclient.exceptions import CellTimeoutError, DeadKernelError
    from nbclient.util import run_sync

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
    last = len(nb.cells) - 1
    ended, stopped, index = "", last, 0
    try:
        with client.setup_kernel(env=env):
            for index, cell in enumerate(nb.cells[:last]):
                left = deadline - time.monotonic()
                if left <= 0:
                    ended, stopped = TIMED_OUT, index
                    break
                client.timeout = max(1, int(min(left, cell_timeout)))
                try:
                    client.execute_cell(cell, index)
                except CellTimeoutError:
                    ended, stopped = TIMED_OUT, index
                    break
            if ended:
                # nbclient's km is an AsyncKernelManager (typed as its base class)
                run_sync(client.km.interrupt_kernel)()  # type: ignore[union-attr, arg-type]
            client.timeout = REPORT_TIMEOUT
            try:
                client.execute_cell(nb.cells[last], last)
            except CellTimeoutError:
                pass
    except DeadKernelError:
        return KERNEL_DIED, index
    return ended, stopped


def grade_notebook(
    submission: Path,
    released: nbformat.NotebookNode,
    student: str,
    notebook_timeout: float = 600.0,
    case_timeout: float = 30.0,
    cell_timeout: float = CELL_TIMEOUT,
) -> list[Row]:
    """One row per exercise of ``released`` for one student's submitted notebook."""
    expected = {g.grade_id: g for g in grade_cells(released)}
    try:
        nb = nbformat.read(submission, as_version=4)
    except Exception as exc:  # a corrupt or foreign file: its rows say so, the run goes on
        return [
            Row(student, submission.name, g.key, UNREADABLE, 0.0, g.points, "", str(exc)[:200])
            for g in expected.values()
        ]
    cells, present, origin = [], {}, []  # origin: each cell's index in the submission
    for i, cell in enumerate(nb.cells):
        gid = cell.metadata.get("nbgrader", {}).get("grade_id")
        if gid in expected and gid not in present:
            g = expected[gid]
            cell.source = g.source  # the released check, whatever the student made of it
            cells.append(_code(_BEFORE.format(key=g.key)))
            present[gid] = len(cells)
            cells += [cell, _code(_AFTER.format(key=g.key))]
            origin += [i, i, i]
        else:
            cells.append(cell)
            origin.append(i)
    marker = f"@@course_lib.grade.{secrets.token_hex(8)}@@"
    nb.cells = [*cells, _code(_REPORT.format(marker=marker))]
    with tempfile.TemporaryDirectory(prefix="course_lib_grade_") as tmp:
        t0 = time.monotonic()
        ended, stopped_at = execute(nb, Path(tmp), notebook_timeout, case_timeout, cell_timeout)
        whole = time.monotonic() - t0 >= notebook_timeout
    verdicts = _read_verdicts(nb.cells[-1], marker) or {}
    where = f"cell {origin[stopped_at]}" if stopped_at < len(origin) else "the grader's last cell"
    limit = f"{notebook_timeout:g} s" if whole else f"the {cell_timeout:g} s limit per cell"
    how = f"ran past {limit}" if ended == TIMED_OUT else "killed the kernel"
    rows = []
    for g in expected.values():
        row = Row(student, submission.name, g.key, ERROR, 0.0, g.points)
        at = present.get(g.grade_id)
        if at is None:
            row.status, row.detail = DELETED, f"no cell with nbgrader grade_id {g.grade_id}"
        elif g.key in verdicts:
            v = verdicts[g.key]
            row.status, row.failing_case = v["status"], v["failing_case"]
            row.points = g.points if v["status"] == "passed" else 0.0
            row.detail = f"{v['cases_passed']}/{v['cases']} cases"
        elif ended:
            row.status = ended
            row.detail = f"{where} {how}" + ("" if at >= stopped_at else "; no verdict read back")
        else:
            row.status = ERROR
            row.detail = _error_of(nb.cells[at]) or "the check gave no verdict"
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
    release: str | Path | None = None,
    out: str | Path = "grades.csv",
    notebook_timeout: float = 600.0,
    case_timeout: float = 30.0,
    cell_timeout: float | None = None,
) -> list[Row]:
    """Grade every submission below ``folder`` against the released notebooks (default: the
    checkout's ``notebooks/``), write the CSV file ``out`` and return its rows. Limits in
    seconds: per notebook, per check case, per cell (None: :data:`CELL_TIMEOUT`)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"submissions: {folder} is not a folder")
    cell_timeout = CELL_TIMEOUT if cell_timeout is None else cell_timeout
    limits = (("notebook_timeout", notebook_timeout), ("case_timeout", case_timeout))
    for name, value in (*limits, ("cell_timeout", cell_timeout)):
        validate.positive(value, f"{name} (seconds)")
    released_dir = paths.checkout_dir("notebooks", release, "release")
    found = submissions(folder)
    if not found:
        raise ValueError(f"submissions: no notebooks (*.ipynb) below {folder}")
    rows: list[Row] = []
    for student, path in found:
        source = released_dir / path.name
        if not source.is_file():
            rows.append(Row(student, path.name, "", NO_RELEASE, 0.0, 0.0, "", str(source)))
            continue
        released = nbformat.read(source, as_version=4)
        rows += grade_notebook(
            path, released, student, notebook_timeout, case_timeout, cell_timeout
        )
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
