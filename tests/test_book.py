"""The book (issue #33): the fast build of ``make book`` and the built pages in a real browser.

One build per test run, without executing the chapters (``nb_execution_mode=off``), with
warnings as errors; the pytest-xdist workers share it. Then: every internal link and anchor of
the HTML resolves, nothing is loaded from the network, each chapter carries its provenance line
and the student notebook's download, every module of course_lib has its API page, the headline
figures page holds every figure of the sweep summary, and headless Chromium (Debian's, through
Playwright, as tests_browser/) opens the index, follows links to a chapter and to the API, and
sees the headings, the typeset equations and the API entries.
"""

from __future__ import annotations

import fcntl
import functools
import http.server
import json
import os
import pkgutil
import re
import subprocess
import sys
import threading
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import nbformat
import pytest

import course_lib
from course_lib.core import paths

ROOT = paths.checkout_root()
CHROMIUM = Path("/usr/bin/chromium")  # Debian's package, as in tests_browser/
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update"]  # fmt: skip
BUILD_TIMEOUT_S = 600
CHAPTER = "02_mapping_convergence"  # the chapter the browser reads: equations, API links


# ---------------------------------------------------------------- the build, shared by workers


@pytest.fixture(scope="session")
def book(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The fast build's HTML folder; the first worker builds it, the others wait for it."""
    shared = tmp_path_factory.getbasetemp()
    if "PYTEST_XDIST_WORKER" in os.environ:
        shared = shared.parent  # this run's folder, the same for every xdist worker
    out = shared / "book"
    with open(shared / "book.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / "log.txt").exists():
            out.mkdir(exist_ok=True)
            cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html", "-c", "book",
                   "-D", "nb_execution_mode=off", "-d", str(out / "doctrees"), ".",
                   str(out / "html")]  # fmt: skip
            env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
            run = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                                 timeout=BUILD_TIMEOUT_S)  # fmt: skip
            (out / "log.txt").write_text(f"exit {run.returncode}\n{run.stdout}\n{run.stderr}")
    log = (out / "log.txt").read_text()
    if not log.startswith("exit 0\n") or "WARNING" in log or "ERROR" in log:
        pytest.fail(f"sphinx-build -W failed:\n{log[-6000:]}")
    return out / "html"


def test_build_is_clean(book: Path) -> None:
    """Warnings are errors (the fixture fails otherwise) and the index and chapters exist."""
    chapters = sorted(p.stem for p in paths.solutions().glob("*.ipynb"))
    assert (book / "index.html").exists()
    assert sorted(p.stem for p in (book / "solutions").glob("*.html")) == chapters


# ---------------------------------------------------------------- the built HTML


class _Refs(HTMLParser):
    """Every link, script, stylesheet and image reference of a page, and its ids."""

    def __init__(self) -> None:
        super().__init__()
        self.refs: list[tuple[str, str, str]] = []  # (tag, attribute, value)
        self.ids: set[str] = set()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if name == "id" and value:
                self.ids.add(value)
            if name in ("href", "src") and value is not None:
                self.refs.append((tag, name, value))


@functools.cache
def _parse(page: Path) -> _Refs:
    parser = _Refs()
    parser.feed(page.read_text(errors="replace"))
    return parser


def broken_links(html: Path) -> list[str]:
    """Internal references of the built pages whose file or anchor does not exist."""
    bad = []
    for page in sorted(html.rglob("*.html")):
        if page.relative_to(html).parts[0] == "_static":
            continue  # the theme's templates
        for tag, _, value in _parse(page).refs:
            url = urlsplit(value)
            if url.scheme or value.startswith("//") or tag == "base":
                continue  # external: see network_loads
            target = (page.parent / unquote(url.path)).resolve() if url.path else page
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                bad.append(f"{page.relative_to(html)}: {value} (no such file)")
            elif url.fragment and target.suffix == ".html":
                if unquote(url.fragment) not in _parse(target).ids:
                    bad.append(f"{page.relative_to(html)}: {value} (no such anchor)")
    return bad


NETWORK = re.compile(r"^(?:https?:)?//", re.I)
CSS_URL = re.compile(r"@import\s+(?:url\()?['\"]?(?:https?:)?//|url\(['\"]?(?:https?:)?//", re.I)


def network_loads(html: Path) -> list[str]:
    """Scripts, stylesheets, images, frames and CSS imports that a page would fetch from the
    network (plain links to other sites are fine: they load nothing)."""
    bad = []
    for page in sorted(html.rglob("*.html")):
        for tag, attr, value in _parse(page).refs:
            if tag != "a" and NETWORK.match(value.strip()):
                bad.append(f"{page.relative_to(html)}: <{tag} {attr}={value}>")
    for css in sorted(html.rglob("*.css")):
        if CSS_URL.search(css.read_text(errors="replace")):
            bad.append(f"{css.relative_to(html)}: loads a URL")
    return bad


