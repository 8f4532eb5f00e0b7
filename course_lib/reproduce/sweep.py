"""The reproduce sections as Ray tasks: a run of several sections in parallel, multi-seed
sweeps, and their aggregate over seeds.

Every section at every seed is one Ray task (:func:`run_sections`), in a folder per seed
(``seed-K/``: the reports, ``figures.json``, ``artifacts/``, ``log-SECTION.txt``). A section that
reads another's artifacts (:data:`course_lib.reproduce.NEEDS`) waits for it at its seed, so
``lr-combined`` at seed k hands over to the SRC that ``lr-src`` trained at seed k; the others run
side by side, the longest first. ``reproduce all`` without ``--seeds`` runs the same way at one
seed. The aggregate gives, for every headline figure (:mod:`course_lib.reproduce.headlines`), the
median, min, max and a 95 % percentile-bootstrap interval of the median over the seeds, beside
the paper's number, with a strip plot per section. A section that fails is reported with its
error, never dropped.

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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from course_lib.core import arithmetic, parallel
from course_lib.core.headlines import headlines
from course_lib.core.progress import bar
from course_lib.core.summary import SUMMARY, load_summary, summarise
from course_lib.core.threads import set_count as set_torch_threads

LOG = logging.getLogger(__name__)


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


# ---------------------------------------------------------------- one section at one seed


@dataclass
class SectionResult:
    """What one section gave at one draw (a seed under an arithmetic): its figures, or the error
    that stopped it; ``probe``: the arithmetic its task computed with (``arithmetic.active``)."""

    section: str
    seed: int
    folder: str
    seconds: float
    figures: dict | None = None
    error: str | None = None
    arithmetic: str = arithmetic.DEFAULT
    probe: dict | None = None

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def draw(self) -> int | str:
        """The draw's key: the seed at the default arithmetic, else ``"SEED@ARITHMETIC"``."""
        if self.arithmetic == arithmetic.DEFAULT:
            return self.seed
        return arithmetic.draw_key(self.seed, self.arithmetic)


@contextlib.contextmanager
def _workers(threads: int):
    """A section's worker pools (core.parallel) get ``threads`` processes unless the user chose."""
    old = os.environ.get(parallel.ENV)
    os.environ.setdefault(parallel.ENV, str(threads))
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(parallel.ENV, None)


def run_section(
    section: str,
    seed: int,
    folder: str | Path,
    threads: int = 1,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    update_artifacts: bool = False,
    *needed: SectionResult,
    arithmetic_name: str = arithmetic.DEFAULT,
) -> SectionResult:
    """``section`` at ``seed`` in ``folder`` (its report, ``artifacts/``, ``log-SECTION.txt``) on
    ``threads`` torch threads and worker processes; errors are returned. ``needed``: the results
    of the sections whose artifacts it reads (:data:`course_lib.reproduce.NEEDS`); it is not run
    if one of them failed, since it would read the committed artifacts instead.
    ``arithmetic_name``: the draw's arithmetic, set in this task's environment by Ray."""

    from course_lib import reproduce

    draw: dict[str, Any] = {"arithmetic": arithmetic_name, "probe": arithmetic.active()}

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    failed = [n.section for n in needed if not n.ok]
    if failed:
        error = f"not run: {', '.join(failed)} failed at seed {seed}"
        return SectionResult(section, seed, str(folder), 0.0, error=error, **draw)
    set_torch_threads(threads)  # a section may set its own count; the next starts afresh
    t0 = time.perf_counter()
    log_path = folder / f"log-{section}.txt"
    with open(log_path, "w") as log, contextlib.redirect_stderr(log), _workers(threads):
        try:
            figures = reproduce.run(
                section, seed, folder, update_artifacts=update_artifacts, options=options
            )[section]
        except Exception:
            traceback.print_exc(file=log)
            error = traceback.format_exc(limit=-3).strip()
            seconds = time.perf_counter() - t0
            return SectionResult(section, seed, str(folder), seconds, error=error, **draw)
    seconds = time.perf_counter() - t0
    return SectionResult(section, seed, str(folder), seconds, figures=figures, **draw)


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


def width(sections: Sequence[str]) -> int:
    """How many of ``sections`` can run at once at one seed: all but one of those on a chain of
    :data:`course_lib.reproduce.NEEDS` (a section waits for what it needs)."""
    from course_lib import reproduce

    def chain(s: str) -> int:
        return 1 + max((chain(n) for n in reproduce.NEEDS.get(s, ()) if n in sections), default=0)

    return len(sections) - max(chain(s) for s in sections) + 1


