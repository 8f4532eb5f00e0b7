"""The Wei–Hirzinger multisensory servoing cell in MuJoCo (WH §III, Fig. 3–4).

A 6-axis arm (``sims/wh_cell.xml``) carries a gripper with a stereo pair of hand cameras and four
short-range range finders; in front of it stands the octagonal ORU with two dark blobs. The cell

- moves the gripper by *Cartesian motion commands*: a motion ``M = (roll, pitch, yaw, x, y, z)``
  (radians, metres) expressed in the current gripper frame ``tcp`` (x right, y down, z forward),
  ``T_new = T · T(M)`` with ``T(M) = [Rz(yaw)·Ry(pitch)·Rx(roll) | (x, y, z)]``; damped least
  squares on ``mj_jacSite`` turns the goal pose into joint targets, and the joints' position
  servos drive there in physics;
- reads the 12-D sensor vector of WH §III: the centroids of the two blobs in the left and the right
  image (x, y in pixels) and the four ranges (mm), with a noise model that is on by default;
- reports faults (a blob lost or merged, a range finder without a hit in its 0–30 mm active
  range) instead of a wrong reading: :meth:`WHCell.sense` raises :class:`SensorFault`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from course_lib.core import paths, rotations, validate
from course_lib.core.servo import SensorFault
from course_lib.sim import ik
from course_lib.sim.render import Camera
from course_lib.vision import blobs

MODEL_PATH = paths.SIMS / "wh_cell.xml"
CAMERAS = ("cam_left", "cam_right")
RANGE_SITES = ("rf1", "rf2", "rf3", "rf4")
BLOB_GEOMS = ("blob_left", "blob_right")
# the 12-D sensor vector (WH §III): 2 blobs × 2 cameras × (x, y) px, then 4 ranges in mm
SENSOR_LABELS = tuple(
    f"{c}{b}.{a}" for c in ("L", "R") for b in (1, 2) for a in ("x", "y")
) + tuple(f"d{k}" for k in range(1, 5))
IMAGE = slice(0, 8)
RANGE = slice(8, 12)


# ---------------------------------------------------------------- Cartesian motions


def motion_to_transform(motion) -> np.ndarray:
    """4×4 transform of ``M = (roll, pitch, yaw, x, y, z)``: R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    m = np.asarray(motion, dtype=float)
    if m.shape != (6,) or not np.all(np.isfinite(m)):
        raise ValueError(f"a motion must be 6 finite numbers (rpy rad, xyz m), got {motion!r}")
    T = np.eye(4)
    T[:3, :3] = rotations.rpy_to_matrix(m[:3])
    T[:3, 3] = m[3:]
    return T


def transform_to_motion(T) -> np.ndarray:
    """The motion ``(roll, pitch, yaw, x, y, z)`` of a 4×4 rigid transform."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"a transform must be 4×4, got shape {T.shape}")
    return np.concatenate([rotations.matrix_to_rpy(T[:3, :3]), T[:3, 3]])


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def motion_between(T_from: np.ndarray, T_to: np.ndarray) -> np.ndarray:
    """The motion, in the frame of ``T_from``, that brings ``T_from`` to ``T_to``."""
    return transform_to_motion(invert(T_from) @ T_to)


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(position distance in mm, rotation angle in degrees) between two poses."""
    dist = float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])) * 1e3
    angle = float(rotations.geodesic_angle(T_a[:3, :3], T_b[:3, :3]))
    return dist, math.degrees(angle)


# ---------------------------------------------------------------- configuration


@dataclass(frozen=True)
class NoiseModel:
    """Sensor noise added to every reading while ``enabled``."""

    enabled: bool = True
    image_px: float = 0.23  # σ of each image coordinate: WH §III's blob localisation spread
    range_mm: float = 0.02  # σ of each range reading (our choice: the paper gives none)
    range_quantum_mm: float = 1 / 48  # quantisation; Table II's Δd (0.125, 0.062, 0.041) fit it

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool | np.bool_):
            raise validate.ArgumentTypeError(f"enabled must be True or False, got {self.enabled!r}")
        for name in ("image_px", "range_mm", "range_quantum_mm"):
            validate.real(getattr(self, name), name, low=0.0)


