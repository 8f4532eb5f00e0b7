"""LR §VI at full size (Chapters 05–06): the grasp-success predictor, then the NFQ short-range
controller, its selection and evaluation; the steps and their sizes are
:mod:`course_lib.lr.src_protocol`'s (``SRCProtocol`` is importable from here too). This module runs
them in order and writes the report section.

Artifacts (``<out>/artifacts/``, or ``course_lib/data/`` with ``--update-artifacts``):
``lr_grasp_tests.npz``, ``lr_predictor.npz``, ``lr_src_policy.npz``, ``lr_src_results.json``.
"""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np

from course_lib.core import artifacts, nfq, papers, q_mlp, saved_policies, seeding
from course_lib.core.threads import set_count as set_torch_threads
from course_lib.lr import short_range, success
from course_lib.lr.cell import JacoCell
from course_lib.lr.results import GRASP_TESTS as TESTS_FILE
from course_lib.lr.results import SRC_COMMAND as COMMAND
from course_lib.lr.results import SRC_RESULTS as RESULTS_FILE
from course_lib.lr.results import SRCFigures
from course_lib.lr.src_protocol import (
    STREAMS,
    SRCProtocol,
    evaluate,
    failure_map,
    gate,
    progress,
    q_function,
    select_policy,
    train_predictor,
)
from course_lib.reproduce.report import Report


def versions(seed: int) -> dict:
    """The artifacts' provenance, flat (Chapters 05–06 read ``meta["torch"]``, and append
    ``--seed`` to ``command`` themselves); the versions from :func:`core.artifacts.versions`."""
    return {"seed": seed, "command": COMMAND, **artifacts.versions("torch", "mujoco", "numpy")}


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


def run(seed: int, report: Report, protocol: SRCProtocol = SRCProtocol()) -> SRCFigures:
    """The whole protocol; writes the artifacts and the report section, returns the figures."""
    t0 = time.perf_counter()
    p = protocol
    set_torch_threads(p.threads)
    meta = {**versions(seed), "torch_threads": p.threads}
    cell = JacoCell(render_table=False)
    pred = train_predictor(cell, seed, p)
    predictor = pred["predictor"]
    _save_predictor(report, pred, meta)
    t_pred = time.perf_counter()
    config, result, env = _train(predictor, seed, p)
    t_nfq = time.perf_counter()
    ev = _evaluate(cell, result, predictor, seed, p)
    seconds = (t_pred - t0, t_nfq - t_pred, time.perf_counter() - t_nfq)
    figures = _headline(pred, config, result, ev, p, cell.config.control_period, seconds)
    traj = _save_results(report, meta, figures, pred, config, result, ev)
    _text(report, p, pred, config, result, figures, ev, traj)
    cell.close()
    env.close()
    return figures


def _save_predictor(report: Report, pred: dict, meta: dict) -> None:
    """σ and its grasp tests, into the report's artifacts."""
    predictor = pred["predictor"]
    predictor.save(
        report.artifact(short_range.PREDICTOR_PATH.name),
        {
            **meta,
            "heldout_accuracy": pred["accuracy"],
            "heldout_precision": pred["precision"],
        },
    )
    success.save_grasp_tests(report.artifact(TESTS_FILE.name), pred["train"], pred["held"], meta)


def _train(predictor: success.SuccessPredictor, seed: int, p: SRCProtocol):
    """Step 2: NFQ's episodes and offline updates on σ's cost (LR §VI-C)."""
    streams = seeding.Streams(seed, STREAMS)
    config = dataclasses.replace(p.nfq, seed=streams.int_seed("q weights"))
    result, env = short_range.train_src(
        predictor,
        config,
        seed=streams.int_seed("episodes"),
        progress=progress,
        cell_config=p.training_cell,
    )
    return config, result, env


def _evaluate(
    cell: JacoCell, result, predictor: success.SuccessPredictor, seed: int, p: SRCProtocol
):
    """Steps 3–4: LR's selection, the SRC on fresh starts, and Fig. 5's map."""
    streams = seeding.Streams(seed, STREAMS)
    sel = select_policy(cell, result, predictor, seed, p)
    single = sel["policy"]
    q = q_mlp.MeanQ([q_function(result, w) for w in result.policies]) if p.act_on_mean else single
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
    return {"sel": sel, "q": q, "final": final, "single_final": single_final, "fmap": fmap}


def _headline(
    pred: dict, config, result, ev: dict, p: SRCProtocol, period: float, seconds
) -> SRCFigures:
    """The section's figures (the sweep's headlines among them)."""
    sel, final, single_final, fmap = ev["sel"], ev["final"], ev["single_final"], ev["fmap"]
    cfg = pred["predictor"].config
    interaction = sum(e["steps"] for e in result.episodes) * period
    figures: SRCFigures = {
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
        "predictor_seconds": round(seconds[0], 1),
        "nfq_seconds": round(seconds[1], 1),
        "evaluation_seconds": round(seconds[2], 1),
    }
    return figures


def _save_results(
    report: Report, meta: dict, figures: SRCFigures, pred: dict, config, result, ev: dict
):
    """The SRC's policy and the results file; returns the trajectories shown."""
    sel, q, final, single_final, fmap = (
        ev[k] for k in ("sel", "q", "final", "single_final", "fmap")
    )
    meta_policy = {**meta, "policy": figures["src_policy"], "lr_selection_index": sel["best"]}
    meta_policy["nfq_config"] = nfq.config_dict(config)
    meta_policy["src_success_rate"] = figures["src_success_rate"]
    saved_policies.save_policy(report.artifact(short_range.POLICY_PATH.name), q, meta_policy)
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
    return traj


def _text(
    report: Report, p: SRCProtocol, pred: dict, config, result, figures: SRCFigures, ev, traj
):
    """The report section's text, figures and tables."""
    cfg = pred["predictor"].config
    sel, fmap = ev["sel"], ev["fmap"]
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
signal) counted only at tool heights {gate(p) or "any"} m. Time: predictor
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
            ("grasp tests for σ", figures["predictor_samples"], papers.LR["grasp_tests"]),
            ("held-out accuracy", figures["predictor_heldout_accuracy"], "–"),
            ("precision of σ ≥ 0.95", figures["predictor_precision_at_threshold"], "–"),
            ("policies grasping from all 10 starts", figures["policies_all_success"], "3 of 10"),
            ("SRC success rate (activation area)", figures["src_success_rate"], "all starts"),
            ("… with LR's choice of one policy", figures["src_success_rate_best_policy"], "–"),
            (
                "robot time in training (s)",
                figures["interaction_time_s"],
                f"{papers.LR['src_robot_time_min']:g} min",
            ),
        ],
        caption="Headline figures beside LR §VI-D's",
    )
