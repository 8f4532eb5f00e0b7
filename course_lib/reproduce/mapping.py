"""Chapters 02–03: recursive motion with an inexact mapping, and network shift (WH §II-B, §II-C).

The experiments behind both chapters live in :mod:`course_lib.wh.convergence`,
:mod:`course_lib.wh.network_shift` and :mod:`course_lib.wh.mapping_figures`, so that the notebooks
and ``python -m course_lib reproduce mapping`` compute the same figures; this section runs them:
WH Fig. 1 recreated, trajectories on the mapping curve, the scale-factor sweep against the
linearised boundary ρ* = 2/(f′·g′), the sign condition with a counter-example, the step counts of
the input shift (eq. 5) and the output shift (eq. 6) over many goals and starts, the failure
outside the training range, and both shifts in 2-D.
"""

from __future__ import annotations

import numpy as np

from course_lib.core import seeding, servo
from course_lib.core.threads import set_count as set_torch_threads
from course_lib.reproduce.report import Report
from course_lib.wh import convergence as conv
from course_lib.wh import mapping_figures as figs
from course_lib.wh import network_shift as shift
from course_lib.wh import toy_worlds as m1

# The section's random streams (course_lib.core.seeding): samples and initial weights of each net.
STREAMS = {"samples 1-D": 1, "weights 1-D": 2, "distorted": 3, "2-D": 4, "oversized": 5}


def run(seed: int, report: Report) -> dict:
    """The section: Chapter 02's figures, then Chapter 03's, each step writing its part."""
    set_torch_threads(1)  # tiny networks: one thread is fastest
    streams = seeding.Streams(seed, STREAMS)
    fit = m1.FitConfig(seed=streams.int_seed("weights 1-D"))
    setup = conv.MappingSetup(seed=streams.int_seed("samples 1-D"), fit=fit)
    learned = conv.learned_1d(setup)
    files: list[str] = []
    figures: dict = {
        "s_ref_px": learned.world.s_ref,
        "s_ref_learned_px": learned.s_ref_learned,
    }
    _fig1(report, setup, learned, files)
    figures |= _rho_boundary(report, learned, files)
    figures |= _sign_condition(report, streams, learned, files)
    two, goal_pos, goals_2d, step_figures = _step_counts(report, streams, learned, files)
    figures |= step_figures
    figures |= _paths_2d(report, two, goal_pos, goals_2d, files)
    figures |= _outside_range(report, streams, files)
    figures["figure_files"] = files
    return figures


def _fig1(
    report: Report, setup: conv.MappingSetup, learned: conv.Learned1D, files: list[str]
) -> None:
    """WH Fig. 1 recreated, and two recursive runs on the curve (Chapter 02)."""
    import matplotlib.pyplot as plt

    # Fig. 1 and trajectories
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    figs.plot_fig1(axes[0], learned)
    axes[0].set_title("exact and learned mapping (cf. WH Fig. 1)", fontsize=9)
    runs = [conv.run_1d(learned.f, learned.world, x, setup.rho, setup.tol) for x in (-0.4, 0.7)]
    figs.plot_runs_on_curve(axes[1], learned, runs)
    axes[1].set_title(f"recursive motion, ρ = {setup.rho} (WH §II-B)", fontsize=9)
    files.append(
        report.figure(fig, "fig1", "Chapter 02: WH Fig. 1 recreated, and two recursive runs.").name
    )


