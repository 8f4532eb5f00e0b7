"""Chapter 04: multisensory visual servoing in the WH cell (WH §III, Table II, Fig. 5).

Runs :func:`course_lib.wh.experiment.run_experiment` at full size, writes the report section and
the small committed artifacts the notebook loads (:mod:`course_lib.wh.results`: the trained
network, error profiles and Table II arrays, and every figure with seed, command and library
versions).
"""

from __future__ import annotations

import matplotlib

from course_lib.core import artifacts, papers
from course_lib.core.threads import set_count as set_torch_threads
from course_lib.reproduce.report import Report
from course_lib.wh import results
from course_lib.wh.experiment import run_experiment
from course_lib.wh.protocol import WHConfig
from course_lib.wh.servo_figures import (
    figure_baselines,
    figure_first_run,
    figure_profiles,
    figure_training,
)
from course_lib.wh.tables import (
    TABLE_II_HEADER,
    condition_rows,
    table_ii_methods_rows,
    table_ii_rows,
)

COMMAND = "python -m course_lib reproduce wh"


def provenance(seed: int) -> dict:
    """The artifacts' seed, command and versions (:func:`course_lib.core.artifacts.provenance`)."""
    return artifacts.provenance(seed, COMMAND, "numpy", "torch", "mujoco", "cv2")


def run(seed: int, report: Report, config: WHConfig | None = None) -> dict:
    """The section at full size (``config``: the WH protocol, reduced in tests)."""
    set_torch_threads(1)
    matplotlib.use("Agg")
    config = config or WHConfig()
    result, arrays = run_experiment(config, seed=seed, progress=True)
    figures = result.figures()
    results.save(figures, arrays, provenance(seed), report.artifacts)
    fit, track = result.learning, result.tracking_error_mm
    report.text(
        f"""
The WH cell (``sims/wh_cell.xml``): a 6-axis arm, a gripper with a stereo pair of hand cameras
(160×120 px) and four range finders (0–30 mm), the octagonal ORU with two dark blobs. Training
range (ours): roll, pitch, yaw within ±{config.rot_range_deg}°, x, y, z within
±{", ±".join(f"{v:g}" for v in config.trans_range_mm)} mm; starts at least
{config.start_min_error[0]:g} px in ΔX, {config.start_min_error[1]:g} px in ΔY and
{config.start_min_error[2]:g} mm in Δd from the reference (WH Table II). Sensor noise on: image
points σ = 0.23 px (WH §III), ranges σ = 0.02 mm quantised to 1/48 mm. S_ref is the mean of
{config.goal_readings} readings at rest. Steps below the caps are ρ = {config.rho:g} of the
recalled motion.
{fit.train_samples} training samples, fitted together with {config.jitter_copies} noisy
copies of each ({config.jitter_scale:g} × the sensors' spread over {config.noise_readings}
readings at rest); the 12×{config.hidden}×6 MLP trained by CG for {config.iterations}
iterations reaches an RMS error of {fit.train_rms_percent:.2f} % of each component's
maximum on the training samples, {fit.test_rms_percent:.2f} % on {config.test_samples}
held-out samples (paper: 4 %); trained on the samples alone
{fit.no_jitter_train_rms_percent:.2f} % / {fit.no_jitter_test_rms_percent:.2f} %.
The linear least-squares map on the same rows:
{fit.linear_train_rms_percent:.2f} % / {fit.linear_test_rms_percent:.2f} %.
Tracking of the Cartesian commands (executed vs commanded, {track["commands"]} capped
commands): mean {track["position_mm_mean"] * 1e3:.2f} µm,
max {track["position_mm_max"] * 1e3:.2f} µm, rotation mean {track["rotation_deg_mean"]:.2g}°.
"""
    )
    report.figure(
        figure_training(arrays["history"]), "training", "Training curve (WH §III: CG, 280 it.)"
    )
    report.table(
        ["", "paper (one run)", f"ours ({result.starts} starts)"],
        [
            [
                "mean image error after 50 steps (px)",
                papers.WH["image_error_px"],
                result.headline("image_error_px_mean"),
            ],
            [
                "mean range error after 50 steps (mm)",
                papers.WH["range_error_mm"],
                result.headline("range_error_mm_mean"),
            ],
            ["converged", "1/1", f"{result.headline('converged_fraction'):.0%}"],
            [
                "image error, noise-free, after 50 steps (px)",
                "–",
                result.headline("image_error_px_noise_free"),
            ],
            [
                "range error, noise-free, after 50 steps (mm)",
                "–",
                result.headline("range_error_mm_noise_free"),
            ],
            ["new goal: image error (px)", "–", result.headline("new_goal_image_error_px_mean")],
            ["new goal: range error (mm)", "–", result.headline("new_goal_range_error_mm_mean")],
        ],
        "Headline figures (noise on unless said otherwise)",
    )
    report.table(
        ["feature", "ΔX start", "ΔY start", "Δd start", "ΔX conv.", "ΔY conv.", "Δd conv."],
        table_ii_rows(arrays),
        f"WH Table II, ours as the mean over {result.starts} starts (the paper's one run in "
        "brackets; px and mm, our images are 160×120)",
    )
    report.figure(figure_profiles(arrays), "fig5", "WH Fig. 5 over all starts (log scale)")
    report.figure(figure_first_run(arrays), "fig5_first", "WH Fig. 5 for the first start")
    report.table(
        [
            "servo",
            "converged",
            "steps (median)",
            "image err. start (px)",
            "image err. step 50",
            "range err. step 50 (mm)",
            "pose err. (mm)",
            "pose err. (°)",
            "failures",
        ],
        condition_rows(figures),
        "All conditions on the same starts",
    )
    report.table(
        TABLE_II_HEADER,
        table_ii_methods_rows(figures),
        f"WH Table II for every method on the same {result.starts} starts (means over the "
        "four features and the starts; calibrated IBVS from the cell's exact camera model, then "
        "with a wrong one)",
    )
    report.figure(figure_baselines(arrays), "baselines", "MLP against the baselines")
    report.table(
        ["fault at step 10", "how the run ended", "steps", "final pose error (mm / °)"],
        [
            [
                k.replace("_", " "),
                v["reason"],
                v["steps"],
                f"{v['final_pose_error_mm']:.2f} / {v['final_pose_error_deg']:.2f}",
            ]
            for k, v in result.fault_demos.items()
        ],
        "Faults with and without the guard",
    )
    return figures
