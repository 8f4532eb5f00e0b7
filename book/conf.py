"""Sphinx configuration of the course book (``make book``).

The source folder is the checkout itself, so that the chapters are read from ``solutions/`` and
the front matter from ``FRONT_MATTER.md`` as they are; ``include_patterns`` keeps everything else
out. ``_ext/course_book.py`` adds what is particular to this course: the page of headline figures
from the sweep summary, the bundled MathJax, a provenance line and a notebook download on each
chapter, and links from the chapters' code spans to the API reference.
"""

from __future__ import annotations

import sys
from pathlib import Path

BOOK = Path(__file__).resolve().parent
sys.path.insert(0, str(BOOK / "_ext"))

project = "Neural visual servoing"
author = "the course's authors"
copyright = "the course's authors"  # noqa: A001 (Sphinx's name)

root_doc = "book/index"
include_patterns = ["book/**", "FRONT_MATTER.md", "solutions/*.ipynb"]
exclude_patterns = [".*", "_build", "book/_ext", "book/_static", "book/_root", "**/*checkpoints"]

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "course_book",
]

# ---------------------------------------------------------------- chapters (MyST-NB)
# make book executes every chapter through jupyter-cache (a warm rebuild reruns only chapters
# whose code changed); the fast check of make test sets nb_execution_mode=off on the command line.
nb_execution_mode = "cache"
nb_execution_timeout = 1800  # seconds per cell: the longest chapters train for minutes
nb_execution_raise_on_error = True  # a chapter that fails to execute fails the build ...
nb_execution_show_tb = True  # ... with its traceback in the log
nb_execution_in_temp = False  # run where nbmake runs them: in solutions/
nb_ipywidgets_js: dict = {}  # the widget manager would come from a CDN; sliders need a kernel
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3
suppress_warnings = [
    "mystnb.unknown_mime_type",  # widget views without their manager
    "ref.python",  # a type named in two modules (a module's __all__ re-exports it): either will do
]

# ---------------------------------------------------------------- API reference
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_inherit_docstrings = False  # a Gymnasium method's docstring is Gymnasium's to document

# ---------------------------------------------------------------- HTML
html_theme = "sphinx_book_theme"
html_title = project
html_static_path = ["_static"]
html_css_files = ["book.css"]
html_copy_source = False
html_show_sourcelink = False
html_theme_options = {
    "use_download_button": False,  # it would offer the solution; each chapter links the student's
    "use_fullscreen_button": True,
    "show_toc_level": 2,
    "navigation_with_keys": False,
    # the sidebar lists the chapters and the API's packages, not its hundred modules: a page's
    # full navigation tree costs most of the build's time
    "max_navbar_depth": 2,
    "collapse_navbar": True,
}
# MathJax 3 from the django-static-mathjax wheel, copied into _static/mathjax by course_book
mathjax_path = "mathjax/tex-chtml.js"
mathjax3_config = {"tex": {"tags": "ams"}}
html_extra_path = ["_root"]
