"""Chapter 04's servo figures from a run's arrays (``wh_profiles.npz``; WH Fig. 5, §III):
the error profiles over all starts and for the first, the network's training curve, and the
MLP against the baselines."""

from __future__ import annotations

import numpy as np

from course_lib.core.papers import WH as PAPER


def _observed(err: np.ndarray) -> np.ndarray:
    """Columns up to the last step any run reached (runs stop at different steps)."""
    seen = np.flatnonzero(np.isfinite(err).any(0))
    return err[:, : seen[-1] + 1] if len(seen) else err[:, :1]


def figure_profiles(arrays: dict, steps: int = 60):
    """WH Fig. 5 over all starts: mean image error (a) and mean range error (b) per step."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    for ax, key, unit, paper in (
        (axes[0], "image_error", "px", PAPER["image_error_px"]),
        (axes[1], "range_error", "mm", PAPER["range_error_mm"]),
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
    ax.axhline(PAPER["train_rms_percent"], color="k", ls="--", lw=1, label="paper: 4 %")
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
