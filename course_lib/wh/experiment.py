"""Wei & Hirzinger's multisensory servoing experiment (WH §III, Table II, Fig. 5) in the WH cell.

1. From the reference (grasp) pose, 250 random motions within the training range; at each pose
   the 12-D sensor vector S is recorded with the motion M that brings the gripper back
   (roll-pitch-yaw + translation in the gripper frame, Chapter 01), each component normalised by
   its maximum (WH §III).
2. A 12×100×6 MLP (sigmoid hidden layer, linear output) learns S → M by conjugate gradient for
   280 iterations (``nets.train_cg``); its RMS error is a percentage of each component's maximum.
   It trains on the 250 samples and on noisy copies of them (training with noise, Bishop 1995):
   noise of a few times the sensors' own spread, measured from readings at rest, so that the
   network takes each direction of the motion from the sensors that see it with the least noise
   (the ranges for the distance and the two tilts) instead of passing image noise into it.
3. Recursive motion (``servo.recursive_motion``, WH §II-B) with the caps of WH §III: the rotation
   angle of a step (angle-axis form) at most 0.5°, its translation at most 0.8 mm; below the caps
   a step is ρ = 0.25 of the recalled motion (eq. 3's scale factor), so that near the goal each
   step averages the sensor noise of several recalls. The goal is set by output shift (eq. 6,
   ``servo.output_shift``) with S_g measured at the goal; input shift (eq. 5) for comparison.
4. Baselines on the same starts: a linear map fitted by least squares to the same samples,
   uncalibrated image-based servoing with a Jacobian estimated online by Broyden updates, and
   calibrated IBVS with the analytic interaction matrix (``course_lib.wh.ibvs``), exactly and
   with a miscalibrated focal length or hand–eye rotation.

The starts are at WH's scale: each start's mean |ΔX| and |ΔY| over the four image points and
its mean |Δd| are at least the smallest of WH's Table II (12 px, 22 px, 0.8 mm), so the starts'
Table II is at least the paper's. The training range is ours (the paper does not give it), wide
enough to hold such starts: roll, pitch and yaw within ±5°, x within ±15 mm, y within ±25 mm,
z within ±7 mm. Parts of that box leave a blob outside an image or merged with the other (the
gripper raised by more than about 19 mm, or lateral and rotational offsets combined); a sample
or start drawn there is drawn again, so the 250 samples cover the part of the box where the
sensors work.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch
from tqdm import tqdm

from course_lib.core import nets, rotations, seeding, servo, validate
from course_lib.vision import blobs
from course_lib.wh import cell as wh
from course_lib.wh import ibvs
from course_lib.wh.cell import IMAGE, RANGE, WHCell, WHCellConfig

# The experiment's random streams (course_lib.core.seeding): each draw has its own, so changing one
# count (samples, starts) leaves every other draw as it was.
STREAMS = {
    "samples": 1,  # training motions
    "test samples": 2,  # held-out motions
    "starts": 3,  # servo starts
    "weights": 4,  # initial weights of the MLP
    "sample noise": 5,  # sensor noise while the samples are collected
    "servo noise": 6,  # sensor noise from then on
    "tracking": 7,  # commands of the tracking check
    "jitter": 8,  # noise of the training samples' noisy copies
}


@dataclass(frozen=True)
class WHConfig:
    """The experiment's settings: the paper's defaults where it gives them (WH §III)."""

    samples: int = 250  # WH §III: 250 random training motions
    test_samples: int = 100  # held-out motions (ours) to measure generalisation
    hidden: int = 100  # WH §III: a 12×100×6 network
    iterations: int = 280  # WH §III: 280 conjugate-gradient iterations
    jitter_copies: int = 10  # noisy copies of each training sample (0: the samples alone)
    jitter_scale: float = 3.0  # their noise: this many times each sensor's spread at rest
    noise_readings: int = 20  # readings at rest at the reference that measure that spread
    rot_range_deg: float = 5.0  # training range of roll, pitch and yaw: ±5° (ours)
    trans_range_mm: tuple[float, float, float] = (15.0, 25.0, 7.0)  # of x, y, z: ±mm (ours)
    start_min_error: tuple[float, float, float] = (12.0, 22.0, 0.8)  # WH Table II: px, px, mm
    draws_per_sample: int = 50  # give up when fewer than 1 in this many draws is usable
    rot_cap_deg: float = 0.5  # WH §III: rotation angle of one step ≤ 0.5°
    trans_cap_mm: float = 0.8  # WH §III: translation of one step ≤ 0.8 mm
    rho: float = 0.25  # scale factor ρ of ΔM = ρ·M before the caps (WH §II-B, eq. 3)
    starts: int = 20  # random starts inside the training range (the paper shows one)
    report_step: int = 50  # WH §III: errors quoted after 50 steps
    max_steps: int = 200  # a run that has not converged by then counts as a failure
    goal_readings: int = 10  # S_g (and S_ref) = mean of this many readings at rest (ours)
    tol_rot_deg: float = 0.1  # converged: recalled rotation, averaged over a window, below ...
    tol_trans_mm: float = 0.1  # ... this and its translation below this (ours)
    tol_window: int = 10  # stations averaged: sensor noise makes single recalls jitter
    new_goal: tuple[float, ...] = (2.0, -1.5, 2.5, 3.0, -2.0, 4.0)  # goal → reference (°, mm)
    outside_start: tuple[float, ...] = (6.5, -6.5, 6.0, 9.0, -9.0, 9.0)  # outside the range
    broyden_min_step: float = 0.2  # Broyden update only for steps ≥ this fraction of the caps
    # calibrated IBVS with a wrong calibration: (name, focal-length factor, hand–eye rotation
    # vector in degrees about the camera's axes)
    miscalibrations: tuple[tuple[str, float, tuple[float, float, float]], ...] = (
        ("focal +10 %", 1.1, (0.0, 0.0, 0.0)),
        ("hand-eye 3°", 1.0, (0.0, 3.0, 0.0)),
        ("hand-eye 10°", 1.0, (0.0, 10.0, 0.0)),
    )

    def __post_init__(self) -> None:
        names = ("samples", "test_samples", "hidden", "starts", "report_step", "tol_window")
        for name in names + ("goal_readings",):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be ≥ 1, got {getattr(self, name)}")
        validate.count(self.jitter_copies, "jitter_copies", low=0)
        validate.real(self.jitter_scale, "jitter_scale", low=0.0)
        validate.count(self.noise_readings, "noise_readings", low=2)
        if self.iterations < 0:
            raise ValueError(f"iterations must be ≥ 0, got {self.iterations}")
        if self.max_steps < self.report_step:
            raise ValueError(f"max_steps must be ≥ report_step, got {self.max_steps}")
        for name in ("rot_range_deg", "rot_cap_deg", "trans_cap_mm", "rho"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        validate.reals(self.trans_range_mm, "trans_range_mm", 3, low=0.0, open_low=True)
        validate.reals(self.start_min_error, "start_min_error", 3, low=0.0)
        validate.count(self.draws_per_sample, "draws_per_sample", low=1)
        for entry in self.miscalibrations:
            if len(entry) != 3 or not isinstance(entry[0], str):
                raise ValueError(
                    f"miscalibrations: each entry is (name, factor, rotvec), got {entry}"
                )
            validate.positive(entry[1], f"miscalibrations[{entry[0]!r}] focal factor")
            validate.reals(entry[2], f"miscalibrations[{entry[0]!r}] hand-eye rotation", 3)
        for name in ("tol_rot_deg", "tol_trans_mm", "broyden_min_step"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("new_goal", "outside_start"):
            if len(getattr(self, name)) != 6:
                raise ValueError(f"{name} must have 6 entries (°, °, °, mm, mm, mm)")

    @property
    def motion_range(self) -> np.ndarray:
        """Half-widths of the training box in SI units (rad, rad, rad, m, m, m)."""
        return np.r_[[math.radians(self.rot_range_deg)] * 3, np.asarray(self.trans_range_mm) * 1e-3]


def motion_si(motion_deg_mm: Sequence[float]) -> np.ndarray:
    """(°, °, °, mm, mm, mm) → (rad, rad, rad, m, m, m)."""
    m = np.asarray(motion_deg_mm, dtype=float)
    return np.concatenate([np.radians(m[..., :3]), m[..., 3:] * 1e-3], axis=-1)


def motion_deg_mm(motion: Sequence[float]) -> np.ndarray:
    """(rad, rad, rad, m, m, m) → (°, °, °, mm, mm, mm)."""
    m = np.asarray(motion, dtype=float)
    return np.concatenate([np.degrees(m[..., :3]), m[..., 3:] * 1e3], axis=-1)


# ---------------------------------------------------------------- 1. data


def sample_motions(config: WHConfig, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` motions uniform in the training box (rad, m)."""
    return rng.uniform(-1.0, 1.0, (n, 6)) * config.motion_range


