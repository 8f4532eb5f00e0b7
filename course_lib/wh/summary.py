"""Table II's bookkeeping (WH §III): the summary of a set of runs (the paper's figures are
:data:`course_lib.core.papers.WH_TABLE_II`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from course_lib.wh.cell import IMAGE
from course_lib.wh.protocol import WHConfig, feature_errors
from course_lib.wh.servo_runs import Run


def miscalibration_key(name: str) -> str:
    """The condition key of a miscalibrated IBVS run: ``"focal +10 %"`` → ``ibvs_focal_10_pct``."""
    slug = name.replace("%", "pct").replace("°", "deg").replace("+", "").replace("-", "_")
    return "ibvs_" + "_".join(slug.split())


def summarise(runs: Sequence[Run], config: WHConfig) -> dict:
    """Headline figures of a set of runs (errors are means over the runs)."""
    k = config.report_step
    at = [r for r in runs if len(r.sensors) > k]
    done = [r for r in runs if r.converged]
    out = {
        "runs": len(runs),
        "converged_fraction": len(done) / len(runs),
        "steps_median": float(np.median([r.converged_step for r in done])) if done else None,
        "image_error_px_start": float(np.mean([r.image_error()[0] for r in runs])),
        "range_error_mm_start": float(np.mean([r.range_error()[0] for r in runs])),
        "image_error_px_step": float(np.mean([r.image_error()[k] for r in at])) if at else None,
        "range_error_mm_step": float(np.mean([r.range_error()[k] for r in at])) if at else None,
        "failures": sorted({r.reason for r in runs if not r.converged}),
        # WH Table II per feature (rows) as |ΔX|, |ΔY| px, |Δd| mm: start and after report_step
        "table_start": np.mean([feature_errors(r.sensors[0], r.s_goal) for r in runs], 0).tolist(),
        "table_step": (
            np.mean([feature_errors(r.sensors[k], r.s_goal) for r in at], 0).tolist()
            if at
            else None
        ),
    }
    if done:
        out["image_error_px_converged"] = float(np.mean([r.image_error()[-1] for r in done]))
        out["range_error_mm_converged"] = float(np.mean([r.range_error()[-1] for r in done]))
        pose = np.array([r.pose_error() for r in done])
        out["pose_error_mm_converged"] = float(pose[:, 0].mean())
        out["pose_error_deg_converged"] = float(pose[:, 1].mean())
        finals = [
            (r, r.true_final)
            for r in done
            if r.true_final is not None and np.all(np.isfinite(r.true_final))
        ]
        if finals:
            out["true_image_error_px_converged"] = float(
                np.mean([np.abs(t[IMAGE] - r.s_goal[IMAGE]).mean() for r, t in finals])
            )
    if at:
        pose = np.array([r.pose_error(k) for r in at])
        out["pose_error_mm_step"] = float(pose[:, 0].mean())
        out["pose_error_deg_step"] = float(pose[:, 1].mean())
    return out


def mean_features(errors: list[np.ndarray]) -> np.ndarray:
    """Mean (4 features, ΔX ΔY Δd) over runs; NaN where no run qualifies (none converged)."""
    return np.mean(errors, 0) if errors else np.full((4, 3), np.nan)


def pad(x: np.ndarray, n: int) -> np.ndarray:
    """``x`` cut or padded with NaN to length ``n`` (runs stop at different steps)."""
    out = np.full(n, np.nan)
    out[: min(n, len(x))] = x[:n]
    return out
