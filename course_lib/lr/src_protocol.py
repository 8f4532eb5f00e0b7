"""LR §VI's short-range experiment: σ from grasp tests, LR's policy selection, the final
evaluation and the Fig. 5 failure map, with the sizes of :class:`SRCProtocol`.

1. 189 real grasp tests over the hand camera's view train σ (2–30–1, Rprop 1000 epochs,
   LR §VI-B); ours: σ is the mean of five such nets from different initial weights, so that no
   single net's thin strips of σ ≥ θ round isolated successes become goals; then 150 more
   tests where that σ ≥ 0.5 and a refit on all (``success.fit_checked``), because the SRC
   grasps at the edge of σ ≥ θ, where uniform tests are thin; ``heldout`` fresh uniform tests
   measure its accuracy and the precision of σ ≥ θ.
2. NFQ on ``JacoGraspEnv`` with c(s') from σ (LR §VI-A; ``short_range.train_src``): 300
   alternating greedy / ε-greedy episodes, one update after each, then 1000 offline updates
   (LR §VI-C); episodes last at most 10 s (100 steps; LR do not say). Ours: each update adds
   Riedmiller 2005's hint-to-goal patterns (the last 50 goal states, every action, target 0);
   each Q_{k+1} is fitted from the initial weights, since warm-started fits let the weights grow
   until Q ties over the actions; σ's verdict counts only with the tool at the grasp tests'
   heights (8–12 cm), as the goal in training and as the grasp signal, because the same image
   point means another place on the rim at another height, and the tool moves only within those
   heights (``env.hold_height``), so the goal region has no face at a height the Q-MLP must
   learn; the episodes place the bowl uniformly within ±15 cm, where LR use three positions
   15 cm apart, because the Q-MLP does not carry the policy over to the positions between them
   at every seed.
3. Selection (LR §VI-C,D): each kept policy from the same 10 starts with the bowl central,
   real grasp test at the end, aborted at its first failure; the candidates (all 10 grasped, or
   else the three best) are tested with the bowl displaced up to ±15 cm, and the best is LR's
   choice. Ours: the SRC acts on the mean Q of all the kept policies (``nfq.MeanQ``), because
   single policies swing between iterations. Both are evaluated on the same fresh starts inside
   the activation area over seven bowl positions; the SRC is mapped from a grid of starts
   relative to the bowl (Fig. 5).

:mod:`course_lib.reproduce.lr_src` runs these steps in order and writes the report section.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from course_lib.core import nfq, parallel, q_mlp, seeding, validate
from course_lib.core.progress import bar as progress
from course_lib.core.threads import set_count as set_torch_threads
from course_lib.lr import short_range, success
from course_lib.lr.activation import in_activation_area
from course_lib.lr.cell import JacoCell, JacoConfig

# The experiment's random streams (course_lib.core.seeding); each draw has its own.
STREAMS = {
    "grasp tests": 1,  # the predictor's training and held-out tests
    "selection": 3,  # starts of LR's policy selection
    "final starts": 4,  # starts of the final evaluation
    "predictor weights": 5,  # initial weights of σ's nets
    "q weights": 6,  # initial weights of the Q-MLP
    "episodes": 7,  # the NFQ episodes' start poses and exploration
    "checked tests": 8,  # grasp tests where the first fit of σ claims success
}


@dataclass(frozen=True)
class SRCProtocol:
    """The protocol's sizes; LR §VI's where the paper gives them."""

    # LR §VI-A,B; ours: 5 nets, and 150 more tests where the first fit's σ ≥ 0.5
    predictor: success.SuccessConfig = success.SuccessConfig(ensemble=5, checks=150)
    # LR §VI-C; ≤ 100 steps = 10 s per episode (ours: far starts can still reach a zone);
    # Riedmiller 2005's hint-to-goal with the last 50 goal states; each Q fitted from the
    # initial weights (ours: warm starts saturate the net)
    nfq: nfq.NFQConfig = nfq.NFQConfig(
        max_steps=100, hint_to_goal=50, fresh_fit=True, keep_policies=20
    )
    heights: tuple[float, float] = (0.08, 0.12)  # m: grasp-test heights around the 10 cm start
    gate_heights: bool = True  # ours: σ counts, and the SRC moves, only at ``heights``
    # ours: NFQ's episodes place the bowl uniformly within ±15 cm, not at LR §VI-C's three
    # positions 15 cm apart: the Q-MLP does not carry the policy over to the positions between
    # them at every seed
    train_bowl_uniform: bool = True
    selection_starts: int = 10  # LR §VI-C: starts per kept policy, bowl central
    displaced: tuple[float, ...] = (-0.15, -0.10, -0.05, 0.05, 0.10, 0.15)  # m, LR §VI-D
    displaced_starts: int = 10  # LR §VI-D: starts per displaced bowl position
    final_bowls: tuple[float, ...] = (-0.15, -0.10, -0.05, 0.0, 0.05, 0.10, 0.15)  # m
    final_starts: int = 15  # per final bowl position (105 starts in all)
    map_dx: tuple[float, ...] = tuple(np.round(np.linspace(-0.12, 0.12, 9), 4))  # m, Fig. 5
    map_dy: tuple[float, ...] = tuple(np.round(np.linspace(-0.09, 0.09, 7), 4))  # m
    map_bowls: tuple[float, ...] = (-0.05, 0.0, 0.05)  # m: bowl positions of the Fig. 5 grid
    selected_from: int = 10  # LR §VI-C: the selection tests the last 10 kept policies
    # ours: the SRC acts on the mean Q of all kept policies (nfq.MeanQ, the last 20), not on the
    # one LR's selection picks, because single policies swing from one NFQ iteration to the next
    act_on_mean: bool = True
    # torch threads (ours): the figures depend on the count (summation order), so it is part of
    # the protocol
    threads: int = 2

    @property
    def training_cell(self) -> JacoConfig:
        """The cell config of NFQ's episodes (and of DQN's, its peer): the bowl as set above."""
        return JacoConfig(bowl_uniform=self.train_bowl_uniform)

    def __post_init__(self) -> None:
        if not isinstance(self.predictor, success.SuccessConfig):
            raise validate.ArgumentTypeError(
                f"predictor must be a success.SuccessConfig, got {self.predictor!r}"
            )
        if not isinstance(self.nfq, nfq.NFQConfig):
            raise validate.ArgumentTypeError(f"nfq must be an nfq.NFQConfig, got {self.nfq!r}")
        for name in ("selection_starts", "displaced_starts", "final_starts", "threads"):
            validate.count(getattr(self, name), name, low=1)
        validate.count(
            self.selected_from,
            "selected_from (1 … nfq.keep_policies)",
            low=1,
            high=self.nfq.keep_policies,
        )
        success.check_heights(self.heights)
        for name in ("gate_heights", "train_bowl_uniform", "act_on_mean"):
            validate.flag(getattr(self, name), name)
        reach = JacoConfig.bowl_range  # m: bowl positions within the cell's ±15 cm
        validate.reals(self.displaced, "displaced (m)", None, low=-reach, high=reach)
        for name in ("final_bowls", "map_bowls"):
            validate.reals(
                getattr(self, name), f"{name} (m)", None, low=-reach, high=reach, min_length=1
            )
        for name in ("map_dx", "map_dy"):
            validate.reals(getattr(self, name), f"{name} (m)", None, min_length=1)


def gate(p: SRCProtocol) -> tuple[float, float] | None:
    """The τ_z range where σ's verdict counts (the grasp tests' heights), or None."""
    return p.heights if p.gate_heights else None


def train_predictor(cell: JacoCell, seed: int, protocol: SRCProtocol) -> dict:
    """Step 1: grasp tests, σ (with its height gate, :func:`gate`), and its held-out figures."""
    streams = seeding.Streams(seed, STREAMS)
    rng = streams.rng("grasp tests")
    config = dataclasses.replace(protocol.predictor, seed=streams.int_seed("predictor weights"))
    h = protocol.heights
    checked = streams.rng("checked tests")

    def collect(n: int, accept) -> success.GraspTests:
        draws = rng if accept is None else checked
        return success.collect_grasp_tests(
            cell, n, draws, heights=h, progress=progress, accept=accept
        )

    predictor, train, history = success.fit_checked(config, collect, gate(protocol))
    held = success.collect_grasp_tests(cell, config.heldout, rng, heights=h, progress=progress)
    sigma = predictor(held.points)
    precision, recall = success.precision_recall(sigma, held.success, config.threshold)
    return {
        "predictor": predictor,
        "train": train,
        "held": held,
        "history": history,
        "accuracy": success.accuracy(sigma, held.success),
        "precision": precision,
        "recall": recall,
    }


def select_policy(cell, result: nfq.TrainingResult, predictor, seed: int, p: SRCProtocol):
    """Step 3 (LR §VI-C,D): the selection table, LR's chosen policy and its index."""
    rng = seeding.Streams(seed, STREAMS).rng("selection")
    central = [
        (t, (0.0, 0.0)) for t in short_range.start_poses(cell, (0.0, 0.0), p.selection_starts, rng)
    ]
    displaced = [
        (t, (x, 0.0))
        for x in p.displaced
        for t in short_range.start_poses(cell, (x, 0.0), p.displaced_starts, rng)
    ]
    policies = [q_function(result, w) for w in result.policies[-p.selected_from :]]
    table = []
    for i, q in enumerate(progress(policies, desc="policy selection")):
        controller = short_range.ShortRangeController(q, predictor)
        ev = short_range.evaluate(cell, controller, central, abort_on_failure=True)
        table.append({"policy": i, "central_successes": ev.successes, "tested": len(ev.runs)})
    full = [row for row in table if row["central_successes"] == p.selection_starts]
    candidates = full or sorted(table, key=lambda r: (-r["central_successes"], -r["policy"]))[:3]
    for row in progress(candidates, desc="displaced bowl"):
        controller = short_range.ShortRangeController(policies[row["policy"]], predictor)
        ev = short_range.evaluate(cell, controller, displaced)
        row["displaced_successes"], row["displaced_tested"] = ev.successes, len(ev.runs)
        row["displaced_mean_steps"] = ev.mean_steps
    best = max(
        candidates,
        key=lambda r: (
            r["central_successes"] + r["displaced_successes"],
            -r["displaced_mean_steps"],
        ),
    )
    chosen = policies[best["policy"]]
    return {"table": table, "best": best["policy"], "all_success": len(full), "policy": chosen}


