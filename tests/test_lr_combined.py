"""The LRC and the combined system in the real Jaco cell, against the committed artifacts."""

import numpy as np
import pytest

from course_lib.core import seeding
from course_lib.lr import attempts, combined, evaluation, handover, long_range
from course_lib.lr import results as lr_results
from course_lib.lr.cell import JacoCell


@pytest.fixture(scope="module")
def cell():
    with JacoCell() as c:
        yield c


@pytest.fixture(scope="module")
def saved():
    return lr_results.load_combined()


@pytest.fixture(scope="module")
def model():
    return long_range.LongRangeController.load(lr_results.LRC_WEIGHTS)


def test_committed_lrc_predicts_fresh_pairs(cell, model, saved):
    held = evaluation.heldout_pairs(cell, model.config, 12, np.random.default_rng(123))
    assert len(held) == 12 and held.missed == 0
    err = long_range.prediction_error(model, held)
    assert np.median(err) < max(3 * saved["lrc"]["heldout_median_error_m"], 0.005)
    assert saved["lrc"]["heldout_median_error_m"] < 0.01  # the stored figure itself: < 1 cm


def test_committed_artifacts_describe_themselves(model, saved):
    assert model.config == long_range.LRCConfig(seed=saved["seed"])
    assert model.metadata["command"] == saved["command"] and "mujoco" in saved["versions"]
    with np.load(lr_results.LRC_PAIRS) as f:
        assert len(f["table"]) == saved["headline"]["lrc_pairs"] == 758
    c = saved["combined"]["combined"]
    assert saved["headline"]["combined_success_rate"] == pytest.approx(c["successes"] / c["trials"])
    assert c["trials"] >= 100 and len(saved["lrc"]["hand_distance"]) >= 100


def test_first_committed_attempts_replay(cell, model, saved):
    short = handover.short_range(cell)
    stale = "committed results were made with another SRC: run reproduce lr-combined"
    assert short.kind == saved["short_range"] and short.files == saved["short_range_sha256"], stale
    p = evaluation.EvaluationProtocol(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in saved["protocol"].items()}
    )
    rng = seeding.Streams(saved["seed"], evaluation.STREAMS).rng("attempts")
    starts = evaluation.random_starts(cell, p.attempts, rng, p.start_z_min)
    bowls = evaluation.random_bowls(cell, p.attempts, p.bowl_y, rng)
    np.testing.assert_allclose(starts, saved["combined"]["starts"])
    # the starts are integer-seeded draws and replay exactly; the attempts run two learned
    # networks, whose greedy choices another processor's kernels may flip at a near tie, so one
    # of the three attempts may differ (measured on five MKL kernels here: none did)
    live = attempts.grasp_attempts(cell, model, short, starts[:3], bowls[:3], progress=False)
    stored = saved["combined"]["combined"]["outcomes"][:3]
    same = [
        a.reason == reason and a.time == pytest.approx(t, abs=1e-3)
        for a, (reason, t) in zip(live, stored, strict=True)
    ]
    assert sum(same) >= 2, ([(a.reason, a.time) for a in live], stored)


def _pinhole(point: np.ndarray, fovy: float, aspect: float, R: np.ndarray) -> np.ndarray:
    """Where an image point's ray lands after turning the camera by R (camera frame)."""
    t = np.tan(np.radians(fovy) / 2)
    ray = np.array([point[0] * aspect * t, -point[1] * t, -1.0])  # x right, y up, z back
    r = R.T @ ray
    return np.array([r[0] / -r[2] / (aspect * t), -r[1] / -r[2] / t])


@pytest.mark.parametrize("axis", ["x", "y"])
def test_table_camera_rotation_moves_the_image_like_a_pinhole(cell, axis):
    from scipy.spatial.transform import Rotation

    cell.reset(tool_xyz=(0.0, -0.09, 0.20), bowl_xy=(0.03, 0.02))
    before = cell.observe().table
    cam = cell.model.camera("table")
    W, H = cell.config.table_camera
    vec = np.eye(3)["xyz".index(axis)]
    try:
        combined.rotate_table_camera(cell, vec, 3.0)
        after = cell.observe().table
    finally:
        cell.reset_table_camera()
    predicted = _pinhole(
        before, cam.fovy[0], W / H, Rotation.from_rotvec(np.radians(3.0) * vec).as_matrix()
    )
    shift = np.linalg.norm(after - before)
    assert shift > 0.08  # 3° moves the bowl by several pixels
    np.testing.assert_allclose(after, predicted, atol=0.1 * shift)
    np.testing.assert_array_equal(cell.observe().table, before)  # undone exactly


def test_turntable_moves_the_real_bowl(cell):
    table = combined.Turntable(0.10, phase=0.3)
    cell.reset(tool_xyz=(0.0, -0.09, 0.20), bowl_xy=table(0.0))
    for t in (0.0, 1.0, 2.5):
        cell.set_bowl_xy(table(t))
        cell.step(np.zeros(3, dtype=int))  # one period of physics: the bowl rests where put
        np.testing.assert_allclose(cell.bowl_position[:2], table(t), atol=1e-3)


def test_parallel_attempts_equal_the_serial_ones(cell, model):
    """One attempt of each kind lr-combined runs (plain, oracle, turntable, turned table camera,
    image noise): two worker processes return the serial attempts exactly, in job order."""
    short = handover.short_range(cell)
    before = cell.reset().table
    rng = np.random.default_rng(9)  # five distinct attempts under LR's hand-over (7 repeats one)
    starts = evaluation.random_starts(cell, 5, rng)
    bowls = evaluation.random_bowls(cell, 5, 0.05, rng)
    jobs = [
        *attempts.attempt_jobs(starts[:1], bowls[:1]),
        *attempts.attempt_jobs(starts[1:2], bowls[1:2], camera=(combined.error_axes(8)[3], 5.0)),
        *attempts.attempt_jobs(starts[2:3], [combined.Turntable(0.10, phase=1.0)]),
        *attempts.attempt_jobs(starts[3:4], bowls[3:4], oracle=True),
        *attempts.attempt_jobs(starts[4:5], bowls[4:5], combined.ImageNoise(0.1).observer, (1, 2)),
    ]
    serial = attempts.run_jobs(cell, model, short, jobs, progress=False, workers=1)
    spread = attempts.run_jobs(cell, model, short, jobs, progress=False, workers=2)
    assert len({(a.time, a.lrc_frames, a.src_frames) for a in serial}) == len(jobs)  # distinct
    assert spread == serial
    np.testing.assert_array_equal(cell.reset().table, before)  # the camera turned back