def collect(
    cell: WHCell, motions: np.ndarray, progress: Callable | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """S at the pose each motion brings back to the reference; returns (S, valid).

    A sample whose reading is faulty (``valid`` False) has NaN in S.
    """
    S = np.full((len(motions), 12), np.nan)
    valid = np.zeros(len(motions), bool)
    for i, m in enumerate(motions):
        cell.place_at_motion(m)
        reading = cell.read()
        if reading.ok:
            S[i], valid[i] = reading.vector, True
        if progress is not None:
            progress(1)
    return S, valid


def collect_usable(
    cell: WHCell,
    config: WHConfig,
    n: int,
    rng: np.random.Generator,
    progress: Callable | None = None,
    accept: Callable[[np.ndarray], bool] | None = None,
    noise: bool | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """``n`` motions from the training box whose reading is usable (and ``accept(S)``, if
    given), drawn one at a time until there are ``n``; returns (S, M, draws rejected).
    ``noise`` as in :meth:`WHCell.read` (off: the draws leave the cell's noise stream alone).

    Raises ValueError when fewer than one draw in ``config.draws_per_sample`` qualifies.
    """
    S, M, rejected = [], [], 0
    while len(S) < n:
        if rejected > config.draws_per_sample * max(n, 1):
            raise ValueError(
                f"only {len(S)} of {rejected + len(S)} draws usable: the training box "
                f"(trans_range_mm={config.trans_range_mm}) or start_min_error is too large"
            )
        m = sample_motions(config, 1, rng)[0]
        cell.place_at_motion(m)
        reading = cell.read(noise)
        if reading.ok and (accept is None or accept(reading.vector)):
            S.append(reading.vector)
            M.append(m)
            if progress is not None:
                progress(1)
        else:
            rejected += 1
    return np.array(S).reshape(n, 12), np.array(M).reshape(n, 6), rejected


def far_enough(s_goal: np.ndarray, config: WHConfig) -> Callable[[np.ndarray], bool]:
    """True for a reading at least as far from ``s_goal`` as ``config.start_min_error``: mean
    |ΔX| and |ΔY| over the four image points, mean |Δd| over the four ranges (WH Table II)."""
    low = np.asarray(config.start_min_error)

    def test(s: np.ndarray) -> bool:
        return bool(np.all(feature_errors(s, s_goal).mean(0) >= low))

    return test


# ---------------------------------------------------------------- 2. the mappings


@dataclass(frozen=True)
class Normaliser:
    """Inputs to zero mean and unit spread; outputs divided by each component's maximum."""

    s_mean: np.ndarray
    s_std: np.ndarray
    m_max: np.ndarray  # WH §III: each motion component normalised by its own maximum

    @classmethod
    def fit(cls, S: np.ndarray, M: np.ndarray) -> Normaliser:
        return cls(S.mean(0), S.std(0), np.abs(M).max(0))

    def inputs(self, S: np.ndarray) -> np.ndarray:
        return (S - self.s_mean) / self.s_std

    def outputs(self, M: np.ndarray) -> np.ndarray:
        return M / self.m_max


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


@dataclass(frozen=True)
class NetworkMapping:
    """f'(S): the trained 12×100×6 MLP in numpy (fast enough for the servo loop), SI output."""

    norm: Normaliser
    w1: np.ndarray  # (hidden, 12)
    b1: np.ndarray
    w2: np.ndarray  # (6, hidden)
    b2: np.ndarray

    @classmethod
    def from_model(cls, model: torch.nn.Sequential, norm: Normaliser) -> NetworkMapping:
        lin1, lin2 = model[0], model[2]
        w = [p.detach().numpy().copy() for p in (lin1.weight, lin1.bias, lin2.weight, lin2.bias)]
        return cls(norm, *w)

    def __call__(self, S: np.ndarray) -> np.ndarray:
        h = _sigmoid(self.norm.inputs(np.asarray(S, float)) @ self.w1.T + self.b1)
        return (h @ self.w2.T + self.b2) * self.norm.m_max

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "w1": self.w1,
            "b1": self.b1,
            "w2": self.w2,
            "b2": self.b2,
            "s_mean": self.norm.s_mean,
            "s_std": self.norm.s_std,
            "m_max": self.norm.m_max,
        }

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> NetworkMapping:
        norm = Normaliser(a["s_mean"], a["s_std"], a["m_max"])
        return cls(norm, a["w1"], a["b1"], a["w2"], a["b2"])


@dataclass(frozen=True)
class LinearMapping:
    """Baseline (a): M = A·S + b fitted by least squares to the same samples, SI output."""

    norm: Normaliser
    weights: np.ndarray  # (13, 6): normalised [S, 1] → normalised M

    @classmethod
    def fit(cls, S: np.ndarray, M: np.ndarray, norm: Normaliser) -> LinearMapping:
        X = np.c_[norm.inputs(S), np.ones(len(S))]
        return cls(norm, np.linalg.lstsq(X, norm.outputs(M), rcond=None)[0])

    def __call__(self, S: np.ndarray) -> np.ndarray:
        x = self.norm.inputs(np.asarray(S, float))
        return (x @ self.weights[:-1] + self.weights[-1]) * self.norm.m_max


def rms_percent(mapping: Callable, S: np.ndarray, M: np.ndarray, norm: Normaliser) -> float:
    """RMS error in % of each component's maximum (WH §III: 4 % after training)."""
    err = norm.outputs(np.asarray([mapping(s) for s in S])) - norm.outputs(M)
    return float(np.sqrt(np.mean(err**2)) * 100)


def sensor_spread(cell: WHCell, readings: int) -> np.ndarray:
    """Standard deviation of each of the 12 sensor values over ``readings`` looks at rest at the
    current pose: the sensors' noise, measured without any model of it."""
    S = np.array([cell.sense() for _ in range(validate.count(readings, "readings", low=2))])
    return S.std(0, ddof=1)


def jittered(
    S: np.ndarray, M: np.ndarray, noise_std: np.ndarray, copies: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """The samples followed by ``copies`` noisy copies of them: S + N(0, noise_std²) per value,
    M unchanged. Training on them penalises the mapping's slope along each input in proportion
    to that input's noise variance (Bishop 1995, "Training with noise is equivalent to Tikhonov
    regularization")."""
    S, M = np.asarray(S, float), np.asarray(M, float)
    std = validate.array(noise_std, "noise_std", (S.shape[1],))
    if np.any(std < 0):
        raise ValueError(f"noise_std must be ≥ 0, got {std}")
    copies = validate.count(copies, "copies", low=0)
    noisy = [S + rng.normal(size=S.shape) * std for _ in range(copies)]
    return np.concatenate([S, *noisy]), np.tile(M, (copies + 1, 1))


def training_set(
    S: np.ndarray,
    M: np.ndarray,
    config: WHConfig,
    noise_std: np.ndarray,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """What the mappings are fitted to: the samples and ``config.jitter_copies`` noisy copies
    with ``config.jitter_scale`` × the sensors' spread at rest ``noise_std`` (:func:`jittered`)."""
    return jittered(S, M, config.jitter_scale * np.asarray(noise_std), config.jitter_copies, rng)


def train(
    S: np.ndarray, M: np.ndarray, config: WHConfig, seed: int
) -> tuple[NetworkMapping, np.ndarray, Normaliser]:
    """12×100×6 MLP trained by CG (WH §III); returns (mapping, loss per iteration, normaliser)."""
    norm = Normaliser.fit(S, M)
    model = nets.mlp([12, config.hidden, 6], hidden="sigmoid", seed=seed)
    history = nets.train_cg(model, norm.inputs(S), norm.outputs(M), config.iterations)
    return NetworkMapping.from_model(model, norm), history, norm


# ---------------------------------------------------------------- 3. the servo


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
    return float(rotations.geodesic_angle(np.eye(3), rotations.rpy_to_matrix(motion[:3])))


def wh_step(config: WHConfig) -> WHStep:
    return WHStep(math.radians(config.rot_cap_deg), config.trans_cap_mm * 1e-3, config.rho)


class Settled:
    """Convergence test (a ``tol`` callable for ``servo.recursive_motion``): the recalled
    motion, averaged over the last ``window`` stations, has an angle below ``tol_rot`` (rad) and
    a translation below ``tol_trans`` (m). Averaging keeps sensor noise from deciding alone."""

    def __init__(self, config: WHConfig, history: Sequence[np.ndarray] = ()):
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


def first_settled(recalled: Sequence[np.ndarray], config: WHConfig) -> int | None:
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


# ---------------------------------------------------------------- 4. Broyden baseline


def broyden_run(
    cell: WHCell,
    start: np.ndarray,
    s_goal: np.ndarray,
    goal_pose: np.ndarray,
    config: WHConfig,
    s_scale: np.ndarray,
) -> Run:
    """Baseline (b): uncalibrated servoing on S with a Jacobian estimated online (Broyden).

    J (12×6) maps a motion (normalised by the training box) to the change of S (normalised by
    ``s_scale``). It starts from one probing motion per axis (out by the caps and back: 12
    moves, counted as steps), then each step sends ``ΔM = −J⁺ (S − S_g)`` through the same
    caps and updates ``J ← J + (ΔS − J ΔM) ΔMᵀ / (ΔMᵀ ΔM)`` when the step is large enough for
    ΔS to rise above the sensor noise.
    """
    cell.place_at_motion(start)
    step, m_scale = wh_step(config), config.motion_range
    caps = np.r_[[step.rot_cap] * 3, [step.trans_cap] * 3]
    sensors: list[np.ndarray] = []
    poses = [cell.pose()]
    recalled: list[np.ndarray] = []
    reason = "step limit"

    def look() -> np.ndarray:
        s = cell.sense()
        sensors.append(s)
        return s

    def go(delta: np.ndarray) -> None:
        cell.move(delta)
        poses.append(cell.pose())

    try:
        s = look()
        J = np.zeros((12, 6))
        for i in range(6):
            d = np.zeros(6)
            d[i] = caps[i]
            go(d)
            J[:, i] = (look() - s) / s_scale / (caps[i] / m_scale[i])
            go(-d)
            s = look()
        done = Settled(config)
        while True:
            m = -np.linalg.lstsq(J, (s - s_goal) / s_scale, rcond=None)[0] * m_scale
            recalled.append(m)
            if done(m) and len(poses) - 1 >= config.report_step:
                reason = "converged"
                break
            if len(poses) - 1 >= config.max_steps:
                break
            delta = step(m)
            go(delta)
            s_new = look()
            dm = delta / m_scale
            size = max(step_angle(delta) / step.rot_cap, np.linalg.norm(delta[3:]) / step.trans_cap)
            if size >= config.broyden_min_step:  # smaller steps: ΔS is mostly noise
                J += np.outer((s_new - s) / s_scale - J @ dm, dm) / (dm @ dm)
            s = s_new
    except servo.SensorFault as exc:
        reason = f"sensor fault: {exc}"
    probes = 12
    settled = first_settled(recalled, config) if reason == "converged" else None
    converged_step = None if settled is None else probes + settled  # stations = steps here
    run = Run(np.array(sensors), poses, s_goal, goal_pose, converged_step, reason)
    run.true_final = cell.read(noise=False).vector
    return run


# ---------------------------------------------------------------- 5. the whole protocol

TABLE_II_PAPER = {  # WH Table II: (ΔX, ΔY px, Δd mm) per feature, start and converged
    "start": [
        (12.03, 23.33, 1.75),
        (13.91, 22.30, 0.81),
        (14.22, 25.09, 1.87),
        (14.20, 22.82, 2.72),
    ],
    "converged": [
        (0.26, 0.37, 0.125),
        (0.24, 0.27, 0.125),
        (0.74, 0.19, 0.062),
        (0.44, 0.49, 0.041),
    ],
}
PAPER = {"image_error_px": 0.37, "range_error_mm": 0.08, "train_rms_percent": 4.0}


def miscalibration_key(name: str) -> str:
    """The condition key of a miscalibrated IBVS run: ``"focal +10 %"`` → ``ibvs_focal_10_pct``."""
    slug = name.replace("%", "pct").replace("°", "deg").replace("+", "").replace("-", "_")
    return "ibvs_" + "_".join(slug.split())


def feature_errors(S: np.ndarray, s_goal: np.ndarray) -> np.ndarray:
    """Table II's layout: per feature k (image point k, range finder k) |ΔX|, |ΔY|, |Δd|."""
    d = np.abs(np.asarray(S) - s_goal)
    image = d[..., IMAGE].reshape(d.shape[:-1] + (4, 2))
    return np.concatenate([image, d[..., RANGE][..., None]], axis=-1)


def summarise(runs: Sequence[Run], config: WHConfig) -> dict:
    """Headline figures of a set of runs (errors are means over the runs)."""
    k = config.report_step
    at = [r for r in runs if len(r.sensors) > k]
    done = [r for r in runs if r.converged]
    out = {
        "runs": len(runs),
        "converged_fraction": len(done) / len(runs),
        "steps_median": float(np.median([r.converged_step for r in done])) if done else None,
        "image_error_px_start": float(np.mean([r.image_error()[0] for r in runs])),
        "range_error_mm_start": float(np.mean([r.range_error()[0] for r in runs])),
        "image_error_px_step": float(np.mean([r.image_error()[k] for r in at])) if at else None,
        "range_error_mm_step": float(np.mean([r.range_error()[k] for r in at])) if at else None,
        "failures": sorted({r.reason for r in runs if not r.converged}),
        # WH Table II per feature (rows) as |ΔX|, |ΔY| px, |Δd| mm: start and after report_step
        "table_start": np.mean([feature_errors(r.sensors[0], r.s_goal) for r in runs], 0).tolist(),
        "table_step": (
            np.mean([feature_errors(r.sensors[k], r.s_goal) for r in at], 0).tolist()
            if at
            else None
        ),
    }
    if done:
        out["image_error_px_converged"] = float(np.mean([r.image_error()[-1] for r in done]))
        out["range_error_mm_converged"] = float(np.mean([r.range_error()[-1] for r in done]))
        pose = np.array([r.pose_error() for r in done])
        out["pose_error_mm_converged"] = float(pose[:, 0].mean())
        out["pose_error_deg_converged"] = float(pose[:, 1].mean())
        true = [r for r in done if r.true_final is not None and np.all(np.isfinite(r.true_final))]
        if true:
            out["true_image_error_px_converged"] = float(
                np.mean([np.abs(r.true_final[IMAGE] - r.s_goal[IMAGE]).mean() for r in true])
            )
    if at:
        pose = np.array([r.pose_error(k) for r in at])
        out["pose_error_mm_step"] = float(pose[:, 0].mean())
        out["pose_error_deg_step"] = float(pose[:, 1].mean())
    return out


def goal_pattern(cell: WHCell, readings: int) -> np.ndarray:
    """S_g at the current pose: the mean of ``readings`` looks at rest."""
    return np.mean([cell.sense() for _ in range(readings)], axis=0)


def measure_stable_pattern(cell: WHCell, mapping: Callable, config: WHConfig) -> np.ndarray:
    """S'_ref (WH §II-C): run the unshifted mapping from the reference until it settles and
    average the last ``tol_window`` readings there (needed by the input shift, eq. 5)."""
    cell.place(cell.reference)
    traj = servo.recursive_motion(
        mapping,
        lambda _p: cell.sense(),
        cell.pose(),
        lambda _p, d: cell.move(d),
        wh_step(config),
        Settled(config),
        config.max_steps,
    )
    return traj.sensors[-config.tol_window :].mean(0)


def run_experiment(
    config: WHConfig = WHConfig(),
    seed: int = 0,
    cell_config: WHCellConfig | None = None,
    progress: bool = False,
) -> tuple[dict, dict]:
    """The full protocol; returns (figures for the report and JSON, arrays for the figures).

    ``progress`` shows tqdm bars on stderr.
    """

    def say(msg: str) -> None:
        if progress:
            print(f"   {msg}", file=sys.stderr)

    t0 = time.perf_counter()
    streams = seeding.Streams(seed, STREAMS)
    cell = WHCell(cell_config or WHCellConfig(), seed=streams.int_seed("sample noise"))
    noisy_cfg = cell.config
    figures: dict = {}
    arrays: dict = {}

    say(f"collecting {config.samples} + {config.test_samples} samples")
    total = config.samples + config.test_samples
    with tqdm(total=total, desc="samples", disable=not progress, file=sys.stderr) as bar:
        S_train, M_train, rejected = collect_usable(
            cell, config, config.samples, streams.rng("samples"), bar.update
        )
        S_test, M_test, rejected_test = collect_usable(
            cell, config, config.test_samples, streams.rng("test samples"), bar.update
        )
    cell.place(cell.reference)
    spread = sensor_spread(cell, config.noise_readings)
    S_fit, M_fit = training_set(S_train, M_train, config, spread, streams.rng("jitter"))
    say(f"training 12×{config.hidden}×6 by CG, {config.iterations} iterations")
    net, history, norm = train(S_fit, M_fit, config, streams.int_seed("weights"))
    linear = LinearMapping.fit(S_fit, M_fit, norm)
    plain, _, plain_norm = train(S_train, M_train, config, streams.int_seed("weights"))
    figures.update(
        train_samples=int(len(S_train)),
        fitted_rows=int(len(S_fit)),
        sensor_spread=spread.tolist(),
        rejected_samples=int(rejected + rejected_test),
        no_jitter_train_rms_percent=rms_percent(plain, S_train, M_train, plain_norm),
        no_jitter_test_rms_percent=rms_percent(plain, S_test, M_test, plain_norm),
        train_rms_percent=rms_percent(net, S_train, M_train, norm),
        test_rms_percent=rms_percent(net, S_test, M_test, norm),
        linear_train_rms_percent=rms_percent(linear, S_train, M_train, norm),
        linear_test_rms_percent=rms_percent(linear, S_test, M_test, norm),
    )
    arrays.update(history=history, **{f"net_{k}": v for k, v in net.arrays().items()})

    cell.rng = streams.rng("servo noise")
    cell.place(cell.reference)
    s_ref_single = cell.sense()  # one noisy look at the reference
    s_ref = goal_pattern(cell, config.goal_readings)  # S_ref as the servo uses it
    figures["network_offset_at_reference"] = motion_deg_mm(net(s_ref)).round(4).tolist()
    s_true = cell.read(noise=False).vector  # the noise-free reference pattern
    say(f"drawing {config.starts} starts at least {config.start_min_error} (px, px, mm) away")
    _, starts, start_rejected = collect_usable(
        cell,
        config,
        config.starts,
        streams.rng("starts"),
        accept=far_enough(s_true, config),
        noise=False,
    )
    figures["start_draws_rejected"] = start_rejected
    s_scale = norm.s_std

    def runs_of(name: str, make_run: Callable[[np.ndarray], Run]) -> list[Run]:
        bar = tqdm(starts, desc=name, disable=not progress, file=sys.stderr, leave=False)
        return [make_run(m) for m in bar]

    ref = cell.reference
    mlp_runs = runs_of(
        "MLP, output shift",
        lambda m: servo_run(cell, servo.output_shift(net, s_ref), m, s_ref, ref, config),
    )
    outside = servo_run(
        cell, servo.output_shift(net, s_ref), motion_si(config.outside_start), s_ref, ref, config
    )
    lin_runs = runs_of(
        "linear map, output shift",
        lambda m: servo_run(cell, servo.output_shift(linear, s_ref), m, s_ref, ref, config),
    )
    broyden_runs = runs_of(
        "Broyden Jacobian", lambda m: broyden_run(cell, m, s_ref, ref, config, s_scale)
    )
    cell.place(ref)
    calib = ibvs.wh_calibration(cell)  # what a perfect calibration of the cell gives
    ibvs_runs = runs_of(
        "calibrated IBVS",
        lambda m: servo_run(
            cell, ibvs.IBVSMapping.from_calibration(calib, s_ref), m, s_ref, ref, config
        ),
    )
    miscal_runs = {}
    for name, focal, hand_eye in config.miscalibrations:
        wrong = ibvs.IBVSMapping.from_calibration(calib.miscalibrated(focal, hand_eye), s_ref)
        miscal_runs[name] = runs_of(
            f"IBVS, {name}",
            lambda m, f=wrong: servo_run(cell, f, m, s_ref, ref, config),
        )
    say("measuring the stable pattern S'_ref of the unshifted network")
    s_stable = measure_stable_pattern(cell, net, config)
    input_runs = runs_of(
        "MLP, input shift",
        lambda m: servo_run(cell, servo.input_shift(net, s_ref, s_stable), m, s_ref, ref, config),
    )
    rho_one = replace(config, rho=1.0)
    rho_one_runs = runs_of(
        "MLP, rho = 1",
        lambda m: servo_run(cell, servo.output_shift(net, s_ref), m, s_ref, ref, rho_one),
    )
    plain_runs = runs_of(
        "MLP without noisy copies",
        lambda m: servo_run(cell, servo.output_shift(plain, s_ref), m, s_ref, ref, config),
    )
    plain_rho_one_runs = runs_of(
        "MLP without noisy copies, rho = 1",
        lambda m: servo_run(cell, servo.output_shift(plain, s_ref), m, s_ref, ref, rho_one),
    )
    single_runs = runs_of(
        "MLP, S_ref from a single reading",
        lambda m: servo_run(
            cell, servo.output_shift(net, s_ref_single), m, s_ref_single, ref, config
        ),
    )
    goal_pose = cell.place_at_motion(motion_si(config.new_goal))
    s_goal = goal_pattern(cell, config.goal_readings)
    goal_runs = runs_of(
        "MLP, new goal by output shift",
        lambda m: servo_run(cell, servo.output_shift(net, s_goal), m, s_goal, goal_pose, config),
    )
    cell.config = replace(noisy_cfg, noise=replace(noisy_cfg.noise, enabled=False))
    cell.place(cell.reference)
    s_ref_free = goal_pattern(cell, 1)
    free_runs = runs_of(
        "MLP, noise-free",
        lambda m: servo_run(cell, servo.output_shift(net, s_ref_free), m, s_ref_free, ref, config),
    )
    cell.config = noisy_cfg

    say("fault demonstrations")
    faults = fault_demos(cell, net, starts[0], s_ref, config)

    conditions = {
        "mlp_output_shift": summarise(mlp_runs, config),
        "mlp_input_shift": summarise(input_runs, config),
        "mlp_single_reading_goal": summarise(single_runs, config),
        "mlp_rho_one": summarise(rho_one_runs, rho_one),
        "mlp_no_jitter": summarise(plain_runs, config),
        "mlp_no_jitter_rho_one": summarise(plain_rho_one_runs, rho_one),
        "mlp_noise_free": summarise(free_runs, config),
        "mlp_new_goal": summarise(goal_runs, config),
        "linear_output_shift": summarise(lin_runs, config),
        "broyden": summarise(broyden_runs, config),
        "ibvs": summarise(ibvs_runs, config),
        **{miscalibration_key(n): summarise(r, config) for n, r in miscal_runs.items()},
        "outside_start": summarise([outside], config),
    }
    mlp, free, goal = (
        conditions[k] for k in ("mlp_output_shift", "mlp_noise_free", "mlp_new_goal")
    )
    inp = conditions["mlp_input_shift"]
    figures.update(
        starts=config.starts,
        converged_fraction=mlp["converged_fraction"],
        image_error_px_start_mean=mlp["image_error_px_start"],
        range_error_mm_start_mean=mlp["range_error_mm_start"],
        image_error_px_mean=mlp["image_error_px_step"],
        range_error_mm_mean=mlp["range_error_mm_step"],
        steps_to_converge_median=mlp["steps_median"],
        image_error_px_converged=mlp.get("image_error_px_converged"),
        range_error_mm_converged=mlp.get("range_error_mm_converged"),
        pose_error_mm_mean=mlp.get("pose_error_mm_step"),
        pose_error_deg_mean=mlp.get("pose_error_deg_step"),
        image_error_px_noise_free=free["image_error_px_step"],
        range_error_mm_noise_free=free["range_error_mm_step"],
        image_error_px_noise_free_converged=free.get("image_error_px_converged"),
        range_error_mm_noise_free_converged=free.get("range_error_mm_converged"),
        noise_free_converged_fraction=free["converged_fraction"],
        noise_free_steps_median=free["steps_median"],
        new_goal_image_error_px_mean=goal["image_error_px_step"],
        new_goal_range_error_mm_mean=goal["range_error_mm_step"],
        new_goal_converged_fraction=goal["converged_fraction"],
        new_goal_pose_error_mm=goal.get("pose_error_mm_step"),
        new_goal_pose_error_deg=goal.get("pose_error_deg_step"),
        input_shift_converged_fraction=inp["converged_fraction"],
        input_shift_steps_median=inp["steps_median"],
        linear_baseline_converged_fraction=conditions["linear_output_shift"]["converged_fraction"],
        broyden_converged_fraction=conditions["broyden"]["converged_fraction"],
        ibvs_converged_fraction=conditions["ibvs"]["converged_fraction"],
        ibvs_image_error_px_mean=conditions["ibvs"]["image_error_px_step"],
        ibvs_range_error_mm_mean=conditions["ibvs"]["range_error_mm_step"],
        miscalibrations=[
            {"name": n, "key": miscalibration_key(n), "focal_scale": f, "hand_eye_deg": list(r)}
            for n, f, r in config.miscalibrations
        ],
        outside_start_converged=outside.converged,
        outside_start_image_error_px=float(outside.image_error()[-1]),
        outside_start_range_error_mm=float(outside.range_error()[-1]),
        faults={k: v["reason"] for k, v in faults.items()},
    )
    k = config.report_step
    arrays.update(
        starts=starts,
        image_error=np.array([_pad(r.image_error(), config.max_steps + 1) for r in mlp_runs]),
        range_error=np.array([_pad(r.range_error(), config.max_steps + 1) for r in mlp_runs]),
        first_features=feature_errors(mlp_runs[0].sensors, s_ref),
        table_start=np.mean([feature_errors(r.sensors[0], s_ref) for r in mlp_runs], 0),
        table_converged=_mean_features(
            [feature_errors(r.sensors[-1], s_ref) for r in mlp_runs if r.converged]
        ),
        table_step=np.mean(
            [feature_errors(r.sensors[k], s_ref) for r in mlp_runs if len(r.sensors) > k], 0
        ),
        outside_image_error=outside.image_error(),
        outside_range_error=outside.range_error(),
        outside_features=feature_errors(outside.sensors, s_ref),
    )
    named = [("linear", lin_runs), ("broyden", broyden_runs), ("goal", goal_runs)]
    named += [("ibvs", ibvs_runs)] + [(miscalibration_key(n), r) for n, r in miscal_runs.items()]
    for name, runs in named:
        arrays[f"{name}_image_error"] = np.array(
            [_pad(r.image_error(), config.max_steps + 13) for r in runs]
        )
    for name, demo in faults.items():
        arrays[f"fault_{name}_image_error"] = demo["image_error"]
    figures["conditions"] = conditions
    figures["fault_demos"] = {
        k: {kk: vv for kk, vv in v.items() if kk != "image_error"} for k, v in faults.items()
    }
    figures["tracking_error_mm"] = tracking_error(cell, config, streams.rng("tracking"))
    figures["seconds"] = round(time.perf_counter() - t0, 1)
    cell.close()
    return figures, arrays


def _mean_features(errors: list[np.ndarray]) -> np.ndarray:
    """Mean (4 features, ΔX ΔY Δd) over runs; NaN where no run qualifies (none converged)."""
    return np.mean(errors, 0) if errors else np.full((4, 3), np.nan)


def _pad(x: np.ndarray, n: int) -> np.ndarray:
    """``x`` cut or padded with NaN to length ``n`` (runs stop at different steps)."""
    out = np.full(n, np.nan)
    out[: min(n, len(x))] = x[:n]
    return out


def tracking_error(cell: WHCell, config: WHConfig, rng: np.random.Generator, n: int = 50) -> dict:
    """Executed vs commanded motion for ``n`` random capped commands about the reference."""
    cell.place(cell.reference)
    step = wh_step(config)
    errors = []
    for _ in range(n):
        command = step(sample_motions(config, 1, rng)[0])
        target = cell.pose() @ wh.motion_to_transform(command)
        errors.append(wh.pose_error(cell.move(command), target))
    e = np.array(errors)
    return {
        "commands": n,
        "position_mm_mean": float(e[:, 0].mean()),
        "position_mm_max": float(e[:, 0].max()),
        "rotation_deg_mean": float(e[:, 1].mean()),
        "rotation_deg_max": float(e[:, 1].max()),
    }


def fault_demos(
    cell: WHCell, net: NetworkMapping, start: np.ndarray, s_ref: np.ndarray, config: WHConfig
) -> dict[str, dict]:
    """A range finder dies / a blob disappears at station 10, with and without the guard."""
    at = 10
    breaks = {
        "dead_range_finder": lambda c, on: c.kill_range_finder(1, on),
        "lost_blob": lambda c, on: c.hide_blob(1, on),
    }
    out = {}
    short = replace(config, max_steps=config.report_step)
    for name, brk in breaks.items():
        for guard in (True, False):

            def fault(c: WHCell, station: int, brk=brk) -> None:
                brk(c, station >= at)

            try:
                run = servo_run(
                    cell,
                    servo.output_shift(net, s_ref),
                    start,
                    s_ref,
                    cell.reference,
                    short,
                    guard=guard,
                    fault=fault,
                )
                reason = run.reason
            finally:
                brk(cell, False)
            dist, angle = run.pose_error()
            key = f"{name}_{'guarded' if guard else 'unguarded'}"
            out[key] = {
                "reason": reason,
                "steps": len(run.poses) - 1,
                "final_pose_error_mm": dist,
                "final_pose_error_deg": angle,
                "image_error": _pad(run.image_error(), short.max_steps + 1),
            }
    return out


# ---------------------------------------------------------------- speed


def bench() -> dict[str, float]:
    """``python -m course_lib bench``: one servo step of the WH cell and its parts (ms)."""
    from course_lib.course.bench import timeit

    torch.set_num_threads(1)
    config = WHConfig()
    cell = WHCell()
    rng = np.random.default_rng(0)
    norm = Normaliser(np.zeros(12), np.ones(12), config.motion_range)
    net = NetworkMapping.from_model(nets.mlp([12, config.hidden, 6], seed=0), norm)
    s_ref = cell.sense()
    mapping, step = servo.output_shift(net, s_ref), wh_step(config)
    small = sample_motions(config, 1, rng)[0] * 0.05

    def servo_step() -> None:  # sense (2 renders, blobs, ranges, noise), recall, cap, move
        cell.move(step(mapping(cell.sense())))

    def physics() -> None:  # one control period of the joint servos
        cell.settle()

    images = cell.images()
    figures = {
        "wh_servo_step_ms": timeit(servo_step, 50, warmup=3),
        "wh_physics_only_step_ms": timeit(physics, 50),
        "wh_render_pair_ms": timeit(cell.images, 50),
        "wh_blob_detect_pair_ms": timeit(
            lambda: [blobs.detect(im, cell.blob_config) for im in images], 50
        ),
        "wh_ik_ms": timeit(lambda: cell.command(small), 50),
        "wh_network_ms": timeit(lambda: mapping(s_ref), 200),
    }
    cell.close()
    return figures
