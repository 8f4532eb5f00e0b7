"""``python -m course_lib bench``: the performance figures of the cells and the learners.

Each entry is ``"module:function"``; the function takes no arguments and returns a dict of
figures (milliseconds, seconds, ratios). All entries run in one process, one after another, so
ratios between figures of the same run hold on a noisy machine.
"""

from __future__ import annotations

import ctypes
import importlib
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np
import torch

from course_lib.core.threads import set_count as set_torch_threads
from course_lib.core.timing import timeit

BENCHES: list[str] = [
    "course_lib.wh.cell_bench:bench",
    "course_lib.lr.cell_bench:bench",
    "course_lib.core.nfq:bench",
    "course_lib.course.bench:nfq_fit_peak",
]


def run(only: str | None = None) -> dict[str, float]:
    """Every benchmark whose entry contains ``only`` (all by default); ValueError if none does."""
    chosen = [entry for entry in BENCHES if not only or only in entry]
    if not chosen:
        raise ValueError(f"--only {only!r} matches no benchmark; the entries are {list(BENCHES)}")
    figures: dict[str, float] = {}
    for entry in chosen:
        module, func = entry.split(":")
        print(f"bench {entry} ...", file=sys.stderr)
        figures.update(getattr(importlib.import_module(module), func)())
    return figures


def mlp_epoch_flops(sizes: Sequence[int], patterns: int) -> int:
    """Multiply-add FLOPs (2 per multiply-add) of one full-batch epoch of a dense MLP.

    Forward ``W_l a_l`` and backward ``δ_l a_lᵀ`` cost 2·in·out per pattern and layer; the
    back-propagated ``W_lᵀ δ_l`` is needed below the first layer only. Biases, activations and
    the optimiser step are not counted.
    """
    pairs = [a * b for a, b in zip(sizes[:-1], sizes[1:], strict=False)]
    return 2 * patterns * (2 * sum(pairs) + sum(pairs[1:]))


def sgemm_gflops(
    n: int = 2048, repeat: int = 5, clock: Callable[[], float] = time.perf_counter
) -> float:
    """torch's float32 ``n × n`` matrix product at the current thread count (GFLOP/s, median
    of ``repeat``): the machine's practical arithmetic limit for the fit."""
    a, b, c = torch.randn(n, n), torch.randn(n, n), torch.empty(n, n)
    seconds = timeit(lambda: torch.mm(a, b, out=c), repeat, clock=clock) / 1e3
    return 2 * n**3 / seconds / 1e9


def nfq_fit_peak(patterns: int = 14_000, repeat: int = 3) -> dict[str, float]:
    """One NFQ fit (``QFunction.fit``: the 9–20–20–1 net, 300 Rprop epochs on ``patterns``
    patterns) against a large matrix product, at 1 and 2 threads (the fit's and torch's), by
    each build of the fused kernel that this processor runs; fits and products alternate so
    that their ratio holds on a busy machine. At 1 thread both count the thread's CPU time
    (``time.thread_time``), so other processes on a shared machine do not count; at 2 threads,
    wall time.

    ``nfq_fit_fraction_of_peak`` = the fit's GFLOP/s over ``sgemm_gflops`` at the same threads;
    ``nfq_fit_ms_14k``, ``nfq_fit_gflops`` and it time what fits use (``fused_rprop.describe``,
    printed); the same figures ending ``_x86-64-v3`` time the AVX2 build
    (``fused_rprop.TARGETS``), where it builds and this processor runs it.
    ``nfq_fit_fused`` says whether fits use the fused kernel;
    ``nfq_fit_ms_14k_torch`` times the same fit as torch operations, in the same run.
    """
    from course_lib.core import fused_rprop, q_mlp
    from course_lib.core.nets import RpropConfig

    rng = np.random.default_rng(0)
    low, high = np.array([-1, -1, -1, 0.05, -0.1, -0.1]), np.array([1, 1, 1, 0.25, 0.1, 0.1])
    q = q_mlp.QFunction(q_mlp.directions_3d(), low, high)
    x = q.inputs(rng.uniform(low, high, (patterns, 6)), rng.integers(27, size=patterns))
    y = torch.as_tensor(rng.uniform(0, 1, patterns), dtype=torch.float32)
    initial = {k: v.clone() for k, v in q.model.state_dict().items()}
    config = RpropConfig(epochs=300)
    sizes = [x.shape[1], *q.hidden, 1]
    start = torch.nn.utils.parameters_to_vector(q.model.parameters()).detach().numpy().copy()

    def fit() -> None:
        q.model.load_state_dict(initial)
        q.fit(x, y, config, threads=torch.get_num_threads())

    def fit_by(lib: ctypes.CDLL) -> Callable[[], None]:
        def run() -> None:  # QFunction.fit's call of the kernel, on another build
            fused_rprop.fit(
                lib, sizes, start.copy(), x.numpy(), y.numpy(), config.epochs, True,
                config.lr, config.etas, config.step_sizes, threads=torch.get_num_threads(),
            )  # fmt: skip

        return run

    def fit_torch() -> None:
        q.model.load_state_dict(initial)
        q._fit_torch(x, y, config)

    print(f"  nfq fit (fits use): {fused_rprop.describe()}", file=sys.stderr)
    builds: dict[str, Callable[[], None]] = {"": fit}
    for target in fused_rprop.TARGETS:
        if target == fused_rprop.DEFAULT or not fused_rprop.runs_here(target):
            continue
        try:
            lib = fused_rprop.load(fused_rprop.build(target))
        except (fused_rprop.BuildError, OSError) as exc:
            print(f"  nfq fit ({target}): not timed, {exc}", file=sys.stderr)
            continue
        print("  nfq fit ({}): fused ({compiler}; {flags}; {target})".format(
            target, **fused_rprop.info(lib)), file=sys.stderr)  # fmt: skip
        builds[f"_{target}"] = fit_by(lib)
    flops = config.epochs * mlp_epoch_flops(sizes, patterns)
    before = torch.get_num_threads()
    figures: dict[str, float] = {}
    try:
        for threads, suffix in ((1, ""), (2, "_2t")):
            set_torch_threads(threads)
            clock = time.thread_time if threads == 1 else time.perf_counter
            fit_ms: dict[str, list[float]] = {name: [] for name in builds}
            torch_ms: list[float] = []
            peak: list[float] = []
            for i in range(repeat):
                for name, run in builds.items():
                    fit_ms[name].append(timeit(run, 1, warmup=0 if i else 1, clock=clock))
                peak.append(sgemm_gflops(clock=clock))
                if threads == 1:
                    torch_ms.append(timeit(fit_torch, 1, warmup=0, clock=clock))
            gemm = float(np.median(peak))
            if torch_ms:
                figures["nfq_fit_ms_14k_torch"] = float(np.median(torch_ms))
            for name, times in fit_ms.items():
                ms = float(np.median(times))
                figures[f"nfq_fit_ms_14k{name}{suffix}"] = ms
                figures[f"nfq_fit_gflops{name}{suffix}"] = flops / (ms / 1e3) / 1e9
                figures[f"nfq_fit_fraction_of_peak{name}{suffix}"] = flops / (ms / 1e3) / 1e9 / gemm
            figures[f"sgemm_gflops{suffix}"] = gemm
    finally:
        set_torch_threads(before)
    figures["nfq_fit_fused"] = float(fused_rprop.library() is not None)
    return figures
