"""Sweeps over seeds (course_lib.reproduce.sweep): seed lists, the aggregate against hand-made
per-seed results, a failed seed reported, and a reduced protocol on a local Ray with two seeds."""

import json
from math import comb

import numpy as np
import pytest

from course_lib import cli, reproduce
from course_lib.core import arithmetic
from course_lib.core import summary as sweep_summary
from course_lib.core.headlines import HEADLINES, Headline
from course_lib.reproduce import sweep
from course_lib.wh import protocol


def test_seed_lists_and_ranges():
    assert sweep.parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert sweep.parse_seeds("0,3,7") == [0, 3, 7]
    assert sweep.parse_seeds("5, 0-1") == [5, 0, 1]
    for bad in ("", "a", "4-2", "1,1", "-1", "0-2,2"):
        with pytest.raises(ValueError, match="--seeds"):
            sweep.parse_seeds(bad)


def test_headlines_read_nested_figures_and_skip_what_is_missing():
    figures = {"a": {"b.5": 2}, "ok": True, "nan": float("nan"), "s": "x"}
    assert Headline("a/b.5", "").read(figures) == 2.0
    assert Headline("ok", "").read(figures) == 1.0
    for path in ("nan", "s", "a/c", "z"):
        assert Headline(path, "").read(figures) is None


def _exact_median_quantile(x: np.ndarray, q: float) -> float:
    """The q-quantile of the bootstrap median of x (odd n), from its exact distribution:
    P(median ≤ x_(k)) = P(at least (n+1)/2 of n draws are ≤ x_(k))."""
    x, n = np.sort(x), len(x)
    need = (n + 1) // 2
    for k in range(1, n + 1):
        p = k / n
        cdf = sum(comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(need, n + 1))
        if cdf >= q:
            return float(x[k - 1])
    return float(x[-1])


def test_bootstrap_interval_of_the_median_matches_its_exact_distribution():
    x = np.array([0.91, 0.99, 0.95, 0.97, 0.62, 0.98, 0.96, 0.94, 1.0])
    low, high = sweep_summary.median_interval(x)
    assert low == _exact_median_quantile(x, 0.025) and high == _exact_median_quantile(x, 0.975)
    assert sweep_summary.median_interval([0.5]) is None
    assert sweep_summary.median_interval([0.5, 0.5, 0.5]) == (0.5, 0.5)


def _result(seed, image=None, converged=None, error=None):
    figures = None if error else {"image_error_px_mean": image, "converged_fraction": converged}
    return sweep.SectionResult("wh", seed, f"seed-{seed}", 10.0 + seed, figures, error)


def test_aggregate_of_hand_made_seeds_reports_the_failed_one():
    results = [
        _result(0, 0.24, 1.0),
        _result(1, 0.30, 0.95),
        _result(2, error="Traceback ...\nValueError: measuring S'_ref failed"),
        _result(3, 0.20, 1.0),
        _result(4, None, 1.0),  # a figure the seed did not give
    ]
    agg = sweep.aggregate("wh", results, wall_s=61.0)
    assert agg["seeds"] == [0, 1, 2, 3, 4] and agg["failed"] == [2]
    wh = agg["sections"]["wh"]
    assert wh["failed"] == {"2": "ValueError: measuring S'_ref failed"}
    image = wh["figures"]["image_error_px_mean"]
    assert image["values"] == {"0": 0.24, "1": 0.30, "3": 0.20, "4": None}
    assert (image["n"], image["median"], image["min"], image["max"]) == (3, 0.24, 0.20, 0.30)
    assert image["paper"] == 0.37
    conv = wh["figures"]["converged_fraction"]
    assert (conv["n"], conv["median"], conv["min"]) == (4, 1.0, 0.95)
    assert set(wh["figures"]) == {h.path for h in HEADLINES["wh"]}
    text = sweep_summary.quote("wh", "image_error_px_mean", summary=agg["sections"])
    assert text == "0.24 (median of 3 seeds, 1 failed, 0.2–0.3)"


