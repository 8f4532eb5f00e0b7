"""The reproduction report: one Markdown section per experiment plus its PNG figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from course_lib.core import paths
from course_lib.core.markdown import markdown_table


class Report:
    """Collects text, tables and figures of one section; :meth:`write` saves them.

    Files: ``<root>/<section>.md`` and ``<root>/figures/<section>_<name>.png`` (``root``
    defaults to ``./reports``). Artifacts a section regenerates (weights, results) go to
    ``artifacts``, by default ``<root>/artifacts``, so that a run never overwrites the ones
    committed in ``course_lib/data`` unless asked to (``reproduce --update-artifacts``).
    """

    def __init__(
        self,
        section: str,
        title: str,
        root: Path | None = None,
        artifacts: Path | None = None,
    ):
        self.section, self.title = section, title
        self.root = paths.reports(root)
        self.artifacts = Path(artifacts) if artifacts is not None else self.root / "artifacts"
        self.parts: list[str] = [f"# {title}\n"]

    def artifact(self, name: str) -> Path:
        """Where this run writes the artifact file ``name`` (its folder is created)."""
        self.artifacts.mkdir(parents=True, exist_ok=True)
        return self.artifacts / name

    def text(self, markdown: str) -> None:
        self.parts.append(markdown.strip() + "\n")

    def table(
        self, headers: Sequence[str], rows: Sequence[Sequence[Any]], caption: str = ""
    ) -> None:
        if caption:
            self.parts.append(f"**{caption}**\n")
        self.parts.append(markdown_table(headers, rows) + "\n")

    def figure(self, fig: Any, name: str, caption: str) -> Path:
        """Save a matplotlib figure as PNG and reference it from the Markdown."""
        import matplotlib.pyplot as plt

        out = self.root / "figures" / f"{self.section}_{name}.png"
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110, bbox_inches="tight")
        plt.close(fig)
        self.parts.append(f"![{caption}](figures/{out.name})\n\n*{caption}*\n")
        return out

    def write(self) -> Path:
        self.root.mkdir(parents=True, exist_ok=True)
        out = self.root / f"{self.section}.md"
        out.write_text("\n".join(self.parts))
        return out
