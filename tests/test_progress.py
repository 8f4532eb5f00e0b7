"""One progress style and one provenance schema (course_lib.core.progress, core.artifacts)."""

import contextlib
import io
import logging
import platform

import numpy as np

from course_lib.core import artifacts, fused_rprop, progress


def test_bars_and_messages_follow_a_redirected_stderr():
    """A sweep seed redirects stderr into its log.txt after the handler exists: messages and
    bars must land there, not on the stderr of the moment show_messages ran."""
    progress.show_messages()
    progress.show_messages()  # a second call adds no second handler
    log = io.StringIO()
    with contextlib.redirect_stderr(log):
        logging.getLogger("course_lib.some_section").info("   wrote the report")
        assert list(progress.bar(range(3), "grasp tests")) == [0, 1, 2]
        assert list(progress.bar(range(2), "hidden", enabled=False)) == [0, 1]
    text = log.getvalue()
    assert text.count("   wrote the report\n") == 1
    assert "grasp tests" in text and "hidden" not in text


def test_provenance_names_seed_command_and_versions():
    meta = artifacts.provenance(3, "python -m course_lib reproduce wh", "numpy", "cv2")
    import cv2

    assert meta == {
        "seed": 3,
        "command": "python -m course_lib reproduce wh --seed 3",
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "opencv": cv2.__version__,
            "nfq_fit": fused_rprop.describe(),
        },
    }
    assert list(artifacts.versions("torch", "numpy")) == ["python", "torch", "numpy", "nfq_fit"]
