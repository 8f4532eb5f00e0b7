"""The Lampe–Riedmiller reaching-and-grasping cell: a Kinova Jaco, a table, a bowl, two cameras.

LR §III describes the real setup: a Jaco arm with a 3-finger hand moved in Cartesian x, y, z with
its orientation fixed relative to the base joint's rotation, a 35 × 20 × 20 cm working area on a
table, a brightly coloured bowl movable along the area's long side, an uncalibrated table camera
and a hand camera skewed more than 15° from the approach direction. This module builds that cell
in MuJoCo: the arm and hand come from the installed dm-control package
(``dm_control/third_party/kinova``), the rest from ``sims/jaco_scene.xml``, composed with
:class:`mujoco.MjSpec` (:mod:`course_lib.lr.scene`); its settings are in
:mod:`course_lib.lr.config`, grasp tests over many starts in :mod:`course_lib.lr.grasp_map`.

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
Damped-least-squares IK on ``mj_jacSite`` (:mod:`course_lib.lr.kinematics`) turns the period's
end point into joint targets (position and the hand's orientation relative to the base link);
integrated-velocity servos plus velocity feed-forward track the straight joint-space ramp to them.
Gravity compensation stands in for the Jaco's own controller.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from course_lib.core import validate
from course_lib.lr.cameras import CellCameras
from course_lib.lr.config import (
    N_ARM,
    GraspOutcome,
    JacoConfig,
    Observation,
    Snapshot,
)
from course_lib.lr.kinematics import SEED_POSE, ToolKinematics
from course_lib.lr.scene import build_model
from course_lib.vision import colour

__all__ = ["GraspOutcome", "JacoCell", "JacoConfig", "Observation", "Snapshot", "action_towards"]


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
        m = self.model
        self._kinematics = kin = ToolKinematics(m)
        self._site, self._b1, self._arm_q, self._arm_v = kin.site, kin.b1, kin.arm_q, kin.arm_v
        self._bowl = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "bowl")
        self._bowl_q = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "bowl")]
        self._bowl_v = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "bowl")]
        self._table_cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "table")
        self._table_cam_quat0 = m.cam_quat[self._table_cam].copy()
        fingers = [m.joint(f"arm/hand/finger_{i}").id for i in (1, 2, 3)]
        self._finger_q = m.jnt_qposadr[fingers]
        self._origin = np.array([*config.area_centre, 0.0])
        self._cameras = CellCameras(m, config, render_table)
        kin.fix_orientation(
            self._origin + [0, 0, config.start_height],
            self.data.qpos,
            f"the area's centre (area_centre {config.area_centre})",
        )
        # called with the cell after each reset and each control period (animation frames)
        self.recorder: Callable[[JacoCell], None] | None = None
        self.reset()

    @property
    def ik_step(self) -> Callable | None:
        """The damped-least-squares step ``(J, e, λ) → Δq`` of the IK; None: the library's."""
        return self._kinematics.step

    @ik_step.setter
    def ik_step(self, step: Callable | None) -> None:
        if step is not None and not callable(step):
            raise ValueError(
                f"ik_step must be a function (J, e, damping) -> dq or None, got {step!r}"
            )
        self._kinematics.step = step

    # ------------------------------------------------------------------ frames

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
    def arm_angles(self) -> np.ndarray:
        """The six arm joint angles q1 … q6 (rad), a copy."""
        return self.data.qpos[self._arm_q].copy()

    @property
    def finger_angles(self) -> np.ndarray:
        """The three finger joint angles (rad: 0.15 open … 1.35 closed), a copy."""
        return self.data.qpos[self._finger_q].copy()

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
        35 × 20 cm area at start_height; bowl by :meth:`JacoConfig.random_bowl`), or
        default to the area's centre at start_height and the bowl at (0, 0) without an rng.
        """
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise validate.ArgumentTypeError(f"rng must be a numpy Generator or None, got {rng!r}")
        cfg = self.config
        if tool_xyz is None:
            tool_xyz = (0.0, 0.0, cfg.start_height) if rng is None else cfg.random_start(rng)
        if bowl_xy is None:
            bowl_xy = (0.0, 0.0) if rng is None else cfg.random_bowl(rng)
        tool_xyz = self._check_xyz(tool_xyz)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q = self._kinematics.solve(self._world(tool_xyz), SEED_POSE, d.qpos, 200)
        self._kinematics.check_reached(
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
        q1 = self._kinematics.solve(world_xyz, self._q_target, self.data.qpos)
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
        step = a * cfg.step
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
            max_time = float(np.linalg.norm(goal - self._command)) / cfg.move_speed + 0.5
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

    def render(self, camera: str) -> np.ndarray:
        """RGB image of the 'hand' or 'table' sensor camera."""
        return self._cameras.render(camera, self.data)

    def render_overview(self, camera: str = "overview", width: int = 480, height: int = 360):
        """A picture with shadows for looking at the cell (not a sensor)."""
        return self._cameras.overview(self.data, camera, width, height)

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
        self._cameras.close()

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
