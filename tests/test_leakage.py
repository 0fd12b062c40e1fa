"""No predictor sees more than the sensor returned.

Every registered predictor may use the scans up to the current step (``StepRecord.angles``,
``.ranges``, ``.points``), the robot's own state and history, and the goal; never the map
itself. The test: simulate a world A with every predictor observing; from its records up to a
step ``t`` mark every grid cell a ray crossed (each ray sampled every quarter cell up to its
hit, or its range) and the hit cells; world B is A plus an obstacle in every free cell more
than two cells from all of them and from the robot's path (cells between the rays, inside the
field of view beyond obstacles, behind the robot). Up to ``t`` the sensor cannot tell A from B,
so every predictor's records and alarm up to ``t`` must be the same in both, exactly.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from lmcore.analysis.worlds import WorldRanges, generate_world
from lmcore.config import Lidar, StuckParams, VehicleParams
from lmcore.fastpath import Warmup
from lmcore.method.simulator import StepRecord, simulate
from lmcore.method.world import OccupancyGrid
from lmcore.predictors import predictors
from lmcore.predictors.method2 import (Method2Predictor, method2_scan_horizon, ray_half_spacing,
                                       scan_range_along, scan_range_along_fast)
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario, scenario_from_dict

#: Cells added to B are more than this many cells from every seen cell and the path.
MARGIN = 2


def _run(scenario, grid):
    """One episode on ``grid`` with every registered predictor (the scenario's parameters;
    a predictor the scenario has no parameters for gets its defaults)."""
    made = {s.name: s.make(scenario.params(s.name), keep_areas=True) for s in predictors()}
    return simulate(grid, scenario.start, scenario.goal, apf=scenario.apf,
                    lidar=scenario.lidar, predictors=made, max_steps=scenario.max_steps,
                    stuck=scenario.stuck, vehicle=scenario.vehicle)


def _mark(mask, grid, xs, ys):
    """Set the cells of the points ``(xs, ys)`` (metres) that lie on the map."""
    col = np.floor((xs - grid.origin[0]) / grid.resolution).astype(np.int64)
    row = np.floor((ys - grid.origin[1]) / grid.resolution).astype(np.int64)
    rows, cols = mask.shape
    keep = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    mask[row[keep], col[keep]] = True


def seen_cells(grid, records, rho0) -> np.ndarray:
    """Every cell a ray of ``records`` crossed, up to its hit (and one cell past it, so the
    hit cell is in) or its range ``rho0``; bool, shape ``grid.occupied.shape``."""
    res = grid.resolution
    seen = np.zeros(grid.occupied.shape, dtype=bool)
    s = np.arange(0.0, rho0 + res, res / 4.0)
    for rec in records:
        reach = np.where(np.isfinite(rec.ranges), rec.ranges + res, rho0)
        on = s[None, :] <= reach[:, None]
        xs = rec.position[0] + np.cos(rec.angles)[:, None] * s[None, :]
        ys = rec.position[1] + np.sin(rec.angles)[:, None] * s[None, :]
        _mark(seen, grid, xs[on], ys[on])
        _mark(seen, grid, rec.points[:, 0], rec.points[:, 1])
    return seen


def path_cells(grid, positions) -> np.ndarray:
    """The cells of the segments between consecutive ``positions`` (metres)."""
    path = np.zeros(grid.occupied.shape, dtype=bool)
    for a, b in zip(positions[:-1], positions[1:]):
        n = int(math.ceil(np.hypot(*(b - a)) / (grid.resolution / 4.0))) + 1
        f = np.linspace(0.0, 1.0, n)
        _mark(path, grid, a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
    _mark(path, grid, positions[:, 0], positions[:, 1])
    return path


def unseen_world(grid, records, rho0, positions) -> tuple[OccupancyGrid, np.ndarray]:
    """World B and the cells added to A: every free cell more than :data:`MARGIN` cells from
    the cells ``records`` saw and from the path through ``positions``."""
    near = binary_dilation(seen_cells(grid, records, rho0) | path_cells(grid, positions),
                           structure=np.ones((2 * MARGIN + 1, 2 * MARGIN + 1), dtype=bool))
    added = ~near & ~grid.occupied
    return OccupancyGrid(grid.occupied | added, grid.resolution, grid.origin), added


def same(a, b) -> bool:
    """Exact equality, field by field (arrays: same shape and values, NaN equal to NaN)."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and a.dtype == b.dtype and bool(np.array_equal(
            a, b, equal_nan=a.dtype.kind in "fc"))
    if isinstance(a, (list, tuple)):
        return (type(a) is type(b) and len(a) == len(b)
                and all(same(x, y) for x, y in zip(a, b)))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def first_difference(name, pa, pb, t) -> str | None:
    """Where predictor ``name`` of episode B first differs from A up to step ``t``."""
    ra = [r for r in pa.records if r.t <= t]
    rb = [r for r in pb.records if r.t <= t]
    if len(ra) != len(rb):
        return f"{name}: {len(ra)} records up to t = {t} in A, {len(rb)} in B"
    for x, y in zip(ra, rb):
        if not same(x, y):
            fields = [f.name for f in dataclasses.fields(x)
                      if not same(getattr(x, f.name), getattr(y, f.name))]
            return (f"{name} at step {x.t}: "
                    + ", ".join(f"{f} {getattr(x, f)!r} (A) != {getattr(y, f)!r} (B)"
                                for f in fields if f != "ra") + (" ra" if "ra" in fields else ""))
    alarm_a = pa.alarm if pa.alarm is not None and pa.alarm.step <= t else None
    alarm_b = pb.alarm if pb.alarm is not None and pb.alarm.step <= t else None
    if not same(alarm_a, alarm_b):
        return f"{name}: alarm {alarm_a!r} (A) != {alarm_b!r} (B) up to t = {t}"
    return None


def check_no_leak(scenario, t_fraction):
    """Simulate A and B (see the module docstring) and compare up to ``t``."""
    grid, rho0 = scenario.grid, scenario.lidar.range
    ep_a = _run(scenario, grid)
    t = int(t_fraction * (len(ep_a.records) - 1))
    records = ep_a.records[:t + 1]
    positions = np.array([r.position for r in ep_a.records[:t + 2]] + (
        [ep_a.final_position] if len(ep_a.records) <= t + 1 else []))
    grid_b, added = unseen_world(grid, records, rho0, positions)
    assert added.any(), "world B adds nothing: the test would prove nothing"
    ep_b = _run(scenario, grid_b)
    # the construction: up to t the sensor cannot tell A from B
    assert len(ep_b.records) >= t + 1
    for ra, rb in zip(records, ep_b.records[:t + 1]):
        assert same(ra, rb), f"the scans differ at step {ra.t}: world B is not unseen"
    differences = [d for name in ep_a.predictors
                   if (d := first_difference(name, ep_a.predictors[name],
                                             ep_b.predictors[name], t)) is not None]
    assert not differences, (f"{scenario.name}, t = {t}: a predictor saw cells no ray reached "
                             f"({int(added.sum())} cells added): " + "; ".join(differences))
    return records, added


@pytest.mark.parametrize("t_fraction", [0.5, 1.0])
@pytest.mark.parametrize("name", ["wall", "hallway", "u_trap", "office", "side_opening"])
def test_bundled_scenarios_see_only_the_scans(name, t_fraction):
    check_no_leak(load_scenario(bundled_scenarios()[name]), t_fraction)


#: Sparse and wide sensors: many cells between the rays, and behind the robot.
SPARSE = WorldRanges(sensor_range=(3.0, 5.0), fov_deg=(90.0, 180.0, 270.0, 360.0),
                     rays=(7, 13, 25), distance=(6.0, 10.0))


@pytest.mark.parametrize("t_fraction", [0.3, 1.0])
@pytest.mark.parametrize("family,seed", [("wall", 1), ("gap", 2), ("u_trap", 3),
                                         ("clutter", 4), ("mixture", 5), ("u_trap", 6),
                                         ("wall", 7), ("clutter", 8)])
def test_random_worlds_see_only_the_scans(family, seed, t_fraction):
    world = generate_world(family, seed, SPARSE)
    check_no_leak(scenario_from_dict(world.data), t_fraction)


