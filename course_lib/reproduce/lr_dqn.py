"""NFQ against a modern RL peer: Stable-Baselines3's DQN on the SRC task, success vs robot time.

LR argue for NFQ by data efficiency: the SRC learned from about 35 min of robot time (LR §I,
§VI-D). This section gives SB3's DQN the same task at the same seed as ``lr-src``:

1. the same cost: σ trained exactly as ``lr-src`` trains it at this seed (its grasp-test and
   weight streams), with the same height gate (LR §VI-A);
2. the same start distribution in training (``JacoGraspEnv``'s, LR §VI-C) and NFQ's episode
   limit of 100 steps; failures as LR's virtual self-transition, the state scaled as NFQ's
   (:mod:`course_lib.lr.dqn_baseline`);
3. one DQN run of 10× NFQ's budget, its Q-network kept after 1×, 3× and 10× NFQ's budget, NFQ's
   budget being the environment transitions NFQ collects (300 episodes; the offline updates
   collect none): by default the median over the committed ``lr-src`` sweep's seeds;
4. each kept network evaluated like the SRC's success figure, on the very starts ``lr-src``
   draws at this seed (seven bowl positions × 15 starts in the activation area, its "final
   starts" stream), each run ending in a real grasp test.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
import stable_baselines3
import torch
from tqdm import tqdm

from course_lib.core import seeding, validate
from course_lib.lr import dqn_baseline, short_range
from course_lib.lr.cell import JacoCell, JacoConfig
from course_lib.reproduce import lr_src, sweep
from course_lib.reproduce.report import Report

# lr-src's streams (the same σ and evaluation starts at the same seed) and DQN's own
STREAMS = {**lr_src.STREAMS, "dqn": 8}


def nfq_budget(summary: dict | None = None) -> int:
    """NFQ's budget in transitions: the median robot time of its training over the committed
    ``lr-src`` sweep's seeds, over the 100 ms control period."""
    figure = (summary or sweep.load_summary())["lr-src"]["figures"]["interaction_time_s"]
    if figure["median"] is None:
        raise ValueError("the lr-src sweep summary holds no robot time of NFQ's training")
    return round(figure["median"] / JacoConfig().control_period)


@dataclass(frozen=True)
class DQNProtocol:
    """The comparison's sizes: NFQ's budget, its multiples, and lr-src's protocol for σ, the
    height gate and the evaluation starts."""

    budget: int | None = None  # transitions; None: NFQ's (:func:`nfq_budget`)
    multiples: tuple[int, ...] = (1, 3, 10)  # budgets evaluated, in multiples of NFQ's
    src: lr_src.SRCProtocol = lr_src.SRCProtocol()
    # ε's schedule in multiples of NFQ's budget: SB3's default 10 % of a run of NFQ's budget, so
    # that the run up to 1× is SB3's default run at NFQ's budget
    exploration: float = 0.1
    threads: int = 1

    def __post_init__(self) -> None:
        if self.budget is not None:
            validate.count(self.budget, "budget", low=1)
        validate.counts(self.multiples, "multiples", low=1)
        if not self.multiples or list(self.multiples) != sorted(set(self.multiples)):
            raise ValueError(f"multiples must be increasing, got {self.multiples}")
        validate.real(self.exploration, "exploration", low=0.0, high=1.0, open_low=True)
        validate.count(self.threads, "threads", low=1)


def _tqdm(iterable=None, **kw):
    return tqdm(iterable, file=sys.stderr, mininterval=2.0, **kw)


def final_starts(cell: JacoCell, seed: int, p: lr_src.SRCProtocol) -> list:
    """The starts of ``lr-src``'s success figure at ``seed``: its "final starts" stream,
    ``final_starts`` per bowl position of ``final_bowls``."""
    rng = seeding.Streams(seed, STREAMS).rng("final starts")
    return [
        (t, (x, 0.0))
        for x in p.final_bowls
        for t in short_range.start_poses(cell, (x, 0.0), p.final_starts, rng)
    ]


def _key(multiple: int) -> str:
    return f"{multiple}x"


def _figure(report: Report, figures: dict, nfq: dict | None) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    keys = list(figures["budget_transitions"])
    minutes = [figures["robot_time_min"][k] for k in keys]
    ax.plot(minutes, [figures["success_rate"][k] for k in keys], "o-", label="SB3 DQN")
    if nfq is not None:
        ax.plot(nfq["minutes"], nfq["success"], "s", c="k", label="NFQ SRC (lr-src sweep)")
    ax.set(
        xscale="log",
        ylim=(-0.02, 1.02),
        xlabel="robot time in training (min)",
        ylabel="success rate (real grasp tests)",
        title=f"DQN vs NFQ at seed {figures['seed']}",
    )
    ax.legend()
    report.figure(fig, "success_vs_time", "Success against robot time (cf. LR §VI-D's 35 min)")


