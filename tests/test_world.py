"""Tests of lmcore.method.world: shapes, the occupancy grid, rasterisation and ROS maps.

Every expected number is worked out by hand in the comment beside it.
"""

from __future__ import annotations

from collections import deque
import importlib.util
import math
from pathlib import Path

from hypothesis import given, settings, strategies as st
import numpy as np
from PIL import Image
import pytest
import yaml

from lmcore.method.world import Circle, OccupancyGrid, Polygon, Rectangle, Segment, empty_grid, obstacle_from_dict, obstacle_to_dict, rasterize
from lmcore.scenarios.rosmap import MapError, load_ros_map, save_ros_map

REPO = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------------------------
# OccupancyGrid
# ----------------------------------------------------------------------------------------------


@pytest.fixture
def small_grid():
    # 3 rows x 4 cols of 0.5 m from (1, 2): x in [1, 3), y in [2, 3.5); cell [1, 2] occupied,
    # which covers x in [1 + 2*0.5, 1 + 3*0.5) = [2, 2.5), y in [2 + 0.5, 2 + 1.0) = [2.5, 3).
    occupied = np.zeros((3, 4), dtype=bool)
    occupied[1, 2] = True
    return OccupancyGrid(occupied, 0.5, (1.0, 2.0))


def test_grid_size_properties(small_grid):
    assert small_grid.shape == (3, 4)
    assert small_grid.width == 2.0  # 4 cols * 0.5 m
    assert small_grid.height == 1.5  # 3 rows * 0.5 m
    assert small_grid.extent == (1.0, 3.0, 2.0, 3.5)  # (ox, ox + 2, oy, oy + 1.5)


def test_cell_of_floors_at_the_edges(small_grid):
    assert small_grid.cell_of((1.0, 2.0)) == (0, 0)  # the lower-left corner is in cell [0, 0]
    assert small_grid.cell_of((1.49, 2.49)) == (0, 0)  # just below the boundary 1.5 / 2.5
    assert small_grid.cell_of((1.5, 2.5)) == (1, 1)  # a boundary belongs to the upper cell
    assert small_grid.cell_of((3.0, 3.5)) == (3, 4)  # the far corner: just off the map
    assert small_grid.cell_of((0.99, 1.99)) == (-1, -1)  # floor, not truncation towards 0
    row, col = small_grid.cell_of(np.array([[1.0, 2.0], [2.75, 3.25]]))
    assert row.tolist() == [0, 2] and col.tolist() == [0, 3]  # (3.25-2)/0.5 = 2.5, (2.75-1)/0.5 = 3.5


def test_cell_of_decimal_boundaries():
    # 0.15 / 0.05 = 2.9999999999999996 in floating point, but 0.15 m starts cell 3.
    grid = empty_grid(1.0, 1.0, 0.05)
    assert grid.cell_of((0.15, 0.35)) == (7, 3)  # 0.35 / 0.05 = 7 (6.999999999999999 in floats)


def test_contains_is_half_open(small_grid):
    assert small_grid.contains((1.0, 2.0))  # lower-left corner: in
    assert small_grid.contains((2.999, 3.499))
    assert not small_grid.contains((3.0, 2.5))  # right edge x = 3: out
    assert not small_grid.contains((2.0, 3.5))  # top edge y = 3.5: out
    assert not small_grid.contains((0.999, 2.5))
    inside = small_grid.contains(np.array([[1.0, 2.0], [3.0, 2.0], [2.0, 1.9]]))
    assert inside.tolist() == [True, False, False]


def test_is_occupied_inside_outside(small_grid):
    assert small_grid.is_occupied((2.0, 2.5))  # lower-left corner of cell [1, 2]
    assert small_grid.is_occupied((2.49, 2.99))
    assert not small_grid.is_occupied((2.5, 2.5))  # cell [1, 3]
    assert not small_grid.is_occupied((1.99, 2.5))  # cell [1, 1]
    assert not small_grid.is_occupied((-5.0, 2.5))  # outside the map: free
    result = small_grid.is_occupied(np.array([[2.2, 2.7], [100.0, 100.0], [1.2, 2.2]]))
    assert result.tolist() == [True, False, False]


