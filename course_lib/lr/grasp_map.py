"""Grasp tests over many start poses, serial or on worker processes, and the grasp map.

A grasp map (Chapter 00, ``reproduce jaco-cell``) runs the cell's real grasp test
(:meth:`course_lib.lr.cell.JacoCell.grasp_test`) from every point of a grid of tool positions
around the bowl: where grasping from the start height succeeds, the region the success
predictor σ has to learn (LR §IV-B, Fig. 3). A map's zones are its connected regions of
success; :func:`stability` retests points from slightly moved starts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from course_lib.core import artifacts, validate
from course_lib.lr.cell import JacoCell
from course_lib.lr.config import GraspOutcome, JacoConfig


@dataclass
class GraspMap:
    """Grasp tests over a grid of tool positions around the bowl (offsets from its centre, m)."""

    x: np.ndarray  # (nx,) tool x − bowl x
    y: np.ndarray  # (ny,) tool y − bowl y
    success: np.ndarray  # (ny, nx) bool
    lift: np.ndarray  # (ny, nx) m the bowl rose
    hand: np.ndarray  # (ny, nx, 2) hand-camera point (ι_x^H, ι_y^H) at the start, NaN: not seen
    bowl_xy: np.ndarray  # where the bowl stood (area frame)
    height: float  # tool height at the start of each test

    @property
    def cell_area(self) -> float:
        """Area one grid point stands for (m²)."""
        return float(np.diff(self.x).mean() * np.diff(self.y).mean())

    def save(self, path: Path) -> None:
        """The map as a compressed ``.npz`` (read back by :meth:`load`)."""
        arrays = {
            "x": self.x,
            "y": self.y,
            "success": self.success.astype(np.uint8),
            "lift": self.lift.astype(np.float32),
            "hand": self.hand.astype(np.float32),
            "bowl_xy": self.bowl_xy,
            "height": self.height,
        }
        artifacts.save_npz(path, arrays, compress=True)

    @classmethod
    def load(cls, path: Path) -> GraspMap:
        """A map written by :meth:`save` (no pickles; keys and shapes checked)."""
        keys = ("x", "y", "success", "lift", "hand", "bowl_xy", "height")
        with artifacts.open_npz(path, "grasp map", keys) as f:
            x, y = artifacts.array(f, "x", (None,)), artifacts.array(f, "y", (None,))
            grid = (len(y), len(x))
            artifacts.array(f, "success", grid)
            artifacts.array(f, "lift", grid)
            validate.array(f["hand"], "entry 'hand'", (*grid, 2), finite=False)
            return cls(
                f["x"],
                f["y"],
                f["success"].astype(bool),
                f["lift"].astype(float),
                f["hand"].astype(float),
                artifacts.array(f, "bowl_xy", (2,)),
                float(artifacts.array(f, "height", ())),
            )


def grasp_tests(
    cell: JacoCell, tools, bowls, workers: int | None = 1, progress=None
) -> list[tuple[np.ndarray | None, GraspOutcome]]:
    """A grasp test from each start (tool xyz, bowl xy), each from a fresh reset: per start the
    hand-camera point at the start (None: bowl not seen) and the outcome.

    The tests are independent, so ``workers`` > 1 (None: :func:`course_lib.core.parallel.
    default_workers`) runs them on spawned processes, each with a cell of this one's config;
    a reset leaves nothing of the previous test, so the outcomes are the serial ones.
    ``progress`` wraps the stream of results (e.g. tqdm; called with ``total=``).
    """
    from course_lib.core import parallel

    starts = [
        (np.asarray(t, float), np.asarray(b, float)) for t, b in zip(tools, bowls, strict=True)
    ]
    workers = parallel.default_workers() if workers is None else workers
    if workers == 1:
        wrap = progress or (lambda results, **_: results)
        return list(wrap((_grasp_from(cell, *s) for s in starts), total=len(starts)))
    return parallel.map_ordered(
        _worker_grasp_test,
        starts,
        workers,
        initializer=_open_worker_cell,
        initargs=(cell.config, cell.render_table),
        chunksize=max(1, len(starts) // (8 * workers)),
        progress=progress,
    )


def _grasp_from(cell: JacoCell, tool, bowl) -> tuple[np.ndarray | None, GraspOutcome]:
    obs = cell.reset(tool_xyz=tool, bowl_xy=bowl)
    return obs.hand, cell.grasp_test()


_WORKER_CELL: JacoCell | None = None  # the cell of a grasp_tests worker process


def _open_worker_cell(config: JacoConfig, render_table: bool) -> None:
    global _WORKER_CELL
    _WORKER_CELL = JacoCell(config, render_table)


def _worker_grasp_test(start) -> tuple[np.ndarray | None, GraspOutcome]:
    if _WORKER_CELL is None:
        raise RuntimeError("a grasp_tests worker runs only after _open_worker_cell")
    return _grasp_from(_WORKER_CELL, *start)


def grasp_map(
    cell: JacoCell, x, y, bowl_xy=(0.0, 0.0), height=None, progress=None, workers: int | None = 1
) -> GraspMap:
    """Run a grasp test from every tool position (bowl + (x_j, y_i), height), each from a fresh
    reset (:func:`grasp_tests`, on ``workers`` processes). ``progress`` wraps the results."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    bowl = np.asarray(bowl_xy, float)
    height = cell.config.start_height if height is None else float(height)
    tools = [(bowl[0] + xj, bowl[1] + yi, height) for yi in y for xj in x]
    results = grasp_tests(cell, tools, [bowl] * len(tools), workers, progress)
    shape = (len(y), len(x))
    success = np.array([r[1].success for r in results], bool).reshape(shape)
    lift = np.array([r[1].lift for r in results], float).reshape(shape)
    nan = np.full(2, np.nan)
    hand = np.array([nan if r[0] is None else r[0] for r in results], float).reshape(*shape, 2)
    return GraspMap(x, y, success, lift, hand, bowl, height)


