"""The eta rule on maps like the public ROS maps (issue 20, item 17): a free goal near a wall.

On nav2's warehouse and depot maps and on the TurtleBot3 world, the formula of
:mod:`lmcore.scenarios.gains` alone left the robot 0.3-1.9 m short of a goal 0.4-0.7 m from a
wall, with nothing in the way: the wall behind or beside the goal balanced the pull, which
shrinks near the goal. These maps are synthetic copies of those scenes (their resolution and
free space); "before" is the rule without its goal cap, "after" the rule as it is.
"""

import math

import numpy as np
import pytest

from lmcore.analysis.experiment import run_scenario
from lmcore.method.world import Rectangle, empty_grid, rasterize
from lmcore.scenarios import gains
from lmcore.scenarios.gains import eta_for_map, goal_cap, moving_away_warning
from lmcore.scenarios.rosmap import save_ros_map
from lmcore.scenarios.scenario import scenario_from_dict


def _corridor(tmp_path):
    """A 2 m corridor (0.05 m cells, like tb3 and depot) closed by a wall at x = 10 m."""
    walls = [Rectangle((0.0, 0.0), (12.0, 0.5)), Rectangle((0.0, 2.5), (12.0, 3.0)),
             Rectangle((10.0, 0.0), (12.0, 3.0))]
    grid = rasterize(empty_grid(12.0, 3.0, 0.05), walls)
    return save_ros_map(grid, tmp_path / "corridor.yaml", image="corridor.pgm")


def _aisle(tmp_path):
    """A warehouse aisle 2.4 m wide (0.03 m cells, like nav2's warehouse) between two shelves."""
    shelves = [Rectangle((0.0, 0.0), (9.0, 1.0)), Rectangle((0.0, 3.4), (9.0, 4.4))]
    grid = rasterize(empty_grid(9.0, 4.4, 0.03), shelves)
    return save_ros_map(grid, tmp_path / "aisle.yaml", image="aisle.pgm")


# (map, start, goal): the goal 0.5 m before the corridor's end wall; the goal 0.5 m beside a shelf.
SCENES = [(_corridor, [6.0, 1.5], [9.5, 1.5]), (_aisle, [2.0, 2.2], [5.0, 1.5])]


def _run(path, start, goal):
    s = scenario_from_dict({"version": 1, "map": {"ros_map": str(path)},
                            "start": start, "goal": goal})
    return s, run_scenario(s)


@pytest.mark.parametrize("make, start, goal", SCENES, ids=["corridor-end", "aisle-side"])
def test_the_formula_alone_stops_short_of_a_free_goal(tmp_path, monkeypatch, make, start, goal):
    monkeypatch.setattr(gains, "goal_cap", lambda *args, **kwargs: math.inf)
    s, ep = _run(make(tmp_path), start, goal)
    assert ep.outcome == "stuck" and ep.distance_to_goal > 0.15
    assert moving_away_warning(s, ep) is None  # its first steps approach: no warning said why


@pytest.mark.parametrize("make, start, goal", SCENES, ids=["corridor-end", "aisle-side"])
def test_the_rule_reaches_a_free_goal_near_a_wall(tmp_path, make, start, goal):
    s, ep = _run(make(tmp_path), start, goal)
    choice = eta_for_map(s.grid, s.start, s.goal, s.lidar, s.apf, s.stuck, s.vehicle)
    assert choice.goal_cap < choice.formula and s.apf.eta == choice.eta
    assert ep.outcome == "goal" and ep.distance_to_goal <= s.apf.step
    assert moving_away_warning(s, ep) is None


def test_a_goal_in_the_open_leaves_the_formula_alone():
    # Nothing within rho0 of the goal pushes: no cap, eta is the formula as before.
    grid = rasterize(empty_grid(20.0, 20.0, 0.05), [Rectangle((0.0, 0.0), (20.0, 1.0))])
    lidar = gains.Lidar()
    assert goal_cap(grid, (10.0, 3.0), (10.0, 12.0), lidar, 1.0, 0.1) == math.inf
    choice = eta_for_map(grid, (10.0, 3.0), (10.0, 12.0), lidar)
    assert choice.goal_cap == math.inf and choice.eta == choice.formula


