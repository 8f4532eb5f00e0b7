"""A table-camera error seen from the LRC's side (LR §VIII-B): tilt the camera after training,
see where the bowl appears in its image, where the LRC then sends the tool, and whether the bowl
still lies in the SRC's activation area around that target. One tilt costs two table-camera
renders, so a slider can re-plot it."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from course_lib.lr import combined


@dataclass(frozen=True)
class Tilt:
    """The table camera before and after a tilt, and the LRC's targets from each view."""

    degrees: float
    image: np.ndarray  # the tilted camera's image
    point_before: np.ndarray  # (ι_x^T, ι_y^T) untilted
    point_after: np.ndarray  # the same bowl seen by the tilted camera
    target_before: np.ndarray  # LRC tool target (x, y) (m) from the untilted view
    target_after: np.ndarray  # from the tilted view


def tilt(cell: Any, lrc: Any, degrees: float, axis: Sequence[float] = (1.0, 0.0, 0.0)) -> Tilt:
    """Observe the bowl with the table camera, tilted by ``degrees`` about ``axis`` (its own
    frame) and not; the camera is put back afterwards and the cell's physics is not touched."""
    before = cell.observe()
    combined.rotate_table_camera(cell, np.asarray(axis, dtype=float), degrees)
    try:
        after = cell.observe()
    finally:
        cell.reset_table_camera()
    if before.table is None or after.table is None:
        raise ValueError(f"the table camera does not see the bowl (tilt {degrees}°)")
    return Tilt(
        float(degrees),
        after.table_image,
        np.asarray(before.table, float),
        np.asarray(after.table, float),
        np.asarray(lrc.target(before.table), float)[:2],
        np.asarray(lrc.target(after.table), float)[:2],
    )


def hands_over(t: Tilt, bowl_xy: Sequence[float], extent: Mapping[str, float]) -> bool:
    """Whether the bowl lies in the activation area around the tilted target (``extent``: how
    far the bowl may lie from the tool along ±x, ±y, :func:`long_range.activation_extent`)."""
    dx, dy = np.asarray(bowl_xy, float)[:2] - t.target_after
    return bool(-extent["-x"] <= dx <= extent["+x"] and -extent["-y"] <= dy <= extent["+y"])


def plot_tilts(
    tilts: Sequence[Tilt],
    bowl_xy: Sequence[float],
    extent: Mapping[str, float],
    bowl_radius: float,
    panel_inches: float = 3.0,
):
    """Per tilt (columns): the tilted table image with the bowl's point before (cyan ring) and
    after (yellow cross), and a top view of the bowl, both targets and the activation area
    around the tilted one (green: the SRC can take over; red: it cannot). An extent that
    :func:`long_range.activation_extent` capped at its reach is a lower bound."""
    if not tilts:
        raise ValueError("give at least one Tilt")
    missing = {"+x", "-x", "+y", "-y"} - set(extent)
    if missing:
        raise ValueError(f"extent lacks {sorted(missing)}")
    bowl = 100 * np.asarray(bowl_xy, float)[:2]
    fig, axes = plt.subplots(
        2, len(tilts), figsize=(panel_inches * len(tilts), 2 * panel_inches), squeeze=False
    )
    for j, t in enumerate(tilts):
        img, top = axes[0, j], axes[1, j]
        h, w = t.image.shape[:2]
        img.imshow(t.image, interpolation="nearest")
        for p, style in ((t.point_before, dict(s=80, facecolors="none", edgecolors="cyan")),
                         (t.point_after, dict(s=60, marker="+", c="yellow"))):  # fmt: skip
            img.scatter((p[0] + 1) * w / 2 - 0.5, (p[1] + 1) * h / 2 - 0.5, lw=1.5, **style)
        img.set(xticks=[], yticks=[], title=f"table camera tilted {t.degrees:g}°")
        ok = hands_over(t, bowl_xy, extent)
        x0, y0 = 100 * t.target_after
        box = plt.Rectangle(
            (x0 - 100 * extent["-x"], y0 - 100 * extent["-y"]),
            100 * (extent["-x"] + extent["+x"]),
            100 * (extent["-y"] + extent["+y"]),
            color="C2" if ok else "C3", alpha=0.2, label="activation area",
        )  # fmt: skip
        top.add_patch(box)
        top.add_patch(
            plt.Circle(
                (float(bowl[0]), float(bowl[1])),
                100 * bowl_radius,
                fill=False,
                color="C1",
                label="bowl",
            )
        )
        top.plot(*100 * t.target_before, "ko", ms=4, label="target, untilted")
        top.plot(*100 * t.target_after, "C3x", ms=8, mew=2, label="target, tilted")
        shift = 100 * np.linalg.norm(t.target_after - t.target_before)
        verdict = "hand-over" if ok else "no hand-over"
        top.set(xlabel="x (cm)", ylabel="y (cm)" if j == 0 else "", aspect="equal")
        top.set_title(f"target moved {shift:.1f} cm: {verdict}", fontsize=9)
        span = 100 * max(extent.values()) + shift + 3
        top.set_xlim(bowl[0] - span, bowl[0] + span)
        top.set_ylim(bowl[1] - span, bowl[1] + span)
    axes[1, 0].legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    return fig
