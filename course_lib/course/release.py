"""Generate the student notebooks in ``notebooks/`` from the complete ones in ``solutions/``.

The output is what ``nbgrader generate_assignment`` makes of ``solutions/``, written without
nbgrader. In code cells, a region between ``### BEGIN SOLUTION`` and ``### END SOLUTION``
becomes ``# YOUR CODE HERE`` + ``raise NotImplementedError()``, and a region between ``### BEGIN
HIDDEN TESTS`` and ``### END HIDDEN TESTS`` is removed. In markdown cells a solution region
becomes ``YOUR ANSWER HERE``.

Release also writes the nbgrader cell metadata of ``solutions/`` from the markers, so that
nbgrader grades the same exercises as ``course_lib grade``: a cell with a solution region is an
nbgrader solution cell; a cell that calls a chapter's check (``r1 = ch01.check_x(x)``) is a
locked grade cell worth ``points`` (1 unless the author set another value). Release writes that
cell's hidden-test region itself (:func:`course_lib.course.hidden.cell_code`: the exercise's
hidden test on the check's argument, in a fresh process), replacing what was there or appending
it. Student cells are locked and checksummed as nbgrader does.
Outputs, execution counts and other metadata are stripped from both versions, so committed
notebooks diff cleanly.
"""

from __future__ import annotations

import ast
import hashlib
import re
from pathlib import Path

import nbformat

from course_lib.core import paths
from course_lib.course import hidden

KERNELSPEC = {"name": "python3", "display_name": "Python 3 (ipykernel)", "language": "python"}
_BEGIN = re.compile(r"^(\s*)### BEGIN (SOLUTION|HIDDEN TESTS)\s*$")
_END = re.compile(r"^\s*### END (SOLUTION|HIDDEN TESTS)\s*$")
# a grade cell: the line that runs one exercise's check, e.g. ``r1 = ch01.check_x(x)``
CHECK_CALL = re.compile(r"^\w+ = ch(\d\d)\.(check_\w+)\(", re.M)
_DEF = re.compile(r"^def (\w+)", re.M)
NBGRADER_SCHEMA = 3
DEFAULT_POINTS = 1.0
_KEEP = ("tags", "jupyter", "nbgrader")  # cell metadata kept in solutions/
_KEEP_STUDENT = (*_KEEP, "deletable", "editable")  # ... and in the student notebooks


class ReleaseError(ValueError):
    """A solution notebook whose markers are unbalanced or nested."""


def strip_regions(source: str, cell_type: str, where: str = "") -> str:
    """Replace solution regions and drop hidden-test regions in one cell's source."""
    out: list[str] = []
    open_kind: str | None = None
    for lineno, line in enumerate(source.split("\n"), 1):
        begin, end = _BEGIN.match(line), _END.match(line)
        if begin:
            if open_kind:
                raise ReleaseError(f"{where}: line {lineno}: nested '### BEGIN {begin[2]}'")
            open_kind, indent = begin[2], begin[1]
            if open_kind == "SOLUTION":
                if cell_type == "code":
                    out += [f"{indent}# YOUR CODE HERE", f"{indent}raise NotImplementedError()"]
                else:
                    out.append("YOUR ANSWER HERE")
        elif end:
            if open_kind != end[1]:
                raise ReleaseError(f"{where}: line {lineno}: '### END {end[1]}' without BEGIN")
            open_kind = None
        elif open_kind is None:
            out.append(line)
    if open_kind:
        raise ReleaseError(f"{where}: '### BEGIN {open_kind}' is never closed")
    return "\n".join(out)


def _regions(source: str) -> set[str]:
    return {m[2] for line in source.split("\n") if (m := _BEGIN.match(line))}


def check_of(source: str) -> tuple[str, str] | None:
    """(chapter, check name) of the exercise check a grade cell runs, or None."""
    found = CHECK_CALL.findall(source)
    if len(found) > 1:
        raise ReleaseError(f"one cell runs {len(found)} checks; give each its own cell")
    return found[0] if found else None


def answer_of(source: str, where: str = "") -> str:
    """The source of the argument a grade cell passes to its check (the student's answer)."""
    text = strip_regions(source, "code", where)
    try:
        tree = ast.parse(text)
    except SyntaxError as exc:
        raise ReleaseError(f"{where}: the check cell does not parse: {exc}") from None
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr.startswith("check_")
            and len(node.args) == 1
        ):
            return ast.get_source_segment(text, node.args[0]) or ast.unparse(node.args[0])
    raise ReleaseError(f"{where}: a check call takes the answer as its one positional argument")


def with_hidden_test(source: str, chapter: str, check: str, where: str = "") -> str:
    """A grade cell's source with its hidden region set to the exercise's hidden test."""
    code = hidden.cell_code(f"{chapter}.{check}", answer_of(source, where))
    region = ["### BEGIN HIDDEN TESTS", code, "### END HIDDEN TESTS"]
    lines, out, inside, done = source.split("\n"), [], False, False
    for line in lines:
        begin, end = _BEGIN.match(line), _END.match(line)
        if begin and begin[2] == "HIDDEN TESTS":
            inside = True
        elif inside and end:
            inside = False
            if not done:
                out += region
                done = True
        elif not inside:
            out.append(line)
    return "\n".join(out if done else [*out, *region])


def grade_id(chapter: str, check: str) -> str:
    """nbgrader's id of an exercise's grade cell, e.g. ``ch01_check_matrix_to_rpy``."""
    return f"ch{chapter}_{check}"


def exercise_key(grade_cell_id: str) -> str:
    """The :data:`course_lib.course.grading.EXERCISES` key of a grade cell (inverse of grade_id)."""
    chapter, check = grade_cell_id.removeprefix("ch").split("_", 1)
    return f"{chapter}.{check}"


