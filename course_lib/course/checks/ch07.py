"""Checks for Chapter 07: the long-range controller (LR §VII)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from course_lib.course.grading import (
    Case,
    case_rng,
    check_function,
    close,
    exercise,
    relative_error,
)
from course_lib.lr import long_range

CHAPTER = "07"


def _same_distance(received, expected) -> bool:
    try:
        r = float(received)
    except (TypeError, ValueError):
        return False
    return r == expected if np.isinf(expected) else bool(np.isclose(r, expected, atol=1e-12))


@exercise(
    CHAPTER,
    reference=lambda: long_range.hand_distance,
    wrong=[
        lambda: lambda h: float(np.linalg.norm(h)) if h is not None else float("inf"),
        lambda: lambda h: 0.0 if h is None else float(np.max(np.abs(h))),
        lambda: lambda h: float("inf") if h is None else float(np.max(h)),
    ],
)
def check_hand_distance(hand_distance, quiet=False):
    """max_i |ι_i^H| (LR §VII), infinite when the hand camera sees nothing."""
    cases = [
        Case((np.array([0.3, -0.5]),), 0.5, "max of the absolute values"),
        Case((np.array([-0.8, 0.1]),), 0.8, "a negative coordinate counts by its size"),
        Case((np.array([0.6, 0.6]),), 0.6, "not the Euclidean norm"),
        Case((None,), float("inf"), "not visible: infinitely far, never admissible"),
    ]
    rng = case_rng(71)
    for k in range(3):
        h = rng.uniform(-1.2, 1.2, 2)
        cases.append(Case((h,), float(np.max(np.abs(h))), f"a drawn image point ({k + 1})"))
    return check_function("hand_distance", hand_distance, cases, _same_distance, quiet=quiet)


def _affine_cases() -> list[Case]:
    rng = case_rng(7)
    cases = []
    for label, A, b in [
        ("an affine map with an offset", [[0.2, 0.05], [-0.02, 0.4]], [0.03, -0.01]),
        ("a rotation-like map", [[0.0, -0.3], [0.25, 0.0]], [0.0, 0.1]),
        ("a drawn affine map", rng.uniform(-0.5, 0.5, (2, 2)), rng.uniform(-0.1, 0.1, 2)),
    ]:
        x = rng.uniform(-1, 1, (40, 2))
        M, c = np.asarray(A), np.asarray(b)
        y = x @ M.T + c
        cases.append(Case((x, y), (M, c), label))
    return cases


def _same_affine(received, expected) -> bool:
    try:
        A, b = (np.asarray(v, dtype=float) for v in received)
    except (TypeError, ValueError):
        return False
    return (
        A.shape == (2, 2)
        and b.shape == (2,)
        and np.allclose(A, expected[0], atol=1e-9)
        and np.allclose(b, expected[1], atol=1e-9)
    )


def _no_offset(x, y):
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    return coef.T, np.zeros(2)


def _transposed(x, y):
    A, b = long_range.affine_fit(x, y)
    return A.T, b


@exercise(
    CHAPTER,
    reference=lambda: long_range.affine_fit,
    wrong=[lambda: _no_offset, lambda: _transposed],
)
def check_affine_fit(affine_fit, quiet=False):
    """Least-squares τ ≈ A ι^T + b: the linear baseline the MLP is compared with."""
    return check_function(
        "affine_fit", affine_fit, _affine_cases(), _same_affine, show_inputs=False, quiet=quiet
    )


def _same_axis(received, expected) -> bool:
    try:
        d = np.asarray(received[0] if isinstance(received, tuple) else received, dtype=float)
    except (TypeError, ValueError, IndexError):
        return False
    return d.shape == (2,) and np.isclose(np.linalg.norm(d), 1.0) and abs(d @ expected) > 1 - 1e-9


def _best_direction(J):
    _, _, vt = np.linalg.svd(np.asarray(J, float))
    return vt[0]


def _shortest_column(J):
    J = np.asarray(J, float)
    return np.eye(2)[int(np.argmin(np.linalg.norm(J, axis=0)))]


@exercise(
    CHAPTER,
    reference=lambda: lambda J: long_range.worst_direction(J)[0],
    forbid=("course_lib.lr.long_range.worst_direction",),
    wrong=[lambda: _best_direction, lambda: _shortest_column],
)
def check_worst_direction(worst_direction, quiet=False):
    """The unit table direction along which the image point moves least per metre."""
    R = np.array([[np.cos(0.4), -np.sin(0.4)], [np.sin(0.4), np.cos(0.4)]])
    sheared = np.array([[8.0, 6.0], [0.0, 2.0]])
    cases = [
        Case((np.diag([8.0, 2.0]),), np.array([0.0, 1.0]), "depth along y resolved 4x worse"),
        Case((np.diag([1.0, 5.0]),), np.array([1.0, 0.0]), "x the worse axis"),
        Case((R @ np.diag([8.0, 2.0]) @ R.T,), R[:, 1], "a camera turned by 0.4 rad"),
        Case((sheared,), np.linalg.svd(sheared)[2][-1], "a sheared view: not a column of J"),
    ]
    rng = case_rng(72)
    for k in range(3):
        J = rng.normal(size=(2, 2)) * [[4.0, 4.0], [1.0, 1.0]]
        cases.append(Case((J,), np.linalg.svd(J)[2][-1], f"a drawn view ({k + 1})"))
    return check_function("worst_direction", worst_direction, cases, _same_axis, quiet=quiet)


# ---------------------------------------------------------------- foreshortening (§2)


def look_at(eye, target) -> np.ndarray:
    """Rows: the camera's right, up and viewing axes in the world, for a camera at ``eye``
    looking at ``target`` with the world's z up."""
    view = np.asarray(target, float) - np.asarray(eye, float)
    view /= np.linalg.norm(view)
    right = np.cross(view, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return np.array([right, np.cross(right, view), view])


def pinhole_ratio(eye, target, focal=1.0, look=None, h=1e-4) -> float:
    """Image motion per table step along the line of sight over that across it, at ``target``.

    A pinhole at ``eye`` looking at the table point ``look`` (default ``target``; z = 0) maps p
    to focal·(x_c, y_c)/z_c in camera coordinates; the two table steps of length ``h`` at
    ``target`` are along the horizontal projection of the line of sight eye → target and
    perpendicular to it. Off the optical axis (``look`` elsewhere) the ratio is not sin α.
    """
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    R = look_at(eye, target if look is None else np.asarray(look, float))

    def image(p):
        c = R @ (p - eye)
        return focal * c[:2] / c[2]

    along = np.append((target - eye)[:2], 0.0)
    along /= np.linalg.norm(along)
    across = np.array([-along[1], along[0], 0.0])
    centre = image(target)
    moved = [np.linalg.norm(image(target + h * d) - centre) for d in (along, across)]
    return float(moved[0] / moved[1])


def depression(eye, target) -> float:
    """The angle α between the line of sight and the table (radians)."""
    d = np.asarray(eye, float) - np.asarray(target, float)
    return float(np.arcsin(d[2] / np.linalg.norm(d)))


_VIEWS = [
    ((0.0, -0.8, 0.6), (0.0, 0.0, 0.0), "a camera behind the area, 37° down"),
    ((0.5, 0.4, 1.5), (0.0, 0.1, 0.0), "a steep camera, 69° down"),
    ((-1.2, 0.3, 0.25), (0.1, -0.05, 0.0), "a low camera, 11° down"),
    ((0.0, -0.8, 0.6), (0.0, 0.0, 0.0), "another focal length changes nothing"),
]


_OFF_AXIS = [
    ((0.0, -0.8, 0.6), (0.2, 0.15, 0.0), (0.0, 0.0, 0.0), "off the optical axis, to the side"),
    ((-1.2, 0.3, 0.25), (0.1, -0.05, 0.0), (0.3, 0.2, 0.0), "a low camera, off its axis"),
]


def _cases() -> list[Case]:
    """On the optical axis the ratio is sin α; off it (``look``) only a camera model gives it."""
    cases = [Case((e, t), np.sin(depression(e, t)), label) for e, t, label in _VIEWS[:3]]
    e, t, label = _VIEWS[3]
    cases.append(Case((e, t), np.sin(depression(e, t)), label, {"focal": 3.0}))
    rng = case_rng(73)
    drawn = (
        (np.r_[rng.uniform(-0.6, 0.6), rng.uniform(-1.2, -0.6), rng.uniform(0.3, 1.5)],
         np.r_[rng.uniform(-0.15, 0.15, 2), 0.0], np.r_[rng.uniform(-0.3, 0.3, 2), 0.0],
         "a drawn camera, off its axis")
        for _ in range(2)
    )  # fmt: skip
    for e, t, look, label in [*_OFF_AXIS, *drawn]:
        cases.append(Case((e, t), pinhole_ratio(e, t, look=look), label, {"look": look}))
    return cases


def _cosine(eye, target, focal=1.0):
    return float(np.cos(depression(eye, target)))


def _inverted(eye, target, focal=1.0):
    return float(1.0 / np.sin(depression(eye, target)))


def _orthographic(eye, target, focal=1.0):
    return 1.0  # a view from straight above: no foreshortening


def _tangent(eye, target, focal=1.0):
    return float(np.tan(depression(eye, target)))


@exercise(
    CHAPTER,
    reference=lambda: (
        lambda eye, target, focal=1.0, look=None: pinhole_ratio(eye, target, focal, look)
    ),
    forbid=("course_lib.course.checks.ch07.pinhole_ratio",),
    wrong=[
        lambda: _cosine,
        lambda: _inverted,
        lambda: _orthographic,
        lambda: _tangent,
        lambda: lambda eye, target, focal=1.0, look=None: float(np.sin(depression(eye, target))),
    ],
)
def check_pinhole_ratio(ratio_fn, quiet=False):
    """The foreshortening of a pinhole view of the table: sin α on the optical axis (§2), and a
    camera model's ratio off it, where the closed form no longer holds."""
    return check_function("pinhole_ratio", ratio_fn, _cases(), close(1e-3), quiet=quiet)


@exercise(
    CHAPTER,
    reference=lambda: lambda alpha_deg: 1.0 / np.sin(np.radians(alpha_deg)),
    wrong=[
        lambda: lambda alpha_deg: 2.0,  # the value at 30°, for every angle
        lambda: (
            lambda alpha_deg: float(np.sin(np.radians(alpha_deg)))
        ),  # the ratio, not its inverse
        lambda: lambda alpha_deg: 1.0 / np.cos(np.radians(alpha_deg)),
    ],
)
def check_predicted_cover(predicted, quiet=False):
    """Predict, then run: ``predicted(alpha_deg)`` → how much more table a pixel covers along the
    line of sight than across it, for a camera 2 m from the table point at α above the table:
    at the prose's 30°, at 60° and at drawn angles."""
    angles = [30.0, 60.0, *np.round(case_rng(74).uniform(10, 80, 2), 1)]
    cases = []
    for a in angles:
        eye = (0.0, -2 * np.cos(np.radians(a)), 2 * np.sin(np.radians(a)))
        expected = 1.0 / pinhole_ratio(eye, (0.0, 0.0, 0.0))
        cases.append(Case((float(a),), expected, f"a camera {a:g}° above the table"))
    return check_function(
        "predicted_cover",
        predicted,
        cases,
        relative_error(0.01),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- carrying the bowl (§3)

CARRY_HOP = 0.012  # m the fake's tool moves per control period at most


@dataclass(frozen=True)
class _FakeConfig:
    control_period: float = 0.1


@dataclass(frozen=True)
class FakeCarryObservation:
    table: np.ndarray | None
    tool: np.ndarray


class FakeCarryCell:
    """A stand-in for the Jaco cell with the calls of :func:`long_range.carry_pairs` and a log.

    ``move_to`` moves the tool at most ``CARRY_HOP`` per control period of ``max_time`` and
    overshoots the commanded point by ``overshoot`` of the step (a tracking error), so the tool
    is never exactly where it was sent. The table camera sees the bowl through a perspective
    map, except where the bowl lies in ``hidden`` (an x interval: the arm in the way).
    ``set_bowl_xy`` refuses a bowl off its range ``half``, as the real cell does.
    """

    def __init__(self, tool, half=(0.15, 0.10), hidden=None, overshoot=0.1):
        self.config = _FakeConfig()
        self.tool = np.array(tool, float)
        self.bowl = self.tool[:2].copy()
        self.half, self.hidden, self.overshoot = np.asarray(half, float), hidden, overshoot
        self.log: list[tuple] = []

    @property
    def tool_position(self) -> np.ndarray:
        return self.tool.copy()

    def move_to(self, xyz, max_time=None) -> FakeCarryObservation:
        goal = np.asarray(xyz, float)
        periods = (
            10**6 if max_time is None else max(1, round(max_time / self.config.control_period))
        )
        for _ in range(periods):
            d = goal - self.tool
            n = float(np.linalg.norm(d))
            if n < 1e-9:
                break
            move = d if n <= CARRY_HOP else d / n * CARRY_HOP
            self.tool = self.tool + move * (1 + self.overshoot)
        self.log.append(("move_to", *np.round(goal, 6), max_time))
        return self.observe()

    def set_bowl_xy(self, xy) -> None:
        xy = np.asarray(xy, float)
        if xy.shape != (2,) or np.any(np.abs(xy) > self.half + 1e-9):
            raise ValueError(f"bowl_xy {xy} lies off the range ±{self.half}")
        self.bowl = xy.copy()
        self.log.append(("set_bowl_xy", *np.round(xy, 6)))

    def observe(self) -> FakeCarryObservation:
        x, y = self.bowl
        hidden = self.hidden is not None and self.hidden[0] <= x <= self.hidden[1]
        table = None if hidden else np.array([x, 0.6 * y + 0.2]) / (1.0 + 0.8 * y + 0.3)
        self.log.append(("observe",))
        return FakeCarryObservation(table, self.tool.copy())


def carry_scenarios() -> dict[str, dict[str, Any]]:
    """The fake cells and sweep paths of the check, drawn with ``case_rng`` (fresh ones in the
    hidden test): a row, a row with a stretch where the arm hides the bowl, and a turn in a
    corner of the bowl's range, where the tool's overshoot would put the bowl off its range."""
    rng = case_rng(70)
    x0, y0 = rng.uniform(-0.12, -0.08), rng.uniform(-0.05, 0.05)
    dx = rng.uniform(0.008, 0.011)
    row = [(x0 + dx * k, y0) for k in range(12)]
    centre = rng.uniform(-0.03, 0.03)
    y1 = rng.uniform(-0.06, 0.06)
    hidden_row = [(-0.10 + 0.015 * k, y1) for k in range(14)]
    sx, sy = rng.choice([-1.0, 1.0], 2)
    turn = np.array([(0.14, 0.085), (0.145, 0.09), (0.15, 0.095), (0.15, 0.10), (0.145, 0.095)])
    return {
        "a row along x": dict(tool=(x0, y0, 0.10), path=row),
        "the arm hides the bowl for a while": dict(
            tool=(-0.10, y1, 0.10), path=hidden_row, hidden=(centre - 0.02, centre + 0.02)
        ),
        "a turn at a corner of the range": dict(
            tool=(sx * 0.135, sy * 0.08, 0.10), path=(turn * [sx, sy]).tolist()
        ),
    }


def run_carry(carry_fn, name: str, scenarios: dict | None = None):
    """``carry_fn`` on a fresh fake of scenario ``name``: ((table, tool, missed), calls)."""
    s = dict((scenarios or carry_scenarios())[name])
    path, tool = s.pop("path"), s.pop("tool")
    cell = FakeCarryCell(tool, **s)
    got = carry_fn(cell, np.asarray(path, float), float(tool[2]), cell.half)
    if isinstance(got, long_range.Pairs):
        got = (got.table, got.tool, got.missed)
    return got, cell.log


def _same_carry(received, expected) -> bool:
    try:
        (table, tool, missed), log = received
        (t0, p0, m0), log0 = expected
        table, tool = np.asarray(table, float), np.asarray(tool, float)
    except (TypeError, ValueError):
        return False
    return (
        table.shape == np.shape(t0)
        and tool.shape == np.shape(p0)
        and np.allclose(table, t0, atol=1e-12)
        and np.allclose(tool, p0, atol=1e-12)
        and int(missed) == m0
        and log == log0
    )


def _carry_variant(commanded=False, bowl_first=False, clip=True, stale=False, one_period=True):
    def carry(cell, path, height, half):
        period = cell.config.control_period if one_period else None
        table, tool, missed, last = [], [], 0, None
        for p in path:
            if bowl_first:
                cell.set_bowl_xy(np.clip(cell.tool_position[:2], -half, half))
            cell.move_to((p[0], p[1], height), max_time=period)
            xy = np.asarray(p, float) if commanded else cell.tool_position[:2]
            if not bowl_first:
                cell.set_bowl_xy(np.clip(xy, -half, half) if clip else xy)
            obs = cell.observe()
            seen = obs.table if obs.table is not None or not stale else last
            if seen is None:
                missed += 1
                continue
            last = seen
            table.append(seen)
            tool.append(xy if commanded else obs.tool[:2])
        return np.reshape(table, (-1, 2)), np.reshape(tool, (-1, 2)), missed

    return carry


@exercise(
    CHAPTER,
    reference=lambda: long_range.carry_pairs,
    forbid=("course_lib.lr.long_range.collect_pairs",),
    wrong=[
        lambda: _carry_variant(commanded=True),  # records where the tool was sent, not where it is
        lambda: _carry_variant(bowl_first=True),  # the bowl lags one frame behind the tool
        lambda: _carry_variant(clip=False),  # a bowl off its range at the corner
        lambda: _carry_variant(stale=True),  # a hidden bowl recorded at its last table point
        lambda: _carry_variant(one_period=False),  # waits for each point instead of one period
    ],
)
def check_carry_pairs(carry_fn, quiet=False):
    """LR §VII's pairs by carrying the bowl, on a fake cell: the pairs, the misses, every call."""
    scenarios = carry_scenarios()
    cases = [
        Case((name,), run_carry(long_range.carry_pairs, name, scenarios), name)
        for name in scenarios
    ]
    return check_function(
        "carry_pairs",
        lambda name: run_carry(carry_fn, name, scenarios),
        cases,
        _same_carry,
        show_inputs=False,
        quiet=quiet,
    )
