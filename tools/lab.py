"""The student lab's root, staged: one piece of code for ``bash run.sh lab`` and the browser suite.

The root holds copies of ``notebooks/*.ipynb``, ``notebooks/apps/*.ipynb``,
``notebooks/exercises/student/*.ipynb``, ``docs/*.md`` and ``data/``, so that the notebooks'
links (``../docs/method.md``) and the files they name (``data/scenarios/wall.json``) resolve;
never the solutions, the exercises' README or ``nbgrader_config.py``. Copies, not links (the
server's ``/files/`` refuses links out of its root).

With a ``staged`` folder (``bash run.sh lab``: ``build/lab-staged/``), a notebook a student
changed stays as the student left it; one the student did not change (the same as its last
staged copy) follows the repository. ``docs/`` and ``data/`` are renewed at every staging.

Command line (``run.sh``'s ``stage_lab``)::

    python -m tools.lab ROOT [--staged FOLDER] [--repo REPO]
"""

from __future__ import annotations

import argparse
import filecmp
from pathlib import Path
import shutil

__all__ = ["NOTEBOOK_GLOBS", "stage_lab", "main"]

#: The notebooks a student gets, relative to the repository.
NOTEBOOK_GLOBS = ("notebooks/*.ipynb", "notebooks/apps/*.ipynb",
                  "notebooks/exercises/student/*.ipynb")

REPO = Path(__file__).resolve().parents[1]


def stage_lab(root, repo=None, staged=None) -> Path:
    """Stage the student lab into ``root`` (created if needed).

    Parameters
    ----------
    root : path-like
        The lab server's root folder.
    repo : path-like, optional
        The repository to stage from (default: the one holding this file).
    staged : path-like, optional
        The last staged copies of the notebooks. Given, a notebook in ``root`` that differs
        from its staged copy (a student changed it) is kept; without it every notebook is
        copied afresh.

    Returns
    -------
    pathlib.Path
        ``root``.
    """
    root = Path(root)
    repo = Path(repo) if repo is not None else REPO
    staged = Path(staged) if staged is not None else None
    for pattern in NOTEBOOK_GLOBS:
        for source in sorted(repo.glob(pattern)):
            rel = source.relative_to(repo)
            target = root / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            if staged is None:
                shutil.copyfile(source, target)
                continue
            last = staged / rel
            if not target.exists() or (last.is_file()
                                       and filecmp.cmp(target, last, shallow=False)):
                last.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(source, target)
                shutil.copyfile(source, last)
    for name in ("docs", "data"):
        shutil.rmtree(root / name, ignore_errors=True)
    (root / "docs").mkdir(parents=True)
    for doc in sorted((repo / "docs").glob("*.md")):
        shutil.copyfile(doc, root / "docs" / doc.name)
    shutil.copytree(repo / "data", root / "data")
    return root


def main(argv=None) -> int:
    """``python -m tools.lab ROOT [--staged FOLDER] [--repo REPO]``: :func:`stage_lab`.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status (0).
    """
    parser = argparse.ArgumentParser(prog="python -m tools.lab",
                                     description="Stage the student lab's root folder.")
    parser.add_argument("root", help="the lab server's root folder")
    parser.add_argument("--staged", help="the last staged copies (keeps a student's changes)")
    parser.add_argument("--repo", help="the repository to stage from")
    args = parser.parse_args(argv)
    stage_lab(args.root, repo=args.repo, staged=args.staged)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
