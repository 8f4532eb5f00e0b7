"""The combined system: LRC → SRC hand-over → grasp (LR §IV, Fig. 2, §VIII).

Every control period (100 ms) the system looks at both cameras and picks one controller:

1. the object is in the hand camera's activation area, ``max_i |ι_i^H| ≤ 0.9`` (LR §IV-A), and
   the tool is at the heights the short-range controller (SRC) acts in (``src.heights``; see
   below): if the SRC decides to grasp — its success predictor fires,
   ``σ(ι^H) ≥ θ`` (LR §VI-A), at a height where σ's verdict counts — the fingers close (the real
   grasp test); otherwise the SRC takes one action;
2. otherwise, if the table camera sees the object, the long-range controller (LRC) moves the tool
   one period towards its target (LR §VII);
3. otherwise neither camera sees it: a sensor fault. The arm holds still (zero motion) — it is
   never driven blind — and the attempt is abandoned as ``object_lost`` once the object has
   been out of sight for ``lost_timeout`` seconds.

The SRC takes charge only in the states it was trained from (LR §VII: it started 10 cm above
the table in training, and the LRC holds that height for this reason). A start high above the
bowl may already show the bowl in the activation area; there the LRC first brings the tool down
to its height. Handed such a start, the SRC — which never saw such a height — would come to rest
above the band where σ's verdict counts. Only when the table camera does not see the object
does the SRC act at any height: it is then the one controller that sees it. The ablation
``CombinedConfig(height_condition=False)`` drops this condition (LR's image rule alone).

The hand-over itself is LR's (§IV-A): the SRC takes over as soon as the object is in the
activation area, also in the middle of an LRC move. The ablation ``CombinedConfig.settle_first``
waits instead until the LRC's move has arrived at its target, 10 cm above the table and nearly
at rest, the state the SRC started from in training (LR §VII). On the committed paired draws it
grasped significantly less under an LRC bias, nowhere significantly more, and took longer
(:mod:`course_lib.lr.handover_rule`), so it is off by default.

The choice is made afresh every frame, so the system is reactive: when a moving object leaves the
hand camera's activation area the LRC takes over again (LR §VIII-A, pursuit).

Also here: the scripted oracle that knows the true object position (an upper bound on speed),
the turntable (LR §VIII-A) and the vision-error injections (LR §VIII-B).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from course_lib.core import validate
from course_lib.lr.activation import ACTIVATION, in_activation_area
from course_lib.lr.long_range import LongRangeController
from course_lib.lr.success import within_heights
from course_lib.lr.types import Cell, HandObservation

SRC = "src"
LRC = "lrc"
HOLD = "hold"
# m: a tool held at the band's edge counts as in it, whatever the last bits of its height
BAND_SLACK = 1e-9


@dataclass(frozen=True)
class CombinedConfig:
    """Hand-over rules of the combined system."""

    activation: float = ACTIVATION  # SRC activation area max_i |ι_i^H| ≤ 0.9 (LR §IV-A)
    max_time: float = 20.0  # s: an attempt that has not grasped by then is a failure
    lost_timeout: float = 1.0  # s out of sight of both cameras before the attempt is abandoned
    # False: LR's rule (§IV-A), the SRC takes over at once; True: the ablation, the SRC starts
    # only where the LRC's move ends (run_attempt; chosen by lr.handover_rule's paired tests)
    settle_first: bool = False
    settle_tolerance: float = 0.01  # m from the LRC target that counts as settled
    # ours: the SRC acts only at src.heights while the table camera sees the object (False: the
    # ablation, LR's image rule alone; module docstring)
    height_condition: bool = True
    stall_time: float = 2.0  # s of an unchanged SRC state before the attempt ends as "stalled"

    def __post_init__(self) -> None:
        validate.real(self.activation, "activation", low=0.0, high=1.0, open_low=True)
        for name in ("max_time", "lost_timeout", "settle_tolerance", "stall_time"):
            validate.positive(getattr(self, name), name)
        for flag in ("settle_first", "height_condition"):
            if not isinstance(getattr(self, flag), bool | np.bool_):
                raise validate.ArgumentTypeError(
                    f"{flag} must be True or False, got {getattr(self, flag)!r}"
                )


def choose_mode(
    hand: np.ndarray | None,
    table: np.ndarray | None,
    activation: float = ACTIVATION,
    tool_z: float | None = None,
    heights: tuple[float, float] | None = None,
) -> str:
    """Which controller acts this frame: "src" in the activation area with the tool at the SRC's
    ``heights`` (None: any; see the module docstring), else "lrc" if the table camera sees the
    object, else "hold" (sensor fault: stand still). With the table camera blind the SRC acts
    at any height."""
    if in_activation_area(hand, activation):
        if table is None or tool_z is None or within_heights(tool_z, heights, BAND_SLACK):
            return SRC
        return LRC  # the LRC brings the tool to the SRC's heights first
    return LRC if table is not None else HOLD


class ShortRangePolicy(Protocol):
    """What the combined system hands over to, e.g.
    :class:`course_lib.lr.short_range.ShortRangeController`."""

    def __call__(self, observation: HandObservation, /) -> np.ndarray:
        """The action in {−1, 0, 1}³ for this control period."""

    def should_grasp(self, observation: HandObservation, /) -> bool:
        """Close the fingers now: the one owner of this decision (σ ≥ θ, LR §VI-A)."""

    def sigma(self, observation: HandObservation, /) -> float | None:
        """σ(ι^H) for the record (None where the hand camera does not see the object)."""

    @property
    def heights(self) -> tuple[float, float] | None:
        """The tool heights τ_z (m) the SRC acts in (those it was trained in), or None: any."""


@dataclass
class Frame:
    """One control period of an attempt (for the frame-by-frame figures)."""

    time: float  # s since the attempt started
    mode: str  # "lrc", "src" or "hold"
    tool: np.ndarray  # tool position before the command
    hand: np.ndarray | None
    table: np.ndarray | None
    bowl: np.ndarray  # true bowl position (for plots only; no controller reads it)
    sigma: float | None = None  # σ(ι^H) where the SRC was active
    hand_image: np.ndarray | None = None
    table_image: np.ndarray | None = None


@dataclass
class Attempt:
    """The outcome of one grasp attempt."""

    success: bool  # the bowl was picked up
    reason: str  # "grasped", "grasp_failed", "stalled", "timeout" or "object_lost"
    time: float  # s from the first motion to finger closure (or to giving up)
    lrc_frames: int = 0
    src_frames: int = 0
    hold_frames: int = 0
    frames: list[Frame] = field(default_factory=list)


Observer = Callable[[Any], Any]  # observation → (possibly perturbed) observation
BowlPath = Callable[[float], np.ndarray]  # s since the start → bowl (x, y)


def run_attempt(
    cell: Cell,
    lrc: LongRangeController,
    src: ShortRangePolicy,
    config: CombinedConfig = CombinedConfig(),
    bowl_path: BowlPath | None = None,
    observer: Observer | None = None,
    record: bool = False,
    closing_delay: Callable[[Any], float] | None = None,
) -> Attempt:
    """One grasp attempt from the cell's current state with the LRC → SRC hand-over (LR §VIII).

    ``src`` is the short-range controller: its action while it is in charge (in the activation
    area and at ``src.heights``, see the module docstring), and its ``should_grasp`` the one
    decision to close the fingers (σ ≥ θ where σ's verdict counts, as in
    Chapter 06's runs). ``bowl_path`` moves the bowl kinematically between frames
    (turntable); ``observer`` perturbs what the controllers see (image noise).
    ``closing_delay(cell)`` is the time the cell's grasp test still needs before the fingers
    close (e.g. its descent to the grasp height), counted into the attempt's time.

    With ``config.settle_first`` the SRC takes over from the LRC only once the LRC's move has
    come within ``settle_tolerance`` of its target — at the LRC's height and nearly at rest, the
    state the SRC was trained from (LR §VII) — rather than as soon as the bowl enters the
    activation area, possibly mid-flight; while the SRC is active the rule of §1 applies as is.

    An SRC whose observation (hand point and tool position) has not changed for
    ``config.stall_time`` seconds without deciding to grasp has come to rest at a fixed point: a
    deterministic policy in an unchanging scene will never leave it, so the attempt ends as
    ``stalled`` (it would otherwise run into ``timeout``).
    """
    see = observer or (lambda o: o)
    t0 = cell.time
    period = cell.config.control_period
    counts = {LRC: 0, SRC: 0, HOLD: 0}
    frames: list[Frame] = []
    blind = 0.0

    def done(success: bool, reason: str) -> Attempt:
        return Attempt(
            success, reason, cell.time - t0, counts[LRC], counts[SRC], counts[HOLD], frames
        )

    obs = see(cell.observe())
    settled, last = not config.settle_first, None
    still, anchor = 0, None  # SRC frames without change, and the state they are compared with
    while cell.time - t0 < config.max_time - 1e-9:
        heights = src.heights if config.height_condition else None
        mode = choose_mode(obs.hand, obs.table, config.activation, obs.tool[2], heights)
        if mode == SRC and last == LRC and not settled:
            mode = LRC if obs.table is not None else HOLD  # let the LRC's move finish first
        sigma = src.sigma(obs) if mode == SRC else None
        if record:
            frames.append(
                Frame(
                    cell.time - t0,
                    mode,
                    np.array(obs.tool, float),
                    obs.hand,
                    obs.table,
                    np.array(cell.bowl_position, float),
                    sigma,
                    getattr(obs, "hand_image", None),
                    getattr(obs, "table_image", None),
                )
            )
        if mode == SRC and src.should_grasp(obs):
            result = done(False, "")  # time stops at finger closure
            result.time += closing_delay(cell) if closing_delay else 0.0
            outcome = cell.grasp_test()
            result.success = bool(outcome.success)
            result.reason = "grasped" if outcome.success else "grasp_failed"
            return result
        counts[mode] += 1
        if bowl_path is not None:  # the bowl moves on; the camera sees it one frame later
            cell.set_bowl_xy(bowl_path(cell.time - t0))
        if mode == SRC:
            blind = 0.0
            state = np.concatenate([np.asarray(obs.hand, float), np.asarray(obs.tool, float)])
            if anchor is not None and np.abs(state - anchor).max() < 1e-4:
                still += 1
                if still * period >= config.stall_time - 1e-9:
                    return done(False, "stalled")
            else:
                still, anchor = 0, state
            raw = cell.step(np.asarray(src(obs), dtype=int))
        elif mode == LRC:
            blind, still, anchor = 0.0, 0, None
            target = lrc.target(obs.table)
            raw = cell.move_to(target, max_time=period)
            if config.settle_first:
                settled = bool(
                    np.linalg.norm(np.asarray(raw.tool) - target) < config.settle_tolerance
                )
        else:
            raw = cell.step(np.zeros(3, dtype=int))  # hold still: never drive blind
            blind += period
            if blind >= config.lost_timeout - 1e-9:
                return done(False, "object_lost")
        last = mode
        obs = see(raw)
    return done(False, "timeout")


def run_oracle(
    cell: Cell,
    grasp_point: Callable[[Any], np.ndarray],
    config: CombinedConfig = CombinedConfig(),
    bowl_path: BowlPath | None = None,
    tolerance: float = 0.003,
    closing_delay: Callable[[Any], float] | None = None,
) -> Attempt:
    """The scripted controller that knows the true object position: the speed upper bound.

    ``grasp_point(cell)`` gives a tool position (x, y, z) known to grasp the bowl where it is now
    (computed from the true bowl position, which no learned controller reads). The tool moves
    straight there at the cell's Cartesian speed and closes the fingers on arrival
    (``closing_delay`` as in :func:`run_attempt`).
    """
    t0 = cell.time
    period = cell.config.control_period
    frames = 0
    while cell.time - t0 < config.max_time - 1e-9:
        target = np.asarray(grasp_point(cell), dtype=float)
        if np.linalg.norm(cell.tool_position - target) < tolerance:
            t_close = cell.time - t0 + (closing_delay(cell) if closing_delay else 0.0)
            outcome = cell.grasp_test()
            reason = "grasped" if outcome.success else "grasp_failed"
            return Attempt(bool(outcome.success), reason, t_close, lrc_frames=frames)
        if bowl_path is not None:
            cell.set_bowl_xy(bowl_path(cell.time - t0))
        cell.move_to(target, max_time=period)
        frames += 1
    return Attempt(False, "timeout", cell.time - t0, lrc_frames=frames)


# ---------------------------------------------------------------- pursuit (LR §VIII-A)


@dataclass(frozen=True)
class Turntable:
    """A bowl carried on a circle: ``position(t) = centre + r (cos(ωt + φ), sin(ωt + φ))``.

    The paper's largest radius, 10 cm, moved the bowl at 2.1 cm/s (LR §VIII-A), so the table
    turns at ω = 0.21 rad/s and the bowl's speed is ω·r.
    """

    radius: float  # m, 0–0.10 in LR §VIII-A
    centre: tuple[float, float] = (0.0, 0.0)  # m, working-area frame
    angular_speed: float = 0.21  # rad/s: 2.1 cm/s at r = 10 cm (LR §VIII-A)
    phase: float = 0.0  # rad: angle of the bowl at t = 0

    def __post_init__(self) -> None:
        validate.real(self.radius, "radius (m, LR §VIII-A)", low=0.0, high=0.10 + 1e-12)
        validate.real(self.angular_speed, "angular_speed")
        validate.real(self.phase, "phase")
        validate.reals(self.centre, "centre", 2)

    @property
    def speed(self) -> float:
        """The bowl's speed along its circle, m/s."""
        return abs(self.angular_speed) * self.radius

    def position(self, t: float) -> np.ndarray:
        """Bowl (x, y) at time ``t`` s."""
        a = self.angular_speed * t + self.phase
        return np.asarray(self.centre, float) + self.radius * np.array([np.cos(a), np.sin(a)])

    __call__ = position


# ---------------------------------------------------------------- vision errors (LR §VIII-B)


def error_axes(n_directions: int) -> np.ndarray:
    """Unit rotation axes in the camera's image plane, evenly spaced in angle, shape (n, 3).

    In camera coordinates (x right, y up, z backwards, MuJoCo's convention) a rotation about
    ``(cos φ, sin φ, 0)`` tilts the optical axis towards direction φ + 90° in the image; together
    the axes turn the view "in any direction" (LR §VIII-B).
    """
    n_directions = validate.count(n_directions, "n_directions", low=1)
    phi = 2 * np.pi * np.arange(n_directions) / n_directions
    return np.column_stack([np.cos(phi), np.sin(phi), np.zeros(n_directions)])


def rotate_table_camera(cell: Cell, axis: np.ndarray, degrees: float) -> None:
    """Turn the cell's table camera by ``degrees`` about an ``axis`` in its own frame.

    The rotation is split exactly into intrinsic X-Y-Z Euler angles (SciPy) and applied through
    the cell's per-axis :meth:`rotate_table_camera`, which composes in the camera's frame.
    """
    from scipy.spatial.transform import Rotation

    a = validate.array(axis, "axis", (3,))
    if not np.isclose(np.linalg.norm(a), 1.0):
        raise ValueError(f"axis must be a unit 3-vector, got {axis!r}")
    degrees = validate.real(degrees, "degrees")
    angles = Rotation.from_rotvec(np.radians(degrees) * a).as_euler("XYZ", degrees=True)
    for name, angle in zip("xyz", angles, strict=True):
        if angle != 0.0:
            cell.rotate_table_camera(name, float(angle))


@dataclass(frozen=True)
class ImageNoise:
    """Random image noise: Gaussian jitter of the detected points, fresh every frame (LR §VIII-B).

    ``sigma`` is in normalised image units (the image spans [−1, 1]); noisy points are clipped to
    the image. A point that was not detected stays undetected.
    """

    sigma: float
    cameras: tuple[str, ...] = ("hand", "table")

    def __post_init__(self) -> None:
        validate.real(self.sigma, "sigma", low=0.0)
        if not set(self.cameras) <= {"hand", "table"}:
            raise ValueError(f"cameras must be 'hand' and/or 'table', got {self.cameras}")

    def observer(self, rng: np.random.Generator) -> Observer:
        """An observation → observation map drawing its noise from ``rng``."""
        import dataclasses

        def see(obs: Any) -> Any:  # the cell's observation dataclass
            changes = {}
            for name in self.cameras:
                point = getattr(obs, name)
                if point is not None:
                    noisy = np.asarray(point, float) + rng.normal(0.0, self.sigma, 2)
                    changes[name] = np.clip(noisy, -1.0, 1.0)
            return dataclasses.replace(obs, **changes) if changes else obs

        return see


def largest_safe_error(errors: ArrayLike, rates: ArrayLike, level: float = 0.95) -> float:
    """The largest error size up to which every tested size kept a success rate ≥ ``level``.

    ``errors`` ascending (e.g. degrees of camera rotation), ``rates`` the success rate at each;
    returns ``nan`` if the smallest error already fails (LR §VIII-B: 3.5°).
    """
    e, r = validate.array(errors, "errors"), validate.array(rates, "rates")
    validate.real(level, "level", low=0.0, high=1.0)
    if e.shape != r.shape or e.ndim != 1 or len(e) == 0:
        raise ValueError(f"errors and rates must be 1-D of equal length, got {e.shape}, {r.shape}")
    if np.any(np.diff(e) <= 0) or np.any(e < 0):
        raise ValueError(f"errors must be sizes ≥ 0, strictly ascending, got {e}")
    if np.any((r < 0) | (r > 1)):
        raise ValueError(f"rates must be success rates in [0, 1], got {r}")
    bad = np.flatnonzero(r < level)
    last = len(e) - 1 if len(bad) == 0 else bad[0] - 1
    return float(e[last]) if last >= 0 else float("nan")


def success_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a success rate (SciPy's ``binomtest``): how sure ≥ 0.95 is."""
    from scipy.stats import binomtest

    trials = validate.count(trials, "trials", low=1)
    successes = validate.count(successes, "successes (at most trials)", low=0, high=trials)
    validate.real(confidence, "confidence", low=0.0, high=1.0, open_low=True, open_high=True)
    ci = binomtest(int(successes), int(trials)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)
