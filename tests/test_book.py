"""The book's internal link check (scripts/build_book.py) on hand-made pages.

The book itself is built, and its links checked, by ``bash run.sh test`` (a minute of Sphinx);
these tests check that the checker finds what it must.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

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


def test_widget_views_become_their_png_or_a_note(tmp_path):
    import json

    view = {"model_id": "abc", "version_major": 2, "version_minor": 0}
    nb = {"cells": [{"cell_type": "code", "source": "", "metadata": {}, "execution_count": 1,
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
    book._without_widget_views(path)
    outs = json.loads(path.read_text())["cells"][0]["outputs"]
    assert outs[0]["data"] == {"image/png": "iVBOR", "text/html": "<img>"}
    assert outs[1]["data"] == {"text/plain": book.WIDGET_NOTE}
    assert outs[2] == nb["cells"][0]["outputs"][2]
