"""A modern RL peer for NFQ on the SRC task: Stable-Baselines3's DQN on ``JacoGraspEnv``.

LR's case for NFQ is data efficiency: a grasping skill from about 35 min of robot time (LR §I,
§VI-D). This module trains SB3's DQN (Mnih et al. 2015) on the same task with the same cost
(σ ≥ θ: goal at cost 0, else 0.01; LR §VI-A) and the same start distribution (LR §VI-C), keeps
its Q-network at fixed budgets of environment transitions (robot time: one transition per
100 ms control period), and tests each kept network like the SRC, to a real grasp test
(:func:`course_lib.lr.short_range.run_src`).

Two adaptations give DQN NFQ's view of the task; neither is an SB3 hyper-parameter:

- **Failure as LR's virtual self-transition** (:class:`SelfTransitionOnFailure`). The
  environment ends an episode whose bowl leaves the view as *terminated* after one step cost; to
  a bootstrapping learner that makes losing the bowl the cheapest way out. Reported as
  *truncated* instead, SB3's replay buffer (``handle_timeout_termination``) bootstraps from the
  returned observation, the last state with the bowl in view: target −c + γ max_b Q(s, b), the
  transition s → s that NFQ learns from (LR §VI-A).
- **NFQ's fixed input scaling** (:class:`StateScaling`): each state component mapped linearly
  onto [−1, 1] by :func:`course_lib.lr.short_range.state_bounds`. SB3 feeds a Box observation
  to its network unscaled, and τ_z and v_x, v_y vary by centimetres.

The hyper-parameters are SB3's defaults unless given (:class:`DQNConfig`); Chapter 06 runs both
the defaults and the values tuned for this task and budget by ``reproduce lr-dqn-search``.
"""

from __future__ import annotations

import copy
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from course_lib.core import q_mlp, validate
from course_lib.core.threads import set_count as set_torch_threads
from course_lib.lr import short_range
from course_lib.lr.config import JacoConfig
from course_lib.lr.env import JacoGraspEnv, PredictorCost
from course_lib.lr.success import SuccessPredictor


