"""The headline figures of each reproduce section: what a sweep over seeds aggregates.

Each entry names a figure in the section's result by its path (keys joined by ``/``, so keys
may contain dots), a label for the report, and the paper's number where the paper gives one.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from course_lib.core.papers import LR, WH


@dataclass(frozen=True)
class Headline:
    """One figure of a section: where it is in the section's result, what it is, the paper's."""

    path: str  # e.g. "steps_1d_rho0.5/median_eq5"
    label: str
    paper: float | None = None  # None: the paper gives no number

    def read(self, figures: Mapping[str, Any]) -> float | None:
        """The figure as a float (booleans as 0/1), or None where it is missing or not a number."""
        value: Any = figures
        for key in self.path.split("/"):
            if not isinstance(value, Mapping) or key not in value:
                return None
            value = value[key]
        if isinstance(value, bool):
            return float(value)
        if isinstance(value, int | float) and value == value:  # NaN counts as missing
            return float(value)
        return None


_ROTATIONS = [
    Headline(f"learning_mean_error_deg/{name}/180", f"{name}: mean test error ≤ 180° (deg)")
    for name in ("rpy", "zyz", "axis_angle", "rotvec", "quaternion", "matrix", "sixd")
] + [
    Headline("near_reference_relative_error/quaternion", "quaternion: relative error ≤ 5°"),
    Headline("near_reference_relative_error/sixd", "6-D: relative error ≤ 5°"),
]

# WH Table II's other methods on the same starts (condition keys of wh.results.WHResult)
_WH_METHODS = {
    "linear_output_shift": "linear map",
    "broyden": "Broyden",
    "ibvs": "calibrated IBVS",
    "ibvs_focal_10_pct": "IBVS, focal +10 %",
    "ibvs_hand_eye_3deg": "IBVS, hand-eye 3°",
    "ibvs_hand_eye_10deg": "IBVS, hand-eye 10°",
    "mlp_rho_one": "MLP, ρ = 1",  # the ablations of the MLP: ρ, the noisy copies, both
    "mlp_no_jitter": "MLP without noisy copies",
    "mlp_no_jitter_rho_one": "MLP without noisy copies, ρ = 1",
}
_WH_TABLE_II = [
    Headline(f"conditions/{key}/{figure}", f"{name}: {label}")
    for key, name in _WH_METHODS.items()
    for figure, label in (
        ("converged_fraction", "starts converged"),
        ("image_error_px_step", "image error after 50 steps (px)"),
        ("range_error_mm_step", "range error after 50 steps (mm)"),
    )
]

HEADLINES: dict[str, tuple[Headline, ...]] = {
    "rotations": tuple(_ROTATIONS),
    "mapping": (
        Headline("rho_predicted", "ρ* predicted by linearisation"),
        Headline("rho_observed", "ρ boundary observed"),
        Headline("steps_1d_rho0.5/median_eq5", "1-D, ρ = 0.5: median steps, eq. 5"),
        Headline("steps_1d_rho0.5/median_eq6", "1-D, ρ = 0.5: median steps, eq. 6"),
        Headline("steps_1d_rho0.5/eq5_fewer", "1-D, ρ = 0.5: pairs where eq. 5 is faster"),
        Headline("steps_2d_rho0.5/eq5_fewer", "2-D, ρ = 0.5: pairs where eq. 5 is faster"),
        Headline("distorted_false_stops", "wrong-sign mapping: false stops (of 25 starts)"),
        Headline("outside_goal_eq6_lost_rate", "goal outside the data: lost by eq. 6"),
        Headline("outside_goal_eq5_lost_rate", "goal outside the data: lost by eq. 5"),
    ),
    "wh": (
        Headline(
            "image_error_px_mean", "mean image error after 50 steps (px)", WH["image_error_px"]
        ),
        Headline(
            "range_error_mm_mean", "mean range error after 50 steps (mm)", WH["range_error_mm"]
        ),
        Headline("converged_fraction", "starts converged", 1.0),
        Headline("train_rms_percent", "training RMS error (% of max)", 4.0),
        Headline("test_rms_percent", "held-out RMS error (% of max)"),
        Headline("steps_to_converge_median", "steps to converge (median)"),
        Headline("new_goal_image_error_px_mean", "new goal: image error after 50 steps (px)"),
        *_WH_TABLE_II,
    ),
    "jaco-cell": (
        Headline("admissible_fraction", "admissible fraction of the mapped area"),
        Headline("perturbed_agree_interior", "outcome kept under a 2 mm perturbation, interior"),
        Headline("perturbed_agree_border", "outcome kept under a 2 mm perturbation, border"),
    ),
    "lr-src": (
        Headline("predictor_heldout_accuracy", "σ: held-out accuracy"),
        Headline("predictor_precision_at_threshold", "σ: precision at σ ≥ θ"),
        Headline("policies_all_success", "policies grasping from all 10 central starts", 3),
        Headline("src_success_rate", "SRC success rate (activation area)", 1.0),
        Headline("src_success_rate_best_policy", "… with LR's choice of one policy"),
        Headline("fig5_failures_in_activation_area", "Fig. 5: failures in the activation area", 0),
        Headline("interaction_time_s", "robot time in training (s)", 35 * 60),
    ),
    "lr-dqn": (
        Headline("nfq_budget_transitions", "NFQ's budget (transitions of 100 ms)"),
        Headline("success_rate/1x", "DQN success at NFQ's robot time"),
        Headline("success_rate/3x", "DQN success at 3× NFQ's robot time"),
        Headline("success_rate/10x", "DQN success at 10× NFQ's robot time"),
        Headline("success_rate/30x", "DQN success at 30× NFQ's robot time"),
        Headline("dqn_steps_per_cpu_s", "DQN transitions per CPU second"),
    ),
    "lr-dqn-search": (
        Headline("trials", "DQN configurations tried"),
        Headline("chosen_mean_score", "chosen DQN's mean success over the search seeds"),
    ),
    "lr-combined": (
        Headline(
            "lrc_max_hand_distance",
            "LRC: worst hand-image distance after the move",
            LR["lrc_max_hand_distance"],
        ),
        Headline("lrc_fraction_below_0_9", "LRC: grid positions below 0.9", 1.0),
        Headline("combined_success_rate", "combined success rate"),
        Headline(
            "combined_mean_time_s", "combined mean time per grasp (s)", LR["combined_mean_time_s"]
        ),
        Headline("pursuit_success_rate_r10cm", "pursuit success at r = 10 cm"),
        Headline("robust_max_camera_error_deg", "largest camera error with ≥ 95 % success", 3.5),
        Headline(
            "robust_max_camera_error_deg_activation",
            "largest camera error with ≥ 95 % SRC activation",
            3.5,
        ),
        Headline(
            "combined_success_rate_immediate_handover", "combined success, LR's immediate hand-over"
        ),
        Headline("combined_success_rate_settle_first", "combined success, settle first (ablation)"),
    ),
    "lr-probes": (
        Headline(
            "fig6_max_by_bias_cm/0",
            "Fig. 6 probe grid: worst distance, unbiased LRC",
            LR["lrc_max_hand_distance"],
        ),
        Headline("fig6_max_by_bias_cm/8", "Fig. 6: worst distance, LRC biased 8 cm"),
        Headline("fig6_below_0_9_by_bias_cm/16", "Fig. 6: positions below 0.9, LRC biased 16 cm"),
        Headline("fig6_max_by_pairs/5", "Fig. 6: worst distance, LRC trained on 5 pairs"),
        Headline(
            "bound_first_reached_at_bias_cm", "smallest tested bias with a position ≥ 0.9 (cm)"
        ),
        Headline("handover/lrc bias/settle first", "hand-over, LRC bias: settle first"),
        Headline("handover/lrc bias/take over at once", "hand-over, LRC bias: take over at once"),
        Headline(
            "handover/table noise/time_settle_minus_at_once_s",
            "hand-over, table noise: time settle − at once (s)",
        ),
    ),
}


def headlines(section: str) -> tuple[Headline, ...]:
    """The headline figures of ``section``; ValueError for a section without any."""
    if section not in HEADLINES:
        raise ValueError(f"section: no headline figures for {section!r}; known: {list(HEADLINES)}")
    return HEADLINES[section]
