"""Seeded random worlds for the benchmark: families of obstacles across the line to the goal.

Every world is a scenario in the contract's format (``contracts.md``): it is built as the
JSON object a scenario file holds and validated by :func:`lmcore.scenarios.scenario.scenario_from_dict`,
so :func:`write_world` writes it as a file the explorer reopens. A world is a pure function of
``(family, seed, ranges)``: :func:`generate_world` draws everything from one
``numpy.random.Generator`` seeded with ``seed``, so the same seed gives the same world on any
machine, in any process and under any scheduler. The benchmark derives each episode's seed
from its run seed and index with :func:`episode_seed` (``numpy.random.SeedSequence``).

The families (:data:`FAMILIES`), each placed relative to the segment from start to goal
(``d`` is its length, drawn from ``ranges.distance``):

``wall``
    A long thick segment (4-30 m, 0.3-0.6 m thick) across the line to the goal, 35-70 % of the
    way, at a random angle (up to 75 deg off perpendicular) and lateral offset (the line
    meets it anywhere along it, or just misses an end).
``gap``
    Two blocks with a gap of 0.3-2.5 m between them (a plain gap in a wall when the blocks are
    short, a hallway up to 10 m long when they are deep); a 0.5 m robot passes the wider ones.
``u_trap``
    Three walls open towards the robot: width 3-12 m, depth 2-8 m, the side walls splayed by
    -20..30 deg (the opening angle), the whole turned by up to 30 deg.
``clutter``
    Random circles, rotated rectangles and star-shaped polygons at a random density
    (0.5-8 % of an 8 m wide strip along the line from start to goal).
``mixture``
    One of wall, gap or U-trap with light clutter around it.
``office``
    The bundled office map (``data/maps/office.yaml``) with a random start and goal in free
    space; indoor gains (its own ``eta`` scale, :data:`OFFICE_ETA_SCALE`).

Sensor range, field of view, ray count, ``eta`` and ``Delta`` are drawn from the choices in
:class:`WorldRanges` (one choice fixes a parameter). Start and goal lie in free space with
``clearance`` metres to the nearest occupied cell and at least ``ranges.distance[0]`` apart.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
import functools
import math
import os
from pathlib import Path

import numpy as np

__all__ = ["FAMILIES", "WorldRanges", "World", "episode_seed", "generate_world",
           "world_scenario", "write_world", "OFFICE_ETA_SCALE"]

#: The families of :func:`generate_world`, in the order the benchmark cycles through them.
FAMILIES = ("wall", "gap", "u_trap", "clutter", "mixture", "office")

#: The office family's ``eta`` is the drawn one times this: its corridors are 2 m wide and
#: its sensor sees ~181 hit points at a time, so outdoor gains (10-100) pin the robot where
#: it starts (the bundled office scenario uses 0.1 for the same reason).
OFFICE_ETA_SCALE = 0.01

#: Side of the square map of the geometric families, metres (0.05 m cells: 600 x 600).
MAP_SIZE = 30.0

#: Start-goal distance of the office family, metres (its map is 20 m x 15 m).
OFFICE_DISTANCE = (6.0, 14.0)

#: Tries to place a world whose start and goal are free before the generator gives up.
MAX_TRIES = 50


@dataclass(frozen=True)
class WorldRanges:
    """The choices each world parameter is drawn from (uniformly; one value fixes it).

    Parameters
    ----------
    sensor_range : tuple of float
        ``rho0`` in metres (also Method II's ``lambda_stagnation``).
    eta : tuple of float
        Repulsive gain (office: times :data:`OFFICE_ETA_SCALE`).
    fov_deg : tuple of float
        Field of view in degrees.
    rays : tuple of int
        Ray count.
    step : tuple of float
        ``Delta`` in metres.
    distance : tuple of float
        ``(low, high)``: start-goal distance drawn uniformly in it, metres (not a choice).
    clearance : float
        Least distance from start and goal to an occupied cell, metres.
    vehicle : str
        Motion model of every world (``"unicycle"``, as the paper's own robot, or
        ``"holonomic"``).
    max_steps_per_metre : float
        ``max_steps = ceil(this * distance / Delta)``: three times the straight path by
        default, so a robot sliding along an obstacle still has time to arrive.
    """

    sensor_range: tuple = (3.0, 5.0, 7.0, 10.0)
    eta: tuple = (10.0, 25.0, 50.0, 100.0)
    fov_deg: tuple = (180.0,)
    rays: tuple = (181,)
    step: tuple = (0.1,)
    distance: tuple = (10.0, 20.0)
    clearance: float = 0.5
    vehicle: str = "unicycle"
    max_steps_per_metre: float = 3.0

    def to_json(self) -> dict:
        """Plain JSON form (lists for tuples)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class World:
    """One generated world: its scenario's JSON object and what was drawn.

    Attributes
    ----------
    family : str
    seed : int
        The seed it was generated from.
    data : dict
        The scenario's JSON object (contract format, version 1).
    params : dict
        The drawn parameters, for the benchmark's table (``sensor_range``, ``eta``, ...,
        and the family's own, e.g. ``gap_width``).
    """

    family: str
    seed: int
    data: dict
    params: dict = field(default_factory=dict)


def episode_seed(run_seed: int, index: int) -> int:
    """The seed of episode ``index`` of a run seeded ``run_seed`` (a 63-bit integer).

    ``SeedSequence([run_seed, index])`` spreads the pair into independent streams, so the
    episode's world depends on its own index only, never on which worker ran it or when.
    """
    state = np.random.SeedSequence([int(run_seed), int(index)]).generate_state(2, np.uint32)
    return int(state[0]) << 31 | int(state[1]) >> 1


# ---------------------------------------------------------------------------------------------
# Shapes, as contract obstacles
# ---------------------------------------------------------------------------------------------


def _segment(a, b, thickness: float) -> dict:
    return {"type": "segment", "from": [float(a[0]), float(a[1])],
            "to": [float(b[0]), float(b[1])], "thickness": float(thickness)}


def _box(centre, along, length: float, depth: float) -> dict:
    """A rectangle ``length`` x ``depth`` centred at ``centre``, its long side along the unit
    vector ``along``, as a polygon (rectangles of the contract are axis-aligned)."""
    a = np.asarray(along, dtype=float)
    n = np.array([-a[1], a[0]])
    c = np.asarray(centre, dtype=float)
    corners = [c + sa * a * length / 2 + sn * n * depth / 2
               for sa, sn in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return {"type": "polygon", "points": [[float(p[0]), float(p[1])] for p in corners]}


def _rotate(v, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


# ---------------------------------------------------------------------------------------------
# The families: obstacles placed relative to start -> goal
# ---------------------------------------------------------------------------------------------


def _frame(start, goal):
    """``d = goal - start``, its length and unit vector, and the unit normal to its left."""
    d = goal - start
    dist = float(np.hypot(*d))
    u = d / dist
    return d, dist, u, np.array([-u[1], u[0]])


def _wall(rng, start, goal, params) -> list:
    d, dist, u, _n = _frame(start, goal)
    across = _rotate(np.array([-u[1], u[0]]), math.radians(rng.uniform(-75.0, 75.0)))
    length = rng.uniform(4.0, 30.0)
    centre = start + rng.uniform(0.35, 0.7) * d + rng.uniform(-0.5, 0.5) * length * across
    thickness = rng.uniform(0.3, 0.6)
    params.update(wall_length=length, wall_angle_deg=math.degrees(
        math.atan2(across[1], across[0]) - math.atan2(u[1], u[0])) % 360.0)
    return [_segment(centre - across * length / 2, centre + across * length / 2, thickness)]


def _gap(rng, start, goal, params) -> list:
    d, dist, u, _n = _frame(start, goal)
    across = _rotate(np.array([-u[1], u[0]]), math.radians(rng.uniform(-20.0, 20.0)))
    width = rng.uniform(0.3, 2.5)
    depth = rng.choice([rng.uniform(0.3, 1.0), rng.uniform(1.0, 10.0)])
    depth = float(min(depth, 0.5 * dist))
    arm = rng.uniform(5.0, 14.0)  # each block's extent across the line
    along = np.array([-across[1], across[0]])  # the hallway's axis
    centre = start + rng.uniform(0.4, 0.7) * d + rng.uniform(-0.5, 0.5) * width * across
    centre = centre + along * depth / 2  # the hallway's near end at the drawn point
    offset = (width + arm) / 2
    params.update(gap_width=width, gap_depth=depth, passable=bool(width > 0.6))
    return [_box(centre - across * offset, across, arm, depth),
            _box(centre + across * offset, across, arm, depth)]


def _u_trap(rng, start, goal, params) -> list:
    d, dist, u, _n = _frame(start, goal)
    u = _rotate(u, math.radians(rng.uniform(-30.0, 30.0)))  # the trap's axis
    n = np.array([-u[1], u[0]])
    width = rng.uniform(3.0, 12.0)
    depth = rng.uniform(2.0, 8.0)
    splay = math.radians(rng.uniform(-20.0, 30.0))  # > 0: the mouth wider than the back
    thickness = rng.uniform(0.3, 0.5)
    back = start + rng.uniform(0.55, 0.8) * d  # the middle of the back wall
    left_back, right_back = back + n * width / 2, back - n * width / 2
    left_mouth = left_back + _rotate(-u, -splay) * depth
    right_mouth = right_back + _rotate(-u, splay) * depth
    params.update(u_width=width, u_depth=depth, u_splay_deg=math.degrees(splay))
    return [_segment(left_back, right_back, thickness),
            _segment(left_back, left_mouth, thickness),
            _segment(right_back, right_mouth, thickness)]


def _clutter(rng, start, goal, params, density=None) -> list:
    d, dist, u, n = _frame(start, goal)
    density = rng.uniform(0.005, 0.08) if density is None else density
    band = 8.0  # the cluttered strip: 2 x 4 m either side of the line, start to goal
    target = density * dist * band
    shapes, covered = [], 0.0
    while covered < target:
        centre = start + rng.uniform(0.15, 0.95) * d + rng.uniform(-band / 2, band / 2) * n
        kind = rng.integers(3)
        if kind == 0:
            r = rng.uniform(0.2, 1.2)
            shapes.append({"type": "circle", "center": [float(centre[0]), float(centre[1])],
                           "radius": float(r)})
            covered += math.pi * r * r
        elif kind == 1:
            a, b = rng.uniform(0.3, 2.5, size=2)
            along = _rotate(np.array([1.0, 0.0]), rng.uniform(0.0, math.pi))
            shapes.append(_box(centre, along, a, b))
            covered += a * b
        else:
            k = int(rng.integers(5, 9))
            angles = np.sort(rng.uniform(0.0, 2 * math.pi, size=k))
            radii = rng.uniform(0.3, 1.3, size=k)
            pts = centre + np.column_stack((radii * np.cos(angles), radii * np.sin(angles)))
            shapes.append({"type": "polygon", "points": [[float(x), float(y)] for x, y in pts]})
            covered += 0.5 * abs(float(np.dot(pts[:, 0], np.roll(pts[:, 1], -1))
                                       - np.dot(pts[:, 1], np.roll(pts[:, 0], -1))))
    params.update(density=float(density), shapes=len(shapes))
    return shapes


def _mixture(rng, start, goal, params) -> list:
    base = ("wall", "gap", "u_trap")[int(rng.integers(3))]
    params["base"] = base
    shapes = {"wall": _wall, "gap": _gap, "u_trap": _u_trap}[base](rng, start, goal, params)
    return shapes + _clutter(rng, start, goal, params, density=rng.uniform(0.01, 0.04))


_PLACERS = {"wall": _wall, "gap": _gap, "u_trap": _u_trap, "clutter": _clutter,
            "mixture": _mixture}


# ---------------------------------------------------------------------------------------------
# Free space
# ---------------------------------------------------------------------------------------------


def _disc_offsets(radius: float, res: float) -> np.ndarray:
    k = int(math.ceil(radius / res))
    r, c = np.mgrid[-k:k + 1, -k:k + 1]
    keep = (r * r + c * c) * res * res <= radius * radius
    return np.column_stack((r[keep], c[keep]))


def _is_clear_on_grid(grid, point, clearance: float) -> bool:
    """Whether every cell within ``clearance`` of ``point`` is inside the map and free."""
    offsets = _disc_offsets(clearance, grid.resolution)
    row = int(math.floor((point[1] - grid.origin[1]) / grid.resolution)) + offsets[:, 0]
    col = int(math.floor((point[0] - grid.origin[0]) / grid.resolution)) + offsets[:, 1]
    rows, cols = grid.occupied.shape
    if row.min() < 0 or col.min() < 0 or row.max() >= rows or col.max() >= cols:
        return False
    return not grid.occupied[row, col].any()


def _distance_to_edges(points: np.ndarray, p: np.ndarray) -> float:
    a, b = points, np.roll(points, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    return float(np.min(np.hypot(*(a + t[:, None] * ab - p).T)))


def _clearance(obstacle: dict, p: np.ndarray) -> float:
    """Distance in metres from ``p`` to a contract obstacle (negative or 0 inside it)."""
    kind = obstacle["type"]
    if kind == "circle":
        return float(np.hypot(*(p - obstacle["center"]))) - obstacle["radius"]
    if kind == "segment":
        a, b = np.asarray(obstacle["from"]), np.asarray(obstacle["to"])
        return _distance_to_edges(np.array([a, b]), p) - obstacle["thickness"] / 2
    pts = np.asarray(obstacle["points"], dtype=float)  # polygon
    inside = _point_in_polygon(pts, p)
    return 0.0 if inside else _distance_to_edges(pts, p)


def _overlaps_map(obstacle: dict) -> bool:
    """Whether a contract obstacle's bounding box overlaps the square map by more than a cell
    (the scenario check rejects a shape whose box lies wholly outside)."""
    from lmcore.method.world import obstacle_from_dict

    x0, y0, x1, y1 = obstacle_from_dict(obstacle).bounds()
    margin = 0.05
    return x1 > margin and y1 > margin and x0 < MAP_SIZE - margin and y0 < MAP_SIZE - margin


def _point_in_polygon(pts: np.ndarray, p: np.ndarray) -> bool:
    """Even-odd rule: does a ray from ``p`` towards +x cross the boundary an odd number of
    times?"""
    x, y = p
    a, b = pts, np.roll(pts, -1, axis=0)
    crosses = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return bool(np.count_nonzero(crosses & (xs > x)) % 2)


@functools.lru_cache(maxsize=1)
def _office():
    """The bundled office map's grid, loaded once per process."""
    from lmcore.scenarios.scenario import data_dir
    from lmcore.scenarios.rosmap import load_ros_map

    return load_ros_map(data_dir() / "maps" / "office.yaml")


def _start_goal(rng, width: float, height: float, distance: tuple):
    """A start and goal in a ``width`` x ``height`` map, 1.5 m inside its edges, their
    distance uniform in ``distance`` (shortened to what the map can hold)."""
    margin = 1.5
    lo, hi = distance
    hi = min(hi, math.hypot(width, height) - 3 * margin)
    lo = min(lo, hi)
    dist = rng.uniform(lo, hi)
    while True:
        start = rng.uniform((margin, margin), (width - margin, height - margin))
        angle = rng.uniform(0.0, 2 * math.pi)
        goal = start + dist * np.array([math.cos(angle), math.sin(angle)])
        if margin <= goal[0] <= width - margin and margin <= goal[1] <= height - margin:
            return start, goal


# ---------------------------------------------------------------------------------------------
# Public functions
# ---------------------------------------------------------------------------------------------


def generate_world(family: str, seed: int, ranges: WorldRanges = WorldRanges()) -> World:
    """Draw one world of a family from a seed.

    Parameters
    ----------
    family : str
        One of :data:`FAMILIES`.
    seed : int
        Any non-negative integer (the benchmark's come from :func:`episode_seed`).
    ranges : WorldRanges
        Where the sensor, gain and distance are drawn from.

    Returns
    -------
    World
        Its ``data`` is a valid scenario (start and goal free, ``clearance`` from any
        obstacle, at least ``ranges.distance[0]`` apart).

    Raises
    ------
    ValueError
        For an unknown family, or when :data:`MAX_TRIES` draws gave no free start and goal.
    """
    if family not in FAMILIES:
        raise ValueError(f"unknown family {family!r} (choose from {', '.join(FAMILIES)})")
    rng = np.random.default_rng(seed)
    pick = lambda choices: choices[int(rng.integers(len(choices)))]
    params = {"sensor_range": float(pick(ranges.sensor_range)), "eta": float(pick(ranges.eta)),
              "fov_deg": float(pick(ranges.fov_deg)), "rays": int(pick(ranges.rays)),
              "step": float(pick(ranges.step))}
    eta = params["eta"] * (OFFICE_ETA_SCALE if family == "office" else 1.0)
    grid = _office() if family == "office" else None
    for _ in range(MAX_TRIES):
        extra = {}
        if family == "office":
            start, goal = _start_goal(rng, grid.width, grid.height, OFFICE_DISTANCE)
            obstacles = []
            free = all(_is_clear_on_grid(grid, p, ranges.clearance) for p in (start, goal))
        else:
            start, goal = _start_goal(rng, MAP_SIZE, MAP_SIZE, ranges.distance)
            obstacles = [o for o in _PLACERS[family](rng, start, goal, extra)
                         if _overlaps_map(o)]  # a shape wholly outside is a scenario error
            free = all(_clearance(o, p) >= ranges.clearance
                       for o in obstacles for p in (start, goal))
        if free:
            break
    params.update(extra)
    params["distance"] = float(np.hypot(*(goal - start)))
    if family == "office":
        map_d = {"ros_map": "../maps/office.yaml"}
    else:
        map_d = {"width": MAP_SIZE, "height": MAP_SIZE, "resolution": 0.05,
                 "obstacles": obstacles}
    rho0 = params["sensor_range"]
    data = {
        "version": 1,
        "name": f"{family}-{seed}",
        "description": (f"Random {family} world of lmcore.analysis.worlds, seed {seed} "
                        f"(lmcore.analysis.worlds.generate_world({family!r}, {seed}))."),
        "map": map_d,
        "start": [float(start[0]), float(start[1])],
        "goal": [float(goal[0]), float(goal[1])],
        "apf": {"xi": 1.0, "eta": eta, "step": params["step"]},
        "sensor": {"fov_deg": params["fov_deg"], "rays": params["rays"], "range": rho0},
        "baselines": {"method2": {"lambda_stagnation": rho0}},
        "vehicle": {"model": ranges.vehicle},
        "max_steps": int(math.ceil(ranges.max_steps_per_metre * params["distance"]
                                   / params["step"])),
    }
    return World(family, int(seed), data, params)


def world_scenario(world: World, validate: bool = False):
    """The :class:`~lmcore.scenarios.scenario.Scenario` of a world.

    Parameters
    ----------
    world : World
    validate : bool
        Build it as a loaded file is built (:func:`lmcore.scenarios.scenario.scenario_from_dict`: the
        JSON Schema and the semantic checks, ~10-30 ms). By default the dataclass is built
        directly from the same values, which the generator guarantees valid (the tests
        compare both ways over every family); the benchmark runs thousands of worlds.

    Returns
    -------
    Scenario
    """
    from lmcore.scenarios.scenario import data_dir, scenario_from_dict
    from lmcore.scenarios.sections import params_from_json, sections

    base_dir = data_dir() / "scenarios"
    d = world.data
    if validate and world.family != "office":
        return scenario_from_dict(d, source=f"<{d['name']}>", base_dir=base_dir)

    def given(sec) -> bool:  # the world's data sets this section
        node = d
        for key in sec.path:
            if not isinstance(node, dict) or key not in node:
                return False
            node = node[key]
        return True

    # the sections the world sets, through the one JSON <-> config table
    chosen = [sec for sec in sections() if given(sec)]
    predictor_params = {sec.attr: params_from_json(d, sec) for sec in chosen if sec.predictor}
    changes = dict(
        name=d["name"], description=d["description"],
        start=np.array(d["start"], dtype=float), goal=np.array(d["goal"], dtype=float),
        **{sec.attr: params_from_json(d, sec) for sec in chosen if not sec.predictor},
        max_steps=d["max_steps"])
    if world.family == "office":  # the map is loaded once per process
        office = _office_scenario(base_dir)
        changes["predictor_params"] = {**office.predictor_params, **predictor_params}
        return office.with_changes(**changes) if validate else replace(office, **changes)
    from lmcore.scenarios.scenario import Scenario
    from lmcore.method.world import empty_grid, obstacle_from_dict, rasterize

    defaults = {sec.attr: sec.params() for sec in sections() if sec.predictor}
    m = d["map"]
    base = empty_grid(m["width"], m["height"], m["resolution"])
    obstacles = [obstacle_from_dict(o) for o in m["obstacles"]]
    return Scenario(grid=rasterize(base, obstacles), base_grid=base, obstacles=obstacles,
                    predictor_params={**defaults, **predictor_params}, **changes)


@functools.lru_cache(maxsize=1)
def _office_scenario(base_dir: Path):
    from lmcore.scenarios.scenario import load_scenario

    return load_scenario(base_dir / "office.json")


def write_world(world: World, path: str | os.PathLike) -> Path:
    """Write a world as a scenario file (:func:`lmcore.scenarios.scenario.save_scenario`).

    A relative ``map.ros_map`` (the office family) is rewritten relative to the new file's
    folder, so the file opens from anywhere, e.g. ``lmcore.labs.widgets.Explorer(path)``.

    Returns
    -------
    pathlib.Path
    """
    from lmcore.scenarios.scenario import save_scenario

    return save_scenario(world_scenario(world), path)
