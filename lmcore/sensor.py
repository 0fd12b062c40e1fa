"""The 2-D LiDAR: exact grid traversal of every ray, and the hit points ``S(t)`` (method.md §2).

Each ray walks the occupancy grid cell by cell with the exact traversal of

    J. Amanatides and A. Woo, "A Fast Voxel Traversal Algorithm for Ray Tracing",
    Eurographics '87, pp. 3-10, 1987.

and returns the parametric distance (metres) at which it *enters* the first occupied cell, i.e.
the distance to that cell's boundary; ``0.0`` when the cell holding the origin is occupied;
``inf`` when no occupied cell is entered within ``max_range`` (a hit beyond ``max_range`` is
``inf``, one exactly at ``max_range`` is kept). Outside the map is free and unobserved, so a ray
that leaves the map returns no hit; a ray whose origin lies outside the map is first clipped to
the map rectangle (slab method) and may enter it.

Conventions (the rules the tests pin down)
------------------------------------------
- Cells are half-open, ``[x0, x0 + res) x [y0, y0 + res)`` (``docs/architecture.md``): a point
  on a cell boundary belongs to the cell on its right / above. The origin cell is
  ``floor((p - origin) / res)``, as :meth:`lmcore.world.OccupancyGrid.cell_of` computes it.
- A direction component with ``|cos|`` or ``|sin|`` below :data:`AXIS_SNAP` (1e-12) is set to
  exactly 0, so ``angle = pi/2`` and ``angle = 3*pi/2`` (whose cosines are +6e-17 and -1.8e-16)
  behave alike: a ray running exactly along a cell boundary stays in the cells on the
  right / above that boundary, whatever the angle's floating-point representation. Over a
  5 m range at 0.05 m the snap moves a ray by at most 1e-10 cell.
- A ray passing through a cell corner (the x- and y-boundary crossings agree to within
  :data:`CORNER_TOL` = 1e-9 cell) *touches* both cells beside the corner: it is blocked if
  either of them is occupied (range = the corner's ``t``), then continues into the diagonal
  cell. This keeps rays from leaking through walls whose cells only meet at corners, and makes
  a 45 deg ray behave the same although ``cos(pi/4) != sin(pi/4)`` by one ulp.

- A ray origin less than :data:`ORIGIN_SNAP` (1e-9 cell) below a cell face is moved onto the
  face, as ``OccupancyGrid.cell_of`` places points: decimal coordinates behave as written
  (``3.05 / 0.05`` is ``60.999999999999993`` in floating point, taken as 61: on a face).

Two implementations of that one traversal are kept: :func:`cast_rays` (a numba kernel over all
rays in one call, used everywhere) and :func:`cast_rays_reference` (plain Python, the readable,
tested reference: read it first). The kernel skips the cell-by-cell decisions in free space
(see the comment above ``_cast_one``) but computes every range with the reference's
arithmetic, so the two agree bit for bit in practice; the tests require 1e-9 m.

The grid is duck-typed: anything with ``occupied`` (bool ndarray (rows, cols), row 0 at the
bottom), ``resolution`` (m per cell) and ``origin`` ((x, y) of the lower-left corner) works.
"""

from __future__ import annotations

from functools import lru_cache
import math

import numpy as np
from numba import njit

from .config import Lidar

__all__ = ["cast_rays", "cast_rays_reference", "scan", "hit_points", "AXIS_SNAP", "CORNER_TOL",
           "ORIGIN_SNAP"]

#: Direction components smaller than this (in absolute value) are treated as exactly 0.
AXIS_SNAP = 1e-12
#: Two boundary crossings closer than this (in cells) are one crossing through a corner.
CORNER_TOL = 1e-9
#: A ray origin less than this (in cells) below a cell face is moved onto it, as
#: ``OccupancyGrid.cell_of`` does (``lmcore.world.EDGE_TOL``): 3.05 / 0.05 = 60.999999999999993
#: then is cell 61, as written.
ORIGIN_SNAP = 1e-9


def _cell_coordinate(p, map_p, resolution):
    """Coordinate of ``p`` (m) in cell units, moved up onto a face less than ORIGIN_SNAP away."""
    g = (p - map_p) / resolution
    face = float(math.floor(g + ORIGIN_SNAP))
    return face if face > g else g


