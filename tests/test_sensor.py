"""Tests of lmcore.method.sensor: exact grid traversal (Amanatides-Woo), scans and hit points.

Expected ranges are computed by hand in the comments. Grids are built with a small stand-in
class (the sensor only reads ``occupied``, ``resolution`` and ``origin``), so these tests do
not depend on lmcore.method.world. Three implementations answer: the kernel of ``cast_rays`` (what it
runs at its first call on an array), the episode kernel of a ``PreparedGrid`` (free-space map;
``cast_rays`` and ``scan`` take it from their second call on an array) and the plain-Python
reference; the two kernels must agree to the bit, with each other and (on random worlds) with
the reference.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from lmcore.config import Lidar
from lmcore.method.sensor import (_FREE_SPACE_CACHE, FREE_BLOCK_SHIFT, PreparedGrid,
                           _free_space_map, _ray_window, relative_angles, _same_cells,
                           cast_rays, cast_rays_reference, hit_points, scan)

RES = 0.05  # m per cell, the project default
SQRT2 = math.sqrt(2.0)


@dataclass
class Grid:
    """Stand-in for lmcore.method.world.OccupancyGrid: the three attributes the sensor reads."""

    occupied: np.ndarray
    resolution: float = RES
    origin: tuple = (0.0, 0.0)


def empty(width_m, height_m, res=RES, origin=(0.0, 0.0)):
    return Grid(np.zeros((round(height_m / res), round(width_m / res)), bool), res, origin)


def same(a, b) -> bool:
    """Equal to the bit (nan equal to nan, 0.0 not -0.0)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def prepared(grid, origin, angles, max_range):
    """The ranges of the episode kernel (a PreparedGrid of ``grid``, built now)."""
    return PreparedGrid(grid).cast_rays(origin, angles, max_range)


def both(grid, origin, angles_deg, max_range):
    """(fast, reference) ranges for angles in degrees; the episode kernel must give the fast
    ranges to the bit."""
    angles = np.radians(np.asarray(angles_deg, dtype=float))
    fast = cast_rays(grid, origin, angles, max_range)
    assert same(prepared(grid, origin, angles, max_range), fast)
    return fast, cast_rays_reference(grid, origin, angles, max_range)


def assert_ranges(got, expected, tol=1e-9):
    got = np.asarray(got)
    expected = np.asarray(expected, dtype=float)
    assert got.shape == expected.shape
    assert np.array_equal(np.isinf(got), np.isinf(expected)), (got, expected)
    finite = np.isfinite(expected)
    np.testing.assert_allclose(got[finite], expected[finite], rtol=0, atol=tol)


# ----------------------------------------------------------------------------- walls


@pytest.fixture
def vertical_wall():
    # 10 m x 10 m, 0.05 m cells; a full column of occupied cells at col 60, i.e. x in [3.0, 3.05).
    g = empty(10.0, 10.0)
    g.occupied[:, 60] = True
    return g


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 45.0, 60.0, -30.0, -60.0])
def test_vertical_wall_range_is_d_over_cos(vertical_wall, angle_deg):
    # From (1.0, 5.0) the wall's face x = 3.0 is d = 2.0 m away along x, so the ray at angle a
    # enters it after d / cos(a): 0 deg -> 2.0; 30 deg -> 2/0.8660254 = 2.3094011;
    # 45 deg -> 2*sqrt(2) = 2.8284271; 60 deg -> 2/0.5 = 4.0 (climbing 4 sin 60 = 3.46 m: still
    # inside the 10 m map). The face is a cell boundary, so this is exact to rounding.
    fast, ref = both(vertical_wall, (1.0, 5.0), [angle_deg], 10.0)
    expected = 2.0 / math.cos(math.radians(angle_deg))
    assert_ranges(fast, [expected])
    assert_ranges(ref, [expected])


def test_vertical_wall_from_the_other_side(vertical_wall):
    # From (7.0, 5.0) looking left (180 deg) the ray enters col 60 through its right face
    # x = 3.05: 7.0 - 3.05 = 3.95 m; at 180 -+ 30 deg: 3.95 / cos 30 = 4.5611 m (moving
    # 4.5611 * sin 30 = 2.28 m up or down: inside the map). At 120 deg it would climb
    # 7.9 * sin 60 = 6.8 m and leaves the map's top edge (y = 10) first: inf.
    expected = [3.95, 3.95 / math.cos(math.radians(30)), 3.95 / math.cos(math.radians(30)),
                math.inf]
    fast, ref = both(vertical_wall, (7.0, 5.0), [180.0, 150.0, -150.0, 120.0], 20.0)
    assert_ranges(fast, expected)
    assert_ranges(ref, expected)


def test_horizontal_wall_range_is_d_over_sin():
    # A full row at row 80: y in [4.0, 4.05). From (5.0, 1.5), d = 2.5 m up to the face y = 4.
    # 90 deg -> 2.5; 60 deg -> 2.5/sin 60 = 2.8867513; 30 deg -> 2.5/0.5 = 5.0;
    # 135 deg -> 2.5*sqrt(2) = 3.5355339. Rays pointing down (-90 deg) leave the map: inf.
    g = empty(10.0, 10.0)
    g.occupied[80, :] = True
    angles = [90.0, 60.0, 30.0, 135.0, -90.0]
    expected = [2.5, 2.5 / math.sin(math.radians(60)), 5.0, 2.5 * SQRT2, math.inf]
    fast, ref = both(g, (5.0, 1.5), angles, 10.0)
    assert_ranges(fast, expected)
    assert_ranges(ref, expected)


