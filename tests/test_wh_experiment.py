"""The WH experiment: step caps, mappings, convergence test, and reduced end-to-end servo runs."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from course_lib.core import nets, servo
from course_lib.wh import baselines, mappings, protocol, results, servo_runs, tables
from course_lib.wh import cell as wh
from course_lib.wh import experiment as E

CAP_ROT, CAP_TRANS = math.radians(0.5), 0.8e-3


@pytest.fixture(scope="module")
def cell():
    torch.set_num_threads(1)
    c = wh.WHCell(seed=5)
    yield c
    c.close()


# ---------------------------------------------------------------- the step rule


motions = st.tuples(*[st.floats(-0.6, 0.6)] * 3, *[st.floats(-0.02, 0.02)] * 3)


@given(motions)
def test_wh_step_caps_angle_axis_and_translation(m):
    m = np.array(m)
    delta = servo_runs.WHStep()(m)
    full, part = Rotation.from_euler("xyz", m[:3]), Rotation.from_euler("xyz", delta[:3])
    angle = full.magnitude()
    assert part.magnitude() <= CAP_ROT + 1e-12
    assert math.isclose(part.magnitude(), min(angle, CAP_ROT), rel_tol=1e-9, abs_tol=1e-12)
    if angle > 1e-9:  # same axis: the rotation is scaled, not re-aimed
        assert np.allclose(part.as_rotvec() / part.magnitude(), full.as_rotvec() / angle)
    dist = np.linalg.norm(m[3:])
    assert np.linalg.norm(delta[3:]) <= CAP_TRANS + 1e-15
    assert np.allclose(delta[3:], m[3:] * min(1.0, CAP_TRANS / dist) if dist else 0.0)


def test_small_steps_pass_unchanged_and_rho_scales():
    m = np.array([0.001, -0.002, 0.003, 1e-4, -2e-4, 3e-4])
    assert np.allclose(servo_runs.WHStep()(m), m)
    assert np.allclose(servo_runs.WHStep(rho=0.5)(m)[3:], m[3:] / 2)
    with pytest.raises(ValueError, match="6 entries"):
        servo_runs.WHStep()(np.zeros(5))


def test_settled_needs_a_full_quiet_window():
    config = protocol.WHConfig(tol_window=3, tol_rot_deg=0.1, tol_trans_mm=0.1)
    big, small = np.r_[0, 0, 0, 1e-3, 0, 0], np.r_[0, 0, 0, 1e-5, 0, 0]
    assert servo_runs.first_settled([big, small, small, small, small], config) == 3
    # noise of alternating sign averages out over the window
    jitter = [np.r_[0, 0, 0, s * 1.5e-4, 0, 0] for s in (1, -1, 1, -1)]
    assert servo_runs.first_settled(jitter, config) == 2
    assert servo_runs.first_settled([big] * 5, config) is None


def test_config_validation():
    with pytest.raises(ValueError, match="samples"):
        protocol.WHConfig(samples=0)
    with pytest.raises(ValueError, match="max_steps"):
        protocol.WHConfig(max_steps=10)
    with pytest.raises(ValueError, match="rot_cap_deg"):
        protocol.WHConfig(rot_cap_deg=0)
    with pytest.raises(ValueError, match="new_goal"):
        protocol.WHConfig(new_goal=(1.0, 2.0))
    with pytest.raises(ValueError, match=r"trans_range_mm\[1\]"):
        protocol.WHConfig(trans_range_mm=(15.0, 0.0, 7.0))
    with pytest.raises(ValueError, match="start_min_error"):
        protocol.WHConfig(start_min_error=(12.0, 22.0))
    with pytest.raises(ValueError, match="miscalibrations"):
        protocol.WHConfig(miscalibrations=(("focal", -1.0, (0.0, 0.0, 0.0)),))
    with pytest.raises(ValueError, match="jitter_copies"):
        protocol.WHConfig(jitter_copies=-1)
    with pytest.raises(ValueError, match="jitter_scale"):
        protocol.WHConfig(jitter_scale=-1.0)
    with pytest.raises(ValueError, match="noise_readings"):
        protocol.WHConfig(noise_readings=1)


def test_usable_draws_and_starts_at_wh_scale(cell):
    """Every kept sample reads cleanly; every start is at least WH's Table II away; a box
    that no draw survives is refused instead of looping."""
    config = protocol.WHConfig()
    rng = np.random.default_rng(0)
    S, M, rejected = protocol.collect_usable(cell, config, 8, rng, noise=False)
    assert S.shape == (8, 12) and M.shape == (8, 6) and np.isfinite(S).all()
    assert np.all(np.abs(M) <= config.motion_range)
    cell.place(cell.reference)
    s_ref = cell.read(noise=False).vector
    far = protocol.far_enough(s_ref, config)
    assert not far(s_ref)
    S, _, rejected = protocol.collect_usable(cell, config, 3, rng, accept=far, noise=False)
    errors = protocol.feature_errors(S, s_ref).mean(1)  # (start, ΔX ΔY Δd)
    assert np.all(errors >= np.asarray(config.start_min_error)), errors
    assert rejected > 0  # most of the box is nearer than WH's starts
    impossible = protocol.WHConfig(start_min_error=(200.0, 0.0, 0.0), draws_per_sample=2)
    with pytest.raises(ValueError, match="start_min_error is too large"):
        protocol.collect_usable(
            cell, impossible, 2, rng, accept=protocol.far_enough(s_ref, impossible)
        )


def test_units():
    m = protocol.motion_si([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert np.allclose(m, [math.radians(1), math.radians(2), math.radians(3), 4e-3, 5e-3, 6e-3])
    assert np.allclose(protocol.motion_deg_mm(np.stack([m, m])), [[1, 2, 3, 4, 5, 6]] * 2)


# ---------------------------------------------------------------- the mappings


def test_numpy_network_equals_the_torch_model():
    rng = np.random.default_rng(0)
    S, M = rng.normal(size=(30, 12)), rng.normal(size=(30, 6))
    norm = mappings.Normaliser.fit(S, M)
    model = nets.mlp([12, 100, 6], hidden="sigmoid", seed=1)
    f = mappings.NetworkMapping.from_model(model, norm)
    expected = nets.predict(model, norm.inputs(S)) * norm.m_max
    assert np.allclose(np.array([f(s) for s in S]), expected, atol=1e-12)
    g = mappings.NetworkMapping.from_arrays(f.arrays())
    assert np.allclose(g(S[0]), f(S[0]))


def test_noisy_copies_keep_the_samples_and_add_noise_of_the_given_spread():
    rng = np.random.default_rng(0)
    S, M = rng.normal(size=(400, 12)), rng.normal(size=(400, 6))
    std = np.r_[[0.5] * 8, [0.01] * 4]
    S2, M2 = mappings.jittered(S, M, std, 3, np.random.default_rng(1))
    assert S2.shape == (1600, 12) and np.array_equal(M2, np.tile(M, (4, 1)))
    assert np.array_equal(S2[:400], S)
    assert np.allclose((S2[400:] - np.tile(S, (3, 1))).std(0), std, rtol=0.1)
    assert np.array_equal(mappings.jittered(S, M, std, 0, rng)[0], S)
    config = protocol.WHConfig(jitter_copies=2, jitter_scale=3.0)
    S3, M3 = mappings.training_set(S, M, config, std, np.random.default_rng(2))
    assert S3.shape == (1200, 12) and M3.shape == (1200, 6)
    assert np.allclose((S3[400:] - np.tile(S, (2, 1))).std(0), 3 * std, rtol=0.1)
    with pytest.raises(ValueError, match="noise_std"):
        mappings.jittered(S, M, -std, 1, rng)
    with pytest.raises(ValueError, match="noise_std"):
        mappings.jittered(S, M, std[:6], 1, rng)


def test_sensor_spread_at_rest_is_the_noise_model():
    """60 readings at rest give each sensor's σ (ranges: σ with the 1/48 mm quantisation)."""
    c = wh.WHCell(seed=3)
    try:
        spread = mappings.sensor_spread(c, 60)
        noise = c.config.noise
        assert np.all(np.abs(spread[:8] / noise.image_px - 1) < 0.4), spread
        assert np.all(np.abs(spread[8:] / noise.range_mm - 1) < 0.5), spread
        c.config = replace(c.config, noise=replace(noise, enabled=False))
        assert np.all(mappings.sensor_spread(c, 3) < 1e-9)  # the same reading each time
        with pytest.raises(ValueError, match="readings"):
            mappings.sensor_spread(c, 1)
    finally:
        c.close()


