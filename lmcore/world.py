"""The world: obstacle shapes, the occupancy grid, rasterisation and ROS maps (method.md section 1).

Coordinates are the world frame of ``docs/architecture.md``: x to the right, y up, metres.
An :class:`OccupancyGrid` stores ``occupied[row, col]`` with row 0 at the **bottom**; cell
``[row, col]`` covers ``[ox + col*res, ox + (col+1)*res) x [oy + row*res, oy + (row+1)*res)``.

Obstacles are small frozen dataclasses (:class:`Rectangle`, :class:`Circle`, :class:`Polygon`,
:class:`Segment`) with the JSON form of the scenario files (``contracts.md``).
:func:`rasterize` burns them into a grid; :func:`load_ros_map` / :func:`save_ros_map` read and
write ROS ``map_server`` maps (a YAML file next to a PGM or PNG image).

Example
-------
>>> grid = rasterize(empty_grid(10.0, 5.0), [Rectangle((4.0, 1.0), (5.0, 4.0))])
>>> grid.shape, bool(grid.is_occupied((4.5, 2.0))), bool(grid.is_occupied((3.0, 2.0)))
((100, 200), True, False)
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Iterable

import numpy as np
from PIL import Image, UnidentifiedImageError
import yaml

from .files import read_regular_text, write_atomically
from .limits import MAX_MAP_YAML_BYTES

__all__ = [
    "Rectangle",
    "Circle",
    "Polygon",
    "Segment",
    "Obstacle",
    "obstacle_from_dict",
    "obstacle_to_dict",
    "OccupancyGrid",
    "empty_grid",
    "rasterize",
    "MapError",
    "load_ros_map",
    "save_ros_map",
]

# A point closer than this fraction of a cell to a cell boundary counts as lying on it.
# Without it 0.15 m at 0.05 m/cell would fall in cell 2 (0.15/0.05 = 2.9999999999999996).
EDGE_TOL = 1e-9

# Grey values written by save_ros_map: the ones ROS map_saver writes for occupied / free.
PGM_OCCUPIED = 0
PGM_FREE = 254


# ----------------------------------------------------------------------------------------------
# Obstacle shapes
# ----------------------------------------------------------------------------------------------


def _as_point(value, what: str) -> tuple[float, float]:
    """Return ``value`` as a finite ``(x, y)`` tuple of floats, or raise ValueError."""
    try:
        x, y = value
        point = (float(x), float(y))
    except (TypeError, ValueError):
        raise ValueError(f"{what}: expected a point [x, y], got {value!r}") from None
    if not all(math.isfinite(v) for v in point):
        raise ValueError(f"{what}: coordinates must be finite (got {value!r})")
    return point


def _as_number(value, what: str) -> float:
    """Return ``value`` as a finite float, or raise ValueError."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{what}: must be finite (got {value!r})")
    return number


