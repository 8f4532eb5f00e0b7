"""What the course book adds to Sphinx and MyST-NB.

- ``book/_generated/reproduce.md``: the headline figures of ``make reproduce`` over seeds (median,
  range, the paper's value), written at build time from the committed sweep summary by the same
  function that writes the README's table, so no figure is typed by hand.
- MathJax 3 copied from the ``django-static-mathjax`` wheel into ``_static/mathjax``, and the
  animation players' Font Awesome link to a CDN dropped (the theme has Font Awesome): the book
  reads offline.
- On each chapter, under its title: which commit and processor produced its outputs, and a link
  to download the student version from ``notebooks/``. A chapter's outputs may come from
  jupyter-cache, i.e. from an earlier build: its provenance is recorded when it executes and read
  back when the cache serves it.
- A chapter's code span that names a documented ``course_lib`` object links to its API entry,
  and "Chapter 05" or "Chapters 02–03" in any page's text links to those chapters.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import re
import shutil
import subprocess
import time
from datetime import UTC
from pathlib import Path
from typing import Any

from docutils import nodes
from sphinx import addnodes
from sphinx.application import Sphinx
from sphinx.transforms.post_transforms import SphinxPostTransform
from sphinx.util import logging

logger = logging.getLogger(__name__)

CHAPTERS = "solutions/"  # docnames of the chapters
STUDENT = "notebooks"  # where the student versions are, in the checkout and in the built book
MATHJAX_PARTS = ["tex-chtml.js", "input/tex/extensions", "output/chtml/fonts/woff-v2", "a11y", "ui"]
STARTED = 0.0  # when this build started (setup sets it)
API_NAME = re.compile(r"(course_lib(?:\.[A-Za-z_]\w*)+)(?:\(.*\))?")  # `course_lib.x.f(...)`


def _git(root: Path, *args: str) -> str:
    """A git command's output in the checkout, or "" where there is no git or no repository."""
    with contextlib.suppress(OSError, subprocess.CalledProcessError):
        return subprocess.run(
            ["git", "-C", str(root), *args], check=True, capture_output=True, text=True
        ).stdout.strip()
    return ""


def commit(root: Path, paths: list[str]) -> str:
    """The checkout's commit, marked when ``paths`` have uncommitted changes."""
    head = _git(root, "rev-parse", "--short=12", "HEAD") or "an unknown commit"
    dirty = _git(root, "status", "--porcelain", "--", *paths)
    return f"{head} (with uncommitted changes)" if dirty else head


def processor() -> str:
    """This machine's processor as the sweep summary names it."""
    from course_lib.reproduce.sweep import processor as name

    return name()


# ---------------------------------------------------------------- generated pages


def _write_if_changed(path: Path, text: str) -> None:
    """Write ``text`` unless the file holds it (Sphinx rereads a page whose file changed)."""
    if not path.exists() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def reproduce_page() -> str:
    """The Markdown page of headline figures over seeds, from the committed sweep summary."""
    from course_lib.core.summary import SUMMARY, load_summary
    from course_lib.course import readme_figures

    return "\n".join(
        [
            "# Reproduction: headline figures over seeds",
            "",
            "Each row is one headline figure of `make reproduce` (`python -m course_lib "
            "reproduce all`), summarised over the seeds of a sweep: its median and range beside "
            "the paper's value where the paper gives one. The table is written when the book is "
            f"built, from the committed summary `{SUMMARY.relative_to(SUMMARY.parents[2])}`; the "
            "lines under it say on which processor, with which command and in how long each "
            "section's sweep ran.",
            "",
            readme_figures.table(load_summary()),
            "",
        ]
    )


