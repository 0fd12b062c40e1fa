"""Methods I and II on constructed scans (method.md section 6)."""

import math

import numpy as np
import pytest

from lmcore.predictors.method2 import method2_scan_horizon
from lmcore.predictors.method1 import _method1_predicts_fast, method1_predicts, passage_gaps
from lmcore.config import Lidar
from lmcore.predictors.method1 import Method1Params
from lmcore.method.sensor import scan
from lmcore.method.world import Rectangle, empty_grid, rasterize

# a robot at the origin facing the goal at (0, 10): 181 rays from 0 to 180 degrees
ANGLES = np.radians(np.arange(181.0))
GOAL = np.array([0.0, 10.0])
ORIGIN = np.zeros(2)


def ring(r=2.0, open_deg=()):
    """A scan of a circle of radius r around the robot, with some rays open (no return)."""
    ranges = np.full(181, r)
    ranges[list(open_deg)] = np.inf
    return ranges


def test_closed_ring_has_no_passage():
    # adjacent hits 1 degree apart at r = 2: gap 2 * 2 * sin(0.5 deg) = 0.0349 m < 0.6
    gaps, n = passage_gaps(ORIGIN, ANGLES, ring(), math.pi / 2, math.pi / 2)
    assert n == 181
    assert gaps.max() == pytest.approx(4 * math.sin(math.radians(0.5)))
    assert method1_predicts(ORIGIN, ANGLES, ring(), GOAL) == (True, pytest.approx(gaps.max()))


def test_wide_opening_is_a_passage():
    # rays 80..100 open: the hits at 79 and 101 deg are 22 deg apart at r = 2:
    # chord 2 * 2 * sin(11 deg) = 0.763 m >= 0.6  ->  a passage, no prediction
    predicted, widest = method1_predicts(ORIGIN, ANGLES, ring(open_deg=range(80, 101)), GOAL)
    assert not predicted and widest == pytest.approx(4 * math.sin(math.radians(11)))


def test_narrow_opening_is_no_passage():
    # rays 86..94 open: hits at 85 and 95 deg, chord 4 sin(5 deg) = 0.349 m < 0.6
    predicted, widest = method1_predicts(ORIGIN, ANGLES, ring(open_deg=range(86, 95)), GOAL)
    assert predicted and widest == pytest.approx(4 * math.sin(math.radians(5)))


def test_edge_runs_count_as_gaps():
    # rays 0..19 open on the right edge: the outermost hit at 20 deg, r = 2,
    # open run dphi = 20 deg: chord 2 * 2 * sin(10 deg) = 0.695 m >= 0.6
    gaps, _ = passage_gaps(ORIGIN, ANGLES, ring(open_deg=range(0, 20)), math.pi / 2, math.pi / 2)
    assert gaps[-2] == pytest.approx(4 * math.sin(math.radians(10)))  # first edge
    assert gaps[-1] == 0.0  # the left edge ray itself is a hit
    assert not method1_predicts(ORIGIN, ANGLES, ring(open_deg=range(0, 20)), GOAL)[0]


def test_beta_limits_the_sector():
    # with beta = 30 deg only rays 60..120 count: the opening at 0..19 is outside it
    params = Method1Params(beta_deg=30.0, w_pass=0.6)
    assert method1_predicts(ORIGIN, ANGLES, ring(open_deg=range(0, 20)), GOAL, params)[0]


def test_no_hit_means_no_prediction():
    predicted, widest = method1_predicts(ORIGIN, ANGLES, np.full(181, np.inf), GOAL)
    assert not predicted and math.isnan(widest)


def test_method2_horizon_against_a_wall():
    # a wall whose lower face is at y = 3.0 (a multiple of the 0.05 m cell), sensed by the
    # robot's own scan (181 rays over 180 deg, heading +y): the ray along F_tot = (0, 1)
    # from (5, 1) is the middle ray, which enters the wall after exactly 2.0 m
    grid = rasterize(empty_grid(10, 10, 0.05), [Rectangle((0.0, 3.0), (10.0, 3.5))])
    lidar = Lidar(n_rays=181, fov_deg=180.0, range=5.0)

    def horizon(x, y, f_tot):
        heading = math.pi / 2
        ranges = scan(grid, np.array([x, y]), heading, lidar)
        return method2_scan_horizon(lidar.angles(heading), ranges, np.array(f_tot), lidar)

    assert horizon(5.0, 1.0, (0.0, 1.0)) == pytest.approx(2.0)
    # 2.0 < lambda_stagnation / 2 = 2.5: predicted; from y = 0.4 the horizon is 2.6: not
    assert horizon(5.0, 0.4, (0.0, 3.0)) == pytest.approx(2.6)
    # pointing away from the wall, behind the robot: outside the field of view, no return
    assert horizon(5.0, 1.0, (0.0, -1.0)) == math.inf


# ----------------------------------------------------------------- issue 9
def _room_scan(heading):
    """A 360-degree, 360-ray scan from the centre of a closed 5.5 m room."""
    grid = rasterize(empty_grid(7.0, 7.0), [
        Rectangle((0.5, 0.5), (6.5, 0.75)), Rectangle((0.5, 6.25), (6.5, 6.5)),
        Rectangle((0.5, 0.5), (0.75, 6.5)), Rectangle((6.25, 0.5), (6.5, 6.5))])
    position = np.array([3.5, 3.5])
    lidar = Lidar(fov_deg=360.0, n_rays=360, range=8.0)
    angles = lidar.angles(heading)
    return position, angles, scan(grid, position, heading, lidar)


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 45.0, 180.0, -90.0])
def test_method1_treats_a_full_circle_scan_as_circular(heading_deg):
    # a closed room, walls ~2.75 m away all round: neighbouring hits lie ~5 cm apart, so no
    # passage anywhere. The goal (up, outside the room) puts the sector at [0, 180] deg;
    # facing 0 or -90 deg the scan's seam (heading +- 180 deg) lies at its edge or inside
    # it, and taking the rays in array order joined two hits 180 deg apart: a ~5 m "gap"
    # and no prediction (issue 9; these two headings failed before the fix)
    position, angles, ranges = _room_scan(math.radians(heading_deg))
    goal = np.array([3.5, 20.0])
    predicted, widest = method1_predicts(position, angles, ranges, goal)
    assert predicted and widest < 0.1
    gaps, _ = passage_gaps(position, angles, ranges, math.pi / 2, math.pi / 2)
    assert gaps.max() < 0.1
    fast = _method1_predicts_fast(position, angles, ranges, goal)
    assert fast == (predicted, widest)


def test_method1_edge_runs_are_an_option():
    # a 2 m wall straight ahead at 2 m, nothing else: the open runs beside it are wide
    # edge gaps (our reading) but not passages between two obstacles (the stricter one)
    grid = rasterize(empty_grid(10.0, 10.0), [Rectangle((4.0, 7.0), (6.0, 7.2))])
    position, heading = np.array([5.0, 5.0]), math.pi / 2
    lidar = Lidar(range=5.0)
    angles, ranges = lidar.angles(heading), scan(grid, position, heading, lidar)
    goal = np.array([5.0, 9.5])
    ours = method1_predicts(position, angles, ranges, goal, Method1Params())
    strict = method1_predicts(position, angles, ranges, goal, Method1Params(edge_runs=False))
    assert ours[0] is False and ours[1] > 1.0
    assert strict[0] is True and strict[1] < 0.1
    for params in (Method1Params(), Method1Params(edge_runs=False)):
        assert _method1_predicts_fast(position, angles, ranges, goal, params) == \
            method1_predicts(position, angles, ranges, goal, params)
