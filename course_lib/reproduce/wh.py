"""Chapter 04: multisensory visual servoing in the WH cell (WH §III, Table II, Fig. 5).

Runs :func:`course_lib.wh.experiment.run_experiment` at full size, writes the report section and
the small committed artifacts the notebook loads: ``data/wh_network.npz`` (the trained network),
``data/wh_profiles.npz`` (error profiles and Table II arrays) and ``data/wh_results.json``
(every figure, with seed, command and library versions).
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import cv2
import matplotlib
import mujoco
import numpy as np
import torch

from course_lib.core import artifacts, paths
from course_lib.reproduce.report import Report
from course_lib.wh import experiment as E

NETWORK = paths.DATA / "wh_network.npz"
PROFILES = paths.DATA / "wh_profiles.npz"
RESULTS = paths.DATA / "wh_results.json"
COMMAND = "python -m course_lib reproduce wh"


def metadata(seed: int) -> dict:
    return {
        "seed": seed,
        "command": f"{COMMAND} --seed {seed}",
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "torch": torch.__version__,
            "mujoco": mujoco.__version__,
            "opencv": cv2.__version__,
        },
    }


def save(figures: dict, arrays: dict, seed: int, root: Path = paths.DATA) -> None:
    """Write the three artifacts (network, profiles, results) under ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    meta = json.dumps(metadata(seed))
    net = {k[4:]: v for k, v in arrays.items() if k.startswith("net_")}
    np.savez(root / NETWORK.name, metadata=meta, **net)
    rest = {k: v for k, v in arrays.items() if not k.startswith("net_")}
    np.savez_compressed(root / PROFILES.name, metadata=meta, **rest)
    (root / RESULTS.name).write_text(
        json.dumps({"metadata": metadata(seed), "figures": figures}, indent=1) + "\n"
    )


def load_results(root: Path = paths.DATA) -> tuple[dict, dict]:
    """(figures, arrays) as written by the last ``reproduce wh``."""
    figures = json.loads((root / RESULTS.name).read_text())["figures"]
    with artifacts.open_npz(root / PROFILES.name, "WH servo profiles") as f:
        arrays = {k: f[k] for k in f.files if k != "metadata"}
    return figures, arrays


def load_network(root: Path = paths.DATA) -> E.NetworkMapping:
    """The network trained by the last ``reproduce wh``."""
    with artifacts.open_npz(root / NETWORK.name, "WH network") as f:
        return E.NetworkMapping.from_arrays({k: f[k] for k in f.files if k != "metadata"})


# ---------------------------------------------------------------- figures


def _observed(err: np.ndarray) -> np.ndarray:
    """Columns up to the last step any run reached (runs stop at different steps)."""
    seen = np.flatnonzero(np.isfinite(err).any(0))
    return err[:, : seen[-1] + 1] if len(seen) else err[:, :1]