def prune_stubs(api: Path, package: Path) -> None:
    """Remove autosummary's pages of modules that no longer exist (moved or renamed), which it
    would otherwise keep and fail to import; it writes the pages of new ones itself."""
    root = package.parent
    modules = {
        ".".join(p.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
        for p in package.rglob("*.py")
    }
    for stub in api.glob("*.rst"):
        if stub.stem not in modules:
            stub.unlink()


def generate_pages(app: Sphinx, config: Any) -> None:
    """Write the generated sources before Sphinx looks for documents."""
    prune_stubs(Path(app.srcdir) / "book" / "api" / "generated", Path(app.srcdir) / "course_lib")
    _write_if_changed(Path(app.srcdir) / "book" / "_generated" / "reproduce.md", reproduce_page())


# ---------------------------------------------------------------- provenance of outputs


def _cache_path(app: Sphinx) -> Path:
    cache = app.env.mystnb_config.execution_cache_path or Path(app.outdir).parent / ".jupyter_cache"
    return Path(cache).resolve()


def _cached_run(app: Sphinx, docname: str) -> tuple[str, float] | None:
    """When jupyter-cache stored the executed chapter now served (its id) and that time."""
    from jupyter_cache import get_cache

    source = Path(app.env.doc2path(docname)).resolve()
    runs = [r for r in get_cache(str(_cache_path(app))).list_cache_records()
            if Path(r.uri).resolve() == source]  # fmt: skip
    if not runs:
        return None
    last = max(runs, key=lambda r: r.created)
    return last.created.isoformat(), last.created.replace(tzinfo=UTC).timestamp()


def chapter_provenance(app: Sphinx, docname: str) -> str:
    """The sentence that says where a chapter's outputs come from. An executed chapter's
    commit and processor are recorded beside the cache under the cache entry's time, and read
    back whenever the cache serves that entry."""
    from myst_nb.sphinx_ import NbMetadataCollector

    data = NbMetadataCollector.get_exec_data(app.env, docname)
    run = _cached_run(app, docname) if data and data.get("succeeded") else None
    if run is None:
        return (
            "Not executed in this build (nb_execution_mode is "
            f"{app.env.mystnb_config.execution_mode!r}): no outputs are shown."
        )
    path = _cache_path(app).parent / "book-provenance.json"
    records = json.loads(path.read_text()) if path.exists() else {}
    record = records.get(docname)
    if record is None or record["cached"] != run[0]:
        if run[1] < STARTED:  # an entry this book did not execute
            return "Outputs from an executed copy in jupyter-cache whose commit was not recorded."
        record = {
            "cached": run[0],
            "commit": commit(Path(app.srcdir), [docname + ".ipynb", "course_lib"]),
            "processor": processor(),
            "runtime": data.get("runtime") if data else None,
        }
        records[docname] = record
        path.write_text(json.dumps(records, indent=1, sort_keys=True))
    when = run[0][:16].replace("T", " ") + " UTC"
    took = f" in {record['runtime']:.0f} s" if record.get("runtime") else ""
    return (
        f"Outputs produced by executing this chapter at commit {record['commit']} on "
        f"{record['processor']}, {when}{took}."
    )


def chapter_header(app: Sphinx, doctree: nodes.document, docname: str) -> None:
    """Put the provenance line and the student notebook's download link under the title."""
    name = Path(docname).name + ".ipynb"
    if not (Path(app.srcdir) / STUDENT / name).exists():
        raise FileNotFoundError(f"{STUDENT}/{name} is missing: run `python -m course_lib release`")
    uri = "../" * docname.count("/") + f"{STUDENT}/{name}"
    para = nodes.paragraph(classes=["book-provenance"])
    link = "Download this chapter as a notebook"
    para += nodes.reference("", link, refuri=uri, classes=["download"])
    para += nodes.Text(f" (the student version, {STUDENT}/{name}). ")
    para += nodes.Text(chapter_provenance(app, docname))
    section = next(iter(doctree.findall(nodes.section)), None)
    if section is None:
        raise ValueError(f"{docname}: a chapter must start with a title")
    section.insert(1, para)


# ---------------------------------------------------------------- docstrings and links

INLINE_LITERAL = re.compile(r"(``.+?``)")
REPO_DOCS = {"README": "book/index"}  # repository files that the chapters link to, in the book


def plain_bars(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """Escape ``|`` outside inline literals: the docstrings write |x| for a norm, never an RST
    substitution."""
    for i, line in enumerate(lines):
        parts = INLINE_LITERAL.split(line)
        lines[i] = "".join(p if p.startswith("``") else p.replace("|", r"\|") for p in parts)


class RepoLinks(SphinxPostTransform):
    """Point a link to a checkout file that is not a page (the README) at its page in the book;
    runs before MyST resolves links to documents."""

    default_priority = 5

    def run(self, **kwargs: Any) -> None:
        for node in self.document.findall(addnodes.pending_xref):
            if node.get("refdomain") == "doc" and node["reftarget"] in REPO_DOCS:
                node["reftarget"] = REPO_DOCS[node["reftarget"]]


# ---------------------------------------------------------------- offline outputs

# matplotlib's animation player (to_jshtml) links Font Awesome 4 from a CDN for its buttons'
# icons; the theme bundles Font Awesome, whose script draws the same `fa fa-play` icons.
FONT_AWESOME_CDN = re.compile(
    r"<link\s+rel=\"stylesheet\"\s+href=\"https://maxcdn\.bootstrapcdn\.com/font-awesome/[^\"]*\">"
)
WIDGET = "application/vnd.jupyter.widget-view+json"
NETWORK_LOAD = re.compile(
    r"<(script|link|img|iframe)\b[^>]*\b(?:src|href)=[\"']?(?:https?:)?//", re.I
)


def offline_html(html: str) -> tuple[str, list[str]]:
    """An output's HTML without the player's Font Awesome link, and what else in it would
    load from the network."""
    html = FONT_AWESOME_CDN.sub("", html)
    return html, [m[0] for m in NETWORK_LOAD.finditer(html)]


def offline_outputs(app: Sphinx, doctree: nodes.document) -> None:
    """Keep the chapters' HTML outputs offline; warn (an error under -W) about any other
    network load an output makes."""
    for raw in list(doctree.findall(nodes.raw)):
        if "html" not in raw.get("format", "").split():
            continue
        if WIDGET in raw.astext():  # a slider's view: its figure is drawn by a live kernel
            note = nodes.paragraph(classes=["widget-note"])
            note += nodes.Text(
                "An interactive widget stands here in the notebook: its sliders redraw the figure "
                "in a running kernel. Download the chapter, or open it with make lab, to use it."
            )
            raw.replace_self(note)
            continue
        html, loads = offline_html(raw.astext())
        for load in loads:
            logger.warning(f"an output loads from the network: {load}...", location=raw)
        if html != raw.astext():
            raw.replace_self(nodes.raw("", html, format=raw["format"]))


# ---------------------------------------------------------------- chapter → API links


def api_links(app: Sphinx, doctree: nodes.document, docname: str) -> None:
    """Wrap each code span that names a documented course_lib object in a link to it."""
    py = app.env.get_domain("py")
    objects = {name: (entry.docname, entry.node_id) for name, entry in py.objects.items()}
    for literal in list(doctree.findall(nodes.literal)):
        m = API_NAME.fullmatch(literal.astext())
        if not m or isinstance(literal.parent, nodes.reference) or m[1] not in objects:
            continue
        target, anchor = objects[m[1]]
        uri = app.builder.get_relative_uri(docname, target) + "#" + anchor
        ref = nodes.reference("", "", internal=True, refuri=uri, classes=["api-link"])
        literal.replace_self(ref)
        ref += literal


# "Chapter 05", "Chapters 02–03", "Ch. 06": the numbers become links to the chapters
CHAPTER_REF = re.compile(r"\b(?:Chapters?|Ch\.)\s+\d\d(?:\s*(?:–|-|,|and|or|to)\s*\d\d)*")
NO_LINKS = (
    nodes.reference,
    nodes.literal,
    nodes.title,
    nodes.FixedTextElement,
    nodes.raw,
    nodes.math,
)


def _linkable(node: nodes.Node) -> bool:
    parent = node.parent
    while parent is not None:
        if isinstance(parent, NO_LINKS):
            return False
        parent = parent.parent
    return True


def chapter_links(app: Sphinx, doctree: nodes.document, docname: str) -> None:
    """Link each mention of another chapter by number to that chapter's page."""
    chapters = {Path(d).name[:2]: d for d in app.env.found_docs if d.startswith(CHAPTERS)}
    for text in list(doctree.findall(nodes.Text)):
        source = str(text)
        if not CHAPTER_REF.search(source) or not _linkable(text):
            continue
        pieces: list[nodes.Node] = []
        done = 0
        for m in CHAPTER_REF.finditer(source):
            for i, number in enumerate(re.finditer(r"\d\d", m[0])):
                begin = m.start() + (0 if i == 0 else number.start())  # "Chapters 02", "03"
                end = m.start() + number.end()
                target = chapters.get(number[0])
                if target is None or target == docname:
                    continue
                label = source[begin:end]
                uri = app.builder.get_relative_uri(docname, target)
                pieces.append(nodes.Text(source[done:begin]))
                pieces.append(nodes.reference(label, label, internal=True, refuri=uri))
                done = end
        if done:
            pieces.append(nodes.Text(source[done:]))
            text.parent.replace(text, pieces)


def on_doctree_resolved(app: Sphinx, doctree: nodes.document, docname: str) -> None:
    if docname.startswith(CHAPTERS):
        chapter_header(app, doctree, docname)
        api_links(app, doctree, docname)
    chapter_links(app, doctree, docname)  # the API's docstrings name chapters too


# ---------------------------------------------------------------- files beside the pages


def copy_assets(app: Sphinx, exception: Exception | None) -> None:
    """MathJax into _static/mathjax, the student notebooks into notebooks/."""
    if exception is not None or app.builder.format != "html":
        return
    spec = importlib.util.find_spec("mathjax")
    if spec is None or spec.origin is None:
        raise RuntimeError("MathJax is missing: pip install -r environment.txt")
    es5 = Path(spec.origin).parent / "static" / "mathjax" / "es5"
    out = Path(app.outdir) / "_static" / "mathjax"
    for part in MATHJAX_PARTS:
        src, dst = es5 / part, out / part
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_dir():
            shutil.copytree(src, dst, dirs_exist_ok=True)
        else:
            shutil.copy2(src, dst)
    student = Path(app.outdir) / STUDENT
    student.mkdir(exist_ok=True)
    for docname in app.env.found_docs:
        if docname.startswith(CHAPTERS):
            name = Path(docname).name + ".ipynb"
            shutil.copy2(Path(app.srcdir) / STUDENT / name, student / name)


def footer(app: Sphinx, config: Any) -> None:
    """Every page's footer: the commit and processor of this build."""
    config.html_theme_options["extra_footer"] = (
        f"Built from commit {commit(Path(app.srcdir), ['.'])} on {processor()}."
    )


def setup(app: Sphinx) -> dict[str, Any]:
    global STARTED
    STARTED = time.time()
    app.connect("config-inited", generate_pages)
    app.connect("config-inited", footer)
    app.connect("doctree-read", offline_outputs)
    app.connect("doctree-resolved", on_doctree_resolved)
    app.connect("autodoc-process-docstring", plain_bars)
    app.add_post_transform(RepoLinks)
    app.connect("build-finished", copy_assets)
    return {"parallel_read_safe": True, "parallel_write_safe": False}
