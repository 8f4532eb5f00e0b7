"""Headless MuJoCo rendering for sensor cameras and overview pictures.

``MUJOCO_GL`` is read when mujoco is first imported; :mod:`course_lib` sets it to ``egl`` unless
you chose otherwise. Sensor cameras render with shadows, reflections and skybox off (~1 ms a
frame instead of ~40 ms on the course's 2-core machine).
"""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

from course_lib.core import validate  # noqa: E402


class RenderingUnavailable(RuntimeError):
    """No headless OpenGL backend could be started."""


_HINT = (
    "MuJoCo could not open a headless OpenGL context with MUJOCO_GL={gl!r} ({err}). "
    "Install Mesa's EGL (Debian: libegl1 libgl1-mesa-dri) or OSMesa (libosmesa6) and set "
    "MUJOCO_GL=egl or MUJOCO_GL=osmesa before importing course_lib. MuJoCo reads MUJOCO_GL "
    "when it is first imported: import course_lib before mujoco (a GLFW error usually means "
    "mujoco was imported first, without MUJOCO_GL, on a machine without a display)."
)


class Camera:
    """An offscreen renderer bound to one named camera of a model.

    ``sensor=True`` turns shadows, reflections and skybox off (fast sensor images);
    ``sensor=False`` keeps them (nicer overview pictures).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        camera: str | int,
        width: int,
        height: int,
        sensor: bool = True,
    ):
        if (
            isinstance(camera, str)
            and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0
        ):
            raise ValueError(f"model has no camera named {camera!r}")
        width, height = (
            validate.count(width, "width", low=1),
            validate.count(height, "height", low=1),
        )
        buffer = (int(model.vis.global_.offwidth), int(model.vis.global_.offheight))
        if width > buffer[0] or height > buffer[1]:
            raise ValueError(
                f"width × height {width} × {height} exceeds the model's offscreen framebuffer "
                f"{buffer[0]} × {buffer[1]} (<global offwidth offheight> in its XML)"
            )
        try:
            self.renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # the backend's own error types vary
            raise RenderingUnavailable(
                _HINT.format(gl=os.environ.get("MUJOCO_GL"), err=exc)
            ) from exc
        self.camera, self.width, self.height = camera, width, height
        if sensor:
            flags = self.renderer.scene.flags
            flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """RGB image, uint8, shape (height, width, 3)."""
        self.renderer.update_scene(data, camera=self.camera)  # keeps the scene flags
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()