def test_report_and_summary_files(tmp_path):
    agg = sweep.aggregate("wh", [_result(0, 0.24, 1.0), _result(1, 0.3, 0.9)], wall_s=5.0)
    page = sweep.write_report(agg, tmp_path)
    assert "| mean image error after 50 steps (px) | 0.37 | 0.27 |" in page.read_text()
    assert (tmp_path / "figures" / "sweep_wh_wh.png").exists()
    path = sweep.update_summary(agg, tmp_path / "committed.json")
    assert (
        sweep_summary.load_summary(path)["wh"]["command"]
        == "python -m course_lib reproduce wh --seeds 0,1"
    )
    sweep.update_summary(sweep.aggregate("mapping", [], None, ray_cpus=5), path)  # wh is kept
    assert set(sweep_summary.load_summary(path)) == {"wh", "mapping"}
    assert sweep_summary.load_summary(path)["mapping"]["command"].endswith(" --ray-cpus 5")
    with pytest.raises(FileNotFoundError, match="--seeds"):
        sweep_summary.load_summary(tmp_path / "none.json")


def test_ray_cpus_is_checked_before_ray_starts(tmp_path, capsys):
    with pytest.raises(ValueError, match="ray_cpus must be a whole number ≥ 1, got 0"):
        sweep.sweep("wh", [0], tmp_path, ray_cpus=0)
    with pytest.raises(ValueError, match="ray_cpus is for a local Ray"):
        sweep.sweep("wh", [0], tmp_path, address="127.0.0.1:6379", ray_cpus=2)
    code = cli.main(["reproduce", "wh", "--seeds", "0", "--ray-cpus", "0", "--out", str(tmp_path)])
    assert code == 2 and "ray_cpus must be a whole number ≥ 1" in capsys.readouterr().err
    code = cli.main(["reproduce", "all", "--ray-cpus", "-1", "--out", str(tmp_path)])  # one seed
    assert code == 2 and "ray_cpus must be a whole number ≥ 1, got -1" in capsys.readouterr().err
    code = cli.main(["reproduce", "wh", "--ray-cpus", "2", "--out", str(tmp_path)])  # no Ray
    assert code == 2 and "--ray-cpus is for a run of several" in capsys.readouterr().err


def test_a_section_that_raises_is_returned_with_its_error_and_stops_what_needs_it(tmp_path):
    r = sweep.run_section("lr-src", 3, tmp_path, 1, {"lr-src": {"no_such_option": 1}})
    assert not r.ok and r.figures is None and "no_such_option" in r.error
    assert "no_such_option" in (tmp_path / "log-lr-src.txt").read_text()
    after = sweep.run_section("lr-combined", 3, tmp_path, 1, None, False, r)
    assert not after.ok and after.error == "not run: lr-src failed at seed 3"
    assert not (tmp_path / "lr-combined.md").exists()


def test_what_a_section_needs_runs_first_and_the_longest_path_leads():
    every = reproduce.resolve("all")
    assert sweep.width(["lr-src", "lr-combined"]) == 1 and sweep.width(["wh"]) == 1
    assert sweep.width(every) == len(every) - 1  # all but lr-src beside lr-combined or lr-probes
    summary = {s: {"seconds": {"0": 10.0}} for s in every}
    summary["lr-dqn"]["seconds"] = {"0": 300.0, "1": 320.0, "2": None}
    summary["lr-src"]["seconds"] = {"0": 200.0}
    summary["lr-probes"]["seconds"] = {"0": 150.0}
    order = sweep.priority(every, summary)
    assert order[:3] == ["lr-src", "lr-dqn", "lr-probes"]  # 200 + 150 > 310 > 150
    assert order[3:] == [s for s in every if s not in order[:3]]  # ties in report order
    unknown = sweep.priority(every, {})
    assert unknown[0] == "lr-src" and unknown[1:] == [s for s in every if s != "lr-src"]


