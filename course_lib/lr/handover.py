"""The short-range controller the combined system hands over to (LR §VIII): Chapter 06's learned
SRC from its artifacts, or a scripted stand-in that steps to a rim grasp point it computes from
the true bowl position (it cheats; the speed bound of the oracle uses the same point)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from course_lib.lr import combined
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
