"""NFQ against a modern RL peer: Stable-Baselines3's DQN on the SRC task, success vs robot time.

LR argue for NFQ by data efficiency: the SRC learned from about 35 min of robot time (LR §I,
§VI-D). This section gives SB3's DQN the same task at the same seed as ``lr-src``:

1. the same cost: σ trained exactly as ``lr-src`` trains it at this seed (its grasp-test and
   weight streams), with the same height gate (LR §VI-A);
2. the same start distribution in training (``JacoGraspEnv``'s, LR §VI-C) and NFQ's episode
   limit of 100 steps; failures as LR's virtual self-transition, the state scaled as NFQ's
   (:mod:`course_lib.lr.dqn_baseline`);
3. one DQN run of 30× NFQ's budget with the hyper-parameters tuned by ``lr-dqn-search`` (on seeds
   of its own), its Q-network kept after 1×, 3×, 10× and 30× NFQ's budget, NFQ's
   budget being the environment transitions NFQ collects (300 episodes; the offline updates
   collect none): by default the median over the committed ``lr-src`` sweep's seeds;
4. each kept network evaluated like the SRC's success figure, on the very starts ``lr-src``
   draws at this seed (seven bowl positions × 15 starts in the activation area, its "final
   starts" stream), each run ending in a real grasp test.

Over seeds: ``reproduce lr-dqn --seed K --out DIR_K`` per seed (one process each), then
:func:`write_summary` of the folders → ``course_lib/data/lr_dqn_summary.json``, which Chapter 06
loads beside the ``lr-src`` sweep's NFQ figures.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import stable_baselines3

from course_lib.core import q_mlp, seeding
from course_lib.core import threads as torch_threads
from course_lib.core.progress import bar
from course_lib.core.summary import load_summary
from course_lib.core.summary import summarise as summarise_seeds
from course_lib.core.threads import set_count as set_torch_threads
from course_lib.lr import dqn_baseline, short_range, src_protocol, success
from course_lib.lr.cell import JacoCell, JacoConfig
from course_lib.lr.dqn_protocol import (
    STREAMS,
    DQNProtocol,
    committed_tuned,
    final_starts,
    nfq_budget,
    params_of,
)
from course_lib.lr.results import DQN_SUMMARY as SUMMARY
from course_lib.reproduce import sweep
from course_lib.reproduce.report import Report

LOG = logging.getLogger(__name__)


def _key(multiple: int) -> str:
    return f"{multiple}x"


def _figure(report: Report, figures: dict, nfq: dict | None) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    points = figures["checkpoints"].values()
    ax.plot(
        [c["robot_time_min"] for c in points],
        [c["success_rate"] for c in points],
        "o-",
        label="SB3 DQN",
    )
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
        s = (summary or load_summary())["lr-src"]["figures"]
    except (FileNotFoundError, KeyError):
        return None
    seeds = [k for k, v in s["src_success_rate"]["values"].items() if v is not None]
    return {
        "minutes": [s["interaction_time_s"]["values"][k] / 60 for k in seeds],
        "success": [s["src_success_rate"]["values"][k] for k in seeds],
    }


def _predictor(cell: JacoCell, seed: int, p: DQNProtocol) -> success.SuccessPredictor:
    """σ of the comparison: the committed one, or lr-src's at this seed; with lr-src's gate."""
    if p.retrain_predictor:
        set_torch_threads(p.src.threads)  # σ's fit depends on the count: lr-src's
        predictor = src_protocol.train_predictor(cell, seed, p.src)["predictor"]
    else:
        predictor = success.load_predictor(short_range.PREDICTOR_PATH)
    if predictor.heights != src_protocol.gate(p.src):  # the committed σ stores its gate
        raise ValueError(
            f"σ's height gate {predictor.heights} is not the SRC protocol's "
            f"{src_protocol.gate(p.src)}"
        )
    return predictor


def nfq_curve(seed: int, protocol: DQNProtocol, save: Callable[[dict], Any] | None = None) -> dict:
    """NFQ's learning curve at ``seed``: NFQ trained as lr-src trains it (its protocol and its
    "q weights" and "episodes" streams) on the comparison's σ; its greedy Q-function after each
    of ``protocol.nfq_checkpoints`` episodes, and at the end lr-src's SRC (the mean of the kept
    Q-functions after the offline updates, which take no robot time), each tested on the same
    evaluation starts as DQN's. Robot time: the steps of the episodes so far."""
    p = protocol
    cell = JacoCell(render_table=False)
    predictor = _predictor(cell, seed, p)
    starts = final_starts(cell, seed, p.src)
    period = cell.config.control_period
    curve: dict[str, Any] = {"seed": seed, "points": [], "torch_threads": p.threads}

    def point(q, episodes: int, steps: int, offline: int, policy: str) -> None:
        ev = short_range.evaluate(cell, short_range.ShortRangeController(q, predictor), starts)
        curve["points"].append({
            "episodes": episodes, "offline_updates": offline, "transitions": steps,
            "robot_time_min": round(steps * period / 60, 2), "success_rate": round(ev.rate, 4),
            "policy": policy,
        })  # fmt: skip
        if save is not None:
            save(curve)
        LOG.info(f"   seed {seed}, NFQ after {episodes} episodes: success {ev.rate:.4f}")

    def after_episode(n: int, learner, log: list[dict]) -> None:
        if n in p.nfq_checkpoints:
            q = q_mlp.QFunction(q_mlp.directions_3d(), learner.q.low, learner.q.high)
            q.load_weights(learner.q.weights())
            point(q, n, sum(e["steps"] for e in log), 0, "greedy Q after this episode's update")

    streams = seeding.Streams(seed, STREAMS)
    config = replace(p.src.nfq, seed=streams.int_seed("q weights"))
    with torch_threads.count(p.threads):  # the comparison's count, not lr-src's
        result, env = short_range.train_src(
            predictor, config, seed=streams.int_seed("episodes"),
            cell_config=p.src.training_cell, after_episode=after_episode,
        )  # fmt: skip
    kept = [src_protocol.q_function(result, w) for w in result.policies]
    q = q_mlp.MeanQ(kept) if p.src.act_on_mean else kept[-1]
    steps = sum(e["steps"] for e in result.episodes)
    name = f"lr-src's SRC: mean of the last {len(kept)} Q-functions" if p.src.act_on_mean else (
        "the last Q-function")  # fmt: skip
    point(q, config.episodes, steps, config.offline_updates, name)
    curve["complete"] = True
    if save is not None:
        save(curve)
    env.close()
    cell.close()
    return curve


