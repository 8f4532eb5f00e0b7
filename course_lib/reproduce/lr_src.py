"""LR §VI at full size: the grasp-success predictor, then the NFQ short-range controller.

1. 189 real grasp tests over the hand camera's view train σ (2–30–1, Rprop 1000 epochs,
   LR §VI-B); ours: σ is the mean of five such nets from different initial weights, so that no
   single net's thin strips of σ ≥ θ round isolated successes become goals; then 150 more
   tests where that σ ≥ 0.5 and a refit on all (``success.fit_checked``), because the SRC
   grasps at the edge of σ ≥ θ, where uniform tests are thin; ``heldout`` fresh uniform tests
   measure its accuracy and the precision of σ ≥ θ.
2. NFQ on ``JacoGraspEnv`` with c(s') from σ (LR §VI-A): 300 alternating greedy / ε-greedy
   episodes, one update after each, then 1000 offline updates (LR §VI-C); episodes last at most
   10 s (100 steps; LR do not say). Ours: each update adds Riedmiller 2005's hint-to-goal
   patterns (the last 50 goal states, every action, target 0); each Q_{k+1} is fitted from the
   initial weights, since warm-started fits let the weights grow until Q ties over the actions;
   σ's verdict counts only with the tool at the grasp tests' heights (8–12 cm), as the goal in
   training and as the grasp signal, because the same image point means another place on the
   rim at another height, and the tool moves only within those heights (``env.hold_height``),
   so the goal region has no face at a height the Q-MLP must learn; the episodes place the
   bowl uniformly within ±15 cm, where LR use three positions 15 cm apart, because the Q-MLP
   does not carry the policy over to the positions between them at every seed.
3. Selection (LR §VI-C,D): each kept policy from the same 10 starts with the bowl central,
   real grasp test at the end, aborted at its first failure; the candidates (all 10 grasped, or
   else the three best) are tested with the bowl displaced up to ±15 cm, and the best is LR's
   choice. Ours: the SRC acts on the mean Q of all the kept policies (``nfq.MeanQ``), because
   single policies swing between iterations. Both are evaluated on the same fresh starts inside
   the activation area over seven bowl positions; the SRC is mapped from a grid of starts
   relative to the bowl (Fig. 5).

Artifacts (``<out>/artifacts/``, or ``course_lib/data/`` with ``--update-artifacts``):
``lr_grasp_tests.npz``, ``lr_predictor.npz``, ``lr_src_policy.npz``, ``lr_src_results.json``.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import sys
import time
from dataclasses import dataclass

import mujoco
import numpy as np
import torch
from tqdm import tqdm

from course_lib.core import nfq, parallel, paths, seeding
from course_lib.lr import short_range, success
from course_lib.lr.activation import in_activation_area
from course_lib.lr.cell import JacoCell, JacoConfig
from course_lib.reproduce.report import Report

COMMAND = "python -m course_lib reproduce lr-src"
TESTS_FILE = paths.DATA / "lr_grasp_tests.npz"
RESULTS_FILE = paths.DATA / "lr_src_results.json"
# The section's random streams (course_lib.core.seeding); each draw has its own.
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

    def __post_init__(self) -> None:
        for name in ("selection_starts", "displaced_starts", "final_starts", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be ≥ 1, got {getattr(self, name)}")
        if not 1 <= self.selected_from <= self.nfq.keep_policies:
            raise ValueError(
                f"selected_from must lie in 1 … nfq.keep_policies, got {self.selected_from}"
            )
        success.check_heights(self.heights)
        if not (self.final_bowls and self.map_bowls and self.map_dx and self.map_dy):
            raise ValueError("final_bowls, map_bowls, map_dx and map_dy must not be empty")


def _tqdm(iterable=None, **kw):
    return tqdm(iterable, file=sys.stderr, mininterval=2.0, **kw)


def versions(seed: int) -> dict:
    return {
        "seed": seed,
        "command": COMMAND,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }


def _gate(p: SRCProtocol) -> tuple[float, float] | None:
    """The τ_z range where σ's verdict counts (the grasp tests' heights), or None."""
    return p.heights if p.gate_heights else None


def train_predictor(cell: JacoCell, seed: int, protocol: SRCProtocol) -> dict:
    """Step 1: grasp tests, σ, and its held-out figures."""
    streams = seeding.Streams(seed, STREAMS)
    rng = streams.rng("grasp tests")
    config = dataclasses.replace(protocol.predictor, seed=streams.int_seed("predictor weights"))
    h = protocol.heights
    checked = streams.rng("checked tests")

    def collect(n: int, accept) -> success.GraspTests:
        draws = rng if accept is None else checked
        return success.collect_grasp_tests(cell, n, draws, heights=h, progress=_tqdm, accept=accept)

    predictor, train, history = success.fit_checked(config, collect)
    held = success.collect_grasp_tests(cell, config.heldout, rng, heights=h, progress=_tqdm)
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
    policies = [_q_function(result, w) for w in result.policies[-p.selected_from :]]
    table = []
    for i, q in enumerate(_tqdm(policies, desc="policy selection")):
        controller = short_range.ShortRangeController(q, predictor)
        ev = short_range.evaluate(cell, controller, central, abort_on_failure=True)
        table.append({"policy": i, "central_successes": ev.successes, "tested": len(ev.runs)})
    full = [row for row in table if row["central_successes"] == p.selection_starts]
    candidates = full or sorted(table, key=lambda r: (-r["central_successes"], -r["policy"]))[:3]
    for row in _tqdm(candidates, desc="displaced bowl"):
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


def _q_function(result: nfq.TrainingResult, weights: dict) -> nfq.QFunction:
    """A kept policy's weights as a Q-function with the learner's actions and state scaling."""
    q = nfq.QFunction(nfq.directions_3d(), result.learner.q.low, result.learner.q.high)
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
    with a cell of this config, a copy of the controller and this process's torch thread count:
    the runs start from a reset each, so they are the serial ones, in order."""
    starts = [(np.asarray(t, float), np.asarray(b, float)) for t, b in starts]
    workers = parallel.default_workers() if workers is None else workers
    if workers == 1:
        return short_range.evaluate(
            cell, controller, starts, progress=lambda r: _tqdm(r, desc=desc)
        )
    runs = parallel.map_ordered(
        _worker_run,
        starts,
        workers,
        initializer=_open_worker,
        initargs=(cell.config, cell.render_table, controller, torch.get_num_threads()),
        progress=lambda r, **kw: _tqdm(r, desc=desc, **kw),
    )
    return short_range.Evaluation(runs, [b for _, b in starts], [t for t, _ in starts])