# the same function for the kernel (the reference calls the plain one)
_cell_coordinate_jit = njit(cache=True, nogil=True)(_cell_coordinate)


# --------------------------------------------------------------------------------------------
# Fast kernel (numba). Lengths inside are in cells; the result is scaled to metres at the end.
#
# A plain Amanatides-Woo loop decides at every cell whether the ray crosses an x- or a y-face
# next; for rays at arbitrary angles that branch is unpredictable and costs more than the rest
# of the step (~60 us per scan here). So the kernel walks the ray's *major* axis (the one it
# advances fastest along) column by column: in one column the ray covers at most 3 cells of
# the minor axis, found from the ray's minor coordinate at the column's two faces, and those
# candidate cells (a superset of the cells the exact walk touches, widened by MARGIN) are
# tested with no data-dependent branch. Only in a column whose candidates hold an occupied
# cell does the kernel run the exact walk (the same arithmetic as the reference), started at
# the column's entry. The exact walk's state is the cell alone (its t values are recomputed
# from the cell's faces), so it can be restarted anywhere its cell is known without doubt.
# --------------------------------------------------------------------------------------------

#: Width (cells) by which the candidate cells of a column are widened, and the minimum distance
#: of the ray's minor coordinate from a face for the exact walk to be restarted there. Much
#: larger than CORNER_TOL and the rounding of the coordinates (< 1e-12 cell), much smaller than
#: a cell.
MARGIN = 1e-6

# The exact walk's outcomes.
_WALKING, _HIT, _NO_HIT = 0, 1, 2


@njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _walk_exact(flat, a, b, t_a, t_b, step_a, step_b, face_a, face_b, g_a, g_b, inv_a, inv_b,
                n_a, n_b, stride_a, stride_b, t_limit, until_a):
    """Exact Amanatides-Woo steps from cell ``(a, b)`` until the walk leaves column ``until_a``.

    ``a`` indexes the major axis, ``b`` the minor one; ``t_a``, ``t_b`` are the parameters of
    the next face crossings on each. Returns ``(outcome, t, a, b, t_a, t_b)``: ``_HIT`` with
    the entry ``t`` of the first occupied cell, ``_NO_HIT`` (past ``t_limit`` or out of the
    map), or ``_WALKING`` with the state in the first cell beyond column ``until_a``.
    """
    t = 0.0
    while (a - until_a) * step_a <= 0:
        if t_a < t_b - CORNER_TOL:  # crosses a major-axis face first
            t = t_a
            if t > t_limit:
                return _NO_HIT, t, a, b, t_a, t_b
            a += step_a
            if a < 0 or a >= n_a:
                return _NO_HIT, t, a, b, t_a, t_b
            t_a = (a + face_a - g_a) * inv_a
        elif t_b < t_a - CORNER_TOL:  # crosses a minor-axis face first
            t = t_b
            if t > t_limit:
                return _NO_HIT, t, a, b, t_a, t_b
            b += step_b
            if b < 0 or b >= n_b:
                return _NO_HIT, t, a, b, t_a, t_b
            t_b = (b + face_b - g_b) * inv_b
        else:  # through a corner: the two cells beside it are touched, then the diagonal one
            t = min(t_a, t_b)
            if t > t_limit:
                return _NO_HIT, t, a, b, t_a, t_b
            a2 = a + step_a
            b2 = b + step_b
            if 0 <= a2 < n_a and flat[a2 * stride_a + b * stride_b]:
                return _HIT, t, a, b, t_a, t_b
            if 0 <= b2 < n_b and flat[a * stride_a + b2 * stride_b]:
                return _HIT, t, a, b, t_a, t_b
            a = a2
            b = b2
            if a < 0 or a >= n_a or b < 0 or b >= n_b:
                return _NO_HIT, t, a, b, t_a, t_b
            t_a = (a + face_a - g_a) * inv_a
            t_b = (b + face_b - g_b) * inv_b
        if flat[a * stride_a + b * stride_b]:
            return _HIT, t, a, b, t_a, t_b
    return _WALKING, t, a, b, t_a, t_b


@njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _cast_one(flat, rows, cols, gx, gy, dx, dy, t_limit):
    """Entry parameter (cells) of the first occupied cell along one ray; ``inf`` for none.

    ``flat`` is the C-order ravel of ``occupied`` (rows, cols); ``(gx, gy)`` the origin and
    ``(dx, dy)`` the unit direction (already snapped), both in cell units; ``t_limit`` the
    maximum range in cells.
    """
    inf = np.inf
    # 1. An origin inside the map in an occupied cell: 0 in every direction, even pointing
    #    straight out of the map from its edge.
    inside = 0.0 <= gx < cols and 0.0 <= gy < rows
    if inside and flat[int(gy) * cols + int(gx)]:
        return 0.0

    # 2. Clip the ray to the map rectangle [0, cols] x [0, rows] (slab method). A ray parallel
    #    to an axis and outside that slab never enters; the slab's far edge is outside
    #    (half-open cells), so a ray running along it never enters either.
    t_enter = 0.0
    t_exit = inf
    inv_dx = 0.0
    inv_dy = 0.0
    if dx == 0.0:
        if gx < 0.0 or gx >= cols:
            return inf
    else:
        inv_dx = 1.0 / dx
        t0 = (0.0 - gx) * inv_dx
        t1 = (cols - gx) * inv_dx
        t_enter = max(t_enter, min(t0, t1))
        t_exit = min(t_exit, max(t0, t1))
    if dy == 0.0:
        if gy < 0.0 or gy >= rows:
            return inf
    else:
        inv_dy = 1.0 / dy
        t0 = (0.0 - gy) * inv_dy
        t1 = (rows - gy) * inv_dy
        t_enter = max(t_enter, min(t0, t1))
        t_exit = min(t_exit, max(t0, t1))

    # 3. First cell: the origin's (t_enter = 0), or the one where the ray enters the map
    #    (clamped, as the entry point lies on the map's edge and may round to just outside).
    if inside:
        col = int(gx)
        row = int(gy)
    else:
        if t_enter >= t_exit or t_enter > t_limit:
            return inf  # misses the map, touches only its edge, or enters it too far away
        col = min(max(int(math.floor(gx + t_enter * dx)), 0), cols - 1)
        row = min(max(int(math.floor(gy + t_enter * dy)), 0), rows - 1)
        if flat[row * cols + col]:
            return t_enter

    # 4. Name the axes: a = major (|d_a| >= |d_b|), b = minor; strides index `flat`.
    if abs(dx) >= abs(dy):
        a, g_a, d_a, inv_a, n_a, stride_a = col, gx, dx, inv_dx, cols, 1
        b, g_b, d_b, inv_b, n_b, stride_b = row, gy, dy, inv_dy, rows, cols
    else:
        a, g_a, d_a, inv_a, n_a, stride_a = row, gy, dy, inv_dy, rows, cols
        b, g_b, d_b, inv_b, n_b, stride_b = col, gx, dx, inv_dx, cols, 1
    step_a = 1 if d_a > 0.0 else -1
    step_b = 1 if d_b > 0.0 else (-1 if d_b < 0.0 else 0)
    face_a = 1 if d_a > 0.0 else 0  # a cell is left through its face a + face_a
    face_b = 1 if d_b > 0.0 else 0
    # Amanatides-Woo: t of the next face crossing on each axis, recomputed from the face (not
    # accumulated), so a wall's face is found to rounding, with no drift.
    t_a = (a + face_a - g_a) * inv_a
    t_b = (b + face_b - g_b) * inv_b if step_b != 0 else inf
    slope = d_b * inv_a  # minor coordinate per unit of major coordinate
    column_rise = slope * step_a  # ... per column, in walk order
    b_top = n_b - 0.5  # clamp for the minor coordinate: int() of it is the last cell
    # Last column the walk can reach before max range or the map's edge (MARGIN: one more
    # column when the ray ends within MARGIN of a face).
    t_end = min(t_limit, t_exit)
    a_last = int(math.floor(g_a + t_end * d_a + step_a * MARGIN))
    a_last = min(max(a_last, 0), n_a - 1)

    while True:
        # 5. Filter: the first column from `a` on whose candidate cells hold an occupied one.
        n_columns = (a_last - a) * step_a + 1
        if n_columns <= 0:
            return inf
        b_in = g_b + (a + (1 - face_a) - g_a) * slope  # minor coordinate at the entry face
        if step_b == 0:  # the ray never leaves its row (column): one exact candidate
            b_lo = b + 0.5
            b_hi = b + 0.5
        else:
            b_lo = min(b_in, b_in + column_rise) - MARGIN
            b_hi = max(b_in, b_in + column_rise) + MARGIN
        base = a * stride_a
        flagged = -1
        for k in range(n_columns):
            # Clamping in floating point first makes int() (truncation) a floor, and keeps
            # every read inside the array.
            lo = int(min(max(b_lo, 0.0), b_top))
            hi = int(min(max(b_hi, 0.0), b_top))
            # uint64 indices: numba then emits no negative-index wraparound code.
            if flat[np.uint64(base + lo * stride_b)] | flat[np.uint64(base + hi * stride_b)]:
                flagged = k
                break
            if hi - lo >= 2 and flat[np.uint64(base + (lo + 1) * stride_b)]:  # only near 45 deg
                flagged = k
                break
            b_lo += column_rise
            b_hi += column_rise
            base += step_a * stride_a
        if flagged < 0:
            return inf
        target = a + flagged * step_a

        # 6. Restart the exact walk at the target column's entry when its cell is certain:
        #    the minor coordinate there is more than MARGIN from a face (no corner within
        #    CORNER_TOL either) and inside the map. Otherwise it walks on from where it is.
        if target != a:
            entry_face = target + (1 - face_a)
            b_t = b
            certain = True
            if step_b != 0:
                b_entry = g_b + (entry_face - g_a) * slope
                b_floor = math.floor(b_entry)
                b_t = int(b_floor)
                certain = (MARGIN < b_entry - b_floor < 1.0 - MARGIN) and 0 <= b_t < n_b
            if certain:
                t = (entry_face - g_a) * inv_a  # the t_a the walk would have had there
                if t > t_limit:
                    return inf
                a = target
                b = b_t
                if flat[a * stride_a + b * stride_b]:
                    return t
                t_a = (a + face_a - g_a) * inv_a
                t_b = (b + face_b - g_b) * inv_b if step_b != 0 else inf

        # 7. Exact steps through the target column; on leaving it, back to the filter.
        outcome, t, a, b, t_a, t_b = _walk_exact(
            flat, a, b, t_a, t_b, step_a, step_b, face_a, face_b, g_a, g_b, inv_a, inv_b,
            n_a, n_b, stride_a, stride_b, t_limit, target)
        if outcome == _HIT:
            return t
        if outcome == _NO_HIT:
            return inf