def q_function(result: nfq.TrainingResult, weights: dict) -> q_mlp.QFunction:
    """A kept policy's weights as a Q-function with the learner's actions and state scaling."""
    q = q_mlp.QFunction(q_mlp.directions_3d(), result.learner.q.low, result.learner.q.high)
    q.load_weights(weights)
    return q


def failure_map(cell, controller, p: SRCProtocol) -> dict:
    """Fig. 5: failed grasps from a grid of starts relative to the bowl, over ``map_bowls``."""
    failures = np.zeros((len(p.map_dy), len(p.map_dx)), int)
    active = np.zeros_like(failures, bool)
    cells = [
        (i, j, bx) for i in range(len(p.map_dy)) for j in range(len(p.map_dx)) for bx in p.map_bowls
    ]
    starts = [
        ((bx + p.map_dx[j], p.map_dy[i], cell.config.start_height), (bx, 0.0)) for i, j, bx in cells
    ]
    runs = evaluate(cell, controller, starts, "Fig. 5 grid").runs
    for (i, j, bx), run in zip(cells, runs, strict=True):
        failures[i, j] += not run.success
        if (
            bx == p.map_bowls[len(p.map_bowls) // 2]
            and run.hand.size
            and np.all(np.isfinite(run.hand[0]))
        ):
            active[i, j] = in_activation_area(run.hand[0])
    return {"dx": p.map_dx, "dy": p.map_dy, "failures": failures, "active": active}


def evaluate(
    cell, controller, starts, desc: str, workers: int | None = None
) -> short_range.Evaluation:
    """:func:`course_lib.lr.short_range.evaluate` (without abort) on ``workers`` processes, each
    with a cell of this config, a copy of the controller and its share of this process's torch
    threads (:func:`~course_lib.core.parallel.thread_share`; the networks' products of a few rows
    run on one thread at any count): the runs start from a reset each, so they are the serial
    ones, in order."""
    starts = [(np.asarray(t, float), np.asarray(b, float)) for t, b in starts]
    workers = parallel.default_workers() if workers is None else workers
    if workers == 1:
        return short_range.evaluate(
            cell, controller, starts, progress=lambda r: progress(r, desc=desc)
        )
    runs = parallel.map_ordered(
        _worker_run,
        starts,
        workers,
        initializer=_open_worker,
        initargs=(
            cell.config,
            cell.render_table,
            controller,
            parallel.thread_share(torch.get_num_threads(), workers),
        ),
        progress=lambda r, **kw: progress(r, desc=desc, **kw),
    )
    return short_range.Evaluation(runs, [b for _, b in starts], [t for t, _ in starts])


_WORKER: dict = {}  # an evaluation worker's cell and controller


def _open_worker(config, render_table: bool, controller, threads: int) -> None:
    set_torch_threads(threads)
    _WORKER.update(cell=JacoCell(config, render_table), controller=controller)


def _worker_run(start) -> short_range.SRCRun:
    return short_range.run_src(_WORKER["cell"], _WORKER["controller"], *start)
