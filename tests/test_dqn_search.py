"""The DQN hyper-parameter search (reproduce lr-dqn-search): its space, its seeds, the choice it
makes from its trials, and the committed search that lr-dqn runs."""

import math

import optuna
import pytest

from course_lib.lr import dqn_protocol
from course_lib.lr import results as lr_results
from course_lib.reproduce import lr_dqn_search as search


def fake_trial(spec):
    """A trial whose score is known: best at lr = 3e-4, and shifted by the seed, so that the
    choice over every search seed differs from the choice at any one seed."""
    lr = spec["params"]["learning_rate"]
    bias = {100: 0.0, 101: 0.3, 102: -0.2}[spec["seed"]]
    s = 1 - abs(math.log10(lr / 3e-4)) / 3 + bias
    return {"seed": spec["seed"], "params": spec["params"], "success_rate": {"1x": s, "3x": s},
            "score": s, "training_episodes": {}, "wall_s": 0.0, "cpu_s": 0.0}  # fmt: skip


def test_suggestions_lie_in_the_space_and_make_a_protocol():
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    for _ in range(20):
        params = search.suggest(study.ask())
        for name, (kind, *args) in search.SPACE.items():
            if kind == "choice":
                assert params[name] in args[0]
            else:
                assert args[0] <= params[name] <= args[1]
        p = dqn_protocol.tuned(params)
        assert dqn_protocol.params_of(p) == params


def test_search_seeds_are_not_the_evaluation_s():
    from course_lib.core.summary import load_summary

    evaluated = {int(str(k).split("@")[0]) for k in load_summary()["lr-src"]["seeds"]}
    evaluated |= set(range(10)) | {int(k) for k in lr_results.load_dqn_summary()["seeds"]}
    assert not set(search.SEARCH_SEEDS) & evaluated


def test_the_choice_is_the_best_mean_over_every_search_seed(monkeypatch):
    monkeypatch.setattr(search, "trial", fake_trial)
    record = search.search(seed=0, trials=12, confirm=3, workers=1, budget=10)
    assert len(record["trials"]) == 12
    assert [t["seed"] for t in record["trials"]] == [100, 101, 102] * 4  # the seeds in turn
    best = sorted(record["trials"], key=lambda t: -t["score"])[:3]
    assert [c["number"] for c in record["candidates"]] == [b["number"] for b in best]
    for c in record["candidates"]:
        reruns = [r for r in record["confirmation"] if r["number"] == c["number"]]
        first = next(t for t in record["trials"] if t["number"] == c["number"])
        assert sorted(r["seed"] for r in reruns + [first]) == [100, 101, 102]
        lr = c["params"]["learning_rate"]
        assert c["mean_score"] == pytest.approx(1 - abs(math.log10(lr / 3e-4)) / 3 + 0.1 / 3,
                                                abs=1e-4)  # fmt: skip
    assert record["chosen"] == max(record["candidates"], key=lambda c: c["mean_score"])
    with pytest.raises(ValueError, match="confirm"):
        search.search(seed=0, trials=2, confirm=3, workers=1, budget=10)


def test_a_score_is_the_mean_success_over_the_trial_s_budgets():
    assert search.score({"1x": 0.2, "3x": 0.6}) == pytest.approx(0.4)
    with pytest.raises(KeyError):
        search.score({"1x": 0.2})


def test_the_committed_search_and_what_lr_dqn_ran_with_it():
    s = lr_results.load_dqn_search()
    assert len(s["trials"]) >= 30 and set(s["search_seeds"]) == set(search.SEARCH_SEEDS)
    for t in s["trials"] + s["confirmation"]:
        assert t["score"] == pytest.approx(search.score(t["success_rate"]))
        assert t["seed"] in s["search_seeds"]
    for c in s["candidates"]:
        mine = [t["score"] for t in s["trials"] if t["number"] == c["number"]]
        mine += [t["score"] for t in s["confirmation"] if t["number"] == c["number"]]
        assert sorted(c["scores"]) == pytest.approx(sorted(mine))
        assert len(mine) == len(s["search_seeds"])
    assert s["chosen"] == max(s["candidates"], key=lambda c: c["mean_score"])
    assert dqn_protocol.params_of(dqn_protocol.committed_tuned()) == s["chosen"]["params"]
    for run in lr_results.load_dqn_summary()["seeds"].values():
        assert run["tuned"] == s["chosen"]["params"]


def test_the_section_writes_its_report_and_artifact(monkeypatch, tmp_path):
    from course_lib.reproduce.report import Report

    monkeypatch.setattr(search, "trial", fake_trial)
    report = Report("lr-dqn-search", "the search", tmp_path, tmp_path / "artifacts")
    figures = search.run(0, report, trials=6, confirm=2, workers=1, budget=10)
    record = lr_results.load_dqn_search(tmp_path / "artifacts" / lr_results.DQN_SEARCH.name)
    assert figures["trials"] == len(record["trials"]) == 6
    assert figures["chosen"] == record["chosen"]["params"]
    assert figures["chosen_mean_score"] == record["chosen"]["mean_score"]
    assert "Every trial, best first" in report.write().read_text()