def _rho_boundary(report: Report, learned: conv.Learned1D, files: list[str]) -> dict:
    """The ρ boundary: predicted by linearisation (WH eqs. 1–4) and observed."""
    import matplotlib.pyplot as plt

    figures: dict = {}
    # ρ boundary: predicted by linearisation vs observed
    predicted = conv.predicted_rho_limit(learned)
    observed = conv.observed_rho_limit(learned, 0.5 * predicted, 1.5 * predicted, iterations=14)
    rhos = np.linspace(0.05, 1.4 * predicted, 40)
    sweep = conv.rho_sweep(learned, rhos, learned.x_stable + 0.05, progress=True)
    fig, ax = plt.subplots(figsize=(6, 4))
    figs.plot_rho_sweep(ax, sweep, predicted, observed)
    ax.set_title("steps vs. scale factor (WH eqs. 1–4)", fontsize=9)
    files.append(
        report.figure(
            fig,
            "conv.rho_sweep",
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

    return figures


def _sign_condition(
    report: Report, streams: seeding.Streams, learned: conv.Learned1D, files: list[str]
) -> dict:
    """The sign condition (WH §II-B) against a mapping with the wrong sign."""
    import matplotlib.pyplot as plt

    figures: dict = {}
    # sign condition: the counter-example
    bad = conv.distorted_1d(streams.int_seed("distorted"))
    starts = np.linspace(-0.4, 0.8, 25)
    ends_good, _ = conv.final_sensors(learned.f, learned.world, starts, 0.2)
    ends_bad, _ = conv.final_sensors(bad.f, bad.world, starts, 0.2)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    figs.plot_fig1(axes[0], bad, label="distorted learned f'(S)")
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

    return figures


def _step_counts(
    report: Report, streams: seeding.Streams, learned: conv.Learned1D, files: list[str]
) -> tuple:
    """Steps with eq. 5 and eq. 6, 1-D and 2-D (Chapter 03); also the 2-D world."""
    import matplotlib.pyplot as plt

    figures: dict = {}
    # Chapter 03: step counts per shift in 1-D and 2-D
    goal_x = np.linspace(-0.35, 0.35, 15)
    goals_1d = learned.world.sense(goal_x)[:, None]
    starts_1d = np.linspace(-0.4, 0.8, 12)
    s_ref_1d = np.array([learned.s_ref_learned])
    rows, counts_1d = [], {}
    for rho in (0.2, 0.5, 1.0):
        counts = shift.shift_step_counts(
            learned.f, learned.world.sensor(), s_ref_1d, goals_1d, starts_1d,
            servo.StepRule(rho=rho), sensed_range=learned.world.sensed_range,
        )  # fmt: skip
        counts_1d[rho] = counts
        summary = shift.summarise_steps(counts)
        rows.append(["1-D", rho, *_row(summary), max(counts["error_eq5"], counts["error_eq6"])])
        figures[f"steps_1d_rho{rho}"] = summary
    limits_1d = shift.shift_rho_limits(learned.f, learned.world.sense, s_ref_1d, goal_x[:, None])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    figs.plot_goal_steps(axes[0], goals_1d[:, 0], counts_1d)
    figs.plot_loop_gains(axes[1], goals_1d[:, 0], limits_1d, learned.s_ref_learned)
    caption = (
        "Chapter 03: median steps per goal (15 goals × 12 starts) with eq. 5 and eq. 6, and the "
        "loop gain of each shift at the goal (1-D)."
    )
    files.append(report.figure(fig, "goal_steps", caption).name)

    two = shift.learned_2d(streams.int_seed("2-D"))
    goal_pos = shift.goal_grid(two.world, 5)
    goals_2d = two.world.sense(goal_pos)
    starts_2d = shift.goal_grid(two.world, 3, shrink=1.0)
    for rho in (0.2, 0.5, 1.0):
        counts = shift.shift_step_counts(
            two.f, two.world.sensor(), two.s_ref_learned, goals_2d, starts_2d,
            servo.StepRule(rho=rho), sensed_range=two.world.sensed_range, max_steps=1000,
        )  # fmt: skip
        summary = shift.summarise_steps(counts)
        rows.append(["2-D", rho, *_row(summary), max(counts["error_eq5"], counts["error_eq6"])])
        figures[f"steps_2d_rho{rho}"] = summary
        if rho == 1.0:
            limits_2d = shift.shift_rho_limits(two.f, two.world.sense, two.s_ref_learned, goal_pos)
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

    return two, goal_pos, goals_2d, figures


def _paths_2d(
    report: Report, two, goal_pos: np.ndarray, goals_2d: np.ndarray, files: list[str]
) -> dict:
    """Both shifts' paths in 2-D and the n-D step-size condition at one goal."""
    import matplotlib.pyplot as plt

    figures: dict = {}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    goals_shown = np.array([[0.05, -0.06], [-0.06, 0.06], [0.0, 0.08]])
    figs.plot_paths_2d(axes, two, goals_shown, np.array([-0.07, -0.08]))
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
        observed_2d = shift.observed_rho_limit_2d(
            f2, two.world, goal_pos[0], 0.5 * predicted_2d, 1.5 * predicted_2d, iterations=10
        )
        rows.append([key, predicted_2d, observed_2d])
        figures[f"rho_2d_{key[-1]}"] = {"predicted": predicted_2d, "observed": observed_2d}
    report.table(
        ["shift", "ρ* predicted (eigenvalues of J_f''·J_g)", "observed (bisection)"],
        rows,
        caption=f"Chapter 03: the n-D step-size condition at the goal {goal_pos[0]} m (2-D)",
    )

    return figures


def _outside_range(report: Report, streams: seeding.Streams, files: list[str]) -> dict:
    """Goals outside the training range (WH §II-C's caveat), one net and draws."""
    import matplotlib.pyplot as plt

    figures: dict = {}
    # goals outside the training range
    wide = conv.oversized_1d(streams.int_seed("oversized"))
    rows = []
    for s_goal in (-300.0, -200.0, 300.0):
        for key, f2 in (
            ("eq5", servo.input_shift(wide.f, [s_goal], [wide.s_ref_learned])),
            ("eq6", servo.output_shift(wide.f, [s_goal])),
        ):
            zeros = m1.zero_crossings(f2, *conv.sensed_interval(wide.world))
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
    figs.plot_outside_range(axes, wide, -300.0, curves)
    files.append(
        report.figure(
            fig, "outside_range", "Chapter 03: a goal outside the training range (WH §II-C caveat)."
        ).name
    )
    figures["outside_range"] = [r[:3] for r in rows]
    draws = conv.outside_goal_draws(seeds=[streams.int_seed("oversized", i) for i in range(10)])
    figures["conv.outside_goal_draws"] = len(draws)
    figures["outside_goal_eq6_lost_rate"] = float(np.mean([not d.eq6_reached for d in draws]))
    figures["outside_goal_eq5_lost_rate"] = float(np.mean([not d.eq5_reached for d in draws]))
    report.text(
        f"Over {len(draws)} over-sized nets (fresh samples and weights each), a goal at −300 px "
        f"outside the data was lost by eq. (6) in {figures['outside_goal_eq6_lost_rate']:.0%} "
        f"and by eq. (5) in {figures['outside_goal_eq5_lost_rate']:.0%} of the draws."
    )
    return figures


def _row(summary: dict[str, float]) -> list[float]:
    keys = ("median_eq5", "median_eq6", "converged_eq5", "converged_eq6", "eq5_fewer")
    return [summary[k] for k in keys]
