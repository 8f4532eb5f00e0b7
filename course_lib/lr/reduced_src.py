"""LR §VI-C's SRC training at the size of a live notebook run (Chapter 06's student path).

The full protocol (:mod:`course_lib.lr.src_protocol`: 300 episodes, 1000 offline updates,
the bowl along ±15 cm, LR's selection, 105 final starts over seven bowl positions) takes about
a quarter of an hour of CPU; this one trains the same learner on the same cell, with the same
cost, the course's departures (hint-to-goal, fresh fits, σ gated to the grasp tests' heights)
and any NFQ iteration (:func:`course_lib.core.nfq_schedule.run`), but

- with the bowl at the centre of the long side only (LR train at three positions),
- for :attr:`ReducedSRC.episodes` episodes and :attr:`ReducedSRC.offline_updates` offline
  updates (LR: 300 and 1000), the controller acting on the mean Q of the last
  :attr:`ReducedSRC.keep_policies` (no policy selection),
- evaluated from :attr:`ReducedSRC.eval_starts` fresh starts with the bowl central, each ended
  by a real grasp test.

The policy is also kept as plain arrays (:func:`policy_arrays`, :func:`policy_from_arrays`) for
``course_lib.course.workbook``.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from course_lib.core import nfq_schedule, q_mlp, seeding, validate
from course_lib.core.nfq import GOAL, NFQConfig
from course_lib.lr import short_range
from course_lib.lr.cell import JacoConfig
from course_lib.lr.env import JacoGraspEnv, PredictorCost
from course_lib.lr.success import SuccessPredictor

STREAMS = {"q weights": 1, "episodes": 2, "eval starts": 3}  # course_lib.core.seeding


@dataclass(frozen=True)
class ReducedSRC:
    """The reduced protocol's sizes (LR §VI-C's full sizes in brackets)."""

    episodes: int = 120  # alternating greedy / ε-greedy episodes (LR: 300)
    offline_updates: int = 100  # updates on the stored data afterwards (LR: 1000)
    keep_policies: int = 10  # the controller acts on the mean Q of the last ones (LR: picks 1)
    bowl_x: float = 0.0  # m: the one bowl position of training and evaluation (LR: three)
    eval_starts: int = 20  # fresh starts in the activation area, bowl at ``bowl_x``
    seed: int = 0
    # LR §VI-C's learner otherwise: 2 × 20 sigmoid units, 300 Rprop epochs per update, ε = 0.2,
    # and the committed protocol's episode limit, hint-to-goal patterns and fresh fits
    nfq: NFQConfig = NFQConfig(max_steps=100, hint_to_goal=50, fresh_fit=True)

    def __post_init__(self) -> None:
        for name in ("episodes", "keep_policies", "eval_starts"):
            validate.count(getattr(self, name), name, low=1)
        validate.count(self.offline_updates, "offline_updates")
        reach = JacoConfig.bowl_range
        validate.real(self.bowl_x, "bowl_x (m)", low=-reach, high=reach)
        validate.seed(self.seed)
        if not isinstance(self.nfq, NFQConfig):
            raise validate.ArgumentTypeError(f"nfq must be an nfq.NFQConfig, got {self.nfq!r}")

    @property
    def learner(self) -> NFQConfig:
        """The NFQ config of the run: ``nfq`` with this protocol's sizes and weight seed."""
        return dataclasses.replace(
            self.nfq,
            episodes=self.episodes,
            offline_updates=self.offline_updates,
            keep_policies=self.keep_policies,
            seed=seeding.Streams(self.seed, STREAMS).int_seed("q weights") % 2**31,
        )

    @property
    def cell(self) -> JacoConfig:
        """The cell: the bowl at ``bowl_x`` in every episode."""
        return JacoConfig(bowl_positions=(self.bowl_x,))


@dataclass
class LiveSRC:
    """A reduced run's outcome: the schedule's result, the controller and the environment."""

    result: nfq_schedule.ScheduleResult
    controller: short_range.ShortRangeController
    env: JacoGraspEnv

    @property
    def goals_reached(self) -> int:
        """Training episodes that ended in σ ≥ θ."""
        return sum(e["outcome"] == GOAL for e in self.result.episodes)


