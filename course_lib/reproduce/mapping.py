"""Chapters 02–03: recursive motion with an inexact mapping, and network shift (WH §II-B, §II-C).

The experiments behind both chapters live here, so that the notebooks and ``python -m course_lib
reproduce mapping`` compute the same figures: WH Fig. 1 recreated, trajectories on the mapping
curve, the scale-factor sweep against the linearised boundary ρ* = 2/(f′·g′), the sign condition
with a counter-example, the step counts of the input shift (eq. 5) and the output shift (eq. 6)
over many goals and starts, the failure outside the training range, and both shifts in 2-D.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from course_lib.core import seeding, servo
from course_lib.reproduce.report import Report
from course_lib.wh import toy_worlds as m1

# The section's random streams (course_lib.core.seeding): samples and initial weights of each net.
STREAMS = {"samples 1-D": 1, "weights 1-D": 2, "distorted": 3, "2-D": 4, "oversized": 5}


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
        if self.samples < 2:
            raise ValueError(f"samples must be ≥ 2, got {self.samples}")
        if not (math.isfinite(self.noise) and self.noise >= 0):
            raise ValueError(f"noise must be finite and ≥ 0, got {self.noise}")
        for name in ("rho", "tol"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be ≥ 1, got {self.max_steps}")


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
    zeros = m1.zero_crossings(f, *_range(world))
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
    zeros = m1.zero_crossings(f, *_range(world))
    stable = [z for z in zeros if f.jacobian([z])[0, 0] > 0]
    return Learned1D(world, f, s, bent, float(stable[-1]))


def oversized_1d(seed: int = 1) -> Learned1D:
    """An over-sized 1-8-1 MLP on six samples from a narrow range (±0.25 rad): it bends back
    outside its data, so goals outside the training range get a second zero crossing."""
    world = m1.PanCamera(noise=6.0, work_range=0.25)
    f, s, m = m1.learn(world, 6, seed, m1.FitConfig(hidden=8, iterations=300, seed=seed))
    zeros = m1.zero_crossings(f, *_range(world))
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
                m1.zero_crossings(f6, *_range(net.world)),
                bool(servo.jacobian(f6, [goal])[0, 0] < 0),
                end6,
                end5,
                abs(end6 - goal) < tol,
                abs(end5 - goal) < tol,
            )
        )
    return draws


def _range(world: m1.PanCamera) -> tuple[float, float]:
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


# ---------------------------------------------------------------- Chapter 02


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
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if converges(mid) else (low, mid)
    return 0.5 * (low + high)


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
    rhos: Sequence[float],
    start: float,
    tol: float = 1e-6,
    max_steps: int = 3000,
    caps: tuple[float, ...] = (),
    progress: bool = False,
) -> dict[str, np.ndarray]:
    """Steps to converge (NaN where a run did not converge) for each ρ, from ``start``."""
    steps, reasons = [], []
    for rho in tqdm(rhos, desc="ρ sweep", disable=not progress, file=sys.stderr):
        run = run_1d(learned.f, learned.world, start, float(rho), tol, max_steps, caps)
        steps.append(run.steps if run.converged else np.nan)
        reasons.append(run.reason)
    return {"rho": np.asarray(rhos, float), "steps": np.array(steps), "reason": np.array(reasons)}


def final_sensors(
    mapping: Callable, world: m1.PanCamera, starts: Sequence[float], rho: float, **kwargs
) -> tuple[np.ndarray, list[str]]:
    """Where each run from ``starts`` stops (sensor value) and why."""
    runs = [run_1d(mapping, world, float(x), rho, **kwargs) for x in starts]
    return np.array([r.sensors[-1, 0] for r in runs]), [r.reason for r in runs]


# ---------------------------------------------------------------- Chapter 03


def shift_step_counts(
    mapping: Callable,
    sense: Callable,
    s_ref_learned: np.ndarray,
    goals: np.ndarray,
    starts: np.ndarray,
    step: Callable,
    tol: float = 1e-6,
    max_steps: int = 3000,
    sensed_range: tuple | None = None,
    progress: bool = False,
) -> dict[str, np.ndarray]:
    """Steps each shift needs for every (goal, start) pair; NaN where a run did not converge.

    ``goals`` are sensor vectors (G, n); ``starts`` positions (K, ·). Also returns the largest
    sensor error at the stop of converged runs.
    """
    goals = np.atleast_2d(np.asarray(goals, float))
    starts = np.asarray(starts, float)
    starts = starts.reshape(len(starts), -1)
    out = {k: np.full((len(goals), len(starts)), np.nan) for k in ("eq5", "eq6")}
    err = {"eq5": 0.0, "eq6": 0.0}
    for i, s_goal in enumerate(tqdm(goals, desc="goals", disable=not progress, file=sys.stderr)):
        shifted = {
            "eq5": servo.input_shift(mapping, s_goal, s_ref_learned),
            "eq6": servo.output_shift(mapping, s_goal),
        }
        for j, start in enumerate(starts):
            for key, f2 in shifted.items():
                run = servo.recursive_motion(
                    f2,
                    sense,
                    start,
                    step=step,
                    tol=tol,
                    max_steps=max_steps,
                    sensed_range=sensed_range,
                )
                if run.converged:
                    out[key][i, j] = run.steps
                    err[key] = max(err[key], float(np.max(np.abs(run.sensors[-1] - s_goal))))
    return {**out, "error_eq5": err["eq5"], "error_eq6": err["eq6"]}


def summarise_steps(counts: dict[str, np.ndarray]) -> dict[str, float]:
    """Median and mean steps per shift, the converged fraction, and how often eq. 5 wins."""
    a, b = counts["eq5"], counts["eq6"]
    both = np.isfinite(a) & np.isfinite(b)
    return {
        "median_eq5": float(np.nanmedian(a)) if np.isfinite(a).any() else math.nan,
        "median_eq6": float(np.nanmedian(b)) if np.isfinite(b).any() else math.nan,
        "mean_eq5": float(np.nanmean(a)) if np.isfinite(a).any() else math.nan,
        "mean_eq6": float(np.nanmean(b)) if np.isfinite(b).any() else math.nan,
        "converged_eq5": float(np.isfinite(a).mean()),
        "converged_eq6": float(np.isfinite(b).mean()),
        "eq5_fewer": float((a[both] < b[both]).mean()) if both.any() else math.nan,
    }


def shift_rho_limits(
    mapping: Callable,
    sense: Callable,
    s_ref_learned: np.ndarray,
    goal_positions: np.ndarray,
) -> dict[str, np.ndarray]:
    """Largest stable ρ of each shift at each goal, from the eigenvalues of J_f''·J_g there.

    In 1-D this is 2/k with the loop gain k = f''′(S_g)·g′: for eq. 5, f''′(S_g) = f'′(S'_ref);
    for eq. 6, f''′(S_g) = f'′(S_g).
    """
    goal_positions = np.asarray(goal_positions, float)
    goal_positions = goal_positions.reshape(len(goal_positions), -1)
    out: dict[str, list[float]] = {"eq5": [], "eq6": []}
    for p in goal_positions:
        s_goal = np.atleast_1d(np.asarray(sense(p), float))
        for key, f2 in (
            ("eq5", servo.input_shift(mapping, s_goal, s_ref_learned)),
            ("eq6", servo.output_shift(mapping, s_goal)),
        ):
            out[key].append(servo.largest_stable_rho(*servo.sensed_jacobians(f2, sense, p)))
    return {k: np.array(v) for k, v in out.items()}


@dataclass
class Learned2D:
    world: m1.PlanarCamera
    f: m1.LearnedMapping
    s: np.ndarray
    m: np.ndarray
    s_ref_learned: np.ndarray  # measured at the end of a run with the unshifted mapping (eq. 5)
    measuring_steps: int  # the steps that measurement cost


def learned_2d(seed: int = 0, rho: float = 0.5, tol: float = 1e-6) -> Learned2D:
    """PlanarCamera, a 2-4-2 MLP on 30 noisy samples; S'_ref measured by one recursive run."""
    world = m1.PlanarCamera(noise=1.0)
    f, s, m = m1.learn(world, 30, seed, m1.FitConfig(hidden=4, iterations=200, seed=seed))
    run = servo.recursive_motion(
        f, world.sensor(), np.zeros(2), step=servo.StepRule(rho=rho), tol=tol, max_steps=3000
    )
    if not run.converged:
        raise ValueError(f"measuring S'_ref failed: {run.reason}")
    return Learned2D(world, f, s, m, run.sensors[-1], run.steps)