def mark(nb: nbformat.NotebookNode, where: str = "") -> nbformat.NotebookNode:
    """Write each cell's nbgrader metadata from its markers (in place); see the module doc."""
    for i, cell in enumerate(nb.cells):
        here = f"{where} cell {i}"
        old = cell.metadata.pop("nbgrader", {})
        regions = _regions(cell.source)
        check = check_of(cell.source) if cell.cell_type == "code" else None
        if check and "SOLUTION" in regions:
            raise ReleaseError(f"{here}: a solution and its check in one cell; split them")
        if check:
            cell.source = with_hidden_test(cell.source, *check, here)
            cell.metadata["nbgrader"] = {
                "grade": True,
                "grade_id": grade_id(*check),
                "locked": True,
                "points": float(old.get("points", DEFAULT_POINTS)),
                "schema_version": NBGRADER_SCHEMA,
                "solution": False,
                "task": False,
            }
        elif "HIDDEN TESTS" in regions:
            raise ReleaseError(f"{here}: a hidden test outside an exercise's check cell")
        elif "SOLUTION" in regions:
            name = _DEF.search(cell.source)
            cell.metadata["nbgrader"] = {
                "grade": False,
                "grade_id": f"answer_{name[1] if name else f'cell{i}'}",
                "locked": False,
                "schema_version": NBGRADER_SCHEMA,
                "solution": True,
                "task": False,
            }
    ids = [c.metadata.nbgrader["grade_id"] for c in nb.cells if "nbgrader" in c.metadata]
    if len(ids) != len(set(ids)):
        raise ReleaseError(f"{where}: nbgrader ids repeat: {sorted(ids)}")
    return nb


def normalise(nb: nbformat.NotebookNode, keep: tuple[str, ...] = _KEEP) -> nbformat.NotebookNode:
    """Strip outputs, execution counts and machine-specific metadata (in place)."""
    nb.metadata = nbformat.from_dict(
        {"kernelspec": dict(KERNELSPEC), "language_info": {"name": "python"}}
    )
    for cell in nb.cells:
        cell.metadata = nbformat.from_dict({k: v for k, v in cell.metadata.items() if k in keep})
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
    return nb


def checksum(cell: nbformat.NotebookNode) -> str:
    """nbgrader's checksum of a graded or locked cell (``nbgrader.utils.compute_checksum``)."""
    meta = cell.metadata.nbgrader
    grade, solution = bool(meta.get("grade")), bool(meta.get("solution"))
    locked = not solution and (grade or bool(meta.get("locked")))
    parts = [cell.source, cell.cell_type, str(grade), str(solution), str(locked), meta.grade_id]
    if grade:
        parts.append(str(float(meta["points"])))
    return hashlib.md5("".join(parts).encode("utf-8")).hexdigest()


def _lock(cell: nbformat.NotebookNode) -> None:
    """What nbgrader's LockCells and ComputeChecksums add to a student cell."""
    meta = cell.metadata.get("nbgrader")
    if meta is None:
        return
    cell.metadata["deletable"] = False
    if not meta.get("solution") and (meta.get("grade") or meta.get("locked")):
        cell.metadata["editable"] = False
    meta["checksum"] = checksum(cell)
    meta["cell_type"] = cell.cell_type


def student_version(nb: nbformat.NotebookNode, where: str = "") -> nbformat.NotebookNode:
    """The student notebook generated from one solution notebook."""
    student = mark(nbformat.from_dict(nb), where)
    for i, cell in enumerate(student.cells):
        cell.source = strip_regions(cell.source, cell.cell_type, f"{where} cell {i}")
        _lock(cell)
    return normalise(student, _KEEP_STUDENT)


def _text(nb: nbformat.NotebookNode) -> str:
    return nbformat.writes(nb, version=4) + "\n"


def plan(solutions: Path | None = None, notebooks: Path | None = None) -> dict[Path, str]:
    """Every file release should write (solutions normalised, notebooks generated) and its text.

    ``solutions`` and ``notebooks`` default to the checkout's folders; a folder without
    solution notebooks is an error, so that ``release --check`` never passes on nothing.
    """
    solutions = paths.solutions(solutions)
    notebooks = Path(notebooks) if notebooks is not None else solutions.parent / "notebooks"
    sources = sorted(solutions.glob("*.ipynb"))
    if not sources:
        raise ValueError(f"solutions: no notebooks (*.ipynb) in {solutions}")
    files: dict[Path, str] = {}
    for src in sources:
        nb = nbformat.read(src, as_version=4)
        files[src] = _text(normalise(mark(nbformat.from_dict(nb), src.name)))
        files[notebooks / src.name] = _text(student_version(nb, src.name))
    return files


def stale(solutions: Path | None = None, notebooks: Path | None = None) -> list[str]:
    """Files that differ from what release would write, and student notebooks without a source."""
    planned = plan(solutions, notebooks)
    notebooks = next(p.parent for p in list(planned)[1::2])
    bad = [
        str(p.relative_to(p.parent.parent))
        for p, text in planned.items()
        if not p.exists() or p.read_text() != text
    ]
    bad += [
        f"{p.relative_to(p.parent.parent)} (no solution source)"
        for p in sorted(notebooks.glob("*.ipynb"))
        if p not in planned
    ]
    return bad


def release(solutions: Path | None = None, notebooks: Path | None = None) -> list[Path]:
    """Write the normalised solutions and the student notebooks; return the files changed."""
    planned = plan(solutions, notebooks)
    changed = []
    for path, text in planned.items():
        if not path.exists() or path.read_text() != text:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            changed.append(path)
    return changed
