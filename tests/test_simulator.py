"""The episode loop and the ground-truth stuck detector (method.md sections 1 and 4)."""

import math

import numpy as np
import pytest

from lmcore.config import ApfParams, Lidar, StuckParams, VehicleParams
from lmcore.method.simulator import OUTCOMES, simulate
from lmcore.method.world import Rectangle, empty_grid, rasterize
from lmcore.predictors import predictors


class Recorder:
    """A predictor that only remembers which steps it saw."""

    name = "recorder"

    def reset(self, context):
        self.alarm, self.records, self.context = None, [], context

    def observe(self, record):
        self.records.append(record.t)


def test_free_run_reaches_the_goal_in_a_straight_line():
    # start 2.05 m below the goal, Delta = 0.1: after 20 moves 0.05 m remain <= Delta
    grid = empty_grid(5, 5)
    ep = simulate(grid, [1.0, 1.0], [1.0, 3.05], ApfParams(step=0.1), Lidar())
    assert ep.outcome == "goal" and ep.steps == 20 and ep.stuck_step is None
    assert len(ep.records) == 20 and ep.positions().shape == (21, 2)
    np.testing.assert_allclose(ep.positions()[:, 0], 1.0)
    assert ep.records[0].heading == pytest.approx(math.pi / 2)  # faces the goal at t = 0
    assert all(len(r.points) == 0 for r in ep.records)


def test_collision_when_the_field_has_no_repulsion():
    # eta = 0: the robot drives straight into the wall whose face is at y = 2
    grid = rasterize(empty_grid(5, 5), [Rectangle((0.0, 2.0), (5.0, 2.5))])
    ep = simulate(grid, [2.5, 1.0], [2.5, 4.0], ApfParams(eta=0.0, step=0.1), Lidar())
    assert ep.outcome == "collision"
    last = ep.final_position
    assert not grid.is_occupied(last) and 1.85 < last[1] < 2.0
    assert grid.is_occupied(last + [0.0, 0.1])


def test_out_of_bounds():
    ep = simulate(empty_grid(5, 5), [2.5, 4.0], [2.5, 9.0], ApfParams(), Lidar())
    # from y = 4.0 the 10th move lands on y = 5.0, outside the half-open map
    assert ep.outcome == "out_of_bounds" and ep.steps == 9


def test_max_steps():
    ep = simulate(empty_grid(20, 20), [1.0, 1.0], [19.0, 19.0], ApfParams(), Lidar(), max_steps=5)
    assert ep.outcome == "max_steps" and ep.steps == 5 and len(ep.records) == 6


def test_predictors_see_every_step_including_the_stuck_one(bundled):
    scenario, _ = bundled("wall")
    rec = Recorder()
    ep = simulate(scenario.grid, scenario.start, scenario.goal, scenario.apf, scenario.lidar,
                  {"recorder": rec})
    assert ep.outcome == "stuck" and ep.stuck_reason == "reversal"
    assert rec.records == list(range(ep.stuck_step + 1))


def test_reversal_means_bouncing_back(bundled):
    _, ep = bundled("wall")
    t = ep.stuck_step
    a, b = ep.records[t].f_tot, ep.records[t - 1].f_tot
    cos = np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b)
    assert math.degrees(math.acos(cos)) > 150.0
    # and not before: every earlier step turned by less than 150 deg
    for r0, r1 in zip(ep.records[:t - 1], ep.records[1:t]):
        c = np.dot(r0.f_tot, r1.f_tot) / np.linalg.norm(r0.f_tot) / np.linalg.norm(r1.f_tot)
        assert c >= math.cos(math.radians(150.0))


def test_stall_detector_catches_oscillation(bundled):
    # with the reversal test disabled (180 deg never exceeded) the robot oscillates at the
    # equilibrium; the progress test ends it: net displacement over W = 20 steps < 20*0.1/5
    scenario, reference = bundled("wall")
    ep = simulate(scenario.grid, scenario.start, scenario.goal, scenario.apf, scenario.lidar,
                  stuck=StuckParams(reverse_deg=180.0))
    assert ep.outcome == "stuck" and ep.stuck_reason == "stall"
    assert ep.stuck_step > reference.stuck_step
    moved = np.linalg.norm(ep.records[-1].position - ep.records[-21].position)
    assert moved < 20 * scenario.apf.step / 5


def test_halt_on_prediction(bundled):
    from lmcore.analysis.experiment import run_scenario

    scenario, observed = bundled("wall")
    halted = run_scenario(scenario, halt_on="dbf")
    assert halted.outcome == "halted"
    assert halted.steps == observed.predictions["dbf"].step
    # the trajectory up to the alarm is the one of the observing run
    np.testing.assert_array_equal(halted.positions(), observed.positions()[:halted.steps + 1])
    with pytest.raises(ValueError, match="names no predictor"):
        simulate(scenario.grid, scenario.start, scenario.goal, halt_on="nobody")


def test_episode_json_matches_the_contract(bundled):
    _, ep = bundled("wall")
    out = ep.to_json("wall")
    assert list(out) == ["scenario", "outcome", "steps", "stuck_step", "final_position",
                         "predictions", "distance_to_goal"]
    # |final_position - goal|, from the same floats
    assert out["distance_to_goal"] == pytest.approx(
        float(np.hypot(*(np.asarray(out["final_position"]) - (20.0, 38.0)))), abs=1e-12)
    assert out["outcome"] in OUTCOMES and out["stuck_step"] == ep.stuck_step
    assert set(out["predictions"]) == {s.name for s in predictors()}  # every registered one
    assert {"dbf", "method1", "method2"} <= set(out["predictions"])
    for name, pred in out["predictions"].items():
        assert set(pred) == {"step", "belief", "x_lm", "steps_remaining"}


# ----------------------------------------------------------------- issue 9
def test_a_step_never_jumps_over_a_thin_wall():
    # eta = 0 (no repulsion), a wall one cell (0.05 m) thick across y = [1.00, 1.05), the
    # start 0.03 m below it: the first step ends at y = 0.97 + 0.1 = 1.07, in a free cell
    # beyond the wall. Only the end used to be tested, so the robot drove on to the goal;
    # the swept segment crosses the wall: collision at step 0, the robot where it was
    grid = rasterize(empty_grid(4.0, 4.0), [Rectangle((0.0, 1.0), (4.0, 1.04))])
    assert grid.occupied[20].all() and not grid.occupied[21].any()
    ep = simulate(grid, np.array([2.0, 0.97]), np.array([2.0, 3.5]), apf=ApfParams(eta=0.0))
    assert ep.outcome == "collision" and ep.steps == 0
    np.testing.assert_allclose(ep.final_position, [2.0, 0.97])


def test_goal_tolerance_is_an_option():
    # an open map, start (1, 1), goal (1, 2.09): 10 steps of 0.1 m up end 0.09 m short,
    # within one step (the default tolerance) -> goal after 10 steps
    grid = empty_grid(4.0, 4.0)
    start, goal = np.array([1.0, 1.0]), np.array([1.0, 2.09])
    ep = simulate(grid, start, goal)
    assert ep.outcome == "goal" and ep.steps == 10
    assert ep.distance_to_goal == pytest.approx(0.09)
    # a tolerance of 0.05 m: one more step, overshooting to 0.01 m beyond the goal
    tight = simulate(grid, start, goal, vehicle=VehicleParams(goal_tolerance=0.05))
    assert tight.outcome == "goal" and tight.steps == 11
    assert tight.distance_to_goal == pytest.approx(0.01)
    # a tolerance of 0.5 m ends four steps earlier: 1.09 - 0.6 = 0.49 m <= 0.5 at step 6
    loose = simulate(grid, start, goal, vehicle=VehicleParams(goal_tolerance=0.5))
    assert loose.outcome == "goal" and loose.steps == 6
    assert loose.to_json("open")["distance_to_goal"] == pytest.approx(0.49)
