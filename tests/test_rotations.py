"""course_lib.core.rotations against SciPy's Rotation, closed forms and properties."""

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from course_lib.core import rotations as rot

N = 10_000
SCIPY = Rotation.random(N, random_state=12345)
MATS = SCIPY.as_matrix()
ATOL = 1e-12


def test_rpy_matches_scipy_extrinsic_xyz():
    rpy = SCIPY.as_euler("xyz")  # extrinsic x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll)
    np.testing.assert_allclose(rot.rpy_to_matrix(rpy), MATS, atol=ATOL)
    np.testing.assert_allclose(rot.matrix_to_rpy(MATS), rpy, atol=1e-10)


def test_rpy_is_craigs_product_of_elementary_rotations():
    r, p, y = 0.3, -0.7, 2.1
    expected = rot.rot_z(y) @ rot.rot_y(p) @ rot.rot_x(r)
    np.testing.assert_allclose(rot.rpy_to_matrix([r, p, y]), expected, atol=ATOL)
    for f, axis in [(rot.rot_x, "x"), (rot.rot_y, "y"), (rot.rot_z, "z")]:
        np.testing.assert_allclose(f(0.4), Rotation.from_euler(axis, 0.4).as_matrix(), atol=ATOL)


def test_zyz_matches_scipy_intrinsic_ZYZ():
    zyz = SCIPY.as_euler("ZYZ")  # intrinsic Z, Y, Z: R = Rz(α) Ry(β) Rz(γ)
    np.testing.assert_allclose(rot.zyz_to_matrix(zyz), MATS, atol=ATOL)
    np.testing.assert_allclose(rot.matrix_to_zyz(MATS), zyz, atol=1e-10)


def test_quaternion_matches_scipy_canonical():
    q = SCIPY.as_quat(canonical=True, scalar_first=True)
    np.testing.assert_allclose(rot.matrix_to_quaternion(MATS), q, atol=ATOL)
    np.testing.assert_allclose(rot.quaternion_to_matrix(q), MATS, atol=ATOL)
    np.testing.assert_allclose(rot.quaternion_to_matrix(-q), MATS, atol=ATOL)  # double cover
    assert np.all(rot.matrix_to_quaternion(MATS)[:, 0] >= 0)


def test_rotvec_and_axis_angle_match_scipy():
    rv = SCIPY.as_rotvec()
    np.testing.assert_allclose(rot.matrix_to_rotvec(MATS), rv, atol=1e-10)
    np.testing.assert_allclose(rot.rotvec_to_matrix(rv), MATS, atol=ATOL)
    axis, angle = rot.matrix_to_axis_angle(MATS)
    np.testing.assert_allclose(angle, SCIPY.magnitude(), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=-1), 1.0, atol=ATOL)
    assert np.all((angle >= 0) & (angle <= np.pi))
    np.testing.assert_allclose(rot.axis_angle_to_matrix(axis, angle), MATS, atol=ATOL)


def test_sixd_round_trip_and_gram_schmidt_of_perturbed_columns():
    d = rot.matrix_to_sixd(MATS)
    np.testing.assert_allclose(d[:, :3], MATS[:, :, 0])
    np.testing.assert_allclose(rot.sixd_to_matrix(d), MATS, atol=ATOL)
    # scaling the first column and adding a multiple of it to the second changes nothing
    a1, a2 = 3.0 * d[:, :3], d[:, 3:] + 0.5 * d[:, :3]
    np.testing.assert_allclose(rot.sixd_to_matrix(np.hstack([a1, a2])), MATS, atol=1e-12)


def test_geodesic_angle_matches_scipy_magnitude():
    other = Rotation.random(N, random_state=7)
    expected = (SCIPY.inv() * other).magnitude()
    np.testing.assert_allclose(rot.geodesic_angle(MATS, other.as_matrix()), expected, atol=1e-12)
    assert np.all(rot.geodesic_angle(MATS, MATS) < 1e-7)


def test_nearest_rotation_recovers_rotation_from_noise_and_fixes_reflection():
    rng = np.random.default_rng(0)
    noisy = MATS[:100] + 1e-4 * rng.normal(size=(100, 3, 3))
    P = rot.nearest_rotation(noisy)
    assert np.all(rot.geodesic_angle(P, MATS[:100]) < 1e-3)
    assert np.allclose(np.linalg.det(rot.nearest_rotation(-np.eye(3))), 1.0)


