"""The Jaco's tool kinematics (LR §III): joint angles for a tool position with the hand's
orientation held fixed relative to the base joint's rotation θ0.

Damped least squares (:mod:`course_lib.sim.ik`) on ``mj_jacSite`` solves for the tool point
(dm-control's ``gripsite``) and the orientation relative to the base link b_1; the relative
orientation is fixed once, pointing down at the working area's centre with the fingers closing
along the area's long side. The solver works on a scratch ``MjData``, so the cell's state is
left alone.
"""

from __future__ import annotations

import mujoco
import numpy as np

from course_lib.lr.config import N_ARM, REACH_TOL
from course_lib.sim import ik

# A pose with the hand pointing down over the area (IK seeds from here; wrist not singular).
SEED_POSE = np.array([1.756, 3.956, 1.37, -2.976, -0.645, 0.351])  # elbow up, at the area centre


class ToolKinematics:
    """IK of the Jaco's tool point on a model; :meth:`fix_orientation` sets the hand's
    orientation relative to b_1 that :meth:`solve` holds."""

    def __init__(self, model: mujoco.MjModel):
        m = self.model = model
        self.data = mujoco.MjData(m)  # scratch state of the solver
        self.site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "arm/hand/gripsite")
        self.b1 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "arm/b_1")
        arm = np.array([m.joint(f"arm/joint_{i}").id for i in range(1, N_ARM + 1)])
        self.arm_q, self.arm_v = m.jnt_qposadr[arm], m.jnt_dofadr[arm]
        lim, limited = m.jnt_range[arm], m.jnt_limited[arm] > 0
        self.q_lo = np.where(limited, lim[:, 0] + 0.02, -np.inf)
        self.q_hi = np.where(limited, lim[:, 1] - 0.02, np.inf)
        self.relative: np.ndarray | None = None  # hand orientation in b_1's frame
        self.step: ik.Step | None = None  # the DLS step (J, e, λ) → Δq; None: the library's

    def fix_orientation(self, centre: np.ndarray, qpos: np.ndarray, what: str) -> None:
        """Hand orientation relative to the base link b_1: pointing down, fingers closing along
        the area's long side, at ``centre`` (world, m; held fixed relative to θ0 from then on).
        ``qpos``: the state the solver starts from; ``what`` names the centre in errors."""
        target = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # gripsite axes in world
        q = self.solve(centre, SEED_POSE, qpos, 200, target)
        self.check_reached(centre, q, what)
        d = self.data
        d.qpos[self.arm_q] = q
        mujoco.mj_kinematics(self.model, d)
        self.relative = d.xmat[self.b1].reshape(3, 3).T @ target

    def check_reached(self, world_xyz: np.ndarray, q: np.ndarray, what: str) -> None:
        """ValueError unless joint angles ``q`` put the tool within REACH_TOL of ``world_xyz``."""
        d = self.data
        d.qpos[self.arm_q] = q
        mujoco.mj_kinematics(self.model, d)
        error = float(np.linalg.norm(d.site_xpos[self.site] - world_xyz))
        if not error <= REACH_TOL:
            raise ValueError(
                f"{what} is out of the arm's reach: the IK leaves {error * 1e3:.1f} mm of error"
            )

    def solve(
        self,
        world_xyz: np.ndarray,
        q_seed: np.ndarray,
        qpos: np.ndarray,
        iterations: int = 8,
        absolute: np.ndarray | None = None,
    ) -> np.ndarray:
        """Damped least squares (:mod:`course_lib.sim.ik`, λ = 0.01, ≤ 0.1 rad per iteration)
        on the tool's position and its orientation relative to b_1 (or ``absolute``, world),
        from the state ``qpos`` with the arm at ``q_seed``."""
        m, d = self.model, self.data
        d.qpos[:] = qpos
        jacp, jacr, jacb = np.zeros((3, m.nv)), np.zeros((3, m.nv)), np.zeros((3, m.nv))

        def residual(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            d.qpos[self.arm_q] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            rot = d.site_xmat[self.site].reshape(3, 3)
            want = (
                absolute if absolute is not None else d.xmat[self.b1].reshape(3, 3) @ self.relative
            )
            err = np.concatenate(
                [world_xyz - d.site_xpos[self.site], 0.5 * np.cross(rot, want, axis=0).sum(axis=1)]
            )
            mujoco.mj_jacSite(m, d, jacp, jacr, self.site)
            if absolute is None:  # the target orientation turns with the base joint
                mujoco.mj_jacBody(m, d, None, jacb, self.b1)
                jr = jacr - jacb
            else:
                jr = jacr
            return err, np.vstack([jacp[:, self.arm_v], jr[:, self.arm_v]])

        q, _ = ik.damped_least_squares(
            residual,
            q_seed,
            damping=1e-4,
            iterations=iterations,
            tol=1e-6,
            low=self.q_lo,
            high=self.q_hi,
            max_step=0.1,
            step=self.step,
        )
        return q
