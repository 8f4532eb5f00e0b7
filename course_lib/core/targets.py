"""The course's targets for the papers' figures, checked seed by seed on a sweep summary.

A target is a bound on one headline figure (:mod:`course_lib.core.headlines`) that every
seed must meet, or a bound on the median over the seeds. The bounds are the papers' numbers
where the papers give one (WH Table II; LR §VI-D, Fig. 5, Fig. 6, §VIII-B) and the course's
own bar elsewhere. A seed without a value fails its target: for the camera error, "no error
size reached 95 % success"; a seed whose run failed has none.
"""

from __future__ import annotations

import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from course_lib.core import validate
from course_lib.core.papers import LR, WH

_OPS = {">=": operator.ge, "<=": operator.le}


@dataclass(frozen=True)
class Target:
    """``figure`` ``op`` ``bound`` at every seed, or (``of_median``) for the median of the seeds."""

    figure: str  # a headline path of the section
    op: str  # ">=" or "<="
    bound: float
    label: str
    of_median: bool = False

    def __post_init__(self) -> None:
        if self.op not in _OPS:
            raise ValueError(f"op must be one of {sorted(_OPS)}, got {self.op!r}")
        validate.text(self.figure, "figure")
        validate.text(self.label, "label")
        validate.real(self.bound, "bound")
        validate.flag(self.of_median, "of_median")

    @property
    def rule(self) -> str:
        sign = "≥" if self.op == ">=" else "≤"
        return f"{'median ' if self.of_median else ''}{sign} {self.bound:g}"

    def meets(self, value: float | None) -> bool:
        return value is not None and _OPS[self.op](value, self.bound)


TARGETS: dict[str, tuple[Target, ...]] = {
    "wh": (
        Target(
            "image_error_px_mean", "<=", WH["image_error_px"], "WH: image error after 50 steps (px)"
        ),
        Target(
            "range_error_mm_mean", "<=", WH["range_error_mm"], "WH: range error after 50 steps (mm)"
        ),
        Target("converged_fraction", ">=", 0.95, "WH: starts converged"),
    ),
    "lr-src": (
        Target("predictor_precision_at_threshold", ">=", 0.95, "σ: precision at σ ≥ θ"),
        Target("src_success_rate", ">=", 0.95, "SRC success rate"),
        Target("src_success_rate", ">=", 0.98, "SRC success rate", of_median=True),
        Target("fig5_failures_in_activation_area", "<=", 0, "Fig. 5: failures (LR: none)"),
    ),
    "lr-combined": (
        Target("combined_success_rate", ">=", 0.95, "combined success rate"),
        Target("pursuit_success_rate_r10cm", ">=", 0.9, "pursuit success at r = 10 cm"),
        Target(
            "robust_max_camera_error_deg",
            ">=",
            LR["robust_max_camera_error_deg"],
            "largest camera error, ≥ 95 % success (°)",
        ),
        Target(
            "robust_max_camera_error_deg_activation",
            ">=",
            LR["robust_max_camera_error_deg"],
            "largest camera error, ≥ 95 % SRC activation (°)",
        ),
        Target("lrc_fraction_below_0_9", ">=", 1.0, "LRC: grid positions below 0.9"),
    ),
}


@dataclass(frozen=True)
class Verdict:
    """How a target fared: the seeds that met it and those that did not (missing included)."""

    target: Target
    held: tuple[int | str, ...]  # draws: seeds, or "SEED@ARITHMETIC"
    failed: tuple[int | str, ...]
    median: float | None

    @property
    def holds(self) -> bool:
        if self.target.of_median:
            return self.target.meets(self.median)
        return not self.failed and bool(self.held)

    def row(self) -> list[str]:
        """label, rule, where it held, where it failed (a table row for the chapters)."""
        if self.target.of_median:
            where = "–" if self.median is None else f"median {self.median:.3g}"
            return [self.target.label, self.target.rule, where, "" if self.holds else "the median"]
        seeds = len(self.held) + len(self.failed)
        failed = ", ".join(map(str, self.failed)) or "none"
        return [self.target.label, self.target.rule, f"{len(self.held)} of {seeds}", failed]


def verdicts(section: str, summary: Mapping) -> list[Verdict]:
    """Every target of ``section`` against the section's entry of a sweep summary
    (:func:`course_lib.core.summary.load_summary`)."""
    if section not in TARGETS:
        raise ValueError(f"section: no targets for {section!r}; choose from {sorted(TARGETS)}")
    entry = summary[section]
    out = []
    for t in TARGETS[section]:
        if t.figure not in entry["figures"]:
            raise ValueError(f"the summary of {section} has no figure {t.figure!r}")
        f = entry["figures"][t.figure]
        values = {s: f["values"].get(str(s)) for s in entry["seeds"]}  # a failed draw: None
        held = tuple(s for s, v in values.items() if t.meets(v))
        failed = tuple(s for s, v in values.items() if not t.meets(v))
        out.append(Verdict(t, held, failed, f["median"]))
    return out


def table(sections: Sequence[str], summary: Mapping) -> list[list[str]]:
    """The rows of :meth:`Verdict.row` for each section in turn."""
    return [v.row() for s in sections for v in verdicts(s, summary)]
