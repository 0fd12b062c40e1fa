"""Another gamma without simulating again: ``lmcore.analysis.scoring.rescore_dbf`` and
``rescored_episode`` against real re-simulations, and the explorer's gamma slider, which
re-scores (no ``run_scenario``, no ``simulate``, no ``Scenario.with_changes``)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # before pyplot: the ipympl backend warns under -W error

from dataclasses import replace
import functools
import math

from hypothesis import given, settings, strategies as st
import matplotlib.pyplot as plt
import numpy as np
import pytest

import lmcore.analysis.experiment as experiment
import lmcore.method.simulator as simulator
from lmcore.analysis.experiment import run_scenario
from lmcore.analysis.scoring import (RescoreError, dbf_alarm_step, rescore_dbf,
                                     rescored_episode)
from lmcore.labs.widgets import Explorer
from lmcore.labs.widgets import explorer as explorer_module
from lmcore.scenarios.scenario import Scenario, bundled_scenarios, load_scenario

NAMES = sorted(bundled_scenarios())
GAMMAS = (0.05, 0.3, 0.5, 0.85, 0.95, 1.0)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def assert_same_alarm(ours, theirs, where=""):
    """Every field of two alarms (None or Alarm) equal: step, belief, x_lm, steps, message."""
    assert (ours is None) == (theirs is None), f"{where}: {ours} vs {theirs}"
    if ours is None:
        return
    assert ours.step == theirs.step, where
    assert ours.belief == theirs.belief, where  # the same float, not merely close
    np.testing.assert_array_equal(ours.x_lm, theirs.x_lm, err_msg=where)
    assert ours.steps_remaining == theirs.steps_remaining, where
    assert ours.message == theirs.message, where


def assert_same_episode(ours, theirs, where=""):
    """What the readout and the plots read: outcome, stall, trajectory, every method's
    alarm, the DBF's parameters and records (beliefs and alarm flags)."""
    for key in ("outcome", "steps", "stuck_step", "stuck_reason", "distance_to_goal"):
        assert getattr(ours, key) == getattr(theirs, key), f"{where}: {key}"
    np.testing.assert_array_equal(ours.positions(), theirs.positions())
    assert list(ours.predictors) == list(theirs.predictors), where
    for name in theirs.predictors:
        assert_same_alarm(ours.predictions[name], theirs.predictions[name], f"{where} {name}")
    a, b = ours.predictors["dbf"], theirs.predictors["dbf"]
    assert a.params == b.params, where
    assert len(a.records) == len(b.records), where
    for ra, rb in zip(a.records, b.records):
        assert (ra.t, ra.active, ra.alarm, ra.events, ra.t0) == (rb.t, rb.active, rb.alarm,
                                                                  rb.events, rb.t0), where
        assert ra.bel_lm == rb.bel_lm or (math.isnan(ra.bel_lm) and math.isnan(rb.bel_lm))
    assert ours.to_json("x") == theirs.to_json("x"), where


# ---------------------------------------------------------------------------------------------
# rescore_dbf and rescored_episode
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_rescored_alarm_is_the_resimulated_one(bundled, name):
    scenario, episode = bundled(name)
    for gamma in GAMMAS:
        fresh = run_scenario(scenario, gamma=gamma)
        where = f"{name}, gamma {gamma}"
        assert_same_alarm(rescore_dbf(episode, gamma), fresh.predictions["dbf"], where)
        assert_same_episode(rescored_episode(episode, gamma), fresh, where)


@pytest.mark.parametrize("name", ["wall", "u_trap"])
def test_a_trace_of_any_gamma_answers_every_other(bundled, name):
    scenario, _ = bundled(name)
    low, high = run_scenario(scenario, gamma=0.3), run_scenario(scenario, gamma=0.99)
    for gamma in GAMMAS:
        fresh = run_scenario(scenario, gamma=gamma).predictions["dbf"]
        assert_same_alarm(rescore_dbf(low, gamma), fresh, f"from 0.3 to {gamma}")
        assert_same_alarm(rescore_dbf(high, gamma), fresh, f"from 0.99 to {gamma}")


