"""Chapter 01's gimbal-lock sweep and Table C heat-map: the frame turns smoothly while its
roll-pitch-yaw jump at pitch ±90° (checked against SciPy), the clip shows each turn, and the
heat-map marks exactly the ratios above the threshold."""

import matplotlib.pyplot as plt
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from course_lib.core import rotations as rot
from course_lib.sim.clips import MAX_BYTES
from course_lib.wh import rotation_figures as figs


def test_the_frame_turns_smoothly_while_its_angles_jump_at_the_lock():
    t = np.linspace(-150, 150, 301)  # 1° apart
    R, rpy = figs.gimbal_path(t, roll0_deg=30.0, yaw0_deg=20.0)
    steps = np.rad2deg(rot.geodesic_angle(R[:-1], R[1:]))
    np.testing.assert_allclose(steps, 1.0, atol=1e-9)  # a constant rate about one axis
    away = np.abs(np.abs(t) - 90) > 0.5
    scipy = Rotation.from_matrix(R[away]).as_euler("xyz", degrees=True)
    np.testing.assert_allclose(rpy[away], scipy, atol=1e-9)
    inside = np.abs(t) < 90
    np.testing.assert_allclose(rpy[inside, 1], t[inside], atol=1e-9)  # pitch is the turn
    np.testing.assert_allclose(rpy[inside][:, [0, 2]], [[30.0, 20.0]] * inside.sum(), atol=1e-9)
    jumps = np.abs(np.diff(rpy[away][:, [0, 2]], axis=0)).max(axis=1)
    assert (jumps > 170).sum() == 2  # once at −90°, once at +90°
    assert np.abs(rpy[:, 1]).max() <= 90 + 1e-9


def test_the_sweep_clip_shows_each_turn_within_the_size_cap():
    clip, shown = figs.animate_gimbal_sweep((-100, 100), frames=5, dpi=30)
    np.testing.assert_allclose(shown, [-100, -50, 0, 50, 100])
    assert clip.frames == tuple(range(5)) and 0 < clip.nbytes < MAX_BYTES


def test_table_c_heat_map_marks_the_unsafe_ratios():
    measured = {45: {"rpy": 1.0, "zyz": 300.0}, 180: {"rpy": 400.0, "zyz": 350.0}}
    fig = figs.plot_range_ratios(measured, 10.0, names=["rpy", "zyz"])
    texts = [t.get_text() for t in fig.axes[0].texts]
    plt.close(fig)
    assert sorted(texts) == sorted(["1", "300 ✘", "400 ✘", "350 ✘"])


def test_bad_input():
    with pytest.raises(ValueError, match="turn_deg"):
        figs.gimbal_path([np.nan])
    with pytest.raises(ValueError, match="turn_range_deg"):
        figs.animate_gimbal_sweep((10, -10))
    with pytest.raises(ValueError, match="frames"):
        figs.animate_gimbal_sweep(frames=1)
    with pytest.raises(ValueError, match="measured"):
        figs.plot_range_ratios({}, 10.0)
