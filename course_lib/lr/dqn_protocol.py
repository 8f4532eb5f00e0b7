"""The DQN comparison's protocol (Chapter 06, ``reproduce lr-dqn``): NFQ's budget in transitions,
the budgets DQN is given, and the very starts on which lr-src scores the SRC at a seed."""

from __future__ import annotations

from dataclasses import dataclass

from course_lib.core import seeding, validate
from course_lib.core.summary import load_summary
from course_lib.lr import short_range, src_protocol, success
from course_lib.lr.cell import JacoCell, JacoConfig

# lr-src's streams (the same σ and evaluation starts at the same seed) and DQN's own
STREAMS = {**src_protocol.STREAMS, "dqn": max(src_protocol.STREAMS.values()) + 1}


def nfq_budget(summary: dict | None = None) -> int:
    """NFQ's budget in transitions: the median robot time of its training over the committed
    ``lr-src`` sweep's seeds, over the 100 ms control period."""
    figure = (summary or load_summary())["lr-src"]["figures"]["interaction_time_s"]
    if figure["median"] is None:
        raise ValueError("the lr-src sweep summary holds no robot time of NFQ's training")
    return round(figure["median"] / JacoConfig().control_period)


@dataclass(frozen=True)
class DQNProtocol:
    """The comparison's sizes: NFQ's budget, its multiples, and lr-src's protocol for σ, the
    height gate and the evaluation starts."""

    budget: int | None = None  # transitions; None: NFQ's (:func:`nfq_budget`)
    multiples: tuple[int, ...] = (1, 3, 10)  # budgets evaluated, in multiples of NFQ's
    src: src_protocol.SRCProtocol = src_protocol.SRCProtocol()
    # ε's schedule in multiples of NFQ's budget: SB3's default 10 % of a run of NFQ's budget, so
    # that the run up to 1× is SB3's default run at NFQ's budget
    exploration: float = 0.1
    # False: the committed σ (lr_predictor.npz, the cost Chapter 06's SRC learned on); True: σ
    # trained as lr-src trains it at this seed (389 more grasp tests)
    retrain_predictor: bool = False
    threads: int = 1

    def __post_init__(self) -> None:
        if self.budget is not None:
            validate.count(self.budget, "budget", low=1)
        validate.counts(self.multiples, "multiples", low=1)
        if not self.multiples or list(self.multiples) != sorted(set(self.multiples)):
            raise ValueError(f"multiples must be increasing, got {self.multiples}")
        validate.real(self.exploration, "exploration", low=0.0, high=1.0, open_low=True)
        validate.count(self.threads, "threads", low=1)
        validate.flag(self.retrain_predictor, "retrain_predictor")
        if not isinstance(self.src, src_protocol.SRCProtocol):
            raise validate.ArgumentTypeError(f"src must be an SRCProtocol, got {self.src!r}")


def final_starts(cell: JacoCell, seed: int, p: src_protocol.SRCProtocol) -> list:
    """The starts of ``lr-src``'s success figure at ``seed``: its "final starts" stream,
    ``final_starts`` per bowl position of ``final_bowls``."""
    rng = seeding.Streams(seed, STREAMS).rng("final starts")
    return [
        (t, (x, 0.0))
        for x in p.final_bowls
        for t in short_range.start_poses(cell, (x, 0.0), p.final_starts, rng)
    ]


def starts_in_goal(
    cell: JacoCell, seed: int, predictor: success.SuccessPredictor, p: DQNProtocol = DQNProtocol()
) -> int:
    """How many of :func:`final_starts` are goals already (σ ≥ θ at σ's heights): any policy,
    even one that never moves, grasps there — the floor of the success figure."""
    return sum(
        predictor.grasp_now(cell.reset(tool_xyz=t, bowl_xy=b))
        for t, b in final_starts(cell, seed, p.src)
    )