def _nfq_points(summary: dict | None) -> dict | None:
    """NFQ's per-seed (robot time, success) from the committed lr-src sweep, if there is one."""
    try:
        s = (summary or sweep.load_summary())["lr-src"]["figures"]
    except (FileNotFoundError, KeyError):
        return None
    seeds = [k for k, v in s["src_success_rate"]["values"].items() if v is not None]
    return {
        "minutes": [s["interaction_time_s"]["values"][k] / 60 for k in seeds],
        "success": [s["src_success_rate"]["values"][k] for k in seeds],
    }


def run(seed: int, report: Report, protocol: DQNProtocol = DQNProtocol()) -> dict:
    """Train σ as lr-src does, one DQN run with its kept networks, their success; the figures."""
    t0 = time.perf_counter()
    p = protocol
    budget = p.budget if p.budget is not None else nfq_budget()
    budgets = {_key(m): m * budget for m in p.multiples}
    cell = JacoCell(render_table=False)
    torch.set_num_threads(p.src.threads)  # σ's fit depends on the count: lr-src's, for its σ
    pred = lr_src.train_predictor(cell, seed, p.src)
    predictor = pred["predictor"]
    gate = p.src.heights if p.src.gate_heights else None
    t_pred = time.perf_counter()

    env, base, scaling = dqn_baseline.make_env(predictor, gate, p.src.nfq.max_steps)
    config = dqn_baseline.DQNConfig(round(p.exploration * budget), p.threads)
    streams = seeding.Streams(seed, STREAMS)
    starts = final_starts(cell, seed, p.src)
    evaluations: dict[int, short_range.Evaluation] = {}
    seconds = {"evaluation": 0.0}

    def evaluate(n: int, q_net) -> None:  # each kept network as soon as it is kept
        t = time.perf_counter()
        src = short_range.ShortRangeController(dqn_baseline.DQNQ(q_net, scaling), predictor, gate)
        evaluations[n] = short_range.evaluate(cell, src, starts)
        seconds["evaluation"] += time.perf_counter() - t
        print(f"   {n} transitions: success {evaluations[n].rate:.4f}", file=sys.stderr)

    with _tqdm(total=max(budgets.values()), desc="DQN transitions") as bar:
        result = dqn_baseline.train_dqn(
            env, list(budgets.values()), streams.int_seed("dqn"), config, bar.update, evaluate
        )
    t_end = time.perf_counter()
    evaluations = {k: evaluations[n] for k, n in budgets.items()}

    total = max(budgets.values())
    figures = {
        "seed": seed,
        "nfq_budget_transitions": budget,
        "budget_transitions": budgets,
        "robot_time_min": {k: round(result.robot_time_s(n) / 60, 2) for k, n in budgets.items()},
        "success_rate": {k: round(e.rate, 4) for k, e in evaluations.items()},
        "outcomes": {
            k: {o: sum(r.outcome == o for r in e.runs) for o in short_range.OUTCOMES}
            for k, e in evaluations.items()
        },
        "mean_steps": {
            k: None if np.isnan(e.mean_steps) else round(e.mean_steps, 2)
            for k, e in evaluations.items()
        },
        "training_episodes": {k: result.outcomes[n] for k, n in budgets.items()},
        "eval_starts": len(starts),
        "eval_object_positions": len(p.src.final_bowls),
        "predictor_heldout_accuracy": round(pred["accuracy"], 4),
        "hyperparameters": result.hyperparameters,
        "stable_baselines3": stable_baselines3.__version__,
        "dqn_transitions": total,
        "dqn_steps_per_s": round(total / result.wall_s, 1),
        "dqn_steps_per_cpu_s": round(total / result.cpu_s, 1),
        "dqn_wall_s": round(result.wall_s, 1),
        "dqn_cpu_s": round(result.cpu_s, 1),
        "predictor_seconds": round(t_pred - t0, 1),
        "dqn_seconds": round(t_end - t_pred - seconds["evaluation"], 1),
        "evaluation_seconds": round(seconds["evaluation"], 1),
    }
    report.text(
        f"""
SB3 {stable_baselines3.__version__} DQN at its defaults (ε annealed over
{config.exploration_steps} transitions, {p.exploration:g} of NFQ's budget) on JacoGraspEnv with
lr-src's σ at seed {seed} (held-out accuracy {figures["predictor_heldout_accuracy"]}), height
gate {gate} m, ≤ {p.src.nfq.max_steps} steps per episode. NFQ's budget: {budget} transitions
({budget * result.control_period / 60:.1f} min of robot time at 100 ms). One run of {total}
transitions ({result.wall_s:.0f} s wall, {result.cpu_s:.0f} s CPU,
{figures["dqn_steps_per_cpu_s"]} transitions per CPU second); each kept Q-network evaluated
greedily from lr-src's {len(starts)} evaluation starts at this seed, grasping at σ ≥ θ.
"""
    )
    report.table(
        ["budget", "transitions", "robot time (min)", "success", "training episodes by outcome"],
        [
            (
                k,
                n,
                figures["robot_time_min"][k],
                figures["success_rate"][k],
                ", ".join(f"{o} {c}" for o, c in sorted(figures["training_episodes"][k].items())),
            )
            for k, n in budgets.items()
        ],
        caption="DQN's success at multiples of NFQ's robot time",
    )
    _figure(report, figures, _nfq_points(None))
    cell.close()
    env.close()
    return figures
