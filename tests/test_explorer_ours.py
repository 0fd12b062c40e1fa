"""The explorer shows our two predictors: the look-ahead's imagined path on the map, the
hazard's ``p(t)`` and its feature contributions, a threshold slider for each that re-scores
the stored trace exactly as a fresh simulation at that threshold would, and their scenario
sections through save and load.

The hazard reads a model file; these tests give it a small hand-made one
(:data:`SYNTHETIC_MODEL`, through ``hazard.bundled_model_path``), so that they do not depend
on the bundled ``data/models/hazard.json`` and its contributions are known: on ``u_trap``
the hazard then fires at step 91 at threshold 0.2, 102 at 0.5, 107 at 0.6 and never at 0.7;
the look-ahead fires at 92 at threshold 0.5, 105 at 0.71 (its default), 126 at 0.9.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # before pyplot: the ipympl backend warns under -W error

from dataclasses import replace
import html
import json
import math
import time

from matplotlib.backend_bases import MouseEvent
import matplotlib.pyplot as plt
import numpy as np
import pytest

import lmcore.analysis.experiment as experiment
import lmcore.method.simulator as simulator
import lmcore.predictors.hazard as hazard_module
from lmcore.analysis.experiment import run_scenario
from lmcore.analysis.scoring import rescore, rescored
from lmcore.labs.widgets import Explorer
from lmcore.labs.widgets import explorer as explorer_module
from lmcore.labs.widgets.readout import step_lines
from lmcore.predictors import spec
from lmcore.scenarios.scenario import Scenario, bundled_scenarios, load_scenario

#: A hazard model small enough to check by hand: three features, and a calibration that
#: leaves the logistic model's probability as it is, ``p = sigmoid(s)`` (Platt's ``A = 1``,
#: ``B = 0``; ``x`` and ``y`` say the same to a reader of an isotonic map).
SYNTHETIC_MODEL = {
    "format": hazard_module.MODEL_FORMAT,
    "features": ["lookahead", "force_ratio", "progress_10"],
    "mean": [0.2, 0.3, 0.5], "scale": [0.5, 0.4, 0.5], "coef": [1.5, 1.0, -0.8],
    "intercept": -1.0, "horizon": 30,
    "calibration": {"method": "platt", "a": 1.0, "b": 0.0, "x": [0.0, 1.0], "y": [0.0, 1.0]},
    "training": {"split": "synthetic, for tests"},
}


@pytest.fixture(autouse=True)
def synthetic_hazard(tmp_path_factory, monkeypatch):
    """Every hazard in these tests reads :data:`SYNTHETIC_MODEL`."""
    path = tmp_path_factory.getbasetemp() / "synthetic_hazard.json"
    if not path.exists():
        path.write_text(json.dumps(SYNTHETIC_MODEL))
    monkeypatch.setattr(hazard_module, "bundled_model_path", lambda: path)
    yield path
    plt.close("all")


@pytest.fixture
def u_trap():
    scenario = load_scenario(bundled_scenarios()["u_trap"])
    ex = Explorer("u_trap")
    assert ex.last_error is None and ex.message_level != "error", ex.message
    return scenario, ex


@pytest.fixture
def spies(monkeypatch):
    """Count calls of everything that simulates or re-validates a scenario."""
    calls = []

    def spy(owner, name):
        real = getattr(owner, name)

        def wrapped(*args, **kwargs):
            calls.append(name)
            return real(*args, **kwargs)
        monkeypatch.setattr(owner, name, wrapped)

    for owner, name in ((explorer_module, "run_scenario"), (experiment, "run_scenario"),
                        (experiment, "simulate"), (simulator, "simulate"),
                        (Scenario, "with_changes")):
        spy(owner, name)
    return calls


def text(widget) -> str:
    return html.unescape(widget.value)


def with_threshold(scenario, name, value):
    """``scenario`` with predictor ``name``'s threshold changed, validated again."""
    entry = spec(name)
    return scenario.with_changes(**{name: replace(scenario.params(name),
                                                  **{entry.threshold: value})})


