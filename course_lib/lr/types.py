"""What the LR code needs of a cell and of an observation, as :class:`typing.Protocol`\\ s.

The controllers, the grasp tests and the experiments run on :class:`course_lib.lr.cell.JacoCell`
and, in the tests, on small stand-ins (``tests/jaco_fake.py``) that share no base class with it:
these protocols name the shared interface, so a signature says "a cell" instead of ``Any``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from course_lib.lr.config import GraspOutcome, JacoConfig


class HandObservation(Protocol):
    """One control period's view (LR §VI-A, §VII): the hand- and table-camera points (None:
    not seen) and the tool position (working-area frame, m)."""

    hand: np.ndarray | None
    table: np.ndarray | None
    tool: np.ndarray
    theta0: float

    def src_state(self) -> np.ndarray:
        """The SRC's state (ι_x^H, ι_y^H, θ0, τ_z, v_x, v_y)."""
        ...


class Cell(Protocol):
    """A reaching-and-grasping cell as the LR controllers and experiments drive it."""

    @property
    def config(self) -> JacoConfig: ...

    @property
    def time(self) -> float: ...

    @property
    def tool_position(self) -> np.ndarray: ...

    @property
    def bowl_position(self) -> np.ndarray: ...

    @property
    def tool_rotation(self) -> np.ndarray: ...

    @property
    def render_table(self) -> bool: ...

    def reset(
        self,
        tool_xyz: ArrayLike | None = None,
        bowl_xy: ArrayLike | None = None,
        rng: np.random.Generator | None = None,
    ) -> HandObservation: ...

    def step(self, action: ArrayLike) -> HandObservation: ...

    def move_to(
        self, tool_xyz: ArrayLike, max_time: float | None = None, tol: float = 0.002
    ) -> HandObservation: ...

    def observe(self) -> HandObservation: ...

    def grasp_test(self) -> GraspOutcome: ...

    def set_bowl_xy(self, bowl_xy: ArrayLike) -> None: ...

    def rotate_table_camera(self, axis: str, degrees: float) -> None: ...

    def reset_table_camera(self) -> None: ...
