"""Cobwebs of recursive motion: the stations are the servo loop's poses, the walk alternates
between φ and the diagonal, and it contracts exactly when |1 − ρ f'′ g′| < 1 (WH eqs. 1–4)."""

import numpy as np
import pytest

from course_lib.core import servo
from course_lib.sim.clips import MAX_BYTES
from course_lib.wh import cobweb as cw
from course_lib.wh import toy_worlds as m1

WORLD = m1.PanCamera()
SLOPE = 0.8 * WORLD.df(WORLD.s_ref)  # a linear learned mapping, 20 % too flat at S_ref


def mapping(s):
    return SLOPE * (np.asarray(s, float) - WORLD.s_ref)


def rho_star() -> float:
    return 2.0 / (SLOPE * WORLD.dg(0.0))


def test_stations_are_the_servo_loops_poses():
    phi = cw.recursion_map(mapping, WORLD.sense, 0.7)
    xs = cw.stations(phi, 0.3, 12)
    run = servo.recursive_motion(
        mapping, WORLD.sensor(), [0.3], step=servo.StepRule(rho=0.7), tol=1e-300, max_steps=12
    )
    np.testing.assert_allclose(xs, np.ravel(run.positions), rtol=0, atol=1e-12)


def test_the_walk_alternates_between_phi_and_the_diagonal():
    phi = cw.recursion_map(mapping, WORLD.sense, 1.3)
    xs = cw.stations(phi, -0.2, 7)
    px, py = cw.cobweb_path(xs)
    assert len(px) == len(py) == 2 * len(xs) - 1
    np.testing.assert_array_equal(px[::2], py[::2])  # on y = x
    np.testing.assert_allclose(py[1::2], phi(px[1::2]), atol=1e-12)  # on φ


@pytest.mark.parametrize("factor, contracts", [(0.9, True), (1.1, False)])
def test_the_walk_contracts_below_rho_star_only(factor, contracts):
    phi = cw.recursion_map(mapping, WORLD.sense, factor * rho_star())
    gaps = np.abs(cw.stations(phi, 1e-3, 20))  # the fixed point is x = 0 (S = S_ref)
    assert (gaps[-1] < 0.5 * gaps[0]) == contracts, gaps


def test_the_clip_shows_every_station_within_the_size_cap():
    webs = [
        cw.Cobweb(f"{f}", cw.recursion_map(mapping, WORLD.sense, f * rho_star()), 0.05, 0.0, 0.1)
        for f in (0.9, 1.1)
    ]
    clip, runs = cw.animate_cobweb(webs, n=6, dpi=30)
    assert clip.frames == tuple(range(7)) and [len(r) for r in runs] == [7, 7]
    assert 0 < clip.nbytes < MAX_BYTES


def test_bad_input():
    with pytest.raises(ValueError, match="rho"):
        cw.recursion_map(mapping, WORLD.sense, 0.0)
    with pytest.raises(ValueError, match="n must be"):
        cw.stations(lambda x: x, 0.0, -1)
    with pytest.raises(ValueError, match="Cobweb"):
        cw.animate_cobweb([])
