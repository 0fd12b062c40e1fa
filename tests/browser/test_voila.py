"""The explorer as a page of its own: ``notebooks/apps/explorer.ipynb`` served by Voila.

What ``bash run.sh demo`` gives a class: Voila runs the notebook in a fresh kernel and
shows its widgets without the code. As in JupyterLab (test_lab.py): the figure drawn and
fitting the window, no draw requested at rest, ten drags of the obstacle and the start
each changing the readout and the canvas, gamma from the keyboard, and the kernel idle
within a second of the last key press. The latencies are printed and written to
``results/browser/voila_latency.json``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tools import browser as lb

ROOT = Path(__file__).resolve().parents[2]
ARTEFACTS = Path(os.environ.get("LMCORE_BROWSER_ARTEFACTS", ROOT / "results" / "browser"))

APP = "apps/explorer.ipynb"


@pytest.fixture(scope="module")
def app(chromium):
    """Voila serving the explorer app, and the page open on it."""
    with lb.VoilaServer(ROOT / "notebooks", APP, log=ARTEFACTS / "voila.log") as server:
        page = lb.AppPage(chromium, server)
        yield page
        page.close()


def test_the_page_shows_the_explorer_and_rests(app):
    print(f"\nVoila page drawn {app.load_s:.1f} s after it was opened")
    assert not any(e in app.text() for e in app.ERRORS), app.text()[:400]
    assert "import" not in app.text(), "the page shows the notebook's code"
    report = app.figure_report()
    assert len(report) == 1 and report[0]["ink"] > 1, f"figures: {report}"
    r = report[0]
    assert r["figure_right"] <= lb.VIEWPORT["width"], (
        f"the figure ends at {r['figure_right']:.0f} px, past the "
        f"{lb.VIEWPORT['width']} px window")
    app.settle()  # a redraw loop never settles (TimeoutError)
    assert app.quiet(1.5).get("sent:comm_msg:draw", 0) == 0, "draws requested at rest"


def test_drags_and_gamma_answer_and_the_kernel_rests(app, artefact):
    run = lb.drive_app(app, drags=10, keys=2)
    artefact("voila_latency.json", lb.report(run, "Voila explorer"))
    no_picture = [i for i, d in enumerate(run.drags) if not d.frames]
    assert not no_picture, f"drags {no_picture}: the canvas did not change"
    rises = [b > a for a, b in zip(run.gamma_values, run.gamma_values[1:])]
    assert all(rises), f"gamma did not rise with each key press: {run.gamma_values}"
    t_key = app.page.evaluate("() => __lm.keys.at(-1)")
    rest = app.seconds_to_rest(t_key)
    print(f"kernel idle {rest:.2f} s after the last key press")
    assert rest <= 1.0, f"the kernel went idle {rest:.2f} s after the last interaction"
    assert app.quiet(1.5).get("sent:comm_msg:draw", 0) == 0, "draws requested at rest"
