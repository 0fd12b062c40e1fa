"""Scenario files (contracts.md): every rule rejected with its exact message, and round trips.

Messages are checked exactly: they are what a user reads when a file is wrong.
"""

from __future__ import annotations

import copy
from dataclasses import replace
import json
import math
from pathlib import Path
import subprocess
import sys

from hypothesis import given, settings, strategies as st
from jsonschema import Draft202012Validator
import numpy as np
from PIL import Image
import pytest
import yaml

import lmcore
from lmcore.config import ApfParams, Lidar, StuckParams
from lmcore.predictors.dbf import DbfParams, sector_resolution
from lmcore.predictors.method2 import Method2Params
from lmcore.predictors.method1 import Method1Params
from lmcore.scenarios.limits import MAX_AREA_SNAPSHOT_CELLS, MAX_RAY_READINGS, MAX_STEPS, area_cells
from lmcore.scenarios.scenario import (
    Scenario,
    ScenarioError,
    bundled_scenarios,
    data_dir,
    load_scenario,
    save_scenario,
    scenario_from_dict,
    scenario_schema,
    scenario_to_dict,
)
from lmcore.method.world import Circle, OccupancyGrid, Polygon, Rectangle, Segment

# The example of contracts.md, copied verbatim.
CONTRACT_EXAMPLE = """
{
  "version": 1,
  "name": "wall",
  "description": "Case 1 of the paper: a long wall across the line to the goal",
  "map": {
    "width": 40.0, "height": 40.0, "resolution": 0.05,
    "obstacles": [
      {"type": "rectangle", "min": [5.0, 25.0], "max": [35.0, 25.5]},
      {"type": "circle", "center": [10.0, 10.0], "radius": 1.0},
      {"type": "polygon", "points": [[1, 1], [2, 1], [1.5, 2]]},
      {"type": "segment", "from": [0, 30], "to": [10, 30], "thickness": 0.2}
    ]
  },
  "start": [20.0, 11.4],
  "goal": [20.0, 38.0],
  "apf": {"xi": 1.0, "eta": 10.0, "step": 0.1},
  "sensor": {"fov_deg": 180.0, "rays": 181, "range": 5.0},
  "predictor": {"gamma": 0.85, "parallel_tol_deg": 2.0, "recheck_parallel": true},
  "baselines": {"method1": {"beta_deg": 90.0, "w_pass": 0.6}, "method2": {"lambda_stagnation": 5.0}},
  "max_steps": 1000
}
"""

MINIMAL = {"version": 1, "map": {"width": 10.0, "height": 8.0}, "start": [1.0, 1.0], "goal": [9.0, 7.0]}


def example() -> dict:
    return json.loads(CONTRACT_EXAMPLE)


def problems(data, source="wall.json") -> list[str]:
    """The problems scenario_from_dict reports for ``data`` (fails if it accepts it)."""
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source=source)
    assert str(info.value) == "\n".join(info.value.problems)
    return info.value.problems


def changed(**top) -> dict:
    """The contract example with top-level keys replaced (``None`` deletes the key)."""
    data = example()
    for key, value in top.items():
        if value is None:
            del data[key]
        else:
            data[key] = value
    return data


def with_section(section: str, **values) -> dict:
    data = example()
    data.setdefault(section, {}).update(values)
    return data


def with_obstacle(obstacle) -> dict:
    """The contract example with one more obstacle, ``map.obstacles[4]``."""
    data = example()
    data["map"]["obstacles"].append(obstacle)
    return data


# ---------------------------------------------------------------------------------------------
# The schema file and the contract's example
# ---------------------------------------------------------------------------------------------


def test_schema_is_a_valid_draft_2020_12_schema_shipped_in_the_package():
    schema = scenario_schema()
    Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    shipped = Path(lmcore.__file__).parent / "scenarios" / "schema" / "scenario.schema.json"
    robot = json.loads(shipped.read_text(encoding="utf-8"))
    # the shipped file holds the robot's sections; each predictor's comes from the registry
    from lmcore.predictors import predictors

    placed = {spec.section: spec.schema for spec in predictors()}
    assert placed[("predictor",)] == schema["properties"]["predictor"]
    for path, fragment in placed.items():
        node = schema["properties"]
        for key in path[:-1]:
            node = node[key]["properties"]
        assert node[path[-1]] == fragment
    # the response section comes from the responses' registry
    from lmcore.responses import section_schema

    assert schema["properties"]["response"] == section_schema()
    assert {k: v for k, v in schema["properties"].items()
            if k not in {p[0] for p in placed} | {"response"}} == robot["properties"]
    assert {k: v for k, v in schema.items() if k != "properties"} == {
        k: v for k, v in robot.items() if k != "properties"}
    assert list(schema["properties"])[:9] == ["version", "name", "description", "map", "start",
                                              "goal", "apf", "sensor", "predictor"]


def test_schema_uses_no_format_and_rfc3987_syntax_is_left_importable():
    # lmcore.scenarios.scenario imports jsonschema without rfc3987_syntax (its only use in jsonschema is
    # the iri formats, ~1 s of grammar building): sound only while the schema checks no format
    def keys(node):
        if isinstance(node, dict):
            for k, v in node.items():
                yield k
                yield from keys(v)
        elif isinstance(node, list):
            for v in node:
                yield from keys(v)

    assert "format" not in set(keys(scenario_schema()))
    code = ("import sys, lmcore.scenarios.scenario; print('rfc3987_syntax' in sys.modules); "
            "import rfc3987_syntax; print(rfc3987_syntax.is_valid_syntax('iri', 'http://a/b'))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False", "True"]


def test_contract_example_passes_the_bare_schema():
    assert list(Draft202012Validator(scenario_schema()).iter_errors(example())) == []


