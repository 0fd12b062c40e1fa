"""Scenario problems: the semantic checks a scenario must pass once its structure is sound.

:func:`lmcore.scenarios.scenario.scenario_from_dict` runs the JSON Schema first, then these:
the stated limits on the work a scenario asks for (:func:`limit_problems`), obstacles whose
geometry makes no sense (:func:`obstacle_problems`), a start or goal off the map or in an
obstacle (:func:`map_problems`), a goal tolerance or a sensor the DBF's area raster cannot
measure (:func:`fidelity_problems`) and a ROS map beyond the limits (:func:`ros_map_limits`).
Each returns ``(json_path, message)`` pairs; the loader formats them as
``"{source}: {json.path}: {message}"``.
"""

from __future__ import annotations

import json
import math
from typing import Any, Mapping

import numpy as np

from lmcore.config import ApfParams, Lidar
from lmcore.method.world import OccupancyGrid, rasterize
from lmcore.predictors.dbf import DbfParams, sector_resolution
from lmcore.scenarios import limits
from lmcore.scenarios.sections import params_from_json, section

__all__ = ["DEFAULT_MAX_STEPS", "GOT_MAX_CHARS", "fidelity_problems", "limit_problems", "ros_map_limits",
           "obstacle_problems", "map_problems", "too_deep", "too_many_obstacles", "num_text",
           "got_text", "point_text"]

DEFAULT_MAX_STEPS = 1000

JsonPath = tuple  # a JSON path: keys (str) and indices (int), e.g. ("map", "obstacles", 2)


#: The longest quoted value in a message, in characters.
GOT_MAX_CHARS = 60


def fidelity_problems(data: Mapping, distance: float) -> list[tuple[JsonPath, str]]:
    """Semantic checks of the goal tolerance and of the area raster against the sensor.

    The goal must lie farther from the start than the goal tolerance (else the episode ends
    before it starts), and the DBF's area raster must measure one sensing sector within 1 %
    (:meth:`lmcore.predictors.dbf.DbfParams.area_problem`: a sector too narrow for it could hold no
    cell, and ``L_t`` would divide by zero).
    """
    problems: list[tuple[JsonPath, str]] = []
    vehicle = params_from_json(data, section("vehicle"))
    if vehicle.goal_tolerance is not None and distance <= vehicle.goal_tolerance:
        problems.append((("vehicle", "goal_tolerance"),
                         f"must be less than the distance from start to goal "
                         f"({num_text(distance)} m; got {num_text(vehicle.goal_tolerance)})"))
    dbf = params_from_json(data, section("dbf"))
    problem = dbf.area_problem(params_from_json(data, section("lidar")))
    if problem is not None:
        where = "area_resolution" if dbf.area_resolution is not None else None
        problems.append((("predictor", where) if where else ("sensor", "fov_deg"), problem))
    return problems


def too_deep(value: Any, max_depth: int) -> tuple[JsonPath, str] | None:
    """The first place where arrays and objects nest deeper than ``max_depth``, if any.

    Iterative, so a file nested 100,000 deep costs no recursion (the checks after it recurse).
    """
    stack: list[tuple[Any, JsonPath]] = [(value, ())]
    while stack:
        item, where = stack.pop()
        if len(where) > max_depth:
            return where[:max_depth], f"nested more than {max_depth} arrays or objects deep"
        if isinstance(item, (list, tuple)):
            stack.extend((v, where + (i,)) for i, v in enumerate(item))
        elif isinstance(item, dict) or (not isinstance(item, _SCALARS)
                                        and isinstance(item, Mapping)):  # Mapping is slow
            stack.extend((v, where + (str(k),)) for k, v in item.items())
    return None


_SCALARS = (str, int, float, type(None))


def limit_problems(data: Mapping) -> list[tuple[JsonPath, str]]:
    """The stated limits (:mod:`lmcore.scenarios.limits`) that combine several values, each with its
    own message; the single-value limits are the schema's bounds."""
    found: list[tuple[JsonPath, str]] = []
    name = data.get("name")
    if name is not None and not name.isprintable():
        found.append((("name",), f"must be printable text on one line (got {got_text(name)})"))
    eta = float(data.get("apf", {}).get("eta", ApfParams.eta))
    if 0.0 < eta < limits.MIN_GAIN:
        found.append(
            (("apf", "eta"), f"must be 0 (no repulsion) or at least {got_text(limits.MIN_GAIN)} "
                             f"(got {got_text(eta)}): smaller forces underflow")
        )
    rho0 = float(data.get("sensor", {}).get("range", Lidar.range))
    step = float(data.get("apf", {}).get("step", ApfParams.step))
    rays = int(data.get("sensor", {}).get("rays", Lidar.n_rays))
    max_steps = int(data.get("max_steps", DEFAULT_MAX_STEPS))
    fov_deg = float(data.get("sensor", {}).get("fov_deg", Lidar.fov_deg))
    area_res = data.get("predictor", {}).get("area_resolution", DbfParams.area_resolution)
    default_cell = area_res is None  # DbfParams.resolution_for: the 1 % cell of this sensor
    area_res = sector_resolution(rho0, math.radians(fov_deg)) if default_cell else float(area_res)
    if rho0 / step > limits.MAX_RANGE_STEPS:
        found.append(
            (("apf", "step"), f"must be at least sensor.range / {limits.MAX_RANGE_STEPS} = "
                              f"{num_text(rho0 / limits.MAX_RANGE_STEPS)} m (got {num_text(step)}): the "
                              "predictor builds one sensing sector per step within the range")
        )
    # a sector the raster cannot measure at all (its 1 % cell finer than the raster allows) is
    # DbfParams.area_problem's, reported in fidelity_problems: one line, no raster to count
    unmeasurable = default_cell and DbfParams().area_problem(
        params_from_json(data, section("lidar"))) is not None
    cells = 0 if unmeasurable else limits.area_cells(rho0, area_res)
    if cells > limits.MAX_AREA_CELLS and default_cell:
        # the sensor's own 1 % cell is too fine: the sensor is the culprit
        found.append(
            (("sensor", "fov_deg"),
             f"a sensor of range {num_text(rho0)} m and field of view {num_text(fov_deg)} deg needs "
             f"area cells of {area_res:.3g} m (1 % of its sector): the area raster would "
             f"have {cells:,} cells, more than {limits.MAX_AREA_CELLS:,}; widen the field "
             "of view or shorten the range")
        )
    elif cells > limits.MAX_AREA_CELLS:
        finest = 3.0 * rho0 / math.isqrt(limits.MAX_AREA_CELLS)
        found.append(
            (("predictor", "area_resolution"),
             f"must be at least {num_text(finest)} m for a {num_text(rho0)} m sensor range (got "
             f"{num_text(area_res)}): the area raster would have {cells:,} cells, more than "
             f"{limits.MAX_AREA_CELLS:,}")
        )
    elif max_steps * cells > limits.MAX_AREA_SNAPSHOT_CELLS:
        found.append(
            (("max_steps",),
             f"must be at most {limits.MAX_AREA_SNAPSHOT_CELLS // cells:,} with an area raster "
             f"of {cells:,} cells (got {max_steps:,}): max_steps x area raster cells is "
             f"limited to {limits.MAX_AREA_SNAPSHOT_CELLS:,} (the predictor's per-step area "
             "copies and hypotheses); "
             + ("widen sensor.fov_deg or shorten sensor.range (the default area cell is 1 % "
                "of the sensing sector)" if default_cell else
                "use a coarser predictor.area_resolution or a shorter sensor.range"))
        )
    if max_steps * rays > limits.MAX_RAY_READINGS:
        found.append(
            (("max_steps",),
             f"must be at most {limits.MAX_RAY_READINGS // rays:,} with {rays} rays (got "
             f"{max_steps:,}): max_steps x sensor.rays is limited to "
             f"{limits.MAX_RAY_READINGS:,} recorded ray readings")
        )
    return found