def test_goal_cap_balances_the_push_back_at_the_goal():
    # At eta = cap the pull xi d is at least SAFETY times the push away from the goal at the
    # checked points, among them the approach line's first, 0.1 m (the tolerance) short.
    grid = rasterize(empty_grid(12.0, 3.0, 0.05), [Rectangle((10.0, 0.0), (12.0, 3.0))])
    lidar = gains.Lidar()
    start, goal = np.array([6.0, 1.5]), np.array([9.5, 1.5])
    cap = goal_cap(grid, start, goal, lidar, 1.0, 0.1)
    assert 0 < cap < math.inf
    # On the approach line, 0.1 m short, facing the wall 0.6 m away: the push back per unit eta.
    p = goal - np.array([0.1, 0.0])
    ranges = gains.scan(grid, p, 0.0, lidar)
    force = gains.repulsive_force(p, gains.hit_points(p, lidar.angles(0.0), ranges), 1.0, lidar.rho0)
    assert cap <= 0.1 / (gains.SAFETY * -force[0]) + 1e-12


# -- an eta set by hand that stops short: the run says why (issue 20, item 17's leftover) ----
def _lmcore(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "lmcore", *args], capture_output=True,
                          text=True, timeout=300)


def test_run_that_stops_short_of_a_free_goal_says_why(tmp_path):
    """The corridor's goal 0.5 m before its end wall, at the formula's eta without the goal
    cap (set by hand): stuck about a metre short with nothing in between. The text run and
    the ``--json`` run print one note on stderr with the distance and eta and a smaller eta
    to try; with that eta the goal is reached (and no note); ``--json``'s stdout stays one
    JSON object."""
    import json
    import re

    path = _corridor(tmp_path)
    s, _ = _run(path, [6.0, 1.5], [9.5, 1.5])
    formula = eta_for_map(s.grid, s.start, s.goal, s.lidar, s.apf, s.stuck, s.vehicle).formula
    where = ["run", "--map", str(path), "--start", "6,1.5", "--goal", "9.5,1.5"]
    text = _lmcore(*where, "--set", f"apf.eta={formula:.3g}")
    assert text.returncode == 0, text.stderr
    notes = [line for line in text.stderr.splitlines() if line.startswith("lmcore run: note:")]
    assert len(notes) == 1, text.stderr
    short = float(re.search(r"stopped (\d+\.\d+) m short of the goal \(stuck\) with nothing "
                            r"between", notes[0]).group(1))
    assert f"{short:.2f} m from the goal" in text.stdout and 0.15 < short <= 2.0
    assert f"apf.eta = {formula:.3g}" in notes[0] and "move the goal" in notes[0]
    hint = re.search(r"--set apf.eta=([0-9.e+-]+)\)", notes[0]).group(1)
    assert float(hint) < formula

    as_json = _lmcore(*where, "--set", f"apf.eta={formula:.3g}", "--json")
    assert as_json.returncode == 0, as_json.stderr
    out = json.loads(as_json.stdout)  # the whole of stdout: one JSON object
    assert as_json.stdout.count("\n") == 1 and out["outcome"] == "stuck"
    assert [line for line in as_json.stderr.splitlines() if "note:" in line] == notes

    followed = _lmcore(*where, "--set", f"apf.eta={hint}", "--json")
    assert json.loads(followed.stdout)["outcome"] == "goal", followed.stderr
    assert "note:" not in followed.stderr


def test_no_note_at_a_local_minimum_behind_a_wall(bundled):
    """The bundled wall: stuck in front of the wall, which lies between the robot and the
    goal; a local minimum, not a goal out of reach: no note, however near."""
    from lmcore.scenarios.gains import stopped_short_note

    s, ep = bundled("wall")
    assert ep.outcome == "stuck"
    assert stopped_short_note(s, ep, radius=1e9) is None
