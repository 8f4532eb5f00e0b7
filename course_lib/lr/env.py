"""The short-range grasping task of LR §VI as a Gymnasium environment (``course_lib/JacoGrasp-v0``).

State s = (ι_x^H, ι_y^H, θ0, τ_z, v_x, v_y) (LR §VI-A); 27 discrete actions, one per direction
a ∈ {−1, 0, 1}³, each held for 100 ms; reward = −cost. The cost is pluggable: a callable
``cost(observation) -> (cost, goal)``. :class:`PredictorCost` is LR's cost (eq. in §VI-A):
0 and the goal when a success predictor σ(ι_x^H, ι_y^H) ≥ θ, 0.01 otherwise. Its default σ ≡ 0
is a stand-in that never reaches the goal, until Chapter 05's learned predictor is plugged in.

Episodes end as *terminated* at the goal (``info["outcome"] == "goal"``) or when the bowl leaves
the hand camera's view (``"lost"``: a failure; the observation returned repeats the last state in
which the bowl was visible, the self-transition LR put in place of a failure), and as *truncated*
after ``max_steps`` (``"timeout"``).

With a cost that has ``heights`` (the τ_z range where σ's verdict counts), the tool moves only
within them: :func:`hold_height` drops the vertical component of a step that would carry τ_z
out, as the travel limits do at the box's walls. Outside those heights the cost is undefined
(σ's grasp tests were made within them), so the SRC has no business there (ours).

Action index ↔ direction: i = 9(a_x + 1) + 3(a_y + 1) + (a_z + 1), so 13 is "stay" and
:func:`action_to_direction` / :func:`direction_to_action` convert.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from course_lib.core import validate
from course_lib.lr.activation import ACTIVATION, in_activation_area
from course_lib.lr.cell import JacoCell, JacoConfig, Observation
from course_lib.lr.success import STEP_COST, THETA, SuccessPredictor, check_heights, is_goal

N_ACTIONS = 27
STAY = 13
RESET_OPTIONS = ("tool_xyz", "bowl_xy")  # the keys reset(options=...) understands


def action_to_direction(index: int) -> np.ndarray:
    """Action index 0…26 → direction (a_x, a_y, a_z) ∈ {−1, 0, 1}³."""
    if isinstance(index, bool) or not isinstance(index, int | np.integer):
        raise ValueError(f"action must be an integer in 0..26, got {index!r}")
    if not 0 <= index < N_ACTIONS:
        raise ValueError(f"action must be an integer in 0..26, got {index}")
    return np.array([index // 9, (index // 3) % 3, index % 3]) - 1


def direction_to_action(direction) -> int:
    """Direction (a_x, a_y, a_z) ∈ {−1, 0, 1}³ → action index 0…26."""
    a = JacoCell.check_action(direction).astype(int) + 1
    return int(9 * a[0] + 3 * a[1] + a[2])


def hold_height(
    direction: np.ndarray, tool_z: float, heights: tuple[float, float] | None, step: float
) -> np.ndarray:
    """``direction`` with a_z set to 0 where the step of ``step`` m would carry the tool height
    ``tool_z`` above ``heights[1] − step/2`` or below ``heights[0] + step/2``: half a step of
    margin, so that the tool's tracking lag never takes it past the range. A move back
    towards the range is always kept. ``heights`` None: unchanged."""
    d = np.array(direction, dtype=int)
    step = validate.positive(step, "step (m)")
    tool_z = validate.real(tool_z, "tool_z (m)")
    if heights is None:
        return d
    z = float(tool_z) + d[2] * step
    if (d[2] > 0 and z > heights[1] - step / 2) or (d[2] < 0 and z < heights[0] + step / 2):
        d[2] = 0
    return d


def _never(point: np.ndarray) -> float:
    return 0.0


@dataclass(frozen=True)
class PredictorCost:
    """LR §VI-A: c(s') = 0 (goal) if σ(ι_x^H, ι_y^H) ≥ θ, else 0.01.

    ``heights`` (ours, None in LR): the goal also needs the tool height τ_z within these
    bounds (m), the heights σ's grasp tests were made at (:func:`course_lib.lr.success.is_goal`,
    the one owner of this decision; :meth:`of` takes all three from a predictor).
    """

    success: Callable[[np.ndarray], float | np.ndarray] = (
        _never  # σ: hand point (ι_x^H, ι_y^H) → [0, 1]
    )
    heights: tuple[float, float] | None = None  # m: τ_z range where σ's verdict counts (ours)

    def __post_init__(self):
        validate.function(self.success, "success", "hand point (2,) -> σ in [0, 1]")
        check_heights(self.heights)

    @property
    def threshold(self) -> float:
        """θ (LR §VI-A): σ's own (``SuccessConfig.threshold``); THETA for a bare function."""
        config = getattr(self.success, "config", None)
        return float(config.threshold) if config is not None else THETA

    @property
    def step_cost(self) -> float:
        """The cost of a step outside the goal (LR §VI-A): σ's own, as :attr:`threshold`."""
        config = getattr(self.success, "config", None)
        return float(config.step_cost) if config is not None else STEP_COST

    @classmethod
    def of(cls, predictor: SuccessPredictor) -> PredictorCost:
        """The cost a trained predictor defines: its σ (with its θ and step cost) and heights."""
        return cls(predictor, predictor.heights)

    def __call__(self, obs: Observation) -> tuple[float, bool]:
        sigma = float(self.success(np.asarray(obs.hand)))
        goal = is_goal(sigma, obs.tool, self.threshold, self.heights)
        return (0.0 if goal else self.step_cost), goal


