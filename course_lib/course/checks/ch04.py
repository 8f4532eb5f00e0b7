"""Chapter 04 checks: blob centroid, the WH step caps, output shift on the 12-D network."""

from __future__ import annotations

import math

import numpy as np

from course_lib.core import nets, rotations
from course_lib.course import grading
from course_lib.course.grading import Case
from course_lib.wh import mappings, protocol, servo_runs

CHAPTER = "04"


# ---------------------------------------------------------------- 1. the blob centroid


def disc_patch(cx: float, cy: float, r: float, shape=(32, 40), bright=200.0, dark=20.0):
    """A grey patch with one anti-aliased dark disc (coverage by 8×8 supersampling)."""
    ss = 8
    h, w = shape
    ys = (np.arange(h * ss) + 0.5) / ss - 0.5
    xs = (np.arange(w * ss) + 0.5) / ss - 0.5
    X, Y = np.meshgrid(xs, ys)
    cover = ((X - cx) ** 2 + (Y - cy) ** 2 <= r * r).reshape(h, ss, w, ss).mean(axis=(1, 3))
    return np.round(bright - (bright - dark) * cover)


def blob_centroid(patch: np.ndarray, bright: float) -> np.ndarray:
    """Reference: (x, y) = Σ w·(u, v) / Σ w with darkness w = max(0, bright − I)."""
    w = np.clip(bright - np.asarray(patch, float), 0.0, None)
    v, u = np.indices(w.shape)
    return np.array([(w * u).sum(), (w * v).sum()]) / w.sum()


def binary_centroid(patch: np.ndarray, bright: float) -> np.ndarray:
    """(x, y) mean of the pixels darker than half-way to the darkest: a thresholded centroid,
    without the darkness weights that give :func:`blob_centroid` its sub-pixel edges."""
    mask = np.asarray(patch, float) < bright - (bright - np.min(patch)) / 2
    v, u = np.nonzero(mask)
    return np.array([u.mean(), v.mean()])


def _row_col(patch, bright):  # (row, column) instead of (x, y)
    return blob_centroid(patch, bright)[::-1]


def _brightness_weighted(patch, bright):  # weights the bright face, not the dark blob
    w = np.asarray(patch, float)
    v, u = np.indices(w.shape)
    return np.array([(w * u).sum(), (w * v).sum()]) / w.sum()


def _pixel_corners(patch, bright):  # pixel centres at k + 0.5
    return blob_centroid(patch, bright) + 0.5