def test_contract_example_loads_into_the_expected_dataclasses(tmp_path):
    path = tmp_path / "wall.json"
    path.write_text(CONTRACT_EXAMPLE, encoding="utf-8")
    s = load_scenario(path)

    assert s.name == "wall"
    assert s.description == "Case 1 of the paper: a long wall across the line to the goal"
    assert s.path == path and s.ros_map is None and s.ros_map_path is None
    assert s.obstacles == [
        Rectangle((5.0, 25.0), (35.0, 25.5)),
        Circle((10.0, 10.0), 1.0),
        Polygon(((1.0, 1.0), (2.0, 1.0), (1.5, 2.0))),
        Segment((0.0, 30.0), (10.0, 30.0), 0.2),
    ]
    assert s.start.dtype == np.float64 and s.start.shape == (2,)
    np.testing.assert_array_equal(s.start, [20.0, 11.4])
    np.testing.assert_array_equal(s.goal, [20.0, 38.0])
    assert s.apf == ApfParams(xi=1.0, eta=10.0, step=0.1)
    assert s.lidar == Lidar(fov_deg=180.0, n_rays=181, range=5.0)
    # area_resolution and occlusion are absent: the defaults of method.md
    assert s.dbf == DbfParams(gamma=0.85, parallel_tol_deg=2.0, recheck_parallel=True)
    assert s.method1 == Method1Params(beta_deg=90.0, w_pass=0.6)
    assert s.method2 == Method2Params(lambda_stagnation=5.0)
    assert s.stuck == StuckParams()
    assert s.halt_on_prediction is False
    assert s.max_steps == 1000

    # 40 m at 0.05 m per cell: 800 x 800 cells; the base grid is empty, the grid has the shapes.
    assert s.base_grid.shape == (800, 800) and not s.base_grid.occupied.any()
    assert s.grid.shape == (800, 800) and s.grid.resolution == 0.05 and s.grid.origin == (0.0, 0.0)
    assert s.grid.is_occupied((20.0, 25.25))  # the wall
    assert s.grid.is_occupied((10.0, 10.0))  # the circle
    assert s.grid.is_occupied((5.0, 30.0))  # the segment
    assert not s.grid.is_occupied((20.0, 11.4))
    assert "wall" in repr(s) and "800x800" in repr(s)


def test_minimal_scenario_takes_every_default_and_its_name_from_the_file(tmp_path):
    path = tmp_path / "minimal.json"
    path.write_text(json.dumps(MINIMAL), encoding="utf-8")
    s = load_scenario(str(path))
    assert s.name == "minimal" and s.description == "" and s.obstacles == []
    assert s.grid.shape == (160, 200) and s.grid.resolution == 0.05  # 8 m x 10 m at 0.05 m
    assert (s.apf, s.lidar, s.dbf) == (ApfParams(), Lidar(), DbfParams())
    assert (s.method1, s.method2, s.stuck) == (Method1Params(), Method2Params(), StuckParams())
    assert s.halt_on_prediction is False and s.max_steps == 1000
    assert scenario_from_dict(MINIMAL).name == "unnamed"
    assert scenario_from_dict(MINIMAL, source="dir/corridor.json").name == "corridor"


def test_integer_numbers_become_floats_and_integer_fields_ints():
    data = copy.deepcopy(MINIMAL)
    data["map"] = {"width": 10, "height": 8, "resolution": 1}
    data["apf"] = {"xi": 1, "eta": 0, "step": 1}
    data["sensor"] = {"rays": 9.0, "fov_deg": 90}
    data["stuck"] = {"window": 5.0}
    data["start"], data["goal"] = [1, 1], [9, 7]
    s = scenario_from_dict(data)
    assert s.apf == ApfParams(1.0, 0.0, 1.0) and type(s.apf.xi) is float
    assert type(s.lidar.n_rays) is int and s.lidar.n_rays == 9 and type(s.lidar.fov_deg) is float
    assert type(s.stuck.window) is int
    assert s.grid.shape == (8, 10)


def test_extensions_are_read():
    data = changed(halt_on_prediction=True, stuck={"reverse_deg": 120, "window": 30,
                                                   "min_progress_fraction": 0.1})
    data["predictor"].update(area_resolution=0.05, occlusion=True)
    data["baselines"]["method2"]["lambda_stagnation"] = None
    s = scenario_from_dict(data)
    assert s.halt_on_prediction is True
    assert s.stuck == StuckParams(reverse_deg=120.0, window=30, min_progress_fraction=0.1)
    assert s.dbf.area_resolution == 0.05 and s.dbf.occlusion is True
    assert s.method2 == Method2Params(lambda_stagnation=None)


def test_python_sequences_and_numpy_values_are_accepted():
    data = changed(start=(20.0, 11.4), goal=np.array([20.0, 38.0]))
    data["sensor"]["rays"] = np.int64(91)
    s = scenario_from_dict(data)
    assert s.lidar.n_rays == 91 and type(s.lidar.n_rays) is int
    np.testing.assert_array_equal(s.goal, [20.0, 38.0])


# ---------------------------------------------------------------------------------------------
# Every rule, rejected with its message
# ---------------------------------------------------------------------------------------------

