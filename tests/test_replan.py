"""The ``replan`` response: the seen map, its costs, the plans and their following
(lmcore/responses/replan.py). Every world here is made by hand."""

import json
import math
from dataclasses import asdict, fields

import numpy as np
import pytest

from lmcore.config import ApfParams, Lidar
from lmcore.method.simulator import StepRecord, Steer, WorldContext, simulate
from lmcore.method.world import Rectangle, empty_grid, rasterize
from lmcore.predictors import spec as predictor_spec
from lmcore.responses import spec as response_spec
from lmcore.responses.paths import plan_grid, shortest_path
from lmcore.responses.replan import (SCHEMA, SPEC, ReplanParams, ReplanResponse, SeenMap,
                                     observe_scan, observe_scan_reference, seen_costs)
from lmcore.scenarios.scenario import Draft202012Validator

# A cup 6 m wide and 3.3 m deep, open towards the robot, with the goal behind its back wall
CUP = [Rectangle((4.0, 9.0), (10.0, 9.3)), Rectangle((3.7, 6.0), (4.0, 9.3)),
       Rectangle((10.0, 6.0), (10.3, 9.3))]
START, GOAL = (7.0, 2.0), (7.0, 12.5)
APF = ApfParams(xi=1.0, eta=1.0, step=0.1)
LIDAR = Lidar(fov_deg=180.0, n_rays=181, range=4.0)


def cup_world(extra=()):
    return rasterize(empty_grid(14.0, 14.0, 0.05), CUP + list(extra))


def run(grid, response=None, trigger=None, lidar=LIDAR, start=START, goal=GOAL, apf=APF):
    predictors = {} if trigger is None else {trigger: predictor_spec(trigger).make()}
    return simulate(grid, start, goal, apf=apf, lidar=lidar, predictors=predictors,
                    max_steps=600, response=response, trigger=trigger)


class Recording(ReplanResponse):
    """A replan response that keeps the seen map as it was at each plan."""

    def plan(self, t, position, why):
        self.snapshots = getattr(self, "snapshots", [])
        self.snapshots.append((self.seen.hit.copy(),
                               seen_costs(self.seen, self.inflation(), self.params.band_cost,
                                          self.params.unknown_cost)))
        return super().plan(t, position, why)


def plans(response):
    return [(t, detail) for t, kind, detail in response.events if kind == "plan"]


# --------------------------------------------------------------------------- the episodes


def test_plain_apf_is_stuck_in_the_cup_and_replanning_at_the_stall_reaches_the_goal():
    grid = cup_world()
    assert run(grid).outcome == "stuck"
    response = ReplanResponse()
    ep = run(grid, response)
    assert ep.outcome == "goal"
    assert ep.stalls and ep.stalls[0] == ep.stuck_step
    first = plans(response)[0]
    assert first[0] == ep.stalls[0] and first[1]["why"] == "stall"
    summary = response.summary()
    assert summary["replans"] == len(summary["replan_ms"]) >= 1
    assert summary["replan_ms_max"] == max(summary["replan_ms"])
    json.dumps(ep.to_json("cup"))  # the events and the summary are plain JSON


@pytest.mark.parametrize("trigger", ["dbf", "lookahead"])
def test_replanning_at_a_predictors_alarm_reaches_the_goal(trigger):
    response = ReplanResponse()
    ep = run(cup_world(), response, trigger=trigger)
    assert ep.outcome == "goal"
    t, detail = plans(response)[0]
    assert detail["why"] == "alarm"
    assert ep.predictors[trigger].alarm.step == t
    assert not ep.stalls or ep.stalls[0] > t  # planned before any stall


def test_a_blocked_path_is_replanned_at_most_once_per_gap():
    params = ReplanParams(replan_gap=10, max_replans=3)
    response = ReplanResponse(params)
    run(cup_world(), response, trigger="dbf")
    steps = [t for t, detail in plans(response) if detail["why"] == "blocked"]
    assert 1 <= len(steps) <= 3
    every = sorted(t for t, _ in plans(response))
    for t in steps:  # at least replan_gap steps after the plan before it
        before = [u for u in every if u < t]
        assert t - before[-1] >= params.replan_gap
    quiet = ReplanResponse(ReplanParams(max_replans=0))
    run(cup_world(), quiet, trigger="dbf")
    assert all(d["why"] != "blocked" for _, d in plans(quiet))


def test_no_path_ends_the_episode_stuck():
    # the robot in a closed room, the goal outside: the plan at the stall finds no path
    room = [Rectangle((3.0, 3.0), (7.0, 3.2)), Rectangle((3.0, 6.8), (7.0, 7.0)),
            Rectangle((3.0, 3.0), (3.2, 7.0)), Rectangle((6.8, 3.0), (7.0, 7.0))]
    grid = rasterize(empty_grid(12.0, 12.0, 0.05), room)
    lidar = Lidar(fov_deg=360.0, n_rays=360, range=4.0)
    response = ReplanResponse()
    ep = run(grid, response, lidar=lidar, start=(5.0, 5.0), goal=(5.0, 10.0))
    assert ep.outcome == "stuck"
    kinds = [kind for _, kind, _ in response.events]
    assert "no_path" in kinds and "plan" not in kinds
    assert response.acts == 0 and response.summary()["no_path"] >= 1


# --------------------------------------------------------------------------- what it plans on


def _cells_along(grid, a, b, step=0.005):
    n = max(2, int(math.ceil(np.hypot(*(b - a)) / step)) + 1)
    s = np.linspace(0.0, 1.0, n)[:, None]
    return grid.index(a + s * (b - a))


@pytest.mark.parametrize("trigger", [None, "dbf"])
def test_a_plan_never_crosses_a_seen_obstacle(trigger):
    response = Recording()
    run(cup_world(), response, trigger=trigger)
    made = plans(response)
    assert made and len(made) <= len(response.snapshots)
    snapshots = iter(response.snapshots)
    g = response.seen.grid
    for t, kind, detail in response.events:
        if kind not in ("plan", "no_path"):
            continue
        hit, costs = next(snapshots)
        if kind == "no_path":
            continue
        path = np.asarray(detail["path"])
        assert hit.any()
        row, col = g.index(path[1:-1])  # the cells between start and goal
        assert np.isfinite(costs[row, col]).all()
        for a, b in zip(path[:-1], path[1:]):
            r, c = _cells_along(g, a, b)
            assert not hit[r, c].any()


def test_a_plan_never_uses_an_obstacle_the_sensor_never_saw():
    # the same cup, and a block in the far corner that no ray of the episode reaches
    plain = ReplanResponse()
    ep_plain = run(cup_world(), plain, trigger="dbf")
    block = Rectangle((12.0, 0.5), (13.5, 2.0))
    other = ReplanResponse()
    ep_other = run(cup_world([block]), other, trigger="dbf")
    assert cup_world([block]).occupied.sum() > cup_world().occupied.sum()
    assert len(ep_plain.records) == len(ep_other.records)
    for a, b in zip(ep_plain.records, ep_other.records):  # the sensor never told them apart
        assert np.array_equal(a.ranges, b.ranges)
    assert plans(plain) and len(plans(plain)) == len(plans(other))
    for (t1, d1), (t2, d2) in zip(plans(plain), plans(other)):
        assert t1 == t2 and np.array_equal(d1["path"], d2["path"])
    assert np.array_equal(plain.seen.hit, other.seen.hit)
    assert np.array_equal(plain.seen.observed, other.seen.observed)


def test_the_response_reads_only_the_maps_extent():
    class ExtentOnly:  # a map that has nothing but its rectangle
        extent = (0.0, 10.0, 0.0, 8.0)

    context = WorldContext(grid=ExtentOnly(), goal=np.array([9.0, 4.0]), apf=APF,
                           lidar=LIDAR)
    response = ReplanResponse()
    response.reset(context)
    angles = LIDAR.relative_angles()
    ranges = np.full(angles.shape, np.inf)
    position = np.array([1.0, 4.0])
    assert response.steer(0, position, 0.0, angles, ranges, np.zeros((0, 2))) is None
    record = StepRecord(0, position, 0.0, angles, ranges, np.zeros((0, 2)), np.zeros(2),
                        np.zeros(2), np.zeros(2))
    assert response.stalled(record, "stall")
    assert response.seen.grid.shape == (80, 100)


def test_the_windowed_search_costs_what_the_whole_map_costs():
    response = ReplanResponse()
    ep = run(cup_world(), response)
    assert ep.outcome == "goal"
    seen = response.seen
    position = ep.records[ep.stalls[0]].position
    costs = response.costs()
    whole = shortest_path(seen.grid, costs, position, response.goal)
    assert response.plan(ep.steps, position, "stall")
    window = np.asarray(response.events[-1][2]["path"])

    def cost(path):
        r, c = seen.grid.index(path)
        k = np.where(np.isfinite(costs[r, c]), costs[r, c], 1.0)
        step = np.where((np.diff(r) != 0) & (np.diff(c) != 0), math.sqrt(2), 1.0)
        return float((step * (k[:-1] + k[1:]) / 2).sum())

    assert cost(window) == pytest.approx(cost(whole), rel=1e-9)


# --------------------------------------------------------------------------- the seen map


def _random_scan(rng, grid_shape, cell, origin):
    rows, cols = grid_shape
    px = origin[0] + rng.uniform(-1.0, cols * cell + 1.0)
    py = origin[1] + rng.uniform(-1.0, rows * cell + 1.0)
    n = int(rng.integers(0, 60))
    angles = rng.uniform(-math.pi, math.pi, n)
    if rng.random() < 0.3:  # exactly along the axes and diagonals too
        angles = np.round(angles / (math.pi / 4)) * (math.pi / 4)
    rho0 = float(rng.uniform(0.3, 8.0))
    ranges = rng.uniform(0.0, rho0, n)
    ranges[rng.random(n) < 0.3] = np.inf
    ranges[rng.random(n) < 0.05] = 0.0
    cos_a, sin_a = np.cos(angles), np.sin(angles)
    hit = np.isfinite(ranges)
    points = np.column_stack([px + ranges[hit] * cos_a[hit], py + ranges[hit] * sin_a[hit]])
    return px, py, cos_a, sin_a, ranges, rho0, points


@pytest.mark.parametrize("seed", range(12))
def test_the_seen_map_kernel_is_the_reference(seed):
    rng = np.random.default_rng(seed)
    rows, cols = (int(v) for v in rng.integers(1, 120, 2))
    cell = float(rng.choice([0.05, 0.1, 0.25]))
    origin = tuple(float(v) for v in rng.uniform(-5.0, 5.0, 2))
    layers = [np.zeros((rows, cols), dtype=bool) for _ in range(4)]
    watch = np.where(rng.random((rows, cols)) < 0.05,
                     rng.integers(0, 40, (rows, cols)), -1).astype(np.int64)
    for _ in range(6):  # successive scans into the same layers
        px, py, cos_a, sin_a, ranges, rho0, points = _random_scan(rng, (rows, cols), cell,
                                                                  origin)
        after = int(rng.integers(-1, 40))
        args = (after, origin[0], origin[1], cell, px, py, cos_a, sin_a, ranges, rho0, points)
        fast = observe_scan(layers[0], layers[1], watch, *args)
        slow = observe_scan_reference(layers[2], layers[3], watch, *args)
        assert fast == slow
        assert np.array_equal(layers[0], layers[2]) and np.array_equal(layers[1], layers[3])


