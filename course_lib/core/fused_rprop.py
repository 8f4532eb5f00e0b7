"""A fused C kernel for NFQ's full-batch Rprop fit, built with the system's C compiler.

Why: the Q-MLP is skinny (9–20–20–1), so a fit written as torch operations runs each layer as a
separate pass over 10⁴ patterns with matrices 20 wide, at about a tenth of what the processor's
large matrix products reach (``python -m course_lib bench --only peak``). ``fused_rprop.c``
does forward pass, back-propagation and ``torch.optim.Rprop``'s step in one call, block by
block of 64 patterns in cache (the same network, epochs, patterns and optimiser), on torch's
thread count capped at this process's share of the cores
(:func:`course_lib.core.parallel.default_workers`: one in a seed sweep's task). Every thread
count gives the same bits, so the count is no part of a result.

Building: :func:`build` compiles the kernel with ``$CC`` (default ``cc``) into
``COURSE_LIB_CACHE`` (default ``~/.cache/course_lib``), once per machine and target, with a
message on stderr; ``make``'s install step runs it through ``python -m course_lib
build-kernel``. Concurrent builds take turns on a file lock and publish by atomic rename;
a build removes the cache's builds of other versions of the source; a cache folder that cannot
be written gets a build in a temporary folder for the process, with a warning.

Fitting: :func:`library` loads the built kernel for this machine (the ``native`` target). A fit
that finds none logs a one-line warning and builds it, with the build's message, so that a fit's
bits do not depend on whether the install step ran; where no build works (no compiler, a failed
compile) it logs why and :meth:`course_lib.core.q_mlp.QFunction.fit` uses torch operations.
``COURSE_LIB_FUSED=0`` turns the kernel off. :func:`describe` says which backend fits use and
how it was built; every artifact's provenance records it
(:func:`course_lib.core.artifacts.versions`).

What is exact: one build gives the same bits at every thread count and on every processor that
runs it (no runtime dispatch, no libm in the fit). GCC's AVX2 (``x86-64-v3``) and AVX-512
(``native`` on an AVX-512 processor) builds give the same bits as each other, since every sum
adds the same terms in the same order at either width (``tests/test_fused_build.py``); a build
without fused multiply-add (``-O3`` on plain x86-64) or by another compiler may round
differently.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from course_lib.core import parallel
from course_lib.core.progress import LOG

try:
    import fcntl
except ImportError:  # Windows: atomic renames only
    fcntl = None  # type: ignore[assignment]

SOURCE = Path(__file__).with_name("fused_rprop.c")
# The builds, by target: flags tried in order, the first that compiles is kept. No -ffast-math:
# the kernel's vectors are written out, and the exponential's range reduction must not be
# reassociated. "native" is what fits use; "x86-64-v3" is the AVX2 floor of current x86-64
# processors (timed by bench where this processor runs it).
TARGETS: dict[str, tuple[tuple[str, ...], ...]] = {
    "native": (
        ("-O3", "-march=native", "-mprefer-vector-width=512"),
        ("-O3", "-march=native"),
        ("-O3",),
    ),
    "x86-64-v3": (("-O3", "-march=x86-64-v3"),),
}
DEFAULT = "native"
# the processor flags (Linux /proc/cpuinfo) a target needs to run; native runs where it is built
NEEDS = {"x86-64-v3": ("avx", "avx2", "fma", "bmi1", "bmi2", "f16c", "movbe", "abm")}
BUILD = "compile, then link without the flags; -pthread"  # part of the cache key
_F = ctypes.POINTER(ctypes.c_float)
_why_torch = ""  # why library() returned None, for describe()


class BuildError(RuntimeError):
    """The kernel could not be built (the message says why)."""


def cache_dir() -> Path:
    default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "course_lib"
    return Path(os.environ.get("COURSE_LIB_CACHE", default))


def _cpu_flags() -> str:
    """The processor's flags line of /proc/cpuinfo ('' where there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                return line
    except OSError:
        pass
    return ""


def runs_here(target: str) -> bool:
    """Whether this processor runs ``target``'s build (native: always; others: by their flags)."""
    if target not in TARGETS:
        raise ValueError(f"target must be one of {sorted(TARGETS)}, got {target!r}")
    needs = NEEDS.get(target)
    if needs is None:
        return True
    have = set(_cpu_flags().split(":", 1)[-1].split())
    return platform.machine() in ("x86_64", "AMD64") and all(flag in have for flag in needs)


def _compiler() -> tuple[str, str | None]:
    """``$CC`` (default ``cc``) as named, and its path (None where it is not found)."""
    name = os.environ.get("CC", "cc")
    return name, shutil.which(name)


def _source_key() -> str:
    return hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:12]