def goal_grid(world: m1.PlanarCamera, per_axis: int = 4, shrink: float = 0.8) -> np.ndarray:
    """Goal positions on a grid inside the training range (fraction ``shrink`` of it)."""
    hx, hz = (shrink * r for r in world.work_range)
    xs, zs = np.meshgrid(np.linspace(-hx, hx, per_axis), np.linspace(-hz, hz, per_axis))
    return np.stack([xs.ravel(), zs.ravel()], axis=1)


# ---------------------------------------------------------------- figures


def plot_fig1(ax, learned: Learned1D, label: str = "learned f'(S)") -> None:
    """WH Fig. 1: the exact and the learned mapping, S_ref and S'_ref."""
    world = learned.world
    s = np.linspace(*_range(world), 400)
    ax.plot(s, world.exact_mapping(s), "k-", label="exact f(S)")
    ax.plot(s, learned.f(s[:, None])[:, 0], "C0-", label=label)
    ax.plot(learned.s[:, 0], learned.m[:, 0], "C0o", ms=4, label="training samples")
    ax.axhline(0, color="0.6", lw=0.8)
    ax.plot([world.s_ref], [0], "ks", label=f"S_ref = {world.s_ref:.1f} px")
    ax.plot([learned.s_ref_learned], [0], "C3D", label=f"S'_ref = {learned.s_ref_learned:.1f} px")
    ax.set_xlabel("sensor value S (image coordinate, px)")
    ax.set_ylabel("motion M to the stable position (rad)")
    ax.legend(fontsize=8)


