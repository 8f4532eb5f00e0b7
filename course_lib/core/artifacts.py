"""Saved ``.npz`` artifacts (weights, grasp tests, maps): one writer and one loader for all.

:func:`save_npz` writes named arrays and a JSON ``metadata`` entry (plain arrays, loadable
without pickle).

:func:`open_npz` always passes ``allow_pickle=False``, checks that the keys an artifact needs are
there, and turns any error raised while reading it (a truncated zip, bad JSON, a weight of the
wrong shape, torch's ``state_dict`` mismatch) into an :class:`ArtifactError` that names the file
and the artifact expected. :func:`array` and :func:`metadata` read one entry with its checks:
NaN weights are refused here rather than found later as a policy that picks action 0
everywhere.

:func:`provenance` is what every artifact says about how it was made: ``{"seed", "command",
"versions"}``, with :func:`versions` of Python, the packages that made it and the NFQ fit's
backend (:func:`course_lib.core.fused_rprop.describe`: the fused kernel's compiler, flags and
target, or torch and why).
"""

from __future__ import annotations

import importlib
import json
import os
import platform
import zipfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from course_lib.core import validate

# import name → the name an artifact's versions give it
_PACKAGE_NAMES = {"cv2": "opencv"}


def versions(*packages: str) -> dict[str, str]:
    """Python's version, each package's (import names, in the order given), and ``nfq_fit``:
    the backend that NFQ fits in this process use (:func:`fused_rprop.describe`)."""
    from course_lib.core import fused_rprop

    out = {"python": platform.python_version()}
    for name in packages:
        out[_PACKAGE_NAMES.get(name, name)] = importlib.import_module(name).__version__
    out["nfq_fit"] = fused_rprop.describe()
    return out


def provenance(seed: int, command: str, *packages: str) -> dict:
    """How an artifact was made: the seed, the command that remakes it (``command --seed N``)
    and the versions of Python and ``packages``."""
    return {"seed": seed, "command": f"{command} --seed {seed}", "versions": versions(*packages)}


class ArtifactError(ValueError):
    """A file that is not the artifact it was loaded as (names the file and the artifact)."""


def save_npz(
    path: str | Path,
    arrays: Mapping[str, Any],
    metadata: dict | None = None,
    compress: bool = False,
) -> Path:
    """``arrays`` and, unless None, ``metadata`` as a JSON string entry ``metadata``, to the
    ``.npz`` at ``path`` (its folder created); read back with :func:`open_npz`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    entries = dict(arrays)
    if metadata is not None:
        entries["metadata"] = np.array(json.dumps(metadata))
    write: Callable[..., None] = np.savez_compressed if compress else np.savez
    write(path, **entries)
    return path


def _path(path: Any, artifact: str) -> Path:
    if not isinstance(path, str | os.PathLike):
        raise validate.ArgumentTypeError(
            f"path must be a file path (str or Path) of a {artifact}, got {path!r}"
        )
    return Path(path)


@contextmanager
def open_npz(path: str | Path, artifact: str, keys: Sequence[str] = ()) -> Iterator[Any]:
    """The open ``.npz`` at ``path`` (no pickles), holding every key in ``keys``.

    Errors raised inside the ``with`` block while reading become :class:`ArtifactError`s naming
    ``path`` and ``artifact`` (e.g. "success predictor")."""
    path = _path(path, artifact)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist (expected a {artifact})")
    try:
        f = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        raise ArtifactError(
            f"{path} is not a readable .npz file (expected a {artifact}): {exc}"
        ) from exc
    if not isinstance(f, np.lib.npyio.NpzFile):
        raise ArtifactError(f"{path} holds a single array, not the .npz of a {artifact}")
    with f:
        missing = [k for k in keys if k not in f.files]
        if missing:
            raise ArtifactError(
                f"{path} is not a {artifact}: it lacks {missing} (it holds {sorted(f.files)})"
            )
        try:
            yield f
        except (KeyError, ValueError, RuntimeError, TypeError, zipfile.BadZipFile, EOFError) as exc:
            raise ArtifactError(f"{path} is not a valid {artifact}: {exc}") from exc


def read_json(path: str | Path, artifact: str, keys: Sequence[str] = ()) -> dict[str, Any]:
    """The JSON object in ``path`` holding every key in ``keys``: FileNotFoundError or
    :class:`ArtifactError` naming the file, the artifact and what is wrong (not JSON, truncated,
    a list where an object belongs, a key missing)."""
    path = _path(path, artifact)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist (expected a {artifact})")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ArtifactError(
            f"{path} is not a readable JSON file (expected a {artifact}): {exc}"
        ) from None
    if not isinstance(data, dict):
        raise ArtifactError(
            f"{path} is not a {artifact}: it holds a JSON {type(data).__name__}, not an object"
        )
    missing = [k for k in keys if k not in data]
    if missing:
        raise ArtifactError(
            f"{path} is not a {artifact}: it lacks {missing} (it has {sorted(data)})"
        )
    return data


def array(f: Any, key: str, shape: tuple[Any, ...] | None = None) -> np.ndarray:
    """Entry ``key`` as a finite float64 array of ``shape`` (see :func:`validate.array`)."""
    if key not in f.files:
        raise ArtifactError(f"entry {key!r} is missing")
    return validate.array(f[key], f"entry {key!r}", shape)


def metadata(f: Any, required: Sequence[str] = ()) -> dict:
    """The JSON dict stored under ``metadata``, holding every key in ``required``."""
    try:
        meta = json.loads(str(f["metadata"]))
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"its metadata is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ArtifactError(f"its metadata is {type(meta).__name__}, not a JSON object")
    missing = [k for k in required if k not in meta]
    if missing:
        raise ArtifactError(f"its metadata lacks {missing} (it has {sorted(meta)})")
    return meta
