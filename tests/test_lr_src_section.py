"""reproduce lr-src end to end at a toy size: every step runs, the artifacts and figures appear.

The figures' values at this size mean nothing; the full size runs from the command line.
"""

import json

from course_lib.core import nfq
from course_lib.core.nets import RpropConfig
from course_lib.lr import success
from course_lib.lr.src_protocol import SRCProtocol
from course_lib.reproduce import lr_src
from course_lib.reproduce.report import Report

TINY = SRCProtocol(
    predictor=success.SuccessConfig(samples=12, heldout=6, epochs=20),
    nfq=nfq.NFQConfig(
        episodes=2, offline_updates=1, keep_policies=2, max_steps=3, rprop=RpropConfig(epochs=5)
    ),
    selection_starts=1,
    displaced=(0.05,),
    displaced_starts=1,
    final_bowls=(0.0,),
    final_starts=2,
    map_dx=(-0.05, 0.05),
    map_dy=(-0.03, 0.03),
    map_bowls=(0.0,),
    selected_from=2,
    threads=1,
)


def test_the_section_runs_every_step(tmp_path, monkeypatch):
    monkeypatch.setenv("COURSE_LIB_WORKERS", "1")  # no worker processes at this size
    report = Report("lr-src", "LR §VI", tmp_path)
    figures = lr_src.run(0, report, TINY)
    assert figures["predictor_samples"] == 12 and figures["src_eval_starts"] == 2
    assert figures["nfq_episodes"] == 2 and figures["fig5_starts_in_activation_area"] <= 4
    saved = json.loads((tmp_path / "artifacts" / lr_src.RESULTS_FILE.name).read_text())
    assert saved["figures"] == json.loads(json.dumps(figures))
    for name in (lr_src.TESTS_FILE.name, "lr_predictor.npz", "lr_src_policy.npz"):
        assert (tmp_path / "artifacts" / name).is_file(), name
