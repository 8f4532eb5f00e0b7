"""The discontinuity probe, the learning experiment and Table I (Chapter 01)."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from course_lib.core import rotations as rot
from course_lib.wh import rotation_continuity as rc
from course_lib.wh import rotation_learning as rl
from course_lib.wh.rotation_table import table_one, verdict

CFG = rc.ProbeConfig(n_pairs=800)
S = np.deg2rad(CFG.separation_deg)


@pytest.fixture(scope="module")
def probe():
    return rc.probe(CFG, seed=3)


def test_probe_finds_the_known_jumps(probe):
    t = CFG.threshold
    assert probe["zyz"]["identity"] > t and probe["axis_angle"]["identity"] > t
    assert probe["rpy"]["identity"] < 2 and probe["rpy"]["pitch ±90°"] > t
    for name in ("quaternion", "rotvec", "axis_angle"):
        assert probe[name]["180°"] > t, name
    for name in ("rpy", "rotvec", "quaternion", "matrix", "sixd"):
        assert probe[name]["identity"] <= 2, name
    for nb in rc.NEIGHBOURHOODS:
        assert probe["matrix"][nb] < 2 and probe["sixd"][nb] < 2


def test_probe_ratios_match_closed_forms(probe):
    # unit quaternions: ‖q1 − q2‖ = 2 sin(θ/4) on the same hemisphere → ≈ 1/2
    assert probe["quaternion"]["identity"] == pytest.approx(2 * np.sin(S / 4) / S, rel=1e-6)
    # matrices: ‖R1 − R2‖_F = 2√2 sin(θ/2) for every pair → ≈ √2
    assert probe["matrix"]["identity"] == pytest.approx(2 * np.sqrt(2) * np.sin(S / 2) / S)
    # angle-axis through the identity: the axis flips, ‖Δ‖ = 2, the angles agree
    assert probe["axis_angle"]["identity"] == pytest.approx(2 / S, rel=1e-6)
    # the quaternion at 180°: q and −q on either side of w = 0, ‖Δq‖ → 2 cos(θ/4)
    assert probe["quaternion"]["180°"] == pytest.approx(2 * np.cos(S / 4) / S, rel=1e-6)


def test_probe_is_deterministic_and_seeded():
    assert rc.probe(CFG, seed=1) == rc.probe(CFG, seed=1)
    assert rc.probe(CFG, seed=1) != rc.probe(CFG, seed=2)


def test_a_jump_ratio_grows_as_the_pairs_shrink():
    fine = rc.ProbeConfig(n_pairs=400, separation_deg=0.1)
    coarse = rc.ProbeConfig(n_pairs=400, separation_deg=1.0)
    jf, jc = (
        rc.probe(fine, names=["zyz", "quaternion"]),
        rc.probe(coarse, names=["zyz", "quaternion"]),
    )
    assert jf["zyz"]["identity"] > 5 * jc["zyz"]["identity"]
    assert jf["quaternion"]["identity"] == pytest.approx(jc["quaternion"]["identity"], rel=1e-3)


def test_safe_outputs_per_motion_range():
    cfg = rc.ProbeConfig(n_pairs=3000)
    assert rc.safe_outputs(45, cfg) == {"rpy", "rotvec", "quaternion", "matrix", "sixd"}
    assert rc.safe_outputs(120, cfg) == {"rotvec", "quaternion", "matrix", "sixd"}
    assert rc.safe_outputs(180, cfg) == {"matrix", "sixd"}


@pytest.mark.parametrize("name", list(rc.PARAMETERISATIONS))
def test_decode_inverts_encode_and_tolerates_network_outputs(name):
    p = rc.get(name)
    R = Rotation.random(500, random_state=4).as_matrix()
    v = p.encode(R)
    assert v.shape == (500, p.size)
    np.testing.assert_allclose(p.decode(v), R, atol=1e-10)
    noisy = v + 1e-6 * np.random.default_rng(0).normal(size=v.shape)
    if name in ("quaternion", "matrix", "sixd"):  # decode normalises / projects
        noisy = 1.3 * noisy
    assert rot.geodesic_angle(p.decode(noisy), R).max() < 1e-4


def test_parameter_path_shows_the_zyz_flip_and_a_smooth_rpy():
    t = np.linspace(-2, 2, 41)
    zyz = rc.parameter_path("zyz", np.eye(3), [1, 0, 0], t)
    rpy = rc.parameter_path("rpy", np.eye(3), [1, 0, 0], t)
    assert abs(zyz[-1, 0] - zyz[0, 0]) == pytest.approx(np.pi)  # α jumps by 180° at t = 0
    assert np.abs(np.diff(zyz[:, 0]))[np.abs(t[1:]) > 0.15].max() < 1e-12  # constant elsewhere
    np.testing.assert_allclose(rpy[:, 0], np.deg2rad(t), atol=1e-12)  # roll = t


def test_validation_names_the_problem():
    with pytest.raises(ValueError, match="separation_deg"):
        rc.ProbeConfig(separation_deg=0)
    with pytest.raises(ValueError, match="n_pairs"):
        rc.ProbeConfig(n_pairs=0)
    with pytest.raises(ValueError, match="unknown parameterisation"):
        rc.get("euler")
    with pytest.raises(ValueError, match="unknown neighbourhood"):
        rc.centres("nowhere", np.random.default_rng(0))
    with pytest.raises(ValueError, match="max_angle_deg"):
        rc.range_ratios(200)
    with pytest.raises(ValueError, match="ranges_deg"):
        rl.LearningConfig(ranges_deg=(0.0,))
    with pytest.raises(ValueError, match="distance"):
        rl.LearningConfig(distance=0.5)
    with pytest.raises(ValueError, match="epochs"):
        rl.LearningConfig(epochs=0)


def test_images_match_opencv_projection():
    cfg = rl.LearningConfig()
    rv = np.array([0.3, -0.2, 0.5])
    K = np.array([[cfg.focal, 0, 0], [0, cfg.focal, 0], [0, 0, 1.0]])
    expected, _ = cv2.projectPoints(
        np.asarray(cfg.points), rv, np.array([0, 0, cfg.distance]), K, None
    )
    np.testing.assert_allclose(rl.images(rot.rotvec_to_matrix(rv), cfg), expected.ravel())


SMALL = rl.LearningConfig(ranges_deg=(45.0,), n_train=300, n_test=200, epochs=300, hidden=(40,))


def test_small_learning_run_rpy_beats_zyz_and_is_deterministic():
    cfg = rl.LearningConfig(**{**SMALL.__dict__, "names": ("rpy", "zyz")})
    runs = {r.name: r for r in rl.run_learning(cfg, seed=0)}
    assert runs["rpy"].mean_deg < 2.0
    assert runs["zyz"].mean_deg > 5 * runs["rpy"].mean_deg
    assert runs["zyz"].near_relative > 1 > 2 * runs["rpy"].near_relative
    again = rl.run_learning(cfg, seed=0)
    np.testing.assert_array_equal(again[0].errors_deg, runs["rpy"].errors_deg)


def test_table_one_flags_the_quaternion_disagreement(probe):
    errors = {n: {45.0: 1.0, 180.0: 2.0} for n in probe}
    headers, rows = table_one(probe, errors)
    by = {row[0]: dict(zip(headers, row, strict=True)) for row in rows}
    assert by["unit quaternion"]["agrees at the reference?"] == "no"
    assert by["Z-Y-Z Euler"]["agrees at the reference?"] == "yes"
    assert by["rotation matrix"]["measured"] == "universal: no jump found"
    assert verdict({"identity": 1, "pitch ±90°": 50, "180°": 50}, 10).startswith("usable")