_WORKER: dict = {}  # an evaluation worker's cell and controller


def _open_worker(config, render_table: bool, controller, threads: int) -> None:
    torch.set_num_threads(threads)
    _WORKER.update(cell=JacoCell(config, render_table), controller=controller)


def _worker_run(start) -> short_range.SRCRun:
    return short_range.run_src(_WORKER["cell"], _WORKER["controller"], *start)


def _figures(report: Report, pred: dict, result, fmap: dict, traj, n_bowls: int) -> None:
    import matplotlib.pyplot as plt

    axis, _, sigma = success.success_map(pred["predictor"], 81)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    im = ax[0].pcolormesh(axis, axis, sigma, vmin=0, vmax=1, cmap="RdYlGn", shading="auto")
    ax[0].contour(axis, axis, sigma, [pred["predictor"].config.threshold], colors="k")
    tr = pred["train"]
    ax[0].scatter(*tr.points[tr.success].T, s=8, c="k", marker="+", label="grasped")
    ax[0].scatter(*tr.points[~tr.success].T, s=4, c="grey", label="failed")
    ax[0].set(xlabel="ι_x^H", ylabel="ι_y^H", title="σ and the 0.95 contour (cf. LR Fig. 3)")
    ax[0].invert_yaxis()
    ax[0].legend(loc="lower right", fontsize=7)
    fig.colorbar(im, ax=ax[0], label="σ")
    ax[1].semilogy(pred["history"])
    ax[1].set(xlabel="Rprop epoch", ylabel="training MSE", title="predictor training")
    report.figure(fig, "predictor", "Success predictor over the hand image (cf. LR Fig. 3)")

    fig, ax = plt.subplots(figsize=(6, 4.5))
    dx, dy = 100 * np.asarray(fmap["dx"]), 100 * np.asarray(fmap["dy"])
    im = ax.pcolormesh(dx, dy, fmap["failures"], cmap="Reds", vmin=0, vmax=n_bowls)
    ax.contourf(dx, dy, fmap["active"].astype(float), [0.5, 1.5], colors="none", hatches=["//"])
    ax.contour(dx, dy, fmap["active"].astype(float), [0.5], colors="b")
    fig.colorbar(im, ax=ax, label=f"failed grasps (of {n_bowls} bowl positions)")
    ax.set(
        xlabel="start x − bowl x (cm)",
        ylabel="start y − bowl y (cm)",
        title="Failed grasps by start (hatched: activation area |ι^H| ≤ 0.9)",
    )
    report.figure(fig, "fig5", "Failed grasps of the SRC by start (cf. LR Fig. 5)")

    fig, ax = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    steps = [e["steps"] for e in result.episodes]
    goal = np.array([e["outcome"] == nfq.GOAL for e in result.episodes], float)
    k = 10
    ax[0].plot(np.convolve(goal, np.ones(k) / k, "valid"))
    ax[0].set(xlabel="episode", ylabel=f"goal reached (mean of {k})", title="NFQ interaction")
    ax0b = ax[0].twinx()
    ax0b.plot(steps, ".", ms=2, c="grey")
    ax0b.set_ylabel("steps per episode")
    for run in traj:
        ax[1].plot(*run.hand.T, "-", lw=1)
        ax[1].plot(*run.hand[0], "o", ms=3)
    ax[1].contour(axis, axis, sigma, [pred["predictor"].config.threshold], colors="k")
    ax[1].set(xlim=(-1, 1), ylim=(1, -1), xlabel="ι_x^H", ylabel="ι_y^H")
    ax[1].set_title("the SRC: paths of the bowl in the hand image")
    report.figure(fig, "training", "NFQ episodes and SRC trajectories in the hand image")


