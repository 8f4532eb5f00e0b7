import pytest

from course_lib.core import summary as sweep_summary
from course_lib.core import targets
from course_lib.core.headlines import HEADLINES


def _summary(values: dict[str, dict[int, float | None]], failed=(), seeds=(0, 1, 2, 3)):
    figures = {}
    for path, per_seed in values.items():
        got = [v for v in per_seed.values() if v is not None]
        figures[path] = {
            "values": {str(s): v for s, v in per_seed.items()},
            "median": sorted(got)[len(got) // 2] if got else None,
        }
    return {
        "seeds": list(seeds),
        "failed": {str(s): "ValueError" for s in failed},
        "figures": figures,
    }


def test_every_target_is_a_headline_of_its_section():
    for section, ts in targets.TARGETS.items():
        paths = {h.path for h in HEADLINES[section]}
        assert {t.figure for t in ts} <= paths, section


def test_verdicts_count_seeds_that_miss_a_bound_have_no_value_or_failed():
    combined = {
        "combined_success_rate": {0: 0.99, 1: 0.95, 2: 0.94},  # seed 3 failed: no value
        "pursuit_success_rate_r10cm": {0: 0.9, 1: 0.85, 2: 1.0},
        "robust_max_camera_error_deg": {0: 4.0, 1: None, 2: 3.5},  # None: no size reached 95 %
        "robust_max_camera_error_deg_activation": {0: 4.0, 1: 3.0, 2: 3.5},
        "lrc_fraction_below_0_9": {0: 1.0, 1: 1.0, 2: 1.0},
    }
    v = targets.verdicts("lr-combined", {"lr-combined": _summary(combined, failed=[3])})
    got = {x.target.figure: (x.held, x.failed, x.holds) for x in v}
    assert got["combined_success_rate"] == ((0, 1), (2, 3), False)  # the bound itself meets it
    assert got["pursuit_success_rate_r10cm"] == ((0, 2), (1, 3), False)
    assert got["robust_max_camera_error_deg"] == ((0, 2), (1, 3), False)
    assert v[0].row() == ["combined success rate", "≥ 0.95", "2 of 4", "2, 3"]
    src = {
        "predictor_precision_at_threshold": {0: 1.0, 1: 0.95},
        "src_success_rate": {0: 0.99, 1: 0.97},
        "fig5_failures_in_activation_area": {0: 0.0, 1: 3.0},
    }
    v = targets.verdicts("lr-src", {"lr-src": _summary(src, seeds=(0, 1))})
    every, median = v[1], v[2]
    assert (every.held, every.failed, every.holds) == ((0, 1), (), True)
    assert median.target.of_median and median.median == 0.99 and median.holds
    assert median.row() == ["SRC success rate", "median ≥ 0.98", "median 0.99", ""]
    assert v[3].failed == (1,) and v[3].row()[2:] == ["1 of 2", "1"]


def test_targets_refuse_what_they_cannot_check():
    with pytest.raises(ValueError, match="no targets for 'mapping'"):
        targets.verdicts("mapping", {})
    with pytest.raises(ValueError, match="has no figure 'combined_success_rate'"):
        targets.verdicts("lr-combined", {"lr-combined": _summary({})})
    with pytest.raises(ValueError, match="op must be one of"):
        targets.Target("x", ">", 1.0, "x")


def test_the_committed_summary_has_a_verdict_for_every_target():
    summary = sweep_summary.load_summary()
    rows = targets.table(["wh", "lr-src", "lr-combined"], summary)
    assert len(rows) == sum(len(targets.TARGETS[s]) for s in ("wh", "lr-src", "lr-combined"))
