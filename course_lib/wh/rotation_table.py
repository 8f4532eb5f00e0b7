"""WH's Table I recomputed from the probe and the learning runs, beside the paper's verdicts."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from course_lib.wh.rotation_continuity import NEIGHBOURHOODS, PARAMETERISATIONS, ProbeConfig

# WH Table I (and the text under it, for the matrix), paraphrased; the flag says whether the
# paper accepts the parameterisation around the reference pose. None: the paper is silent.
PAPER_TABLE_I: dict[str, tuple[str, bool | None]] = {
    "rpy": ("usable for −90° < α, β, γ < 90°", True),
    "zyz": ("inappropriate: α jumps for tiny motions around the reference", False),
    "axis_angle": ("inappropriate: the axis flips (by 180°) around the reference", False),
    "rotvec": ("— (not listed)", None),
    "quaternion": ("inappropriate: the same as angle-axis", False),
    "matrix": ("universal, but hard to keep orthonormal (text under Table I)", True),
    "sixd": ("— (not listed; Zhou et al. 2019)", None),
}


def verdict(ratios: Mapping[str, float], threshold: float) -> str:
    """A measured applicability from the largest ratio in each neighbourhood."""
    jumps = [nb for nb in NEIGHBOURHOODS if ratios[nb] > threshold]
    if not jumps:
        return "universal: no jump found"
    if "identity" in jumps:
        return "inappropriate: jumps at the reference"
    return "usable near the reference; jumps near " + " and ".join(jumps)


def table_one(
    probe: Mapping[str, Mapping[str, float]],
    errors: Mapping[str, Mapping[float, float]],
    near_relative: Mapping[str, float] | None = None,
    threshold: float = ProbeConfig().threshold,
) -> tuple[list[str], list[list]]:
    """(headers, rows): paper's verdict, measured ratios, learning errors, measured verdict and
    whether the two agree about the reference pose."""
    ranges = sorted({r for e in errors.values() for r in e})
    headers = ["representation", "WH Table I"]
    headers += [f"ρ near {nb}" for nb in NEIGHBOURHOODS]
    headers += [f"error ≤ {r:g}° (deg)" for r in ranges]
    if near_relative is not None:
        headers.append("relative error near ref.")
    headers += ["measured", "agrees at the reference?"]
    rows = []
    for name in probe:
        paper, paper_ok = PAPER_TABLE_I[name]
        ok = probe[name]["identity"] <= threshold
        row: list[Any] = [PARAMETERISATIONS[name].label, paper]
        row += [round(probe[name][nb], 1) for nb in NEIGHBOURHOODS]
        row += [round(errors[name][r], 2) for r in ranges]
        if near_relative is not None:
            row.append(round(near_relative[name], 3))
        agrees = "—" if paper_ok is None else ("yes" if paper_ok == ok else "no")
        rows.append(row + [verdict(probe[name], threshold), agrees])
    return headers, rows
