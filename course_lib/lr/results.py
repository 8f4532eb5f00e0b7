"""The committed results of LR's full runs, as the chapters and reports read them.

``reproduce lr-src`` (Chapters 05–06), ``lr-combined`` (07–08), ``lr-probes`` (07–08) and
``lr-dqn`` (06) write these files into ``course_lib/data/`` with ``--update-artifacts``; each
loader names the file and says what is wrong with it when it cannot be read
(:func:`course_lib.core.artifacts.read_json`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from course_lib.core import artifacts, paths

SRC_COMMAND = "python -m course_lib reproduce lr-src"
COMBINED_COMMAND = "python -m course_lib reproduce lr-combined"
PROBES_COMMAND = "python -m course_lib reproduce lr-probes"

GRASP_TESTS = paths.DATA / "lr_grasp_tests.npz"  # σ's grasp tests (training and held out)
SRC_RESULTS = paths.DATA / "lr_src_results.json"
LRC_WEIGHTS = paths.DATA / "lrc_weights.npz"
LRC_PAIRS = paths.DATA / "lrc_pairs.npz"
COMBINED_RESULTS = paths.DATA / "lr_combined_results.json"
PROBES_RESULTS = paths.DATA / "lr_probes.json"
DQN_SUMMARY = paths.DATA / "lr_dqn_summary.json"


def load_src(path: str | Path = SRC_RESULTS) -> dict[str, Any]:
    """``reproduce lr-src``'s results: figures, tables, maps, trajectories."""
    return artifacts.read_json(path, "lr-src results file", ("figures",))


def load_combined(path: str | Path = COMBINED_RESULTS) -> dict[str, Any]:
    """``reproduce lr-combined``'s results: the LRC's Fig. 6 and the combined system's runs."""
    return artifacts.read_json(path, "lr-combined results file", ("headline", "lrc", "combined"))


def load_probes(path: str | Path = PROBES_RESULTS) -> dict[str, Any]:
    """``reproduce lr-probes``'s results: Fig. 6 against a worse LRC, the hand-over rules."""
    return artifacts.read_json(path, "lr-probes results file", ("fig6", "handover"))


def load_dqn_summary(path: str | Path = DQN_SUMMARY) -> dict[str, Any]:
    """The DQN comparison over seeds (``reproduce.lr_dqn.write_summary``)."""
    return artifacts.read_json(path, "DQN summary", ("budgets", "success_rate", "seeds"))
