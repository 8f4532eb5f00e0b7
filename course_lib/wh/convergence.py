"""Recursive motion with an inexact learned mapping in 1-D (WH §II-B; Chapter 02).

The chapter's PanCamera world and its learned mapping f' (WH Fig. 1), a distorted and an
over-sized net as counter-examples, single runs, and where a run converges: the scale-factor
boundary predicted by the linearisation, ρ* = 2/(f′·g′), against the one observed by bisection.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from course_lib.core import servo, validate
from course_lib.core.bisection import bisect
from course_lib.core.progress import bar
from course_lib.wh import toy_worlds as m1


@dataclass(frozen=True)
class MappingSetup:
    """The 1-D experiment of Chapters 02–03 (WH §II-B gives no numbers for it; these are ours)."""

    samples: int = 8  # few training samples: an inexact mapping needs little data (WH §III)
    noise: float = 6.0  # sensing noise on the training samples (px)
    fit: m1.FitConfig = field(default_factory=m1.FitConfig)  # 1-3-1 MLP, 100 CG iterations
    seed: int = 0  # training samples and weights
    rho: float = 0.5  # scale factor ρ of the demonstration runs (WH §II-B)
    tol: float = 1e-6  # converged when |f'(S)| < tol (rad)
    max_steps: int = 3000  # step limit of one run

    def __post_init__(self) -> None:
        validate.count(self.samples, "samples", low=2)
        validate.real(self.noise, "noise (px)", low=0.0)
        if not isinstance(self.fit, m1.FitConfig):
            raise validate.ArgumentTypeError(f"fit must be a FitConfig, got {self.fit!r}")
        validate.seed(self.seed)
        for name in ("rho", "tol"):
            validate.positive(getattr(self, name), name)
        validate.count(self.max_steps, "max_steps", low=1)


@dataclass
class Learned1D:
    """A trained 1-D mapping with what the chapters read off it."""

    world: m1.PanCamera
    f: m1.LearnedMapping
    s: np.ndarray  # training sensor values (k, 1)
    m: np.ndarray  # training motions (k, 1)
    s_ref_learned: float  # S'_ref: the learned mapping's zero (brentq)

    @property
    def x_stable(self) -> float:
        """The stable position: the pose that sees S'_ref."""
        return float(self.world.position_of(self.s_ref_learned))


def learned_1d(setup: MappingSetup = MappingSetup()) -> Learned1D:
    """The chapter's PanCamera and its learned mapping f' (WH Fig. 1)."""
    world = m1.PanCamera(noise=setup.noise)
    f, s, m = m1.learn(world, setup.samples, setup.seed, setup.fit)
    zeros = m1.zero_crossings(f, *sensed_interval(world))
    if zeros.size != 1:
        raise ValueError(f"the learned mapping has {zeros.size} zero crossings, expected 1")
    return Learned1D(world, f, s, m, float(zeros[0]))


def distorted_1d(seed: int = 0) -> Learned1D:
    """Counter-example: a 1-6-1 MLP fitted to 30 samples whose targets carry a bump at 10 px.

    Its derivative has the wrong sign on the bump's right flank, which adds a false stable point
    left of S_ref and an unstable one between them.
    """
    world = m1.PanCamera(noise=6.0)
    s, m = world.samples(30, np.random.default_rng(seed))
    bent = m1.distorted_targets(s, m, center=10.0, width=25.0, depth=0.3)
    f = m1.fit_mapping(s, bent, m1.FitConfig(hidden=6, iterations=300, seed=seed))
    zeros = m1.zero_crossings(f, *sensed_interval(world))
    stable = [z for z in zeros if f.jacobian([z])[0, 0] > 0]
    return Learned1D(world, f, s, bent, float(stable[-1]))


def oversized_1d(seed: int = 1) -> Learned1D:
    """An over-sized 1-8-1 MLP on six samples from a narrow range (±0.25 rad): it bends back
    outside its data, so goals outside the training range get a second zero crossing."""
    world = m1.PanCamera(noise=6.0, work_range=0.25)
    f, s, m = m1.learn(world, 6, seed, m1.FitConfig(hidden=8, iterations=300, seed=seed))
    zeros = m1.zero_crossings(f, *sensed_interval(world))
    return Learned1D(world, f, s, m, float(zeros[0]))


@dataclass(frozen=True)
class OutsideGoalDraw:
    """One over-sized net (one seed) and what each shift does with a goal outside its data."""

    seed: int
    net: Learned1D
    crossings: np.ndarray  # every zero crossing of the output-shifted mapping (px)
    eq6_repels: bool  # eq. 6's slope at the goal is negative: the goal is no stable point
    eq6_end: float  # where an eq. 6 run from the start stops (px)
    eq5_end: float  # where an eq. 5 run from the start stops (px)
    eq6_reached: bool
    eq5_reached: bool


