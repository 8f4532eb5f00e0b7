"""Recursive motion in the WH cell (step 3, WH §II-B, §III): the capped step, when a run has
settled, and one servo run from a start pose."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from course_lib.core import rotations, servo, validate
from course_lib.wh import cell as wh
from course_lib.wh.cell import IMAGE, RANGE, WHCell
from course_lib.wh.protocol import WHConfig


@dataclass(frozen=True)
class WHStep:
    """ΔM from M (WH §III): the rotation scaled in angle-axis form to at most ``rot_cap`` rad,
    the translation to at most ``trans_cap`` m; ρ scales both first (WH §II-B)."""

    rot_cap: float = math.radians(0.5)
    trans_cap: float = 0.8e-3
    rho: float = 1.0

    def __call__(self, motion: np.ndarray) -> np.ndarray:
        m = servo.as_vector(motion, "recalled motion", 6)
        rotvec = self.rho * rotations.matrix_to_rotvec(rotations.rpy_to_matrix(m[:3]))
        angle = float(np.linalg.norm(rotvec))
        if angle > self.rot_cap:
            rotvec *= self.rot_cap / angle
        t = self.rho * m[3:]
        dist = float(np.linalg.norm(t))
        if dist > self.trans_cap:
            t = t * (self.trans_cap / dist)
        return np.r_[rotations.matrix_to_rpy(rotations.rotvec_to_matrix(rotvec)), t]


def step_angle(motion: np.ndarray) -> float:
    """Rotation angle (rad) of a motion's roll-pitch-yaw part."""
    motion = validate.array(motion, "motion (°, °, °, mm, mm, mm in SI)", (6,))
    return float(rotations.geodesic_angle(np.eye(3), rotations.rpy_to_matrix(motion[:3])))


def _config(config: WHConfig) -> WHConfig:
    if not isinstance(config, WHConfig):
        raise validate.ArgumentTypeError(f"config must be a WHConfig, got {config!r}")
    return config


def wh_step(config: WHConfig) -> WHStep:
    _config(config)
    return WHStep(math.radians(config.rot_cap_deg), config.trans_cap_mm * 1e-3, config.rho)


class Settled:
    """Convergence test (a ``tol`` callable for ``servo.recursive_motion``): the recalled
    motion, averaged over the last ``window`` stations, has an angle below ``tol_rot`` (rad) and
    a translation below ``tol_trans`` (m). Averaging keeps sensor noise from deciding alone."""

    def __init__(self, config: WHConfig, history: Sequence[np.ndarray] | np.ndarray = ()):
        _config(config)
        self.tol_rot = math.radians(config.tol_rot_deg)
        self.tol_trans = config.tol_trans_mm * 1e-3
        self.window = config.tol_window
        self.history: list[np.ndarray] = [np.asarray(m, float) for m in history]

    def __call__(self, motion: np.ndarray) -> bool:
        self.history.append(np.asarray(motion, float))
        if len(self.history) < self.window:
            return False
        mean = np.mean(self.history[-self.window :], axis=0)
        return step_angle(mean) < self.tol_rot and float(np.linalg.norm(mean[3:])) < self.tol_trans


def first_settled(recalled: Sequence[np.ndarray] | np.ndarray, config: WHConfig) -> int | None:
    """The first station at which :class:`Settled` holds, or None."""
    test = Settled(config)
    return next((k for k, m in enumerate(recalled) if test(m)), None)


def never(_: np.ndarray) -> bool:
    return False


@dataclass
class Run:
    """One servo run from one start: the sensor readings, poses and how it ended."""

    sensors: np.ndarray  # (k+1, 12) measured S at each station
    poses: list[np.ndarray]  # gripper pose at each station
    s_goal: np.ndarray  # the goal pattern the run aims at
    goal_pose: np.ndarray
    converged_step: int | None  # first station where the recalled motion was small
    reason: str  # how the run ended (servo.Trajectory.reason)
    true_final: np.ndarray | None = None  # noise-free S at the last pose (for the true error)

    @property
    def converged(self) -> bool:
        return self.converged_step is not None

    def image_error(self) -> np.ndarray:
        """Mean |ΔX|, |ΔY| over the 8 image coordinates at each station (px)."""
        return np.abs(self.sensors[:, IMAGE] - self.s_goal[IMAGE]).mean(1)

    def range_error(self) -> np.ndarray:
        """Mean |Δd| over the 4 ranges at each station (mm)."""
        return np.abs(self.sensors[:, RANGE] - self.s_goal[RANGE]).mean(1)

    def pose_error(self, station: int = -1) -> tuple[float, float]:
        return wh.pose_error(self.poses[station], self.goal_pose)


def servo_run(
    cell: WHCell,
    mapping: Callable,
    start: np.ndarray,
    s_goal: np.ndarray,
    goal_pose: np.ndarray,
    config: WHConfig,
    guard: bool = True,
    fault: Callable[[WHCell, int], None] | None = None,
    step: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Run:
    """Recursive motion from the start motion ``start`` (SI) with an already shifted mapping.

    ``report_step`` steps are always taken (WH §III quotes the errors after 50), then the run
    goes on until the recalled motion is small or ``max_steps``. ``fault(cell, station)`` may
    break a sensor at a chosen station (the fault demonstrations); ``step`` replaces the
    WH step rule (:class:`WHStep` with the config's caps).
    """
    cell.place_at_motion(start)
    station = [0]

    unreachable: list[str] = []

    def move(pose: np.ndarray, delta: np.ndarray) -> np.ndarray:
        try:
            return cell.move(delta)
        except ValueError as exc:  # the arm cannot go there: stop at the next look
            unreachable.append(str(exc))
            return pose

    def sense(_pose: np.ndarray) -> np.ndarray:
        if unreachable:
            raise servo.SensorFault(f"arm: {unreachable[0]}")
        if fault is not None:
            fault(cell, station[0])
        station[0] += 1
        return cell.sense(guard=guard)

    step = step or wh_step(config)
    first = servo.recursive_motion(
        mapping, sense, cell.pose(), move, step, never, config.report_step
    )
    parts = [first]
    if first.reason == "step limit":  # go on from the same station until settled
        done = Settled(config, first.recalled[-(config.tol_window - 1) :])
        rest = config.max_steps - config.report_step
        parts.append(servo.recursive_motion(mapping, sense, cell.pose(), move, step, done, rest))
    recalled = np.concatenate([first.recalled] + [p.recalled[1:] for p in parts[1:]])
    sensors = np.concatenate([first.sensors] + [p.sensors[1:] for p in parts[1:]])
    poses = first.positions + [x for p in parts[1:] for x in p.positions[1:]]
    # converged: the run stopped settled (at report_step or later, by design); its step count
    # is the first station where it was settled
    converged_step = first_settled(recalled, config) if parts[-1].converged else None
    if parts[-1].converged and converged_step is None:
        converged_step = config.report_step  # settled on the second look at that station
    reason = f"stopped: {unreachable[0]}" if unreachable else parts[-1].reason
    final = cell.read(noise=False)
    return Run(sensors, poses, s_goal, goal_pose, converged_step, reason, final.vector)