def test_the_alarm_step_is_dbf_alarm_steps(bundled):
    _, episode = bundled("wall")
    recs = episode.predictors["dbf"].records
    for gamma in GAMMAS:
        alarm = rescore_dbf(episode, gamma)
        step = dbf_alarm_step([r.bel_lm for r in recs], gamma, [r.t for r in recs])
        assert (None if alarm is None else alarm.step) == step


def test_rescoring_leaves_the_episode_as_it_was(bundled):
    _, episode = bundled("wall")
    dbf = episode.predictors["dbf"]
    alarm, params, flags = dbf.alarm, dbf.params, [r.alarm for r in dbf.records]
    other = rescored_episode(episode, 0.5)
    rescore_dbf(episode, 0.3)
    assert dbf.alarm is alarm and dbf.params is params
    assert [r.alarm for r in dbf.records] == flags
    assert other.predictors["dbf"] is not dbf and other.predictors["dbf"].alarm.step == 97
    # the trajectory and the other predictors are shared, not copied
    assert other.records is episode.records
    assert other.predictors["method1"] is episode.predictors["method1"]
    assert rescore_dbf(episode, 0.5).x_lm is not dbf.records[97].x_lm  # a copy, as the DBF's


@functools.lru_cache(maxsize=None)
def _u_trap():
    scenario = load_scenario(bundled_scenarios()["u_trap"])
    return scenario, run_scenario(scenario, gamma=0.7)


@settings(max_examples=25, deadline=None)
@given(gamma=st.floats(min_value=0.0, max_value=1.0, exclude_min=True))
def test_any_gamma_rescored_is_the_resimulated_one(gamma):
    scenario, episode = _u_trap()
    fresh = run_scenario(scenario, gamma=gamma, keep_areas=False).predictions["dbf"]
    assert_same_alarm(rescore_dbf(episode, gamma), fresh, f"gamma {gamma!r}")


@pytest.mark.parametrize("name", NAMES)
def test_an_episode_halted_by_the_dbf_is_not_rescored(bundled, name):
    scenario, _ = bundled(name)
    halted = run_scenario(scenario, halt_on="dbf")
    for gamma in GAMMAS:
        with pytest.raises(RescoreError, match="simulate again"):
            rescored_episode(halted, gamma, halt_on="dbf")
        fresh = run_scenario(scenario, gamma=gamma, halt_on="dbf").predictions["dbf"]
        if halted.outcome == "halted":  # the trace ends at the old alarm
            with pytest.raises(RescoreError, match="stopped by the DBF"):
                rescore_dbf(halted, gamma)
        else:  # the DBF never fired, so never stopped it: its whole trace is there
            assert_same_alarm(rescore_dbf(halted, gamma), fresh, f"{name}, gamma {gamma}")


@pytest.mark.parametrize("name", ["office", "u_trap"])  # Method I fires in both
def test_an_episode_halted_by_another_method_rescores(bundled, name):
    scenario, _ = bundled(name)
    halted = run_scenario(scenario, halt_on="method1")
    assert halted.outcome == "halted"
    for gamma in GAMMAS:
        fresh = run_scenario(scenario, gamma=gamma, halt_on="method1")
        assert_same_episode(rescored_episode(halted, gamma, halt_on="method1"), fresh,
                            f"{name}, gamma {gamma}")


def test_no_dbf_no_rescoring(bundled):
    _, episode = bundled("wall")
    without = replace(episode, predictors={k: v for k, v in episode.predictors.items()
                                           if k != "dbf"})
    with pytest.raises(RescoreError, match="no 'dbf' predictor"):
        rescore_dbf(without, 0.5)


# ---------------------------------------------------------------------------------------------
# The explorer: gamma re-scores, nothing is simulated or validated again
# ---------------------------------------------------------------------------------------------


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

    spy(explorer_module, "run_scenario")
    spy(experiment, "run_scenario")
    spy(experiment, "simulate")
    spy(simulator, "simulate")
    spy(Scenario, "with_changes")
    return calls


