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

Steps 1–4 live in :mod:`course_lib.wh.protocol` (config and data), :mod:`course_lib.wh.mappings`,
:mod:`course_lib.wh.servo_runs`, :mod:`course_lib.wh.baselines` and :mod:`course_lib.wh.summary`
(Table II's bookkeeping); this module runs the whole protocol (:func:`run_experiment`, whose
result is :class:`course_lib.wh.results.WHResult`) and the checks around it (tracking, fault
demonstrations).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from course_lib.core import seeding, servo
from course_lib.core.progress import bar
from course_lib.wh import cell as wh
from course_lib.wh import ibvs
from course_lib.wh.baselines import broyden_run
from course_lib.wh.cell import WHCell, WHCellConfig
from course_lib.wh.mappings import (
    LinearMapping,
    NetworkMapping,
    rms_percent,
    sensor_spread,
    train,
    training_set,
)
from course_lib.wh.protocol import (
    STREAMS,
    WHConfig,
    collect_usable,
    feature_errors,
    motion_deg_mm,
    motion_si,
    sample_motions,
    servo_starts,
)
from course_lib.wh.results import Learning, WHResult
from course_lib.wh.servo_runs import Run, Settled, servo_run, wh_step
from course_lib.wh.summary import mean_features, miscalibration_key, pad, summarise

LOG = logging.getLogger(__name__)

# ---------------------------------------------------------------- the whole protocol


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
) -> tuple[WHResult, dict]:
    """The full protocol; returns the result and the arrays of the figures: the samples and the
    networks (:func:`_learn`), every condition's servo runs from the same starts
    (:func:`_servo_runs`), then their summaries (:func:`_conditions`, :func:`_arrays`).

    ``progress`` shows tqdm bars on stderr and logs the steps (:mod:`course_lib.core.progress`).
    """

    def say(msg: str) -> None:
        if progress:
            LOG.info(f"   {msg}")

    t0 = time.perf_counter()
    streams = seeding.Streams(seed, STREAMS)
    cell = WHCell(cell_config or WHCellConfig(), seed=streams.int_seed("sample noise"))
    learned = _learn(cell, config, streams, say, progress)
    runs = _servo_runs(cell, config, streams, learned, say, progress)
    arrays = {**learned["arrays"], **_arrays(runs, config)}
    net, s_ref, outside, faults = learned["net"], runs["s_ref"], runs["outside"], runs["faults"]
    result = WHResult(
        learning=learned["learning"],
        network_offset_at_reference=motion_deg_mm(net(s_ref)).round(4).tolist(),
        start_draws_rejected=runs["start_rejected"],
        starts=config.starts,
        conditions=_conditions(runs, config),
        miscalibrations=[
            {"name": n, "key": miscalibration_key(n), "focal_scale": f, "hand_eye_deg": list(r)}
            for n, f, r in config.miscalibrations
        ],
        outside_start_converged=outside.converged,
        outside_start_image_error_px=float(outside.image_error()[-1]),
        outside_start_range_error_mm=float(outside.range_error()[-1]),
        fault_demos={
            k: {kk: vv for kk, vv in v.items() if kk != "image_error"} for k, v in faults.items()
        },
        tracking_error_mm=tracking_error(cell, config, streams.rng("tracking")),
        seconds=round(time.perf_counter() - t0, 1),
    )
    cell.close()
    return result, arrays