def test_square_room_360_degree_scan():
    # A closed 4 m x 4 m room on a 0.05 m grid: walls one cell thick on the border (rows 0 and
    # 79, cols 0 and 79), so the free interior is [0.05, 3.95]^2. From the centre (2, 2) every
    # inner face is d = 1.95 m away, and a ray at angle a meets the nearer of the vertical
    # faces (d/|cos a|) and horizontal faces (d/|sin a|): range = 1.95 / max(|cos a|, |sin a|)
    # (1.95 at 0/90/180/270 deg, 1.95*sqrt(2) = 2.7577164 on the diagonals).
    g = empty(4.0, 4.0)
    g.occupied[[0, -1], :] = True
    g.occupied[:, [0, -1]] = True
    lidar = Lidar(fov_deg=360.0, n_rays=360, range=5.0)
    heading = 0.3
    angles = lidar.angles(heading)
    expected = 1.95 / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles)))
    ranges = scan(g, (2.0, 2.0), heading, lidar)
    assert ranges.shape == (360,)
    assert_ranges(ranges, expected)
    assert_ranges(cast_rays_reference(g, (2.0, 2.0), angles, lidar.range), expected)


def test_360_degree_scan_in_the_open_has_no_return():
    g = empty(20.0, 20.0)
    lidar = Lidar(fov_deg=360.0, n_rays=90, range=5.0)
    assert np.all(np.isinf(scan(g, (10.0, 10.0), 0.0, lidar)))


# ----------------------------------------------------------------------------- circle


def rasterise_circle(grid, centre, radius):
    # Same rule as lmcore.method.world.rasterize: a cell is occupied when its centre is inside.
    rows, cols = grid.occupied.shape
    xc = grid.origin[0] + (np.arange(cols) + 0.5) * grid.resolution
    yc = grid.origin[1] + (np.arange(rows) + 0.5) * grid.resolution
    X, Y = np.meshgrid(xc, yc)
    grid.occupied |= (X - centre[0]) ** 2 + (Y - centre[1]) ** 2 <= radius**2
    return grid


def ray_circle(origin, angle, centre, radius):
    """Analytic first intersection of a ray with a circle, inf when it misses."""
    d = np.array([math.cos(angle), math.sin(angle)])
    oc = np.asarray(centre, float) - np.asarray(origin, float)
    b = d @ oc  # |o + t d - c|^2 = r^2  <=>  t^2 - 2 b t + (|oc|^2 - r^2) = 0
    disc = b * b - (oc @ oc - radius**2)
    if disc < 0 or b < 0:
        return math.inf
    return b - math.sqrt(disc)


def test_filled_circle_within_one_cell_diagonal():
    # Circle c = (6, 5), r = 1.2 m; robot at (2.0, 4.3): |c - o| = sqrt(16 + 0.49) = 4.0608 m,
    # so the head-on ray meets the circle at 4.0608 - 1.2 = 2.8608 m.
    # Rasterised by cell centres, the occupied region contains the disc of radius r - h and is
    # inside the disc of radius r + h, h = res*sqrt(2)/2 = 0.0354 m (half a cell diagonal). So
    # each ray's range lies between its intersections with those two discs, and rays whose line
    # passes more than h outside the circle return inf. Rays within 30 deg of the normal
    # (line distance < r/2) are within res*sqrt(2) = 0.0707 m of the analytic intersection:
    # the bracket there is at most 2h/cos 30 = 0.082 wide, and each bound within h/cos 30.
    centre, radius, origin = (6.0, 5.0), 1.2, (2.0, 4.3)
    h = RES * SQRT2 / 2
    g = rasterise_circle(empty(10.0, 10.0), centre, radius)
    angles = np.radians(np.linspace(-40.0, 60.0, 201))
    fast = cast_rays(g, origin, angles, 8.0)
    ref = cast_rays_reference(g, origin, angles, 8.0)
    dist = math.hypot(4.0, 0.7)
    assert dist - radius == pytest.approx(2.8608, abs=1e-4)
    head_on = math.atan2(centre[1] - origin[1], centre[0] - origin[0])
    n_hit = n_head_on = 0
    for angle, r_fast, r_ref in zip(angles, fast, ref):
        line_dist = abs(math.sin(angle - head_on)) * dist  # centre to the ray's line
        if line_dist < radius - h:
            lo = ray_circle(origin, angle, centre, radius + h)
            hi = ray_circle(origin, angle, centre, radius - h)
            assert lo - 1e-9 <= r_fast <= hi + 1e-9
            n_hit += 1
            if line_dist < radius / 2:
                assert abs(r_fast - ray_circle(origin, angle, centre, radius)) <= RES * SQRT2
                n_head_on += 1
        elif line_dist > radius + h:
            assert math.isinf(r_fast)
        assert (math.isinf(r_fast) and math.isinf(r_ref)) or abs(r_fast - r_ref) <= 1e-9
    assert n_hit > 50 and n_head_on > 20  # the fan really crosses the circle


# ----------------------------------------------------------------------------- map edge, range


def test_ray_leaving_the_map_returns_inf():
    # An obstacle behind the robot does not matter; all other directions leave the 5 m map.
    g = empty(5.0, 5.0)
    g.occupied[50, 10] = True  # (0.5..0.55, 2.5..2.55): at 180 deg from (2.5, 2.52)
    fast, ref = both(g, (2.5, 2.52), [0.0, 45.0, 90.0, -90.0, -135.0, 180.0], math.inf)
    # 180 deg: from x = 2.5 to the cell's right face x = 0.55 -> 1.95 m
    assert_ranges(fast, [math.inf] * 5 + [1.95])
    assert_ranges(ref, [math.inf] * 5 + [1.95])


@pytest.mark.parametrize(
    "x0, wall_col, expected",
    [
        (0.03, 101, math.inf),  # wall face at 101 * 0.05 = 5.05 m: 5.05 - 0.03 = 5.02 m > 5 m
        (0.02, 100, 4.98),  # wall face at 100 * 0.05 = 5.00 m: 5.00 - 0.02 = 4.98 m
    ],
)
def test_max_range_cut(x0, wall_col, expected):
    g = empty(8.0, 2.0)
    g.occupied[:, wall_col] = True
    fast, ref = both(g, (x0, 1.0), [0.0], 5.0)
    assert_ranges(fast, [expected])
    assert_ranges(ref, [expected])


