"""The rule for eta from the map, and the warning when repulsion dominates (lmcore.scenarios.gains)."""

import importlib.util
import json
import math
from pathlib import Path
import re

from hypothesis import assume, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from lmcore.scenarios import gains
from lmcore.config import ApfParams, Lidar
from lmcore.analysis.experiment import run_scenario
from lmcore.scenarios.gains import (eta_for_map, moves_away, moving_away_warning, scan_push,
                          start_clearance, wall_push)
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario, scenario_from_dict
from lmcore.method.world import Circle, OccupancyGrid, Rectangle, Segment, empty_grid, rasterize
from lmcore.scenarios.rosmap import save_ros_map

ROOT = Path(__file__).resolve().parents[1]


def _lidar3():
    # 3 rays over 90 deg: -45, 0, +45 deg; rho0 = 2 m.
    return Lidar(fov_deg=90.0, n_rays=3, range=2.0)


def test_wall_push_by_hand():
    # c = 1: the middle ray hits at r = 1: (1/1 - 1/2) / 1^2 * cos 0 = 0.5; the two at 45 deg at
    # r = sqrt 2 = 1.41421 < 2: (0.70711 - 0.5) / 2 * 0.70711 = 0.073223 each. Sum 0.646447.
    assert wall_push(1.0, _lidar3()) == pytest.approx(0.646447, abs=1e-6)
    # c = 1.5: the side rays reach r = 2.1213 > rho0 and count nothing: (1/1.5 - 0.5) / 2.25 = 0.074074.
    assert wall_push(1.5, _lidar3()) == pytest.approx(0.074074, abs=1e-6)


def _wall_grid():
    # 10 m square, a wall whose near face is at y = 3 (the map's edges are no obstacle).
    return rasterize(empty_grid(10.0, 10.0, 0.05), [Rectangle((0.0, 3.0), (10.0, 3.5))])


def test_eta_rule_by_hand_wall_behind():
    # Start (5, 2), goal (5, 1): the first scan faces down and sees nothing, P_0 = 0; the
    # clearance is the wall 1 m above, c = 1 in [res/2, rho0/2] = [0.025, 1], W(1) = 0.646447;
    # A = xi min(|X_g - X_0|, rho0) = 1 * min(1, 2) = 1; eta = 1 / (2 * 0.646447) = 0.773460.
    # The robot drives straight down to the goal: no halving.
    grid = _wall_grid()
    assert start_clearance(grid, (5.0, 2.0), 2.0) == pytest.approx(1.0)
    assert scan_push(grid, (5.0, 2.0), (5.0, 1.0), _lidar3()) == 0.0
    choice = eta_for_map(grid, (5.0, 2.0), (5.0, 1.0), _lidar3())
    assert choice.attraction == 1.0 and choice.clearance == pytest.approx(1.0)
    assert choice.wall == pytest.approx(0.646447, abs=1e-6)
    assert choice.eta == choice.formula == pytest.approx(0.773460, abs=1e-6)
    assert choice.halvings == 0
    # xi doubles A and eta.
    twice = eta_for_map(grid, (5.0, 2.0), (5.0, 1.0), _lidar3(), ApfParams(xi=2.0))
    assert twice.eta == pytest.approx(2 * choice.eta)


def test_eta_rule_by_hand_wall_ahead():
    # Start (5, 2), goal (5, 5) beyond the wall: the first scan faces the wall squarely, so
    # P_0 = W(1) = 0.646447 (the middle ray's point 1 m away pushes 0.5, the side points at
    # sqrt 2 push (0.70711 - 0.5) / 2 = 0.103553 each, 0.073223 of it along y); A = min(3, 2) = 2;
    # eta = 2 / (2 * 0.646447) = 1.546918. The first step: pull 3 up, push 1.0 down: no halving.
    grid = _wall_grid()
    assert scan_push(grid, (5.0, 2.0), (5.0, 5.0), _lidar3()) == pytest.approx(0.646447, abs=1e-6)
    choice = eta_for_map(grid, (5.0, 2.0), (5.0, 5.0), _lidar3())
    assert choice.attraction == 2.0 and choice.halvings == 0
    assert choice.eta == pytest.approx(1.546918, abs=1e-6)


