"""Rotation parameterisations and their conversions to and from rotation matrices (WH §II-A).

Every function is numpy, float64 and batched over leading dimensions: a matrix argument has shape
``(..., 3, 3)``, a parameter vector ``(..., k)``. Angles are in radians.

Conventions (Craig, *Introduction to Robotics*, §2.8):

- roll-pitch-yaw = X-Y-Z fixed angles, order ``(roll, pitch, yaw)``:
  ``R = Rz(yaw) · Ry(pitch) · Rx(roll)``; pitch in [−π/2, π/2].
- Z-Y-Z Euler angles ``(α, β, γ)``: ``R = Rz(α) · Ry(β) · Rz(γ)``; β in [0, π].
- equivalent angle-axis: unit axis and angle in [0, π]; the rotation vector is their product.
- unit quaternion ``(w, x, y, z)`` with ``w ≥ 0``.
- 6-D representation (Zhou et al., CVPR 2019): the first two columns of R, ``(r11, r21, r31,
  r12, r22, r32)``; back to R by Gram–Schmidt.

Singular configurations, where a parameterisation is not unique and the inverse map from R is
discontinuous (this is what Chapter 01 measures):

- roll-pitch-yaw at pitch = ±90° (gimbal lock): only roll ∓ yaw is determined; we return
  yaw = 0 and put the whole rotation into roll (SciPy's choice too).
- Z-Y-Z at β = 0 (the identity and every rotation about z) and β = π: only α ± γ is
  determined; we return α = 0 (Craig's choice).
- angle-axis at angle 0 (the identity): the axis is undefined; we return the axis (0, 0, 1).
- angle π: axis n and −n give the same rotation, and so do quaternions q and −q. The quaternion
  is made unique by ``w ≥ 0`` and, when ``w == 0`` exactly, by making the first non-zero of
  (x, y, z) positive (SciPy's canonical form); axis and rotation vector inherit that choice.

Invalid input raises ``ValueError`` naming the argument and the problem (checks from
:mod:`course_lib.core.validate`): a wrong shape, non-numeric or non-finite values, an angle beyond
±``MAX_ANGLE``, a matrix that is not orthonormal, a reflection (det −1), a non-unit axis or
quaternion, a degenerate 6-D vector, a matrix whose nearest rotation is not unique.
"""

from __future__ import annotations

import numpy as np

from course_lib.core import validate

ORTHONORMAL_TOL = 1e-6  # max |RᵀR − I| accepted as a rotation matrix
UNIT_TOL = 1e-6  # max |‖v‖ − 1| accepted for unit axes and quaternions
_SMALL = 1e-8  # below this the series expansions are exact to double precision
_LOCK = 1e-12  # cos pitch (rpy) or sin β (Z-Y-Z) below this counts as the singular set
# largest |angle| (rad) accepted: beyond it float64 angles are spaced more than 1e-10 rad apart,
# and a rotation vector's squared norm soon overflows (a 1e200 rad vector gave an all-NaN R)
MAX_ANGLE = 1e6
MAX_SIXD = 1e150  # largest |entry| of a 6-D vector: its square must not overflow float64
_RANK_TOL = 1e-12  # relative singular-value gap below which a nearest rotation is not unique


# ---------------------------------------------------------------- validation


def _vectors(x, k: int, name: str) -> np.ndarray:
    return validate.array(x, name, (..., k))


def _angles(a: np.ndarray, name: str) -> np.ndarray:
    if a.size and np.abs(a).max() > MAX_ANGLE:
        raise ValueError(
            f"{name} must be at most {MAX_ANGLE:g} rad in magnitude, got {np.abs(a).max():.3g}"
        )
    return a


def _scalars(x, name: str) -> np.ndarray:
    return _angles(validate.array(x, name), name)