@dataclass(frozen=True)
class WHCellConfig:
    """The cell's sensors and servo settings."""

    width: int = 160  # px, each hand camera
    height: int = 120  # px
    standoff_mm: float = 15.0  # front plate to ORU face at the reference pose
    range_max_mm: float = 30.0  # WH §III: active range 0-3 cm; beyond it: no hit
    settle_steps: int = 50  # physics steps (2 ms each) per motion command: a 100 ms period
    antialias: bool = False  # multisample the sensor images (sharper sub-pixel edges, slower)
    ik_damping: float = 1e-3  # λ of damped least squares (m, rad)
    ik_iterations: int = 20
    ik_tol: float = 1e-9  # stop when |Δ position| (m) and |Δ angle| (rad) are both below
    blob_threshold: float = 100.0  # grey level separating blob from face
    noise: NoiseModel = field(default_factory=NoiseModel)

    def __post_init__(self) -> None:
        for name in ("width", "height", "settle_steps", "ik_iterations"):
            validate.count(getattr(self, name), name, low=1)
        for name in ("range_max_mm", "ik_damping", "ik_tol"):
            validate.positive(getattr(self, name), name)
        validate.real(
            self.standoff_mm,
            "standoff_mm (must be below range_max_mm)",
            low=0.0,
            high=self.range_max_mm,
            open_low=True,
            open_high=True,
        )
        validate.real(
            self.blob_threshold,
            "blob_threshold",
            low=0.0,
            high=255.0,
            open_low=True,
            open_high=True,
        )
        if not isinstance(self.antialias, bool | np.bool_):
            raise validate.ArgumentTypeError(
                f"antialias must be True or False, got {self.antialias!r}"
            )
        if not isinstance(self.noise, NoiseModel):
            raise validate.ArgumentTypeError(f"noise must be a NoiseModel, got {self.noise!r}")


@dataclass(frozen=True)
class Reading:
    """One look of the multisensory gripper."""

    vector: np.ndarray  # (12,) the sensor vector S (NaN where a fault left no value)
    points: np.ndarray  # (2 cameras, 2 blobs, 2) image points in px, noise included
    ranges_mm: np.ndarray  # (4,) ranges in mm, noise included (NaN: no hit)
    faults: tuple[str, ...]  # empty when the reading is usable
    unguarded: np.ndarray  # (12,) what a servo without a fault guard would use

    @property
    def ok(self) -> bool:
        return not self.faults


# ---------------------------------------------------------------- the cell