def plot_runs_on_curve(ax, learned: Learned1D, runs: Sequence[servo.Trajectory]) -> None:
    """Stations (S_n, f'(S_n)) of recursive runs drawn on the learned mapping curve."""
    s = np.linspace(*_range(learned.world), 400)
    ax.plot(s, learned.f(s[:, None])[:, 0], "C0-", lw=1, label="learned f'(S)")
    ax.axhline(0, color="0.6", lw=0.8)
    for i, run in enumerate(runs):
        ax.plot(run.sensors[:, 0], run.recalled[:, 0], "o-", ms=3, lw=0.8, color=f"C{i + 1}")
    ax.plot([learned.s_ref_learned], [0], "C3D", label="S'_ref")
    ax.set_xlabel("sensor value S (px)")
    ax.set_ylabel("recalled motion f'(S) (rad)")
    ax.legend(fontsize=8)


def plot_rho_sweep(ax, sweep: dict, predicted: float, observed: float | None = None) -> None:
    ok = np.isfinite(sweep["steps"])
    ax.semilogy(sweep["rho"][ok], sweep["steps"][ok], "C0o-", ms=3, label="converged")
    top = np.nanmax(sweep["steps"]) if ok.any() else 10
    ax.semilogy(sweep["rho"][~ok], np.full((~ok).sum(), top), "C3x", label="did not converge")
    ax.axvline(predicted, color="k", ls="--", label=f"predicted ρ* = {predicted:.3f}")
    if observed is not None:
        ax.axvline(observed, color="C2", ls=":", label=f"observed ρ = {observed:.3f}")
    ax.set_xlabel("scale factor ρ")
    ax.set_ylabel("steps to converge")
    ax.legend(fontsize=8)


