"""A fair DQN for Chapter 06: SB3's DQN tuned for the SRC task and NFQ's budget.

SB3's defaults are tuned for Atari-sized runs: they copy the target network every 10,000
transitions, more than NFQ's whole budget (about 8,100). Before DQN is compared with NFQ
(``lr-dqn``), this section tunes its hyper-parameters for this task and budget, on seeds of its
own (:data:`SEARCH_SEEDS`, disjoint from the evaluation's seeds 0–9 and from lr-src's):

1. an Optuna study (TPE sampler seeded by the run's seed) over :data:`SPACE`: target-update
   interval, learning rate, learning start, train frequency and gradient steps, batch size, and
   ε's schedule (length, in multiples of NFQ's budget, and final ε);
2. each trial one DQN run of ``3×`` NFQ's budget at one search seed (the trials cycle through
   them), scored by its greedy success on that seed's lr-src evaluation starts (each a real grasp
   test) after 1× and 3× NFQ's budget, averaged: data efficiency is what LR's claim is about;
3. the best ``confirm`` trials are re-run at the other search seeds, and the configuration with
   the best score averaged over every search seed is chosen.

The trials run ``workers`` at a time in worker processes (:func:`course_lib.core.parallel.
map_ordered`), each with one torch thread. The artifact ``lr_dqn_search.json`` holds every trial
and the choice; ``lr-dqn`` then runs the chosen values at the evaluation seeds.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from course_lib.core import parallel
from course_lib.core.progress import bar
from course_lib.lr import dqn_protocol
from course_lib.lr.dqn_protocol import nfq_budget
from course_lib.lr.results import DQN_SEARCH
from course_lib.reproduce import sweep
from course_lib.reproduce.report import Report

LOG = logging.getLogger(__name__)

SEARCH_SEEDS = (100, 101, 102)  # disjoint from the evaluation's seeds (0–9) and lr-src's
COMMAND = "python -m course_lib reproduce lr-dqn-search --update-artifacts"

# name → ("log", low, high) | ("int_log", low, high) | ("choice", values) | ("uniform", low, high)
SPACE: dict[str, tuple] = {
    "target_update_interval": ("choice", (100, 250, 500, 1000, 2000, 4000, 10000)),
    "learning_rate": ("log", 3e-5, 3e-3),
    "learning_starts": ("choice", (0, 100, 500, 1000, 2000)),
    "train_freq": ("choice", (1, 2, 4, 8)),
    "gradient_steps": ("choice", (1, 2, 4)),
    "batch_size": ("choice", (32, 64, 128, 256)),
    "exploration": ("choice", (0.05, 0.1, 0.25, 0.5, 1.0)),  # ε's schedule / NFQ's budget
    "exploration_final_eps": ("uniform", 0.01, 0.2),
}
MULTIPLES = (1, 3)  # a trial's budgets, in multiples of NFQ's


def suggest(trial) -> dict:
    """One point of :data:`SPACE` from an Optuna trial."""
    params: dict[str, Any] = {}
    for name, (kind, *args) in SPACE.items():
        if kind == "choice":
            params[name] = trial.suggest_categorical(name, list(args[0]))
        elif kind == "log":
            params[name] = trial.suggest_float(name, args[0], args[1], log=True)
        elif kind == "uniform":
            params[name] = trial.suggest_float(name, args[0], args[1])
        else:
            raise ValueError(f"SPACE[{name!r}]: unknown kind {kind!r}")
    return params


def score(success_rate: dict[str, float]) -> float:
    """A trial's score: its mean success over the budgets of :data:`MULTIPLES`."""
    return float(np.mean([success_rate[f"{m}x"] for m in MULTIPLES]))


def trial(spec: dict) -> dict:
    """One trial in a worker: ``spec`` = {"params", "seed", "budget"} → its success per budget,
    score and cost."""
    from course_lib.reproduce import lr_dqn

    logging.getLogger("course_lib").setLevel(logging.WARNING)
    t, c = time.perf_counter(), time.process_time()
    p = dqn_protocol.tuned(spec["params"], budget=spec["budget"], multiples=MULTIPLES)
    figures = lr_dqn.train_and_evaluate(spec["seed"], p, show=False)
    return {
        "seed": spec["seed"],
        "params": spec["params"],
        "success_rate": figures["success_rate"],
        "score": score(figures["success_rate"]),
        "training_episodes": figures["checkpoints"][f"{MULTIPLES[-1]}x"]["training_episodes"],
        "wall_s": round(time.perf_counter() - t, 1),
        "cpu_s": round(time.process_time() - c, 1),
    }