def test_hit_exactly_at_max_range_is_kept():
    # 0.25 m cells are exact in binary: origin x = 0, wall face at col 20 -> x = 5.0 = max range.
    g = empty(8.0, 2.0, res=0.25)
    g.occupied[:, 20] = True
    fast, ref = both(g, (0.0, 1.0), [0.0], 5.0)
    assert fast[0] == 5.0 and ref[0] == 5.0
    fast, ref = both(g, (0.0, 1.0), [0.0], 4.999)
    assert math.isinf(fast[0]) and math.isinf(ref[0])


def test_origin_cell_occupied_gives_zero():
    g = empty(5.0, 5.0)
    g.occupied[40, 40] = True  # x, y in [2.0, 2.05)
    angles = np.linspace(-math.pi, math.pi, 37)
    # anywhere inside the cell, including its lower-left corner (half-open cells)
    for origin in [(2.01, 2.04), (2.0, 2.0)]:
        assert_ranges(cast_rays(g, origin, angles, 5.0), np.zeros(37))
        assert_ranges(cast_rays_reference(g, origin, angles, 5.0), np.zeros(37))
    # ... also at the map's edge, pointing straight out of the map: cell (40, 0) at x = 0
    g.occupied[40, 0] = True
    fast, ref = both(g, (0.0, 2.02), [180.0, -135.0, 0.0], 5.0)
    assert_ranges(fast, [0.0, 0.0, 0.0])
    assert_ranges(ref, [0.0, 0.0, 0.0])


# ----------------------------------------------------------------------------- boundaries
# Origins exactly on a face need a resolution exact in binary: 2.5 / 0.05 rounds to 50.0 but
# 3.05 / 0.05 to 60.999999999999993 (cell 60). These tests use 0.25 m cells.


def test_ray_along_a_horizontal_cell_boundary_runs_in_the_row_above():
    # 0.25 m cells, 20 x 20. y = 2.5 is the boundary between row 9 (below) and row 10 (above).
    # Half-open cells: the ray at 0 / 180 deg (sin 180 deg = 1.2e-16, snapped to 0) runs in
    # row 10. Obstacles in row 9 only are grazed, not hit.
    g = empty(5.0, 5.0, res=0.25)
    g.occupied[9, 16] = True  # below the line, x in [4.0, 4.25)
    g.occupied[9, 2] = True  # below the line, x in [0.5, 0.75)
    fast, ref = both(g, (2.0, 2.5), [0.0, 180.0], 10.0)
    assert_ranges(fast, [math.inf, math.inf])
    assert_ranges(ref, [math.inf, math.inf])
    g.occupied[10, 16] = True  # above the line: its left face x = 4.0 -> 4.0 - 2.0 = 2.0 m
    g.occupied[10, 2] = True  # above: its right face x = 0.75 -> 2.0 - 0.75 = 1.25 m
    fast, ref = both(g, (2.0, 2.5), [0.0, 180.0], 10.0)
    assert_ranges(fast, [2.0, 1.25])
    assert_ranges(ref, [2.0, 1.25])


def test_ray_along_a_vertical_cell_boundary_runs_in_the_column_right():
    # x = 2.5 separates col 9 (left) and col 10 (right). cos(pi/2) = +6e-17 but
    # cos(3 pi/2) = -1.8e-16: both are snapped to 0, so 90, -90 and 270 deg all run in col 10.
    g = empty(5.0, 5.0, res=0.25)
    g.occupied[18, 9] = True  # left of the line, up
    g.occupied[2, 9] = True  # left of the line, down
    angles = np.array([math.pi / 2, -math.pi / 2, 3 * math.pi / 2])
    for f in (cast_rays, prepared, cast_rays_reference):
        assert np.all(np.isinf(f(g, (2.5, 2.0), angles, 10.0)))
    g.occupied[18, 10] = True  # up: face y = 18 * 0.25 = 4.5 -> 4.5 - 2.0 = 2.5 m
    g.occupied[2, 10] = True  # down: face y = 3 * 0.25 = 0.75 -> 2.0 - 0.75 = 1.25 m
    for f in (cast_rays, prepared, cast_rays_reference):
        assert_ranges(f(g, (2.5, 2.0), angles, 10.0), [2.5, 1.25, 1.25])


def test_origin_on_a_cell_boundary():
    # A one-cell wall at col 12: x in [3.0, 3.25).
    g = empty(5.0, 5.0, res=0.25)
    g.occupied[:, 12] = True
    # On its left face x = 3.0 the origin cell is the wall's (half-open): 0 in every direction.
    fast, ref = both(g, (3.0, 2.0), [0.0, 180.0, 90.0], 5.0)
    assert_ranges(fast, [0.0, 0.0, 0.0])
    assert_ranges(ref, [0.0, 0.0, 0.0])
    # On its right face x = 3.25 the origin cell (col 13) is free: looking left (180 deg, or
    # 135 deg) the ray enters the wall at t = 0; looking right it never meets it; looking up it
    # runs beside it.
    fast, ref = both(g, (3.25, 2.0), [180.0, 0.0, 90.0, 135.0], 5.0)
    assert_ranges(fast, [0.0, math.inf, math.inf, 0.0])
    assert_ranges(ref, [0.0, math.inf, math.inf, 0.0])
    assert not np.signbit(fast).any() and not np.signbit(ref).any()  # 0.0, not -0.0


def test_origin_on_a_cell_corner():
    # Origin at the lattice point (2.0, 2.0) = the corner shared by cells (7, 7), (7, 8), (8, 7)
    # and (8, 8). It belongs to (8, 8) (half-open); a 225 deg ray leaves through the corner at
    # t = 0 and touches (8, 7) and (7, 8) there; so any of the four blocks it at 0.
    for cell in [(8, 8), (8, 7), (7, 8), (7, 7)]:
        g = empty(4.0, 4.0, res=0.25)
        g.occupied[cell] = True
        fast, ref = both(g, (2.0, 2.0), [225.0], 5.0)
        assert_ranges(fast, [0.0])
        assert_ranges(ref, [0.0])
    # ... while a 45 deg ray from there only starts in (8, 8): with (7, 7) occupied it leaves.
    fast, ref = both(g, (2.0, 2.0), [45.0], 5.0)
    assert_ranges(fast, [math.inf])
    assert_ranges(ref, [math.inf])