@dataclass(frozen=True)
class DQNConfig:
    """The DQN run's hyper-parameters, each at SB3's default except where ε's schedule ends.

    SB3 anneals ε from ``exploration_initial_eps`` to ``exploration_final_eps`` over
    ``exploration_fraction`` = 10 % of the run's total steps. One run is evaluated at several
    budgets, so the schedule is fixed in steps instead: ``exploration_steps`` (None: SB3's 10 %
    of the longest budget). The tuned values come from ``reproduce lr-dqn-search``
    (:func:`course_lib.lr.results.load_dqn_search`).
    """

    exploration_steps: int | None = None  # ε reaches exploration_final_eps after these steps
    learning_rate: float = 1e-4
    learning_starts: int = 100  # transitions collected before the first gradient step
    batch_size: int = 32
    train_freq: int = 4  # transitions between gradient phases
    gradient_steps: int = 1  # gradient steps per phase
    target_update_interval: int = 10_000  # transitions between target-network copies
    exploration_final_eps: float = 0.05
    buffer_size: int = 1_000_000
    gamma: float = 0.99
    threads: int = 1  # torch threads: the 64–64 MLP gains nothing from more

    def __post_init__(self) -> None:
        if self.exploration_steps is not None:
            validate.count(self.exploration_steps, "exploration_steps", low=1)
        validate.real(self.learning_rate, "learning_rate", low=0.0, open_low=True)
        validate.count(self.learning_starts, "learning_starts")
        for name in ("batch_size", "train_freq", "gradient_steps", "target_update_interval",
                     "buffer_size", "threads"):  # fmt: skip
            validate.count(getattr(self, name), name, low=1)
        validate.real(self.exploration_final_eps, "exploration_final_eps", low=0.0, high=1.0)
        validate.real(self.gamma, "gamma", low=0.0, high=1.0, open_low=True)

    def sb3_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of SB3's ``DQN`` these fields set (ε's schedule aside)."""
        names = ("learning_rate", "learning_starts", "batch_size", "train_freq",
                 "gradient_steps", "target_update_interval", "exploration_final_eps",
                 "buffer_size", "gamma")  # fmt: skip
        return {n: getattr(self, n) for n in names}


@dataclass(frozen=True)
class StateScaling:
    """The SRC state (ι_x, ι_y, θ0, τ_z, v_x, v_y) as DQN sees it: clipped to the environment's
    observation space as the environment does, then mapped linearly so that [low, high] (NFQ's
    bounds) becomes [−1, 1]."""

    low: np.ndarray
    high: np.ndarray
    space_low: np.ndarray
    space_high: np.ndarray

    def __post_init__(self) -> None:
        for name in ("low", "high", "space_low", "space_high"):
            object.__setattr__(self, name, validate.array(getattr(self, name), name, (None,)))
        n = len(self.low)
        if any(len(getattr(self, k)) != n for k in ("high", "space_low", "space_high")):
            raise ValueError("low, high, space_low and space_high need one entry per component")
        if not np.all(self.high > self.low):
            raise ValueError("high must exceed low in every component")

    @classmethod
    def of(cls, env: JacoGraspEnv) -> StateScaling:
        low, high = short_range.state_bounds(env.cell)
        space = env.observation_space
        return cls(low, high, space.low.astype(float), space.high.astype(float))

    def __call__(self, states: np.ndarray) -> np.ndarray:
        s = np.clip(np.asarray(states, dtype=np.float32), self.space_low, self.space_high)
        return (2.0 * (s - self.low) / (self.high - self.low) - 1.0).astype(np.float32)

    def space(self) -> spaces.Box:
        """The observation space after scaling."""
        return spaces.Box(self(self.space_low), self(self.space_high), dtype=np.float32)


class SelfTransitionOnFailure(gym.Wrapper):
    """Report the bowl leaving the view (``info["outcome"] == "lost"``) as truncated, not
    terminated: the learner then bootstraps from the returned last state in view (LR §VI-A)."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated and info.get("outcome") == "lost":
            return obs, reward, False, True, info
        return obs, reward, terminated, truncated, info


def make_env(
    predictor: SuccessPredictor,
    max_steps: int = 100,
    cell_config: JacoConfig | None = None,
) -> tuple[gym.Env, JacoGraspEnv, StateScaling]:
    """The SRC's training environment (:func:`course_lib.lr.short_range.train_src`'s cost with
    σ's height gate, starts and cell config) as DQN learns on it: (wrapped env, the JacoGraspEnv
    inside, its state scaling)."""
    base = JacoGraspEnv(
        cost=PredictorCost.of(predictor),
        config=cell_config,
        max_steps=max_steps,
    )
    scaling = StateScaling.of(base)
    env = gym.wrappers.TransformObservation(SelfTransitionOnFailure(base), scaling, scaling.space())
    return env, base, scaling