# error_model='numpy': no ZeroDivisionError checks (every divisor is known non-zero).
@njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _cast_rays_kernel(occupied, resolution, map_x, map_y, x, y, angles, angle_offset,
                      max_range, out):
    """Fill ``out[i]`` with the range (m) of the ray at ``angles[i] + angle_offset``.

    ``occupied`` is C-contiguous bool (rows, cols); ``(map_x, map_y)`` the map's lower-left
    corner (m); ``(x, y)`` the ray origin (m). See the module docstring for the conventions.
    """
    rows, cols = occupied.shape
    flat = occupied.reshape(-1)
    gx = _cell_coordinate_jit(x, map_x, resolution)  # origin in cell units
    gy = _cell_coordinate_jit(y, map_y, resolution)
    t_limit = max_range / resolution  # max range in cell units (inf stays inf)
    for i in range(angles.shape[0]):
        angle = angles[i] + angle_offset
        if not math.isfinite(angle):
            out[i] = np.nan  # no direction, no answer
            continue
        dx = math.cos(angle)
        dy = math.sin(angle)
        if abs(dx) < AXIS_SNAP:
            dx = 0.0
        if abs(dy) < AXIS_SNAP:
            dy = 0.0
        # + 0.0 turns a -0.0 (a ray leaving a face it starts on, backwards) into 0.0; min():
        # a hit accepted at t <= t_limit may round to one ulp above max_range in metres.
        r = _cast_one(flat, rows, cols, gx, gy, dx, dy, t_limit) * resolution + 0.0
        out[i] = r if r <= max_range else (max_range if r < np.inf else np.inf)
    return out


