"""The README's headline figures are written from the committed sweep summary, never typed."""

import pytest

from course_lib.course import readme_figures as rf
from course_lib.reproduce import sweep

SUMMARY = {
    "lr-src": {
        "seeds": [0, 1, 2],
        "failed": {"2": "RuntimeError: boom"},
        "processor": "test CPU",
        "wall_s": 12.0,
        "command": "python -m course_lib reproduce lr-src --seeds 0,1,2",
        "figures": {
            "src_success_rate": {
                "label": "SRC success rate",
                "paper": 1.0,
                "median": 0.955,
                "min": 0.93,
                "max": 0.98,
                "n": 2,
            },
            "other": {"label": "none", "paper": None, "median": None, "min": None, "max": None},
        },
    }
}


def test_the_committed_readme_quotes_the_committed_summary():
    assert rf.update(check=True), "README is stale: run `python -m course_lib readme`"


def test_a_row_per_figure_with_the_failed_seeds_counted():
    block = rf.table(SUMMARY)
    assert "| 05–06 | SRC success rate | 1 | 0.955 | 0.93 – 0.98 | 2 of 3 |" in block
    assert "| 05–06 | none | – | – | – – – | 2 of 3 |" in block
    one = {"lr-src": {**SUMMARY["lr-src"], "failed": {}}}  # a figure only one seed gave
    one["lr-src"]["figures"] = {"x": {**SUMMARY["lr-src"]["figures"]["src_success_rate"], "n": 1}}
    assert "| 0.955 | 0.93 – 0.98 | 1 of 3 |" in rf.table(one)
    assert "failed: ['2']" in block and "test CPU" in block and "12 s wall" in block
    apart = {"lr-src": {**SUMMARY["lr-src"], "wall_s": None}}  # seeds run at different times
    assert "test CPU, – wall" in rf.table(apart)


def test_render_replaces_only_the_block_and_needs_both_markers():
    text = f"head\n{rf.BEGIN}\nstale 0.99\n{rf.END}\ntail\n"
    new = rf.render(text, SUMMARY)
    assert new.startswith("head\n") and new.endswith("\ntail\n") and "stale" not in new
    assert rf.render(new, SUMMARY) == new
    with pytest.raises(ValueError, match="markers"):
        rf.render("no markers here", SUMMARY)


def test_check_reports_a_stale_readme(tmp_path, monkeypatch):
    readme = tmp_path / "README.md"
    readme.write_text(f"{rf.BEGIN}\n| typed | 0.99 |\n{rf.END}\n")
    monkeypatch.setattr(sweep, "load_summary", lambda: SUMMARY)
    assert not rf.update(readme, check=True) and "typed" in readme.read_text()
    assert not rf.update(readme) and rf.update(readme, check=True)
