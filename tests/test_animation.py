"""Animations: recorded frames follow the run, clips play them in order, stay small, need no
display, and recording leaves the physics unchanged."""

import base64
import io
import os
import re
import subprocess
import sys

import matplotlib.pyplot as plt
import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

from course_lib.core import servo
from course_lib.lr import short_range
from course_lib.lr.cell import action_towards
from course_lib.lr.views import jaco_views
from course_lib.sim import animation as A
from course_lib.sim import clips
from course_lib.wh import cell as wh
from course_lib.wh import experiment as E
from course_lib.wh import protocol, results, servo_runs
from course_lib.wh.views import wh_views

FRAME = re.compile(r'frames\[(\d+)\] = "data:image/jpeg;base64,(.*?)"', re.S)


def embedded_frames(html: str) -> list[Image.Image]:
    """The JPEG frames a to_jshtml player carries, in their index order."""
    found = FRAME.findall(html)
    assert [int(i) for i, _ in found] == list(range(len(found)))
    return [Image.open(io.BytesIO(base64.b64decode(re.sub(r"[\\\s]", "", b)))) for _, b in found]


@given(st.integers(1, 2000), st.integers(1, 120))
def test_frame_indices_spread_in_order_with_both_ends(n, k):
    idx = A.frame_indices(n, k)
    assert len(idx) == min(n, k)
    assert np.all(np.diff(idx) > 0)
    assert idx[-1] == n - 1
    assert idx[0] == (0 if k > 1 else n - 1)
    if k < n:  # evenly spread: no gap more than one step wider than the ideal
        assert np.diff(idx, prepend=0).max() <= np.ceil((n - 1) / max(k - 1, 1)) + 1


def test_frame_indices_reject_bad_counts():
    with pytest.raises(ValueError, match="n must be"):
        A.frame_indices(0, 5)
    with pytest.raises(ValueError, match="max_frames"):
        A.frame_indices(10, 0)


def test_encoded_frames_play_in_update_order():
    fig, ax = plt.subplots(figsize=(1, 1), dpi=40)
    im = ax.imshow(np.zeros((4, 4)), cmap="gray", vmin=0, vmax=9)
    clip = clips.animate(fig, lambda k: im.set_data(np.full((4, 4), k)), 10)
    frames = embedded_frames(clip.html)
    assert len(frames) == 10 == len(clip.frames)
    means = [np.asarray(f.convert("L"), float).mean() for f in frames]
    assert np.all(np.diff(means) > 0), means


def test_clip_size_cap_and_bad_arguments():
    fig, ax = plt.subplots(figsize=(2, 2), dpi=50)
    im = ax.imshow(np.random.default_rng(0).random((50, 50)))
    with pytest.raises(ValueError, match="max_bytes"):
        clips.animate(fig, lambda k: im.set_data(np.roll(im.get_array(), k, 0)), 5, max_bytes=2000)
    with pytest.raises(ValueError, match="n_frames"):
        clips.animate(fig, lambda k: None, 0)
    with pytest.raises(ValueError, match="fps"):
        clips.animate(fig, lambda k: None, 3, fps=0)
    with pytest.raises(ValueError, match="frames must name"):
        clips.animate(fig, lambda k: None, 3, frames=[0, 1])
    plt.close(fig)


def test_an_empty_recording_cannot_be_animated_nor_restored():
    rec = A.Recorder()
    with pytest.raises(ValueError, match="empty"):
        rec.restore(0, None)
    with pytest.raises(ValueError, match="n must be"):
        A.animate_run(rec, [A.CameraView("overview")])
    with pytest.raises(ValueError, match="limit"):
        A.Recorder(limit=0)


@pytest.fixture(scope="module")
def wh_run():
    """The committed WH network servoing from one start, recorded."""
    cell = wh.WHCell(seed=5)
    config = protocol.WHConfig()
    cell.place(cell.reference)
    s_ref = E.goal_pattern(cell, config.goal_readings)
    rec = A.Recorder()
    with rec.watching(cell):
        run = servo_runs.servo_run(
            cell,
            servo.output_shift(results.load_network(), s_ref),
            protocol.motion_si([4.0, -3.0, 2.0, 5.0, -4.0, 6.0]),
            s_ref,
            cell.reference,
            config,
        )
    assert cell.recorder is None  # watching() detaches again
    yield cell, rec, run, s_ref
    cell.close()