def outside_goal_draws(
    goal: float = -300.0,
    seeds: Sequence[int] = range(10),
    start: float = 0.0,
    rho: float = 0.3,
    tol: float = 1e-2,
) -> list[OutsideGoalDraw]:
    """WH §II-C's caveat over draws: an over-sized net per seed, both shifts to ``goal``.

    Whether a net bends back outside its data is a property of the draw (and even of the last
    bits of its arithmetic), so the chapter reports how often each shift loses the goal.
    """
    draws = []
    for seed in seeds:
        net = oversized_1d(int(seed))
        f6 = servo.output_shift(net.f, [goal])
        f5 = servo.input_shift(net.f, [goal], [net.s_ref_learned])
        end6 = float(run_1d(f6, net.world, start, rho).sensors[-1, 0])
        end5 = float(run_1d(f5, net.world, start, rho).sensors[-1, 0])
        draws.append(
            OutsideGoalDraw(
                int(seed),
                net,
                m1.zero_crossings(f6, *sensed_interval(net.world)),
                bool(servo.jacobian(f6, [goal])[0, 0] < 0),
                end6,
                end5,
                abs(end6 - goal) < tol,
                abs(end5 - goal) < tol,
            )
        )
    return draws


def sensed_interval(world: m1.PanCamera) -> tuple[float, float]:
    """The (low, high) sensor values the 1-D world can sense (px)."""
    low, high = world.sensed_range
    return float(low[0]), float(high[0])


def run_1d(
    mapping: Callable,
    world: m1.PanCamera,
    start: float,
    rho: float,
    tol: float = 1e-6,
    max_steps: int = 3000,
    caps: tuple[float, ...] = (),
) -> servo.Trajectory:
    """One noiseless recursive-motion run in the PanCamera world."""
    step = servo.StepRule(rho=rho, caps=caps, parts=((0,),) if caps else ())
    return servo.recursive_motion(
        mapping,
        world.sensor(),
        [start],
        step=step,
        tol=tol,
        max_steps=max_steps,
        sensed_range=world.sensed_range,
    )


def predicted_rho_limit(learned: Learned1D) -> float:
    """ρ* = 2 / (f'′(S'_ref)·g′(M*)), M* = f(S'_ref) the exact motion still needed there."""
    df = learned.f.jacobian([learned.s_ref_learned])[0, 0]
    dg = float(learned.world.dg(learned.world.exact_mapping(learned.s_ref_learned)))
    return servo.largest_stable_rho([[df]], [[dg]])


def bisect_rho(
    converges: Callable[[float], bool], low: float, high: float, iterations: int
) -> float:
    """The convergence boundary in ρ, bisected between a converging low and a failing high."""
    if not converges(low) or converges(high):
        raise ValueError(f"need a converging low ({low}) and a failing high ({high}) ρ")
    return bisect(converges, low, high, iterations=iterations)


def observed_rho_limit(
    learned: Learned1D,
    low: float,
    high: float,
    offset: float = 1e-3,
    tol: float = 1e-6,
    max_steps: int = 3000,
    iterations: int = 12,
) -> float:
    """Bisection on ρ between a converging ``low`` and a failing ``high``, from S'_ref + offset."""

    def converges(rho: float) -> bool:
        start = learned.x_stable + offset
        return run_1d(learned.f, learned.world, start, rho, tol, max_steps).converged

    return bisect_rho(converges, low, high, iterations)


def rho_sweep(
    learned: Learned1D,
    rhos: Sequence[float] | np.ndarray,
    start: float,
    tol: float = 1e-6,
    max_steps: int = 3000,
    caps: tuple[float, ...] = (),
    progress: bool = False,
) -> dict[str, np.ndarray]:
    """Steps to converge (NaN where a run did not converge) for each ρ, from ``start``."""
    steps, reasons = [], []
    for rho in bar(rhos, "ρ sweep", enabled=progress):
        run = run_1d(learned.f, learned.world, start, float(rho), tol, max_steps, caps)
        steps.append(run.steps if run.converged else np.nan)
        reasons.append(run.reason)
    return {"rho": np.asarray(rhos, float), "steps": np.array(steps), "reason": np.array(reasons)}


def final_sensors(
    mapping: Callable,
    world: m1.PanCamera,
    starts: Sequence[float] | np.ndarray,
    rho: float,
    **kwargs,
) -> tuple[np.ndarray, list[str]]:
    """Where each run from ``starts`` stops (sensor value) and why."""
    runs = [run_1d(mapping, world, float(x), rho, **kwargs) for x in starts]
    return np.array([r.sensors[-1, 0] for r in runs]), [r.reason for r in runs]