def train_and_evaluate(
    seed: int, protocol: DQNProtocol, save: Callable[[dict], Any] | None = None, show: bool = True
) -> dict:
    """σ, one DQN run, each kept network's success on lr-src's evaluation starts at ``seed``: the
    figures. ``save(figures)`` is called at every kept network, so a run cut short keeps those."""
    p = protocol
    budget = p.budget if p.budget is not None else nfq_budget()
    budgets = {_key(m): m * budget for m in p.multiples}
    cell = JacoCell(render_table=False)
    predictor = _predictor(cell, seed, p)
    env, base, scaling = dqn_baseline.make_env(predictor, p.src.nfq.max_steps, p.src.training_cell)
    config = replace(p.dqn, exploration_steps=round(p.exploration * budget), threads=p.threads)
    starts = final_starts(cell, seed, p.src)
    figures: dict[str, Any] = {
        "seed": seed,
        "nfq_budget_transitions": budget,
        "budget_transitions": budgets,
        "predictor": "lr-src at this seed" if p.retrain_predictor else "committed",
        "predictor_heights": list(predictor.heights or ()),
        "hyperparameter_source": p.hyperparameters,
        "tuned": params_of(p),
        "eval_starts": len(starts),
        "eval_object_positions": len(p.src.final_bowls),
        "exploration_steps": config.exploration_steps,
        "max_steps": p.src.nfq.max_steps,
        "stable_baselines3": stable_baselines3.__version__,
        "processor": sweep.processor(),
        "complete": False,
        "checkpoints": {},
        "success_rate": {},
    }
    key = {n: k for k, n in budgets.items()}
    spent = {"wall": 0.0, "cpu": 0.0}  # in evaluation
    t1, c1 = time.perf_counter(), time.process_time()

    def evaluate(n: int, q_net, episodes: dict) -> None:  # each kept network at once
        t, c = time.perf_counter(), time.process_time()
        src = short_range.ShortRangeController(dqn_baseline.DQNQ(q_net, scaling), predictor)
        ev = short_range.evaluate(cell, src, starts)
        spent["wall"] += time.perf_counter() - t
        spent["cpu"] += time.process_time() - c
        figures["success_rate"][key[n]] = round(ev.rate, 4)
        figures["checkpoints"][key[n]] = {
            "transitions": n,
            "robot_time_min": round(n * cell.config.control_period / 60, 2),
            "success_rate": round(ev.rate, 4),
            "outcomes": {o: sum(r.outcome == o for r in ev.runs) for o in short_range.OUTCOMES},
            "mean_steps": None if np.isnan(ev.mean_steps) else round(ev.mean_steps, 2),
            "training_episodes": episodes,
            "train_wall_s": round(time.perf_counter() - t1 - spent["wall"], 1),
            "train_cpu_s": round(time.process_time() - c1 - spent["cpu"], 1),
            "evaluation_cpu_s": round(time.process_time() - c, 1),
        }
        if save is not None:
            save(figures)
        LOG.info(f"   seed {seed}, {n} transitions: success {ev.rate:.4f}")

    total = max(budgets.values())
    with bar(total=total, desc=f"DQN transitions (seed {seed})", enabled=show) as transitions:
        result = dqn_baseline.train_dqn(
            env, list(budgets.values()), seeding.Streams(seed, STREAMS).int_seed("dqn"), config,
            transitions.update, evaluate,
        )  # fmt: skip
    figures.update(
        complete=True,
        hyperparameters=result.hyperparameters,
        dqn_transitions=total,
        dqn_steps_per_s=round(total / result.wall_s, 1),
        dqn_steps_per_cpu_s=round(total / result.cpu_s, 1),
        dqn_wall_s=round(result.wall_s, 1),
        dqn_cpu_s=round(result.cpu_s, 1),
        evaluation_cpu_s=round(spent["cpu"], 1),
    )
    if save is not None:
        save(figures)
    cell.close()
    env.close()
    return figures


