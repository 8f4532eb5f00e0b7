"""The student's work that passed its check, kept between chapters.

A later chapter runs the student's earlier functions and trained networks where they passed
(Chapter 07 trains the LRC with the Rprop step of Chapter 05, Chapter 08 grasps with the σ, SRC
and LRC of Chapters 05–07). A function is kept as its source text and arrays as an ``.npz``, in
one folder: ``$COURSE_LIB_WORK`` if set, else ``student_work/`` in the current directory (beside
the notebooks when they run in JupyterLab). Nothing here is read by a grader: grades come only
from the checks.
"""

from __future__ import annotations

import inspect
import json
import os
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from course_lib.core import artifacts

WORK_ENV = "COURSE_LIB_WORK"


def folder() -> Path:
    """Where the student's kept work lives (created on first save)."""
    return Path(os.environ.get(WORK_ENV) or Path.cwd() / "student_work")


def _name(name: str) -> str:
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"name must be a Python identifier, got {name!r}")
    return name


def save_function(name: str, fn: Callable, chapter: str) -> Path:
    """Keep ``fn``'s source as ``name`` (a function defined in a notebook cell)."""
    _name(name)
    if not callable(fn):
        raise TypeError(f"fn must be a function, got {type(fn).__name__}")
    try:
        source = textwrap.dedent(inspect.getsource(fn))
    except (OSError, TypeError) as e:
        raise ValueError(f"cannot read the source of {name!r}: {e}") from e
    path = folder() / f"{name}.py"
    path.parent.mkdir(parents=True, exist_ok=True)
    header = f"# kept from Chapter {chapter}: {fn.__name__}\n"
    path.write_text(header + source, encoding="utf-8")
    (folder() / f"{name}.json").write_text(
        json.dumps({"chapter": chapter, "function": fn.__name__}), encoding="utf-8"
    )
    return path


def load_function(
    name: str, fallback: Callable, namespace: dict[str, Any] | None = None
) -> Callable:
    """The student's kept ``name`` if there is one, else ``fallback``; says which it uses.

    The source runs in a fresh namespace holding numpy as ``np``, torch, math and ``namespace``
    (the helpers the function needs from its chapter).
    """
    _name(name)
    path = folder() / f"{name}.py"
    where = getattr(fallback, "__qualname__", "the library's version")
    if not path.is_file():
        print(f"[{name}] not found in {folder()}: using course_lib's {where}.")
        return fallback
    import math

    import torch

    env: dict[str, Any] = {"np": np, "torch": torch, "math": math, **(namespace or {})}
    try:
        meta = json.loads((folder() / f"{name}.json").read_text(encoding="utf-8"))
        exec(compile(path.read_text(encoding="utf-8"), str(path), "exec"), env)  # noqa: S102
        fn = env[meta["function"]]
    except Exception as e:  # a kept function that no longer runs falls back, visibly
        print(f"[{name}] your kept version from {path} does not load ({e!r}): using {where}.")
        return fallback
    print(f"[{name}] using your version from Chapter {meta['chapter']}.")
    return fn


def save_arrays(name: str, chapter: str, **arrays: Any) -> Path:
    """Keep named arrays (a trained network's weights, a data set) as ``name.npz``."""
    _name(name)
    path = folder() / f"{name}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    kept: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
    np.savez(path, __chapter__=np.array(chapter), **kept)
    return path


def load_arrays(name: str) -> dict[str, np.ndarray] | None:
    """The arrays kept as ``name``, or None (with a note) when there are none."""
    _name(name)
    path = folder() / f"{name}.npz"
    if not path.is_file():
        print(f"[{name}] not found in {folder()}: using course_lib's.")
        return None
    try:
        with artifacts.open_npz(path, "kept set of arrays") as z:
            out = {k: z[k] for k in z.files if k != "__chapter__"}
            chapter = str(z["__chapter__"]) if "__chapter__" in z.files else "?"
    except artifacts.ArtifactError as e:  # a kept file that no longer reads falls back, visibly
        print(f"[{name}] {e}: using course_lib's.")
        return None
    print(f"[{name}] using your version from Chapter {chapter}.")
    return out
