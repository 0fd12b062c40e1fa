"""Build the lmcore book (static HTML) into build/book/ and check its internal links.

    python scripts/build_book.py            # build, then check every internal link
    python scripts/build_book.py --check    # only check the links of an existing build

The book's pages are docs/book/*.md (the front page, the instructor page, the API reference),
docs/method.md, the notebooks and the exercises' student versions, with the notebooks'
committed outputs (never re-executed). Sphinx runs with warnings as errors. Its sources are
laid out in build/book-src/: copies of the pages of docs/book/ at the top, copies of docs/ and notebooks/,
and a link to every other top-level entry of the repository, so that a page's relative link (``../docs/method.md``,
``../data/scenarios/wall.json``) means what it means on GitHub.

The link check reads every HTML page of the build and fails when a relative link or image
points at a file that is not there, or at an anchor (``#...``) the target page lacks. Links to
other sites are not followed (the build is offline).
"""

from __future__ import annotations

import argparse
from html.parser import HTMLParser
import json
from pathlib import Path
import shutil
import subprocess
import sys
import time
from urllib.parse import unquote, urlsplit

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "docs" / "book"
STAGE = ROOT / "build" / "book-src"
OUT = ROOT / "build" / "book"
#: folders holding the book's documents: copied (MyST resolves a link between documents
#: through symbolic links, to the real path, where the document is not part of the sources)
COPIED = {"docs", "notebooks"}
#: top-level entries of the repository never linked into the sources
WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
SKIP = {".git", ".venv", "build", "results", ".ci", ".pytest_cache", ".hypothesis"}


def stage(root: Path = ROOT, stage_dir: Path = STAGE) -> Path:
    """Lay out the book's sources in ``stage_dir`` (links, no copies) and return it."""
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    stage_dir.mkdir(parents=True)
    for page in sorted(CONF.glob("*.md")):  # copied: a link is read from where the page is
        shutil.copyfile(page, stage_dir / page.name)
    for entry in sorted(root.iterdir()):
        if entry.name in SKIP or entry.name.startswith(".") or (stage_dir / entry.name).exists():
            continue
        if entry.name in COPIED:
            shutil.copytree(entry, stage_dir / entry.name,
                            ignore=shutil.ignore_patterns(".ipynb_checkpoints", "__pycache__"))
        else:
            (stage_dir / entry.name).symlink_to(entry)
    for notebook in sorted((stage_dir / "notebooks").rglob("*.ipynb")):
        _without_widget_views(notebook)
    return stage_dir


#: what a page shows in place of a live widget that has no picture of its own
WIDGET_NOTE = "[a live widget: run the notebook to use it; the still below shows what it shows]"


def _without_widget_views(path: Path) -> None:
    """Rewrite a staged notebook's widget outputs for a static page.

    A saved widget view is only a model id (no widget state is stored): a page can draw
    nothing from it. A matplotlib canvas keeps its PNG (ipympl stores one beside the view);
    any other widget (a slider box, a lab) becomes a one-line note, since the notebook
    follows each with a still.
    """
    nb = json.loads(path.read_text(encoding="utf-8"))
    changed = False
    for cell in nb["cells"]:
        for out in cell.get("outputs", []):
            data = out.get("data", {})
            if WIDGET_VIEW not in data:
                continue
            changed = True
            if "image/png" in data:
                out["data"] = {k: v for k, v in data.items() if k in ("image/png", "text/html")}
            else:
                out["data"] = {"text/plain": WIDGET_NOTE}
    if changed:
        path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")


def build(out: Path = OUT) -> float:
    """Run Sphinx (warnings are errors); return the seconds it took."""
    if out.exists():
        shutil.rmtree(out)
    src = stage()
    start = time.perf_counter()
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
           "-c", str(CONF), "-d", str(ROOT / "build" / "book-doctrees"), str(src), str(out)]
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
    args = parser.parse_args(argv)
    if not args.check:
        seconds = build()
        print(f"built the book in {seconds:.1f} s: {OUT.relative_to(ROOT)}/index.html")
    if not (OUT / "index.html").exists():
        print(f"error: no book at {OUT.relative_to(ROOT)}/ (build it first)", file=sys.stderr)
        return 2
    pages, problems = broken_links()
    documents = sum(1 for p in OUT.rglob("*.html")
                    if p.name not in ("genindex.html", "search.html", "py-modindex.html"))
    print(f"{pages} HTML pages ({documents} of them documents); "
          f"{len(problems)} broken internal links")
    for problem in problems:
        print(f"  {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
