"""course_lib.core.servo against closed forms: fixed points by root finding, linear stability,
shifts."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from course_lib.core import servo
from course_lib.core.servo import SensorFault, StepRule, recursive_motion

F, BEARING = 400.0, 0.2


def sense(x):
    """A pan camera looking at a blob: image coordinate (px) at pan angle x (rad)."""
    return F * np.tan(BEARING - np.asarray(x))


def learned(s):
    """An inexact 'learned' mapping: 10 % too steep and biased by 0.03 rad."""
    return 1.1 * np.arctan(np.asarray(s) / F) - BEARING + 0.03


def learned_zero():
    return brentq(lambda s: float(learned(s)[()]), -300, 300, xtol=1e-12)


def test_converges_to_the_learned_zero_found_by_brentq():
    run = recursive_motion(learned, sense, [0.3], step=StepRule(rho=0.5), tol=1e-10)
    assert run.converged and run.reason == "converged"
    assert run.sensors[-1, 0] == pytest.approx(learned_zero(), abs=1e-6)
    assert learned_zero() != pytest.approx(sense(0.0), abs=1.0)  # S'_ref ≠ S_ref
    assert run.sensors.shape == (run.steps + 1, 1) == run.recalled.shape
    assert run.executed.shape == (run.steps, 1) and len(run.positions) == run.steps + 1


def test_step_size_condition_matches_a_sweep_of_rho():
    s_star = learned_zero()
    x_star = BEARING - np.arctan(s_star / F)
    jf, jg = servo.sensed_jacobians(learned, sense, [x_star])
    df = 1.1 * F / (F**2 + s_star**2)  # closed form of f'′ at S'_ref
    dg = F / np.cos(BEARING - x_star) ** 2  # g(M) = F·tan(bearing + M), M = −x
    assert jf[0, 0] == pytest.approx(df, rel=1e-6) and jg[0, 0] == pytest.approx(dg, rel=1e-6)
    rho_max = servo.largest_stable_rho(jf, jg)
    assert rho_max == pytest.approx(2 / (df * dg), rel=1e-6)
    for factor in (0.3, 0.7, 0.9, 0.97, 1.03, 1.1, 1.5):
        rho = factor * rho_max
        predicted = abs(1 - rho * df * dg) < 1
        assert predicted == (servo.spectral_radius(rho, jf, jg) < 1)
        run = recursive_motion(
            learned, sense, [x_star + 0.01], step=StepRule(rho=rho), tol=1e-9, max_steps=2000
        )
        assert run.converged == predicted, (factor, run.reason)
        assert np.all(np.isfinite(run.sensors)) and np.all(np.isfinite(run.recalled))


def test_both_shifts_put_the_fixed_point_exactly_at_the_goal():
    s_ref_learned = learned_zero()
    for s_goal in (-150.0, 20.0, 210.0):
        f5 = servo.input_shift(learned, [s_goal], [s_ref_learned])
        f6 = servo.output_shift(learned, [s_goal])
        assert f5([s_goal])[0] == pytest.approx(0.0, abs=1e-12)
        assert f6([s_goal])[0] == 0.0
        for shifted in (f5, f6):
            run = recursive_motion(shifted, sense, [0.0], step=StepRule(rho=0.5), tol=1e-10)
            assert run.converged and run.sensors[-1, 0] == pytest.approx(s_goal, abs=1e-6)


def test_the_shifts_keep_the_shape():
    s = np.linspace(-200, 200, 7)
    f6 = servo.output_shift(learned, [50.0])
    f5 = servo.input_shift(learned, [50.0], [learned_zero()])
    for x in s:
        assert servo.jacobian(f6, [x])[0, 0] == pytest.approx(servo.jacobian(learned, [x])[0, 0])
        moved = x - 50.0 + learned_zero()
        assert servo.jacobian(f5, [x])[0, 0] == pytest.approx(
            servo.jacobian(learned, [moved])[0, 0]
        )


@settings(max_examples=40)
@given(
    a=st.lists(st.floats(-2, 2), min_size=4, max_size=4),
    b=st.lists(st.floats(-2, 2), min_size=4, max_size=4),
    rho=st.floats(0.05, 1.5),
)
def test_linear_worlds_converge_iff_the_spectral_radius_is_below_one(a, b, rho):
    A, B = np.reshape(a, (2, 2)), np.reshape(b, (2, 2))
    s0, c = np.array([0.5, -0.2]), np.array([0.1, 0.3])
    jf, jg = B, -A  # mapping B·(S − c), sensors A·x + s0
    radius = servo.spectral_radius(rho, jf, jg)
    if abs(radius - 1) < 0.05:
        return  # too close to the boundary for a finite run
    run = recursive_motion(
        lambda s: B @ (s - c),
        lambda x: A @ x + s0,
        [0.3, -0.4],
        step=StepRule(rho=rho),
        tol=1e-8,
        max_steps=1000,
    )
    if np.allclose(B @ (A @ np.array([0.3, -0.4]) + s0 - c), 0, atol=1e-8):
        return  # started at the fixed point
    assert run.converged == (radius < 1), (radius, run.reason)
    assert np.all(np.isfinite(run.recalled)) and np.all(np.isfinite(run.sensors))
    if radius < 1:  # ρ* is where the spectral radius crosses 1
        rho_max = servo.largest_stable_rho(jf, jg)
        assert rho_max >= rho
        assert servo.spectral_radius(0.999 * rho_max, jf, jg) < 1
        assert servo.spectral_radius(1.001 * rho_max, jf, jg) > 1


def test_largest_stable_rho_is_zero_for_a_wrong_sign():
    assert servo.largest_stable_rho([[-1.0]], [[2.0]]) == 0.0
    assert servo.largest_stable_rho([[0.5]], [[2.0]]) == pytest.approx(2.0)
    rot = np.array([[1.0, -1.0], [1.0, 1.0]])  # eigenvalues 1 ± i: 2·1/2 = 1
    assert servo.largest_stable_rho(rot, np.eye(2)) == pytest.approx(1.0)


@settings(max_examples=60)
@given(
    m=st.lists(st.floats(-100, 100), min_size=6, max_size=6),
    rho=st.floats(0.01, 2.0),
    caps=st.tuples(st.floats(0.001, 10), st.floats(0.001, 10)),
)
def test_step_rule_caps_each_part_and_keeps_directions(m, rho, caps):
    rule = StepRule(rho=rho, caps=caps, parts=((0, 1, 2), (3, 4, 5)))
    m = np.array(m)
    delta = rule(m)
    for cap, part in zip(caps, ((0, 1, 2), (3, 4, 5)), strict=True):
        want = rho * m[list(part)]
        got = delta[list(part)]
        assert np.linalg.norm(got) <= cap * (1 + 1e-12)
        if np.linalg.norm(want) <= cap:
            np.testing.assert_allclose(got, want)
        else:
            np.testing.assert_allclose(got, want * cap / np.linalg.norm(want))


def test_step_rule_without_caps_is_rho_times_m():
    np.testing.assert_allclose(StepRule(rho=0.25)(np.array([4.0, -8.0])), [1.0, -2.0])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"rho": 0.0}, "rho"),
        ({"rho": -1.0}, "rho"),
        ({"rho": float("nan")}, "rho"),
        ({"caps": (0.0,), "parts": ((0,),)}, "caps"),
        ({"caps": (1.0, 2.0), "parts": ((0,),)}, "same length"),
        ({"caps": (1.0,), "parts": ((-1,),)}, "parts"),
        ({"caps": (1.0, 1.0), "parts": ((0, 1), (1, 2))}, "overlaps"),
    ],
)
def test_step_rule_rejects_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        StepRule(**kwargs)


def test_step_rule_rejects_bad_motions():
    with pytest.raises(ValueError, match="non-finite"):
        StepRule()(np.array([np.nan]))
    with pytest.raises(ValueError, match="beyond"):
        StepRule(caps=(1.0,), parts=((3,),))(np.zeros(2))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"start": [np.nan]}, "start"),
        ({"start": [[0.0, 1.0]]}, "start"),
        ({"tol": 0.0}, "tol"),
        ({"max_steps": -1}, "max_steps"),
        ({"max_steps": 2.5}, "max_steps"),
        ({"diverge_factor": 0.5}, "diverge_factor"),
        ({"sensed_range": ([1.0], [0.0])}, "low < high"),
        ({"sensed_range": ([0.0],)}, "pair"),
        ({"mapping": 3.0}, "mapping"),
        ({"move": "x"}, "move"),
    ],
)
def test_recursive_motion_rejects_bad_input(kwargs, match):
    args = {"mapping": learned, "sense": sense, "start": [0.1]} | kwargs
    with pytest.raises(ValueError, match=match):
        recursive_motion(**args)


def test_wrong_dimensions_are_rejected():
    with pytest.raises(ValueError, match="sensor reading"):
        recursive_motion(learned, sense, [0.1], sensed_range=([-1.0, -1.0], [1.0, 1.0]))
    with pytest.raises(ValueError, match="step returned shape"):
        recursive_motion(learned, sense, [0.1], step=lambda m: np.zeros(3))


def test_divergence_stops_with_a_reason():
    run = recursive_motion(lambda s: -learned(s), sense, [0.1], step=StepRule(rho=0.5))
    assert not run.converged and np.all(np.isfinite(run.sensors))  # tan wraps: it wanders
    linear = recursive_motion(lambda s: 2 * s, lambda x: x, [1.0], step=StepRule(rho=0.5))
    assert linear.reason == "diverged" and np.all(np.isfinite(linear.recalled))
    assert abs(linear.recalled[-1, 0]) > 1e3 * abs(linear.recalled[0, 0])
    with np.errstate(invalid="ignore"):  # log of a negative reading: NaN recall
        nan = recursive_motion(lambda s: -np.log(s), lambda x: x, [1.5], step=StepRule(rho=4.0))
    assert nan.reason == "diverged" and np.all(np.isfinite(nan.recalled))


def test_leaving_the_sensed_range_stops_with_a_reason():
    run = recursive_motion(
        lambda s: -learned(s), sense, [0.1], step=StepRule(rho=0.1), sensed_range=([-320], [320])
    )
    assert run.reason == "left the sensed range" and not run.converged
    assert abs(run.sensors[-1, 0]) > 320 and np.all(np.abs(run.sensors[:-1]) <= 320)


def test_a_sensor_fault_stops_with_its_message():
    def flaky(x):
        if x[0] < 0.1:
            raise SensorFault("lost blob")
        return sense(x)

    run = recursive_motion(learned, flaky, [0.3], step=StepRule(rho=0.5))
    assert run.reason == "sensor fault: lost blob" and not run.converged
    assert len(run.positions) == run.steps + 1 == run.sensors.shape[0] + 1
    blind = recursive_motion(learned, lambda x: [np.nan], [0.3])
    assert blind.reason == "sensor fault: non-finite reading" and blind.steps == 0


def test_step_limit_and_callable_tolerance_and_custom_move():
    run = recursive_motion(learned, sense, [0.3], step=StepRule(rho=0.01), max_steps=5)
    assert run.reason == "step limit" and run.steps == 5
    loose = recursive_motion(
        learned, sense, [0.3], step=StepRule(rho=0.5), tol=lambda m: abs(m[0]) < 1e-2
    )
    assert loose.converged and abs(loose.recalled[-1, 0]) < 1e-2
    assert abs(loose.recalled[-2, 0]) >= 1e-2
    moves = recursive_motion(
        learned, lambda p: sense([p["x"]]), {"x": 0.3}, move=lambda p, d: {"x": p["x"] + d[0]}
    )
    assert moves.converged and isinstance(moves.positions[-1], dict)


def test_cap_limits_every_executed_step():
    run = recursive_motion(
        learned, sense, [0.4], step=StepRule(rho=1.0, caps=(0.01,), parts=((0,),)), tol=1e-8
    )
    assert run.converged and np.max(np.abs(run.executed)) <= 0.01 + 1e-15
    assert run.steps >= 0.4 / 0.01 * 0.5  # many capped steps to cover the distance


def test_jacobian_matches_a_closed_form():
    def func(x):
        return np.array([np.sin(x[0]) * x[1], x[0] ** 2, np.exp(x[1])])

    x = np.array([0.3, -0.7])
    want = np.array([[np.cos(0.3) * -0.7, np.sin(0.3)], [0.6, 0.0], [0.0, np.exp(-0.7)]])
    np.testing.assert_allclose(servo.jacobian(func, x), want, rtol=1e-7, atol=1e-9)


def test_shift_validation():
    with pytest.raises(ValueError, match="s_goal"):
        servo.output_shift(learned, [np.inf])
    with pytest.raises(ValueError, match="s_ref_learned"):
        servo.input_shift(learned, [1.0, 2.0], [0.0])
    with pytest.raises(ValueError, match="S"):
        servo.output_shift(learned, [1.0])([1.0, 2.0])
    with pytest.raises(ValueError, match="compose"):
        servo.iteration_matrix(1.0, np.ones((2, 3)), np.ones((2, 3)))
