"""A 1-D reach task with the short-range controller's structure (LR §VI-A), for NFQ at toy size.

The state is an object's position x in a "camera" [−1, 1]; the three actions move it by −δ, 0 or
+δ (plus a little noise). An off-centre goal zone |x − g| ≤ w ends the episode at cost 0 (like
the success predictor's zone, LR Fig. 3); leaving the view (|x| > 1) is a failure; every other
step costs 0.01 (LR §VI-A's cost). Small enough that NFQ learns it in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from course_lib.core import validate


@dataclass(frozen=True)
class Reach1DConfig:
    goal: float = 0.4  # centre g of the goal zone (off-centre, like LR Fig. 3's zones)
    width: float = 0.08  # half-width w of the goal zone
    step: float = 0.1  # δ, displacement per action
    noise: float = 0.01  # standard deviation of the displacement noise
    cost: float = 0.01  # LR §VI-A: cost of a step that does not end in the goal
    max_steps: int = 60  # truncation

    def __post_init__(self) -> None:
        for name in ("goal", "width", "step", "noise", "cost"):
            validate.real(getattr(self, name), name)
        if not -1.0 < self.goal - self.width < self.goal + self.width < 1.0:
            raise ValueError(f"goal ± width must lie in (−1, 1), got {self.goal} ± {self.width}")
        for name in ("width", "step", "cost"):
            validate.positive(getattr(self, name), name)
        validate.real(self.noise, "noise", low=0.0)
        validate.count(self.max_steps, "max_steps", low=1)


class Reach1DEnv(gym.Env):
    """Actions 0, 1, 2 move by −δ, 0, +δ; info['outcome'] is 'goal', 'failure' or absent."""

    metadata = {"render_modes": []}

    def __init__(self, config: Reach1DConfig = Reach1DConfig()):
        self.config = config
        self.observation_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float64)
        self.action_space = gym.spaces.Discrete(3)
        self._x: float | None = None
        self._steps = 0

    def in_goal(self, x: float) -> bool:
        return abs(x - self.config.goal) <= self.config.width

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        x = self.config.goal
        while self.in_goal(x):
            x = float(self.np_random.uniform(-0.95, 0.95))
        self._x, self._steps = x, 0
        return np.array([x]), {}

    def step(self, action):
        if self._x is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0, 1 or 2, got {action!r}")
        c = self.config
        self._x += (int(action) - 1) * c.step + c.noise * float(self.np_random.normal())
        self._steps += 1
        truncated = self._steps >= c.max_steps
        if abs(self._x) > 1.0:
            x, self._x = np.clip(self._x, -1.0, 1.0), None
            return np.array([x]), -c.cost, True, False, {"outcome": "failure"}
        if self.in_goal(self._x):
            return np.array([self._x]), 0.0, True, False, {"outcome": "goal"}
        return np.array([self._x]), -c.cost, False, truncated, {}
