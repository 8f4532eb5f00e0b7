"""``python -m course_lib bench`` figures of the Jaco cell: physics, control steps, rendering."""

from __future__ import annotations

import numpy as np

from course_lib.lr.cell import JacoCell


def bench(repeat: int = 150) -> dict[str, float]:
    """``python -m course_lib bench`` figures of the cell (medians, ms); physics-only and full
    control steps are timed alternately so that their ratio holds on a busy machine."""
    import time

    rng = np.random.default_rng(0)
    with JacoCell(render_table=False) as cell:  # step() renders and segments the hand camera
        physics, control = [], []
        for i, a in enumerate(rng.integers(-1, 2, size=(2 * repeat, 3))):
            if i % 40 == 0:
                cell.reset(tool_xyz=(0.0, 0.0, 0.1))
            t0 = time.perf_counter()
            if i % 2:
                cell.step(a)
                control.append(time.perf_counter() - t0)
            else:
                cell.physics_step(a)
                physics.append(time.perf_counter() - t0)
        render_hand, render_table = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            cell.render("hand")
            t1 = time.perf_counter()
            cell.render("table")
            render_hand.append(t1 - t0)
            render_table.append(time.perf_counter() - t1)
        grasp = []
        for x in (-0.065, 0.065, 0.0, -0.05, 0.05):
            cell.reset(tool_xyz=(x, 0.0, cell.config.start_height))
            t0 = time.perf_counter()
            cell.grasp_test()
            grasp.append(time.perf_counter() - t0)
    ms = {k: 1e3 * float(np.median(v)) for k, v in [("p", physics), ("c", control)]}
    return {
        "jaco_physics_only_step_ms": ms["p"],
        "jaco_control_step_ms": ms["c"],
        "jaco_control_over_physics": ms["c"] / ms["p"],
        "jaco_real_time_factor": 1e3 * cell.config.control_period / ms["p"],
        "jaco_grasp_test_ms": 1e3 * float(np.median(grasp)),
        "render_ms_hand": 1e3 * float(np.median(render_hand)),
        "render_ms_table": 1e3 * float(np.median(render_table)),
    }
