"""WH §III's protocol settings and its data: the config, motions in degrees and millimetres, and the
250 (sensor vector, motion back) samples collected around the reference pose (step 1)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from course_lib.core import validate
from course_lib.wh.cell import IMAGE, RANGE, WHCell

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
            validate.count(getattr(self, name), name, low=1)
        validate.count(self.jitter_copies, "jitter_copies", low=0)
        validate.real(self.jitter_scale, "jitter_scale", low=0.0)
        validate.count(self.noise_readings, "noise_readings", low=2)
        validate.count(self.iterations, "iterations")
        validate.count(self.max_steps, "max_steps (≥ report_step)", low=self.report_step)
        for name in ("rot_range_deg", "rot_cap_deg", "trans_cap_mm", "rho"):
            validate.positive(getattr(self, name), name)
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
            validate.positive(getattr(self, name), name)
        for name in ("new_goal", "outside_start"):
            validate.reals(getattr(self, name), f"{name} (°, °, °, mm, mm, mm)", 6)

    @property
    def motion_range(self) -> np.ndarray:
        """Half-widths of the training box in SI units (rad, rad, rad, m, m, m)."""
        return np.r_[[math.radians(self.rot_range_deg)] * 3, np.asarray(self.trans_range_mm) * 1e-3]


def motion_si(motion_deg_mm: Sequence[float] | np.ndarray) -> np.ndarray:
    """(°, °, °, mm, mm, mm) → (rad, rad, rad, m, m, m)."""
    m = np.asarray(motion_deg_mm, dtype=float)
    return np.concatenate([np.radians(m[..., :3]), m[..., 3:] * 1e-3], axis=-1)


def motion_deg_mm(motion: Sequence[float] | np.ndarray) -> np.ndarray:
    """(rad, rad, rad, m, m, m) → (°, °, °, mm, mm, mm)."""
    m = np.asarray(motion, dtype=float)
    return np.concatenate([np.degrees(m[..., :3]), m[..., 3:] * 1e3], axis=-1)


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
    S: list[np.ndarray] = []
    M: list[np.ndarray] = []
    rejected = 0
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


def servo_starts(cell, config: WHConfig, rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """The servo runs' start motions: ``config.starts`` reachable poses whose noise-free reading
    is :func:`far_enough` from the cell's at its current pose (the reference); also the draws
    rejected."""
    s_true = cell.read(noise=False).vector
    _, starts, rejected = collect_usable(
        cell, config, config.starts, rng, accept=far_enough(s_true, config), noise=False
    )
    return starts, rejected


def feature_errors(S: np.ndarray, s_goal: np.ndarray) -> np.ndarray:
    """Table II's layout: per feature k (image point k, range finder k) |ΔX|, |ΔY|, |Δd|."""
    d = np.abs(np.asarray(S) - s_goal)
    image = d[..., IMAGE].reshape(d.shape[:-1] + (4, 2))
    return np.concatenate([image, d[..., RANGE][..., None]], axis=-1)
