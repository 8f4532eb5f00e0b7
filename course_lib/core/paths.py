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


def committed_data() -> Path:
    """:data:`DATA` to write into (``reproduce --update-artifacts``): only where the package is a
    checkout's, whose files git tracks; an installed course's files are never overwritten
    (:class:`CheckoutNotFound` says what to do instead)."""
    if not is_checkout(PACKAGE.parent):
        raise CheckoutNotFound(
            f"--update-artifacts overwrites the committed artifacts of a checkout, but this course"
            f" is installed at {PACKAGE}, whose files stay as shipped: leave --update-artifacts"
            " out (the artifacts go to <out>/artifacts; choose the folder with --out DIR), or"
            " run from a checkout (pip install -e .)"
        )
    return DATA


def checkout_dir(name: str, explicit: str | Path | None = None, argument: str = "") -> Path:
    """A checkout-only folder: ``explicit`` if given (it must exist), else ``<checkout>/<name>``."""
    if explicit is not None:
        folder = Path(explicit)
        if not folder.is_dir():
            raise ValueError(f"{argument or name}: {folder} is not a folder")
        return folder
    try:
        root = checkout_root()
    except CheckoutNotFound as exc:  # say which option takes the folder
        raise CheckoutNotFound(f"{exc} (--{argument or name} DIR)") from None
    folder = root / name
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