def test_decimal_origins_on_faces_behave_as_written():
    # At 0.05 m, 3.05 / 0.05 = 60.999999999999993 and 0.15 / 0.05 = 2.9999999999999996 in
    # floating point; like OccupancyGrid.cell_of, the sensor takes them as the faces 61 and 3.
    g = empty(5.0, 5.0)
    g.occupied[:, 60] = True  # x in [3.0, 3.05)
    g.occupied[:, 3] = True  # x in [0.15, 0.2)
    # at x = 3.05 (right face of col 60): origin cell col 61 is free
    fast, ref = both(g, (3.05, 2.0), [180.0, 0.0, 90.0], 5.0)
    assert_ranges(fast, [0.0, math.inf, math.inf])
    assert_ranges(ref, [0.0, math.inf, math.inf])
    # at x = 0.15 (left face of col 3): inside the wall cell
    fast, ref = both(g, (0.15, 2.0), [180.0, 0.0], 5.0)
    assert_ranges(fast, [0.0, 0.0])
    assert_ranges(ref, [0.0, 0.0])
    # from x = 1.15 looking left: col 3's right face 0.2 is 0.95 m away (faces are not moved)
    assert_ranges(both(g, (1.15, 2.0), [180.0], 5.0)[0], [0.95])


def test_origin_cell_matches_lmcore_world():
    world = pytest.importorskip("lmcore.method.world")
    from lmcore.method import sensor

    assert sensor.ORIGIN_SNAP == world.EDGE_TOL
    rng = np.random.default_rng(3)
    g = world.OccupancyGrid(rng.random((60, 60)) < 0.3, 0.05, (-0.35, 0.1))
    for _ in range(300):
        p = (round(rng.uniform(-0.5, 3.0), 2), round(rng.uniform(0.0, 3.2), 2))  # decimal points
        ranges = cast_rays(g, p, [0.0, math.pi / 2, math.pi, -math.pi / 2], 1.0)
        if g.is_occupied(p):
            assert np.all(ranges == 0.0), p
        else:  # free origin cell: a ray running away from any face it lies on is not blocked
            assert ranges[0] > 0.0 and ranges[1] > 0.0, p


def test_diagonal_through_a_corner_is_blocked_by_either_side_cell():
    # Origin at the centre of cell (row 20, col 20) = (1.025, 1.025); the 45 deg ray passes
    # through the cell's upper-right corner (1.05, 1.05) at t = 0.025*sqrt(2) = 0.0353553 m.
    # Rule: at a corner the ray touches both cells beside it, (20, 21) and (21, 20).
    origin = (1.025, 1.025)
    corner_t = 0.025 * SQRT2
    for side in [(20, 21), (21, 20)]:
        g = empty(2.0, 2.0)
        g.occupied[side] = True
        fast, ref = both(g, origin, [45.0], 2.0)
        assert_ranges(fast, [corner_t])
        assert_ranges(ref, [corner_t])
    # Nothing beside the corner: the ray goes on into the diagonal cell (21, 21), entered at
    # the same corner, and the next corner (1.1, 1.1) at 0.075*sqrt(2) = 0.1060660 m.
    g = empty(2.0, 2.0)
    g.occupied[21, 21] = True
    assert_ranges(both(g, origin, [45.0], 2.0)[0], [corner_t])
    g = empty(2.0, 2.0)
    g.occupied[22, 22] = True
    assert_ranges(both(g, origin, [45.0], 2.0)[0], [0.075 * SQRT2])


def test_no_leak_through_a_corner_connected_wall():
    # A staircase wall (cells touching only at corners) along the anti-diagonal row + col = 40.
    # A 45 deg ray from the centre of cell (10, 10), (0.525, 0.525), crosses the corners
    # (0.55, 0.55), (0.6, 0.6), ...; the corner (1.0, 1.0) lies between cells (19, 20) and
    # (20, 19) of the wall, so the ray stops there: |(1.0, 1.0) - (0.525, 0.525)| = 0.475*sqrt(2).
    g = empty(4.0, 4.0)
    for row in range(40):
        g.occupied[row, 39 - row] = True  # row + col = 39
    fast, ref = both(g, (0.525, 0.525), [45.0, 225.0], 4.0)
    assert_ranges(fast, [0.475 * SQRT2, math.inf])
    assert_ranges(ref, [0.475 * SQRT2, math.inf])


# ----------------------------------------------------------------------------- outside origin


def test_origin_outside_the_map():
    # Map [0, 5] x [0, 5] with a wall at col 60 (x = 3.0). From (-1, 2.5): the 0 deg ray enters
    # the map at x = 0 and meets the wall after 3 - (-1) = 4.0 m; at 30 deg, 4/cos 30 = 4.6188 m
    # (y = 2.5 + 4.6188 * 0.5 = 4.81 < 5: still inside). Pointing away (180 deg): inf. Passing
    # above the map (90 deg): inf.
    g = empty(5.0, 5.0)
    g.occupied[:, 60] = True
    fast, ref = both(g, (-1.0, 2.5), [0.0, 30.0, 180.0, 90.0], 10.0)
    expected = [4.0, 4.0 / math.cos(math.radians(30)), math.inf, math.inf]
    assert_ranges(fast, expected)
    assert_ranges(ref, expected)
    # max_range shorter than the distance to the map: inf
    assert math.isinf(cast_rays(g, (-1.0, 2.5), [0.0], 0.5)[0])


def test_origin_outside_entering_an_occupied_edge_cell():
    # Occupied cell at the map's left edge (row 50, col 0) = [0, 0.05) x [2.5, 2.55). From
    # (-2, 2.52) the 0 deg ray enters the map, and that cell, at x = 0: 2.0 m. From (2.52, 7) the
    # -90 deg ray misses it (col 50); the top-row cell (99, 50) is entered at y = 5: 2.0 m.
    g = empty(5.0, 5.0)
    g.occupied[50, 0] = True
    g.occupied[99, 50] = True
    for f in (cast_rays, prepared, cast_rays_reference):
        assert_ranges(f(g, (-2.0, 2.52), [0.0], 10.0), [2.0])
        assert_ranges(f(g, (2.52, 7.0), [-math.pi / 2], 10.0), [2.0])


