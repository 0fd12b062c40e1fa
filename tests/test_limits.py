"""The stated limits (lmcore/scenarios/limits.py): the schema agrees with the constants, each limit has
its own message, and the inputs that used to crash or exhaust memory are refused (or, where
they are legitimate, run within the limits)."""

import copy
import functools
import json
import math

import numpy as np
import pytest

from lmcore.scenarios import limits
from lmcore.predictors.dbf import sector_resolution
from lmcore.analysis.experiment import run_scenario
from lmcore.scenarios.scenario import ScenarioError, bundled_scenarios, scenario_from_dict, scenario_schema
from lmcore.method.world import OccupancyGrid, Rectangle, Segment, empty_grid, rasterize


def wall() -> dict:
    return json.loads(bundled_scenarios()["wall"].read_text())


def changed(**changes) -> dict:
    """The wall scenario with ``section__key=value`` changes (``max_steps=...`` at the top)."""
    data = wall()
    for name, value in changes.items():
        *sections, key = name.split("__")
        target = data
        for section in sections:
            target = target.setdefault(section, {})
        target[key] = value
    return data


def problems(data: dict) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source="wall.json")
    return info.value.problems


def _limited_bounds(node, path=()):
    """Every ``(path, keyword, bound, constant name)`` the schema marks with ``x-limit``."""
    if isinstance(node, dict):
        for keyword, name in node.get("x-limit", {}).items():
            yield path, keyword, node[keyword], name
        for key, value in node.items():
            yield from _limited_bounds(value, path + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _limited_bounds(value, path + (i,))


def test_every_x_limit_bound_of_the_schema_is_its_constant():
    bounds = list(_limited_bounds(scenario_schema()))
    assert len(bounds) >= 14
    for path, keyword, bound, name in bounds:
        sign = -1 if name.startswith("-") else 1
        assert bound == sign * getattr(limits, name.lstrip("-")), (path, keyword)


def test_schema_lengths_and_counts_are_the_constants():
    schema = scenario_schema()
    assert schema["properties"]["name"]["maxLength"] == limits.MAX_NAME_CHARS
    assert schema["properties"]["description"]["maxLength"] == limits.MAX_DESCRIPTION_CHARS
    assert schema["$defs"]["map"]["properties"]["obstacles"]["maxItems"] == limits.MAX_OBSTACLES
    polygon = [b["then"] for b in schema["$defs"]["obstacle"]["allOf"]
               if b["if"]["properties"]["type"]["const"] == "polygon"][0]
    assert polygon["properties"]["points"]["allOf"] == [{"maxItems": limits.MAX_POLYGON_POINTS}]


def test_the_bundled_scenarios_are_well_within_the_limits():
    for path in bundled_scenarios().values():
        data = json.loads(path.read_text())
        sensor = data.get("sensor", {})
        cells = limits.area_cells(sensor.get("range", 5.0),
                                  data.get("predictor", {}).get("area_resolution", 0.1))
        assert cells * data.get("max_steps", 1000) <= limits.MAX_AREA_SNAPSHOT_CELLS / 10
        assert sensor.get("rays", 181) * data.get("max_steps", 1000) <= limits.MAX_RAY_READINGS / 10


def test_area_cells_by_hand():
    # a 5 m range at 0.1 m: a side of 3 * 5 / 0.1 = 150 cells, 150^2 = 22,500
    assert limits.area_cells(5.0, 0.1) == 22_500
    # 8 m at 0.024 m: 3 * 8 / 0.024 = 1000 (to within a rounding), 1000^2 = 1e6: the limit
    assert limits.area_cells(8.0, 0.024) in (1_000_000, 1_002_001)


# Each limit with its own message; the inputs are those of the hostile-input report.
LIMIT_MESSAGES = {
    "circle of radius 1e308": (
        changed(map__obstacles=[{"type": "circle", "center": [10, 10], "radius": 1e308}]),
        "map.obstacles[0].radius: must be <= 1000000, the stated limit "
        "lmcore.scenarios.limits.MAX_COORDINATE (got 1e+308)"),
    "map width 1e308": (
        changed(map__width=1e308),
        "map.width: must be <= 1000000, the stated limit lmcore.scenarios.limits.MAX_COORDINATE"),
    "resolution 1e-320": (
        changed(map__resolution=1e-320),
        "map.resolution: must be >= 0.001, the stated limit lmcore.scenarios.limits.MIN_RESOLUTION"),
    "rectangle spanning +-1e308": (
        changed(map__obstacles=[{"type": "rectangle", "min": [-1e308, 5], "max": [1e308, 6]}]),
        "map.obstacles[0].min[0]: must be >= -10000000, the stated limit "
        "lmcore.scenarios.limits.MAX_POSITION"),
    "goal at 1e308": (
        changed(goal=[1e308, 1e308]),
        "goal[0]: must be <= 10000000, the stated limit lmcore.scenarios.limits.MAX_POSITION"),
    "xi 1e-170 (underflow)": (
        changed(apf__xi=1e-170),
        "apf.xi: must be >= 1e-06, the stated limit lmcore.scenarios.limits.MIN_GAIN (got 1e-170)"),
    "xi 1e308 (overflow)": (
        changed(apf__xi=1e308), "apf.xi: must be <= 1000000, the stated limit lmcore.scenarios.limits.MAX_GAIN"),
    "eta 1e-300": (
        changed(apf__eta=1e-300), "apf.eta: must be 0 (no repulsion) or at least 1e-06"),
    "sensor range 1000": (
        changed(sensor__range=1000.0),
        "sensor.range: must be <= 30, the stated limit lmcore.scenarios.limits.MAX_SENSOR_RANGE"),
    "rays 1e20 (a float that counts as an integer)": (
        changed(sensor__rays=1e20),
        "sensor.rays: must be <= 3600, the stated limit lmcore.scenarios.limits.MAX_RAYS"),
    "rays 10,000,000": (
        changed(sensor__rays=10_000_000),
        "sensor.rays: must be <= 3600, the stated limit lmcore.scenarios.limits.MAX_RAYS (got 10000000)"),
    "max_steps 1e6": (
        changed(max_steps=1_000_000),
        "max_steps: must be <= 100000, the stated limit lmcore.scenarios.limits.MAX_STEPS (got 1000000)"),
    "max_steps 1.5e300 (saved files were rejected)": (
        changed(max_steps=1.5e300), "max_steps: must be <= 100000, the stated limit"),
    "area_resolution 0.001": (
        changed(predictor__area_resolution=0.001),
        "predictor.area_resolution: must be at least 0.012 m for a 8 m sensor range (got 0.001): "
        "the area raster would have 576,000,000 cells, more than 4,000,000"),
    "step 1e-6 within an 8 m range": (
        changed(apf__step=0.001),
        "apf.step: must be at least sensor.range / 1000 = 0.008 m (got 0.001)"),
    "max_steps x rays": (
        changed(max_steps=100_000, sensor__rays=3600),
        "max_steps: must be at most 2,777 with 3600 rays (got 100,000)"),
    "max_steps x area cells": (
        changed(max_steps=100_000, predictor__area_resolution=0.03),
        "max_steps: must be at most 1,562 with an area raster of 640,000 cells (got 100,000)"),
    "10 MB name": (changed(name="n" * 10_000_000), "name: must have at most 200 characters"),
    "name with a newline": (changed(name="a\nb"), 'name: must be printable text on one line'),
    "100,001 obstacles": (
        changed(map__obstacles=[{"type": "circle", "center": [1, 1], "radius": -1}] * 100_001),
        "map.obstacles: must have at most 10,000 obstacles, the stated limit "
        "lmcore.scenarios.limits.MAX_OBSTACLES (got 100,001)"),
    "arrays nested 950 deep": (
        changed(description=functools.reduce(lambda inner, _: [inner], range(950), [])),
        "nested more than 20 arrays or objects deep"),
}


@pytest.mark.parametrize("case", list(LIMIT_MESSAGES))
def test_each_limit_has_its_own_message(case):
    data, expected = LIMIT_MESSAGES[case]
    found = problems(data)
    assert any(expected in p for p in found), found


def test_a_lone_surrogate_in_the_name_is_refused():
    found = problems(json.loads(json.dumps(wall()).replace('"wall"', '"\\ud800"', 1)))
    assert found == ['wall.json: name: must be valid Unicode text (got "\\ud800", a lone surrogate)']


def test_problem_lines_are_deduplicated_in_linear_time():
    # 10,000 distinct bad obstacles (the quadratic `line not in lines` took ~7 s for 10,000
    # and > 60 s for 100,000); this is a correctness test: the same lines, each once
    data = changed(map__obstacles=[{"type": "circle", "center": [1, 1], "radius": -1 - i % 3}
                                   for i in range(10_000)])
    found = problems(data)
    assert len(found) == 10_000 and len(set(found)) == 10_000
    assert found[0] == "wall.json: map.obstacles[0].radius: must be > 0 (got -1)"


def test_a_1000_km_segment_is_clipped_to_the_map():
    # 2e6 m sampled every 0.05/4 m would be 1.6e8 points (2.5 GB); clipped to the 2 m map
    # plus one cell each side it is (2.1 / 0.0125) + 1 = 169 points
    grid = empty_grid(2.0, 2.0, 0.05)
    long = rasterize(grid, [Segment((-1e6, 1.0), (1e6, 1.0), 0.01)])
    short = rasterize(grid, [Segment((-0.5, 1.0), (2.5, 1.0), 0.01)])
    assert long == short and long.occupied[20].all()


def test_a_1e6_m_thin_rectangle_marks_only_the_map():
    grid = empty_grid(2.0, 2.0, 0.05)
    long = rasterize(grid, [Rectangle((-1e6, 1.0), (1e6, 1.01))])
    short = rasterize(grid, [Rectangle((-0.5, 1.0), (2.5, 1.01))])
    assert long == short and long.occupied[20].all() and long.occupied.sum() == 40


def test_the_largest_accepted_values_run_to_an_outcome():
    # every per-value limit at its worst that the combined limits allow together
    data = changed(sensor__range=limits.MAX_SENSOR_RANGE, sensor__rays=limits.MAX_RAYS,
                   apf__step=limits.MAX_SENSOR_RANGE / limits.MAX_RANGE_STEPS,
                   max_steps=30)
    episode = run_scenario(scenario_from_dict(data))
    assert episode.outcome in ("goal", "stuck", "collision", "out_of_bounds", "max_steps")
    assert math.isfinite(episode.final_position[0])


def test_a_ros_map_with_a_tiny_resolution_is_refused(tmp_path):
    from lmcore.scenarios.rosmap import save_ros_map

    grid = OccupancyGrid(empty_grid(1.0, 1.0, 0.05).occupied, 1e-320)
    save_ros_map(grid, tmp_path / "tiny.yaml")
    data = {"version": 1, "map": {"ros_map": "tiny.yaml"}, "start": [0, 0], "goal": [1, 1]}
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source="s.json", base_dir=tmp_path)
    assert "resolution must be in [0.001, 1000000.0] m (got 1e-320)" in str(info.value)


