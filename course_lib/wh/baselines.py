"""The uncalibrated baseline of WH §III's comparison (step 4): image-based servoing with a Jacobian
estimated online by Broyden's rank-one updates."""

from __future__ import annotations

import numpy as np

from course_lib.core import servo
from course_lib.wh.cell import WHCell
from course_lib.wh.protocol import WHConfig
from course_lib.wh.servo_runs import Run, Settled, first_settled, step_angle, wh_step


def broyden_run(
    cell: WHCell,
    start: np.ndarray,
    s_goal: np.ndarray,
    goal_pose: np.ndarray,
    config: WHConfig,
    s_scale: np.ndarray,
) -> Run:
    """Baseline (b): uncalibrated servoing on S with a Jacobian estimated online (Broyden).

    J (12×6) maps a motion (normalised by the training box) to the change of S (normalised by
    ``s_scale``). It starts from one probing motion per axis (out by the caps and back: 12
    moves, counted as steps), then each step sends ``ΔM = −J⁺ (S − S_g)`` through the same
    caps and updates ``J ← J + (ΔS − J ΔM) ΔMᵀ / (ΔMᵀ ΔM)`` when the step is large enough for
    ΔS to rise above the sensor noise.
    """
    cell.place_at_motion(start)
    step, m_scale = wh_step(config), config.motion_range
    caps = np.r_[[step.rot_cap] * 3, [step.trans_cap] * 3]
    sensors: list[np.ndarray] = []
    poses = [cell.pose()]
    recalled: list[np.ndarray] = []
    reason = "step limit"

    def look() -> np.ndarray:
        s = cell.sense()
        sensors.append(s)
        return s

    def go(delta: np.ndarray) -> None:
        cell.move(delta)
        poses.append(cell.pose())

    try:
        s = look()
        J = np.zeros((12, 6))
        for i in range(6):
            d = np.zeros(6)
            d[i] = caps[i]
            go(d)
            J[:, i] = (look() - s) / s_scale / (caps[i] / m_scale[i])
            go(-d)
            s = look()
        done = Settled(config)
        while True:
            m = -np.linalg.lstsq(J, (s - s_goal) / s_scale, rcond=None)[0] * m_scale
            recalled.append(m)
            if done(m) and len(poses) - 1 >= config.report_step:
                reason = "converged"
                break
            if len(poses) - 1 >= config.max_steps:
                break
            delta = step(m)
            go(delta)
            s_new = look()
            dm = delta / m_scale
            size = max(
                step_angle(delta) / step.rot_cap, float(np.linalg.norm(delta[3:])) / step.trans_cap
            )
            if size >= config.broyden_min_step:  # smaller steps: ΔS is mostly noise
                J += np.outer((s_new - s) / s_scale - J @ dm, dm) / (dm @ dm)
            s = s_new
    except servo.SensorFault as exc:
        reason = f"sensor fault: {exc}"
    probes = 12
    settled = first_settled(recalled, config) if reason == "converged" else None
    converged_step = None if settled is None else probes + settled  # stations = steps here
    run = Run(np.array(sensors), poses, s_goal, goal_pose, converged_step, reason)
    run.true_final = cell.read(noise=False).vector
    return run
