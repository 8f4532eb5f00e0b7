"""LR's figures recreated from the results of the full runs (Chapters 07–08, the reports):
Fig. 6, the times per grasp, pursuit and robustness (LR §VIII), and the probes of Fig. 6 and of
the hand-over rules."""

from __future__ import annotations

import numpy as np

from course_lib.core import papers
from course_lib.lr.activation import ACTIVATION
from course_lib.lr.probes import CONDITIONS, MODES


def figure_fig6(lrc_res: dict):
    """LR Fig. 6 recreated: max_i |ι_i^H| after the LRC move over the object grid; histogram."""
    import matplotlib.pyplot as plt

    xy = np.asarray(lrc_res["grid_bowl_xy"])
    d = np.array([np.nan if v is None else v for v in lrc_res["hand_distance"]])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.6), gridspec_kw={"width_ratios": [1.6, 1]})
    sc = ax.scatter(
        100 * xy[:, 0], 100 * xy[:, 1], c=d, cmap="viridis", vmin=0, vmax=1, s=90, marker="s"
    )
    lost = ~np.isfinite(d)
    if lost.any():
        ax.scatter(
            100 * xy[lost, 0], 100 * xy[lost, 1], marker="x", c="r", s=60, label="not visible"
        )
        ax.legend(loc="upper right", fontsize=8)
    fig.colorbar(sc, ax=ax, label=r"$\max_i |\iota_i^H|$ after the LRC move")
    ax.set(xlabel="object x (cm, long side)", ylabel="object y (cm)", aspect="equal")
    ax.set_title("(a) distance from the hand-image centre", fontsize=10)
    bx.hist(d[np.isfinite(d)], bins=np.linspace(0, 1, 21), color="0.4")
    bx.axvline(ACTIVATION, color="r", ls="--", label=f"activation limit {ACTIVATION}")
    bx.axvline(
        papers.LR["lrc_max_hand_distance"],
        color="C1",
        ls=":",
        label=f"LR's peak {papers.LR['lrc_max_hand_distance']}",
    )
    bx.set(xlabel=r"$\max_i |\iota_i^H|$", ylabel="object positions")
    bx.set_title("(b) histogram", fontsize=10)
    bx.legend(fontsize=8)
    fig.tight_layout()
    return fig


def figure_times(comb: dict):
    """Time from first motion to finger closure: combined system, oracle, the paper's figures."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4))
    bins = np.linspace(
        0, max([*comb["combined"]["times_s"], *comb["oracle"]["times_s"], 6.0]) + 0.5, 30
    ).tolist()
    ax.hist(comb["combined"]["times_s"], bins=bins, alpha=0.7, label="combined (LRC → SRC)")
    ax.hist(comb["oracle"]["times_s"], bins=bins, alpha=0.7, label="oracle (true position)")
    ax.axvline(
        papers.LR["combined_mean_time_s"],
        color="k",
        ls="--",
        label=f"LR: {papers.LR['combined_mean_time_s']} s",
    )
    ax.axvline(
        papers.LR["human_mean_time_s"],
        color="k",
        ls=":",
        label=f"human, joystick: {papers.LR['human_mean_time_s']} s",
    )
    ax.set(xlabel="time from first motion to finger closure (simulated s)", ylabel="grasps")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def rate_plot(ax, keys: list[str], summaries: list[dict], scale: float = 1.0) -> None:
    """Success rate per setting (``keys`` as numbers × ``scale``) with 95 % Wilson intervals."""
    x = np.array([float(k) for k in keys]) * scale
    rate = np.array([s["success_rate"] for s in summaries])
    ci = np.array([s["success_ci95"] for s in summaries])
    ax.errorbar(x, rate, yerr=[rate - ci[:, 0], ci[:, 1] - rate], marker="o", capsize=3)
    ax.axhline(0.95, color="r", ls="--", lw=1, label="95 %")
    ax.set_ylim(-0.02, 1.05)
    ax.set_ylabel("success rate (95 % Wilson CI)")


def figure_pursuit(comb: dict):
    """Success rate per turntable radius (LR §VIII-A, Fig. 7's setting)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.4))
    keys = list(comb["pursuit"])
    rate_plot(ax, keys, [comb["pursuit"][k] for k in keys], scale=100)
    ax.set_xlabel("turntable radius (cm); 10 cm ≈ 2.1 cm/s")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def figure_robustness(comb: dict):
    """Success rate per table-camera rotation and per image-noise level (LR §VIII-B)."""
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.4))
    keys = list(comb["robust"])
    rate_plot(ax, keys, [comb["robust"][k] for k in keys])
    x = [float(k) for k in keys]
    ax.plot(
        x, [comb["robust"][k]["activation_rate"] for k in keys], "s--", ms=4, label="SRC activated"
    )
    ax.axvline(
        papers.LR["robust_max_camera_error_deg"],
        color="C1",
        ls=":",
        label=f"LR: {papers.LR['robust_max_camera_error_deg']}°",
    )
    ax.set_xlabel("table-camera rotation after training (°, 8 directions)")
    ax.legend(fontsize=8)
    keys = list(comb["noise"])
    rate_plot(bx, keys, [comb["noise"][k] for k in keys])
    bx.set_xlabel("image noise σ (normalised image units, both cameras)")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------- the section


def figure_fig6_probes(fig6: dict):
    """Fig. 6's range (min–max, median) against the LRC's bias and against its training pairs."""
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 3.6))
    for axis, key, scale, label in [
        (ax, "bias_cm", 1.0, "injected LRC bias (cm, 8 fixed directions)"),
        (bx, "train_pairs", 1.0, "LRC training pairs (random subsets of the sweep)"),
    ]:
        items = fig6[key]
        x = np.array([float(k) for k in items]) * scale
        med = np.array([v["median"] for v in items.values()])
        lo = np.array([v["min"] for v in items.values()])
        hi = np.array([np.inf if v["max"] is None else v["max"] for v in items.values()])
        hi_plot = np.minimum(hi, 1.2)
        axis.errorbar(
            x, med, yerr=[med - lo, hi_plot - med], fmt="o", capsize=4, label="median, min–max"
        )
        axis.axhline(ACTIVATION, color="r", ls="--", label=f"activation limit {ACTIVATION}")
        axis.axhline(
            papers.LR["lrc_max_hand_distance"],
            color="C1",
            ls=":",
            label=f"LR's peak {papers.LR['lrc_max_hand_distance']}",
        )
        axis.set(xlabel=label, ylabel=r"$\max_i |\iota_i^H|$ after the LRC move", ylim=(0, 1.25))
        if key == "train_pairs":
            axis.set_xscale("log")
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return fig


def figure_handover(hand: dict):
    """Success (pooled, Wilson 95 %) of the two hand-over rules per condition."""
    import matplotlib.pyplot as plt

    pooled = hand["pooled"]
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    for j, mode in enumerate(MODES):
        rate = np.array([pooled[c][mode]["success_rate"] for c in CONDITIONS])
        ci = np.array([pooled[c][mode]["success_ci95"] for c in CONDITIONS])
        x = np.arange(len(CONDITIONS)) + (j - 0.5) * 0.2
        ax.errorbar(
            x, rate, yerr=[rate - ci[:, 0], ci[:, 1] - rate], fmt="o", capsize=4, label=mode
        )
    ax.set_xticks(range(len(CONDITIONS)), CONDITIONS)
    ax.set(ylabel="success rate (95 % Wilson CI)", ylim=(0, 1.05))
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------- the section