def run(seed: int, report: Report, protocol: SRCProtocol = SRCProtocol()) -> dict:
    """The whole protocol; writes the artifacts and the report section, returns the figures."""
    t0 = time.perf_counter()
    p = protocol
    torch.set_num_threads(p.threads)
    meta = {**versions(seed), "torch_threads": p.threads}
    cell = JacoCell(render_table=False)
    pred = train_predictor(cell, seed, p)
    predictor = pred["predictor"]
    predictor.heights = _gate(p)
    cfg = pred["predictor"].config
    predictor.save(
        report.artifact(short_range.PREDICTOR_PATH.name),
        {
            **meta,
            "heldout_accuracy": pred["accuracy"],
            "heldout_precision": pred["precision"],
        },
    )
    success.save_grasp_tests(report.artifact(TESTS_FILE.name), pred["train"], pred["held"], meta)
    t_pred = time.perf_counter()

    streams = seeding.Streams(seed, STREAMS)
    config = dataclasses.replace(p.nfq, seed=streams.int_seed("q weights"))
    result, env = short_range.train_src(
        predictor,
        config,
        seed=streams.int_seed("episodes"),
        progress=_tqdm,
        cell_config=JacoConfig(bowl_uniform=p.train_bowl_uniform),
    )
    t_nfq = time.perf_counter()

    sel = select_policy(cell, result, predictor, seed, p)
    single = sel["policy"]
    q = nfq.MeanQ([_q_function(result, w) for w in result.policies]) if p.act_on_mean else single
    controller = short_range.ShortRangeController(q, predictor)
    rng = streams.rng("final starts")
    finals = [
        (t, (x, 0.0))
        for x in p.final_bowls
        for t in short_range.start_poses(cell, (x, 0.0), p.final_starts, rng)
    ]
    final = evaluate(cell, controller, finals, "final")
    single_final = final  # LR's choice, one policy, on the same starts
    if p.act_on_mean:
        lr_choice = short_range.ShortRangeController(single, predictor)
        single_final = evaluate(cell, lr_choice, finals, "LR")
    fmap = failure_map(cell, controller, p)
    t_eval = time.perf_counter()

    interaction = sum(e["steps"] for e in result.episodes) * cell.config.control_period
    figures = {
        "predictor_samples": len(pred["train"]),
        "predictor_heldout_samples": len(pred["held"]),
        "predictor_heldout_accuracy": round(pred["accuracy"], 4),
        "predictor_precision_at_threshold": round(pred["precision"], 4),
        "predictor_recall_at_threshold": round(pred["recall"], 4),
        "predictor_threshold": cfg.threshold,
        "nfq_episodes": config.episodes,
        "nfq_offline_updates": config.offline_updates,
        "nfq_updates": result.learner.updates,
        "nfq_transitions": len(result.transitions),
        "policies_all_success": sel["all_success"],
        "best_policy": sel["best"],
        "src_policy": f"mean of the last {len(result.policies)}" if p.act_on_mean else "best",
        "src_success_rate": round(final.rate, 4),
        "src_success_rate_best_policy": round(single_final.rate, 4),
        "src_eval_starts": len(final.runs),
        "src_eval_object_positions": len(p.final_bowls),
        "src_mean_steps": None if np.isnan(final.mean_steps) else round(final.mean_steps, 2),
        "src_outcomes": {o: sum(r.outcome == o for r in final.runs) for o in short_range.OUTCOMES},
        "fig5_failures_in_activation_area": int(fmap["failures"][fmap["active"]].sum()),
        "fig5_starts_in_activation_area": int(fmap["active"].sum() * len(p.map_bowls)),
        "interaction_time_s": round(interaction, 1),
        "predictor_interaction_s": round(pred["train"].sim_time + pred["held"].sim_time, 1),
        "predictor_seconds": round(t_pred - t0, 1),
        "nfq_seconds": round(t_nfq - t_pred, 1),
        "evaluation_seconds": round(t_eval - t_nfq, 1),
    }
    meta_policy = {**meta, "policy": figures["src_policy"], "lr_selection_index": sel["best"]}
    meta_policy["nfq_config"] = nfq.config_dict(config)
    meta_policy["src_success_rate"] = figures["src_success_rate"]
    nfq.save_policy(report.artifact(short_range.POLICY_PATH.name), q, meta_policy)
    traj = [r for r in final.runs if r.success][:8]
    report.artifact(RESULTS_FILE.name).write_text(
        json.dumps(
            {
                "figures": figures,
                "metadata": meta,
                "selection": sel["table"],
                "predictor_history": [round(float(h), 7) for h in pred["history"]],
                "episodes": result.episodes,
                "final": [
                    {
                        "start": [round(float(v), 4) for v in st],
                        "bowl": [round(float(v), 4) for v in b],
                        "outcome": r.outcome,
                        "steps": r.steps,
                    }
                    for st, b, r in zip(final.starts, final.bowls, final.runs, strict=True)
                ],
                "final_best_policy": [r.outcome for r in single_final.runs],
                "trajectories": [np.round(r.hand, 4).tolist() for r in traj],
                "fig5": {k: np.asarray(v).tolist() for k, v in fmap.items()},
            },
            indent=1,
        )
    )
    report.text(
        f"""
{len(pred["train"])} real grasp tests (tool {p.heights[0]}–{p.heights[1]} m above the table,
uniform offsets within ±15 × ±12 cm of the bowl, {cfg.checks} of them kept only where a first
fit's σ ≥ {cfg.check_level}) trained the predictor, the mean of
{cfg.ensemble} 2–30–1 nets (Rprop, {cfg.epochs} epochs each); {len(pred["held"])} fresh tests
measured it. NFQ ran {config.episodes} alternating greedy /
ε-greedy episodes (ε = {config.epsilon}, ≤ {config.max_steps} steps of 100 ms) with one update
each, then {config.offline_updates} offline updates on {len(result.transitions)} transitions;
the last {p.selected_from} policies were tested as in LR §VI-C,D, and the SRC acts on
{figures["src_policy"]} (LR: the best one). σ's verdict (goal and grasp
signal) counted only at tool heights {_gate(p) or "any"} m. Time: predictor
{figures["predictor_seconds"]} s, NFQ {figures["nfq_seconds"]} s, evaluation
{figures["evaluation_seconds"]} s.
"""
    )
    _figures(report, pred, result, fmap, traj, len(p.map_bowls))
    report.table(
        ["policy", "central successes (of tested)", "displaced successes"],
        [
            (
                r["policy"],
                f"{r['central_successes']} / {r['tested']}",
                f"{r.get('displaced_successes', '–')} / {r.get('displaced_tested', '–')}",
            )
            for r in sel["table"]
        ],
        caption="Policy selection (LR §VI-C,D): the last 10 policies",
    )
    report.table(
        ["figure", "ours", "LR"],
        [
            ("grasp tests for σ", figures["predictor_samples"], 189),
            ("held-out accuracy", figures["predictor_heldout_accuracy"], "–"),
            ("precision of σ ≥ 0.95", figures["predictor_precision_at_threshold"], "–"),
            ("policies grasping from all 10 starts", figures["policies_all_success"], "3 of 10"),
            ("SRC success rate (activation area)", figures["src_success_rate"], "all starts"),
            ("… with LR's choice of one policy", figures["src_success_rate_best_policy"], "–"),
            ("robot time in training (s)", figures["interaction_time_s"], "35 min"),
        ],
        caption="Headline figures beside LR §VI-D's",
    )
    cell.close()
    env.close()
    return figures


def load_results(path=RESULTS_FILE) -> dict:
    """The committed results of ``reproduce lr-src`` (figures, tables, maps, trajectories)."""
    return json.loads(path.read_text())