def test_the_seen_map_update_is_the_same_both_ways():
    rng = np.random.default_rng(7)
    maps = [SeenMap((0.0, 12.0, 0.0, 9.0), 0.1, 4.0) for _ in range(2)]
    for _ in range(20):
        position = rng.uniform(0.0, 9.0, 2)
        angles = np.linspace(-math.pi / 2, math.pi / 2, 181) + rng.uniform(-math.pi, math.pi)
        ranges = rng.uniform(0.2, 4.0, 181)
        ranges[rng.random(181) < 0.4] = np.inf
        ok = np.isfinite(ranges)
        points = position + ranges[ok, None] * np.column_stack([np.cos(angles[ok]),
                                                                 np.sin(angles[ok])])
        a = maps[0].update(position, angles, ranges, points, fast=True)
        b = maps[1].update(position, angles, ranges, points, fast=False)
        assert a == b
    assert np.array_equal(maps[0].observed, maps[1].observed)
    assert np.array_equal(maps[0].hit, maps[1].hit)


def test_a_scan_observes_the_swept_cells_and_marks_the_hits():
    seen = SeenMap((0.0, 10.0, 0.0, 10.0), 0.1, 3.0)
    # one ray east with a return at 2 m, one north without a return
    seen.update((5.05, 5.05), np.array([0.0, math.pi / 2]), np.array([2.0, np.inf]),
                np.array([[7.05, 5.05]]))
    row = 50
    assert seen.observed[row, 50:71].all() and not seen.observed[row, 71:].any()
    assert seen.hit[row, 70] and seen.hit.sum() == 1
    col = 50
    assert seen.observed[50:81, col].all() and not seen.observed[81:, col].any()
    assert seen.observed.sum() == 21 + 31 - 1
    costs = seen_costs(seen)
    assert np.isinf(costs[49:52, 69:72]).all() and np.isfinite(costs).sum() == costs.size - 9
    assert costs[row, 67] == 10.0 and costs[row, 66] == 1.0  # the band: 0.3 m from the hit
    assert costs[20, 20] == 2.0  # never swept
    # a hit newly seen beside a watched path cell reports the path blocked
    seen.set_watch(np.array([[1.05, 1.05], [2.05, 2.05], [3.05, 3.05]]))
    assert not seen.update((0.5, 0.5), np.array([0.0]), np.array([1.0]),
                           np.array([[2.15, 2.15]]), after=1)
    assert seen.update((0.5, 0.5), np.array([0.0]), np.array([1.0]),
                       np.array([[3.15, 2.95]]), after=1)


# --------------------------------------------------------------------------- steering


def _context(width=10.0, height=10.0, goal=(9.0, 5.0)):
    return WorldContext(grid=empty_grid(width, height, 0.05), goal=np.array(goal), apf=APF,
                        lidar=LIDAR)


def _record(t, position):
    return StepRecord(t, np.asarray(position, float), 0.0, np.zeros(0), np.zeros(0),
                      np.zeros((0, 2)), np.zeros(2), np.zeros(2), np.zeros(2))


def _steer(response, t, position):
    return response.steer(t, np.asarray(position, float), 0.0, np.zeros(0), np.zeros(0),
                          np.zeros((0, 2)))


@pytest.mark.parametrize("pull", ["carrot", "remaining"])
def test_steering_follows_a_carrot_along_the_plan(pull):
    response = ReplanResponse(ReplanParams(pull=pull))
    response.reset(_context())
    assert _steer(response, 0, (1.0, 5.0)) is None  # no plan: eq. 1 towards the goal
    assert response.stalled(_record(0, (1.0, 5.0)), "stall")
    first = _steer(response, 1, (1.0, 5.0))
    assert isinstance(first, Steer) and first.fresh and first.target is not None
    second = _steer(response, 2, (1.1, 5.0))
    assert not second.fresh
    direction = np.subtract(second.target, (1.1, 5.0))
    assert abs(math.atan2(direction[1], direction[0])) < 0.1  # along the path, east
    far = np.hypot(*direction)
    if pull == "carrot":
        assert far == pytest.approx(1.0, abs=0.1)  # lookahead metres along the path
    else:
        assert far == pytest.approx(7.9, abs=0.15)  # as far as the rest of the path
    for t, x in enumerate(np.arange(1.2, 8.45, 0.1)):  # drive along it
        _steer(response, 3 + t, (x, 5.0))
    near = _steer(response, 100, (8.5, 5.0))  # less than lookahead to go
    if pull == "carrot":
        assert near is None
    else:
        assert np.hypot(*np.subtract(near.target, (8.5, 5.0))) == pytest.approx(1.0)
        assert np.subtract(near.target, (8.5, 5.0))[0] > 0.99