REJECTED = {
    # unknown keys: at the root, nested, in an obstacle; a close match is suggested
    "unknown root key": (changed(color="red"), ["(root): unknown key 'color'"]),
    "unknown root key, close": (changed(nmae="x"), ["(root): unknown key 'nmae' (did you mean 'name'?)"]),
    "unknown predictor key": (
        with_section("predictor", gama=0.9),
        ["predictor: unknown key 'gama' (did you mean 'gamma'?)"],
    ),
    "unknown key two levels down": (
        changed(baselines={"method1": {"beta": 90.0}}),
        ["baselines.method1: unknown key 'beta' (did you mean 'beta_deg'?)"],
    ),
    "unknown map key": (
        changed(map={"width": 40.0, "height": 40.0, "obstacle": []}),
        ["map: unknown key 'obstacle' (did you mean 'obstacles'?)"],
    ),
    "unknown obstacle key": (
        with_obstacle({"type": "circle", "center": [3, 3], "radius": 1, "colour": "red"}),
        ["map.obstacles[4]: unknown key 'colour'"],
    ),
    # required keys and the version
    "missing map": (changed(map=None), ["(root): missing required key 'map'"]),
    "missing start": (changed(start=None), ["(root): missing required key 'start'"]),
    "missing goal": (changed(goal=None), ["(root): missing required key 'goal'"]),
    "missing version": (changed(version=None), ["(root): missing required key 'version'"]),
    "version 2": (
        changed(version=2),
        ["version: unsupported scenario version 2: this lmcore reads version 1"],
    ),
    "version as a string": (
        changed(version="1"),
        ['version: unsupported scenario version "1": this lmcore reads version 1'],
    ),
    "not an object": ([1, 2], ["(root): must be an object (got [1, 2])"]),
    # the map
    "empty map": (
        changed(map={}),
        [
            "map: missing required key 'height' (a map needs width and height, or ros_map)",
            "map: missing required key 'width' (a map needs width and height, or ros_map)",
        ],
    ),
    "ros_map with a size": (
        changed(map={"ros_map": "m.yaml", "width": 4.0, "resolution": 0.1}),
        [
            "map.resolution: not allowed together with 'ros_map' (the ROS map sets the resolution)",
            "map.width: not allowed together with 'ros_map' (the ROS map sets the size)",
        ],
    ),
    "ros_map empty": (changed(map={"ros_map": ""}), ["map.ros_map: must not be empty"]),
    "width 0": (changed(map={"width": 0, "height": 40.0}), ["map.width: must be > 0 (got 0)"]),
    "height negative": (changed(map={"width": 40.0, "height": -4}), ["map.height: must be > 0 (got -4)"]),
    "resolution 0": (
        changed(map={"width": 40.0, "height": 40.0, "resolution": 0.0}),
        ["map.resolution: must be >= 0.001, the stated limit lmcore.scenarios.limits.MIN_RESOLUTION (got 0.0)"],
    ),
    "width a string": (
        changed(map={"width": "40", "height": 40.0}),
        ['map.width: must be a number (got "40")'],
    ),
    "obstacles not a list": (
        changed(map={"width": 40.0, "height": 40.0, "obstacles": {"type": "circle"}}),
        ['map.obstacles: must be an array (got {"type": "circle"})'],
    ),
    # obstacles: the type, then each field of each type
    "obstacle not an object": (with_obstacle(3), ["map.obstacles[4]: must be an object (got 3)"]),
    "obstacle without type": (
        with_obstacle({"center": [3, 3], "radius": 1}),
        ["map.obstacles[4]: missing required key 'type'"],
    ),
    "obstacle type unknown": (
        with_obstacle({"type": "triangle", "points": [[1, 1], [2, 1], [1, 2]]}),
        ['map.obstacles[4].type: must be one of rectangle, circle, polygon, segment (got "triangle")'],
    ),
    "rectangle without min": (
        with_obstacle({"type": "rectangle", "max": [3, 3]}),
        ["map.obstacles[4]: missing required key 'min'"],
    ),
    "rectangle max of 3 numbers": (
        with_obstacle({"type": "rectangle", "min": [1, 1], "max": [3, 3, 3]}),
        ["map.obstacles[4].max: must be a point [x, y] of 2 numbers (got [3, 3, 3])"],
    ),
    "rectangle min of a string": (
        with_obstacle({"type": "rectangle", "min": [1, "a"], "max": [3, 3]}),
        ['map.obstacles[4].min[1]: must be a number (got "a")'],
    ),
    "rectangle with a circle's key": (
        with_obstacle({"type": "rectangle", "min": [1, 1], "max": [3, 3], "radius": 1}),
        ["map.obstacles[4]: unknown key 'radius'"],
    ),
    "circle without radius": (
        with_obstacle({"type": "circle", "center": [3, 3]}),
        ["map.obstacles[4]: missing required key 'radius'"],
    ),
    "circle centre misspelt": (
        with_obstacle({"type": "circle", "centre": [3, 3], "radius": 1}),
        [
            "map.obstacles[4]: missing required key 'center'",
            "map.obstacles[4]: unknown key 'centre' (did you mean 'center'?)",
        ],
    ),
    "circle center not a point": (
        with_obstacle({"type": "circle", "center": 3, "radius": 1}),
        ["map.obstacles[4].center: must be a point [x, y] of 2 numbers (got 3)"],
    ),
    "circle radius 0": (
        with_obstacle({"type": "circle", "center": [3, 3], "radius": 0}),
        ["map.obstacles[4].radius: must be > 0 (got 0)"],
    ),
    "circle radius -1": (
        with_obstacle({"type": "circle", "center": [3, 3], "radius": -1}),
        ["map.obstacles[4].radius: must be > 0 (got -1)"],
    ),
    "circle radius a string": (
        with_obstacle({"type": "circle", "center": [3, 3], "radius": "abc"}),
        ['map.obstacles[4].radius: must be a number (got "abc")'],
    ),
    "polygon of 2 points": (
        with_obstacle({"type": "polygon", "points": [[1, 1], [2, 2]]}),
        ["map.obstacles[4].points: must be a list of at least 3 points [x, y] (got [[1, 1], [2, 2]])"],
    ),
    "polygon with a bad point": (
        with_obstacle({"type": "polygon", "points": [[1, 1], [2, 2], [3]]}),
        ["map.obstacles[4].points[2]: must be a point [x, y] of 2 numbers (got [3])"],
    ),
    "polygon without points": (
        with_obstacle({"type": "polygon"}),
        ["map.obstacles[4]: missing required key 'points'"],
    ),
    "segment without from and to": (
        with_obstacle({"type": "segment", "thickness": 0.2}),
        ["map.obstacles[4]: missing required key 'from'", "map.obstacles[4]: missing required key 'to'"],
    ),
    "segment without thickness": (
        with_obstacle({"type": "segment", "from": [1, 1], "to": [2, 2]}),
        ["map.obstacles[4]: missing required key 'thickness'"],
    ),
    "segment thickness 0": (
        with_obstacle({"type": "segment", "from": [1, 1], "to": [2, 2], "thickness": 0}),
        ["map.obstacles[4].thickness: must be > 0 (got 0)"],
    ),
    # sections
    "rays 1": (with_section("sensor", rays=1), ["sensor.rays: must be >= 2 (got 1)"]),
    "rays 2.5": (with_section("sensor", rays=2.5), ["sensor.rays: must be an integer (got 2.5)"]),
    "fov_deg 0": (with_section("sensor", fov_deg=0), ["sensor.fov_deg: must be in (0, 360] (got 0)"]),
    "fov_deg 361": (with_section("sensor", fov_deg=361), ["sensor.fov_deg: must be in (0, 360] (got 361)"]),
    "range 0": (with_section("sensor", range=0), ["sensor.range: must be > 0 (got 0)"]),
    "range -5": (with_section("sensor", range=-5.0), ["sensor.range: must be > 0 (got -5.0)"]),
    "step 0": (with_section("apf", step=0), ["apf.step: must be >= 0.0001, the stated limit lmcore.scenarios.limits.MIN_STEP (got 0)"]),
    "step -0.1": (with_section("apf", step=-0.1), ["apf.step: must be >= 0.0001, the stated limit lmcore.scenarios.limits.MIN_STEP (got -0.1)"]),
    "xi 0": (with_section("apf", xi=0), ["apf.xi: must be >= 1e-06, the stated limit lmcore.scenarios.limits.MIN_GAIN (got 0)"]),
    "eta -1": (with_section("apf", eta=-1), ["apf.eta: must be >= 0 (got -1)"]),
    "xi a string": (with_section("apf", xi="abc"), ['apf.xi: must be a number (got "abc")']),
    "xi a boolean": (with_section("apf", xi=True), ["apf.xi: must be a number (got true)"]),
    "gamma 0": (with_section("predictor", gamma=0), ["predictor.gamma: must be in (0, 1] (got 0)"]),
    "gamma 1.5": (with_section("predictor", gamma=1.5), ["predictor.gamma: must be in (0, 1] (got 1.5)"]),
    "recheck_parallel a string": (
        with_section("predictor", recheck_parallel="yes"),
        ['predictor.recheck_parallel: must be true or false (got "yes")'],
    ),
    "area_resolution 0": (
        with_section("predictor", area_resolution=0),
        ["predictor.area_resolution: must be > 0 (got 0)"],
    ),
    "beta_deg 200": (
        changed(baselines={"method1": {"beta_deg": 200}}),
        ["baselines.method1.beta_deg: must be in (0, 180] (got 200)"],
    ),
    "lambda_stagnation a string": (
        changed(baselines={"method2": {"lambda_stagnation": "rho0"}}),
        ['baselines.method2.lambda_stagnation: must be a number or null (got "rho0")'],
    ),
    "window 0": (changed(stuck={"window": 0}), ["stuck.window: must be >= 1 (got 0)"]),
    "min_progress_fraction 2": (
        changed(stuck={"min_progress_fraction": 2}),
        ["stuck.min_progress_fraction: must be in [0, 1] (got 2)"],
    ),
    "halt_on_prediction 1": (
        changed(halt_on_prediction=1),
        ["halt_on_prediction: must be true or false (got 1)"],
    ),
    "max_steps 0": (changed(max_steps=0), ["max_steps: must be >= 1 (got 0)"]),
    "max_steps 10.5": (changed(max_steps=10.5), ["max_steps: must be an integer (got 10.5)"]),
    "name empty": (changed(name=""), ["name: must not be empty"]),
    "name a number": (changed(name=3), ["name: must be a string (got 3)"]),
    "start of 3 numbers": (
        changed(start=[1, 2, 3]),
        ["start: must be a point [x, y] of 2 numbers (got [1, 2, 3])"],
    ),
    "goal a string": (changed(goal="top"), ['goal: must be a point [x, y] of 2 numbers (got "top")']),
    # non-finite numbers (Python's json reads NaN and Infinity)
    "gamma NaN": (
        with_section("predictor", gamma=float("nan")),
        ["predictor.gamma: must be a finite number (got NaN)"],
    ),
    "start NaN": (changed(start=[float("nan"), 1.0]), ["start[0]: must be a finite number (got NaN)"]),
    "radius Infinity": (
        with_obstacle({"type": "circle", "center": [3, 3], "radius": math.inf}),
        ["map.obstacles[4].radius: must be a finite number (got Infinity)"],
    ),
    "step -Infinity": (
        with_section("apf", step=-math.inf),
        ["apf.step: must be a finite number (got -Infinity)"],
    ),
    "name NaN": (changed(name=math.nan), ["name: must be a string (got NaN)"]),
    # semantic: geometry
    "start outside the map": (
        changed(start=[50.0, 1.0]),
        ["start: outside the map, which covers x in [0, 40) and y in [0, 40) (got [50, 1])"],
    ),
    "goal on the far edge": (
        changed(goal=[20.0, 40.0]),
        ["goal: outside the map, which covers x in [0, 40) and y in [0, 40) (got [20, 40])"],
    ),
    "start inside the circle": (
        changed(start=[10.5, 10.0]),
        ["start: inside an obstacle (map.obstacles[1], a circle) (got [10.5, 10])"],
    ),
    "goal inside the wall": (
        changed(goal=[20.0, 25.2]),
        ["goal: inside an obstacle (map.obstacles[0], a rectangle) (got [20, 25.2])"],
    ),
    "start inside the polygon": (
        changed(start=[1.5, 1.2]),
        ["start: inside an obstacle (map.obstacles[2], a polygon) (got [1.5, 1.2])"],
    ),
    "goal on the segment": (
        changed(goal=[5.0, 30.05]),
        ["goal: inside an obstacle (map.obstacles[3], a segment) (got [5, 30.05])"],
    ),
    # the cell (centre 5.025, 5.025) is in the disc, the point (5.001, 5.001) just outside it
    "start in a cell the circle occupies": (
        with_obstacle({"type": "circle", "center": [5.05, 5.05], "radius": 0.036}) | {"start": [5.001, 5.001]},
        ["start: inside a cell occupied by map.obstacles[4] (a circle) (got [5.001, 5.001])"],
    ),
    "start == goal": (
        changed(goal=[20.0, 11.4]),
        ["goal: must be more than one step (apf.step = 0.1 m) away from start (distance 0 m)"],
    ),
    "goal within one step": (
        changed(goal=[20.0, 11.45]),
        ["goal: must be more than one step (apf.step = 0.1 m) away from start (distance 0.05 m)"],
    ),
    "rectangle min > max": (
        with_obstacle({"type": "rectangle", "min": [3, 3], "max": [2, 4]}),
        ["map.obstacles[4].max: must be greater than min on both axes (min [3, 3], max [2, 4])"],
    ),
    "rectangle min == max on y": (
        with_obstacle({"type": "rectangle", "min": [1, 3], "max": [2, 3]}),
        ["map.obstacles[4].max: must be greater than min on both axes (min [1, 3], max [2, 3])"],
    ),
    "polygon on one line": (
        with_obstacle({"type": "polygon", "points": [[1, 1], [2, 2], [3, 3]]}),
        ["map.obstacles[4].points: must not all lie on one line (the polygon has no area)"],
    ),
    "obstacle outside the map": (
        with_obstacle({"type": "circle", "center": [45, 20], "radius": 1}),
        ["map.obstacles[4]: lies entirely outside the map, which covers x in [0, 40) and y in [0, 40)"],
    ),
    "width not a whole number of cells": (
        changed(map={"width": 40.03, "height": 40.0}),
        ["map.width: must be a whole number of 0.05 m cells (got 40.03 = 800.6 cells)"],
    ),
    "map smaller than a cell": (
        changed(map={"width": 40.0, "height": 0.02}, start=[1.0, 0.01], goal=[30.0, 0.01]),
        ["map.height: must be at least one cell (0.05 m) (got 0.02)"],
    ),
    "map of a billion cells": (
        changed(map={"width": 10000.0, "height": 5000.0}),
        [
            "map: a 10000 x 5000 m map at 0.05 m has 20,000,000,000 cells (more than "
            "50,000,000): use a coarser resolution (or check the units are metres)"
        ],
    ),
}


