"""The Lampe–Riedmiller cell's settings and the records it returns (LR §III, §VI-A).

:class:`JacoConfig` holds the cell's geometry (working area, travel limits, cameras, bowl
positions), its control (period, speed) and the grasp test's parameters; :class:`Observation`,
:class:`GraspOutcome` and :class:`Snapshot` are what :class:`course_lib.lr.cell.JacoCell`
returns. Frames and units as in :mod:`course_lib.lr.cell` (metres, seconds, radians; every
``tool_xyz`` and ``bowl_xy`` in the working-area frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from course_lib.core import paths, validate
from course_lib.vision import colour

SCENE = paths.SIMS / "jaco_scene.xml"
N_ARM = 6  # arm joints; the three finger joints follow
ARM_LINK_GROUP = 1  # geom group of the arm's links (drawn by every camera but the hand's)
HIDDEN_GROUP = 3  # geom group of the bowl's collision shapes (drawn as one mesh instead)
# m, horizontal distance from the base axis the area may extend to: with the hand pointing down
# the IK reaches every point within 0.65 m at heights 0.05-0.25 m to 1 µm (0.70 m at 0.25 m
# leaves 9.5 mm); poses are checked exactly at reset (REACH_TOL)
MAX_REACH = 0.65
REACH_TOL = 1e-3  # m of IK position error above which a start pose counts as out of reach


def kinova_dir() -> Path:
    """The folder of dm-control's Kinova Jaco MJCF and meshes (in the installed package)."""
    import importlib.util

    spec = importlib.util.find_spec("dm_control")
    if spec is None or spec.origin is None:
        raise RuntimeError("dm-control is not installed: pip install -r environment.txt")
    return Path(spec.origin).parent / "third_party" / "kinova"


@dataclass(frozen=True)
class JacoConfig:
    """The cell's settings; LR's values where the paper gives them, ours (documented) elsewhere."""

    control_period: float = 0.1  # s, one action per 100 ms (LR §VI-A)
    speed: float = 0.05  # m/s of tool motion per action component (ours: 5 mm per period)
    area_size: tuple[float, float, float] = (0.35, 0.20, 0.20)  # m, x × y × z (LR §III)
    area_centre: tuple[float, float] = (0.0, 0.45)  # m, world xy of the area's centre (ours)
    area_floor: float = 0.05  # m, lowest tool height (just above the rim): z in 0.05 … 0.25
    # m the tool may travel past each end of the long side (ours: the outer rim zone of a bowl
    # at ±15 cm lies ≈ 7.5 cm beyond it, i.e. up to 5 cm outside the 35 cm area; LR are silent)
    travel_margin: float = 0.05
    start_height: float = 0.10  # m above the table at an episode's start (LR §VI-C)
    bowl_range: float = 0.15  # m, the bowl's x within ±0.15 (LR §III: 30 cm on the long side)
    bowl_positions: tuple[float, ...] = (-0.15, 0.0, 0.15)  # m, 15 cm apart (LR §VI-C)
    bowl_uniform: bool = False  # draw the bowl's x uniformly within ±bowl_range instead (ours)
    move_speed: float = 0.15  # m/s, top tool speed of move_to (the long-range moves, ours)
    hand_camera: tuple[int, int] = (80, 60)  # pixels (width, height) of the hand camera
    table_camera: tuple[int, int] = (80, 60)  # pixels of the table camera
    hand_camera_skew: float = 25.0  # deg off the approach direction (LR §III: more than 15°)
    hand_camera_fovy: float = 50.0  # deg, vertical field of view of the hand camera (ours)
    grasp_height: float = 0.055  # m, tool height to which a grasp test descends (ours)
    grasp_speed: float = 0.15  # m/s of the grasp test's descent and lift
    close_time: float = 1.0  # s the fingers get to close
    lift_height: float = 0.10  # m the grasp test lifts the hand (the cell notes: 10 cm)
    hold_time: float = 0.5  # s held at the top before the verdict
    success_lift: float = 0.05  # m the bowl must have risen at the end to count as grasped
    finger_open: float = 0.15  # rad, finger joint target when open (dm-control's lower limit)
    finger_closed: float = 1.35  # rad, target when closed (its upper limit)
    finger_torque: float = 1.0  # N·m, the finger servos' torque limit
    colour: colour.ColourRange = field(default_factory=colour.ColourRange)

    def __post_init__(self):
        positive = (
            "control_period speed move_speed start_height bowl_range grasp_speed close_time "
            "lift_height hold_time success_lift finger_torque hand_camera_fovy"
        )
        for name in positive.split():
            validate.positive(getattr(self, name), name)
        validate.reals(self.area_size, "area_size", 3, low=0.0, open_low=True)
        validate.reals(self.area_centre, "area_centre", 2)
        validate.real(self.travel_margin, "travel_margin", low=0.0, high=0.1)
        validate.real(
            self.area_floor, "area_floor", low=0.0, high=0.3, open_low=True, open_high=True
        )
        z_lo, z_hi = self.area_floor, self.area_floor + self.area_size[2]
        validate.real(self.start_height, "start_height", low=z_lo, high=z_hi)
        validate.real(
            self.grasp_height, "grasp_height", low=0.0, high=self.start_height, open_low=True
        )
        if self.bowl_range > self.area_size[0] / 2:
            raise ValueError("bowl_range must not exceed half the area's long side")
        if not isinstance(self.bowl_positions, tuple) or not self.bowl_positions:
            raise ValueError(
                f"bowl_positions must be a non-empty tuple, got {self.bowl_positions!r}"
            )
        validate.reals(
            self.bowl_positions,
            "bowl_positions",
            len(self.bowl_positions),
            low=-self.bowl_range,
            high=self.bowl_range,
        )
        validate.real(
            self.hand_camera_skew,
            "hand_camera_skew",
            low=15.0,
            high=60.0,
            open_low=True,
            open_high=True,
        )
        for name in ("hand_camera", "table_camera"):
            w, h = validate.counts(getattr(self, name), name, 2, low=1)
            if not (8 <= w <= 640 and 8 <= h <= 480):
                raise ValueError(f"{name} must be (width, height) within 8..640 × 8..480")
        validate.flag(self.bowl_uniform, "bowl_uniform")
        if not isinstance(self.colour, colour.ColourRange):
            raise validate.ArgumentTypeError(
                f"colour must be a colour.ColourRange, got {self.colour!r}"
            )
        validate.real(self.finger_open, "finger_open", low=0.0)
        validate.real(
            self.finger_closed, "finger_closed", low=self.finger_open, high=1.35, open_low=True
        )
        steps = self.control_period / 0.002
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError("control_period must be a multiple of the 2 ms physics step")
        horizontal = np.hypot(
            np.abs(self.area_centre[0]) + self.area_size[0] / 2 + self.travel_margin,
            np.abs(self.area_centre[1]) + self.area_size[1] / 2,
        )
        if horizontal > MAX_REACH:
            raise ValueError(
                f"area_centre {self.area_centre} with area_size {self.area_size} puts the area's "
                f"far corner {horizontal:.2f} m from the arm's base axis, out of its "
                f"{MAX_REACH} m reach"
            )

    @property
    def area_low(self) -> np.ndarray:
        """Lower corner of the working area (area frame, m)."""
        x, y, z = self.area_size
        return np.array([-x / 2, -y / 2, self.area_floor])

    @property
    def area_high(self) -> np.ndarray:
        """Upper corner of the working area (area frame, m)."""
        x, y, z = self.area_size
        return np.array([x / 2, y / 2, self.area_floor + z])

    @property
    def travel_low(self) -> np.ndarray:
        """Lower corner of the box the tool may move in: the area, ``travel_margin`` longer in x."""
        return self.area_low - np.array([self.travel_margin, 0.0, 0.0])

    @property
    def travel_high(self) -> np.ndarray:
        """Upper corner of the box the tool may move in (see :attr:`travel_low`)."""
        return self.area_high + np.array([self.travel_margin, 0.0, 0.0])

    @property
    def step(self) -> float:
        """m the tool moves per action component in one control period (``JacoCell.step``)."""
        return self.speed * self.control_period

    def random_start(self, rng: np.random.Generator) -> np.ndarray:
        """A start pose as LR §VI-C: the tool uniform over the area's x-y at ``start_height``."""
        lo, hi = self.area_low, self.area_high
        return np.array([*rng.uniform(lo[:2], hi[:2]), self.start_height])

    def random_bowl(self, rng: np.random.Generator) -> tuple[float, float]:
        """A bowl position on the long axis as LR §VI-C: one of ``bowl_positions``, each equally
        often; with ``bowl_uniform``, x uniform within ±``bowl_range`` (every position the
        controllers are tested at, not only three)."""
        if self.bowl_uniform:
            return float(rng.uniform(-self.bowl_range, self.bowl_range)), 0.0
        return float(rng.choice(self.bowl_positions)), 0.0


