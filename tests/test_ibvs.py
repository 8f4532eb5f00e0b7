"""Calibrated IBVS: closed forms, finite differences of the projection, and the WH cell."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from course_lib.core import rotations
from course_lib.wh import cell as wh
from course_lib.wh import experiment as E
from course_lib.wh import ibvs, protocol, servo_runs


@pytest.fixture(scope="module")
def cell():
    c = wh.WHCell(seed=3)
    c.place(c.reference)
    yield c
    c.close()


def _moved(T: np.ndarray, xi: np.ndarray, dt: float) -> np.ndarray:
    """The frame T after moving with the twist ξ = (v, ω) (its own axes) for ``dt``."""
    D = np.eye(4)
    D[:3, :3] = rotations.rotvec_to_matrix(xi[3:] * dt)
    D[:3, 3] = xi[:3] * dt
    return T @ D


def _project(T_cam: np.ndarray, P: np.ndarray) -> np.ndarray:
    X = T_cam[:3, :3].T @ (P - T_cam[:3, 3])
    return X[:2] / X[2]


def _fd(f, xi: np.ndarray, h: float = 1e-6) -> np.ndarray:
    return (f(h) - f(-h)) / (2 * h)


# ---------------------------------------------------------------- closed forms


def test_translation_along_the_optical_axis_scales_the_point_from_the_centre():
    """v_z alone: ẋ = x v_z / Z, ẏ = y v_z / Z (the image expands about the principal point)."""
    x, y, Z, vz = 0.3, -0.2, 0.5, 0.04
    rate = ibvs.point_interaction(x, y, Z) @ np.r_[0, 0, vz, 0, 0, 0]
    assert np.allclose(rate, [x * vz / Z, y * vz / Z], rtol=0, atol=1e-15)


def test_a_point_on_the_optical_axis():
    """At x = y = 0: lateral motion moves it by −v/Z, rotations by ±ω, v_z and ω_z not at all."""
    Z = 0.25
    expected = np.array([[-1 / Z, 0, 0, 0, -1, 0], [0, -1 / Z, 0, 1, 0, 0]])
    assert np.array_equal(ibvs.point_interaction(0.0, 0.0, Z), expected)


@settings(max_examples=40, deadline=None)
@given(
    st.tuples(*[st.floats(-0.3, 0.3)] * 2, st.floats(0.2, 2.0)),
    st.tuples(*[st.floats(-1, 1)] * 6),
)
def test_point_interaction_is_the_derivative_of_the_projection(point, twist):
    """L ξ equals the finite-difference rate of the pinhole projection of a fixed point."""
    x, y, Z = point
    P = np.array([x * Z, y * Z, Z])
    xi = np.array(twist)
    rate = _fd(lambda dt: _project(_moved(np.eye(4), xi, dt), P), xi)
    assert np.allclose(ibvs.point_interaction(x, y, Z) @ xi, rate, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.tuples(*[st.floats(-1, 1)] * 6), st.tuples(*[st.floats(-0.1, 0.1)] * 3))
@example((0.0, 1.0, -1.0, 0.0, -1.0, -1.0), (0.0, 0.0, 0.0))  # a large ω × v
def test_twist_transform_gives_the_attached_frame_twist(twist, offset):
    """V ξ equals the finite-difference twist of a camera rigidly attached to the gripper."""
    xi = np.array(twist)
    R = rotations.rpy_to_matrix([0.3, -0.5, 1.1])
    T_c = np.eye(4)
    T_c[:3, :3], T_c[:3, 3] = R, offset

    def camera_pose(dt: float) -> np.ndarray:
        return _moved(np.eye(4), xi, dt) @ T_c

    h = 1e-7  # the difference errs by h |ω × v| (≤ 3e-7 here); rounding adds ~1e-9
    d = wh.invert(camera_pose(-h)) @ camera_pose(h)  # the camera's motion in its own axes
    rate = np.r_[d[:3, 3], rotations.matrix_to_rotvec(d[:3, :3])] / (2 * h)
    assert np.allclose(ibvs.twist_transform(R, offset) @ xi, rate, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(
    st.tuples(*[st.floats(-1, 1)] * 6),
    st.tuples(*[st.floats(-0.02, 0.02)] * 3),
    st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)),
)
def test_range_interaction_is_the_derivative_of_the_ray_plane_distance(twist, origin, tilt):
    xi, p = np.array(twist), np.array(origin)
    u = np.array([0.0, 0.0, 1.0])
    n = rotations.rpy_to_matrix([tilt[0], tilt[1], 0.0])[:, 2]  # a tilted plane in front
    h = 0.05

    def distance(dt: float) -> float:
        T = _moved(np.eye(4), xi, dt)  # the ray moves with the gripper; the plane stays
        p_w, u_w = T[:3, :3] @ p + T[:3, 3], T[:3, :3] @ u
        return (h - n @ p_w) / (n @ u_w)

    assert np.allclose(ibvs.range_interaction(p, u, n, h) @ xi, _fd(distance, xi), atol=1e-6)


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="Z"):
        ibvs.point_interaction(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="u: the ray runs parallel"):
        ibvs.range_interaction(np.zeros(3), [1.0, 0, 0], [0, 0, 1.0], 0.1)
    with pytest.raises(ValueError, match="t"):
        ibvs.twist_transform(np.eye(3), [0.0, 1.0])
    with pytest.raises(ValueError, match="s_goal"):
        ibvs.IBVSMapping.from_calibration(None, np.zeros(11))


def test_miscalibration_refuses_bad_input(cell):
    calib = ibvs.wh_calibration(cell)
    with pytest.raises(ValueError, match="focal_scale"):
        calib.miscalibrated(focal_scale=-1.0)
    with pytest.raises(ValueError, match="hand_eye_deg"):
        calib.miscalibrated(hand_eye_deg=(1.0, 2.0))


# ---------------------------------------------------------------- the WH cell


def _cell_jacobian(cell: wh.WHCell) -> np.ndarray:
    """d S / d ξ at the reference by central differences of the rendered, noise-free readings."""
    J = np.zeros((12, 6))
    h = np.r_[[0.5e-3] * 3, [math.radians(0.5)] * 3]
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = h[i]
        readings = []
        for sign in (1.0, -1.0):
            cell.place(_moved(cell.reference, xi, sign))
            readings.append(cell.read(noise=False).vector)
        J[:, i] = (readings[0] - readings[1]) / (2 * h[i])
    cell.place(cell.reference)
    return J


def test_interaction_matrix_matches_the_cells_rendered_jacobian(cell):
    """Calibrated L against the finite-difference Jacobian of the rendered cell. Image rows:
    measured 4.9 % relative (Frobenius) error, from the blobs' centroids not being their centres'
    projections in the toed-in views; without the hand–eye transform (each camera taken as if at
    the gripper frame) 28 %, so the check tells the two apart. The range rows are exact."""
    calib = ibvs.wh_calibration(cell)
    s = cell.read(noise=False).vector
    J = _cell_jacobian(cell)
    L = ibvs.interaction_matrix(calib, s)
    image = wh.IMAGE
    assert np.linalg.norm(L[image] - J[image]) / np.linalg.norm(J[image]) < 0.1
    assert np.allclose(L[8:], J[8:], atol=1e-3)  # the range rows are exact: a plane
    no_hand_eye = ibvs.Calibration(
        tuple(
            ibvs.PinholeCamera(c.focal_px, c.centre, np.eye(3), np.zeros(3)) for c in calib.cameras
        ),
        calib.depths,
        calib.ray_origins,
        calib.ray_directions,
        calib.face_normal,
        calib.face_distance,
    )
    wrong = ibvs.interaction_matrix(no_hand_eye, s)
    assert np.linalg.norm(wrong[image] - J[image]) / np.linalg.norm(J[image]) > 0.2


def test_calibration_projects_the_blobs_where_the_detector_finds_them(cell):
    calib = ibvs.wh_calibration(cell)
    points = cell.read(noise=False).points  # (camera, blob, xy)
    T = cell.pose()
    for c, cam in enumerate(calib.cameras):
        for k, g in enumerate(cell.blob_geoms):
            X = T[:3, :3].T @ (cell.data.geom_xpos[g] - T[:3, 3])
            assert np.allclose(cam.project(X), points[c, k], atol=0.6)  # px
    assert math.isclose(calib.face_distance * 1e3, cell.config.standoff_mm, abs_tol=1e-6)


def test_the_control_law_inverts_a_linear_world():
    """With S = S* + L ξ exactly, the mapping returns the motion back: −ξ (λ = 1), zero at S*."""
    rng = np.random.default_rng(0)
    L = rng.normal(size=(12, 6))
    s_goal = rng.normal(size=12)
    f = ibvs.IBVSMapping(L, s_goal)
    xi = np.r_[1e-3, -2e-3, 0.5e-3, 1e-9, -2e-9, 3e-9]  # tiny rotation: rpy ≈ rotation vector
    back = f(s_goal + L @ xi)
    assert np.allclose(back, -np.r_[xi[3:], xi[:3]], atol=1e-15)
    assert np.allclose(f(s_goal), 0.0, atol=1e-15)
    assert np.allclose(ibvs.IBVSMapping(L, s_goal, gain=0.5)(s_goal + L @ xi)[3:], -xi[:3] / 2)


def test_miscalibration_changes_the_focal_length_and_hand_eye_rotation(cell):
    calib = ibvs.wh_calibration(cell)
    off = calib.miscalibrated(focal_scale=1.1, hand_eye_deg=(0.0, 3.0, 0.0))
    for a, b in zip(calib.cameras, off.cameras, strict=True):
        assert math.isclose(b.focal_px, 1.1 * a.focal_px)
        assert math.isclose(math.degrees(rotations.geodesic_angle(a.R, b.R)), 3.0, rel_tol=1e-9)
        assert np.array_equal(a.t, b.t)


def test_calibrated_ibvs_servos_the_cell_to_the_reference(cell):
    """From a start 10 mm and 5° off, with the sensor noise on: converged, the pose within 1 mm
    and 1° (measured at noise seed 3: 0.35 mm, 0.51°, the noise floor: roll is seen only by the
    range finders' 10 mm lever)."""
    config = protocol.WHConfig(report_step=30, max_steps=150)
    cell.place(cell.reference)
    s_ref = E.goal_pattern(cell, 5)
    f = ibvs.IBVSMapping.from_calibration(ibvs.wh_calibration(cell), s_ref)
    start = protocol.motion_si([3.0, -2.0, 3.0, 6.0, -8.0, 3.0])
    run = servo_runs.servo_run(cell, f, start, s_ref, cell.reference, config)
    assert run.converged, run.reason
    dist, angle = run.pose_error()
    assert dist < 1.0 and angle < 1.0, (dist, angle)
    assert run.image_error()[-1] < 0.1 * run.image_error()[0]