@pytest.mark.parametrize("case", list(REJECTED))
def test_rule_is_rejected_with_its_exact_message(case):
    data, expected = REJECTED[case]
    assert problems(data) == [f"wall.json: {line}" for line in expected]


ACCEPTED = {
    "gamma 1": with_section("predictor", gamma=1),
    "fov_deg 360": with_section("sensor", fov_deg=360),
    "rays 2": with_section("sensor", rays=2),
    "eta 0": with_section("apf", eta=0),
    "parallel_tol_deg 0": with_section("predictor", parallel_tol_deg=0),
    "lambda_stagnation null": changed(baselines={"method2": {"lambda_stagnation": None}}),
    "self-intersecting polygon": with_obstacle({"type": "polygon", "points": [[1, 5], [3, 7], [3, 5], [1, 7]]}),
    "obstacle partly outside": with_obstacle({"type": "circle", "center": [40.0, 5.0], "radius": 2.0}),
    "start on the lower-left corner": changed(start=[0.0, 0.0]),
}


@pytest.mark.parametrize("case", list(ACCEPTED))
def test_boundary_values_are_accepted(case):
    assert isinstance(scenario_from_dict(ACCEPTED[case]), Scenario)


def test_every_problem_is_reported_together_sorted_by_path():
    data = example()
    del data["goal"]
    data["gama"] = 1
    data["sensor"].update(rays=1, fov_deg=400)
    data["map"]["obstacles"][2]["points"] = [[0, 0]]
    data["map"]["obstacles"][1]["radius"] = -1
    data["predictor"]["gamma"] = math.nan
    assert problems(data, source="multi.json") == [
        "multi.json: (root): missing required key 'goal'",
        "multi.json: (root): unknown key 'gama'",
        "multi.json: map.obstacles[1].radius: must be > 0 (got -1)",
        "multi.json: map.obstacles[2].points: must be a list of at least 3 points [x, y] (got [[0, 0]])",
        "multi.json: predictor.gamma: must be a finite number (got NaN)",
        "multi.json: sensor.fov_deg: must be in (0, 360] (got 400)",
        "multi.json: sensor.rays: must be >= 2 (got 1)",
    ]


