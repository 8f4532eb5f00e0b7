"""A tilted table camera and the LRC's target: the camera is put back, the targets come from
each view, and the hand-over test is the activation box around the tilted target."""

from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np
import pytest

from course_lib.lr import camera_error as ce

EXTENT = {"+x": 0.04, "-x": 0.03, "+y": 0.02, "-y": 0.05}


class FakeCell:
    """A table camera whose point shifts by 0.01 per degree of x tilt."""

    def __init__(self, visible=True):
        self.tilt, self.visible, self.resets = 0.0, visible, 0

    def observe(self):
        point = np.array([0.1 + 0.01 * self.tilt, -0.2]) if self.visible else None
        return SimpleNamespace(table=point, table_image=np.zeros((4, 6, 3), np.uint8))

    def rotate_table_camera(self, axis, degrees):
        self.tilt += degrees if axis == "x" else 0.0

    def reset_table_camera(self):
        self.tilt, self.resets = 0.0, self.resets + 1


class LinearLRC:
    def target(self, table):
        return np.append(np.asarray(table) * [0.5, 0.25], 0.1)


def test_a_tilt_moves_the_target_and_puts_the_camera_back():
    cell = FakeCell()
    t = ce.tilt(cell, LinearLRC(), 4.0)
    np.testing.assert_allclose(t.point_after - t.point_before, [0.04, 0.0], atol=1e-12)
    np.testing.assert_allclose(t.target_after - t.target_before, [0.02, 0.0], atol=1e-12)
    assert cell.tilt == 0.0 and cell.resets == 1
    with pytest.raises(ValueError, match="does not see"):
        ce.tilt(FakeCell(visible=False), LinearLRC(), 1.0)


@pytest.mark.parametrize(
    "offset, inside",
    [((0.039, 0.0), True), ((0.041, 0.0), False), ((-0.029, -0.049), True), ((0.0, 0.021), False)],
)
def test_hand_over_is_the_activation_box_around_the_tilted_target(offset, inside):
    t = ce.tilt(FakeCell(), LinearLRC(), 2.0)
    bowl = t.target_after + np.asarray(offset)
    assert ce.hands_over(t, bowl, EXTENT) == inside


def test_the_figure_names_each_verdict():
    cell = FakeCell()
    tilts = [ce.tilt(cell, LinearLRC(), d) for d in (0.0, 10.0)]
    bowl = tilts[0].target_after  # inside at 0°, 5 cm beside the target at 10°
    fig = ce.plot_tilts(tilts, bowl, EXTENT, 0.065)
    titles = [fig.axes[k].get_title() for k in (2, 3)]
    plt.close(fig)
    assert titles[0].endswith(": hand-over") and titles[1].endswith(": no hand-over")
    with pytest.raises(ValueError, match="extent lacks"):
        ce.plot_tilts(tilts, bowl, {"+x": 0.1}, 0.065)
