"""Build the lmcore book (static HTML) into build/book/ and check its internal links.

    python scripts/build_book.py               # the student's book, then check every link
    python scripts/build_book.py --instructor  # the instructor's book (build/book-instructor/)
    python scripts/build_book.py --check       # only check the links of an existing build

The student's book (the default) holds no solutions: the instructor page (objectives,
timings, the expected answers and the solutions) and the front page's blocks marked
``<!-- instructor -->`` are only in the instructor's book.

The book's pages are docs/book/*.md (the front page, the instructor page, the API reference),
docs/method.md, the notebooks and the exercises' student versions, with the notebooks'
committed outputs (never re-executed). Sphinx runs with warnings as errors. Its sources are
laid out in build/book-src/: copies of the pages of docs/book/ at the top, copies of docs/ and notebooks/,
and a link to every other top-level entry of the repository, so that a page's relative link (``../docs/method.md``,
``../data/scenarios/wall.json``) means what it means on GitHub.

The staged notebooks are rewritten for a static page (:func:`for_the_page`): ``# NBVAL_*``
marker lines (nbval's, not the reader's) leave the code cells, a widget view becomes its PNG or
disappears (each live widget is followed by a still), and a line under the title links the
notebook's .ipynb (an unchanged copy, in ``_notebooks/``) and says how to open it in the lab.

The link check reads every HTML page of the build and fails when a relative link or image
points at a file that is not there, or at an anchor (``#...``) the target page lacks. Links to
other sites are not followed (the build is offline).
"""

from __future__ import annotations

import argparse
from html.parser import HTMLParser
import json
from pathlib import Path
import re
import shutil
import subprocess
import sys
import time
from urllib.parse import unquote, urlsplit

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "docs" / "book"
STAGE = ROOT / "build" / "book-src"
OUT = ROOT / "build" / "book"
#: where the instructor's book goes (``--instructor``)
INSTRUCTOR_OUT = ROOT / "build" / "book-instructor"
#: folders holding the book's documents: copied (MyST resolves a link between documents
#: through symbolic links, to the real path, where the document is not part of the sources)
COPIED = {"docs", "notebooks"}
#: a saved widget output's MIME type (only a model id: no widget state is stored)
WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
#: top-level entries of the repository never linked into the sources
SKIP = {".git", ".venv", "build", "results", ".ci", ".pytest_cache", ".hypothesis"}
#: where the staged sources keep an unchanged copy of each notebook, for its download link
ORIGINALS = "_notebooks"


#: the pages only the instructor's book holds (the solutions and the expected answers)
INSTRUCTOR_PAGES = ("instructor.md",)
#: a block of a page that only the instructor's book shows
INSTRUCTOR_BLOCK = re.compile(r"<!-- instructor -->.*?<!-- /instructor -->\n?", re.S)


def student_text(text: str) -> str:
    """A page of the book as the student's book shows it: the instructor's blocks and the
    instructor pages' toctree entries taken out."""
    text = INSTRUCTOR_BLOCK.sub("", text)
    pages = {Path(p).stem for p in INSTRUCTOR_PAGES}
    return "".join(line for line in text.splitlines(keepends=True)
                   if line.strip() not in pages)


def stage(root: Path = ROOT, stage_dir: Path = STAGE, instructor: bool = False) -> Path:
    """Lay out the book's sources in ``stage_dir`` (links, no copies) and return it.

    The student's book (the default) has no instructor page and none of the front page's
    instructor blocks: the solutions and the expected answers are in the instructor's book
    only (``instructor=True``, ``bash run.sh book --instructor``).
    """
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    stage_dir.mkdir(parents=True)
    for page in sorted(CONF.glob("*.md")):  # copied: a link is read from where the page is
        if not instructor and page.name in INSTRUCTOR_PAGES:
            continue
        text = page.read_text(encoding="utf-8")
        (stage_dir / page.name).write_text(text if instructor else student_text(text),
                                           encoding="utf-8")
    for entry in sorted(root.iterdir()):
        if entry.name in SKIP or entry.name.startswith(".") or (stage_dir / entry.name).exists():
            continue
        if entry.name in COPIED:
            shutil.copytree(entry, stage_dir / entry.name,
                            ignore=shutil.ignore_patterns(".ipynb_checkpoints", "__pycache__"))
        else:
            (stage_dir / entry.name).symlink_to(entry)
    staged = stage_dir / "notebooks"
    for notebook in sorted(staged.rglob("*.ipynb")):
        rel = notebook.relative_to(stage_dir)
        original = stage_dir / ORIGINALS / rel
        original.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(notebook, original)
        for_the_page(notebook, rel.as_posix())
    return stage_dir


#: an nbval marker comment, alone on its line (``# NBVAL_IGNORE_OUTPUT``, ``# NBVAL_SKIP``...)
NBVAL_LINE = re.compile(r"^[ \t]*#[ \t]*NBVAL_[A-Z_]+[^\n]*(\n|$)", re.MULTILINE)


def _source(cell: dict) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def run_it_line(rel: str) -> str:
    """The line under a notebook page's title: its download link and how to run it.

    ``rel`` is the notebook's path in the repository (``notebooks/01-potential-fields.ipynb``).
    The link is a Sphinx download of the unchanged copy in ``_notebooks/`` (the staged
    notebook itself is rewritten for the page)."""
    name = rel.rsplit("/", 1)[-1]
    return (f"*Run it yourself:* download {{download}}`{name} </{ORIGINALS}/{rel}>`, or "
            f"from the repository run `bash run.sh lab` and open `{rel}`.")