def test_stalls_within_lookahead_widen_the_band():
    response = ReplanResponse()
    response.reset(_context())
    for t in range(4):
        response.stalled(_record(t, (1.0, 5.0)), "stall")
    assert response.inflation() == pytest.approx(min(0.3 * 2 ** 3, LIDAR.range / 2))
    response.stalled(_record(5, (4.0, 5.0)), "stall")  # a stall elsewhere: back to 0.3 m
    assert response.inflation() == pytest.approx(0.3)


def test_the_budget_runs_out():
    response = ReplanResponse(ReplanParams(budget=1))
    response.reset(_context())
    assert response.stalled(_record(0, (1.0, 5.0)), "stall")
    assert not response.stalled(_record(1, (1.2, 5.0)), "stall")
    assert response.events[-1][1] == "gave_up" and response.acts == 1
    none = ReplanResponse(ReplanParams(budget=0))
    none.reset(_context())
    assert not none.stalled(_record(0, (1.0, 5.0)), "stall")
    assert not plans(none)


def test_reset_forgets_the_last_episode():
    response = ReplanResponse()
    response.reset(_context())
    response.stalled(_record(0, (1.0, 5.0)), "stall")
    _steer(response, 1, (1.0, 5.0))
    response.reset(_context())
    assert response.path is None and response.events == [] and response.plan_ms == []
    assert not response.seen.hit.any() and not response.seen.observed.any()


# --------------------------------------------------------------------------- parameters


def test_the_schema_describes_the_parameters():
    validator = Draft202012Validator(SCHEMA)
    defaults = asdict(ReplanParams())
    assert set(SCHEMA["properties"]) == {f.name for f in fields(ReplanParams)}
    assert list(validator.iter_errors(defaults)) == []
    assert ReplanParams(**defaults) == ReplanParams()
    for bad in ({"cell": 0}, {"lookahead": 0}, {"budget": -1}, {"budget": 1.5},
                {"pull": "hard"}, {"unknown_cost": 0.5}, {"nope": 1}):
        assert list(validator.iter_errors({**defaults, **bad})), bad
    assert defaults == {"cell": 0.1, "inflation": 0.3, "band_cost": 10.0,
                        "unknown_cost": 2.0, "lookahead": 1.0, "budget": 20,
                        "replan_gap": 10, "max_replans": 50, "pull": "remaining"}


def test_the_registry_builds_it():
    assert response_spec("replan") is SPEC
    assert SPEC.trigger == "hazard" and SPEC.params is ReplanParams
    made = SPEC.make(ReplanParams(lookahead=2.0))
    assert isinstance(made, ReplanResponse) and made.params.lookahead == 2.0
    assert made.name == "replan"


def test_the_planner_grid_covers_the_map():
    seen = SeenMap((0.0, 14.0, 0.0, 14.0), 0.1, 4.0)
    assert seen.grid == plan_grid((0.0, 14.0, 0.0, 14.0), 0.1)
    assert seen.hit.shape == seen.observed.shape == seen.watch.shape == (140, 140)


def test_the_maps_edge_is_a_wall_to_the_planner():
    response = ReplanResponse()
    response.reset(_context(width=4.0, height=3.0))
    costs = response.costs()
    assert costs.shape == (30, 40)
    ring = np.ones_like(costs, dtype=bool)
    ring[1:-1, 1:-1] = False
    assert np.isinf(costs[ring]).all()
    assert (costs[1:4, 5:35] == 10.0).all() and (costs[4:-4, 4:-4] == 2.0).all()
    window = response.window((2.0, 1.5))
    assert np.array_equal(response.costs(window), costs[window])
