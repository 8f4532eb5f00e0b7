"""The Lampe–Riedmiller reaching-and-grasping cell: a Kinova Jaco, a table, a bowl, two cameras.

LR §III describes the real setup: a Jaco arm with a 3-finger hand moved in Cartesian x, y, z with
its orientation fixed relative to the base joint's rotation, a 35 × 20 × 20 cm working area on a
table, a brightly coloured bowl movable along the area's long side, an uncalibrated table camera
and a hand camera skewed more than 15° from the approach direction. This module builds that cell
in MuJoCo: the arm and hand come from the installed dm-control package
(``dm_control/third_party/kinova``), the rest from ``sims/jaco_scene.xml``, composed with
:class:`mujoco.MjSpec`.

Frames and units (metres, seconds, radians):

- world: z up, table top at z = 0, the arm's base axis through the origin;
- working-area frame (every ``tool_xyz`` and ``bowl_xy`` of this API): origin on the table top
  at the centre of the working area (world (0, 0.45, 0)), axes parallel to the world's:
  x along the area's long side (−0.175 … 0.175), y along its short side, pointing away from
  the robot (−0.10 … 0.10), z the height above the table;
- the tool point τ is dm-control's ``gripsite``, between the fingertips.

Control (LR §VI-A): every 100 ms the tool moves ``speed`` m/s along each axis of an action
a ∈ {−1, 0, 1}³, clipped to the travel limits: the working area, lengthened by ``travel_margin``
(5 cm) at each end of its long side so that a bowl at ±15 cm can be grasped on either rim.
Damped-least-squares IK on ``mj_jacSite`` turns the period's end point into joint targets
(position and the hand's orientation relative to the base link); integrated-velocity servos
plus velocity feed-forward track the straight joint-space ramp to them. Gravity compensation
stands in for the Jaco's own controller.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from course_lib.core import artifacts, paths, validate
from course_lib.sim.render import Camera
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
    move_speed: float = 0.15  # m/s, top tool speed of move_to (the long-range moves, ours)
    hand_camera: tuple[int, int] = (80, 60)  # pixels (width, height) of the hand camera
    table_camera: tuple[int, int] = (80, 60)  # pixels of the table camera
    hand_camera_skew: float = 25.0  # deg off the approach direction (LR §III: more than 15°)
    hand_camera_fovy: float = 50.0  # deg, vertical field of view of the hand camera (ours)
    grasp_height: float = 0.055  # m, tool height to which a grasp test descends (ours)
    grasp_speed: float = 0.15  # m/s of the grasp test's descent and lift
    close_time: float = 1.0  # s the fingers get to close
    lift_height: float = 0.10  # m the grasp test lifts the hand (issue: ~10 cm)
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


def _look_at(position: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """A MuJoCo camera quaternion at ``position`` looking at ``target`` (image up ≈ ``up``)."""
    forward = np.asarray(target, float) - np.asarray(position, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    return _quat_from_axes(right, np.cross(right, forward), -forward)


def _quat_from_axes(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, z]).ravel())
    return quat


# Servo settings (ours): the real Jaco runs its own joint controller; these stand in for it.
_ARM_KP = np.array([400.0, 400.0, 400.0, 150.0, 150.0, 150.0])  # N·m/rad
_ARM_KV = np.array([40.0, 40.0, 40.0, 10.0, 10.0, 10.0])  # N·m·s/rad (velocity feed-forward)
_ARM_TORQUE = np.array([40.0, 40.0, 40.0, 15.0, 15.0, 15.0])  # N·m limits
_ARM_ARMATURE = np.array([0.5, 0.5, 0.5, 0.2, 0.2, 0.2])  # kg·m², below dm-control's 4 / 2
_FINGER_KP = 10.0  # N·m/rad
# A pose with the hand pointing down over the area (IK seeds from here; wrist not singular).
_SEED = np.array([1.756, 3.956, 1.37, -2.976, -0.645, 0.351])  # elbow up, at the area centre


def _add_bowl_visual(scene: mujoco.MjSpec, segments: int = 48) -> None:
    """Draw the bowl as one mesh (one draw call instead of 49) of the shape of its collision
    geoms, which move to a hidden group: the bottom disc, the wall and the rolled lip."""
    bowl = scene.body("bowl")
    disc, wall, lip = (bowl.geoms[i] for i in range(3))  # bowl_bottom, bowl_wall00, bowl_lip00
    r_in, r_out = wall.pos[0] - wall.size[0], wall.pos[0] + wall.size[0]
    z_low, z_top = wall.pos[2] - wall.size[2], lip.pos[2] + lip.size[0]
    z_floor, z_bottom = disc.pos[2] + disc.size[1], disc.pos[2] - disc.size[1]
    # cross-section from the inner floor's centre round to the outer bottom's centre
    profile = [
        (r_in, z_floor),
        (r_in, z_top),
        (r_out, z_top),
        (r_out, z_low),
        (disc.size[0], z_bottom),
    ]
    angles = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    verts = [(0.0, 0.0, z_floor), (0.0, 0.0, z_bottom)]
    for r, z in profile:
        verts += [(r * np.cos(a), r * np.sin(a), z) for a in angles]
    faces = []
    for k in range(segments):
        n = (k + 1) % segments
        faces.append((0, 2 + k, 2 + n))  # inner floor (faces up)
        for ring in range(len(profile) - 1):
            a, b = 2 + ring * segments, 2 + (ring + 1) * segments
            faces += [(a + k, b + k, b + n), (a + k, b + n, a + n)]
        last = 2 + (len(profile) - 1) * segments
        faces.append((1, last + n, last + k))  # outer bottom (faces down)
    mesh = scene.add_mesh(name="bowl_visual")
    mesh.uservert = np.asarray(verts).ravel()
    mesh.userface = np.asarray(faces).ravel()
    for geom in bowl.geoms:
        geom.group = HIDDEN_GROUP
    bowl.add_geom(
        name="bowl_visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="bowl_visual",
        material="bowl",
        contype=0,
        conaffinity=0,
        mass=0.0,
    )


def build_model(config: JacoConfig) -> mujoco.MjModel:
    """Compose the scene, dm-control's Jaco arm and hand, the servos and the hand camera."""
    scene = mujoco.MjSpec.from_file(str(SCENE))
    kinova = kinova_dir()
    arm = mujoco.MjSpec.from_file(str(kinova / "jaco_arm.xml"))
    hand = mujoco.MjSpec.from_file(str(kinova / "jaco_hand.xml"))
    arm.site("wristsite").attach_body(hand.body("hand"), "hand/", "")
    scene.site("arm_mount").attach_body(arm.body("b_base"), "arm/", "")

    for i in range(N_ARM):
        joint = scene.joint(f"arm/joint_{i + 1}")
        joint.armature, joint.frictionloss = _ARM_ARMATURE[i], 0.0
        servo = scene.add_actuator(name=f"servo_{i + 1}", target=joint.name)
        servo.trntype = mujoco.mjtTrn.mjTRN_JOINT
        servo.set_to_intvelocity(kp=_ARM_KP[i])
        servo.actrange = [-100.0, 100.0]
        servo.forcelimited, servo.forcerange = True, [-_ARM_TORQUE[i], _ARM_TORQUE[i]]
    for i in range(N_ARM):
        ff = scene.add_actuator(name=f"feedforward_{i + 1}", target=f"arm/joint_{i + 1}")
        ff.trntype = mujoco.mjtTrn.mjTRN_JOINT
        ff.set_to_velocity(kv=_ARM_KV[i])
        ff.forcelimited, ff.forcerange = True, [-_ARM_TORQUE[i], _ARM_TORQUE[i]]
    for i in range(3):
        finger = scene.add_actuator(name=f"finger_{i + 1}", target=f"arm/hand/finger_{i + 1}")
        finger.trntype = mujoco.mjtTrn.mjTRN_JOINT
        finger.set_to_position(kp=_FINGER_KP)
        finger.forcelimited = True
        finger.forcerange = [-config.finger_torque, config.finger_torque]

    for body in scene.bodies:  # the Jaco's controller compensates gravity
        if body.name.startswith("arm/"):
            body.gravcomp = 1.0
        if body.name.startswith("arm/b_"):  # links the hand camera cannot see (not drawn there)
            for geom in body.geoms:
                geom.group = ARM_LINK_GROUP
    _add_bowl_visual(scene)

    # Hand camera (LR §III): on the hand's side, above the fingers, tilted by the skew angle.
    grip = scene.site("arm/hand/gripsite")
    hand_body = scene.body("arm/hand/hand")
    cam = hand_body.add_camera(name="hand", fovy=config.hand_camera_fovy)
    # gripsite frame in the hand body: x the finger-closing axis, z the approach direction
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, grip.quat)
    g = rot.reshape(3, 3)
    gy, gz = g[:, 1], g[:, 2]
    cam.pos = np.asarray(grip.pos) - 0.085 * gz + 0.055 * gy
    skew = np.deg2rad(config.hand_camera_skew)
    view = np.cos(skew) * gz - np.sin(skew) * gy  # tilted towards the approach axis
    right = np.cross(view, gy)
    right /= np.linalg.norm(right)
    cam.quat = _quat_from_axes(right, np.cross(right, view), -view)
    return scene.compile()