def test_cell_centers(small_grid):
    X, Y = small_grid.cell_centers()
    assert X.shape == Y.shape == (3, 4)
    assert X[0].tolist() == [1.25, 1.75, 2.25, 2.75]  # 1 + (col + 0.5) * 0.5
    assert Y[:, 0].tolist() == [2.25, 2.75, 3.25]  # 2 + (row + 0.5) * 0.5
    assert small_grid.is_occupied((X[1, 2], Y[1, 2]))


def test_grid_copy_and_equality(small_grid):
    clone = small_grid.copy()
    assert clone == small_grid and clone.occupied is not small_grid.occupied
    clone.occupied[0, 0] = True
    assert clone != small_grid
    assert OccupancyGrid(small_grid.occupied, 0.5, (1.0, 2.5)) != small_grid  # other origin


def test_grid_validation():
    with pytest.raises(ValueError, match="bool"):
        OccupancyGrid(np.zeros((2, 2), dtype=int), 0.1)
    with pytest.raises(ValueError, match="2-D"):
        OccupancyGrid(np.zeros(4, dtype=bool), 0.1)
    with pytest.raises(ValueError, match="resolution"):
        OccupancyGrid(np.zeros((2, 2), dtype=bool), 0.0)
    # A non-contiguous view is stored C-contiguous, for the ray caster.
    view = np.zeros((4, 6), dtype=bool)[:, ::2]
    assert OccupancyGrid(view, 0.1).occupied.flags.c_contiguous


def test_empty_grid_sizes():
    assert empty_grid(40.0, 40.0).shape == (800, 800)  # 40 / 0.05 = 800, exactly
    assert empty_grid(20.0, 15.0).shape == (300, 400)  # rows from the height, cols from the width
    assert empty_grid(0.3, 0.7, 0.1).shape == (7, 3)  # 0.7 / 0.1 = 6.999999999999999 -> 7
    assert empty_grid(1.01, 1.0, 0.1).shape == (10, 11)  # a partial cell is kept: 10.1 -> 11
    grid = empty_grid(2.0, 1.0, 0.5, origin=(-1.0, -0.5))
    assert grid.extent == (-1.0, 1.0, -0.5, 0.5) and not grid.occupied.any()
    with pytest.raises(ValueError, match="width"):
        empty_grid(0.0, 1.0)


# ----------------------------------------------------------------------------------------------
# Shapes and rasterisation
# ----------------------------------------------------------------------------------------------


def test_shape_contains_is_vectorised():
    x = np.array([[0.0, 1.0], [2.0, 3.0]])
    y = np.full((2, 2), 1.0)
    assert Rectangle((0.5, 0.0), (2.0, 2.0)).contains(x, y).tolist() == [[False, True], [True, False]]
    assert Circle((0.0, 1.0), 1.0).contains(x, y).tolist() == [[True, True], [False, False]]
    # The unit square as a polygon; the point (3, 1) is far right of it.
    square = Polygon([(0, 0), (2, 0), (2, 2), (0, 2)])
    assert square.contains([0.5, 3.0], [1.0, 1.0]).tolist() == [True, False]
    # Distance from (1, 1) to the segment (0, 0)-(2, 0) is 1; thickness 2 reaches it.
    assert Segment((0, 0), (2, 0), 2.0).contains(x, y).tolist() == [[True, True], [True, False]]


def test_bounds():
    assert Rectangle((1, 2), (3, 4)).bounds() == (1.0, 2.0, 3.0, 4.0)
    assert Circle((1, 1), 0.5).bounds() == (0.5, 0.5, 1.5, 1.5)
    assert Polygon([(0, 1), (2, -1), (1, 3)]).bounds() == (0.0, -1.0, 2.0, 3.0)
    assert Segment((0, 0), (2, 1), 0.2).bounds() == (-0.1, -0.1, 2.1, 1.1)  # +- thickness/2


