"""The papers' protocols at full size, one module per report section.

Each section module defines ``run(seed: int, report: Report) -> dict`` returning the headline
figures (JSON-serialisable); progress goes to stderr so ``--json`` output stays clean.
"""

from __future__ import annotations

import importlib
import json
import logging
import time
from collections.abc import Mapping
from typing import Any

from course_lib.core import paths, progress
from course_lib.reproduce.report import Report

LOG = logging.getLogger(__name__)

# section name -> (module, title). Order is the report's order.
SECTIONS: dict[str, tuple[str, str]] = {
    "rotations": (
        "course_lib.reproduce.rotations",
        "Chapter 01: rotation parameterisations (WH §II-A, Table I)",
    ),
    "mapping": (
        "course_lib.reproduce.mapping",
        "Chapters 02–03: recursive motion and network shift (WH §II-B, §II-C)",
    ),
    "wh": ("course_lib.reproduce.wh", "Chapter 04: multisensory visual servoing (WH §III)"),
    "jaco-cell": (
        "course_lib.reproduce.jaco_cell",
        "Chapter 00: the Jaco cell's grasp-success map (LR §III)",
    ),
    "lr-src": (
        "course_lib.reproduce.lr_src",
        "Chapters 05–06: success predictor and NFQ short-range controller (LR §VI)",
    ),
    "lr-dqn": (
        "course_lib.reproduce.lr_dqn",
        "Chapter 06: NFQ against SB3's DQN, success against robot time (LR §VI-D)",
    ),
    "lr-dqn-search": (
        "course_lib.reproduce.lr_dqn_search",
        "Chapter 06: SB3's DQN tuned for the SRC task and NFQ's budget, on seeds of its own",
    ),
    "lr-combined": (
        "course_lib.reproduce.lr_combined",
        "Chapters 07–08: LRC and the combined system (LR §VII–VIII)",
    ),
    "lr-probes": (
        "course_lib.reproduce.lr_probes",
        "Chapters 07–08: Fig. 6 against a worse LRC, and the hand-over rules (LR §VII–VIII)",
    ),
}

# section -> the sections whose artifacts it reads when they ran in the same run (the report's
# artifacts folder; else it reads the committed ones): lr-combined and lr-probes hand over to the
# SRC that lr-src trained at the same seed. A parallel run (course_lib.reproduce.sweep) starts a
# section only after these.
NEEDS: dict[str, tuple[str, ...]] = {
    "lr-combined": ("lr-src",),
    "lr-probes": ("lr-src",),
}

# group name -> sections; a section name is also accepted on the command line.
# ``all`` leaves out the one-off tuning of DQN (lr-dqn-search, about an hour on 2 cores): lr-dqn
# runs the committed search's choice.
GROUPS: dict[str, list[str]] = {
    "all": [s for s in SECTIONS if s != "lr-dqn-search"],
    "lr": ["lr-src", "lr-combined"],
}


def names() -> list[str]:
    return list(GROUPS) + [s for s in SECTIONS if s not in GROUPS]


def resolve(name: str) -> list[str]:
    if name in GROUPS:
        return GROUPS[name]
    if name in SECTIONS:
        return [name]
    raise ValueError(f"unknown reproduce target {name!r}; choose from {', '.join(names())}")


def run(
    name: str,
    seed: int = 0,
    root=None,
    update_artifacts: bool = False,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict:
    """Run a section or group, write its report under ``root`` (default ``./reports``) and its
    artifacts under ``root/artifacts``, or over the committed ones in ``course_lib/data`` with
    ``update_artifacts``; return {section: figures}. ``options[section]`` are keyword arguments
    of that section's ``run`` (e.g. a reduced ``protocol``)."""
    progress.show_messages()
    root = paths.reports(root)
    artifacts = paths.committed_data() if update_artifacts else root / "artifacts"
    results: dict[str, dict] = {}
    for section in resolve(name):
        module, title = SECTIONS[section]
        t0 = time.perf_counter()
        LOG.info(f"== reproduce {section}: {title}")
        report = Report(section, title, root, artifacts)
        kwargs = (options or {}).get(section, {})
        figures = importlib.import_module(module).run(seed=seed, report=report, **kwargs)
        figures.setdefault("seconds", round(time.perf_counter() - t0, 1))
        report.text(f"Seed {seed}; {figures['seconds']} s on this machine.")
        path = report.write()
        LOG.info(f"   wrote {path}")
        results[section] = figures
    write_index(root)
    return results


def write_index(root) -> None:
    """``root/index.md``: a link to each section's report found in ``root``."""
    lines = [
        "# Reproduction report\n",
        "Sections written so far (re-run `make reproduce` for all):\n",
    ]
    for section, (_, title) in SECTIONS.items():
        if (root / f"{section}.md").exists():
            lines.append(f"- [{title}]({section}.md)")
    (root / "index.md").write_text("\n".join(lines) + "\n")


def dumps(results: dict[str, dict]) -> str:
    """One JSON object: a single section's figures flat, several sections keyed by name."""
    obj = next(iter(results.values())) if len(results) == 1 else results
    return json.dumps(obj, indent=2, sort_keys=False)
