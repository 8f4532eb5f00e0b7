"""The Jaco cell's cameras (LR §III): the hand and table sensor cameras, and overview pictures.

The sensor cameras draw round shapes with fewer facets (3× faster under llvmpipe), and the hand
camera leaves out the arm links behind it; an overview picture has shadows, for looking at the
cell. Each camera holds an OpenGL context until :meth:`CellCameras.close`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from course_lib.lr.config import ARM_LINK_GROUP, JacoConfig
from course_lib.sim.render import Camera


def sensor_camera(model: mujoco.MjModel, name: str, size: tuple[int, int]) -> Camera:
    """A sensor camera drawing round shapes with fewer facets (3× faster under llvmpipe)."""
    quality = model.vis.quality
    saved = quality.numslices, quality.numstacks, quality.numquads
    quality.numslices, quality.numstacks, quality.numquads = 12, 4, 1
    try:
        return Camera(model, name, *size)
    finally:
        quality.numslices, quality.numstacks, quality.numquads = saved


class CellCameras:
    """The cameras of one cell's model; the table camera is opened when first rendered unless
    ``render_table``."""

    def __init__(self, model: mujoco.MjModel, config: JacoConfig, render_table: bool):
        self.model, self.config = model, config
        self.hand = sensor_camera(model, "hand", config.hand_camera)
        self.hand_view = mujoco.MjvOption()  # the hand camera skips the links behind it
        self.hand_view.geomgroup[ARM_LINK_GROUP] = 0
        self.table = sensor_camera(model, "table", config.table_camera) if render_table else None
        self.overviews: dict[tuple, Camera] = {}

    def render(self, camera: str, data: mujoco.MjData) -> np.ndarray:
        """RGB image of the 'hand' or 'table' sensor camera."""
        if camera == "hand":
            renderer = self.hand.renderer
            renderer.update_scene(data, camera="hand", scene_option=self.hand_view)
            return renderer.render()
        if camera == "table":
            if self.table is None:
                self.table = sensor_camera(self.model, "table", self.config.table_camera)
            return self.table.render(data)
        raise ValueError(f"camera must be 'hand' or 'table', got {camera!r}")

    def overview(self, data: mujoco.MjData, camera: str, width: int, height: int) -> np.ndarray:
        """A picture with shadows for looking at the cell (not a sensor)."""
        key = (camera, width, height)
        if key not in self.overviews:
            self.overviews[key] = Camera(self.model, camera, width, height, sensor=False)
        return self.overviews[key].render(data)

    def close(self) -> None:
        """Free the renderers' OpenGL contexts."""
        for cam in [self.hand, self.table, *self.overviews.values()]:
            if cam is not None:
                cam.close()
        self.overviews.clear()