def as_rotation_matrix(R, name: str = "R") -> np.ndarray:
    """``R`` as a float64 array of rotation matrices, or ``ValueError`` saying what is wrong."""
    a = validate.array(R, name, (..., 3, 3))
    if a.size:
        err = np.abs(np.swapaxes(a, -1, -2) @ a - np.eye(3)).max()
        if err > ORTHONORMAL_TOL:
            raise ValueError(f"{name} is not orthonormal (max |RᵀR − I| = {err:.3g})")
        if np.linalg.det(a).min() < 0:
            raise ValueError(f"{name} has determinant −1: a reflection, not a rotation")
    return a


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1)
    if v.size and np.abs(norm - 1.0).max() > UNIT_TOL:
        worst = norm.flat[np.argmax(np.abs(norm - 1.0))]
        raise ValueError(f"{name} must have unit norm (found a norm of {worst:.6g})")
    return v / norm[..., None]


# ---------------------------------------------------------------- elementary rotations


def _about(axis: int, angle) -> np.ndarray:
    t = _scalars(angle, "angle")
    c, s = np.cos(t), np.sin(t)
    i, j = [k for k in range(3) if k != axis]
    R = np.zeros(t.shape + (3, 3))
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., j, j] = c, c
    sign = -1.0 if axis == 1 else 1.0  # about y the sine signs flip (right-handed, z × x = y)
    R[..., i, j], R[..., j, i] = -sign * s, sign * s
    return R


def rot_x(angle) -> np.ndarray:
    """Rotation by ``angle`` about the x axis."""
    return _about(0, angle)


def rot_y(angle) -> np.ndarray:
    """Rotation by ``angle`` about the y axis."""
    return _about(1, angle)


def rot_z(angle) -> np.ndarray:
    """Rotation by ``angle`` about the z axis."""
    return _about(2, angle)


# ---------------------------------------------------------------- roll-pitch-yaw (X-Y-Z fixed)


def rpy_to_matrix(rpy) -> np.ndarray:
    """``(roll, pitch, yaw)`` → ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (Craig §2.8)."""
    a = _angles(_vectors(rpy, 3, "rpy"), "rpy")
    return rot_z(a[..., 2]) @ rot_y(a[..., 1]) @ rot_x(a[..., 0])


def matrix_to_rpy(R) -> np.ndarray:
    """R → ``(roll, pitch, yaw)``, pitch in [−π/2, π/2]; at pitch ±90° yaw = 0 (Craig §2.8).

    yaw = atan2(r21, r11) from the first column; pitch and roll are then read from
    Rz(yaw)ᵀ·R = Ry(pitch)·Rx(roll), which stays accurate close to gimbal lock. At the lock
    (cos pitch < 1e-12) only roll − yaw (pitch +90°) or roll + yaw (−90°) is determined."""
    R = as_rotation_matrix(R)
    cp = np.hypot(R[..., 0, 0], R[..., 1, 0])
    yaw = np.where(cp < _LOCK, 0.0, np.arctan2(R[..., 1, 0], R[..., 0, 0]))
    P = np.swapaxes(rot_z(yaw), -1, -2) @ R  # = Ry(pitch) Rx(roll)
    pitch = np.arctan2(-P[..., 2, 0], P[..., 0, 0])
    roll = np.arctan2(-P[..., 1, 2], P[..., 1, 1])
    return np.stack([roll, pitch, yaw], axis=-1)


# ---------------------------------------------------------------- Z-Y-Z Euler angles


def zyz_to_matrix(zyz) -> np.ndarray:
    """``(α, β, γ)`` → ``R = Rz(α) Ry(β) Rz(γ)`` (Craig §2.8)."""
    a = _angles(_vectors(zyz, 3, "zyz"), "zyz")
    return rot_z(a[..., 0]) @ rot_y(a[..., 1]) @ rot_z(a[..., 2])


