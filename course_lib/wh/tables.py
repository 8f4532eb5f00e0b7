"""WH Table II and the conditions table from a run's figures (``WHResult.figures()`` or
``wh_results.json``), and Table II over the seeds of a sweep (the sweep summary's section)."""

from __future__ import annotations

import numpy as np

from course_lib.core.papers import WH as PAPER
from course_lib.core.papers import WH_TABLE_II as TABLE_II_PAPER


def table_ii_rows(arrays: dict) -> list[list]:
    paper_s, paper_c = TABLE_II_PAPER["start"], TABLE_II_PAPER["converged"]
    rows = []
    for k in range(4):
        s, c = arrays["table_start"][k], arrays["table_converged"][k]
        rows.append(
            [f"No.{k + 1}"]
            + [f"{s[i]:.2f} ({paper_s[k][i]})" for i in range(3)]
            + [f"{c[i]:.3f} ({paper_c[k][i]})" for i in range(3)]
        )
    return rows


METHODS = {  # Table II's methods, all on the same starts
    "mlp_output_shift": "MLP (WH), output shift",
    "linear_output_shift": "linear least squares, output shift",
    "broyden": "Broyden Jacobian (12 probing steps count)",
    "ibvs": "calibrated IBVS",
}


def method_names(figures: dict) -> dict[str, str]:
    """Condition key → label for Table II: the methods, then IBVS under each miscalibration."""
    names = dict(METHODS)
    for m in figures.get("miscalibrations", []):
        names[m["key"]] = f"IBVS, {m['name']}"
    return names


def table_ii_methods_rows(figures: dict) -> list[list]:
    """WH Table II for every method: mean over the four features and the starts of |ΔX|, |ΔY|
    (px) and |Δd| (mm) at the start and after ``report_step`` steps; the paper's run first."""
    paper_s = np.mean(TABLE_II_PAPER["start"], 0)
    paper_c = np.mean(TABLE_II_PAPER["converged"], 0)
    rows = [["WH (one run, converged)", "1/1"] + [f"{v:.2f}" for v in paper_s]]
    rows[0] += [f"{v:.3f}" for v in paper_c]
    for key, label in method_names(figures).items():
        c = figures["conditions"].get(key)
        if c is None:
            continue
        start = np.mean(c["table_start"], 0)
        step = np.mean(c["table_step"], 0) if c["table_step"] is not None else [np.nan] * 3
        done = round(c["converged_fraction"] * c["runs"])
        rows.append(
            [label, f"{done}/{c['runs']}"]
            + [f"{v:.2f}" for v in start]
            + [f"{v:.3f}" for v in step]
        )
    return rows


ABLATIONS = {  # the MLP without each part of the method that holds the range error down
    "mlp_rho_one": "MLP, ρ = 1 (the caps alone)",
    "mlp_no_jitter": "MLP trained without noisy copies",
    "mlp_no_jitter_rho_one": "MLP without noisy copies, ρ = 1",
}
_STEP_FIGURES = ("converged_fraction", "image_error_px_step", "range_error_mm_step")


def _seed_figures(summary: dict, figures: dict) -> dict[str, tuple[dict, dict, dict]]:
    """Label → the per-seed values of (converged fraction, image error, range error) after
    ``report_step`` steps, for every method and ablation the summary holds, in Table II's order."""
    paths: dict[str, tuple[str, ...]] = {
        "mlp_output_shift": ("converged_fraction", "image_error_px_mean", "range_error_mm_mean")
    }
    names = {**method_names(figures), **ABLATIONS}
    out = {}
    for key, label in names.items():
        figure_paths = paths.get(key, tuple(f"conditions/{key}/{f}" for f in _STEP_FIGURES))
        if all(f in summary["figures"] for f in figure_paths):  # else: swept before it existed
            out[label] = tuple(summary["figures"][f] for f in figure_paths)
    return out


def table_ii_seed_rows(summary: dict, figures: dict) -> list[list]:
    """Table II at every seed of a sweep (``summary``: one section of the sweep summary): per
    method and seed "converged, image error, range error" after ``report_step`` steps, then the
    range error's median (min–max) over the seeds; ``figures`` (one run) names the methods."""
    seeds = [str(s) for s in summary["seeds"]]
    rows = []
    for label, (conv, image, ranges) in _seed_figures(summary, figures).items():
        c, i, r = conv["values"], image["values"], ranges["values"]
        cells = [
            "–"
            if None in (c.get(s), i.get(s), r.get(s))
            else f"{c[s]:.0%}, {i[s]:.2f} px, {r[s]:.3f} mm"
            for s in seeds
        ]
        m = ranges
        spread = (
            "–" if m["median"] is None else f"{m['median']:.3f} ({m['min']:.3f}–{m['max']:.3f})"
        )
        rows.append([label, *cells, spread])
    return rows


def seeds_within_paper(summary: dict, figures: dict, converged: float = 0.95) -> dict[str, int]:
    """Label → the number of seeds at which a method held WH's target: at least ``converged``
    of the starts converged, and the image and range errors after 50 steps at most WH's."""
    out = {}
    for label, (conv, image, ranges) in _seed_figures(summary, figures).items():
        c, i, r = conv["values"], image["values"], ranges["values"]
        out[label] = sum(
            None not in (c.get(s), i.get(s), r.get(s))
            and c[s] >= converged
            and i[s] <= PAPER["image_error_px"]
            and r[s] <= PAPER["range_error_mm"]
            for s in map(str, summary["seeds"])
        )
    return out


def table_ii_seed_header(summary: dict) -> list[str]:
    return [
        "method",
        *(f"seed {s}" for s in summary["seeds"]),
        "range error (mm): median (min–max)",
    ]


TABLE_II_HEADER = [
    "method",
    "converged",
    "ΔX start (px)",
    "ΔY start (px)",
    "Δd start (mm)",
    "ΔX step 50 (px)",
    "ΔY step 50 (px)",
    "Δd step 50 (mm)",
]


def condition_rows(figures: dict) -> list[list]:
    names = {
        "mlp_output_shift": "MLP, output shift (eq. 6)",
        "mlp_input_shift": "MLP, input shift (eq. 5)",
        "mlp_single_reading_goal": "MLP, S_ref from one reading",
        **ABLATIONS,
        "mlp_noise_free": "MLP, noise-free",
        "mlp_new_goal": "MLP, new goal (eq. 6)",
        "linear_output_shift": "linear least squares, output shift",
        "broyden": "Broyden Jacobian",
        **{k: v for k, v in method_names(figures).items() if k.startswith("ibvs")},
        "outside_start": "MLP, start outside the range",
    }
    rows = []
    for key, label in names.items():
        c = figures["conditions"].get(key)
        if c is None:  # results of an older run
            continue
        rows.append(
            [
                label,
                f"{c['converged_fraction']:.0%}",
                c["steps_median"] if c["steps_median"] is not None else "–",
                c["image_error_px_start"],
                c["image_error_px_step"] if c["image_error_px_step"] is not None else "–",
                c["range_error_mm_step"] if c["range_error_mm_step"] is not None else "–",
                c.get("pose_error_mm_converged", "–"),
                c.get("pose_error_deg_converged", "–"),
                ", ".join(c["failures"]) or "none",
            ]
        )
    return rows