def test_map_origin_offset():
    # The same wall, grid shifted to origin (-3, 10): wall col 60 at x = -3 + 3 = 0.0.
    g = empty(10.0, 10.0, origin=(-3.0, 10.0))
    g.occupied[:, 60] = True
    fast, ref = both(g, (-2.0, 15.0), [0.0, 60.0], 10.0)  # d = 2.0 m
    assert_ranges(fast, [2.0, 4.0])
    assert_ranges(ref, [2.0, 4.0])


# ----------------------------------------------------------------------------- scan, hit points


def test_scan_is_cast_rays_at_lidar_angles(vertical_wall):
    lidar = Lidar()  # 181 rays over 180 deg, 5 m
    heading = 0.2
    ranges = scan(vertical_wall, (1.0, 5.0), heading, lidar)
    assert ranges.shape == (181,) and ranges.dtype == np.float64
    expected = cast_rays(vertical_wall, (1.0, 5.0), lidar.angles(heading), lidar.range)
    assert np.array_equal(ranges, expected)
    # the ray straight ahead of the robot at heading 0 meets the wall at d = 2.0 m
    assert scan(vertical_wall, (1.0, 5.0), 0.0, lidar)[90] == pytest.approx(2.0, abs=1e-9)
    # facing away from the wall: no return in 5 m (the map edge x = 0 is only 1 m behind)
    assert np.all(np.isinf(scan(vertical_wall, (1.0, 5.0), math.pi, lidar)))


def test_scan_out_parameter(vertical_wall):
    lidar = Lidar(n_rays=11)
    out = np.full(11, -1.0)
    got = scan(vertical_wall, (1.0, 5.0), 0.0, lidar, out=out)
    assert got is out and np.isfinite(out).any() and (out >= 0).all()
    with pytest.raises(ValueError, match="out must be"):
        scan(vertical_wall, (1.0, 5.0), 0.0, lidar, out=np.empty(11, dtype=np.float32))
    with pytest.raises(ValueError, match="out must be"):
        cast_rays(vertical_wall, (1.0, 5.0), [0.0, 1.0], 5.0, out=np.empty(3))


def test_hit_points():
    # Rays at 0 and 90 deg with ranges 2 and 3 from (1, 1): points (3, 1) and (1, 4); the inf
    # ray is dropped.
    pts = hit_points((1.0, 1.0), np.array([0.0, math.pi / 2, 1.0]), np.array([2.0, 3.0, np.inf]))
    np.testing.assert_allclose(pts, [[3.0, 1.0], [1.0, 4.0]], atol=1e-12)
    none = hit_points((1.0, 1.0), np.zeros(3), np.full(3, np.inf))
    assert none.shape == (0, 2)
    assert hit_points(np.zeros(2), np.zeros(0), np.zeros(0)).shape == (0, 2)


def test_hit_points_lie_on_the_wall(vertical_wall):
    lidar = Lidar()
    angles = lidar.angles(0.0)
    pts = hit_points((1.0, 5.0), angles, scan(vertical_wall, (1.0, 5.0), 0.0, lidar))
    # hits within 5 m: |angle| <= acos(2/5) = 66.4 deg -> 133 rays (-66..66 deg), all at x = 3.0
    assert pts.shape == (133, 2)
    np.testing.assert_allclose(pts[:, 0], 3.0, atol=1e-9)


def test_input_forms():
    # occupied given as a non-contiguous int array, angles as a list, origin as a list
    base = np.zeros((40, 100), dtype=np.int8)
    base[:, 60] = 1
    g = Grid(np.asfortranarray(base), 0.05, (0.0, 0.0))
    assert not g.occupied.flags.c_contiguous
    got = cast_rays(g, [1.0, 1.0], [0.0, math.pi], 5.0)
    assert_ranges(got, [2.0, math.inf])
    assert cast_rays(g, (1.0, 1.0), [], 5.0).shape == (0,)
    assert_ranges(cast_rays(g, (1.0, 1.0), 0.0, 5.0), [2.0])  # a scalar angle: one ray
    ro = np.array([0.0, math.pi])
    ro.setflags(write=False)
    assert_ranges(cast_rays(g, (1.0, 1.0), ro, 5.0), [2.0, math.inf])


def test_invalid_inputs():
    g = empty(2.0, 2.0)
    with pytest.raises(ValueError, match="origin must be finite"):
        cast_rays(g, (math.nan, 1.0), [0.0], 1.0)
    with pytest.raises(ValueError, match="max_range"):
        cast_rays(g, (1.0, 1.0), [0.0], -1.0)
    with pytest.raises(ValueError, match="max_range"):
        cast_rays(g, (1.0, 1.0), [0.0], math.nan)
    with pytest.raises(ValueError, match="resolution"):
        cast_rays(Grid(g.occupied, 0.0), (1.0, 1.0), [0.0], 1.0)
    # a non-finite angle has no direction: nan, and the other rays are unaffected
    g.occupied[:, 30] = True  # x = 1.5: 0.5 m from (1, 1)
    for f in (cast_rays, prepared, cast_rays_reference):
        r = f(g, (1.0, 1.0), [math.nan, 0.0, math.inf], 2.0)
        assert math.isnan(r[0]) and r[1] == pytest.approx(0.5, abs=1e-9) and math.isnan(r[2])


def test_works_with_lmcore_world_grid():
    world = pytest.importorskip("lmcore.method.world")
    g = world.rasterize(world.empty_grid(10.0, 10.0), [world.Rectangle((3.0, 0.0), (3.05, 10.0))])
    assert bool(g.is_occupied((3.01, 5.0)))
    r = scan(g, (1.0, 5.0), 0.0, Lidar())
    assert r[90] == pytest.approx(2.0, abs=1e-9)


# ----------------------------------------------------------------------------- properties


