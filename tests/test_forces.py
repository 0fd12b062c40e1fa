"""Eq. 1 with hand-computed numbers (method.md section 3)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from lmcore.method.forces import angle_between, attractive_force, repulsive_force, total_force, unit


def test_attractive_force_points_at_the_goal():
    # xi (X_g - X) = 2 * ((4, 5) - (1, 1)) = (6, 8)
    np.testing.assert_allclose(attractive_force([1, 1], [4, 5], 2.0), [6.0, 8.0])


def test_single_point_obstacle():
    # d = 1, eta = 1, rho0 = 2: eta (1/d - 1/rho0) / d^2 = 1 * (1 - 0.5) / 1 = 0.5,
    # direction (X - p)/d = ((0, 0) - (1, 0)) / 1 = (-1, 0)  ->  F_rep = (-0.5, 0)
    np.testing.assert_allclose(repulsive_force([0, 0], [[1, 0]], 1.0, 2.0), [-0.5, 0.0])


def test_single_point_obstacle_oblique():
    # p = (3, 4), d = 5, eta = 2, rho0 = 10: 2 * (1/5 - 1/10) / 25 = 0.008,
    # unit vector (X - p)/d = (-0.6, -0.8)  ->  F_rep = (-0.0048, -0.0064)
    np.testing.assert_allclose(repulsive_force([0, 0], [[3, 4]], 2.0, 10.0),
                               [-0.0048, -0.0064], rtol=1e-12)


def test_cut_off_at_rho0_and_no_points():
    # d = 2 = rho0: (1/2 - 1/2) = 0 and the point is outside d < rho0 anyway
    np.testing.assert_array_equal(repulsive_force([0, 0], [[0, 2]], 1.0, 2.0), [0.0, 0.0])
    np.testing.assert_array_equal(repulsive_force([0, 0], [[0, 7]], 1.0, 2.0), [0.0, 0.0])
    np.testing.assert_array_equal(repulsive_force([0, 0], np.zeros((0, 2)), 1.0, 2.0), [0, 0])


def test_contributions_add_up():
    # two points at d = 1 on either side cancel; a third at d = 1 ahead gives (0, -0.5)
    f = repulsive_force([0, 0], [[1, 0], [-1, 0], [0, 1]], 1.0, 2.0)
    np.testing.assert_allclose(f, [0.0, -0.5], atol=1e-15)


def test_symmetric_wall_is_antiparallel_to_attraction():
    # a wall y = 3 sampled symmetrically about x = 0, goal straight ahead: the x parts cancel
    xs = np.linspace(-2, 2, 41)
    wall = np.column_stack([xs, np.full_like(xs, 3.0)])
    f_att, f_rep, f_tot = total_force([0, 0], [0, 10], wall, 1.0, 1.0, 5.0)
    assert f_rep[1] < 0 and abs(f_rep[0]) < 1e-12
    assert angle_between(f_att, -f_rep) < 1e-12
    np.testing.assert_allclose(f_tot, f_att + f_rep)


def test_angle_between():
    assert angle_between([1, 0], [0, 1]) == pytest.approx(math.pi / 2)
    assert angle_between([1, 0], [-1, 0]) == pytest.approx(math.pi)
    assert angle_between([1, 1], [2, 2]) == pytest.approx(0.0, abs=1e-15)
    assert math.isnan(angle_between([0, 0], [1, 0]))


def test_unit():
    np.testing.assert_allclose(unit([3, 4]), [0.6, 0.8])
    np.testing.assert_array_equal(unit([0, 0]), [0, 0])


coord = st.floats(-50, 50, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(x=coord, y=coord, pts=st.lists(st.tuples(coord, coord), max_size=30),
       eta=st.floats(0, 100), rho0=st.floats(0.1, 20))
def test_forces_are_finite_outside_obstacles(x, y, pts, eta, rho0):
    # a robot that is not on an obstacle point feels a finite force
    pts = np.array(pts, dtype=float).reshape(-1, 2)
    pts = pts[np.hypot(pts[:, 0] - x, pts[:, 1] - y) > 1e-3]
    f_att, f_rep, f_tot = total_force([x, y], [0, 0], pts, 1.0, eta, rho0)
    assert np.all(np.isfinite(f_tot)) and np.all(np.isfinite(f_rep))
    # repulsion never pulls the robot towards a single point
    if len(pts) == 1:
        assert np.dot(f_rep, np.array([x, y]) - pts[0]) >= 0
