"""Animations of robot runs that play inline in JupyterLab and in a rendered notebook.

A :class:`Recorder` attached to a cell (``with recorder.watching(cell): ...``) keeps the MuJoCo
state after every placement and control period: a few hundred floats, no rendering, and the
run's physics stays bit for bit the same. :func:`animate_run` then renders only the frames it
shows (at most ``max_frames``, evenly spread, first and last included) into synchronised panels:
scene cameras, sensor cameras with their detected features, curves with a moving marker, and
encodes them as a :class:`course_lib.sim.clips.Clip`. Everything runs headless: MuJoCo through
EGL, matplotlib through Agg.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import matplotlib.pyplot as plt
import mujoco
import numpy as np
from matplotlib.figure import Figure

from course_lib.sim.clips import MAX_BYTES, Clip, animate
from course_lib.sim.render import Camera
from course_lib.vision import blobs, colour

STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS  # time, qpos, qvel, act, mocap: enough to render


# ---------------------------------------------------------------- recording


@dataclass(frozen=True)
class Frame:
    """One recorded instant of a run."""

    index: int  # position in the recording
    time: float  # simulated time (s)
    state: np.ndarray  # MuJoCo full-physics state (mj_getState)
    values: dict[str, Any] = field(default_factory=dict)  # the recorder's measures


class Recorder:
    """Stores a cell's state each time the cell calls it (``cell.recorder = recorder``).

    ``measures`` maps names to ``f(cell)``, read at each frame (e.g. the tool height); they must
    not touch the cell's random generator or state. Recording stops with a ValueError after
    ``limit`` frames, so a forgotten recorder cannot fill the memory.
    """

    def __init__(
        self, measures: Mapping[str, Callable[[Any], Any]] | None = None, limit: int = 20_000
    ):
        if int(limit) < 1:
            raise ValueError(f"limit must be ≥ 1, got {limit!r}")
        self.measures = dict(measures or {})
        self.limit = int(limit)
        self.frames: list[Frame] = []
        self.model: mujoco.MjModel | None = None

    def __call__(self, cell: Any) -> None:
        if self.model is None:
            self.model = cell.model
        elif cell.model is not self.model:
            raise ValueError("a recorder records one cell's model; use a new Recorder")
        if len(self.frames) >= self.limit:
            raise ValueError(f"the recording reached its limit of {self.limit} frames")
        state = np.empty(mujoco.mj_stateSize(cell.model, STATE))
        mujoco.mj_getState(cell.model, cell.data, state, STATE)
        values = {name: f(cell) for name, f in self.measures.items()}
        self.frames.append(Frame(len(self.frames), float(cell.data.time), state, values))

    def __len__(self) -> int:
        return len(self.frames)

    def clear(self) -> None:
        self.frames.clear()

    @contextlib.contextmanager
    def watching(self, cell: Any) -> Iterator[Recorder]:
        """Attach to ``cell`` for the ``with`` block (restoring its previous recorder)."""
        previous, cell.recorder = cell.recorder, self
        try:
            yield self
        finally:
            cell.recorder = previous

    def values(self, name: str) -> np.ndarray:
        """One measure over the recording."""
        if name not in self.measures:
            raise ValueError(f"no measure named {name!r}; have {sorted(self.measures)}")
        return np.array([f.values[name] for f in self.frames])

    def times(self) -> np.ndarray:
        """Simulated time of each frame, from the recording's first (s)."""
        t = np.array([f.time for f in self.frames])
        return t - t[0] if len(t) else t

    def restore(self, index: int, data: mujoco.MjData) -> mujoco.MjData:
        """Put frame ``index``'s state into ``data`` (a scratch MjData of the same model)."""
        if self.model is None:
            raise ValueError("the recording is empty")
        mujoco.mj_setState(self.model, data, self.frames[index].state, STATE)
        mujoco.mj_forward(self.model, data)
        return data


