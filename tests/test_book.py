"""The book (scripts/build_book.py): its link check on hand-made pages, the staged notebooks'
rewriting, and the built book read in a real browser.

The book is built, and its links checked, by ``bash run.sh test`` (a minute of Sphinx); the
first tests check that the checker and the staging do what they must. The last ones build the
book into a temporary folder and open every page in headless Chromium at 1280 x 800 (as
``tests/browser`` does: Debian's Chromium through Playwright): nothing inside the text column
is wider than the column, no <title> or sidebar link shows raw TeX, no page shows an nbval
marker or a widget placeholder, and every notebook page links its .ipynb. Without Chromium or
Playwright they are skipped, unless ``LMCORE_BROWSER_REQUIRED=1`` (then they fail).
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("build_book", ROOT / "scripts" / "build_book.py")
book = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(book)


def _page(path: Path, body: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"<html><body>{body}</body></html>", encoding="utf-8")


def test_broken_files_and_anchors_are_found(tmp_path):
    _page(tmp_path / "index.html", '<a href="docs/method.html#5-the-filter">ok</a>'
          '<a href="docs/method.html#no-such">bad anchor</a><a href="missing.html">bad file</a>'
          '<img src="_images/a.png"><a href="https://example.org/x">web</a><a href="#top">top</a>'
          '<h1 id="top">x</h1>')
    _page(tmp_path / "docs" / "method.html", '<section id="5-the-filter"></section>'
          '<a href="../index.html#top">back</a><a href="../_images/b.png">b</a>')
    (tmp_path / "_images").mkdir()
    (tmp_path / "_images" / "a.png").write_bytes(b"")
    pages, problems = book.broken_links(tmp_path)
    assert pages == 2
    assert sorted(problems) == sorted([
        "index.html: docs/method.html#no-such: no anchor #no-such",
        "index.html: missing.html: no such file",
        "docs/method.html: ../_images/b.png: no such file",
    ])


def test_staged_notebooks_lose_markers_and_widget_views_and_gain_a_download_line(tmp_path):
    view = {"model_id": "abc", "version_major": 2, "version_minor": 0}
    nb = {"cells": [{"cell_type": "markdown", "metadata": {},
                     "source": ["# 01 · A title\n", "\n", "Text."]},
                    {"cell_type": "code", "metadata": {}, "execution_count": 1,
                     "source": ["# NBVAL_IGNORE_OUTPUT\n", "x = 1  # keep\n",
                                "  #NBVAL_CHECK_OUTPUT\n", "print(x)"],
                     "outputs": [
                         {"output_type": "display_data", "metadata": {},
                          "data": {book.WIDGET_VIEW: view, "text/plain": "Canvas(...)",
                                   "image/png": "iVBOR", "text/html": "<img>"}},
                         {"output_type": "display_data", "metadata": {},
                          "data": {book.WIDGET_VIEW: view, "text/plain": "VBox(children=...)"}},
                         {"output_type": "stream", "name": "stdout", "text": "1\n"}]}],
          "metadata": {}, "nbformat": 4, "nbformat_minor": 5}
    path = tmp_path / "n.ipynb"
    path.write_text(json.dumps(nb))
    book.for_the_page(path, "notebooks/01-a.ipynb")
    cells = json.loads(path.read_text())["cells"]
    assert cells[0]["source"] == ("# 01 · A title\n\n" + book.run_it_line("notebooks/01-a.ipynb")
                                  + "\n\n\nText.")
    assert "{download}`01-a.ipynb </_notebooks/notebooks/01-a.ipynb>`" in cells[0]["source"]
    assert "bash run.sh lab" in cells[0]["source"] and "notebooks/01-a.ipynb" in cells[0]["source"]
    assert cells[1]["source"] == "x = 1  # keep\nprint(x)"
    outs = cells[1]["outputs"]
    assert len(outs) == 2
    assert outs[0]["data"] == {"image/png": "iVBOR", "text/html": "<img>"}
    assert outs[1] == nb["cells"][1]["outputs"][2]


# --- the built book in Chromium -----------------------------------------------------------

#: (the window of a laptop: the issue's 1280 px)
VIEWPORT = {"width": 1280, "height": 800}

#: Per page: the elements inside the text column (div.body) wider than it or cut off in it,
#: the <title>, the sidebar's link texts, the links to .ipynb files. Only the outermost
#: offending element is reported. MathJax's assistive MathML (mjx-assistive-mml: a copy for
#: screen readers, clipped to 1 px by design) is not shown to anyone and is left out.
_MEASURE = r"""
() => {
  const col = document.querySelector('div.body[role=main]');
  const cs = getComputedStyle(col), box = col.getBoundingClientRect();
  const left = box.left + parseFloat(cs.paddingLeft), right = box.right - parseFloat(cs.paddingRight);
  const bad = [];
  for (const el of col.querySelectorAll('*')) {
    if (el.closest('mjx-assistive-mml') || bad.some(b => b.contains(el))) continue;
    const r = el.getBoundingClientRect();
    if (r.width === 0 && r.height === 0) continue;
    const cut = el.clientWidth > 0 && el.scrollWidth > el.clientWidth + 1;
    if (r.right > right + 1 || r.left < left - 1 || cut) bad.push(el);
  }
  const show = el => {
    const r = el.getBoundingClientRect();
    return `<${el.tagName.toLowerCase()} class="${el.getAttribute('class') || ''}"> `
      + `${Math.round(r.left)}-${Math.round(r.right)} px (column ${Math.round(left)}-${Math.round(right)}), `
      + `scrollWidth ${el.scrollWidth} > ${el.clientWidth}: ${JSON.stringify((el.textContent || '').slice(0, 60))}`;
  };
  return {overflow: bad.map(show), title: document.title,
          sidebar: [...document.querySelectorAll('.sphinxsidebar a')].map(a => a.textContent),
          sidebar_text: (document.querySelector('.sphinxsidebar') || {}).innerText || '',
          body_text: document.body.innerText,
          // the page without its paragraphs of prose that name an nbval marker
          html_without_nbval_prose: (() => {
            const copy = document.documentElement.cloneNode(true);
            copy.querySelectorAll('div.body p').forEach(p => {
              if (p.textContent.includes('NBVAL_')) p.remove(); });
            return copy.outerHTML; })(),
          ipynb: [...document.querySelectorAll('a[href$=".ipynb"]')].map(a => a.getAttribute('href'))};
}
"""


@pytest.fixture(scope="module")
def browser_book(tmp_path_factory):
    """``(out, {page: measured})``: the book built into a temporary folder and every HTML
    page of it read in Chromium at :data:`VIEWPORT`, after MathJax has typeset it."""
    from tools import browser as lb

    reason = lb.available()
    if reason is not None:
        if os.environ.get("LMCORE_BROWSER_REQUIRED") == "1":
            pytest.fail(f"the browser tests must run here, but {reason}")
        pytest.skip(f"browser tests: {reason}")
    from playwright.sync_api import sync_playwright

    tmp = tmp_path_factory.mktemp("book")
    out = tmp / "book"
    book.build(out=out, stage_dir=tmp / "src", doctrees=tmp / "doctrees")
    measured = {}
    with sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=lb.CHROMIUM, headless=True,
                                      args=lb.CHROMIUM_FLAGS)
        try:
            page = chromium.new_page(viewport=VIEWPORT)
            for path in sorted(out.rglob("*.html")):
                page.goto(path.as_uri(), wait_until="load")
                page.evaluate("() => window.MathJax && MathJax.startup && MathJax.startup.promise")
                data = page.evaluate(_MEASURE)
                data["html"] = page.content()
                measured[path.relative_to(out).as_posix()] = data
        finally:
            chromium.close()
    return out, measured


def test_every_page_was_read(browser_book):
    out, measured = browser_book
    assert len(measured) >= 29  # the student book: every page but the instructor page
    assert {"index.html", "docs/architecture.html", "notebooks/05-methods-and-table1.html",
            "notebooks/07-how-often-does-it-work.html", "notebooks/08-a-predictor-of-ours.html",
            "notebooks/exercises/student/ex04-choose-gamma.html",
            "notebooks/exercises/student/ex05-improve-the-hazard.html"} <= set(measured)


def test_nothing_is_wider_than_the_column(browser_book):
    """Issue 20, item 4: at 1280 px no code block, output, figure or table runs past the
    text column or is cut off inside it (code and outputs wrap: lmcore.css)."""
    _, measured = browser_book
    over = {page: m["overflow"] for page, m in measured.items() if m["overflow"]}
    assert over == {}


def test_table1_shows_every_column_unwrapped(browser_book):
    """Table 1 of notebook 05 (five columns, the last "hallway: ours") fits the column
    whole: each of its lines is one line on the page, not wrapped."""
    out, _ = browser_book
    # (read again: only here is the table's <pre> looked at)
    from tools import browser as lb
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=lb.CHROMIUM, headless=True,
                                      args=lb.CHROMIUM_FLAGS)
        try:
            page = chromium.new_page(viewport=VIEWPORT)
            page.goto((out / "notebooks" / "05-methods-and-table1.html").as_uri())
            lines, shown = page.evaluate("""() => {
              const pre = [...document.querySelectorAll('div.body pre')]
                .find(p => p.textContent.includes('hallway: ours'));
              const lh = parseFloat(getComputedStyle(pre).lineHeight);
              const cs = getComputedStyle(pre);
              const inner = pre.clientHeight - parseFloat(cs.paddingTop) - parseFloat(cs.paddingBottom);
              return [pre.textContent.trimEnd().split('\\n').length, Math.round(inner / lh)];
            }""")
        finally:
            chromium.close()
    assert shown == lines


def test_no_raw_tex_in_titles_or_sidebar(browser_book):
    """Issue 20, item 6: the tab's title is plain text (``Exercise 4: choosing γ``), and the
    sidebar's titles are typeset by MathJax on every page, not only those with equations."""
    _, measured = browser_book
    raw = {page: [t for t in [m["title"], *m["sidebar"], m["sidebar_text"]]
                  if "\\(" in t or "\\gamma" in t]
           for page, m in measured.items()}
    assert {page: r for page, r in raw.items() if r} == {}
    ex = measured["notebooks/exercises/student/ex01-at-and-lt-by-hand.html"]["title"]
    assert ex.startswith("Exercise 1: a_t and L_t by hand")
    ex = measured["notebooks/exercises/student/ex04-choose-gamma.html"]["title"]
    assert ex.startswith("Exercise 4: choosing γ")