def plot_goal_steps(ax, goals: np.ndarray, counts: dict[float, dict]) -> None:
    """Median steps over the starts, per goal, for each shift and scale factor."""
    for rho, style in zip(sorted(counts), (":", "-", "--", "-."), strict=False):
        for key, color in (("eq5", "C1"), ("eq6", "C2")):
            ax.plot(goals, np.nanmedian(counts[rho][key], axis=1), style, color=color,
                    marker="o", ms=3, label=f"eq. {key[2]}, ρ = {rho}")  # fmt: skip
    ax.set_xlabel("goal S_g (px)")
    ax.set_ylabel("median steps over the starts")
    ax.legend(fontsize=7, ncol=2)


def plot_loop_gains(ax, goals: np.ndarray, limits: dict, s_ref_learned: float) -> None:
    """Loop gain k = 2/ρ* of each shift at each goal (1-D)."""
    ax.plot(goals, 2 / limits["eq5"], "C1o-", ms=3, label="k₅ = f'′(S'_ref)·g′")
    ax.plot(goals, 2 / limits["eq6"], "C2o-", ms=3, label="k₆ = f'′(S_g)·g′")
    ax.axhline(1, color="0.5", ls=":", lw=0.8)
    ax.axvline(s_ref_learned, color="C3", ls=":", lw=0.8, label="S'_ref")
    ax.set_xlabel("goal S_g (px)")
    ax.set_ylabel("loop gain k at the goal")
    ax.legend(fontsize=8)


def plot_outside_range(
    axes, wide: Learned1D, g_out: float, curves: dict[str, Callable], rho: float = 0.3
) -> dict[str, list[str]]:
    """Left: an over-sized net and its shifts for a goal outside its data; right: end points."""
    world = wide.world
    s = np.linspace(*_range(world), 400)[:, None]
    axes[0].plot(s, wide.f(s), "C0", label="over-sized learned f'")
    axes[0].plot(wide.s[:, 0], wide.m[:, 0], "C0o", ms=4, label="its training samples")
    for i, (name, f2) in enumerate(curves.items()):
        axes[0].plot(s, f2(s), f"C{i + 1}", label=f"{name}, S_g = {g_out:.0f} px")
    exact = world.exact_mapping(s) - world.exact_mapping(g_out)
    axes[0].plot(s, exact, "k--", lw=0.8, label="exact motion to the goal")
    axes[0].axhline(0, color="0.6", lw=0.8)
    axes[0].axvline(g_out, color="k", ls=":")
    axes[0].set_xlabel("sensor value S (px)")
    axes[0].set_ylabel("recalled motion (rad)")
    axes[0].legend(fontsize=7)
    start_x = np.linspace(-0.45, 0.85, 14)
    reasons = {}
    for i, (name, f2) in enumerate(curves.items()):
        ends, why = final_sensors(f2, world, start_x, rho)
        axes[1].plot(world.sense(start_x), ends, "ox"[i % 2], color=f"C{i + 1}", label=name)
        reasons[name] = sorted(set(why))
    axes[1].axhline(g_out, color="k", ls=":", label="goal")
    axes[1].set_xlabel("sensor value at the start (px)")
    axes[1].set_ylabel("sensor value where the run stops (px)")
    axes[1].legend(fontsize=8)
    return reasons