class DQNQ(q_mlp.GreedyQ):
    """A DQN Q-network as the SRC's Q-function: cost-to-go −Q_DQN(s, ·) on the scaled state,
    so :class:`~course_lib.lr.short_range.ShortRangeController` acts greedily on it (argmin)."""

    def __init__(self, q_net: torch.nn.Module, scaling: StateScaling):
        self.q_net, self.scaling = q_net, scaling
        self.actions = q_mlp.directions_3d()
        self.low, self.high = scaling.low, scaling.high
        self.metadata = {}

    def all_actions(self, states: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(self.scaling(np.atleast_2d(states)))
        with torch.no_grad():
            return -self.q_net(x).numpy().astype(np.float64)


@dataclass
class DQNRun:
    """One DQN run: its Q-network and training log at each budget (transitions)."""

    budgets: list[int]
    q_nets: dict[int, torch.nn.Module]  # budget → the Q-network after that many transitions
    outcomes: dict[int, dict[str, int]]  # budget → training episodes ended so far, by outcome
    control_period: float  # s of robot time per transition
    wall_s: float  # training only (at_budget's time excluded)
    cpu_s: float
    hyperparameters: dict = field(default_factory=dict)

    def robot_time_s(self, budget: int) -> float:
        return budget * self.control_period


def _snapshots(budgets: Sequence[int], nets: dict, outcomes: dict, progress, at_budget):
    from stable_baselines3.common.callbacks import BaseCallback

    class Snapshots(BaseCallback):
        """Copies the Q-network and the outcome counts when the step count hits a budget."""

        def __init__(self):
            super().__init__()
            self.ended: Counter = Counter()
            self.hook_s = np.zeros(2)  # wall and CPU seconds spent in at_budget

        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                if done:
                    self.ended[info.get("outcome", "unknown")] += 1
            if self.num_timesteps in budgets:
                # the model is SB3's DQN (BaseCallback types it as its BaseAlgorithm)
                q_net = self.model.q_net  # type: ignore[attr-defined]
                nets[self.num_timesteps] = copy.deepcopy(q_net).eval()
                outcomes[self.num_timesteps] = dict(self.ended)
                if at_budget is not None:
                    t, c = time.perf_counter(), time.process_time()
                    at_budget(self.num_timesteps, nets[self.num_timesteps], dict(self.ended))
                    self.hook_s += (time.perf_counter() - t, time.process_time() - c)
            if progress is not None:
                progress(1)
            return True

    return Snapshots()


def train_dqn(
    env: gym.Env,
    budgets: Sequence[int],
    seed: int,
    config: DQNConfig = DQNConfig(),
    progress: Callable[[int], Any] | None = None,
    at_budget: Callable[[int, torch.nn.Module, dict], Any] | None = None,
) -> DQNRun:
    """One SB3 DQN run of ``max(budgets)`` transitions, its Q-network kept at each budget.

    SB3's ``MlpPolicy`` (64–64 ReLU) with the hyper-parameters of ``config``
    (:class:`DQNConfig`: SB3's defaults unless tuned). ``progress(n)``
    is called per transition, ``at_budget(budget, q_net, training episodes by outcome)`` when a
    budget is reached (training waits for it)."""
    from stable_baselines3 import DQN

    budgets = sorted({validate.count(b, "budgets", low=1) for b in budgets})
    if not budgets:
        raise ValueError("budgets: at least one budget (transitions) is needed")
    validate.count(seed, "seed")
    total = budgets[-1]
    explore = config.exploration_steps or round(0.1 * total)
    if explore > total:
        raise ValueError(f"exploration_steps must be ≤ the largest budget {total}, got {explore}")
    set_torch_threads(config.threads)
    kwargs: dict[str, Any] = {"exploration_fraction": explore / total, **config.sb3_kwargs()}
    model = DQN("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)
    nets: dict[int, torch.nn.Module] = {}
    outcomes: dict[int, dict[str, int]] = {}
    t0, c0 = time.perf_counter(), time.process_time()
    callback = _snapshots(budgets, nets, outcomes, progress, at_budget)
    model.learn(total, callback=callback)
    wall, cpu = np.array([time.perf_counter() - t0, time.process_time() - c0]) - callback.hook_s
    base: Any = env.unwrapped  # the JacoGraspEnv inside the wrappers
    period = base.config.control_period
    hyper = {**kwargs, "exploration_steps": explore, "max_steps": base.max_steps}
    return DQNRun(budgets, nets, outcomes, period, float(wall), float(cpu), hyper)


def controller(
    run: DQNRun, budget: int, scaling: StateScaling, predictor: SuccessPredictor
) -> short_range.ShortRangeController:
    """The SRC acting greedily on the run's Q-network at ``budget``, grasping when the predictor
    says so (σ ≥ θ within its height gate, as the NFQ SRC does)."""
    if budget not in run.q_nets:
        raise ValueError(f"budget: no Q-network kept at {budget}; kept: {sorted(run.q_nets)}")
    return short_range.ShortRangeController(DQNQ(run.q_nets[budget], scaling), predictor)
