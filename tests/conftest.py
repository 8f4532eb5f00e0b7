"""Test-wide settings: headless rendering, no display, modest threads (also for nbmake kernels)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # must precede any mujoco import
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("PYDEVD_DISABLE_FILE_VALIDATION", "1")

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

settings.register_profile("course", deadline=None, max_examples=200)
settings.load_profile("course")


@pytest.fixture(scope="module")
def hand_cell():
    """A Jaco cell without the table camera (the short-range tasks need only the hand's)."""
    from course_lib.lr.cell import JacoCell

    with JacoCell(render_table=False) as c:
        yield c