def priority(sections: Sequence[str], summary: dict | None = None) -> list[str]:
    """``sections`` longest path first: a section's seconds (median over the committed sweep's
    seeds; 1 where it has none) plus the longest of the sections that need it. What another
    needs thus comes before it, and the long runs start first, so the short ones fill the cores
    at the end."""
    from course_lib import reproduce

    if summary is None:
        try:
            summary = load_summary()
        except FileNotFoundError:
            summary = {}

    def cost(s: str) -> float:
        seconds = [v for v in summary.get(s, {}).get("seconds", {}).values() if v]
        return float(np.median(seconds)) if seconds else 1.0

    def level(s: str) -> float:
        later = [d for d in sections if s in reproduce.NEEDS.get(d, ())]
        return cost(s) + max((level(d) for d in later), default=0.0)

    return sorted(sections, key=lambda s: -level(s))  # stable: report order among equals


def draws(seeds: Sequence[int], also: Mapping[str, Sequence[int]] | None = None) -> list:
    """A sweep's draws as (seed, arithmetic): every seed at the default arithmetic, then
    ``also[name]``'s seeds under arithmetic ``name`` (:mod:`course_lib.core.arithmetic`)."""
    out = [(s, arithmetic.DEFAULT) for s in seeds]
    for name, more in (also or {}).items():
        arithmetic.env(name)
        if name == arithmetic.DEFAULT:
            raise ValueError("also: the default arithmetic's seeds are --seeds")
        out += [(s, name) for s in more]
    if len(set(out)) != len(out):
        raise ValueError(f"a draw is listed twice in {out}")
    return out


def draw_folder(folder: Callable[[int], Path], seed: int, name: str) -> Path:
    """Where a draw runs: ``folder(seed)``, or beside it ``<folder>@ARITHMETIC``."""
    base = Path(folder(seed))
    return base if name == arithmetic.DEFAULT else base.with_name(f"{base.name}@{name}")