# ---------------------------------------------------------------- reading a map


def zones(gm: GraspMap, min_points: int = 3) -> list[dict]:
    """Connected regions of success (8-neighbourhood) with their centre, area and bearing."""
    min_points = validate.count(min_points, "min_points", low=1)
    labels, n = ndimage.label(gm.success, structure=np.ones((3, 3)))
    out = []
    for k in range(1, n + 1):
        ii, jj = np.nonzero(labels == k)
        if len(ii) < min_points:
            continue
        cx, cy = gm.x[jj].mean(), gm.y[ii].mean()
        out.append(
            {
                "centre_cm": [round(100 * float(cx), 1), round(100 * float(cy), 1)],
                "area_cm2": round(1e4 * len(ii) * gm.cell_area, 1),
                "distance_cm": round(100 * float(np.hypot(cx, cy)), 1),
                "bearing_deg": round(float(np.degrees(np.arctan2(cy, cx))), 1),  # from +x
            }
        )
    return sorted(out, key=lambda z: z["centre_cm"][0])


def border_mask(success: np.ndarray) -> np.ndarray:
    """Grid points with a differing outcome among their 8 neighbours."""
    success = np.asarray(success)
    if success.ndim != 2:
        raise ValueError(f"success must be a 2-D grid of outcomes, got shape {success.shape}")
    grown = ndimage.maximum_filter(success.astype(int), size=3)
    shrunk = ndimage.minimum_filter(success.astype(int), size=3)
    return grown != shrunk


def stability(
    cell: JacoCell,
    gm: GraspMap,
    rng: np.random.Generator,
    n: int,
    perturbation: float,
    workers: int | None = None,
    progress: Callable | None = None,
) -> dict:
    """Retest ``n`` random grid points from a start moved ``perturbation`` m in a random
    direction (the draws first, in the serial order; the tests on ``workers`` processes):
    {"interior" | "border": (fraction of outcomes kept, points)}."""
    border = border_mask(gm.success)
    picks = rng.choice(gm.success.size, size=min(n, gm.success.size), replace=False)
    cells, tools = [], []
    for flat in picks:
        i, j = np.unravel_index(flat, gm.success.shape)
        angle = rng.uniform(0, 2 * np.pi)
        dx, dy = perturbation * np.cos(angle), perturbation * np.sin(angle)
        tool = (gm.bowl_xy[0] + gm.x[j] + dx, gm.bowl_xy[1] + gm.y[i] + dy, gm.height)
        tools.append(np.clip(tool, cell.config.area_low, cell.config.area_high))
        cells.append((i, j))
    results = grasp_tests(cell, tools, [gm.bowl_xy] * len(tools), workers, progress)
    same: dict[str, list[bool]] = {"interior": [], "border": []}
    for (i, j), (_, outcome) in zip(cells, results, strict=True):
        agrees = outcome.success == gm.success[i, j]
        same["border" if border[i, j] else "interior"].append(agrees)
    return {k: (float(np.mean(v)) if v else float("nan"), len(v)) for k, v in same.items()}


def plot_map(gm: GraspMap, wall_radius=(0.061, 0.065)):
    """The map over tool positions with the bowl wall, and the same tests at the hand-camera
    point of their start (cf. LR Fig. 3)."""
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    sx, sy = np.diff(gm.x).mean() / 2, np.diff(gm.y).mean() / 2  # grid points at cell centres
    extent = 100 * np.array([gm.x[0] - sx, gm.x[-1] + sx, gm.y[0] - sy, gm.y[-1] + sy])
    ax.imshow(gm.success, origin="lower", extent=extent, cmap="Greens", vmin=0, vmax=1.3)
    t = np.linspace(0, 2 * np.pi, 200)
    for r in wall_radius:
        ax.plot(100 * r * np.cos(t), 100 * r * np.sin(t), color="tab:red", lw=1)
    ax.annotate("", (4, -8.5), (-4, -8.5), arrowprops={"arrowstyle": "<->"})
    ax.text(0, -8, "finger-closing axis", ha="center", fontsize=8)
    ax.set(xlabel="tool x − bowl x (cm)", ylabel="tool y − bowl y (cm)", aspect="equal")
    ax.set_title("grasp success over tool positions (green), bowl wall (red)", fontsize=9)
    seen = np.isfinite(gm.hand[..., 0])
    pts, ok = gm.hand[seen], gm.success[seen]
    bx.scatter(pts[~ok, 0], pts[~ok, 1], s=4, c="0.75", label="fail")
    bx.scatter(pts[ok, 0], pts[ok, 1], s=6, c="tab:green", label="success")
    bx.set(xlim=(-1, 1), ylim=(1, -1), xlabel=r"$\iota_x^H$", ylabel=r"$\iota_y^H$", aspect="equal")
    bx.set_title(
        "the same tests at the hand-camera point of their start (cf. LR Fig. 3)", fontsize=9
    )
    bx.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig
