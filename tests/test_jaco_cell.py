"""The Jaco cell (LR §III): segmentation, Cartesian kinematics, cameras, grasp outcomes."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.lr.cell import JacoCell, JacoConfig, Observation
from course_lib.vision import colour

BOWL_RGB = (242, 64, 13)  # the bowl material's colour, as rendered unlit
GREY = (120, 120, 125)

# ---------------------------------------------------------------- segmentation (synthetic images)


def _image(w=80, h=60):
    return np.full((h, w, 3), GREY, dtype=np.uint8)


@given(
    u0=st.integers(0, 70),
    v0=st.integers(0, 50),
    du=st.integers(1, 10),
    dv=st.integers(1, 10),
)
@settings(max_examples=60)
def test_centroid_of_a_rectangle_is_its_centre(u0, v0, du, dv):
    img = _image()
    img[v0 : v0 + dv, u0 : u0 + du] = BOWL_RGB
    det = colour.detect(img, colour.ColourRange(min_pixels=1))
    u1, v1 = min(u0 + du, 80), min(v0 + dv, 60)
    centre = np.array([(u0 + u1 - 1) / 2, (v0 + v1 - 1) / 2])  # mean of pixel indices
    np.testing.assert_allclose(det.pixel, centre, atol=1e-9)
    assert det.area == (u1 - u0) * (v1 - v0)
    # normalised: pixel centres at index + 0.5, image edges at ±1
    expected = np.array([2 * (centre[0] + 0.5) / 80 - 1, 2 * (centre[1] + 0.5) / 60 - 1])
    np.testing.assert_allclose(det.centre, expected, atol=1e-12)
    assert np.all(np.abs(det.centre) < 1)


def test_disc_centroid_matches_its_centre_to_subpixel():
    img = _image(160, 120)
    cv2.circle(img, (53, 71), 9, BOWL_RGB, thickness=-1)
    det = colour.detect(img)
    np.testing.assert_allclose(det.pixel, (53, 71), atol=0.05)
    np.testing.assert_allclose(det.centre, [2 * 53.5 / 160 - 1, 2 * 71.5 / 120 - 1], atol=1e-3)


def test_normalise_maps_the_image_edges_to_minus_and_plus_one():
    np.testing.assert_allclose(colour.normalise((-0.5, -0.5), 80, 60), (-1, -1))
    np.testing.assert_allclose(colour.normalise((79.5, 59.5), 80, 60), (1, 1))
    np.testing.assert_allclose(colour.normalise((39.5, 29.5), 80, 60), (0, 0))


def test_not_visible_is_none_not_a_number():
    img = _image()
    det = colour.detect(img)
    assert det.centre is None and det.pixel is None and not det.visible
    img[0:1, 0:3] = BOWL_RGB  # 3 pixels: below min_pixels = 4
    assert colour.detect(img).centre is None
    assert colour.centre_of_gravity(np.zeros((5, 5))) is None


def test_other_colours_are_ignored_and_red_wraps_around():
    img = _image()
    img[10:20, 10:20] = (30, 200, 40)  # green
    img[30:40, 50:60] = (20, 40, 230)  # blue
    assert colour.detect(img).centre is None
    for rgb in [(255, 0, 0), (255, 0, 30)]:  # hue 0 and hue ~177: both in the wrapped range
        img = _image()
        img[5:15, 5:15] = rgb
        assert colour.detect(img).visible


def test_bad_images_and_ranges_raise():
    with pytest.raises(ValueError, match="uint8"):
        colour.detect(np.zeros((60, 80, 3)))
    with pytest.raises(ValueError, match="shape"):
        colour.detect(np.zeros((60, 80), np.uint8))
    with pytest.raises(ValueError, match="hue"):
        colour.ColourRange(hue=(0, 200))
    with pytest.raises(ValueError, match="min_pixels"):
        colour.ColourRange(min_pixels=0)
    with pytest.raises(ValueError, match="width"):
        colour.normalise((1, 1), 0, 10)


# ---------------------------------------------------------------- config


@pytest.mark.parametrize(
    "field, value",
    [
        ("speed", 0.0),
        ("control_period", -0.1),
        ("hand_camera_skew", 10.0),
        ("area_floor", -0.01),
        ("start_height", 0.5),
        ("grasp_height", 0.2),
        ("bowl_positions", (0.0, 0.3)),
        ("hand_camera", (4, 4)),
        ("finger_closed", 2.0),
        ("travel_margin", -0.01),
    ],
)
def test_invalid_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field.split("_")[0]):
        JacoConfig(**{field: value})


# ---------------------------------------------------------------- the cell


@pytest.fixture(scope="module")
def cell():
    c = JacoCell()
    yield c
    c.close()


def _orientation_error_deg(cell, rel0):
    rel = cell.base_rotation.T @ cell.tool_rotation
    cos = (np.trace(rel0.T @ rel) - 1) / 2
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def test_reset_puts_tool_and_bowl_where_asked(cell):
    obs = cell.reset(tool_xyz=(0.1, -0.05, 0.12), bowl_xy=(0.15, 0.0))
    np.testing.assert_allclose(cell.tool_position, (0.1, -0.05, 0.12), atol=1e-3)
    np.testing.assert_allclose(cell.bowl_position[:2], (0.15, 0.0), atol=1e-3)
    assert cell.time == 0.0
    assert isinstance(obs, Observation) and obs.tool.shape == (3,)
    np.testing.assert_allclose(cell.tool_rotation[:, 2], (0, 0, -1), atol=1e-3)  # pointing down
    with pytest.raises(ValueError, match="outside the tool.s travel limits"):
        cell.reset(tool_xyz=(0.3, 0, 0.1))
    with pytest.raises(ValueError, match="bowl_xy"):
        cell.reset(bowl_xy=(0.2, 0.0))  # off the working area
    with pytest.raises(ValueError, match="tool_xyz"):
        cell.reset(tool_xyz=(0.0, np.nan, 0.1))


@given(st.lists(st.sampled_from([-1, 0, 1]), min_size=3, max_size=3), st.integers(4, 12))
@settings(max_examples=15)
def test_executed_motion_follows_the_command(cell, action, n):
    """n periods of one action move the tool n · speed · 0.1 s along it (LR §VI-A), ±2.5 mm."""
    cell.reset(tool_xyz=(0.0, 0.0, 0.15))
    rel0 = cell.base_rotation.T @ cell.tool_rotation
    start = cell.tool_position.copy()
    for _ in range(n):
        obs = cell.step(action)
    expected = start + np.array(action) * cell.config.speed * cell.config.control_period * n
    np.testing.assert_allclose(cell.tool_position, expected, atol=2.5e-3)
    # the hand's orientation relative to the base joint's rotation is held (LR §III)
    assert _orientation_error_deg(cell, rel0) < 0.5
    if any(action[:2]):  # velocity over the last period ≈ the commanded one
        np.testing.assert_allclose(obs.velocity, np.array(action[:2]) * 0.05, atol=0.01)


def test_theta0_turns_with_the_tool_and_the_hand_turns_with_it(cell):
    cell.reset(tool_xyz=(-0.15, 0.0, 0.1))
    th_left, rot_left = cell.theta0, cell.tool_rotation
    cell.reset(tool_xyz=(0.15, 0.0, 0.1))
    th_right, rot_right = cell.theta0, cell.tool_rotation
    assert abs(th_left - th_right) > 0.4  # ±15 cm at 45 cm: about ±18° of base rotation
    # the finger-closing axis turned about the vertical by the same angle
    turn = np.arccos(np.clip(rot_left[:, 0] @ rot_right[:, 0], -1, 1))
    assert abs(turn - abs(th_left - th_right)) < 0.01


def test_tool_is_clipped_to_its_travel_limits(cell):
    cfg = cell.config
    assert cfg.travel_margin > 0  # the area lengthened along x only
    np.testing.assert_allclose(cfg.travel_high - cfg.area_high, [cfg.travel_margin, 0, 0])
    cell.reset(tool_xyz=(0.15, 0.08, 0.24))
    for _ in range(30):  # 15 cm along each axis: past every limit
        cell.step((1, 1, 1))
    np.testing.assert_allclose(cell.tool_position, cfg.travel_high, atol=2.5e-3)
    cell.move_to((-1.0, -1.0, 0.0))
    np.testing.assert_allclose(cell.tool_position, cfg.travel_low, atol=2.5e-3)


def test_bad_actions_raise(cell):
    cell.reset()
    for bad in [(2, 0, 0), (0.5, 0, 0), (1, 0), "up", (np.nan, 0, 0)]:
        with pytest.raises(ValueError, match="action"):
            cell.step(bad)


def test_move_to_reaches_a_point_in_a_straight_line(cell):
    cell.reset(tool_xyz=(-0.15, -0.08, 0.1))
    obs = cell.move_to((0.12, 0.06, 0.18))
    np.testing.assert_allclose(obs.tool, (0.12, 0.06, 0.18), atol=2.5e-3)
    # one period re-evaluated at a time: moves at most move_speed · 0.1 s (+ tracking lag)
    cell.reset(tool_xyz=(0.0, 0.0, 0.1))
    cell.move_to((0.15, 0.0, 0.1), max_time=0.1)
    assert cell.tool_position[0] < 0.015 + 2.5e-3


def test_hand_camera_is_skewed_more_than_15_degrees(cell):
    cell.reset()
    cam = cell.model.camera("hand").id
    optical_axis = -cell.data.cam_xmat[cam].reshape(3, 3)[:, 2]
    approach = cell.tool_rotation[:, 2]
    angle = np.degrees(np.arccos(optical_axis @ approach))
    assert 15 < angle < 40
    assert abs(angle - cell.config.hand_camera_skew) < 1e-3


def test_cameras_see_the_bowl_and_lose_it_out_of_view(cell):
    obs = cell.reset(tool_xyz=(0.0, 0.0, 0.1), bowl_xy=(0.0, 0.0))
    assert obs.hand is not None and np.all(np.abs(obs.hand) < 0.9)
    assert obs.src_state().shape == (6,)
    xs = []
    for x in cell.config.bowl_positions:
        obs = cell.reset(tool_xyz=(0.0, -0.1, 0.25), bowl_xy=(x, 0.0))
        assert obs.table is not None
        xs.append(obs.table[0])
    assert len(set(np.sign(np.diff(xs)))) == 1 and min(np.abs(np.diff(xs))) > 0.1  # distinct
    obs = cell.reset(tool_xyz=(-0.175, 0.1, 0.1), bowl_xy=(0.15, 0.0))
    assert obs.hand is None
    with pytest.raises(ValueError, match="not visible"):
        obs.src_state()


def test_set_bowl_xy_moves_the_bowl_between_steps(cell):
    cell.reset(tool_xyz=(0.0, 0.0, 0.12), bowl_xy=(0.0, 0.0))
    before = cell.observe().hand
    cell.set_bowl_xy((0.03, 0.02))
    np.testing.assert_allclose(cell.bowl_position[:2], (0.03, 0.02), atol=1e-6)
    after = cell.step((0, 0, 0)).hand
    assert np.linalg.norm(after - before) > 0.1
    np.testing.assert_allclose(cell.bowl_position[:2], (0.03, 0.02), atol=2e-3)  # stays put


def test_rotating_the_table_camera_shifts_the_table_image_point(cell):
    obs = cell.reset(tool_xyz=(0.0, -0.1, 0.25))
    cell.rotate_table_camera("y", 3.0)
    turned = cell.observe().table
    cell.reset_table_camera()
    np.testing.assert_allclose(cell.observe().table, obs.table)
    assert abs(turned[0] - obs.table[0]) > 0.05
    with pytest.raises(ValueError, match="axis"):
        cell.rotate_table_camera("w", 1.0)


# ---------------------------------------------------------------- grasping


def test_a_rim_pose_succeeds_and_repeated_runs_agree(cell):
    lifts = []
    for _ in range(2):
        cell.reset(tool_xyz=(-0.065, 0.0, 0.1))
        g = cell.grasp_test()
        assert g.success and g.lift > cell.config.success_lift
        lifts.append(g.lift)
    assert lifts[0] == lifts[1]  # deterministic physics


@pytest.mark.parametrize("dx, dy", [(0.003, 0.0), (-0.003, 0.0), (0.0, 0.003), (0.0, -0.003)])
def test_small_perturbations_inside_a_zone_keep_the_outcome(cell, dx, dy):
    cell.reset(tool_xyz=(-0.065 + dx, dy, 0.1))
    assert cell.grasp_test().success


@pytest.mark.parametrize("xy", [(0.0, 0.0), (0.0, 0.065), (0.0, -0.065), (0.0, 0.1)])
def test_the_centre_and_the_rim_across_the_closing_axis_fail(cell, xy):
    cell.reset(tool_xyz=(*xy, 0.1))
    g = cell.grasp_test()
    assert not g.success and g.lift < 0.01


def test_snapshot_restore_continues_an_episode(cell):
    cell.reset(tool_xyz=(-0.02, 0.0, 0.1))
    for _ in range(5):
        cell.step((-1, 0, 0))
    snap = cell.snapshot()
    tool, t = cell.tool_position.copy(), cell.time
    first = cell.grasp_test()
    cell.restore(snap)
    np.testing.assert_allclose(cell.tool_position, tool, atol=1e-9)
    assert cell.time == t and cell.bowl_position[2] < 0.01
    assert cell.grasp_test().lift == first.lift


def test_hand_camera_skipping_the_arm_links_changes_no_pixel(cell):
    """The hand camera leaves out the links behind it for speed; drawing them changes nothing."""
    import mujoco

    renderer, everything = cell._cameras.hand.renderer, mujoco.MjvOption()
    rng = np.random.default_rng(3)
    for _ in range(6):
        cell.reset(tool_xyz=rng.uniform(cell.config.area_low, cell.config.area_high))
        fast = cell.render("hand")
        renderer.update_scene(cell.data, camera="hand", scene_option=everything)
        np.testing.assert_array_equal(fast, renderer.render())


def test_random_bowl_is_lr_s_three_positions_or_uniform():
    rng = np.random.default_rng(0)
    three = JacoConfig()
    xs = [three.random_bowl(rng)[0] for _ in range(300)]
    assert set(xs) == set(three.bowl_positions)
    assert min(xs.count(x) for x in three.bowl_positions) > 70  # equally often (LR §VI-C)
    uniform = JacoConfig(bowl_uniform=True)
    xs = np.array([uniform.random_bowl(rng)[0] for _ in range(300)])
    assert np.all(np.abs(xs) <= uniform.bowl_range) and len(np.unique(xs)) == 300
    assert np.histogram(xs, 3, (-0.15, 0.15))[0].min() > 70
    assert all(uniform.random_bowl(rng)[1] == 0.0 for _ in range(3))
