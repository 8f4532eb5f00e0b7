"""The papers' numbers that the course compares with, in one table.

Headlines, targets, reports, figures and chapters read them from here, so that a number of
Wei & Hirzinger (WH) or Lampe & Riedmiller (LR) is typed once, beside the place in the paper
that gives it.
"""

from __future__ import annotations

WH = {
    "image_error_px": 0.37,  # WH §III, Table II: image error after convergence (px)
    "range_error_mm": 0.08,  # WH §III, Table II: range error after convergence (mm)
    "train_rms_percent": 4.0,  # WH §III: the network's training error (% RMS)
}

WH_TABLE_II = {  # WH Table II: (ΔX, ΔY px, Δd mm) per feature, start and converged
    "start": [
        (12.03, 23.33, 1.75),
        (13.91, 22.30, 0.81),
        (14.22, 25.09, 1.87),
        (14.20, 22.82, 2.72),
    ],
    "converged": [
        (0.26, 0.37, 0.125),
        (0.24, 0.27, 0.125),
        (0.74, 0.19, 0.062),
        (0.44, 0.49, 0.041),
    ],
}

GRASP_TESTS = 189  # LR §VI-B: grasp tests that train σ
LRC_PAIRS = 758  # LR §VII: table-camera pairs that train the LRC

LR = {
    "grasp_tests": GRASP_TESTS,
    "src_robot_time_min": 35.0,  # LR §VI-D: robot time of the SRC's training (min)
    "lrc_pairs": LRC_PAIRS,
    "lrc_max_hand_distance": 0.8006,  # LR Fig. 6: the peak of the distribution
    "combined_mean_time_s": 4.06,  # LR §VIII: mean time per grasp of the combined system
    "human_mean_time_s": 4.35,  # LR §VIII: a human with a three-axis joystick
    "pursuit_radius_m": 0.10,  # LR §VIII-A: the turntable's radius (2.1 cm/s)
    "robust_max_camera_error_deg": 3.5,  # LR §VIII-B: camera error the system tolerates
}
