"""The WH cell's panels for an animation (:func:`course_lib.sim.animation.animate_run`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from course_lib.sim.animation import CameraView, blob_features
from course_lib.wh import cell as wh


def wh_views(cell: Any, s_goal: np.ndarray | None = None, scene: int = 220) -> list[CameraView]:
    """The WH cell's overview and its stereo hand cameras with the blobs found; ``s_goal``
    (the 12-D goal pattern) draws the reference blobs as rings."""
    w, h = cell.config.width, cell.config.height
    ref = None if s_goal is None else np.asarray(s_goal, float)[wh.IMAGE].reshape(2, 2, 2)
    hands = [
        CameraView(
            name,
            w,
            h,
            f"{side} hand camera",
            blob_features(cell.blob_config),
            None if ref is None else ref[k],
        )
        for k, (name, side) in enumerate(zip(wh.CAMERAS, ("left", "right"), strict=True))
    ]
    return [CameraView("overview", scene, scene * 3 // 4, "the arm"), *hands]