def test_aligned_rectangle_cell_count_is_its_area():
    # [1.0, 2.0] x [1.0, 1.5] at 0.05 m: area 0.5 m^2 / 0.0025 m^2 = 200 cells, 20 cols x 10 rows.
    # Its corners lie on cell boundaries; clipped inside they add no cell.
    grid = rasterize(empty_grid(3.0, 3.0), [Rectangle((1.0, 1.0), (2.0, 1.5))])
    assert grid.occupied.sum() == 200
    rows, cols = np.nonzero(grid.occupied)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (20, 29, 20, 39)  # 1.0/0.05 = 20


def test_rasterize_returns_a_new_grid():
    base = empty_grid(1.0, 1.0, 0.1)
    base.occupied[0, 0] = True
    out = rasterize(base, [Rectangle((0.5, 0.5), (0.7, 0.7))])
    assert base.occupied.sum() == 1  # unchanged
    assert out.occupied.sum() == 1 + 4  # the base cell and 2 x 2 cells of 0.1 m
    assert out.resolution == base.resolution and out.origin == base.origin


def test_circle_area():
    # r = 1 m at 0.05 m: pi * 1^2 / 0.05^2 = 1256.6 cells; the lattice count is within 1 %.
    grid = rasterize(empty_grid(4.0, 4.0), [Circle((2.0, 2.0), 1.0)])
    assert abs(grid.occupied.sum() - math.pi / 0.05**2) < 0.01 * math.pi / 0.05**2


def test_tiny_circle_marks_its_centre_cell():
    # r = 0.01 m holds no cell centre; its centre (0.33, 0.47) marks cell [4, 3] at 0.1 m.
    grid = rasterize(empty_grid(1.0, 1.0, 0.1), [Circle((0.33, 0.47), 0.01)])
    assert np.argwhere(grid.occupied).tolist() == [[4, 3]]


def test_polygon_triangle():
    # Triangle (0,0), (2,0), (0,1) at 0.25 m: inside iff x + 2y < 2. Centres x = 0.125 + 0.25 i,
    # y = 0.125 + 0.25 j give 0.375 + 0.25 i + 0.5 j < 2, i.e. i + 2j <= 6 (never on the edge):
    # j = 0: i = 0..6 (7), j = 1: 0..4 (5), j = 2: 0..2 (3), j = 3: 0 (1) -> 16 cells = 1 m^2 / 0.0625.
    # The vertices (2, 0) and (0, 1) lie on cell boundaries and mark the cells [0, 8] and [4, 0],
    # whose centres are outside: 16 + 2 = 18. The vertex (0, 0) is in cell [0, 0], already inside.
    grid = rasterize(empty_grid(3.0, 2.0, 0.25), [Polygon([(0, 0), (2, 0), (0, 1)])])
    assert grid.occupied.sum() == 18
    for j, n in enumerate([7, 5, 3, 1]):
        assert grid.occupied[j, :n].all() and not grid.occupied[j, n:8].any()
    assert grid.occupied[0, 8] and grid.occupied[4, 0]


def test_polygon_even_odd_rule():
    # A pentagram: its inner pentagon is crossed twice by every ray, so it is outside.
    star = Polygon([(math.cos(a), math.sin(a)) for a in np.pi / 2 + np.arange(5) * 4 * np.pi / 5])
    assert not star.contains(0.0, 0.0)
    assert star.contains(0.0, 0.8)  # inside the top point of the star


def _connected_8(cells: np.ndarray) -> bool:
    """Whether the (row, col) cells form one 8-connected set (breadth-first search)."""
    remaining = set(map(tuple, cells.tolist()))
    queue = deque([remaining.pop()])
    while queue:
        r, c = queue.popleft()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if (r + dr, c + dc) in remaining:
                    remaining.remove((r + dr, c + dc))
                    queue.append((r + dr, c + dc))
    return not remaining