@st.composite
def worlds(draw):
    rows = draw(st.integers(1, 24))
    cols = draw(st.integers(1, 24))
    density = draw(st.sampled_from([0.0, 0.02, 0.1, 0.3, 0.7]))
    seed = draw(st.integers(0, 2**32 - 1))
    occupied = np.random.default_rng(seed).random((rows, cols)) < density
    res = draw(st.sampled_from([0.05, 0.1, 0.25, 1.0, 0.3]))
    origin = (draw(st.floats(-2, 2)), draw(st.floats(-2, 2)))
    return Grid(occupied, res, origin)


@st.composite
def rays(draw, grid):
    rows, cols = grid.occupied.shape
    res = grid.resolution
    if draw(st.booleans()):  # a point on the cell lattice (boundaries, corners), maybe outside
        i = draw(st.integers(-3, cols + 3))
        j = draw(st.integers(-3, rows + 3))
        frac = draw(st.sampled_from([0.0, 0.5]))
        origin = (grid.origin[0] + (i + frac) * res, grid.origin[1] + (j + frac) * res)
    else:  # anywhere in or around the map
        u = draw(st.floats(-0.3, 1.3))
        v = draw(st.floats(-0.3, 1.3))
        origin = (grid.origin[0] + u * cols * res, grid.origin[1] + v * rows * res)
    n = draw(st.integers(1, 24))
    if draw(st.booleans()):  # multiples of 45 deg (axis-aligned and diagonal rays)
        angles = np.array(draw(st.lists(st.integers(-16, 16), min_size=n, max_size=n))) * math.pi / 4
    else:
        angles = np.array(draw(st.lists(st.floats(-7, 7), min_size=n, max_size=n)))
    max_range = draw(st.one_of(st.just(math.inf), st.floats(0.0, 1.5 * (rows + cols) * res)))
    return origin, angles, max_range


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fast_equals_reference_on_random_worlds(data):
    grid = data.draw(worlds())
    origin, angles, max_range = data.draw(rays(grid))
    fast = cast_rays(grid, origin, angles, max_range)
    ref = cast_rays_reference(grid, origin, angles, max_range)
    assert fast.shape == angles.shape and fast.dtype == np.float64
    assert np.all((fast >= 0.0) | np.isinf(fast)) and not np.isnan(fast).any()
    assert np.all(fast[np.isfinite(fast)] <= max_range)  # never beyond, not even by rounding
    assert np.array_equal(np.isinf(fast), np.isinf(ref))
    np.testing.assert_allclose(fast[np.isfinite(fast)], ref[np.isfinite(ref)], rtol=0, atol=1e-9)


def in_occupied_closed_cell(grid, p, tol):
    """Whether p lies in (or within tol of) some occupied cell's closed square."""
    rows, cols = grid.occupied.shape
    gx = (p[0] - grid.origin[0]) / grid.resolution
    gy = (p[1] - grid.origin[1]) / grid.resolution
    for r in range(math.floor(gy - tol), math.floor(gy + tol) + 1):
        for c in range(math.floor(gx - tol), math.floor(gx + tol) + 1):
            if 0 <= r < rows and 0 <= c < cols and grid.occupied[r, c]:
                return True
    return False


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_reference_against_dense_sampling(data):
    # Independent of the traversal: the point where a ray stops lies on an occupied cell, and
    # no point sampled along the ray (every 1/200 cell) before it is inside an occupied cell.
    grid = data.draw(worlds())
    assume(grid.occupied.any())
    origin, angles, max_range = data.draw(rays(grid))
    rows, cols = grid.occupied.shape
    res = grid.resolution
    ranges = cast_rays_reference(grid, origin, angles, max_range)
    for angle, r in zip(angles, ranges):
        d = np.array([math.cos(angle), math.sin(angle)])
        t_end = min(r, max_range, 2.0 * (rows + cols) * res + 10.0)
        t = np.arange(0.0, t_end, res / 200.0)
        t = t[t < t_end - 1e-9 * res]
        px = (origin[0] + t * d[0] - grid.origin[0]) / res
        py = (origin[1] + t * d[1] - grid.origin[1]) / res
        # strictly inside a cell (1e-7 cell from its faces): no boundary ambiguity
        inner = (np.abs(px - np.round(px)) > 1e-7) & (np.abs(py - np.round(py)) > 1e-7)
        c = np.floor(px[inner]).astype(int)
        rr = np.floor(py[inner]).astype(int)
        ok = (c >= 0) & (c < cols) & (rr >= 0) & (rr < rows)
        assert not grid.occupied[rr[ok], c[ok]].any(), "passed through an occupied cell"
        if math.isfinite(r):
            stop = np.asarray(origin) + r * d
            assert in_occupied_closed_cell(grid, stop, 1e-7), "stopped in free space"


def test_fast_equals_reference_on_a_large_world():
    # Long rays across a 150 x 150 map of random discs and speckle, from inside, outside, cell
    # centres and lattice points, with and without a range limit.
    rng = np.random.default_rng(7)
    g = empty(7.5, 7.5)
    for _ in range(12):
        rasterise_circle(g, rng.uniform(0, 7.5, 2), rng.uniform(0.1, 0.6))
    g.occupied |= rng.random(g.occupied.shape) < 0.003
    origins = [(3.7, 3.7), (3.75, 3.75), (3.725, 3.725), (-1.0, 2.0), (8.0, 9.0), (0.0, 0.0),
               (7.5, 3.0), tuple(rng.uniform(0, 7.5, 2))]
    angles = np.concatenate([rng.uniform(-math.pi, math.pi, 60), np.arange(-8, 9) * math.pi / 4])
    for origin in origins:
        for max_range in (math.inf, 2.0):
            fast = cast_rays(g, origin, angles, max_range)
            ref = cast_rays_reference(g, origin, angles, max_range)
            assert np.array_equal(np.isinf(fast), np.isinf(ref))
            np.testing.assert_allclose(fast[np.isfinite(fast)], ref[np.isfinite(ref)], atol=1e-9)


# ----------------------------------------------------------------------------- episode kernel
# A PreparedGrid (one per episode) skips free space with a free-space map and walks the rest
# exactly: its ranges must be those of cast_rays and of the reference, to the bit.


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_prepared_equals_reference_on_random_worlds(data):
    grid = data.draw(worlds())
    origin, angles, max_range = data.draw(rays(grid))
    got = prepared(grid, origin, angles, max_range)
    assert same(got, cast_rays(grid, origin, angles, max_range))
    assert same(got, cast_rays_reference(grid, origin, angles, max_range))


