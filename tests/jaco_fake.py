"""A geometric stand-in for the Jaco cell (no physics, no rendering) for fast controller tests.

It has the public API the LRC and the combined system use (reset, step, move_to, observe,
set_bowl_xy, rotate_table_camera, grasp_test, tool_position, bowl_position, time, config) and
closed-form cameras:

- table camera: a pinhole at ``TABLE_EYE`` looking at the area's centre (so depth along its
  viewing direction is compressed, as in LR §IV-A), normalised to [−1, 1];
- hand camera: the bowl's offset from the tool, rotated by the base angle θ0, shifted by a skew
  and scaled by the height, so the view is off-centre as in LR §III;
- grasp: succeeds iff the hand point lies in a square zone around ``ZONE`` (the "rim").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

TABLE_EYE = np.array([0.0, -0.8, 0.6])
ZONE = np.array([0.3, 0.0])
ZONE_HALF = 0.12


@dataclass(frozen=True)
class FakeConfig:
    control_period: float = 0.1
    speed: float = 0.05  # m/s per action component
    move_speed: float = 0.10  # m/s of move_to
    area_size: tuple = (0.35, 0.20, 0.20)


@dataclass
class FakeObservation:
    hand: np.ndarray | None
    table: np.ndarray | None
    theta0: float
    tool: np.ndarray
    velocity: np.ndarray


@dataclass
class FakeOutcome:
    success: bool
    lift: float


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera-to-world rotation (columns x right, y up, z backwards), MuJoCo's convention."""
    back = (eye - target) / np.linalg.norm(eye - target)
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    return np.column_stack([right, up, back])


class FakeCell:
    def __init__(self, config: FakeConfig = FakeConfig()):
        self.config = config
        self.cam_R = look_at(TABLE_EYE, np.zeros(3))
        self.focal = 2.2  # normalised focal length: the area fills most of the image
        self.table_blind = False
        self.hand_blind = False
        self.reset()

    # --- state
    def reset(self, tool_xyz=None, bowl_xy=None, rng=None) -> FakeObservation:
        self.tool = np.array([0.0, 0.0, 0.10] if tool_xyz is None else tool_xyz, float)
        self.bowl = np.array([0.0, 0.0] if bowl_xy is None else bowl_xy, float)
        self.velocity = np.zeros(2)
        self.time = 0.0
        self.grasps = 0
        return self.observe()

    @property
    def tool_position(self) -> np.ndarray:
        return self.tool.copy()

    @property
    def bowl_position(self) -> np.ndarray:
        return np.append(self.bowl, 0.0)

    def set_bowl_xy(self, xy) -> None:
        self.bowl = np.asarray(xy, float).copy()

    def rotate_table_camera(self, axis: str, degrees: float) -> None:
        """Rotate the table camera about its own 'x', 'y' or 'z' axis (as the Jaco cell)."""
        vec = np.eye(3)["xyz".index(axis)]
        rot = Rotation.from_rotvec(np.deg2rad(degrees) * vec).as_matrix()
        self.cam_R = self.cam_R @ rot

    # --- motion
    def _clip(self, p: np.ndarray) -> np.ndarray:
        hx, hy, hz = (s / 2 for s in self.config.area_size)
        return np.clip(p, [-hx, -hy, 0.0], [hx, hy, 2 * hz])

    def _advance(self, new: np.ndarray, dt: float) -> FakeObservation:
        new = self._clip(new)
        self.velocity = (new[:2] - self.tool[:2]) / dt
        self.tool = new
        self.time += dt
        return self.observe()

    def step(self, action) -> FakeObservation:
        a = np.asarray(action)
        if a.shape != (3,) or not np.all(np.isin(a, (-1, 0, 1))):
            raise ValueError(f"action must be in {{-1, 0, 1}}^3, got {action!r}")
        dt = self.config.control_period
        return self._advance(self.tool + self.config.speed * dt * a, dt)

    def move_to(self, tool_xyz, max_time: float = 5.0) -> FakeObservation:
        dt = self.config.control_period
        target = self._clip(np.asarray(tool_xyz, float))
        t = 0.0
        obs = self.observe()
        while t < max_time - 1e-9:
            d = target - self.tool
            dist = np.linalg.norm(d)
            hop = self.config.move_speed * dt
            obs = self._advance(target if dist <= hop else self.tool + d / dist * hop, dt)
            t += dt
            if dist <= hop:
                break
        return obs

    # --- sensing
    @property
    def theta0(self) -> float:
        return float(np.arctan2(self.tool[1], self.tool[0] + 0.6))

    def table_point(self) -> np.ndarray | None:
        p = self.cam_R.T @ (np.append(self.bowl, 0.0) - TABLE_EYE)
        if p[2] >= 0:
            return None
        uv = self.focal * p[:2] / -p[2]
        return uv if np.all(np.abs(uv) <= 1.0) and not self.table_blind else None

    def hand_point(self) -> np.ndarray | None:
        c, s = np.cos(self.theta0), np.sin(self.theta0)
        rel = np.array([[c, s], [-s, c]]) @ (self.bowl - self.tool[:2])
        uv = (rel - np.array([0.02, 0.01])) / (0.8 * self.tool[2] + 0.02)
        return uv if np.all(np.abs(uv) <= 1.0) and not self.hand_blind else None

    def observe(self) -> FakeObservation:
        return FakeObservation(
            self.hand_point(),
            self.table_point(),
            self.theta0,
            self.tool.copy(),
            self.velocity.copy(),
        )

    def grasp_test(self) -> FakeOutcome:
        self.grasps += 1
        h = self.hand_point()
        ok = h is not None and bool(np.all(np.abs(h - ZONE) < ZONE_HALF))
        return FakeOutcome(ok, 0.10 if ok else 0.0)


def zone_predictor(hand: np.ndarray) -> float:
    """σ for the fake: 1 inside the grasp zone (shrunk a little), 0 outside."""
    return float(np.all(np.abs(np.asarray(hand) - ZONE) < 0.8 * ZONE_HALF))


def scripted_src(obs: FakeObservation) -> np.ndarray:
    """A hand-written SRC for the fake: step so that the hand point moves towards the zone."""
    c, s = np.cos(obs.theta0), np.sin(obs.theta0)
    err = np.array([[c, -s], [s, c]]) @ (obs.hand - ZONE)  # image error in the world frame
    a = np.where(np.abs(err) > 0.05, np.sign(err), 0.0)  # tool moves with the error's sign
    return np.array([a[0], a[1], 0], dtype=int)


class FakeSRC:
    """The combined system's view of an SRC for the fake: ``policy``'s actions, and σ ≥ 0.95 of
    ``predictor`` (at the hand point) as the decision to grasp."""

    def __init__(self, predictor=zone_predictor, policy=scripted_src, heights=None):
        self.predictor, self.policy, self.heights = predictor, policy, heights

    def __call__(self, obs: FakeObservation) -> np.ndarray:
        return self.policy(obs)

    def sigma(self, obs: FakeObservation) -> float | None:
        return None if obs.hand is None else float(self.predictor(obs.hand))

    def should_grasp(self, obs: FakeObservation) -> bool:
        s = self.sigma(obs)
        return s is not None and s >= 0.95


def grasp_point(cell: FakeCell) -> np.ndarray:
    """The tool position at which the hand point sits at the zone centre (the oracle's target)."""
    z = 0.10
    c, s = np.cos(cell.theta0), np.sin(cell.theta0)
    rel = ZONE * (0.8 * z + 0.02) + np.array([0.02, 0.01])
    return np.append(cell.bowl - np.array([[c, -s], [s, c]]) @ rel, z)
