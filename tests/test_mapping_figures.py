"""Chapter 03's ρ* heat-map: each goal's value sits at that goal, ✘ marks ρ* below ρ."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from course_lib.wh import mapping_figures


def test_each_goal_shows_its_rho_star_and_converged_runs():
    goals = np.array([[x, z] for z in (-0.02, 0.04) for x in (-0.05, 0.0, 0.05)])
    limits = {"eq5": np.array([0.5, 1.2, 1.9, 0.8, 2.1, 1.4]), "eq6": np.full(6, 1.9)}
    counts = {"eq5": np.array([[np.nan, 3.0]] * 6), "eq6": np.array([[2.0, 3.0]] * 6)}
    fig, axes = plt.subplots(1, 2)
    mapping_figures.plot_goal_rho_limits(axes, goals, limits, counts, rho=1.0)
    shown = {(round(t.get_position()[0], 6), round(t.get_position()[1], 6)): t.get_text()
             for t in axes[0].texts}  # fmt: skip
    plt.close(fig)
    for (x, z), lim in zip(goals, limits["eq5"], strict=True):
        mark = " ✘" if lim < 1.0 else ""
        assert shown[round(100 * x, 6), round(100 * z, 6)] == f"{lim:.2f}{mark}\n1/2"


def test_goals_must_form_a_grid():
    fig, axes = plt.subplots(1, 2)
    with pytest.raises(ValueError, match="full grid"):
        mapping_figures.plot_goal_rho_limits(axes, np.array([[0, 0], [1, 1], [0, 1]]), {}, {}, 1.0)
    plt.close(fig)
