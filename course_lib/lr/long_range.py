"""The long-range controller (LRC): table-camera image point → tool position (LR §VII).

A single static camera cannot tell depth well along its viewing direction (LR §IV-A), and it
sees the object only coarsely; the LRC's job is merely to bring the hand camera close enough that
the object lies in the short-range controller's activation area, ``max_i |ι_i^H| ≤ 0.9``.
It is learned by supervised regression, not by reinforcement: an MLP 2–20–20–2 maps the object's
table-camera point (ι_x^T, ι_y^T) to the tool position (τ_x, τ_y) that "holds" the object, and the
tool is driven to that point at a fixed height of 10 cm, re-evaluated for every camera frame.

Data collection (LR §VII: "placing the object in the arm's gripper and moving it along the
working area"). In simulation we carry the bowl kinematically: the tool sweeps the working area
along a lawn-mower path at the LRC's height and, every control period, the bowl is placed on the
table directly below it (at ``hold_offset``), the table camera is read and the pair
(ι^T, τ_xy) recorded. This keeps what matters in the paper's procedure — every pair relates the
object's image to the tool position that is on top of it, with the arm in the camera's view as it
will be when the LRC arrives — without a physical grasp for each of 758 frames; the bowl rests on
the table rather than hanging in the fingers, so there is no parallax between the training and
the test height of the object.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from course_lib.core import artifacts, nets, papers, validate
from course_lib.core.bisection import bisect
from course_lib.lr.activation import ACTIVATION, hand_distance
from course_lib.lr.types import Cell, HandObservation


@dataclass(frozen=True)
class LRCConfig:
    """The LRC's defaults (LR §VII)."""

    n_pairs: int = papers.LRC_PAIRS  # training pairs (ι^T, τ) (LR §VII)
    hidden: tuple[int, ...] = (20, 20)  # two hidden layers of 20 sigmoid units (LR §VII)
    epochs: int = 300  # Rprop iterations, after which the training error converged (LR §VII)
    height: float = 0.10  # m: fixed tool height τ_z of the LRC's target (LR §VII, = SRC start)
    area: tuple[float, float] = (0.30, 0.20)  # m: swept x, y: the object's 30 cm range (LR §III)
    rows: int = 10  # lawn-mower rows of the collection sweep across the area's short side
    hold_offset: tuple[float, float] = (0.0, 0.0)  # m: bowl centre relative to the tool (x, y)
    settle_tolerance: float = 0.003  # m: the LRC move has arrived when the tool is this close
    max_move_time: float = 8.0  # s: evaluation waits at most this long for the LRC move
    seed: int = 0  # network initialisation

    def __post_init__(self) -> None:
        validate.count(self.n_pairs, "n_pairs", low=10)
        if not self.hidden:
            raise ValueError(f"hidden must be positive layer widths, got {self.hidden}")
        validate.counts(self.hidden, "hidden", low=1)
        validate.count(self.epochs, "epochs", low=1)
        validate.real(
            self.height, "height (m; the area is 20 cm tall)", low=0.0, high=0.20, open_low=True
        )
        validate.reals(self.area, "area", 2, low=0.0, open_low=True)
        validate.count(self.rows, "rows", low=2)
        validate.reals(self.hold_offset, "hold_offset", 2)
        validate.positive(self.settle_tolerance, "settle_tolerance")
        validate.positive(self.max_move_time, "max_move_time")
        validate.count(self.seed, "seed")


def sweep_path(config: LRCConfig = LRCConfig(), n: int | None = None) -> np.ndarray:
    """``n`` tool points (x, y) evenly spaced along a lawn-mower path over the area, shape (n, 2).

    The rows run along the long side (x), stepping across the short side (y); the path starts at
    the corner (−x, −y). Centred on the working-area frame's origin.
    """
    n = config.n_pairs if n is None else validate.count(n, "n (points)", low=2)
    hx, hy = config.area[0] / 2, config.area[1] / 2
    ys = np.linspace(-hy, hy, config.rows)
    path = []
    for i, y in enumerate(ys):
        xs = (-hx, hx) if i % 2 == 0 else (hx, -hx)
        path += [(xs[0], y), (xs[1], y)]
    corners = np.asarray(path)
    seg = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, corners[:, 0]), np.interp(t, s, corners[:, 1])])