def shown(ex):
    """What the explorer shows: texts, inspected step, the belief axes' lines."""
    art = ex.view.belief_artists
    return {
        "readout": ex.readout.value, "caption": ex.caption.value, "summary": ex.summary(),
        "message": (ex.message, ex.message_level), "step": ex.step_slider.value,
        "gamma_line": list(art["gamma"].get_ydata()),
        "alarm_line": (art["alarm"].get_visible(), list(art["alarm"].get_xdata())),
        "stall_line": (art["stall"].get_visible(), list(art["stall"].get_xdata())),
        "belief": [list(v) for v in art["belief"].get_data()],
        "x_lm": (ex.view.x_lm.get_visible(), list(ex.view.x_lm.get_xydata().ravel())),
        "vehicle": list(ex.view.vehicle.get_xydata().ravel()),
        "xlim": tuple(ex.ax_belief.get_xlim()),
    }


def explorer_on(scenario):
    """An explorer showing ``scenario`` (a Scenario object, adopted by ``load``)."""
    ex = Explorer("wall")
    assert ex.load(scenario), ex.message
    return ex


def resimulated(scenario, gamma):
    """An explorer opened on ``scenario`` at ``gamma``: a full, validated re-simulation."""
    return explorer_on(scenario.with_changes(dbf=replace(scenario.dbf, gamma=gamma)))


@pytest.mark.parametrize("gamma", [0.95, 0.5, 1.0, 0.86])
def test_explorer_gamma_rescores_without_simulating(bundled, spies, gamma):
    scenario, _ = bundled("wall")
    ex = explorer_on(scenario)
    expected = resimulated(scenario, gamma)
    spies.clear()
    before = ex.episode
    ex.sliders["gamma"].value = gamma
    assert spies == [], f"a gamma change called {spies}"
    assert ex.last_error is None and ex.message_level != "error", ex.message
    assert ex.episode is not before
    assert shown(ex) == shown(expected)
    assert ex.to_scenario() == expected.to_scenario()  # the scene saved holds the new gamma
    assert ex.to_scenario().dbf.gamma == gamma
    assert_same_episode(ex.episode, expected.episode)
    # the picture too: the blit left what a full draw of the re-simulated state shows
    for lab in (ex, expected):
        lab.fig.canvas.draw()
    np.testing.assert_array_equal(np.asarray(ex.fig.canvas.buffer_rgba()),
                                  np.asarray(expected.fig.canvas.buffer_rgba()))


def test_explorer_gamma_is_blitted_when_the_canvas_shows(bundled, monkeypatch):
    scenario, _ = bundled("wall")
    ex = explorer_on(scenario)
    canvas = ex.fig.canvas
    canvas.draw()
    full = []
    monkeypatch.setattr(canvas, "draw_idle", lambda *a, **k: full.append(True))
    for gamma in (0.95, 0.3, 0.85):
        ex.sliders["gamma"].value = gamma
        assert not full, f"gamma {gamma}: a full draw was asked for"
        shown_now = np.asarray(canvas.buffer_rgba()).copy()
        canvas.draw()
        np.testing.assert_array_equal(shown_now, np.asarray(canvas.buffer_rgba()))


def test_explorer_set_gamma_and_refusals(bundled, spies):
    scenario, _ = bundled("wall")
    ex = explorer_on(scenario)
    spies.clear()
    assert ex.set_gamma(0.5) is True
    assert ex.sliders["gamma"].value == 0.5 and ex.episode.predictions["dbf"].step == 97
    assert ex.step_slider.value == 97  # the new alarm is inspected, as after any change
    for bad in (0.0, -0.2, 1.5, math.nan):
        assert ex.set_gamma(bad) is False
        assert "gamma must be in (0, 1]" in ex.message and ex.message_level == "error"
    assert ex.sliders["gamma"].value == 0.5 and ex.to_scenario().dbf.gamma == 0.5
    assert spies == []


def test_explorer_gamma_resimulates_when_the_dbf_halts_the_robot(bundled, spies):
    scenario, _ = bundled("wall")
    halting = scenario.with_changes(halt_on_prediction=True)
    ex = explorer_on(halting)
    assert ex.episode.outcome == "halted" and ex.episode.steps == 98
    expected = resimulated(halting, 0.5)
    spies.clear()
    ex.sliders["gamma"].value = 0.5
    assert {"run_scenario", "with_changes"} <= set(spies)  # the trajectory depends on gamma
    assert ex.last_error is None, ex.message
    assert ex.episode.steps == 97 and shown(ex) == shown(expected)
