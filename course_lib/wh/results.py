"""Chapter 04's result (WH §III, Table II, Fig. 5) as one typed object, and its files.

:func:`course_lib.wh.experiment.run_experiment` returns a :class:`WHResult` and the arrays of the
figures. ``WHResult.figures()`` is the JSON form the report section writes and Chapter 04 and
the sweep summary read: the fit's figures, every condition's summary, and the headline names of
:data:`HEADLINE`, each one field of one condition's summary. The files (in ``course_lib/data/``
or a report's artifacts folder): ``wh_network.npz`` (the trained network), ``wh_profiles.npz``
(error profiles and Table II arrays) and ``wh_results.json`` (figures and provenance).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from course_lib.core import artifacts, paths
from course_lib.wh.mappings import NetworkMapping

NETWORK = paths.DATA / "wh_network.npz"
PROFILES = paths.DATA / "wh_profiles.npz"
RESULTS = paths.DATA / "wh_results.json"
# entries every run writes into the profiles (the chapter's and the report's figures read them)
PROFILE_KEYS: tuple[str, ...] = ("metadata", "history", "starts", "image_error", "range_error")
PROFILE_KEYS += ("first_features", "table_start", "table_converged", "table_step")

# headline name → (condition, field of its summary): the names the JSON, the chapter and the
# sweep summary use for the figures they quote
HEADLINE: dict[str, tuple[str, str]] = {
    "converged_fraction": ("mlp_output_shift", "converged_fraction"),
    "image_error_px_start_mean": ("mlp_output_shift", "image_error_px_start"),
    "range_error_mm_start_mean": ("mlp_output_shift", "range_error_mm_start"),
    "image_error_px_mean": ("mlp_output_shift", "image_error_px_step"),
    "range_error_mm_mean": ("mlp_output_shift", "range_error_mm_step"),
    "steps_to_converge_median": ("mlp_output_shift", "steps_median"),
    "image_error_px_converged": ("mlp_output_shift", "image_error_px_converged"),
    "range_error_mm_converged": ("mlp_output_shift", "range_error_mm_converged"),
    "pose_error_mm_mean": ("mlp_output_shift", "pose_error_mm_step"),
    "pose_error_deg_mean": ("mlp_output_shift", "pose_error_deg_step"),
    "image_error_px_noise_free": ("mlp_noise_free", "image_error_px_step"),
    "range_error_mm_noise_free": ("mlp_noise_free", "range_error_mm_step"),
    "image_error_px_noise_free_converged": ("mlp_noise_free", "image_error_px_converged"),
    "range_error_mm_noise_free_converged": ("mlp_noise_free", "range_error_mm_converged"),
    "noise_free_converged_fraction": ("mlp_noise_free", "converged_fraction"),
    "noise_free_steps_median": ("mlp_noise_free", "steps_median"),
    "new_goal_image_error_px_mean": ("mlp_new_goal", "image_error_px_step"),
    "new_goal_range_error_mm_mean": ("mlp_new_goal", "range_error_mm_step"),
    "new_goal_converged_fraction": ("mlp_new_goal", "converged_fraction"),
    "new_goal_pose_error_mm": ("mlp_new_goal", "pose_error_mm_step"),
    "new_goal_pose_error_deg": ("mlp_new_goal", "pose_error_deg_step"),
    "input_shift_converged_fraction": ("mlp_input_shift", "converged_fraction"),
    "input_shift_steps_median": ("mlp_input_shift", "steps_median"),
    "linear_baseline_converged_fraction": ("linear_output_shift", "converged_fraction"),
    "broyden_converged_fraction": ("broyden", "converged_fraction"),
    "ibvs_converged_fraction": ("ibvs", "converged_fraction"),
    "ibvs_image_error_px_mean": ("ibvs", "image_error_px_step"),
    "ibvs_range_error_mm_mean": ("ibvs", "range_error_mm_step"),
}


@dataclass(frozen=True)
class Learning:
    """Steps 1–2: the samples and the fits' RMS errors (% of each component's maximum)."""

    train_samples: int
    fitted_rows: int  # the samples and their noisy copies
    sensor_spread: list[float]  # σ of each sensor component over readings at rest
    rejected_samples: int  # draws where a blob left an image or merged
    no_jitter_train_rms_percent: float  # the MLP fitted to the samples alone
    no_jitter_test_rms_percent: float
    train_rms_percent: float  # the MLP fitted to the samples and their noisy copies
    test_rms_percent: float
    linear_train_rms_percent: float  # the least-squares linear map on the same rows
    linear_test_rms_percent: float


@dataclass(frozen=True)
class WHResult:
    """What one run of the protocol measured (``summary.summarise`` gives each condition's)."""

    learning: Learning
    network_offset_at_reference: list[float]  # the net's motion at S_ref (deg, mm)
    start_draws_rejected: int
    starts: int
    conditions: dict[str, dict]  # condition key → its runs' summary, all on the same starts
    miscalibrations: list[dict]  # name, condition key, focal scale, hand–eye rotation (deg)
    outside_start_converged: bool  # the start outside the training range
    outside_start_image_error_px: float
    outside_start_range_error_mm: float
    fault_demos: dict[str, dict]  # fault and guard → reason, steps, final pose error
    tracking_error_mm: dict  # executed vs commanded motion
    seconds: float

    def headline(self, name: str):
        """A headline figure of :data:`HEADLINE` (None where its condition lacks the field)."""
        condition, field = HEADLINE[name]
        return self.conditions[condition].get(field)

    def figures(self) -> dict:
        """The JSON form (``wh_results.json``'s ``figures``; ``reproduce wh --json``)."""
        return {
            **asdict(self.learning),
            "network_offset_at_reference": self.network_offset_at_reference,
            "start_draws_rejected": self.start_draws_rejected,
            "starts": self.starts,
            **{name: self.headline(name) for name in HEADLINE},
            "miscalibrations": self.miscalibrations,
            "outside_start_converged": self.outside_start_converged,
            "outside_start_image_error_px": self.outside_start_image_error_px,
            "outside_start_range_error_mm": self.outside_start_range_error_mm,
            "faults": {k: v["reason"] for k, v in self.fault_demos.items()},
            "conditions": self.conditions,
            "fault_demos": self.fault_demos,
            "tracking_error_mm": self.tracking_error_mm,
            "seconds": self.seconds,
        }


def save(figures: dict, arrays: dict, metadata: dict, root: Path = paths.DATA) -> None:
    """Write the three files (network, profiles, results) under ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    meta = json.dumps(metadata)
    net = {k[4:]: v for k, v in arrays.items() if k.startswith("net_")}
    np.savez(root / NETWORK.name, metadata=meta, **net)
    rest = {k: v for k, v in arrays.items() if not k.startswith("net_")}
    np.savez_compressed(root / PROFILES.name, metadata=meta, **rest)
    (root / RESULTS.name).write_text(
        json.dumps({"metadata": metadata, "figures": figures}, indent=1) + "\n"
    )


def load_results(root: Path = paths.DATA) -> tuple[dict, dict]:
    """(figures, arrays) as written by the last ``reproduce wh``."""
    path = Path(root) / RESULTS.name
    figures = artifacts.read_json(path, "WH results file", ["figures"])["figures"]
    if not isinstance(figures, dict):
        raise artifacts.ArtifactError(f"{path}: its figures are not a JSON object")
    with artifacts.open_npz(Path(root) / PROFILES.name, "WH servo profiles", PROFILE_KEYS) as f:
        artifacts.metadata(f)
        arrays = {k: f[k] for k in f.files if k != "metadata"}  # NaN pads a profile's end
    return figures, arrays


def load_network(root: Path = paths.DATA) -> NetworkMapping:
    """The network trained by the last ``reproduce wh``."""
    with artifacts.open_npz(Path(root) / NETWORK.name, "WH network", ["metadata"]) as f:
        artifacts.metadata(f)
        return NetworkMapping.from_arrays({k: f[k] for k in f.files if k != "metadata"})
