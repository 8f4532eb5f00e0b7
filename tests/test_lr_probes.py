"""The probes of ``reproduce lr-probes``: an injected LRC error, the activation radius, and the
committed results' figures derived from their own raw records."""

import numpy as np
import pytest

from course_lib.lr import combined, long_range, probes
from course_lib.lr import results as lr_results
from course_lib.lr.cell import JacoCell
from course_lib.reproduce import lr_probes


@pytest.fixture(scope="module")
def cell():
    with JacoCell() as c:
        yield c


@pytest.fixture(scope="module")
def model():
    return long_range.LongRangeController.load(lr_results.LRC_WEIGHTS)


def test_offset_lrc_shifts_then_clips(model):
    point = np.array([0.0, 0.0])
    base = model.target(point)
    shifted = long_range.OffsetLRC(model, (0.03, -0.02))
    np.testing.assert_allclose(shifted.target(point), base + [0.03, -0.02, 0.0])
    np.testing.assert_allclose(shifted.realised(point), [0.03, -0.02])
    np.testing.assert_allclose(shifted.predict(point), model.predict(point))
    lo, hi = base - 0.01, base + 0.01
    clipped = long_range.OffsetLRC(model, (0.05, 0.0), lo, hi)
    np.testing.assert_allclose(clipped.target(point), base + [0.01, 0.0, 0.0])
    np.testing.assert_allclose(clipped.realised(point), [0.01, 0.0], atol=1e-12)
    assert clipped.config is model.config  # run_lrc_move reads its settle tolerance there


def test_offset_lrc_and_protocol_name_bad_input(model):
    with pytest.raises(ValueError, match="offset"):
        long_range.OffsetLRC(model, (0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match="low must not exceed high"):
        long_range.OffsetLRC(model, (0.0, 0.0), np.ones(3), np.zeros(3))
    with pytest.raises(ValueError, match="biases"):
        probes.ProbeProtocol(biases=(0.08, 0.04))
    with pytest.raises(ValueError, match="train_sizes"):
        probes.ProbeProtocol(train_sizes=(1000,))
    with pytest.raises(ValueError, match="attempts"):
        probes.ProbeProtocol(attempts=0)


def test_directions_are_evenly_spaced_units():
    d = probes.directions(4)
    np.testing.assert_allclose(d, [[1, 0], [0, 1], [-1, 0], [0, -1]], atol=1e-12)


def test_a_bias_beyond_the_activation_radius_leaves_the_area(cell, model):
    """The two halves of the Fig. 6 probe agree: an LRC biased (towards −x) just short of the
    scanned activation radius still hands the SRC an admissible view, one just beyond it not."""
    radius = probes.activation_radius(cell, n_directions=2, reach=0.22)[1]  # direction −x
    assert radius is not None and 0.08 < radius < 0.22
    d = {}
    for r in (radius - 0.03, radius + 0.02):
        cell.reset(tool_xyz=(0.05, 0.05, 0.15), bowl_xy=(0.0, 0.0))
        biased = long_range.OffsetLRC(
            model, (-r, 0.0), cell.config.travel_low, cell.config.travel_high
        )
        move = long_range.run_lrc_move(cell, biased)
        assert move.settled
        d[r] = move.hand_distance
    assert d[radius - 0.03] <= 0.9 < d[radius + 0.02], d


def test_sign_test_counts_discordant_attempts_and_matches_the_closed_form():
    g, t = ["grasped", 1.0], ["timeout", 20.0]
    r = probes.sign_test([t] * 5 + [g, g, t], [g] * 5 + [g, t, t])
    assert (r["only_settle_first"], r["only_at_once"]) == (1, 5)
    assert r["p_two_sided"] == pytest.approx(2 * (1 + 6) / 2**6)  # P(X ≤ 1), X ~ B(6, ½), twice
    assert probes.sign_test([g, t], [g, t])["p_two_sided"] is None  # nothing to test


@pytest.fixture(scope="module")
def saved():
    return lr_results.load_probes()


def test_committed_fig6_figures_follow_from_their_moves(saved):
    p = saved["protocol"]
    fig6 = saved["fig6"]
    n = p["grid"][0] * p["grid"][1]
    assert len(fig6["grid_bowl_xy"]) == n
    assert [float(k) for k in fig6["bias_cm"]] == [100 * b for b in p["biases"]]
    assert [int(k) for k in fig6["train_pairs"]] == p["train_sizes"]
    for key in ("bias_cm", "train_pairs"):
        for name, v in fig6[key].items():
            d = np.array(
                [np.inf if x is None else x for r in v["runs"] for x in r["hand_distance"]]
            )
            worst = float(d.max()) if np.all(np.isfinite(d)) else None  # None: bowl not seen
            assert v["positions"] == len(d) and v["max"] == pytest.approx(worst)
            assert v["not_visible"] == int(np.sum(~np.isfinite(d)))
            assert v["fraction_below_0_9"] == pytest.approx(np.mean(d < 0.9))
            head = saved["headline"][f"fig6_max_by_{key.replace('train_', '')}"][name]
            assert head == (None if worst is None else pytest.approx(worst, abs=1e-4))
    biased = fig6["bias_cm"]
    assert len(biased["0"]["runs"]) == 1
    assert all(len(v["runs"]) == p["bias_directions"] for k, v in biased.items() if k != "0")
    # the unbiased LRC sits at the skew's floor and cannot fail; the largest bias does
    assert biased["0"]["fraction_below_0_9"] == 1.0
    assert biased[list(biased)[-1]]["fraction_below_0_9"] < 1.0


def test_committed_handover_figures_follow_from_their_attempts(saved):
    p = saved["protocol"]
    hand = saved["handover"]
    assert len(hand["replicates"]) == p["replicates"]
    for c in probes.CONDITIONS:
        for m in probes.MODES:
            outcomes = [o for rep in hand["replicates"] for o in rep[c][m]["outcomes"]]
            assert len(outcomes) == p["replicates"] * p["attempts"]
            k = sum(reason == "grasped" for reason, _ in outcomes)
            v = hand["pooled"][c][m]
            assert (v["successes"], v["trials"]) == (k, len(outcomes))
            assert v["success_ci95"] == pytest.approx(combined.success_interval(k, len(outcomes)))
        a = [o for rep in hand["replicates"] for o in rep[c]["settle first"]["outcomes"]]
        b = [o for rep in hand["replicates"] for o in rep[c]["take over at once"]["outcomes"]]
        diff = [x[1] - y[1] for x, y in zip(a, b, strict=True) if x[0] == y[0] == "grasped"]
        t = hand["pooled"][c]["time_settle_minus_at_once"]
        assert t["pairs"] == len(diff) and t["mean_s"] == pytest.approx(np.mean(diff))
        assert hand["pooled"][c]["grasped_by_one_rule"] == probes.sign_test(a, b)


@pytest.mark.slow
def test_reduced_section_runs_and_writes_its_results(tmp_path):
    from course_lib import reproduce

    out = reproduce.run(
        "lr-probes", seed=1, root=tmp_path, options={"lr-probes": {"protocol": probes.REDUCED}}
    )["lr-probes"]
    saved = (tmp_path / "artifacts" / lr_probes.RESULTS.name).read_text()
    assert '"seed": 1' in saved and (tmp_path / "lr-probes.md").exists()
    assert set(out["handover"]) == set(probes.CONDITIONS)
    assert out["fig6_below_0_9_by_bias_cm"]["0"] == 1.0
