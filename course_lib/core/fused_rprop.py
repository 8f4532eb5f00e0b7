"""A fused C kernel for NFQ's full-batch Rprop fit, built with the system's C compiler.

Why: the Q-MLP is skinny (9–20–20–1), so a fit written as torch operations runs each layer as a
separate pass over 10⁴ patterns with matrices 20 wide, at about a tenth of what the processor's
large matrix products reach (``python -m course_lib bench --only peak``). ``fused_rprop.c``
does forward pass, back-propagation and ``torch.optim.Rprop``'s step in one call, block by
block of 64 patterns in cache (the same network, epochs, patterns and optimiser), on torch's
thread count capped at this process's share of the cores
(:func:`course_lib.core.parallel.default_workers`: one in a seed sweep's task). Every thread
count gives the same bits, so the count is no part of a result.

The library is compiled once per machine into ``COURSE_LIB_CACHE`` (default
``~/.cache/course_lib``) with ``$CC`` (default ``cc``); where no compiler works,
:func:`library` returns None and :meth:`course_lib.core.q_mlp.QFunction.fit` uses torch operations.
``COURSE_LIB_FUSED=0`` turns the kernel off.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from course_lib.core import parallel

SOURCE = Path(__file__).with_name("fused_rprop.c")
# tried in order; the first that compiles is kept (-mprefer-vector-width: x86 compilers only).
# No -ffast-math: the kernel's vectors are written out, and the exponential's range reduction
# must not be reassociated.
FLAGS = (
    ["-O3", "-march=native", "-mprefer-vector-width=512"],
    ["-O3", "-march=native"],
    ["-O3"],
)
BUILD = "compile, then link without the flags; -pthread"  # part of the cache key
_F = ctypes.POINTER(ctypes.c_float)


def cache_dir() -> Path:
    default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "course_lib"
    return Path(os.environ.get("COURSE_LIB_CACHE", default))


def _cpu_key() -> str:
    """What -march=native depends on: the machine and, where readable, its CPU flags."""
    flags = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                flags = line
                break
    except OSError:
        pass
    return platform.machine() + platform.processor() + flags


def _build(compiler: str) -> Path | None:
    source = SOURCE.read_bytes()
    for flags in FLAGS:
        recipe = " ".join([BUILD, compiler, *flags, _cpu_key()])
        key = hashlib.sha256(source + recipe.encode()).hexdigest()
        target = cache_dir() / f"fused_rprop-{key[:16]}.so"
        if target.exists():
            return target
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            obj, out = Path(tmp) / "fused_rprop.o", Path(tmp) / target.name
            # compiled with the flags, linked without: a library linked with -ffast-math would
            # set flush-to-zero for the whole process (crtfastmath) and change torch's numbers,
            # so no flag reaches the link
            steps = (
                [compiler, *flags, "-pthread", "-fPIC", "-c", str(SOURCE), "-o", str(obj)],
                [compiler, "-shared", "-pthread", str(obj), "-o", str(out), "-lm"],
            )
            if all(_run(cmd) for cmd in steps):
                os.replace(out, target)  # atomic: parallel builders agree on one file
                return target
    return None


def _run(cmd: list[str]) -> bool:
    return subprocess.run(cmd, capture_output=True, check=False, timeout=120).returncode == 0


@functools.cache
def library() -> ctypes.CDLL | None:
    """The compiled kernel, or None (no compiler, a failed build, or ``COURSE_LIB_FUSED=0``)."""
    if os.environ.get("COURSE_LIB_FUSED", "1") == "0":
        return None
    compiler = shutil.which(os.environ.get("CC", "cc"))
    if compiler is None:
        return None
    try:
        path = _build(compiler)
    except (OSError, subprocess.SubprocessError):
        return None
    if path is None:
        return None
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
    return lib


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