def test_copies_of_a_scenario_are_not_aliased():
    data = changed(max_steps=10)
    before = copy.deepcopy(data)
    scenario_from_dict(data)
    assert data == before  # validation does not change the caller's dictionary


# ---------------------------------------------------------------------------------------------
# No accepted scenario crashes: a property over the whole accepted range
# ---------------------------------------------------------------------------------------------

from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402


@st.composite
def accepted_parameters(draw) -> dict:
    """Sensor, APF and predictor values anywhere in the accepted range (the wall map), with
    the combined limits applied as the checks state them."""
    rho0 = draw(st.floats(0.05, limits.MAX_SENSOR_RANGE))
    step = draw(st.floats(max(limits.MIN_STEP, rho0 / limits.MAX_RANGE_STEPS), 1.0))
    fov_deg = draw(st.floats(0.0, 360.0, exclude_min=True))
    finest = 3.0 * rho0 / math.isqrt(limits.MAX_AREA_CELLS)
    # the area cell: the default (null), or between the memory limit's finest and the 1 %
    # cell of the sector (coarser ones are refused: DbfParams.area_problem)
    coarsest = sector_resolution(rho0, math.radians(fov_deg))
    area = draw(st.none() | st.floats(finest * 1.001, max(finest * 1.001, coarsest)))
    return {
        "apf": {"xi": draw(st.floats(limits.MIN_GAIN, limits.MAX_GAIN)),
                "eta": draw(st.just(0.0) | st.floats(limits.MIN_GAIN, limits.MAX_GAIN)),
                "step": step},
        "sensor": {"fov_deg": fov_deg,
                   "rays": draw(st.integers(2, limits.MAX_RAYS)), "range": rho0},
        "predictor": {"area_resolution": area,
                      "parallel_tol_deg": draw(st.floats(0.0, 180.0))},
        "max_steps": draw(st.integers(1, 25)),  # bounded here for time; memory is per step
    }


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          derandomize=True)
@given(params=accepted_parameters())
def test_every_accepted_scenario_runs_to_an_outcome(params):
    data = wall()
    data.update(params)
    try:
        scenario = scenario_from_dict(data)
    except ScenarioError:  # e.g. the goal within one step of the start: refused, fine
        return
    episode = run_scenario(scenario)
    assert episode.outcome in ("goal", "stuck", "collision", "out_of_bounds", "max_steps")
    assert all(math.isfinite(v) for v in episode.final_position)


