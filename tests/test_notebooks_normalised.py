"""Committed notebooks carry nothing JupyterLab rewrites: opening the lab leaves git clean.

JupyterLab's autosave drops nbconvert's per-cell timing (``metadata.execution``); a notebook
committed with it showed as modified after a student merely ran it.
``scripts/refresh_notebooks.py`` (``bash run.sh refresh``) normalises on every refresh.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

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