def run_sections(
    target: str,
    seeds: Sequence[int],
    folder: Callable[[int], Path],
    address: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    progress: bool = True,
    ray_cpus: int | None = None,
    update_artifacts: bool = False,
    also: Mapping[str, Sequence[int]] | None = None,
) -> list[SectionResult]:
    """Every section of ``target`` at every draw (:func:`draws`: the seeds, and ``also``'s seeds
    under other arithmetic) as one Ray task, in :func:`draw_folder`; results in draw order, then
    report order. A draw under another arithmetic runs in a worker whose environment Ray sets
    (``runtime_env``), so torch loads with it. Tasks start longest path first
    (:func:`priority`); one that needs another's artifacts at its draw waits for it. The cores
    are split evenly between the tasks that can run at once (a chain such as ``lr`` gets them
    all, ``all``'s sections one each); a task's figures are those of a serial run, which no
    thread count changes."""
    from course_lib import reproduce

    sections = reproduce.resolve(target)
    todo = draws(seeds, also)
    _check_ray_cpus(ray_cpus, address)
    started = _init_ray(address, ray_cpus)
    import ray

    try:
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        threads = 1 if address else max(1, cpus // (len(todo) * width(sections)))
        task = ray.remote(num_cpus=threads, max_retries=0)(run_section)
        refs: dict[tuple[str, int, str], Any] = {}
        for section in priority(sections):
            for seed, name in todo:
                needed = [
                    refs[n, seed, name] for n in reproduce.NEEDS.get(section, ()) if n in sections
                ]
                env = arithmetic.env(name)
                run = task.options(runtime_env={"env_vars": env}) if env else task
                refs[section, seed, name] = run.remote(
                    section, seed, str(draw_folder(folder, seed, name)), threads, options,
                    update_artifacts, *needed, arithmetic_name=name,
                )  # fmt: skip
        pending = {ref: key for key, ref in refs.items()}
        results: dict[tuple[str, int, str], SectionResult] = {}
        t0 = time.perf_counter()
        with bar(total=len(pending), desc=f"{target} sections", enabled=progress) as done:
            while pending:
                (ref,), _ = ray.wait(list(pending), num_returns=1)
                section, seed, name = pending.pop(ref)
                try:
                    r = ray.get(ref)
                except ray.exceptions.RayError as exc:  # the worker itself died
                    where = str(draw_folder(folder, seed, name))
                    error = f"{type(exc).__name__}: {exc}"
                    r = SectionResult(section, seed, where, time.perf_counter() - t0,
                                      error=error, arithmetic=name)  # fmt: skip
                results[section, seed, name] = r
                state = "ok" if r.ok else "FAILED: " + str(r.error).splitlines()[-1]
                done.write(f"   {section} at draw {r.draw}: {state} ({r.seconds:.0f} s)",
                           file=sys.stderr)  # fmt: skip
                done.update()
    finally:
        if started:
            ray.shutdown()
    for seed, name in todo:
        reproduce.write_index(draw_folder(folder, seed, name))
    return [results[s, seed, name] for seed, name in todo for s in sections]


# ---------------------------------------------------------------- aggregate


def aggregate(
    target: str,
    results: Sequence[SectionResult],
    wall_s: float | None = None,
    ray_cpus: int | None = None,
) -> dict:
    """Every headline figure of every section of ``target`` over the draws (seeds, and seeds
    under another arithmetic as ``"SEED@NAME"``), from each section's result at each draw (a
    failed one is listed with its error), with the arithmetic each draw's task computed with;
    ``ray_cpus``: the local Ray's CPU count, where the sweep chose one."""
    from course_lib import reproduce

    seeds = list(dict.fromkeys(r.draw for r in results))
    sections = {}
    for section in reproduce.resolve(target):
        got = [r for r in results if r.section == section]
        figures = {}
        for h in headlines(section):
            per_draw = {r.draw: h.read(r.figures or {}) for r in got if r.ok}
            figures[h.path] = {"label": h.label, "paper": h.paper, **summarise(per_draw)}
        sections[section] = {
            "seeds": [r.draw for r in got],
            "failed": {str(r.draw): str(r.error).splitlines()[-1] for r in got if not r.ok},
            "seconds": {str(r.draw): round(r.seconds, 1) for r in got},
            "arithmetic": {str(r.draw): r.probe for r in got if r.probe is not None},
            "figures": figures,
        }
    return {
        "target": target,
        "seeds": seeds,
        "failed": [s for s in seeds if any(r.draw == s and not r.ok for r in results)],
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
        pts = [(s, v) for s, v in f["values"].items() if v is not None]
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


def _check_ray_cpus(ray_cpus: int | None, address: str | None = None) -> None:
    """``ray_cpus``: None, or a whole number ≥ 1 for a local Ray (a cluster has its own CPUs)."""
    if ray_cpus is not None:
        if not isinstance(ray_cpus, int) or isinstance(ray_cpus, bool) or ray_cpus < 1:
            raise ValueError(f"ray_cpus must be a whole number ≥ 1, got {ray_cpus!r}")
        if address:
            raise ValueError("ray_cpus is for a local Ray: a cluster (address) has its own CPUs")


def sweep(
    target: str,
    seeds: Sequence[int],
    out: str | Path,
    address: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    progress: bool = True,
    ray_cpus: int | None = None,
    also: Mapping[str, Sequence[int]] | None = None,
) -> dict:
    """Run a sweep (every section at every draw as a Ray task, :func:`run_sections`, in
    ``out/seed-K`` and ``out/seed-K@NAME``), aggregate and report it; returns the aggregate.
    ``address``: a Ray cluster (default: a local Ray on 127.0.0.1); ``options[section]``:
    keyword arguments of that section's ``run``; ``ray_cpus``: the local Ray's CPU count
    (default: the machine's cores); ``also``: more seeds under another arithmetic."""
    from course_lib import reproduce

    reproduce.resolve(target)
    if not seeds:
        raise ValueError("seeds: at least one seed is needed")
    out = Path(out).resolve()
    t0 = time.perf_counter()

    def folder(seed: int) -> Path:
        return out / f"seed-{seed}"

    results = run_sections(
        target, seeds, folder, address, options, progress, ray_cpus, also=also
    )  # fmt: skip
    for seed, name in draws(seeds, also):
        got = [r for r in results if (r.seed, r.arithmetic) == (seed, name) and r.ok]
        text = json.dumps({r.section: r.figures for r in got}, indent=1, default=str) + "\n"
        (draw_folder(folder, seed, name) / "figures.json").write_text(text)
    agg = aggregate(target, results, time.perf_counter() - t0, ray_cpus)
    agg["also"] = {k: list(v) for k, v in (also or {}).items()}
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
            + ",".join(str(s) for s in aggregate_["seeds"] if isinstance(s, int))
            + (f" --ray-cpus {aggregate_['ray_cpus']}" if aggregate_.get("ray_cpus") else "")
            + "".join(
                f" --also-arithmetic {k}:{','.join(map(str, v))}"
                for k, v in aggregate_.get("also", {}).items()
            ),
        }
    path.write_text(json.dumps(dict(sorted(old.items())), indent=1) + "\n")
    return path