@pytest.mark.parametrize("name, changes, field", [
    ("wall", {"sensor": {"fov_deg": 0.5}}, "sensor.fov_deg"),
    ("office", {"sensor": {"fov_deg": 1.1}}, "sensor.fov_deg"),
    ("wall", {"predictor": {"area_resolution": 75.0}}, "predictor.area_resolution"),
])
def test_the_reported_plausible_inputs_are_refused_in_one_line(name, changes, field):
    # These crashed with an empty AOI (ZeroDivisionError); the area raster cannot measure
    # their sensing sector within 1 %, so they are refused with one line naming the field.
    data = json.loads(bundled_scenarios()[name].read_text())
    for section, values in changes.items():
        data.setdefault(section, {}).update(values)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source=f"{name}.json", base_dir=bundled_scenarios()[name].parent)
    lines = str(info.value).splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{name}.json: {field}: "), lines


def test_a_dropped_hypothesis_keeps_only_what_drawing_needs():
    # every hypothesis of an episode is kept; a dropped one held ~35 bytes per AOI cell
    # (centres, indices, RA flags, the unseen list) and the AOI 1e6-cell worst case of
    # 1000 steps took 3.3 GB; now aoi + ra (1 byte per raster cell each) + the AOI cell
    # indices (8 bytes per AOI cell)
    data = changed(stuck={"reverse_deg": 180.0, "window": 100_000, "min_progress_fraction": 0.0},
                   max_steps=400)
    dbf = run_scenario(scenario_from_dict(data)).predictors["dbf"]
    dropped = dbf.hypotheses[:-1]
    assert dropped, "the wall's episode drops at least one hypothesis"
    for hyp in dropped:
        held = sum(v.nbytes for v in vars(hyp).values() if isinstance(v, np.ndarray))
        cells = hyp.aoi.size
        aoi_cells = int(hyp.aoi.sum())
        assert held <= 2 * cells + 8 * aoi_cells + 10_000  # + group A, points, vectors
        assert hyp.aoi_area > 0 and hyp.ua.shape == hyp.aoi.shape  # drawing still works


