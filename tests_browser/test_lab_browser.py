"""End to end, as a student uses the course (issue #22): make lab's JupyterLab in a real browser.

For each chapter: open it, Run → Run All Cells, wait until every cell has run and the kernel is
idle, File → Save Notebook, then check the saved notebook (JupyterLab may leave cells outside the
viewport out of the DOM) and the page: no errors, a rendered image for every figure cell, the
student version's exercise checks print "not implemented yet", and an animation player that shows
a frame and steps on when its "Next frame" button is pressed (issue #19). Screenshots of the page
and of the player are kept.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import nbformat
import pytest
from lab_server import LabServer, image_outputs, makes_figure
from playwright.sync_api import Browser, Page

CHAPTERS = ["00_tour_of_the_cells.ipynb", "02_mapping_convergence.ipynb"]  # a robot cell; none
# An animation (course_lib.sim.animation, matplotlib's to_jshtml): its player shows a frame once
# its script has run, and its "Next frame" button moves the player's slider on by one.
PLAYER = ".jp-NotebookPanel:not(.lm-mod-hidden) .jp-OutputArea .animation"
SHOWS_FRAME = "img => img.complete && img.naturalWidth > 0"
RUN_TIMEOUT_MS = 300_000
ANIMATES = re.compile(r"\b(?:animation\.animate\w*|\w+\.animate_\w+)\(")  # makes a Clip
CHECK_CALL = re.compile(r"\bch\d\d\.check_\w+\(")  # an exercise check, e.g. ch02.check_rho_limit(
# The kernel as the status bar names it ("Python 3 (ipykernel) | Idle"; "No Kernel | ..." while
# the page starts, when the toolbar's execution indicator already claims idle), and the input
# prompts of the open notebook ("[ ]:", "[*]:" queued or running, "[3]:").
STATE = """() => {
  const kernel = [...document.querySelectorAll('.jp-StatusBar-Item')]
    .map((e) => e.textContent.trim()).find((t) => / \\| [A-Z][a-z]+$/.test(t)) ?? '';
  const panel = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden)');
  const prompts = [...(panel?.querySelectorAll('.jp-CodeCell .jp-InputPrompt') ?? [])];
  return {kernel, prompts: prompts.map((p) => p.textContent.trim())};
}"""
KERNEL_IDLE = f"""() => {{
  const k = ({STATE})().kernel;
  return k.endsWith(' | Idle') && !k.startsWith('No Kernel');
}}"""
# Run All has started once a prompt is no longer blank; it has ended when none is queued or
# running and the kernel is idle (an error stops it early, leaving the rest blank).
STARTED = f"() => ({STATE})().prompts.some((p) => p !== '[ ]:')"
SETTLED = f"""() => {{
  const s = ({STATE})();
  return ({KERNEL_IDLE})() && s.prompts.length > 0 && !s.prompts.includes('[*]:');
}}"""


def _menu(page: Page, menu: str, item: str) -> None:
    """Click a top menu, then one of its items, by their labels."""
    page.locator(".lm-MenuBar-itemLabel", has_text=re.compile(f"^{menu}$")).click()
    page.locator(".lm-Menu-itemLabel", has_text=re.compile(f"^{item}$")).click()


def _stream_text(cell: nbformat.NotebookNode) -> str:
    """A cell's stdout and stderr."""
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


@pytest.mark.parametrize("chapter", CHAPTERS)
def test_run_all_in_jupyterlab(
    chapter: str,
    lab: LabServer,
    browser: Browser,
    screenshot: Callable[[Page, str], Path],
    note: Callable[[str], None],
) -> None:
    """Run All through the UI: no errors, every figure rendered, exercises report unimplemented,
    an animation plays."""
    source = nbformat.read(lab.root_dir / chapter, as_version=4)
    figure_cells = [i for i, c in enumerate(source.cells) if makes_figure(c)]
    check_cells = [i for i, c in enumerate(source.cells) if CHECK_CALL.search(c.source)]

    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = context.new_page()
    page.set_default_timeout(60_000)
    try:
        page.goto(f"{lab.url}/lab/tree/{chapter}?reset")  # a fresh workspace: this tab only
        page.wait_for_function(KERNEL_IDLE, timeout=120_000, polling=200)
        _menu(page, "Run", "Run All Cells")
        page.wait_for_function(STARTED, polling=200)
        page.wait_for_function(SETTLED, timeout=RUN_TIMEOUT_MS, polling=500)
        _menu(page, "File", "Save Notebook")
        page.wait_for_selector(".lm-TabBar-tab.jp-mod-current:not(.jp-mod-dirty)")
        dom_images = page.locator(".jp-RenderedImage img")  # PNG outputs, not animation frames
        dom_count = dom_images.count()
        if dom_count:
            dom_images.first.scroll_into_view_if_needed()
            dom_images.first.evaluate("img => img.decode()")
        screenshot(page, Path(chapter).stem)
        shown = dom_images.first.evaluate("img => img.naturalWidth") if dom_count else 0
        players = page.locator(PLAYER)
        player_count, stepped = players.count(), None
        if player_count:
            player = players.first
            player.scroll_into_view_if_needed()
            player.locator("img").first.wait_for(state="visible")
            page.wait_for_function(SHOWS_FRAME, arg=player.locator("img").first.element_handle())
            slider = player.locator("input.anim-slider")
            before = int(slider.input_value())
            player.get_by_role("button", name="Next frame").click()
            stepped = int(slider.input_value()) - before, int(slider.get_attribute("max") or 0) + 1
            screenshot(page, Path(chapter).stem + "-animation")
        page_text = page.locator(".jp-NotebookPanel:not(.lm-mod-hidden)").text_content() or ""
    except Exception:
        screenshot(page, Path(chapter).stem + "-failed")
        raise
    finally:
        context.close()

    saved = nbformat.read(lab.root_dir / chapter, as_version=4)
    code = [(i, c) for i, c in enumerate(saved.cells) if c.cell_type == "code"]
    errors = [
        f"cell {i}: {o.ename}: {o.evalue}"
        for i, c in code
        for o in c.outputs
        if o.output_type == "error"
    ]
    assert not errors, f"{chapter} raised in the browser: {errors}"
    not_run = [i for i, c in code if not c.execution_count]
    assert not not_run, f"{chapter}: cells {not_run} did not run"
    images = sum(image_outputs(c) for c in saved.cells)
    missing = [i for i in figure_cells if image_outputs(saved.cells[i]) == 0]
    note(f"{chapter}: {images} images saved, {dom_count} in the DOM, {len(figure_cells)} figures")
    assert not missing, f"{chapter}: figure cells {missing} have no image (of {figure_cells})"
    assert images >= len(figure_cells) >= 1
    assert dom_count >= 1 and shown > 0, "the page shows no rendered figure"
    says = ["not implemented yet" in _stream_text(saved.cells[i]) for i in check_cells]
    silent = [i for i, ok in zip(check_cells, says, strict=True) if not ok]
    assert check_cells and not silent, f"exercise checks {silent} did not say not implemented"
    assert "not implemented yet" in page_text
    animations = [i for i, c in enumerate(source.cells) if ANIMATES.search(c.source)]
    note(f"{chapter}: {player_count} animation players in the DOM, next frame moved {stepped}")
    assert animations, f"{chapter} plays no animation"
    assert player_count >= 1, f"{chapter}: no animation player rendered (cells {animations})"
    assert stepped is not None and stepped[0] == 1 and stepped[1] > 1, stepped
