"""Fixtures of the browser test: make lab's server on a copy of notebooks/, headless Chromium.

This folder lies outside tests/, so `pytest tests` (and make test) never collects it; it runs
with `make test-browser`.
"""

from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the shared lab_server helper

from lab_server import LabServer, lab_server  # noqa: E402
from playwright.sync_api import Browser, Page, sync_playwright  # noqa: E402

CHROMIUM = Path("/usr/bin/chromium")  # Debian's package; no browser is downloaded
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
SUMMARY: list[str] = []  # lines printed at the end of the run


@pytest.fixture(scope="session")
def screenshot() -> Callable[[Page, str], Path]:
    """Save a page's screenshot as NAME.png under $BROWSER_ARTIFACTS (default reports/browser/,
    which git ignores); the paths are printed at the end of the run."""
    folder = Path(os.environ.get("BROWSER_ARTIFACTS", ROOT / "reports" / "browser")).resolve()
    folder.mkdir(parents=True, exist_ok=True)

    def save(page: Page, name: str) -> Path:
        path = folder / f"{name}.png"
        page.screenshot(path=str(path))
        SUMMARY.append(f"browser screenshot: {path}")
        return path

    return save


@pytest.fixture(scope="session")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    """The lab target's JupyterLab on 127.0.0.1, serving a temporary copy of notebooks/."""
    work = tmp_path_factory.mktemp("lab")
    root = work / "notebooks"
    shutil.copytree(ROOT / "notebooks", root)
    with lab_server(root, work) as server:
        yield server


@pytest.fixture(scope="session")
def browser() -> Iterator[Browser]:
    """Headless Debian Chromium driven by Playwright."""
    if not CHROMIUM.exists():
        pytest.fail(f"{CHROMIUM} is missing: apt-get install -y chromium (.ci/run does)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture(scope="session")
def note() -> Callable[[str], None]:
    """Keep a line (a measured count) for the end-of-run summary."""
    return SUMMARY.append


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Print the counts and the screenshot paths the run kept."""
    for line in SUMMARY:
        terminalreporter.write_line(line)