def test_eta_rule_by_hand_clearance_clipped():
    # In the open the clearance is rho0 = 2, clipped to rho0/2 = 1: eta = 2 / (2 W(1)) = 1.546918
    # (A = min(4, 2) = 2, P_0 = 0). Next to the wall, c is the true 0.2 m (no lower clip but
    # half a cell): W(0.2) = (5 - 0.5) / 0.04 + 2 (3.53553 - 0.5) / 0.08 * 0.70711
    # = 112.5 + 2 * 37.9442 * 0.70711 = 166.162.
    open_ = eta_for_map(empty_grid(10.0, 10.0), (5.0, 5.0), (5.0, 9.0), _lidar3())
    assert open_.clearance == 1.0 and open_.scan_push == 0.0
    assert open_.eta == pytest.approx(1.546918, abs=1e-6)
    near = eta_for_map(_wall_grid(), (5.0, 2.8), (5.0, 1.0), _lidar3())
    assert near.clearance == pytest.approx(0.2) and near.wall == pytest.approx(166.162, abs=1e-3)
    assert near.formula == pytest.approx(1.8 / (2 * 166.162), rel=1e-5)  # A = min(1.8, 2)


def test_bundled_scenarios_set_eta_so_the_rule_never_changes_them():
    for name, path in bundled_scenarios().items():
        assert "eta" in json.loads(path.read_text())["apf"], name


def test_blank_map_scenario_without_eta_keeps_the_default():
    s = scenario_from_dict({"version": 1, "map": {"width": 10, "height": 10},
                            "start": [1, 1], "goal": [8, 8]})
    assert s.apf.eta == ApfParams().eta == 10.0


def _office_without_eta():
    data = json.loads(bundled_scenarios()["office"].read_text())
    del data["apf"]["eta"]
    return scenario_from_dict(data, base_dir=bundled_scenarios()["office"].parent)


def test_office_map_rule():
    # The office start (10, 8.5) is 0.5 m below the corridor's upper wall: W(0.5) = 438.1 over
    # 181 rays of a 3 m LiDAR dominates the first scan's P_0 = 1.77; A = min(6.5, 3) = 3:
    # eta = 3 / (2 * 438.1) = 0.00342 (the scenario's hand-set 0.1 gives the same story).
    s = _office_without_eta()
    assert s.apf.eta == pytest.approx(0.003424, abs=1e-6)
    ep = run_scenario(s)
    # It drives towards the goal, into the alcove, and all three predictors fire there.
    assert moving_away_warning(s, ep) is None
    assert ep.outcome == "stuck" and all(a is not None for a in ep.predictions.values())


def _suggested(text: str) -> float:
    return float(re.search(r"--set apf\.eta=(\S+) ", text).group(1))


def test_warning_names_a_gain_that_works():
    s = load_scenario(bundled_scenarios()["office"])
    bad = s.with_changes(apf=ApfParams(xi=1.0, eta=10.0, step=0.05))
    text = moving_away_warning(bad, run_scenario(bad))
    assert text is not None and "\n" not in text
    assert "repulsion dominates; lower apf.eta (now 10)" in text and "sensor.range" in text
    # The suggestion, applied, no longer moves away.
    tried = bad.with_changes(apf=ApfParams(xi=1.0, eta=_suggested(text), step=0.05))
    assert _suggested(text) < 10.0 and moving_away_warning(tried, run_scenario(tried)) is None
    assert moving_away_warning(s, run_scenario(s)) is None


def _arena_grid() -> OccupancyGrid:
    """A map like the TurtleBot3 world: a hexagonal wall 5.6 m across, 3 x 3 pillars of
    0.15 m radius 1.1 m apart, unknown outside the wall (0.05 m cells, origin (-4, -4))."""
    corners = [(-2.8, 0.0), (-1.45, 2.55), (1.45, 2.55), (2.8, 0.0), (1.45, -2.55), (-1.45, -2.55)]
    walls = [Segment(a, b, 0.1) for a, b in zip(corners, corners[1:] + corners[:1])]
    pillars = [Circle((x, y), 0.15) for x in (-1.1, 0.0, 1.1) for y in (-1.1, 0.0, 1.1)]
    grid = rasterize(empty_grid(8.0, 8.0, 0.05, origin=(-4.0, -4.0)), walls + pillars)
    xs, ys = grid.cell_centers()
    outside = np.zeros(grid.shape, dtype=bool)
    for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1]):  # clockwise: left is out
        outside |= (bx - ax) * (ys - ay) - (by - ay) * (xs - ax) > 0.05
    return OccupancyGrid(grid.occupied & ~outside, 0.05, (-4.0, -4.0), unknown=outside)


def _arena(tmp_path) -> Path:
    """:func:`_arena_grid` written as a ROS map."""
    return save_ros_map(_arena_grid(), tmp_path / "arena.yaml")


ARENA = _arena_grid()


@settings(max_examples=25, deadline=None)
@given(x=st.floats(-2.2, 2.2), y=st.floats(-2.0, 2.0), gx=st.floats(-2.2, 2.2),
       gy=st.floats(-2.0, 2.0))
def test_rule_never_starts_away_from_the_goal(x, y, gx, gy):
    # Any start and goal in free space inside the arena (0.3 m apart at least): the rule's eta is
    # the formula (or the goal's cap, when smaller) halved, and its first steps end closer to the goal.
    start, goal = np.array([x, y]), np.array([gx, gy])
    assume(np.hypot(*(goal - start)) > 0.3)
    assume(not ARENA.is_occupied(start) and not ARENA.is_occupied(goal))
    assume(not ARENA.is_unknown(start) and not ARENA.is_unknown(goal))
    assume(start_clearance(ARENA, start, 5.0) > 0.1)
    lidar = Lidar()
    choice = eta_for_map(ARENA, start, goal, lidar)
    assert choice.formula == pytest.approx(
        choice.attraction / (gains.SAFETY * max(choice.scan_push, choice.wall)))
    assert choice.eta == min(choice.formula, choice.goal_cap) / 2 ** choice.halvings
    assert not moves_away(ARENA, start, goal, ApfParams(eta=choice.eta), lidar)


ARENA_STARTS = [(-2.0, -0.5), (-1.5, 0.0), (-0.5, -1.5), (0.5, -2.0)]


@pytest.mark.parametrize("start", ARENA_STARTS)
def test_arena_rule_starts_towards_the_goal(tmp_path, start):
    # With the default 5 m LiDAR the former rule (clearance clipped to [rho0/4, rho0/2]) gave
    # eta = 0.2 here and the robot turned back at step 1; the rule's eta now never moves away.
    s = scenario_from_dict({"version": 1, "map": {"ros_map": str(_arena(tmp_path))},
                            "start": list(start), "goal": [1.5, 1.5]})
    assert s.apf.eta < 0.02
    ep = run_scenario(s)
    assert moving_away_warning(s, ep) is None and ep.steps >= gains.WARNING_STEPS
    assert ep.outcome in ("goal", "stuck")  # pillars make real local minima; no collision


@pytest.mark.parametrize("start", ARENA_STARTS)
def test_arena_warning_suggestion_works_when_tried(tmp_path, start):
    s = scenario_from_dict({"version": 1, "map": {"ros_map": str(_arena(tmp_path))},
                            "start": list(start), "goal": [1.5, 1.5], "apf": {"eta": 0.2}})
    text = moving_away_warning(s, run_scenario(s))  # every one of these starts turns back
    assert text is not None
    tried = s.with_changes(apf=ApfParams(eta=_suggested(text)))
    assert moving_away_warning(tried, run_scenario(tried)) is None


