"""The DQN comparison's protocol (Chapter 06, ``reproduce lr-dqn``): NFQ's budget in transitions,
the budgets DQN is given, and the very starts on which lr-src scores the SRC at a seed."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from course_lib.core import seeding, validate
from course_lib.core.summary import load_summary
from course_lib.lr import short_range, src_protocol, success
from course_lib.lr.cell import JacoCell, JacoConfig
from course_lib.lr.dqn_baseline import DQNConfig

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
    multiples: tuple[int, ...] = (1, 3, 10, 30)  # budgets evaluated, in multiples of NFQ's
    src: src_protocol.SRCProtocol = src_protocol.SRCProtocol()
    # ε's schedule in multiples of NFQ's budget: SB3's default 10 % of a run of NFQ's budget, so
    # that the run up to 1× is SB3's default run at NFQ's budget
    exploration: float = 0.1
    # False: the committed σ (lr_predictor.npz, the cost Chapter 06's SRC learned on); True: σ
    # trained as lr-src trains it at this seed (389 more grasp tests)
    retrain_predictor: bool = False
    threads: int = 1
    # SB3's hyper-parameters other than ε's schedule length (owned by ``exploration``)
    dqn: DQNConfig = DQNConfig()
    hyperparameters: str = "SB3's defaults"  # where ``dqn`` and ``exploration`` come from
    # NFQ's learning curve beside DQN's: NFQ trained as lr-src trains it at the seed, on the same
    # σ, its greedy Q tested after these episodes (and lr-src's SRC at the end), on the same
    # starts; () for none
    nfq_checkpoints: tuple[int, ...] = (50, 100, 150, 200, 250)

    def __post_init__(self) -> None:
        if not isinstance(self.dqn, DQNConfig):
            raise validate.ArgumentTypeError(f"dqn must be a DQNConfig, got {self.dqn!r}")
        if self.dqn.exploration_steps is not None:
            raise ValueError(
                "dqn.exploration_steps must be None: the protocol's exploration (a multiple of"
                " NFQ's budget) sets ε's schedule"
            )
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
        validate.counts(self.nfq_checkpoints, "nfq_checkpoints", low=1,
                        high=self.src.nfq.episodes)  # fmt: skip
        if list(self.nfq_checkpoints) != sorted(set(self.nfq_checkpoints)):
            raise ValueError(f"nfq_checkpoints must be increasing, got {self.nfq_checkpoints}")


TUNED = ("learning_rate", "learning_starts", "batch_size", "train_freq", "gradient_steps",
         "target_update_interval", "exploration_final_eps")  # fmt: skip
"""The :class:`DQNConfig` fields the search tunes; with the protocol's ``exploration``."""


def tuned(params: dict, **kwargs) -> DQNProtocol:
    """The protocol with a search's hyper-parameters ``params`` (the :data:`TUNED` fields and
    ``exploration``); other fields from ``kwargs``."""
    names = {*TUNED, "exploration"}
    if set(params) != names:
        raise ValueError(f"params must give exactly {sorted(names)}, got {sorted(params)}")
    dqn = DQNConfig(**{k: params[k] for k in TUNED})
    return DQNProtocol(dqn=dqn, exploration=params["exploration"], **kwargs)


def committed_tuned(path: str | Path | None = None, **kwargs) -> DQNProtocol:
    """The protocol with the committed search's chosen hyper-parameters
    (``course_lib/data/lr_dqn_search.json``, written by ``reproduce lr-dqn-search``)."""
    from course_lib.lr import results

    search = results.load_dqn_search(path or results.DQN_SEARCH)
    kwargs.setdefault("hyperparameters", "tuned by lr-dqn-search (committed)")
    return tuned(search["chosen"]["params"], **kwargs)


def params_of(p: DQNProtocol) -> dict:
    """The tuned fields of a protocol, as :func:`tuned` takes them."""
    return {**{k: getattr(p.dqn, k) for k in TUNED}, "exploration": p.exploration}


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