def ros_map_limits(grid: OccupancyGrid) -> str | None:
    """What makes a loaded ROS map unusable under the stated limits, or None."""
    if not limits.MIN_RESOLUTION <= grid.resolution <= limits.MAX_COORDINATE:
        return (f"resolution must be in [{got_text(limits.MIN_RESOLUTION)}, "
                f"{got_text(limits.MAX_COORDINATE)}] m (got {got_text(grid.resolution)})")
    if max(abs(float(v)) for v in grid.origin) > limits.MAX_POSITION:
        return (f"origin must be within {got_text(limits.MAX_POSITION)} m of (0, 0), the "
                "stated limit lmcore.scenarios.limits.MAX_POSITION "
                f"(got {point_text(grid.origin)})")
    return None


def obstacle_problems(d: Mapping, where: JsonPath) -> list[tuple[JsonPath, str]]:
    """Geometry checks of one obstacle that need no grid."""
    kind = d["type"]
    if kind == "rectangle":
        lo, hi = d["min"], d["max"]
        if not (lo[0] < hi[0] and lo[1] < hi[1]):
            return [
                (
                    where + ("max",),
                    f"must be greater than min on both axes (min {point_text(lo)}, "
                    f"max {point_text(hi)})",
                )
            ]
    elif kind == "polygon":
        # Degenerate when all vertices lie on one line (a self-intersecting polygon may have
        # zero signed area and still cover ground, so the rank is tested, not the area).
        pts = np.asarray(d["points"], dtype=float)
        centred = pts - pts.mean(axis=0)
        scale = max(float(np.abs(centred).max()), 1.0)
        if np.linalg.matrix_rank(centred, tol=1e-12 * scale) < 2:
            return [(where + ("points",), "must not all lie on one line (the polygon has no area)")]
    return []


def map_problems(base_grid, grid, sound, start, goal) -> list[tuple[JsonPath, str]]:
    """Checks that need the rasterised grid: obstacles on the map, start and goal free."""
    problems: list[tuple[JsonPath, str]] = []
    xmin, xmax, ymin, ymax = grid.extent
    covers = f"x in [{num_text(xmin)}, {num_text(xmax)}) and y in [{num_text(ymin)}, {num_text(ymax)})"
    for i, obstacle in sound:
        bx0, by0, bx1, by1 = obstacle.bounds()
        if bx1 <= xmin or bx0 >= xmax or by1 <= ymin or by0 >= ymax:
            problems.append(
                (("map", "obstacles", i), f"lies entirely outside the map, which covers {covers}")
            )
    for key, point in (("start", start), ("goal", goal)):
        got = point_text(point.tolist())
        if not bool(grid.contains(point)):
            problems.append(((key,), f"outside the map, which covers {covers} (got {got})"))
        elif bool(grid.is_occupied(point)):
            problems.append(((key,), f"inside {_culprit(base_grid, sound, point)} (got {got})"))
    return problems


def _culprit(base_grid, sound, point) -> str:
    """Name what occupies the cell of ``point``: an obstacle of the file or the ROS map."""
    for i, o in sound:
        if bool(np.asarray(o.contains(point[0], point[1])).any()):
            return f"an obstacle (map.obstacles[{i}], a {type(o).__name__.lower()})"
    if bool(base_grid.is_occupied(point)):
        return "an occupied cell of the ROS map"
    if bool(base_grid.is_unknown(point)):
        return "unknown space of the ROS map (map.unknown is \"occupied\")"
    for i, o in sound:  # the cell's centre, not the point, is inside the shape
        if bool(rasterize(base_grid, [o]).is_occupied(point)):
            return f"a cell occupied by map.obstacles[{i}] (a {type(o).__name__.lower()})"
    return "an occupied cell"


def too_many_obstacles(count: int) -> tuple[JsonPath, str]:
    return (("map", "obstacles"), f"must have at most {limits.MAX_OBSTACLES:,} obstacles, the "
                                  f"stated limit lmcore.scenarios.limits.MAX_OBSTACLES (got {count:,})")


def got_text(value: Any) -> str:
    """A value as the file would show it (JSON), shortened."""
    try:
        text = json.dumps(value, allow_nan=True)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= GOT_MAX_CHARS else text[: GOT_MAX_CHARS - 3] + "..."


def num_text(x: float) -> str:
    """A float for a message: 40.0 -> 40, 0.05 -> 0.05, 40.050000000000004 -> 40.05."""
    return f"{x:.10g}"


def point_text(p) -> str:
    return "[" + ", ".join(num_text(float(v)) for v in p) + "]"
