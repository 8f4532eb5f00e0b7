"""Chapter 01's results: the discontinuity probe, the learning experiment, Table I recomputed."""

from __future__ import annotations

import logging

from course_lib.core import seeding
from course_lib.reproduce.report import Report
from course_lib.wh import rotation_continuity as rc
from course_lib.wh import rotation_figures as figs
from course_lib.wh import rotation_learning as rl
from course_lib.wh.rotation_table import table_one

LOG = logging.getLogger(__name__)

RANGES_DEG = (30.0, 45.0, 60.0, 90.0, 120.0, 150.0, 180.0)
# the section's random streams (course_lib.core.seeding)
STREAMS = {"probe": 1, "learning": 2}  # probe rotations; training data and weights


def run(seed: int, report: Report) -> dict:
    probe_cfg, learn_cfg = rc.ProbeConfig(), rl.LearningConfig()
    streams = seeding.Streams(seed, STREAMS)
    probe_seed = streams.int_seed("probe")
    LOG.info("   probe ...")
    probe = rc.probe(probe_cfg, probe_seed)
    report.text(
        f"Discontinuity probe: {probe_cfg.n_pairs} pairs of rotations {probe_cfg.separation_deg:g}°"
        f" apart per neighbourhood, within {probe_cfg.radius_deg:g}° of its centres (a quarter"
        " through the centre itself). A continuous parameterisation keeps the largest ratio"
        " ‖p(R1) − p(R2)‖ / angle(R1, R2) near 0.5–1.5; a jump J gives about J / separation."
    )
    report.table(
        ["representation", *[f"near {nb}" for nb in rc.NEIGHBOURHOODS]],
        [[rc.get(n).label, *[round(probe[n][nb], 2) for nb in rc.NEIGHBOURHOODS]] for n in probe],
        "Largest difference quotient (1/rad)",
    )
    report.figure(
        figs.plot_probe(probe, probe_cfg.threshold), "probe", "Discontinuity probe (WH Table I)"
    )
    report.figure(
        figs.plot_parameter_paths(),
        "paths",
        "Each parameter along small motions through the three references (WH Table I)",
    )

    safe = {r: sorted(rc.safe_outputs(r, probe_cfg, probe_seed)) for r in RANGES_DEG}
    report.table(
        ["motions up to", "continuous outputs (ratio ≤ threshold)"],
        [[f"{r:g}°", ", ".join(rc.get(n).label for n in safe[r])] for r in RANGES_DEG],
        "Which outputs a network may use, by motion range (measured)",
    )

    runs = rl.run_learning(learn_cfg, streams.int_seed("learning"), progress=True)
    errors = rl.error_table(runs)
    big = max(learn_cfg.ranges_deg)
    near = {r.name: r.near_relative for r in runs if r.range_deg == min(learn_cfg.ranges_deg)}
    report.text(
        f"Learning: an MLP {len(learn_cfg.points) * 2}–{'–'.join(map(str, learn_cfg.hidden))}–k"
        f" ({learn_cfg.activation}), {learn_cfg.epochs} full-batch Rprop epochs on"
        f" {learn_cfg.n_train} motions, tested on {learn_cfg.n_test} fresh ones; input: the"
        f" pinhole images of {len(learn_cfg.points)} points. Near-reference test: motions ≤"
        f" {learn_cfg.near_deg:g}°, error divided by the motion's angle."
    )
    report.table(
        ["representation"]
        + [f"mean error ≤ {r:g}° (deg)" for r in learn_cfg.ranges_deg]
        + [f"median ≤ {big:g}° (deg)", f"relative error ≤ {learn_cfg.near_deg:g}°"],
        [
            [rc.get(n).label]
            + [round(errors[n][r], 3) for r in learn_cfg.ranges_deg]
            + [
                round(next(r.median_deg for r in runs if r.name == n and r.range_deg == big), 3),
                round(near[n], 3),
            ]
            for n in errors
        ],
        "Geodesic test error of the prediction mapped back to a rotation",
    )
    report.figure(
        figs.plot_learning(runs),
        "learning",
        "Test error per output parameterisation (WH §II-A, Table I recomputed by learning)",
    )
    headers, rows = table_one(probe, errors, near, probe_cfg.threshold)
    report.table(headers, rows, "WH Table I beside the measurement")
    return {
        "probe_ratio": {n: {nb: round(v, 3) for nb, v in d.items()} for n, d in probe.items()},
        "learning_mean_error_deg": {
            n: {f"{r:g}": round(v, 3) for r, v in d.items()} for n, d in errors.items()
        },
        "near_reference_relative_error": {n: round(v, 4) for n, v in near.items()},
        "safe_outputs": {f"{r:g}": v for r, v in safe.items()},
    }
