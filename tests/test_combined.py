"""The combined system's hand-over logic, the oracle, the turntable and the vision errors."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from jaco_fake import FakeCell, FakeSRC, grasp_point
from scipy.spatial.transform import Rotation

from course_lib.lr import combined, long_range
from course_lib.lr.combined import CombinedConfig, ImageNoise, Turntable

CFG = long_range.LRCConfig(n_pairs=300, rows=8)


@pytest.fixture(scope="module")
def model():
    return long_range.train_lrc(long_range.collect_pairs(FakeCell(), CFG), CFG)


def attempt(cell, model, **kw):
    return combined.run_attempt(cell, model, FakeSRC(), **kw)


@pytest.mark.parametrize(
    "field, value",
    [
        ("activation", 0.0),
        ("max_time", 0.0),
        ("lost_timeout", -1.0),
        ("settle_tolerance", 0.0),
        ("stall_time", 0.0),
    ],
)
def test_config_rejects_invalid_fields(field, value):
    with pytest.raises(ValueError, match=field):
        CombinedConfig(**{field: value})


def test_activation_area_boundary():
    assert combined.in_activation_area(np.array([0.9, -0.9]))
    assert not combined.in_activation_area(np.array([0.0, 0.9001]))
    assert not combined.in_activation_area(None)


def test_hand_over_lrc_then_src_then_grasp(model):
    cell = FakeCell()
    cell.reset(tool_xyz=(0.15, 0.08, 0.18), bowl_xy=(-0.12, -0.03))
    result = attempt(cell, model, record=True, config=CombinedConfig(settle_first=False))
    assert result.success and result.reason == "grasped" and cell.grasps == 1
    modes = [f.mode for f in result.frames]
    assert modes[0] == combined.LRC and modes[-1] == combined.SRC
    first_src = modes.index(combined.SRC)
    assert result.lrc_frames > 0 and result.src_frames > 0
    # the SRC took over exactly when the object entered the activation area
    assert all(long_range.hand_distance(f.hand) > 0.9 for f in result.frames[:first_src])
    assert long_range.hand_distance(result.frames[first_src].hand) <= 0.9
    # the last frame is the one on which the predictor fired; the time stops there
    assert result.frames[-1].sigma >= 0.95 and all(
        f.sigma is None or f.sigma < 0.95 for f in result.frames[:-1]
    )
    assert result.time == pytest.approx((len(modes) - 1) * 0.1)


def test_grasps_at_once_when_the_predictor_fires(model):
    cell = FakeCell()
    cell.reset(tool_xyz=(0.0, 0.0, 0.10), bowl_xy=(0.0, 0.0))
    cell.reset(tool_xyz=grasp_point(cell), bowl_xy=(0.0, 0.0))
    result = attempt(cell, model)
    assert result.success and result.time == 0.0 and result.lrc_frames == result.src_frames == 0


def test_predictor_that_never_fires_times_out(model):
    cell = FakeCell()
    cell.reset(tool_xyz=(0.1, 0.0, 0.1), bowl_xy=(0.0, 0.0))
    cfg = CombinedConfig(max_time=3.0)
    result = combined.run_attempt(cell, model, FakeSRC(lambda h: 0.0), cfg)
    assert not result.success and result.reason == "timeout" and cell.grasps == 0
    assert result.time == pytest.approx(3.0)


def test_a_failed_grasp_is_reported(model):
    cell = FakeCell()
    cell.reset(tool_xyz=(0.1, 0.0, 0.1), bowl_xy=(0.0, 0.0))
    result = combined.run_attempt(cell, model, FakeSRC(lambda h: 1.0))  # fires anywhere
    assert not result.success and result.reason == "grasp_failed" and cell.grasps == 1


def test_the_src_alone_decides_to_grasp(model):
    """σ = 1 everywhere, but the SRC declines (e.g. σ's verdict does not count at this height):
    the combined system must not close the fingers on σ alone."""

    class Declines(FakeSRC):
        def should_grasp(self, obs):
            return False

    cell = FakeCell()
    cell.reset(tool_xyz=(0.1, 0.0, 0.1), bowl_xy=(0.0, 0.0))
    cfg = CombinedConfig(max_time=2.0)
    result = combined.run_attempt(cell, model, Declines(lambda h: 1.0), cfg, record=True)
    assert cell.grasps == 0 and not result.success and result.reason in ("stalled", "timeout")
    assert any(f.mode == combined.SRC and f.sigma == 1.0 for f in result.frames)


def test_the_src_takes_charge_only_at_its_heights(model):
    """High above the bowl, with the bowl already in the activation area: an SRC trained at
    8-12 cm gets the tool only after the LRC has brought it down to its height (LR §VII); an
    SRC without heights takes charge at once; with the table camera blind the SRC acts anyway."""
    runs = {}
    for name, heights, table_blind, condition in [
        ("gated", (0.08, 0.12), False, True),
        ("any height", None, False, True),
        ("table blind", (0.08, 0.12), True, True),
        ("ablation", (0.08, 0.12), False, False),  # CombinedConfig(height_condition=False)
    ]:
        cell = FakeCell()
        cell.reset(tool_xyz=(0.0, 0.0, 0.20), bowl_xy=(0.0, 0.0))
        assert combined.in_activation_area(cell.observe().hand)
        cell.table_blind = table_blind
        src = FakeSRC(heights=heights)
        cfg = CombinedConfig(max_time=3.0, height_condition=condition)
        runs[name] = combined.run_attempt(cell, model, src, cfg, record=True)
    gated = runs["gated"].frames
    assert gated[0].mode == combined.LRC
    first_src = next(f for f in gated if f.mode == combined.SRC)
    assert 0.08 <= first_src.tool[2] <= 0.12 and runs["gated"].lrc_frames > 0
    assert all(f.mode != combined.SRC for f in gated if f.tool[2] > 0.12 + 1e-9)
    assert runs["any height"].frames[0].mode == combined.SRC
    assert runs["table blind"].frames[0].mode == combined.SRC
    assert runs["ablation"].frames[0].mode == combined.SRC  # LR's image rule alone


def test_the_hand_over_s_height_band():
    def src_acts(z):
        return combined.choose_mode(np.zeros(2), np.zeros(2), tool_z=z, heights=(0.08, 0.12))

    assert combined.choose_mode(np.zeros(2), np.zeros(2), tool_z=0.5, heights=None) == "src"
    assert src_acts(0.08) == src_acts(0.12) == src_acts(0.12 + 1e-12) == "src"  # BAND_SLACK
    assert src_acts(0.121) == src_acts(0.079) == "lrc"


def test_object_out_of_sight_holds_still_and_gives_up(model):
    cell = FakeCell()
    cell.reset(tool_xyz=(0.1, 0.05, 0.15), bowl_xy=(-0.1, 0.0))
    cell.table_blind = cell.hand_blind = True
    result = attempt(cell, model, config=CombinedConfig(lost_timeout=0.5), record=True)
    assert result.reason == "object_lost" and not result.success and cell.grasps == 0
    assert {f.mode for f in result.frames} == {combined.HOLD}
    np.testing.assert_allclose(cell.tool_position, [0.1, 0.05, 0.15])  # never driven blind
    assert result.time == pytest.approx(0.5)


def test_oracle_goes_straight_and_is_faster(model):
    times = []
    for ctrl in ("oracle", "learned"):
        cell = FakeCell()
        cell.reset(tool_xyz=(0.15, 0.08, 0.18), bowl_xy=(-0.12, -0.03))
        if ctrl == "oracle":
            r = combined.run_oracle(cell, grasp_point)
        else:
            r = attempt(cell, model)
        assert r.success
        times.append(r.time)
    assert times[0] <= times[1]
    dist = np.linalg.norm(np.array([0.15, 0.08, 0.18]) - grasp_point(cell))
    assert times[0] == pytest.approx(dist / 0.10, abs=0.25)  # straight line at move_speed


# ---------------------------------------------------------------- turntable


def test_turntable_speed_matches_the_paper():
    assert Turntable(0.10).speed == pytest.approx(0.021)  # 2.1 cm/s at 10 cm (LR §VIII-A)
    assert Turntable(0.05).speed == pytest.approx(0.0105)
    path = Turntable(0.10)
    numeric = np.linalg.norm(path(1.0005) - path(0.9995)) / 1e-3
    assert numeric == pytest.approx(0.021, rel=1e-4)


@given(st.floats(0, 0.1), st.floats(-100, 100), st.floats(-3.2, 3.2))
def test_turntable_stays_on_its_circle(r, t, phase):
    table = Turntable(r, centre=(0.02, -0.01), phase=phase)
    assert np.linalg.norm(table(t) - [0.02, -0.01]) == pytest.approx(r, abs=1e-12)


def test_turntable_rejects_radii_beyond_the_area():
    with pytest.raises(ValueError, match="radius"):
        Turntable(0.12)
    np.testing.assert_allclose(Turntable(0.0)(5.0), [0.0, 0.0])


def test_pursuit_of_a_moving_bowl(model):
    cell = FakeCell()
    table = Turntable(0.10, phase=1.0)
    cell.reset(tool_xyz=(-0.15, 0.08, 0.15), bowl_xy=table(0.0))
    result = attempt(cell, model, bowl_path=table)
    assert result.success
    assert np.linalg.norm(cell.bowl[:2] - table(result.time - 0.1)) < 1e-9  # the bowl moved


# ---------------------------------------------------------------- vision errors


def test_error_axes_lie_in_the_image_plane_evenly_spaced():
    axes = combined.error_axes(8)
    np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1.0)
    np.testing.assert_allclose(axes[:, 2], 0.0)
    angles = np.degrees(np.arctan2(axes[:, 1], axes[:, 0])) % 360
    np.testing.assert_allclose(np.diff(angles), 45.0)
    with pytest.raises(ValueError, match="n_directions"):
        combined.error_axes(0)


def test_camera_rotation_shifts_the_table_point_like_a_pinhole():
    cell = FakeCell()
    cell.reset(bowl_xy=(0.0, 0.0))
    before = cell.observe().table
    combined.rotate_table_camera(cell, np.array([1.0, 0.0, 0.0]), 2.0)  # the view tilts
    after = cell.observe().table
    shift = after - before
    assert abs(shift[0]) < 1e-9  # no sideways shift for a point on the optical axis
    assert abs(shift[1]) == pytest.approx(cell.focal * np.tan(np.radians(2.0)), rel=1e-9)


def test_camera_error_degrades_the_lrc(model):
    def final_distance(deg):
        cell = FakeCell()
        combined.rotate_table_camera(cell, np.array([0.0, 1.0, 0.0]), deg)
        cell.reset(tool_xyz=(0.1, 0.05, 0.15), bowl_xy=(-0.05, 0.0))
        return long_range.run_lrc_move(cell, model).hand_distance

    d = [final_distance(deg) for deg in (0.0, 2.0, 5.0)]
    assert d[0] < d[1] < d[2]


def test_image_noise_statistics_and_missing_points():
    noise = ImageNoise(0.05)
    see = noise.observer(np.random.default_rng(0))
    cell = FakeCell()
    cell.reset(tool_xyz=(0.0, 0.0, 0.10), bowl_xy=(0.0, 0.0))
    clean = cell.observe()
    draws = np.array([see(clean).table - clean.table for _ in range(4000)])
    np.testing.assert_allclose(draws.mean(axis=0), 0.0, atol=0.004)
    np.testing.assert_allclose(draws.std(axis=0), 0.05, rtol=0.05)
    cell.hand_blind = True
    assert see(cell.observe()).hand is None
    a = ImageNoise(0.05).observer(np.random.default_rng(3))(clean).table
    b = ImageNoise(0.05).observer(np.random.default_rng(3))(clean).table
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="sigma"):
        ImageNoise(-0.1)
    with pytest.raises(ValueError, match="cameras"):
        ImageNoise(0.1, cameras=("side",))


def test_choose_mode_cases():
    assert combined.choose_mode(np.array([0.5, 0.2]), None) == combined.SRC
    assert combined.choose_mode(np.array([0.95, 0.2]), np.zeros(2)) == combined.LRC
    assert combined.choose_mode(None, np.zeros(2)) == combined.LRC
    assert combined.choose_mode(np.array([0.95, 0.2]), None) == combined.HOLD
    assert combined.choose_mode(None, None) == combined.HOLD
    band, t = (0.08, 0.12), np.zeros(2)
    assert combined.choose_mode(np.array([0.5, 0.2]), t, 0.9, 0.10, band) == combined.SRC
    assert combined.choose_mode(np.array([0.5, 0.2]), t, 0.9, 0.20, band) == combined.LRC
    assert combined.choose_mode(np.array([0.5, 0.2]), None, 0.9, 0.20, band) == combined.SRC
    assert combined.choose_mode(np.array([0.5, 0.2]), t, 0.9, 0.20, None) == combined.SRC


def test_largest_safe_error():
    e = np.array([0.0, 1.0, 2.0, 3.0, 3.5, 4.0, 5.0])
    assert combined.largest_safe_error(e, [1, 1, 1, 0.97, 0.95, 0.9, 0.99]) == 3.5
    assert combined.largest_safe_error(e, [1] * 7) == 5.0
    assert np.isnan(combined.largest_safe_error(e, [0.9] + [1] * 6))
    with pytest.raises(ValueError, match="ascending"):
        combined.largest_safe_error(e[::-1], [1] * 7)


def test_diagonal_camera_error_matches_the_single_rotation():
    axis = combined.error_axes(8)[1]  # 45°
    composed, single = FakeCell(), FakeCell()
    combined.rotate_table_camera(composed, axis, 5.0)
    single.cam_R = single.cam_R @ Rotation.from_rotvec(np.radians(5.0) * axis).as_matrix()
    angle = Rotation.from_matrix(composed.cam_R.T @ single.cam_R).magnitude()
    assert np.degrees(angle) < 1e-9
    with pytest.raises(ValueError, match="unit"):
        combined.rotate_table_camera(composed, np.array([0.0, 0.0, 2.0]), 1.0)


def test_success_interval_is_wilsons():
    lo, hi = combined.success_interval(95, 100)
    # Wilson's closed form for p̂ = 0.95, n = 100, z = 1.96
    z, n, p = 1.959963984540054, 100, 0.95
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    assert (lo, hi) == pytest.approx((centre - half, centre + half))
    assert combined.success_interval(100, 100)[1] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="trials"):
        combined.success_interval(5, 3)


def test_closing_delay_is_counted(model):
    times = []
    for delay in (None, lambda cell: 0.4):
        cell = FakeCell()
        cell.reset(tool_xyz=(0.15, 0.08, 0.18), bowl_xy=(-0.12, -0.03))
        times.append(attempt(cell, model, closing_delay=delay).time)
    assert times[1] == pytest.approx(times[0] + 0.4)


def test_the_default_hand_over_is_the_one_the_committed_draws_choose():
    from course_lib.lr import handover_rule, results

    draws = handover_rule.paired_draws(results.load_probes(), results.load_combined())
    rule, _ = handover_rule.verdict(draws)
    assert handover_rule.rule_name(CombinedConfig().settle_first) == rule
    assert rule == handover_rule.AT_ONCE  # LR's rule (§IV-A)


def test_settle_first_lets_the_lrc_finish_its_move(model):
    results = {}
    for settle in (False, True):
        cell = FakeCell()
        cell.reset(tool_xyz=(0.15, 0.08, 0.18), bowl_xy=(-0.12, -0.03))
        cfg = CombinedConfig(settle_first=settle, settle_tolerance=0.005)
        results[settle] = attempt(cell, model, config=cfg, record=True)
    early, late = results[False], results[True]
    assert early.success and late.success
    handover = [f for f in late.frames if f.mode == combined.SRC][0]
    target = model.target(late.frames[late.frames.index(handover) - 1].table)
    assert late.lrc_frames > early.lrc_frames
    assert np.linalg.norm(handover.tool - target) < 0.005 + 0.01  # at the LRC's target
    assert handover.tool[2] == pytest.approx(0.10, abs=0.006)  # the LRC's height


def test_an_src_at_rest_is_stalled_not_timed_out(model):
    cell = FakeCell()
    cell.reset(tool_xyz=(0.0, 0.0, 0.10), bowl_xy=(0.02, 0.01))  # in view, σ = 0 there
    idle = lambda obs: np.zeros(3, dtype=int)  # noqa: E731
    cfg = CombinedConfig(stall_time=1.0)
    result = combined.run_attempt(cell, model, FakeSRC(lambda h: 0.0, idle), cfg)
    assert result.reason == "stalled" and result.time == pytest.approx(1.0)
    # a moving bowl keeps the state changing: no stall, the attempt runs to its time limit
    cell.reset(tool_xyz=(0.0, 0.0, 0.10), bowl_xy=(0.02, 0.01))
    path = Turntable(0.01, centre=(0.02, 0.0))
    cfg = CombinedConfig(stall_time=1.0, max_time=3.0)
    result = combined.run_attempt(cell, model, FakeSRC(lambda h: 0.0, idle), cfg, bowl_path=path)
    assert result.reason == "timeout"