def test_linear_map_recovers_a_linear_world_and_rms_is_in_percent():
    rng = np.random.default_rng(1)
    M = rng.uniform(-1, 1, (80, 6)) * protocol.WHConfig().motion_range
    A = rng.normal(size=(6, 12))
    S = (M / protocol.WHConfig().motion_range) @ A + 3.0
    norm = mappings.Normaliser.fit(S, M)
    lin = mappings.LinearMapping.fit(S, M, norm)
    assert np.allclose(np.array([lin(s) for s in S]), M, atol=1e-12)
    assert mappings.rms_percent(lin, S, M, norm) < 1e-9
    half = mappings.LinearMapping(norm, lin.weights * 0.5)  # outputs halved: error = |M|/2 per row
    expected = 100 * np.sqrt(np.mean((norm.outputs(M) / 2) ** 2))
    assert math.isclose(mappings.rms_percent(half, S, M, norm), expected, rel_tol=1e-9)


# ---------------------------------------------------------------- reduced end-to-end runs


def test_reduced_training_and_servo_converge_over_seeds(cell):
    """60 samples, 120 CG iterations, one servo run, at each of seeds 0–4 (samples, weights and
    start). Measured on the default, AVX2 and SSE4_2 kernels: every run converged; the final
    image error was 0.027–0.126 of the initial one (median 0.085–0.088); pose errors ≤ 0.27 mm
    and ≤ 0.40°."""
    config = protocol.WHConfig(samples=60, iterations=120, starts=1, report_step=30, max_steps=120)
    ratios = []
    for seed in range(5):
        rng = np.random.default_rng(2 + 10 * seed)
        S, M, _ = protocol.collect_usable(cell, config, config.samples, rng)
        f, history, norm = mappings.train(S, M, config, seed=seed)
        assert len(history) > 50 and history[-1] < 0.2 * history[0]
        cell.place(cell.reference)
        s_ref = E.goal_pattern(cell, 5)
        start = protocol.sample_motions(config, 1, rng)[0] * 0.7
        run = servo_runs.servo_run(
            cell, servo.output_shift(f, s_ref), start, s_ref, cell.reference, config
        )
        assert run.converged, (seed, run.reason)
        ratios.append(run.image_error()[-1] / run.image_error()[0])
        dist, angle = run.pose_error()
        assert dist < 1.0 and angle < 1.0, (seed, dist, angle)  # mm, degrees
    assert max(ratios) < 0.2 and np.median(ratios) < 0.12, ratios


