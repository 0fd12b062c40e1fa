"""Committed notebooks carry nothing JupyterLab rewrites: opening the lab leaves git clean.

JupyterLab's autosave drops nbconvert's per-cell timing (``metadata.execution``); a notebook
committed with it showed as modified after a student merely ran it. A run also gives every
widget view a new model id: those are committed as zeros, and git's clean filter (named in
``.gitattributes``, installed by ``bash run.sh setup``) zeroes them in what git reads.
``scripts/refresh_notebooks.py`` (``bash run.sh refresh``) normalises on every refresh.
The browser suite checks it in the lab itself (``tests/browser/test_lab.py``).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
import shutil
import subprocess
import sys

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "refresh_notebooks.py"
_spec = importlib.util.spec_from_file_location("refresh_notebooks", SCRIPT)
refresh = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(refresh)

COMMITTED = refresh.default_notebooks() + sorted(
    (ROOT / "notebooks" / "exercises" / "student").glob("*.ipynb"))


@pytest.mark.parametrize("path", COMMITTED, ids=lambda p: p.name)
def test_committed_notebook_is_normalised(path):
    assert refresh.is_normalised(path), (
        f"{path.relative_to(ROOT)} carries what JupyterLab rewrites on save; "
        f"run: bash run.sh refresh {path.relative_to(ROOT)}")


def test_timing_metadata_and_widget_state_are_removed(tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.cells.append(nbformat.v4.new_code_cell("1 + 1", metadata={
        "execution": {"iopub.execute_input": "2026-12-13T05:05:56.027439Z"},
        "tags": ["keep-me"]}))
    nb.metadata["widgets"] = {"application/vnd.jupyter.widget-state+json": {}}
    path = tmp_path / "n.ipynb"
    path.write_text(refresh.as_text(nb))
    assert not refresh.is_normalised(path)
    assert refresh.normalise(nb) is True
    assert nb.cells[0].metadata == {"tags": ["keep-me"]} and "widgets" not in nb.metadata
    path.write_text(refresh.as_text(nb))
    assert refresh.is_normalised(path) and refresh.normalise(nb) is False


def test_widget_model_ids_are_zeroed(tmp_path):
    """A run gives every widget view a new random model id: committed, it is as many
    zeros (the file's size unchanged: git looks through the filter only then)."""
    nb = nbformat.v4.new_notebook()
    view = {"model_id": "37398ac3bfec444abd79484bd7a6122d", "version_major": 2,
            "version_minor": 0}
    nb.cells.append(nbformat.v4.new_code_cell("w", outputs=[nbformat.v4.new_output(
        "display_data", data={refresh.WIDGET_VIEW: view, "text/plain": "VBox()"})]))
    assert refresh.normalise(nb) is True
    assert nb.cells[0].outputs[0].data[refresh.WIDGET_VIEW] == {
        "model_id": "0" * 32, "version_major": 2, "version_minor": 0}
    assert nb.cells[0].outputs[0].data["text/plain"] == "VBox()"
    assert refresh.normalise(nb) is False


def _git(repo, *args, **kw):
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True,
                          text=True, **kw).stdout


@pytest.mark.skipif(shutil.which("git") is None, reason="no git")
def test_the_git_filter_keeps_a_rerun_notebook_clean(tmp_path):
    """.gitattributes and the filter run.sh setup installs: a notebook whose widgets got new
    model ids (what a run and a save in the lab change) is, to git status, the committed
    file."""
    repo = tmp_path / "repo"
    (repo / "notebooks").mkdir(parents=True)
    shutil.copy(ROOT / ".gitattributes", repo / ".gitattributes")
    _git(repo, "init", "-q")
    _git(repo, "config", "user.email", "t@example.org")
    _git(repo, "config", "user.name", "t")
    command = refresh.install_git_filter(repo)
    assert "--normalise-stdin" in _git(repo, "config", f"filter.{refresh.GIT_FILTER}.clean")
    assert command in _git(repo, "config", f"filter.{refresh.GIT_FILTER}.clean")

    def notebook(model_id):
        nb = nbformat.v4.new_notebook()
        nb.cells.append(nbformat.v4.new_code_cell("w", execution_count=1, id="c0", outputs=[
            nbformat.v4.new_output("display_data", data={
                refresh.WIDGET_VIEW: {"model_id": model_id, "version_major": 2,
                                      "version_minor": 0}, "text/plain": "VBox()"})]))
        return refresh.as_text(nb)
    path = repo / "notebooks" / "n.ipynb"
    path.write_text(notebook("0" * 32))
    _git(repo, "add", "notebooks/n.ipynb", ".gitattributes")
    _git(repo, "commit", "-q", "-m", "n")
    path.write_text(notebook("aa" * 16))
    assert _git(repo, "status", "--porcelain") == ""
    # a real change still shows, and a file that is not a notebook passes through whole
    path.write_text(notebook("bb" * 16).replace('"w"', '"w2"'))
    assert _git(repo, "status", "--porcelain").strip() == "M notebooks/n.ipynb"
    broken = '{"cells": [ <<<<<<< conflict\n'
    run = subprocess.run([sys.executable, str(SCRIPT), "--normalise-stdin"], input=broken,
                         capture_output=True, text=True, check=True)
    assert run.stdout == broken


def test_consecutive_stream_outputs_are_merged_as_jupyterlab_saves_them():
    """nbconvert keeps a cell's stdout split as the kernel's messages came; JupyterLab
    joins consecutive outputs of one stream: committed joined, as JupyterLab saves them."""
    out = nbformat.v4.new_output
    nb = nbformat.v4.new_notebook()
    nb.cells.append(nbformat.v4.new_code_cell("print()", outputs=[
        out("stream", name="stdout", text="a\n"), out("stream", name="stdout", text="b\n"),
        out("stream", name="stderr", text="c\n"), out("stream", name="stdout", text="d\n")]))
    assert refresh.normalise(nb) is True
    assert [(o.name, o.text) for o in nb.cells[0].outputs] == [
        ("stdout", "a\nb\n"), ("stderr", "c\n"), ("stdout", "d\n")]
    assert refresh.normalise(nb) is False