def _candidates(target: str, folder: Path) -> list[tuple[tuple[str, ...], Path]]:
    """(flags, library path) of each of ``target``'s recipes, in the order they are tried."""
    if target not in TARGETS:
        raise ValueError(f"target must be one of {sorted(TARGETS)}, got {target!r}")
    name, path = _compiler()
    # what -march=native depends on: the machine and its processor flags
    machine = platform.machine() + platform.processor()
    if target == DEFAULT:
        machine += _cpu_flags()
    out = []
    for flags in TARGETS[target]:
        recipe = " ".join([BUILD, path or name, *flags, machine])
        key = hashlib.sha256(recipe.encode()).hexdigest()[:12]
        out.append((flags, folder / f"fused_rprop-{_source_key()}-{key}.so"))
    return out


def find(target: str = DEFAULT) -> Path | None:
    """The cached build of ``target`` for this source, compiler and machine, or None."""
    for _, path in _candidates(target, cache_dir()):
        if path.is_file():
            return path
    return None


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """Holds ``folder``'s build lock (one builder at a time; others wait for it)."""
    if fcntl is None:
        yield
        return
    with open(folder / "fused_rprop.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def remove_stale(folder: Path | None = None) -> list[Path]:
    """Removes the builds in ``folder`` (default :func:`cache_dir`) made from another version
    of the source; returns them. Builds of other targets or machines of this source stay."""
    folder = cache_dir() if folder is None else folder
    keep = f"fused_rprop-{_source_key()}-"
    stale = [p for p in folder.glob("fused_rprop-*.so") if not p.name.startswith(keep)]
    for path in stale:
        with contextlib.suppress(OSError):
            path.unlink()
    return stale


def build(target: str = DEFAULT, say: Callable[[str], None] = _say) -> Path:
    """Compiles ``target``'s build into :func:`cache_dir` unless it is there, saying what it does;
    returns the library's path. A cache that cannot be written gets a build in a temporary folder
    (a warning says so). BuildError names the reason where no recipe compiles."""
    name, compiler = _compiler()
    if compiler is None:
        raise BuildError(f"no C compiler: CC={name} is not found")
    folder = cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with _locked(folder):
            found = find(target)
            if found is not None:
                return found  # built meanwhile by another process
            path = _compile(target, compiler, folder, say)
            removed = remove_stale(folder)
            if removed:
                say(f"  removed {len(removed)} stale build(s) of an older kernel from {folder}")
            return path
    except OSError as exc:
        problem = exc
    private = Path(tempfile.mkdtemp(prefix="course_lib-kernel-"))
    LOG.warning(
        "the kernel cache %s cannot be written (%s): building in %s for this process only"
        " (set COURSE_LIB_CACHE to a writable folder to build once)",
        folder,
        problem,
        private,
    )
    return _compile(target, compiler, private, say)


def _compile(target: str, compiler: str, folder: Path, say: Callable[[str], None]) -> Path:
    errors = []
    for flags, target_path in _candidates(target, folder):
        say(f"building the fused NFQ kernel ({target}): {compiler} {' '.join(flags)} ...")
        start = time.perf_counter()
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            obj, out = Path(tmp) / "fused_rprop.o", Path(tmp) / target_path.name
            # compiled with the flags, linked without: a library linked with -ffast-math would
            # set flush-to-zero for the whole process (crtfastmath) and change torch's numbers,
            # so no flag reaches the link
            record = '-DNFQ_FLAGS="' + " ".join(flags) + '"'  # the library reports them
            steps = (
                [compiler, *flags, record, "-pthread", "-fPIC", "-c", str(SOURCE), "-o", str(obj)],
                [compiler, "-shared", "-pthread", str(obj), "-o", str(out), "-lm"],
            )
            failed = next((e for e in map(_run, steps) if e is not None), None)
            if failed is None:
                os.replace(out, target_path)  # atomic: a reader sees all of it or nothing
                say(f"  built {target_path} in {time.perf_counter() - start:.1f} s")
                return target_path
        errors.append(f"{' '.join(flags)}: {failed}")
        say(f"  failed ({failed})")
    raise BuildError(f"{compiler} could not compile {SOURCE.name}: " + "; ".join(errors))


def _run(cmd: list[str]) -> str | None:
    """None where ``cmd`` succeeds, else its last line of error output."""
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=120)
    except (OSError, subprocess.SubprocessError) as exc:
        return str(exc)
    if done.returncode == 0:
        return None
    lines = (done.stderr or done.stdout).strip().splitlines()
    return lines[-1] if lines else f"exit status {done.returncode}"