@dataclass
class Observation:
    """What the controllers see after a control period (LR §VI-A, §VII)."""

    hand: np.ndarray | None  # (ι_x^H, ι_y^H) in [−1, 1]², None if the bowl is not visible
    table: np.ndarray | None  # (ι_x^T, ι_y^T) in [−1, 1]², None if not visible or not rendered
    theta0: float  # base joint rotation θ0 (rad)
    tool: np.ndarray  # τ = (x, y, z), working-area frame (m)
    velocity: np.ndarray  # (v_x, v_y): mean tool velocity over the last period (m/s)
    hand_image: np.ndarray | None = None  # the hand camera's RGB image
    table_image: np.ndarray | None = None  # the table camera's RGB image (if rendered)

    def src_state(self) -> np.ndarray:
        """The short-range controller's state (ι_x^H, ι_y^H, θ0, τ_z, v_x, v_y) (LR §VI-A)."""
        if self.hand is None:
            raise ValueError("the bowl is not visible in the hand camera: no SRC state")
        return np.array([*self.hand, self.theta0, self.tool[2], *self.velocity])


@dataclass
class GraspOutcome:
    """The result of one grasp test in physics."""

    success: bool  # the bowl rose by more than success_lift and stayed up
    lift: float  # m the bowl's centre rose between the test's start and its end
    tool: np.ndarray  # tool position (area frame) where the test started
    bowl: np.ndarray  # bowl position (area frame) where the test started
    duration: float  # simulated seconds the test took


@dataclass
class Snapshot:
    """A saved state of the cell (MuJoCo state plus the controller's targets)."""

    state: np.ndarray
    command: np.ndarray
    q_target: np.ndarray
    fingers: float
    velocity: np.ndarray
    bowl_rest_z: float
