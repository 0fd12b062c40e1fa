"""Algorithm 1, piece by piece, against hand arithmetic (method.md section 5)."""

from dataclasses import replace
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from lmcore.config import ApfParams, Lidar
from lmcore.predictors.dbf import MAX_AREA_CELLS, DbfParams, sector_resolution
from lmcore.predictors.dbf import (AreaRaster, DbfPredictor, bayes_update, force_along, group_a_points,
                        occupied_ratio, project_local_minimum, sector_mask)
from lmcore.analysis.experiment import run_scenario
from lmcore.method.simulator import WorldContext
from lmcore.method.world import empty_grid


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
def _worst_sector_error(rho0, fov, res, placements=8):
    """The largest relative error of one sector's raster area over random placements of its
    centre within a cell and random headings."""
    rng = np.random.default_rng(1)
    exact = rho0**2 * fov / 2
    worst = 0.0
    for _ in range(placements):
        c = rng.random(2) * res
        raster = AreaRaster.covering(c[0] - rho0, c[1] - rho0, c[0] + rho0, c[1] + rho0, res)
        xs, ys = raster.centers()
        area = sector_mask(xs, ys, c, rng.random() * 2 * math.pi, rho0, fov).sum() * res**2
        worst = max(worst, abs(area - exact) / exact)
    return worst


@pytest.mark.parametrize("rho0", [0.05, 0.5, 1.0, 2.0, 5.0, 8.0, 20.0, 50.0])
@pytest.mark.parametrize("fov_deg", [4.0, 10.0, 30.0, 60.0, 90.0, 180.0, 270.0, 360.0])
def test_sector_area_on_the_default_raster_is_within_one_percent(rho0, fov_deg):
    # over the ranges and fields of view the schema allows (and the area raster resolves):
    # |SA| on the raster of the default cell = rho0^2 fov / 2 within 1 %. The fixed 0.1 m
    # cell of old erred by 7 % at 1 m and 60 deg, 16 % at 0.5 m (issue 9)
    lidar = Lidar(fov_deg=fov_deg, range=rho0)
    assert DbfParams().area_problem(lidar) is None
    res = DbfParams().resolution_for(lidar)
    assert res == sector_resolution(rho0, lidar.fov) <= 0.1
    assert _worst_sector_error(rho0, lidar.fov, res) <= 0.01


def test_the_default_cell_is_the_old_one_for_the_bundled_sensor():
    # 8 m, 180 deg: area / (16 perimeter) = 100.5 / (16 * 41.1) = 0.153 m, capped at 0.1 m
    assert DbfParams().resolution_for(Lidar(range=8.0)) == 0.1
    # 5 m, 180 deg: 39.270 / (16 * 25.708) = 0.09547 m
    assert DbfParams().resolution_for(Lidar(range=5.0)) == pytest.approx(0.09547, abs=1e-5)


def test_narrow_sectors_and_coarse_cells_are_rejected():
    # 0.1 deg at 5 m needs cells of 0.05 * 5 * 0.00175 / 2.0017 ~ 1.4e-4 m: ~5e9 cells over
    # the sector's 10 m square, more than MAX_AREA_CELLS (the AOI would otherwise hold no
    # cell at 0.1 m and L_t = |RA ∩ AOI| / |AOI| divide by zero)
    problem = DbfParams().area_problem(Lidar(fov_deg=0.1))
    assert problem is not None and f"{MAX_AREA_CELLS:,}" in problem
    coarse = DbfParams(area_resolution=0.1).area_problem(Lidar(fov_deg=60.0, range=1.0))
    assert coarse is not None and "within 1 %" in coarse
    # a range of 5e-324 m (which the schema allows) needs cells of ~1e-325 m: rejected,
    # where dividing by that cell once gave a ZeroDivisionError
    tiny = DbfParams().area_problem(Lidar(range=5e-324))
    assert tiny is not None and "finer than" in tiny
    predictor = DbfPredictor(DbfParams())
    ctx = WorldContext(grid=empty_grid(10.0, 10.0), goal=np.array([5.0, 9.0]), apf=ApfParams(),
                       lidar=Lidar(fov_deg=0.1))
    with pytest.raises(ValueError, match="more than the"):
        predictor.reset(ctx)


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


# ----------------------------------------------------------------- hypothesis life
def test_the_literal_mode_never_drops_a_hypothesis(bundled):
    # Algorithm 1 never drops a hypothesis. side_opening: with both of our drop rules off
    # the one hypothesis (t0 = 71) lives to the goal, though the robot passes X_lm; with
    # only recheck_parallel off it is dropped there ("dropped_passed"), as before issue 9
    side, _ = bundled("side_opening")
    literal = run_scenario(side.with_changes(
        dbf=replace(side.dbf, recheck_parallel=False, drop_when_passed=False)))
    dbf = literal.predictors["dbf"]
    assert [r.events for r in dbf.records if r.events] == [("trigger",)]
    assert len(dbf.hypotheses) == 1 and all(r.active for r in dbf.records[71:])
    passed = run_scenario(side.with_changes(dbf=replace(side.dbf, recheck_parallel=False)))
    assert ("dropped_passed",) in [r.events for r in passed.predictors["dbf"].records]


def test_a_step_that_drops_and_starts_records_both_events(bundled):
    # the wall case's trigger at t = 71, then the same step seen again 2 Delta past X_lm
    # along u (forces unchanged, so still parallel): the live hypothesis is dropped as
    # passed and a new one starts at once; the record keeps both events, in that order
    wall, ep = bundled("wall")
    predictor = DbfPredictor(wall.dbf, keep_areas=False)
    predictor.reset(WorldContext(grid=wall.grid, goal=wall.goal, apf=wall.apf, lidar=wall.lidar))
    trigger = ep.records[71]
    predictor.observe(trigger)
    hyp = predictor.hypothesis
    assert predictor.records[-1].events == ("trigger",)
    later = replace(trigger, t=72, position=hyp.x_lm + 2 * wall.apf.step * hyp.u)
    predictor.observe(later)
    rec = predictor.records[-1]
    assert rec.events[0] == "dropped_passed" and rec.events[1] in ("trigger", "no_root")
    assert len(rec.events) == 2 and rec.event == rec.events[-1]