def load(path: Path) -> ctypes.CDLL:
    """The kernel library at ``path``, its functions typed."""
    lib = ctypes.CDLL(str(path))
    lib.nfq_fit.argtypes = [
        ctypes.c_int,
        ctypes.POINTER(ctypes.c_int),
        _F,
        _F,
        _F,
        ctypes.c_long,
        ctypes.c_int,
        ctypes.c_int,
        *[ctypes.c_float] * 5,
        _F,
        ctypes.c_int,
    ]
    lib.nfq_fit.restype = ctypes.c_int
    for name in ("nfq_target", "nfq_compiler", "nfq_flags"):
        getattr(lib, name).restype = ctypes.c_char_p
    return lib


@functools.cache
def library() -> ctypes.CDLL | None:
    """The kernel fits use (this machine's build; built with a warning if missing), or None:
    ``COURSE_LIB_FUSED=0``, or no build works (a warning says why)."""
    global _why_torch
    if os.environ.get("COURSE_LIB_FUSED", "1") == "0":
        _why_torch = "COURSE_LIB_FUSED=0"
        return None
    path = find()
    if path is None:
        LOG.warning(
            "no fused NFQ kernel is built in %s: building it now, once"
            " (`python -m course_lib build-kernel` builds it ahead)",
            cache_dir(),
        )
        try:
            path = build()
        except BuildError as exc:
            _why_torch = str(exc)
            LOG.warning("NFQ fits use torch operations (slower), %s", exc)
            return None
    try:
        lib = load(path)
    except OSError as exc:
        _why_torch = f"{path} does not load: {exc}"
        LOG.warning("NFQ fits use torch operations (slower): %s", _why_torch)
        return None
    if not path.is_relative_to(cache_dir()):  # a build of this process only
        shutil.rmtree(path.parent, ignore_errors=True)
    return lib


def info(lib: ctypes.CDLL) -> dict[str, str]:
    """How ``lib`` was built: compiler, flags, and its target's vectors and register blocks."""
    return {
        "compiler": lib.nfq_compiler().decode(),
        "flags": lib.nfq_flags().decode(),
        "target": f"{platform.machine()} {lib.nfq_target().decode()}",
    }


def describe() -> str:
    """The backend of this process's NFQ fits in one line: ``fused (compiler; flags; target)`` or
    ``torch (why)``; artifacts record it."""
    lib = library()
    if lib is None:
        return f"torch ({_why_torch})"
    return "fused ({compiler}; {flags}; {target})".format(**info(lib))


def default_threads() -> int:
    """torch's intra-op thread count, at most :func:`~course_lib.core.parallel.default_workers`
    (a sweep's task sets the latter to its share of the cores)."""
    import torch

    return max(1, min(torch.get_num_threads(), parallel.default_workers()))


def fit(
    lib: ctypes.CDLL,
    sizes: Sequence[int],
    params: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    epochs: int,
    sigmoid_output: bool,
    lr: float,
    etas: tuple[float, float],
    step_sizes: tuple[float, float],
    threads: int | None = None,
) -> np.ndarray:
    """Rprop on the mean squared error of the MLP ``sizes`` (sigmoid hidden units, a sigmoid
    or linear output) from ``params`` (float32, torch's order: per layer weight then bias),
    updated in place; ``x`` is (patterns × sizes[0]), ``y`` (patterns,), on ``threads`` threads
    (None: :func:`default_threads`). Returns the loss before each epoch (float32)."""
    threads = default_threads() if threads is None else threads
    if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
        raise ValueError(f"threads must be a whole number ≥ 1, got {threads!r}")
    if params.dtype != np.float32 or not params.flags.c_contiguous:
        raise ValueError("params must be a contiguous float32 vector (it is updated in place)")
    count = sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:], strict=False))
    if params.shape != (count,):
        raise ValueError(f"params must hold the {count} weights and biases of sizes {sizes}")
    xt = np.ascontiguousarray(np.asarray(x, np.float32).T)
    yy = np.ascontiguousarray(np.asarray(y, np.float32).reshape(-1))
    if xt.shape != (sizes[0], len(yy)):
        raise ValueError(f"x must be (patterns, {sizes[0]}) with one row per target")
    dims = (ctypes.c_int * len(sizes))(*sizes)
    history = np.empty(epochs, np.float32)
    status = lib.nfq_fit(
        len(sizes) - 1,
        dims,
        params.ctypes.data_as(_F),
        xt.ctypes.data_as(_F),
        yy.ctypes.data_as(_F),
        len(yy),
        epochs,
        int(sigmoid_output),
        lr,
        *etas,
        *step_sizes,
        history.ctypes.data_as(_F),
        threads,
    )
    if status:
        raise RuntimeError(f"fused_rprop.nfq_fit failed (status {status}: 1 bad sizes, 2 memory)")
    return history