@dataclass(frozen=True)
class Rectangle:
    """An axis-aligned rectangle ``[min_x, max_x] x [min_y, max_y]`` (edges included).

    Parameters
    ----------
    min : tuple of float
        Lower-left corner ``(x, y)`` in metres.
    max : tuple of float
        Upper-right corner ``(x, y)`` in metres; each coordinate ``>=`` the one of ``min``
        (a zero-width rectangle is a line, which :func:`rasterize` still draws).
    """

    min: tuple[float, float]
    max: tuple[float, float]

    def __post_init__(self):
        # Frozen dataclass: normalise through object.__setattr__ so equality is by value.
        object.__setattr__(self, "min", _as_point(self.min, "rectangle min"))
        object.__setattr__(self, "max", _as_point(self.max, "rectangle max"))
        if self.min[0] > self.max[0] or self.min[1] > self.max[1]:
            raise ValueError(f"rectangle: min {self.min} must be <= max {self.max}")

    def contains(self, x, y) -> np.ndarray:
        """Whether the points ``(x, y)`` lie inside the rectangle (edges included).

        Parameters
        ----------
        x, y : array_like of float
            Coordinates in metres, broadcastable to a common shape.

        Returns
        -------
        ndarray of bool
            The broadcast shape of ``x`` and ``y``.
        """
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        return (x >= self.min[0]) & (x <= self.max[0]) & (y >= self.min[1]) & (y <= self.max[1])

    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box ``(xmin, ymin, xmax, ymax)`` in metres."""
        return (self.min[0], self.min[1], self.max[0], self.max[1])

    def defining_points(self) -> np.ndarray:
        """The four corners, shape (4, 2), in metres."""
        (x0, y0), (x1, y1) = self.min, self.max
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


@dataclass(frozen=True)
class Circle:
    """A disc of radius ``radius`` around ``center`` (boundary included).

    Parameters
    ----------
    center : tuple of float
        Centre ``(x, y)`` in metres.
    radius : float
        Radius in metres, ``> 0``.
    """

    center: tuple[float, float]
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "center", _as_point(self.center, "circle center"))
        object.__setattr__(self, "radius", _as_number(self.radius, "circle radius"))
        if self.radius <= 0:
            raise ValueError(f"circle radius: must be > 0 (got {self.radius})")

    def contains(self, x, y) -> np.ndarray:
        """Whether the points ``(x, y)`` lie in the disc; arrays broadcast, bool array out."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        cx, cy = self.center
        return (x - cx) ** 2 + (y - cy) ** 2 <= self.radius**2

    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box ``(xmin, ymin, xmax, ymax)`` in metres."""
        (cx, cy), r = self.center, self.radius
        return (cx - r, cy - r, cx + r, cy + r)

    def defining_points(self) -> np.ndarray:
        """The centre, shape (1, 2), in metres."""
        return np.array([self.center])


@dataclass(frozen=True)
class Polygon:
    """A simple or self-intersecting polygon, filled by the even-odd rule.

    Parameters
    ----------
    points : tuple of (float, float)
        At least three vertices ``(x, y)`` in metres, in either orientation; the polygon is
        closed from the last vertex back to the first.
    """

    points: tuple[tuple[float, float], ...]

    def __post_init__(self):
        try:
            raw = list(self.points)
        except TypeError:
            raise ValueError(f"polygon points: expected a list of points, got {self.points!r}") from None
        points = tuple(_as_point(p, f"polygon points[{i}]") for i, p in enumerate(raw))
        if len(points) < 3:
            raise ValueError(f"polygon points: need at least 3 vertices (got {len(points)})")
        object.__setattr__(self, "points", points)

    def contains(self, x, y) -> np.ndarray:
        """Whether the points ``(x, y)`` lie inside, by the even-odd (crossing number) rule.

        A horizontal ray from each point to ``+x`` crosses the boundary an odd number of
        times exactly when the point is inside. Points on the boundary may go either way.

        Parameters
        ----------
        x, y : array_like of float
            Coordinates in metres, broadcastable to a common shape.

        Returns
        -------
        ndarray of bool
            The broadcast shape of ``x`` and ``y``.
        """
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        inside = np.zeros(x.shape, dtype=bool)
        for (x1, y1), (x2, y2) in zip(self.points, self.points[1:] + self.points[:1]):
            if y1 == y2:
                continue  # a horizontal edge is never crossed by a horizontal ray
            # The half-open test (y1 > y) != (y2 > y) counts a vertex on the ray once.
            straddles = (y1 > y) != (y2 > y)
            x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            inside ^= straddles & (x < x_cross)
        return inside

    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box ``(xmin, ymin, xmax, ymax)`` in metres."""
        xs, ys = zip(*self.points)
        return (min(xs), min(ys), max(xs), max(ys))

    def defining_points(self) -> np.ndarray:
        """The vertices, shape (n, 2), in metres."""
        return np.array(self.points)