def figure_profiles(arrays: dict, steps: int = 60):
    """WH Fig. 5 over all starts: mean image error (a) and mean range error (b) per step."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    for ax, key, unit, paper in (
        (axes[0], "image_error", "px", E.PAPER["image_error_px"]),
        (axes[1], "range_error", "mm", E.PAPER["range_error_mm"]),
    ):
        err = _observed(arrays[key][:, : steps + 1])
        x = np.arange(err.shape[1])
        for row in err:
            ax.plot(x, row, color="0.75", lw=0.7)
        ax.plot(x, np.nanmedian(err, 0), color="C0", lw=2, label="median of the starts")
        outside = arrays[f"outside_{key}"][: steps + 1]
        ax.plot(
            np.arange(len(outside)),
            outside,
            color="C3",
            lw=1.5,
            label="start outside the training range",
        )
        ax.axhline(paper, color="k", ls="--", lw=1, label=f"paper after 50 steps ({paper} {unit})")
        ax.set_yscale("log")
        ax.set_xlabel("servo step")
        ax.set_ylabel(f"mean |S − S_ref| ({unit})")
        ax.legend(fontsize=8)
    axes[0].set_title("(a) image data error")
    axes[1].set_title("(b) range data error")
    return fig


def figure_first_run(arrays: dict, steps: int = 60):
    """WH Fig. 5 for one start: every image coordinate (a) and every range (b)."""
    import matplotlib.pyplot as plt

    feats = arrays["first_features"][: steps + 1]  # (k, 4 features, ΔX ΔY Δd)
    x = np.arange(len(feats))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for k in range(4):
        axes[0].plot(x, feats[:, k, 0], color=f"C{k}", label=f"ΔX{k + 1}")
        axes[0].plot(x, feats[:, k, 1], color=f"C{k}", ls="--", label=f"ΔY{k + 1}")
        axes[1].plot(x, feats[:, k, 2], color=f"C{k}", label=f"Δd{k + 1}")
    axes[0].set_ylabel("|image error| (px)")
    axes[1].set_ylabel("|range error| (mm)")
    for ax in axes:
        ax.set_xlabel("servo step")
        ax.legend(fontsize=7, ncol=2)
    axes[0].set_title("(a) image data, first start")
    axes[1].set_title("(b) range data, first start")
    fig.tight_layout()
    return fig


def figure_training(history: np.ndarray):
    """Training curve of the 12×100×6 network (WH §III: CG, 280 iterations)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.4))
    ax.semilogy(np.arange(1, len(history) + 1), np.sqrt(history) * 100)
    ax.axhline(E.PAPER["train_rms_percent"], color="k", ls="--", lw=1, label="paper: 4 %")
    ax.set_xlabel("conjugate-gradient iteration")
    ax.set_ylabel("training RMS error (% of max)")
    ax.legend()
    fig.tight_layout()
    return fig


def figure_baselines(arrays: dict, steps: int = 120):
    """Median image error per step: MLP, linear map, Broyden, and the new goal."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for key, label in (
        ("image_error", "MLP, output shift"),
        ("linear_image_error", "linear least squares"),
        ("broyden_image_error", "Broyden Jacobian (12 probing steps first)"),
        ("ibvs_image_error", "calibrated IBVS"),
        ("goal_image_error", "MLP, new goal (eq. 6)"),
    ):
        if key not in arrays:  # results of an older run
            continue
        err = _observed(arrays[key][:, : steps + 1])
        ax.plot(np.arange(err.shape[1]), np.nanmedian(err, 0), label=label)
    ax.set_yscale("log")
    ax.set_xlabel("servo step")
    ax.set_ylabel("median image error (px)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------- the section


def table_ii_rows(arrays: dict) -> list[list]:
    paper_s, paper_c = E.TABLE_II_PAPER["start"], E.TABLE_II_PAPER["converged"]
    rows = []
    for k in range(4):
        s, c = arrays["table_start"][k], arrays["table_converged"][k]
        rows.append(
            [f"No.{k + 1}"]
            + [f"{s[i]:.2f} ({paper_s[k][i]})" for i in range(3)]
            + [f"{c[i]:.3f} ({paper_c[k][i]})" for i in range(3)]
        )
    return rows


METHODS = {  # Table II's methods, all on the same starts
    "mlp_output_shift": "MLP (WH), output shift",
    "linear_output_shift": "linear least squares, output shift",
    "broyden": "Broyden Jacobian (12 probing steps count)",
    "ibvs": "calibrated IBVS",
}


def method_names(figures: dict) -> dict[str, str]:
    """Condition key → label for Table II: the methods, then IBVS under each miscalibration."""
    names = dict(METHODS)
    for m in figures.get("miscalibrations", []):
        names[m["key"]] = f"IBVS, {m['name']}"
    return names


def table_ii_methods_rows(figures: dict) -> list[list]:
    """WH Table II for every method: mean over the four features and the starts of |ΔX|, |ΔY|
    (px) and |Δd| (mm) at the start and after ``report_step`` steps; the paper's run first."""
    paper_s = np.mean(E.TABLE_II_PAPER["start"], 0)
    paper_c = np.mean(E.TABLE_II_PAPER["converged"], 0)
    rows = [["WH (one run, converged)", "1/1"] + [f"{v:.2f}" for v in paper_s]]
    rows[0] += [f"{v:.3f}" for v in paper_c]
    for key, label in method_names(figures).items():
        c = figures["conditions"].get(key)
        if c is None:
            continue
        start = np.mean(c["table_start"], 0)
        step = np.mean(c["table_step"], 0) if c["table_step"] is not None else [np.nan] * 3
        done = round(c["converged_fraction"] * c["runs"])
        rows.append(
            [label, f"{done}/{c['runs']}"]
            + [f"{v:.2f}" for v in start]
            + [f"{v:.3f}" for v in step]
        )
    return rows


