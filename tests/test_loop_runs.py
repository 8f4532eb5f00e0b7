"""wh.loop_runs: a 1-D loop in Chapter 02's form produces the library's runs."""

import numpy as np
import pytest

from course_lib.wh import convergence, loop_runs


@pytest.fixture(scope="module")
def learned():
    return convergence.learned_1d()


def plain_loop(mapping, sense, x0, rho, tol, max_steps):
    x, sensors = x0, []
    for n in range(max_steps + 1):
        s = sense(x)
        m = mapping(s)
        sensors.append(s)
        if abs(m) < tol or n == max_steps:
            break
        x = x + rho * m
    return np.array(sensors)


@pytest.mark.parametrize("loop", [plain_loop, loop_runs.library_loop])
@pytest.mark.parametrize("start", [-0.4, 0.7])
def test_a_loop_gives_the_library_run(learned, loop, start):
    mine = loop_runs.run_with_loop(loop, learned.f, learned.world, start, 0.5, 1e-6)
    ref = convergence.run_1d(learned.f, learned.world, start, 0.5, 1e-6)
    assert (mine.steps, mine.reason, mine.converged) == (ref.steps, ref.reason, ref.converged)
    np.testing.assert_array_equal(mine.sensors, ref.sensors)
    np.testing.assert_array_equal(mine.recalled, ref.recalled)
    np.testing.assert_array_equal(mine.executed, ref.executed)
    np.testing.assert_array_equal(np.array(mine.positions), np.array(ref.positions))


def test_a_step_limit_is_not_convergence(learned):
    run = loop_runs.run_with_loop(plain_loop, learned.f, learned.world, 0.7, 0.5, 1e-6, 3)
    assert (run.steps, run.converged, run.reason) == (3, False, "step limit")


def test_a_loop_that_returns_nothing_is_refused(learned):
    with pytest.raises(ValueError, match="sensor value at each station"):
        loop_runs.run_with_loop(lambda *a: [], learned.f, learned.world, 0.7, 0.5)
    with pytest.raises(ValueError, match="rho"):
        loop_runs.run_with_loop(plain_loop, learned.f, learned.world, 0.7, 0.0)