def test_thin_segment_leaves_a_connected_line():
    # 0.01 m thick, from (0.32, 0.21) to (4.13, 2.76) at 0.05 m: from cell [4, 6] to [55, 82]
    # (0.21/0.05 = 4.2, 0.32/0.05 = 6.4, 2.76/0.05 = 55.2, 4.13/0.05 = 82.6). The line covers at
    # least max(55 - 4, 82 - 6) + 1 = 77 cells, 8-connected, and stays within one cell of the line.
    segment = Segment((0.32, 0.21), (4.13, 2.76), 0.01)
    grid = rasterize(empty_grid(5.0, 3.0), [segment])
    cells = np.argwhere(grid.occupied)
    assert grid.occupied[4, 6] and grid.occupied[55, 82]
    assert len(cells) >= 77
    assert _connected_8(cells)
    X, Y = grid.cell_centers()
    assert segment.distance(X[grid.occupied], Y[grid.occupied]).max() <= 0.05 * math.sqrt(2) / 2


def test_thin_rectangle_is_drawn_as_a_line():
    # 0.01 m tall, y in [1.005, 1.015]: inside row 20 ([1.0, 1.05)) but below its centre 1.025,
    # so no centre is inside. Its middle line y = 1.01 is drawn in row 20 over the cols it spans,
    # x in [0.5, 1.5]: 0.5/0.05 = 10 .. 1.5/0.05 - 1 = 29, i.e. 20 cells (corners included).
    grid = rasterize(empty_grid(2.0, 2.0), [Rectangle((0.5, 1.005), (1.5, 1.015))])
    assert grid.occupied.sum() == 20
    assert grid.occupied[20, 10:30].all()


def test_shapes_are_clipped_at_the_map_border():
    # A 1 m x 1 m map at 0.1 m. The rectangle [-1, 0.3] x [0.5, 2] keeps cols 0..2 (x < 0.3) and
    # rows 5..9 (y >= 0.5): 3 x 5 = 15 cells; its corners off the map mark nothing.
    grid = rasterize(empty_grid(1.0, 1.0, 0.1), [Rectangle((-1.0, 0.5), (0.3, 2.0))])
    assert grid.occupied.sum() == 15 and grid.occupied[5:, :3].all()
    # A circle centred outside (on the right edge's extension) marks only its part inside.
    half = rasterize(empty_grid(1.0, 1.0, 0.01), [Circle((1.0, 0.5), 0.3)])
    # Half the disc, pi * 0.3^2 / 2 / 0.01^2 = 1413.7 cells, within 2 %.
    assert abs(half.occupied.sum() - 1413.7) < 0.02 * 1413.7
    # A shape entirely outside the map changes nothing, a segment crossing it is cut.
    assert not rasterize(empty_grid(1.0, 1.0, 0.1), [Circle((5.0, 5.0), 1.0)]).occupied.any()
    cut = rasterize(empty_grid(1.0, 1.0, 0.1), [Segment((-2.0, 0.55), (3.0, 0.55), 0.0)])
    assert cut.occupied.sum() == 10 and cut.occupied[5].all()  # 0.55 / 0.1 = 5.5 -> row 5


def test_obstacle_dict_round_trip():
    examples = [
        {"type": "rectangle", "min": [5.0, 25.0], "max": [35.0, 25.5]},
        {"type": "circle", "center": [10.0, 10.0], "radius": 1.0},
        {"type": "polygon", "points": [[1.0, 1.0], [2.0, 1.0], [1.5, 2.0]]},
        {"type": "segment", "from": [0.0, 30.0], "to": [10.0, 30.0], "thickness": 0.2},
    ]
    for d in examples:
        shape = obstacle_from_dict(d)
        assert obstacle_to_dict(shape) == d
        assert obstacle_from_dict(obstacle_to_dict(shape)) == shape
    # Integer coordinates come back as floats (and still compare equal).
    out = obstacle_to_dict(obstacle_from_dict({"type": "polygon", "points": [[1, 1], [2, 1], [1, 2]]}))
    assert out == {"type": "polygon", "points": [[1.0, 1.0], [2.0, 1.0], [1.0, 2.0]]}
    assert all(isinstance(v, float) for p in out["points"] for v in p)
    assert obstacle_from_dict(examples[3]) == Segment((0.0, 30.0), (10.0, 30.0), 0.2)


