"""The README's table of headline figures, written from the committed sweep summary.

The README quotes every measured figure over seeds (median, range, the paper's number) and never
types one by hand: ``python -m course_lib readme`` rewrites the block between the two markers
from ``course_lib/data/sweep_summary.json``, and ``readme --check`` (run by the tests) fails when
the README and the summary disagree.
"""

from __future__ import annotations

from pathlib import Path

from course_lib.core import paths
from course_lib.core.summary import load_summary

BEGIN = "<!-- headline figures: written by `python -m course_lib readme`; do not edit -->"
END = "<!-- end of headline figures -->"

CHAPTERS = {  # the chapters each section's figures belong to, in the README's order
    "rotations": "01",
    "mapping": "02–03",
    "wh": "04",
    "jaco-cell": "00",
    "lr-src": "05–06",
    "lr-dqn": "06",
    "lr-combined": "07–08",
    "lr-probes": "07–08",
}


def _number(value: float | None) -> str:
    if value is None:
        return "–"
    return f"{value:.3g}"


def _order(section: str) -> int:
    return list(CHAPTERS).index(section) if section in CHAPTERS else len(CHAPTERS)


def table(summary: dict) -> str:
    """The Markdown block: one row per headline figure of every summarised section, then where
    and how each sweep ran."""
    lines = [
        BEGIN,
        "",
        "| ch. | figure | paper | median | min – max | seeds |",
        "|---|---|---|---|---|---|",
    ]
    sections = sorted(summary, key=_order)
    for section in sections:
        s = summary[section]
        ok = len(s["seeds"]) - len(s["failed"])
        for f in s["figures"].values():
            n = f.get("n", ok)  # seeds that gave this figure a value
            seeds = f"{n} of {len(s['seeds'])}" if n < len(s["seeds"]) else str(n)
            lines.append(
                f"| {CHAPTERS.get(section, '')} | {f['label']} | {_number(f['paper'])} | "
                f"{_number(f['median'])} | {_number(f['min'])} – {_number(f['max'])} | {seeds} |"
            )
    lines.append("")
    for section in sections:
        s = summary[section]
        failed = f"; failed: {sorted(s['failed'])}" if s["failed"] else ""
        wall = "–" if s.get("wall_s") is None else f"{s['wall_s']:.0f} s"  # None: seeds run apart
        lines.append(
            f"- {section}: seeds {', '.join(map(str, s['seeds']))} on {s.get('processor', '–')}, "
            f"{wall} wall (`{s.get('command', '')}`){failed}"
        )
    lines += [
        "",
        "Regenerate a section with `python -m course_lib reproduce SECTION --seeds 0-4",
        "--update-artifacts`, then `python -m course_lib readme`.",
        "",
        END,
    ]
    return "\n".join(lines)


def render(text: str, summary: dict) -> str:
    """``text`` with its block between the markers replaced; ValueError if a marker is missing."""
    if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
        raise ValueError(f"the README must hold the markers {BEGIN!r} and {END!r} once each")
    head, rest = text.split(BEGIN)
    _, tail = rest.split(END)
    return head + table(summary) + tail


def update(readme: Path | None = None, check: bool = False) -> bool:
    """Rewrite (or with ``check`` only compare) the README's block; True if it was up to date."""
    path = Path(readme) if readme else paths.checkout_root() / "README.md"
    text = path.read_text()
    new = render(text, load_summary())
    if new == text:
        return True
    if not check:
        path.write_text(new)
    return False
