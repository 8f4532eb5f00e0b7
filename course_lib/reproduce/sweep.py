"""Multi-seed sweeps of the reproduce sections on Ray, and their aggregate over seeds.

``python -m course_lib reproduce TARGET --seeds 0-4`` runs one Ray task per seed. Each task runs
every section of TARGET in order at that seed, in a folder of its own (``seed-K/``: the report,
``figures.json``, ``artifacts/``, ``log.txt``), so ``lr`` at seed k trains the SRC that
lr-combined at seed k uses. The aggregate gives, for every headline figure
(:mod:`course_lib.reproduce.headlines`), the median, min, max and a 95 % percentile-bootstrap
interval of the median over the seeds, beside the paper's number, with a strip plot per section.
A seed that fails is reported with its error, never dropped.

Ray runs locally on this machine's cores unless ``address`` names a cluster; the local instance
listens on 127.0.0.1 only.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import platform
import re
import sys
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from course_lib.core import parallel, paths
from course_lib.core.progress import bar
from course_lib.reproduce.headlines import headlines

LOG = logging.getLogger(__name__)
SUMMARY = paths.DATA / "sweep_summary.json"
BOOTSTRAP_RESAMPLES = 9999


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` → [0, 1, 2, 3, 4]; ``"0,3,7"`` → [0, 3, 7]; ranges and lists combine."""
    seeds: list[int] = []
    for part in str(text).split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not m:
            raise ValueError(f"--seeds: {part.strip()!r} is not a seed (N) or a range (N-M)")
        lo, hi = int(m[1]), int(m[2] if m[2] is not None else m[1])
        if hi < lo:
            raise ValueError(f"--seeds: the range {lo}-{hi} runs backwards")
        seeds += range(lo, hi + 1)
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: a seed is listed twice in {text!r}")
    return seeds


def processor() -> str:
    """This machine's processor, whether it has AVX-512, and its core count."""
    name = platform.processor() or platform.machine()
    flags = ""
    with contextlib.suppress(OSError):
        info = Path("/proc/cpuinfo").read_text()
        name = next((ln.split(":", 1)[1].strip() for ln in info.splitlines()
                     if ln.startswith("model name")), name)  # fmt: skip
        flags = " with AVX-512" if re.search(r"\bavx512f\b", info) else ""
    return f"{name}{flags}, {os.cpu_count()} cores"


# ---------------------------------------------------------------- one seed


@dataclass
class SeedResult:
    """What one seed's task gave: its figures per section, or the error that stopped it."""

    seed: int
    folder: str
    seconds: float
    figures: dict[str, dict] | None = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def run_seed(
    target: str,
    seed: int,
    out: str | Path,
    threads: int = 1,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> SeedResult:
    """Every section of ``target`` at ``seed`` in ``out/seed-<seed>``; errors are returned."""
    import torch

    from course_lib import reproduce

    folder = Path(out) / f"seed-{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(max(1, int(threads)))  # a section may set its own count
    # A section's worker pool (core.parallel) gets this task's share of the cores, not all of them.
    os.environ.setdefault(parallel.ENV, str(max(1, int(threads))))
    t0 = time.perf_counter()
    with open(folder / "log.txt", "w") as log, contextlib.redirect_stderr(log):
        try:
            figures = reproduce.run(target, seed=seed, root=folder, options=options)
        except Exception:
            traceback.print_exc(file=log)
            error = traceback.format_exc(limit=-3).strip()
            return SeedResult(seed, str(folder), time.perf_counter() - t0, error=error)
    (folder / "figures.json").write_text(json.dumps(figures, indent=1, default=str) + "\n")
    return SeedResult(seed, str(folder), time.perf_counter() - t0, figures=figures)


# ---------------------------------------------------------------- on Ray


def _init_ray(address: str | None, cpus: int | None = None) -> bool:
    """Join ``address`` or start a local Ray on 127.0.0.1 with ``cpus`` CPUs (None: the
    machine's cores); True if this call started it."""
    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    import ray

    if ray.is_initialized():
        return False
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=cpus or os.cpu_count(), include_dashboard=False, log_to_driver=False)
    return True