#: Pages whose prose (a paragraph, not code) may name an nbval marker: notebook 00's "How
#: these notebooks are checked" explains ``# NBVAL_IGNORE_OUTPUT`` to the reader of the
#: notebook. (Its wording is the notebook's, not the book's; the markers themselves are gone
#: from every code cell of the book.)
NBVAL_IN_PROSE = {"notebooks/00-start-here.html"}


def test_no_nbval_markers_or_widget_placeholders(browser_book):
    """Issue 20, item 6: no page shows an nbval marker (``# NBVAL_IGNORE_OUTPUT``: stripped
    from the staged code cells) or a "[a live widget ...]" placeholder (dropped: a still
    follows each widget)."""
    _, measured = browser_book
    shown = {}
    for page, m in measured.items():
        html = m["html_without_nbval_prose"] if page in NBVAL_IN_PROSE else m["html"]
        text = m["body_text"]
        found = [w for w in ("NBVAL_", "[a live widget") if w in html
                 or (w != "NBVAL_" or page not in NBVAL_IN_PROSE) and w in text]
        if found:
            shown[page] = found
    assert shown == {}


def test_every_notebook_page_links_its_notebook(browser_book):
    """Each notebook page links its own .ipynb (the committed notebook, unchanged) and says
    how to open it in the lab."""
    out, measured = browser_book
    pages = [p for p in measured if p.startswith("notebooks/")]
    assert len(pages) == len(list(ROOT.glob("notebooks/*.ipynb"))) + len(
        list(ROOT.glob("notebooks/exercises/student/*.ipynb")))
    for page in pages:
        m = measured[page]
        rel = page[:-len(".html")] + ".ipynb"
        name = rel.rsplit("/", 1)[-1]
        links = [h for h in m["ipynb"] if unquote(urlsplit(h).path).endswith("/" + name)]
        assert links, f"{page}: no link to {name}"
        target = ((out / page).parent / unquote(urlsplit(links[0]).path)).resolve()
        assert target.is_file(), f"{page}: {links[0]} does not resolve"
        assert target.read_bytes() == (ROOT / rel).read_bytes(), f"{page}: {links[0]} differs"
        assert "bash run.sh lab" in m["body_text"] and rel in m["body_text"], page


def test_the_students_book_holds_no_solutions(tmp_path):
    # issue 20, item 1: the instructor page (expected answers, solutions) is in the
    # instructor's book only, and the student's front page does not link it
    student = book.stage(stage_dir=tmp_path / "student")
    assert not (student / "instructor.md").exists()
    index = (student / "index.md").read_text(encoding="utf-8")
    assert "instructor.md" not in index and "<!-- instructor" not in index
    assert "\ninstructor\n" not in index  # nor its toctree entry
    teacher = book.stage(stage_dir=tmp_path / "instructor", instructor=True)
    assert (teacher / "instructor.md").exists()
    assert "[instructor page](instructor.md)" in (teacher / "index.md").read_text()
    assert "\ninstructor\n" in (teacher / "index.md").read_text()


def test_the_built_students_book_has_no_solutions(browser_book):
    out, measured = browser_book
    assert not (out / "instructor.html").exists()
    assert not [p for p in out.rglob("*") if "solutions" in p.relative_to(out).parts]
    # the expected answers the instructor page gives (ex01's a_t = 5/9, ex04's gamma = 0.2)
    # appear on no page as a solution
    for page, data in measured.items():
        assert "instructor.html" not in data["html"], page
