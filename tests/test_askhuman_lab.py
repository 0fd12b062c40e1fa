"""The ask-a-human lab (notebook 09), headless: Agg backend, clicks synthesised as matplotlib
``MouseEvent``s on the map axes (design/notebooks.md, "Dragging can be tested without a
browser").

The facts used below (``u_trap`` with the look-ahead as the trigger): the look-ahead fires at
step 105 and the vehicle halts at (20.0, 18.6) m, asking; a waypoint at (10, 18) m, left of
the U and level with its open side, leads it round the U to the goal; one in the U's back
wall (y from 25 to 25.5 m) is refused.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # before pyplot: the ipympl backend warns under -W error

import html

from matplotlib.backend_bases import MouseEvent
import matplotlib.pyplot as plt
import numpy as np
import pytest

from lmcore.labs.widgets import AskHumanLab
from lmcore.labs.plotting import responses_figure
from lmcore.labs.widgets.askhuman import seen_points, waiting_step
from lmcore.method.simulator import simulate
from lmcore.responses.ask_human import AskHuman, AskHumanParams, ScriptedHelper
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario

GOOD = (10.0, 18.0)       # free ground: round the U to the goal
IN_WALL = (20.0, 25.2)    # the U's back wall


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture
def lab():
    lab = AskHumanLab("u_trap", trigger="lookahead")
    assert lab.last_error is None, lab.message
    lab.fig.canvas.draw()  # aspect='equal': the axes box is final only after a draw
    return lab


def click_event(lab, xy, button=1, ax=None):
    """A press at ``xy`` (data coordinates of ``ax``, the map by default) as the canvas
    would send it."""
    ax = lab.ax if ax is None else ax
    x, y = ax.transData.transform(xy)
    event = MouseEvent("button_press_event", lab.fig.canvas, x, y, button=button)
    lab.fig.canvas.callbacks.process("button_press_event", event)
    return event


def status(lab) -> str:
    return html.unescape(lab.status.value)


def test_the_vehicle_halts_at_the_alarm_and_asks(lab):
    ep = lab.episode
    alarm = ep.predictions["lookahead"]
    assert alarm is not None and alarm.step == 105
    assert lab.asking and lab.waypoints == []
    assert waiting_step(ep) == lab.step
    # it asked at the alarm, and holds where it was from the next step on
    ask = next((t, d) for t, kind, d in ep.response.events if kind == "ask")
    assert ask[0] == alarm.step and ask[1]["why"] == "alarm"
    held = np.array([r.position for r in ep.records[alarm.step + 1:lab.step + 1]])
    assert np.all(held == held[0])
    # the figure: the ring round the halted robot, the predicted trap, what it has seen
    v = lab.view
    assert v.halted.get_visible()
    assert np.allclose(np.ravel(v.halted.get_data()), ep.records[lab.step].position)
    assert v.trap.get_visible()
    assert np.allclose(np.ravel(v.trap.get_data()), alarm.x_lm)
    assert len(v.seen.get_offsets()) > 50
    assert len(v.scene.trajectory.get_xdata()) == lab.step + 1  # the path up to now only
    assert v.score.get_xdata()[-1] == lab.step  # the trace up to now
    # the prompt
    assert "click a waypoint" in lab.message and "alarm at step 105" in lab.message
    assert "click a waypoint" in status(lab) and lab.message_level == "info"


def test_a_click_on_free_ground_adds_a_waypoint_and_the_goal_is_reached(lab):
    before = lab.episode
    click_event(lab, GOOD)
    assert lab.last_error is None, lab.message
    assert len(lab.waypoints) == 1
    assert np.allclose(lab.waypoints[0], GOOD, atol=0.1)  # a click is a whole pixel
    ep = lab.episode
    assert ep is not before
    assert ep.outcome == "goal" and not lab.asking
    kinds = [kind for _, kind, _ in ep.response.events]
    assert kinds.index("waypoint") < kinds.index("reached")
    assert f"goal reached after {ep.steps} steps" in lab.message
    assert f"path length {ep.path_length():.1f} m" in lab.message
    assert not lab.view.halted.get_visible()
    assert np.allclose(np.ravel(lab.view.waypoints.get_data()), lab.waypoints[0])
    assert lab.last_latency_ms is not None and 0 < lab.last_latency_ms < 5000
    assert 0 < lab.last_simulate_ms <= lab.last_latency_ms
    print(f"\nclick -> redraw: {lab.last_latency_ms:.0f} ms "
          f"(simulation {lab.last_simulate_ms:.0f} ms)")


def test_the_run_is_the_episode_simulated_from_the_start_in_one_go(lab):
    """The lab simulates only as far as it needs (a helper out of answers holds the
    vehicle until max_steps): the same episode, step for step, as one full run."""
    lab.click(*GOOD)
    s = lab.scenario
    full = simulate(s.grid, s.start, s.goal, apf=s.apf, lidar=s.lidar,
                    predictors=lab._predictors(), max_steps=s.max_steps, stuck=s.stuck,
                    vehicle=s.vehicle, trigger="lookahead",
                    response=AskHuman(AskHumanParams(), helper=ScriptedHelper([GOOD])))
    assert (full.outcome, full.steps) == (lab.episode.outcome, lab.episode.steps)
    assert np.array_equal(full.positions(), lab.episode.positions())
    lab.reset()
    alone = simulate(s.grid, s.start, s.goal, apf=s.apf, lidar=s.lidar,
                     predictors=lab._predictors(), max_steps=s.max_steps, stuck=s.stuck,
                     vehicle=s.vehicle, trigger="lookahead",
                     response=AskHuman(AskHumanParams(), helper=ScriptedHelper([])))
    assert full.outcome == "goal" and alone.outcome == "max_steps"  # it waits to the end
    assert waiting_step(alone) == lab.step
    n = len(lab.episode.records)  # it stopped at its horizon, past the wait
    assert lab.step < n < len(alone.records)
    assert np.array_equal(alone.positions()[:n], lab.episode.positions()[:n])


def test_a_click_in_an_obstacle_is_refused_with_a_message(lab):
    before, step = lab.episode, lab.step
    click_event(lab, IN_WALL)
    assert lab.waypoints == [] and lab.episode is before and lab.step == step
    assert lab.message.startswith("Refused:") and "inside an obstacle" in lab.message
    assert lab.message_level == "error" and lab.last_error is None
    assert lab.asking
    # from code, and off the map, the same
    assert lab.click(55.0, 10.0) is False and "off the map" in lab.message
    assert lab.click(float("nan"), 1.0) is False and lab.waypoints == []


def test_clicks_elsewhere_are_ignored(lab):
    before = lab.episode
    click_event(lab, GOOD, button=3)                     # a right click
    click_event(lab, (50.0, 0.5), ax=lab.ax_trace)       # in the trace axes
    assert lab.waypoints == [] and lab.episode is before and lab.last_error is None


def test_asking_again_after_a_waypoint_by_a_wall(lab):
    """A waypoint beside the U's side wall: the vehicle stalls short of it (the wall's push
    against the waypoint's pull) and asks again; the next click sends it on."""
    lab.click(11.0, 17.0)
    assert lab.asking and len(lab.waypoints) == 1
    asks = [d for _, kind, d in lab.episode.response.events if kind == "ask"]
    assert [d["why"] for d in asks] == ["alarm", "stall"]
    assert "waypoint 2" in lab.message and "stalled" in lab.message
    assert lab.click(10.0, 28.0)
    assert lab.episode.outcome == "goal" and len(lab.waypoints) == 2