def frame_indices(n: int, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` of ``n`` frames, evenly spread, strictly increasing, the first and
    the last included."""
    if int(n) < 1:
        raise ValueError(f"n must be ≥ 1 (an empty recording cannot be animated), got {n!r}")
    if int(max_frames) < 1:
        raise ValueError(f"max_frames must be ≥ 1, got {max_frames!r}")
    n, k = int(n), int(max_frames)
    if k >= n:
        return np.arange(n)
    if k == 1:
        return np.array([n - 1])
    return np.unique(np.round(np.linspace(0, n - 1, k)).astype(int))


# ---------------------------------------------------------------- panels of a robot run

Features = Callable[[np.ndarray], np.ndarray | None]  # image → (k, 2) pixel points, or None


@dataclass
class CameraView:
    """A camera panel: the model's camera ``camera``, rendered at ``width`` × ``height``.

    ``features(image)`` marks what a detector finds in each frame (crosses); ``reference``
    (k, 2) px is drawn as rings, e.g. the goal pattern of a servo.
    """

    camera: str
    width: int = 240
    height: int = 180
    title: str = ""
    features: Features | None = None
    reference: np.ndarray | None = None
    option: mujoco.MjvOption | None = None  # e.g. geom groups hidden from a hand camera

    def __post_init__(self) -> None:
        if not (8 <= int(self.width) <= 1024 and 8 <= int(self.height) <= 1024):
            raise ValueError(f"width and height must be in 8..1024, got {self.width, self.height}")
        if self.reference is not None:
            ref = np.asarray(self.reference, dtype=float)
            if ref.ndim != 2 or ref.shape[1] != 2:
                raise ValueError(f"reference must be (k, 2) pixel points, got {ref.shape}")
            self.reference = ref


@dataclass
class Curve:
    """A curve panel: ``values`` (one per recorded frame) against time, a marker at the frame."""

    values: Sequence[float] | np.ndarray
    ylabel: str
    title: str = ""
    log: bool = False
    goal: float | None = None  # a horizontal line, e.g. a threshold
    steps: bool = False  # against the frame index ("step") instead of the simulated time


def _render(recording: Recorder, views: Sequence[CameraView], shown: np.ndarray):
    """Images of every view at every shown frame, and their detected features."""
    model = recording.model
    data = mujoco.MjData(model)
    cams = [Camera(model, v.camera, v.width, v.height) for v in views]
    images: list[list[np.ndarray]] = [[] for _ in views]
    found: list[list[np.ndarray | None]] = [[] for _ in views]
    try:
        for i in shown:
            recording.restore(int(i), data)
            for j, (v, cam) in enumerate(zip(views, cams, strict=True)):
                cam.renderer.update_scene(data, camera=v.camera, scene_option=v.option)
                image = cam.renderer.render().copy()
                images[j].append(image)
                found[j].append(None if v.features is None else v.features(image))
    finally:
        for cam in cams:
            cam.close()
    return images, found


def _points(points: np.ndarray | None) -> np.ndarray:
    pts = np.empty((0, 2)) if points is None else np.asarray(points, float).reshape(-1, 2)
    return pts[np.all(np.isfinite(pts), axis=1)]


def _camera_panel(ax, view: CameraView, image: np.ndarray, points: np.ndarray | None):
    """Draw one camera image with its reference rings and detected points (crosses)."""
    im = ax.imshow(image, interpolation="nearest")
    ax.set_title(view.title or view.camera, fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])
    if view.reference is not None:
        ax.scatter(*view.reference.T, s=60, facecolors="none", edgecolors="cyan", lw=1.2)
    dots = ax.scatter(*_points(points).T, marker="+", s=50, c="yellow", lw=1.2)
    ax.set_xlim(-0.5, view.width - 0.5)
    ax.set_ylim(view.height - 0.5, -0.5)
    return im, dots


def frame_strip(
    recording: Recorder,
    views: Sequence[CameraView],
    frames: Sequence[int],
    labels: Sequence[str] | None = None,
    panel_inches: float = 2.4,
) -> Figure:
    """Chosen recorded frames as a static figure: one row per view, one column per frame
    (cyan rings: the reference; yellow crosses: what the detector found)."""
    n = len(recording)
    shown = np.asarray(frames, dtype=int).reshape(-1)
    if not len(shown) or shown.min() < 0 or shown.max() >= n:
        raise ValueError(f"frames must be indices of the {n} recorded frames, got {list(frames)}")
    if labels is not None and len(labels) != len(shown):
        raise ValueError(f"labels must name each of the {len(shown)} frames")
    if not views:
        raise ValueError("give at least one view")
    images, found = _render(recording, views, shown)
    t = recording.times()
    fig, axes = plt.subplots(
        len(views),
        len(shown),
        squeeze=False,
        figsize=(panel_inches * len(shown), panel_inches * 0.8 * len(views)),
    )
    for r, v in enumerate(views):
        for c, i in enumerate(shown):
            _camera_panel(axes[r, c], v, images[r][c], found[r][c])
            label = f"t = {t[i]:.1f} s" if labels is None else labels[c]
            axes[r, c].set_title(f"{v.title or v.camera}, {label}", fontsize=8)
    fig.tight_layout()
    return fig


def animate_run(
    recording: Recorder,
    views: Sequence[CameraView],
    curves: Sequence[Curve] = (),
    max_frames: int = 40,
    fps: float = 8.0,
    caption: Callable[[Frame], str] | None = None,
    panel_inches: float = 2.6,
    dpi: int = 72,
    max_bytes: int = MAX_BYTES,
) -> Clip:
    """The recorded run as synchronised panels: ``views`` side by side, then ``curves``.

    ``caption(frame)`` titles each frame (default: the simulated time).
    """
    t0 = time.perf_counter()
    n = len(recording)
    shown = frame_indices(n, max_frames)
    if not views and not curves:
        raise ValueError("give at least one view or curve")
    series = []
    for c in curves:
        v = np.asarray(c.values, dtype=float)
        if v.shape != (n,):
            raise ValueError(f"curve {c.ylabel!r} has {v.shape} values for {n} recorded frames")
        series.append(v)
    images, found = _render(recording, views, shown)
    t = recording.times()

    panels = len(views) + len(curves)
    fig, axes = plt.subplots(
        1, panels, figsize=(panel_inches * panels * 1.1, panel_inches), dpi=dpi, squeeze=False
    )
    axes = axes[0]
    artists = []
    for ax, view, imgs, feats in zip(axes, views, images, found, strict=False):
        im, dots = _camera_panel(ax, view, imgs[0], feats[0])
        artists.append((im, dots, imgs, feats))
    markers = []
    for ax, c, y in zip(axes[len(views) :], curves, series, strict=True):
        x = np.arange(n) if c.steps else t
        ax.plot(x, y, lw=1, c="C0")
        if c.goal is not None:
            ax.axhline(c.goal, c="grey", ls="--", lw=0.8)
        if c.log:
            ax.set_yscale("log")
        ax.set_xlabel("step" if c.steps else "time (s)", fontsize=8)
        ax.set_ylabel(c.ylabel, fontsize=8)
        ax.set_title(c.title, fontsize=8)
        ax.tick_params(labelsize=7)
        (mark,) = ax.plot([x[0]], [y[0]], "o", c="C3", ms=5)
        markers.append((mark, x, y))
    title = fig.suptitle("", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.9))

    def update(k: int) -> None:
        i = int(shown[k])
        for im, dots, imgs, feats in artists:
            im.set_data(imgs[k])
            dots.set_offsets(_points(feats[k]))
        for mark, x, y in markers:
            mark.set_data([x[i]], [y[i]])
        frame = recording.frames[i]
        title.set_text(caption(frame) if caption else f"t = {t[i]:.1f} s")

    clip = animate(fig, update, len(shown), fps=fps, max_bytes=max_bytes, frames=shown)
    clip.seconds = time.perf_counter() - t0  # rendering the frames included
    return clip


# ---------------------------------------------------------------- the cells' panels


def blob_features(config: blobs.BlobConfig) -> Features:
    """The two blobs' centroids in a WH hand image (px)."""
    return lambda image: blobs.detect(image, config).points


def bowl_feature(colour_range: colour.ColourRange) -> Features:
    """The bowl's centre of gravity in a Jaco camera image (px), or None when not seen."""

    def find(image: np.ndarray) -> np.ndarray | None:
        pixel = colour.detect(image, colour_range).pixel
        return None if pixel is None else np.asarray(pixel, float).reshape(1, 2)

    return find