def assert_same_alarm(ours, theirs, where=""):
    assert (ours is None) == (theirs is None), f"{where}: {ours} vs {theirs}"
    if ours is None:
        return
    assert (ours.step, ours.belief, ours.steps_remaining, ours.message) == (
        theirs.step, theirs.belief, theirs.steps_remaining, theirs.message), where
    if theirs.x_lm is None:
        assert ours.x_lm is None, where
    else:
        np.testing.assert_array_equal(ours.x_lm, theirs.x_lm, err_msg=where)


# ---------------------------------------------------------------------------------------------
# The look-ahead on the map
# ---------------------------------------------------------------------------------------------


def test_the_imagined_path_is_drawn_where_the_lookahead_imagines_a_stall(u_trap):
    _, ex = u_trap
    look = ex.episode.predictors["lookahead"]
    alarm = ex.episode.predictions["lookahead"]
    assert alarm is not None and alarm.step == 105
    view, colour = ex.view, spec("lookahead").colour
    assert ex.show_step(alarm.step) == alarm.step
    rec = look.records[alarm.step]
    assert rec.x_lm is not None and rec.path is not None  # the explorer keeps the paths
    assert view.look_path.get_visible() and view.look_path.get_linestyle() == "--"
    assert matplotlib.colors.same_color(view.look_path.get_color(), colour)
    np.testing.assert_array_equal(view.look_path.get_xydata(), rec.path)
    assert view.look_stall.get_visible() and not view.look_end.get_visible()
    assert view.look_stall.get_marker() == "x"
    np.testing.assert_array_equal(view.look_stall.get_xydata()[0], rec.x_lm)
    # at the start nothing is seen yet: no stall imagined, a dot where the path ends
    ex.show_step(0)
    first = look.records[0]
    assert first.x_lm is None
    assert not view.look_stall.get_visible() and view.look_end.get_visible()
    np.testing.assert_array_equal(view.look_end.get_xydata()[0], first.end)
    np.testing.assert_array_equal(view.look_path.get_xydata(), first.path)
    # and it is in the picture: hiding it changes the pixels
    canvas = ex.fig.canvas
    ex.show_step(alarm.step)
    canvas.draw()
    with_path = np.asarray(canvas.buffer_rgba()).copy()
    view.look_path.set_visible(False)
    view.look_stall.set_visible(False)
    canvas.draw()
    assert np.sum(np.any(with_path != np.asarray(canvas.buffer_rgba()), axis=2)) > 50


def test_the_readout_says_what_the_lookahead_imagines(u_trap):
    _, ex = u_trap
    rec = ex.episode.predictors["lookahead"].records[105]
    ex.show_step(105)
    label = spec("lookahead").label
    assert (f"{label} at step 105: the imagined robot stalls {rec.steps_ahead} steps ahead at "
            f"({rec.x_lm[0]:.2f}, {rec.x_lm[1]:.2f}) m") in text(ex.readout)
    ex.show_step(0)
    assert f"{label} at step 0: no imagined stall" in text(ex.readout)


# ---------------------------------------------------------------------------------------------
# The hazard in the belief axes and the readout
# ---------------------------------------------------------------------------------------------


def test_the_hazard_trace_and_threshold_are_beside_the_belief(u_trap):
    _, ex = u_trap
    art, colour = ex.view.belief_artists, spec("hazard").colour
    records = ex.episode.predictors["hazard"].records
    trace, line = art["hazard_score"], art["hazard_threshold"]
    assert trace.get_visible() and matplotlib.colors.same_color(trace.get_color(), colour)
    assert list(trace.get_xdata()) == [r.t for r in records]
    assert list(trace.get_ydata()) == [r.hazard for r in records]
    assert list(line.get_ydata()) == [0.5, 0.5]  # HazardParams' default threshold
    assert art["hazard"].get_visible() and art["hazard"].get_xdata()[0] == 102  # its alarm
    ex.sliders["hazard_threshold"].value = 0.2
    assert list(line.get_ydata()) == [0.2, 0.2] and art["hazard"].get_xdata()[0] == 91


