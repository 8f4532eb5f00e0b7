"""Calibrated image-based visual servoing (IBVS) on WH's 12-D sensor vector.

The textbook method that WH's "no calibration" (§III) is set against: from the cameras'
intrinsics, the hand–eye transform, the depths of the points and the range finders' geometry,
the *interaction matrix* L gives the rate of each sensor value for a twist of the gripper,
``Ṡ = L ξ`` (Chaumette & Hutchinson, "Visual servo control I", IEEE RAM 2006, eq. 11–12). The
control law ``ξ = −λ L⁺ (S − S*)`` (their eq. 5) is then a mapping S → motion like the learned
one, and runs through the same recursive scheme and step caps.

Conventions: a twist ξ = (v, ω) is the linear and angular velocity of a frame, in that frame's
own axes; cameras use OpenCV axes (x right, y down, z along the optical axis); image points are
in pixels with pixel (u, v) centred at column u, row v; ranges in mm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from course_lib.core import rotations, validate
from course_lib.wh import cell as wh

# ---------------------------------------------------------------- interaction matrices


def point_interaction(x, y, Z) -> np.ndarray:
    """2×6 interaction matrix of a normalised image point (x, y) at depth Z (C&H 2006, eq. 11).

    Rows (ẋ, ẏ) per camera twist (v_x, v_y, v_z, ω_x, ω_y, ω_z) with the point fixed in space.
    """
    x, y = validate.real(x, "x"), validate.real(y, "y")
    Z = validate.positive(Z, "Z")
    return np.array(
        [
            [-1 / Z, 0.0, x / Z, x * y, -(1 + x * x), y],
            [0.0, -1 / Z, y / Z, 1 + y * y, -x * y, -x],
        ]
    )


def skew(v) -> np.ndarray:
    """[v]×, the matrix of the cross product v × ·."""
    v = validate.array(v, "v", (3,))
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def twist_transform(R, t) -> np.ndarray:
    """6×6 map from a gripper twist to the twist of a frame rigidly attached to the gripper.

    ``R`` holds the attached frame's axes as columns in gripper coordinates and ``t`` its origin
    there: v_c = Rᵀ (v + ω × t), ω_c = Rᵀ ω (C&H 2006, eq. 14).
    """
    R = rotations.as_rotation_matrix(R, "R")
    t = validate.array(t, "t", (3,))
    V = np.zeros((6, 6))
    V[:3, :3] = R.T
    V[:3, 3:] = -R.T @ skew(t)
    V[3:, 3:] = R.T
    return V


def range_interaction(p, u, n, h) -> np.ndarray:
    """1×6 rate of a range reading (m per gripper twist) for a ray from ``p`` along unit ``u``
    (gripper frame) hitting the fixed plane {x : n·x = h} (unit normal ``n``, gripper frame).

    The range is d = (h − n·p) / (n·u); a fixed plane moves in the gripper frame with ṅ = n × ω
    and ḣ = −n·v, so ḋ = −(n·v + ω·(p × n + d u × n)) / (n·u).
    """
    p, u, n = (validate.array(a, name, (3,)) for a, name in ((p, "p"), (u, "u"), (n, "n")))
    h = validate.real(h, "h")
    nu = float(n @ u)
    if abs(nu) < 1e-9:
        raise ValueError("u: the ray runs parallel to the plane (n·u = 0)")
    d = (h - n @ p) / nu
    return -np.r_[n, np.cross(p, n) + d * np.cross(u, n)] / nu


# ---------------------------------------------------------------- the WH cell's calibration


@dataclass(frozen=True)
class PinholeCamera:
    """A calibrated hand camera: focal length and principal point (px), pose in the gripper."""

    focal_px: float
    centre: tuple[float, float]  # principal point (px)
    R: np.ndarray  # camera axes (OpenCV) as columns, in the gripper (tcp) frame
    t: np.ndarray  # camera origin in the gripper frame (m)

    def project(self, X_gripper) -> np.ndarray:
        """Pixel coordinates of points given in the gripper frame, shape (..., 2)."""
        X = (validate.array(X_gripper, "X_gripper", (..., 3)) - self.t) @ self.R
        return self.focal_px * X[..., :2] / X[..., 2:] + np.asarray(self.centre)


@dataclass(frozen=True)
class Calibration:
    """Everything calibrated IBVS needs about the WH cell, in the gripper (tcp) frame at the goal.

    ``depths[c, k]`` is blob k's depth in camera c at the goal; ``rays`` the range finders'
    origins and unit directions; the ORU face is the plane n·x = h.
    """

    cameras: tuple[PinholeCamera, PinholeCamera]
    depths: np.ndarray  # (2 cameras, 2 blobs) m
    ray_origins: np.ndarray  # (4, 3) m
    ray_directions: np.ndarray  # (4, 3)
    face_normal: np.ndarray  # (3,)
    face_distance: float  # m

    def miscalibrated(self, focal_scale: float = 1.0, hand_eye_deg: Sequence[float] = (0, 0, 0)):
        """The same calibration with every focal length scaled by ``focal_scale`` and every
        camera's hand–eye rotation off by the rotation vector ``hand_eye_deg`` (degrees, about
        the camera's own axes)."""
        scale = validate.positive(focal_scale, "focal_scale")
        off = rotations.rotvec_to_matrix(
            np.radians(validate.reals(hand_eye_deg, "hand_eye_deg", 3))
        )
        left, right = (replace(c, focal_px=c.focal_px * scale, R=c.R @ off) for c in self.cameras)
        return replace(self, cameras=(left, right))