def plot_goal_rho_limits(
    axes, goals: np.ndarray, limits: dict, counts: dict[str, np.ndarray], rho: float
) -> None:
    """ρ* of each shift over a grid of 2-D goals (x, z) as heat-maps, one axis per shift, each
    cell annotated with ρ* and how many runs at ``rho`` converged (✘: ρ* < rho, the goal repels
    at that scale factor)."""
    from matplotlib.colors import TwoSlopeNorm

    goals = np.asarray(goals, float)
    xs, zs = np.unique(goals[:, 0]), np.unique(goals[:, 1])
    if len(xs) * len(zs) != len(goals):
        raise ValueError(f"goals must form a full grid, got {len(goals)} for {len(xs)}×{len(zs)}")
    col, row = np.searchsorted(xs, goals[:, 0]), np.searchsorted(zs, goals[:, 1])
    norm = TwoSlopeNorm(
        vcenter=rho, vmin=0.0, vmax=max(2.0 * rho, max(map(np.max, limits.values())))
    )
    for ax, key, title in zip(
        axes, ("eq5", "eq6"), ("input shift, eq. (5)", "output shift, eq. (6)"), strict=True
    ):
        grid = np.full((len(zs), len(xs)), np.nan)
        grid[row, col] = limits[key]
        im = ax.pcolormesh(100 * xs, 100 * zs, grid, cmap="RdYlGn", norm=norm, shading="nearest")
        for r, c, lim, runs in zip(row, col, limits[key], counts[key], strict=True):
            mark = " ✘" if lim < rho else ""
            done = int(np.isfinite(runs).sum())
            ax.text(100 * xs[c], 100 * zs[r], f"{lim:.2f}{mark}\n{done}/{len(runs)}", ha="center",
                    va="center", fontsize=8)  # fmt: skip
        ax.set(xlabel="goal x (cm)", ylabel="goal z (cm)", title=f"ρ* of the {title}")
        ax.figure.colorbar(im, ax=ax, label=f"ρ* (centred on ρ = {rho:g})")


def plot_paths_2d(
    axes, two: Learned2D, goal_positions: np.ndarray, start: np.ndarray, rho: float = 0.5
) -> list[tuple[int, str, servo.Trajectory]]:
    """Both shifts from one start to several goals: camera paths (cm) and sensor paths (px)."""
    world, out = two.world, []
    for i, p in enumerate(goal_positions):
        sg = world.sense(p)
        for key, f2, style in (
            ("eq. 5", servo.input_shift(two.f, sg, two.s_ref_learned), "-"),
            ("eq. 6", servo.output_shift(two.f, sg), "--"),
        ):
            run = servo.recursive_motion(
                f2, world.sensor(), start, step=servo.StepRule(rho=rho), tol=1e-6,
                max_steps=500, sensed_range=world.sensed_range,
            )  # fmt: skip
            xz = 100 * np.array(run.positions)
            axes[0].plot(xz[:, 0], xz[:, 1], style, color=f"C{i}", marker=".", ms=3,
                         label=f"goal {i + 1}, {key}: {run.steps} steps")  # fmt: skip
            axes[1].plot(run.sensors[:, 0], run.sensors[:, 1], style, color=f"C{i}", marker=".",
                         ms=3)  # fmt: skip
            out.append((i, key, run))
        axes[0].plot(100 * p[0], 100 * p[1], "k*", ms=10)
        axes[1].plot(*world.sense(p), "k*", ms=10)
    axes[0].plot(100 * start[0], 100 * start[1], "ks")
    axes[0].set_xlabel("camera x (cm)")
    axes[0].set_ylabel("camera z, towards the bar (cm)")
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("bar centre u (px)")
    axes[1].set_ylabel("bar width w (px)")
    return out


def observed_rho_limit_2d(
    mapping: Callable, world: m1.PlanarCamera, goal: np.ndarray, low: float, high: float,
    iterations: int = 8, max_steps: int = 1500,
) -> float:  # fmt: skip
    """Bisection on ρ for a 2-D run started 2 mm from ``goal`` (converging low, failing high)."""

    def converges(rho: float) -> bool:
        run = servo.recursive_motion(
            mapping, world.sensor(), goal + np.array([0.002, -0.002]),
            step=servo.StepRule(rho=rho), tol=1e-7, max_steps=max_steps,
        )  # fmt: skip
        return run.converged

    return bisect_rho(converges, low, high, iterations)


# ---------------------------------------------------------------- the report section


