"""Algorithm 1, piece by piece, against hand arithmetic (method.md section 5)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from lmcore.config import DbfParams
from lmcore.dbf import (AreaRaster, bayes_update, force_along, group_a_points,
                        occupied_ratio, project_local_minimum, sector_mask)


def bel(log_lm, log_n):
    return math.exp(log_lm), math.exp(log_n)


# ----------------------------------------------------------------- Definition 4
def test_occupied_ratio():
    # 2 of 4 rays return a hit: alpha / pi = 2/4
    assert occupied_ratio(np.array([1.0, np.inf, 2.0, np.inf])) == 0.5
    assert occupied_ratio(np.full(181, np.inf)) == 0.0
    assert occupied_ratio(np.ones(181)) == 1.0


# ----------------------------------------------------------------- the two-state filter
def test_two_steps_by_hand():
    # bel_t0 = 1/4: bel_LM(t0-1) = 0.25, bel_N(t0-1) = 0.75
    lm, n = math.log(0.25), math.log(0.75)
    # step 1, a = 0.6, L = 0.5:
    #   prediction  bbar_LM = 0.6 * 0.25 = 0.15       bbar_N = 0.4 * 0.75 = 0.3
    #   correction  b_LM = 0.5 * 0.15 = 0.075         b_N = 0.5 * 0.3 = 0.15
    #   normalise   bel_LM = 0.075 / 0.225 = 1/3      bel_N = 2/3
    lm, n = bayes_update(lm, n, 0.6, 0.5)
    assert bel(lm, n) == pytest.approx((1 / 3, 2 / 3), rel=1e-12)
    # step 2, a = 0.8, L = 0.9:
    #   bbar_LM = 0.8/3 = 0.266667   bbar_N = 0.2 * 2/3 = 0.133333
    #   b_LM = 0.9 * 0.266667 = 0.24 b_N = 0.1 * 0.133333 = 0.0133333
    #   bel_LM = 0.24 / 0.2533333 = 18/19
    lm, n = bayes_update(lm, n, 0.8, 0.9)
    assert bel(lm, n) == pytest.approx((18 / 19, 1 / 19), rel=1e-12)


def test_certainty_is_exact():
    # a_t = 1 kills the NotLocalMin branch: bel_LM = 1 exactly, as the plain formula gives
    lm, n = bayes_update(math.log(0.01), math.log(0.99), 1.0, 0.3)
    assert math.exp(lm) == 1.0 and math.exp(n) == 0.0
    lm, n = bayes_update(math.log(0.01), math.log(0.99), 0.3, 1.0)
    assert math.exp(lm) == 1.0


def test_zero_evidence_keeps_previous_belief():
    # a_t = 0 and L_t = 1: b_LM = 0 and b_N = 0, the step keeps the previous belief
    before = (math.log(0.3), math.log(0.7))
    assert bayes_update(*before, 0.0, 1.0) == before


def test_no_underflow_in_long_hypotheses():
    # 2000 steps of a = L = 0.01 multiply bel_LM by ~1e-8 each: the plain product is 0.0,
    # the log-space belief stays a positive number
    lm, n = math.log(0.5), math.log(0.5)
    for _ in range(2000):
        lm, n = bayes_update(lm, n, 0.01, 0.01)
    assert math.exp(n) == 1.0 and math.isfinite(lm) and lm < -1000


prob = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(b0=st.floats(1e-6, 1.0 - 1e-6), steps=st.lists(st.tuples(prob, prob), max_size=60))
def test_belief_stays_a_probability(b0, steps):
    lm, n = math.log(b0), math.log(1 - b0)
    for a_t, l_t in steps:
        lm, n = bayes_update(lm, n, a_t, l_t)
        p_lm, p_n = bel(lm, n)
        assert 0.0 <= p_lm <= 1.0 and 0.0 <= p_n <= 1.0
        assert math.isfinite(p_lm) and p_lm + p_n == pytest.approx(1.0)


# ----------------------------------------------------------------- X_lm
def test_x_lm_matches_the_analytic_root_for_one_point():
    # robot at 0, goal at (0, 10), one point at (0, 5), u = (0, 1), xi = 1, rho0 = 5.
    # Along u: f(s) = (10 - s) - eta (1/d - 1/5)/d^2 with d = 5 - s.
    # Choosing the root at s = 4 (d = 1): 6 = eta (1 - 0.2)  ->  eta = 7.5.
    x0, u, goal, pts = np.zeros(2), np.array([0.0, 1.0]), np.array([0.0, 10.0]), np.array([[0.0, 5.0]])
    s_lm = project_local_minimum(x0, u, goal, pts, 1.0, 7.5, 5.0, step=0.1, s_max=5.0)
    assert s_lm == pytest.approx(4.0, abs=1e-8)
    assert force_along(4.0, x0, u, goal, pts, 1.0, 7.5, 5.0) == pytest.approx(0.0, abs=1e-12)


def test_no_sign_change_means_no_hypothesis():
    # eta tiny: the attraction wins all the way to s_max = 3 (d = 2 at the end)
    s_lm = project_local_minimum(np.zeros(2), np.array([0.0, 1.0]), np.array([0.0, 10.0]),
                                 np.array([[0.0, 5.0]]), 1.0, 1e-3, 5.0, 0.1, s_max=3.0)
    assert s_lm is None


def test_group_a():
    x0, u = np.array([1.0, 2.0]), np.array([0.0, 1.0])
    # s_lm = 0.35, Delta = 0.1: k = 0..3 (0, 0.1, 0.2, 0.3) plus X_lm itself at 0.35
    ga = group_a_points(x0, u, 0.35, 0.1)
    np.testing.assert_allclose(ga[:, 1] - 2.0, [0.0, 0.1, 0.2, 0.3, 0.35])
    assert 1 / len(ga) == pytest.approx(0.2)
    # s_lm = 0.3 is a multiple of Delta: X_lm is the last point already
    assert len(group_a_points(x0, u, 0.3, 0.1)) == 4


# ----------------------------------------------------------------- areas
@pytest.mark.parametrize("fov_deg", [90.0, 180.0, 270.0, 360.0])
def test_sector_area_on_the_raster_is_within_one_percent(fov_deg):
    # the default 0.1 m raster: |SA| = rho0^2 fov / 2 within 1 %
    rho0, fov = 5.0, math.radians(fov_deg)
    raster = AreaRaster.covering(-6, -6, 6, 6, DbfParams().area_resolution)
    xs, ys = raster.centers()
    area = sector_mask(xs, ys, np.zeros(2), 0.3, rho0, fov).sum() * raster.cell_area
    assert area == pytest.approx(rho0**2 * fov / 2, rel=0.01)


def test_sector_membership():
    c = np.zeros(2)
    pts = np.array([[1.0, 0.0], [-1.0, 0.0], [0.01, 1.0], [4.9, 0.0], [5.1, 0.0]])
    inside = sector_mask(pts[:, 0], pts[:, 1], c, 0.0, 5.0, math.pi)
    assert inside.tolist() == [True, False, True, True, False]
    # heading up (pi/2): the point behind (0, -1) is out, ahead (0, 1) in
    up = sector_mask(np.array([0.0, 0.0]), np.array([1.0, -1.0]), c, math.pi / 2, 5.0, math.pi)
    assert up.tolist() == [True, False]


def test_occlusion_clips_the_sector():
    # one ray straight ahead with a hit at 2 m: a point at 3 m along it is hidden
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    ranges = np.full(181, np.inf)
    ranges[90] = 2.0
    pts = np.array([[1.5, 0.0], [3.0, 0.0], [0.5, 3.0]])
    inside = sector_mask(pts[:, 0], pts[:, 1], np.zeros(2), 0.0, 5.0, math.pi, ranges, angles)
    assert inside.tolist() == [True, False, True]


def test_raster_geometry():
    r = AreaRaster.covering(0.0, 0.0, 1.0, 0.5, 0.1)
    assert r.shape == (5, 10) and r.cell_area == pytest.approx(0.01)
    xs, ys = r.centers()
    assert xs[0, 0] == pytest.approx(0.05) and ys[-1, -1] == pytest.approx(0.45)
    assert r.extent == pytest.approx((0.0, 1.0, 0.0, 0.5))
    # the axes: x of the 10 columns 0.05 .. 0.95, y of the 5 rows 0.05 .. 0.45; the centres
    # are their grid, value for value
    col_x, row_y = r.axes()
    np.testing.assert_allclose(col_x, 0.05 + 0.1 * np.arange(10))
    np.testing.assert_allclose(row_y, 0.05 + 0.1 * np.arange(5))
    assert np.array_equal(xs, np.broadcast_to(col_x, (5, 10)))
    assert np.array_equal(ys, np.broadcast_to(row_y[:, None], (5, 10)))
