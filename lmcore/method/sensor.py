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
  ``floor((p - origin) / res)``, as :meth:`lmcore.method.world.OccupancyGrid.cell_of` computes it.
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

An episode casts its rays through a :class:`PreparedGrid` instead, built once per episode:
with a free-space map of the grid, a ray jumps over free space and walks the rest with the
kernel's filter and exact walk (see the comment above ``_free_space_map``); the same ranges
as the reference, to the bit, at ~8 us instead of ~33 us for a 181-ray scan of 5 m on the
bundled maps. :func:`cast_rays` and :func:`scan` take that path too from their second call on
one ``occupied`` array: they keep the array's map with a copy of the array, and check before
every use that the cells within the rays' reach are still the copy's (~2 us), so a grid
changed in place is never scanned with a stale map.

The grid is duck-typed: anything with ``occupied`` (bool ndarray (rows, cols), row 0 at the
bottom), ``resolution`` (m per cell) and ``origin`` ((x, y) of the lower-left corner) works.
"""

from __future__ import annotations

from functools import lru_cache
import math
import weakref

import numpy as np

from lmcore.config import Lidar
from lmcore.fastpath import njit

__all__ = ["cast_rays", "cast_rays_reference", "scan", "hit_points", "Scanner", "PreparedGrid",
           "relative_angles", "checked_origin", "AXIS_SNAP", "CORNER_TOL",
           "ORIGIN_SNAP"]

#: Direction components smaller than this (in absolute value) are treated as exactly 0.
AXIS_SNAP = 1e-12
#: Two boundary crossings closer than this (in cells) are one crossing through a corner.
CORNER_TOL = 1e-9
#: A ray origin less than this (in cells) below a cell face is moved onto it, as
#: ``OccupancyGrid.cell_of`` does (``lmcore.method.world.EDGE_TOL``): 3.05 / 0.05 = 60.999999999999993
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


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _axis_slab(g, d, n):
    """One axis of the slab method: ``(meets, inv_d, t_lo, t_hi)`` for the ray ``g + t d``
    (cells) and the slab ``[0, n]``.

    ``inv_d`` is ``1 / d`` (0 for ``d == 0``) and ``[t_lo, t_hi]`` the parameters in the
    slab. A ray parallel to the axis meets it (for every ``t``) only from inside; the slab's
    far edge is outside (half-open cells), so a ray running along it never meets it.
    """
    if d == 0.0:
        return 0.0 <= g < n, 0.0, -np.inf, np.inf
    inv_d = 1.0 / d
    t0 = (0.0 - g) * inv_d
    t1 = (n - g) * inv_d
    return True, inv_d, min(t0, t1), max(t0, t1)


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

    # 2. Clip the ray to the map rectangle [0, cols] x [0, rows] (slab method).
    in_x, inv_dx, tx_lo, tx_hi = _axis_slab(gx, dx, cols)
    in_y, inv_dy, ty_lo, ty_hi = _axis_slab(gy, dy, rows)
    if not (in_x and in_y):
        return inf
    t_enter = max(0.0, tx_lo, ty_lo)
    t_exit = min(tx_hi, ty_hi)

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

    # 4.-7. From that cell on, the column filter and the exact walk.
    return _march(flat, rows, cols, gx, gy, dx, dy, inv_dx, inv_dy, t_limit, t_exit, col,
                  row)


@njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _march(flat, rows, cols, gx, gy, dx, dy, inv_dx, inv_dy, t_limit, t_exit, col, row):
    """Entry parameter (cells) of the first occupied cell along one ray from the free cell
    ``(col, row)`` on; ``inf`` for none. Steps 4-7 of :func:`_cast_one`.

    ``(col, row)`` must be a cell the ray certainly passes through (its origin's, or one
    whose face is more than MARGIN from the ray's point inside it), free, and every cell the
    ray touches before it free too; ``inv_dx``, ``inv_dy`` are ``1 / dx``, ``1 / dy`` (0 for
    a zero component) and ``t_exit`` the parameter where the ray leaves the map rectangle.
    """
    inf = np.inf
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


# --------------------------------------------------------------------------------------------
# Fast kernel of an episode (numba), through a PreparedGrid: free space is skipped exactly.
#
# The simulator and the predictors cast all their rays on one grid for a whole episode, so
# it pays to look at the grid once: PreparedGrid builds a free-space map (_free_space_map),
# the chessboard distance in blocks of 8 x 8 cells to the nearest block holding an occupied
# cell. From it, _free_reach finds how far a ray certainly runs in free space, hopping from
# the free square around one point to the free square around the point where the ray leaves
# it (~3/4 of the rays of a bundled episode are free up to their range: inf at once). Any
# other ray runs on from inside that free stretch (_walk_from) with the cast_rays kernel's
# column filter and exact walk (_march): the walk's state is its cell alone (its t values
# are recomputed from the cell's faces), the cell that holds a point of the ray more than
# MARGIN from every face is certain, and the cells before it are free. So the ranges are
# the reference's, to the bit.
# --------------------------------------------------------------------------------------------

#: Blocks of the free-space map are 2**FREE_BLOCK_SHIFT cells square.
FREE_BLOCK_SHIFT = 3
#: Largest chessboard distance (in blocks) the free-space map records: 24 blocks of 8 cells
#: are 9.6 m at 0.05 m, more than a LiDAR range; a larger true distance is recorded as 24 (a
#: smaller free square than there is, which is safe).
FREE_DISTANCE_CAP = 24


def _free_space_map(occupied: np.ndarray, shift: int,
                    cap: int = FREE_DISTANCE_CAP) -> tuple[np.ndarray, int]:
    """The free-space map of ``occupied``: per block of ``2**shift`` x ``2**shift`` cells, the
    chessboard distance (in blocks, at most ``cap``) to the nearest block holding an occupied
    cell.

    0 for a block holding one; ``d >= 1`` means every cell of the ``(2d - 1)`` x ``(2d - 1)``
    blocks centred on it is free (outside the map counts as free). Returns the map raveled
    (C order, int32) and its number of block columns. Plain NumPy (~0.3 ms for 800 x 800
    cells, nothing to compile): the distance is the number of one-block dilations of the
    occupied blocks that a block stays outside of.
    """
    rows, cols = occupied.shape
    size = 1 << shift
    n_br, n_bc = -(-rows // size), -(-cols // size)
    if rows % size or cols % size or not occupied.flags.c_contiguous:
        padded = np.zeros((n_br * size, n_bc * size), dtype=np.bool_)  # outside: free
        padded[:rows, :cols] = occupied
    else:
        padded = occupied
    # a block row is `size` cell rows, each n_bc words of `size` bytes: a block holds an
    # occupied cell when one of its words is non-zero
    if size <= 8:
        held = padded.view(np.dtype(f"u{size}")).reshape(n_br, size, n_bc).any(axis=1)
    else:
        held = padded.reshape(n_br, size, n_bc, size).any(axis=(1, 3))
    dist = np.zeros((n_br, n_bc), dtype=np.int32)
    if not held.any():
        dist[...] = cap
        return dist.reshape(-1), n_bc
    reached = held  # blocks within the current distance of an occupied one
    grown = np.empty_like(held)
    for _ in range(cap):
        unreached = ~reached
        if not unreached.any():
            break
        dist += unreached
        grown[...] = reached  # one dilation by the 3 x 3 blocks: rows, then columns
        grown[1:] |= reached[:-1]
        grown[:-1] |= reached[1:]
        reached = grown.copy()
        reached[:, 1:] |= grown[:, :-1]
        reached[:, :-1] |= grown[:, 1:]
    return dist.reshape(-1), n_bc


#: Free-space maps of the grids seen lately, id(occupied) -> (weakref to the array, a copy of
#: it as it was, the map): checked against the array at every use, so never stale.
_FREE_SPACE_CACHE: dict = {}
#: Arrays :func:`scan` and :func:`cast_rays` met once, id(occupied) -> weakref: a second call
#: on one of them builds its free-space map (a one-off scan does not pay ~0.4 ms for it).
_MET_ONCE: dict = {}


@njit(cache=True, nogil=True, boundscheck=False)
def _same_words(a, b, r0, r1, c0, c1):
    """Whether ``a[r0:r1, c0:c1]`` equals ``b[r0:r1, c0:c1]``, for two C-contiguous 2-D
    integer arrays of one shape and a non-empty window: a row at a time, with unsigned
    indices and no early exit inside a row (a loop the compiler vectorises)."""
    cols = a.shape[1]
    fa = a.reshape(-1)
    fb = b.reshape(-1)
    n = np.uint64(c1 - c0)
    for r in range(r0, r1):
        start = np.uint64(r * cols + c0)
        acc = fa[start] ^ fa[start]  # 0, of the arrays' type
        for k in range(n):
            i = start + k
            acc |= fa[i] ^ fb[i]
        if acc != 0:
            return False
    return True


def _same_cells(a, b, window) -> bool:
    """Whether the bool arrays ``a`` and ``b`` (C-contiguous, one shape) hold the same cells in
    ``window = (r0, r1, c0, c1)``: compared eight cells to a word when the rows allow it
    (~1.5 us for the 200 x 200 cells around a 5 m scan), else a cell to a byte."""
    r0, r1, c0, c1 = window
    if a.shape[1] % 8 == 0:
        a64, b64 = a.view(np.uint64), b.view(np.uint64)
        if a64.flags.aligned and b64.flags.aligned:
            return _same_words(a64, b64, r0, r1, c0 >> 3, (c1 + 7) >> 3)
    return _same_words(a.view(np.uint8), b.view(np.uint8), r0, r1, c0, c1)


def _cached_free_space_map(occupied: np.ndarray,
                           window: tuple[int, int, int, int] | None = None
                           ) -> tuple[np.ndarray, int]:
    """:func:`_free_space_map` of ``occupied``, reused while the array holds the same cells.

    An episode's grid is usually the grid of the episode before (a scenario run again, a
    batch): comparing it with a copy (~40 us for 800 x 800 cells) is cheaper than the map
    (~0.3 ms). The array is compared cell by cell, so a grid changed in place gets a new map.

    With ``window = (r0, r1, c0, c1)`` only the cells ``occupied[r0:r1, c0:c1]`` are compared
    (~2 us for the 200 x 200 cells around a 5 m scan): enough for rays that touch no cell
    outside the window, as the map is only ever trusted on the cells a ray touches (a free
    square found in the map is free where the ray crosses it). A change there builds a new map.
    """
    key = id(occupied)
    entry = _FREE_SPACE_CACHE.get(key)
    if entry is not None:
        ref, snapshot, result = entry
        if ref() is occupied:
            if window is None:
                same = np.array_equal(snapshot, occupied)
            else:
                same = _same_cells(occupied, snapshot, window)
            if same:
                return result
    result = _free_space_map(occupied, FREE_BLOCK_SHIFT)
    if len(_FREE_SPACE_CACHE) >= 8:
        _FREE_SPACE_CACHE.pop(next(iter(_FREE_SPACE_CACHE)), None)
    _FREE_SPACE_CACHE[key] = (weakref.ref(occupied), occupied.copy(), result)
    return result


def _ray_window(occupied, resolution, x0, y0, x, y, max_range):
    """``(r0, r1, c0, c1)``: the cells of ``occupied`` that a ray from ``(x, y)`` (m, inside the
    map) touches up to ``max_range`` (m) lie in ``[r0, r1) x [c0, c1)`` (two cells of slack);
    the whole map for an infinite range."""
    rows, cols = occupied.shape
    reach = max_range / resolution  # cells
    if not math.isfinite(reach):
        return 0, rows, 0, cols
    gx = (x - x0) / resolution
    gy = (y - y0) / resolution
    return (max(0, math.floor(gy - reach) - 2), min(rows, math.floor(gy + reach) + 3),
            max(0, math.floor(gx - reach) - 2), min(cols, math.floor(gx + reach) + 3))


def _free_space_map_for_rays(grid, occupied, resolution, x0, y0, x, y, max_range):
    """The free-space map ``(blocks, n_block_cols)`` for :func:`scan` and :func:`cast_rays`
    from ``(x, y)``, or None for the plain kernel: at the first call on an array, for an
    origin outside the map and for a grid whose ``occupied`` had to be converted (a new array
    at every call)."""
    if occupied is not grid.occupied:
        return None
    rows, cols = occupied.shape
    if not (x0 <= x < x0 + cols * resolution and y0 <= y < y0 + rows * resolution):
        return None  # the kernel's clipping path
    key = id(occupied)
    if key not in _FREE_SPACE_CACHE or _FREE_SPACE_CACHE[key][0]() is not occupied:
        ref = _MET_ONCE.get(key)
        if ref is None or ref() is not occupied:
            if len(_MET_ONCE) >= 64:
                _MET_ONCE.pop(next(iter(_MET_ONCE)), None)
            _MET_ONCE[key] = weakref.ref(occupied)
            return None
    return _cached_free_space_map(
        occupied, _ray_window(occupied, resolution, x0, y0, x, y, max_range))


#: Most free squares :func:`_free_reach` hops through (1 to 3 in practice).
_MAX_HOPS = 6


@njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _free_reach(blocks, shift, n_block_cols, rows, cols, gx, gy, dx, dy, t_limit):
    """How far (cells) the ray from ``(gx, gy)`` along ``(dx, dy)`` certainly runs in free
    space; ``inf`` when it does up to ``t_limit`` (its range is then ``inf``).

    The free box of a point is the free square of its block in the free-space map, less
    MARGIN (every cell whose closed square meets it is free). The ray runs in the origin's
    box up to where it leaves it, then in the box of that point, and so on: each piece lies
    in one box (boxes are convex), so meets no occupied cell. Stops at a point outside the
    map, in a block holding an occupied cell or outside its own box (on its margin).
    """
    inv_dx = 1.0 / dx if dx != 0.0 else 0.0
    inv_dy = 1.0 / dy if dy != 0.0 else 0.0
    t = 0.0
    px = gx
    py = gy
    for _ in range(_MAX_HOPS):
        if not (0.0 <= px < cols and 0.0 <= py < rows):
            return t
        bc = int(px) >> shift
        br = int(py) >> shift
        d = np.int64(blocks[br * n_block_cols + bc])
        if d == 0:
            return t
        # free cells: columns [(bc - d + 1) << shift, ((bc + d) << shift) - 1], rows likewise
        x_lo = ((bc - d + 1) << shift) + MARGIN
        x_hi = ((bc + d) << shift) - MARGIN
        y_lo = ((br - d + 1) << shift) + MARGIN
        y_hi = ((br + d) << shift) - MARGIN
        if not (x_lo <= px <= x_hi and y_lo <= py <= y_hi):
            return t
        t_out = np.inf  # where the ray leaves the box
        if dx > 0.0:
            t_out = (x_hi - gx) * inv_dx
        elif dx < 0.0:
            t_out = (x_lo - gx) * inv_dx
        t_y = np.inf
        if dy > 0.0:
            t_y = (y_hi - gy) * inv_dy
        elif dy < 0.0:
            t_y = (y_lo - gy) * inv_dy
        if t_y < t_out:
            t_out = t_y
        if t_out >= t_limit:
            return np.inf
        if not t_out > t:
            return t
        t = t_out
        px = gx + t * dx
        py = gy + t * dy
    return t


@njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _walk_from(flat, rows, cols, gx, gy, dx, dy, t_limit, t_free):
    """Entry parameter (cells) of the first occupied cell along one ray whose origin lies in
    a free cell of the map; ``inf`` for none: the ranges of :func:`_cells_entered`'s exact
    walk, by :func:`_march` (its column filter, then the exact walk only where it flags a
    column), started in a cell shortly before ``t_free``.

    ``flat`` is the C-order ravel of ``occupied`` (rows, cols); ``(gx, gy)`` the origin and
    ``(dx, dy)`` the unit direction (snapped), in cell units; ``t_limit`` the maximum range
    in cells; up to ``t_free`` (cells, :func:`_free_reach`) the ray runs in free space.
    """
    inf = np.inf
    # where the ray leaves the map rectangle [0, cols] x [0, rows] (the origin is inside)
    _, inv_dx, _, tx_hi = _axis_slab(gx, dx, cols)
    _, inv_dy, _, ty_hi = _axis_slab(gy, dy, rows)
    t_exit = min(tx_hi, ty_hi)
    col = int(gx)
    row = int(gy)
    # Start in a cell the ray certainly passes through, a little before t_free: one whose
    # face is more than MARGIN from the ray's point on both axes (one of three points).
    back = 0.5
    while t_free - back > 0.0 and back < 2.0:
        px = gx + (t_free - back) * dx
        py = gy + (t_free - back) * dy
        fx = math.floor(px)
        fy = math.floor(py)
        if MARGIN < px - fx < 1.0 - MARGIN and MARGIN < py - fy < 1.0 - MARGIN:
            if not (0.0 <= fx < cols and 0.0 <= fy < rows):
                return inf  # it has left the map: no return
            col = int(fx)
            row = int(fy)
            break
        back += 0.5
    # From that cell on, the column filter and the exact walk of _cast_one.
    return _march(flat, rows, cols, gx, gy, dx, dy, inv_dx, inv_dy, t_limit, t_exit, col, row)


# error_model='numpy': no ZeroDivisionError checks (every divisor is known non-zero).
@njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _scan_free_kernel(occupied, blocks, shift, n_block_cols, resolution, map_x, map_y, x, y,
                      heading, rel_angles, max_range, angles, ranges, points):
    """:func:`cast_rays` of the rays at ``rel_angles + heading`` from ``(x, y)`` (m), with the
    free-space map ``blocks``, ``shift``, ``n_block_cols``; accelerates the scans and extra
    rays of an episode (:class:`PreparedGrid`).

    Fills ``angles`` with the world angles and ``ranges`` with their ranges (m) and returns
    the number ``k`` of finite ones; with ``points`` of shape (n, 2) (n rays), fills
    ``points[:k]`` with the hit points ``S(t)`` in ray order (:func:`hit_points` of them: one
    compiled call per simulated step instead of two; a buffer of the caller's, as an
    allocation here costs ~0.5 s more compilation); with fewer rows (``_NO_POINTS``), none.
    Returns -1, and fills nothing, when the origin lies outside the map.
    """
    rows, cols = occupied.shape
    flat = occupied.reshape(-1)
    gx = _cell_coordinate_jit(x, map_x, resolution)  # origin in cell units
    gy = _cell_coordinate_jit(y, map_y, resolution)
    if not (0.0 <= gx < cols and 0.0 <= gy < rows):
        return -1
    t_limit = max_range / resolution  # max range in cell units (inf stays inf)
    in_occupied = flat[int(gy) * cols + int(gx)]  # then 0 in every direction
    with_points = points.shape[0] >= rel_angles.shape[0]
    n_hits = 0
    for i in range(rel_angles.shape[0]):
        angle = rel_angles[i] + heading  # Lidar.angles(heading)
        angles[i] = angle
        if not math.isfinite(angle):
            ranges[i] = np.nan  # no direction, no answer
            continue
        cos_a = math.cos(angle)
        sin_a = math.sin(angle)
        if in_occupied:
            r = 0.0
        else:
            dx = cos_a if abs(cos_a) >= AXIS_SNAP else 0.0
            dy = sin_a if abs(sin_a) >= AXIS_SNAP else 0.0
            t_free = _free_reach(blocks, shift, n_block_cols, rows, cols, gx, gy, dx, dy,
                                 t_limit)
            if t_free == np.inf:
                ranges[i] = np.inf  # all in free space: nothing to walk
                continue
            # + 0.0 turns a -0.0 (a ray leaving a face it starts on, backwards) into 0.0;
            # min(): a hit accepted at t <= t_limit may round to one ulp above max_range.
            r = _walk_from(flat, rows, cols, gx, gy, dx, dy, t_limit, t_free) * resolution + 0.0
            if not r < np.inf:
                ranges[i] = np.inf
                continue
            if r > max_range:
                r = max_range
        ranges[i] = r
        if with_points:  # hit_points((x, y), angles, ranges): the same cos and sin
            points[n_hits, 0] = x + r * cos_a
            points[n_hits, 1] = y + r * sin_a
        n_hits += 1
    return n_hits


#: The points buffer of a scan that wants no points.
_NO_POINTS = np.empty((0, 2))


def _scan_on_map(occupied, blocks, n_block_cols, resolution, x0, y0, x, y, heading,
                 rel_angles, max_range, angles, ranges, points):
    """Run :func:`_scan_free_kernel` with the free-space map ``(blocks, n_block_cols)``; from
    outside the map, :func:`cast_rays`'s kernel (and the points, if asked, by
    :func:`hit_points`). Fills ``angles``, ``ranges`` (and ``points``) as that kernel does;
    returns the number of hits."""
    n_hits = _scan_free_kernel(occupied, blocks, FREE_BLOCK_SHIFT, n_block_cols, resolution,
                               x0, y0, x, y, heading, rel_angles, max_range, angles, ranges,
                               points)
    if n_hits >= 0:
        return n_hits
    _cast_rays_kernel(occupied, resolution, x0, y0, x, y, rel_angles, heading, max_range,
                      ranges)
    angles[:] = rel_angles + heading
    hits = hit_points((x, y), angles, ranges)
    if points.shape[0] >= hits.shape[0]:
        points[:hits.shape[0]] = hits
    return hits.shape[0]


class PreparedGrid:
    """A grid as the kernels take it, with its free-space map (:func:`_free_space_map`).

    Built once per episode (inside the :class:`Scanner` of
    :attr:`lmcore.method.simulator.WorldContext.scanner`) and shared
    by the simulator and the predictors: their scans and extra rays then skip free space
    (:func:`_scan_free_kernel`; from an origin outside the map they fall back to
    :func:`cast_rays`'s kernel). The map is of the grid's ``occupied`` array as it is when
    built: grids are immutable by convention (``rasterize`` and the explorer make new ones;
    an episode never changes its grid), and a prepared grid lives no longer than its
    episode, so its map cannot go stale. Build a new one for a changed grid.

    Parameters
    ----------
    grid : OccupancyGrid
        Any object with ``occupied``, ``resolution`` and ``origin`` (see :func:`cast_rays`).
    """

    __slots__ = ("grid", "occupied", "resolution", "x0", "y0", "blocks", "n_block_cols",
                 "_one_angle", "_one_range")

    def __init__(self, grid):
        self.grid = grid
        self.occupied, self.resolution, self.x0, self.y0 = _kernel_grid(grid)
        self.blocks, self.n_block_cols = _cached_free_space_map(self.occupied)
        self._one_angle = np.empty(1)  # scratch of cast(): one ray, no allocation per call
        self._one_range = np.empty(1)

    def _scan(self, x, y, heading, rel_angles, max_range, angles, ranges, points):
        """:func:`_scan_on_map` on this grid and its map. Returns the number of hits."""
        return _scan_on_map(self.occupied, self.blocks, self.n_block_cols, self.resolution,
                            self.x0, self.y0, x, y, heading, rel_angles, max_range, angles,
                            ranges, points)

    def cast_rays(self, origin_xy, angles, max_range, out=None):
        """:func:`cast_rays` on this grid (the same arguments, checks and ranges)."""
        x, y, max_range = checked_origin(origin_xy, max_range)
        angles = _as_angles(angles)
        out = _check_out(out, angles.shape[0])
        self._scan(x, y, 0.0, angles, max_range, np.empty(angles.shape[0]), out, _NO_POINTS)
        return out

    def cast(self, x: float, y: float, angle: float, max_range: float) -> float:
        """Range (m) of one ray from ``(x, y)`` at ``angle``: ``self.cast_rays((x, y),
        [angle], max_range)[0]``, without the checks (``x``, ``y`` finite, ``max_range >= 0``,
        all floats). Not for two threads at once (it reuses a scratch array)."""
        self._one_angle[0] = angle
        self._scan(x, y, 0.0, self._one_angle, max_range, self._one_angle, self._one_range,
                   _NO_POINTS)
        return float(self._one_range[0])

    def scan_points(self, x: float, y: float, heading: float, rel_angles: np.ndarray,
                    max_range: float):
        """One scan from ``(x, y)`` with rays at ``heading + rel_angles``.

        Returns ``(angles, ranges, points)``: ``lidar.angles(heading)``, ``scan(grid, (x, y),
        heading, lidar)`` and ``hit_points((x, y), angles, ranges)`` for ``rel_angles =
        lidar.relative_angles()``, ``max_range = lidar.range``, without the checks (floats,
        ``rel_angles`` C-contiguous writable float64).
        """
        n = rel_angles.shape[0]
        angles = np.empty(n)
        ranges = np.empty(n)
        points = np.empty((n, 2))
        k = self._scan(x, y, heading, rel_angles, max_range, angles, ranges, points)
        return angles, ranges, points[:k]  # a view of this step's own buffer



class Scanner:
    """The robot's LiDAR set up on one map: what an episode senses with (method.md section 2).

    It owns the sensor's set-up, so that nobody else repeats it: the grid prepared for the
    kernels (:class:`PreparedGrid`, with its free-space map) and the sensor's ray angles
    relative to the heading (:func:`relative_angles`). The simulator builds one per episode
    (:attr:`lmcore.method.simulator.WorldContext.scanner`) and the predictors cast their own
    rays through it.

    Parameters
    ----------
    grid : OccupancyGrid
        The map (see :func:`cast_rays`).
    lidar : Lidar
        Field of view, ray count and range ``rho0``.

    Attributes
    ----------
    grid : PreparedGrid
    lidar : Lidar
    range : float
        ``rho0`` in metres.
    """

    __slots__ = ("grid", "lidar", "range", "_rel_angles")

    def __init__(self, grid, lidar: Lidar):
        self.grid = PreparedGrid(grid)
        self.lidar = lidar
        self.range = float(lidar.range)
        self._rel_angles = relative_angles(lidar)

    def check_origin(self, x: float, y: float) -> None:
        """Raise ValueError unless ``(x, y)`` (metres) is a finite ray origin (what
        :func:`scan` checks)."""
        checked_origin((x, y), self.range)

    def sense(self, x: float, y: float, heading: float):
        """One scan from ``(x, y)`` (metres) with heading ``heading`` (radians).

        Returns
        -------
        angles : numpy.ndarray, shape (n_rays,)
            ``lidar.angles(heading)``, radians.
        ranges : numpy.ndarray, shape (n_rays,)
            ``scan(grid, (x, y), heading, lidar)``, metres (``inf``: no return).
        points : numpy.ndarray, shape (k, 2)
            ``hit_points((x, y), angles, ranges)``, metres.
        """
        return self.grid.scan_points(x, y, heading, self._rel_angles, self.range)

    def cast(self, x: float, y: float, angle: float, max_range: float) -> float:
        """Range in metres of one ray from ``(x, y)`` at ``angle`` (radians), at most
        ``max_range`` (``inf``: no return): :meth:`PreparedGrid.cast`."""
        return self.grid.cast(x, y, angle, max_range)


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


def checked_origin(origin_xy, max_range):
    """A ray origin and range as the kernels take them, checked.

    Parameters
    ----------
    origin_xy : array_like, shape (2,)
        Ray origin ``(x, y)`` in metres.
    max_range : float
        Range in metres (``inf`` allowed).

    Returns
    -------
    tuple of float
        ``(x, y, max_range)``.

    Raises
    ------
    ValueError
        For a non-finite origin or a negative or NaN range.
    """
    x, y = float(origin_xy[0]), float(origin_xy[1])
    max_range = float(max_range)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"ray origin must be finite, got ({x}, {y})")
    if not max_range >= 0.0:
        raise ValueError(f"max_range must be >= 0 (inf allowed), got {max_range}")
    return x, y, max_range


def _run_kernel(grid, origin_xy, angles, angle_offset, max_range, out):
    """Validate the scalars and run the kernel (the shared body of cast_rays and scan)."""
    occupied, resolution, x0, y0 = _kernel_grid(grid)
    x, y, max_range = checked_origin(origin_xy, max_range)
    out = _check_out(out, angles.shape[0])
    free = _free_space_map_for_rays(grid, occupied, resolution, x0, y0, x, y, max_range)
    if free is not None:  # the episode kernel: the same ranges, free space skipped
        _scan_on_map(occupied, *free, resolution, x0, y0, x, y, float(angle_offset), angles,
                     max_range, np.empty(angles.shape[0]), out, _NO_POINTS)
        return out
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

    Notes
    -----
    From the second call on one ``occupied`` array (and an origin inside the map) the rays
    jump over free space with the array's free-space map, kept with a copy of the array and
    rebuilt when the cells within the rays' reach differ from the copy: the same ranges, at
    about a third of the time for a 5 m scan.
    """
    return _run_kernel(grid, origin_xy, _as_angles(angles), 0.0, max_range, out)


@lru_cache(maxsize=64)
def _cached_relative_angles(lidar: Lidar) -> np.ndarray:
    # Kept writable (never handed out): a read-only array would make numba compile, and cache,
    # a second specialisation of the kernel.
    return np.ascontiguousarray(lidar.relative_angles(), dtype=np.float64)


def relative_angles(lidar) -> np.ndarray:
    """``lidar.relative_angles()`` (radians, shape (n_rays,)), computed once per (frozen,
    hashable) :class:`~lmcore.config.Lidar`; C-contiguous float64, as the kernels take it.
    Treat it as read-only: it is shared."""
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
        ``cast_rays(grid, position, lidar.angles(heading), lidar.range)`` (see its Notes on
        repeated calls).
    """
    # heading is added inside the kernel: the same float sum as Lidar.angles(heading), without
    # the temporary array.
    return _run_kernel(grid, position, relative_angles(lidar), heading, lidar.range, out)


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