def _learn(
    cell: WHCell, config: WHConfig, streams: seeding.Streams, say: Callable, progress: bool
) -> dict:
    """WH §III's samples, the 12×h×6 MLP by CG (with noisy copies), the linear map, the MLP
    without copies; the learning figures and arrays."""
    arrays: dict = {}
    say(f"collecting {config.samples} + {config.test_samples} samples")
    total = config.samples + config.test_samples
    with bar(total=total, desc="samples", enabled=progress) as samples:
        S_train, M_train, rejected = collect_usable(
            cell, config, config.samples, streams.rng("samples"), samples.update
        )
        S_test, M_test, rejected_test = collect_usable(
            cell, config, config.test_samples, streams.rng("test samples"), samples.update
        )
    cell.place(cell.reference)
    spread = sensor_spread(cell, config.noise_readings)
    S_fit, M_fit = training_set(S_train, M_train, config, spread, streams.rng("jitter"))
    say(f"training 12×{config.hidden}×6 by CG, {config.iterations} iterations")
    net, history, norm = train(S_fit, M_fit, config, streams.int_seed("weights"))
    linear = LinearMapping.fit(S_fit, M_fit, norm)
    plain, _, plain_norm = train(S_train, M_train, config, streams.int_seed("weights"))
    learning = Learning(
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

    return {"net": net, "linear": linear, "plain": plain, "norm": norm, "learning": learning,
            "arrays": arrays}  # fmt: skip


def _servo_runs(
    cell: WHCell,
    config: WHConfig,
    streams: seeding.Streams,
    learned: dict,
    say: Callable,
    progress: bool,
) -> dict:
    """Every condition's runs from the same starts: the MLP (output and input shift, ρ = 1,
    without noisy copies, a single reading, a new goal, noise-free), the linear map, Broyden,
    calibrated and miscalibrated IBVS, a start outside the data, and the fault demonstrations."""
    net, linear, plain, norm = (learned[k] for k in ("net", "linear", "plain", "norm"))
    cell.rng = streams.rng("servo noise")
    cell.place(cell.reference)
    s_ref_single = cell.sense()  # one noisy look at the reference
    s_ref = goal_pattern(cell, config.goal_readings)  # S_ref as the servo uses it
    say(f"drawing {config.starts} starts at least {config.start_min_error} (px, px, mm) away")
    starts, start_rejected = servo_starts(cell, config, streams.rng("starts"))
    s_scale = norm.s_std

    def runs_of(name: str, make_run: Callable[[np.ndarray], Run]) -> list[Run]:
        return [make_run(m) for m in bar(starts, name, enabled=progress, leave=False)]

    ref = cell.reference
    mlp_runs = runs_of(
        "MLP, output shift",
        lambda m: servo_run(cell, servo.output_shift(net, s_ref), m, s_ref, ref, config),
    )
    outside = servo_run(
        cell, servo.output_shift(net, s_ref), motion_si(config.outside_start), s_ref, ref, config
    )
    baselines = _baseline_runs(cell, config, linear, s_ref, s_scale, runs_of)
    variants = _mlp_variants(cell, config, net, plain, s_ref, s_ref_single, runs_of, say)
    say("fault demonstrations")
    faults = fault_demos(cell, net, starts[0], s_ref, config)

    return {
        "s_ref": s_ref, "starts": starts, "start_rejected": start_rejected, "outside": outside,
        "mlp": mlp_runs, **variants, **baselines, "faults": faults,
    }  # fmt: skip


def _baseline_runs(
    cell: WHCell, config: WHConfig, linear, s_ref: np.ndarray, s_scale, runs_of: Callable
) -> dict:
    """WH Table II's other methods: the linear map, Broyden, calibrated and miscalibrated IBVS."""
    ref = cell.reference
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

        def run_miscalibrated(m: np.ndarray, f: Callable = wrong) -> Run:
            return servo_run(cell, f, m, s_ref, ref, config)

        miscal_runs[name] = runs_of(f"IBVS, {name}", run_miscalibrated)
    return {"linear": lin_runs, "broyden": broyden_runs, "ibvs": ibvs_runs,
            "miscalibrated": miscal_runs}  # fmt: skip


def _mlp_variants(
    cell: WHCell,
    config: WHConfig,
    net,
    plain,
    s_ref: np.ndarray,
    s_ref_single: np.ndarray,
    runs_of: Callable,
    say: Callable,
) -> dict:
    """The MLP's ablations: input shift, ρ = 1, without noisy copies, a single reading of
    S_ref, a new goal by output shift, and the noise-free cell."""
    ref, noisy_cfg = cell.reference, cell.config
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

    return {"input": input_runs, "rho_one": rho_one_runs, "plain": plain_runs,
            "plain_rho_one": plain_rho_one_runs, "single": single_runs, "goal": goal_runs,
            "free": free_runs}  # fmt: skip


def _conditions(runs: dict, config: WHConfig) -> dict:
    """Table II's summary of each condition's runs."""
    rho_one = replace(config, rho=1.0)
    return {
        "mlp_output_shift": summarise(runs["mlp"], config),
        "mlp_input_shift": summarise(runs["input"], config),
        "mlp_single_reading_goal": summarise(runs["single"], config),
        "mlp_rho_one": summarise(runs["rho_one"], rho_one),
        "mlp_no_jitter": summarise(runs["plain"], config),
        "mlp_no_jitter_rho_one": summarise(runs["plain_rho_one"], rho_one),
        "mlp_noise_free": summarise(runs["free"], config),
        "mlp_new_goal": summarise(runs["goal"], config),
        "linear_output_shift": summarise(runs["linear"], config),
        "broyden": summarise(runs["broyden"], config),
        "ibvs": summarise(runs["ibvs"], config),
        **{miscalibration_key(n): summarise(r, config) for n, r in runs["miscalibrated"].items()},
        "outside_start": summarise([runs["outside"]], config),
    }


def _arrays(runs: dict, config: WHConfig) -> dict:
    """The arrays of the figures: error curves per condition, Table II's feature errors."""
    mlp_runs, s_ref, outside = runs["mlp"], runs["s_ref"], runs["outside"]
    k = config.report_step
    arrays: dict = {}
    arrays.update(
        starts=runs["starts"],
        image_error=np.array([pad(r.image_error(), config.max_steps + 1) for r in mlp_runs]),
        range_error=np.array([pad(r.range_error(), config.max_steps + 1) for r in mlp_runs]),
        first_features=feature_errors(mlp_runs[0].sensors, s_ref),
        table_start=np.mean([feature_errors(r.sensors[0], s_ref) for r in mlp_runs], 0),
        table_converged=mean_features(
            [feature_errors(r.sensors[-1], s_ref) for r in mlp_runs if r.converged]
        ),
        table_step=np.mean(
            [feature_errors(r.sensors[k], s_ref) for r in mlp_runs if len(r.sensors) > k], 0
        ),
        outside_image_error=outside.image_error(),
        outside_range_error=outside.range_error(),
        outside_features=feature_errors(outside.sensors, s_ref),
    )
    named = [(n, runs[n]) for n in ("linear", "broyden", "goal", "ibvs")]
    named += [(miscalibration_key(n), r) for n, r in runs["miscalibrated"].items()]
    for name, group in named:
        arrays[f"{name}_image_error"] = np.array(
            [pad(r.image_error(), config.max_steps + 13) for r in group]
        )
    for name, demo in runs["faults"].items():
        arrays[f"fault_{name}_image_error"] = demo["image_error"]
    return arrays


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
                "image_error": pad(run.image_error(), short.max_steps + 1),
            }
    return out
