"""The θ view of Chapter 05: the panel reports the rule's precision and recall on the tests."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from course_lib.lr import threshold_view as tv

AXIS = np.linspace(-1, 1, 21)
SIGMA = np.tile(np.linspace(0, 1, 21), (21, 1))  # σ grows with ι_x


def test_the_title_reports_precision_and_recall_of_the_threshold():
    points = np.array([[-0.5, 0.0], [0.2, 0.1], [0.6, -0.3], [0.9, 0.4]])
    sigma = np.array([0.1, 0.6, 0.8, 0.95])
    grasped = np.array([True, False, True, True])
    fig, ax = plt.subplots()
    p, r = tv.plot_threshold(ax, AXIS, SIGMA, points, grasped, sigma, 0.7)
    assert (p, r) == (1.0, 2 / 3)  # predicted: the last two, both grasped; of three grasps
    assert ax.get_title() == "θ = 0.7: precision 1.00, recall 0.67"
    plt.close(fig)
    fig = tv.plot_thresholds(AXIS, SIGMA, points, grasped, sigma, (0.5, 0.9))
    titles = [a.get_title() for a in fig.axes]
    plt.close(fig)
    assert titles == [
        "θ = 0.5: precision 0.67, recall 0.67",
        "θ = 0.9: precision 1.00, recall 0.33",
    ]


def test_bad_input():
    fig, ax = plt.subplots()
    with pytest.raises(ValueError, match="sigma_map"):
        tv.plot_threshold(ax, AXIS, SIGMA[:3], np.zeros((1, 2)), [True], [0.5], 0.9)
    plt.close(fig)
    with pytest.raises(ValueError, match="threshold"):
        tv.plot_thresholds(AXIS, SIGMA, np.zeros((1, 2)), [True], [0.5], ())