def _kernel_grid(grid):
    """``(occupied, resolution, x0, y0)`` of a grid, with ``occupied`` C-contiguous bool."""
    occupied = grid.occupied
    # Convert only when needed: the usual grid already is C-contiguous bool, and a copy of a
    # 800 x 800 map would cost more than the scan itself.
    if occupied.dtype != np.bool_ or not occupied.flags.c_contiguous:
        occupied = np.ascontiguousarray(occupied, dtype=np.bool_)
    if occupied.ndim != 2:
        raise ValueError(f"grid.occupied must be 2-D (rows, cols), got shape {occupied.shape}")
    resolution = float(grid.resolution)
    if not resolution > 0.0:
        raise ValueError(f"grid.resolution must be > 0, got {resolution}")
    origin = grid.origin
    return occupied, resolution, float(origin[0]), float(origin[1])


def _as_angles(angles):
    angles = np.asarray(angles, dtype=np.float64)
    if angles.ndim != 1:
        angles = angles.reshape(-1)
    # one numba specialisation only: C-contiguous, writable float64 (the kernel never writes it)
    if not (angles.flags.c_contiguous and angles.flags.writeable):
        angles = np.array(angles, dtype=np.float64, order="C")
    return angles


def _check_out(out, n):
    if out is None:
        return np.empty(n, dtype=np.float64)
    if not (isinstance(out, np.ndarray) and out.shape == (n,) and out.dtype == np.float64
            and out.flags.c_contiguous and out.flags.writeable):
        raise ValueError(f"out must be a writable C-contiguous float64 array of shape ({n},)")
    return out


def _run_kernel(grid, origin_xy, angles, angle_offset, max_range, out):
    """Validate the scalars and run the kernel (the shared body of cast_rays and scan)."""
    occupied, resolution, x0, y0 = _kernel_grid(grid)
    x, y = float(origin_xy[0]), float(origin_xy[1])
    max_range = float(max_range)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"ray origin must be finite, got ({x}, {y})")
    if not max_range >= 0.0:
        raise ValueError(f"max_range must be >= 0 (inf allowed), got {max_range}")
    out = _check_out(out, angles.shape[0])
    return _cast_rays_kernel(occupied, resolution, x0, y0, x, y, angles, float(angle_offset),
                             max_range, out)


def cast_rays(grid, origin_xy, angles, max_range, out=None):
    """Range of each ray from ``origin_xy`` to the first occupied cell (exact traversal).

    Parameters
    ----------
    grid : OccupancyGrid
        Any object with ``occupied`` (bool ndarray (rows, cols), row 0 at the bottom),
        ``resolution`` (m per cell) and ``origin`` ((x, y) of the lower-left corner, m).
    origin_xy : array_like, shape (2,)
        Ray origin ``(x, y)`` in metres, world frame; finite. May lie outside the map.
    angles : array_like, shape (n,)
        World-frame ray directions in radians (counter-clockwise from +x). A scalar is one
        ray.
    max_range : float
        Maximum range in metres, ``>= 0`` (``inf``: the rays stop only at the map's edge).
    out : numpy.ndarray, shape (n,), float64, optional
        Written in place and returned (avoids an allocation in a loop).

    Returns
    -------
    numpy.ndarray, shape (n,), float64
        Distance in metres at which each ray enters its first occupied cell, in
        ``[0, max_range]``; ``0.0`` if the origin's cell is occupied; ``inf`` for no occupied
        cell within ``max_range``; ``nan`` for a non-finite angle.

    Raises
    ------
    ValueError
        For a non-finite origin, a negative or NaN ``max_range``, a grid resolution
        ``<= 0`` or an unsuitable ``out``.
    """
    return _run_kernel(grid, origin_xy, _as_angles(angles), 0.0, max_range, out)


@lru_cache(maxsize=64)
def _cached_relative_angles(lidar: Lidar) -> np.ndarray:
    # Kept writable (never handed out): a read-only array would make numba compile, and cache,
    # a second specialisation of the kernel.
    return np.ascontiguousarray(lidar.relative_angles(), dtype=np.float64)


def _relative_angles(lidar) -> np.ndarray:
    """``lidar.relative_angles()``, computed once per (frozen, hashable) Lidar."""
    # Lidar.relative_angles() costs ~9 us (np.linspace), a quarter of a scan.
    try:
        return _cached_relative_angles(lidar)
    except TypeError:  # an unhashable lidar-like object: no caching
        return np.ascontiguousarray(lidar.relative_angles(), dtype=np.float64)