ABLATIONS = {  # the MLP without each part of the method that holds the range error down
    "mlp_rho_one": "MLP, ρ = 1 (the caps alone)",
    "mlp_no_jitter": "MLP trained without noisy copies",
    "mlp_no_jitter_rho_one": "MLP without noisy copies, ρ = 1",
}
_STEP_FIGURES = ("converged_fraction", "image_error_px_step", "range_error_mm_step")


def _seed_figures(summary: dict, figures: dict) -> dict[str, tuple[dict, dict, dict]]:
    """Label → the per-seed values of (converged fraction, image error, range error) after
    ``report_step`` steps, for every method and ablation the summary holds, in Table II's order."""
    paths: dict[str, tuple[str, ...]] = {
        "mlp_output_shift": ("converged_fraction", "image_error_px_mean", "range_error_mm_mean")
    }
    names = {**method_names(figures), **ABLATIONS}
    out = {}
    for key, label in names.items():
        figure_paths = paths.get(key, tuple(f"conditions/{key}/{f}" for f in _STEP_FIGURES))
        if all(f in summary["figures"] for f in figure_paths):  # else: swept before it existed
            out[label] = tuple(summary["figures"][f] for f in figure_paths)
    return out


def table_ii_seed_rows(summary: dict, figures: dict) -> list[list]:
    """Table II at every seed of a sweep (``summary``: one section of the sweep summary): per
    method and seed "converged, image error, range error" after ``report_step`` steps, then the
    range error's median (min–max) over the seeds; ``figures`` (one run) names the methods."""
    seeds = [str(s) for s in summary["seeds"]]
    rows = []
    for label, (conv, image, ranges) in _seed_figures(summary, figures).items():
        c, i, r = conv["values"], image["values"], ranges["values"]
        cells = [
            "–"
            if None in (c.get(s), i.get(s), r.get(s))
            else f"{c[s]:.0%}, {i[s]:.2f} px, {r[s]:.3f} mm"
            for s in seeds
        ]
        m = ranges
        spread = (
            "–" if m["median"] is None else f"{m['median']:.3f} ({m['min']:.3f}–{m['max']:.3f})"
        )
        rows.append([label, *cells, spread])
    return rows


def seeds_within_paper(summary: dict, figures: dict, converged: float = 0.95) -> dict[str, int]:
    """Label → the number of seeds at which a method held WH's target: at least ``converged``
    of the starts converged, and the image and range errors after 50 steps at most WH's."""
    out = {}
    for label, (conv, image, ranges) in _seed_figures(summary, figures).items():
        c, i, r = conv["values"], image["values"], ranges["values"]
        out[label] = sum(
            None not in (c.get(s), i.get(s), r.get(s))
            and c[s] >= converged
            and i[s] <= E.PAPER["image_error_px"]
            and r[s] <= E.PAPER["range_error_mm"]
            for s in map(str, summary["seeds"])
        )
    return out


def table_ii_seed_header(summary: dict) -> list[str]:
    return [
        "method",
        *(f"seed {s}" for s in summary["seeds"]),
        "range error (mm): median (min–max)",
    ]


TABLE_II_HEADER = [
    "method",
    "converged",
    "ΔX start (px)",
    "ΔY start (px)",
    "Δd start (mm)",
    "ΔX step 50 (px)",
    "ΔY step 50 (px)",
    "Δd step 50 (mm)",
]


