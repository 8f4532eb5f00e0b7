"""The figures of Chapters 02–03 and of ``reproduce mapping`` (WH Fig. 1 recreated, runs on the
mapping curve, the ρ sweep, steps per goal, loop gains, the failure outside the training range,
2-D paths)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from course_lib.core import servo
from course_lib.wh.convergence import Learned1D, final_sensors, sensed_interval
from course_lib.wh.network_shift import Learned2D


def plot_fig1(ax, learned: Learned1D, label: str = "learned f'(S)") -> None:
    """WH Fig. 1: the exact and the learned mapping, S_ref and S'_ref."""
    world = learned.world
    s = np.linspace(*sensed_interval(world), 400)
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
    s = np.linspace(*sensed_interval(learned.world), 400)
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
    s = np.linspace(*sensed_interval(world), 400)[:, None]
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
    axes,
    two: Learned2D,
    goal_positions: np.ndarray,
    start: np.ndarray,
    rho: float = 0.5,
    input_shift: Callable = servo.input_shift,
    output_shift: Callable = servo.output_shift,
) -> list[tuple[int, str, servo.Trajectory]]:
    """Both shifts from one start to several goals: camera paths (cm) and sensor paths (px).
    ``input_shift`` and ``output_shift`` build the shifted mappings (the student's, in
    Chapter 03)."""
    world, out = two.world, []
    for i, p in enumerate(goal_positions):
        sg = world.sense(p)
        for key, f2, style in (
            ("eq. 5", input_shift(two.f, sg, two.s_ref_learned), "-"),
            ("eq. 6", output_shift(two.f, sg), "--"),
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
