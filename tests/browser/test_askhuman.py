"""The ask-a-human lab (notebook 09) in JupyterLab in headless Chromium: a real click.

Run All, then a left click on the lab's canvas at a waypoint of free ground (where the kernel
says the waypoint is, as fractions of the canvas): the status line changes from the prompt to
the outcome (the goal reached), the canvas is redrawn, and the kernel holds the waypoint. The
click's latency as the page saw it (the mouse's press to the status line's change, and to
the canvas' last change) is printed and written to ``results/browser/askhuman_latency.json`` with
the kernel's own figure (``lab.last_latency_ms``); the bound is generous (1.5 s), what this
shared 2-core machine gave is in the artefact. Then a click inside the U's wall (refused, in
the status line) and the reset button (the prompt again), and the kernel rests.

The notebook's generic checks (Run All idle, no errors, figures fit, saving leaves git clean)
are those of ``test_lab.py``, which runs every notebook.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tools import browser as lb

NOTEBOOK = "09-when-the-alarm-rings.ipynb"
#: A waypoint that leads round the U to the goal, and a point in the U's back wall (metres).
WAYPOINT = (10.0, 18.0)
IN_WALL = (20.0, 25.2)
#: The longest the page may take to answer a click (ms): generous, a shared machine.
BOUND_MS = 1500.0

#: Kernel side: a point of the lab's map as fractions of its canvas (0 at the left and top),
#: and what the lab holds; printed as JSON.
_STATE = """
import json as _json
def _lm_ask_state(points):
    _w, _h = lab.fig.bbox.width, lab.fig.bbox.height
    _f = [[float(x) / _w, 1 - float(y) / _h] for x, y in lab.ax.transData.transform(points)]
    print(_json.dumps({"points": _f, "message": lab.message, "asking": lab.asking,
                       "waypoints": [list(map(float, w)) for w in lab.waypoints],
                       "outcome": lab.episode.outcome, "latency_ms": lab.last_latency_ms,
                       "simulate_ms": lab.last_simulate_ms, "last_error": repr(lab.last_error)}))
"""


@pytest.fixture(scope="module")
def page(lab_server, chromium):
    opened = lb.NotebookPage(chromium, lab_server, f"notebooks/{NOTEBOOK}")
    opened.run_all()
    yield opened
    opened.close()


def _state(page, points=()) -> dict:
    return json.loads(page.execute(f"_lm_ask_state({[list(p) for p in points]!r})"))


def lb_artefact_dir() -> Path:
    """Where the browser suite keeps what it saw (conftest.py's ARTEFACTS)."""
    root = Path(__file__).resolve().parents[2]
    folder = Path(os.environ.get("LMCORE_BROWSER_ARTEFACTS", root / "results" / "browser"))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _click(page, box, frac) -> None:
    mouse = page.page.mouse
    mouse.move(box["x"] + frac[0] * box["width"], box["y"] + frac[1] * box["height"])
    mouse.down()
    mouse.up()


def test_a_click_on_the_map_gives_a_waypoint_and_the_outcome(page, artefact):
    page.settle()
    assert not page.error_outputs(), page.error_outputs()
    page.execute(_STATE)
    before = _state(page, [WAYPOINT, IN_WALL])
    assert before["asking"] and before["waypoints"] == [], before
    # the lab's figure and its status line (the one output area holding both)
    index = page.page.evaluate(
        "() => { const figs = [...document.querySelectorAll('.jupyter-matplotlib-figure')];"
        " const i = figs.findIndex(f => f.closest('.jp-OutputArea').querySelector('.lmcore-status'));"
        " if (i >= 0) figs[i].closest('.jp-OutputArea').setAttribute('data-lm-ask', '1');"
        " return i; }")
    assert index >= 0, "no ipympl canvas beside a status line"
    box = page.canvas_box(index)
    status = page.page.locator("[data-lm-ask] .lmcore-status").first
    # the status widget's view may render after the canvas: wait for its text
    lb.wait_for(lambda: "click a waypoint" in status.inner_text(), 15,
                f"the prompt in the lab's status line (the kernel says {before['message']!r})")
    page.start_watch(index, "[data-lm-ask] .lmcore-status")
    # the instruments time from the mouse's release; ipympl sends the press, so keep it too
    page.page.evaluate("() => { if (!__lm.downs) { __lm.downs = [];"
                       " window.addEventListener('mousedown',"
                       " () => __lm.downs.push(performance.now()), true); } }")

    good, wall = before["points"]
    box = page.canvas_box(index)  # again: the page may have moved since
    try:
        answer = page.timed(lambda: _click(page, box, good))
    except TimeoutError as exc:
        page.page.screenshot(path=str(lb_artefact_dir() / "askhuman_click.png"))
        raise TimeoutError(f"{exc}; canvas box {box}, clicked at {good}; the lab now: "
                           f"{_state(page)}") from None
    # press -> release, to count from the press (what the kernel answers)
    held = page.page.evaluate("() => __lm.ups.at(-1) - __lm.downs.at(-1)")
    press_status, press_canvas = answer.readout_ms + held, answer.canvas_ms + held
    after = _state(page)
    print(f"\n{NOTEBOOK}: press -> status line {press_status:.0f} ms, -> canvas settled "
          f"{press_canvas:.0f} ms (release {held:.0f} ms after the press; "
          f"{len(answer.frames)} canvas changes); in the kernel "
          f"{after['latency_ms']:.0f} ms (simulation {after['simulate_ms']:.0f} ms); "
          f"status: {answer.readout!r}")
    assert after["last_error"] == "None", after
    assert len(after["waypoints"]) == 1, after
    assert all(abs(a - b) < 0.2 for a, b in zip(after["waypoints"][0], WAYPOINT)), after
    assert after["outcome"] == "goal" and not after["asking"], after
    assert "goal reached after" in answer.readout and "path length" in answer.readout
    assert answer.frames, "the canvas did not change after the click"

    refused = page.timed(lambda: _click(page, box, wall))
    assert "inside an obstacle" in refused.readout, refused.readout
    assert _state(page)["waypoints"] == after["waypoints"]

    reset = page.page.locator("[data-lm-ask] button", has_text="reset").first
    again = page.timed(lambda: reset.click())
    assert "click a waypoint" in again.readout, again.readout
    assert _state(page)["waypoints"] == []

    artefact("askhuman_latency.json", {
        "press_to_status_ms": press_status, "press_to_canvas_ms": press_canvas,
        "release_to_status_ms": answer.readout_ms, "release_to_canvas_ms": answer.canvas_ms,
        "kernel_latency_ms": after["latency_ms"], "kernel_simulate_ms": after["simulate_ms"],
        "refused_to_status_ms": refused.readout_ms, "reset_to_status_ms": again.readout_ms,
        "note": "one run on the machine the suite ran on; a shared machine inflates them"})
    assert press_status <= BOUND_MS, f"the status line answered {press_status:.0f} ms after the press"
    assert press_canvas <= BOUND_MS, f"the canvas settled {press_canvas:.0f} ms after the press"

    t_last = page.now()
    rest = page.seconds_to_rest(t_last)
    print(f"kernel idle {rest:.2f} s after the reset")
    t0 = page.now()
    share = page.idle_fraction(2.0)
    assert share >= 0.95, f"kernel idle in {share:.0%} of samples after the clicks"
    assert page.traffic(t0).get("sent:comm_msg:draw", 0) == 0, "draws requested at rest"
