"""Named random streams (course_lib.core.seeding): every draw follows the run seed, and a count in
one stream never moves the draws of another."""

import numpy as np
import pytest

from course_lib.core import seeding
from course_lib.wh import experiment as E
from course_lib.wh import protocol

NAMES = {"samples": 1, "starts": 2, "weights": 3}


def test_a_stream_is_the_seed_sequence_of_seed_and_number():
    s = seeding.Streams(7, NAMES)
    expected = np.random.default_rng(np.random.SeedSequence([7, 2])).uniform(size=5)
    np.testing.assert_array_equal(s.rng("starts").uniform(size=5), expected)
    # the same entropy as numpy's list seeding, so draws written as default_rng([seed, k]) stay
    np.testing.assert_array_equal(np.random.default_rng([7, 2]).uniform(size=5), expected)


def test_streams_differ_by_name_seed_and_key_and_repeat_exactly():
    draw = lambda seed, name, *key: seeding.Streams(seed, NAMES).rng(name, *key).uniform(size=8)  # noqa: E731
    np.testing.assert_array_equal(draw(0, "starts"), draw(0, "starts"))
    pairs = [(draw(0, "starts"), draw(0, "samples")), (draw(0, "starts"), draw(1, "starts"))]
    pairs.append((draw(0, "starts", 0), draw(0, "starts", 1)))
    for a, b in pairs:
        assert not np.allclose(a, b)


def test_int_seeds_follow_the_run_seed_and_do_not_repeat_over_a_sweep():
    seeds = {seeding.Streams(s, NAMES).int_seed(n) for s in range(50) for n in NAMES}
    assert len(seeds) == 150
    assert all(0 <= x < 2**31 for x in seeds)


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="seed"):
        seeding.Streams(-1, NAMES)
    with pytest.raises(ValueError, match="seed"):
        seeding.Streams(1.5, NAMES)
    with pytest.raises(ValueError, match="names"):
        seeding.Streams(0, {"a": 1, "b": 1})
    with pytest.raises(ValueError, match="name: no stream 'start'"):
        seeding.Streams(0, NAMES).rng("start")


def _tiny(**kw) -> protocol.WHConfig:
    return protocol.WHConfig(
        test_samples=3, iterations=3, starts=2, report_step=2, max_steps=3, tol_window=1,
        goal_readings=1, **kw,
    )  # fmt: skip


@pytest.mark.filterwarnings("ignore:Mean of empty slice", "ignore:invalid value encountered")
def test_wh_starts_do_not_move_when_the_sample_count_changes():
    """WH draws samples and starts from streams of their own (a shared sequential generator
    moved every start when the sample count changed)."""
    _, a = E.run_experiment(_tiny(samples=12), seed=3)
    _, b = E.run_experiment(_tiny(samples=15), seed=3)
    _, c = E.run_experiment(_tiny(samples=12), seed=4)
    np.testing.assert_array_equal(a["starts"], b["starts"])
    assert not np.allclose(a["starts"], c["starts"])
    assert not np.allclose(a["net_w1"], c["net_w1"])  # the weights follow the seed too