# ---------------------------------------------------------------- singular configurations


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2])
def test_rpy_gimbal_lock_sets_yaw_zero(pitch):
    R = rot.rpy_to_matrix([0.3, pitch, 0.2])
    roll, p, yaw = rot.matrix_to_rpy(R)
    assert yaw == 0.0 and p == pytest.approx(pitch)
    # only roll − yaw (pitch +90°) or roll + yaw (pitch −90°) is determined
    assert roll == pytest.approx(0.3 - np.sign(pitch) * 0.2)
    np.testing.assert_allclose(rot.rpy_to_matrix([roll, p, yaw]), R, atol=ATOL)


@pytest.mark.parametrize("offset", [1e-4, 1e-7, 1e-9, 1e-11, 1e-13])
def test_near_the_singular_sets_the_matrix_is_still_recovered(offset):
    for pitch in (np.pi / 2 - offset, -np.pi / 2 + offset):
        R = rot.rpy_to_matrix([0.3, pitch, 0.2])
        np.testing.assert_allclose(rot.rpy_to_matrix(rot.matrix_to_rpy(R)), R, atol=1e-12)
    for beta in (offset, np.pi - offset):
        R = rot.zyz_to_matrix([0.3, beta, 0.2])
        np.testing.assert_allclose(rot.zyz_to_matrix(rot.matrix_to_zyz(R)), R, atol=1e-12)


@pytest.mark.parametrize("beta", [0.0, np.pi])
def test_zyz_singular_sets_alpha_zero(beta):
    R = rot.zyz_to_matrix([0.3, beta, 0.2])
    alpha, b, gamma = rot.matrix_to_zyz(R)
    assert alpha == 0.0 and b == pytest.approx(beta)
    np.testing.assert_allclose(rot.zyz_to_matrix([alpha, b, gamma]), R, atol=ATOL)


def test_identity_edge_cases():
    eye = np.eye(3)
    np.testing.assert_allclose(rot.matrix_to_rpy(eye), 0.0)
    np.testing.assert_allclose(rot.matrix_to_zyz(eye), 0.0)
    np.testing.assert_allclose(rot.matrix_to_quaternion(eye), [1, 0, 0, 0])
    np.testing.assert_allclose(rot.matrix_to_rotvec(eye), 0.0)
    axis, angle = rot.matrix_to_axis_angle(eye)
    np.testing.assert_allclose(axis, [0, 0, 1])
    assert angle == 0.0
    np.testing.assert_allclose(rot.rotvec_to_matrix(np.zeros(3)), eye)
    np.testing.assert_allclose(rot.rotvec_to_matrix([1e-10, 0, 0]), rot.rot_x(1e-10), atol=1e-15)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]])
def test_angle_pi_is_canonical(axis):
    n = np.asarray(axis, float) / np.linalg.norm(axis)
    R = rot.axis_angle_to_matrix(n, np.pi)
    q = rot.matrix_to_quaternion(R)
    expected = Rotation.from_matrix(R).as_quat(canonical=True, scalar_first=True)
    np.testing.assert_allclose(q, expected, atol=1e-12)
    got_axis, angle = rot.matrix_to_axis_angle(R)
    assert angle == pytest.approx(np.pi)
    np.testing.assert_allclose(np.abs(got_axis @ n), 1.0, atol=1e-12)  # ±n: both are right
    np.testing.assert_allclose(rot.rotvec_to_matrix(rot.matrix_to_rotvec(R)), R, atol=ATOL)


def test_batched_shapes_are_kept():
    R = MATS[:24].reshape(2, 3, 4, 3, 3)
    assert rot.matrix_to_rpy(R).shape == (2, 3, 4, 3)
    assert rot.matrix_to_quaternion(R).shape == (2, 3, 4, 4)
    assert rot.matrix_to_sixd(R).shape == (2, 3, 4, 6)
    axis, angle = rot.matrix_to_axis_angle(R)
    assert axis.shape == (2, 3, 4, 3) and angle.shape == (2, 3, 4)
    assert rot.geodesic_angle(R, np.eye(3)).shape == (2, 3, 4)
    assert rot.rpy_to_matrix(np.zeros((0, 3))).shape == (0, 3, 3)
    np.testing.assert_allclose(rot.rpy_to_matrix(rot.matrix_to_rpy(R)), R, atol=ATOL)


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "func",
    [
        rot.matrix_to_rpy,
        rot.matrix_to_zyz,
        rot.matrix_to_quaternion,
        rot.matrix_to_rotvec,
        rot.matrix_to_axis_angle,
        rot.matrix_to_sixd,
        lambda R: rot.geodesic_angle(R, np.eye(3)),
    ],
)
def test_bad_matrices_raise_saying_why(func):
    with pytest.raises(ValueError, match="shape"):
        func(np.eye(4))
    with pytest.raises(ValueError, match="non-finite"):
        func(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="orthonormal"):
        func(2 * np.eye(3))
    with pytest.raises(ValueError, match="determinant"):
        func(np.diag([1.0, 1.0, -1.0]))