def test_semantic_problems_are_reported_together():
    data = changed(start=[50.0, 1.0], goal=[10.0, 10.0])
    data["map"]["obstacles"].append({"type": "rectangle", "min": [3, 3], "max": [2, 4]})
    assert problems(data) == [
        "wall.json: goal: inside an obstacle (map.obstacles[1], a circle) (got [10, 10])",
        "wall.json: map.obstacles[4].max: must be greater than min on both axes (min [3, 3], max [2, 4])",
        "wall.json: start: outside the map, which covers x in [0, 40) and y in [0, 40) (got [50, 1])",
    ]


def test_problem_paths_quote_keys_that_are_not_identifiers():
    assert problems(changed(**{"my key": 1})) == ["wall.json: (root): unknown key 'my key'"]
    data = example()
    data["sensor"] = {"rays": 0, "fov_deg": 90}
    assert problems(data) == ["wall.json: sensor.rays: must be >= 2 (got 0)"]


def test_scenario_error_is_a_value_error_whose_text_is_the_problems():
    error = ScenarioError(["a.json: x: bad", "a.json: y: worse"])
    assert isinstance(error, ValueError)
    assert error.problems == ["a.json: x: bad", "a.json: y: worse"]
    assert str(error) == "a.json: x: bad\na.json: y: worse"
    assert ScenarioError("one").problems == ["one"]


# ---------------------------------------------------------------------------------------------
# Files: missing, invalid JSON, NaN literals, duplicate keys
# ---------------------------------------------------------------------------------------------


