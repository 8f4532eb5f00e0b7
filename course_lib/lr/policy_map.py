"""What the SRC has learned, as pictures over the hand image (LR §V, §VI-A).

The SRC's state is s = (ι_x^H, ι_y^H, θ0, τ_z, v_x, v_y). Holding the base angle θ0, the tool
height τ_z and the velocity fixed, the greedy action argmin_b Q(s, b) and the value
min_b Q(s, b) (the predicted cost to go, 0.01 per step) become functions of the bowl's place in
the hand image: a quiver and a heat-map. The arrows are the image motion of the bowl that the
greedy direction causes, through the hand camera's image Jacobian measured in the cell (two
control periods from the pose above the bowl), so that they point where the bowl will move.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from course_lib.core import q_mlp, validate
from course_lib.lr.success import THETA
from course_lib.lr.types import Cell

A_Z_COLOURS = ListedColormap(["tab:blue", "black", "tab:red"])  # a_z = −1, 0, +1


@dataclass(frozen=True)
class PolicyMap:
    """The greedy action and the value of ``q`` on an n × n grid of hand-image points."""

    axis: np.ndarray  # (n,) ι values of the grid, both image axes
    base_angle: float  # θ0 (rad)
    height: float  # τ_z (m)
    greedy: np.ndarray  # (n, n) argmin_b Q, row i = ι_y axis[i], column j = ι_x axis[j]
    directions: np.ndarray  # (n, n, 3) the greedy (a_x, a_y, a_z)
    value: np.ndarray  # (n, n) min_b Q(s, b)


def policy_map(q: q_mlp.GreedyQ, base_angle: float, height: float, n: int = 15) -> PolicyMap:
    """Evaluate ``q`` at s = (ι_x, ι_y, base_angle, height, 0, 0) over ι ∈ [−1, 1]²."""
    if not callable(getattr(q, "all_actions", None)):
        raise validate.ArgumentTypeError(
            f"q must be a Q-function with all_actions(states) (q_mlp.GreedyQ), got {q!r}"
        )
    n = validate.count(n, "n", low=2)
    validate.real(base_angle, "base_angle")
    validate.real(height, "height")
    axis = np.linspace(-1.0, 1.0, n)
    gx, gy = np.meshgrid(axis, axis)
    states = np.column_stack(
        [
            gx.ravel(),
            gy.ravel(),
            np.full((gx.size, 2), (base_angle, height)),
            np.zeros((gx.size, 2)),
        ]
    )
    values = np.asarray(q.all_actions(states), float)
    greedy = values.argmin(axis=1)
    directions = np.asarray(q.actions, float)[greedy]
    shape = gx.shape
    return PolicyMap(
        axis,
        float(base_angle),
        float(height),
        greedy.reshape(shape),
        directions.reshape(*shape, 3),
        values.min(axis=1).reshape(shape),
    )


def image_motion(cell: Cell, bowl_xy: Sequence[float], height: float) -> tuple[float, np.ndarray]:
    """θ0 above the bowl at ``height`` and the hand image's motion per unit (a_x, a_y): a 2 × 2
    Jacobian from one control period along x and one along y, each from a fresh reset."""
    tool = (float(bowl_xy[0]), float(bowl_xy[1]), float(height))
    start = cell.reset(tool_xyz=tool, bowl_xy=bowl_xy)
    if start.hand is None:
        raise ValueError("the bowl is not visible from above it: no image Jacobian")
    columns = []
    for action in ((1, 0, 0), (0, 1, 0)):
        cell.reset(tool_xyz=tool, bowl_xy=bowl_xy)
        moved = cell.step(action).hand
        if moved is None:
            raise ValueError("the bowl left the hand image in one control period")
        columns.append(np.asarray(moved, float) - np.asarray(start.hand, float))
    return float(start.theta0), np.column_stack(columns)


def plot_policy_maps(
    maps: Sequence[PolicyMap],
    jacobians: Sequence[np.ndarray],
    predictor: Any,
    threshold: float = THETA,
    panel_inches: float = 3.6,
):
    """Per height (columns): the greedy action as arrows of the bowl's image motion, coloured by
    a_z (top), and min_b Q as a heat-map (bottom); green: where σ(ι^H) ≥ ``threshold``."""
    if not maps or len(maps) != len(jacobians):
        raise ValueError("give one Jacobian per map, and at least one map")
    fine = np.linspace(-1, 1, 101)
    fx, fy = np.meshgrid(fine, fine)
    sigma = np.asarray(predictor(np.column_stack([fx.ravel(), fy.ravel()])), float)
    sigma = sigma.reshape(fx.shape)
    vmax = max(float(m.value.max()) for m in maps)
    vmin = min(float(m.value.min()) for m in maps)
    fig, axes = plt.subplots(
        2, len(maps), figsize=(panel_inches * len(maps) + 1.2, 2 * panel_inches), squeeze=False
    )
    for j, (m, jac) in enumerate(zip(maps, jacobians, strict=True)):
        top, bottom = axes[0, j], axes[1, j]
        gx, gy = np.meshgrid(m.axis, m.axis)
        motion = m.directions[..., :2] @ np.asarray(jac, float).T  # (n, n, 2) image motion
        length = np.linalg.norm(motion, axis=-1, keepdims=True)
        unit = np.divide(motion, length, out=np.zeros_like(motion), where=length > 0)
        top.contourf(fine, fine, sigma >= threshold, [0.5, 1.5], colors=["#c8e6c9"])
        arrows = top.quiver(
            gx, gy, unit[..., 0], unit[..., 1], m.directions[..., 2],
            cmap=A_Z_COLOURS, clim=(-1.5, 1.5), angles="xy", scale_units="xy", scale=9,
            pivot="mid", width=0.006, headwidth=4,
        )  # fmt: skip
        still = np.all(m.directions[..., :2] == 0, axis=-1)
        top.scatter(gx[still], gy[still], c=m.directions[..., 2][still], cmap=A_Z_COLOURS,
                    vmin=-1.5, vmax=1.5, s=12, marker="o")  # fmt: skip
        top.set_title(f"greedy action, τ_z = {100 * m.height:.0f} cm", fontsize=9)
        im = bottom.pcolormesh(m.axis, m.axis, m.value, cmap="viridis", vmin=vmin, vmax=vmax,
                               shading="nearest")  # fmt: skip
        bottom.contour(fine, fine, sigma, [threshold], colors="w", linewidths=1)
        bottom.set_title(f"min_b Q(s, b), τ_z = {100 * m.height:.0f} cm", fontsize=9)
        for ax in (top, bottom):
            ax.set(
                xlim=(-1.1, 1.1), ylim=(1.1, -1.1), xlabel="ι_x^H", ylabel="ι_y^H" if j == 0 else ""
            )
            ax.set_aspect("equal")
    bar = fig.colorbar(arrows, ax=axes[0].tolist(), label="a_z", shrink=0.8, ticks=[-1, 0, 1])
    bar.ax.set_yticklabels(["down", "level", "up"])
    fig.colorbar(im, ax=axes[1].tolist(), label="predicted cost to go", shrink=0.8)
    return fig


def plot_kept_policies(
    successes: Sequence[int], mean: int, tested: int, highlight: int | None = None
):
    """Grasps of each kept Q-function's greedy policy on the same starts, beside the policy of
    their mean Q (LR §VI-D: policies fluctuate between iterations); ``highlight``: one member,
    e.g. LR's choice."""
    counts = np.asarray(successes, dtype=int)
    if counts.ndim != 1 or not counts.size:
        raise ValueError("successes must list at least one policy's count")
    if int(tested) < 1 or counts.max() > tested or int(mean) > tested:
        raise ValueError(f"counts must lie in 0..tested ({tested})")
    k = np.arange(counts.size)
    colours = ["C1" if i == highlight else "C0" for i in k]
    fig, ax = plt.subplots(figsize=(0.32 * counts.size + 2.5, 3.0))
    ax.bar(k, counts, color=colours)
    ax.bar(counts.size + 1, int(mean), color="C2")
    ax.axhline(int(tested), c="0.5", ls="--", lw=0.8)
    ax.set_xticks([*k, counts.size + 1], [*map(str, k), "mean"], fontsize=7)
    ax.set(
        xlabel="kept Q-function (member)",
        ylabel=f"grasped (of {int(tested)})",
        ylim=(0, tested + 0.5),
    )
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig
