"""Tests of lmcore.labs.widgets, headless: Agg backend, slider values set in code, mouse drags
synthesised as matplotlib events (design/notebooks.md, "Dragging can be tested without a
browser").

The wall scenario's facts used below come from ``lmcore run data/scenarios/wall.json``: the
robot starts at (20, 10), the wall spans x in [5, 35] at y in [25, 25.5], the goal is (20, 38);
it gets stuck at step 108 and the DBF fires at step 98 (Methods I and II never fire).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # before pyplot: the ipympl backend warns under -W error

import html
import json

from matplotlib.artist import Artist
from matplotlib.backend_bases import MouseEvent
import matplotlib.pyplot as plt
import numpy as np
import pytest

from lmcore.labs.plotting import aoi_edge
from lmcore.predictors import predictors
from lmcore.scenarios.scenario import bundled_scenarios, data_dir, load_scenario
from lmcore.labs.widgets import (
    EpisodePlayer,
    Explorer,
    ForceFieldLab,
    obstacle_distance,
    translate_obstacle,
)
from lmcore.labs.widgets import explorer as explorer_module
from lmcore.labs.widgets.blit import blit_box
from lmcore.method.world import Circle, Polygon, Rectangle, Segment

WALL_CENTRE = (20.0, 25.25)  # the middle of the wall's 0.5 m thickness


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")  # pyplot keeps figures alive; more than 20 would warn


@pytest.fixture
def explorer():
    ex = Explorer("wall")
    assert ex.last_error is None, ex.message
    return ex


def _event(name, fig, ax, xy, button=1):
    x, y = ax.transData.transform(xy)
    return MouseEvent(name, fig.canvas, x, y, button=button)


def drag(lab, start, end, steps=3):
    """Press at ``start``, move in ``steps`` motions to ``end``, release (data coordinates).

    Returns
    -------
    (dx, dy) : the displacement in metres the lab was shown. Mouse events carry whole
    pixels (matplotlib rounds ``x`` and ``y`` to int), so it differs from ``end - start`` by
    up to a pixel (about 0.09 m on the explorer's 40 m map).
    """
    fig, ax = lab.fig, lab.ax
    if not getattr(fig, "_drawn_for_tests", False):
        fig.canvas.draw()  # aspect='equal': the axes box is final only after a draw
        fig._drawn_for_tests = True
    process = fig.canvas.callbacks.process
    press = _event("button_press_event", fig, ax, start)
    process("button_press_event", press)
    for k in range(1, steps + 1):
        xy = np.asarray(start) + (np.asarray(end) - np.asarray(start)) * k / steps
        process("motion_notify_event", _event("motion_notify_event", fig, ax, tuple(xy)))
    release = _event("button_release_event", fig, ax, end)
    process("button_release_event", release)
    inverse = ax.transData.inverted()
    return tuple(inverse.transform((release.x, release.y)) - inverse.transform((press.x, press.y)))


SNAP = 0.005 + 1e-9  # drags are rounded to whole centimetres


def own_transform(artist):
    """The transform set on the artist (a patch adds its own geometry transform on top)."""
    return Artist.get_transform(artist)


def text(status_widget) -> str:
    return html.unescape(status_widget.value)


def assert_unchanged(ex, scenario, episode):
    """A refused request leaves the scene, the episode and the artists as they were."""
    assert ex.to_scenario() == scenario
    assert ex.episode is episode
    assert ex.drag.active is None
    for patch in ex.view.obstacle_patches:
        assert own_transform(patch) is ex.ax.transData  # snapped back
    assert ex.last_error is None


# --------------------------------------------------------------------------- geometry helpers
def test_translate_obstacle_moves_every_shape_type():
    assert translate_obstacle(Rectangle((5, 25), (35, 25.5)), 12, -1) == Rectangle(
        (17, 24), (47, 24.5))
    assert translate_obstacle(Circle((1, 2), 0.5), 0.1, 0.2) == Circle((1.1, 2.2), 0.5)
    assert translate_obstacle(Polygon(((0, 0), (1, 0), (0, 1))), 2, 3) == Polygon(
        ((2, 3), (3, 3), (2, 4)))
    assert translate_obstacle(Segment((0, 0), (4, 0), 0.2), 1, 1) == Segment((1, 1), (5, 1), 0.2)


def test_obstacle_distance_hand_computed():
    # rectangle [0, 2] x [0, 1]: inside 0; from (5, 5): hypot(5 - 2, 5 - 1) = hypot(3, 4) = 5
    r = Rectangle((0, 0), (2, 1))
    assert obstacle_distance(r, 1, 0.5) == 0.0
    assert obstacle_distance(r, 5, 5) == pytest.approx(5.0)
    # circle radius 1 at the origin: from (3, 4) the centre is 5 away, the rim 4
    assert obstacle_distance(Circle((0, 0), 1), 3, 4) == pytest.approx(4.0)
    # segment (0,0)-(4,0), thickness 0.2: from (2, 1) the line is 1 away, the skin 0.9
    assert obstacle_distance(Segment((0, 0), (4, 0), 0.2), 2, 1) == pytest.approx(0.9)
    # triangle (0,0), (2,0), (0,2): (0.5, 0.5) inside; (-1, 1) is 1 from the edge x = 0
    tri = Polygon(((0, 0), (2, 0), (0, 2)))
    assert obstacle_distance(tri, 0.5, 0.5) == 0.0
    assert obstacle_distance(tri, -1, 1) == pytest.approx(1.0)


# --------------------------------------------------------------------------- the explorer
def test_explorer_opens_the_wall_with_its_readout(explorer):
    ep = explorer.episode
    assert (ep.outcome, ep.stuck_step) == ("stuck", 108)
    assert ep.predictions["dbf"].step == 98
    readout = text(explorer.readout)
    assert "stuck at step 108" in readout and "step 98" in readout
    assert "no alarm" in readout  # Methods I and II
    assert "(20.00, 21.84) m" in readout  # X_lm
    summary = explorer.summary()
    assert summary.splitlines()[0] == "outcome: stuck at step 108 (reversal)"
    assert explorer.step_slider.value == 98  # the alarm step is inspected first
    assert explorer.message_level == "info"
    assert explorer.dropdown.value == "wall"
    assert explorer.filename.value == "wall_edited.json"
    # the controls of docs/lab_api.md, all reporting on release only
    # (and a threshold for every other registered predictor with a score: the look-ahead's
    # and the hazard's, tests/test_explorer_ours.py)
    scored = {f"{s.name}_threshold" for s in predictors()
              if s.name != "dbf" and s.score is not None and s.threshold is not None}
    assert set(explorer.sliders) == {"gamma", "xi", "eta", "rho0", "fov_deg", "rays",
                                     "max_turn_deg", "step"} | scored
    assert explorer.vehicle.value == "unicycle"  # what wall.json drives
    assert not any(s.continuous_update for s in explorer.sliders.values())


@pytest.mark.parametrize("name, value, attr", [
    ("gamma", 0.95, lambda s: s.dbf.gamma),
    ("xi", 2.0, lambda s: s.apf.xi),
    ("eta", 100.0, lambda s: s.apf.eta),
    ("rho0", 6.0, lambda s: s.lidar.range),
    ("fov_deg", 120.0, lambda s: s.lidar.fov_deg),
    ("rays", 91, lambda s: s.lidar.n_rays),
    ("max_turn_deg", 10.0, lambda s: s.vehicle.max_turn_deg),
])
def test_each_slider_resimulates(explorer, name, value, attr):
    before_ep, before_readout = explorer.episode, explorer.readout.value
    explorer.sliders[name].value = value
    assert explorer.last_error is None, explorer.message
    assert attr(explorer.to_scenario()) == pytest.approx(value)
    assert explorer.episode is not before_ep
    if name == "gamma":
        # a higher threshold: the alarm comes later, at a higher belief
        alarm = explorer.episode.predictions["dbf"]
        assert alarm.step > 98 and alarm.belief >= 0.95
    if name != "max_turn_deg":  # on the wall's axis the unicycle never turns: same outcome
        assert explorer.readout.value != before_readout


def test_gamma_one_is_valid_and_explained(explorer):
    explorer.sliders["gamma"].value = 1.0
    assert explorer.last_error is None
    assert explorer.to_scenario().dbf.gamma == 1.0
    assert explorer.message_level == "warning" and "gamma = 1" in explorer.message
    alarm = explorer.episode.predictions["dbf"]
    assert alarm is None or alarm.belief == 1.0  # the alarm needs belief 1 exactly
    assert ("no alarm" in text(explorer.readout)) == (alarm is None)


def test_two_rays_is_valid_and_explained(explorer):
    explorer.sliders["rays"].value = 2
    assert explorer.last_error is None
    assert explorer.to_scenario().lidar.n_rays == 2
    assert "rays = 2" in explorer.message
    assert len(explorer.episode.records[0].ranges) == 2
    assert explorer.episode.outcome in text(explorer.readout) or "goal" in text(explorer.readout)


def test_dragging_the_wall_aside_lets_the_robot_reach_the_goal(explorer):
    ep0, readout0 = explorer.episode, explorer.readout.value
    traj0 = ep0.positions()
    dx, dy = drag(explorer, WALL_CENTRE, (WALL_CENTRE[0] + 18.0, WALL_CENTRE[1]))
    assert dx == pytest.approx(18.0, abs=0.1) and dy == pytest.approx(0.0, abs=0.1)
    assert explorer.last_error is None, explorer.message
    wall = explorer.to_scenario().obstacles[0]
    # moved by the dragged amount
    assert wall.min == pytest.approx((5.0 + dx, 25.0 + dy), abs=SNAP)
    assert wall.max == pytest.approx((35.0 + dx, 25.5 + dy), abs=SNAP)
    assert explorer.episode is not ep0
    assert not np.array_equal(explorer.episode.positions()[: len(traj0)], traj0)
    assert explorer.episode.outcome == "goal"
    assert explorer.readout.value != readout0
    assert "goal reached" in text(explorer.readout)
    # the patch sits where the new obstacle is, without a drag offset
    patch = explorer.view.obstacle_patches[0]
    assert patch.get_xy() == pytest.approx(wall.min)
    assert own_transform(patch) is explorer.ax.transData


def test_dragging_the_wall_a_little_keeps_it_in_the_way(explorer):
    dx, dy = drag(explorer, WALL_CENTRE, (WALL_CENTRE[0] - 12.0, WALL_CENTRE[1]))
    ep = explorer.episode
    assert explorer.to_scenario().obstacles[0].min == pytest.approx((5.0 + dx, 25.0 + dy),
                                                                    abs=SNAP)
    assert ep.outcome == "stuck"  # the wall still spans x = 20
    assert ep.predictions["dbf"] is not None


def test_motion_moves_only_the_dragged_artist_and_simulates_nothing(explorer):
    fig, ax = explorer.fig, explorer.ax
    fig.canvas.draw()
    ep0 = explorer.episode
    process = fig.canvas.callbacks.process
    press = _event("button_press_event", fig, ax, WALL_CENTRE)
    process("button_press_event", press)
    assert explorer.drag.active.key == ("obstacle", 0)  # the lock
    patch = explorer.view.obstacle_patches[0]
    assert patch.get_animated() and explorer.drag._background is not None  # blitting
    motion = _event("motion_notify_event", fig, ax, (25.0, 25.25))
    process("motion_notify_event", motion)
    assert explorer.episode is ep0  # no re-simulation during motion
    # the patch is drawn shifted by the mouse's displacement (whole pixels), about 5 m
    moved = own_transform(explorer.view.obstacle_patches[0]).transform((0.0, 0.0))
    shift = np.subtract((motion.x, motion.y), (press.x, press.y))
    assert moved - ax.transData.transform((0.0, 0.0)) == pytest.approx(shift, abs=0.01)
    start_xy = explorer.view.start_artist.get_xydata()
    assert own_transform(explorer.view.start_artist) is ax.transData  # unmoved
    process("button_release_event", _event("button_release_event", fig, ax, (25.0, 25.25)))
    assert explorer.drag.active is None
    # the patches are among the explorer's changing artists (FigureBlitter): animated before
    # and after the drag, which gives the dragged artist its own setting back
    assert all(p.get_animated() for p in explorer.view.obstacle_patches)
    assert explorer.episode is not ep0
    assert np.array_equal(explorer.view.start_artist.get_xydata(), start_xy)


def test_a_click_without_motion_does_not_resimulate(explorer):
    ep0 = explorer.episode
    drag(explorer, WALL_CENTRE, WALL_CENTRE, steps=1)
    assert explorer.episode is ep0


def test_press_on_empty_ground_drags_nothing(explorer):
    ep0, s0 = explorer.episode, explorer.to_scenario()
    drag(explorer, (35.0, 5.0), (30.0, 8.0))
    assert explorer.episode is ep0 and explorer.to_scenario() == s0


@pytest.mark.parametrize("target, dy, word", [
    ("start", 10.0 - 25.25, "the start"),   # wall centre onto the start (20, 10)
    ("goal", 38.0 - 25.25, "the goal"),     # wall centre onto the goal (20, 38)
    ("vehicle", 19.8 - 25.25, "the vehicle"),  # the robot at the inspected step 98, (20, 19.8)
])
def test_obstacle_dropped_on_start_goal_or_vehicle_is_refused(explorer, target, dy, word):
    s0, ep0 = explorer.to_scenario(), explorer.episode
    drag(explorer, WALL_CENTRE, (WALL_CENTRE[0], WALL_CENTRE[1] + dy))
    assert explorer.message_level == "error"
    assert "Refused" in explorer.message and word in explorer.message
    assert "snapped back" in explorer.message
    assert text(explorer.status).startswith("Refused") or "Refused" in text(explorer.status)
    assert_unchanged(explorer, s0, ep0)


def test_obstacle_dragged_entirely_off_the_map_is_refused(explorer):
    s0, ep0 = explorer.to_scenario(), explorer.episode
    assert explorer.move_obstacle(0, 0.0, 20.0) is False  # y 45..45.5: above the 40 m map
    assert "outside the map" in explorer.message
    assert_unchanged(explorer, s0, ep0)


@pytest.mark.parametrize("which", ["start", "goal"])
def test_start_or_goal_dragged_into_the_wall_is_refused(explorer, which):
    s0, ep0 = explorer.to_scenario(), explorer.episode
    origin = tuple(getattr(s0, which))
    drag(explorer, origin, WALL_CENTRE)
    assert "Refused" in explorer.message
    assert f"the {which} would be inside obstacle 0" in explorer.message
    assert_unchanged(explorer, s0, ep0)
    artist = getattr(explorer.view, f"{which}_artist")
    assert tuple(artist.get_xydata()[0]) == origin


@pytest.mark.parametrize("which", ["start", "goal"])
def test_start_or_goal_dragged_off_the_map_is_refused(explorer, which):
    s0, ep0 = explorer.to_scenario(), explorer.episode
    origin = tuple(getattr(s0, which))
    drag(explorer, origin, (44.0, origin[1]))  # x = 44 m: right of the 40 m map, in the figure
    assert f"the {which} would be off the map" in explorer.message
    assert_unchanged(explorer, s0, ep0)


def test_goal_onto_the_start_is_refused(explorer):
    s0, ep0 = explorer.to_scenario(), explorer.episode
    assert explorer.move_goal(20.0, 10.05) is False  # within one step (0.1 m) of the start
    assert "one step" in explorer.message
    assert_unchanged(explorer, s0, ep0)


def test_dragging_the_start_and_the_goal(explorer):
    ep0 = explorer.episode
    dx, dy = drag(explorer, (20.0, 10.0), (8.0, 12.0))
    assert explorer.last_error is None, explorer.message
    start = (20.0 + dx, 10.0 + dy)
    assert explorer.to_scenario().start == pytest.approx(start, abs=SNAP)
    assert explorer.episode is not ep0
    assert explorer.episode.records[0].position == pytest.approx(start, abs=SNAP)
    ep1 = explorer.episode
    dx, dy = drag(explorer, (20.0, 38.0), (3.0, 36.0))
    assert explorer.to_scenario().goal == pytest.approx((20.0 + dx, 38.0 + dy), abs=SNAP)
    assert explorer.episode is not ep1
    # from (8, 12) to (3, 36) the wall (x >= 5) is skirted
    assert explorer.episode.outcome == "goal"


def test_programmatic_moves(explorer):
    assert explorer.move_obstacle(0, 12.0, 0.0) is True
    assert explorer.to_scenario().obstacles[0] == Rectangle((17.0, 25.0), (47.0, 25.5))
    assert explorer.episode.outcome == "stuck"
    assert explorer.move_obstacle(0, 6.0, 0.0) is True  # 18 m in all
    assert explorer.episode.outcome == "goal"
    assert explorer.move_obstacle(3, 1.0, 0.0) is False
    assert "no obstacle 3" in explorer.message


def test_step_slider_moves_the_vehicle_and_the_cursor(explorer):
    explorer.step_slider.value = 50
    assert explorer.view.vehicle.get_xydata()[0] == pytest.approx(
        explorer.episode.records[50].position)
    assert explorer.view.cursor.get_xdata()[0] == 50
    assert explorer.show_step(10_000) == explorer.episode.steps  # clamped
    # no hypothesis at step 50 (it starts when the wall comes into view): areas hidden
    explorer.show_step(50)
    assert not explorer.view.x_lm.get_visible()
    explorer.show_step(98)
    assert explorer.view.x_lm.get_visible()
    assert explorer.view.x_lm.get_xydata()[0] == pytest.approx((20.0, 21.84), abs=0.005)


def test_save_and_load_round_trip(explorer, tmp_path):
    drag(explorer, WALL_CENTRE, (WALL_CENTRE[0] + 7.0, WALL_CENTRE[1] - 2.0))
    explorer.sliders["gamma"].value = 0.9
    edited = explorer.to_scenario()
    path = explorer.save(tmp_path / "edited.json")
    assert path == tmp_path / "edited.json" and path.is_file()
    assert "saved" in explorer.message
    assert explorer.load(path) is True
    assert explorer.to_scenario() == edited
    assert load_scenario(path) == edited
    assert explorer.sliders["gamma"].value == pytest.approx(0.9)
    assert explorer.dropdown.value == str(path.resolve())


def test_snapshot_is_a_png_of_the_explorer(explorer):
    # notebook 06 shows it for static pages; a broken import in it once showed only in a browser
    png = explorer.snapshot("wall", dpi=40)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    w_in, h_in = explorer.fig.get_size_inches()
    assert (width, height) == (round(w_in * 40), round(h_in * 40))  # the figure's inches x dpi


def test_save_button_writes_the_file_named(explorer, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    explorer.save_button.click()  # default name, in the current directory
    assert (tmp_path / "wall_edited.json").is_file()
    explorer.filename.value = "second"  # .json is added
    explorer.save_button.click()
    assert (tmp_path / "second.json").is_file()
    assert load_scenario(tmp_path / "second.json") == explorer.to_scenario()


@pytest.mark.parametrize("name", ["wall.json", "brand_new.json"])
def test_save_refuses_the_bundled_folder(explorer, name):
    target = data_dir() / "scenarios" / name
    before = target.read_bytes() if target.exists() else None
    explorer.move_obstacle(0, 18.0, 0.0)
    assert explorer.save(target) is None
    assert "data folder" in explorer.message and explorer.message_level == "error"
    assert (target.read_bytes() if target.exists() else None) == before


def test_save_refuses_an_empty_name_and_a_missing_folder(explorer, tmp_path):
    explorer.filename.value = "  "
    explorer.save_button.click()
    assert "give a file name" in explorer.message
    assert explorer.save(tmp_path / "no" / "such" / "x.json") is None
    assert "does not exist" in explorer.message


@pytest.mark.parametrize("content, expected", [
    ("{ not json", "invalid JSON at line 1"),
    (None, "predictor.gamma"),  # a valid file with gamma = 2
])
def test_a_scenario_that_fails_to_load_is_reported(explorer, tmp_path, content, expected):
    path = tmp_path / "bad.json"
    if content is None:
        data = json.loads(bundled_scenarios()["wall"].read_text())
        data["predictor"]["gamma"] = 2.0
        content = json.dumps(data)
    path.write_text(content)
    s0, ep0 = explorer.to_scenario(), explorer.episode
    assert explorer.load(path) is False
    assert expected in explorer.message and explorer.message_level == "error"
    assert expected in text(explorer.status)
    assert explorer.to_scenario() == s0 and explorer.episode is ep0


def test_unknown_name_falls_back_to_the_wall():
    ex = Explorer("no_such_scenario")
    assert "no bundled scenario named 'no_such_scenario'" in ex.message
    assert "showing 'wall' instead" in ex.message
    assert ex.to_scenario().name == "wall" and ex.episode.stuck_step == 108


def test_dropdown_loads_a_bundled_scenario(explorer):
    explorer.dropdown.value = "hallway"
    assert explorer.last_error is None, explorer.message
    assert explorer.to_scenario().name == "hallway"
    assert explorer.episode.stuck_step == 63
    assert explorer.filename.value == "hallway_edited.json"
    assert "stuck at step 63" in text(explorer.readout)


def test_ros_map_scenario_drags_start(explorer):
    explorer.dropdown.value = "office"
    s = explorer.to_scenario()
    assert s.obstacles == [] and explorer.view.base_image.get_visible()
    ep0 = explorer.episode
    start = tuple(s.start)
    drag(explorer, start, (start[0] - 1.0, start[1]))
    assert explorer.last_error is None, explorer.message
    assert explorer.episode is not ep0 or "Refused" in explorer.message


def test_circle_drag_in_open_field(explorer):
    explorer.dropdown.value = "open_field"
    c = explorer.to_scenario().obstacles[0]  # Circle((14, 14), 1.5)
    dx, dy = drag(explorer, c.center, (c.center[0] + 3.0, c.center[1] - 2.0))
    assert explorer.to_scenario().obstacles[0].center == pytest.approx(
        (14.0 + dx, 14.0 + dy), abs=SNAP)


def test_callback_exception_goes_to_the_status(explorer, monkeypatch):
    s0, ep0 = explorer.to_scenario(), explorer.episode

    def broken(*args, **kwargs):
        raise RuntimeError("simulator exploded\nsecond line")

    monkeypatch.setattr(explorer_module, "run_scenario", broken)
    explorer.sliders["xi"].value = 2.0  # must not raise
    assert "RuntimeError: simulator exploded" in explorer.message
    assert "second line" not in explorer.message  # one line
    assert 'color:#c62828' in explorer.status.value  # red
    assert isinstance(explorer.last_error, RuntimeError)
    assert explorer.to_scenario() == s0 and explorer.episode is ep0
    drag(explorer, WALL_CENTRE, (30.0, 25.25))  # a drag too: no exception escapes
    assert explorer.to_scenario() == s0 and explorer.drag.active is None


# --------------------------------------------------------------------------- blitting
def pixels(canvas) -> np.ndarray:
    return np.asarray(canvas.buffer_rgba()).copy()


def assert_same_picture(shown, full):
    """The blitted buffer against a full redraw of the same state.

    The blit draws the same artists, in the order of a full draw, over the very pixels a
    full draw puts under them, so the two are expected to be equal byte for byte (and are,
    with matplotlib 3.11). A sliver is tolerated all the same, at most 1 pixel in 10 000
    off by at most a quarter of the range: antialiased edge pixels where a tick mark meets
    a clipped artist could come out in another order with another rasteriser, invisibly,
    while a missing or misplaced artist changes thousands of pixels.
    """
    assert shown.shape == full.shape
    diff = np.abs(shown.astype(int) - full.astype(int)).max(axis=2)
    assert np.mean(diff > 0) <= 1e-4 and diff.max() <= 64, (
        f"{np.sum(diff > 0)} pixels differ, by up to {diff.max()}")


@pytest.fixture
def idle_draws(explorer):
    """Record draw_idle instead of drawing at once (as an interactive canvas defers it)."""
    calls = []
    explorer.fig.canvas.draw_idle = lambda *args, **kwargs: calls.append(1)
    return calls


@pytest.mark.parametrize("end", [
    (WALL_CENTRE[0] + 0.3, WALL_CENTRE[1]),  # the bench's drag: the episode barely changes
    (WALL_CENTRE[0] + 5.0, WALL_CENTRE[1] + 5.0),  # a longer episode: the time axis moves
    (WALL_CENTRE[0] + 18.0, WALL_CENTRE[1]),  # the goal is reached: no hypothesis at all
])
def test_a_drop_is_blitted_and_looks_like_a_full_redraw(explorer, idle_draws, end):
    canvas = explorer.fig.canvas
    xlim = explorer.ax_belief.get_xlim()
    drag(explorer, WALL_CENTRE, end)
    assert explorer.last_error is None, explorer.message
    assert idle_draws == []  # answered by the blit alone
    if end[1] != WALL_CENTRE[1]:
        assert explorer.ax_belief.get_xlim() != xlim  # the time axis was redrawn (refit)
    shown = pixels(canvas)
    canvas.draw()  # the same state, drawn in full
    # the blit draws every changing artist, so equal pictures also say the full draw (the
    # fixed parts, then the changing artists from the draw_event) left none out
    assert_same_picture(shown, pixels(canvas))
    assert explorer.frame.valid()  # the full draw saved the fixed parts again


def test_refused_drops_and_other_scenarios_are_blitted_right(explorer, idle_draws):
    canvas = explorer.fig.canvas
    drag(explorer, WALL_CENTRE, (WALL_CENTRE[0], 10.0))  # onto the start: refused
    assert "Refused" in explorer.message and idle_draws == []
    shown = pixels(canvas)
    canvas.draw()
    assert_same_picture(shown, pixels(canvas))
    for name in ("office", "open_field"):  # a ROS map under everything; circles
        explorer.dropdown.value = name
        canvas.draw()  # a new map, a new layout: the browser's full draw
        idle_draws.clear()  # (loading asked for it)
        s = explorer.to_scenario()
        start = tuple(s.start)
        drag(explorer, start, (start[0] + 0.5, start[1] + 0.3))
        assert explorer.last_error is None, explorer.message
        assert idle_draws == []
        shown = pixels(canvas)
        canvas.draw()
        assert_same_picture(shown, pixels(canvas))


def test_after_a_zoom_the_press_draws_in_full_once(explorer, idle_draws):
    fig, canvas = explorer.fig, explorer.fig.canvas
    canvas.draw()
    fig._drawn_for_tests = True  # (see drag)
    explorer.ax.set_xlim(5, 35)  # what the toolbar's zoom does: the map's ticks change
    assert not explorer.frame.valid() and explorer.frame.blit() is False
    draws = []
    cid = canvas.mpl_connect("draw_event", lambda event: draws.append(1))
    drag(explorer, WALL_CENTRE, (WALL_CENTRE[0] + 2.0, WALL_CENTRE[1]))
    canvas.mpl_disconnect(cid)
    assert explorer.last_error is None, explorer.message
    assert draws == [1] and idle_draws == []  # the press saved the new ticks; the drop blits
    assert explorer.ax.get_xlim() == (5, 35)  # an edit keeps the user's zoom
    shown = pixels(canvas)
    canvas.draw()
    assert_same_picture(shown, pixels(canvas))


def test_motion_repaints_only_the_map(explorer):
    fig, ax, canvas = explorer.fig, explorer.ax, explorer.fig.canvas
    canvas.draw()
    before = pixels(canvas)
    process = canvas.callbacks.process
    process("button_press_event", _event("button_press_event", fig, ax, WALL_CENTRE))
    process("motion_notify_event", _event("motion_notify_event", fig, ax, (25.0, 28.0)))
    during = pixels(canvas)
    x0, y0, x1, y1 = np.round(blit_box(ax).extents).astype(int)
    height = during.shape[0]
    inside = np.zeros(during.shape[:2], bool)
    inside[height - y1:height - y0, x0:x1] = True
    changed = np.any(during != before, axis=2)
    assert changed[inside].any()  # the wall moved ...
    assert not changed[~inside].any()  # ... and nothing outside the map's box was touched
    process("button_release_event", _event("button_release_event", fig, ax, (25.0, 28.0)))


def test_a_drop_does_not_trigger_pyplot_auto_redraw(explorer):
    fig = explorer.fig
    fig.canvas.draw()
    fig._drawn_for_tests = True  # (see drag)
    calls = []
    fig.stale_callback = lambda artist, value: calls.append(value)
    drag(explorer, WALL_CENTRE, (WALL_CENTRE[0] + 1.0, WALL_CENTRE[1]))
    assert calls == []  # in a notebook each call would be a full redraw after the blit
    assert fig.stale_callback is not None  # given back after the drop
    explorer.sliders["xi"].value = 2.0  # other changes still reach it
    assert calls


def test_a_press_after_a_step_change_refits_instead_of_drawing(explorer):
    fig, canvas = explorer.fig, explorer.fig.canvas
    canvas.draw()
    fig._drawn_for_tests = True  # (see drag)
    explorer.ax_belief.set_xlim(40, 113)  # as the step slider does for an early step
    draws = []
    cid = canvas.mpl_connect("draw_event", lambda event: draws.append(1))
    drag(explorer, WALL_CENTRE, (WALL_CENTRE[0] + 0.5, WALL_CENTRE[1]))
    canvas.mpl_disconnect(cid)
    assert draws == []  # the time axis was redrawn into the saved copy, no full draw
    shown = pixels(canvas)
    canvas.draw()
    assert_same_picture(shown, pixels(canvas))


def test_draw_without_rendering_keeps_the_saved_copy(explorer, idle_draws):
    fig, canvas = explorer.fig, explorer.fig.canvas
    canvas.draw()
    fig._drawn_for_tests = True  # (see drag)
    fig.draw_without_rendering()  # emits draw_event on this canvas, with nothing drawn
    assert explorer.frame.valid()
    drag(explorer, WALL_CENTRE, (WALL_CENTRE[0] + 0.5, WALL_CENTRE[1]))
    assert idle_draws == []
    shown = pixels(canvas)
    canvas.draw()
    assert_same_picture(shown, pixels(canvas))


def test_unchanged_titles_come_from_the_pixel_cache(monkeypatch):
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    from lmcore.labs.widgets import FigureBlitter

    fig = Figure(figsize=(4, 3), dpi=72)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_title("a title that changes", fontsize=9, pad=12)  # clear of the axes' box
    frame = FigureBlitter(fig, [ax])
    fig.canvas.draw()
    drawn = []
    draw = Text.draw
    monkeypatch.setattr(Text, "draw", lambda self, renderer: (drawn.append(self),
                                                              draw(self, renderer))[1])
    assert frame.blit()  # the state the full draw showed: the title's pixels, not a draw
    assert ax.title not in drawn
    shown = pixels(fig.canvas)
    fig.canvas.draw()
    assert_same_picture(shown, pixels(fig.canvas))
    drawn.clear()
    ax.set_title("another title", fontsize=9, pad=12)  # reads otherwise: drawn again
    assert frame.blit()
    assert ax.title in drawn
    shown = pixels(fig.canvas)
    fig.canvas.draw()
    assert_same_picture(shown, pixels(fig.canvas))


def test_a_drop_draws_no_title_and_the_caption_names_the_step(explorer, idle_draws,
                                                              monkeypatch):
    from matplotlib.text import Text

    explorer.fig.canvas.draw()
    explorer.fig._drawn_for_tests = True  # (see drag)
    drawn = []
    draw = Text.draw
    monkeypatch.setattr(Text, "draw", lambda self, renderer: (drawn.append(self.get_text()),
                                                              draw(self, renderer))[1])
    drag(explorer, WALL_CENTRE, (WALL_CENTRE[0] + 1.0, WALL_CENTRE[1]))
    assert idle_draws == []  # answered by a blit
    titles = {explorer.ax.get_title(), explorer.ax_belief.get_title()}
    assert not titles & set(drawn)  # the titles are fixed parts, drawn with the ticks
    t = explorer.step_slider.value
    assert f"step {t} of {explorer.episode.steps}" in explorer.caption.value
    assert "bel_LM" in explorer.caption.value
    explorer.step_slider.value = max(t - 3, 0)
    assert f"step {max(t - 3, 0)} of" in explorer.caption.value


def test_savefig_shows_the_changing_artists(explorer, tmp_path):
    import matplotlib.image as mimage

    canvas = explorer.fig.canvas
    canvas.draw()
    shown = pixels(canvas)
    path = tmp_path / "explorer.png"
    explorer.fig.savefig(path, dpi=explorer.fig.dpi)  # matplotlib draws animated artists
    saved = np.round(mimage.imread(path) * 255).astype(np.uint8)
    assert_same_picture(saved, shown)
    assert explorer.frame.valid()  # saving did not spoil the saved fixed parts
    explorer.fig.savefig(tmp_path / "small.png", dpi=40)  # another renderer for a while
    explorer.fig._drawn_for_tests = True  # (see drag)
    drag(explorer, WALL_CENTRE, (WALL_CENTRE[0] + 0.5, WALL_CENTRE[1]))
    assert explorer.last_error is None, explorer.message
    shown = pixels(canvas)
    canvas.draw()
    assert_same_picture(shown, pixels(canvas))


def test_aoi_edge_hand_computed():
    # a 3 x 4 block in a 5 x 6 raster: its 10 border cells are the edge, the 2 inner not
    aoi = np.zeros((5, 6), bool)
    aoi[1:4, 1:5] = True
    edge = aoi_edge(aoi)
    assert edge.sum() == 3 * 4 - 2
    assert not edge[2, 2] and not edge[2, 3] and edge[1, 1] and edge[3, 4]
    assert not (edge & ~aoi).any()
    # cells on the raster's own border count as edge (nothing is known beyond them)
    assert aoi_edge(np.ones((3, 3), bool)).sum() == 8


# --------------------------------------------------------------------------- the other labs
@pytest.fixture
def wall():
    return load_scenario(bundled_scenarios()["wall"])


def test_force_field_lab(wall):
    lab = ForceFieldLab(wall, obstacle=0)
    assert lab.last_error is None, lab.message
    assert set(lab.sliders) == {"xi", "eta", "rho0", "step"}
    assert lab.episode.stuck_step == 108
    u0 = np.ma.filled(lab.field.U, np.nan).copy()
    # the field points up (towards the goal) far below the wall: at the lattice point
    # nearest (20, 3) F_tot is F_att = xi (X_g - X), straight up
    assert np.nanmax(np.abs(u0)) <= 1.0 + 1e-12
    ep0 = lab.episode
    dx, dy = drag(lab, WALL_CENTRE, (38.0, 25.25))
    assert lab.last_error is None, lab.message
    assert lab.to_scenario().obstacles[0].min == pytest.approx((5.0 + dx, 25.0 + dy), abs=SNAP)
    assert lab.episode is not ep0 and lab.episode.outcome == "goal"
    assert not np.array_equal(np.ma.filled(lab.field.U, np.nan), u0, equal_nan=True)
    lab.sliders["step"].value = 20
    assert lab.view.vehicle.get_xydata()[0] == pytest.approx(lab.episode.records[20].position)
    ep1 = lab.episode
    lab.sliders["eta"].value = 20.0
    assert lab.episode is not ep1 and lab.to_scenario().apf.eta == pytest.approx(20.0)
    # hostile: the obstacle onto the start
    s1, ep2 = lab.to_scenario(), lab.episode
    assert lab.move_obstacle(0, -3.0 - 15.0, 10.0 - 25.25) is False
    assert "the start" in lab.message
    assert lab.to_scenario() == s1 and lab.episode is ep2


def test_episode_player(wall):
    player = EpisodePlayer(wall)
    assert player.last_error is None, player.message
    assert player.slider.value == 98 and not player.slider.continuous_update
    assert player.show_step(50) == 50
    assert player.view.vehicle.get_xydata()[0] == pytest.approx(
        player.episode.records[50].position)
    player.play.value = 99  # the Play button drives the slider (a Python-side link)
    assert player.slider.value == 99
    assert player.view.x_lm.get_visible()
    assert len(player.view.hits.get_offsets()) == len(player.episode.records[99].points)
    assert player.show_step(-5) == 0


def test_episode_player_layers(wall):
    player = EpisodePlayer(wall, layers=("forces",))
    assert player.ax_belief is None and player.last_error is None
    player.show_step(3)
    with pytest.raises(ValueError, match="unknown layers"):
        EpisodePlayer(wall, layers=("scan", "sound"))


def test_the_vehicle_model_control_resimulates():
    # side_opening: the holonomic point (its file's model) flips its heading by more than
    # 60 deg 85 times; the unicycle never turns by more than max_turn_deg a step
    ex = Explorer("side_opening")
    assert ex.vehicle.value == "holonomic"
    ex.vehicle.value = "unicycle"
    assert ex.last_error is None, ex.message
    assert ex.to_scenario().vehicle.model == "unicycle"
    ex.sliders["max_turn_deg"].value = 15.0
    headings = np.array([r.heading for r in ex.episode.records])
    turns = np.abs(np.remainder(np.diff(headings) + np.pi, 2 * np.pi) - np.pi)
    assert ex.to_scenario().vehicle.max_turn_deg == 15.0
    assert turns.max() <= np.radians(15.0) + 1e-12


# ---------------------------------------------------------------------------------------------
# No redraw loop: a figure shown as drawn is not stale (pyplot's post-execute hook, which
# ipykernel runs after every comm message, redraws every stale figure of an interactive session)
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("make", [
    lambda: Explorer("wall"),
    lambda: EpisodePlayer(load_scenario(bundled_scenarios()["wall"])),
    lambda: ForceFieldLab(load_scenario(bundled_scenarios()["open_field"])),
], ids=["explorer", "player", "forcefield"])
def test_a_drawn_figure_is_not_stale(make):
    # In JupyterLab the front end answers each draw_idle with a draw request, a comm
    # message; after it the hook asks again for every stale figure: a figure stale after
    # its own draw is drawn forever (the explorer did, ~5 times a second).
    lab = make()
    lab.fig.canvas.draw()
    assert not lab.fig.stale
    lab.fig.canvas.draw()  # the second draw takes the blitter's saved copy path
    assert not lab.fig.stale


def test_a_drag_and_its_drop_leave_the_figure_not_stale(explorer, idle_draws):
    fig, ax = explorer.fig, explorer.ax
    fig.canvas.draw()
    process = fig.canvas.callbacks.process
    process("button_press_event", _event("button_press_event", fig, ax, WALL_CENTRE))
    assert not fig.stale  # the background for the drag was made without a new draw request
    process("motion_notify_event", _event("motion_notify_event", fig, ax, (22.0, 25.25)))
    assert not fig.stale  # a motion is answered by a blit; no full draw is asked for
    process("button_release_event", _event("button_release_event", fig, ax, (22.0, 25.25)))
    assert explorer.to_scenario().obstacles[0] != load_scenario(
        bundled_scenarios()["wall"]).obstacles[0]
    assert not fig.stale and idle_draws == []  # the drop was blitted, nothing more is asked


def test_motions_during_a_slow_paint_are_not_painted_but_the_drop_is_exact(explorer):
    # Fake clock: each paint (blit) costs 0.1 s. A motion 0.05 s after a paint ended is not
    # painted (it would queue behind it in a notebook's kernel); one 0.15 s after is.
    fig, ax, drag = explorer.fig, explorer.ax, explorer.drag
    fig.canvas.draw()
    now = [100.0]
    drag.clock = lambda: now[0]
    blits = []
    real_blit = fig.canvas.blit

    def slow_blit(bbox=None):
        blits.append(now[0])
        now[0] += 0.1
        real_blit(bbox)
    fig.canvas.blit = slow_blit
    process = fig.canvas.callbacks.process
    process("button_press_event", _event("button_press_event", fig, ax, WALL_CENTRE))
    process("motion_notify_event", _event("motion_notify_event", fig, ax, (21.0, 25.25)))
    assert len(blits) == 1  # painted; it ended at 100.1, so nothing before 100.2 is painted
    now[0] += 0.05  # 100.15
    process("motion_notify_event", _event("motion_notify_event", fig, ax, (22.0, 25.25)))
    assert len(blits) == 1
    now[0] += 0.1  # 100.25
    process("motion_notify_event", _event("motion_notify_event", fig, ax, (23.0, 25.25)))
    assert len(blits) == 2
    release = _event("button_release_event", fig, ax, (24.0, 25.25))
    press_x = ax.transData.inverted().transform(ax.transData.transform(WALL_CENTRE))[0]
    process("button_release_event", release)
    dx = ax.transData.inverted().transform((release.x, release.y))[0] - press_x
    # the drop moved the wall by the whole drag (about 4 m, to the centimetre and the pixel)
    wall0 = load_scenario(bundled_scenarios()["wall"]).obstacles[0]
    assert explorer.to_scenario().obstacles[0].min[0] - wall0.min[0] == pytest.approx(dx, abs=0.1)


def test_drops_do_not_accumulate_artists_or_callbacks(explorer, idle_draws):
    # The growth a browser saw was the redraw loop; nothing else may grow with each drag
    # either: the axes' artists, the canvas' callbacks, the blitter's text cache.
    fig = explorer.fig

    def sizes():
        callbacks = sum(len(v) for v in fig.canvas.callbacks.callbacks.values())
        return (len(explorer.ax.get_children()), len(explorer.ax_belief.get_children()),
                len(fig.get_children()), callbacks)
    drag(explorer, WALL_CENTRE, (WALL_CENTRE[0] + 1.0, WALL_CENTRE[1]))
    before = sizes()
    for k in range(6):
        sign = -1 if k % 2 == 0 else 1
        centre = (WALL_CENTRE[0] + (1.0 if k % 2 == 0 else 0.0), WALL_CENTRE[1])
        drag(explorer, centre, (centre[0] + sign * 1.0, centre[1]))
    assert explorer.last_error is None, explorer.message
    assert sizes() == before
    assert len(explorer.frame._texts) <= explorer.frame.TEXT_CACHE


def test_the_belief_window_is_kept_while_the_episode_fits_it():
    from lmcore.labs.widgets.scene import _belief_window

    assert _belief_window((40, 113), None) == (40, 113)
    # the union (30, 123) is 93 <= 1.5 * 73 + 20 = 129.5 steps wide: kept
    assert _belief_window((40, 113), (30, 123)) == (30, 123)
    # the union (0, 203) is 203 > 129.5 wide: the episode's own window
    assert _belief_window((40, 113), (0, 203)) == (40, 113)
    # a window shifted by ten steps: the union (40, 123), 83 wide, holds both
    assert _belief_window((40, 113), (50, 123)) == (40, 123)
    assert _belief_window((40, 113), (40, 103)) == (40, 113)
    # a much shorter episode: (100, 113) needs 13, the union (40, 113) is 73 > 39.5
    assert _belief_window((100, 113), (40, 113)) == (100, 113)


def test_a_loaded_file_that_is_deleted_leaves_the_dropdown(explorer, tmp_path):
    # notebook 06 saves to a temporary folder and loads it back; once the folder is gone,
    # the next load must not keep listing the deleted file (issue 20, item 9)
    edited = explorer.to_scenario()
    path = explorer.save(tmp_path / "gone.json")
    assert explorer.load(path)
    assert str(path.resolve()) in [v for _label, v in explorer.dropdown.options]
    path.unlink()
    assert explorer.load(edited)
    assert all(not v.endswith("gone.json") for _label, v in explorer.dropdown.options)
    assert explorer.dropdown.value == "wall"