@dataclass
class Pairs:
    """Collected training pairs: table-camera points (n, 2) and tool positions (n, 2) in metres."""

    table: np.ndarray
    tool: np.ndarray
    missed: int = 0  # sweep points where the table camera did not see the bowl (skipped)

    def __len__(self) -> int:
        return len(self.table)

    def split(self, fraction: float, rng: np.random.Generator) -> tuple[Pairs, Pairs]:
        """Random (train, held-out) split with ``fraction`` of the pairs held out."""
        validate.real(fraction, "fraction", low=0.0, high=1.0, open_low=True, open_high=True)
        idx = rng.permutation(len(self))
        k = int(round(fraction * len(self)))
        held, train = idx[:k], idx[k:]
        return Pairs(self.table[train], self.tool[train]), Pairs(self.table[held], self.tool[held])


def carry_pairs(
    cell: Cell, path, height: float, half: np.ndarray, offset: tuple[float, float] = (0.0, 0.0)
) -> Pairs:
    """Carry the bowl along ``path`` and record (ι^T, τ_xy) every control period (LR §VII).

    For each point of ``path`` (an iterable of (x, y)): one control period of ``move_to`` at
    ``height``, the bowl put on the table below where the tool now is (clipped into ±``half``,
    the bowl's range; then moved by ``offset``), the table camera read. A frame without a
    detection is skipped and counted in ``missed``. ``cell`` is a
    :class:`course_lib.lr.cell.JacoCell` or anything with its ``move_to``, ``tool_position``,
    ``set_bowl_xy``, ``observe`` and ``config.control_period``.
    """
    period = cell.config.control_period
    half, shift = np.asarray(half, dtype=float), np.asarray(offset, dtype=float)
    table, tool, missed = [], [], 0
    for p in path:
        cell.move_to((p[0], p[1], height), max_time=period)
        held = np.clip(cell.tool_position[:2], -half, half)  # tracking error ≤ mm off the path
        cell.set_bowl_xy(held + shift)
        obs = cell.observe()
        if obs.table is None:
            missed += 1
            continue
        table.append(obs.table)
        tool.append(obs.tool[:2])
    return Pairs(
        np.asarray(table, float).reshape(-1, 2), np.asarray(tool, float).reshape(-1, 2), missed
    )


def collect_pairs(
    cell: Cell, config: LRCConfig = LRCConfig(), n: int | None = None, progress=None
) -> Pairs:
    """Reset the cell at the start of the sweep path and :func:`carry_pairs` along it.

    ``n`` overrides ``config.n_pairs``; the bowl is held at ``config.hold_offset`` from the tool.
    """
    path = sweep_path(config, n)
    half = np.asarray(config.area, dtype=float) / 2
    cell.reset(tool_xyz=(*path[0], config.height), bowl_xy=path[0] + config.hold_offset)
    points = path if progress is None else progress(path)
    return carry_pairs(cell, points, config.height, half, config.hold_offset)


