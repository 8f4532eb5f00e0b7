"""Where files are found and written: checkout-only folders, ./reports, and the artifacts."""

import json
import sys

import pytest

from course_lib import reproduce
from course_lib.core import paths


def test_checkout_folders_are_found_from_the_working_tree(tmp_path, monkeypatch):
    root = paths.checkout_root()
    assert (root / "solutions").is_dir() and paths.solutions() == root / "solutions"
    monkeypatch.chdir(root / "course_lib" / "course" / "checks")  # any folder inside the checkout
    assert paths.checkout_root() == root
    # outside a checkout, with the package not installed from one (as from a wheel)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(paths, "PACKAGE", tmp_path / "site-packages" / "course_lib")
    with pytest.raises(paths.CheckoutNotFound, match="no checkout of the course"):
        paths.solutions()
    with pytest.raises(ValueError, match="notebooks"):
        paths.notebooks(tmp_path / "absent")
    assert paths.notebooks(tmp_path / "made", create=True) == tmp_path / "made"
    assert paths.reports() == tmp_path / "reports"
    assert paths.reports("out") == paths.Path("out")


SECTION = """
def run(seed, report):
    report.artifact("fake_results.json").write_text('{"seed": %d}' % seed)
    report.text("fake")
    return {"seed": seed}
"""


@pytest.fixture
def fake_section(tmp_path, monkeypatch):
    (tmp_path / "fake_section.py").write_text(SECTION)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(reproduce.SECTIONS, "fake", ("fake_section", "A fake section"))
    data = tmp_path / "data"
    data.mkdir()
    monkeypatch.setattr(paths, "DATA", data)
    yield data
    sys.modules.pop("fake_section", None)


def test_reproduce_writes_reports_and_artifacts_beside_them(tmp_path, monkeypatch, fake_section):
    monkeypatch.chdir(tmp_path)
    reproduce.run("fake", seed=3)
    assert (tmp_path / "reports" / "fake.md").is_file()
    assert json.loads((tmp_path / "reports" / "artifacts" / "fake_results.json").read_text()) == {
        "seed": 3
    }
    assert list(fake_section.iterdir()) == []  # the committed artifacts are untouched
    reproduce.run("fake", seed=4, root=tmp_path / "elsewhere")
    assert (tmp_path / "elsewhere" / "artifacts" / "fake_results.json").is_file()


def test_update_artifacts_writes_the_committed_ones(tmp_path, monkeypatch, fake_section):
    monkeypatch.chdir(tmp_path)
    reproduce.run("fake", seed=5, update_artifacts=True)
    assert json.loads((fake_section / "fake_results.json").read_text()) == {"seed": 5}
    assert not (tmp_path / "reports" / "artifacts").exists()
