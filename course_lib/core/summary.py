"""The committed sweep summary and its readers, free of Ray (chapters, README and reports).

``course_lib/data/sweep_summary.json`` holds, per section, each headline figure's value at each
seed with its median and range; :mod:`course_lib.reproduce.sweep` writes it.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from course_lib.core import artifacts, paths

SUMMARY = paths.DATA / "sweep_summary.json"
BOOTSTRAP_RESAMPLES = 9999  # the median interval's bootstrap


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


def load_summary(path: Path = SUMMARY) -> dict:
    """The committed sweep summary: {section: {seeds, failed, figures, processor, ...}};
    FileNotFoundError or ArtifactError naming the file and what is wrong with it."""
    if isinstance(path, str | os.PathLike) and not Path(path).exists():
        raise FileNotFoundError(
            f"{path} not found: run `python -m course_lib reproduce SECTION --seeds 0-4 "
            "--update-artifacts`"
        )
    data = artifacts.read_json(path, "sweep summary")
    if not data:
        raise artifacts.ArtifactError(f"{path} is not a sweep summary: it holds no section")
    for section, entry in data.items():
        if not isinstance(entry, dict) or not {"seeds", "failed", "figures"} <= set(entry):
            raise artifacts.ArtifactError(
                f"{path} is not a sweep summary: section {section!r} lacks seeds, failed or figures"
            )
    return data


def quote(section: str, figure: str, digits: int = 3, summary: dict | None = None) -> str:
    """A headline figure as the chapters print it: ``0.99 (median of 5 seeds, 0.96–1.00)``."""
    sections = summary or load_summary()
    if section not in sections:
        raise ValueError(f"section: {section!r} is not in the summary: {sorted(sections)}")
    s = sections[section]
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
