"""Cobweb diagrams of recursive motion (WH §II-B, eqs. 1–4) in a 1-D world.

One step of the scheme moves the pose by the sent portion of the recalled motion,
x_{n+1} = φ(x_n) = x_n + ρ·f'(S(x_n)). Drawing φ against the diagonal y = x and walking
vertically to φ, horizontally to the diagonal, shows every station: the walk spirals into the
fixed point (the pose that sees S'_ref) when |φ′| = |1 − ρ f'′ g′| < 1 and out of it when not.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np

from course_lib.core import validate

Step = Callable[[np.ndarray], np.ndarray]  # φ on an array of poses


def recursion_map(
    mapping: Callable[[np.ndarray], np.ndarray],
    sense: Callable[[np.ndarray], np.ndarray],
    rho: float,
) -> Step:
    """φ(x) = x + ρ·f'(S(x)) for a learned ``mapping`` on rows (k, 1) and a world's ``sense``."""
    if not (np.isfinite(rho) and rho > 0):
        raise ValueError(f"rho must be finite and > 0, got {rho!r}")

    def phi(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        s = np.asarray(sense(x.reshape(-1)), float).reshape(-1, 1)
        return x + rho * np.asarray(mapping(s), float).reshape(x.shape)

    return phi


def stations(step: Step, x0: float, n: int) -> np.ndarray:
    """x_0 … x_n of the recursion, n steps without a stopping rule (a cobweb shows them all)."""
    validate.function(step, "step", "x -> next x")
    n = validate.count(n, "n")
    xs = [validate.real(x0, "x0")]
    for _ in range(n):
        xs.append(float(np.asarray(step(np.array([xs[-1]]))).reshape(-1)[0]))
    return np.array(xs)


def cobweb_path(xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The walk's vertices: (x_0, x_0), (x_0, x_1), (x_1, x_1), (x_1, x_2), …"""
    xs = np.asarray(xs, dtype=float).reshape(-1)
    px = np.repeat(xs, 2)[:-1]
    py = np.repeat(xs, 2)[1:]
    return px, py


@dataclass(frozen=True)
class Cobweb:
    """One panel: the recursion ``step`` from ``x0``, drawn around the fixed point ``x_star``."""

    label: str
    step: Step
    x0: float
    x_star: float
    half_width: float  # the plotted window x_star ± half_width (rad)


def _panel(ax, web: Cobweb, xs: np.ndarray):
    """φ, the diagonal and an empty walk on ``ax``; returns the walk's line and its head."""
    grid = np.linspace(web.x_star - web.half_width, web.x_star + web.half_width, 201)
    ax.plot(grid, web.step(grid), c="C0", lw=1.5, label="φ(x) = x + ρ f'(S(x))")
    ax.plot(grid, grid, c="0.5", lw=0.8, ls="--", label="y = x")
    ax.set_xlim(grid[0], grid[-1])
    ax.set_ylim(grid[0], grid[-1])
    ax.set_aspect("equal")
    ax.set_xlabel("pose x_n (rad)", fontsize=8)
    ax.set_ylabel("next pose x_n+1 (rad)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_title(web.label, fontsize=9)
    (walk,) = ax.plot([], [], c="C3", lw=0.9, label="stations")
    (head,) = ax.plot([], [], "o", c="C3", ms=4)
    return walk, head


def plot_cobweb(ax, web: Cobweb, n: int, legend: bool = True) -> np.ndarray:
    """A static cobweb of ``n`` steps on ``ax``; returns the stations."""
    xs = stations(web.step, web.x0, n)
    walk, head = _panel(ax, web, xs)
    walk.set_data(*cobweb_path(xs))
    head.set_data([xs[-1]], [xs[-1]])
    if legend:
        ax.legend(fontsize=7, loc="lower left")
    return xs


def animate_cobweb(webs: Sequence[Cobweb], n: int = 16, fps: float = 3.0, dpi: int = 64):
    """The cobwebs side by side as a clip, one recursion step per frame (frame 0: the start).
    Returns an ``clips.Clip`` and each panel's stations."""
    from course_lib.sim import clips

    if not webs:
        raise ValueError("give at least one Cobweb")
    if int(n) < 1:
        raise ValueError(f"n must be ≥ 1, got {n!r}")
    runs = [stations(w.step, w.x0, n) for w in webs]
    fig, axes = plt.subplots(1, len(webs), figsize=(3.6 * len(webs), 3.8), dpi=dpi, squeeze=False)
    artists = [_panel(ax, w, xs) for ax, w, xs in zip(axes[0], webs, runs, strict=True)]
    title = fig.suptitle("", fontsize=9)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=7)
    fig.tight_layout(rect=(0, 0.1, 1, 0.93))
    paths = [cobweb_path(xs) for xs in runs]

    def update(k: int) -> None:
        for (walk, head), (px, py), xs in zip(artists, paths, runs, strict=True):
            walk.set_data(px[: 2 * k + 1], py[: 2 * k + 1])
            head.set_data([xs[k]], [xs[k]])
        title.set_text(f"station n = {k}")

    return clips.animate(fig, update, n + 1, fps=fps), runs


def plot_cobwebs(webs: Sequence[Cobweb], n: int = 16, panel_inches: float = 3.2):
    """Static cobwebs of ``n`` steps side by side (the animation's last frame, or a slider's
    fallback where no widget runs)."""
    if not webs:
        raise ValueError("give at least one Cobweb")
    fig, axes = plt.subplots(
        1, len(webs), figsize=(panel_inches * len(webs), panel_inches + 0.4), squeeze=False
    )
    for k, (ax, web) in enumerate(zip(axes[0], webs, strict=True)):
        plot_cobweb(ax, web, n, legend=k == 0)
    fig.tight_layout()
    return fig
