"""The Jaco cell's grasp-success map (LR §III, §IV-B, Fig. 3): where closing the hand lifts it.

Every grid point is a real grasp test in physics from a fresh reset (tool 10 cm above the table,
descend, close, lift, hold). The map is saved as ``jaco_success_map.npz`` in the artifacts
folder (``course_lib/data/``, which Chapter 00 loads, with ``--update-artifacts``) and as a
figure; the report gives the admissible area, the zones (connected regions of success) and how
stable the outcomes are under small perturbations of the start pose
(:mod:`course_lib.lr.grasp_map`).
"""

from __future__ import annotations

import numpy as np

from course_lib.core import paths
from course_lib.core.progress import bar
from course_lib.lr.cell import JacoCell
from course_lib.lr.grasp_map import grasp_map, plot_map, stability, zones
from course_lib.reproduce.report import Report

MAP_FILE = paths.DATA / "jaco_success_map.npz"
STEP = 0.005  # m between grid points
HALF = (0.12, 0.095)  # m: the grid spans bowl ± these offsets (inside the working area)
PERTURB = 0.002  # m: size of the small perturbations of the start pose
N_PERTURB = 300  # grid points retested with a perturbation


def _progress(desc: str):
    return lambda results, **kw: bar(results, desc, **kw)


def run(seed: int, report: Report) -> dict:
    rng = np.random.default_rng(seed)
    x = np.arange(-HALF[0], HALF[0] + 1e-9, STEP)
    y = np.arange(-HALF[1], HALF[1] + 1e-9, STEP)
    with JacoCell(render_table=False) as cell:
        cfg = cell.config
        gm = grasp_map(cell, x, y, progress=_progress("grasp map"), workers=None)
        saved = report.artifact(MAP_FILE.name)
        gm.save(saved)
        repeat = []
        for xy in [(-0.065, 0.0), (0.07, -0.01), (0.0, 0.0)]:  # identical runs must agree exactly
            lifts = []
            for _ in range(2):
                cell.reset(tool_xyz=(*xy, cfg.start_height))
                lifts.append(cell.grasp_test().lift)
            repeat.append(lifts[0] == lifts[1])
        stab = stability(cell, gm, rng, N_PERTURB, PERTURB, progress=_progress("perturbed"))
        other = {}
        for bx, dx in [(-0.15, 0.065), (0.15, -0.065)]:  # the zone that stays inside the area
            cell.reset(tool_xyz=(bx + dx, 0.0, cfg.start_height), bowl_xy=(bx, 0.0))
            other[f"bowl at x={bx:+.2f} m, tool at {dx:+.3f} m"] = cell.grasp_test().success
    found = zones(gm)
    fraction = float(gm.success.mean())
    report.text(
        f"{gm.success.size} grasp tests on a {STEP * 100:g} cm grid of tool positions"
        f" {2 * HALF[0] * 100:g} × {2 * HALF[1] * 100:g} cm around the bowl (13 cm across, 5 cm"
        f" tall), each from a fresh reset at {cfg.start_height * 100:g} cm: descend to"
        f" {cfg.grasp_height * 100:g} cm, close {cfg.close_time:g} s, lift"
        f" {cfg.lift_height * 100:g} cm, hold {cfg.hold_time:g} s; success = the bowl rose more"
        f" than {cfg.success_lift * 100:g} cm. The map is saved as `{saved}`."
    )
    report.figure(plot_map(gm), "success_map", "Grasp-success map of the Jaco cell (cf. LR Fig. 3)")
    report.table(
        [
            "zone",
            "centre (cm)",
            "distance from bowl centre (cm)",
            "bearing from +x (°)",
            "area (cm²)",
        ],
        [
            [k + 1, z["centre_cm"], z["distance_cm"], z["bearing_deg"], z["area_cm2"]]
            for k, z in enumerate(found)
        ],
        "Admissible zones (connected regions of success)",
    )
    report.text(
        f"Admissible fraction of the mapped area: {fraction:.3f}"
        f" ({1e4 * gm.success.sum() * gm.cell_area:.0f} cm²). LR found two admissible zones on"
        " the rim (§III, Fig. 3); here the zones lie where the wall passes between the single"
        " finger and the pair of fingers, i.e. on the rim along the finger-closing axis: over"
        " the centre the fingers close on air, and across that axis they meet the wall edge-on."
    )
    report.table(
        ["retested points", "agree (fraction)", "count"],
        [[k, round(v[0], 3), v[1]] for k, v in stab.items()],
        f"Outcomes under a {PERTURB * 1000:g} mm perturbation of the start pose",
    )
    report.text(
        "Identical repeated runs agreed: "
        + ", ".join("yes" if r else "NO" for r in repeat)
        + ". At the other bowl positions: "
        + "; ".join(f"{k}: {'success' if v else 'fail'}" for k, v in other.items())
        + "."
    )
    return {
        "grasp_tests": int(gm.success.size),
        "admissible_fraction": round(fraction, 4),
        "admissible_area_cm2": round(1e4 * float(gm.success.sum()) * gm.cell_area, 1),
        "zones": found,
        "perturbed_agree_interior": round(stab["interior"][0], 3),
        "perturbed_agree_border": round(stab["border"][0], 3),
        "repeated_runs_agree": bool(all(repeat)),
        "other_bowl_positions": other,
    }
