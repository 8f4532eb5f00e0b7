"""Clips: any ``update(k)`` of a matplotlib figure encoded as an animation that plays inline in
JupyterLab and in a rendered notebook.

:func:`animate` encodes with matplotlib's ``FuncAnimation.to_jshtml`` (no ffmpeg; JPEG frames
keep a clip small). A :class:`Clip` displays itself in a notebook and writes a GIF (Pillow) or
an MP4 (when ffmpeg is installed).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import animation as mpl_animation
from matplotlib.figure import Figure

MAX_BYTES = 2_000_000  # a clip's HTML above this raises: lower max_frames, the size or dpi


@dataclass
class Clip:
    """An encoded animation: displays inline (``_repr_html_``), writes GIF/MP4 with :meth:`save`."""

    html: str
    frames: tuple[int, ...]  # recorded frame (or update) indices, in playing order
    seconds: float  # wall time spent rendering (MuJoCo, matplotlib) and encoding
    animation: mpl_animation.FuncAnimation
    fps: float

    def _repr_html_(self) -> str:
        return self.html

    @property
    def nbytes(self) -> int:
        return len(self.html.encode())

    def summary(self) -> str:
        return f"{len(self.frames)} frames, {self.nbytes / 1e3:.0f} kB, {self.seconds:.1f} s"

    def save(self, path: str | Path) -> Path:
        """Write the clip as ``.gif`` (Pillow) or ``.mp4`` (needs ffmpeg on the PATH)."""
        path = Path(path)
        # matplotlib's stubs type fps as int; the writers take a float
        if path.suffix == ".gif":
            writer: mpl_animation.AbstractMovieWriter = mpl_animation.PillowWriter(fps=self.fps)  # type: ignore[arg-type]
        elif path.suffix == ".mp4":
            if not mpl_animation.writers.is_available("ffmpeg"):
                raise RuntimeError("writing .mp4 needs ffmpeg (Debian: apt install ffmpeg)")
            writer = mpl_animation.FFMpegWriter(fps=self.fps)  # type: ignore[arg-type]
        else:
            raise ValueError(f"path must end in .gif or .mp4, got {path.name!r}")
        self.animation.save(path, writer=writer)
        return path


def animate(
    fig: Figure,
    update: Callable[[int], Any],
    n_frames: int,
    fps: float = 8.0,
    max_bytes: int = MAX_BYTES,
    frames: Sequence[int] | np.ndarray | None = None,
) -> Clip:
    """Encode ``update(0) … update(n_frames − 1)`` of ``fig`` as a looping JS player.

    ``frames`` names what each update shows (default ``range(n_frames)``); ``fig`` is closed
    afterwards, so the notebook does not draw it a second time. Raises ValueError when the
    HTML exceeds ``max_bytes``.
    """
    if int(n_frames) < 1:
        raise ValueError(f"n_frames must be ≥ 1, got {n_frames!r}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps!r}")
    shown = tuple(range(n_frames)) if frames is None else tuple(int(i) for i in frames)
    if len(shown) != n_frames:
        raise ValueError(f"frames must name {n_frames} frames, got {len(shown)}")
    t0 = time.perf_counter()
    anim = mpl_animation.FuncAnimation(
        fig, update, frames=n_frames, interval=1e3 / fps, repeat=True, blit=False
    )
    canvas = fig.canvas
    # FuncAnimation redraws the canvas after each update and savefig draws it again for the
    # frame: skipping the first draw halves the cost
    canvas.draw_idle = lambda *args, **kwargs: None  # type: ignore[method-assign]
    try:
        with mpl.rc_context({"animation.frame_format": "jpeg", "animation.embed_limit": 50.0}):
            html = anim.to_jshtml(fps=fps, default_mode="loop")  # type: ignore[arg-type]
    finally:
        del canvas.draw_idle
        plt.close(fig)
    clip = Clip(html, shown, time.perf_counter() - t0, anim, fps)
    if clip.nbytes > max_bytes:
        raise ValueError(
            f"the clip has {clip.nbytes} bytes, above max_bytes={max_bytes}: "
            "show fewer frames or a smaller figure"
        )
    return clip