def for_the_page(path: Path, rel: str | None = None) -> None:
    """Rewrite a staged notebook for a static page.

    - ``# NBVAL_*`` lines (markers for nbval) are taken out of the code cells;
    - a saved widget view is only a model id (no widget state is stored): a page can draw
      nothing from it. A matplotlib canvas keeps its PNG (ipympl stores one beside the view);
      any other widget output (a slider box, a lab) is dropped, since the notebook follows
      each with a still;
    - with ``rel`` (the notebook's path in the repository), :func:`run_it_line` goes under
      the title (the first ``# `` heading of the first markdown cell).
    """
    nb = json.loads(path.read_text(encoding="utf-8"))
    for cell in nb["cells"]:
        if cell.get("cell_type") == "code":
            src = _source(cell)
            if "NBVAL_" in src:
                cell["source"] = NBVAL_LINE.sub("", src)
        outputs = []
        for out in cell.get("outputs", []):
            data = out.get("data", {})
            if WIDGET_VIEW in data:
                if "image/png" not in data:
                    continue
                out["data"] = {k: v for k, v in data.items() if k in ("image/png", "text/html")}
            outputs.append(out)
        if "outputs" in cell:
            cell["outputs"] = outputs
    if rel is not None:
        line = run_it_line(rel)
        for cell in nb["cells"]:
            if cell.get("cell_type") != "markdown":
                continue
            lines = _source(cell).split("\n")
            at = next((i for i, t in enumerate(lines) if t.startswith("# ")), None)
            if at is not None:
                lines[at + 1:at + 1] = ["", line, ""]
                cell["source"] = "\n".join(lines)
            else:
                nb["cells"].insert(0, {"cell_type": "markdown", "metadata": {}, "source": line})
            break
    path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")


def build(out: Path = OUT, stage_dir: Path = STAGE, doctrees: Path | None = None,
          instructor: bool = False) -> float:
    """Run Sphinx (warnings are errors) on the sources laid out in ``stage_dir``, into
    ``out``; return the seconds it took. ``instructor``: the instructor's book (see
    :func:`stage`)."""
    if out.exists():
        shutil.rmtree(out)
    src = stage(stage_dir=stage_dir, instructor=instructor)
    if doctrees is None:
        doctrees = ROOT / "build" / "book-doctrees" if stage_dir == STAGE else stage_dir.with_name(
            stage_dir.name + "-doctrees")
    start = time.perf_counter()
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
           "-c", str(CONF), "-d", str(doctrees), str(src), str(out)]
    done = subprocess.run(cmd, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"error: sphinx-build failed (exit {done.returncode})")
    return time.perf_counter() - start


class _Links(HTMLParser):
    """The ids a page defines, the links (href, src) it makes, and the scripts it loads from
    another site (the book must work offline: MathJax comes from a local copy)."""

    def __init__(self):
        super().__init__()
        self.ids, self.links, self.remote_scripts = set(), [], []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if attrs.get("id"):
            self.ids.add(attrs["id"])
        if tag == "a" and attrs.get("name"):
            self.ids.add(attrs["name"])
        if tag == "script" and urlsplit(attrs.get("src") or "").scheme:
            self.remote_scripts.append(attrs["src"])
        for key in ("href", "src"):
            if attrs.get(key) is not None and not (tag == "link" and key == "href"
                                                   and attrs.get("rel") == ["preconnect"]):
                self.links.append(attrs[key])


def _parse(path: Path) -> _Links:
    parser = _Links()
    parser.feed(path.read_text(encoding="utf-8", errors="replace"))
    return parser


def broken_links(out: Path = OUT) -> tuple[int, list[str]]:
    """``(pages, problems)``: the number of HTML pages and every broken internal link (and
    every script loaded from another site)."""
    pages = sorted(out.rglob("*.html"))
    parsed = {p.resolve(): _parse(p) for p in pages}
    problems = []
    for page, info in parsed.items():
        for script in info.remote_scripts:
            problems.append(f"{page.relative_to(out.resolve())}: loads {script} from another "
                            "site (the book must work offline)")
        for link in info.links:
            parts = urlsplit(link)
            if parts.scheme or parts.netloc or link.startswith(("mailto:", "data:", "javascript:")):
                continue  # another site, or inline data: not checked offline
            target = page if not parts.path else (page.parent / unquote(parts.path)).resolve()
            if target.is_dir():
                target = target / "index.html"
            shown = f"{page.relative_to(out.resolve())}: {link}"
            if not target.exists():
                problems.append(f"{shown}: no such file")
            elif parts.fragment and target.suffix == ".html":
                ids = parsed[target].ids if target in parsed else _parse(target).ids
                if unquote(parts.fragment) not in ids:
                    problems.append(f"{shown}: no anchor #{parts.fragment}")
    return len(pages), problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only check an existing build")
    parser.add_argument("--instructor", action="store_true",
                        help="the instructor's book (with the instructor page: the solutions) "
                             "into build/book-instructor/")
    args = parser.parse_args(argv)
    out = INSTRUCTOR_OUT if args.instructor else OUT
    if not args.check:
        stage_dir = STAGE.with_name(STAGE.name + "-instructor") if args.instructor else STAGE
        seconds = build(out=out, stage_dir=stage_dir, instructor=args.instructor)
        which = "the instructor's book" if args.instructor else "the book"
        print(f"built {which} in {seconds:.1f} s: {out.relative_to(ROOT)}/index.html")
    if not (out / "index.html").exists():
        print(f"error: no book at {out.relative_to(ROOT)}/ (build it first)", file=sys.stderr)
        return 2
    pages, problems = broken_links(out)
    documents = sum(1 for p in out.rglob("*.html")
                    if p.name not in ("genindex.html", "search.html", "py-modindex.html"))
    print(f"{pages} HTML pages ({documents} of them documents); "
          f"{len(problems)} broken internal links")
    for problem in problems:
        print(f"  {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