@pytest.mark.parametrize(
    "bad, error",
    [
        ({"min": [0, 0], "max": [1, 1]}, KeyError),  # no type
        ({"type": "circle", "center": [0, 0]}, KeyError),  # no radius
        ({"type": "hexagon"}, ValueError),
        ({"type": "circle", "center": [0, 0], "radius": -1}, ValueError),
        ({"type": "circle", "center": [0, 0], "radius": 1, "radiuss": 2}, ValueError),
        ({"type": "rectangle", "min": [2, 0], "max": [1, 1]}, ValueError),  # min > max
        ({"type": "rectangle", "min": [0, 0, 0], "max": [1, 1]}, ValueError),
        ({"type": "polygon", "points": [[0, 0], [1, 1]]}, ValueError),
        ({"type": "segment", "from": [0, 0], "to": [1, "a"], "thickness": 0.1}, ValueError),
    ],
)
def test_obstacle_from_dict_rejects_malformed(bad, error):
    with pytest.raises(error):
        obstacle_from_dict(bad)


def _clipped_corner_cells(rect: Rectangle, res: float) -> set:
    """The corner cells of ``rect`` on a grid with origin (0, 0), max corner pulled inside."""
    r0, c0 = math.floor(rect.min[1] / res + 1e-9), math.floor(rect.min[0] / res + 1e-9)
    r1 = max(r0, math.ceil(rect.max[1] / res - 1e-9) - 1)
    c1 = max(c0, math.ceil(rect.max[0] / res - 1e-9) - 1)
    return {(r0, c0), (r0, c1), (r1, c0), (r1, c1)}


# Inside the 2 m map, keeping off its top / right edges (outside, as the map is half-open).
coordinate = st.floats(0.0, 1.99, allow_nan=False)


@settings(max_examples=150, deadline=None, database=None)
@given(coordinate, coordinate, coordinate, coordinate)
def test_rectangle_cells_property(xa, xb, ya, yb):
    # Any rectangle inside a 2 m x 2 m map at 0.05 m: every cell whose centre is inside is
    # occupied, and every occupied cell either has its centre inside, is a (clipped) corner
    # cell, or lies on the middle line of a rectangle thinner than a cell.
    rect = Rectangle((min(xa, xb), min(ya, yb)), (max(xa, xb), max(ya, yb)))
    res = 0.05
    grid = rasterize(empty_grid(2.0, 2.0, res), [rect])
    X, Y = grid.cell_centers()
    centre_inside = rect.contains(X, Y)
    assert grid.occupied[centre_inside].all()
    allowed = _clipped_corner_cells(rect, res)
    (x0, y0), (x1, y1) = rect.min, rect.max
    if not centre_inside.any(axis=1).any():  # no row centre inside: thin along y
        row = math.floor((y0 + y1) / 2 / res + 1e-9)
        allowed |= {(row, c) for c in range(grid.shape[1])}
    if not centre_inside.any(axis=0).any():  # thin along x
        col = math.floor((x0 + x1) / 2 / res + 1e-9)
        allowed |= {(r, col) for r in range(grid.shape[0])}
    for r, c in np.argwhere(grid.occupied & ~centre_inside):
        assert (r, c) in allowed
        # ... and such a cell still overlaps the rectangle.
        assert c * res <= x1 + 1e-9 and (c + 1) * res >= x0 - 1e-9
        assert r * res <= y1 + 1e-9 and (r + 1) * res >= y0 - 1e-9
    assert grid.occupied.any()  # no rectangle vanishes


# ----------------------------------------------------------------------------------------------
# ROS maps
# ----------------------------------------------------------------------------------------------