def scan(grid, position, heading, lidar: Lidar, out=None):
    """One LiDAR scan: the ranges of the rays at ``lidar.angles(heading)`` (method.md §2).

    Parameters
    ----------
    grid : OccupancyGrid
        The world (see :func:`cast_rays`).
    position : array_like, shape (2,)
        Sensor position ``X(t)`` in metres.
    heading : float
        Heading ``psi_t`` in radians; the field of view is centred on it.
    lidar : lmcore.config.Lidar
        Field of view, number of rays and range ``rho0`` (m).
    out : numpy.ndarray, shape (n_rays,), float64, optional
        Written in place and returned.

    Returns
    -------
    numpy.ndarray, shape (n_rays,), float64
        Ranges in metres, ``inf`` for no return within ``lidar.range``; ray ``k`` points along
        ``lidar.angles(heading)[k]``. Identical to
        ``cast_rays(grid, position, lidar.angles(heading), lidar.range)``.
    """
    # heading is added inside the kernel: the same float sum as Lidar.angles(heading), without
    # the temporary array.
    return _run_kernel(grid, position, _relative_angles(lidar), heading, lidar.range, out)


def hit_points(position, angles, ranges):
    """The finite returns as world points, ``S(t)`` of method.md §2.

    Parameters
    ----------
    position : array_like, shape (2,)
        Sensor position in metres.
    angles : array_like, shape (n,)
        World-frame ray angles in radians.
    ranges : array_like, shape (n,)
        Ranges in metres (``inf`` = no return).

    Returns
    -------
    numpy.ndarray, shape (k, 2)
        ``position + r * [cos(angle), sin(angle)]`` for the ``k`` finite ranges, in ray order;
        shape (0, 2) when there is none.
    """
    position = np.asarray(position, dtype=np.float64)
    angles = np.asarray(angles, dtype=np.float64)
    ranges = np.asarray(ranges, dtype=np.float64)
    finite = np.isfinite(ranges)
    r = ranges[finite]
    a = angles[finite]
    return position + np.column_stack((r * np.cos(a), r * np.sin(a)))


# Fast path of hit_points (numba), used by the simulator at every step: ~8 us of NumPy calls
# on 181 rays, ~1 us here. The same arithmetic (np.cos / np.sin are libm's, as here), so the
# same points to the bit; tests/test_fast_paths.py checks it.


@njit(cache=True, nogil=True, error_model="numpy")
def _hit_points_kernel(x, y, angles, ranges):
    """``S(t)``, shape (k, 2), of :func:`hit_points` for the finite ranges, in ray order."""
    k = 0
    for i in range(ranges.shape[0]):
        if math.isfinite(ranges[i]):
            k += 1
    points = np.empty((k, 2))
    k = 0
    for i in range(ranges.shape[0]):
        r = ranges[i]
        if math.isfinite(r):
            points[k, 0] = x + r * math.cos(angles[i])
            points[k, 1] = y + r * math.sin(angles[i])
            k += 1
    return points


def _hit_points_fast(position, angles, ranges):
    """:func:`hit_points` through :func:`_hit_points_kernel` (the same points)."""
    return _hit_points_kernel(float(position[0]), float(position[1]),
                              np.ascontiguousarray(angles, dtype=np.float64),
                              np.ascontiguousarray(ranges, dtype=np.float64))


# --------------------------------------------------------------------------------------------
# Reference (plain Python): the same traversal, written to be read. Used by the tests.
# --------------------------------------------------------------------------------------------


def _snap(c: float) -> float:
    return 0.0 if abs(c) < AXIS_SNAP else c


def _slab(g: float, d: float, inv_d: float, n: int) -> tuple[float, float] | None:
    """Parameter interval in which ``g + t*d`` lies in ``[0, n]`` (None: never, d == 0)."""
    if d == 0.0:
        return (-math.inf, math.inf) if 0.0 <= g < n else None
    t0, t1 = (0.0 - g) * inv_d, (n - g) * inv_d
    return (t0, t1) if t0 <= t1 else (t1, t0)