def test_the_hazard_contributions_at_the_inspected_step_are_in_the_readout(u_trap):
    _, ex = u_trap
    model = hazard_module.load_model()
    for t in (30, 103, 120):
        ex.show_step(t)
        rec = ex.episode.predictors["hazard"].records[t]
        # the three largest w_j z_j, computed here from the recorded features
        f = rec.features[[list(hazard_module.FEATURES).index(n) for n in model.features]]
        c = model.contributions(f)
        top = np.argsort(-np.abs(c), kind="stable")[:3]
        terms = ", ".join(f"{model.features[j]} {c[j]:+.2f}" for j in top)
        line = f"{spec('hazard').label} at step {t}: p = {rec.hazard:.2f}: {terms}"
        assert line in text(ex.readout), (line, text(ex.readout))
        assert any(line in s for s in step_lines(ex.episode, t))
    # the table has a row for each, with its alarm step and predicted place
    for name in ("lookahead", "hazard"):
        alarm = ex.episode.predictions[name]
        row = f"{spec(name).label}</td><td style='padding:2px 12px 2px 0;text-align:left'>" \
              f"step {alarm.step}"
        assert row in ex.readout.value, name
        assert f"({alarm.x_lm[0]:.2f}, {alarm.x_lm[1]:.2f}) m" in text(ex.readout)


# ---------------------------------------------------------------------------------------------
# The two threshold sliders re-score, as a fresh simulation would
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name, values", [
    ("lookahead", (0.5, 0.9, 1.0, 0.05, 0.71)),
    ("hazard", (0.2, 0.6, 0.7, 0.5, 0.99)),
])
def test_a_threshold_slider_rescores_as_a_fresh_simulation(u_trap, spies, name, values):
    scenario, ex = u_trap
    key = f"{name}_threshold"
    slider = ex.sliders[key]
    lo, hi = (0.01, 0.99) if name == "hazard" else (0.01, 1.0)
    assert (slider.min, slider.max) == (lo, hi) and not slider.continuous_update
    steps = set()
    for value in values:
        spies.clear()
        slider.value = value
        assert spies == [], f"{key} = {value} called {spies}"
        assert ex.last_error is None and ex.message_level != "error", ex.message
        fresh = run_scenario(with_threshold(scenario, name, value))
        where = f"{name} at {value}"
        alarm = ex.episode.predictions[name]
        assert_same_alarm(alarm, fresh.predictions[name], where)
        # the records' alarm flags too, and nothing else moved
        assert [r.alarm for r in ex.episode.predictors[name].records] == [
            r.alarm for r in fresh.predictors[name].records], where
        for other in fresh.predictors:
            if other != name:
                assert_same_alarm(ex.episode.predictions[other], fresh.predictions[other],
                                  f"{where}: {other}")
        assert getattr(ex.to_scenario().params(name), spec(name).threshold) == value
        # what the explorer shows follows: its alarm line, the readout, the inspected step
        line = ex.view.belief_artists[name]
        assert line.get_visible() == (alarm is not None)
        if alarm is not None:
            assert line.get_xdata()[0] == alarm.step and ex.step_slider.value == alarm.step
            assert f"step {alarm.step}" in text(ex.readout)
        assert f"{spec(name).label} threshold = {value:.2f}" in text(ex.readout)
        steps.add(None if alarm is None else alarm.step)
    assert len(steps) >= 3, steps  # the thresholds chosen do move the alarm


