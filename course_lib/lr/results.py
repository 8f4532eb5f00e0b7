"""The committed results of LR's full runs, as the chapters and reports read them.

``reproduce lr-src`` (Chapters 05–06), ``lr-combined`` (07–08), ``lr-probes`` (07–08),
``lr-dqn`` and ``lr-dqn-search`` (06) write these files into ``course_lib/data/`` with
``--update-artifacts``; each loader names the file and says what is wrong with it when it
cannot be read (:func:`course_lib.core.artifacts.read_json`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypedDict, cast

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
DQN_SUMMARY = paths.DATA / "lr_dqn_summary.json"  # the tuned DQN over seeds
DQN_DEFAULTS_SUMMARY = paths.DATA / "lr_dqn_defaults_summary.json"  # SB3's defaults over seeds
DQN_SEARCH = paths.DATA / "lr_dqn_search.json"  # the hyper-parameter search and its choice


class SRCFigures(TypedDict):
    """``reproduce lr-src``'s figures (the sweep's headlines among them), LR §VI-B–D."""

    predictor_samples: int
    predictor_heldout_samples: int
    predictor_heldout_accuracy: float
    predictor_precision_at_threshold: float
    predictor_recall_at_threshold: float
    predictor_threshold: float
    nfq_episodes: int
    nfq_offline_updates: int
    nfq_updates: int
    nfq_transitions: int
    policies_all_success: int
    best_policy: int
    src_policy: str
    src_success_rate: float
    src_success_rate_best_policy: float
    src_eval_starts: int
    src_eval_object_positions: int
    src_mean_steps: float | None
    src_outcomes: dict[str, int]
    fig5_failures_in_activation_area: int
    fig5_starts_in_activation_area: int
    interaction_time_s: float
    predictor_interaction_s: float
    predictor_seconds: float
    nfq_seconds: float
    evaluation_seconds: float


class SRCResults(TypedDict):
    """The file ``lr_src_results.json``."""

    figures: SRCFigures
    metadata: dict[str, Any]
    selection: list[dict[str, Any]]  # LR §VI-C,D's table, one row per kept policy
    predictor_history: list[float]  # σ's loss per epoch
    episodes: list[dict[str, Any]]  # NFQ's episodes: steps, outcome, …
    final: list[dict[str, Any]]  # the final evaluation: start, bowl, outcome, steps
    final_best_policy: list[str]  # the outcomes of LR's one policy on the same starts
    trajectories: list[list[list[float]]]  # hand-image paths of successful runs
    fig5: dict[str, Any]  # Fig. 5's grid: failures, active, …


class CombinedResults(TypedDict):
    """The file ``lr_combined_results.json`` (LR §VII–VIII)."""

    headline: dict[str, Any]
    paper: dict[str, Any]
    protocol: dict[str, Any]
    lrc: dict[str, Any]  # the LRC's held-out errors and Fig. 6's grid
    combined: dict[str, Any]  # the attempts: combined, oracle, pursuit, robustness, noise
    short_range: str
    short_range_sha256: dict[str, str]
    seed: int
    command: str
    versions: dict[str, str]


class ProbeResults(TypedDict):
    """The file ``lr_probes.json``: Fig. 6 against a worse LRC, the hand-over rules."""

    headline: dict[str, Any]
    protocol: dict[str, Any]
    activation_radius_m: dict[str, Any]
    fig6: dict[str, Any]
    handover: dict[str, Any]
    short_range: str
    short_range_sha256: dict[str, str]
    seconds: dict[str, float]
    seed: int
    command: str
    versions: dict[str, str]


class DQNSummary(TypedDict):
    """The file ``lr_dqn_summary.json``: DQN's success per budget over seeds."""

    command: str
    processor: str
    nfq_budget_transitions: int
    budgets: dict[str, dict[str, float]]
    success_rate: dict[str, dict[str, Any]]
    not_reached: dict[str, list[str]]
    seeds: dict[str, dict[str, Any]]


class DQNSearch(TypedDict):
    """The file ``lr_dqn_search.json``: every trial of the search (its hyper-parameters, search
    seed and success at each budget) and the configuration chosen for ``lr-dqn``."""

    command: str
    processor: str
    search_seeds: list[int]
    nfq_budget_transitions: int
    multiples: list[int]
    space: dict[str, Any]
    sampler: str
    trials: list[dict[str, Any]]
    confirmation: list[dict[str, Any]]
    candidates: list[dict[str, Any]]
    chosen: dict[str, Any]
    wall_s: float


def _keys(results: type) -> list[str]:
    """The top-level keys a results file must hold: its TypedDict's (one owner of the format)."""
    return sorted(results.__required_keys__)  # type: ignore[attr-defined]


def load_src(path: str | Path = SRC_RESULTS) -> SRCResults:
    """``reproduce lr-src``'s results: figures, tables, maps, trajectories."""
    return cast(SRCResults, artifacts.read_json(path, "lr-src results file", _keys(SRCResults)))


def load_combined(path: str | Path = COMBINED_RESULTS) -> CombinedResults:
    """``reproduce lr-combined``'s results: the LRC's Fig. 6 and the combined system's runs."""
    return cast(
        CombinedResults,
        artifacts.read_json(path, "lr-combined results file", _keys(CombinedResults)),
    )


def load_probes(path: str | Path = PROBES_RESULTS) -> ProbeResults:
    """``reproduce lr-probes``'s results: Fig. 6 against a worse LRC, the hand-over rules."""
    return cast(
        ProbeResults, artifacts.read_json(path, "lr-probes results file", _keys(ProbeResults))
    )


def load_dqn_summary(path: str | Path = DQN_SUMMARY) -> DQNSummary:
    """The DQN comparison over seeds (``reproduce.lr_dqn.write_summary``)."""
    return cast(DQNSummary, artifacts.read_json(path, "DQN summary", _keys(DQNSummary)))


def load_dqn_search(path: str | Path = DQN_SEARCH) -> DQNSearch:
    """The DQN hyper-parameter search (``reproduce lr-dqn-search``) and its chosen values."""
    return cast(DQNSearch, artifacts.read_json(path, "DQN search file", _keys(DQNSearch)))
