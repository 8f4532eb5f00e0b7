"""Where the course's files live, in a checkout and in an installed wheel alike.

Files that ship with the library (the MuJoCo scenes, the committed artifacts) are read through
:mod:`importlib.resources`: the wheel carries the top-level ``sims/`` as ``course_lib/sims``.
Folders that exist only in a checkout of the course (``solutions/``, ``notebooks/``) are found
from the working tree or given explicitly, never assumed beside ``site-packages``. Reports are
written under the current directory unless an output folder is given.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

PACKAGE = Path(str(resources.files("course_lib")))
DATA = PACKAGE / "data"


def _shipped(name: str) -> Path:
    """``course_lib/<name>`` in a wheel; the checkout's top-level ``<name>/`` otherwise."""
    packaged = PACKAGE / name
    return packaged if packaged.is_dir() else PACKAGE.parent / name


SIMS = _shipped("sims")


class CheckoutNotFound(FileNotFoundError):
    """A folder that only a checkout of the course has was asked for outside one."""


def is_checkout(folder: Path) -> bool:
    """Whether ``folder`` is the root of a checkout of the course (library source + solutions)."""
    return (folder / "pyproject.toml").is_file() and (
        folder / "course_lib" / "core" / "paths.py"
    ).is_file()


def checkout_root(start: Path | None = None) -> Path:
    """The checkout containing ``start`` (default: the current directory), else the one this
    package was installed from in editable mode; :class:`CheckoutNotFound` if neither is one."""
    here = Path.cwd() if start is None else Path(start)
    for folder in (here.resolve(), *here.resolve().parents, PACKAGE.parent):
        if is_checkout(folder):
            return folder
    raise CheckoutNotFound(
        f"no checkout of the course found at or above {here} (a folder with pyproject.toml and"
        " course_lib/); run from inside the repository or pass the folder explicitly"
    )


def checkout_dir(name: str, explicit: str | Path | None = None, argument: str = "") -> Path:
    """A checkout-only folder: ``explicit`` if given (it must exist), else ``<checkout>/<name>``."""
    if explicit is not None:
        folder = Path(explicit)
        if not folder.is_dir():
            raise ValueError(f"{argument or name}: {folder} is not a folder")
        return folder
    folder = checkout_root() / name
    if not folder.is_dir():
        raise CheckoutNotFound(f"the checkout at {folder.parent} has no {name}/ folder")
    return folder


def solutions(explicit: str | Path | None = None) -> Path:
    """The complete notebooks (the course text): ``<checkout>/solutions`` or ``explicit``."""
    return checkout_dir("solutions", explicit, "solutions")


def notebooks(explicit: str | Path | None = None, create: bool = False) -> Path:
    """The student notebooks: ``<checkout>/notebooks`` or ``explicit`` (created if ``create``)."""
    if create and explicit is not None:
        Path(explicit).mkdir(parents=True, exist_ok=True)
    elif create:
        (checkout_root() / "notebooks").mkdir(exist_ok=True)
    return checkout_dir("notebooks", explicit, "notebooks")


def reports(out: str | Path | None = None) -> Path:
    """Where reproduce writes its report: ``out`` if given, else ``./reports``."""
    return Path(out) if out is not None else Path.cwd() / "reports"
