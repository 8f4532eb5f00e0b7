"""The short-range controller (SRC) of LR §VI: NFQ on the hand camera, the predictor as cost.

This module joins :mod:`course_lib.core.nfq` (the learner), :mod:`course_lib.lr.success` (σ and the
cost) and the Jaco cell: the SRC's state scaling, training on ``JacoGraspEnv`` with LR §VI-C's
schedule, running a learned policy to a real grasp test, and LR's policy selection (§VI-C,D).

Loading the committed controller (Chapters 07–08 build on it)::

    src = load_src()                  # course_lib/data/lr_src_policy.npz + lr_predictor.npz
    direction = src(observation)      # (a_x, a_y, a_z) ∈ {−1, 0, 1}³ for JacoCell.step
    if src.should_grasp(observation): # σ(ι^H) ≥ θ: close the fingers (JacoCell.grasp_test)
        ...
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from course_lib.core import nfq, paths, q_mlp, saved_policies, validate
from course_lib.lr.activation import ACTIVATION, in_activation_area
from course_lib.lr.config import JacoConfig
from course_lib.lr.env import JacoGraspEnv, PredictorCost, hold_height
from course_lib.lr.success import SuccessPredictor, load_predictor
from course_lib.lr.types import Cell, HandObservation

POLICY_PATH = paths.DATA / "lr_src_policy.npz"
PREDICTOR_PATH = paths.DATA / "lr_predictor.npz"
OUTCOMES = ("grasped", "dropped", "lost", "timeout")  # how an SRC run can end


def state_bounds(cell: Cell) -> tuple[np.ndarray, np.ndarray]:
    """Fixed [low, high] per SRC state component (ι_x, ι_y, θ0, τ_z, v_x, v_y) for the Q-MLP's
    input scaling: the image's [−1, 1]; θ0 as measured at the corners of the tool's travel
    limits, ±0.1 rad; the area's heights; ±2 × the tool speed."""
    cfg = cell.config
    lo, hi = cfg.travel_low, cfg.travel_high
    theta = [
        cell.reset(tool_xyz=(x, y, cfg.start_height)).theta0
        for x in (lo[0], hi[0])
        for y in (lo[1], hi[1])
    ]
    v = 2.0 * cfg.speed
    low = np.array([-1.0, -1.0, min(theta) - 0.1, lo[2], -v, -v])
    high = np.array([1.0, 1.0, max(theta) + 0.1, hi[2], v, v])
    return low, high


class ShortRangeController:
    """A learned SRC: greedy actions of a Q-function; the predictor decides when to grasp
    (σ ≥ θ at the heights where σ's verdict counts, :meth:`SuccessPredictor.grasp_now`) and
    bounds the heights it moves in (:func:`course_lib.lr.env.hold_height`, as in training).

    ``step``: m the tool moves per action component and control period (``JacoConfig.step``)."""

    def __init__(
        self,
        q: q_mlp.GreedyQ,
        predictor: SuccessPredictor,
        step: float = JacoConfig().step,
    ):
        self.q, self.predictor = q, predictor
        self.step = validate.positive(step, "step")

    @property
    def heights(self) -> tuple[float, float] | None:
        """The predictor's τ_z range (m) where σ's verdict counts, or None."""
        return self.predictor.heights

    def action_index(self, observation: HandObservation) -> int:
        """argmin_b Q(s, b) (LR §V) on s = ``observation.src_state()``; ValueError if the bowl
        is not visible."""
        return int(self.q.greedy(observation.src_state())[0])

    def __call__(self, observation: HandObservation) -> np.ndarray:
        """The greedy direction (a_x, a_y, a_z) ∈ {−1, 0, 1}³ for ``JacoCell.step``, held within
        the predictor's heights."""
        direction = self.q.actions[self.action_index(observation)].astype(int)
        return hold_height(direction, observation.tool[2], self.heights, self.step)

    def should_grasp(self, observation: HandObservation) -> bool:
        """σ(ι_x^H, ι_y^H) ≥ θ: the predictor says closing the fingers now would succeed."""
        return self.predictor.grasp_now(observation)

    def sigma(self, observation: HandObservation) -> float | None:
        """σ(ι^H) of the observation, None when the hand camera does not see the bowl."""
        if observation.hand is None:
            return None
        return float(self.predictor(np.asarray(observation.hand, dtype=float)))


def load_src(
    policy: str | Path = POLICY_PATH, predictor: str | Path = PREDICTOR_PATH
) -> ShortRangeController:
    """The committed SRC (written by ``python -m course_lib reproduce lr-src``); the height
    range of σ's verdict is the one stored with the predictor (``metadata["heights"]``)."""
    sigma = load_predictor(predictor)  # first: a swapped pair names the predictor file
    return ShortRangeController(saved_policies.load_policy(policy), sigma)


# ---------------------------------------------------------------- running the SRC in the cell