class JacoCell:
    """The LR cell: reset, act in Cartesian steps, observe through both cameras, test grasps.

    ``render_table=False`` skips the table camera in :meth:`observe` (the short-range task needs
    only the hand camera). Call :meth:`close` (or use ``with``) to free the renderers.
    """

    def __init__(self, config: JacoConfig = JacoConfig(), render_table: bool = True):
        if not isinstance(config, JacoConfig):
            raise ValueError(f"config must be a JacoConfig, got {type(config).__name__}")
        self.config = config
        self.render_table = render_table
        self.model = build_model(config)
        self.data = mujoco.MjData(self.model)
        self._ik = mujoco.MjData(self.model)
        m = self.model
        self._site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "arm/hand/gripsite")
        self._b1 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "arm/b_1")
        self._bowl = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "bowl")
        self._bowl_q = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "bowl")]
        self._bowl_v = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "bowl")]
        self._table_cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "table")
        self._table_cam_quat0 = m.cam_quat[self._table_cam].copy()
        arm = np.array([m.joint(f"arm/joint_{i}").id for i in range(1, N_ARM + 1)])
        self._arm_q, self._arm_v = m.jnt_qposadr[arm], m.jnt_dofadr[arm]
        fingers = [m.joint(f"arm/hand/finger_{i}").id for i in (1, 2, 3)]
        self._finger_q = m.jnt_qposadr[fingers]
        lim, limited = m.jnt_range[arm], m.jnt_limited[arm] > 0
        self._q_lo = np.where(limited, lim[:, 0] + 0.02, -np.inf)
        self._q_hi = np.where(limited, lim[:, 1] - 0.02, np.inf)
        self._origin = np.array([*config.area_centre, 0.0])
        self._hand_cam = self._sensor_camera("hand", config.hand_camera)
        self._hand_view = mujoco.MjvOption()  # the hand camera skips the links behind it
        self._hand_view.geomgroup[ARM_LINK_GROUP] = 0
        self._table_camera = (
            self._sensor_camera("table", config.table_camera) if render_table else None
        )
        self._overview: dict[tuple, Camera] = {}
        self._rel_rot = self._reference_orientation()
        # called with the cell after each reset and each control period (animation frames)
        self.recorder: Callable[[JacoCell], None] | None = None
        self.reset()

    # ------------------------------------------------------------------ kinematics

    def _reference_orientation(self) -> np.ndarray:
        """Hand orientation relative to the base link b_1: pointing down, fingers closing along
        the area's long side, at the area's centre (held fixed relative to θ0 from then on)."""
        target = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # gripsite axes in world
        centre = self._origin + [0, 0, self.config.start_height]
        q = self._solve_ik(centre, _SEED, 200, target)
        self._check_reached(centre, q, f"the area's centre (area_centre {self.config.area_centre})")
        d = self._ik
        d.qpos[self._arm_q] = q
        mujoco.mj_kinematics(self.model, d)
        return d.xmat[self._b1].reshape(3, 3).T @ target

    def _check_reached(self, world_xyz: np.ndarray, q: np.ndarray, what: str) -> None:
        """ValueError unless joint angles ``q`` put the tool within REACH_TOL of ``world_xyz``."""
        d = self._ik
        d.qpos[self._arm_q] = q
        mujoco.mj_kinematics(self.model, d)
        error = float(np.linalg.norm(d.site_xpos[self._site] - world_xyz))
        if not error <= REACH_TOL:
            raise ValueError(
                f"{what} is out of the arm's reach: the IK leaves {error * 1e3:.1f} mm of error"
            )

    def _solve_ik(
        self,
        world_xyz: np.ndarray,
        q_seed: np.ndarray,
        iterations: int = 8,
        absolute: np.ndarray | None = None,
    ) -> np.ndarray:
        """Damped least squares on the tool's position and its orientation relative to b_1."""
        m, d = self.model, self._ik
        d.qpos[:] = self.data.qpos
        q = np.array(q_seed, dtype=float)
        jacp, jacr, jacb = np.zeros((3, m.nv)), np.zeros((3, m.nv)), np.zeros((3, m.nv))
        for _ in range(iterations):
            d.qpos[self._arm_q] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            rot = d.site_xmat[self._site].reshape(3, 3)
            want = (
                absolute if absolute is not None else d.xmat[self._b1].reshape(3, 3) @ self._rel_rot
            )
            err = np.concatenate(
                [world_xyz - d.site_xpos[self._site], 0.5 * np.cross(rot, want, axis=0).sum(axis=1)]
            )
            if np.abs(err).max() < 1e-6:
                break
            mujoco.mj_jacSite(m, d, jacp, jacr, self._site)
            if absolute is None:  # the target orientation turns with the base joint
                mujoco.mj_jacBody(m, d, None, jacb, self._b1)
                jr = jacr - jacb
            else:
                jr = jacr
            jac = np.vstack([jacp[:, self._arm_v], jr[:, self._arm_v]])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err)
            dq *= min(1.0, 0.1 / np.abs(dq).max())  # at most 0.1 rad per iteration
            q = np.clip(q + dq, self._q_lo, self._q_hi)
        return q

    def _world(self, xyz) -> np.ndarray:
        return np.asarray(xyz, dtype=float) + self._origin

    # ------------------------------------------------------------------ state

    @property
    def tool_position(self) -> np.ndarray:
        """τ = (x, y, z) of the tool point in the working-area frame (m)."""
        return self.data.site_xpos[self._site] - self._origin

    @property
    def bowl_position(self) -> np.ndarray:
        """The bowl body's origin (centre of its bottom disc) in the working-area frame (m)."""
        return self.data.xpos[self._bowl] - self._origin

    @property
    def theta0(self) -> float:
        """Base joint rotation θ0 (rad, wrapped to (−π, π])."""
        q = float(self.data.qpos[self._arm_q[0]])
        return float(np.arctan2(np.sin(q), np.cos(q)))

    @property
    def time(self) -> float:
        """Simulated time since the last reset (s)."""
        return float(self.data.time)

    @property
    def tool_rotation(self) -> np.ndarray:
        """The tool frame's axes in the world (columns: closing axis, –, approach direction)."""
        return self.data.site_xmat[self._site].reshape(3, 3).copy()

    @property
    def base_rotation(self) -> np.ndarray:
        """The base link b_1's axes in the world (turns with θ0)."""
        return self.data.xmat[self._b1].reshape(3, 3).copy()

    def _check_xyz(self, tool_xyz, name="tool_xyz") -> np.ndarray:
        xyz = np.asarray(tool_xyz, dtype=float)
        if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
            raise ValueError(f"{name} must be three finite numbers, got {tool_xyz!r}")
        lo, hi = self.config.travel_low, self.config.travel_high
        if np.any(xyz < lo - 1e-9) or np.any(xyz > hi + 1e-9):
            raise ValueError(f"{name} {xyz} lies outside the tool's travel limits {lo} … {hi}")
        return xyz

    def reset(self, tool_xyz=None, bowl_xy=None, rng: np.random.Generator | None = None):
        """Start an episode: tool at ``tool_xyz``, bowl at ``bowl_xy`` (both area frame, m).

        Unspecified values are drawn from ``rng`` as in LR §VI-C (tool uniform over the
        35 × 20 cm area at start_height; bowl at one of ``bowl_positions`` on the long axis), or
        default to the area's centre at start_height and the bowl at (0, 0) without an rng.
        """
        cfg = self.config
        if tool_xyz is None:
            if rng is None:
                tool_xyz = (0.0, 0.0, cfg.start_height)
            else:
                lo, hi = cfg.area_low, cfg.area_high
                tool_xyz = (*rng.uniform(lo[:2], hi[:2]), cfg.start_height)
        if bowl_xy is None:
            bowl_xy = (0.0, 0.0) if rng is None else (rng.choice(cfg.bowl_positions), 0.0)
        tool_xyz = self._check_xyz(tool_xyz)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q = self._solve_ik(self._world(tool_xyz), _SEED, 200)
        self._check_reached(
            self._world(tool_xyz), q, f"tool_xyz {tuple(tool_xyz.round(4).tolist())}"
        )
        d.qpos[self._arm_q] = q
        d.act[:N_ARM] = q
        d.qpos[self._finger_q] = cfg.finger_open
        self._fingers = cfg.finger_open
        self._q_target = q
        self._command = tool_xyz.copy()
        self._velocity = np.zeros(2)
        self._place_bowl(bowl_xy)
        self._set_ctrl(np.zeros(N_ARM))
        mujoco.mj_forward(m, d)
        self._simulate(25)  # let the bowl settle on the table (50 ms)
        self._bowl_rest_z = float(d.xpos[self._bowl, 2])
        d.time = 0.0
        self._record()
        return self.observe()

    def _place_bowl(self, bowl_xy) -> None:
        xy = np.asarray(bowl_xy, dtype=float)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ValueError(f"bowl_xy must be two finite numbers, got {bowl_xy!r}")
        half = self.config.area_high[:2]
        if np.any(np.abs(xy) > half + 1e-9):
            raise ValueError(
                f"bowl_xy {xy} lies off the working area (x ±{half[0]}, y ±{half[1]} m)"
            )
        d = self.data
        d.qpos[self._bowl_q : self._bowl_q + 7] = [*self._world([*xy, 0.003]), 1.0, 0, 0, 0]
        d.qvel[self._bowl_v : self._bowl_v + 6] = 0.0

    def set_bowl_xy(self, bowl_xy) -> None:
        """Move the bowl kinematically to ``bowl_xy`` (area frame), upright, at rest on the table.

        For a bowl on a turntable (Chapter 08): call it between control periods along the path.
        """
        self._place_bowl(bowl_xy)
        mujoco.mj_forward(self.model, self.data)

    def rotate_table_camera(self, axis: str, degrees: float) -> None:
        """Turn the table camera about its own ``axis`` ('x' tilt, 'y' pan, 'z' roll) — a
        calibration error applied after training (LR §VIII-B). Rotations accumulate."""
        if axis not in ("x", "y", "z") or not np.isfinite(degrees):
            raise ValueError(f"axis must be 'x', 'y' or 'z' and degrees finite, got {axis!r}")
        turn = np.empty(4)
        mujoco.mju_axisAngle2Quat(turn, np.eye(3)["xyz".index(axis)], np.deg2rad(degrees))
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, self.model.cam_quat[self._table_cam], turn)
        self.model.cam_quat[self._table_cam] = quat
        mujoco.mj_camlight(self.model, self.data)  # recompute the cameras' poses

    def reset_table_camera(self) -> None:
        """Undo :meth:`rotate_table_camera`."""
        self.model.cam_quat[self._table_cam] = self._table_cam_quat0
        mujoco.mj_camlight(self.model, self.data)

    def snapshot(self) -> Snapshot:
        """Save the full state (cheap: a few hundred floats)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return Snapshot(
            state,
            self._command.copy(),
            self._q_target.copy(),
            self._fingers,
            self._velocity.copy(),
            self._bowl_rest_z,
        )

    def restore(self, snap: Snapshot) -> None:
        """Return to a state saved by :meth:`snapshot`."""
        mujoco.mj_setState(self.model, self.data, snap.state, mujoco.mjtState.mjSTATE_INTEGRATION)
        self._command, self._q_target = snap.command.copy(), snap.q_target.copy()
        self._fingers, self._velocity = snap.fingers, snap.velocity.copy()
        self._bowl_rest_z = snap.bowl_rest_z
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------ motion

    def _simulate(self, steps: int) -> None:
        """Advance the physics; MuJoCo resets a diverged state silently, so raise instead."""
        mujoco.mj_step(self.model, self.data, nstep=steps)
        mujoco.mj_forward(self.model, self.data)  # positions and cameras of the new state
        warnings = self.data.warning
        bad = [mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL]
        if any(warnings[w].number for w in bad):
            raise RuntimeError(
                "the simulation diverged (NaN or huge accelerations); reset the cell"
            )

    def _set_ctrl(self, qdot: np.ndarray) -> None:
        d = self.data
        d.ctrl[:N_ARM] = qdot  # integrated-velocity servos: their target ramps at qdot
        d.ctrl[N_ARM : 2 * N_ARM] = qdot  # velocity feed-forward
        d.ctrl[2 * N_ARM :] = self._fingers

    def _period_to(self, world_xyz: np.ndarray, duration: float | None = None) -> None:
        """One control period: IK to ``world_xyz``, then ramp the joints there."""
        duration = duration or self.config.control_period
        steps = round(duration / self.model.opt.timestep)
        q1 = self._solve_ik(world_xyz, self._q_target)
        # the servo targets (act) may have drifted from the last IK solution: aim from them
        qdot = (q1 - self.data.act[:N_ARM]) / (steps * self.model.opt.timestep)
        self._set_ctrl(qdot)
        start = self.data.site_xpos[self._site, :2].copy()
        self._simulate(steps)
        self._q_target = q1
        self._velocity = (self.data.site_xpos[self._site, :2] - start) / (
            steps * self.model.opt.timestep
        )
        self._record()

    @staticmethod
    def check_action(action) -> np.ndarray:
        """An action as a float array in {−1, 0, 1}³, or ValueError."""
        a = np.asarray(action)
        if a.shape != (3,) or not np.all(np.isin(a, (-1, 0, 1))):
            raise ValueError(f"action must be three values in {{-1, 0, 1}}, got {action!r}")
        return a.astype(float)

    def physics_step(self, action) -> None:
        """Apply an action for one control period without rendering anything."""
        a = self.check_action(action)
        cfg = self.config
        step = a * cfg.speed * cfg.control_period
        self._command = np.clip(self._command + step, cfg.travel_low, cfg.travel_high)
        self._period_to(self._world(self._command))

    def step(self, action) -> Observation:
        """Apply an action a ∈ {−1, 0, 1}³ for one control period (LR §VI-A) and observe."""
        self.physics_step(action)
        return self.observe()

    def move_to(self, tool_xyz, max_time: float | None = None, tol: float = 0.002) -> Observation:
        """Move the tool in a straight line to ``tool_xyz`` (area frame, clipped to the travel
        limits) at up to ``move_speed``, one control period at a time, until within ``tol`` m or
        after ``max_time`` s (default: enough for the distance plus 0.5 s). Call it again each
        period with a new target to re-evaluate (LR §VII)."""
        cfg = self.config
        xyz = np.asarray(tool_xyz, dtype=float)
        if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
            raise ValueError(f"tool_xyz must be three finite numbers, got {tool_xyz!r}")
        goal = np.clip(xyz, cfg.travel_low, cfg.travel_high)
        if max_time is None:
            max_time = np.linalg.norm(goal - self._command) / cfg.move_speed + 0.5
        periods = max(1, int(round(max_time / cfg.control_period)))
        for _ in range(periods):
            self._move_period(goal, cfg.move_speed)
            if np.linalg.norm(self.tool_position - goal) < tol:
                break
        return self.observe()

    def _move_period(self, goal: np.ndarray, speed: float, clip: bool = True) -> None:
        cfg = self.config
        delta = goal - self._command
        dist = np.linalg.norm(delta)
        reach = speed * cfg.control_period
        if dist > reach:
            delta *= reach / dist
        self._command = self._command + delta
        if clip:
            self._command = np.clip(self._command, cfg.travel_low, cfg.travel_high)
        self._period_to(self._world(self._command))

    # ------------------------------------------------------------------ sensing

    def _sensor_camera(self, name: str, size: tuple[int, int]) -> Camera:
        """A sensor camera drawing round shapes with fewer facets (3× faster under llvmpipe)."""
        quality = self.model.vis.quality
        saved = quality.numslices, quality.numstacks, quality.numquads
        quality.numslices, quality.numstacks, quality.numquads = 12, 4, 1
        try:
            return Camera(self.model, name, *size)
        finally:
            quality.numslices, quality.numstacks, quality.numquads = saved

    def render(self, camera: str) -> np.ndarray:
        """RGB image of the 'hand' or 'table' sensor camera."""
        if camera == "hand":
            renderer = self._hand_cam.renderer
            renderer.update_scene(self.data, camera="hand", scene_option=self._hand_view)
            return renderer.render()
        if camera == "table":
            if self._table_camera is None:
                self._table_camera = self._sensor_camera("table", self.config.table_camera)
            return self._table_camera.render(self.data)
        raise ValueError(f"camera must be 'hand' or 'table', got {camera!r}")

    def render_overview(self, camera: str = "overview", width: int = 480, height: int = 360):
        """A picture with shadows for looking at the cell (not a sensor)."""
        key = (camera, width, height)
        if key not in self._overview:
            self._overview[key] = Camera(self.model, camera, width, height, sensor=False)
        return self._overview[key].render(self.data)

    def observe(self) -> Observation:
        """Render the cameras, segment the bowl, read the arm (LR §VI-A, §VII)."""
        cfg = self.config
        hand_image = self.render("hand")
        hand = colour.detect(hand_image, cfg.colour)
        table, table_image = None, None
        if self.render_table:
            table_image = self.render("table")
            table = colour.detect(table_image, cfg.colour).centre
        return Observation(
            hand=hand.centre,
            table=table,
            theta0=self.theta0,
            tool=self.tool_position.copy(),
            velocity=self._velocity.copy(),
            hand_image=hand_image,
            table_image=table_image,
        )

    # ------------------------------------------------------------------ grasping

    def _hold(self, duration: float) -> None:
        self._set_ctrl(np.zeros(N_ARM))
        self._velocity = np.zeros(2)
        steps = round(duration / self.model.opt.timestep)
        period = round(self.config.control_period / self.model.opt.timestep)
        while steps > 0:  # in control periods while a recorder watches (the same physics)
            n = steps if self.recorder is None else min(period, steps)
            self._simulate(n)
            self._record()
            steps -= n

    def _record(self) -> None:
        if self.recorder is not None:
            self.recorder(self)

    def grasp_test(self) -> GraspOutcome:
        """Descend to grasp_height, close the fingers, lift lift_height, hold; success iff the
        bowl rose more than success_lift and is still up at the end. Leaves the cell in the
        lifted state (restore a snapshot or reset to continue)."""
        cfg = self.config
        t0, tool0, bowl0 = self.time, self.tool_position.copy(), self.bowl_position.copy()
        z_rest = self._bowl_rest_z
        down = np.array([self._command[0], self._command[1], cfg.grasp_height])
        for _ in range(
            int(
                np.ceil(
                    (self._command[2] - cfg.grasp_height) / (cfg.grasp_speed * cfg.control_period)
                )
            )
        ):
            self._move_period(down, cfg.grasp_speed, clip=False)
        self._fingers = cfg.finger_closed
        self._hold(cfg.close_time)
        up = down + [0, 0, cfg.lift_height]
        for _ in range(int(np.ceil(cfg.lift_height / (cfg.grasp_speed * cfg.control_period)))):
            self._move_period(up, cfg.grasp_speed, clip=False)
        self._hold(cfg.hold_time)
        lift = float(self.data.xpos[self._bowl, 2] - z_rest)
        return GraspOutcome(lift > cfg.success_lift, lift, tool0, bowl0, self.time - t0)

    # ------------------------------------------------------------------ housekeeping

    def close(self) -> None:
        """Free the renderers' OpenGL contexts."""
        cams = [self._hand_cam, self._table_camera, *self._overview.values()]
        for cam in cams:
            if cam is not None:
                cam.close()
        self._overview.clear()

    def __enter__(self) -> JacoCell:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def action_towards(tool, target, step: float) -> np.ndarray:
    """The action a ∈ {−1, 0, 1}³ that moves the tool towards ``target``: along each axis
    a_i = sign(target_i − tool_i), or 0 where the target is within half a ``step`` (m)."""
    d = np.asarray(target, dtype=float) - np.asarray(tool, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or not step > 0:
        raise ValueError("tool and target must be three finite numbers and step positive")
    return np.where(np.abs(d) > step / 2, np.sign(d), 0.0).astype(int)


@dataclass
class GraspMap:
    """Grasp tests over a grid of tool positions around the bowl (offsets from its centre, m)."""

    x: np.ndarray  # (nx,) tool x − bowl x
    y: np.ndarray  # (ny,) tool y − bowl y
    success: np.ndarray  # (ny, nx) bool
    lift: np.ndarray  # (ny, nx) m the bowl rose
    hand: np.ndarray  # (ny, nx, 2) hand-camera point (ι_x^H, ι_y^H) at the start, NaN: not seen
    bowl_xy: np.ndarray  # where the bowl stood (area frame)
    height: float  # tool height at the start of each test

    @property
    def cell_area(self) -> float:
        """Area one grid point stands for (m²)."""
        return float(np.diff(self.x).mean() * np.diff(self.y).mean())

    def save(self, path: Path) -> None:
        np.savez_compressed(
            path,
            x=self.x,
            y=self.y,
            success=self.success.astype(np.uint8),
            lift=self.lift.astype(np.float32),
            hand=self.hand.astype(np.float32),
            bowl_xy=self.bowl_xy,
            height=self.height,
        )

    @classmethod
    def load(cls, path: Path) -> GraspMap:
        """A map written by :meth:`save` (no pickles; keys and shapes checked)."""
        keys = ("x", "y", "success", "lift", "hand", "bowl_xy", "height")
        with artifacts.open_npz(path, "grasp map", keys) as f:
            x, y = artifacts.array(f, "x", (None,)), artifacts.array(f, "y", (None,))
            grid = (len(y), len(x))
            artifacts.array(f, "success", grid)
            artifacts.array(f, "lift", grid)
            validate.array(f["hand"], "entry 'hand'", (*grid, 2), finite=False)
            return cls(
                f["x"],
                f["y"],
                f["success"].astype(bool),
                f["lift"].astype(float),
                f["hand"].astype(float),
                artifacts.array(f, "bowl_xy", (2,)),
                float(artifacts.array(f, "height", ())),
            )


def grasp_tests(
    cell: JacoCell, tools, bowls, workers: int | None = 1, progress=None
) -> list[tuple[np.ndarray | None, GraspOutcome]]:
    """A grasp test from each start (tool xyz, bowl xy), each from a fresh reset: per start the
    hand-camera point at the start (None: bowl not seen) and the outcome.

    The tests are independent, so ``workers`` > 1 (None: :func:`course_lib.core.parallel.
    default_workers`) runs them on spawned processes, each with a cell of this one's config;
    a reset leaves nothing of the previous test, so the outcomes are the serial ones.
    ``progress`` wraps the stream of results (e.g. tqdm; called with ``total=``).
    """
    from course_lib.core import parallel

    starts = [
        (np.asarray(t, float), np.asarray(b, float)) for t, b in zip(tools, bowls, strict=True)
    ]
    workers = parallel.default_workers() if workers is None else workers
    if workers == 1:
        wrap = progress or (lambda results, **_: results)
        return list(wrap((_grasp_from(cell, *s) for s in starts), total=len(starts)))
    return parallel.map_ordered(
        _worker_grasp_test,
        starts,
        workers,
        initializer=_open_worker_cell,
        initargs=(cell.config, cell.render_table),
        chunksize=max(1, len(starts) // (8 * workers)),
        progress=progress,
    )


def _grasp_from(cell: JacoCell, tool, bowl) -> tuple[np.ndarray | None, GraspOutcome]:
    obs = cell.reset(tool_xyz=tool, bowl_xy=bowl)
    return obs.hand, cell.grasp_test()


_WORKER_CELL: JacoCell | None = None  # the cell of a grasp_tests worker process


def _open_worker_cell(config: JacoConfig, render_table: bool) -> None:
    global _WORKER_CELL
    _WORKER_CELL = JacoCell(config, render_table)


def _worker_grasp_test(start) -> tuple[np.ndarray | None, GraspOutcome]:
    return _grasp_from(_WORKER_CELL, *start)


def grasp_map(
    cell: JacoCell, x, y, bowl_xy=(0.0, 0.0), height=None, progress=None, workers: int | None = 1
) -> GraspMap:
    """Run a grasp test from every tool position (bowl + (x_j, y_i), height), each from a fresh
    reset (:func:`grasp_tests`, on ``workers`` processes). ``progress`` wraps the results."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    bowl = np.asarray(bowl_xy, float)
    height = cell.config.start_height if height is None else float(height)
    tools = [(bowl[0] + xj, bowl[1] + yi, height) for yi in y for xj in x]
    results = grasp_tests(cell, tools, [bowl] * len(tools), workers, progress)
    shape = (len(y), len(x))
    success = np.array([r[1].success for r in results], bool).reshape(shape)
    lift = np.array([r[1].lift for r in results], float).reshape(shape)
    nan = np.full(2, np.nan)
    hand = np.array([nan if r[0] is None else r[0] for r in results], float).reshape(*shape, 2)
    return GraspMap(x, y, success, lift, hand, bowl, height)


def bench(repeat: int = 150) -> dict[str, float]:
    """``python -m course_lib bench`` figures of the cell (medians, ms); physics-only and full
    control steps are timed alternately so that their ratio holds on a busy machine."""
    import time

    rng = np.random.default_rng(0)
    with JacoCell(render_table=False) as cell:  # step() renders and segments the hand camera
        physics, control = [], []
        for i, a in enumerate(rng.integers(-1, 2, size=(2 * repeat, 3))):
            if i % 40 == 0:
                cell.reset(tool_xyz=(0.0, 0.0, 0.1))
            t0 = time.perf_counter()
            if i % 2:
                cell.step(a)
                control.append(time.perf_counter() - t0)
            else:
                cell.physics_step(a)
                physics.append(time.perf_counter() - t0)
        render_hand, render_table = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            cell.render("hand")
            t1 = time.perf_counter()
            cell.render("table")
            render_hand.append(t1 - t0)
            render_table.append(time.perf_counter() - t1)
        grasp = []
        for x in (-0.065, 0.065, 0.0, -0.05, 0.05):
            cell.reset(tool_xyz=(x, 0.0, cell.config.start_height))
            t0 = time.perf_counter()
            cell.grasp_test()
            grasp.append(time.perf_counter() - t0)
    ms = {k: 1e3 * float(np.median(v)) for k, v in [("p", physics), ("c", control)]}
    return {
        "jaco_physics_only_step_ms": ms["p"],
        "jaco_control_step_ms": ms["c"],
        "jaco_control_over_physics": ms["c"] / ms["p"],
        "jaco_real_time_factor": 1e3 * cell.config.control_period / ms["p"],
        "jaco_grasp_test_ms": 1e3 * float(np.median(grasp)),
        "render_ms_hand": 1e3 * float(np.median(render_hand)),
        "render_ms_table": 1e3 * float(np.median(render_table)),
    }