def test_committed_network_reaches_the_reference():
    """The artifact of ``reproduce wh`` from one start, under five draws of the sensor noise (a
    fresh cell each, so no other test's draws matter), with the method's ρ. Measured at noise
    seeds 0–4: range errors 0.012–0.053 mm after 50 steps (median 0.021), image errors
    0.17–0.27 px (median 0.21): both within the paper's 0.08 mm and 0.37 px."""
    config = protocol.WHConfig()
    f = results.load_network()
    start = protocol.motion_si([4.0, -3.0, 2.0, 5.0, -4.0, 6.0])
    image, ranges = [], []
    for noise_seed in range(5):
        cell = wh.WHCell(seed=noise_seed)
        cell.place(cell.reference)
        s_ref = E.goal_pattern(cell, config.goal_readings)
        run = servo_runs.servo_run(
            cell, servo.output_shift(f, s_ref), start, s_ref, cell.reference, config
        )
        cell.close()
        assert run.converged, (noise_seed, run.reason)
        image.append(run.image_error()[config.report_step])
        ranges.append(run.range_error()[config.report_step])
    assert max(image) < 0.45 and np.median(image) < 0.37, image  # px
    assert max(ranges) < 0.12 and np.median(ranges) < 0.08, ranges  # mm


def test_broyden_baseline_converges():
    """From one start under five draws of the sensor noise (a fresh cell each, so no other
    test's draws matter). Measured at noise seeds 0–4: 4 converged, final/initial image error
    0.05–0.26 (median 0.073); Broyden is the unreliable baseline (Chapter 04)."""
    config = protocol.WHConfig(report_step=30, max_steps=120)
    scale = np.r_[[5.0] * 8, [3.0] * 4]  # px, mm: the spread of S over the training range
    converged, ratios = 0, []
    for noise_seed in range(5):
        cell = wh.WHCell(seed=noise_seed)
        cell.place(cell.reference)
        s_ref = E.goal_pattern(cell, 5)
        run = baselines.broyden_run(
            cell, protocol.motion_si([2, -2, 1, 3, -3, 3]), s_ref, cell.reference, config, scale
        )
        cell.close()
        converged += run.converged
        ratios.append(run.image_error()[-1] / run.image_error()[0])
    assert converged >= 3 and np.median(ratios) < 0.1, (converged, ratios)