def _next_boundary_t(cell: int, step: int, g: float, inv_d: float) -> float:
    """``t`` at which the ray leaves ``cell`` along one axis (the face it moves towards)."""
    if step == 0:
        return math.inf
    return (cell + (step > 0) - g) * inv_d


def _cells_entered(gx, gy, dx, dy, rows, cols):
    """Yield ``(t, row, col)`` for every cell the ray enters inside the map, in order.

    The traversal of Amanatides & Woo (1987): from the current cell, the ray next crosses
    whichever face, vertical or horizontal, it reaches first (smaller ``t``), into the cell
    beyond it. ``t`` of a face is computed from the face itself, not accumulated.
    ``t`` is the entry parameter in cells. The first item is the origin's cell (or the map
    entry cell) at ``t_enter``; at a corner the two cells beside it are yielded (same ``t``)
    before the diagonal one. Cells outside the map are not yielded; the walk ends when the ray
    leaves the map.
    """
    inv_dx = 1.0 / dx if dx != 0.0 else 0.0
    inv_dy = 1.0 / dy if dy != 0.0 else 0.0
    if 0.0 <= gx < cols and 0.0 <= gy < rows:  # origin inside the map: start in its cell
        t_enter, col, row = 0.0, math.floor(gx), math.floor(gy)
    else:  # clip the ray to the map rectangle; start in the cell where it enters
        sx = _slab(gx, dx, inv_dx, cols)
        sy = _slab(gy, dy, inv_dy, rows)
        if sx is None or sy is None:
            return  # parallel to an axis, outside the map's slab
        t_enter = max(0.0, sx[0], sy[0])
        if t_enter >= min(sx[1], sy[1]):
            return  # misses the map (or only touches its edge)
        # the entry point lies on the map's edge and may round to just outside: clamp
        col = min(max(math.floor(gx + t_enter * dx), 0), cols - 1)
        row = min(max(math.floor(gy + t_enter * dy), 0), rows - 1)
    yield t_enter, row, col

    step_x = (dx > 0.0) - (dx < 0.0)
    step_y = (dy > 0.0) - (dy < 0.0)
    inside = lambda r, c: 0 <= r < rows and 0 <= c < cols  # noqa: E731
    while True:
        t_x = _next_boundary_t(col, step_x, gx, inv_dx)
        t_y = _next_boundary_t(row, step_y, gy, inv_dy)
        if t_x < t_y - CORNER_TOL:  # crosses a vertical face first
            t, col = t_x, col + step_x
        elif t_y < t_x - CORNER_TOL:  # crosses a horizontal face first
            t, row = t_y, row + step_y
        else:  # through a corner: the side cells are touched at the same t
            t = min(t_x, t_y)
            for r, c in ((row, col + step_x), (row + step_y, col)):
                if inside(r, c):
                    yield t, r, c
            row, col = row + step_y, col + step_x
        if not inside(row, col):
            return
        yield t, row, col


def cast_rays_reference(grid, origin_xy, angles, max_range):
    """Plain-Python reference of :func:`cast_rays` (same traversal, same conventions).

    Parameters and returns as :func:`cast_rays`. Slow (a Python loop over the cells of every
    ray); meant for tests and for reading.
    """
    occupied = np.asarray(grid.occupied, dtype=bool)
    rows, cols = occupied.shape
    res = float(grid.resolution)
    # the origin in cell units (snapped onto a face just above, as cell_of does)
    gx = _cell_coordinate(float(origin_xy[0]), float(grid.origin[0]), res)
    gy = _cell_coordinate(float(origin_xy[1]), float(grid.origin[1]), res)
    t_limit = float(max_range) / res
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    ranges = np.full(angles.shape[0], np.inf)
    for i, angle in enumerate(angles):
        if not math.isfinite(angle):
            ranges[i] = math.nan  # no direction, no answer
            continue
        dx, dy = _snap(math.cos(angle)), _snap(math.sin(angle))
        for t, row, col in _cells_entered(gx, gy, dx, dy, rows, cols):
            if t > t_limit:
                break  # the next cell lies beyond max range: no return
            if occupied[row, col]:
                # + 0.0: -0.0 -> 0.0; min: t * res may round to just above max_range
                ranges[i] = min(t * res + 0.0, float(max_range))
                break
    return ranges