def test_world_b_adds_cells_between_rays_and_behind_the_robot():
    # the construction reaches where a leak would look: between the rays within the field of
    # view and range, and behind the robot
    scenario = load_scenario(bundled_scenarios()["wall"])
    scenario = scenario.with_changes(lidar=replace(scenario.lidar, n_rays=13))
    ep = _run(scenario, scenario.grid)
    records = ep.records[:1]
    grid = scenario.grid
    _, added = unseen_world(grid, records, scenario.lidar.range,
                            np.array([r.position for r in ep.records[:2]]))
    rows, cols = np.nonzero(added)
    xs = grid.origin[0] + (cols + 0.5) * grid.resolution - records[0].position[0]
    ys = grid.origin[1] + (rows + 0.5) * grid.resolution - records[0].position[1]
    within = np.hypot(xs, ys) < scenario.lidar.range
    off = np.abs((np.arctan2(ys, xs) - records[0].heading + math.pi) % (2 * math.pi) - math.pi)
    assert (within & (off < scenario.lidar.fov / 2)).any()   # between rays, in the FOV
    assert (within & (off > scenario.lidar.fov / 2)).any()   # behind the robot


# ------------------------------------------------------------------ the scan's range along a ray
def test_scan_range_along_reads_the_nearest_ray_and_nothing_outside_the_view():
    lidar = Lidar(fov_deg=180.0, n_rays=5, range=5.0)  # rays 45 deg apart
    heading = 0.25
    angles = heading + lidar.relative_angles()
    ranges = np.array([1.0, 2.0, np.inf, 4.0, 5.0])
    spacing = math.radians(45.0)
    assert ray_half_spacing(lidar) == pytest.approx(spacing / 2)
    assert scan_range_along(angles, ranges, heading + spacing, lidar) == 4.0
    assert scan_range_along(angles, ranges, heading + 0.49 * spacing, lidar) == math.inf
    assert scan_range_along(angles, ranges, heading + 0.51 * spacing, lidar) == 4.0
    # the edge ray stands for half a spacing beyond it, then the field of view ends
    assert scan_range_along(angles, ranges, heading + math.pi / 2 + 0.49 * spacing, lidar) == 5.0
    beyond = heading + math.pi / 2 + 0.51 * spacing
    assert scan_range_along(angles, ranges, beyond, lidar) == math.inf
    assert scan_range_along(angles, ranges, heading + math.pi, lidar) == math.inf  # behind
    assert scan_range_along(angles, ranges, heading - math.pi / 2 + 2 * math.pi, lidar) == 1.0
    # a full circle has no outside: behind is the ray behind
    full = Lidar(fov_deg=360.0, n_rays=8, range=5.0)
    around = heading + full.relative_angles()
    assert scan_range_along(around, np.arange(8.0), heading + math.pi - 0.1, full) == 0.0
    assert scan_range_along(around, np.arange(8.0), heading - math.pi + 0.1, full) == 0.0
    assert scan_range_along(around, np.arange(8.0), heading + 3.0 * math.pi / 4, full) == 7.0


def test_method2_reads_the_scan_not_the_map():
    # a record whose scan saw nothing along F_tot: no horizon, whatever the map holds
    lidar = Lidar(fov_deg=180.0, n_rays=3, range=5.0)
    angles = lidar.relative_angles()
    ranges = np.array([0.5, np.inf, 0.5])
    f_tot = np.array([math.cos(0.3), math.sin(0.3)])
    assert method2_scan_horizon(angles, ranges, f_tot, lidar) == math.inf
    predictor = Method2Predictor()
    predictor.reset(_NoMap(lidar))
    predictor.observe(StepRecord(0, np.zeros(2), 0.0, angles, ranges, np.zeros((0, 2)),
                                 np.zeros(2), np.zeros(2), f_tot))
    assert predictor.records[0].horizon == math.inf and predictor.alarm is None
    predictor.observe(StepRecord(1, np.zeros(2), 0.0, angles, ranges, np.zeros((0, 2)),
                                 np.zeros(2), np.zeros(2), np.array([0.0, -1.0])))
    assert predictor.records[1].horizon == 0.5 and predictor.alarm.step == 1


class _NoMap:
    """A context with the sensor's and the field's parameters and the goal, and no map: any
    other attribute (``grid``, ``scanner``) fails the test."""

    def __init__(self, lidar, goal=np.zeros(2), apf=None, stuck=StuckParams(),
                 vehicle=VehicleParams()):
        self.lidar, self.goal, self.apf = lidar, goal, apf
        self.stuck, self.vehicle = stuck, vehicle  # parameters, not the map

    def __getattr__(self, name):
        raise AssertionError(f"a predictor read context.{name}")