@pytest.mark.parametrize(
    "func,k",
    [
        (rot.rpy_to_matrix, 3),
        (rot.zyz_to_matrix, 3),
        (rot.rotvec_to_matrix, 3),
        (rot.quaternion_to_matrix, 4),
        (rot.sixd_to_matrix, 6),
    ],
)
def test_bad_vectors_raise_saying_why(func, k):
    with pytest.raises(ValueError, match=rf"\(\.\.\., {k}\)"):
        func(np.zeros(k + 1))
    with pytest.raises(ValueError, match="non-finite"):
        func(np.full(k, np.inf))


def test_unit_and_degenerate_inputs_raise():
    with pytest.raises(ValueError, match="unit norm"):
        rot.quaternion_to_matrix([2.0, 0, 0, 0])
    with pytest.raises(ValueError, match="unit norm"):
        rot.axis_angle_to_matrix([0.0, 0, 0], 1.0)
    with pytest.raises(ValueError, match="non-finite"):
        rot.axis_angle_to_matrix([0.0, 0, 1], np.nan)
    with pytest.raises(ValueError, match="zero"):
        rot.sixd_to_matrix([0, 0, 0, 0, 1, 0])
    with pytest.raises(ValueError, match="parallel"):
        rot.sixd_to_matrix([1, 0, 0, 2, 0, 0])
    with pytest.raises(ValueError, match="shape"):
        rot.nearest_rotation(np.zeros(3))


# ---------------------------------------------------------------- hypothesis properties

unit_quats = (
    arrays(np.float64, 4, elements=st.floats(-1, 1))
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)
angles = st.floats(-np.pi, np.pi)


@given(unit_quats)
@example(np.array([1.0, 8.13e-161, 8.13e-161, 8.13e-161]))  # an axis whose squares are subnormal
def test_every_parameterisation_round_trips_the_matrix(q):
    R = rot.quaternion_to_matrix(q)
    assert np.allclose(rot.rpy_to_matrix(rot.matrix_to_rpy(R)), R, atol=1e-9)
    assert np.allclose(rot.zyz_to_matrix(rot.matrix_to_zyz(R)), R, atol=1e-9)
    assert np.allclose(rot.quaternion_to_matrix(rot.matrix_to_quaternion(R)), R, atol=1e-12)
    assert np.allclose(rot.rotvec_to_matrix(rot.matrix_to_rotvec(R)), R, atol=1e-12)
    assert np.allclose(rot.axis_angle_to_matrix(*rot.matrix_to_axis_angle(R)), R, atol=1e-12)
    assert np.allclose(rot.sixd_to_matrix(rot.matrix_to_sixd(R)), R, atol=1e-12)
    assert np.isclose(abs(rot.matrix_to_quaternion(R) @ q), 1.0, atol=1e-9)  # q or −q


@given(angles, st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3), angles)
def test_rpy_inside_the_chart_is_recovered(roll, pitch, yaw):
    got = rot.matrix_to_rpy(rot.rpy_to_matrix([roll, pitch, yaw]))
    # angles equal modulo 2π (±π are the same angle)
    assert np.allclose(np.angle(np.exp(1j * (got - [roll, pitch, yaw]))), 0, atol=1e-9)


@given(unit_quats, unit_quats)
def test_geodesic_angle_is_a_metric(q1, q2):
    R1, R2 = rot.quaternion_to_matrix(q1), rot.quaternion_to_matrix(q2)
    d = rot.geodesic_angle(R1, R2)
    assert 0 <= d <= np.pi and np.isclose(d, rot.geodesic_angle(R2, R1), atol=1e-12)
    # invariant to a common rotation on either side; equals 2·acos|⟨q1, q2⟩|
    assert np.isclose(d, rot.geodesic_angle(R2 @ R1, R2 @ R2), atol=1e-9)
    assert np.isclose(d, 2 * np.arccos(min(1.0, abs(q1 @ q2))), atol=1e-6)
