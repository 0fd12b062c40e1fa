"""Re-execute the committed notebooks and normalise them (``bash run.sh refresh``).

    .venv/bin/python scripts/refresh_notebooks.py [--check | --normalise] [NOTEBOOK ...]
    .venv/bin/python scripts/refresh_notebooks.py --normalise-stdin < IN > OUT
    .venv/bin/python scripts/refresh_notebooks.py --install-git-filter

Without names: the lab notebooks (``notebooks/*.ipynb``), the Voila apps
(``notebooks/apps/``) and the exercise solutions. Each is
executed on a fresh kernel with nbconvert (600 s per cell, no widget state, no timing), then
normalised (:func:`normalise`) and written back. ``--check`` executes nothing: it only says
which files are not normalised, and exits 1 if any is not. ``--normalise`` executes nothing
either: it normalises the files in place.

Normalised means: nothing in the file that JupyterLab rewrites when it opens, runs and
autosaves a notebook, so that looking at the lab never dirties the git tree. That is the
cells' ``metadata.execution`` (nbconvert's timing; JupyterLab drops it), saved widget state,
consecutive stream outputs of one stream (JupyterLab shows and saves them as one; nbconvert
keeps them as the kernel's messages came, split where a message ended),
the widget views' model ids (a new random one for every widget at every run; committed as
zeros, as many as the id has, which JupyterLab shows as it showed a stale id: "model not
found" until the cell runs) and the JSON layout JupyterLab writes (nbformat's, one-space
indent, a final newline).

The model ids are what a run in the lab changes, so committed files alone cannot keep git
clean: git normalises the notebooks itself, through a clean filter (``.gitattributes``:
``filter=lmcore-notebook``) that runs ``--normalise-stdin`` on what git reads from a
notebook in the work tree. ``bash run.sh setup`` installs it (``--install-git-filter``, in
the repository's ``.git/config``). Then a notebook run and saved in the lab is, to ``git
status`` and ``git diff``, the committed file; the file on disk keeps its fresh outputs.
(git compares a file through its filter only when its size is unchanged, hence ids replaced
by as many zeros, not removed.)
"""

from __future__ import annotations

import argparse
from pathlib import Path
import shlex
import shutil
import subprocess
import sys

import nbformat

ROOT = Path(__file__).resolve().parent.parent
#: Cell metadata JupyterLab drops or rewrites on save.
VOLATILE_CELL_METADATA = ("execution", "collapsed", "scrolled")
#: A saved widget view's MIME type: ``{"model_id": ..., "version_major": 2, ...}``.
WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
#: The git filter driver named in ``.gitattributes``.
GIT_FILTER = "lmcore-notebook"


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
        outputs = cell.get("outputs", [])
        merged = []
        for output in outputs:
            last = merged[-1] if merged else None
            if (output.get("output_type") == "stream" and last is not None
                    and last.get("output_type") == "stream"
                    and last.get("name") == output.get("name")):
                last["text"] = last.get("text", "") + output.get("text", "")
                changed = True
                continue
            merged.append(output)
        if len(merged) != len(outputs):
            cell.outputs = merged
        for output in merged:
            view = output.get("data", {}).get(WIDGET_VIEW)
            model_id = view.get("model_id") if isinstance(view, dict) else None
            if isinstance(model_id, str) and model_id.strip("0"):
                # random at every run: zeros, as many as it had (git takes a file whose
                # size changed for modified without asking the filter)
                view["model_id"] = "0" * len(model_id)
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


def normalise_text(text: str) -> str:
    """``text`` (a notebook file's) normalised; returned unchanged when it is not a
    notebook nbformat reads (a clean filter must never lose what git is given)."""
    try:
        nb = nbformat.reads(text, as_version=4)
    except Exception:  # noqa: BLE001 - not a notebook (a conflict, a half-written file)
        return text
    normalise(nb)
    return as_text(nb)


def install_git_filter(repo: Path = ROOT) -> str:
    """Define the ``lmcore-notebook`` clean filter in ``repo``'s git configuration (this
    interpreter running this script with ``--normalise-stdin``); return its command.

    ``.gitattributes`` names the filter for ``notebooks/``; without this definition git
    ignores it. Not required (``filter.lmcore-notebook.required`` unset): should the command
    fail (the checkout moved, the venv gone), git reads the file as it is.
    """
    command = (f"{shlex.quote(sys.executable)} {shlex.quote(str(Path(__file__).resolve()))}"
               " --normalise-stdin")
    subprocess.run(["git", "-C", str(repo), "config", f"filter.{GIT_FILTER}.clean", command],
                   check=True)
    return command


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
    ap.add_argument("--normalise", action="store_true",
                    help="normalise the notebooks in place, executing nothing")
    ap.add_argument("--normalise-stdin", action="store_true",
                    help="normalise the notebook on stdin to stdout (git's clean filter)")
    ap.add_argument("--install-git-filter", action="store_true",
                    help="define the clean filter .gitattributes names (bash run.sh setup)")
    args = ap.parse_args(argv)
    if args.normalise_stdin:
        data = sys.stdin.buffer.read()
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            sys.stdout.buffer.write(data)
            return 0
        sys.stdout.buffer.write(normalise_text(text).encode("utf-8"))
        return 0
    if args.install_git_filter:
        if shutil.which("git") is None or subprocess.run(
                ["git", "-C", str(ROOT), "rev-parse", "--git-dir"],
                capture_output=True).returncode != 0:
            print("refresh_notebooks: not a git checkout, no filter installed")
            return 0
        try:
            print(f"git filter {GIT_FILTER}: {install_git_filter()}")
        except subprocess.CalledProcessError as exc:  # a read-only .git: said, not fatal
            print(f"refresh_notebooks: git filter not installed ({exc})", file=sys.stderr)
        return 0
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
    if args.normalise:
        for path in paths:
            text = path.read_text(encoding="utf-8")
            if normalise_text(text) != text:
                path.write_text(normalise_text(text), encoding="utf-8")
                print(f"normalised: {path}")
        return 0
    for path in paths:
        print(f"== {path}")
        execute(path)
        nb = nbformat.read(path, as_version=4)
        normalise(nb)
        path.write_text(as_text(nb), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