@st.composite
def sparse_worlds(draw):
    """Up to 240 x 240 cells of mostly free space (where the free-space map jumps): a few
    rectangles and discs, sometimes a speckle of single cells."""
    rows = draw(st.integers(8, 240))
    cols = draw(st.integers(8, 240))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    g = Grid(np.zeros((rows, cols), bool), draw(st.sampled_from([0.05, 0.1, 0.25])),
             (draw(st.floats(-3, 3)), draw(st.floats(-3, 3))))
    for _ in range(draw(st.integers(0, 6))):
        r0, c0 = rng.integers(0, rows), rng.integers(0, cols)
        h, w = rng.integers(1, 12, 2)
        g.occupied[r0:r0 + h, c0:c0 + w] = True
    for _ in range(draw(st.integers(0, 3))):
        centre = (g.origin[0] + rng.uniform(0, cols) * g.resolution,
                  g.origin[1] + rng.uniform(0, rows) * g.resolution)
        rasterise_circle(g, centre, rng.uniform(0.5, 8.0) * g.resolution)
    if draw(st.booleans()):
        g.occupied |= rng.random((rows, cols)) < 0.0005
    return g


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_prepared_equals_reference_on_large_sparse_worlds(data):
    grid = data.draw(sparse_worlds())
    rows, cols = grid.occupied.shape
    res = grid.resolution
    origin, angles, _ = data.draw(rays(grid))
    max_range = data.draw(st.one_of(st.just(math.inf),
                                    st.floats(0.0, 1.5 * max(rows, cols) * res)))
    got = prepared(grid, origin, angles, max_range)
    assert same(got, cast_rays(grid, origin, angles, max_range))
    assert same(got, cast_rays_reference(grid, origin, angles, max_range))


def test_prepared_grid_scan_points_is_scan_and_hit_points():
    # scan_points = (lidar.angles(heading), scan(...), hit_points(...)), to the bit, from poses
    # inside the map (the episode kernel) and outside it (the fallback to cast_rays' kernel)
    rng = np.random.default_rng(11)
    g = empty(20.0, 20.0)
    for _ in range(15):
        rasterise_circle(g, rng.uniform(0, 20, 2), rng.uniform(0.2, 1.5))
    g.occupied[100:110, 20:380] = True
    pg = PreparedGrid(g)
    for lidar in (Lidar(), Lidar(fov_deg=360.0, n_rays=90, range=8.0), Lidar(range=math.inf)):
        rel = relative_angles(lidar)
        for _ in range(40):
            x, y = rng.uniform(-1.0, 21.0, 2)
            heading = float(rng.uniform(-4.0, 4.0))
            angles, ranges, points = pg.scan_points(float(x), float(y), heading, rel,
                                                    float(lidar.range))
            assert same(angles, lidar.angles(heading))
            assert same(ranges, scan(g, (x, y), heading, lidar))
            assert same(points, hit_points((x, y), lidar.angles(heading), ranges))
            assert points.flags.c_contiguous
            for k in range(0, lidar.n_rays, 17):  # single rays, as Method II casts them
                assert same(pg.cast(float(x), float(y), float(angles[k]), float(lidar.range)),
                            ranges[k])


def test_prepared_grid_from_an_occupied_cell_and_with_nan_angles():
    g = empty(2.0, 2.0)
    g.occupied[20, 20] = True  # (1.0..1.05, 1.0..1.05)
    got = prepared(g, (1.02, 1.02), [0.0, math.nan, 2.0], 1.0)
    assert same(got, [0.0, math.nan, 0.0])
    assert same(got, cast_rays(g, (1.02, 1.02), [0.0, math.nan, 2.0], 1.0))


def chessboard_distance(held, cap):
    """Brute force: per block, min over the held blocks of max(|dr|, |dc|), capped."""
    rows, cols = held.shape
    r, c = np.nonzero(held)
    out = np.full(held.shape, cap, dtype=np.int64)
    for i in range(rows):
        for j in range(cols):
            if r.size:
                out[i, j] = min(cap, int(np.max([np.abs(r - i), np.abs(c - j)], axis=0).min()))
    return out


@settings(max_examples=120, deadline=None)
@given(rows=st.integers(1, 70), cols=st.integers(1, 70), shift=st.integers(0, 4),
       density=st.sampled_from([0.0, 0.001, 0.01, 0.1, 0.5]), seed=st.integers(0, 10_000),
       cap=st.integers(1, 30))
