"""Shortest paths on an occupancy grid, by scikit-image's minimum-cost path search.

The planner works on square cells of ``cell`` metres (0.1 m by default) laid over the map's
rectangle. A cell's **cost** is the price of crossing it per metre: 1 on free ground, more
where a response wants the path to hesitate (unobserved space, the band near a wall), and
``inf`` where it must never go (an obstacle). :func:`shortest_path` finds the cheapest
8-connected path between two points with :class:`skimage.graph.MCP_Geometric` (Dijkstra on the
cell graph, diagonal moves costing sqrt(2) times the mean of the two cells' costs): a
well-kept search, not a hand-written A*.

Used by :mod:`lmcore.responses.replan` (on the map the vehicle has seen), by the simulated
helper of :mod:`lmcore.responses.ask_human` and by the response benchmark's shortest path on
the true map (:mod:`lmcore.analysis.responses`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.ndimage import distance_transform_edt

__all__ = ["PlanGrid", "plan_grid", "mark_points", "inflate", "true_map_costs", "shortest_path",
           "path_length", "point_along"]


@dataclass(frozen=True)
class PlanGrid:
    """The planner's cells over a map rectangle.

    Attributes
    ----------
    origin : tuple of float
        ``(x, y)`` of the lower-left corner of cell ``[0, 0]``, metres.
    cell : float
        Cell side in metres.
    shape : tuple of int
        ``(rows, cols)``; row 0 at the bottom, as :class:`~lmcore.method.world.OccupancyGrid`.
    """

    origin: tuple
    cell: float
    shape: tuple

    def index(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, cols)`` of the cells holding points ``xy`` (shape (k, 2) or (2,)); may be
        out of range."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        col = np.floor((xy[:, 0] - self.origin[0]) / self.cell).astype(np.int64)
        row = np.floor((xy[:, 1] - self.origin[1]) / self.cell).astype(np.int64)
        return row, col

    def inside(self, row, col) -> np.ndarray:
        """Whether cells ``(row, col)`` lie on the grid."""
        return (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])

    def centres(self, row, col) -> np.ndarray:
        """Cell centres in metres, shape (k, 2)."""
        return np.column_stack([self.origin[0] + (np.asarray(col) + 0.5) * self.cell,
                                self.origin[1] + (np.asarray(row) + 0.5) * self.cell])


def plan_grid(extent, cell: float = 0.1) -> PlanGrid:
    """The planner's cells over ``extent = (xmin, xmax, ymin, ymax)`` (metres), ``cell`` m
    each (the last row and column may reach past the map)."""
    xmin, xmax, ymin, ymax = (float(v) for v in extent)
    if not cell > 0:
        raise ValueError(f"the planner's cell must be positive, got {cell}")
    cols = max(1, int(math.ceil((xmax - xmin) / cell - 1e-9)))
    rows = max(1, int(math.ceil((ymax - ymin) / cell - 1e-9)))
    return PlanGrid((xmin, ymin), float(cell), (rows, cols))


def mark_points(mask: np.ndarray, grid: PlanGrid, points) -> np.ndarray:
    """Set ``mask`` True in the cells holding ``points`` (shape (k, 2), metres; points off
    the grid are ignored). Returns ``mask``, changed in place."""
    row, col = grid.index(points)
    keep = grid.inside(row, col)
    mask[row[keep], col[keep]] = True
    return mask


def inflate(blocked: np.ndarray, cell: float, radius: float) -> np.ndarray:
    """Cells whose centre lies within ``radius`` metres of a blocked cell's centre (bool,
    the shape of ``blocked``; the blocked cells themselves included)."""
    if not blocked.any():
        return np.zeros_like(blocked)
    return distance_transform_edt(~blocked) * cell <= radius + 1e-9


def true_map_costs(occupancy, cell: float = 0.1, radius: float = 0.2) -> tuple[PlanGrid, np.ndarray]:
    """The planner's costs on the **true** map: ``inf`` in every cell that holds an occupied
    map cell's centre or lies within ``radius`` metres of one, 1 elsewhere.

    Parameters
    ----------
    occupancy : OccupancyGrid
        The world.
    cell : float
        Planner cell in metres.
    radius : float
        Clearance in metres (the robot's radius).

    Returns
    -------
    grid : PlanGrid
    costs : numpy.ndarray, shape grid.shape, float64
    """
    grid = plan_grid(occupancy.extent, cell)
    blocked = np.zeros(grid.shape, dtype=bool)
    rows, cols = np.nonzero(occupancy.occupied)
    if rows.size:
        centres = np.column_stack([
            occupancy.origin[0] + (cols + 0.5) * occupancy.resolution,
            occupancy.origin[1] + (rows + 0.5) * occupancy.resolution])
        mark_points(blocked, grid, centres)
    costs = np.where(inflate(blocked, cell, radius), np.inf, 1.0)
    return grid, costs


def shortest_path(grid: PlanGrid, costs: np.ndarray, start, goal) -> np.ndarray | None:
    """The cheapest 8-connected path from ``start`` to ``goal`` over ``costs``.

    Parameters
    ----------
    grid : PlanGrid
    costs : numpy.ndarray, shape grid.shape
        Cost per metre of each cell (``inf``: impassable).
    start, goal : array_like, shape (2,)
        Metres. A start in an impassable cell is allowed (a robot stalled by a wall stands
        in the inflated band): the path leaves it by the cheapest finite neighbour.

    Returns
    -------
    numpy.ndarray, shape (k, 2), or None
        Waypoints in metres: ``start``, the centres of the cells between, then ``goal``;
        None when no finite path exists or a point lies off the grid.
    """
    from skimage.graph import MCP_Geometric

    (r0,), (c0,) = grid.index(start)
    (r1,), (c1,) = grid.index(goal)
    if not (grid.inside(r0, c0) and grid.inside(r1, c1)):
        return None
    costs = np.array(costs, dtype=float)
    costs[r0, c0] = 1.0 if not np.isfinite(costs[r0, c0]) else costs[r0, c0]
    if not np.isfinite(costs[r1, c1]):
        return None
    # MCP takes negative or infinite costs as impassable; keep them infinite
    mcp = MCP_Geometric(costs, fully_connected=True)
    cumulative, _ = mcp.find_costs([(int(r0), int(c0))], [(int(r1), int(c1))])
    if not np.isfinite(cumulative[r1, c1]):
        return None
    cells = np.asarray(mcp.traceback((int(r1), int(c1))), dtype=np.int64).reshape(-1, 2)
    middle = grid.centres(cells[1:-1, 0], cells[1:-1, 1])
    return np.vstack([np.asarray(start, float).reshape(1, 2), middle,
                      np.asarray(goal, float).reshape(1, 2)])


def path_length(path) -> float:
    """Length of a polyline (shape (k, 2), metres), metres; 0 for fewer than 2 points."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


def point_along(path, distance: float) -> np.ndarray:
    """The point ``distance`` metres along a polyline from its first point (its last point
    when the polyline is shorter), shape (2,)."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(p) == 1 or distance <= 0:
        return p[0].copy()
    seg = np.hypot(*np.diff(p, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if distance >= cum[-1]:
        return p[-1].copy()
    i = int(np.searchsorted(cum, distance, side="right")) - 1
    f = (distance - cum[i]) / seg[i] if seg[i] > 0 else 0.0
    return p[i] + f * (p[i + 1] - p[i])