def test_internal_links_resolve(book: Path) -> None:
    assert broken_links(book) == []


def test_nothing_from_the_network(book: Path) -> None:
    assert network_loads(book) == []
    assert (book / "_static" / "mathjax" / "tex-chtml.js").exists()
    assert '_static/mathjax/tex-chtml.js"' in (book / "solutions" / f"{CHAPTER}.html").read_text()


def test_checks_catch_bad_pages(tmp_path: Path) -> None:
    """The two checks above fail on a missing page, a missing anchor, a CDN script and a CSS
    import from the network."""
    (tmp_path / "a.html").write_text(
        '<p id="x"><a href="b.html">b</a><a href="a.html#x">ok</a><a href="a.html#y">no</a>'
        '<a href="https://example.org/">fine</a><script src="https://cdn.example/m.js"></script>'
        '<link rel="stylesheet" href="//cdn.example/t.css"></p>'
    )
    (tmp_path / "t.css").write_text("@import url('https://fonts.example/f.css');")
    assert broken_links(tmp_path) == [
        "a.html: b.html (no such file)",
        "a.html: a.html#y (no such anchor)",
    ]
    assert len(network_loads(tmp_path)) == 3


def test_animation_players_stay_offline() -> None:
    """An executed chapter's animation player (matplotlib's to_jshtml, as course_lib.sim.clips
    makes it) links Font Awesome from a CDN: the book drops that link and keeps the player; any
    other network load in an output is reported (a warning, so make book's -W fails)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    sys.path.insert(0, str(ROOT / "book" / "_ext"))
    from course_book import offline_html

    fig, ax = plt.subplots()
    (line,) = ax.plot([0, 1], [0, 1])
    player = animation.FuncAnimation(fig, lambda k: line.set_ydata([0, k]), frames=2).to_jshtml()
    plt.close(fig)
    assert network_loads_in(player)  # the CDN link is there before
    html, loads = offline_html(player)
    assert loads == [] and network_loads_in(html) == []
    assert 'class="fa fa-play"' in html and "play_animation" in html
    _, loads = offline_html('<script src="https://cdn.example/x.js"></script>' + player)
    assert loads == ['<script src="https://']


def network_loads_in(html: str) -> list[str]:
    """The network loads of one HTML fragment, found as network_loads finds them."""
    parser = _Refs()
    parser.feed(html)
    return [v for tag, _, v in parser.refs if tag != "a" and NETWORK.match(v.strip())]


def test_each_chapter_has_provenance_and_download(book: Path) -> None:
    """Under each title: the student notebook's download (a copy of notebooks/NN.ipynb) and
    where the outputs come from (here: not executed)."""
    for source in sorted(paths.solutions().glob("*.ipynb")):
        page = (book / "solutions" / f"{source.stem}.html").read_text()
        line = re.search(r'<p class="book-provenance">(.*?)</p>', page, re.S)
        assert line, source.stem
        assert f'href="../notebooks/{source.name}"' in line[1]
        assert "Not executed in this build" in line[1]
        copy = book / "notebooks" / source.name
        assert copy.read_bytes() == (paths.notebooks() / source.name).read_bytes()


def test_every_module_has_an_api_page(book: Path) -> None:
    """The reference is generated recursively: each module of course_lib, wherever it lives now,
    has its page, with its functions and classes documented."""
    modules = [
        m.name
        for m in pkgutil.walk_packages(course_lib.__path__, "course_lib.")
        if m.name != "course_lib.__main__"  # the command line's entry point runs on import
    ]
    api = book / "book" / "api" / "generated"
    missing = [m for m in modules if not (api / f"{m}.html").exists()]
    assert missing == []
    servo = (api / "course_lib.core.servo.html").read_text()
    assert 'id="course_lib.core.servo.' in servo  # an entry per documented object


def test_headline_figures_page(book: Path) -> None:
    """The reproduction page lists every headline figure of the committed sweep summary, each
    with the seeds it was counted over."""
    summary = json.loads((paths.DATA / "sweep_summary.json").read_text())
    page = (book / "book" / "_generated" / "reproduce.html").read_text()
    body = re.search(r"<tbody>(.*?)</tbody>", page, re.S)
    assert body, "no table"
    rows = re.findall(r"<tr[ >]", body[1])
    labels = [f["label"] for s in summary.values() for f in s["figures"].values()]
    assert len(rows) == len(labels)
    for section in summary:
        assert f"{section}: seeds" in page


def test_chapter_code_links_to_the_api(book: Path) -> None:
    """A code span naming a documented course_lib object links to its API entry."""
    links = 0
    for page in sorted((book / "solutions").glob("*.html")):
        for target in re.findall(r'<a class="[^"]*api-link[^"]*" href="([^"]+)"', page.read_text()):
            path, anchor = target.split("#")
            assert anchor in _parse((page.parent / path).resolve()).ids, target
            links += 1
    assert links > 0


def test_chapters_link_each_other(book: Path) -> None:
    """ "Chapter 05" in a chapter's or the front matter's text links to Chapter 05's page."""
    pages = [book / "FRONT_MATTER.html", *sorted((book / "solutions").glob("*.html"))]
    mention = re.compile(r'<a class="reference internal" href="(?:\.\./)?(?:solutions/)?(\d\d)_\w+'
                         r'\.html">(?:Chapters? |Ch\. )?(\d\d)</a>')  # fmt: skip
    for page in pages:
        links = mention.findall(page.read_text())
        assert links, page.name
        assert all(target == label for target, label in links), page.name