def train(
    predictor: SuccessPredictor,
    iteration: nfq_schedule.Iteration,
    protocol: ReducedSRC = ReducedSRC(),
    progress: Callable[..., Any] | None = None,
) -> LiveSRC:
    """Train the SRC with ``iteration`` on ``JacoGraspEnv`` whose cost is ``predictor``'s
    (LR §VI-A; its ``heights`` gate σ's verdict and the tool's moves); the controller acts
    greedily on the mean Q of the kept Q-functions."""
    if not isinstance(protocol, ReducedSRC):
        raise validate.ArgumentTypeError(f"protocol must be a ReducedSRC, got {protocol!r}")
    cfg = protocol.learner
    env = JacoGraspEnv(
        cost=PredictorCost.of(predictor), config=protocol.cell, max_steps=cfg.max_steps
    )
    low, high = short_range.state_bounds(env.cell)
    q = q_mlp.QFunction(q_mlp.directions_3d(), low, high, cfg.hidden, cfg.seed, cfg.output)
    seed = seeding.Streams(protocol.seed, STREAMS).int_seed("episodes") % 2**31
    result = nfq_schedule.run(env, q, iteration, cfg, seed=seed, progress=progress)
    return LiveSRC(result, short_range.ShortRangeController(mean_q(result), predictor), env)


def mean_q(result: nfq_schedule.ScheduleResult) -> q_mlp.MeanQ:
    """The mean of the kept Q-functions (``nfq.MeanQ``)."""
    members = []
    for weights in result.policies:
        q = q_mlp.QFunction(
            result.q.actions, result.q.low, result.q.high, result.q.hidden, 0, result.q.output
        )
        q.load_weights(weights)
        members.append(q)
    return q_mlp.MeanQ(members)


def evaluate(
    live: LiveSRC, protocol: ReducedSRC = ReducedSRC(), progress: Callable[..., Any] | None = None
) -> short_range.Evaluation:
    """The controller from ``eval_starts`` fresh starts (the bowl at ``bowl_x``, the bowl inside
    the activation area), each ended by a real grasp test (``short_range.run_src``)."""
    rng = seeding.Streams(protocol.seed, STREAMS).rng("eval starts")
    bowl = (protocol.bowl_x, 0.0)
    cell = live.env.cell
    starts = [(t, bowl) for t in short_range.start_poses(cell, bowl, protocol.eval_starts, rng)]
    return short_range.evaluate(cell, live.controller, starts, progress=progress)


def policy_arrays(q: q_mlp.MeanQ) -> dict[str, np.ndarray]:
    """A mean-Q policy as plain arrays: each member's weights, the action encodings and the
    state scaling (for ``workbook.save_arrays``)."""
    first = q.members[0]
    meta = {"hidden": list(first.hidden), "output": first.output, "members": len(q.members)}
    weights = {f"w{i}_{k}": v for i, m in enumerate(q.members) for k, v in m.weights().items()}
    return {
        "policy_json": np.array(json.dumps(meta)),
        "actions": first.actions,
        "low": first.low,
        "high": first.high,
        **weights,
    }


def policy_from_arrays(arrays: dict[str, np.ndarray]) -> q_mlp.MeanQ:
    """The policy :func:`policy_arrays` kept; ValueError if the arrays are not one."""
    if "policy_json" not in arrays:
        raise ValueError("arrays hold no policy_json: not a policy's arrays")
    meta = json.loads(str(arrays["policy_json"]))
    members = []
    for i in range(int(meta["members"])):
        q = q_mlp.QFunction(
            arrays["actions"], arrays["low"], arrays["high"], meta["hidden"], 0, meta["output"]
        )
        head = f"w{i}_"
        weights = {k[len(head) :]: np.asarray(v) for k, v in arrays.items() if k.startswith(head)}
        try:
            q.load_weights(weights)
        except RuntimeError as e:
            raise ValueError(f"member {i}'s weights do not fit the Q-network: {e}") from e
        members.append(q)
    return q_mlp.MeanQ(members)