def test_a_click_when_nobody_asks_is_refused_and_reset_starts_again(lab):
    first = lab.episode
    assert lab.click(*GOOD)
    assert lab.click(5.0, 5.0) is False and "not waiting" in lab.message
    assert len(lab.waypoints) == 1
    lab.reset_button.click()
    assert lab.waypoints == [] and lab.asking and lab.last_error is None
    assert lab.step == waiting_step(first)
    assert np.array_equal(lab.episode.positions(), first.positions())
    assert "click a waypoint" in lab.message


def test_the_other_triggers(tmp_path):
    """The hazard reads every predictor (all run); without a trigger the vehicle asks at
    the stall."""
    hazard = AskHumanLab("u_trap")  # the default trigger
    assert hazard.trigger == "hazard" and hazard.last_error is None
    assert set(hazard.episode.predictors) >= {"dbf", "lookahead", "hazard"}
    stall = AskHumanLab(load_scenario(bundled_scenarios()["u_trap"]), trigger=None)
    assert stall.asking and "stalled" in stall.message
    ask = next(t for t, kind, _ in stall.episode.response.events if kind == "ask")
    assert ask == stall.episode.stuck_step
    with pytest.raises(ValueError, match="no predictor"):
        AskHumanLab("u_trap", trigger="nope")


def test_snapshot_and_the_four_ways_figure(lab):
    from lmcore.analysis.experiment import run_scenario
    from lmcore.responses import ResponseChoice

    data = lab.snapshot("halted")
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    s = lab.scenario
    runs = {name: run_scenario(s, keep_areas=False, response=ResponseChoice.of(name))
            for name in ("virtual_obstacle", "ask_human")}
    fig = responses_figure(s, runs)
    assert len(fig.axes) == 2


def test_seen_points_one_per_cell():
    class R:
        def __init__(self, p):
            self.points = np.asarray(p, dtype=float)
    pts = seen_points([R([[0.01, 0.01], [0.02, 0.03]]), R(np.zeros((0, 2))), R([[1.05, 0.0]])])
    assert np.allclose(pts, [[0.05, 0.05], [1.05, 0.05]])
    assert seen_points([]).shape == (0, 2)


def test_close_frees_the_figure():
    lab = AskHumanLab("u_trap", trigger="lookahead")
    number = lab.fig.number
    lab.close()
    assert not plt.fignum_exists(number)