# A 4 x 3 image (width 4, height 3), first row at the top. With negate 0, p = (255 - v)/255:
#   v = 0 -> p = 1.0,  v = 254 -> p = 0.0039, v = 100 -> p = 0.608, v = 102 -> p = 153/255 = 0.6,
#   v = 200 -> p = 0.216, v = 255 -> p = 0.
GREY = np.array(
    [
        [0, 254, 254, 100],  # top row -> grid row 2
        [254, 102, 200, 254],
        [254, 254, 254, 0],  # bottom row -> grid row 0
    ],
    dtype=np.uint8,
)


def _write_map(tmp_path, meta=None, image_name="map.pgm", pixels=GREY, drop=(), **overrides):
    """Write ``map.yaml`` (defaults of map_saver, overridden / dropped as asked) and its image."""
    if pixels is not None:
        image = Image.fromarray(pixels)
        image.save(tmp_path / image_name)
    meta = {
        "image": image_name,
        "resolution": 0.5,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        **overrides,
    }
    for key in drop:
        del meta[key]
    path = tmp_path / "map.yaml"
    path.write_text(yaml.safe_dump(meta))
    return path


def test_load_pgm_flips_and_thresholds(tmp_path):
    # occupied iff p > 0.65: only the two black pixels (p = 1). The top-left pixel becomes grid
    # [2, 0] (top row -> last row), the bottom-right pixel grid [0, 3].
    grid = load_ros_map(_write_map(tmp_path))
    assert grid.shape == (3, 4) and grid.resolution == 0.5 and grid.origin == (0.0, 0.0)
    assert np.argwhere(grid.occupied).tolist() == [[0, 3], [2, 0]]
    assert grid.is_occupied((0.25, 1.25))  # the top-left pixel: x in [0, 0.5), y in [1.0, 1.5)


def test_load_lower_threshold(tmp_path):
    # occupied_thresh 0.5: now v = 100 (p = 0.608) and v = 102 (p = 0.6) are occupied too.
    # v = 100 is at image (row 0, col 3) -> grid [2, 3]; v = 102 at image (1, 1) -> grid [1, 1].
    grid = load_ros_map(_write_map(tmp_path, occupied_thresh=0.5))
    assert np.argwhere(grid.occupied).tolist() == [[0, 3], [1, 1], [2, 0], [2, 3]]


def test_value_exactly_at_threshold_is_occupied_as_in_nav2(tmp_path):
    # nav2 compares p >= occupied_thresh in float32: v = 102 gives p = 1 - 102/255 = 0.6, which
    # float32 rounds to float32(0.6) exactly, so it is occupied (ROS 1's p > 0.6 made it unknown).
    # v = 100 (p = 0.608 > 0.6) is occupied too.
    grid = load_ros_map(_write_map(tmp_path, occupied_thresh=0.6))
    assert grid.occupied[1, 1] and grid.occupied[2, 3]
    # Between the thresholds (0.196, 0.65) is unknown, driven as free: v = 200 (p = 0.216),
    # v = 102 (p = 0.6) and v = 100 (p = 0.608), at grid [1, 2], [1, 1] and [2, 3].
    grid = load_ros_map(_write_map(tmp_path))
    assert not grid.occupied[1, 2]
    assert np.argwhere(grid.unknown).tolist() == [[1, 1], [1, 2], [2, 3]]


def test_load_negate(tmp_path):
    # negate 1: p = v/255, so white is occupied: v = 254, 255 -> p = 0.996 > 0.65; v = 200 -> 0.784
    # too; v = 0 -> 0, v = 100 -> 0.39, v = 102 -> 0.4 are not. 12 - 4 = 8 occupied pixels.
    grid = load_ros_map(_write_map(tmp_path, negate=1))
    expected = np.flipud(GREY >= 200)
    assert np.array_equal(grid.occupied, expected) and grid.occupied.sum() == 8


def test_load_origin_offset(tmp_path):
    # origin (-1, 2): the bottom-right pixel (grid [0, 3]) covers x in [-1 + 1.5, -1 + 2.0).
    grid = load_ros_map(_write_map(tmp_path, origin=[-1.0, 2.0, 0.0]))
    assert grid.origin == (-1.0, 2.0) and grid.extent == (-1.0, 1.0, 2.0, 3.5)
    assert grid.is_occupied((0.75, 2.25)) and not grid.is_occupied((0.25, 2.25))


def test_load_ascii_pgm_and_mode_scale(tmp_path):
    # A plain (P2) PGM, 2 x 2, maxval 255, with mode "scale" read the same way.
    (tmp_path / "map.pgm").write_text("P2\n# a comment\n2 2\n255\n0 255\n255 255\n")
    grid = load_ros_map(_write_map(tmp_path, pixels=None, mode="scale"))
    assert grid.occupied.tolist() == [[False, False], [True, False]]  # top-left -> [1, 0]


def test_load_png_grey_rgb_rgba(tmp_path):
    grid = load_ros_map(_write_map(tmp_path, image_name="map.png"))
    assert np.argwhere(grid.occupied).tolist() == [[0, 3], [2, 0]]
    # RGB: ImageMagick's luma y = 0.212656 R + 0.715158 G + 0.072186 B, 8 bits floor(round(257 y)/257):
    # (0, 0, 90): y = 6.497 -> 6, p = 249/255 = 0.976 occupied;
    # (255, 255, 0): y = 236.59 -> 236, p = 19/255 = 0.075 <= 0.196 free.
    rgb = np.array([[[0, 0, 90], [255, 255, 0]]], dtype=np.uint8)
    grid = load_ros_map(_write_map(tmp_path, image_name="rgb.png", pixels=rgb))
    assert grid.occupied.tolist() == [[True, False]] and not grid.unknown.any()
    # RGBA: alpha below 255 is unknown (nav2), so a transparent black pixel is not occupied.
    rgba = np.array([[[0, 0, 0, 0], [255, 255, 255, 255]]], dtype=np.uint8)
    grid = load_ros_map(_write_map(tmp_path, image_name="rgba.png", pixels=rgba))
    assert grid.occupied.tolist() == [[False, False]]
    assert grid.unknown.tolist() == [[True, False]]


@pytest.mark.parametrize(
    "overrides, drop, message",
    [
        ({}, ("resolution",), "map.yaml: resolution: missing"),
        ({}, ("negate",), "map.yaml: negate: missing"),
        ({"resolution": 0}, (), r"map.yaml: resolution: must be > 0 \(got 0\)"),
        ({"resolution": "fine"}, (), "map.yaml: resolution: must be a finite number"),
        ({"origin": [0.0, 0.0, "up"]}, (), "map.yaml: origin: must be a finite number"),
        ({"origin": [0.0, 0.0]}, (), r"map.yaml: origin: expected \[x, y, yaw\]"),
        ({"negate": 0.5}, (), "map.yaml: negate: must be an integer or true/false"),
        ({"occupied_thresh": 1.5}, (), r"map.yaml: occupied_thresh: must be in \[0, 1\]"),
        ({"free_thresh": 0.7}, (), "map.yaml: free_thresh: must be <= occupied_thresh"),
        ({"mode": "binary"}, (), "map.yaml: mode: must be one of trinary, scale, raw"),
        ({"image": "missing.pgm"}, (), "map.yaml: image: file not found: .*missing.pgm"),
    ],
)
def test_load_errors_name_file_and_key(tmp_path, overrides, drop, message):
    path = _write_map(tmp_path, drop=drop, **overrides)
    with pytest.raises(MapError, match=message):
        load_ros_map(path)