def _run_seeds(
    target: str,
    seeds: Sequence[int],
    out: Path,
    address: str | None,
    options,
    progress: bool,
    ray_cpus: int | None = None,
) -> list[SeedResult]:
    """One Ray task per seed (torch threads split between them); results in seed order."""
    started = _init_ray(address, ray_cpus)
    import ray

    try:
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        threads = max(1, cpus // len(seeds)) if not address else 1
        task = ray.remote(num_cpus=threads, max_retries=0)(run_seed)
        pending = {task.remote(target, s, str(out), threads, options): s for s in seeds}
        results: dict[int, SeedResult] = {}
        t0 = time.perf_counter()
        with bar(total=len(pending), desc=f"{target} seeds", enabled=progress) as seeds_bar:
            while pending:
                (ref,), _ = ray.wait(list(pending), num_returns=1)
                seed = pending.pop(ref)
                try:
                    r = ray.get(ref)
                except ray.exceptions.RayError as exc:  # the worker itself died
                    r = SeedResult(seed, str(out / f"seed-{seed}"), time.perf_counter() - t0,
                                   error=f"{type(exc).__name__}: {exc}")  # fmt: skip
                results[seed] = r
                state = "ok" if r.ok else "FAILED: " + r.error.splitlines()[-1]
                seeds_bar.write(f"   seed {seed}: {state} ({r.seconds:.0f} s)", file=sys.stderr)
                seeds_bar.update()
    finally:
        if started:
            ray.shutdown()
    return [results[s] for s in seeds]


# ---------------------------------------------------------------- aggregate


def median_interval(values: Sequence[float], seed: int = 0) -> tuple[float, float] | None:
    """95 % percentile-bootstrap interval of the median (SciPy); None for fewer than 2 values."""
    from scipy import stats

    x = np.asarray(values, float)
    if x.size < 2:
        return None
    if np.all(x == x[0]):
        return float(x[0]), float(x[0])
    res = stats.bootstrap(
        (x,), np.median, n_resamples=BOOTSTRAP_RESAMPLES, method="percentile",
        rng=np.random.default_rng(seed),
    )  # fmt: skip
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def summarise(values: Mapping[Any, float | None]) -> dict:
    """Median, min, max and the bootstrap interval of per-seed values (None: missing)."""
    got = {s: v for s, v in values.items() if v is not None}
    x = list(got.values())
    ci = median_interval(x)
    return {
        "values": {str(s): v for s, v in values.items()},
        "n": len(x),
        "median": float(np.median(x)) if x else None,
        "min": float(min(x)) if x else None,
        "max": float(max(x)) if x else None,
        "ci95": list(ci) if ci else None,
    }


def aggregate(
    target: str,
    results: Sequence[SeedResult],
    wall_s: float | None = None,
    ray_cpus: int | None = None,
) -> dict:
    """Every headline figure of every section of ``target`` over the seeds; ``ray_cpus``: the
    local Ray's CPU count, where the sweep chose one."""
    from course_lib import reproduce

    ok = [r for r in results if r.ok]
    sections = {}
    for section in reproduce.resolve(target):
        figures = {}
        for h in headlines(section):
            per_seed = {r.seed: h.read((r.figures or {}).get(section, {})) for r in ok}
            figures[h.path] = {"label": h.label, "paper": h.paper, **summarise(per_seed)}
        sections[section] = {
            "seeds": [r.seed for r in results],
            "failed": {str(r.seed): str(r.error).splitlines()[-1] for r in results if not r.ok},
            "seconds": {str(r.seed): round(r.seconds, 1) for r in results},
            "figures": figures,
        }
    return {
        "target": target,
        "seeds": [r.seed for r in results],
        "failed": [r.seed for r in results if not r.ok],
        "wall_s": None if wall_s is None else round(wall_s, 1),
        "ray_cpus": ray_cpus,
        "processor": processor(),
        "sections": sections,
    }


def _fmt(x: float | None) -> str:
    return "–" if x is None else f"{x:.4g}"


def strip_plot(section: str, summary: dict):
    """One panel per headline figure: each seed's value, the median, its interval, the paper."""
    import matplotlib.pyplot as plt

    figs = summary["figures"]
    n = len(figs)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.4 * rows), squeeze=False)
    for ax, f in zip(axes.flat, figs.values(), strict=False):
        pts = [(int(s), v) for s, v in f["values"].items() if v is not None]
        if pts:
            seeds, vals = zip(*pts, strict=True)
            ax.plot(vals, np.zeros(len(vals)), "o", color="C0", alpha=0.7, label="one seed")
            for s, v in pts:
                ax.annotate(str(s), (v, 0), textcoords="offset points", xytext=(0, 6),
                            ha="center", fontsize=7)  # fmt: skip
        if f["ci95"]:
            ax.axvspan(*f["ci95"], color="C0", alpha=0.15, label="95 % interval of the median")
        if f["median"] is not None:
            ax.axvline(f["median"], color="C0", label="median")
        if f["paper"] is not None:
            ax.axvline(f["paper"], color="k", ls="--", label="paper")
        ax.set_yticks([])
        ax.set_title(f["label"], fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=6, loc="lower left")
    fig.suptitle(f"{section}: headline figures over seeds {summary['seeds']}", fontsize=9)
    fig.tight_layout()
    return fig


