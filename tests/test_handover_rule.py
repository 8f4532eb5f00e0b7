import numpy as np
import pytest

from course_lib.lr import handover_rule as hr

G, F = ["grasped", 2.0], ["timeout", 20.0]


def test_paired_counts_discordant_attempts_and_tests_them():
    settle = [G] * 10 + [F] * 9 + [G]
    at_once = [G] * 10 + [["grasped", 1.5]] * 9 + [F]
    d = hr.paired(settle, at_once)
    assert (d["only_settle_first"], d["only_at_once"]) == (1, 9)
    assert d["difference"] == pytest.approx(8 / 20)
    assert d["p"] == pytest.approx(22 / 1024)  # exact two-sided binomial, 9 of 10
    lo, hi = d["difference_ci95"]
    assert 0 < lo < 8 / 20 < hi <= 10 / 20  # at most every discordant pair
    t = d["time_settle_minus_at_once"]
    assert t["pairs"] == 10 and t["mean_s"] == 0.0


def test_paired_without_discordant_pairs_has_no_test():
    d = hr.paired([G, F], [G, F])
    assert d["p"] is None and d["difference"] == 0 and d["difference_ci95"] == [0.0, 0.0]


def test_paired_refuses_mismatched_or_malformed_outcomes():
    with pytest.raises(ValueError, match="same, non-zero number"):
        hr.paired([G], [G, G])
    with pytest.raises(ValueError, match="settle must be a list of"):
        hr.paired([1.0], [G])


def _draws(**p):
    return {name: {"p": v[0], "difference": v[1]} for name, v in p.items()}


def test_verdict_picks_the_rule_better_somewhere_and_worse_nowhere():
    assert hr.verdict(_draws(a=(0.001, 0.2), b=(0.5, -0.01)))[0] == hr.AT_ONCE
    assert hr.verdict(_draws(a=(0.001, -0.2), b=(None, 0.0)))[0] == hr.SETTLE
    rule, why = hr.verdict(_draws(a=(0.001, -0.2), b=(0.01, 0.3)))  # each better somewhere
    assert rule == hr.AT_ONCE and "LR's rule" in why
    rule, why = hr.verdict(_draws(a=(0.2, -0.1)))  # nothing significant: LR's
    assert rule == hr.AT_ONCE and "LR's rule" in why
    with pytest.raises(ValueError, match="level"):
        hr.verdict({}, level=1.5)


def test_over_seeds_reads_settle_first_under_its_old_name():
    def fig(values):
        return {"values": values}

    summary = {
        "lr-combined": {
            "figures": {
                "combined_success_rate": fig({"0": 0.9, "1": 0.8}),
                "combined_success_rate_immediate_handover": fig({"0": 0.95, "1": 0.8}),
            }
        },
        "lr-probes": {
            "figures": {
                "handover/lrc bias/settle first": fig({"0": 0.5, "1": 0.4}),
                "handover/lrc bias/take over at once": fig({"0": 0.7, "1": 0.6}),
                "handover/table noise/time_settle_minus_at_once_s": fig({"0": 3.0, "1": 3.5}),
            }
        },
    }
    s = hr.over_seeds(summary)
    nominal = s["nominal (lr-combined), success"]
    assert nominal["difference_by_seed"] == {"0": 0.05, "1": 0.0}
    assert (nominal["seeds_at_once_ahead"], nominal["seeds_tied"]) == (1, 1)
    bias = s["LRC bias (lr-probes), success"]
    assert bias["seeds_at_once_ahead"] == 2 and bias["p_sign_over_seeds"] == 0.5
    comb = summary["lr-combined"]["figures"]
    comb["combined_success_rate_settle_first"] = fig({"0": 0.95, "1": 0.9})  # a newer summary
    assert hr.over_seeds(summary)["nominal (lr-combined), success"]["seeds_settle_ahead"] == 1


def test_discordant_is_the_sign_test_of_any_two_paired_runs():
    only_a, only_b, p = hr.discordant([G, G, F, F], [F, G, F, G])
    assert (only_a, only_b) == (1, 1) and p == 1.0
    assert hr.discordant([G], [G])[2] is None


def test_kept_system_uses_the_students_parts_and_falls_back_visibly(capsys):
    from course_lib.core import saved_policies
    from course_lib.lr import handover, long_range, reduced_src, results, short_range, success

    sigma = success.load_predictor(short_range.PREDICTOR_PATH)
    policy = saved_policies.load_policy(short_range.POLICY_PATH)
    lrc = long_range.LongRangeController.load(results.LRC_WEIGHTS)
    model, short, parts = handover.kept_system(
        sigma.arrays(), reduced_src.policy_arrays(policy), lrc.arrays()
    )
    assert parts == {"sigma": "yours", "src_policy": "yours", "lrc": "yours"}
    point = np.array([[0.1, -0.2]])
    assert short.controller.predictor(point) == sigma(point)
    np.testing.assert_array_equal(model.predict(point), lrc.predict(point))
    broken = {k: v for k, v in sigma.arrays().items() if k != "predictor_json"}
    _, _, parts = handover.kept_system(broken, None, None)
    assert parts == {"sigma": "committed", "src_policy": "committed", "lrc": "committed"}
    assert "[sigma] your kept arrays do not load" in capsys.readouterr().out
