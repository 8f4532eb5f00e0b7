"""The Jaco cell's panels for an animation (:func:`course_lib.sim.animation.animate_run`)."""

from __future__ import annotations

import mujoco

from course_lib.lr import config as jaco
from course_lib.lr.cell import JacoCell
from course_lib.sim.animation import CameraView, bowl_feature


def jaco_views(
    cell: JacoCell, scene: str = "overview", table: bool = False, size: int = 220
) -> list[CameraView]:
    """The Jaco cell's ``scene`` camera, its hand camera (as the SRC sees it, bowl marked) and,
    with ``table``, the table camera."""
    hidden = mujoco.MjvOption()
    hidden.geomgroup[jaco.ARM_LINK_GROUP] = 0  # the hand camera does not draw the links
    find = bowl_feature(cell.config.colour)
    views = [
        CameraView(scene, size, size * 3 // 4, f"{scene} camera"),
        CameraView("hand", *cell.config.hand_camera, "hand camera", find, option=hidden),
    ]
    if table:
        views.append(CameraView("table", *cell.config.table_camera, "table camera", find))
    return views