def test_missing_file_is_one_problem_named_as_given(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_scenario("nope.json")
    assert info.value.problems == ["nope.json: (root): file not found"]


def test_a_folder_is_not_a_scenario(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path)
    assert info.value.problems == [f"{tmp_path}: (root): is a folder, not a scenario file"]


def test_invalid_json_names_line_and_column(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("broken.json").write_text('{\n  "version": 1,\n  "map": {,}\n}\n', encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario("broken.json")
    assert info.value.problems == [
        "broken.json: (root): invalid JSON at line 3, column 11: "
        "Expecting property name enclosed in double quotes"
    ]


def test_not_utf8_is_one_problem(tmp_path):
    path = tmp_path / "latin1.json"
    path.write_bytes('{"name": "caf\u00e9"}'.encode("latin-1"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.problems == [f"{path}: (root): not UTF-8 text (bad byte at offset 13)"]


def test_nan_and_infinity_literals_in_a_file_are_rejected_with_their_paths(tmp_path):
    text = CONTRACT_EXAMPLE.replace('"gamma": 0.85', '"gamma": NaN').replace(
        '"radius": 1.0', '"radius": Infinity'
    )
    path = tmp_path / "wall.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.problems == [
        f"{path}: map.obstacles[1].radius: must be a finite number (got Infinity)",
        f"{path}: predictor.gamma: must be a finite number (got NaN)",
    ]


def test_an_overflowing_number_is_not_finite(tmp_path):
    path = tmp_path / "big.json"
    path.write_text(CONTRACT_EXAMPLE.replace('"range": 5.0', '"range": 1e400'), encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.problems == [f"{path}: sensor.range: must be a finite number (got Infinity)"]


def test_a_key_given_twice_is_an_error(tmp_path):
    path = tmp_path / "twice.json"
    path.write_text(CONTRACT_EXAMPLE.replace('"gamma": 0.85', '"gamma": 0.85, "gamma": 0.9'))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.problems == [f"{path}: predictor: key 'gamma' is given more than once"]


# ---------------------------------------------------------------------------------------------
# ROS maps
# ---------------------------------------------------------------------------------------------


def make_ros_map(folder: Path, name: str = "tiny") -> Path:
    """A 20 x 10 pixel ROS map at 0.1 m, origin (-1, -0.5): free, with a black 4 x 4 block
    in the image's top-left corner, i.e. world x in [-1, -0.6), y in [0.1, 0.5)."""
    folder.mkdir(parents=True, exist_ok=True)
    pixels = np.full((10, 20), 254, dtype=np.uint8)
    pixels[:4, :4] = 0
    Image.fromarray(pixels).save(folder / f"{name}.pgm")
    meta = {
        "image": f"{name}.pgm",
        "resolution": 0.1,
        "origin": [-1.0, -0.5, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    yaml_path = folder / f"{name}.yaml"
    yaml_path.write_text(yaml.safe_dump(meta), encoding="utf-8")
    return yaml_path


def ros_scenario_dict(ros_map: str) -> dict:
    return {
        "version": 1,
        "name": "tiny",
        "map": {"ros_map": ros_map, "obstacles": [{"type": "circle", "center": [0.5, 0.0], "radius": 0.15}]},
        "start": [-0.5, -0.3],
        "goal": [0.9, 0.4],
    }


def write_json(path: Path, data: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def test_ros_map_scenario_loads_relative_to_its_file(tmp_path, monkeypatch):
    yaml_path = make_ros_map(tmp_path / "maps")
    path = write_json(tmp_path / "scenarios" / "tiny.json", ros_scenario_dict("../maps/tiny.yaml"))
    monkeypatch.chdir(tmp_path / "maps")  # the current directory must not matter
    s = load_scenario(path)
    assert s.ros_map == "../maps/tiny.yaml" and s.ros_map_path == yaml_path.resolve()
    assert s.base_grid.shape == (10, 20) and s.base_grid.origin == (-1.0, -0.5)
    assert s.base_grid.occupied.sum() == 16 and s.base_grid.is_occupied((-0.8, 0.3))
    assert not s.base_grid.is_occupied((0.5, 0.0)) and s.grid.is_occupied((0.5, 0.0))
    assert s.grid.is_occupied((-0.8, 0.3))  # the ROS map's cells stay occupied


def test_ros_map_start_in_an_occupied_cell_and_outside(tmp_path):
    make_ros_map(tmp_path / "maps")
    data = ros_scenario_dict("maps/tiny.yaml") | {"start": [-0.8, 0.3], "goal": [1.5, 0.0]}
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source="tiny.json", base_dir=tmp_path)
    assert info.value.problems == [
        "tiny.json: goal: outside the map, which covers x in [-1, 1) and y in [-0.5, 0.5) (got [1.5, 0])",
        "tiny.json: start: inside an occupied cell of the ROS map (got [-0.8, 0.3])",
    ]


def test_missing_ros_map_is_reported(tmp_path):
    path = write_json(tmp_path / "s.json", ros_scenario_dict("maps/nothere.yaml"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    expected = tmp_path.resolve() / "maps" / "nothere.yaml"
    assert info.value.problems == [
        f"{path}: map.ros_map: ROS map not found: 'maps/nothere.yaml' (looked for {expected})"
    ]


def test_invalid_ros_map_wraps_the_map_error(tmp_path):
    yaml_path = make_ros_map(tmp_path)
    meta = yaml.safe_load(yaml_path.read_text())
    del meta["resolution"]
    yaml_path.write_text(yaml.safe_dump(meta))
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(ros_scenario_dict("tiny.yaml"), source="s.json", base_dir=tmp_path)
    assert info.value.problems == [
        f"s.json: map.ros_map: invalid ROS map: {tmp_path.resolve() / 'tiny.yaml'}: resolution: "
        "missing required key"
    ]


def test_ros_map_save_and_load_round_trip(tmp_path):
    make_ros_map(tmp_path / "maps")
    original = load_scenario(write_json(tmp_path / "scenarios" / "tiny.json", ros_scenario_dict("../maps/tiny.yaml")))

    # Same folder: ros_map kept exactly as written.
    same = save_scenario(original, tmp_path / "scenarios" / "copy.json")
    again = load_scenario(same)
    assert again == original and again.ros_map == "../maps/tiny.yaml"
    assert scenario_to_dict(again) == scenario_to_dict(original)

    # Another folder: the relative path is rewritten so that it still finds the map.
    for target, expected in [
        (tmp_path / "a" / "b" / "moved.json", "../../maps/tiny.yaml"),
        (tmp_path / "moved.json", "maps/tiny.yaml"),
    ]:
        target.parent.mkdir(parents=True, exist_ok=True)
        moved = load_scenario(save_scenario(original, target))
        assert moved.ros_map == expected
        assert moved.ros_map_path == original.ros_map_path
        assert moved.base_grid == original.base_grid and moved.grid == original.grid
        # the same map file: the same scene, whatever relative path now names it
        assert moved == original

    # An absolute ros_map stays absolute.
    absolute = str((tmp_path / "maps" / "tiny.yaml").resolve())
    s = scenario_from_dict(ros_scenario_dict(absolute))
    assert load_scenario(save_scenario(s, tmp_path / "a" / "abs.json")).ros_map == absolute


def test_with_changes_to_ros_map_loads_the_new_map(tmp_path):
    make_ros_map(tmp_path / "maps")
    other = make_ros_map(tmp_path / "maps", name="other")
    meta = yaml.safe_load(other.read_text())
    other.write_text(yaml.safe_dump(meta | {"negate": 1}))  # now the block is free, the rest not
    s = load_scenario(write_json(tmp_path / "s.json", ros_scenario_dict("maps/tiny.yaml")))
    with pytest.raises(ScenarioError) as info:
        s.with_changes(ros_map="maps/other.yaml")
    assert info.value.problems == [
        f"{tmp_path / 's.json'}: goal: inside an occupied cell of the ROS map (got [0.9, 0.4])",
        f"{tmp_path / 's.json'}: start: inside an occupied cell of the ROS map (got [-0.5, -0.3])",
    ]
    moved = s.with_changes(ros_map="maps/other.yaml", start=[-0.8, 0.3], goal=[-0.7, 0.2],
                           obstacles=[])
    assert moved.ros_map_path == other.resolve() and moved.base_grid.occupied.sum() == 200 - 16


def test_ros_map_from_a_dict_resolves_against_base_dir(tmp_path):
    make_ros_map(tmp_path / "maps")
    s = scenario_from_dict(ros_scenario_dict("maps/tiny.yaml"), base_dir=tmp_path)
    assert s.path is None and s.ros_map_path == (tmp_path / "maps" / "tiny.yaml").resolve()
    # saved anywhere, the map is still found
    saved = save_scenario(s, tmp_path / "maps" / "here.json")
    assert json.loads(saved.read_text())["map"]["ros_map"] == "tiny.yaml"
    assert load_scenario(saved) == s


# ---------------------------------------------------------------------------------------------
# Round trips
# ---------------------------------------------------------------------------------------------


def _numbers(value, path=()):
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _numbers(v, path + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _numbers(v, path + (i,))
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield path, value


INTEGER_KEYS = {"version", "rays", "window", "max_steps", "horizon_steps"}


def test_dict_round_trip_is_full_explicit_and_exact():
    s = scenario_from_dict(example(), source="wall.json")
    d = scenario_to_dict(s)
    assert list(d) == [
        "version", "name", "description", "map", "start", "goal", "apf", "sensor",
        "predictor", "baselines", "ours", "stuck", "vehicle", "halt_on_prediction", "max_steps",
    ]
    assert d["map"] == {
        "width": 40.0,
        "height": 40.0,
        "resolution": 0.05,
        "obstacles": [
            {"type": "rectangle", "min": [5.0, 25.0], "max": [35.0, 25.5]},
            {"type": "circle", "center": [10.0, 10.0], "radius": 1.0},
            {"type": "polygon", "points": [[1.0, 1.0], [2.0, 1.0], [1.5, 2.0]]},
            {"type": "segment", "from": [0.0, 30.0], "to": [10.0, 30.0], "thickness": 0.2},
        ],
    }
    assert d["predictor"] == {"gamma": 0.85, "parallel_tol_deg": 2.0, "recheck_parallel": True,
                              "area_resolution": None, "occlusion": False,
                              "drop_when_passed": True}
    assert d["vehicle"] == {"model": "holonomic", "max_turn_deg": 30.0, "goal_tolerance": None}
    assert d["stuck"] == {"reverse_deg": 150.0, "window": 20, "min_progress_fraction": 0.2}
    assert d["halt_on_prediction"] is False and d["max_steps"] == 1000
    for path, number in _numbers(d):
        assert type(number) is (int if path[-1] in INTEGER_KEYS else float), path
    # the original file's keys, values unchanged
    for key in ("name", "description", "start", "goal", "apf", "sensor"):
        assert d[key] == example()[key]
    assert d["baselines"] == {"method1": {**example()["baselines"]["method1"], "edge_runs": True},
                              "method2": example()["baselines"]["method2"]}

    again = scenario_from_dict(d, source="wall.json")
    assert again == s and scenario_to_dict(again) == d
    assert json.loads(json.dumps(d)) == d  # JSON-ready


def test_save_and_load_round_trip(tmp_path):
    s = scenario_from_dict(example(), source="wall.json")
    path = save_scenario(s, tmp_path / "saved.json")
    text = path.read_text(encoding="utf-8")
    assert text.endswith("}\n") and text.startswith('{\n  "version": 1,\n  "name": "wall",\n')
    assert '  "start": [20.0, 11.4],\n' in text  # points on one line
    assert json.loads(text) == scenario_to_dict(s)
    loaded = load_scenario(path)
    assert loaded == s and loaded.path == path
    assert scenario_to_dict(loaded) == scenario_to_dict(s)
    # and once more: saving the loaded scenario writes the same text
    assert save_scenario(loaded, tmp_path / "again.json").read_text(encoding="utf-8") == text


def test_scenario_equality_compares_grids_and_arrays():
    s = scenario_from_dict(example())
    assert s == scenario_from_dict(example()) and s != "wall"
    assert s != s.with_changes(start=[20.0, 11.5])
    assert s != s.with_changes(dbf=replace(s.dbf, gamma=0.9))


# ---------------------------------------------------------------------------------------------
# with_changes
# ---------------------------------------------------------------------------------------------


def test_with_changes_replaces_and_revalidates():
    s = scenario_from_dict(example(), source="wall.json")
    moved = s.with_changes(start=[21.0, 11.0], lidar=Lidar(fov_deg=90.0, n_rays=91))
    assert isinstance(moved.start, np.ndarray) and moved.start.tolist() == [21.0, 11.0]
    assert moved.lidar.n_rays == 91 and moved.grid is s.grid  # grid untouched: not rasterised again
    with pytest.raises(ScenarioError) as info:
        s.with_changes(start=[10.0, 10.0])
    assert info.value.problems == [
        "<wall>: start: inside an obstacle (map.obstacles[1], a circle) (got [10, 10])"
    ]
    with pytest.raises(ScenarioError) as info:
        s.with_changes(apf=ApfParams(step=-1.0))
    assert info.value.problems == ["<wall>: apf.step: must be >= 0.0001, the stated limit lmcore.scenarios.limits.MIN_STEP (got -1.0)"]
    with pytest.raises(TypeError):
        s.with_changes(grid=s.grid)
    with pytest.raises(TypeError):
        s.with_changes(colour="red")


def test_with_changes_rasterises_new_obstacles():
    s = scenario_from_dict(example())
    assert not s.grid.is_occupied((30.0, 5.0))
    more = s.with_changes(obstacles=[*s.obstacles, Circle((30.0, 5.0), 1.0)])
    assert more.grid.is_occupied((30.0, 5.0)) and len(more.obstacles) == 5
    assert not s.grid.is_occupied((30.0, 5.0))  # the original is unchanged
    fewer = s.with_changes(obstacles=[])
    assert not fewer.grid.occupied.any()
    assert scenario_from_dict(scenario_to_dict(more)) == more


def test_a_base_grid_without_ros_map_must_be_blank():
    s = scenario_from_dict(example())
    occupied = np.zeros((10, 10), dtype=bool)
    occupied[0, 0] = True
    with pytest.raises(ValueError, match="needs a ROS map"):
        s.with_changes(base_grid=OccupancyGrid(occupied, 0.5))


# ---------------------------------------------------------------------------------------------
# Bundled data
# ---------------------------------------------------------------------------------------------


def test_data_dir_is_found_from_the_package_not_the_current_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert data_dir() == Path(lmcore.__file__).resolve().parent.parent / "data"
    assert data_dir().is_dir()
    found = bundled_scenarios()
    assert all(path.is_file() and path.parent == data_dir() / "scenarios" for path in found.values())
    assert list(found) == sorted(found)


def test_every_bundled_scenario_loads_and_round_trips(tmp_path):
    for name, path in bundled_scenarios().items():
        s = load_scenario(path)
        assert s.path == path, name
        assert scenario_from_dict(scenario_to_dict(s), base_dir=path.parent) == s, name
        # saved elsewhere, a ROS map is still found
        assert load_scenario(save_scenario(s, tmp_path / f"{name}.json")).base_grid == s.base_grid


# ---------------------------------------------------------------------------------------------
# Property: random valid scenarios round-trip
# ---------------------------------------------------------------------------------------------


def _floats(lo, hi, exclude_lo=False):
    return st.floats(lo, hi, exclude_min=exclude_lo, allow_nan=False, allow_infinity=False)


@st.composite
def valid_scenario_dicts(draw) -> dict:
    """Valid by construction: the start in the bottom 15 % of the map, the goal in the top
    15 %, obstacles in the middle band [0.3 h, 0.7 h] (at least 3 cells from either)."""
    res = draw(st.sampled_from([0.05, 0.1, 0.2, 0.25, 0.5]) | _floats(0.05, 0.5))
    cols, rows = draw(st.integers(20, 100)), draw(st.integers(20, 100))
    w, h = cols * res, rows * res  # floating-point noise (0.1 * 3) is part of the test
    band_lo, band_hi = 0.3 * h, 0.7 * h

    def x():
        return draw(_floats(0.0, 0.99 * w))

    def y_band(lo=0.0, hi=1.0):
        return draw(_floats(band_lo + lo * (band_hi - band_lo), band_lo + hi * (band_hi - band_lo)))

    obstacles = []
    for kind in draw(st.lists(st.sampled_from(["rectangle", "circle", "polygon", "segment"]), max_size=4)):
        if kind == "rectangle":
            x0, y0 = x(), y_band(0.0, 0.5)
            obstacles.append({"type": "rectangle", "min": [x0, y0],
                              "max": [x0 + draw(_floats(0.01, w)), y0 + draw(_floats(0.01, 0.2 * h))]})
        elif kind == "circle":
            obstacles.append({"type": "circle", "center": [x(), y_band(0.25, 0.75)],
                              "radius": draw(_floats(0.001, 0.1 * h))})
        elif kind == "polygon":
            x0, y0 = x(), y_band(0.0, 0.5)
            a, b = draw(_floats(0.05, 0.2 * h)), draw(_floats(0.05, 0.2 * h))
            points = [[x0, y0], [x0 + a, y0], [x0, y0 + b]]
            points += [[x(), y_band()] for _ in range(draw(st.integers(0, 2)))]
            obstacles.append({"type": "polygon", "points": points})
        else:
            obstacles.append({"type": "segment", "from": [x(), y_band(0.25, 0.75)],
                              "to": [x(), y_band(0.25, 0.75)], "thickness": draw(_floats(0.001, 0.1 * h))})

    data: dict = {
        "version": 1,
        "map": {"width": w, "height": h, "resolution": res, "obstacles": obstacles},
        "start": [x(), draw(_floats(0.0, 0.15 * h))],
        "goal": [x(), draw(_floats(0.85 * h, 0.99 * h))],
    }
    if draw(st.booleans()):
        data["name"] = draw(st.text(min_size=1, max_size=20).filter(str.isprintable))
    if draw(st.booleans()):
        data["description"] = draw(st.text(max_size=40))
    optional = {
        # within the stated limits (lmcore.scenarios.limits): gains >= 1e-6, range / step <= 1000,
        # (3 range / area_resolution)^2 <= 1e6 cells
        "apf": {"xi": _floats(1e-6, 100.0), "eta": st.just(0.0) | _floats(1e-6, 100.0),
                "step": _floats(0.02, 0.5)},
        # a field of view of at least 8 deg: narrower ones need more than MAX_AREA_CELLS
        # cells at half the default area cell (the finest drawn below; at 8 deg 3.8 M), and
        # under ~4 deg even at the default (test_narrow_sectors_and_coarse_cells_are_rejected)
        # a range of at least 1 cm: shorter ones with narrow sectors need area cells under
        # MIN_AREA_RESOLUTION (1 um)
        # and of at least 30 deg: at 8 deg a 5 m sensor's default 1 % cell (0.0102 m) makes a
        # 2.2 M-cell raster, which the stated limit on max_steps x area cells allows for only
        # 461 steps (test_limits)
        "sensor": {"fov_deg": _floats(30.0, 360.0), "rays": st.integers(2, 720),
                   "range": _floats(0.01, 20.0)},
        "predictor": {"gamma": _floats(0.0, 1.0, True), "parallel_tol_deg": _floats(0.0, 180.0),
                      "recheck_parallel": st.booleans(), "area_resolution": _floats(0.5, 1.0),
                      "occlusion": st.booleans(), "drop_when_passed": st.booleans()},
        "stuck": {"reverse_deg": _floats(0.0, 180.0, True), "window": st.integers(1, 100),
                  "min_progress_fraction": _floats(0.0, 1.0)},
        "vehicle": {"model": st.sampled_from(["holonomic", "unicycle"]),
                    "max_turn_deg": _floats(0.0, 180.0, True)},
    }
    for section, keys in optional.items():
        if draw(st.booleans()):
            data[section] = {k: draw(v) for k, v in keys.items() if draw(st.booleans())}
    if "area_resolution" in data.get("predictor", {}):
        # drawn as a fraction of the coarsest cell that measures the sector within 1 %
        sensor = data.get("sensor", {})
        fine = sector_resolution(sensor.get("range", 5.0), math.radians(sensor.get("fov_deg", 180.0)))
        data["predictor"]["area_resolution"] *= fine
    if draw(st.booleans()):
        data["baselines"] = {
            "method1": {"beta_deg": draw(_floats(0.0, 180.0, True)), "w_pass": draw(_floats(0.0, 5.0, True)),
                        "edge_runs": draw(st.booleans())},
            "method2": {"lambda_stagnation": draw(st.none() | _floats(0.0, 20.0, True))},
        }
    if draw(st.booleans()):
        data["halt_on_prediction"] = draw(st.booleans())
    if draw(st.booleans()):
        # at most what the limits on recorded ray readings and area copies allow
        rays = data.get("sensor", {}).get("rays", 181)
        sensor = data.get("sensor", {})
        rho0 = sensor.get("range", Lidar.range)
        area = data.get("predictor", {}).get("area_resolution")
        if area is None:  # the default cell: 1 % of this sensor's sector
            area = sector_resolution(rho0, math.radians(sensor.get("fov_deg", Lidar.fov_deg)))
        cells = area_cells(rho0, area)
        most = min(MAX_STEPS, MAX_RAY_READINGS // rays, MAX_AREA_SNAPSHOT_CELLS // cells)
        data["max_steps"] = min(draw(st.integers(1, 100_000)), most)
    return data


@settings(max_examples=150, deadline=None)
@given(valid_scenario_dicts())
def test_random_valid_scenarios_round_trip(data):
    s = scenario_from_dict(data, source="random.json")
    d = scenario_to_dict(s)
    again = scenario_from_dict(d, source="random.json")
    assert again == s
    assert scenario_to_dict(again) == d
    # through JSON text, as save_scenario writes it
    assert scenario_from_dict(json.loads(json.dumps(d)), source="random.json") == s
    # what the input said is what comes out (sizes only up to float noise)
    for section in ("apf", "sensor", "predictor", "stuck", "baselines", "vehicle"):
        for key, value in data.get(section, {}).items():
            assert d[section][key] == value
    assert d["start"] == data["start"] and d["goal"] == data["goal"]
    assert d["map"]["obstacles"] == data["map"]["obstacles"]
    assert math.isclose(d["map"]["width"], data["map"]["width"], rel_tol=1e-9)
    assert d["max_steps"] == data.get("max_steps", 1000)


def test_ros_map_scenario_saved_elsewhere_loads_back_equal(tmp_path):
    # saving to another folder rewrites the relative ros_map path; it is still the same scene
    office = load_scenario(bundled_scenarios()["office"])
    target = tmp_path / "deeper" / "office_copy.json"
    target.parent.mkdir()
    save_scenario(office, target)
    again = load_scenario(target)
    assert again.ros_map != office.ros_map and again == office
    # a different map file is a different scene, even with the same cells
    other = tmp_path / "maps"
    other.mkdir()
    from lmcore.scenarios.rosmap import load_ros_map, save_ros_map

    save_ros_map(load_ros_map(office.ros_map_path), other / "copy.yaml")
    moved = office.with_changes(ros_map=str(other / "copy.yaml"))
    assert moved != office