@dataclass(frozen=True)
class Segment:
    """A thick line segment: the points within ``thickness/2`` of the segment ``start -> end``.

    Parameters
    ----------
    start, end : tuple of float
        End points ``(x, y)`` of the centre line in metres (JSON keys ``"from"`` / ``"to"``).
    thickness : float
        Full thickness in metres, ``>= 0``. A segment thinner than a cell is still drawn by
        :func:`rasterize` as the line of cells its centre line passes through.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float

    def __post_init__(self):
        object.__setattr__(self, "start", _as_point(self.start, "segment from"))
        object.__setattr__(self, "end", _as_point(self.end, "segment to"))
        object.__setattr__(self, "thickness", _as_number(self.thickness, "segment thickness"))
        if self.thickness < 0:
            raise ValueError(f"segment thickness: must be >= 0 (got {self.thickness})")

    def distance(self, x, y) -> np.ndarray:
        """Euclidean distance in metres from the points ``(x, y)`` to the centre line."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        (sx, sy), (ex, ey) = self.start, self.end
        dx, dy = ex - sx, ey - sy
        length2 = dx * dx + dy * dy
        if length2 == 0.0:
            t = 0.0  # degenerate segment: the distance to its single point
        else:
            # Parameter of the closest point on the infinite line, clamped to the segment.
            t = np.clip(((x - sx) * dx + (y - sy) * dy) / length2, 0.0, 1.0)
        return np.hypot(x - (sx + t * dx), y - (sy + t * dy))

    def contains(self, x, y) -> np.ndarray:
        """Whether the points ``(x, y)`` lie within ``thickness/2`` of the centre line."""
        return self.distance(x, y) <= self.thickness / 2

    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box ``(xmin, ymin, xmax, ymax)`` in metres, thickness included."""
        half = self.thickness / 2
        (sx, sy), (ex, ey) = self.start, self.end
        return (min(sx, ex) - half, min(sy, ey) - half, max(sx, ex) + half, max(sy, ey) + half)

    def defining_points(self) -> np.ndarray:
        """The two end points of the centre line, shape (2, 2), in metres."""
        return np.array([self.start, self.end])


Obstacle = Rectangle | Circle | Polygon | Segment

# JSON keys of each obstacle type, "type" included: unknown keys are an error, not ignored.
_OBSTACLE_KEYS = {
    "rectangle": {"type", "min", "max"},
    "circle": {"type", "center", "radius"},
    "polygon": {"type", "points"},
    "segment": {"type", "from", "to", "thickness"},
}


def obstacle_from_dict(d: dict) -> Obstacle:
    """Build an obstacle from its scenario JSON form (``contracts.md``).

    Parameters
    ----------
    d : dict
        ``{"type": "rectangle", "min": [x, y], "max": [x, y]}``,
        ``{"type": "circle", "center": [x, y], "radius": r}``,
        ``{"type": "polygon", "points": [[x, y], ...]}`` or
        ``{"type": "segment", "from": [x, y], "to": [x, y], "thickness": t}``; metres.

    Returns
    -------
    Obstacle

    Raises
    ------
    KeyError
        A required key is missing.
    ValueError
        Unknown type or key, or a bad value (the scenario module validates with its JSON
        Schema first, so these messages are a last line of defence).
    """
    kind = d["type"]
    if kind not in _OBSTACLE_KEYS:
        raise ValueError(f"unknown obstacle type {kind!r} (expected one of {sorted(_OBSTACLE_KEYS)})")
    unknown = set(d) - _OBSTACLE_KEYS[kind]
    if unknown:
        raise ValueError(f"{kind}: unknown key(s) {sorted(unknown)}")
    if kind == "rectangle":
        return Rectangle(d["min"], d["max"])
    if kind == "circle":
        return Circle(d["center"], d["radius"])
    if kind == "polygon":
        return Polygon(d["points"])
    return Segment(d["from"], d["to"], d["thickness"])


def obstacle_to_dict(o: Obstacle) -> dict:
    """The scenario JSON form of an obstacle; the inverse of :func:`obstacle_from_dict`.

    Coordinates come out as lists of floats, so ``obstacle_to_dict(obstacle_from_dict(d)) == d``.
    """
    if isinstance(o, Rectangle):
        return {"type": "rectangle", "min": list(o.min), "max": list(o.max)}
    if isinstance(o, Circle):
        return {"type": "circle", "center": list(o.center), "radius": o.radius}
    if isinstance(o, Polygon):
        return {"type": "polygon", "points": [list(p) for p in o.points]}
    if isinstance(o, Segment):
        return {"type": "segment", "from": list(o.start), "to": list(o.end), "thickness": o.thickness}
    raise TypeError(f"not an obstacle: {o!r}")


# ----------------------------------------------------------------------------------------------
# The occupancy grid
# ----------------------------------------------------------------------------------------------


@dataclass(eq=False)
class OccupancyGrid:
    """A 2-D occupancy grid in the world frame (row 0 at the bottom).

    Cell ``[row, col]`` covers ``[ox + col*res, ox + (col+1)*res) x [oy + row*res, oy + (row+1)*res)``.
    Outside the map rectangle the world is free and unobserved (method.md section 1).

    Parameters
    ----------
    occupied : ndarray of bool, shape (rows, cols)
        ``True`` where a cell is occupied. Stored C-contiguous (the ray caster reads it
        directly); a contiguous bool array is kept as is, not copied.
    resolution : float
        Cell size in metres per cell, ``> 0``.
    origin : tuple of float
        World ``(x, y)`` in metres of the lower-left corner of cell ``[0, 0]``.

    Notes
    -----
    Two grids compare equal when their arrays, resolutions and origins are equal.
    """

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float] = field(default=(0.0, 0.0))

    def __post_init__(self):
        occupied = np.asarray(self.occupied)
        if occupied.dtype != np.bool_:
            raise ValueError(
                f"OccupancyGrid: occupied must be a bool array (got dtype {occupied.dtype}); "
                "convert with `array != 0`"
            )
        if occupied.ndim != 2 or occupied.size == 0:
            raise ValueError(
                "OccupancyGrid: occupied must be a non-empty 2-D array (rows, cols), "
                f"got shape {occupied.shape}"
            )
        self.occupied = np.ascontiguousarray(occupied)
        try:
            self.resolution = float(self.resolution)
        except (TypeError, ValueError):
            raise ValueError(
                f"OccupancyGrid: resolution must be a number (got {self.resolution!r})"
            ) from None
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"OccupancyGrid: resolution must be > 0 m/cell (got {self.resolution})")
        self.origin = _as_point(self.origin, "OccupancyGrid: origin")

    # -- size ---------------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the grid."""
        return self.occupied.shape

    @property
    def width(self) -> float:
        """Width of the map in metres (``cols * resolution``)."""
        return self.occupied.shape[1] * self.resolution

    @property
    def height(self) -> float:
        """Height of the map in metres (``rows * resolution``)."""
        return self.occupied.shape[0] * self.resolution

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` in metres: the ``extent`` of matplotlib's ``imshow``
        (with ``origin="lower"``)."""
        ox, oy = self.origin
        return (ox, ox + self.width, oy, oy + self.height)

    # -- queries ------------------------------------------------------------------------------

    def cell_of(self, xy):
        """The cell ``(row, col)`` holding each point, by flooring; may be out of range.

        Parameters
        ----------
        xy : array_like of float, shape (2,) or (..., 2)
            World points ``(x, y)`` in metres.

        Returns
        -------
        row, col : int or ndarray of int, shape (...)
            Python ints for a single point. A point within ``EDGE_TOL`` cells below a cell
            boundary is put in the upper cell, so decimal coordinates behave as written.
        """
        xy = np.asarray(xy, dtype=float)
        if xy.shape[-1:] != (2,):
            raise ValueError(f"cell_of: expected points of shape (..., 2), got shape {xy.shape}")
        ox, oy = self.origin
        col = np.floor((xy[..., 0] - ox) / self.resolution + EDGE_TOL).astype(np.intp)
        row = np.floor((xy[..., 1] - oy) / self.resolution + EDGE_TOL).astype(np.intp)
        if xy.ndim == 1:
            return int(row), int(col)
        return row, col

    def _locate(self, xy):
        """``(row, col, inside)``: the cell of each point and whether it is on the map."""
        row, col = self.cell_of(xy)
        rows, cols = self.shape
        return row, col, (row >= 0) & (row < rows) & (col >= 0) & (col < cols)

    def contains(self, xy):
        """Whether each point lies inside the map rectangle (lower/left edges in, upper/right out).

        Parameters
        ----------
        xy : array_like of float, shape (2,) or (..., 2)
            World points in metres.

        Returns
        -------
        bool or ndarray of bool, shape (...)
        """
        _, _, inside = self._locate(xy)
        return bool(inside) if np.ndim(inside) == 0 else inside

    def is_occupied(self, xy):
        """Whether each point lies in an occupied cell; points outside the map are free.

        Parameters
        ----------
        xy : array_like of float, shape (2,) or (..., 2)
            World points in metres.

        Returns
        -------
        bool or ndarray of bool, shape (...)
        """
        row, col, inside = self._locate(xy)
        if np.ndim(inside) == 0:
            return bool(inside) and bool(self.occupied[row, col])
        result = np.zeros(np.shape(inside), dtype=bool)
        result[inside] = self.occupied[row[inside], col[inside]]
        return result

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates of every cell centre.

        Returns
        -------
        X, Y : ndarray of float, shape (rows, cols)
            ``X[row, col] = ox + (col + 0.5) * res``, ``Y[row, col] = oy + (row + 0.5) * res``.
        """
        rows, cols = self.shape
        ox, oy = self.origin
        xs = ox + (np.arange(cols) + 0.5) * self.resolution
        ys = oy + (np.arange(rows) + 0.5) * self.resolution
        return np.meshgrid(xs, ys)

    def copy(self) -> OccupancyGrid:
        """A grid with its own copy of ``occupied``."""
        return OccupancyGrid(self.occupied.copy(), self.resolution, self.origin)

    def __eq__(self, other):
        if not isinstance(other, OccupancyGrid):
            return NotImplemented
        return (
            self.shape == other.shape
            and self.resolution == other.resolution
            and self.origin == other.origin
            and bool(np.array_equal(self.occupied, other.occupied))
        )

    __hash__ = None  # mutable array inside: not hashable

    def __repr__(self):
        return (
            f"OccupancyGrid(shape={self.shape}, resolution={self.resolution}, origin={self.origin}, "
            f"occupied_cells={int(self.occupied.sum())})"
        )


def empty_grid(width: float, height: float, resolution: float = 0.05, origin=(0.0, 0.0)) -> OccupancyGrid:
    """A free grid covering at least ``width x height`` metres.

    Parameters
    ----------
    width, height : float
        Size of the map in metres, ``> 0``.
    resolution : float, default 0.05
        Cell size in metres.
    origin : tuple of float, default (0, 0)
        World ``(x, y)`` of the lower-left corner in metres.

    Returns
    -------
    OccupancyGrid
        ``rows = ceil(height/resolution)``, ``cols = ceil(width/resolution)``, each with a
        tolerance of ``1e-9`` cells so that a size that is a multiple of the resolution gives
        exactly that many cells (40 m at 0.05 m: 800 cells, though 40/0.05 is not exact in
        floating point). A size that is not a multiple is rounded up, so every point the
        caller asked for is on the map.
    """
    resolution = _as_number(resolution, "empty_grid: resolution")
    if resolution <= 0:
        raise ValueError(f"empty_grid: resolution must be > 0 (got {resolution})")
    sizes = []
    for name, size in (("height", height), ("width", width)):
        size = _as_number(size, f"empty_grid: {name}")
        if size <= 0:
            raise ValueError(f"empty_grid: {name} must be > 0 m (got {size})")
        sizes.append(max(1, math.ceil(size / resolution - EDGE_TOL)))
    return OccupancyGrid(np.zeros(sizes, dtype=bool), resolution, origin)


# ----------------------------------------------------------------------------------------------
# Rasterisation
# ----------------------------------------------------------------------------------------------


def _cell_span(lo: float, hi: float, start: float, res: float) -> tuple[int, int]:
    """Indices ``(first, last)`` of the cells overlapping ``[lo, hi]`` along one axis.

    ``hi`` is "clipped inside": a bound on a cell boundary gives the cell below it, not the
    empty-overlap cell above. May be out of the grid's range.
    """
    first = math.floor((lo - start) / res + EDGE_TOL)
    last = math.ceil((hi - start) / res - EDGE_TOL) - 1
    return first, max(first, last)


def _fill_centres(occupied: np.ndarray, grid: OccupancyGrid, shape: Obstacle) -> None:
    """Mark the cells whose centre lies in ``shape``, testing only its bounding box."""
    rows, cols = occupied.shape
    res, (ox, oy) = grid.resolution, grid.origin
    xmin, ymin, xmax, ymax = shape.bounds()
    # Cells whose centre ox + (c + 0.5) res can lie in [xmin, xmax], one spare each side.
    c0 = max(0, math.floor((xmin - ox) / res - 0.5) - 1)
    c1 = min(cols, math.ceil((xmax - ox) / res - 0.5) + 2)
    r0 = max(0, math.floor((ymin - oy) / res - 0.5) - 1)
    r1 = min(rows, math.ceil((ymax - oy) / res - 0.5) + 2)
    if c0 >= c1 or r0 >= r1:
        return  # entirely outside the map
    xs = ox + (np.arange(c0, c1) + 0.5) * res
    ys = oy + (np.arange(r0, r1) + 0.5) * res
    occupied[r0:r1, c0:c1] |= shape.contains(xs[np.newaxis, :], ys[:, np.newaxis])


def _mark_cells(occupied: np.ndarray, row, col) -> None:
    """Mark the cells ``(row, col)`` that are on the grid; the others are clipped away."""
    row, col = np.atleast_1d(row), np.atleast_1d(col)
    rows, cols = occupied.shape
    on_map = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    occupied[row[on_map], col[on_map]] = True


def _centre_line(start, end, res: float) -> np.ndarray:
    """Points along ``start -> end`` every ``res/4`` at most, both ends included; shape (n, 2).

    Consecutive samples are less than a cell apart, so their cells form an 8-connected line.
    """
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    n = max(2, math.ceil(np.hypot(*(end - start)) / (res / 4)) + 1)
    return start + np.linspace(0.0, 1.0, n)[:, np.newaxis] * (end - start)


def _clip_segment(start, end, grid: OccupancyGrid):
    """The part of ``start -> end`` within the map grown by one cell (Liang-Barsky), as
    ``(start, end)``, or None when the segment misses it."""
    (x0, y0), (x1, y1) = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    xmin, xmax, ymin, ymax = grid.extent
    pad = grid.resolution
    if xmin - pad <= min(x0, x1) and max(x0, x1) <= xmax + pad \
            and ymin - pad <= min(y0, y1) and max(y0, y1) <= ymax + pad:
        return np.array([x0, y0]), np.array([x1, y1])  # on the map already: kept exactly
    t0, t1 = 0.0, 1.0
    for p, q in ((-(x1 - x0), x0 - (xmin - pad)), (x1 - x0, (xmax + pad) - x0),
                 (-(y1 - y0), y0 - (ymin - pad)), (y1 - y0, (ymax + pad) - y0)):
        if p == 0.0:
            if q < 0.0:
                return None  # parallel to this edge and outside it
            continue
        with np.errstate(over="ignore"):  # a subnormal p gives +-inf, which orders right
            t = q / p
        if p < 0.0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
    if t0 > t1:
        return None
    d = np.array([x1 - x0, y1 - y0])
    return np.array([x0, y0]) + t0 * d, np.array([x0, y0]) + t1 * d


def _mark_rectangle_skeleton(occupied: np.ndarray, grid: OccupancyGrid, rect: Rectangle) -> None:
    """Mark a rectangle's corner cells and, when it is thinner than a cell, its centre line."""
    res, (ox, oy) = grid.resolution, grid.origin
    (x0, y0), (x1, y1) = rect.min, rect.max
    rows, cols = occupied.shape
    # spans clipped to one cell beyond the map: a 1e15 m thin wall marks only the map's cells
    c_first, c_last = (min(max(i, -1), cols) for i in _cell_span(x0, x1, ox, res))
    r_first, r_last = (min(max(i, -1), rows) for i in _cell_span(y0, y1, oy, res))
    # Corners clipped inside: the extreme cells of the span, never the empty cell beyond max.
    _mark_cells(occupied, [r_first, r_first, r_last, r_last], [c_first, c_last, c_first, c_last])

    def holds_a_centre(first, last, lo, hi, start):
        centres = start + (np.arange(first, last + 1) + 0.5) * res
        return bool(np.any((centres >= lo) & (centres <= hi)))

    # Thinner than a cell along y (no row centre inside): draw the row through its middle line,
    # like a thin segment; the same along x.
    if not holds_a_centre(r_first, r_last, y0, y1, oy):
        row = math.floor(((y0 + y1) / 2 - oy) / res + EDGE_TOL)
        _mark_cells(occupied, np.full(c_last - c_first + 1, row), np.arange(c_first, c_last + 1))
    if not holds_a_centre(c_first, c_last, x0, x1, ox):
        col = math.floor(((x0 + x1) / 2 - ox) / res + EDGE_TOL)
        _mark_cells(occupied, np.arange(r_first, r_last + 1), np.full(r_last - r_first + 1, col))


def rasterize(grid: OccupancyGrid, obstacles: Iterable[Obstacle]) -> OccupancyGrid:
    """Burn obstacles into a copy of ``grid``.

    A cell becomes occupied when its centre lies inside a shape. So that no shape vanishes
    between cell centres, every shape also marks the cells holding its defining points:
    a rectangle its corners (clipped inside, so a grid-aligned rectangle marks exactly
    ``area / res^2`` cells) and, if thinner than a cell, the cells along its centre line; a
    circle its centre; a polygon its vertices; a segment its end points and every cell its
    centre line passes through (sampled every ``res/4``), however thin it is. Parts outside
    the map are clipped.

    Parameters
    ----------
    grid : OccupancyGrid
        The base map; left unchanged (its occupied cells stay occupied).
    obstacles : iterable of Obstacle

    Returns
    -------
    OccupancyGrid
        A new grid with the same resolution and origin.

    Notes
    -----
    Only the cells in each shape's bounding box are tested, so a 30 m wall on an 800 x 800
    grid costs a few thousand point tests, not 640 000.
    """
    occupied = grid.occupied.copy()
    for shape in obstacles:
        if not isinstance(shape, (Rectangle, Circle, Polygon, Segment)):
            raise TypeError(f"rasterize: not an obstacle: {shape!r}")
        _fill_centres(occupied, grid, shape)
        if isinstance(shape, Rectangle):
            _mark_rectangle_skeleton(occupied, grid, shape)
            continue
        points = shape.defining_points()
        if isinstance(shape, Segment):
            # only the part on the map is sampled: a 1000 km wall costs no more than the map
            on_map = _clip_segment(shape.start, shape.end, grid)
            points = points if on_map is None else _centre_line(*on_map, grid.resolution)
        _mark_cells(occupied, *grid.cell_of(points))
    return OccupancyGrid(occupied, grid.resolution, grid.origin)


# ----------------------------------------------------------------------------------------------
# ROS map_server maps
# ----------------------------------------------------------------------------------------------


class MapError(ValueError):
    """A ROS map file is missing or malformed; the message names the file and the key,
    e.g. ``"office.yaml: resolution: must be > 0 (got 0)"``."""


_MAX_YAML_VALUES = 10_000
_MAX_YAML_DEPTH = 50
_REQUIRED_MAP_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
_ACCEPTED_MODES = ("trinary", "scale")


def _yaml_problem(exc: Exception) -> str:
    """One line for a YAML error: its position and problem, never a snippet of the file
    (``ros_map`` may point at any file; the message must not reveal its content)."""
    mark = getattr(exc, "problem_mark", None)
    at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or type(exc).__name__
    return f"invalid YAML{at}: {problem}".replace("\n", " ")


def _expanded_size(value, where: str, depth: int = 0, sizes: dict | None = None) -> int:
    """How many values ``value`` holds once YAML aliases are expanded (a 600-byte alias bomb
    holds billions: its repr in a message would take gigabytes and a minute).

    Each shared node is counted once per use but visited once (memoised by identity).
    """
    sizes = {} if sizes is None else sizes
    if id(value) in sizes:
        return sizes[id(value)]
    if depth > _MAX_YAML_DEPTH:
        raise MapError(f"{where}: nested more than {_MAX_YAML_DEPTH} levels deep")
    size = 1
    if isinstance(value, dict):
        children = [*value.keys(), *value.values()]
    elif isinstance(value, list):
        children = value
    else:
        children = ()
    sizes[id(value)] = _MAX_YAML_VALUES + 1  # a node inside itself (&a [*a]) is too large
    for child in children:
        size += _expanded_size(child, where, depth + 1, sizes)
        if size > _MAX_YAML_VALUES:
            break
    sizes[id(value)] = size
    return size


def _map_number(value, key: str, where: str) -> float:
    """``value`` of ``key`` in the map YAML as a float; booleans are not numbers here."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MapError(f"{where}: {key}: must be a finite number (got {value!r})")
    return float(value)


def _grey_values(image: Image.Image, where: str) -> np.ndarray:
    """Grey value 0..255 of each pixel as float, shape (height, width), first row at the top.

    Colour pixels average their R, G, B channels and ignore alpha, as ROS map_server does.
    """
    if image.mode == "1":
        image = image.convert("L")
    elif image.mode == "P":
        image = image.convert("RGBA")
    if image.mode in ("L", "LA"):
        return np.asarray(image, dtype=float).reshape(image.height, image.width, -1)[..., 0]
    if image.mode in ("RGB", "RGBA"):
        return np.asarray(image, dtype=float)[..., :3].mean(axis=2)
    raise MapError(f"{where}: image: unsupported image mode {image.mode!r} (need 8-bit grey or RGB)")


def load_ros_map(yaml_path) -> OccupancyGrid:
    """Load a ROS ``map_server`` map (a YAML file and the PGM or PNG image it names).

    Parameters
    ----------
    yaml_path : str or Path
        The map's YAML file, with keys ``image`` (path relative to the YAML file),
        ``resolution`` (m/cell, > 0), ``origin`` ``[x, y, yaw]`` (metres; yaw must be 0:
        rotated maps are not supported), ``negate`` (0 or 1), ``occupied_thresh`` and
        ``free_thresh`` (in [0, 1], ``free_thresh <= occupied_thresh``) and optionally
        ``mode`` (``"trinary"``, the default, or ``"scale"``; both read the same here).

    Returns
    -------
    OccupancyGrid
        One cell per pixel, the image flipped so that its bottom row is grid row 0, and
        ``origin`` the world position of the bottom-left pixel's lower-left corner.

    Raises
    ------
    MapError
        Missing or unreadable file, missing key or bad value; the message names the file
        and the key.

    Notes
    -----
    With ``v`` the grey value of a pixel (0..255; R, G, B averaged, alpha ignored) the
    occupancy is ``p = (255 - v) / 255`` (``negate: 0``, black is occupied) or ``p = v / 255``
    (``negate: 1``). A pixel is occupied if ``p > occupied_thresh`` and free if
    ``p < free_thresh``; in between it is *unknown*, which this grid treats as **free**,
    like the unobserved world outside the map (method.md section 1).
    """
    path = Path(yaml_path)
    where = str(yaml_path)
    try:
        text = read_regular_text(path, MAX_MAP_YAML_BYTES)
    except UnicodeDecodeError as exc:
        raise MapError(f"{where}: not UTF-8 text (bad byte at offset {exc.start})") from None
    except OSError as exc:
        raise MapError(f"{where}: cannot read map file: {exc.strerror or exc}") from None
    try:
        meta = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MapError(f"{where}: {_yaml_problem(exc)}") from None
    if _expanded_size(meta, where) > _MAX_YAML_VALUES:
        raise MapError(f"{where}: more than {_MAX_YAML_VALUES:,} values once its aliases are "
                       "expanded (a map YAML holds a dozen)")
    if not isinstance(meta, dict):
        raise MapError(f"{where}: expected a YAML mapping with keys {', '.join(_REQUIRED_MAP_KEYS)}")
    for key in _REQUIRED_MAP_KEYS:
        if key not in meta:
            raise MapError(f"{where}: {key}: missing required key")

    resolution = _map_number(meta["resolution"], "resolution", where)
    if resolution <= 0:
        raise MapError(f"{where}: resolution: must be > 0 (got {meta['resolution']!r})")

    origin = meta["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapError(f"{where}: origin: expected [x, y, yaw] (got {origin!r})")
    ox, oy, yaw = (_map_number(v, "origin", where) for v in origin)
    if yaw != 0.0:
        raise MapError(f"{where}: origin: yaw must be 0, rotated maps are not supported (got {origin[2]!r})")

    negate = meta["negate"]
    if negate not in (0, 1):  # also accepts true/false, which equal 1/0
        raise MapError(f"{where}: negate: must be 0 or 1 (got {negate!r})")
    occupied_thresh = _map_number(meta["occupied_thresh"], "occupied_thresh", where)
    free_thresh = _map_number(meta["free_thresh"], "free_thresh", where)
    for key, value in (("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)):
        if not 0.0 <= value <= 1.0:
            raise MapError(f"{where}: {key}: must be in [0, 1] (got {meta[key]!r})")
    if free_thresh > occupied_thresh:
        raise MapError(
            f"{where}: free_thresh: must be <= occupied_thresh ({free_thresh} > {occupied_thresh})"
        )
    mode = meta.get("mode", "trinary")
    if mode not in _ACCEPTED_MODES:
        raise MapError(f"{where}: mode: must be one of {', '.join(_ACCEPTED_MODES)} (got {mode!r})")

    image_name = meta["image"]
    if not isinstance(image_name, str) or not image_name:
        raise MapError(f"{where}: image: expected a file name (got {image_name!r})")
    image_path = path.parent / image_name
    if not image_path.is_file():
        raise MapError(f"{where}: image: file not found: {image_path}")
    try:
        with Image.open(image_path) as image:
            image.load()
            grey = _grey_values(image, where)
    except (OSError, UnidentifiedImageError) as exc:
        raise MapError(f"{where}: image: cannot read {image_path}: {exc}") from None

    p = grey / 255.0 if negate else (255.0 - grey) / 255.0
    occupied = p > occupied_thresh  # p < free_thresh is free; in between unknown, also free
    # Image row 0 is the top of the map; grid row 0 is the bottom.
    return OccupancyGrid(np.flipud(occupied).copy(), resolution, (ox, oy))


def save_ros_map(grid: OccupancyGrid, yaml_path, image: str | None = None) -> Path:
    """Write ``grid`` as a ROS ``map_server`` map: a binary (P5) PGM and its YAML file.

    Parameters
    ----------
    grid : OccupancyGrid
    yaml_path : str or Path
        Where to write the YAML; parent directories are created.
    image : str, optional
        Image file name relative to the YAML file, ending in ``.pgm``; default: the YAML
        file's name with ``.pgm`` instead of its suffix.

    Returns
    -------
    Path
        ``yaml_path``, so that ``load_ros_map(save_ros_map(grid, p)) == grid``.

    Notes
    -----
    Occupied cells are written black (0) and free ones 254, with ``negate: 0``,
    ``occupied_thresh: 0.65``, ``free_thresh: 0.196`` and ``origin: [ox, oy, 0.0]``, as
    ROS ``map_saver`` does.
    """
    yaml_path = Path(yaml_path)
    image = image if image is not None else yaml_path.with_suffix(".pgm").name
    if not image.lower().endswith(".pgm"):
        raise ValueError(f"save_ros_map: image must be a .pgm file name (got {image!r})")
    image_path = yaml_path.parent / image
    image_path.parent.mkdir(parents=True, exist_ok=True)

    # Grid row 0 is the bottom; the image's first row is the top.
    pixels = np.where(np.flipud(grid.occupied), PGM_OCCUPIED, PGM_FREE).astype(np.uint8)
    write_atomically(image_path, lambda tmp: Image.fromarray(pixels).save(tmp, format="PPM"))

    meta = {
        "image": image,
        "resolution": grid.resolution,
        "origin": [grid.origin[0], grid.origin[1], 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    # safe_dump writes floats with repr(), so they read back bit for bit.
    text = yaml.safe_dump(meta, sort_keys=False, default_flow_style=None)
    write_atomically(yaml_path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return yaml_path