TINY_WH = protocol.WHConfig(
    samples=12, test_samples=3, iterations=3, starts=2, report_step=2, max_steps=3,
    tol_window=1, goal_readings=1,
)  # fmt: skip


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_reduced_wh_on_a_local_ray_with_two_seeds_and_a_second_arithmetic(tmp_path):
    pytest.importorskip("ray")
    agg = sweep.sweep(
        "wh", [0, 1], tmp_path, options={"wh": {"config": TINY_WH}}, progress=False, ray_cpus=2,
        also={"generic": [0]},
    )  # fmt: skip
    assert agg["failed"] == []
    for seed in (0, 1):
        folder = tmp_path / f"seed-{seed}"
        figures = json.loads((folder / "figures.json").read_text())["wh"]
        assert (folder / "wh.md").exists() and (folder / "artifacts" / "wh_results.json").exists()
        got = agg["sections"]["wh"]["figures"]["image_error_px_mean"]["values"][str(seed)]
        assert got == figures["image_error_px_mean"]
    per_seed = agg["sections"]["wh"]["figures"]["train_rms_percent"]["values"]
    assert per_seed["0"] != per_seed["1"]  # the seeds ran different draws
    assert (tmp_path / "sweep_wh.md").exists() and (tmp_path / "summary.json").exists()
    # the draw under the generic arithmetic: run with it, recorded, and kept apart
    s = agg["sections"]["wh"]
    assert s["seeds"] == [0, 1, "0@generic"]
    here = arithmetic.active()  # a default draw computes as the process that started the sweep
    assert s["arithmetic"]["0"]["aten_cpu_capability"] == here["aten_cpu_capability"]
    assert s["arithmetic"]["0@generic"] == {
        "aten_cpu_capability": "DEFAULT", "ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE"
    }  # fmt: skip
    assert (tmp_path / "seed-0@generic" / "figures.json").is_file()
    assert set(per_seed) == {"0", "1", "0@generic"} and None not in per_seed.values()
    path = sweep.update_summary(agg, tmp_path / "committed.json")
    command = sweep_summary.load_summary(path)["wh"]["command"]
    assert command.endswith("--seeds 0,1 --ray-cpus 2 --also-arithmetic generic:0")


def test_lr_runs_each_seed_end_to_end_on_a_reduced_protocol(tmp_path):
    """lr-combined at seed k hands over to the SRC that lr-src trained at seed k."""
    from course_lib.core import nets, nfq
    from course_lib.lr import evaluation, long_range, src_protocol, success

    src_protocol = src_protocol.SRCProtocol(
        predictor=success.SuccessConfig(ensemble=2, samples=8, heldout=4, epochs=20),
        nfq=nfq.NFQConfig(
            episodes=2, offline_updates=1, max_steps=5, keep_policies=2, hint_to_goal=5,
            fresh_fit=True, rprop=nets.RpropConfig(epochs=5),
        ),
        selection_starts=1, displaced=(0.05,), displaced_starts=1, final_bowls=(0.0,),
        final_starts=1, map_dx=(-0.03, 0.03), map_dy=(-0.03, 0.03), map_bowls=(0.0,),
        selected_from=2,
        threads=1,
    )  # fmt: skip
    options = {
        "lr-src": {"protocol": src_protocol},
        "lr-combined": {
            "protocol": evaluation.REDUCED,
            "lrc_config": long_range.LRCConfig(n_pairs=20, epochs=5, rows=2),
        },
    }
    results = sweep.run_sections(
        "lr", [5], lambda _: tmp_path, options=options, progress=False, ray_cpus=1
    )
    assert [(r.section, r.ok) for r in results] == [("lr-src", True), ("lr-combined", True)]
    artifacts = tmp_path / "artifacts"
    assert str(artifacts) in results[1].figures["src_kind"]
    saved = json.loads((artifacts / "lr_combined_results.json").read_text())
    assert saved["seed"] == 5 and saved["short_range_sha256"]
    assert "lr-src.md" in (tmp_path / "index.md").read_text()
    agg = sweep.aggregate("lr", results)
    assert set(agg["sections"]) == {"lr-src", "lr-combined"}


def test_draws_and_their_folders(tmp_path):
    assert sweep.draws([0, 1], {"generic": [0]}) == [(0, "default"), (1, "default"), (0, "generic")]
    with pytest.raises(ValueError, match="arithmetic must be one of"):
        sweep.draws([0], {"fast": [0]})
    with pytest.raises(ValueError, match="listed twice"):
        sweep.draws([0], {"generic": [1, 1]})
    assert (
        sweep.draw_folder(lambda s: tmp_path / f"seed-{s}", 3, "generic").name == "seed-3@generic"
    )
    assert sweep.draw_folder(lambda s: tmp_path / f"seed-{s}", 3, "default").name == "seed-3"


def test_also_arithmetic_needs_a_sweep_and_a_known_name(tmp_path, capsys):
    code = cli.main(["reproduce", "wh", "--also-arithmetic", "generic:0-4", "--out", str(tmp_path)])
    assert code == 2 and "give --seeds too" in capsys.readouterr().err
    code = cli.main(["reproduce", "wh", "--seeds", "0", "--also-arithmetic", "fast:0"])
    assert code == 2 and "arithmetic must be one of" in capsys.readouterr().err
    code = cli.main(["reproduce", "wh", "--seeds", "0", "--also-arithmetic", "generic"])
    assert code == 2 and "expected NAME:SEEDS" in capsys.readouterr().err