def test_the_threshold_sliders_rescore_when_the_dbf_halts_the_robot(u_trap, spies):
    scenario, ex = u_trap
    halting = scenario.with_changes(halt_on_prediction=True)
    assert ex.load(halting), ex.message
    assert ex.episode.outcome == "halted" and ex.episode.steps == 99  # the DBF's alarm
    spies.clear()
    ex.sliders["lookahead_threshold"].value = 0.5  # the trajectory does not depend on it
    assert spies == [] and ex.last_error is None, ex.message
    fresh = run_scenario(with_threshold(halting, "lookahead", 0.5))
    assert_same_alarm(ex.episode.predictions["lookahead"], fresh.predictions["lookahead"])
    assert ex.episode.predictions["lookahead"].step == 92


def test_set_threshold_refuses_what_the_schema_refuses(u_trap):
    _, ex = u_trap
    for name in ("lookahead", "hazard"):
        for bad in (0.0, -0.1, 1.5, math.nan):
            assert ex.set_threshold(name, bad) is False, (name, bad)
            assert ex.message_level == "error" and "threshold must be in (0, 1]" in ex.message
    assert ex.set_threshold("method1", 0.5) is False and "no threshold slider" in ex.message
    assert ex.set_threshold("hazard", 1.0) is True  # the schema's maximum, past the slider's
    assert ex.episode.predictions["hazard"] is None
    assert ex.sliders["hazard_threshold"].value == 1.0 and ex.sliders["hazard_threshold"].max == 1.0
    # after the refusals the slider still re-scores
    ex.sliders["lookahead_threshold"].value = 0.9
    assert ex.episode.predictions["lookahead"].step == 126


def test_rescored_equals_resimulated_on_the_wall_for_every_threshold():
    scenario = load_scenario(bundled_scenarios()["wall"])
    episode = run_scenario(scenario)
    for name in ("lookahead", "hazard"):
        for value in (0.05, 0.3, 0.6, 0.8, 0.95, 1.0):
            fresh = run_scenario(with_threshold(scenario, name, value))
            assert_same_alarm(rescore(episode, name, value), fresh.predictions[name],
                              f"{name} {value}")
            again = rescored(episode, name, value)
            assert again.predictors[name].params == fresh.predictors[name].params
            assert [r.alarm for r in again.predictors[name].records] == [
                r.alarm for r in fresh.predictors[name].records]


# ---------------------------------------------------------------------------------------------
# Save and load: ours.lookahead, ours.hazard
# ---------------------------------------------------------------------------------------------


def test_our_sections_round_trip_through_save_and_load(u_trap, tmp_path):
    _, ex = u_trap
    ex.sliders["lookahead_threshold"].value = 0.9
    ex.sliders["hazard_threshold"].value = 0.2
    assert ex.last_error is None, ex.message
    path = ex.save(tmp_path / "ours.json")
    assert path is not None, ex.message
    data = json.loads(path.read_text())
    assert data["ours"]["lookahead"]["threshold"] == 0.9
    assert data["ours"]["hazard"]["threshold"] == 0.2
    assert data["ours"]["lookahead"]["horizon_steps"] == 100  # every key written
    again = Explorer(path)
    assert again.last_error is None and again.message_level != "error", again.message
    assert again.to_scenario() == ex.to_scenario()
    assert again.sliders["lookahead_threshold"].value == 0.9
    assert again.sliders["hazard_threshold"].value == 0.2
    for name in ("lookahead", "hazard"):  # simulated afresh: the alarms re-scoring gave
        assert_same_alarm(again.episode.predictions[name], ex.episode.predictions[name], name)
    assert again.episode.predictions["lookahead"].step == 126
    assert again.episode.predictions["hazard"].step == 91