def write_report(aggregate_: dict, out: str | Path) -> Path:
    """``out/index.md`` with a table and a strip plot per section; ``out/summary.json``."""
    from course_lib.reproduce.report import Report

    out = Path(out)
    report = Report(f"sweep_{aggregate_['target']}", f"Sweep: {aggregate_['target']}", out)
    report.text(
        f"Seeds {aggregate_['seeds']} on {aggregate_['processor']}; wall time "
        f"{aggregate_['wall_s']} s. Each seed's report and figures are in `seed-K/`. "
        "Interval: 95 % percentile bootstrap of the median over the seeds."
    )
    for section, s in aggregate_["sections"].items():
        if s["failed"]:
            report.text(
                f"**{section}: {len(s['failed'])} of {len(s['seeds'])} seeds failed** — "
                + "; ".join(f"seed {k}: {v}" for k, v in s["failed"].items())
            )
        rows = [
            [
                f["label"], _fmt(f["paper"]), _fmt(f["median"]),
                f"{_fmt(f['min'])} – {_fmt(f['max'])}",
                "–" if not f["ci95"] else f"{_fmt(f['ci95'][0])} – {_fmt(f['ci95'][1])}",
                ", ".join(f"{k}: {_fmt(v)}" for k, v in f["values"].items()),
            ]
            for f in s["figures"].values()
        ]  # fmt: skip
        report.table(
            ["figure", "paper", "median", "min – max", "95 % interval", "per seed"],
            rows,
            caption=f"{section} over {len(s['seeds']) - len(s['failed'])} seeds",
        )
        if any(f["n"] for f in s["figures"].values()):
            report.figure(strip_plot(section, s), section, f"{section}: every seed's figures")
    (out / "summary.json").write_text(json.dumps(aggregate_, indent=1) + "\n")
    return report.write()


def sweep(
    target: str,
    seeds: Sequence[int],
    out: str | Path,
    address: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    progress: bool = True,
    ray_cpus: int | None = None,
) -> dict:
    """Run a sweep (one Ray task per seed, in ``out/seed-K``), aggregate and report it; returns
    the aggregate. ``address``: a Ray cluster (default: a local Ray on 127.0.0.1);
    ``options[section]``: keyword arguments of that section's ``run``; ``ray_cpus``: the local
    Ray's CPU count (default: the machine's cores), i.e. how many seeds run at once. More than
    the cores runs more seeds at once, each on a share of them: 5 seeds on 2 cores then end
    together instead of the fifth running alone after the first four."""
    from course_lib import reproduce

    reproduce.resolve(target)
    if not seeds:
        raise ValueError("seeds: at least one seed is needed")
    if ray_cpus is not None:
        if not isinstance(ray_cpus, int) or isinstance(ray_cpus, bool) or ray_cpus < 1:
            raise ValueError(f"ray_cpus must be a whole number ≥ 1, got {ray_cpus!r}")
        if address:
            raise ValueError("ray_cpus is for a local Ray: a cluster (address) has its own CPUs")
    t0 = time.perf_counter()
    results = _run_seeds(target, seeds, Path(out).resolve(), address, options, progress, ray_cpus)
    agg = aggregate(target, results, time.perf_counter() - t0, ray_cpus)
    path = write_report(agg, out)
    if progress:
        LOG.info(f"   wrote {path}")
    return agg


# ---------------------------------------------------------------- the committed summary


def update_summary(aggregate_: dict, path: Path = SUMMARY) -> Path:
    """Merge a sweep's sections into the committed summary (other sections are kept)."""
    old = json.loads(path.read_text()) if path.exists() else {}
    for section, s in aggregate_["sections"].items():
        old[section] = {
            **s,
            "processor": aggregate_["processor"],
            "wall_s": aggregate_["wall_s"],
            "command": f"python -m course_lib reproduce {aggregate_['target']} --seeds "
            + ",".join(map(str, aggregate_["seeds"]))
            + (f" --ray-cpus {aggregate_['ray_cpus']}" if aggregate_.get("ray_cpus") else ""),
        }
    path.write_text(json.dumps(dict(sorted(old.items())), indent=1) + "\n")
    return path


def load_summary(path: Path = SUMMARY) -> dict:
    """The committed sweep summary: {section: {seeds, failed, figures, processor, ...}}."""
    if not Path(path).exists():
        raise FileNotFoundError(
            f"{path} not found: run `python -m course_lib reproduce SECTION --seeds 0-4 "
            "--update-artifacts`"
        )
    return json.loads(Path(path).read_text())


def quote(section: str, figure: str, digits: int = 3, summary: dict | None = None) -> str:
    """A headline figure as the chapters print it: ``0.99 (median of 5 seeds, 0.96–1.00)``."""
    s = (summary or load_summary())[section]
    if figure not in s["figures"]:
        raise ValueError(f"figure: {figure!r} is not a headline of {section}: {list(s['figures'])}")
    f = s["figures"][figure]
    if f["median"] is None:
        return "– (no seed gave it)"
    g = f"{{:.{digits}g}}"
    failed = f", {len(s['failed'])} failed" if s["failed"] else ""
    return (
        f"{g.format(f['median'])} (median of {f['n']} seeds{failed}, "
        f"{g.format(f['min'])}–{g.format(f['max'])})"
    )