def test_guard_stops_the_servo_on_a_fault(cell):
    config = protocol.WHConfig(report_step=15, max_steps=15)
    f = results.load_network()
    cell.place(cell.reference)
    s_ref = E.goal_pattern(cell, 3)

    def fault(c, station):
        c.kill_range_finder(0, station >= 5)

    start = protocol.motion_si([2, 2, 2, 3, 3, 3])
    try:
        guarded = servo_runs.servo_run(
            cell, servo.output_shift(f, s_ref), start, s_ref, cell.reference, config, fault=fault
        )
    finally:
        cell.kill_range_finder(0, False)
    assert guarded.reason.startswith("sensor fault: range finder 1")
    assert len(guarded.poses) - 1 == 5  # stopped at the faulty look, no move on garbage
    assert not guarded.converged


def test_committed_results_have_every_issue_key():
    figures, arrays = results.load_results()
    keys = (
        "train_samples train_rms_percent starts converged_fraction image_error_px_start_mean "
        "image_error_px_mean range_error_mm_mean image_error_px_noise_free "
        "range_error_mm_noise_free new_goal_image_error_px_mean new_goal_range_error_mm_mean "
        "linear_baseline_converged_fraction broyden_converged_fraction seconds fitted_rows "
        "sensor_spread no_jitter_train_rms_percent"
    ).split()
    assert set(keys) <= set(figures)
    assert {*tables.METHODS, *tables.ABLATIONS} <= set(figures["conditions"])
    assert figures["train_samples"] == 250 and figures["starts"] >= 20
    assert arrays["table_start"].shape == arrays["table_converged"].shape == (4, 3)
    meta = json.loads((results.RESULTS).read_text())["metadata"]
    assert {"seed", "command", "versions"} <= set(meta)


def test_the_typed_result_writes_the_committed_json():
    """WHResult.figures() rebuilt from the committed run's conditions and fit gives its
    figures exactly, key for key and in order: each headline name is its condition's field."""
    figures, _ = results.load_results()
    fit = {f: figures[f] for f in results.Learning.__dataclass_fields__}
    result = results.WHResult(
        learning=results.Learning(**fit),
        **{f: figures[f] for f in results.WHResult.__dataclass_fields__ if f not in ("learning",)},
    )
    assert json.dumps(result.figures()) == json.dumps(figures)
    assert (
        result.headline("image_error_px_mean")
        == (figures["conditions"]["mlp_output_shift"]["image_error_px_step"])
    )


def test_table_ii_at_every_seed_reads_the_sweep_summary():
    """One row per method in Table II's order, a cell per seed ("–" where a seed gave nothing),
    the range error's spread last; methods the summary lacks are left out."""

    def figure(values):
        got = [v for v in values.values() if v is not None]
        return {"values": values, "median": float(np.median(got)), "min": min(got), "max": max(got)}

    summary = {
        "seeds": [0, 1],
        "figures": {
            "converged_fraction": figure({"0": 1.0, "1": 0.95}),
            "image_error_px_mean": figure({"0": 0.2, "1": 0.25}),
            "range_error_mm_mean": figure({"0": 0.04, "1": 0.06}),
            "conditions/ibvs/converged_fraction": figure({"0": 1.0, "1": None}),
            "conditions/ibvs/image_error_px_step": figure({"0": 0.21, "1": None}),
            "conditions/ibvs/range_error_mm_step": figure({"0": 0.03, "1": None}),
        },
    }
    rows = tables.table_ii_seed_rows(summary, {"miscalibrations": []})
    assert rows == [
        ["MLP (WH), output shift", "100%, 0.20 px, 0.040 mm", "95%, 0.25 px, 0.060 mm",
         "0.050 (0.040–0.060)"],
        ["calibrated IBVS", "100%, 0.21 px, 0.030 mm", "–", "0.030 (0.030–0.030)"],
    ]  # fmt: skip
    assert tables.table_ii_seed_header(summary)[1:3] == ["seed 0", "seed 1"]
    # WH's 0.37 px / 0.08 mm with >= 95 % converged: both MLP seeds; IBVS has one seed only
    assert tables.seeds_within_paper(summary, {"miscalibrations": []}) == {
        "MLP (WH), output shift": 2,
        "calibrated IBVS": 1,
    }
    assert (
        tables.seeds_within_paper(summary, {"miscalibrations": []}, converged=0.99)[
            "MLP (WH), output shift"
        ]
        == 1
    )