@settings(max_examples=300, deadline=None)
@given(fov=st.sampled_from([1.0, 45.0, 90.0, 180.0, 270.0, 359.0, 360.0]),
       n=st.integers(1, 400), heading=st.floats(-20.0, 20.0),
       direction=st.floats(-20.0, 20.0) | st.sampled_from([0.0, math.pi, -math.pi]),
       seed=st.integers(0, 1000))
def test_scan_range_along_fast_is_the_reference(fov, n, heading, direction, seed):
    lidar = Lidar(fov_deg=fov, n_rays=n, range=5.0)
    angles = heading + lidar.relative_angles()
    rng = np.random.default_rng(seed)
    ranges = np.where(rng.random(n) < 0.3, np.inf, rng.uniform(0.0, 5.0, n))
    # also exactly on a ray, and exactly half-way between two
    for d in (direction, float(angles[seed % n]),
              float((angles[seed % n] + angles[(seed + 1) % n]) / 2)):
        expected = scan_range_along(angles, ranges, d, lidar)
        Warmup.enabled = False  # the kernel, not its warm-up
        try:
            got = scan_range_along_fast(angles, ranges, d, lidar)
        finally:
            Warmup.enabled = True
        assert got == expected or (math.isnan(got) and math.isnan(expected))


@pytest.mark.parametrize("name", ["wall", "side_opening", "office"])
def test_every_predictor_runs_without_the_map(name):
    # replayed on a context without the map, every predictor gives the same records and alarm
    scenario = load_scenario(bundled_scenarios()[name])
    ep = _run(scenario, scenario.grid)
    context = _NoMap(scenario.lidar, scenario.goal, scenario.apf, scenario.stuck,
                     scenario.vehicle)
    for spec in predictors():
        replayed = spec.make(scenario.params(spec.name), keep_areas=True)
        replayed.reset(context)
        for record in ep.records:
            replayed.observe(record)
        assert first_difference(spec.name, ep.predictors[spec.name], replayed,
                                len(ep.records)) is None
    # and Method II's horizon is its readable reference, step by step
    assert [r.horizon for r in ep.predictors["method2"].records] == [
        method2_scan_horizon(r.angles, r.ranges, r.f_tot, scenario.lidar) for r in ep.records]


# ---------------------------------------------------------------------------- the responses
def _respond(scenario, grid, name):
    """One episode on ``grid`` with the response ``name`` acting at stalls only."""
    from lmcore.responses import make

    return simulate(grid, scenario.start, scenario.goal, apf=scenario.apf,
                    lidar=scenario.lidar, predictors={}, max_steps=scenario.max_steps,
                    stuck=scenario.stuck, vehicle=scenario.vehicle, response=make(name))


@pytest.mark.parametrize("response", ["random_walk", "virtual_obstacle", "replan"])
@pytest.mark.parametrize("world", ["u_trap", ("u_trap", 3), ("clutter", 5), ("gap", 16),
                                   ("mixture", 7)])
def test_a_response_sees_only_the_scans(world, response):
    """A response steers by what the sensor returned: in a world B that differs from A only
    where no ray of A's whole episode looked, the vehicle drives the same path and the
    response does the same things (the simulated helper of ask_human reads the true map by
    design and is left out)."""
    scenario = (load_scenario(bundled_scenarios()[world]) if isinstance(world, str)
                else scenario_from_dict(generate_world(world[0], world[1], SPARSE).data))
    ep_a = _respond(scenario, scenario.grid, response)
    assert ep_a.stalls, "the response never acted: the test would prove nothing"
    grid_b, added = unseen_world(scenario.grid, ep_a.records, scenario.lidar.range,
                                 ep_a.positions())
    assert added.any()
    ep_b = _respond(scenario, grid_b, response)
    assert ep_b.outcome == ep_a.outcome and ep_b.stalls == ep_a.stalls
    np.testing.assert_array_equal(ep_b.positions(), ep_a.positions())
    def done(ep):  # what the response did, without how long its planning took
        return [(t, kind, {k: v for k, v in d.items() if k != "ms"})
                for t, kind, d in ep.response.events]

    assert same(done(ep_b), done(ep_a))
