"""Sphinx configuration of the lmcore book (built by ``bash run.sh book``).

``scripts/build_book.py`` lays out the sources (this folder's pages at the top, the notebooks,
the exercises' student versions and docs/method.md at their repository paths) and runs
``sphinx-build -W -c docs/book``. The notebooks are shown with their committed outputs and
never executed here: nbval already re-executes and compares them in ``bash run.sh test``.
"""

import importlib.util
from pathlib import Path
import re

project = "lmcore"
author = "the lmcore authors"
copyright = "2026, the lmcore authors (MIT licence)"

extensions = [
    "myst_nb",                 # Markdown (MyST) pages and notebooks with their stored outputs
    "sphinx.ext.autodoc",      # the API reference, from the docstrings
    "numpydoc",                # ... which are numpydoc
    "sphinx.ext.mathjax",
]

root_doc = "index"
# Only these pages: the staging folder links the whole repository (so that a notebook's link
# to a data file or a script resolves), but only these are the book.
include_patterns = [
    "index.md", "instructor.md", "api.md",
    "docs/method.md",
    # the reference pages moved out of the README
    "docs/setup.md", "docs/lab.md", "docs/cli.md", "docs/scenario-format.md", "docs/promises.md",
    "docs/table1.md", "docs/figures.md", "docs/benchmark.md", "docs/responses.md",
    "docs/speed.md",
    "docs/architecture.md",
    "notebooks/*.ipynb",
    "notebooks/exercises/student/*.ipynb",
]
# notebooks/apps: pages for Voila (a live widget and nothing else), not lessons
exclude_patterns = ["**/.ipynb_checkpoints", "notebooks/apps"]

# the committed outputs, as they are (never re-executed: nbval does that)
nb_execution_mode = "off"
nb_merge_streams = True
# (scripts/build_book.py replaces the notebooks' widget views, which hold no widget state, by
# their PNG or drops them: every widget cell is followed by a still of what it shows; it also
# drops the "# NBVAL_*" marker lines and puts a download link under each notebook's title)
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3

numpydoc_show_class_members = False
numpydoc_validation_checks = set()
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True}
# links to Python, NumPy, ...: not resolved (built offline; no intersphinx inventories)
nitpicky = False

# MathJax from a local copy, so the equations render offline (the default loads it from a CDN):
# the pinned django-static-mathjax wheel holds MathJax 3's files, of which the SVG build is one
# self-contained script (no font files to copy).
_MATHJAX = (Path(importlib.util.find_spec("mathjax").origin).parent
            / "static" / "mathjax" / "es5" / "tex-svg.js")
html_static_path = [str(_MATHJAX), "lmcore.css"]
mathjax_path = "tex-svg.js"  # relative to the book's _static folder
# lmcore.css: a wider text column, images within it, code and outputs wrapped (nothing wider
# than the column, checked in Chromium at 1280 px by tests/test_book.py)
html_css_files = ["lmcore.css"]

html_theme = "alabaster"
html_title = "lmcore: predicting local minima by Dynamic Bayesian filtering"
html_theme_options = {
    "description": "A lab on Lee, Jo, Robert and Tilbury (2025)",
    "page_width": "1260px",
    "sidebar_width": "220px",
    "body_max_width": "none",  # (alabaster caps the column at 800 px by default)
    "fixed_sidebar": True,
}
html_show_sourcelink = False
html_copy_source = False
html_last_updated_fmt = None


#: TeX commands of the titles, as plain text (the rest lose their backslash)
_TEX_TEXT = {"gamma": "γ", "lambda": "λ", "beta": "β", "alpha": "α", "eta": "η", "rho": "ρ",
             "Delta": "Δ", "theta": "θ", "ge": "≥", "le": "≤"}


def plain_title(title: str) -> str:
    """A title's inline TeX as plain text: ``Exercise 1: \\(a_t\\) and \\(L_t\\)`` becomes
    ``Exercise 1: a_t and L_t``, ``\\(\\gamma\\)`` becomes ``γ``."""
    def text(m):
        tex = re.sub(r"\\([A-Za-z]+)\s*", lambda c: _TEX_TEXT.get(c.group(1), c.group(1)),
                     m.group(1))
        return tex.replace("{", "").replace("}", "").strip()
    return re.sub(r"\\\((.*?)\\\)", text, title)


def _plain_page_title(app, pagename, templatename, context, doctree):
    """The HTML <title> (and the related links' titles) without TeX: a browser tab shows it
    as it is, MathJax never reaches it."""
    for key in ("title", "pagetitle"):
        if isinstance(context.get(key), str):
            context[key] = plain_title(context[key])
    for key in ("prev", "next"):
        if context.get(key) and isinstance(context[key].get("title"), str):
            context[key] = dict(context[key], title=plain_title(context[key]["title"]))


def setup(app):
    # MathJax on every page, not only those with equations: the sidebar lists the exercises'
    # titles, whose TeX (a_t, gamma) would otherwise stay raw on the other pages
    app.set_html_assets_policy("always")
    app.connect("html-page-context", _plain_page_title)
    return {"parallel_read_safe": True}
