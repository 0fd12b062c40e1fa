"""The lab in JupyterLab in headless Chromium: one server and one browser for the session.

``bash run.sh test`` runs this folder on its own (``pytest tests/browser``) after installing
Debian's chromium and playwright, and sets ``LMCORE_BROWSER_REQUIRED=1``: then a missing
browser is a failure, not a skip. Elsewhere the folder is skipped with the reason.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tools import browser as lb

ROOT = Path(__file__).resolve().parents[2]
#: Where the browser suite keeps what it measured (latencies, frame rates).
ARTEFACTS = Path(os.environ.get("LMCORE_BROWSER_ARTEFACTS", ROOT / "results" / "browser"))


def pytest_collection_modifyitems(config, items):
    reason = lb.available()
    if reason is None:
        return
    if os.environ.get("LMCORE_BROWSER_REQUIRED") == "1":
        raise pytest.UsageError(f"the browser tests must run here, but {reason}")
    skip = pytest.mark.skip(reason=f"browser tests: {reason}")
    for item in items:
        item.add_marker(skip)


@pytest.fixture(scope="session")
def lab_server():
    """JupyterLab on 127.0.0.1, token auth, serving a copy of notebooks/."""
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    server = lb.LabServer(ROOT / "notebooks", log=ARTEFACTS / "jupyterlab.log").start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def chromium():
    with lb.Browser() as b:
        yield b


@pytest.fixture(scope="session")
def artefact():
    """``artefact(name, data)``: write ``data`` as JSON into the artefacts folder."""
    def write(name: str, data) -> Path:
        ARTEFACTS.mkdir(parents=True, exist_ok=True)
        path = ARTEFACTS / name
        path.write_text(json.dumps(data, indent=1) + "\n")
        return path
    return write
