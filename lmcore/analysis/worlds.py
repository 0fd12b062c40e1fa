"""Seeded random worlds for the benchmark: families of obstacles across the line to the goal.

Every world is a scenario in the contract's format (``contracts.md``): it is built as the
JSON object a scenario file holds and validated by :func:`lmcore.scenarios.scenario.scenario_from_dict`,
so :func:`write_world` writes it as a file the explorer reopens. A world is a pure function of
``(family, seed, ranges)``: :func:`generate_world` draws everything from one
``numpy.random.Generator`` seeded with ``seed``, so the same seed gives the same world on any
machine, in any process and under any scheduler. The benchmark derives each episode's seed
from its run seed and index with :func:`episode_seed` (``numpy.random.SeedSequence``).

Balance. A benchmark of local-minimum predictors needs worlds that trap the robot about as
often as they let it through, in every family and at every drawn gain; otherwise it
measures the base rate, not prediction. So every family first draws a **layout**
(``World.params["layout"]``), one of

``clear``
    the obstacle leaves the straight route open (off the line, a wide gap, a free lane):
    the robot is deflected at most;
``near_miss``
    the route grazes the obstacle (the line meets a wall near its end, a gap about as wide
    as the robot passes, a shape beside the line, a door): it gets through or not;
``trap``
    the obstacle blocks the route (the line meets a wall far from its ends, runs into a
    U-trap's mouth or a gap too narrow to pass, into a large shape, through an office
    wall): the robot nearly always stalls,

with the family's probabilities (``*_LAYOUTS``), tuned so that each family stalls (episode
outcome ``stuck``) in about half of its episodes on development run seeds 100-199 (the
project's own development and test run seeds were never generated for this). The layouts
differ in geometry, not in a coin flip: a trap world and a clear world look different.

The families (:data:`FAMILIES`), each placed relative to the segment from start to goal
(``d`` is its length, drawn from ``ranges.distance``):

``wall``
    A long thick segment (4-30 m, 0.3-0.6 m thick) across the line to the goal, 35-70 % of the
    way, at a random angle (up to 75 deg off perpendicular; a trap's up to
    :data:`TRAP_ANGLE`). ``end_margin`` (metres, across the line) is how far the wall's
    nearer end reaches past the line: clear -4..-1.5 (the line misses the end by 1.5-4 m),
    near miss -1.5..1.5, trap 2 m up to the wall's middle.
``gap``
    Two blocks with a gap between them (a plain gap in a wall when the blocks are short, a
    hallway up to 10 m long, ending 3 m before the goal, when they are deep); the line
    passes through the gap (``offset``, metres off its middle). ``gap_width`` is
    drawn relative to :func:`passable_width` at the drawn ``eta`` (``passable_width``):
    trap 0.3-0.85 of it, near miss 0.85-1.3, clear 1.3-2.0.
``u_trap``
    Three walls open towards the robot: width 3-12 m, depth 2-8 m, the side walls splayed by
    -20..30 deg (the opening angle), the whole turned by up to 30 deg. ``offset`` (metres)
    moves its axis off the line to the goal: trap within 0.5 of its half width (the line
    runs into the mouth), near miss 0.8-1.3 (past a side wall), clear 1.3-2.0 (beside it).
``clutter``
    Random circles, rotated rectangles and star-shaped polygons at a random density
    (0.5-8 % of an 8 m wide strip along the line from start to goal), none within
    :data:`CLUTTER_GOAL_CLEARANCE` of the goal. Clear: none within :data:`CLUTTER_LANE`
    of the line (a free lane); near miss: one large shape beside the line, grazing it;
    trap: one large shape across the line.
``mixture``
    One of wall, gap or U-trap (``base``, its layout drawn from :data:`MIXTURE_LAYOUTS`)
    with light clutter around it (a free lane when the layout is clear).
``office``
    The bundled office map (``data/maps/office.yaml``) with a random start and goal in free
    space (the goal :data:`OFFICE_GOAL_CLEARANCE` off the walls); indoor gains (its own
    ``eta`` scale, :data:`OFFICE_ETA_SCALE`). The layout is the straight route's: clear
    (in one room or the corridor, :data:`LINE_CLEARANCE` off the walls), near miss
    (through a door or by a corner), trap (through a wall).

Sensor range, field of view, ray count, ``eta`` and ``Delta`` are drawn from the choices in
:class:`WorldRanges` (one choice fixes a parameter). Start and goal lie in free space with
``clearance`` metres to the nearest occupied cell and at least ``ranges.distance[0]`` apart;
:func:`generate_world` draws again until they do and raises ``ValueError`` (naming family
and seed) after :data:`MAX_TRIES` failed draws.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
import functools
import math
import os
from pathlib import Path

import numpy as np

__all__ = ["FAMILIES", "WorldRanges", "World", "episode_seed", "generate_world",
           "world_scenario", "write_world", "OFFICE_ETA_SCALE", "passable_width"]

#: The families of :func:`generate_world`, in the order the benchmark cycles through them.
FAMILIES = ("wall", "gap", "u_trap", "clutter", "mixture", "office")

#: The layouts every family draws (see the module's docstring).
LAYOUTS = ("clear", "near_miss", "trap")

#: The office family's ``eta`` is the drawn one times this. Its rooms, 2.2 m corridor and
#: 1 m doors put walls 0.5-3 m from the robot on every side: at the geometric families'
#: gains the passable width (:func:`passable_width`) is 1.4-3 m, so no door or corridor
#: passes and a goal 1.5 m off a wall is out of reach (99.9 % of episodes stalled); times
#: 0.01 it is 0.3-0.65 m, so the doors pass and the route's layout decides.
OFFICE_ETA_SCALE = 0.01

#: Side of the square map of the geometric families, metres (0.05 m cells: 600 x 600).
MAP_SIZE = 30.0

#: Start-goal distance of the office family, metres (its map is 20 m x 15 m).
OFFICE_DISTANCE = (6.0, 14.0)

#: Draws of a world whose start and goal are free before :func:`generate_world` raises
#: ``ValueError`` (in practice a world needs 1-10; the office's clear layout 1-20).
MAX_TRIES = 200

# The layouts' probabilities per family, tuned on development run seeds 100-119 (60
# episodes each) so that each family stalls in 44-55 % of its episodes. Stall rates per
# layout (clear / near miss / trap) there: wall 4 / 32 / 98 %, gap 2 / 38 / 99 %, u_trap
# 16 / 59 / 92 %, clutter 10 / 13 / 74 %, mixture 17 / 58 / 97 %, office 1 / 1 / 91 %.
#: Layout probabilities of the wall family.
WALL_LAYOUTS = {"clear": 0.3, "near_miss": 0.35, "trap": 0.35}
#: Layout probabilities of the U-trap family.
U_LAYOUTS = {"clear": 1 / 3, "near_miss": 1 / 3, "trap": 1 / 3}
#: Layout probabilities of the gap family.
GAP_LAYOUTS = {"clear": 0.3, "near_miss": 0.35, "trap": 0.35}
#: Layout probabilities of the clutter family (a single shape traps less often).
CLUTTER_LAYOUTS = {"clear": 0.2, "near_miss": 0.2, "trap": 0.6}
#: Layout probabilities of the mixture family's base obstacle (its clutter adds stalls).
MIXTURE_LAYOUTS = {"clear": 0.5, "near_miss": 0.3, "trap": 0.2}
#: Layout probabilities of the office family (a random pair is nearly always a trap).
OFFICE_LAYOUTS = {"clear": 0.25, "near_miss": 0.25, "trap": 0.5}

#: Largest angle off perpendicular of a trap wall, degrees (a steeper wall slides the
#: robot off its end).
TRAP_ANGLE = 45.0

#: Gap width in metres that the unicycle robot passes about half the time at ``eta = 1``
#: (``rho0`` 3-10 m, 181 rays over 180 deg, ``Delta = 0.1`` m), measured on development
#: seeds; :func:`passable_width` scales it with the gain.
PASS_WIDTH = 3.0

#: Half width in metres of the clutter family's free lane along the line (clear layout).
CLUTTER_LANE = 1.0
#: No clutter shape comes nearer the goal than this, metres (a goal among shapes is
#: out of the field's reach: the robot stalls beside it).
CLUTTER_GOAL_CLEARANCE = 1.5
#: Most shapes a clutter world draws (bounding the loop when the lane rejects many).
CLUTTER_DRAWS = 2000

#: Least distance in metres from the office family's goal to a wall (nearer, the walls'
#: repulsion holds the robot off the goal).
OFFICE_GOAL_CLEARANCE = 1.5
#: The office's clear route stays this far from every wall, metres (more than half a door).
LINE_CLEARANCE = 0.6
#: A near-miss route stays this far (one cell) from the walls: it crosses none.
_ROUTE_CLEARANCE = {"clear": LINE_CLEARANCE, "near_miss": 0.05}


def passable_width(eta: float) -> float:
    """The gap width the APF robot passes about half the time at gain ``eta``, metres.

    ``PASS_WIDTH * eta ** (1/3)``. Near a gap's edges the repulsion of the sensed points
    falls as ``eta / d**3`` (``(1/d - 1/rho0) / d**2`` for ``d << rho0``), so the width at
    which it balances the attraction grows as the cube root of the gain. :data:`PASS_WIDTH`
    was measured on gap worlds of development seeds: about half of the gaps this wide
    stall, at each ``eta`` of 0.1-1 and sensor range of 3-10 m; nearly all below 0.85
    times it, few above 1.3 times it.

    Parameters
    ----------
    eta : float
        Repulsive gain of the scenario (``apf.eta``).

    Returns
    -------
    float
        Width in metres (1.39 m at ``eta = 0.1``, 3.0 m at 1).
    """
    return PASS_WIDTH * float(eta) ** (1.0 / 3.0)


@dataclass(frozen=True)
class WorldRanges:
    """The choices each world parameter is drawn from (uniformly; one value fixes it).

    Parameters
    ----------
    sensor_range : tuple of float
        ``rho0`` in metres (also Method II's ``lambda_stagnation``).
    eta : tuple of float
        Repulsive gain (office: times :data:`OFFICE_ETA_SCALE`), dimensionless as the
        simulator's ``apf.eta`` (force per hit point ``eta (1/d - 1/rho0) / d**2``). The
        defaults 0.1-1 are the paper's 10-100 divided by 100: the robot sums the force
        over all 181 hit points of its scan, which puts ~100 points of a nearby wall in
        range, so 10-100 pinned it in front of every obstacle (80-100 % of episodes
        stalled whatever the layout, and no gap of up to 2.5 m passed).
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
    eta: tuple = (0.1, 0.25, 0.5, 1.0)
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
        The drawn parameters, for the benchmark's table (``sensor_range`` in metres,
        ``eta`` as drawn, before :data:`OFFICE_ETA_SCALE`, ..., ``distance`` in metres,
        ``layout``, one of :data:`LAYOUTS`, and the family's own, e.g. ``gap_width``,
        ``offset`` and ``end_margin`` in metres; see the module's docstring).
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


def _layout(rng, probabilities: dict) -> str:
    """One of ``probabilities``' keys, drawn with those probabilities."""
    names = list(probabilities)
    weights = np.array([probabilities[k] for k in names], dtype=float)
    return names[int(rng.choice(len(names), p=weights / weights.sum()))]


def _wall(rng, start, goal, params, layout=None) -> list:
    """The wall family's obstacle (module docstring); ``layout`` drawn unless given."""
    d, dist, u, _n = _frame(start, goal)
    layout = layout or _layout(rng, WALL_LAYOUTS)
    steepest = TRAP_ANGLE if layout == "trap" else 75.0
    angle = rng.uniform(-steepest, steepest)
    across = _rotate(np.array([-u[1], u[0]]), math.radians(angle))
    # end margin: how far the wall's nearer end lies past the line to the goal, measured
    # across the line (< 0: the line misses the end by that much)
    lo, hi = {"clear": (-4.0, -1.5), "near_miss": (-1.5, 1.5), "trap": (2.0, 15.0)}[layout]
    cos_a = math.cos(math.radians(angle))  # across the line per metre along the wall
    length = rng.uniform(max(4.0, 2.0 * lo / cos_a + 0.5), 30.0)  # a trap's reaches 2 m past
    margin = rng.uniform(lo, min(hi, 0.5 * length * cos_a))
    side = 1.0 if rng.random() < 0.5 else -1.0
    frac = rng.uniform(0.35, 0.7)
    # the line meets the wall's line at start + frac d; the wall's centre is this far along
    # the wall from there
    centre = start + frac * d + side * (length / 2 - margin / cos_a) * across
    thickness = rng.uniform(0.3, 0.6)
    params.update(layout=layout, wall_length=length, end_margin=float(margin),
                  wall_angle_deg=math.degrees(
        math.atan2(across[1], across[0]) - math.atan2(u[1], u[0])) % 360.0)
    return [_segment(centre - across * length / 2, centre + across * length / 2, thickness)]


def _gap(rng, start, goal, params, layout=None) -> list:
    """The gap family's two blocks (module docstring); its width is relative to
    :func:`passable_width` at ``params["eta"]``."""
    d, dist, u, _n = _frame(start, goal)
    across = _rotate(np.array([-u[1], u[0]]), math.radians(rng.uniform(-20.0, 20.0)))
    layout = layout or _layout(rng, GAP_LAYOUTS)
    lo, hi = {"clear": (1.3, 2.0), "near_miss": (0.85, 1.3), "trap": (0.3, 0.85)}[layout]
    width = max(0.3, rng.uniform(lo, hi) * passable_width(params["eta"]))
    depth = rng.choice([rng.uniform(0.3, 1.0), rng.uniform(1.0, 10.0)])
    frac = rng.uniform(0.4, 0.7)  # where the line meets the hallway's mouth
    depth = float(min(depth, 0.5 * dist, (1.0 - frac) * dist - 3.0))  # ends 3 m before the goal
    arm = rng.uniform(5.0, 14.0)  # each block's extent across the line
    along = np.array([across[1], -across[0]])  # the hallway's axis, towards the goal
    offset = rng.uniform(-0.5, 0.5) * width
    centre = start + frac * d + offset * across
    centre = centre + along * depth / 2  # the hallway's mouth at the drawn point
    half = (width + arm) / 2
    params.update(layout=layout, gap_width=width, gap_depth=depth, offset=float(offset),
                  passable_width=passable_width(params["eta"]))
    return [_box(centre - across * half, across, arm, depth),
            _box(centre + across * half, across, arm, depth)]


def _u_trap(rng, start, goal, params, layout=None) -> list:
    """The U-trap family's three walls (module docstring)."""
    d, dist, u, _n = _frame(start, goal)
    layout = layout or _layout(rng, U_LAYOUTS)
    u = _rotate(u, math.radians(rng.uniform(-30.0, 30.0)))  # the trap's axis
    n = np.array([-u[1], u[0]])
    width = rng.uniform(3.0, 12.0)
    depth = rng.uniform(2.0, 8.0)
    splay = math.radians(rng.uniform(-20.0, 30.0))  # > 0: the mouth wider than the back
    thickness = rng.uniform(0.3, 0.5)
    # lateral offset of the trap's axis off the line to the goal, relative to its half width
    lo, hi = {"clear": (1.3, 2.0), "near_miss": (0.8, 1.3), "trap": (0.0, 0.5)}[layout]
    offset = rng.uniform(lo, hi) * width / 2 * (1.0 if rng.random() < 0.5 else -1.0)
    back = start + rng.uniform(0.55, 0.8) * d + offset * n  # the middle of the back wall
    left_back, right_back = back + n * width / 2, back - n * width / 2
    left_mouth = left_back + _rotate(-u, -splay) * depth
    right_mouth = right_back + _rotate(-u, splay) * depth
    params.update(layout=layout, u_width=width, u_depth=depth,
                  u_splay_deg=math.degrees(splay), offset=float(offset))
    return [_segment(left_back, right_back, thickness),
            _segment(left_back, left_mouth, thickness),
            _segment(right_back, right_mouth, thickness)]


def _random_shape(rng, centre, scale: float = 1.0):
    """A circle, a rotated rectangle or a star-shaped polygon about ``centre``, its sizes
    times ``scale``: ``(obstacle, area in m^2, radius in m of a disc about centre that
    holds it)``."""
    kind = rng.integers(3)
    if kind == 0:
        r = rng.uniform(0.2, 1.2) * scale
        return ({"type": "circle", "center": [float(centre[0]), float(centre[1])],
                 "radius": float(r)}, math.pi * r * r, r)
    if kind == 1:
        a, b = rng.uniform(0.3, 2.5, size=2) * scale
        along = _rotate(np.array([1.0, 0.0]), rng.uniform(0.0, math.pi))
        return _box(centre, along, a, b), a * b, 0.5 * math.hypot(a, b)
    k = int(rng.integers(5, 9))
    angles = np.sort(rng.uniform(0.0, 2 * math.pi, size=k))
    radii = rng.uniform(0.3, 1.3, size=k) * scale
    pts = centre + np.column_stack((radii * np.cos(angles), radii * np.sin(angles)))
    area = 0.5 * abs(float(np.dot(pts[:, 0], np.roll(pts[:, 1], -1))
                           - np.dot(pts[:, 1], np.roll(pts[:, 0], -1))))
    return ({"type": "polygon", "points": [[float(x), float(y)] for x, y in pts]}, area,
            float(radii.max()))


def _shifted(obstacle: dict, by) -> dict:
    """A contract obstacle moved by the vector ``by`` (metres)."""
    dx, dy = float(by[0]), float(by[1])
    if obstacle["type"] == "circle":
        (x, y) = obstacle["center"]
        return {**obstacle, "center": [x + dx, y + dy]}
    return {**obstacle, "points": [[x + dx, y + dy] for x, y in obstacle["points"]]}


def _clutter(rng, start, goal, params, density=None, layout=None, feature=True) -> list:
    """The clutter family's shapes (module docstring). ``feature=False`` (the mixture's
    light clutter) leaves out the layout's one large shape."""
    d, dist, u, n = _frame(start, goal)
    layout = layout or _layout(rng, CLUTTER_LAYOUTS)
    density = rng.uniform(0.005, 0.08) if density is None else density
    band = 8.0  # the cluttered strip: 2 x 4 m either side of the line, start to goal
    target = density * dist * band
    # how near the line to the goal a shape may come: clear keeps a free lane, the others
    # let shapes graze it
    lane = CLUTTER_LANE if layout == "clear" else 0.0
    shapes, covered = [], 0.0
    if feature and layout in ("trap", "near_miss"):  # one large shape 35-75 % of the way:
        # across the line (trap), or beside it, the line within 0.4 m of its holding disc's
        # edge (near miss)
        centre = start + rng.uniform(0.35, 0.75) * d
        shape, area, r = _random_shape(rng, centre, scale=2.2)
        side = 1.0 if rng.random() < 0.5 else -1.0
        shift = (rng.uniform(-0.3, 0.3) if layout == "trap"
                 else side * (r + rng.uniform(-0.4, 0.4)))
        shapes.append(_shifted(shape, shift * n))
        covered += area
    for _ in range(CLUTTER_DRAWS):
        if covered >= target:
            break
        centre = start + rng.uniform(0.15, 0.95) * d + rng.uniform(-band / 2, band / 2) * n
        shape, area, r = _random_shape(rng, centre)
        along = min(max(float(np.dot(centre - start, u)), 0.0), dist)
        off_line = float(np.hypot(*(centre - start - along * u))) - r
        off_goal = float(np.hypot(*(centre - goal))) - r
        if off_line < lane or off_goal < CLUTTER_GOAL_CLEARANCE:
            continue  # in the free lane, or crowding the goal
        shapes.append(shape)
        covered += area
    params.update(layout=layout, density=float(density), shapes=len(shapes))
    return shapes


def _mixture(rng, start, goal, params) -> list:
    """The mixture family: a wall, gap or U-trap of a layout drawn from
    :data:`MIXTURE_LAYOUTS`, and light clutter (with a free lane when it is clear)."""
    base = ("wall", "gap", "u_trap")[int(rng.integers(3))]
    params["base"] = base
    layout = _layout(rng, MIXTURE_LAYOUTS)
    shapes = {"wall": _wall, "gap": _gap, "u_trap": _u_trap}[base](rng, start, goal, params,
                                                                   layout)
    light = {}  # the clutter's own layout is not the world's
    clutter = _clutter(rng, start, goal, light, density=rng.uniform(0.01, 0.04),
                       layout="clear" if layout == "clear" else "near_miss", feature=False)
    params.update(density=light["density"], shapes=light["shapes"])
    return shapes + clutter


_PLACERS = {"wall": _wall, "gap": _gap, "u_trap": _u_trap, "clutter": _clutter,
            "mixture": _mixture}


# ---------------------------------------------------------------------------------------------
# Free space
# ---------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=16)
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


@functools.lru_cache(maxsize=8)
def _office_near(clearance: float) -> np.ndarray:
    """The office map's cells within ``clearance`` metres of an occupied cell (a boolean
    array of the grid's shape), computed once per process (Euclidean distance transform)."""
    from scipy.ndimage import distance_transform_edt

    grid = _office()
    return distance_transform_edt(~grid.occupied) * grid.resolution < clearance


def _office_clear(points: np.ndarray, clearance: float) -> np.ndarray:
    """Whether each point (shape (k, 2), metres) lies in the office map and ``clearance``
    metres from every occupied cell."""
    grid, near = _office(), _office_near(clearance)
    pts = np.atleast_2d(points)
    row = np.floor((pts[:, 1] - grid.origin[1]) / grid.resolution).astype(int)
    col = np.floor((pts[:, 0] - grid.origin[0]) / grid.resolution).astype(int)
    inside = (row >= 0) & (col >= 0) & (row < near.shape[0]) & (col < near.shape[1])
    ok = np.zeros(len(pts), dtype=bool)
    ok[inside] = ~near[row[inside], col[inside]]
    return ok


@functools.lru_cache(maxsize=4)
def _office_free_cells(clearance: float) -> np.ndarray:
    """``(row, col)`` of the office map's cells ``clearance`` metres off every wall, at
    least 1.5 m inside the map's edges, shape (k, 2)."""
    grid = _office()
    free = ~_office_near(clearance)
    rows, cols = np.indices(free.shape)
    m = int(round(1.5 / grid.resolution))
    free &= (rows >= m) & (cols >= m) & (rows < free.shape[0] - m) & (cols < free.shape[1] - m)
    return np.column_stack(np.nonzero(free))


def _office_ray(start: np.ndarray, u: np.ndarray, length: float) -> np.ndarray:
    """Points every half cell along the ray ``start + s u``, ``0 <= s <= length`` (metres)."""
    s = np.arange(0.0, length + 1e-9, _office().resolution / 2)
    return start + s[:, None] * u


def _office_start_goal(rng, layout: str, clearance: float):
    """A start and goal in the office map, ``OFFICE_DISTANCE`` apart (metres), whose
    straight route is of the given layout (:func:`_office_route`).

    ``trap``: a start and goal drawn anywhere (most such pairs are in different rooms).
    ``clear`` and ``near_miss``: a start in free space, then a goal drawn among the points
    of 72 rays from it that the route reaches as that layout (uniformly over the points),
    since few random pairs see each other. ``None`` when there is no such point; the pair
    may also have a start or goal too near a wall: the caller checks and draws again.
    """
    grid = _office()
    if layout == "trap":
        return _start_goal(rng, grid.width, grid.height, OFFICE_DISTANCE)
    # the start: a cell a cell more than the path's clearance off the walls (so it is free)
    cells = _office_free_cells(max(clearance, _ROUTE_CLEARANCE[layout])
                               + grid.resolution)
    if len(cells) == 0:
        return None
    r, c = cells[rng.integers(len(cells))]
    start = (np.array(grid.origin, dtype=float)
             + (np.array([c, r]) + rng.uniform(0.0, 1.0, 2)) * grid.resolution)
    angles = rng.uniform(0.0, 2 * math.pi) + np.arange(72) * (2 * math.pi / 72)
    u = np.column_stack((np.cos(angles), np.sin(angles)))
    s = np.arange(0.0, OFFICE_DISTANCE[1] + 1e-9, grid.resolution / 2)
    pts = (start + s[None, :, None] * u[:, None, :]).reshape(-1, 2)  # 72 rays x len(s)
    shape = (len(angles), len(s))
    # a point is reached "clear" while the ray has stayed LINE_CLEARANCE off the walls,
    # "near_miss" while it has stayed off them but not that far
    wide = np.cumprod(_office_clear(pts, LINE_CLEARANCE).reshape(shape), axis=1).astype(bool)
    if layout == "clear":
        reached = wide
    else:
        free = _office_clear(pts, _ROUTE_CLEARANCE["near_miss"]).reshape(shape)
        reached = np.cumprod(free, axis=1).astype(bool) & ~wide
    fits = reached & _office_clear(pts, OFFICE_GOAL_CLEARANCE).reshape(shape)
    k, j = np.nonzero(fits & (s >= OFFICE_DISTANCE[0])[None, :])
    if k.size == 0:
        return None  # no such point from this start
    i = int(rng.integers(k.size))
    return start, pts.reshape(*shape, 2)[k[i], j[i]]


def _office_route(start: np.ndarray, goal: np.ndarray) -> str:
    """The layout of the straight route ``start -> goal`` in the office map: ``clear``
    (it stays :data:`LINE_CLEARANCE` metres off every wall: one room or the corridor),
    ``near_miss`` (it stays a cell off the walls but passes closer than that: through a
    door or by a corner) or ``trap`` (it crosses a wall)."""
    dist = float(np.hypot(*(goal - start)))
    pts = _office_ray(start, (goal - start) / dist, dist)
    if _office_clear(pts, LINE_CLEARANCE).all():
        return "clear"
    return "near_miss" if _office_clear(pts, _ROUTE_CLEARANCE["near_miss"]).all() else "trap"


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
        Its ``data`` is a valid scenario (start and goal free, ``clearance`` metres from any
        obstacle, at least ``ranges.distance[0]`` metres apart; the office's goal
        :data:`OFFICE_GOAL_CLEARANCE` metres off the walls), its ``params`` what was drawn,
        the layout included.

    Raises
    ------
    ValueError
        For an unknown family, or when :data:`MAX_TRIES` draws gave no free start and goal
        (the message names the family and the seed; e.g. a ``clearance`` no point has).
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
    office_layout = _layout(rng, OFFICE_LAYOUTS) if family == "office" else None
    for _ in range(MAX_TRIES):
        extra = {"eta": params["eta"]}  # the gap family sizes its gap to the gain
        if family == "office":
            pair = _office_start_goal(rng, office_layout, ranges.clearance)
            obstacles = []
            if pair is None:
                continue
            start, goal = pair
            free = (_is_clear_on_grid(grid, start, ranges.clearance)
                    and _is_clear_on_grid(grid, goal, max(ranges.clearance,
                                                          OFFICE_GOAL_CLEARANCE))
                    and _office_route(start, goal) == office_layout)
            extra["layout"] = office_layout
        else:
            start, goal = _start_goal(rng, MAP_SIZE, MAP_SIZE, ranges.distance)
            obstacles = [o for o in _PLACERS[family](rng, start, goal, extra)
                         if _overlaps_map(o)]  # a shape wholly outside is a scenario error
            free = bool(obstacles) and all(  # an obstacle on the map, start and goal clear
                _clearance(o, p) >= ranges.clearance for o in obstacles for p in (start, goal))
        if free:
            break
    else:
        raise ValueError(f"generate_world({family!r}, {seed}): no free start and goal in "
                         f"{MAX_TRIES} tries")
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