def test_free_space_map_is_the_capped_chessboard_distance(rows, cols, shift, density, seed,
                                                         cap):
    occupied = np.random.default_rng(seed).random((rows, cols)) < density
    size = 1 << shift
    n_br, n_bc = -(-rows // size), -(-cols // size)
    padded = np.zeros((n_br * size, n_bc * size), bool)
    padded[:rows, :cols] = occupied
    held = padded.reshape(n_br, size, n_bc, size).any(axis=(1, 3))
    blocks, n_block_cols = _free_space_map(occupied, shift, cap)
    assert n_block_cols == n_bc and blocks.dtype == np.int32
    np.testing.assert_array_equal(blocks.reshape(n_br, n_bc), chessboard_distance(held, cap))


def test_prepared_grid_is_never_stale():
    # A grid changed in place gets a new free-space map: the cache compares the cells.
    g = empty(10.0, 10.0)
    angles = np.radians([0.0, 10.0, -10.0])
    assert np.all(np.isinf(prepared(g, (1.0, 5.0), angles, 8.0)))  # empty: all free
    g.occupied[:, 120] = True  # a wall at x = 6.0
    got = prepared(g, (1.0, 5.0), angles, 8.0)
    assert same(got, cast_rays(g, (1.0, 5.0), angles, 8.0))
    assert got[0] == pytest.approx(5.0, abs=1e-9)
    g.occupied[:, 120] = False
    assert np.all(np.isinf(prepared(g, (1.0, 5.0), angles, 8.0)))
    assert FREE_BLOCK_SHIFT >= 1


# ------------------------------------------------------------- scan() and cast_rays() reuse
# From their second call on one `occupied` array, cast_rays and scan keep its free-space map
# (and a copy of the array) and take the episode kernel, after checking that the cells within
# the rays' reach are still the copy's: the ranges stay those of the reference, to the bit,
# however the array is changed in place between calls.


def has_map(occupied) -> bool:
    """Whether the free-space cache holds a map of this very array."""
    entry = _FREE_SPACE_CACHE.get(id(occupied))
    return entry is not None and entry[0]() is occupied


def test_ray_window_by_hand():
    occupied = np.zeros((100, 120), bool)
    # origin (2.0, 1.0) m at 0.05 m: cell coordinates (40, 20); reach 0.5 m = 10 cells; the
    # window is [20 - 10 - 2, 20 + 10 + 3) rows and [40 - 10 - 2, 40 + 10 + 3) columns
    assert _ray_window(occupied, 0.05, 0.0, 0.0, 2.0, 1.0, 0.5) == (8, 33, 28, 53)
    # clipped at the map's edges: (0.1, 4.9) m is cell (2, 98), reach 20 cells, so rows
    # [98 - 22, min(100, 98 + 23)) and columns [max(0, 2 - 22), 2 + 23); an infinite range is
    # the whole map
    assert _ray_window(occupied, 0.05, 0.0, 0.0, 0.1, 4.9, 1.0) == (76, 100, 0, 25)
    assert _ray_window(occupied, 0.05, 0.0, 0.0, 2.0, 1.0, math.inf) == (0, 100, 0, 120)
    # a map origin offset moves the cells: (x - x0) / res = (1.0 + 1.0) / 0.05 = 40
    assert _ray_window(occupied, 0.05, -1.0, -2.0, 1.0, -1.0, 0.5) == (8, 33, 28, 53)


@pytest.mark.parametrize("cols", [64, 61])  # words of 8 cells, and the byte-wise fallback
def test_same_cells_sees_a_change_inside_the_window_only(cols):
    a = np.zeros((30, cols), bool)
    b = a.copy()
    window = (5, 20, 9, 40)
    assert _same_cells(a, b, window)
    b[19, 39] = True  # the window's last cell
    assert not _same_cells(a, b, window)
    b[19, 39] = False
    b[5, 9] = True  # its first cell
    assert not _same_cells(a, b, window)
    b[5, 9] = False
    b[20, 20] = True  # the row after the window
    b[10, 45] = True  # well right of it (a word away from column 40)
    assert _same_cells(a, b, window)


def test_same_cells_on_an_unaligned_array():
    # a C-contiguous bool array one byte into a buffer: its uint64 view is not aligned, so the
    # cells are compared a byte at a time
    buf = np.zeros(30 * 64 + 1, np.uint8)
    a = buf[1:].view(bool).reshape(30, 64)
    assert a.flags.c_contiguous and not a.view(np.uint64).flags.aligned
    b = a.copy()
    assert _same_cells(a, b, (0, 30, 0, 64))
    b[29, 63] = True
    assert not _same_cells(a, b, (0, 30, 0, 64))


def test_second_scan_takes_the_free_space_map_with_the_same_ranges():
    rng = np.random.default_rng(5)
    g = empty(20.0, 20.0)
    for _ in range(12):
        rasterise_circle(g, rng.uniform(0, 20, 2), rng.uniform(0.2, 1.5))
    lidar = Lidar()
    poses = [(rng.uniform(0.5, 19.5, 2), float(rng.uniform(-4, 4))) for _ in range(30)]
    first = scan(g, *poses[0], lidar)
    assert not has_map(g.occupied)  # one call: no map built
    for position, heading in poses:
        got = scan(g, position, heading, lidar)
        assert same(got, cast_rays_reference(g, position, lidar.angles(heading), lidar.range))
    assert has_map(g.occupied)
    assert same(scan(g, *poses[0], lidar), first)


def test_scan_is_never_stale_after_in_place_changes():
    g = empty(20.0, 10.0)
    lidar = Lidar()  # 5 m
    position = np.array([2.0, 5.0])
    for _ in range(2):
        assert np.all(np.isinf(scan(g, position, 0.0, lidar)))
    assert has_map(g.occupied)  # built at the second call
    g.occupied[:, 100] = True  # a wall at x = 5.0, 3 m ahead, inside the window
    got = scan(g, position, 0.0, lidar)
    assert got[90] == pytest.approx(3.0, abs=1e-9)  # the ray along the heading
    assert same(got, cast_rays_reference(g, position, lidar.angles(0.0), lidar.range))
    g.occupied[:, 100] = False
    g.occupied[:, 300] = True  # a wall at x = 15.0: outside the window of this scan ...
    assert np.all(np.isinf(scan(g, position, 0.0, lidar)))
    position = np.array([12.0, 5.0])  # ... and inside the window of this one
    got = scan(g, position, 0.0, lidar)
    assert got[90] == pytest.approx(3.0, abs=1e-9)
    assert same(got, cast_rays_reference(g, position, lidar.angles(0.0), lidar.range))
    g.occupied = np.zeros_like(g.occupied)  # a new array: met once, then mapped again
    for _ in range(2):
        assert np.all(np.isinf(scan(g, position, 0.0, lidar)))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_repeated_cast_rays_equal_the_reference_through_changes(data):
    grid = data.draw(sparse_worlds())
    rows, cols = grid.occupied.shape
    for _ in range(4):
        origin, angles, _ = data.draw(rays(grid))
        max_range = data.draw(st.one_of(st.just(math.inf),
                                        st.floats(0.0, 1.5 * max(rows, cols) * grid.resolution)))
        assert same(cast_rays(grid, origin, angles, max_range),
                    cast_rays_reference(grid, origin, angles, max_range))
        if data.draw(st.booleans()):  # change a block of cells in place
            r, c = data.draw(st.integers(0, rows - 1)), data.draw(st.integers(0, cols - 1))
            grid.occupied[r:r + 4, c:c + 4] ^= True
