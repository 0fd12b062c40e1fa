"""The world: obstacle shapes, the occupancy grid and rasterisation (method.md section 1).

Coordinates are the world frame of ``docs/architecture.md``: x to the right, y up, metres.
An :class:`OccupancyGrid` stores ``occupied[row, col]`` with row 0 at the **bottom**; cell
``[row, col]`` covers ``[ox + col*res, ox + (col+1)*res) x [oy + row*res, oy + (row+1)*res)``.

Obstacles are small frozen dataclasses (:class:`Rectangle`, :class:`Circle`, :class:`Polygon`,
:class:`Segment`) with the JSON form of the scenario files (``contracts.md``).
:func:`rasterize` burns them into a grid. ROS maps (a YAML file next to a PGM or PNG image) are
read and written by :mod:`lmcore.scenarios.rosmap`.


Example
-------
>>> grid = rasterize(empty_grid(10.0, 5.0), [Rectangle((4.0, 1.0), (5.0, 4.0))])
>>> grid.shape, bool(grid.is_occupied((4.5, 2.0))), bool(grid.is_occupied((3.0, 2.0)))
((100, 200), True, False)
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Iterable

import numpy as np
__all__ = [
    "raster_work",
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
]

# A point closer than this fraction of a cell to a cell boundary counts as lying on it.
# Without it 0.15 m at 0.05 m/cell would fall in cell 2 (0.15/0.05 = 2.9999999999999996).
EDGE_TOL = 1e-9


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


def _box(shape_rc: tuple[int, int], grid: OccupancyGrid, shape: Obstacle):
    """The cells ``(r0, r1, c0, c1)`` of ``shape``'s bounding box clipped to the map (one
    spare each side), or None when it misses the map."""
    rows, cols = shape_rc
    res, (ox, oy) = grid.resolution, grid.origin
    xmin, ymin, xmax, ymax = shape.bounds()
    # Cells whose centre ox + (c + 0.5) res can lie in [xmin, xmax], one spare each side.
    c0 = max(0, math.floor((xmin - ox) / res - 0.5) - 1)
    c1 = min(cols, math.ceil((xmax - ox) / res - 0.5) + 2)
    r0 = max(0, math.floor((ymin - oy) / res - 0.5) - 1)
    r1 = min(rows, math.ceil((ymax - oy) / res - 0.5) + 2)
    if c0 >= c1 or r0 >= r1:
        return None
    return r0, r1, c0, c1


def _fills_box(grid: OccupancyGrid, shape: Obstacle, box) -> bool:
    """Whether the convex ``shape`` holds the four corner centres of ``box`` (so every one)."""
    if not isinstance(shape, (Circle, Rectangle, Segment)):
        return False
    r0, r1, c0, c1 = box
    res, (ox, oy) = grid.resolution, grid.origin
    xs = ox + (np.array([c0, c1 - 1, c0, c1 - 1]) + 0.5) * res
    ys = oy + (np.array([r0, r0, r1 - 1, r1 - 1]) + 0.5) * res
    return bool(np.all(shape.contains(xs, ys)))


def raster_work(grid: OccupancyGrid, obstacles: Iterable[Obstacle]) -> int:
    """The cell tests :func:`rasterize` makes at most for ``obstacles`` on ``grid``.

    Each shape tests the cells of its bounding box clipped to the map (a polygon once per
    edge), unless it holds the box's corner centres (it fills the box without a test);
    once one shape fills the whole map, or when the map is occupied already, the rest cost
    nothing. Computed from the shapes' boxes alone, before anything is drawn; the limit on
    it is :data:`lmcore.scenarios.limits.MAX_RASTER_CELL_TESTS`.

    Parameters
    ----------
    grid : OccupancyGrid
    obstacles : iterable of Obstacle

    Returns
    -------
    int
        The number of cell tests (an upper bound: a box found fully occupied while drawing
        is skipped).
    """
    rows, cols = grid.occupied.shape
    if grid.occupied.all():
        return 0
    work = 0
    for shape in obstacles:
        box = _box((rows, cols), grid, shape)
        if box is None:
            continue
        if _fills_box(grid, shape, box):
            if box == (0, rows, 0, cols):
                break  # the whole map is occupied: no later shape costs a test
            continue
        r0, r1, c0, c1 = box
        edges = len(shape.points) if isinstance(shape, Polygon) else 1
        work += (r1 - r0) * (c1 - c0) * edges
    return work


def _fill_centres(occupied: np.ndarray, grid: OccupancyGrid, shape: Obstacle) -> None:
    """Mark the cells whose centre lies in ``shape``, testing only its bounding box."""
    res, (ox, oy) = grid.resolution, grid.origin
    box = _box(occupied.shape, grid, shape)
    if box is None:
        return  # entirely outside the map
    r0, r1, c0, c1 = box
    window = occupied[r0:r1, c0:c1]
    xs = ox + (np.arange(c0, c1) + 0.5) * res
    ys = oy + (np.arange(r0, r1) + 0.5) * res
    if _fills_box(grid, shape, box):
        # a convex shape holding the four corner centres holds every centre between them:
        # a shape far larger than the map fills it without a test per cell
        window[...] = True
        return
    if window.all():  # nothing left to mark here (a bool test is cheaper than the shape's)
        return
    window |= shape.contains(xs[np.newaxis, :], ys[:, np.newaxis])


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
        A new grid with the same resolution, origin and unknown mask (a cell both occupied
        and unknown is drawn occupied).

    Notes
    -----
    Only the cells in each shape's bounding box are tested, so a 30 m wall on an 800 x 800
    grid costs a few thousand point tests, not 640 000. A circle, rectangle or segment that holds the four corner
    cell centres of that box (clipped to the map) fills it without a test per cell, a box
    already fully occupied is skipped, and once the whole map is occupied the remaining
    shapes cost nothing: 10,000 circles of 1000 m on a 150 m map take one fill, not 10,000
    tests of every cell. Shapes that each cover part of a large map still cost their clipped
    box each: :func:`raster_work` counts those tests, and a scenario needing more than
    :data:`lmcore.scenarios.limits.MAX_RASTER_CELL_TESTS` is refused before it is drawn.
    """
    occupied = grid.occupied.copy()
    full = bool(occupied.all())
    for shape in obstacles:
        if not isinstance(shape, (Rectangle, Circle, Polygon, Segment)):
            raise TypeError(f"rasterize: not an obstacle: {shape!r}")
        if full:
            continue  # every cell is occupied: no shape can add one
        _fill_centres(occupied, grid, shape)
        if occupied[0, 0] and occupied[-1, -1] and occupied[0, -1] and occupied[-1, 0]:
            full = bool(occupied.all())  # checked only when the corners are all taken
        if isinstance(shape, Rectangle):
            _mark_rectangle_skeleton(occupied, grid, shape)
            continue
        points = shape.defining_points()
        if isinstance(shape, Segment):
            # only the part on the map is sampled: a 1000 km wall costs no more than the map
            on_map = _clip_segment(shape.start, shape.end, grid)
            points = points if on_map is None else _centre_line(*on_map, grid.resolution)
        _mark_cells(occupied, *grid.cell_of(points))
    unknown = None if grid.unknown is None else grid.unknown.copy()
    return OccupancyGrid(occupied, grid.resolution, grid.origin, unknown)