def test_arena_old_failure_is_warned_and_fixed(tmp_path):
    # The lead's case: start (-2, -0.5) with eta = 0.2 turns back at once.
    s = scenario_from_dict({"version": 1, "map": {"ros_map": str(_arena(tmp_path))},
                            "start": [-2.0, -0.5], "goal": [1.5, 1.5], "apf": {"eta": 0.2}})
    text = moving_away_warning(s, run_scenario(s))
    assert text is not None and "(now 0.2)" in text and _suggested(text) < 0.2


def test_halvings_when_the_formula_turns_back(tmp_path, monkeypatch):
    # A margin of 1/500 instead of 2 makes the formula 1000 times too bold for the arena: the
    # rule halves it until the first steps approach; the value before the last halving did not.
    monkeypatch.setattr(gains, "SAFETY", 0.002)
    monkeypatch.setattr(gains, "goal_cap", lambda *args, **kwargs: math.inf)  # the formula alone
    s = scenario_from_dict({"version": 1, "map": {"ros_map": str(_arena(tmp_path))},
                            "start": [-2.0, -0.5], "goal": [1.5, 1.5]})
    choice = eta_for_map(s.grid, s.start, s.goal, s.lidar, s.apf, s.stuck)
    assert choice.halvings >= 1
    assert choice.eta == min(choice.formula, choice.goal_cap) / 2 ** choice.halvings
    assert not moves_away(s.grid, s.start, s.goal, s.apf, s.lidar, s.stuck)
    bolder = ApfParams(eta=2 * choice.eta)
    assert moves_away(s.grid, s.start, s.goal, bolder, s.lidar, s.stuck)


def _make_large_map():
    spec = importlib.util.spec_from_file_location("make_large_map", ROOT / "scripts" / "make_large_map.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generated_large_map_rule(tmp_path):
    # 3000 x 3000 cells (150 m square): the start (20, 5) is 7.2 m from the first shelf, in the
    # open for a 3 m LiDAR: c = rho0/2 = 1.5 m, A = xi rho0 = 3, formula = 3 / (2 W(1.5)).
    make = _make_large_map()
    yaml_path = make.write(tmp_path, 3000, 3000)
    s = scenario_from_dict({"version": 1, "map": {"ros_map": str(yaml_path)},
                            "start": list(make.START), "goal": list(make.GOAL),
                            "apf": {"step": 0.05}, "sensor": {"range": 3.0}})
    assert s.grid.shape == (3000, 3000) and s.grid.unknown.any()
    choice = eta_for_map(s.grid, s.start, s.goal, s.lidar, s.apf, s.stuck)
    assert choice.clearance == 1.5 and choice.halvings == 0
    assert choice.formula == pytest.approx(3.0 / (2 * wall_push(1.5, s.lidar)))
    # The goal is 0.7 m below the next shelf, which pushes back on the approach: its cap rules.
    assert choice.goal_cap < choice.formula and s.apf.eta == choice.eta == choice.goal_cap
    ep = run_scenario(s)
    assert moving_away_warning(s, ep) is None
    assert ep.outcome == "stuck" and ep.final_position[1] > 9.0  # in front of the shelf at 12.2 m


def test_the_rule_tries_the_scenarios_own_vehicle(tmp_path, monkeypatch):
    # The rule's first-steps trial must drive the model the run will drive: a unicycle that
    # turns on the spot does not move away where a point robot does. Every trial simulate()
    # of the rule gets the scenario's vehicle.
    seen = []
    real = gains.simulate

    def spy(*args, **kwargs):
        seen.append(kwargs.get("vehicle"))
        return real(*args, **kwargs)

    monkeypatch.setattr(gains, "simulate", spy)
    save_ros_map(_wall_grid(), tmp_path / "m.yaml", image="m.pgm")
    data = {"version": 1, "map": {"ros_map": "m.yaml"}, "start": [5.0, 2.0], "goal": [5.0, 8.0],
            "vehicle": {"model": "unicycle", "max_turn_deg": 20.0}}
    (tmp_path / "s.json").write_text(json.dumps(data))
    scenario = load_scenario(tmp_path / "s.json")
    assert seen and all(v == scenario.vehicle for v in seen)
    assert scenario.vehicle.model == "unicycle"