def test_a_file_with_other_thresholds_sets_the_sliders(tmp_path):
    data = json.loads(bundled_scenarios()["u_trap"].read_text())
    data["ours"] = {"lookahead": {"threshold": 0.3}, "hazard": {"threshold": 0.6}}
    path = tmp_path / "tuned.json"
    path.write_text(json.dumps(data))
    ex = Explorer(path)
    assert ex.last_error is None and ex.message_level != "error", ex.message
    assert ex.sliders["lookahead_threshold"].value == 0.3
    assert ex.sliders["hazard_threshold"].value == 0.6
    assert ex.episode.predictions["lookahead"].step == 91
    assert ex.episode.predictions["hazard"].step == 107


# ---------------------------------------------------------------------------------------------
# A drag: the new layers are updated in place and blitted
# ---------------------------------------------------------------------------------------------


def _drag(ex, start, end):
    fig, ax = ex.fig, ex.ax
    process = fig.canvas.callbacks.process

    def event(kind, xy):
        x, y = ax.transData.transform(xy)
        return MouseEvent(kind, fig.canvas, x, y, button=1)
    process("button_press_event", event("button_press_event", start))
    process("motion_notify_event", event("motion_notify_event", end))
    process("button_release_event", event("button_release_event", end))


def test_a_drag_updates_the_new_layers_in_place_and_blits(u_trap, monkeypatch):
    _, ex = u_trap
    canvas = ex.fig.canvas
    canvas.draw()
    full = []
    monkeypatch.setattr(canvas, "draw_idle", lambda *a, **k: full.append(True))
    view, art = ex.view, ex.view.belief_artists
    layers = (view.look_path, view.look_stall, view.look_end, art["hazard_score"],
              art["hazard_threshold"], art["lookahead_score"], art["lookahead_threshold"])
    children = (len(ex.ax.get_children()), len(ex.ax_belief.get_children()))
    episode = ex.episode
    times = []
    for k in range(4):
        dx = 0.3 if k % 2 == 0 else -0.3
        cx = (ex.scenario.obstacles[0].min[0] + ex.scenario.obstacles[0].max[0]) / 2
        t0 = time.perf_counter()
        _drag(ex, (cx, 25.25), (cx + dx, 25.25))
        times.append(time.perf_counter() - t0)
        assert ex.last_error is None and ex.message_level != "error", ex.message
    assert ex.episode is not episode and not full  # re-simulated, answered by blits
    assert all(a.axes is not None for a in layers)  # the same artists, still drawn
    assert (len(ex.ax.get_children()), len(ex.ax_belief.get_children())) == children
    assert all(a.get_animated() for a in layers)  # changing artists: in the blit
    records = ex.episode.predictors["hazard"].records
    assert list(art["hazard_score"].get_ydata()) == [r.hazard for r in records]
    t = ex.step_slider.value
    path = ex.episode.predictors["lookahead"].records[t].path
    np.testing.assert_array_equal(view.look_path.get_xydata(), path)
    shown = np.asarray(canvas.buffer_rgba()).copy()
    canvas.draw()
    diff = np.abs(shown.astype(int) - np.asarray(canvas.buffer_rgba()).astype(int)).max(axis=2)
    assert np.mean(diff > 0) <= 1e-4 and diff.max() <= 64
    # in-process time of a drop (press to blit), Agg: reported, bounded loosely
    print(f"u_trap drag in process: median {np.median(times) * 1e3:.0f} ms")
    assert np.median(times) < 2.0


def test_the_snapshot_shows_the_new_layers_too(u_trap, monkeypatch):
    _, ex = u_trap
    made = []

    class Recording(explorer_module.SceneView):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(explorer_module, "SceneView", Recording)
    ex.show_step(105)
    assert ex.snapshot(dpi=30)[:4] == b"\x89PNG"
    (view,) = made
    records = ex.episode.predictors["hazard"].records
    assert list(view.belief_artists["hazard_score"].get_ydata()) == [r.hazard for r in records]
    np.testing.assert_array_equal(view.look_path.get_xydata(),
                                  ex.episode.predictors["lookahead"].records[105].path)
