"""The world: obstacle shapes, the occupancy grid, rasterisation and ROS maps (method.md section 1).

Coordinates are the world frame of ``docs/architecture.md``: x to the right, y up, metres.
An :class:`OccupancyGrid` stores ``occupied[row, col]`` with row 0 at the **bottom**; cell
``[row, col]`` covers ``[ox + col*res, ox + (col+1)*res) x [oy + row*res, oy + (row+1)*res)``.

Obstacles are small frozen dataclasses (:class:`Rectangle`, :class:`Circle`, :class:`Polygon`,
:class:`Segment`) with the JSON form of the scenario files (``contracts.md``).
:func:`rasterize` burns them into a grid; :func:`load_ros_map` / :func:`save_ros_map` read and
write ROS maps (a YAML file next to a PGM or PNG image).

ROS maps are read by the rules of ROS 2's ``nav2_map_server`` (its ``map_io``, 2025 on). Where
ROS 1's ``map_server`` differs, this module follows nav2: colour is ImageMagick's luma, not the
channel mean; a pixel with alpha below 255 is unknown (ROS 1 averaged alpha into the grey
value in trinary mode); the thresholds compare with ``>=`` / ``<=`` in float32 (ROS 1: ``>`` /
``<``); ``mode`` ignores case and may be ``raw``; 16-bit grey images are read; a non-zero
origin yaw rotates the map into the world frame. The grid here is axis-aligned, so a rotated
map is resampled onto the world-aligned grid that holds it (:func:`rotate_into_world`), the
uncovered corners unknown. Unknown cells are kept in :attr:`OccupancyGrid.unknown`; the
simulator drives them as free unless the scenario's ``map.unknown`` is ``"occupied"``.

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
import warnings

import numpy as np
from PIL import Image, UnidentifiedImageError
import yaml

from .limits import MAX_MAP_CELLS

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
    "MapWarning",
    "RosMapMeta",
    "read_map_yaml",
    "grey_and_alpha",
    "occupancy_values",
    "rotate_into_world",
    "grid_from_values",
    "load_ros_map",
    "save_ros_map",
]

# A point closer than this fraction of a cell to a cell boundary counts as lying on it.
# Without it 0.15 m at 0.05 m/cell would fall in cell 2 (0.15/0.05 = 2.9999999999999996).
EDGE_TOL = 1e-9

# Grey values written by save_ros_map: the ones ROS map_saver writes for occupied / free.
PGM_OCCUPIED = 0
PGM_FREE = 254
PGM_UNKNOWN = 205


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
    unknown : ndarray of bool, shape (rows, cols), optional
        ``True`` where the map does not know the cell (a ROS map's unknown pixels, or the
        corners a rotated ROS map does not cover). Only plots and the scenario's
        ``map.unknown`` policy read it: the ray caster, collisions and the simulator read
        ``occupied`` alone, so an unknown cell is driven as free unless ``occupied`` also
        marks it (:meth:`with_unknown_occupied`). ``None`` (the default) means every cell is
        known.

    Notes
    -----
    Two grids compare equal when their arrays, resolutions and origins are equal, and their
    unknown masks are (``None`` equals an all-false mask).
    """

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float] = field(default=(0.0, 0.0))
    unknown: np.ndarray | None = None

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
        if self.unknown is not None:
            unknown = np.asarray(self.unknown)
            if unknown.dtype != np.bool_ or unknown.shape != occupied.shape:
                raise ValueError(
                    f"OccupancyGrid: unknown must be a bool array of shape {occupied.shape} "
                    f"(got dtype {unknown.dtype}, shape {unknown.shape})"
                )
            self.unknown = np.ascontiguousarray(unknown)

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
        return self._look_up(self.occupied, xy)

    def _look_up(self, mask, xy):
        """``mask`` at the cell of each point; False outside the map or when ``mask`` is None."""
        row, col, inside = self._locate(xy)
        if np.ndim(inside) == 0:
            return bool(inside) and mask is not None and bool(mask[row, col])
        result = np.zeros(np.shape(inside), dtype=bool)
        if mask is not None:
            result[inside] = mask[row[inside], col[inside]]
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

    def is_unknown(self, xy):
        """Whether each point lies in an unknown cell; points outside the map are not unknown.

        Parameters
        ----------
        xy : array_like of float, shape (2,) or (..., 2)
            World points in metres.

        Returns
        -------
        bool or ndarray of bool, shape (...)
        """
        return self._look_up(self.unknown, xy)

    def with_unknown_occupied(self) -> OccupancyGrid:
        """This grid with every unknown cell also occupied (``map.unknown: "occupied"``).

        The unknown mask is kept, so a plot still draws those cells as unknown.
        """
        if self.unknown is None:
            return self.copy()
        return OccupancyGrid(self.occupied | self.unknown, self.resolution, self.origin,
                             self.unknown.copy())

    def copy(self) -> OccupancyGrid:
        """A grid with its own copy of ``occupied`` (and of ``unknown``)."""
        unknown = None if self.unknown is None else self.unknown.copy()
        return OccupancyGrid(self.occupied.copy(), self.resolution, self.origin, unknown)

    def __eq__(self, other):
        if not isinstance(other, OccupancyGrid):
            return NotImplemented

        def unknown_equal(a, b):
            if a is None or b is None:
                rest = b if a is None else a
                return rest is None or not bool(rest.any())
            return bool(np.array_equal(a, b))

        return (
            self.shape == other.shape
            and self.resolution == other.resolution
            and self.origin == other.origin
            and bool(np.array_equal(self.occupied, other.occupied))
            and unknown_equal(self.unknown, other.unknown)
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


def _mark_rectangle_skeleton(occupied: np.ndarray, grid: OccupancyGrid, rect: Rectangle) -> None:
    """Mark a rectangle's corner cells and, when it is thinner than a cell, its centre line."""
    res, (ox, oy) = grid.resolution, grid.origin
    (x0, y0), (x1, y1) = rect.min, rect.max
    c_first, c_last = _cell_span(x0, x1, ox, res)
    r_first, r_last = _cell_span(y0, y1, oy, res)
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
        A new grid with the same resolution, origin and unknown mask (a cell both occupied
        and unknown is drawn occupied).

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
            points = _centre_line(shape.start, shape.end, grid.resolution)
        _mark_cells(occupied, *grid.cell_of(points))
    unknown = None if grid.unknown is None else grid.unknown.copy()
    return OccupancyGrid(occupied, grid.resolution, grid.origin, unknown)


# ----------------------------------------------------------------------------------------------
# ROS map_server maps
# ----------------------------------------------------------------------------------------------


class MapError(ValueError):
    """A ROS map file is missing or malformed; the message names the file and the key,
    e.g. ``"office.yaml: resolution: must be > 0 (got 0)"``."""


class MapWarning(UserWarning):
    """Something about a map the user should know but that does not stop the run (an image
    found beside the YAML instead of where it says, a start in unknown space). The command
    line prints each as one line on stderr."""


_REQUIRED_MAP_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
_MAP_MODES = ("trinary", "scale", "raw")

# nav2's OccupancyGrid values (nav2_util/occ_grid_values.hpp) and the lethal threshold of its
# costmap static layer (lethal_cost_threshold, default 100): a cell is occupied from 100 up.
ROS_FREE = 0
ROS_OCCUPIED = 100
ROS_UNKNOWN = -1

# ImageMagick's Rec. 709 luma weights: nav2 converts colour images with Magick::GrayscaleType.
_LUMA = (0.212656, 0.715158, 0.072186)

# A rotated map's bounding box may exceed a whole number of cells by this fraction of a cell
# (floating point, or a yaw of 1e-9) without gaining a row or column.
_ROTATION_TOL = 1e-3


@dataclass(frozen=True)
class RosMapMeta:
    """The YAML half of a ROS map, read by nav2's rules (:func:`read_map_yaml`).

    Attributes
    ----------
    image_path : pathlib.Path
        The image file: ``image`` relative to the YAML's folder, or absolute as written
        (or the file of that name beside the YAML when the absolute path does not exist).
    resolution : float
        Metres per cell, ``> 0``.
    origin : tuple of float
        ``(x, y, yaw)``: world position in metres of the lower-left corner of the image's
        bottom-left pixel, and the map's rotation in radians (counter-clockwise).
    negate : bool
        White is occupied when true.
    occupied_thresh, free_thresh : float
        Thresholds on the occupancy probability, in [0, 1].
    mode : str
        ``"trinary"``, ``"scale"`` or ``"raw"`` (lowercased, as nav2 reads it).
    """

    image_path: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str = "trinary"


def _map_number(value, key: str, where: str) -> float:
    """``value`` of ``key`` in the map YAML as a float; booleans are not numbers here."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MapError(f"{where}: {key}: must be a finite number (got {value!r})")
    return float(value)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _read_map_text(path: Path, where: str) -> str:
    """The YAML file's text, or a one-line MapError saying why it cannot be read."""
    if path.is_dir():
        raise MapError(f"{where}: is a folder, not a map YAML file")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MapError(f"{where}: cannot read map file: {exc.strerror or exc}") from None
    if raw[:8] == b"\x89PNG\r\n\x1a\n" or raw[:2] in (b"P2", b"P5") or raw[:2] == b"BM":
        raise MapError(f"{where}: this is the map's image; give its YAML file instead "
                       "(try the .yaml beside it)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(f"{where}: not a UTF-8 text file (bad byte at offset {exc.start}): a ROS "
                       "map is given by its YAML text file, the one naming the image") from None


def _image_path(image_name: str, yaml_path: Path, where: str) -> Path:
    """Where the image is: relative names against the YAML's folder (nav2's rule); an absolute
    path that does not exist (ROS 1's map_saver writes them) is looked for beside the YAML."""
    written = Path(image_name)
    candidate = written if written.is_absolute() else yaml_path.parent / written
    if candidate.is_file():
        return candidate
    if candidate.is_dir():
        raise MapError(f"{where}: image: {candidate} is a folder, not an image file")
    if written.is_absolute():
        beside = yaml_path.parent / written.name
        if beside.is_file():
            warnings.warn(f"{where}: image: {written} does not exist; using {beside}, the file "
                          "of that name beside the YAML", MapWarning, stacklevel=3)
            return beside
        raise MapError(f"{where}: image: file not found: {written} (also looked beside the "
                       f"YAML for {beside}); fix the image: line of the YAML")
    raise MapError(f"{where}: image: file not found: {candidate}")


def read_map_yaml(yaml_path) -> RosMapMeta:
    """Read and check a ROS map's YAML file by nav2_map_server's rules (``loadMapYaml``).

    Parameters
    ----------
    yaml_path : str or Path

    Returns
    -------
    RosMapMeta

    Raises
    ------
    MapError
        One line naming the file and the key: a missing or unreadable file, an image passed
        instead of the YAML, text that is not UTF-8, a YAML syntax error (with its line and
        column), a missing key, a bad value, an image that does not exist or is a folder.

    Notes
    -----
    As nav2: ``mode`` is optional (default ``trinary``) and matched ignoring case
    (``Trinary`` is trinary); ``negate`` is an integer or a boolean, any non-zero integer
    meaning true; ``origin`` has three numbers and any yaw. Stricter than nav2, which
    accepts them silently: the thresholds must lie in [0, 1] with
    ``free_thresh <= occupied_thresh``.
    """
    path = Path(yaml_path)
    where = str(yaml_path)
    text = _read_map_text(path, where)
    try:
        meta = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise MapError(f"{where}: invalid YAML{at}: {_one_line(problem)}") from None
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

    negate = meta["negate"]
    if not isinstance(negate, (bool, int)):  # nav2 reads an int, else a bool
        raise MapError(f"{where}: negate: must be an integer or true/false (got {negate!r})")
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
    if not isinstance(mode, str) or mode.lower() not in _MAP_MODES:
        raise MapError(f"{where}: mode: must be one of {', '.join(_MAP_MODES)}, in any case "
                       f"(got {mode!r})")

    image_name = meta["image"]
    if not isinstance(image_name, str) or not image_name:
        raise MapError(f"{where}: image: expected a file name (got {image_name!r})")
    return RosMapMeta(
        image_path=_image_path(image_name, path, where),
        resolution=resolution,
        origin=(ox, oy, yaw),
        negate=bool(negate),
        occupied_thresh=occupied_thresh,
        free_thresh=free_thresh,
        mode=mode.lower(),
    )


def grey_and_alpha(image: Image.Image, where: str = "image") -> tuple[np.ndarray, np.ndarray | None]:
    """The 8-bit grey value and alpha of each pixel, as nav2 reads them through ImageMagick.

    Parameters
    ----------
    image : PIL.Image.Image
        A decoded image: bilevel, 8-bit grey, 16-bit grey, palette, RGB, with or without
        alpha.
    where : str
        Name for error messages.

    Returns
    -------
    grey : ndarray of uint8, shape (height, width)
        First row at the top. Colour pixels take ImageMagick's Rec. 709 luma
        ``y = 0.212656 R + 0.715158 G + 0.072186 B``, as 8 bits
        ``floor(round(257 y) / 257)`` (ImageMagick 6.9 Q16 computes it on 16-bit values;
        this formula matched ``convert -type Grayscale`` on 20,000 random colours);
        16-bit grey ``v`` becomes ``floor(v / 257)`` the same way.
    alpha : ndarray of uint8, shape (height, width), or None
        The alpha channel (a palette's transparency included); None for an opaque mode.

    Raises
    ------
    MapError
        An image mode nav2 could not read as a map (CMYK, floating point, ...).
    """
    if image.mode == "1":
        image = image.convert("L")
    elif image.mode == "P":
        image = image.convert("RGBA" if "transparency" in image.info else "RGB")
    elif image.mode == "PA":
        image = image.convert("RGBA")
    if image.mode in ("I;16", "I;16B", "I;16L", "I"):
        v = np.asarray(image).astype(np.int64)
        grey = (np.clip(v, 0, 65535) // 257).astype(np.uint8)
        return grey, None
    if image.mode == "L":
        return np.asarray(image, dtype=np.uint8), None
    if image.mode == "LA":
        pixels = np.asarray(image, dtype=np.uint8)
        return np.ascontiguousarray(pixels[..., 0]), np.ascontiguousarray(pixels[..., 1])
    if image.mode in ("RGB", "RGBA"):
        pixels = np.asarray(image)
        grey = np.empty(pixels.shape[:2], dtype=np.uint8)
        for r0 in range(0, pixels.shape[0], 512):  # in bands: float64 for 512 rows at a time
            band = pixels[r0:r0 + 512, :, :3].astype(np.float64)
            y = band[..., 0] * _LUMA[0] + band[..., 1] * _LUMA[1] + band[..., 2] * _LUMA[2]
            grey[r0:r0 + 512] = np.floor(np.rint(257.0 * y) / 257.0).astype(np.uint8)
        alpha = np.ascontiguousarray(pixels[..., 3]) if image.mode == "RGBA" else None
        return grey, alpha
    raise MapError(f"{where}: image: unsupported image mode {image.mode!r} "
                   "(need grey, 16-bit grey, palette or RGB, with or without alpha)")


def occupancy_values(grey: np.ndarray, alpha: np.ndarray | None, meta: RosMapMeta) -> np.ndarray:
    """nav2's OccupancyGrid values of an image (``loadMapFromFile``), first row at the top.

    Parameters
    ----------
    grey : ndarray of uint8, shape (h, w)
        Grey values 0..255 (:func:`grey_and_alpha`).
    alpha : ndarray of uint8, shape (h, w), or None
        Alpha 0..255, or None for an opaque image.
    meta : RosMapMeta
        ``mode``, ``negate`` and the thresholds are read.

    Returns
    -------
    ndarray of int8, shape (h, w)
        100 occupied, 0 free, -1 unknown, and in scale mode 1..99 in between.

    Notes
    -----
    trinary and scale, in float32 as nav2 computes them: ``p = v / 255`` and, unless
    ``negate``, ``p = 1 - p`` (black is occupied). ``p >= occupied_thresh`` is occupied (100);
    ``p <= free_thresh`` is free (0), and wins when both hold; anything else is unknown
    (-1), or in scale mode ``round(100 (p - free_thresh) / (occupied_thresh - free_thresh))``.
    Then every pixel with alpha below 255 is unknown. raw: the grey value itself, ``v`` in
    0..100 kept, anything else unknown; ``negate``, the thresholds and alpha play no part.
    """
    grey = np.asarray(grey, dtype=np.uint8)
    if meta.mode == "raw":
        return np.where(grey <= ROS_OCCUPIED, grey, ROS_UNKNOWN).astype(np.int8)
    occ_t, free_t = np.float32(meta.occupied_thresh), np.float32(meta.free_thresh)
    # 256 possible grey values: compute the value of each once, then look the pixels up.
    p = np.arange(256, dtype=np.float32) / np.float32(255.0)
    if not meta.negate:
        p = np.float32(1.0) - p
    table = np.full(256, ROS_UNKNOWN, dtype=np.int8)
    if meta.mode == "scale":
        between = (p > free_t) & (p < occ_t)
        scaled = (p - free_t) / (occ_t - free_t) * np.float32(100.0)
        # Eigen's round() is std::round, half away from zero (NumPy's rounds half to even);
        # scaled is positive here, and the fraction test is exact in float32.
        whole = np.floor(scaled)
        scaled = np.where(scaled - whole >= np.float32(0.5), whole + 1, whole)
        table[between] = scaled[between].astype(np.int8)
    table[p >= occ_t] = ROS_OCCUPIED
    table[p <= free_t] = ROS_FREE
    values = table[grey]
    if alpha is not None:
        values[np.asarray(alpha) < 255] = ROS_UNKNOWN
    return values


def _check_map_size(width: int, height: int, where: str, what: str) -> None:
    cells = width * height
    if cells > MAX_MAP_CELLS:
        raise MapError(f"{where}: {what} is {width} x {height} = {cells:,} "
                       f"cells, more than the {MAX_MAP_CELLS:,} lmcore loads (crop it or use a "
                       "coarser map)")


def _read_image(image_path: Path, where: str) -> tuple[np.ndarray, np.ndarray | None]:
    """Grey and alpha of the image, its size checked against MAX_MAP_CELLS before decoding."""
    try:
        with warnings.catch_warnings():
            # Pillow warns above 89 M pixels at open; the cap below is lower and has its own line.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(image_path) as image:  # reads the header only
                _check_map_size(image.width, image.height, where, f"image: {image_path.name}")
                image.load()
                return grey_and_alpha(image, where)
    except Image.DecompressionBombError:
        raise MapError(f"{where}: image: {image_path.name} has more than "
                       f"{2 * Image.MAX_IMAGE_PIXELS:,} pixels, more than the "
                       f"{MAX_MAP_CELLS:,} cells lmcore loads (crop it or use a coarser map)") from None
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        if isinstance(exc, MapError):
            raise
        raise MapError(f"{where}: image: cannot read {image_path}: {_one_line(exc)}") from None


def rotate_into_world(values: np.ndarray, resolution: float, origin) -> tuple[np.ndarray, tuple[float, float]]:
    """Resample a rotated map onto the world-aligned grid that holds it.

    Parameters
    ----------
    values : ndarray of int8, shape (rows, cols)
        nav2 values with row 0 at the **bottom** (the map's own frame).
    resolution : float
        Metres per cell, of the map and of the result.
    origin : tuple of float
        ``(x, y, yaw)``: the world position of the map's lower-left corner and its rotation
        in radians, counter-clockwise (nav2's ``origin``: the map frame is the world frame
        rotated by ``yaw`` about that corner).

    Returns
    -------
    values : ndarray of int8, shape (rows', cols')
        The world-aligned grid covering the rotated map's bounding box, at the same
        resolution, row 0 at the bottom. Each cell takes the value of the map cell under its
        centre (nearest neighbour); cells whose centre falls outside the rotated map are
        unknown (-1).
    origin : tuple of float
        World ``(x, y)`` of the result's lower-left corner (the bounding box's).

    Notes
    -----
    A world point ``w`` lies in map cell ``floor(R(-yaw) (w - o) / res)``. A yaw that is a
    multiple of 90 deg gives the map turned cell for cell; any other yaw loses detail finer
    than a cell along the rotated edges.
    """
    ox, oy, yaw = (float(v) for v in origin)
    rows, cols = values.shape
    c, s = math.cos(yaw), math.sin(yaw)
    w, h = cols * resolution, rows * resolution
    corners_x = [ox, ox + c * w, ox - s * h, ox + c * w - s * h]
    corners_y = [oy, oy + s * w, oy + c * h, oy + s * w + c * h]
    x0, y0 = min(corners_x), min(corners_y)
    new_cols = max(1, math.ceil((max(corners_x) - x0) / resolution - _ROTATION_TOL))
    new_rows = max(1, math.ceil((max(corners_y) - y0) / resolution - _ROTATION_TOL))
    _check_map_size(new_cols, new_rows, "origin", "the world-aligned grid holding the rotated map")
    out = np.empty((new_rows, new_cols), dtype=np.int8)
    dx = x0 - ox + (np.arange(new_cols) + 0.5) * resolution
    band = max(1, 2_000_000 // new_cols)  # rows per band: a few float64 arrays of ~16 MB
    for r0 in range(0, new_rows, band):
        dy = y0 - oy + (np.arange(r0, min(new_rows, r0 + band)) + 0.5) * resolution
        # R(-yaw) (w - o): the map frame's coordinates, then the cell by flooring.
        col = np.floor((c * dx[np.newaxis, :] + s * dy[:, np.newaxis]) / resolution + EDGE_TOL)
        row = np.floor((-s * dx[np.newaxis, :] + c * dy[:, np.newaxis]) / resolution + EDGE_TOL)
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
        chunk = np.full(col.shape, ROS_UNKNOWN, dtype=np.int8)
        chunk[inside] = values[row[inside].astype(np.intp), col[inside].astype(np.intp)]
        out[r0:r0 + len(dy)] = chunk
    return out, (x0, y0)


def grid_from_values(values: np.ndarray, resolution: float, origin) -> OccupancyGrid:
    """The occupancy grid of nav2 values whose row 0 is the bottom of the map.

    Parameters
    ----------
    values : ndarray of int8, shape (rows, cols)
        100 occupied, 0 free, -1 unknown, 1..99 costs (scale and raw modes).
    resolution : float
        Metres per cell.
    origin : tuple of float
        ``(x, y, yaw)``; a non-zero yaw is resampled by :func:`rotate_into_world`.

    Returns
    -------
    OccupancyGrid
        ``occupied`` where the value is 100 or more and ``unknown`` where it is -1, as nav2's
        costmap static layer reads a map with its defaults (``lethal_cost_threshold`` 100,
        unknown tracked); costs 1..99 are free.
    """
    ox, oy, yaw = (float(v) for v in origin)
    if yaw != 0.0:
        values, (ox, oy) = rotate_into_world(values, resolution, (ox, oy, yaw))
    return OccupancyGrid(values >= ROS_OCCUPIED, resolution, (ox, oy), values == ROS_UNKNOWN)


def load_ros_map(yaml_path) -> OccupancyGrid:
    """Load a ROS map (a YAML file and the image it names) as nav2_map_server does.

    Parameters
    ----------
    yaml_path : str or Path
        The map's YAML file (keys ``image``, ``resolution``, ``origin`` ``[x, y, yaw]``,
        ``negate``, ``occupied_thresh``, ``free_thresh`` and optionally ``mode``; see
        :func:`read_map_yaml`).

    Returns
    -------
    OccupancyGrid
        One cell per pixel, the image flipped so that its bottom row is grid row 0, the
        origin the world position of the bottom-left pixel's lower-left corner, and the
        ``unknown`` mask set. A map with a yaw is resampled onto the world-aligned grid
        holding it (:func:`rotate_into_world`).

    Raises
    ------
    MapError
        One line naming the file: see :func:`read_map_yaml`; an unreadable image; an image
        of more than ``lmcore.limits.MAX_MAP_CELLS`` pixels (read from its header, before
        decoding).

    Notes
    -----
    The rules of nav2_map_server's ``map_io`` (ROS 2, 2025 on), where ROS 1's map_server
    and older nav2 differ:

    - colour is ImageMagick's luma, not the mean of the channels (:func:`grey_and_alpha`);
    - every pixel with alpha below 255 is unknown, in trinary and scale modes alike (ROS 1
      averages alpha into the grey value in trinary mode);
    - thresholds compare with ``>=`` and ``<=`` (ROS 1: ``>`` and ``<``), in float32, so
      ``occupied_thresh: 1.0`` still makes black occupied;
    - ``mode`` ignores case and ``raw`` exists; 16-bit grey images are read
      (:func:`occupancy_values`).
    """
    meta = read_map_yaml(yaml_path)
    grey, alpha = _read_image(meta.image_path, str(yaml_path))
    values = occupancy_values(grey, alpha, meta)
    # Image row 0 is the top of the map; grid row 0 is the bottom.
    return grid_from_values(np.flipud(values), meta.resolution, meta.origin)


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
    Occupied cells are written black (0), unknown ones 205 and free ones 254, with ``negate: 0``,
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
    pixels = np.where(grid.occupied, PGM_OCCUPIED, PGM_FREE).astype(np.uint8)
    if grid.unknown is not None:
        pixels[grid.unknown & ~grid.occupied] = PGM_UNKNOWN
    pixels = np.flipud(pixels)
    Image.fromarray(pixels).save(image_path, format="PPM")  # mode "L" -> binary P5 PGM

    meta = {
        "image": image,
        "resolution": grid.resolution,
        "origin": [grid.origin[0], grid.origin[1], 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    # safe_dump writes floats with repr(), so they read back bit for bit.
    yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False, default_flow_style=None), encoding="utf-8")
    return yaml_path
