"""One progress style for long runs: tqdm bars on stderr, and ``logging`` for messages.

Bars and messages go to stderr so that ``--json`` output on stdout stays clean, and to whatever
``sys.stderr`` is when they are written, so that a Ray task's ``log-SECTION.txt`` (stderr
redirected) holds them. Bars refresh at most every 2 s: a log file keeps a few lines per bar.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterable
from typing import Any

from tqdm import tqdm

LOG = logging.getLogger("course_lib")


def bar(
    iterable: Iterable | None = None,
    desc: str | None = None,
    *,
    enabled: bool = True,
    leave: bool = True,
    **kwargs: Any,
) -> tqdm:
    """A tqdm bar on stderr (``enabled=False``: none, the items pass through unchanged)."""
    return tqdm(
        iterable,
        desc=desc,
        file=sys.stderr,
        mininterval=2.0,
        leave=leave,
        disable=not enabled,
        **kwargs,
    )


class _Stderr(logging.Handler):
    """Writes each record to the current ``sys.stderr`` (which a Ray task redirects)."""

    def emit(self, record: logging.LogRecord) -> None:
        print(self.format(record), file=sys.stderr)


def show_messages() -> None:
    """Print course_lib's INFO messages on stderr (the handler is added once;
    the reproduce runner calls it)."""
    if not any(isinstance(h, _Stderr) for h in LOG.handlers):
        handler = _Stderr()
        handler.setFormatter(logging.Formatter("%(message)s"))
        LOG.addHandler(handler)
    LOG.setLevel(logging.INFO)