def matrix_to_zyz(R) -> np.ndarray:
    """R → ``(α, β, γ)``, β in [0, π]; at β = 0 or π, α = 0 (Craig §2.8).

    α = atan2(r23, r13) from the last column; β and γ are then read from
    Rz(α)ᵀ·R = Ry(β)·Rz(γ). At β = 0 only α + γ is determined, at β = π only γ − α."""
    R = as_rotation_matrix(R)
    sb = np.hypot(R[..., 0, 2], R[..., 1, 2])
    alpha = np.where(sb < _LOCK, 0.0, np.arctan2(R[..., 1, 2], R[..., 0, 2]))
    P = np.swapaxes(rot_z(alpha), -1, -2) @ R  # = Ry(β) Rz(γ)
    beta = np.arctan2(P[..., 0, 2], P[..., 2, 2])
    gamma = np.arctan2(P[..., 1, 0], P[..., 1, 1])
    return np.stack([alpha, beta, gamma], axis=-1)


# ---------------------------------------------------------------- unit quaternion


def _canonical(q: np.ndarray) -> np.ndarray:
    """Choose between q and −q: w > 0, or when w == 0 the first non-zero of (x, y, z) > 0."""
    lead = q[..., 0]
    for k in (1, 2, 3):
        lead = np.where(lead == 0, q[..., k], lead)
    return np.where((lead < 0)[..., None], -q, q)