class WHCell:
    """The arm, the multisensory gripper and the ORU; see the module docstring."""

    def __init__(self, config: WHCellConfig = WHCellConfig(), seed: int | None = 0):
        if not isinstance(config, WHCellConfig):
            raise validate.ArgumentTypeError(f"config must be a WHCellConfig, got {config!r}")
        self.config = config
        self.model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)  # kinematics for IK, never stepped
        self.rng = np.random.default_rng(seed)
        m = self.model
        self.tcp = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self.range_adr = [m.sensor(f"range{k}").adr[0] for k in range(1, 5)]
        self.blob_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in BLOB_GEOMS]
        self.lo, self.hi = m.jnt_range[:, 0].copy(), m.jnt_range[:, 1].copy()
        samples = m.vis.quality.offsamples  # read when a renderer is created
        m.vis.quality.offsamples = samples if config.antialias else 0
        self.cameras = [Camera(m, c, config.width, config.height) for c in CAMERAS]
        m.vis.quality.offsamples = samples
        self.dead_range_finders: set[int] = set()  # indices 0-3 of failed range finders
        # the damped-least-squares step (J, e, λ) → Δq of the IK; None: the library's
        self.ik_step: Callable[[np.ndarray, np.ndarray, float], np.ndarray] | None = None
        self.reference = self._reference_pose()
        seed_q = np.radians([0.0, 40.0, 95.0, 0.0, -45.0, 0.0])
        self.q_reference = self.solve_ik(self.reference, seed_q)
        self.blob_config = blobs.BlobConfig(threshold=config.blob_threshold)
        # called with the cell after each placement and each motion command (animation frames)
        self.recorder: Callable[[WHCell], None] | None = None
        self.place(self.reference)

    # ------------------------------------------------------------ geometry and kinematics

    def _reference_pose(self) -> np.ndarray:
        """Gripper frame facing the ORU's front face at ``standoff_mm`` (WH §III: grasp pose)."""
        mujoco.mj_kinematics(self.model, self._scratch)
        face = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "oru")
        centre = self._scratch.geom_xpos[face].copy()
        half_depth = float(self.model.geom_aabb[face][3])  # prism along world x
        T = np.eye(4)
        T[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)  # x right, y down, z +X
        T[:3, 3] = centre - [half_depth + self.config.standoff_mm * 1e-3, 0, 0]
        return T

    def forward(self, q, data: mujoco.MjData | None = None) -> np.ndarray:
        """Gripper pose (4×4) at joint angles ``q`` (kinematics only)."""
        d = self._scratch if data is None else data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        return self._site_pose(d)

    def _site_pose(self, d: mujoco.MjData) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = d.site_xmat[self.tcp].reshape(3, 3)
        T[:3, 3] = d.site_xpos[self.tcp]
        return T

    def solve_ik(self, target: np.ndarray, q0) -> np.ndarray:
        """Joint angles reaching ``target`` (4×4): damped least squares on ``mj_jacSite``.

        Each iteration solves ``Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e`` for the 6-D pose error ``e``
        (position; rotation vector, both in the world frame) and clips to the joint limits.
        Raises ValueError when the pose is out of reach (error above 1 µm / 1 µrad at the end).
        """
        m, d, cfg = self.model, self._scratch, self.config
        jac = np.zeros((6, m.nv))
        q_target, q_now, err_rot = np.zeros(4), np.zeros(4), np.zeros(3)
        mujoco.mju_mat2Quat(q_target, np.ascontiguousarray(target[:3, :3]).reshape(-1))

        def residual(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            e = np.zeros(6)
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            e[:3] = target[:3, 3] - d.site_xpos[self.tcp]
            R = d.site_xmat[self.tcp].reshape(3, 3)
            mujoco.mju_mat2Quat(q_now, d.site_xmat[self.tcp])
            mujoco.mju_subQuat(err_rot, q_target, q_now)  # in the current site frame
            e[3:] = R @ err_rot
            mujoco.mj_jacSite(m, d, jac[:3], jac[3:], self.tcp)
            return e, jac

        q, e = ik.damped_least_squares(
            residual,
            q0,
            damping=cfg.ik_damping**2,
            iterations=cfg.ik_iterations,
            tol=cfg.ik_tol,
            low=self.lo,
            high=self.hi,
            step=self.ik_step,
        )
        if np.abs(e).max() > 1e-6:
            raise ValueError(f"pose out of reach: IK left an error of {np.abs(e).max():.3g}")
        return q

    # ------------------------------------------------------------ motion

    def pose(self) -> np.ndarray:
        """The gripper's current pose (4×4, world frame) in the physics state."""
        return self._site_pose(self.data)

    def place(self, pose: np.ndarray) -> np.ndarray:
        """Put the arm at rest at ``pose`` (joint targets = joint angles); returns the pose."""
        q = self.solve_ik(pose, self.q_reference)
        self.data.qpos[:] = q
        self.data.qvel[:] = 0
        self.data.ctrl[:] = q
        mujoco.mj_forward(self.model, self.data)
        self._record()
        return self.pose()

    def place_at_motion(self, motion) -> np.ndarray:
        """Place the gripper where the motion ``motion`` would bring it back to the reference."""
        return self.place(self.reference @ invert(motion_to_transform(motion)))

    def command(self, motion) -> np.ndarray:
        """Joint targets for the Cartesian motion ``motion`` from the current pose."""
        target = self.pose() @ motion_to_transform(motion)
        return self.solve_ik(target, self.data.qpos)

    def move(self, motion) -> np.ndarray:
        """Execute a Cartesian motion command (gripper frame); returns the pose reached."""
        self.data.ctrl[:] = self.command(motion)
        self.settle()
        return self.pose()

    def settle(self) -> None:
        """Run the position servos for one control period, then update sensors."""
        for _ in range(self.config.settle_steps):
            mujoco.mj_step(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self._record()

    def _record(self) -> None:
        if self.recorder is not None:
            self.recorder(self)

    # ------------------------------------------------------------ sensors

    def images(self) -> list[np.ndarray]:
        """The left and right hand-camera images (RGB uint8)."""
        return [cam.render(self.data) for cam in self.cameras]

    def raw_ranges_mm(self) -> np.ndarray:
        """The four range finders in mm; NaN where there is no hit in the active range."""
        r = self.data.sensordata[self.range_adr] * 1e3
        r[(r < 0) | (r > self.config.range_max_mm)] = np.nan  # MuJoCo: −1 when the ray misses
        r[list(self.dead_range_finders)] = np.nan
        return r

    def read(self, noise: bool | None = None, images: list[np.ndarray] | None = None) -> Reading:
        """The 12-D sensor vector with its faults; ``noise`` defaults to the noise model's."""
        noise = self.config.noise.enabled if noise is None else noise
        images = self.images() if images is None else images
        faults: list[str] = []
        points = np.empty((2, 2, 2))
        unguarded = np.empty(12)
        for c, image in enumerate(images):
            found = blobs.detect(image, self.blob_config)
            if not found.ok:
                faults.append(f"{CAMERAS[c]}: {found.message}")
            points[c] = found.points
            unguarded[4 * c : 4 * c + 4] = blobs.fill_missing(found, image.shape[:2]).ravel()
        ranges = self.raw_ranges_mm()
        for k in np.flatnonzero(np.isnan(ranges)):
            faults.append(f"range finder {k + 1}: no hit within {self.config.range_max_mm} mm")
        if noise:
            n = self.config.noise
            jitter = self.rng.normal(0.0, n.image_px, 8)
            points = points + jitter.reshape(2, 2, 2)
            unguarded[IMAGE] += jitter
            ranges = ranges + self.rng.normal(0.0, n.range_mm, 4)
            if n.range_quantum_mm > 0:
                ranges = np.round(ranges / n.range_quantum_mm) * n.range_quantum_mm
        vector = np.concatenate([points.ravel(), ranges])
        # a range finder without a hit reads the end of its active range when nothing guards it
        unguarded[RANGE] = np.where(np.isnan(ranges), self.config.range_max_mm, ranges)
        return Reading(vector, points, ranges, tuple(faults), unguarded)

    def sense(self, noise: bool | None = None, guard: bool = True) -> np.ndarray:
        """S (12,), or :class:`SensorFault` naming each fault when ``guard`` is on."""
        if noise is not None:
            validate.flag(noise, "noise (True, False or None)")
        validate.flag(guard, "guard")
        reading = self.read(noise)
        if reading.faults and guard:
            raise SensorFault("; ".join(reading.faults))
        return reading.unguarded if reading.faults else reading.vector

    # ------------------------------------------------------------ faults

    def hide_blob(self, index: int, hidden: bool = True) -> None:
        """Make blob ``index`` (0 left, 1 right) invisible, as if occluded or wiped off."""
        if index not in (0, 1):
            raise ValueError(f"blob index must be 0 or 1, got {index}")
        self.model.geom_rgba[self.blob_geoms[index], 3] = 0.0 if hidden else 1.0

    def kill_range_finder(self, index: int, dead: bool = True) -> None:
        """Let range finder ``index`` (0-3) fail: it reports no hit."""
        if index not in range(4):
            raise ValueError(f"range finder index must be 0-3, got {index}")
        (self.dead_range_finders.add if dead else self.dead_range_finders.discard)(index)

    def close(self) -> None:
        for cam in self.cameras:
            cam.close()