@dataclass
class SRCRun:
    """One SRC episode from a start pose to a real grasp test (or a stop)."""

    outcome: str  # 'grasped', 'dropped' (grasp test failed), 'lost' (out of view), 'timeout'
    steps: int
    hand: np.ndarray  # (steps + 1, 2) hand-image points along the way
    tool: np.ndarray  # (steps + 1, 3) tool positions (area frame, m)
    lift: float = 0.0  # m the bowl rose in the grasp test

    @property
    def success(self) -> bool:
        return self.outcome == "grasped"


def run_src(
    cell: Cell,
    controller: ShortRangeController,
    tool_xyz: ArrayLike,
    bowl_xy: ArrayLike,
    max_steps: int = 50,
) -> SRCRun:
    """Reset the cell to a start pose, act greedily until σ ≥ θ, then test the grasp in physics.

    Stops safely (no grasp) when the bowl leaves the hand camera ('lost') or after
    ``max_steps`` control periods ('timeout').
    """
    max_steps = validate.count(max_steps, "max_steps")
    obs = cell.reset(tool_xyz=tool_xyz, bowl_xy=bowl_xy)
    hand, tool = [], []
    for step in range(max_steps + 1):
        hand.append(obs.hand if obs.hand is not None else np.full(2, np.nan))
        tool.append(np.array(obs.tool, float))
        if obs.hand is None:
            return SRCRun("lost", step, np.array(hand), np.array(tool))
        if controller.should_grasp(obs):
            g = cell.grasp_test()
            return SRCRun(
                "grasped" if g.success else "dropped", step, np.array(hand), np.array(tool), g.lift
            )
        if step == max_steps:
            break
        obs = cell.step(controller(obs))
    return SRCRun("timeout", max_steps, np.array(hand), np.array(tool))


def train_src(
    predictor: SuccessPredictor,
    config: nfq.NFQConfig,
    seed: int = 0,
    progress: Callable | None = None,
    cell_config: JacoConfig | None = None,
    after_episode: Callable | None = None,
) -> tuple[nfq.TrainingResult, Any]:
    """LR §VI-C: NFQ on ``JacoGraspEnv`` with the predictor's cost (σ ≥ θ: goal at cost 0,
    else 0.01; the bowl leaving the view: LR's virtual self-transition; with the predictor's
    ``heights``, σ's verdict counts, and the tool moves, only within that τ_z range), in a cell
    of ``cell_config`` (default ``JacoConfig()``). Returns the training result and the
    environment (whose cell can evaluate the policies). ``after_episode``: as
    :func:`course_lib.core.nfq.train`'s."""
    env = JacoGraspEnv(
        cost=PredictorCost.of(predictor), config=cell_config, max_steps=config.max_steps
    )
    low, high = state_bounds(env.cell)
    learner = nfq.NFQ(q_mlp.directions_3d(), low, high, config)
    result = nfq.train(env, learner, seed=seed, progress=progress, after_episode=after_episode)
    return result, env


def start_poses(
    cell: Cell,
    bowl_xy: Sequence[float],
    n: int,
    rng: np.random.Generator,
    activation: float = ACTIVATION,
) -> list[np.ndarray]:
    """``n`` start poses as LR §VI-C (uniform over the area at start height) whose first hand
    image shows the bowl inside the activation area |ι_i^H| ≤ ``activation`` (LR §IV-A)."""
    n = validate.count(n, "n", low=1)
    validate.real(activation, "activation", low=0.0, high=1.0, open_low=True)
    poses: list[np.ndarray] = []
    for _ in range(200 * n):
        tool = cell.config.random_start(rng)
        obs = cell.reset(tool_xyz=tool, bowl_xy=bowl_xy)
        if in_activation_area(obs.hand, activation):
            poses.append(tool)
            if len(poses) == n:
                return poses
    raise RuntimeError(f"found only {len(poses)} of {n} start poses with the bowl in view")


@dataclass
class Evaluation:
    """Episodes of one policy: per start, the bowl, the start and the run."""

    runs: list[SRCRun] = field(default_factory=list)
    bowls: list[np.ndarray] = field(default_factory=list)
    starts: list[np.ndarray] = field(default_factory=list)

    @property
    def successes(self) -> int:
        return sum(r.success for r in self.runs)

    @property
    def rate(self) -> float:
        return self.successes / len(self.runs) if self.runs else float("nan")

    @property
    def mean_steps(self) -> float:
        steps = [r.steps for r in self.runs if r.success]
        return float(np.mean(steps)) if steps else float("nan")


def evaluate(
    cell: Cell,
    controller: ShortRangeController,
    starts: Sequence[tuple[ArrayLike, ArrayLike]],
    abort_on_failure: bool = False,
    max_steps: int = 50,
    progress: Callable | None = None,
) -> Evaluation:
    """Run the SRC from each (tool_xyz, bowl_xy); LR §VI-C aborts a policy at its first failure."""
    validate.count(max_steps, "max_steps")
    out = Evaluation()
    for tool, bowl in progress(starts) if progress else starts:
        run = run_src(cell, controller, tool, bowl, max_steps)
        out.runs.append(run)
        out.bowls.append(np.asarray(bowl, float))
        out.starts.append(np.asarray(tool, float))
        if abort_on_failure and not run.success:
            break
    return out
