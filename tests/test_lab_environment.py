"""The student's environment (issue #22): a chapter run by `make lab`'s kernel shows its figures.

nbmake runs every notebook with the headless Agg backend on purpose, so it cannot see a lab
target that hands Agg to the student's kernels too. This test starts the lab target's own server
from a child environment that exports MPLBACKEND=Agg and runs Chapter 07 in one of its kernels.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from lab_server import ROOT, image_outputs, lab_server, makes_figure, run_in_lab_kernel

CHAPTER = "07_long_range_controller.ipynb"  # ~12 s on 2 cores, seven figures
PROBE_ENV = "import os; print(os.environ.get('MUJOCO_GL'))"
PROBE_BACKEND = "import matplotlib; print(matplotlib.get_backend())"


def _text(outputs: list[dict]) -> str:
    """The stdout text of a list of outputs."""
    return "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream").strip()


@pytest.mark.slow
def test_lab_kernel_shows_every_figure(tmp_path: Path) -> None:
    """Every figure cell of the chapter carries a PNG output; the backend is inline; EGL is set."""
    root = tmp_path / "notebooks"
    root.mkdir()
    shutil.copy(ROOT / "notebooks" / CHAPTER, root / CHAPTER)
    with lab_server(root, tmp_path) as server:
        run = run_in_lab_kernel(server, CHAPTER, before=PROBE_ENV, after=PROBE_BACKEND)
    nb, backend = run.notebook, _text(run.after)
    figure_cells = [i for i, c in enumerate(nb.cells) if makes_figure(c)]
    missing = [i for i in figure_cells if image_outputs(nb.cells[i]) == 0]
    assert len(figure_cells) >= 5, "the chapter should have figures to check"
    assert not missing, (
        f"{len(missing)} of {len(figure_cells)} figure cells of {CHAPTER} have no image output "
        f"(cells {missing}); the lab kernel's matplotlib backend is {backend!r}"
    )
    assert "inline" in backend, f"make lab's kernel draws with {backend!r}, not inline"
    assert _text(run.before) == "egl", "make lab must export MUJOCO_GL=egl to its kernels"
