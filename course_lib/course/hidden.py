"""Hidden tests: grade one exercise's answer in a fresh process, on cases drawn at grade time,
with the library's implementation of that exercise swapped for one that raises.

A grade cell's hidden region (:func:`cell_code`, removed from the student notebook) serialises
the student's answer with cloudpickle and runs ``python -I -m course_lib.course.hidden KEY`` on
it. That process imports the checks afresh from disk, so nothing an answer cell did to
course_lib's modules in the notebook (rebinding a check, a reference or a grading function)
reaches the verdict; the hidden region itself uses only the standard library and cloudpickle.
There the exercise's check runs with :func:`course_lib.course.grading.case_rng` seeded from
the operating system (cases the student never saw), and while the answer runs, the exercise's
reference and its ``forbid`` list raise :class:`ForbiddenCall`: an answer that merely calls
the library (or SciPy's one-liner where the exercise is the derivation) fails. The process
prints one line, ``NONCE STATUS: where``, which the hidden region asserts on.

:func:`grade` is the same verdict in the calling process (the test suite's shortcut answers).
"""

from __future__ import annotations

import functools
import importlib
import inspect
import json
import secrets
import sys
import types
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from course_lib.course import grading

TIMEOUT = 600  # s for one hidden test's process (nbgrader's cell timeout bounds it too)


class ForbiddenCall(Exception):
    """The answer called a callable that its exercise asks the student to write."""


def forbidden(ex: grading.Exercise) -> tuple[str, ...]:
    """Dotted paths an answer to ``ex`` must not call: its ``forbid`` list and, when it has a
    importable name, the reference itself."""
    paths = list(ex.forbid)
    ref = ex.reference()
    module, name = getattr(ref, "__module__", None), getattr(ref, "__qualname__", "")
    if module and name and "<" not in name:
        try:
            if _resolve(f"{module}.{name}")[2] is ref:
                paths.append(f"{module}.{name}")
        except (ImportError, AttributeError):
            pass
    return tuple(dict.fromkeys(paths))


def _resolve(path: str) -> tuple[Any, str, Any]:
    """(owner, attribute, object) of a dotted path: the longest importable module prefix, then
    attributes (a class's method: owner is the class)."""
    parts = path.split(".")
    for i in range(len(parts) - 1, 0, -1):
        try:
            owner: Any = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:-1]:
            owner = getattr(owner, attr)
        return owner, parts[-1], getattr(owner, parts[-1])
    raise ImportError(f"forbid: no module in {path!r}")


def _raising(path: str, original: Callable) -> Callable:
    def guard(*args: Any, **kwargs: Any) -> Any:
        if grading.in_student_code():
            raise ForbiddenCall(f"this exercise asks you to write it yourself, not to call {path}")
        return original(*args, **kwargs)

    guard.__name__ = getattr(original, "__name__", "guard")
    return guard


_GUARD = "__course_lib_hidden_guard__"  # the name the swapped code calls in a module's globals
_GUARDS: dict[int, Callable] = {}


def _dispatch(ident: int, args: tuple, kwargs: dict) -> Any:
    return _GUARDS[ident](*args, **kwargs)


def _swap_code(func: types.FunctionType, path: str) -> Callable[[], None]:
    """Make ``func`` itself raise (its code replaced), so that every reference to it does, in a
    dict or a dataclass as well as under another name; returns the undo."""
    original = types.FunctionType(
        func.__code__, func.__globals__, func.__name__, func.__defaults__, func.__closure__
    )
    original.__kwdefaults__ = func.__kwdefaults__
    ident = id(func)
    _GUARDS[ident] = _raising(path, original)
    scope: dict[str, Any] = {}
    exec(f"def guard(*args, **kwargs):\n    return {_GUARD}({ident}, args, kwargs)", scope)
    code, had = func.__code__, _GUARD in func.__globals__
    func.__globals__[_GUARD] = _dispatch
    func.__code__ = scope["guard"].__code__

    def undo() -> None:
        func.__code__ = code
        _GUARDS.pop(ident, None)
        if not had:
            func.__globals__.pop(_GUARD, None)

    return undo


