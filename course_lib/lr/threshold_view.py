"""The rule σ(ι^H) ≥ θ over the hand image (LR §VI-A): where the SRC would close the fingers for
a threshold θ, beside the held-out grasp tests and the rule's precision and recall on them.
Drawing one θ takes milliseconds (σ is evaluated once on a grid), so a slider can re-plot it."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np

from course_lib.lr import success


def plot_threshold(
    ax,
    axis: np.ndarray,
    sigma_map: np.ndarray,
    points: np.ndarray,
    grasped: np.ndarray,
    sigma_points: np.ndarray,
    theta: float,
) -> tuple[float, float]:
    """Shade σ ≥ θ on ``sigma_map`` (over ``axis`` × ``axis``), mark the tests at ``points``
    (grasped: +, failed: ·) and title the panel with the rule's precision and recall on them;
    returns (precision, recall)."""
    sigma_map = np.asarray(sigma_map, float)
    if sigma_map.shape != (len(axis), len(axis)):
        raise ValueError(f"sigma_map must be {len(axis)} × {len(axis)}, got {sigma_map.shape}")
    precision, recall = success.precision_recall(sigma_points, grasped, theta)
    grasped = np.asarray(grasped, bool)
    points = np.asarray(points, float)
    ax.contourf(axis, axis, sigma_map >= theta, [0.5, 1.5], colors=["#c8e6c9"])
    if sigma_map.min() < theta <= sigma_map.max():
        ax.contour(axis, axis, sigma_map, [theta], colors="g", linewidths=1)
    ax.scatter(*points[grasped].T, s=10, c="k", marker="+", label="grasped")
    ax.scatter(*points[~grasped].T, s=3, c="dimgrey", label="failed")
    ax.set(xlim=(-1, 1), ylim=(1, -1), xlabel="ι_x^H", ylabel="ι_y^H")
    ax.set_aspect("equal")
    ax.set_title(f"θ = {theta:g}: precision {precision:.2f}, recall {recall:.2f}", fontsize=9)
    return precision, recall


def plot_thresholds(
    axis: np.ndarray,
    sigma_map: np.ndarray,
    points: np.ndarray,
    grasped: np.ndarray,
    sigma_points: np.ndarray,
    thetas: Sequence[float],
    panel_inches: float = 3.2,
):
    """:func:`plot_threshold` for several θ side by side (a slider's static fallback)."""
    if not len(thetas):
        raise ValueError("give at least one threshold")
    fig, axes = plt.subplots(
        1, len(thetas), figsize=(panel_inches * len(thetas), panel_inches + 0.3), squeeze=False
    )
    for ax, theta in zip(axes[0], thetas, strict=True):
        plot_threshold(ax, axis, sigma_map, points, grasped, sigma_points, float(theta))
    axes[0, 0].legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    return fig
