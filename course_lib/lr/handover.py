"""The short-range controller the combined system hands over to (LR §VIII): Chapter 06's learned
SRC from its artifacts, or a scripted stand-in that steps to a rim grasp point it computes from
the true bowl position (it cheats; the oracle's speed reference uses the same point). Also
Chapter 08's student system: the student's kept σ, SRC and LRC (:func:`kept_system`) under
their hand-over loop on the real cell (:class:`LoopCell`, :func:`loop_attempts`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from course_lib.lr import combined
from course_lib.lr.long_range import LongRangeController
from course_lib.lr.types import Cell, HandObservation


@dataclass
class ShortRange:
    """The short-range controller the combined system hands over to, and where it came from."""

    controller: combined.ShortRangePolicy  # actions, and the one decision to grasp
    kind: str  # "learned (…)" or "scripted stand-in (…)"
    files: dict = field(default_factory=dict)  # artifact name → sha256 (learned only)


def rim_grasp_point(cell: Cell, height: float = 0.10) -> np.ndarray:
    """A tool position known to grasp the bowl where it is now (reads the true bowl position).

    The rim point 6 cm from the bowl's centre along the fingers' closing axis, on the side facing
    the area's centre along x (the far side is out of the tool's reach near the area's ends) —
    or, for a bowl within 2 cm of the centre, on the tool's side, so the choice cannot flip while
    the hand turns — at ``height``: the LRC's 10 cm, safely above the rim, from where the grasp
    test descends.
    """
    bowl = np.asarray(cell.bowl_position[:2], float)
    axis = np.asarray(cell.tool_rotation[:2, 0], float)
    axis *= np.sign(axis[0]) / np.linalg.norm(axis)  # the closing axis is close to +x
    if abs(bowl[0]) >= 0.02:
        side = -np.sign(bowl[0])
    else:
        side = 1.0 if cell.tool_position[0] >= bowl[0] else -1.0
    xy = bowl + side * 0.06 * axis
    lo, hi = cell.config.area_low, cell.config.area_high
    return np.clip(np.array([*xy, height]), lo, hi)


class ScriptedSRC:
    """A stand-in SRC that steps towards :func:`rim_grasp_point` (it cheats: true positions)."""

    heights = None  # it acts at any height

    def __init__(self, cell: Cell):
        self.cell = cell

    def __call__(self, obs: HandObservation) -> np.ndarray:
        err = rim_grasp_point(self.cell) - obs.tool
        return np.where(np.abs(err) > 0.0025, np.sign(err), 0).astype(int)

    def should_grasp(self, obs: HandObservation) -> bool:
        """Within 5 mm of the rim grasp point."""
        err = rim_grasp_point(self.cell)[:2] - self.cell.tool_position[:2]
        return bool(np.linalg.norm(err) < 0.005)

    def sigma(self, obs: HandObservation) -> float | None:
        return float(self.should_grasp(obs))


def scripted_short_range(cell: Cell) -> ShortRange:
    """The scripted stand-in, for when no learned SRC is available."""
    return ShortRange(ScriptedSRC(cell), "scripted stand-in (reads the true bowl position)")


def learned_short_range(root: Path | None = None) -> ShortRange | None:
    """Chapter 06's SRC policy and success predictor, or None if not available: those in
    ``root`` (written by this run's ``reproduce lr-src``) if both are there, else the committed
    ones in ``course_lib/data``."""
    try:
        from course_lib.lr import short_range
    except ImportError:
        return None
    policy, predictor = short_range.POLICY_PATH, short_range.PREDICTOR_PATH
    if root is not None and (root / policy.name).exists() and (root / predictor.name).exists():
        policy, predictor = root / policy.name, root / predictor.name
    if not (policy.exists() and predictor.exists()):
        return None
    controller = short_range.load_src(policy, predictor)
    files = {p.name: _sha256(p) for p in (policy, predictor)}
    kind = f"learned (NFQ policy and predictor: {policy.name}, {predictor.name})"
    if policy != short_range.POLICY_PATH:
        kind += f" from {policy.parent}"
    return ShortRange(controller, kind, files)


def _sha256(path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def short_range(cell: Cell, root: Path | None = None) -> ShortRange:
    """The learned SRC when Chapter 06's artifacts exist (see :func:`learned_short_range`),
    else the scripted stand-in."""
    return learned_short_range(root) or scripted_short_range(cell)


def descent_time(cell: Cell) -> float:
    """Seconds the cell's grasp test spends descending from the current height before closing."""
    cfg = cell.config
    hop = cfg.grasp_speed * cfg.control_period
    return (
        float(np.ceil(max(cell.tool_position[2] - cfg.grasp_height, 0.0) / hop - 1e-9))
        * cfg.control_period
    )


def kept_system(
    sigma: dict | None, policy: dict | None, lrc: dict | None
) -> tuple[LongRangeController, ShortRange, dict[str, str]]:
    """Chapter 08's system from the student's kept arrays (``workbook.load_arrays`` of "sigma",
    "src_policy" and "lrc", Chapters 05–07); each part that is None or does not load is the
    committed one, with a printed note. Returns the LRC, the SRC and, per part, "yours" or
    "committed"."""
    from course_lib.core import saved_policies
    from course_lib.lr import reduced_src, results, short_range, success

    parts: dict[str, str] = {}

    def kept(name: str, arrays: dict | None, build: Callable, committed: Callable):
        if arrays is not None:
            try:
                part = build(arrays)
                parts[name] = "yours"
                return part
            except Exception as e:  # a kept part that does not load falls back, visibly
                print(f"[{name}] your kept arrays do not load ({e!r}): using the committed one.")
        parts[name] = "committed"  # (workbook.load_arrays said that none was kept)
        return committed()

    predictor = kept(
        "sigma",
        sigma,
        success.from_arrays,
        lambda: success.load_predictor(short_range.PREDICTOR_PATH),
    )
    q = kept(
        "src_policy",
        policy,
        reduced_src.policy_from_arrays,
        lambda: saved_policies.load_policy(short_range.POLICY_PATH),
    )
    model = kept(
        "lrc",
        lrc,
        LongRangeController.from_arrays,
        lambda: LongRangeController.load(results.LRC_WEIGHTS),
    )
    kind = ", ".join(f"{k}: {v}" for k, v in parts.items())
    return model, ShortRange(short_range.ShortRangeController(q, predictor), kind), parts


class LoopCell:
    """The cell as Chapter 08's hand-over exercise drives it: ``observe``, ``step(action)``,
    ``move_to(target)`` for one control period, and ``grasp_test()`` → whether the bowl came
    along (the calls of ``course_lib.course.checks.ch08.FakeCell``)."""

    def __init__(self, cell: Cell):
        self.cell = cell

    def observe(self) -> HandObservation:
        return self.cell.observe()

    def step(self, action) -> HandObservation:
        return self.cell.step(action)

    def move_to(self, target) -> HandObservation:
        return self.cell.move_to(target, max_time=self.cell.config.control_period)

    def grasp_test(self) -> bool:
        return bool(self.cell.grasp_test().success)


def loop_attempts(
    cell: Cell,
    hand_over: Callable,
    lrc: LongRangeController,
    short: ShortRange,
    starts: np.ndarray,
    bowls: np.ndarray,
    progress: Callable | None = None,
) -> list[tuple[str, list[str]]]:
    """``hand_over(cell, lrc_target, src_action, should_grasp)`` (Chapter 08's exercise) from
    each start (x, y, z) with the bowl at each (x, y), on a :class:`LoopCell`: (outcome, modes)
    per attempt."""
    starts, bowls = np.asarray(starts, float), np.asarray(bowls, float)
    if starts.ndim != 2 or starts.shape[1] != 3 or bowls.shape != (len(starts), 2):
        raise ValueError(f"need starts (n, 3) and bowls (n, 2), got {starts.shape}, {bowls.shape}")
    src = short.controller
    out = []
    items = range(len(starts)) if progress is None else progress(range(len(starts)))
    for i in items:
        cell.reset(tool_xyz=starts[i], bowl_xy=bowls[i])
        outcome, modes = hand_over(LoopCell(cell), lrc.target, src, src.should_grasp)
        out.append((str(outcome), list(modes)))
    return out