def wh_calibration(cell: wh.WHCell) -> Calibration:
    """The exact calibration of ``cell`` at its current pose, read from the MuJoCo model: what a
    perfect camera, hand–eye and range-finder calibration would give (place the cell at the goal
    first)."""
    m, d = cell.model, cell.data
    T = cell.pose()
    R_g, p_g = T[:3, :3], T[:3, 3]

    def local(x_world: np.ndarray) -> np.ndarray:
        return R_g.T @ (x_world - p_g)

    cams, depths = [], np.zeros((2, 2))
    for c, name in enumerate(wh.CAMERAS):
        cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, name)
        R_cv = d.cam_xmat[cid].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])  # MuJoCo → OpenCV axes
        focal = 0.5 * cell.config.height / math.tan(math.radians(m.cam_fovy[cid]) / 2)
        centre = ((cell.config.width - 1) / 2, (cell.config.height - 1) / 2)
        cam = PinholeCamera(focal, centre, R_g.T @ R_cv, local(d.cam_xpos[cid]))
        cams.append(cam)
        for k, g in enumerate(cell.blob_geoms):
            depths[c, k] = ((local(d.geom_xpos[g]) - cam.t) @ cam.R)[2]
    origins = np.array([local(d.site_xpos[s]) for s in _sites(m, wh.RANGE_SITES)])
    dirs = np.array([R_g.T @ d.site_xmat[s].reshape(3, 3)[:, 2] for s in _sites(m, wh.RANGE_SITES)])
    oru = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "oru")
    axis = d.geom_xmat[oru].reshape(3, 3)[:, 0]  # the prism's axis, away from the gripper
    face_point = d.geom_xpos[oru] - m.geom_aabb[oru][3] * axis  # centre of the front face
    normal = R_g.T @ axis
    distance = float(normal @ local(face_point))
    left, right = cams
    return Calibration((left, right), depths, origins, dirs, normal, distance)


def _sites(m: mujoco.MjModel, names: Sequence[str]) -> list[int]:
    return [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in names]


def interaction_matrix(calib: Calibration, s: np.ndarray) -> np.ndarray:
    """12×6 L for WH's sensor vector at image points ``s[:8]`` with the goal's depths, per
    gripper twist (v, ω): the point rows in px (focal length × C&H's eq. 11), the range rows in
    mm."""
    s = validate.array(s, "s", (12,))
    L = np.zeros((12, 6))
    for c, cam in enumerate(calib.cameras):
        V = twist_transform(cam.R, cam.t)
        for k in range(2):
            u, v = s[4 * c + 2 * k : 4 * c + 2 * k + 2]
            x, y = (u - cam.centre[0]) / cam.focal_px, (v - cam.centre[1]) / cam.focal_px
            rows = slice(4 * c + 2 * k, 4 * c + 2 * k + 2)
            L[rows] = cam.focal_px * point_interaction(x, y, calib.depths[c, k]) @ V
    for k, (p, u) in enumerate(zip(calib.ray_origins, calib.ray_directions, strict=True)):
        L[8 + k] = 1e3 * range_interaction(p, u, calib.face_normal, calib.face_distance)
    return L


@dataclass(frozen=True)
class IBVSMapping:
    """S ↦ motion of the control law ξ = −λ L⁺ (S − S*) with L = L(S*, Z*) (C&H 2006, §III-C),
    as a WH motion (roll, pitch, yaw, x, y, z) in the gripper frame: the rotation vector λ L⁺ ...
    turned into roll-pitch-yaw. With λ = 1 it is the Gauss–Newton estimate of the motion back to
    the goal, which the WH caps then shorten."""

    L: np.ndarray  # (12, 6)
    s_goal: np.ndarray  # (12,)
    gain: float = 1.0

    @classmethod
    def from_calibration(cls, calib: Calibration, s_goal, gain: float = 1.0) -> IBVSMapping:
        s_goal = validate.array(s_goal, "s_goal", (12,))
        return cls(interaction_matrix(calib, s_goal), s_goal, validate.positive(gain, "gain"))

    def __call__(self, s) -> np.ndarray:
        e = validate.array(s, "s", (12,)) - self.s_goal
        xi = -self.gain * np.linalg.lstsq(self.L, e, rcond=None)[0]
        return np.r_[rotations.matrix_to_rpy(rotations.rotvec_to_matrix(xi[3:])), xi[:3]]
