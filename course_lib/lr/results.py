"""The committed results of LR's full runs, as the chapters and reports read them.

``reproduce lr-src`` (Chapters 05–06), ``lr-combined`` (07–08), ``lr-probes`` (07–08) and
``lr-dqn`` (06) write these files into ``course_lib/data/`` with ``--update-artifacts``; each
loader names the file and says what is wrong with it when it cannot be read.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from course_lib.core import paths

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


def load_json(path: str | Path, keys: tuple[str, ...] = ()) -> dict[str, Any]:
    """A results object from ``path``: a JSON object holding ``keys``, or a ValueError naming
    the file and what is wrong (missing, not JSON, not an object, a key absent)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such results file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not a JSON results file ({e})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object of results, got a {type(data).__name__}")
    missing = [k for k in keys if k not in data]
    if missing:
        raise ValueError(f"{path}: results lack {missing}")
    return data


def load_src(path: str | Path = SRC_RESULTS) -> dict[str, Any]:
    """``reproduce lr-src``'s results: figures, tables, maps, trajectories."""
    return load_json(path, ("figures",))


def load_combined(path: str | Path = COMBINED_RESULTS) -> dict[str, Any]:
    """``reproduce lr-combined``'s results: the LRC's Fig. 6 and the combined system's runs."""
    return load_json(path, ("headline", "lrc", "combined"))


def load_probes(path: str | Path = PROBES_RESULTS) -> dict[str, Any]:
    """``reproduce lr-probes``'s results: Fig. 6 against a worse LRC, the hand-over rules."""
    return load_json(path, ("fig6", "handover"))


def load_dqn_summary(path: str | Path = DQN_SUMMARY) -> dict[str, Any]:
    """The DQN comparison over seeds (``reproduce.lr_dqn.write_summary``)."""
    return load_json(path, ("budgets", "success_rate", "seeds"))