def quaternion_to_matrix(q) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` → R (Craig §2.8)."""
    w, x, y, z = np.moveaxis(_unit(_vectors(q, 4, "q"), "q"), -1, 0)
    R = np.empty(w.shape + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quaternion(R) -> np.ndarray:
    """R → unit quaternion ``(w, x, y, z)``, w ≥ 0 (Shepperd's method: the largest of
    w², x², y², z² is taken from the diagonal, the others from off-diagonal sums)."""
    R = as_rotation_matrix(R)
    r = R.reshape(R.shape[:-2] + (9,))
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = np.moveaxis(r, -1, 0)
    # 4·(w², x², y², z²) from the diagonal; each row below is 4·q_k·(w, x, y, z).
    d = np.stack(
        [1 + r00 + r11 + r22, 1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22], -1
    )
    rows = np.stack(
        [
            np.stack([d[..., 0], r21 - r12, r02 - r20, r10 - r01], -1),
            np.stack([r21 - r12, d[..., 1], r01 + r10, r02 + r20], -1),
            np.stack([r02 - r20, r01 + r10, d[..., 2], r12 + r21], -1),
            np.stack([r10 - r01, r02 + r20, r12 + r21, d[..., 3]], -1),
        ],
        -2,
    )
    k = np.argmax(d, axis=-1)
    q = np.take_along_axis(rows, k[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return _canonical(q)


# ---------------------------------------------------------------- rotation vector, angle-axis


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = np.moveaxis(v, -1, 0)
    o = np.zeros_like(x)
    return np.stack(
        [np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2
    )


def rotvec_to_matrix(rotvec) -> np.ndarray:
    """Rotation vector θ·n → ``R = I + (sin θ/θ) [r]× + ((1 − cos θ)/θ²) [r]×²`` (Rodrigues)."""
    r = _angles(_vectors(rotvec, 3, "rotvec"), "rotvec")
    t = _angles(np.linalg.norm(r, axis=-1), "the norm of rotvec")
    small = t < _SMALL
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1 - t**2 / 6, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t**2 / 24, (1 - np.cos(ts)) / ts**2)
    K = _skew(r)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def matrix_to_rotvec(R) -> np.ndarray:
    """R → rotation vector θ·n with θ in [0, π] (from the quaternion: θ = 2 atan2(‖v‖, w))."""
    q = matrix_to_quaternion(R)
    w, v = q[..., 0], q[..., 1:]
    n = np.linalg.norm(v, axis=-1)
    small = n < _SMALL
    scale = np.where(
        small, 2 / np.where(small, w, 1.0), 2 * np.arctan2(n, w) / np.where(small, 1, n)
    )
    return scale[..., None] * v


def axis_angle_to_matrix(axis, angle) -> np.ndarray:
    """Unit ``axis`` (..., 3) and ``angle`` (...) → R (Rodrigues)."""
    n = _unit(_vectors(axis, 3, "axis"), "axis")
    t = _scalars(angle, "angle")
    validate.broadcast("axis's batch", n.shape[:-1], "angle", t.shape)
    return rotvec_to_matrix(n * t[..., None])


def matrix_to_axis_angle(R) -> tuple[np.ndarray, np.ndarray]:
    """R → (unit axis, angle in [0, π]); at the identity the axis is (0, 0, 1)."""
    q = matrix_to_quaternion(R)
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1)
    angle = 2 * np.arctan2(n, q[..., 0])
    # Scaled by its largest entry first: the squares of a tiny v (angle ~1e-160) are subnormal.
    m = np.abs(v).max(axis=-1, keepdims=True)
    u = v / np.where(m > 0, m, 1.0)
    un = np.linalg.norm(u, axis=-1, keepdims=True)
    axis = np.where(m > 0, u / np.where(un > 0, un, 1.0), [0.0, 0.0, 1.0])
    return axis, angle


# ---------------------------------------------------------------- 6-D representation


def matrix_to_sixd(R) -> np.ndarray:
    """R → its first two columns ``(r11, r21, r31, r12, r22, r32)`` (Zhou et al. 2019)."""
    R = as_rotation_matrix(R)
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def sixd_to_matrix(d) -> np.ndarray:
    """Any two non-parallel 3-vectors ``(a1, a2)`` → R by Gram–Schmidt (Zhou et al. 2019):
    ``b1 = a1/‖a1‖``, ``b2 = normalise(a2 − (b1·a2) b1)``, ``b3 = b1 × b2``."""
    d = _vectors(d, 6, "sixd")
    if d.size and np.abs(d).max() > MAX_SIXD:
        raise ValueError(
            f"sixd entries must be at most {MAX_SIXD:g} in magnitude (squares overflow)"
        )
    a1, a2 = d[..., :3], d[..., 3:]
    n1 = np.linalg.norm(a1, axis=-1, keepdims=True)
    if d.size and n1.min() < _SMALL:
        raise ValueError("sixd: the first column is (near) zero, Gram–Schmidt is undefined")
    b1 = a1 / n1
    u2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    n2 = np.linalg.norm(u2, axis=-1, keepdims=True)
    if d.size and n2.min() < _SMALL:
        raise ValueError("sixd: the two columns are (near) parallel, Gram–Schmidt is undefined")
    b2 = u2 / n2
    return np.stack([b1, b2, np.cross(b1, b2)], axis=-1)


# ---------------------------------------------------------------- matrices near SO(3), distance


def nearest_rotation(M) -> np.ndarray:
    """The rotation closest to a 3×3 matrix in the Frobenius norm (SVD, det fixed to +1).

    ValueError for M of rank ≤ 1 (the zero matrix, say), which is equally far from a whole
    family of rotations: no single answer would be right."""
    M = validate.array(M, "M", (..., 3, 3))
    U, s, Vt = np.linalg.svd(M)
    if M.size and np.any(s[..., 1] <= _RANK_TOL * s[..., 0]):
        raise ValueError("M has rank ≤ 1: its nearest rotation is not unique")
    D = np.ones(M.shape[:-1])
    D[..., 2] = np.sign(np.linalg.det(U @ Vt))
    return (U * D[..., None, :]) @ Vt


def geodesic_angle(R1, R2) -> np.ndarray:
    """Angle in [0, π] of the rotation R1ᵀR2: the geodesic distance on SO(3)."""
    R1, R2 = as_rotation_matrix(R1, "R1"), as_rotation_matrix(R2, "R2")
    validate.broadcast("R1", R1.shape, "R2", R2.shape)
    M = np.swapaxes(R1, -1, -2) @ R2
    s = 0.5 * np.linalg.norm(
        np.stack(
            [M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]],
            -1,
        ),
        axis=-1,
    )
    c = 0.5 * (np.trace(M, axis1=-2, axis2=-1) - 1)
    return np.arctan2(s, c)