class LongRangeController:
    """The trained LRC: ``target(ι^T)`` → tool position (x, y, height) in the working-area frame.

    The network's outputs are the tool coordinates scaled by the area's half-size, so that
    Rprop sees targets in [−1, 1]; ``target`` undoes the scaling.
    """

    def __init__(self, model: torch.nn.Module, config: LRCConfig = LRCConfig(), history=None):
        self.model, self.config = model, config
        self.metadata: dict = {}  # what the artifact stored (set by load)
        self.scale = np.asarray(config.area, dtype=float) / 2
        self.history = np.asarray([] if history is None else history, dtype=float)

    def predict(self, table: np.ndarray) -> np.ndarray:
        """Tool positions (…, 2) in metres for table-camera points (…, 2)."""
        x = validate.array(table, "table points", finite=False)
        if x.ndim == 0 or x.shape[-1] != 2:
            raise ValueError(f"table points must have shape (..., 2), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("table points contain non-finite values (object not visible?)")
        return nets.predict(self.model, x.reshape(-1, 2)).reshape(x.shape) * self.scale

    def target(self, table: np.ndarray) -> np.ndarray:
        """The LRC's tool target (τ_x, τ_y, τ_z = height) for one table-camera point (LR §VII)."""
        return np.append(
            self.predict(np.asarray(table, dtype=float).reshape(2)), self.config.height
        )

    def save(self, path: Path, **metadata: Any) -> None:
        """Weights and config to ``.npz`` (no pickles); ``metadata`` is stored as JSON."""
        arrays = {f"p{i}": p.detach().numpy() for i, p in enumerate(self.model.parameters())}
        meta = {"config": asdict(self.config), **metadata}
        artifacts.save_npz(path, {"history": self.history, **arrays}, meta)

    def arrays(self, **metadata: Any) -> dict[str, np.ndarray]:
        """What :meth:`save` writes, as named arrays (e.g. for ``workbook.save_arrays``)."""
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "lrc.npz"
            self.save(path, **metadata)
            with np.load(path, allow_pickle=False) as f:
                return {k: f[k] for k in f.files}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> LongRangeController:
        """An LRC from :meth:`arrays`' output; ArtifactError for anything else."""
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "lrc.npz"
            artifacts.save_npz(path, arrays)
            return cls.load(path)

    @classmethod
    def load(cls, path: Path) -> LongRangeController:
        """An LRC written by :meth:`save`; ArtifactError naming the file for anything else."""
        with artifacts.open_npz(path, "long-range controller", ["metadata", "history"]) as f:
            meta = artifacts.metadata(f, ["config"])
            cfg = meta["config"]
            fields: dict[str, Any] = {
                k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()
            }
            config = LRCConfig(**fields)
            model = nets.mlp([2, *config.hidden, 2], hidden="sigmoid", seed=config.seed)
            params = list(model.parameters())
            with torch.no_grad():
                for i, p in enumerate(params):
                    p.copy_(torch.as_tensor(artifacts.array(f, f"p{i}", tuple(p.shape))))
            lrc = cls(model, config, artifacts.array(f, "history", (None,)))
        lrc.metadata = meta
        return lrc


class OffsetLRC:
    """An LRC whose every target is shifted by a fixed table offset: an injected LRC error.

    The shifted target is clipped into the box ``low`` … ``high`` (e.g. the cell's travel
    limits), so that the arm can arrive and the move settles; :meth:`realised` says how much of
    the offset survived the clip. Used to probe how large an LRC error LR Fig. 6 tolerates.
    """

    def __init__(
        self,
        lrc: LongRangeController,
        offset: np.ndarray,
        low: np.ndarray | None = None,
        high: np.ndarray | None = None,
    ):
        self.lrc, self.config = lrc, lrc.config
        self.offset = validate.array(offset, "offset (m, x and y)", (2,))
        self.low = None if low is None else validate.array(low, "low", (3,))
        self.high = None if high is None else validate.array(high, "high", (3,))
        if self.low is not None and self.high is not None and np.any(self.low > self.high):
            raise ValueError(f"low must not exceed high, got {self.low} and {self.high}")

    def predict(self, table: np.ndarray) -> np.ndarray:
        """The wrapped LRC's tool positions (…, 2), unshifted."""
        return self.lrc.predict(table)

    def target(self, table: np.ndarray) -> np.ndarray:
        """The wrapped LRC's target moved by ``offset`` and clipped into the box."""
        t = self.lrc.target(table) + np.append(self.offset, 0.0)
        lo = -np.inf if self.low is None else self.low
        hi = np.inf if self.high is None else self.high
        return np.clip(t, lo, hi)

    def realised(self, table: np.ndarray) -> np.ndarray:
        """The offset (x, y) this table point's target actually gets after the clip."""
        return self.target(table)[:2] - self.lrc.target(table)[:2]


def train_lrc(
    pairs: Pairs, config: LRCConfig = LRCConfig(), step: Callable | None = None
) -> LongRangeController:
    """Fit the 2–20–20–2 MLP to the pairs with full-batch Rprop, 300 epochs (LR §VII).

    ``step`` is a numpy Rprop step (Chapter 05's ``rprop_step``) run by
    :func:`course_lib.core.step_training.train_with_step`; None: ``torch.optim.Rprop``."""
    if not isinstance(pairs, Pairs):
        raise validate.ArgumentTypeError(f"pairs must be long_range.Pairs, got {pairs!r}")
    if not isinstance(config, LRCConfig):
        raise validate.ArgumentTypeError(f"config must be an LRCConfig, got {config!r}")
    if len(pairs) < 2:
        raise ValueError(f"need at least 2 pairs to train, got {len(pairs)}")
    model = nets.mlp([2, *config.hidden, 2], hidden="sigmoid", seed=config.seed)
    scale = np.asarray(config.area, dtype=float) / 2
    rprop = nets.RpropConfig(epochs=config.epochs)
    if step is None:
        history = nets.train_rprop(model, pairs.table, pairs.tool / scale, rprop)
    else:
        from course_lib.core import step_training

        history = step_training.train_with_step(model, pairs.table, pairs.tool / scale, step, rprop)
    return LongRangeController(model, config, history)


def prediction_error(lrc: LongRangeController, pairs: Pairs) -> np.ndarray:
    """Euclidean error (m) of the LRC's tool prediction on each pair."""
    return np.linalg.norm(lrc.predict(pairs.table) - pairs.tool, axis=1)


def affine_fit(table: np.ndarray, tool: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares affine baseline τ ≈ A ι^T + b; returns (A (2, 2), b (2,))."""
    x, y = validate.array(table, "table"), validate.array(tool, "tool")
    if x.ndim != 2 or x.shape[1] != 2 or y.shape != x.shape:
        raise ValueError(f"table and tool must both have shape (n, 2), got {x.shape}, {y.shape}")
    design = np.column_stack([x, np.ones(len(x))])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    return coef[:2].T, coef[2]


def image_jacobian(pairs: Pairs) -> np.ndarray:
    """The table camera's average image Jacobian dι^T/dτ (2×2, image units per metre).

    Fitted by least squares, ι^T ≈ J τ + c, over all pairs; its singular values say how far the
    image point moves per metre along the best- and the worst-resolved direction (LR §IV-A).
    """
    J, _ = affine_fit(pairs.tool, pairs.table)
    return J


def worst_direction(J: np.ndarray) -> tuple[np.ndarray, float]:
    """The unit table direction the camera resolves worst, and its resolution ratio.

    The right singular vector of the smallest singular value of ``J`` (sign: positive y, or
    positive x when y is zero) and σ_min / σ_max (1: isotropic; near 0: no depth at all).
    """
    J = validate.array(J, "J", (2, 2))
    _, s, vt = np.linalg.svd(J)
    d = vt[-1]
    if d[1] < 0 or (d[1] == 0 and d[0] < 0):
        d = -d
    return d, float(s[-1] / s[0])


def activation_extent(
    cell: Cell,
    height: float = 0.10,
    limit: float = ACTIVATION,
    reach: tuple[float, float] = (0.15, 0.10),
    tol: float = 0.001,
) -> dict[str, float]:
    """How far the bowl may lie from the tool, along ±x and ±y, with max_i |ι_i^H| ≤ ``limit``.

    The tool stands at (0, 0, ``height``); for each direction the bowl's offset is bisected to
    ``tol`` m between 0 and ``reach`` (the bowl's range). An offset still inside at ``reach`` is
    reported as ``reach`` (the true extent is at least that). Keys "+x", "-x", "+y", "-y", metres.
    """

    def inside(offset: np.ndarray) -> bool:
        return hand_distance(cell.reset(tool_xyz=(0.0, 0.0, height), bowl_xy=offset).hand) <= limit

    out = {}
    for name, unit, r in [
        ("+x", (1, 0), reach[0]),
        ("-x", (-1, 0), reach[0]),
        ("+y", (0, 1), reach[1]),
        ("-y", (0, -1), reach[1]),
    ]:
        u = np.asarray(unit, dtype=float)
        if not inside(0.0 * u):
            out[name] = 0.0
            continue
        if inside(r * u):
            out[name] = r
            continue

        def along(d: float, u: np.ndarray = u) -> bool:
            return inside(d * u)

        out[name] = bisect(along, 0.0, r, tol=tol)
    return out


@dataclass
class MoveResult:
    """One LRC move: where it ended and what the hand camera saw there."""

    hand_distance: float  # max_i |ι_i^H| at the end (inf: not visible)
    time: float  # s of simulated time the move took
    settled: bool  # the tool arrived within settle_tolerance of the LRC target
    table_faults: int  # frames without a table-camera detection (the arm held still)
    trace: list = field(default_factory=list)  # tool positions (3,) per frame


def lrc_command(
    cell: Cell, lrc: LongRangeController, obs: HandObservation
) -> tuple[Any, np.ndarray | None]:
    """One LRC frame: re-evaluate the target from this frame's table point and move one period.

    A frame without a table-camera detection is a sensor fault: the arm holds still for that
    period (zero motion) instead of driving on a stale or made-up target. Returns the new
    observation and the target (``None`` on a fault).
    """
    if obs.table is None:
        return cell.step(np.zeros(3, dtype=int)), None
    target = lrc.target(obs.table)
    return cell.move_to(target, max_time=cell.config.control_period), target


def run_lrc_move(
    cell: Cell,
    lrc: LongRangeController,
    on_frame: Callable[[Any], None] | None = None,
) -> MoveResult:
    """Drive the LRC from the cell's current state until the tool settles (LR §VII evaluation)."""
    cfg = lrc.config
    t0 = cell.time
    obs = cell.observe()
    faults, trace = 0, []
    settled = False
    while cell.time - t0 < cfg.max_move_time - 1e-9:
        obs, target = lrc_command(cell, lrc, obs)
        trace.append(np.asarray(obs.tool, dtype=float).copy())
        if on_frame is not None:
            on_frame(obs)
        if target is None:
            faults += 1
            continue
        if np.linalg.norm(obs.tool - target) < cfg.settle_tolerance:
            settled = True
            break
    return MoveResult(hand_distance(obs.hand), cell.time - t0, settled, faults, trace)


def evaluate_lrc(
    cell: Cell,
    lrc: LongRangeController,
    bowl_xy: np.ndarray,
    start_xyz: np.ndarray,
    progress=None,
) -> list[MoveResult]:
    """For each object position: reset with the tool at its start, run the LRC move, measure.

    ``bowl_xy`` (n, 2) and ``start_xyz`` (n, 3) in the working-area frame.
    """
    bowl_xy, start_xyz = validate.array(bowl_xy, "bowl_xy"), validate.array(start_xyz, "start_xyz")
    if bowl_xy.ndim != 2 or bowl_xy.shape[1] != 2 or start_xyz.shape != (len(bowl_xy), 3):
        raise ValueError(
            f"need bowl_xy (n, 2) and start_xyz (n, 3), got {bowl_xy.shape}, {start_xyz.shape}"
        )
    results = []
    items = range(len(bowl_xy)) if progress is None else progress(range(len(bowl_xy)))
    for i in items:
        cell.reset(tool_xyz=start_xyz[i], bowl_xy=bowl_xy[i])
        results.append(run_lrc_move(cell, lrc))
    return results
