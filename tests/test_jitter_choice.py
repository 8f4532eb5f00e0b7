"""wh.jitter_choice: the noisy copies' scale checked on seeds it was not chosen on."""

import pytest

from course_lib.core import summary
from course_lib.wh import jitter_choice


def test_the_held_out_seeds_are_not_the_sweeps():
    held = jitter_choice.load()
    chosen_on = set(summary.load_summary()["wh"]["seeds"])
    assert held["seeds"] and not {int(s) for s in held["seeds"]} & chosen_on
    for by_scale in held["seeds"].values():
        assert sorted(by_scale) == sorted(f"{s:g}" for s in held["scales"])
        for result in by_scale.values():
            assert 0 <= result["converged_fraction"] <= 1
            assert result["range_error_mm_step"] > 0


def test_seed_lists():
    assert jitter_choice._seeds("5-7") == [5, 6, 7]
    assert jitter_choice._seeds("5,9") == [5, 9]


@pytest.mark.parametrize("seed, scales", [(-1, (1.0,)), (5, (-1.0,)), (5, ("a",))])
def test_bad_arguments_are_refused_before_the_cell_is_built(seed, scales):
    with pytest.raises(ValueError):
        jitter_choice.method_errors(seed, scales)