def test_wh_recording_has_one_frame_per_station_in_order(wh_run):
    cell, rec, run, _ = wh_run
    assert len(rec) == len(run.poses) > 10
    data = mujoco.MjData(cell.model)
    for k, pose in enumerate(run.poses):
        rec.restore(k, data)
        got = np.eye(4)
        got[:3, :3] = data.site_xmat[cell.tcp].reshape(3, 3)
        got[:3, 3] = data.site_xpos[cell.tcp]
        np.testing.assert_allclose(got, pose, atol=1e-12, err_msg=f"station {k}")
    assert np.all(np.diff(rec.times()) > 0)


def test_wh_clip_shows_the_chosen_frames_within_the_size_cap(wh_run):
    cell, rec, run, s_ref = wh_run
    curves = [A.Curve(run.image_error(), "image error (px)", log=True)]
    clip = A.animate_run(rec, wh_views(cell, s_ref), curves, max_frames=12)
    assert clip.frames == tuple(A.frame_indices(len(rec), 12))
    frames = embedded_frames(clip.html)
    assert len(frames) == 12
    assert clip.nbytes < clips.MAX_BYTES
    with pytest.raises(ValueError, match="curve"):
        A.animate_run(rec, [], [A.Curve(run.image_error()[:-1], "short")])


def test_frame_strip_shows_each_view_at_each_chosen_frame(wh_run):
    cell, rec, run, s_ref = wh_run
    views = wh_views(cell, s_ref)[1:]
    fig = A.frame_strip(rec, views, [0, len(rec) - 1], ["start", "end"])
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == [f"{v.title}, {x}" for v in views for x in ("start", "end")]
    plt.close(fig)
    with pytest.raises(ValueError, match="frames must be indices"):
        A.frame_strip(rec, views, [len(rec)])


class Approach:
    """A stand-in SRC: heads for the bowl's rim zone, grasps when within 5 mm of it."""

    heights = None  # it acts at any height

    def __init__(self, cell, target):
        self.cell, self.target = cell, np.asarray(target, float)

    def __call__(self, obs):
        return action_towards(obs.tool, self.target, self.cell.config.speed * 0.1)

    def should_grasp(self, obs):
        return bool(np.abs(obs.tool - self.target).max() < 0.005)


def test_jaco_recording_follows_the_run_and_leaves_the_physics_unchanged(hand_cell, tmp_path):
    cell = hand_cell
    target = (0.065, 0.0, 0.08)
    plain = short_range.run_src(cell, Approach(cell, target), (0.04, 0.03, 0.10), (0.0, 0.0))
    plain_state = cell.data.qpos.copy()
    rec = A.Recorder({"tool": lambda c: c.tool_position.copy()})
    with rec.watching(cell):
        run = short_range.run_src(cell, Approach(cell, target), (0.04, 0.03, 0.10), (0.0, 0.0))
    assert run.outcome == plain.outcome == "grasped" and run.steps == plain.steps > 3
    np.testing.assert_array_equal(cell.data.qpos, plain_state)  # bit for bit
    # frame 0 is the reset, then one per control period: the steps, then the grasp test's
    tools = rec.values("tool")
    np.testing.assert_array_equal(tools[: run.steps + 1], run.tool)
    period = cell.config.control_period
    np.testing.assert_allclose(np.diff(rec.times()), period, atol=1e-9)
    grasp = cell.config.close_time + cell.config.hold_time
    assert len(rec) > run.steps + 1 + grasp / period
    clip = A.animate_run(rec, jaco_views(cell, "side"), max_frames=8)
    assert len(embedded_frames(clip.html)) == 8
    assert Image.open(clip.save(tmp_path / "grasp.gif")).n_frames == 8
    with pytest.raises(ValueError, match=".gif or .mp4"):
        clip.save(tmp_path / "grasp.avi")


def test_a_clip_needs_no_display():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MPLBACKEND")}
    code = (
        "import matplotlib, matplotlib.pyplot as plt; from course_lib.sim import clips; "
        "fig, ax = plt.subplots(); line, = ax.plot([0, 1]); "
        "c = clips.animate(fig, lambda k: line.set_ydata([k, 1]), 3); "
        "print(matplotlib.get_backend().lower(), len(c.frames))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.split() == ["agg", "3"]