def search(
    seed: int,
    trials: int = 30,
    confirm: int = 3,
    workers: int | None = None,
    seeds: Sequence[int] = SEARCH_SEEDS,
    budget: int | None = None,
    save=None,
) -> dict:
    """The study: ``trials`` configurations, ``workers`` at a time, then the best ``confirm``
    re-run at the other search seeds; returns the search's record (:class:`DQNSearch`)."""
    import optuna

    if trials < 1 or confirm < 1 or confirm > trials:
        raise ValueError(f"need 1 ≤ confirm ≤ trials, got trials={trials}, confirm={confirm}")
    if not seeds:
        raise ValueError("seeds: at least one search seed is needed")
    workers = workers or parallel.default_workers()
    budget = budget if budget is not None else nfq_budget()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=10, constant_liar=True)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    t0 = time.perf_counter()
    record: dict[str, Any] = {
        "command": COMMAND,
        "processor": sweep.processor(),
        "search_seeds": list(seeds),
        "nfq_budget_transitions": budget,
        "multiples": list(MULTIPLES),
        "space": {k: list(v) for k, v in SPACE.items()},
        "sampler": f"optuna {optuna.__version__} TPESampler(seed={seed}, n_startup_trials=10)",
        "trials": [],
        "confirmation": [],
        "chosen": {},
        "wall_s": 0.0,
    }
    with bar(total=trials + confirm * (len(seeds) - 1), desc="DQN search runs") as done:
        while len(record["trials"]) < trials:
            batch = [study.ask() for _ in range(min(workers, trials - len(record["trials"])))]
            specs = [
                {"params": suggest(t), "seed": seeds[t.number % len(seeds)], "budget": budget}
                for t in batch
            ]
            for t, r in zip(batch, parallel.map_ordered(trial, specs, workers), strict=True):
                study.tell(t, r["score"])
                record["trials"].append({"number": t.number, **r})
                done.update(1)
            record["wall_s"] = round(time.perf_counter() - t0, 1)
            if save is not None:
                save(record)
        best = sorted(record["trials"], key=lambda r: -r["score"])[:confirm]
        specs = [
            {"params": b["params"], "seed": s, "budget": budget, "number": b["number"]}
            for b in best
            for s in seeds
            if s != b["seed"]
        ]
        runs = parallel.map_ordered(trial, [{k: v for k, v in s.items() if k != "number"}
                                            for s in specs], workers)  # fmt: skip
        done.update(len(runs))
    for s, r in zip(specs, runs, strict=True):
        record["confirmation"].append({"number": s["number"], **r})
    candidates = []
    for b in best:
        scores = [b["score"]] + [
            r["score"] for r in record["confirmation"] if r["number"] == b["number"]
        ]
        candidates.append({"number": b["number"], "params": b["params"], "scores": scores,
                           "mean_score": round(float(np.mean(scores)), 4)})  # fmt: skip
    record["candidates"] = candidates
    record["chosen"] = max(candidates, key=lambda c: c["mean_score"])
    record["wall_s"] = round(time.perf_counter() - t0, 1)
    if save is not None:
        save(record)
    return record


def run(seed: int, report: Report, trials: int = 30, confirm: int = 3, **kwargs) -> dict:
    """The search at ``seed`` (the sampler's), reported; the artifact is ``lr_dqn_search.json``."""
    path = report.artifact(DQN_SEARCH.name)

    def save(record: dict) -> None:
        path.write_text(json.dumps(record, indent=1) + "\n")

    record = search(seed, trials, confirm, save=save, **kwargs)
    chosen = record["chosen"]
    report.text(
        f"""
{len(record["trials"])} configurations of SB3's DQN, each one run of
{max(MULTIPLES)}× NFQ's budget ({record["nfq_budget_transitions"]} transitions) at one of the
search seeds {record["search_seeds"]}, scored by the mean greedy success after
{" and ".join(f"{m}×" for m in MULTIPLES)}; the best {confirm} re-run at every search seed.
Chosen: trial {chosen["number"]}, mean score {chosen["mean_score"]} over the search seeds.
{record["sampler"]}; {record["wall_s"]:.0f} s wall.
"""
    )
    report.table(
        ["trial", "seed", "score", *SPACE],
        [
            (
                r["number"],
                r["seed"],
                round(r["score"], 4),
                *(f"{r['params'][k]:.3g}" for k in SPACE),
            )  # fmt: skip
            for r in sorted(record["trials"], key=lambda r: -r["score"])
        ],
        caption="Every trial, best first",
    )
    return {
        "trials": len(record["trials"]),
        "best_trial_score": max(r["score"] for r in record["trials"]),
        "chosen_mean_score": chosen["mean_score"],
        "chosen": chosen["params"],
    }