def condition_rows(figures: dict) -> list[list]:
    names = {
        "mlp_output_shift": "MLP, output shift (eq. 6)",
        "mlp_input_shift": "MLP, input shift (eq. 5)",
        "mlp_single_reading_goal": "MLP, S_ref from one reading",
        **ABLATIONS,
        "mlp_noise_free": "MLP, noise-free",
        "mlp_new_goal": "MLP, new goal (eq. 6)",
        "linear_output_shift": "linear least squares, output shift",
        "broyden": "Broyden Jacobian",
        **{k: v for k, v in method_names(figures).items() if k.startswith("ibvs")},
        "outside_start": "MLP, start outside the range",
    }
    rows = []
    for key, label in names.items():
        c = figures["conditions"].get(key)
        if c is None:  # results of an older run
            continue
        rows.append(
            [
                label,
                f"{c['converged_fraction']:.0%}",
                c["steps_median"] if c["steps_median"] is not None else "–",
                c["image_error_px_start"],
                c["image_error_px_step"] if c["image_error_px_step"] is not None else "–",
                c["range_error_mm_step"] if c["range_error_mm_step"] is not None else "–",
                c.get("pose_error_mm_converged", "–"),
                c.get("pose_error_deg_converged", "–"),
                ", ".join(c["failures"]) or "none",
            ]
        )
    return rows


def run(seed: int, report: Report, config: E.WHConfig | None = None) -> dict:
    """The section at full size (``config``: the WH protocol, reduced in tests)."""
    torch.set_num_threads(1)
    matplotlib.use("Agg")
    config = config or E.WHConfig()
    figures, arrays = E.run_experiment(config, seed=seed, progress=True)
    save(figures, arrays, seed, report.artifacts)
    track = figures["tracking_error_mm"]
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
{figures["train_samples"]} training samples, fitted together with {config.jitter_copies} noisy
copies of each ({config.jitter_scale:g} × the sensors' spread over {config.noise_readings}
readings at rest); the 12×{config.hidden}×6 MLP trained by CG for {config.iterations}
iterations reaches an RMS error of {figures["train_rms_percent"]:.2f} % of each component's
maximum on the training samples, {figures["test_rms_percent"]:.2f} % on {config.test_samples}
held-out samples (paper: 4 %); trained on the samples alone
{figures["no_jitter_train_rms_percent"]:.2f} % / {figures["no_jitter_test_rms_percent"]:.2f} %.
The linear least-squares map on the same rows:
{figures["linear_train_rms_percent"]:.2f} % / {figures["linear_test_rms_percent"]:.2f} %.
Tracking of the Cartesian commands (executed vs commanded, {track["commands"]} capped
commands): mean {track["position_mm_mean"] * 1e3:.2f} µm,
max {track["position_mm_max"] * 1e3:.2f} µm, rotation mean {track["rotation_deg_mean"]:.2g}°.
"""
    )
    report.figure(
        figure_training(arrays["history"]), "training", "Training curve (WH §III: CG, 280 it.)"
    )
    report.table(
        ["", "paper (one run)", f"ours ({figures['starts']} starts)"],
        [
            ["mean image error after 50 steps (px)", 0.37, figures["image_error_px_mean"]],
            ["mean range error after 50 steps (mm)", 0.08, figures["range_error_mm_mean"]],
            ["converged", "1/1", f"{figures['converged_fraction']:.0%}"],
            [
                "image error, noise-free, after 50 steps (px)",
                "–",
                figures["image_error_px_noise_free"],
            ],
            [
                "range error, noise-free, after 50 steps (mm)",
                "–",
                figures["range_error_mm_noise_free"],
            ],
            ["new goal: image error (px)", "–", figures["new_goal_image_error_px_mean"]],
            ["new goal: range error (mm)", "–", figures["new_goal_range_error_mm_mean"]],
        ],
        "Headline figures (noise on unless said otherwise)",
    )
    report.table(
        ["feature", "ΔX start", "ΔY start", "Δd start", "ΔX conv.", "ΔY conv.", "Δd conv."],
        table_ii_rows(arrays),
        f"WH Table II, ours as the mean over {figures['starts']} starts (the paper's one run in "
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
        f"WH Table II for every method on the same {figures['starts']} starts (means over the "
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
            for k, v in figures["fault_demos"].items()
        ],
        "Faults with and without the guard",
    )
    return figures
