"""course_lib.wh.toy_worlds: closed-form worlds, learned mappings, and their fixed points."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from course_lib.core import servo
from course_lib.wh import toy_worlds as m1

torch.set_num_threads(1)
PAN = m1.PanCamera()
PLANE = m1.PlanarCamera()


@pytest.fixture(scope="module")
def learned():
    return m1.learn(m1.PanCamera(noise=6.0), 8, seed=0)


@settings(max_examples=50)
@given(x=st.floats(-0.45, 0.85))
def test_pan_camera_exact_mapping_inverts_sensing(x):
    s = PAN.sense(x)
    assert PAN.exact_mapping(s) == pytest.approx(-x, abs=1e-12)  # motion back to the reference
    assert PAN.inverse(-x) == pytest.approx(s, rel=1e-12)  # g = f⁻¹
    assert PAN.df(s) * PAN.dg(-x) == pytest.approx(1.0, rel=1e-9)  # f′·g′ = 1 for the exact pair
    h = 1e-6
    assert PAN.df(s) == pytest.approx(
        (PAN.exact_mapping(s + h) - PAN.exact_mapping(s - h)) / (2 * h), rel=1e-6
    )


def test_pan_camera_reference_and_noise():
    assert PAN.exact_mapping(PAN.s_ref) == pytest.approx(0.0, abs=1e-15)
    noisy = m1.PanCamera(noise=5.0)
    a = noisy.sense(np.zeros(2000), np.random.default_rng(1))
    b = noisy.sense(np.zeros(2000), np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)  # seeded
    assert np.std(a) == pytest.approx(5.0, rel=0.1) and np.mean(a) == pytest.approx(PAN.s_ref, 1)
    assert np.all(noisy.sense(np.zeros(3)) == PAN.s_ref)  # no rng: no noise


@settings(max_examples=50)
@given(x=st.floats(-0.08, 0.08), z=st.floats(-0.1, 0.1))
def test_planar_camera_exact_mapping_inverts_sensing(x, z):
    p = np.array([x, z])
    np.testing.assert_allclose(PLANE.exact_mapping(PLANE.sense(p)), -p, atol=1e-12)
    np.testing.assert_allclose(PLANE.inverse(-p), PLANE.sense(p))


def test_planar_camera_closed_form():
    u, w = PLANE.sense(np.array([0.01, 0.05]))
    assert u == pytest.approx(400 * 0.03 / 0.25) and w == pytest.approx(400 * 0.06 / 0.25)


def test_samples_stay_in_the_work_range_and_are_seeded():
    s, m = PAN.samples(50, np.random.default_rng(3))
    assert s.shape == m.shape == (50, 1) and np.all(np.abs(m) <= PAN.work_range)
    np.testing.assert_allclose(PAN.exact_mapping(s), m, atol=1e-12)  # noiseless: exact targets
    s2, m2 = PLANE.samples(40, np.random.default_rng(3))
    assert s2.shape == m2.shape == (40, 2)
    assert np.all(np.abs(m2) <= np.array(PLANE.work_range))


def test_learned_mapping_is_inexact_but_differentially_similar(learned):
    f, s, m = learned
    world = m1.PanCamera(noise=6.0)
    zeros = m1.zero_crossings(f, -320, 320)
    assert zeros.size == 1
    s_ref_learned = zeros[0]
    assert abs(s_ref_learned - world.s_ref) > 1.0  # S'_ref ≠ S_ref (WH Fig. 1)
    grid = np.linspace(-320, 320, 65)
    slopes = np.array([f.jacobian([x])[0, 0] for x in grid])
    assert np.all(slopes > 0) and np.all(world.df(grid) > 0)  # same sign everywhere
    # the autograd Jacobian agrees with central differences
    for x in (-200.0, 0.0, 150.0):
        assert f.jacobian([x])[0, 0] == pytest.approx(servo.jacobian(f, [x])[0, 0], rel=1e-5)


def test_recursive_motion_stops_at_the_learned_zero(learned):
    f, _, _ = learned
    s_star = brentq(lambda x: f([x])[0], -320, 320, xtol=1e-12)
    for start in (-0.4, 0.0, 0.7):
        run = servo.recursive_motion(
            f, PAN.sensor(), [start], step=servo.StepRule(rho=0.5), tol=1e-10
        )
        assert run.converged and run.sensors[-1, 0] == pytest.approx(s_star, abs=1e-6)
        assert run.positions[-1][0] == pytest.approx(PAN.position_of(s_star), abs=1e-8)


def test_predicted_rho_boundary_of_the_learned_mapping(learned):
    f, _, _ = learned
    s_star = m1.zero_crossings(f, -320, 320)[0]
    x_star = PAN.position_of(s_star)
    rho_max = 2 / (f.jacobian([s_star])[0, 0] * PAN.dg(-x_star))
    assert servo.largest_stable_rho(*servo.sensed_jacobians(f, PAN.sense, [x_star])) == (
        pytest.approx(rho_max, rel=1e-5)
    )
    for factor, want in ((0.9, True), (1.1, False)):
        run = servo.recursive_motion(
            f, PAN.sensor(), [x_star + 0.02], step=servo.StepRule(rho=factor * rho_max),
            tol=1e-9, max_steps=3000,
        )  # fmt: skip
        assert run.converged == want


def test_distorted_mapping_has_a_wrong_sign_and_a_false_stable_point():
    world = m1.PanCamera(noise=6.0)
    s, m = world.samples(30, np.random.default_rng(0))
    f = m1.fit_mapping(
        s, m1.distorted_targets(s, m, 10.0, 25.0, 0.3), m1.FitConfig(hidden=6, iterations=300)
    )
    zeros = m1.zero_crossings(f, -320, 320)
    slopes = np.array([f.jacobian([z])[0, 0] for z in zeros])
    assert zeros.size == 3 and list(np.sign(slopes)) == [1, -1, 1]
    run = servo.recursive_motion(f, world.sensor(), [0.6], step=servo.StepRule(rho=0.2), tol=1e-9)
    assert run.converged and run.sensors[-1, 0] == pytest.approx(zeros[0], abs=1e-5)
    assert abs(run.sensors[-1, 0] - world.s_ref) > 50  # stuck far from the reference


def test_zero_crossings_of_a_cubic():
    roots = m1.zero_crossings(lambda s: (s - 1) * (s + 2) * (s - 3.5), -5, 5)
    np.testing.assert_allclose(roots, [-2, 1, 3.5], atol=1e-9)
    assert m1.zero_crossings(lambda s: s**2 + 1, -5, 5).size == 0


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: m1.PanCamera(focal=0), "focal"),
        (lambda: m1.PanCamera(noise=-1), "noise"),
        (lambda: m1.PanCamera(bearing=2.0), "bearing"),
        (lambda: m1.PanCamera(work_range=1.0), "work_range"),
        (lambda: m1.PlanarCamera(width=float("nan")), "width"),
        (lambda: m1.PlanarCamera(work_range=(0.1, 0.5)), "work_range"),
        (lambda: m1.FitConfig(hidden=0), "hidden"),
        (lambda: PAN.sense(np.nan), "position"),
        (lambda: PAN.sense(2.0), "behind"),
        (lambda: PLANE.sense(np.zeros(3)), "2 entries"),
        (lambda: PLANE.sense(np.array([0.0, 0.4])), "depth"),
        (lambda: PAN.samples(0, np.random.default_rng()), "k"),
        (lambda: PAN.samples(3, 7), "Generator"),
        (lambda: m1.fit_mapping(np.zeros((4, 1)), np.ones((4, 1))), "vary"),
        (lambda: m1.fit_mapping(np.zeros((4, 1)), np.ones((3, 1))), "rows"),
        (lambda: m1.distorted_targets(np.zeros((3, 1)), np.zeros((3, 1)), 0, 0, 1), "width"),
        (lambda: m1.zero_crossings(np.sin, 1, 0), "low < high"),
    ],
)
def test_bad_input_raises(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize(
    "world, start, past",
    [(PAN, np.array([-0.5]), "behind the camera"), (PLANE, np.array([0.0, -0.09]), "bar's depth")],
)
def test_a_run_that_overshoots_out_of_view_ends_as_a_sensor_fault(world, start, past):
    """ρ = 3 on the exact mapping overshoots by 2x a step: the camera leaves the view within a
    few steps. That is the run's failure (what a bisection on ρ must see), not an exception;
    the same pose given to sense by hand stays a ValueError."""
    run = servo.recursive_motion(
        world.exact_mapping, world.sensor(), start, step=servo.StepRule(rho=3.0), max_steps=50
    )
    assert not run.converged and run.reason.startswith("sensor fault") and past in run.reason
    with pytest.raises(ValueError, match=past):
        world.sense(run.positions[-1])


def test_learned_mapping_rejects_wrong_widths(learned):
    f, _, _ = learned
    with pytest.raises(ValueError, match="1 entries"):
        f(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        f([np.nan])
    assert f(np.zeros((4, 1))).shape == (4, 1) and f([0.0]).shape == (1,)


# ---------------------------------------------------------------- the chapters' experiments

from course_lib.wh import convergence, network_shift  # noqa: E402


def test_loop_gains_of_the_shifts_match_their_closed_forms(learned):
    f, _, _ = learned
    s_ref_learned = m1.zero_crossings(f, -320, 320)
    goal_x = np.array([[-0.3], [0.1], [0.35]])
    limits = network_shift.shift_rho_limits(f, PAN.sense, s_ref_learned, goal_x)
    for x, r5, r6 in zip(goal_x[:, 0], limits["eq5"], limits["eq6"], strict=True):
        dg = PAN.dg(-x)  # the world's slope at the goal
        assert r5 == pytest.approx(2 / (f.jacobian(s_ref_learned)[0, 0] * dg), rel=1e-5)
        assert r6 == pytest.approx(2 / (f.jacobian(PAN.sense([x]))[0, 0] * dg), rel=1e-5)


def test_step_counts_mark_failures_and_summarise():
    def linear(s):
        return 0.01 * (np.asarray(s) - 5.0)

    def sense(x):
        return -100.0 * np.asarray(x)  # J_g = +100: loop gain 0.01·100 = 1

    counts = network_shift.shift_step_counts(
        linear, sense, np.array([5.0]), np.array([[20.0]]), np.array([[0.0], [0.4]]),
        servo.StepRule(rho=0.5), tol=1e-9, max_steps=200,
    )  # fmt: skip
    # ρ = 0.5 halves the motion per step, from |M₁| = 0.2 (x = 0) and 0.6 (x = 0.4)
    np.testing.assert_array_equal(counts["eq5"], [np.ceil(np.log2(np.array([0.2, 0.6]) / 1e-9))])
    np.testing.assert_array_equal(counts["eq5"], counts["eq6"])  # linear: the shifts coincide
    unstable = network_shift.shift_step_counts(
        linear, sense, np.array([5.0]), np.array([[20.0]]), np.array([[0.0]]),
        servo.StepRule(rho=2.5), max_steps=50,
    )  # fmt: skip
    assert np.isnan(unstable["eq5"]).all() and np.isnan(unstable["eq6"]).all()
    summary = network_shift.summarise_steps(
        {"eq5": np.array([[1.0, 3.0]]), "eq6": np.array([[2.0, np.nan]])}
    )
    assert summary["median_eq5"] == 2 and summary["converged_eq6"] == 0.5
    assert summary["eq5_fewer"] == 1.0


def test_some_over_sized_nets_lose_a_goal_outside_their_data():
    """WH §II-C's caveat as a rate over ten draws, not one draw's outcome: whether a 1-8-1 net
    bends back outside its data flips with the BLAS kernel. Measured over seeds 0–9: eq. 6 lost
    the goal in 4 (default and AVX2 kernels) to 7 (SSE4_2) draws, eq. 5 in 2 to 3."""
    draws = convergence.outside_goal_draws(-300.0, range(10))
    half_width = draws[0].net.world.half_width
    for d in draws:
        assert d.net.s.min() > -50 and d.net.s.max() < 200  # data far from −300 px
        assert np.abs(d.crossings + 300.0).min() < 1e-6  # eq. 6 vanishes at S_g by construction
        if d.eq6_repels:  # the run ends at another crossing or leaves the image
            assert not d.eq6_reached
            assert np.abs(d.crossings - d.eq6_end).min() < 1e-2 or abs(d.eq6_end) > half_width
    assert sum(not d.eq6_reached for d in draws) >= 2
    assert sum(not d.eq5_reached for d in draws) >= 1  # the input shift is no guarantee either
    assert any(d.eq6_repels and d.eq5_reached for d in draws)  # but it rescues some draws


def test_both_shifts_reach_goals_in_two_dimensions():
    two = network_shift.learned_2d(
        tol=1e-12
    )  # S'_ref measured precisely: eq. 5's zero is then exact
    assert np.abs(two.s_ref_learned - two.world.s_ref).max() > 0.5  # S'_ref ≠ S_ref
    for p in network_shift.goal_grid(two.world, 2):
        s_goal = two.world.sense(p)
        for f2 in (
            servo.input_shift(two.f, s_goal, two.s_ref_learned),
            servo.output_shift(two.f, s_goal),
        ):
            assert np.abs(f2(s_goal)).max() < 1e-12
            run = servo.recursive_motion(
                f2, two.world.sensor(), np.zeros(2), step=servo.StepRule(rho=0.5), tol=1e-9
            )
            assert run.converged and np.abs(run.positions[-1] - p).max() < 1e-7


def test_setup_and_bisection_validation(learned):
    with pytest.raises(ValueError, match="rho"):
        convergence.MappingSetup(rho=0.0)
    with pytest.raises(ValueError, match="samples"):
        convergence.MappingSetup(samples=1)
    chapter = convergence.learned_1d()
    with pytest.raises(ValueError, match="converging low"):
        convergence.observed_rho_limit(chapter, 2.5, 3.0)
    assert convergence.predicted_rho_limit(chapter) == pytest.approx(
        2 / (chapter.f.jacobian([chapter.s_ref_learned])[0, 0]
             * PAN.dg(-chapter.x_stable)), rel=1e-9
    )  # fmt: skip