def run(seed: int, report: Report, protocol: DQNProtocol | None = None) -> dict:
    """:func:`train_and_evaluate` at ``seed`` with ``protocol`` (None: the committed search's
    tuned hyper-parameters, :func:`course_lib.lr.dqn_protocol.committed_tuned`), reported."""
    t0 = time.perf_counter()
    p = protocol if protocol is not None else committed_tuned()
    figures = train_and_evaluate(seed, p, lambda f: _save(report, f))
    if p.nfq_checkpoints:

        def keep(curve: dict) -> None:
            figures["nfq_curve"] = curve
            _save(report, figures)

        nfq_curve(seed, p, keep)
    budget, total = figures["nfq_budget_transitions"], figures["dqn_transitions"]
    period = JacoConfig().control_period
    tuned = ", ".join(f"{k} {v:g}" for k, v in figures["tuned"].items())
    report.text(
        f"""
SB3 {stable_baselines3.__version__} DQN, hyper-parameters {p.hyperparameters} ({tuned};
ε annealed over {figures["exploration_steps"]} transitions) on JacoGraspEnv, σ
{figures["predictor"]}, height gate {figures["predictor_heights"]} m, ≤ {p.src.nfq.max_steps}
steps per episode.
NFQ's budget: {budget} transitions ({budget * period / 60:.1f} min of robot time at 100 ms).
One run of {total} transitions ({figures["dqn_wall_s"]:.0f} s wall, {figures["dqn_cpu_s"]:.0f} s
CPU, {figures["dqn_steps_per_cpu_s"]} transitions per CPU second); each kept Q-network
evaluated greedily from lr-src's {figures["eval_starts"]} evaluation starts at seed {seed},
grasping at σ ≥ θ. Total {time.perf_counter() - t0:.0f} s.
"""
    )
    report.table(
        ["budget", "transitions", "robot time (min)", "success", "training episodes by outcome"],
        [
            (
                k,
                c["transitions"],
                c["robot_time_min"],
                c["success_rate"],
                ", ".join(f"{o} {m}" for o, m in sorted(c["training_episodes"].items())),
            )
            for k, c in figures["checkpoints"].items()
        ],
        caption="DQN's success at multiples of NFQ's robot time",
    )
    _figure(report, figures, _nfq_points(None))
    return figures


RESULTS = "lr_dqn_results.json"  # one seed's figures, in the report's artifacts


def _save(report: Report, figures: dict) -> None:
    report.artifact(RESULTS).write_text(json.dumps(figures, indent=1) + "\n")


# ---------------------------------------------------------------- the committed summary


def summarise(results: Sequence[dict], command: str) -> dict:
    """Per-seed results files (``lr_dqn_results.json``) → success per budget over the seeds
    (per seed, median, min, max, the median's 95 % interval) and, where the seeds ran it, NFQ's
    learning curve the same way per checkpoint; a budget or a checkpoint a run did not reach is
    listed, never filled in."""
    if not results:
        raise ValueError("results: at least one seed's results are needed")
    budgets = results[0]["budget_transitions"]
    if any(r["budget_transitions"] != budgets for r in results):
        raise ValueError("results: the seeds were run with different budgets")
    seeds = {str(r["seed"]): r for r in results}
    period = JacoConfig().control_period
    summary = {
        "command": command,
        "processor": results[0]["processor"],
        "hyperparameter_source": results[0].get("hyperparameter_source", "SB3's defaults"),
        "nfq_budget_transitions": results[0]["nfq_budget_transitions"],
        "budgets": {
            k: {"transitions": n, "robot_time_min": round(n * period / 60, 2)}
            for k, n in budgets.items()
        },
        "success_rate": {
            k: summarise_seeds({s: r["success_rate"].get(k) for s, r in seeds.items()})
            for k in budgets
        },
        "not_reached": {
            k: [s for s, r in seeds.items() if k not in r["success_rate"]] for k in budgets
        },
        "seeds": seeds,
    }
    curves = {s: r["nfq_curve"]["points"] for s, r in seeds.items() if "nfq_curve" in r}
    if curves:
        episodes = sorted({pt["episodes"] for pts in curves.values() for pt in pts})
        at = {s: {pt["episodes"]: pt for pt in pts} for s, pts in curves.items()}
        summary["nfq_curve"] = {
            str(n): {
                field: summarise_seeds({s: at[s][n][field] if n in at[s] else None for s in seeds})
                for field in ("success_rate", "robot_time_min")
            }
            for n in episodes
        }
    return summary


def write_summary(folders: Sequence[str | Path], command: str, path: Path = SUMMARY) -> Path:
    """:func:`summarise` the seeds' report folders (``--out`` of each ``reproduce lr-dqn``)."""
    results = [json.loads((Path(f) / "artifacts" / RESULTS).read_text()) for f in folders]
    path.write_text(json.dumps(summarise(results, command), indent=1) + "\n")
    return path
