"""Chapter 01 checks: rotation parameterisations as network outputs."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from course_lib.core import rotations as rot
from course_lib.course import grading
from course_lib.course.grading import Case
from course_lib.wh import rotation_continuity as rc

CHAPTER = "01"


# ---------------------------------------------------------------- 1. matrix_to_rpy


def _wrong_order(R):  # reads R as Rx(roll) Ry(pitch) Rz(yaw), the moving-axes X-Y-Z
    R = np.asarray(R)
    return np.array(
        [
            np.arctan2(-R[1, 2], R[2, 2]),
            np.arcsin(np.clip(R[0, 2], -1, 1)),
            np.arctan2(-R[0, 1], R[0, 0]),
        ]
    )


def _no_gimbal_lock(R):  # the general formulas everywhere, garbage at pitch ±90°
    R = np.asarray(R)
    return np.array(
        [
            np.arctan2(R[2, 1], R[2, 2]),
            np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])),
            np.arctan2(R[1, 0], R[0, 0]),
        ]
    )


def _rpy_cases() -> list[Case]:
    rng = grading.case_rng(101)
    cases = [Case((np.eye(3),), np.zeros(3), "identity")]
    for k, rpy in enumerate([(0.3, -0.2, 0.1), (-2.5, 1.2, 3.0), *rng.uniform(-1.5, 1.5, (3, 3))]):
        R = rot.rpy_to_matrix(rpy)
        cases.append(Case((R,), rot.matrix_to_rpy(R), f"rotation {k + 1}"))
    for pitch, name in [(np.pi / 2, "+90°"), (-np.pi / 2, "−90°")]:
        R = rot.rpy_to_matrix([rng.uniform(-3, 3), pitch, rng.uniform(-3, 3)])
        cases.append(Case((R,), rot.matrix_to_rpy(R), f"pitch {name}: put yaw = 0"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: rot.matrix_to_rpy,
    forbid=("scipy.spatial.transform.Rotation.as_euler",),
    wrong=[
        lambda: _wrong_order,
        lambda: lambda R: rot.matrix_to_rpy(R)[::-1],  # (yaw, pitch, roll)
        lambda: lambda R: np.rad2deg(rot.matrix_to_rpy(R)),  # degrees
        lambda: rot.matrix_to_zyz,
        lambda: _no_gimbal_lock,
    ],
)
def check_matrix_to_rpy(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(R)`` → (roll, pitch, yaw) in radians with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return grading.check_function(
        "matrix_to_rpy", answer, _rpy_cases(), grading.close(atol=1e-8), quiet=quiet
    )


# ---------------------------------------------------------------- 2. the discontinuity probe


def _pairs(neighbourhood: str, seed: int):
    rng = grading.case_rng(seed)
    C = rc.centres(neighbourhood, rng)
    return rc.pairs_around(C, np.deg2rad(5), np.deg2rad(1), 200, 0.25, rng)


def _probe_cases() -> list[Case]:
    cases = []
    for name, nb, seed in [
        ("quaternion", "identity", 1),
        ("zyz", "identity", 2),
        ("rpy", "pitch ±90°", 3),
        ("matrix", "180°", 4),
        ("rotvec", "180°", 5),
    ]:
        encode = rc.get(name).encode
        R1, R2 = _pairs(nb, seed)
        expected = rc.discontinuity_ratio(encode, R1, R2)
        cases.append(Case((encode, R1, R2), expected, f"{name} near {nb}"))
    return cases


def _mean_ratio(encode, R1, R2):
    jump = np.linalg.norm(encode(R1) - encode(R2), axis=-1)
    return float(np.mean(jump / rot.geodesic_angle(R1, R2)))


def _frobenius_ratio(encode, R1, R2):
    jump = np.linalg.norm(encode(R1) - encode(R2), axis=-1)
    return float(np.max(jump / np.linalg.norm(R1 - R2, axis=(-2, -1))))


def _largest_jump(encode, R1, R2):
    return float(np.max(np.linalg.norm(encode(R1) - encode(R2), axis=-1)))


def _l1_ratio(encode, R1, R2):
    jump = np.abs(encode(R1) - encode(R2)).sum(axis=-1)
    return float(np.max(jump / rot.geodesic_angle(R1, R2)))


@grading.exercise(
    CHAPTER,
    reference=lambda: rc.discontinuity_ratio,
    wrong=[
        lambda: _mean_ratio,
        lambda: _frobenius_ratio,
        lambda: _largest_jump,
        lambda: _l1_ratio,
    ],
)
def check_discontinuity_ratio(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(encode, R1, R2)`` → max over pairs of ‖p(R1) − p(R2)‖ / angle(R1, R2)."""
    return grading.check_function(
        "discontinuity_ratio",
        answer,
        _probe_cases(),
        grading.close(rtol=1e-6),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 3. choose an output for a range

RANGES_DEG = (30.0, 120.0, 180.0)


def _as_names(received, expected) -> bool:
    try:
        return {str(n) for n in received} == set(expected)
    except TypeError:
        return False


def _safe_cases() -> list[Case]:
    """The prose's three ranges and three drawn away from where the measured set changes."""
    rng = grading.case_rng(150)
    drawn = [rng.uniform(5, 75), rng.uniform(95, 175), rng.uniform(1, 175)]
    drawn[2] = drawn[2] if not 75 < drawn[2] < 95 else 60.0
    ranges = [*RANGES_DEG, *(round(float(r), 1) for r in drawn)]
    return [Case((r,), sorted(rc.safe_outputs(r)), f"motions by up to {r:g}°") for r in ranges]


@grading.exercise(
    CHAPTER,
    reference=lambda: rc.safe_outputs,
    wrong=[
        lambda: lambda r: {"rpy", "matrix"},  # Table I read literally, for every range
        lambda: lambda r: {"matrix", "sixd"},  # too cautious for small ranges
        lambda: lambda r: set(rc.PARAMETERISATIONS) - {"zyz", "axis_angle"},  # ignores 180°
        lambda: lambda r: {"rpy", "matrix", "sixd"} if r <= 90 else {"matrix", "sixd"},
    ],
)
def check_safe_outputs(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(max_angle_deg)`` → the set of parameterisation names (keys of
    ``rotation_continuity.PARAMETERISATIONS``) that stay continuous on rotations by up to
    that angle, as measured by the probe."""
    return grading.check_function("safe_outputs", answer, _safe_cases(), _as_names, quiet=quiet)


# ---------------------------------------------------------------- 4. Gram–Schmidt (6-D → R)


def _no_orthogonalisation(d):
    d = np.asarray(d, dtype=float)
    b1 = d[:3] / np.linalg.norm(d[:3])
    b2 = d[3:] / np.linalg.norm(d[3:])
    return np.stack([b1, b2, np.cross(b1, b2)], axis=-1)


def _left_handed(d):
    R = rot.sixd_to_matrix(d)
    return np.stack([R[:, 0], R[:, 1], -R[:, 2]], axis=-1)


def _rows_not_columns(d):
    return rot.sixd_to_matrix(d).T


def _sixd_cases() -> list[Case]:
    rng = grading.case_rng(7)
    R = rot.rotvec_to_matrix(rng.normal(size=(3, 3)))
    cases = [Case((rot.matrix_to_sixd(Ri),), Ri, "exact first two columns") for Ri in R]
    for d in rng.normal(size=(3, 6)):  # what an untrained network might output
        cases.append(Case((d,), rot.sixd_to_matrix(d), f"raw output {np.round(d, 2).tolist()}"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: rot.sixd_to_matrix,
    wrong=[lambda: _no_orthogonalisation, lambda: _left_handed, lambda: _rows_not_columns],
)
def check_sixd_to_matrix(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(d)`` for a 6-vector d = (a1, a2) → the rotation with columns b1, b2, b1 × b2."""
    return grading.check_function(
        "sixd_to_matrix", answer, _sixd_cases(), grading.close(atol=1e-9), quiet=quiet
    )


# ---------------------------------------------------------------- 5. a matrix to a quaternion


def _scipy_quaternion(R):
    """SciPy's quaternion of R as (w, x, y, z) with w ≥ 0 (w = 0: first non-zero of x, y, z > 0)."""
    x, y, z, w = Rotation.from_matrix(np.asarray(R, float)).as_quat()
    q = np.array([w, x, y, z])
    lead = next((v for v in q if abs(v) > 1e-12), 1.0)
    return q if lead > 0 else -q


def _quaternion_cases() -> list[Case]:
    half = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    specs = [
        (np.eye(3), "the identity"),
        (Rotation.from_rotvec([np.pi / 2, 0, 0]).as_matrix(), "90° about x"),
        (Rotation.from_rotvec([0, 0, np.pi]).as_matrix(), "180° about z: trace −1"),
        (Rotation.from_rotvec(np.pi * half).as_matrix(), "180° about (1, 1, 0)/√2"),
        (Rotation.from_rotvec([0, 0.01, 3.13]).as_matrix(), "just below 180°"),
        (Rotation.from_rotvec([2.0, -1.0, 0.5]).as_matrix(), "an arbitrary rotation"),
    ]
    specs += [(R, "a random rotation") for R in Rotation.random(3, grading.case_rng(4)).as_matrix()]
    return [Case((R,), _scipy_quaternion(R), label) for R, label in specs]


def _naive_quaternion(R):
    w = np.sqrt(1 + np.trace(R)) / 2  # divides by zero at 180°
    return np.array([w, R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / np.array(
        [1, 4 * w, 4 * w, 4 * w]
    )


def _not_canonical(R):
    return -rot.matrix_to_quaternion(R)  # the other cover


def _conjugate(R):
    return rot.matrix_to_quaternion(np.asarray(R).T)  # the inverse rotation


def _scalar_last(R):
    return np.roll(rot.matrix_to_quaternion(R), -1)  # (x, y, z, w)


@grading.exercise(
    CHAPTER,
    reference=lambda: rot.matrix_to_quaternion,
    forbid=("scipy.spatial.transform.Rotation.as_quat",),
    wrong=[
        lambda: _naive_quaternion,
        lambda: _not_canonical,
        lambda: _conjugate,
        lambda: _scalar_last,
    ],
)
def check_matrix_to_quaternion(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(R)`` → (w, x, y, z) with w ≥ 0, compared with SciPy, 180° turns included."""
    return grading.check_function(
        "matrix_to_quaternion",
        answer,
        _quaternion_cases(),
        grading.close(atol=1e-9),
        show_inputs=False,
        quiet=quiet,
    )


def _chord(gap_deg: float) -> float:
    """‖q(180° − gap/2) − q(180° + gap/2)‖ about z, measured on canonical quaternions."""
    q = [
        rot.matrix_to_quaternion(Rotation.from_rotvec([0, 0, np.radians(a)]).as_matrix())
        for a in (180 - gap_deg / 2, 180 + gap_deg / 2)
    ]
    return float(np.linalg.norm(q[0] - q[1]))


@grading.exercise(
    CHAPTER,
    reference=lambda: lambda gap_deg: 2 * np.cos(np.radians(gap_deg) / 4),
    wrong=[
        lambda: lambda gap_deg: 2.0,  # the value at a 1° gap, for every gap
        lambda: lambda gap_deg: 2 * np.sin(np.radians(gap_deg) / 4),  # a continuous chart
        lambda: lambda gap_deg: 1.0,
        lambda: lambda gap_deg: 2 * np.cos(np.radians(gap_deg) / 2),  # the angle, not its half
    ],
)
def check_predicted_chord(answer, quiet: bool = False) -> grading.CheckResult:
    """Predict, then run: ``answer(gap_deg)`` → ‖q(180° − gap/2) − q(180° + gap/2)‖ about z for
    quaternions with w ≥ 0, at the prose's 1° gap, at 90° and (hidden) at drawn gaps."""
    gaps = [1.0, 90.0, *np.round(grading.case_rng(24).uniform(40, 160, 2), 1)]
    cases = [Case((float(g),), _chord(g), f"a gap of {g:g}°") for g in gaps]
    return grading.check_function(
        "predicted_chord",
        answer,
        cases,
        grading.relative_error(0.01),
        show_inputs=False,
        quiet=quiet,
    )