def run(seed: int, report: Report) -> dict:
    import matplotlib.pyplot as plt
    import torch

    torch.set_num_threads(1)  # tiny networks: one thread is fastest
    streams = seeding.Streams(seed, STREAMS)
    fit = m1.FitConfig(seed=streams.int_seed("weights 1-D"))
    setup = MappingSetup(seed=streams.int_seed("samples 1-D"), fit=fit)
    learned = learned_1d(setup)
    files: list[str] = []
    figures: dict = {
        "s_ref_px": learned.world.s_ref,
        "s_ref_learned_px": learned.s_ref_learned,
    }

    # Fig. 1 and trajectories
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    plot_fig1(axes[0], learned)
    axes[0].set_title("exact and learned mapping (cf. WH Fig. 1)", fontsize=9)
    runs = [run_1d(learned.f, learned.world, x, setup.rho, setup.tol) for x in (-0.4, 0.7)]
    plot_runs_on_curve(axes[1], learned, runs)
    axes[1].set_title(f"recursive motion, ρ = {setup.rho} (WH §II-B)", fontsize=9)
    files.append(
        report.figure(fig, "fig1", "Chapter 02: WH Fig. 1 recreated, and two recursive runs.").name
    )

    # ρ boundary: predicted by linearisation vs observed
    predicted = predicted_rho_limit(learned)
    observed = observed_rho_limit(learned, 0.5 * predicted, 1.5 * predicted, iterations=14)
    rhos = np.linspace(0.05, 1.4 * predicted, 40)
    sweep = rho_sweep(learned, rhos, learned.x_stable + 0.05, progress=True)
    fig, ax = plt.subplots(figsize=(6, 4))
    plot_rho_sweep(ax, sweep, predicted, observed)
    ax.set_title("steps vs. scale factor (WH eqs. 1–4)", fontsize=9)
    files.append(
        report.figure(
            fig,
            "rho_sweep",
            "Chapter 02: steps to converge against ρ; predicted boundary from WH eqs. 1–4.",
        ).name
    )
    figures |= {"rho_predicted": predicted, "rho_observed": observed}
    figures["rho_fastest"] = float(rhos[np.nanargmin(sweep["steps"])])
    report.table(
        ["quantity", "value"],
        [
            ["S_ref (exact zero), px", learned.world.s_ref],
            ["S'_ref (learned zero, brentq), px", learned.s_ref_learned],
            ["ρ* predicted, 2/(f'′·g′)", predicted],
            ["ρ boundary observed (bisection, start S'_ref + 1 mrad)", observed],
            ["relative difference", abs(observed - predicted) / predicted],
            ["fastest ρ on the sweep (start S'_ref + 0.05 rad)", figures["rho_fastest"]],
        ],
        caption="Chapter 02: stable point and scale-factor boundary",
    )

    # sign condition: the counter-example
    bad = distorted_1d(streams.int_seed("distorted"))
    starts = np.linspace(-0.4, 0.8, 25)
    ends_good, _ = final_sensors(learned.f, learned.world, starts, 0.2)
    ends_bad, _ = final_sensors(bad.f, bad.world, starts, 0.2)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    plot_fig1(axes[0], bad, label="distorted learned f'(S)")
    axes[0].set_title("a learned mapping with a wrong derivative sign", fontsize=9)
    s_starts = learned.world.sense(starts)
    axes[1].plot(s_starts, ends_good, "C0o", label="differentially similar f'")
    axes[1].plot(s_starts, ends_bad, "C3x", label="distorted f'")
    axes[1].set_xlabel("start sensor value (px)")
    axes[1].set_ylabel("sensor value where the run stops (px)")
    axes[1].legend(fontsize=8)
    files.append(
        report.figure(
            fig,
            "sign_condition",
            "Chapter 02: the sign condition (WH §II-B) and a counter-example.",
        ).name
    )
    figures["distorted_false_stops"] = int(np.sum(np.abs(ends_bad - bad.s_ref_learned) > 1))
    figures["distorted_starts"] = len(starts)

    # Chapter 03: step counts per shift in 1-D and 2-D
    goal_x = np.linspace(-0.35, 0.35, 15)
    goals_1d = learned.world.sense(goal_x)[:, None]
    starts_1d = np.linspace(-0.4, 0.8, 12)
    s_ref_1d = np.array([learned.s_ref_learned])
    rows, counts_1d = [], {}
    for rho in (0.2, 0.5, 1.0):
        counts = shift_step_counts(
            learned.f, learned.world.sensor(), s_ref_1d, goals_1d, starts_1d,
            servo.StepRule(rho=rho), sensed_range=learned.world.sensed_range,
        )  # fmt: skip
        counts_1d[rho] = counts
        summary = summarise_steps(counts)
        rows.append(["1-D", rho, *_row(summary), max(counts["error_eq5"], counts["error_eq6"])])
        figures[f"steps_1d_rho{rho}"] = summary
    limits_1d = shift_rho_limits(learned.f, learned.world.sense, s_ref_1d, goal_x[:, None])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    plot_goal_steps(axes[0], goals_1d[:, 0], counts_1d)
    plot_loop_gains(axes[1], goals_1d[:, 0], limits_1d, learned.s_ref_learned)
    caption = (
        "Chapter 03: median steps per goal (15 goals × 12 starts) with eq. 5 and eq. 6, and the "
        "loop gain of each shift at the goal (1-D)."
    )
    files.append(report.figure(fig, "goal_steps", caption).name)

    two = learned_2d(streams.int_seed("2-D"))
    goal_pos = goal_grid(two.world, 5)
    goals_2d = two.world.sense(goal_pos)
    starts_2d = goal_grid(two.world, 3, shrink=1.0)
    for rho in (0.2, 0.5, 1.0):
        counts = shift_step_counts(
            two.f, two.world.sensor(), two.s_ref_learned, goals_2d, starts_2d,
            servo.StepRule(rho=rho), sensed_range=two.world.sensed_range, max_steps=1000,
        )  # fmt: skip
        summary = summarise_steps(counts)
        rows.append(["2-D", rho, *_row(summary), max(counts["error_eq5"], counts["error_eq6"])])
        figures[f"steps_2d_rho{rho}"] = summary
        if rho == 1.0:
            limits_2d = shift_rho_limits(two.f, two.world.sense, two.s_ref_learned, goal_pos)
            failed = ~np.isfinite(counts["eq5"]).any(axis=1)
            figures["goals_2d_rho_star_eq5_below_1"] = int(np.sum(limits_2d["eq5"] < 1))
            figures["goals_2d_eq5_failed_at_rho1"] = int(failed.sum())
            figures["goals_2d_eq6_failed_at_rho1"] = int((~np.isfinite(counts["eq6"])).any(1).sum())
    report.table(
        ["world", "ρ", "median eq.5", "median eq.6", "converged eq.5", "converged eq.6",
         "eq.5 fewer steps", "largest |S − S_g| at stop (px)"],
        rows,
        caption="Chapter 03: steps to converge per shift, 1-D: 15 goals × 12 starts, 2-D: "
        "25 goals × 9 starts (WH §II-C: eq. 5 needs fewer)",
    )  # fmt: skip
    report.text(
        f"Measuring S'_ref for eq. (5) costs one extra run ({two.measuring_steps} steps in 2-D at "
        f"ρ = 0.5), not counted above. At ρ = 1 in 2-D, {figures['goals_2d_rho_star_eq5_below_1']}"
        f" of 25 goals have a predicted ρ* < 1 for eq. (5); eq. (5) failed from every start at "
        f"{figures['goals_2d_eq5_failed_at_rho1']} goals (unstable, or |1 − ρμ| too close to 1 "
        f"for 1000 steps), eq. (6) at {figures['goals_2d_eq6_failed_at_rho1']}."
    )
    figures["measuring_steps_2d"] = two.measuring_steps
    one, two_ = figures["steps_1d_rho0.5"], figures["steps_1d_rho1.0"]
    report.text(
        "WH §II-C: eq. (5) needed fewer steps than eq. (6) in their experiments. Here (1-D): at "
        f"ρ = 0.5 median {one['median_eq5']:.0f} vs {one['median_eq6']:.0f} steps, eq. (5) "
        f"faster in {one['eq5_fewer']:.0%} of the pairs; at ρ = 1 median "
        f"{two_['median_eq5']:.0f} vs {two_['median_eq6']:.0f}, eq. (5) faster in "
        f"{two_['eq5_fewer']:.0%}. The loop gain at the goal explains it (figure above)."
    )

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    goals_shown = np.array([[0.05, -0.06], [-0.06, 0.06], [0.0, 0.08]])
    plot_paths_2d(axes, two, goals_shown, np.array([-0.07, -0.08]))
    files.append(
        report.figure(fig, "paths_2d", "Chapter 03: WH eqs. 5–6 in the 2-D world, ρ = 0.5.").name
    )
    rows = []
    for key, f2 in (
        ("eq. 5", servo.input_shift(two.f, goals_2d[0], two.s_ref_learned)),
        ("eq. 6", servo.output_shift(two.f, goals_2d[0])),
    ):
        predicted_2d = servo.largest_stable_rho(
            *servo.sensed_jacobians(f2, two.world.sense, goal_pos[0])
        )
        observed_2d = observed_rho_limit_2d(
            f2, two.world, goal_pos[0], 0.5 * predicted_2d, 1.5 * predicted_2d, iterations=10
        )
        rows.append([key, predicted_2d, observed_2d])
        figures[f"rho_2d_{key[-1]}"] = {"predicted": predicted_2d, "observed": observed_2d}
    report.table(
        ["shift", "ρ* predicted (eigenvalues of J_f''·J_g)", "observed (bisection)"],
        rows,
        caption=f"Chapter 03: the n-D step-size condition at the goal {goal_pos[0]} m (2-D)",
    )

    # goals outside the training range
    wide = oversized_1d(streams.int_seed("oversized"))
    rows = []
    for s_goal in (-300.0, -200.0, 300.0):
        for key, f2 in (
            ("eq5", servo.input_shift(wide.f, [s_goal], [wide.s_ref_learned])),
            ("eq6", servo.output_shift(wide.f, [s_goal])),
        ):
            zeros = m1.zero_crossings(f2, *_range(wide.world))
            slopes = [f2(np.array([z + 1e-6]))[0] > f2(np.array([z - 1e-6]))[0]
                      for z in zeros]  # fmt: skip
            where = ", ".join(f"{z:.0f} ({'stable' if up else 'repels'})"
                              for z, up in zip(zeros, slopes, strict=True))  # fmt: skip
            rows.append([s_goal, key, len(zeros), where])
    report.table(
        ["goal S_g (px)", "shift", "zero crossings", "where (px)"],
        rows,
        caption="Chapter 03: an over-sized 1-8-1 net (6 samples, training sensor range "
        f"{wide.s.min():.0f} … {wide.s.max():.0f} px), goals outside that range",
    )  # fmt: skip
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    curves = {
        "eq. (5)": servo.input_shift(wide.f, [-300.0], [wide.s_ref_learned]),
        "eq. (6)": servo.output_shift(wide.f, [-300.0]),
    }
    plot_outside_range(axes, wide, -300.0, curves)
    files.append(
        report.figure(
            fig, "outside_range", "Chapter 03: a goal outside the training range (WH §II-C caveat)."
        ).name
    )
    figures["outside_range"] = [r[:3] for r in rows]
    draws = outside_goal_draws(seeds=[streams.int_seed("oversized", i) for i in range(10)])
    figures["outside_goal_draws"] = len(draws)
    figures["outside_goal_eq6_lost_rate"] = float(np.mean([not d.eq6_reached for d in draws]))
    figures["outside_goal_eq5_lost_rate"] = float(np.mean([not d.eq5_reached for d in draws]))
    report.text(
        f"Over {len(draws)} over-sized nets (fresh samples and weights each), a goal at −300 px "
        f"outside the data was lost by eq. (6) in {figures['outside_goal_eq6_lost_rate']:.0%} "
        f"and by eq. (5) in {figures['outside_goal_eq5_lost_rate']:.0%} of the draws."
    )
    figures["figure_files"] = files
    return figures


def _row(summary: dict[str, float]) -> list[float]:
    keys = ("median_eq5", "median_eq6", "converged_eq5", "converged_eq6", "eq5_fewer")
    return [summary[k] for k in keys]
