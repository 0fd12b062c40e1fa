"""Re-plan on the map seen so far: a minimum-cost path, followed as APF sub-goals.

The paper names "re-plan an alternate trajectory" as what a warning of a local minimum is
for. This response does it with what the robot itself has seen, never the true map:

1. **The seen map** (:class:`SeenMap`). Square planner cells of ``cell`` metres (0.1 m by
   default) are laid over the map's rectangle (``context.grid.extent``: the size of the
   building is known, not what is in it). Every step two boolean layers grow from the scan:
   ``hit``, the cells that ever held a LiDAR return, and ``observed``, the cells some ray
   swept through, up to its return or, for a ray with no return, up to the sensor range
   ``rho0`` (that space is known to be free). Each ray is **walked column by column** along
   its major axis (row by row for a steep ray), marking in each column the cell where the
   ray crosses the column's middle (its first and last column: where it starts or ends, if
   not past the middle): an 8-connected digital line like Bresenham's, one cell per column,
   from the sensor's column to the column of the ray's end (:func:`observe_scan`, a numba
   kernel, and :func:`observe_scan_reference`, the same arithmetic in NumPy, equal to the
   bit). A cell that a ray only clips off a corner is not marked by that ray (the
   neighbouring rays usually mark it; if none does it costs ``unknown_cost`` instead of 1).
   Less than half the work of sampling every half cell: about 30 us a step for 181 rays
   of 3 m, 60 us for 8 m (``scripts/replan_cost.py``).
2. **The costs** (:func:`seen_costs`) when a plan is made: ``inf`` on the hit cells and on
   their 8 neighbours (one cell of dilation closes the diagonal gaps between the hits of a
   wall, so no path slips between two returns), ``band_cost`` (10) within ``inflation``
   metres (0.3 m) of a hit (the path keeps clear of walls where it can), ``unknown_cost``
   (2) on cells no ray has swept (unknown space may be crossed, at a price: the robot
   explores only when the seen free space offers nothing better) and 1 on observed free
   cells.
3. **The plan**: the cheapest 8-connected path from the robot to the goal on those costs
   (:func:`search`: scikit-image's ``MCP_Geometric``, Dijkstra on the cells, as in
   :func:`lmcore.responses.paths.shortest_path`), searched in the box of the seen cells, the
   robot and the goal with a margin of unknown cells around it. That is the cost of the
   path on the whole map: outside the box every cell costs ``unknown_cost``, and a detour
   out of it costs at least its shadow along the box's edge (the path may differ only
   between paths of equal cost).
4. **Following**: each step the path vertex nearest the robot (searched a little ahead of
   the last one, so the robot never jumps back along the path) is found, and the point
   ``lookahead`` metres further along the path (the *carrot*) gives the attraction's
   direction: ``X_g`` in eq. 1's ``F_att = xi (X_g - X)`` is replaced by the point on the
   ray from the robot through the carrot as far away as the rest of the path
   (``pull="remaining"``), so the sub-goal pulls as hard as a goal that far would. The
   carrot itself (``pull="carrot"``) pulls with only ``xi * lookahead``: against the
   repulsion of a wall a few metres away (which eq. 1 sums over every hit point) that is
   too weak, and the robot chatters where the plain APF stalled. Repulsion by the sensed
   points is unchanged, so the APF still keeps the robot off the walls. On the last
   ``lookahead`` metres of the path the target is the goal, pulling at least as hard as a
   goal ``lookahead`` away (``"carrot"``: the goal itself, ``Steer.target`` None). The step a
   new plan starts the stuck detector starts afresh (``Steer.fresh``: the attraction's jump
   to the carrot is not a reversal).
5. **Re-planning**: at the trigger's alarm and at every stall (within ``budget`` acts in
   all), and whenever a newly seen obstacle makes a cell of the rest of the path ``inf``.
   The last is limited: at most one such re-plan every ``replan_gap`` steps (a blocked
   path found sooner is re-planned when the gap has passed, if it is still blocked) and
   ``max_replans`` in one episode; they do not spend the budget. A stall within
   ``lookahead`` of the stall before means the field would not let the robot follow the
   path that close to the walls: each such stall in a row doubles the band's width for the
   next plan (up to ``rho0 / 2``; :meth:`ReplanResponse.inflation`).

When no path exists (the goal is walled off by what has been seen, or the robot is
enclosed) the event ``no_path`` is recorded and the vehicle falls back on eq. 1 towards the
goal; at a stall the response then declines (``act`` returns False), so **the episode ends
stuck**.

``events`` gets ``(t, "plan", {"path": [[x, y], ...], "ms": ..., "why": ...})`` for every
plan (``why``: ``"alarm"``, ``"stall"`` or ``"blocked"``), for drawing;
:meth:`ReplanResponse.summary` gives the number of planning calls and their times.

The numbers: on the bundled office map (20 x 15 m, a 3 m LiDAR) a plan takes about 5 ms and
the seen map's update about 25 us a step; on the 40 x 40 m ``u_trap`` with an 8 m LiDAR the
seen area is large and a plan takes 25-60 ms (``scripts/replan_cost.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from time import perf_counter

import numpy as np
from scipy.ndimage import binary_dilation

from lmcore.fastpath import Warmup, njit
from lmcore.method.simulator import StepRecord, Steer, WorldContext
from lmcore.responses import ResponseSpec
from lmcore.responses.base import ResponseBase
from lmcore.responses.paths import PlanGrid, inflate, path_length, plan_grid

__all__ = ["ReplanParams", "SCHEMA", "SPEC", "SeenMap", "observe_scan",
           "observe_scan_reference", "seen_costs", "search", "ReplanResponse"]


@dataclass(frozen=True)
class ReplanParams:
    """Parameters of the ``replan`` response (the JSON keys of its section).

    Attributes
    ----------
    cell : float
        Planner cell in metres.
    inflation : float
        Width in metres of the band around seen obstacles that costs ``band_cost``.
    band_cost : float
        Cost per metre in that band (free observed ground costs 1).
    unknown_cost : float
        Cost per metre of a cell no ray has swept.
    lookahead : float
        Distance in metres along the path from the robot's nearest path point to the
        carrot that replaces ``X_g``.
    budget : int
        Largest number of acts (the alarm and stalls) in one episode.
    replan_gap : int
        Fewest steps between a plan and a re-plan for a path that became blocked.
    max_replans : int
        Largest number of re-plans for a blocked path in one episode.
    pull : str
        How strongly the carrot attracts: ``"remaining"`` (default), towards the carrot as
        strongly as a goal as far away as the rest of the path (the target of eq. 1 is the
        point that far along the ray from the robot through the carrot), or ``"carrot"``,
        the carrot itself (``|F_att| = xi * lookahead``: weak against the repulsion of a
        near wall, see the module's notes).
    """

    cell: float = 0.1
    inflation: float = 0.3
    band_cost: float = 10.0
    unknown_cost: float = 2.0
    lookahead: float = 1.0
    budget: int = 20
    replan_gap: int = 10
    max_replans: int = 50
    pull: str = "remaining"


#: The JSON Schema of this response's parameters (``response.replan`` of a scenario file).
SCHEMA = {
    "description": "Re-plan on the map seen so far and follow the path as APF sub-goals.",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "cell": {"description": "Planner cell in metres.", "type": "number",
                 "minimum": 0.01, "maximum": 10},
        "inflation": {"description": "Band around seen obstacles, metres.", "type": "number",
                      "minimum": 0, "maximum": 10},
        "band_cost": {"description": "Cost per metre in the band (free ground: 1).",
                      "type": "number", "minimum": 1, "maximum": 1e6},
        "unknown_cost": {"description": "Cost per metre of unobserved cells.",
                         "type": "number", "minimum": 1, "maximum": 1e6},
        "lookahead": {"description": "Carrot distance along the path, metres.",
                      "type": "number", "exclusiveMinimum": 0, "maximum": 100},
        "budget": {"description": "Largest number of acts (alarm and stalls) per episode.",
                   "type": "integer", "minimum": 0, "maximum": 1000000},
        "replan_gap": {"description": "Fewest steps between re-plans of a blocked path.",
                       "type": "integer", "minimum": 1, "maximum": 1000000},
        "max_replans": {"description": "Largest number of re-plans of a blocked path per "
                                       "episode.",
                        "type": "integer", "minimum": 0, "maximum": 1000000},
        "pull": {"description": "The carrot's attraction: as strong as the rest of the path "
                                "(remaining) or the carrot itself (carrot).",
                 "enum": ["remaining", "carrot"]},
    },
}


# ============================================================================================
# The seen map
# ============================================================================================


@njit(cache=True, nogil=True)
def observe_scan(observed, hit, watch, after, ox, oy, cell, px, py, cos_a, sin_a, ranges,
                 sensor_range, points):
    """Add one scan to the seen map's layers (compiled; :func:`observe_scan_reference` is the
    same in NumPy, equal to the bit).

    Each ray is walked along its major axis one planner column (or row) at a time: in each
    column it crosses, the cell where it crosses the column's middle is marked (in its first
    and last column the middle is clamped to the ray's start and end), an 8-connected
    digital line from the sensor's column to the column of the ray's end.

    Parameters
    ----------
    observed, hit : numpy.ndarray of bool, shape (rows, cols)
        The layers (C-contiguous), changed in place.
    watch : numpy.ndarray of int64, shape (rows, cols)
        An index per cell (the path vertex in it), -1 for none.
    after : int
        Watched indices above this count.
    ox, oy, cell : float
        The planner grid's origin and cell, metres.
    px, py : float
        The sensor's position, metres.
    cos_a, sin_a : numpy.ndarray, shape (n_rays,)
        Cosine and sine of the world-frame ray angles.
    ranges : numpy.ndarray, shape (n_rays,)
        The ray ranges, metres (``inf``: no return, the ray swept ``sensor_range``).
    sensor_range : float
        ``rho0``, metres.
    points : numpy.ndarray, shape (k, 2)
        The hit points, metres.

    Returns
    -------
    bool
        Whether a cell newly marked ``hit`` has a watched cell of index above ``after``
        among itself and its 8 neighbours.
    """
    rows, cols = observed.shape
    flat = observed.reshape(rows * cols)  # a view: one index per store
    u0 = (px - ox) / cell
    v0 = (py - oy) / cell
    for k in range(cos_a.shape[0]):
        reach = ranges[k] if math.isfinite(ranges[k]) else sensor_range
        ex = cos_a[k]
        ey = sin_a[k]
        if abs(ex) >= abs(ey):  # x major: walk the columns (a = col, b = row)
            a0, b0, da, slope, n_a, n_b, step_a, step_b = (u0, v0, reach * ex / cell, ey / ex,
                                                           cols, rows, 1, cols)
        else:  # y major: walk the rows (a = row, b = col)
            a0, b0, da, slope, n_a, n_b, step_a, step_b = (v0, u0, reach * ey / cell, ex / ey,
                                                           rows, cols, cols, 1)
        a1 = a0 + da
        lo = min(a0, a1)
        hi = max(a0, a1)
        first = max(int(math.floor(lo)), 0)
        last = min(int(math.floor(hi)), n_a - 1)
        for a in range(first, last + 1):
            # the ray's cell in column a: where it crosses the column's middle (or its own
            # start or end, inside the column)
            at = min(max(float(a) + 0.5, lo), hi)
            b = int(math.floor(b0 + (at - a0) * slope))
            if 0 <= b < n_b:
                flat[a * step_a + b * step_b] = True
    blocked = False
    for k in range(points.shape[0]):
        c = int(math.floor((points[k, 0] - ox) / cell))
        r = int(math.floor((points[k, 1] - oy) / cell))
        if 0 <= r < rows and 0 <= c < cols and not hit[r, c]:
            hit[r, c] = True
            for r2 in range(max(r - 1, 0), min(r + 2, rows)):
                for c2 in range(max(c - 1, 0), min(c + 2, cols)):
                    if watch[r2, c2] > after:
                        blocked = True
    return blocked


def observe_scan_reference(observed, hit, watch, after, ox, oy, cell, px, py, cos_a, sin_a,
                           ranges, sensor_range, points) -> bool:
    """:func:`observe_scan` in NumPy: every ray's columns (or rows) at once (the readable
    version, and the one taken without numba)."""
    rows, cols = observed.shape
    u0 = (px - ox) / cell
    v0 = (py - oy) / cell
    reach = np.where(np.isfinite(ranges), ranges, sensor_range)
    x_major = np.abs(cos_a) >= np.abs(sin_a)
    a0 = np.where(x_major, u0, v0)
    b0 = np.where(x_major, v0, u0)
    with np.errstate(divide="ignore", invalid="ignore"):
        da = np.where(x_major, reach * cos_a / cell, reach * sin_a / cell)
        slope = np.where(x_major, sin_a / cos_a, cos_a / sin_a)
    n_a = np.where(x_major, cols, rows)
    n_b = np.where(x_major, rows, cols)
    a1 = a0 + da
    lo, hi = np.minimum(a0, a1), np.maximum(a0, a1)
    first = np.maximum(np.floor(lo).astype(np.int64), 0)
    last = np.minimum(np.floor(hi).astype(np.int64), n_a - 1)
    counts = np.maximum(last - first + 1, 0)
    ray = np.repeat(np.arange(len(counts)), counts)
    a = np.repeat(first, counts) + (np.arange(counts.sum())
                                    - np.repeat(np.cumsum(counts) - counts, counts))
    at = np.minimum(np.maximum(a.astype(float) + 0.5, lo[ray]), hi[ray])
    b = np.floor(b0[ray] + (at - a0[ray]) * slope[ray]).astype(np.int64)
    keep = (b >= 0) & (b < n_b[ray])
    xm = x_major[ray] & keep
    ym = ~x_major[ray] & keep
    observed[b[xm], a[xm]] = True
    observed[a[ym], b[ym]] = True
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    c = np.floor((pts[:, 0] - ox) / cell).astype(np.int64)
    r = np.floor((pts[:, 1] - oy) / cell).astype(np.int64)
    keep = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    r, c = r[keep], c[keep]
    new = ~hit[r, c]
    r, c = r[new], c[new]
    hit[r, c] = True
    if not r.size:
        return False
    padded = np.pad(watch, 1, constant_values=-1)
    near = np.stack([padded[r + 1 + dr, c + 1 + dc] for dr in (-1, 0, 1) for dc in (-1, 0, 1)])
    return bool((near > after).any())


#: The seen map's update: the NumPy version for the first calls (numba compiles on first use).
_OBSERVE_WARMUP = Warmup(200)


class SeenMap:
    """What the robot has seen, on the planner's cells.

    Parameters
    ----------
    extent : tuple of float
        ``(xmin, xmax, ymin, ymax)`` of the map rectangle, metres.
    cell : float
        Planner cell in metres.
    sensor_range : float
        ``rho0`` in metres: how far a ray with no return has swept.

    Attributes
    ----------
    grid : PlanGrid
        The cells.
    hit : numpy.ndarray of bool, shape grid.shape
        Cells that held a hit point of some scan.
    observed : numpy.ndarray of bool, shape grid.shape
        Cells some ray swept through (to its return, or to ``sensor_range``).
    watch : numpy.ndarray of int64, shape grid.shape
        The index of the watched path vertex in each cell, -1 for none (:meth:`set_watch`).
    """

    def __init__(self, extent, cell: float, sensor_range: float):
        self.grid: PlanGrid = plan_grid(extent, cell)
        self.range = float(sensor_range)
        self.hit = np.zeros(self.grid.shape, dtype=bool)
        self.observed = np.zeros(self.grid.shape, dtype=bool)
        self.watch = np.full(self.grid.shape, -1, dtype=np.int64)
        self._watched: tuple = (np.empty(0, np.int64), np.empty(0, np.int64))

    def set_watch(self, path) -> None:
        """Watch the cells of ``path`` (shape (k, 2), metres; vertex ``i`` in its cell gets
        index ``i``), or nothing (None)."""
        self.watch[self._watched] = -1
        if path is None:
            self._watched = (np.empty(0, np.int64), np.empty(0, np.int64))
            return
        row, col = self.grid.index(path)
        keep = self.grid.inside(row, col)
        self._watched = (row[keep], col[keep])
        self.watch[self._watched] = np.arange(len(row))[keep]

    def update(self, position, angles, ranges, points, after: int = -1,
               fast: bool | None = None) -> bool:
        """Add one scan.

        Parameters
        ----------
        position : array_like, shape (2,)
            The sensor's position, metres.
        angles, ranges : numpy.ndarray, shape (n_rays,)
            World-frame ray angles (radians) and ranges (metres, ``inf``: no return).
        points : numpy.ndarray, shape (k, 2)
            The hit points, metres.
        after : int
            Watched vertices above this index count for the return value.
        fast : bool, optional
            The compiled kernel (True) or the NumPy version (False); by default the NumPy
            version for the first calls of a process (:class:`lmcore.fastpath.Warmup`).

        Returns
        -------
        bool
            Whether a newly seen hit makes a watched cell of index above ``after`` (or a
            neighbour of one) an obstacle.
        """
        ranges = np.asarray(ranges, dtype=np.float64)
        angles = np.asarray(angles, dtype=np.float64)
        cos_a, sin_a = np.cos(angles), np.sin(angles)
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        if fast is None:
            fast = not _OBSERVE_WARMUP()
        function = observe_scan if fast else observe_scan_reference
        g = self.grid
        return bool(function(self.observed, self.hit, self.watch, int(after),
                             float(g.origin[0]), float(g.origin[1]), float(g.cell),
                             float(position[0]), float(position[1]), cos_a, sin_a, ranges,
                             self.range, pts))

    def blocked(self) -> np.ndarray:
        """The impassable cells: the hit cells and their 8 neighbours (bool, grid.shape)."""
        return binary_dilation(self.hit, structure=np.ones((3, 3), dtype=bool))


def seen_costs(seen: SeenMap, inflation: float = 0.3, band_cost: float = 10.0,
               unknown_cost: float = 2.0, window=None) -> np.ndarray:
    """The planner's costs per metre on the seen map.

    Parameters
    ----------
    seen : SeenMap
    inflation : float
        Band width in metres around hit cells (centre to centre) that costs ``band_cost``.
    band_cost, unknown_cost : float
        Costs per metre of the band and of unobserved cells; observed free cells cost 1.
    window : tuple of slice, optional
        Only these cells (rows, cols) of the grid.

    Returns
    -------
    numpy.ndarray, float64, shape grid.shape (or the window's)
        ``inf`` on :meth:`SeenMap.blocked` cells, ``band_cost`` in the band, ``unknown_cost``
        on unobserved cells, 1 elsewhere.
    """
    window = (slice(None), slice(None)) if window is None else window
    hit = seen.hit[window]
    costs = np.where(seen.observed[window], 1.0, float(unknown_cost))
    if hit.any():
        costs[inflate(hit, seen.grid.cell, inflation)] = float(band_cost)
        costs[binary_dilation(hit, structure=np.ones((3, 3), dtype=bool))] = np.inf
    return costs


def search(costs: np.ndarray, start, goal) -> np.ndarray | None:
    """The cheapest 8-connected chain of cells from ``start`` to ``goal`` over ``costs``:
    :func:`lmcore.responses.paths.shortest_path` on cell indices (so that a window of the
    planner grid finds the cells of the whole grid, with no rounding of an origin).

    Parameters
    ----------
    costs : numpy.ndarray, shape (rows, cols)
        Cost per metre of each cell (``inf``: impassable); the start cell counts 1 when it
        is impassable (a robot stalled in the band).
    start, goal : tuple of int
        ``(row, col)``.

    Returns
    -------
    numpy.ndarray of int64, shape (k, 2), or None
        The cells from start to goal, None when no finite path exists.
    """
    from skimage.graph import MCP_Geometric

    (r0, c0), (r1, c1) = (int(v) for v in start), (int(v) for v in goal)
    costs = np.array(costs, dtype=float)
    if not np.isfinite(costs[r0, c0]):
        costs[r0, c0] = 1.0
    if not np.isfinite(costs[r1, c1]):
        return None
    mcp = MCP_Geometric(costs, fully_connected=True)
    cumulative, _ = mcp.find_costs([(r0, c0)], [(r1, c1)])
    if not np.isfinite(cumulative[r1, c1]):
        return None
    return np.asarray(mcp.traceback((r1, c1)), dtype=np.int64).reshape(-1, 2)


# ============================================================================================
# The response
# ============================================================================================


class ReplanResponse(ResponseBase):
    """Plan a minimum-cost path on the seen map at the alarm and at stalls; follow it.

    Parameters
    ----------
    params : ReplanParams

    Attributes
    ----------
    seen : SeenMap or None
        The episode's seen map (after :meth:`reset`).
    path : numpy.ndarray, shape (k, 2), or None
        The path being followed, metres (None: none, eq. 1 towards the goal).
    plan_ms : list of float
        The time of every planning call, milliseconds.
    """

    name = "replan"

    def __init__(self, params: ReplanParams = ReplanParams()):
        super().__init__(params)
        self.seen: SeenMap | None = None
        self.path = None
        self.plan_ms: list = []
        self._clear()

    def _clear(self) -> None:
        self.path = None
        self._cum = None
        self._index = 0
        self._fresh = False
        self._planned_at = -(10 ** 9)
        self._pending = False
        self._blocked_replans = 0
        self._no_paths = 0
        self._widen = 0
        self._last_stall = None

    def reset(self, context: WorldContext) -> None:
        """Start an episode: an empty seen map over the map's rectangle."""
        super().reset(context)
        self.seen = SeenMap(context.grid.extent, self.params.cell, context.lidar.range)
        self.plan_ms = []
        self._clear()

    # ---------------------------------------------------------------------------- planning

    def inflation(self) -> float:
        """The band's width for the next plan, metres: ``inflation``, doubled for each stall
        in a row within ``lookahead`` of the one before (the field would not let the robot
        follow a path that close to the walls), at most ``rho0 / 2``."""
        p = self.params
        return min(p.inflation * 2.0 ** self._widen, max(p.inflation, self.seen.range / 2))

    def costs(self, window=None) -> np.ndarray:
        """The planner's costs on the seen map now (:func:`seen_costs` with the parameters
        and :meth:`inflation`), the map's edge counted as a wall: its outermost cells
        ``inf`` and the band along it (leaving the map ends the episode; the map's
        rectangle is known, not read from what the sensor saw)."""
        p = self.params
        inflation = self.inflation()
        costs = seen_costs(self.seen, inflation, p.band_cost, p.unknown_cost, window)
        rows, cols = (slice(None), slice(None)) if window is None else window
        n_rows, n_cols = self.seen.grid.shape
        r = np.arange(n_rows)[rows]
        c = np.arange(n_cols)[cols]
        cell = self.seen.grid.cell
        # distance in cells from the edge, centre to the outermost cells' centres
        to_edge = np.minimum.outer(np.minimum(r, n_rows - 1 - r), np.minimum(c, n_cols - 1 - c))
        band = (to_edge * cell <= inflation + 1e-9) & np.isfinite(costs)
        costs[band] = np.maximum(costs[band], p.band_cost)
        costs[to_edge == 0] = np.inf
        return costs

    def window(self, position) -> tuple[slice, slice]:
        """The cells a plan from ``position`` searches: the box of the seen cells, the robot
        and the goal, with a margin of ``inflation / cell + 2`` cells (clipped to the map)."""
        g = self.seen.grid
        rows_seen = np.flatnonzero(self.seen.observed.any(axis=1) | self.seen.hit.any(axis=1))
        cols_seen = np.flatnonzero(self.seen.observed.any(axis=0) | self.seen.hit.any(axis=0))
        row, col = g.index(np.vstack([np.asarray(position, float).reshape(1, 2),
                                      self.goal.reshape(1, 2)]))
        r = np.concatenate([row, rows_seen[[0, -1]] if rows_seen.size else row])
        c = np.concatenate([col, cols_seen[[0, -1]] if cols_seen.size else col])
        margin = int(math.ceil(self.inflation() / g.cell)) + 2
        r0, r1 = max(int(r.min()) - margin, 0), min(int(r.max()) + margin + 1, g.shape[0])
        c0, c1 = max(int(c.min()) - margin, 0), min(int(c.max()) + margin + 1, g.shape[1])
        return slice(r0, r1), slice(c0, c1)

    def plan(self, t: int, position, why: str) -> bool:
        """Plan from ``position`` to the goal on the seen map and follow the path from now.

        Parameters
        ----------
        t : int
            The time step (for the event).
        position : array_like, shape (2,)
            Metres.
        why : str
            ``"alarm"``, ``"stall"`` or ``"blocked"``.

        Returns
        -------
        bool
            Whether a path was found (else ``no_path`` is recorded and the plan dropped).
        """
        start = perf_counter()
        g = self.seen.grid
        rows, cols = self.window(position)
        costs = self.costs((rows, cols))
        ends = np.vstack([np.asarray(position, float).reshape(1, 2), self.goal.reshape(1, 2)])
        row, col = g.index(ends)  # the full grid's cells, then the window's
        path = None
        if g.inside(row, col).all():
            (r0, r1), (c0, c1) = row - rows.start, col - cols.start
            if not np.isfinite(costs[r1, c1]) and not self.seen.hit[row[1], col[1]]:
                costs[r1, c1] = self.params.band_cost  # a goal beside a wall: reachable
            cells = search(costs, (r0, c0), (r1, c1))
            if cells is not None:
                middle = g.centres(cells[1:-1, 0] + rows.start, cells[1:-1, 1] + cols.start)
                path = np.vstack([ends[:1], middle, ends[1:]])
        ms = (perf_counter() - start) * 1e3
        self.plan_ms.append(ms)
        self._planned_at = t
        self._pending = False
        if path is None:
            self._no_paths += 1
            self.events.append((t, "no_path", {"why": why, "ms": ms}))
            self.path, self._cum = None, None
            self.seen.set_watch(None)
            return False
        self.events.append((t, "plan", {"path": path.tolist(), "ms": ms, "why": why,
                                        "length": path_length(path)}))
        self.path = path
        self._cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        self._index = 0
        self._fresh = True
        self.seen.set_watch(path[:-1])  # the goal's cell may be one forced open
        return True

    def act(self, record: StepRecord, why: str) -> bool:
        """Plan from ``record.position``; followed from the next step. False (declined) when
        there is no path."""
        if why == "stall":
            here = np.asarray(record.position, dtype=float)
            near = (self._last_stall is not None
                    and math.hypot(*(here - self._last_stall)) <= self.params.lookahead)
            self._widen = self._widen + 1 if near else 0
            self._last_stall = here
        return self.plan(record.t, record.position, why)

    def path_blocked(self) -> bool:
        """Whether a vertex of the rest of the path (after the robot's nearest, before the
        goal) lies in an impassable cell of the seen map."""
        if self.path is None:
            return False
        g = self.seen.grid
        row, col = g.index(self.path[self._index + 1:-1])
        keep = g.inside(row, col)
        row, col = row[keep], col[keep]
        padded = np.pad(self.seen.hit, 1)
        return bool(any(padded[row + 1 + dr, col + 1 + dc].any()
                        for dr in (-1, 0, 1) for dc in (-1, 0, 1)))

    # ---------------------------------------------------------------------------- steering

    def steer(self, t: int, position: np.ndarray, heading: float, angles: np.ndarray,
              ranges: np.ndarray, points: np.ndarray) -> Steer | None:
        """Add the scan to the seen map; re-plan a blocked path; the carrot as the target.

        Parameters
        ----------
        t : int
            Time step.
        position : numpy.ndarray, shape (2,)
            ``X(t)``, metres.
        heading : float
            Radians.
        angles, ranges : numpy.ndarray, shape (n_rays,)
            The scan (radians, metres).
        points : numpy.ndarray, shape (k, 2)
            ``S(t)``, metres.

        Returns
        -------
        Steer or None
            ``Steer(target=carrot)`` while a path is followed (``fresh`` on a plan's first
            step), None otherwise.
        """
        after = self._index if self.path is not None else 2 ** 62
        if self.seen.update(position, angles, ranges, points, after):
            self._pending = True
        p = self.params
        if (self._pending and self.path is not None and t - self._planned_at >= p.replan_gap
                and self._blocked_replans < p.max_replans):
            if self.path_blocked():
                self._blocked_replans += 1
                if not self.plan(t, position, "blocked"):
                    return Steer(fresh=True)  # no path: towards the goal, afresh
            self._pending = False
        if self.path is None:
            return None
        return self._follow(position)

    def _follow(self, position) -> Steer | None:
        """The step's target: towards the carrot ``lookahead`` metres along the path from its
        vertex nearest ``position`` (see the module's notes on ``pull``); on the last
        ``lookahead`` metres, the goal (None with ``pull="carrot"``)."""
        p, cum, i = self.path, self._cum, self._index
        look = self.params.lookahead
        hi = int(np.searchsorted(cum, cum[i] + 2.0 * look + 0.5, side="right"))
        d = np.hypot(p[i:hi, 0] - position[0], p[i:hi, 1] - position[1])
        i = self._index = i + int(np.argmin(d))
        fresh, self._fresh = self._fresh, False
        s = cum[i] + look
        x, y = float(position[0]), float(position[1])
        if s >= cum[-1]:
            # the last stretch: the goal, pulling (for "remaining") at least as hard as a
            # goal ``lookahead`` away, so that a wall within rho0 behind the goal does not
            # hold the robot off it
            gx, gy = float(self.goal[0]), float(self.goal[1])
            to_goal = math.hypot(gx - x, gy - y)
            if self.params.pull == "remaining" and 0.0 < to_goal < look:
                scale = look / to_goal
                return Steer(target=(x + scale * (gx - x), y + scale * (gy - y)), fresh=fresh)
            return Steer(fresh=True) if fresh else None
        cx, cy = float(np.interp(s, cum, p[:, 0])), float(np.interp(s, cum, p[:, 1]))
        if self.params.pull == "remaining":
            to_carrot = math.hypot(cx - x, cy - y)
            remaining = cum[-1] - cum[i] + math.hypot(p[i, 0] - x, p[i, 1] - y)
            if to_carrot > 0.0:
                scale = remaining / to_carrot
                cx, cy = x + scale * (cx - x), y + scale * (cy - y)
        return Steer(target=(cx, cy), fresh=fresh)

    def summary(self) -> dict:
        """The episode's planning: ``replans`` (planning calls), ``blocked_replans``,
        ``no_path`` (calls without a path), ``replan_ms`` (each call's time, ms) and
        ``replan_ms_max``."""
        return {"replans": len(self.plan_ms), "blocked_replans": self._blocked_replans,
                "no_path": self._no_paths, "replan_ms": [float(v) for v in self.plan_ms],
                "replan_ms_max": float(max(self.plan_ms)) if self.plan_ms else 0.0}


SPEC = ResponseSpec("replan", "Re-plan on the seen map", "#2ca02c", ReplanParams, SCHEMA,
                    lambda p: ReplanResponse(p), trigger="hazard")
