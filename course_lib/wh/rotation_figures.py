"""Chapter 01's figures: parameters along motions through the references, the probe, learning."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

from course_lib.core import rotations as rot
from course_lib.wh.rotation_continuity import NEIGHBOURHOODS, PARAMETERISATIONS, parameter_path
from course_lib.wh.rotation_learning import Run

# One motion through each reference: C·exp(t·u), t in degrees. The directions are generic
# (not along a singular set): through pitch +90° the motion must change the pitch.
PATHS: dict[str, tuple[np.ndarray, tuple[float, float, float]]] = {
    "identity": (np.eye(3), (1.0, 0.5, 0.2)),
    "pitch ±90°": (rot.rpy_to_matrix([0.0, np.pi / 2, 0.0]), (0.3, 1.0, 0.2)),
    "180°": (rot.rotvec_to_matrix([0.0, 0.0, np.pi]), (0.2, 0.3, 1.0)),
}
PATH_TITLES = {
    "identity": "through the identity",
    "pitch ±90°": "through pitch +90°",
    "180°": "through 180° about z",
}


def plot_parameter_paths(half_width_deg: float = 5.0, n: int = 201, names=None):
    """Each parameter of each parameterisation along small motions through the references."""
    names = list(PARAMETERISATIONS) if names is None else list(names)
    t = np.linspace(-half_width_deg, half_width_deg, n)
    fig, axes = plt.subplots(
        len(names), 3, figsize=(11, 1.7 * len(names) + 0.8), sharex=True, squeeze=False
    )
    for j, nb in enumerate(NEIGHBOURHOODS):
        centre, direction = PATHS[nb]
        for i, name in enumerate(names):
            ax = axes[i, j]
            values = parameter_path(name, centre, direction, t)
            ax.plot(t, values, lw=1.2, label=PARAMETERISATIONS[name].components)
            ax.axvline(0, color="0.7", lw=0.8, ls=":")
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel(f"{PARAMETERISATIONS[name].label}\n(rad / –)", fontsize=8)
                ax.legend(fontsize=6, ncol=3 if values.shape[1] > 4 else 1, loc="upper left")
            if i == 0:
                ax.set_title(PATH_TITLES[nb], fontsize=10)
            if i == len(names) - 1:
                ax.set_xlabel("motion t (deg)")
    fig.suptitle("Parameters along C·exp(t·u) (WH Table I: where do they jump?)", fontsize=11)
    fig.tight_layout()
    return fig


def _ratio_cells(ax, ratios: np.ndarray, threshold: float):
    """Difference quotients as log-coloured cells, each with its value, ✘ above ``threshold``."""
    im = ax.imshow(np.log10(ratios), cmap="magma_r", vmin=-0.5, vmax=3, aspect="auto")
    for i in range(ratios.shape[0]):
        for j in range(ratios.shape[1]):
            mark = " ✘" if ratios[i, j] > threshold else ""
            ax.text(j, i, f"{ratios[i, j]:.3g}{mark}", ha="center", va="center", fontsize=9,
                    color="white" if ratios[i, j] > 100 else "black")  # fmt: skip
    return im


def plot_probe(probe: Mapping[str, Mapping[str, float]], threshold: float):
    """Largest difference quotient per parameterisation and neighbourhood (log colour)."""
    names = list(probe)
    ratios = np.array([[probe[n][nb] for nb in NEIGHBOURHOODS] for n in names])
    fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(names) + 1.5))
    im = _ratio_cells(ax, ratios, threshold)
    ax.set_xticks(range(len(NEIGHBOURHOODS)), [f"near {nb}" for nb in NEIGHBOURHOODS])
    ax.set_yticks(range(len(names)), [PARAMETERISATIONS[n].label for n in names])
    fig.colorbar(im, ax=ax, label="log₁₀ max ‖Δp‖ / angle (1/rad)")
    ax.set_title(f"Discontinuity probe (✘: ratio > {threshold:g})", fontsize=10)
    fig.tight_layout()
    return fig


def plot_learning(runs: Sequence[Run], bins_deg: float = 15.0):
    """(a) mean geodesic test error per parameterisation and range; (b) for the largest range,
    the error against the size of the test motion."""
    names = list(dict.fromkeys(r.name for r in runs))
    ranges = sorted({r.range_deg for r in runs})
    by = {(r.name, r.range_deg): r for r in runs}
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    width = 0.8 / len(ranges)
    x = np.arange(len(names))
    for k, rg in enumerate(ranges):
        a.bar(x + (k - (len(ranges) - 1) / 2) * width, [by[n, rg].mean_deg for n in names],
              width, label=f"motions ≤ {rg:g}°")  # fmt: skip
    a.set_xticks(x, [PARAMETERISATIONS[n].label for n in names], rotation=30, ha="right")
    a.set_yscale("log")
    a.set_ylabel("mean geodesic test error (deg)")
    a.set_title("(a) the same MLP, one output per parameterisation", fontsize=10)
    a.legend()
    a.grid(axis="y", alpha=0.3)
    big = ranges[-1]
    edges = np.arange(0, big + bins_deg, bins_deg)
    centres = 0.5 * (edges[:-1] + edges[1:])
    for n in names:
        r = by[n, big]
        idx = np.clip(np.digitize(r.test_angles_deg, edges) - 1, 0, len(centres) - 1)
        mean = [
            r.errors_deg[idx == i].mean() if np.any(idx == i) else np.nan
            for i in range(len(centres))
        ]
        b.plot(centres, mean, marker="o", ms=3, label=PARAMETERISATIONS[n].label)
    b.set_yscale("log")
    b.set_xlabel("rotation angle of the test motion (deg)")
    b.set_ylabel("mean geodesic test error (deg)")
    b.set_title(f"(b) where the errors are, motions ≤ {big:g}°", fontsize=10)
    b.legend(fontsize=8, ncol=2)
    b.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_range_ratios(
    measured: Mapping[float, Mapping[str, float]], threshold: float, names: Sequence[str] = ()
):
    """Table C as a heat-map: ρ over all rotations up to each angle (columns) per
    parameterisation (rows), log colour, ✘ where ρ exceeds ``threshold`` (unsafe for the range)."""
    ranges = list(measured)
    names = list(names) or list(PARAMETERISATIONS)
    if not ranges:
        raise ValueError("measured must hold at least one range")
    ratios = np.array([[measured[r][n] for r in ranges] for n in names])
    fig, ax = plt.subplots(figsize=(1.2 * len(ranges) + 3.5, 0.45 * len(names) + 1.5))
    im = _ratio_cells(ax, ratios, threshold)
    ax.set_xticks(range(len(ranges)), [f"≤ {r:g}°" for r in ranges])
    ax.set_xlabel("rotations by at most")
    ax.set_yticks(range(len(names)), [PARAMETERISATIONS[n].label for n in names])
    fig.colorbar(im, ax=ax, label="log₁₀ max ‖Δp‖ / angle (1/rad)")
    ax.set_title(f"ρ over a range of motions (✘: ratio > {threshold:g})", fontsize=10)
    fig.tight_layout()
    return fig


def gimbal_path(
    turn_deg: np.ndarray, roll0_deg: float = 30.0, yaw0_deg: float = 20.0, to_rpy=None
) -> tuple[np.ndarray, np.ndarray]:
    """A frame turning at a constant rate about one fixed axis, R(t) = R_z(ψ₀) R_y(t) R_x(φ₀),
    and its roll-pitch-yaw (deg) from ``to_rpy`` (default ``rot.matrix_to_rpy``).

    For |t| ≤ 90° the pitch is t; past ±90° the chart's pitch turns back (180° − t) while roll
    and yaw jump by 180°: the frame moves smoothly, its angles do not (WH Table I, gimbal lock).
    Returns R (n, 3, 3) and rpy (n, 3).
    """
    t = np.deg2rad(np.asarray(turn_deg, dtype=float).reshape(-1))
    if not np.all(np.isfinite(t)):
        raise ValueError("turn_deg must be finite")
    to_rpy = rot.matrix_to_rpy if to_rpy is None else to_rpy
    start = rot.rot_z(np.deg2rad(yaw0_deg)), rot.rot_x(np.deg2rad(roll0_deg))
    R = np.array([start[0] @ rot.rot_y(ti) @ start[1] for ti in t])
    rpy = np.array([np.asarray(to_rpy(Ri), float).reshape(3) for Ri in R])
    return R, np.rad2deg(rpy)


def _broken(y: np.ndarray, jump: float = 90.0) -> np.ndarray:
    """y with NaN inserted where it jumps by more than ``jump``: plots show the gap, not a wall."""
    out = y.astype(float).copy()
    out[1:][np.abs(np.diff(y)) > jump] = np.nan
    return out


def animate_gimbal_sweep(
    turn_range_deg: tuple[float, float] = (-150.0, 150.0),
    frames: int = 21,
    to_rpy=None,
    fps: float = 4.0,
    dpi: int = 64,
):
    """The gimbal-lock sweep as a clip: the frame of :func:`gimbal_path` in 3-D (left) and its
    roll, pitch and yaw along the turn (right, a marker at the frame). Returns an
    ``clips.Clip`` and the shown turns (deg)."""
    from course_lib.sim import clips

    low, high = map(float, turn_range_deg)
    if not low < high:
        raise ValueError(
            f"turn_range_deg must be (low, high) with low < high, got {turn_range_deg}"
        )
    if int(frames) < 2:
        raise ValueError(f"frames must be ≥ 2, got {frames!r}")
    shown = np.linspace(low, high, int(frames))
    R, rpy = gimbal_path(shown, to_rpy=to_rpy)
    fine = np.linspace(low, high, 601)
    _, rpy_fine = gimbal_path(fine, to_rpy=to_rpy)

    fig = plt.figure(figsize=(8.0, 3.3), dpi=dpi)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax3.set(xlim=(-1, 1), ylim=(-1, 1), zlim=(-1, 1), xticks=[], yticks=[], zticks=[])
    ax3.set_box_aspect((1, 1, 1))
    for k in range(3):  # the fixed frame, faint
        ax3.plot(*np.stack([np.zeros(3), 0.9 * np.eye(3)[k]], 1), c="0.8", lw=1)
    axes_lines = [
        ax3.plot([], [], [], c=c, lw=3, label=n)[0] for c, n in zip("rgb", "xyz", strict=True)
    ]
    ax3.legend(loc="upper left", fontsize=7, title="body axes", title_fontsize=7)

    ax = fig.add_subplot(1, 2, 2)
    markers = []
    for k, (name, c) in enumerate(
        zip(("roll φ", "pitch θ", "yaw ψ"), ("C3", "C2", "C0"), strict=True)
    ):
        ax.plot(fine, _broken(rpy_fine[:, k]), c=c, lw=1.2, label=name)
        markers.append(ax.plot([], [], "o", c=c, ms=6)[0])
    for lock in (-90.0, 90.0):
        if low <= lock <= high:
            ax.axvline(lock, c="0.6", ls=":", lw=0.8)
    cursor = ax.axvline(low, c="k", lw=0.6)
    ax.set_xlabel("turn t about one axis (deg)")
    ax.set_ylabel("roll-pitch-yaw (deg)")
    ax.set_ylim(-190, 230)
    ax.legend(fontsize=7, loc="upper left", ncol=3)
    ax.grid(alpha=0.3)
    title = fig.suptitle("", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.92))

    def update(i: int) -> None:
        for k, line in enumerate(axes_lines):
            line.set_data_3d(*np.stack([np.zeros(3), R[i][:, k]], 1))
        for k, m in enumerate(markers):
            m.set_data([shown[i]], [rpy[i, k]])
        cursor.set_xdata([shown[i]])
        angles = ", ".join(f"{a:+.0f}°" for a in rpy[i])
        title.set_text(f"turn t = {shown[i]:+.0f}°: roll, pitch, yaw = {angles}")

    return clips.animate(fig, update, len(shown), fps=fps), shown
