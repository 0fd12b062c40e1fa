"""The look-ahead predictor (lmcore/predictors/lookahead.py): a rollout by hand, stalls seen in
imagination before the real robot stalls, the imagined sensor against a real scan, the
compiled kernels against their readable versions, the scenario section, and properties."""

from __future__ import annotations

from dataclasses import replace
import json
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from lmcore.config import ApfParams, Lidar, StuckParams, VehicleParams
from lmcore.fastpath import Warmup
from lmcore.method.forces import repulsive_force
from lmcore.method.sensor import Scanner
from lmcore.method.simulator import StepRecord, WorldContext, simulate
from lmcore.method.vehicle import vehicle_step, wrap_angle as vehicle_wrap
from lmcore.method.world import OccupancyGrid, Rectangle, empty_grid, rasterize
from lmcore.predictors import lookahead, predictors, spec
from lmcore.predictors.lookahead import (LookaheadParams, LookaheadPredictor, LookaheadRecord,
                                         Rollout, SeenMemory, imagine, imagine_reference,
                                         wrap_angle)


@pytest.fixture
def kernels():
    """Every fast path through its compiled kernel from the first call (no warm-up)."""
    before = Warmup.enabled
    Warmup.enabled = False
    yield
    Warmup.enabled = before


def _context(goal=(4.0, 0.0), apf=ApfParams(), lidar=Lidar(), stuck=StuckParams(),
             vehicle=VehicleParams()):
    """A context without a map (grid None: the predictor must not need it)."""
    return WorldContext(grid=None, goal=np.array(goal, dtype=float), apf=apf, lidar=lidar,
                        stuck=stuck, vehicle=vehicle)


#: c = dtheta: with the default 181 rays over 180 degrees the rays are pi/180 apart, so a
#: memory cell of pi/180 m gives the weight c / dtheta = 1 exactly (round numbers by hand).
UNIT_CELL = math.pi / 180.0


def _both(points, position, heading, past, t, rollout, weights=None):
    """The reference and the kernel; asserts they agree to the bit, returns the reference."""
    ref = imagine_reference(points, position, heading, past, t, rollout, weights=weights)
    before = Warmup.enabled
    Warmup.enabled = False
    try:
        fast = imagine(points, position, heading, past, t, rollout, weights=weights)
    finally:
        Warmup.enabled = before
    assert ref.steps_ahead == fast.steps_ahead
    assert ref.path.shape == fast.path.shape and np.array_equal(ref.path, fast.path)
    return ref


# ------------------------------------------------------------------------------ by hand
def test_a_rollout_by_hand_zero_force_and_reversal():
    # one memory point p = (2, 0) straight ahead on the goal line; X(0) = (0, 0), heading 0,
    # goal (4, 0), xi = 1, rho0 = 2, Delta = 0.5, holonomic, K = 3, weight c/dtheta = 1
    lidar = Lidar(range=2.0)
    params = LookaheadParams(horizon_steps=3, memory_cell=UNIT_CELL)
    p = np.array([[2.0, 0.0]])
    past = np.zeros((1, 2))  # X(0) only

    # eta = 6:
    # k = 0, X = (0, 0): d = 2 = rho0, outside the cut-off: F = F_att = (4, 0)
    #        -> X(1) = (0, 0) + 0.5 (4, 0)/4 = (0.5, 0)
    # k = 1, X = (0.5, 0): d = 1.5, w = 1/1.5, eta (1/d - 1/rho0)/d^2 = 6 (1/6)/2.25 = 4/9,
    #        F_rep = -(2/3)(4/9) = -8/27 = -0.296; F_att = 3.5; F = (3.204, 0)
    #        (no reversal, W = 20 > t + k) -> X(2) = (1.0, 0)
    # k = 2, X = (1, 0): d = 1, w = 1, F_rep = -6 (1 - 1/2)/1 = -3, F_att = 3: F = 0 exactly
    #        -> zero force: the imagined stall at k = 2, x_lm = (1, 0); score 1 - 1/3
    r = Rollout.from_context(_context(apf=ApfParams(xi=1.0, eta=6.0, step=0.5), lidar=lidar),
                             params)
    assert r.weight == 1.0
    out = _both(p, (0.0, 0.0), 0.0, past, 0, r)
    assert out.steps_ahead == 2
    assert np.array_equal(out.path, [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]])

    # eta = 8: k = 1 as above but F_rep = -(2/3)(8 (1/6)/2.25) = -0.395, F = (3.105, 0)
    #        -> X(2) = (1, 0); k = 2: F_rep = -8 (1/2) = -4, F = 3 - 4 = (-1, 0): the angle to
    #        the last F is 180 deg > 150 deg -> a reversal at k = 2
    r8 = replace(r, eta=8.0)
    out = _both(p, (0.0, 0.0), 0.0, past, 0, r8)
    assert out.steps_ahead == 2
    assert np.array_equal(out.path, [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]])
    # K = 1: the stall is beyond the horizon: none, the path stops at X(1)
    out = _both(p, (0.0, 0.0), 0.0, past, 0, replace(r8, horizon=1))
    assert out.steps_ahead is None
    assert np.array_equal(out.path, [[0.0, 0.0], [0.5, 0.0]])

    # the point behind the robot (heading pi, fov 180 deg: p - X(1) = (1.5, 0) is at 180 deg
    # from the heading, outside fov/2 = 90 deg): no repulsion seen, it walks on to the goal
    # and stops within Delta of it: X = 0.5, 1.0, ... 3.5 (|3.5 - 4| <= 0.5), 7 steps; K = 10
    out = _both(p, (0.0, 0.0), math.pi, past, 0, replace(r, horizon=10, full_circle=False))
    assert out.steps_ahead == 2  # at X(1) the heading is 0 (the move's direction): seen again
    behind = _both(np.array([[-1.0, 0.0]]), (0.0, 0.0), 0.0, past, 0, replace(r, horizon=10))
    assert behind.steps_ahead is None
    assert np.array_equal(behind.path[:, 0], np.arange(8) * 0.5) and len(behind.path) == 8


def test_the_stall_test_starts_with_the_real_trail():
    # no obstacle, goal far ahead: the imagined robot moves 0.1 a step along x. t = 25,
    # W = 20, min progress 0.2 * 20 * 0.1 = 0.4 m. At k = 1 the trail W steps back is the
    # real X(t + 1 - 20) = X(6), past[0] of the last 20 positions
    r = Rollout.from_context(_context(goal=(50.0, 0.0)), LookaheadParams(horizon_steps=5))
    i = np.arange(19, -1, -1.0)  # past[m] = X(t - 19 + m) = X(t - i)
    slow = np.column_stack((-0.01 * i, np.zeros(20)))  # the real robot crawled 0.01 a step
    # k = 1: |X(1) - X(6)| = 0.1 + 0.19 = 0.29 < 0.4: stalled
    out = _both(np.zeros((0, 2)), (0.0, 0.0), 0.0, slow, 25, r)
    assert out.steps_ahead == 1 and out.path[1, 0] == pytest.approx(0.1)
    fast = np.column_stack((-0.1 * i, np.zeros(20)))  # it drove: |X(1) - X(6)| = 2.0
    out = _both(np.zeros((0, 2)), (0.0, 0.0), 0.0, fast, 25, r)
    assert out.steps_ahead is None and len(out.path) == 6
    # a longer past is cut to its last min(t + 1, W) rows; a shorter one is an error
    longer = np.vstack((np.full((7, 2), 99.0), slow))
    assert _both(np.zeros((0, 2)), (0.0, 0.0), 0.0, longer, 25, r).steps_ahead == 1
    with pytest.raises(ValueError, match="past needs"):
        imagine_reference(np.zeros((0, 2)), (0.0, 0.0), 0.0, slow[:5], 25, r)


@pytest.mark.parametrize("model", ["holonomic", "unicycle"])
def test_on_an_open_field_the_rollout_is_the_vehicle_model(model):
    # no points: every imagined step is lmcore.method.vehicle's step along F_att (the norm by
    # sqrt instead of hypot: equal to ~1 ulp)
    vehicle = VehicleParams(model=model, max_turn_deg=20.0)
    r = Rollout.from_context(_context(goal=(3.0, 7.0), vehicle=vehicle),
                             LookaheadParams(horizon_steps=150))
    out = _both(np.zeros((0, 2)), (1.0, 2.0), -2.5, np.array([[1.0, 2.0]]), 0, r)
    x, y, psi = 1.0, 2.0, -2.5
    expected = [(x, y)]
    for _ in range(len(out.path) - 1):
        x, y, psi = vehicle_step(model, x, y, psi, 3.0 - x, 7.0 - y, 0.1, math.radians(20.0))
        expected.append((x, y))
    np.testing.assert_allclose(out.path, expected, rtol=0, atol=1e-12)
    assert out.steps_ahead is None
    assert math.hypot(*(out.path[-1] - (3.0, 7.0))) <= 0.1  # it stopped at the goal


def test_wrap_angle_is_the_vehicle_models():
    values = np.concatenate((np.linspace(-3 * math.pi, 3 * math.pi, 20001),
                             [math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 2 * math.pi,
                              -2 * math.pi, 0.0, np.nextafter(math.pi, 4.0),
                              np.nextafter(-math.pi, -4.0)]))
    for v in values:
        assert wrap_angle(float(v)) == vehicle_wrap(float(v)), v


# ------------------------------------------------------------------------- real stalls
@pytest.mark.parametrize("name", ["u_trap", "wall", "hallway"])
def test_it_stalls_in_imagination_before_the_real_robot(bundled, name):
    _, ep = bundled(name)
    assert ep.outcome == "stuck"
    p = ep.predictors["lookahead"]
    assert p.alarm is not None and p.alarm.step < ep.stuck_step
    rec = p.records[p.alarm.step]
    assert rec.alarm and rec.score >= p.params.threshold
    assert p.alarm.belief == rec.score and p.alarm.steps_remaining == rec.steps_ahead
    assert np.array_equal(p.alarm.x_lm, rec.x_lm)
    assert np.array_equal(rec.x_lm, rec.path[rec.steps_ahead])
    # the imagined stall is near where the real robot got stuck
    assert np.hypot(*(rec.x_lm - ep.final_position)) < 1.5


def test_on_an_open_field_it_never_stalls(bundled):
    _, ep = bundled("open_field")
    assert ep.outcome == "goal"
    p = ep.predictors["lookahead"]
    assert p.alarm is None
    assert [r.score for r in p.records] == [0.0] * len(ep.records)
    assert all(r.steps_ahead is None and r.x_lm is None for r in p.records)


def test_it_stalls_in_front_of_a_wall_across_the_goal(kernels):
    # a wall across the goal direction, unicycle: the real robot gets stuck, the look-ahead
    # said so earlier
    grid = rasterize(empty_grid(20.0, 20.0), [Rectangle((5.0, 12.0), (15.0, 12.5))])
    lidar = Lidar(range=5.0)
    vehicle = VehicleParams(model="unicycle")
    predictor = LookaheadPredictor()
    ep = simulate(grid, (10.0, 3.0), (10.0, 18.0), lidar=lidar, vehicle=vehicle,
                  predictors={"lookahead": predictor}, max_steps=600)
    assert ep.outcome == "stuck"
    assert predictor.alarm is not None and predictor.alarm.step < ep.stuck_step
    assert predictor.context is not None and predictor.context.vehicle == vehicle


# ------------------------------------------------------------------ the imagined sensor
@pytest.mark.parametrize("rho0,distances", [(5.0, (1.0, 2.0, 3.0)), (10.0, (1.0, 3.0, 5.0)),
                                            (3.0, (0.5, 1.0, 2.0))])
@pytest.mark.parametrize("fov_deg,rays", [(180.0, 181), (360.0, 360)])
def test_the_imagined_f_rep_is_the_real_scans_within_25_percent(rho0, distances, fov_deg,
                                                                 rays):
    # facing a straight wall at distance h: the real F_rep of an actual scan (lmcore's own
    # Scanner, eq. 1 over one hit per ray) against the imagined F_rep at the same pose from the
    # memory of that scan, every point with the face-on weight c / dtheta (weights=None, for
    # points whose scans are not known). It leaves out the incidence factor cos(alpha)
    # (module docstring): near the wall it is too strong by int cos^3 / int cos^4
    # = (4/3) / (3 pi / 8) = 1.13, less as the cut-off rho0 narrows the wall seen
    lidar = Lidar(fov_deg=fov_deg, n_rays=rays, range=rho0)
    grid = rasterize(empty_grid(30.0, 20.0), [Rectangle((0.0, 12.0), (30.0, 12.5))])
    scanner = Scanner(grid, lidar)
    r = Rollout.from_context(_context(lidar=lidar), LookaheadParams())
    for h in distances:
        x, y, psi = 15.0, 12.0 - h, math.pi / 2
        _, _, points = scanner.sense(x, y, psi)
        real = repulsive_force(np.array((x, y)), points, r.eta, rho0)
        memory = SeenMemory(0.1)
        memory.add(np.ascontiguousarray(points))
        # F_rep of the imagined sensor: F_tot of the rollout's force minus F_att
        fx, fy = lookahead._force_reference(memory.points, x, y, psi, r)
        imagined = np.array((fx - r.xi * (r.goal_x - x), fy - r.xi * (r.goal_y - y)))
        ratio = imagined[1] / real[1]
        assert 0.75 <= ratio <= 1.25, (h, ratio)
        # along the normal, up to the memory's sampling: the first hit of each cell is at
        # its side the scan reaches first (rays in counter-clockwise order), a shift of up to
        # half a cell along the wall (under 1 % of the force here)
        assert abs(imagined[0]) <= 0.02 * abs(real[1])
        if h <= 1.0:  # near the wall: the incidence bias as derived
            assert ratio == pytest.approx((4.0 / 3.0) / (3.0 * math.pi / 8.0), abs=0.03)


@pytest.mark.parametrize("rho0,distances", [(5.0, (1.0, 2.0, 3.0)), (3.0, (0.5, 1.0, 2.0))])
@pytest.mark.parametrize("fov_deg,rays", [(180.0, 181), (360.0, 360)])
@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 45.0])
def test_the_weighted_memory_gives_back_the_scans_own_f_rep(rho0, distances, fov_deg, rays,
                                                           angle_deg):
    # the memory weighs each cell by the rays of its latest scan times their distance, so at
    # the pose of that scan the imagined F_rep is the real one up to where in its cell each
    # hit fell (one point per cell stands for its rays): within 3 %, for a wall face on and
    # turned 30 and 45 degrees to the map's axes (its cells a staircase, where the face-on
    # weight c / dtheta counts up to twice the rays)
    lidar = Lidar(fov_deg=fov_deg, n_rays=rays, range=rho0)
    a = math.radians(angle_deg)
    normal = np.array((-math.sin(a), math.cos(a)))  # the wall's normal, towards the robot
    along = np.array((math.cos(a), math.sin(a)))
    centre = np.array((15.0, 12.0))
    rows, cols = empty_grid(30.0, 24.0).shape
    xs, ys = np.meshgrid((np.arange(cols) + 0.5) * 0.05, (np.arange(rows) + 0.5) * 0.05)
    rel = np.stack((xs - centre[0], ys - centre[1]), axis=-1)
    across, side = rel @ normal, rel @ along
    grid = OccupancyGrid((across > 0.0) & (across < 0.5) & (np.abs(side) < 12.0), 0.05)
    scanner = Scanner(grid, lidar)
    r = Rollout.from_context(_context(lidar=lidar), LookaheadParams())
    for h in distances:
        x, y = centre - h * normal
        psi = math.atan2(normal[1], normal[0])
        _, _, points = scanner.sense(x, y, psi)
        real = repulsive_force(np.array((x, y)), points, r.eta, rho0)
        memory = SeenMemory(0.1)
        memory.add(np.ascontiguousarray(points), origin=(x, y))
        fx, fy = lookahead._force_reference(memory.points, x, y, psi, r, memory.weights)
        imagined = np.array((fx - r.xi * (r.goal_x - x), fy - r.xi * (r.goal_y - y)))
        assert np.linalg.norm(imagined - real) <= 0.03 * np.linalg.norm(real), (h, imagined,
                                                                              real)


def test_a_cells_weight_is_its_latest_scans_rays_times_their_distance(kernels):
    for fast in (True, False):
        memory = SeenMemory(0.1)
        # three hits in the cell of (2, 0) and one in the cell of (0, 3), seen from (0, 0)
        memory.add(np.array([[2.0, 0.0], [2.02, 0.01], [2.04, 0.0], [0.0, 3.0]]), fast=fast,
                   origin=(0.0, 0.0))
        assert np.array_equal(memory.points, [[2.0, 0.0], [0.0, 3.0]])
        # the last hit of the cell sets its distance: 3 rays at 2.04 m, 1 ray at 3 m
        assert memory.weights.tolist() == [3 * 2.04, 3.0]
        # a later scan from (1, 0) hits the first cell twice: its weight is that scan's alone;
        # the other cell, not hit, keeps its own
        memory.add(np.array([[2.01, 0.0], [2.03, 0.0]]), fast=fast, origin=(1.0, 0.0))
        assert memory.weights == pytest.approx([2 * 1.03, 3.0], abs=1e-15)
        # points without an origin are remembered, not weighed
        memory.add(np.array([[5.0, 5.0]]), fast=fast)
        assert memory.points.shape == (3, 2) and math.isnan(memory.weights[2])
        with pytest.raises(ValueError, match="origin"):
            imagine(memory.points, (0.0, 0.0), 0.0, np.zeros((1, 2)), 0,
                    Rollout.from_context(_context(), LookaheadParams()),
                    weights=memory.weights)


# ----------------------------------------------------------------------------- memory
def test_the_memory_keeps_the_first_hit_per_cell_and_grows(kernels):
    memory = SeenMemory(0.1)
    # cells are floor(p / 0.1 + 1/4): 0.0 and 0.07 share one, 0.08 is the next; a wall face
    # at y = 1.0 +- rounding stays in one row
    memory.add(np.array([[0.0, 1.0], [0.07, 1.0 - 1e-12], [0.08, 1.0 + 1e-12], [0.0, 1.0]]))
    assert np.array_equal(memory.points, [[0.0, 1.0], [0.08, 1.0 + 1e-12]])
    # thousands of points: the arrays and the table double, nothing is lost or repeated,
    # and the plain-Python kernel gives the same memory
    rng = np.random.default_rng(1)
    scans = [np.ascontiguousarray(rng.uniform(-20, 20, (181, 2))) for _ in range(40)]
    fast, slow = SeenMemory(0.1), SeenMemory(0.1)
    for i, scan in enumerate(scans):
        fast.add(scan, origin=(i * 0.1, 0.0))
        slow.add(scan, fast=False, origin=(i * 0.1, 0.0))
    every = np.vstack(scans)
    cells = np.floor(every / 0.1 + 0.25).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    expected = every[np.sort(first)]
    assert np.array_equal(fast.points, expected) and np.array_equal(slow.points, expected)
    # the weights survive the table's rehashing: each cell's is that of its latest scan
    assert np.array_equal(fast.weights, slow.weights)
    origins = np.repeat(np.arange(40) * 0.1, 181)
    latest = {}
    for j, (p, ox) in enumerate(zip(every, origins)):
        key = tuple(np.floor(p / 0.1 + 0.25).astype(np.int64))
        scan = j // 181
        n, s_, _ = latest.get(key, (0, -1, 0.0))
        n = n + 1 if s_ == scan else 1
        latest[key] = (n, scan, n * math.sqrt((p[0] - ox) ** 2 + (p[1] - 0.0) ** 2))
    keys = [tuple(k) for k in np.floor(expected / 0.1 + 0.25).astype(np.int64)]
    assert fast.weights.tolist() == pytest.approx([latest[k][2] for k in keys], rel=1e-14)


# ----------------------------------------------------------------- fast path = reference
def _scene(seed):
    """Random walls and clutter as point clouds, a pose, a goal and a past trail."""
    rng = np.random.default_rng(seed)
    parts = []
    for _ in range(rng.integers(0, 5)):  # wall segments sampled every 0.1 m
        a = rng.uniform(0, 12, 2)
        b = a + rng.uniform(-5, 5, 2)
        n = int(np.hypot(*(b - a)) / 0.1) + 2
        f = np.linspace(0, 1, n)[:, None]
        parts.append(a + f * (b - a))
    parts.append(rng.uniform(0, 12, (int(rng.integers(0, 60)), 2)))
    points = np.round(np.vstack(parts), 4)
    position = rng.uniform(1, 11, 2)
    goal = rng.uniform(0, 12, 2)
    t = int(rng.integers(0, 60))
    past = np.vstack((position + np.cumsum(rng.normal(0, 0.05, (60, 2)), axis=0)[::-1],
                      position))
    return points, position, float(rng.uniform(-math.pi, math.pi)), goal, past, t, rng


@pytest.mark.parametrize("model", ["holonomic", "unicycle"])
@pytest.mark.parametrize("seed", range(30))
def test_the_kernel_is_the_reference_on_random_scenes(model, seed):
    points, position, heading, goal, past, t, rng = _scene(seed)
    lidar = Lidar(fov_deg=float(rng.choice([90.0, 180.0, 270.0, 360.0])),
                  n_rays=int(rng.choice([7, 61, 181])), range=float(rng.uniform(2, 8)))
    vehicle = VehicleParams(model=model, max_turn_deg=float(rng.uniform(5, 180)))
    stuck = StuckParams(window=int(rng.integers(1, 40)))
    context = _context(goal=goal, lidar=lidar, vehicle=vehicle, stuck=stuck,
                       apf=ApfParams(xi=float(rng.uniform(0.2, 2)), eta=float(rng.uniform(1, 20)),
                                     step=float(rng.choice([0.05, 0.1, 0.2]))))
    r = Rollout.from_context(context, LookaheadParams(horizon_steps=int(rng.integers(1, 300))))
    _both(points, position, heading, past, t, r)
    # the weights a memory gives (ray counts times distances), here drawn
    _both(points, position, heading, past, t, r,
          weights=rng.integers(1, 12, len(points)) * rng.uniform(0.2, 8.0, len(points)))


@pytest.mark.parametrize("name", ["u_trap", "side_opening", "office"])
def test_an_episode_through_the_kernels_is_the_reference_episode(bundled, name):
    scenario, ep = bundled(name)
    context = _context(goal=scenario.goal, apf=scenario.apf, lidar=scenario.lidar,
                       stuck=scenario.stuck, vehicle=scenario.vehicle)
    runs = []
    for reference in (True, False):
        predictor = LookaheadPredictor(scenario.params("lookahead"))
        predictor.reset(context)
        before = Warmup.enabled
        Warmup.enabled = not reference
        lookahead._LOOKAHEAD_WARMUP.left = 10 ** 9 if reference else 0
        try:
            for record in ep.records:
                predictor.observe(record)
        finally:
            Warmup.enabled = before
            lookahead._LOOKAHEAD_WARMUP.left = 0
        runs.append(predictor)
    a, b = runs
    assert len(a.records) == len(b.records) == len(ep.records)
    for x, y in zip(a.records, b.records):
        assert (x.score, x.steps_ahead, x.alarm) == (y.score, y.steps_ahead, y.alarm)
        assert np.array_equal(x.path, y.path) and np.array_equal(x.end, y.end)
    assert np.array_equal(a.memory.points, b.memory.points)
    assert np.array_equal(a.memory.weights, b.memory.weights)
    assert np.isfinite(a.memory.weights).all() and (a.memory.weights > 0).all()


# -------------------------------------------------------------------- registry, leakage
def test_it_is_registered_after_the_dbf_and_reads_its_scenario_section(bundled):
    from lmcore.scenarios.scenario import scenario_from_dict, scenario_to_dict

    names = [s.name for s in predictors()]
    assert names.index("lookahead") == names.index("dbf") + 1
    s = spec("lookahead")
    assert s.section == ("ours", "lookahead") and s.score == "score"
    assert s.threshold == "threshold"
    assert s.label == "Look-ahead (ours)"
    made = s.make(keep_areas=False)
    assert isinstance(made, LookaheadPredictor) and not made.keep_areas

    scenario, _ = bundled("wall")
    data = scenario_to_dict(scenario)
    assert data["ours"]["lookahead"] == {"horizon_steps": 100, "memory_cell": 0.1,
                                         "threshold": 0.71}
    data["ours"]["lookahead"] = {"horizon_steps": 40, "threshold": 0.5}
    changed = scenario_from_dict(data, base_dir=scenario.path.parent)
    assert changed.params("lookahead") == LookaheadParams(horizon_steps=40, threshold=0.5)
    for bad in ({"horizon_steps": 0}, {"horizon_steps": 2001}, {"memory_cell": 0.0},
                {"threshold": 0.0}, {"threshold": 1.5}, {"nope": 1}):
        data["ours"]["lookahead"] = bad
        with pytest.raises(ValueError, match=r"ours\.lookahead"):
            scenario_from_dict(data, base_dir=scenario.path.parent)


def test_lmcore_run_json_lists_the_lookahead(capsys):
    from lmcore.cli import main
    from lmcore.scenarios.scenario import bundled_scenarios

    assert main(["run", str(bundled_scenarios()["u_trap"]), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    got = out["predictions"]["lookahead"]
    assert got["step"] is not None and got["step"] < out["stuck_step"]
    assert 0.71 <= got["belief"] <= 1.0 and 1 <= got["steps_remaining"] <= 30


def test_the_leakage_test_covers_it():
    # tests/test_leakage.py checks every registered predictor (world B adds obstacles where no
    # ray reached: the records must not change); it iterates the registry
    assert "lookahead" in {s.name for s in predictors()}


class _NoMap:
    """A context of parameters and the goal only: reading the map fails the test."""

    def __init__(self, scenario):
        self.goal, self.apf, self.lidar = scenario.goal, scenario.apf, scenario.lidar
        self.stuck, self.vehicle = scenario.stuck, scenario.vehicle

    def __getattr__(self, name):
        raise AssertionError(f"the look-ahead read context.{name}")


def test_it_never_reads_the_map(bundled):
    scenario, ep = bundled("office")
    replayed = LookaheadPredictor(scenario.params("lookahead"))
    replayed.reset(_NoMap(scenario))
    for record in ep.records:
        replayed.observe(record)
    original = ep.predictors["lookahead"]
    assert [r.score for r in replayed.records] == [r.score for r in original.records]
    assert (replayed.alarm is None) == (original.alarm is None)


# ---------------------------------------------------------------------------- properties
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), model=st.sampled_from(["holonomic", "unicycle"]),
       horizon=st.integers(1, 150), steps=st.integers(1, 12), keep=st.booleans())
def test_scores_are_in_0_1_and_positions_finite(seed, model, horizon, steps, keep):
    points, position, heading, goal, past, _, rng = _scene(seed)
    predictor = LookaheadPredictor(LookaheadParams(horizon_steps=horizon), keep_areas=keep)
    predictor.reset(_context(goal=goal, vehicle=VehicleParams(model=model)))
    x = position.copy()
    for t in range(steps):
        scan = points[rng.random(len(points)) < 0.5] if len(points) else points
        predictor.observe(StepRecord(t, x.copy(), heading, np.zeros(0), np.zeros(0),
                                     np.ascontiguousarray(scan), np.zeros(2), np.zeros(2),
                                     np.zeros(2)))
        x = x + rng.normal(0, 0.05, 2)
    for rec in predictor.records:
        assert isinstance(rec, LookaheadRecord)
        assert 0.0 <= rec.score <= 1.0
        assert (rec.steps_ahead is None) == (rec.score == 0.0) == (rec.x_lm is None)
        if rec.steps_ahead is not None:
            assert 1 <= rec.steps_ahead <= horizon
            assert rec.score == 1.0 - (rec.steps_ahead - 1) / horizon
            assert np.all(np.isfinite(rec.x_lm))
        assert rec.end.shape == (2,) and np.all(np.isfinite(rec.end))
        assert rec.alarm == (rec.score >= predictor.params.threshold)
        if keep:
            assert rec.path.ndim == 2 and 2 <= len(rec.path) <= horizon + 1
            assert np.all(np.isfinite(rec.path)) and np.array_equal(rec.path[-1], rec.end)
        else:
            assert rec.path is None
