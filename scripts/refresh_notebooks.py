"""Re-execute the committed notebooks and normalise them (``bash run.sh refresh``).

    .venv/bin/python scripts/refresh_notebooks.py [--check] [NOTEBOOK ...]

Without names: the lab notebooks (``notebooks/*.ipynb``), the Voila apps
(``notebooks/apps/``) and the exercise solutions. Each is
executed on a fresh kernel with nbconvert (600 s per cell, no widget state, no timing), then
normalised (:func:`normalise`) and written back. ``--check`` executes nothing: it only says
which files are not normalised, and exits 1 if any is not.

Normalised means: nothing in the file that JupyterLab rewrites when it opens, runs and
autosaves a notebook, so that looking at the lab never dirties the git tree. That is the
cells' ``metadata.execution`` (nbconvert's timing; JupyterLab drops it), saved widget state,
and the JSON layout JupyterLab writes (nbformat's, one-space indent, a final newline).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import subprocess
import sys

import nbformat

ROOT = Path(__file__).resolve().parent.parent
#: Cell metadata JupyterLab drops or rewrites on save.
VOLATILE_CELL_METADATA = ("execution", "collapsed", "scrolled")


def default_notebooks() -> list[Path]:
    """The lab notebooks, the Voila apps and the exercise solutions (the committed,
    executed ones)."""
    return (sorted((ROOT / "notebooks").glob("*.ipynb"))
            + sorted((ROOT / "notebooks" / "apps").glob("*.ipynb"))
            + sorted((ROOT / "notebooks" / "exercises" / "solutions").glob("*.ipynb")))


def normalise(nb) -> bool:
    """Remove what JupyterLab would rewrite, in place; True when anything changed.

    Parameters
    ----------
    nb : nbformat.NotebookNode
    """
    changed = False
    for cell in nb.cells:
        for key in VOLATILE_CELL_METADATA:
            if key in cell.metadata:
                del cell.metadata[key]
                changed = True
    if "widgets" in nb.metadata:  # saved widget state: the notebooks save none
        del nb.metadata["widgets"]
        changed = True
    return changed


def as_text(nb) -> str:
    """The file's text as JupyterLab writes it (nbformat's JSON and a final newline)."""
    return nbformat.writes(nb) + "\n"


def is_normalised(path: Path) -> bool:
    """Whether the file at ``path`` is exactly its normalised text."""
    text = path.read_text(encoding="utf-8")
    nb = nbformat.reads(text, as_version=4)
    normalise(nb)
    return as_text(nb) == text


def execute(path: Path) -> None:
    """Run the notebook top to bottom on a fresh kernel and save its outputs in place."""
    subprocess.run([str(Path(sys.executable).with_name("jupyter")), "nbconvert", "--to",
                    "notebook", "--execute", "--inplace",
                    "--ExecutePreprocessor.timeout=600",
                    "--ExecutePreprocessor.store_widget_state=False",
                    "--ExecutePreprocessor.record_timing=False", str(path)], check=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("notebooks", nargs="*", type=Path)
    ap.add_argument("--check", action="store_true",
                    help="only report notebooks that are not normalised (exit 1 if any)")
    args = ap.parse_args(argv)
    paths = args.notebooks or default_notebooks()
    missing = [p for p in paths if not p.is_file()]
    if missing:
        print(f"refresh_notebooks: no such notebook: {missing[0]}", file=sys.stderr)
        return 2
    if args.check:
        stale = [p for p in paths if not is_normalised(p)]
        for p in stale:
            print(f"not normalised: {p} (run: bash run.sh refresh {p})")
        return 1 if stale else 0
    for path in paths:
        print(f"== {path}")
        execute(path)
        nb = nbformat.read(path, as_version=4)
        normalise(nb)
        path.write_text(as_text(nb), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
