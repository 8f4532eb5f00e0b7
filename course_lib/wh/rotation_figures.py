"""Chapter 01's figures: parameters along motions through the references, the probe, learning."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

from course_lib.core import rotations as rot
from course_lib.wh.rotation_continuity import NEIGHBOURHOODS, PARAMETERISATIONS, parameter_path
from course_lib.wh.rotation_learning import Run

# One motion through each reference: C·exp(t·u), t in degrees. The directions are generic
# (not along a singular set): through pitch +90° the motion must change the pitch.
PATHS: dict[str, tuple[np.ndarray, tuple[float, float, float]]] = {
    "identity": (np.eye(3), (1.0, 0.5, 0.2)),
    "pitch ±90°": (rot.rpy_to_matrix([0.0, np.pi / 2, 0.0]), (0.3, 1.0, 0.2)),
    "180°": (rot.rotvec_to_matrix([0.0, 0.0, np.pi]), (0.2, 0.3, 1.0)),
}
PATH_TITLES = {
    "identity": "through the identity",
    "pitch ±90°": "through pitch +90°",
    "180°": "through 180° about z",
}


def plot_parameter_paths(half_width_deg: float = 5.0, n: int = 201, names=None):
    """Each parameter of each parameterisation along small motions through the references."""
    names = list(PARAMETERISATIONS) if names is None else list(names)
    t = np.linspace(-half_width_deg, half_width_deg, n)
    fig, axes = plt.subplots(
        len(names), 3, figsize=(11, 1.7 * len(names) + 0.8), sharex=True, squeeze=False
    )
    for j, nb in enumerate(NEIGHBOURHOODS):
        centre, direction = PATHS[nb]
        for i, name in enumerate(names):
            ax = axes[i, j]
            values = parameter_path(name, centre, direction, t)
            ax.plot(t, values, lw=1.2, label=PARAMETERISATIONS[name].components)
            ax.axvline(0, color="0.7", lw=0.8, ls=":")
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel(f"{PARAMETERISATIONS[name].label}\n(rad / –)", fontsize=8)
                ax.legend(fontsize=6, ncol=3 if values.shape[1] > 4 else 1, loc="upper left")
            if i == 0:
                ax.set_title(PATH_TITLES[nb], fontsize=10)
            if i == len(names) - 1:
                ax.set_xlabel("motion t (deg)")
    fig.suptitle("Parameters along C·exp(t·u) (WH Table I: where do they jump?)", fontsize=11)
    fig.tight_layout()
    return fig


def plot_probe(probe: Mapping[str, Mapping[str, float]], threshold: float):
    """Largest difference quotient per parameterisation and neighbourhood (log colour)."""
    names = list(probe)
    ratios = np.array([[probe[n][nb] for nb in NEIGHBOURHOODS] for n in names])
    fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(names) + 1.5))
    im = ax.imshow(np.log10(ratios), cmap="magma_r", vmin=-0.5, vmax=3, aspect="auto")
    for i in range(len(names)):
        for j in range(len(NEIGHBOURHOODS)):
            mark = " ✘" if ratios[i, j] > threshold else ""
            ax.text(j, i, f"{ratios[i, j]:.3g}{mark}", ha="center", va="center", fontsize=9,
                    color="white" if ratios[i, j] > 100 else "black")  # fmt: skip
    ax.set_xticks(range(len(NEIGHBOURHOODS)), [f"near {nb}" for nb in NEIGHBOURHOODS])
    ax.set_yticks(range(len(names)), [PARAMETERISATIONS[n].label for n in names])
    fig.colorbar(im, ax=ax, label="log₁₀ max ‖Δp‖ / angle (1/rad)")
    ax.set_title(f"Discontinuity probe (✘: ratio > {threshold:g})", fontsize=10)
    fig.tight_layout()
    return fig


def plot_learning(runs: Sequence[Run], bins_deg: float = 15.0):
    """(a) mean geodesic test error per parameterisation and range; (b) for the largest range,
    the error against the size of the test motion."""
    names = list(dict.fromkeys(r.name for r in runs))
    ranges = sorted({r.range_deg for r in runs})
    by = {(r.name, r.range_deg): r for r in runs}
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    width = 0.8 / len(ranges)
    x = np.arange(len(names))
    for k, rg in enumerate(ranges):
        a.bar(x + (k - (len(ranges) - 1) / 2) * width, [by[n, rg].mean_deg for n in names],
              width, label=f"motions ≤ {rg:g}°")  # fmt: skip
    a.set_xticks(x, [PARAMETERISATIONS[n].label for n in names], rotation=30, ha="right")
    a.set_yscale("log")
    a.set_ylabel("mean geodesic test error (deg)")
    a.set_title("(a) the same MLP, one output per parameterisation", fontsize=10)
    a.legend()
    a.grid(axis="y", alpha=0.3)
    big = ranges[-1]
    edges = np.arange(0, big + bins_deg, bins_deg)
    centres = 0.5 * (edges[:-1] + edges[1:])
    for n in names:
        r = by[n, big]
        idx = np.clip(np.digitize(r.test_angles_deg, edges) - 1, 0, len(centres) - 1)
        mean = [
            r.errors_deg[idx == i].mean() if np.any(idx == i) else np.nan
            for i in range(len(centres))
        ]
        b.plot(centres, mean, marker="o", ms=3, label=PARAMETERISATIONS[n].label)
    b.set_yscale("log")
    b.set_xlabel("rotation angle of the test motion (deg)")
    b.set_ylabel("mean geodesic test error (deg)")
    b.set_title(f"(b) where the errors are, motions ≤ {big:g}°", fontsize=10)
    b.legend(fontsize=8, ncol=2)
    b.grid(alpha=0.3)
    fig.tight_layout()
    return fig