def test_load_errors_for_bad_files(tmp_path):
    with pytest.raises(MapError, match="nowhere.yaml: cannot read"):
        load_ros_map(tmp_path / "nowhere.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(MapError, match="list.yaml: expected a YAML mapping"):
        load_ros_map(tmp_path / "list.yaml")
    (tmp_path / "junk.pgm").write_bytes(b"not an image")
    with pytest.raises(MapError, match="map.yaml: image: cannot read"):
        load_ros_map(_write_map(tmp_path, image_name="junk.pgm", pixels=None))
    assert issubclass(MapError, ValueError)


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    grid = OccupancyGrid(rng.random((7, 11)) < 0.3, 0.05, (-1.5, 2.25))
    path = save_ros_map(grid, tmp_path / "sub" / "room.yaml")
    assert path == tmp_path / "sub" / "room.yaml"
    assert load_ros_map(path) == grid
    # The image is a binary PGM of 0 (occupied) and 254 (free), top row first.
    raw = (tmp_path / "sub" / "room.pgm").read_bytes()
    assert raw.startswith(b"P5\n11 7\n255\n")
    pixels = np.frombuffer(raw[-77:], dtype=np.uint8).reshape(7, 11)  # 7 * 11 = 77 bytes
    assert np.array_equal(pixels, np.where(np.flipud(grid.occupied), 0, 254))
    meta = yaml.safe_load(path.read_text())
    assert meta == {
        "image": "room.pgm",
        "resolution": 0.05,
        "origin": [-1.5, 2.25, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    # An explicit image name.
    save_ros_map(grid, tmp_path / "b.yaml", image="b_map.pgm")
    assert load_ros_map(tmp_path / "b.yaml") == grid and (tmp_path / "b_map.pgm").is_file()


# ----------------------------------------------------------------------------------------------
# The bundled office map
# ----------------------------------------------------------------------------------------------


def _office_script():
    spec = importlib.util.spec_from_file_location("make_office_map", REPO / "scripts" / "make_office_map.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_office_map_is_up_to_date_and_traps_the_straight_line():
    office = _office_script()
    grid = load_ros_map(REPO / "data" / "maps" / "office.yaml")
    assert grid == office.build_office_grid()  # regenerate with scripts/make_office_map.py
    assert grid.shape == (300, 400)  # 15 m / 0.05, 20 m / 0.05
    assert not grid.is_occupied(office.START) and not grid.is_occupied(office.GOAL)
    # Walk the straight line start -> goal: free down to the back wall's inner face y = 3.8,
    # then the back wall (y in [3.6, 3.8)), then free again in room 4 behind it.
    (sx, sy), (gx, gy) = office.START, office.GOAL
    ys = np.linspace(sy, gy, 651)  # 0.01 m apart
    blocked = grid.is_occupied(np.column_stack([np.full_like(ys, sx), ys]))
    assert ys[blocked].min() >= 3.6 - 1e-9 and ys[blocked].max() < 3.8
    # The alcove's side walls, 1 m either side of the line, flank it from y = 3.6 to 7.0.
    for y in (4.0, 5.5, 6.9):
        assert grid.is_occupied((8.9, y)) and grid.is_occupied((11.1, y))
        assert not grid.is_occupied((9.05, y)) and not grid.is_occupied((10.95, y))


# Issue 20, item 14: huge shapes cost what the map costs, not what their bounding box costs.
_HUGE_SHAPES = """
import sys, time
from lmcore.method.world import Circle, Rectangle, Segment, empty_grid, rasterize
grid = empty_grid(150.0, 150.0, 0.05)  # 9e6 cells
kind = sys.argv[1]
if kind == "circles":
    shapes = [Circle((75.0 + i % 7, 75.0 - i % 5), 1000.0) for i in range(10_000)]
else:
    shapes = [Segment((-3000.0 + i % 11, -2000.0), (3000.0, 2000.0 + i % 3), 2500.0)
              for i in range(10_000)]
out = rasterize(grid, shapes)
assert out.occupied.all()
"""


@pytest.mark.parametrize("kind", ["circles", "segments"])
def test_ten_thousand_huge_shapes_rasterise_in_bounded_work(kind):
    # before: every shape tested every cell of its bounding box clipped to the map, 1e10 tests
    # here (10,000 circles of 1000 m on a 353 m map ran past 900 s); a hang guard, not a speed
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-c", _HUGE_SHAPES, kind], capture_output=True,
                         text=True, timeout=30)
    assert res.returncode == 0, res.stderr