class JacoGraspEnv(gym.Env):
    """The SRC task: bring the hand where closing the fingers would lift the bowl (LR §VI)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        cost: Callable[[Observation], tuple[float, bool]] | None = None,
        config: JacoConfig | None = None,
        max_steps: int = 50,
        activation: float = ACTIVATION,
        render_mode: str | None = None,
    ):
        if cost is not None:
            validate.function(cost, "cost", "observation -> (cost, goal)")
        max_steps = validate.count(max_steps, "max_steps", low=1)
        activation = validate.real(activation, "activation", low=0.0, high=1.0, open_low=True)
        if render_mode is not None:
            validate.choice(render_mode, "render_mode", self.metadata["render_modes"])
        if config is not None and not isinstance(config, JacoConfig):
            raise validate.ArgumentTypeError(f"config must be a JacoConfig, got {config!r}")
        self.cost = cost if cost is not None else PredictorCost()
        config = config if config is not None else JacoConfig()
        self.config, self.max_steps, self.activation = config, max_steps, activation
        self.render_mode = render_mode
        self.cell = JacoCell(config, render_table=False)
        lo, hi = config.area_low, config.area_high
        v = 4 * config.speed  # generous: tracking overshoot included
        self.observation_space: spaces.Box = spaces.Box(
            low=np.array([-1, -1, -np.pi, lo[2] - 0.02, -v, -v], dtype=np.float32),
            high=np.array([1, 1, np.pi, hi[2] + 0.02, v, v], dtype=np.float32),
            dtype=np.float32,
        )
        self.action_space = spaces.Discrete(N_ACTIONS)
        self._obs: Observation | None = None
        self._steps = 0

    def _state(self, obs: Observation) -> np.ndarray:
        state = obs.src_state()
        if not np.all(np.isfinite(state)):
            raise RuntimeError(f"the simulation produced a non-finite observation: {state}")
        return np.clip(state, self.observation_space.low, self.observation_space.high).astype(
            np.float32
        )

    def _info(self, outcome: str) -> dict:
        return {
            "outcome": outcome,
            "tool": self.cell.tool_position.copy(),
            "bowl": self.cell.bowl_position.copy(),
            "steps": self._steps,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start poses as LR §VI-C: tool uniform over the 35 × 20 cm area at 10 cm, the bowl at
        one of three positions 15 cm apart; starts where the bowl lies outside the SRC's
        activation area |ι^H| ≤ 0.9 (LR §IV-A) are drawn again. ``options`` may fix
        ``tool_xyz`` and/or ``bowl_xy`` (area frame, m); other keys are refused."""
        options = validate.keys(options, "options", RESET_OPTIONS)
        super().reset(seed=None if seed is None else validate.seed(seed))
        for _ in range(200):
            obs = self.cell.reset(
                tool_xyz=options.get("tool_xyz"), bowl_xy=options.get("bowl_xy"), rng=self.np_random
            )
            if in_activation_area(obs.hand, self.activation):
                break
            if "tool_xyz" in options and "bowl_xy" in options:
                raise ValueError(
                    "the bowl is not in the hand camera's activation area at this start"
                )
        else:
            raise RuntimeError("no start pose with the bowl in view found in 200 draws")
        self._obs, self._steps = obs, 0
        return self._state(obs), self._info("running")

    def step(self, action):
        if self._obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if isinstance(action, bool | np.bool_) or not self.action_space.contains(action):
            raise ValueError(f"action must be an integer in 0..26, got {action!r}")
        direction = action_to_direction(int(action))
        heights = getattr(self.cost, "heights", None)
        obs = self.cell.step(hold_height(direction, self._obs.tool[2], heights, self.config.step))
        self._steps += 1
        truncated = self._steps >= self.max_steps
        if obs.hand is None:  # failure: the bowl left the hand camera's view
            state = self._state(self._obs)
            self._obs = None
            return state, -self.cost_of_failure(), True, False, self._info("lost")
        result = self.cost(obs)
        if not (isinstance(result, tuple | list) and len(result) == 2):
            raise ValueError(f"cost must return a pair (cost, goal), got {result!r}")
        cost, goal = result
        cost = float(cost)
        if not np.isfinite(cost):
            raise ValueError(f"the cost function returned {cost}")
        outcome = "goal" if goal else ("timeout" if truncated else "running")
        self._obs = None if goal or truncated else obs  # stepping on after the end: an error
        return self._state(obs), -cost, bool(goal), truncated and not goal, self._info(outcome)

    def cost_of_failure(self) -> float:
        """The cost charged for the step into failure: the cost's step cost (LR charge no extra)."""
        return float(getattr(self.cost, "step_cost", STEP_COST))

    def render(self):
        if self.render_mode == "rgb_array":
            return self.cell.render_overview()
        return None

    def close(self):
        self.cell.close()


def make(**kwargs) -> JacoGraspEnv:
    """The entry point of ``gymnasium.make("course_lib/JacoGrasp-v0", ...)``.

    A plain function, so that gymnasium does not wrap ``render_mode="human"`` (which this
    environment lacks) in its pygame window: the environment refuses it with a ValueError."""
    return JacoGraspEnv(**kwargs)