def test_a_segment_of_subnormal_length_rasterises_without_overflow():
    # found by test_random_valid_scenarios_round_trip: q / p with p = 2.2e-308 overflowed
    grid = empty_grid(4.0, 4.0, 0.2)
    with np.errstate(all="raise"):
        out = rasterize(grid, [Segment((-1.0, 2.0), (-1.0 + 2.2250738585072014e-308, 2.0), 0.25),
                               Segment((0.0, 2.0), (2.2250738585072014e-308, 2.0), 0.25)])
    assert out.occupied[10, 0]


# ---------------------------------------------------------------------------------------------
# Work: the cells rasterisation tests (issue 20, item 14's leftover)
# ---------------------------------------------------------------------------------------------

def _circles_file(path, count: int) -> str:
    """``count`` circles of radius 1000 m centred 850 m left of the largest map (a 353 m
    square at 0.05 m): each covers the map's left 150 m, so each costs its clipped box."""
    data = {"version": 1, "name": "many", "map": {
        "width": 353, "height": 353, "resolution": 0.05,
        "obstacles": [{"type": "circle", "center": [-850, 176.5], "radius": 1000}] * count},
        "start": [300, 10], "goal": [340, 20]}
    path.write_text(json.dumps(data))
    return str(path)


def test_rasterisation_work_has_its_own_limit_through_lmcore_run(tmp_path):
    """10,000 circles each covering part of a 353 m map: ~2e11 cell tests, ~9 minutes of
    drawing before this limit; now refused at once with one line naming the limit (exit 2)."""
    import subprocess
    import sys
    import time

    path = _circles_file(tmp_path / "many.json", 10_000)
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-m", "lmcore", "run", path], capture_output=True,
                         text=True, timeout=60)
    took = time.monotonic() - t0
    assert res.returncode == 2 and res.stdout == "", res.stderr
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr, res.stderr
    assert ("many.json: map.obstacles: drawing them into the map would take 211,941,200,000 "
            "cell tests, more than 2,000,000,000, the stated limit "
            "lmcore.scenarios.limits.MAX_RASTER_CELL_TESTS") in res.stderr
    assert took < 20, f"refused after {took:.1f} s"


def test_raster_work_counts_boxes_and_skips_what_fills():
    from lmcore.method.world import Circle, Polygon, raster_work

    grid = empty_grid(10.0, 10.0, 0.1)  # 100 x 100 cells
    assert raster_work(grid, []) == 0
    # a small circle: its 2 m box (20 x 20 cells) and the spare cells round it
    assert raster_work(grid, [Circle((5.0, 5.0), 1.0)]) == 24 * 24
    # a polygon tests its box once per edge
    square = Polygon([(4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)])
    assert raster_work(grid, [square]) == 4 * 24 * 24
    # a circle holding the whole map fills it: it and every later shape cost nothing
    assert raster_work(grid, [Circle((5.0, 5.0), 1e5)] + [Circle((-850, 5.0), 900)] * 100) == 0
    # off the map: nothing
    assert raster_work(grid, [Circle((50.0, 50.0), 1.0)]) == 0
    # the bundled scenarios are far within the limit
    from lmcore.scenarios.scenario import bundled_scenarios, load_scenario

    for name, path in bundled_scenarios().items():
        s = load_scenario(path)
        assert raster_work(s.grid, s.obstacles) < limits.MAX_RASTER_CELL_TESTS / 1000, name