@contextmanager
def swapped(paths: tuple[str, ...]) -> Iterator[None]:
    """Make each callable in ``paths`` raise while the student's answer runs. A Python function
    has its code replaced (every alias of it raises); anything else (a compiled method) is
    replaced on its owner and under every alias in loaded course_lib and SciPy modules."""
    undo: list[Callable[[], None]] = []
    try:
        for path in paths:
            owner, attr, obj = _resolve(path)
            raw = inspect.getattr_static(owner, attr)
            func = raw.__func__ if isinstance(raw, (classmethod, staticmethod)) else raw
            if isinstance(func, types.FunctionType) and not func.__closure__:
                undo.append(_swap_code(func, path))
                continue
            if isinstance(raw, (classmethod, staticmethod)):
                new: Any = type(raw)(_raising(path, raw.__func__))
            else:
                new = _raising(path, obj)
            undo.append(functools.partial(setattr, owner, attr, raw))
            setattr(owner, attr, new)
            for name, module in list(sys.modules.items()):
                if module is None or not name.startswith(("course_lib", "scipy")):
                    continue
                for alias, value in list(vars(module).items()):
                    if value is obj and module is not owner:
                        undo.append(functools.partial(setattr, module, alias, value))
                        setattr(module, alias, new)
        yield
    finally:
        for step in reversed(undo):
            step()


def grade(key: str, answer: Any, seed: int | None = None, swap: bool = True) -> grading.CheckResult:
    """The hidden test's verdict on ``answer`` to exercise ``key`` in this process: the check on
    cases drawn from ``seed`` (default: from the operating system), with the forbidden
    callables raising while the answer runs (unless ``swap`` is False)."""
    ex = exercise(key)
    with swapped(forbidden(ex) if swap else ()):
        return _run(ex, answer, seed)


def exercise(key: str) -> grading.Exercise:
    """The registered exercise ``key`` ("01.check_matrix_to_rpy"), importing only its chapter."""
    try:
        importlib.import_module(f"course_lib.course.checks.ch{key.split('.')[0]}")
    except ImportError:
        pass
    if key not in grading.EXERCISES:
        raise ValueError(f"key: no exercise {key!r} is registered")
    return grading.EXERCISES[key]


def _run(ex: grading.Exercise, answer: Any, seed: int | None) -> grading.CheckResult:
    previous = grading._hidden_seed
    grading._hidden_seed = secrets.randbits(63) if seed is None else seed
    try:
        return ex.check(answer, quiet=True)
    finally:
        grading._hidden_seed = previous


def verdict_line(result: grading.CheckResult) -> str:
    """``STATUS: where`` of a hidden verdict: the first failing case's label and how it failed."""
    where = grading.verdicts({result.name: result})[result.name]["failing_case"]
    return f"{result.status}: {where}" if where else result.status


def cell_code(key: str, answer: str) -> str:
    """The hidden region of exercise ``key``'s grade cell, grading the notebook's ``answer``
    (an expression, e.g. the student's function's name) in a fresh process."""
    return (
        "import secrets\nimport subprocess\nimport sys\n\nimport cloudpickle\n\n"
        "_nonce = secrets.token_hex(16)\n"
        "_run = subprocess.run(\n"
        f'    [sys.executable, "-I", "-m", "course_lib.course.hidden", "{key}"],\n'
        f'    input=_nonce.encode() + b"\\n" + cloudpickle.dumps({answer}),\n'
        "    capture_output=True,\n"
        f"    timeout={TIMEOUT},\n"
        ")\n"
        "_out = _run.stdout.decode()\n"
        'assert _nonce + " passed" in _out, '
        '_out.replace(_nonce, "").strip()[-1500:] or "no verdict"'
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m course_lib.course.hidden KEY`` with NONCE and the pickled answer on stdin."""
    import cloudpickle

    (key,) = sys.argv[1:] if argv is None else argv
    nonce, _, payload = sys.stdin.buffer.read().partition(b"\n")
    ex = exercise(key)
    with swapped(forbidden(ex)):  # before unpickling: names bound at import too
        try:
            answer = cloudpickle.loads(payload)
        except Exception as exc:
            line = f"failed: the answer could not be loaded ({type(exc).__name__}: {exc})"
        else:
            line = verdict_line(_run(ex, answer, None))
    print(f"{nonce.decode()} {json.dumps(line, ensure_ascii=False)[1:-1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