def _centroid_cases() -> list[Case]:
    rng = grading.case_rng(404)
    cases = []
    for k in range(4):
        cx, cy, r = rng.uniform(12, 28), rng.uniform(10, 22), rng.uniform(3, 7)
        patch = disc_patch(cx, cy, r)
        cases.append(Case((patch, 200.0), blob_centroid(patch, 200.0), f"disc {k + 1}"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: blob_centroid,
    forbid=("scipy.ndimage.center_of_mass",),
    wrong=[
        lambda: binary_centroid,
        lambda: _row_col,
        lambda: _brightness_weighted,
        lambda: _pixel_corners,
    ],
)
def check_blob_centroid(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(patch, bright)`` → (x, y): centre of gravity of the darkness max(0, bright − I)."""
    return grading.check_function(
        "blob_centroid",
        answer,
        _centroid_cases(),
        grading.close(atol=1e-6),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 2. the step caps


def _componentwise(motion):  # clips each angle and each coordinate separately
    m = np.asarray(motion, float)
    cap_r, cap_t = math.radians(0.5), 0.8e-3
    return np.r_[np.clip(m[:3], -cap_r, cap_r), np.clip(m[3:], -cap_t, cap_t)]


def _rpy_scaled(motion):  # scales the roll-pitch-yaw vector instead of the angle-axis angle
    m = np.asarray(motion, float)
    angle = float(rotations.geodesic_angle(np.eye(3), rotations.rpy_to_matrix(m[:3])))
    rot = m[:3] * min(1.0, math.radians(0.5) / angle) if angle > 0 else m[:3]
    t = m[3:] * min(1.0, 0.8e-3 / np.linalg.norm(m[3:])) if np.any(m[3:]) else m[3:]
    return np.r_[rot, t]


def _one_cap(motion):  # one cap on the whole 6-vector
    m = np.asarray(motion, float)
    n = np.linalg.norm(m)
    return m * min(1.0, math.radians(0.5) / n) if n > 0 else m


def _step_cases() -> list[Case]:
    step = servo_runs.WHStep()
    motions = [
        ("small: passes unchanged", [0.002, -0.003, 0.001, 1e-4, 2e-4, -3e-4]),
        ("large rotation, small translation", [0.6, 0.7, -0.2, 1e-4, 0.0, 2e-4]),
        ("small rotation, large translation", [0.001, 0.0, 0.002, 5e-3, -4e-3, 6e-3]),
        ("both large", [1.0, -0.5, 0.8, -0.02, 0.01, 0.03]),
        ("rotation about one axis", [0.0, 0.0, 0.3, 0.0, 0.0, 0.0]),
    ]
    rng = grading.case_rng(41)
    for k in range(3):
        scale = np.r_[[0.02] * 3, [2e-3] * 3] * 10 ** rng.uniform(-1, 1, 6)
        motions.append((f"a drawn motion ({k + 1})", list(rng.normal(size=6) * scale)))
    return [Case((np.array(m),), step(np.array(m)), label) for label, m in motions]


@grading.exercise(
    CHAPTER,
    reference=lambda: servo_runs.WHStep(),
    forbid=("course_lib.wh.servo_runs.WHStep.__call__",),
    wrong=[
        lambda: _componentwise,
        lambda: _rpy_scaled,
        lambda: _one_cap,
        lambda: lambda m: np.asarray(m, float),  # no caps at all
    ],
)
def check_wh_step(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(M)`` → ΔM: angle-axis angle ≤ 0.5°, translation ≤ 0.8 mm (WH §III)."""
    return grading.check_function(
        "wh_step", answer, _step_cases(), grading.close(atol=1e-10), quiet=quiet
    )


# ---------------------------------------------------------------- 3. output shift, 12-D


def _network() -> mappings.NetworkMapping:
    rng = np.random.default_rng(4)
    S = rng.normal(0, 5, (40, 12)) + 50
    M = rng.uniform(-1, 1, (40, 6)) * protocol.WHConfig().motion_range
    model = nets.mlp([12, 100, 6], hidden="sigmoid", seed=4)
    return mappings.NetworkMapping.from_model(model, mappings.Normaliser.fit(S, M))


def _shift_cases() -> list[Case]:
    f = _network()
    rng = grading.case_rng(44)
    s_goal = rng.normal(0, 5, 12) + 50
    cases = [Case((f, s_goal, s_goal), np.zeros(6), "at S_g the shifted network is zero")]
    for i in range(3):
        s = rng.normal(0, 5, 12) + 50
        cases.append(Case((f, s_goal, s), f(s) - f(s_goal), f"another S (#{i + 1})"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: lambda f, s_goal: lambda s: f(s) - f(s_goal),
    forbid=("course_lib.core.servo.output_shift",),
    wrong=[
        lambda: lambda f, s_goal: lambda s: f(s - s_goal),  # shifts the input, not eq. 6
        lambda: lambda f, s_goal: lambda s: f(s_goal) - f(s),  # sign flipped
        lambda: lambda f, s_goal: lambda s: f(s),  # no shift
        lambda: lambda f, s_goal: lambda s: f(s) - f(np.zeros_like(s)),  # shifts by f(0)
    ],
)
def check_output_shift(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(f, s_goal)`` → the function S ↦ f(S) − f(S_g) (WH eq. 6) on the 12-D network."""

    def evaluate(f, s_goal, s):
        return answer(f, s_goal)(s)

    return grading.check_function(
        "output_shift",
        evaluate,
        _shift_cases(),
        grading.close(atol=1e-12),
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- observed directions (SVD)


def reference_observed_directions(jacobian, rtol):
    """How many motion directions a sensor group observes: the singular values of its Jacobian
    (rows: sensor components, columns: motion components) above ``rtol`` × the largest."""
    s = np.linalg.svd(np.asarray(jacobian, float), compute_uv=False)
    return int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0


def _with_singular_values(values, rows, seed):
    """A rows × 6 matrix with the given singular values and random orthonormal bases."""
    rng = grading.case_rng(seed)
    u, _ = np.linalg.qr(rng.normal(size=(rows, rows)))
    v, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    sigma = np.zeros((rows, 6))
    sigma[np.arange(len(values)), np.arange(len(values))] = values
    return u @ sigma @ v.T


def _direction_cases() -> list[Case]:
    images = [3.4, 2.5, 1.2, 0.9, 0.4, 0.03]
    return [
        Case((_with_singular_values(images, 8, 1), 0.05), 5, "8 × 6, one weak direction"),
        Case(
            (_with_singular_values(np.multiply(images, 100), 8, 2), 0.05), 5, "same, in 1/100 units"
        ),
        Case(
            (_with_singular_values([2.0, 0.35, 0.35], 4, 3), 0.05),
            3,
            "4 × 6, two equal singular values",
        ),
        Case(
            (_with_singular_values([3.3, 2.6, 2.2, 0.9, 0.7, 0.5], 12, 4), 0.05),
            6,
            "12 × 6, both sensor groups",
        ),
        Case((_with_singular_values(images, 8, 5), 0.005), 6, "8 × 6 with rtol 0.005"),
        *_drawn_direction_cases(),
    ]


def _drawn_direction_cases() -> list[Case]:
    """Drawn counts of strong directions (singular values ≥ 0.2 × the largest) among weak ones
    (≤ 0.01 × it), so that rtol = 0.05 separates them."""
    rng = grading.case_rng(46)
    cases = []
    for k in range(3):
        strong = int(rng.integers(1, 7))
        top = 10 ** rng.uniform(-2, 2)
        values = np.r_[
            top, top * rng.uniform(0.2, 1, strong - 1), top * rng.uniform(0, 0.01, 6 - strong)
        ]
        rows = int(rng.choice([6, 8, 12]))
        j = _with_singular_values(np.sort(values)[::-1], rows, 47 + k)
        cases.append(Case((j, 0.05), strong, f"drawn {rows} × 6 ({k + 1})"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_observed_directions,
    forbid=("numpy.linalg.matrix_rank",),
    wrong=[
        lambda: lambda j, rtol: int(np.linalg.matrix_rank(j)),  # the default tolerance: 6
        lambda: lambda j, rtol: int(min(np.shape(j))),  # the shape, not the rank
        lambda: lambda j, rtol: int(np.sum(np.linalg.svd(j, compute_uv=False) > rtol)),  # absolute
        lambda: (
            lambda j, rtol: int(np.sum(np.abs(np.linalg.eigvals(np.asarray(j)[:6, :6])) > rtol))
        ),
    ],
)
def check_observed_directions(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(jacobian, rtol)`` → the number of motion directions the sensors observe."""
    return grading.check_function(
        "observed_directions",
        answer,
        _direction_cases(),
        grading.equal,
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 5. collecting the samples


class _Reading:
    """What :meth:`WHCell.read` returns, as far as collecting samples needs it."""

    def __init__(self, vector: np.ndarray, faults: list[str]):
        self.vector, self.faults = vector, faults
        self.unguarded = vector

    @property
    def ok(self) -> bool:
        return not self.faults


class FakeCell:
    """Stands in for :class:`course_lib.wh.cell.WHCell` in the check: ``place_at_motion(m)``
    puts the gripper where ``m`` brings it back to the reference, ``read()`` senses a fixed
    affine function of that motion, with a fault (a blob out of view) where |x| is large."""

    def __init__(self, rng: np.random.Generator, x_limit: float):
        self._A = rng.normal(size=(12, 6)) * np.r_[[100.0] * 3, [1e3] * 3]
        self._b = rng.uniform(20.0, 140.0, size=12)
        self._x_limit = x_limit
        self._motion = np.zeros(6)

    def place_at_motion(self, motion) -> np.ndarray:
        self._motion = np.array(motion, dtype=float)
        return np.eye(4)

    def read(self, noise: bool | None = None) -> _Reading:
        vector = self._A @ self._motion + self._b
        out = abs(self._motion[3]) > self._x_limit
        return _Reading(vector, ["left: blob 2 out of view"] if out else [])


def reference_collect_samples(cell, motions):
    """(S, M): for each motion whose reading is usable, the sensor vector there and the motion."""
    S, M = [], []
    for m in motions:
        cell.place_at_motion(m)
        reading = cell.read()
        if reading.ok:
            S.append(reading.vector)
            M.append(np.asarray(m, dtype=float))
    return np.array(S).reshape(-1, 12), np.array(M).reshape(-1, 6)


def _samples_close(received, expected) -> bool:
    if not isinstance(received, tuple | list) or len(received) != 2:
        return False
    compare = grading.close(rtol=1e-9, atol=1e-9)
    pairs = zip(received, expected, strict=True)
    return all(compare(np.asarray(r, dtype=float), e) for r, e in pairs)


def _collect_cases() -> list[Case]:
    rng = grading.case_rng(404)
    cases = []
    for k, (n, limit) in enumerate([(6, 0.010), (9, 0.005), (4, 1.0), (3, 0.0)]):
        motions = rng.uniform(-1, 1, size=(n, 6)) * np.r_[[0.08] * 3, [0.015, 0.025, 0.007]]
        cell = FakeCell(rng, limit)
        expected = reference_collect_samples(cell, motions)
        cell.place_at_motion(np.zeros(6))
        what = "none usable" if limit == 0.0 else f"{n} motions"
        cases.append(Case((cell, motions), expected, f"cell {k + 1}, {what}"))
    return cases


def _keep_all(cell, motions):  # a faulty reading kept as if it were one
    S, M = [], []
    for m in motions:
        cell.place_at_motion(m)
        S.append(cell.read().vector)
        M.append(np.asarray(m, float))
    return np.array(S).reshape(-1, 12), np.array(M).reshape(-1, 6)


def _motion_out(cell, motions):  # records the motion away from the reference, −m
    S, M = reference_collect_samples(cell, motions)
    return S, -M


def _read_first(cell, motions):  # reads before placing: each reading belongs to the last motion
    S, M = [], []
    for m in motions:
        reading = cell.read()
        cell.place_at_motion(m)
        if reading.ok:
            S.append(reading.vector)
            M.append(np.asarray(m, float))
    return np.array(S).reshape(-1, 12), np.array(M).reshape(-1, 6)


def _flat_when_empty(cell, motions):  # np.array([]) has shape (0,), not (0, 12)
    S, M = [], []
    for m in motions:
        cell.place_at_motion(m)
        reading = cell.read()
        if reading.ok:
            S.append(reading.vector)
            M.append(np.asarray(m, float))
    return np.array(S), np.array(M)


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_collect_samples,
    wrong=[
        lambda: _keep_all,
        lambda: _motion_out,
        lambda: _read_first,
        lambda: _flat_when_empty,
        lambda: lambda cell, motions: reference_collect_samples(cell, motions[:-1]),
    ],
    forbid=("course_lib.wh.protocol.collect_usable",),
)
def check_collect_samples(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(cell, motions)`` → (S, M): the usable readings after each motion, and the motions
    (WH §II-A's training samples)."""
    return grading.check_function(
        "collect_samples",
        answer,
        _collect_cases(),
        _samples_close,
        show_inputs=False,
        quiet=quiet,
    )
