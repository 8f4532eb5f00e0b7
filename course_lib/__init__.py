"""course_lib: the tested library behind the neural visual servoing course.

Importing it sets headless-rendering defaults before anything imports MuJoCo, so a notebook's
first ``import course_lib`` is enough: ``MUJOCO_GL=egl``, and ``LP_NUM_THREADS=0`` so that
Mesa's llvmpipe rasterises small sensor images in the calling thread (handing 80 × 60 tiles to
worker threads costs more than it saves, far more on a busy machine; read when the first OpenGL
context is made).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "0")

__version__ = "0.1.0"


def _register_envs() -> None:
    """Register the Gymnasium environments by name only (their modules load on gymnasium.make)."""
    from gymnasium.envs.registration import register, registry

    if "course_lib/JacoGrasp-v0" not in registry:
        register(id="course_lib/JacoGrasp-v0", entry_point="course_lib.lr.env:make")


_register_envs()