# ---------------------------------------------------------------- in Chromium


@pytest.fixture(scope="module")
def served(book: Path) -> Iterator[str]:
    """The built book on 127.0.0.1, as a static web server serves it."""

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, format: str, *args: object) -> None:  # noqa: A002 (its name)
            pass

    handler = functools.partial(Quiet, directory=str(book))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    thread.join()


def _first_heading(notebook: Path) -> str:
    nb = nbformat.read(notebook, as_version=4)
    first = next(c.source for c in nb.cells if c.cell_type == "markdown")
    return re.search(r"^# (.+)$", first, re.M)[1].strip()  # type: ignore[index]


def test_book_in_chromium(served: str) -> None:
    """Index → chapter → API by clicking, with the network cut off: headings, MathJax's output
    for every equation of the chapter, the download, and an API page's entries."""
    if not CHROMIUM.exists():
        pytest.fail(f"{CHROMIUM} is missing: apt-get install -y chromium (.ci/run does)")
    from playwright.sync_api import sync_playwright

    outside: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1300, "height": 900})
        page.set_default_timeout(30_000)

        def only_local(route, request) -> None:  # noqa: ANN001 (Playwright's types)
            if request.url.startswith(served):
                route.continue_()
            else:
                outside.append(request.url)
                route.abort()

        page.route("**/*", only_local)
        page.goto(f"{served}/index.html")  # redirects to the book's first page
        page.wait_for_url("**/book/index.html")
        assert page.locator("h1").first.inner_text().startswith("Neural visual servoing")
        nav = page.locator("nav.bd-docs-nav a.reference.internal")
        chapters = sorted(paths.solutions().glob("*.ipynb"))
        assert sum(
            1 for h in nav.evaluate_all("l => l.map(a => a.href)") if "/solutions/" in h
        ) == len(chapters)

        title = _first_heading(paths.solutions() / f"{CHAPTER}.ipynb")
        page.locator("nav.bd-docs-nav a", has_text=title).first.click()
        page.wait_for_url(f"**/solutions/{CHAPTER}.html")
        assert page.locator("h1").first.inner_text().strip().rstrip("#").strip() == title
        assert page.locator("h2").count() > 1
        # MathJax typesets every equation: each math element holds its output and none an error
        page.wait_for_function(
            "() => document.querySelectorAll('.math').length > 0 && [...document"
            ".querySelectorAll('.math')].every(m => m.querySelector('mjx-container'))"
        )
        assert page.locator("mjx-merror, .math merror").count() == 0
        download = page.locator("p.book-provenance a.download")
        response = page.request.get(download.evaluate("a => a.href"))
        assert response.ok
        student = json.loads(response.text())
        assert student["cells"] and "YOUR CODE HERE" in json.dumps(student)

        page.locator("nav.bd-docs-nav a", has_text="API reference").first.click()
        page.wait_for_url("**/book/api/index.html")
        page.locator('article a[title="course_lib.wh"]').first.click()  # the packages' table
        page.wait_for_url(re.compile(r"/course_lib\.wh\.html(#.*)?$"))
        page.locator('article a[title="course_lib.wh.convergence"]').first.click()
        page.wait_for_url(re.compile(r"/course_lib\.wh\.convergence\.html(#.*)?$"))
        assert page.locator("dl.py.function dt.sig").count() > 0
        assert (
            page.locator("h1")
            .first.inner_text()
            .strip()
            .rstrip("#")
            .strip()
            .startswith("course_lib.wh.convergence")
        )
        browser.close()
    assert outside == []
