"""Every compiled fast path against the readable NumPy version it accelerates.

The fast paths do the same arithmetic in the same order, so they agree to the bit (not just
to a tolerance): the episodes must stay the same step for step (the notebooks' committed
outputs depend on them). The last tests run whole bundled episodes twice, once with every
fast path swapped for its reference, and compare every record. (The ray casting kernels
have their own tests against the reference in tests/test_sensor.py.)
"""

from __future__ import annotations

from dataclasses import replace
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from lmcore.predictors import dbf, method1, method2, spec
from lmcore.method import forces, simulator
from lmcore.predictors.method2 import scan_range_along
from lmcore.predictors.method1 import _method1_predicts_fast, method1_predicts
from lmcore.config import Lidar
from lmcore.predictors.method1 import Method1Params
from lmcore.predictors.dbf import (AreaRaster, _aoi_cells, _aoi_fast, _brent_root,
                        _force_along_kernel, _force_along_lower_bound, _parallel_angle,
                        _project_local_minimum_fast, _recognize_fast, aoi_mask, force_along,
                        group_a_points, project_local_minimum, sector_mask)
from lmcore.analysis.experiment import default_predictors
from lmcore.fastpath import Warmup
from lmcore.method.forces import angle_between, attractive_force, repulsive_force, total_force
from lmcore.method.sensor import PreparedGrid, Scanner, relative_angles, cast_rays, hit_points, scan
from lmcore.method.simulator import WorldContext, _blocked, _blocked_checker, _forces, simulate
from lmcore.method.world import Circle, Rectangle, empty_grid, rasterize


@pytest.fixture(autouse=True, scope="module")
def kernels_only():
    """Every fast path through its compiled kernel from the first call (no NumPy warm-up):
    these tests compare the kernels with the readable versions."""
    before = Warmup.enabled
    Warmup.enabled = False
    yield
    Warmup.enabled = before

# coordinates on a 0.1 mm lattice: distances are 0 or >= 1e-4 m (the reference overflows
# in 1/d**3 at subnormal distances, a case the simulator never meets)
finite = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False).map(
    lambda v: round(v, 4))
point = st.tuples(finite, finite).map(np.array)


def points_strategy(max_size=60):
    return st.lists(st.tuples(finite, finite), min_size=0, max_size=max_size).map(
        lambda p: np.array(p, dtype=float).reshape(-1, 2))


def same(a, b) -> bool:
    """Equal to the bit, nan equal to nan."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


# ------------------------------------------------------------------------- S(t)
def _random_world(seed):
    rng = np.random.default_rng(seed)
    obstacles = [Circle((float(cx), float(cy)), float(r))
                 for cx, cy, r in zip(rng.uniform(0, 12, 6), rng.uniform(0, 12, 6),
                                      rng.uniform(0.2, 1.5, 6))]
    obstacles.append(Rectangle((2.0, 6.0), (10.0, 6.5)))
    return rasterize(empty_grid(12.0, 12.0, 0.05), obstacles)


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 100_000), x=st.floats(-1.0, 13.0), y=st.floats(-1.0, 13.0),
       heading=st.floats(-10.0, 10.0), n=st.integers(1, 400), rho0=st.floats(0.5, 10.0))
def test_scan_points_is_scan_then_hit_points(seed, x, y, heading, n, rho0):
    # the simulator's one call per step: angles, ranges and S(t) as the readable calls give
    grid = _random_world(seed % 7)
    lidar = Lidar(n_rays=n, range=rho0)
    angles, ranges, points = PreparedGrid(grid).scan_points(x, y, heading,
                                                             relative_angles(lidar), rho0)
    assert same(angles, heading + lidar.relative_angles())
    assert same(ranges, scan(grid, (x, y), heading, lidar))
    expected = hit_points((x, y), heading + lidar.relative_angles(), ranges)
    assert points.shape == expected.shape and same(points, expected)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 6), x=st.floats(-1.0, 13.0), y=st.floats(-1.0, 13.0),
       fx=st.floats(-5.0, 5.0), fy=st.floats(-5.0, 5.0), rho0=st.floats(0.5, 10.0))
def test_single_rays_are_cast_rays(seed, x, y, fx, fy, rho0):
    # the simulator's check of a move: one ray on the prepared grid
    grid = _random_world(seed)
    context = WorldContext(grid=grid, goal=np.zeros(2), apf=None, lidar=Lidar(range=rho0))
    position = np.array([x, y])
    angle = math.atan2(fy, fx)
    assert same(context.scanner.cast(x, y, angle, rho0),
                cast_rays(grid, position, np.array([angle]), rho0)[0])


# ------------------------------------------------------------------------- eq. 1
@settings(max_examples=300, deadline=None)
@given(position=point, points=points_strategy(), eta=st.floats(0.01, 100.0),
       rho0=st.floats(0.5, 10.0))
def test_repulsive_force_kernel_is_the_reference(position, points, eta, rho0):
    assert same(_f_rep(position, points, eta, rho0), repulsive_force(position, points, eta, rho0))


def _f_rep(position, points, eta, rho0):
    """F_rep through the kernel (total_force's second result)."""
    return total_force(position, [0.0, 0.0], points, 1.0, eta, rho0)[1]


@settings(max_examples=200, deadline=None)
@given(position=point, goal=point, points=points_strategy(), xi=st.floats(0.01, 10.0),
       eta=st.floats(0.01, 100.0), rho0=st.floats(0.5, 10.0))
def test_simulator_forces_are_total_force(position, goal, points, xi, eta, rho0):
    # the simulator's floats are total_force's arrays
    f_att, f_rep, f_tot = total_force(position, goal, points, xi, eta, rho0)
    att_x, att_y, rep_x, rep_y = _forces(float(position[0]), float(position[1]),
                                         float(goal[0]), float(goal[1]), points, xi, eta, rho0)
    assert same(f_att, [att_x, att_y]) and same(f_rep, [rep_x, rep_y])
    assert same(f_tot, [att_x + rep_x, att_y + rep_y])


def test_repulsive_force_kernel_edge_cases():
    # a point on the robot (d = 0) and one at exactly rho0 contribute nothing, as in the
    # reference; lists and an empty set work too
    x = np.array([1.0, 2.0])
    pts = np.array([[1.0, 2.0], [4.0, 2.0], [1.5, 2.0]])
    assert same(_f_rep(x, pts, 2.0, 3.0), repulsive_force(x, pts, 2.0, 3.0))
    assert same(_f_rep([0, 0], [[1, 0]], 1.0, 2.0), [-0.5, 0.0])
    assert same(_f_rep(x, np.zeros((0, 2)), 1.0, 2.0), [0.0, 0.0])


@settings(max_examples=200, deadline=None)
@given(position=point, goal=point, points=points_strategy(), xi=st.floats(0.01, 10.0),
       eta=st.floats(0.01, 100.0), rho0=st.floats(0.5, 10.0))
def test_total_force_is_the_readable_sum(position, goal, points, xi, eta, rho0):
    f_att, f_rep, f_tot = total_force(position, goal, points, xi, eta, rho0)
    ref_att = attractive_force(position, goal, xi)
    ref_rep = repulsive_force(position, points, eta, rho0)
    assert same(f_att, ref_att) and same(f_rep, ref_rep) and same(f_tot, ref_att + ref_rep)


# ------------------------------------------------------------------------- X_lm
def _ray_case(angle, spread, n, rng_seed):
    """A wall-like cloud of points ahead of the robot along ``u``."""
    rng = np.random.default_rng(rng_seed)
    u = np.array([math.cos(angle), math.sin(angle)])
    normal = np.array([-u[1], u[0]])
    ahead = rng.uniform(2.0, 6.0)
    offsets = rng.uniform(-spread, spread, n)
    points = ahead * u + offsets[:, None] * normal + rng.normal(0, 0.05, (n, 2))
    goal = 15.0 * u + rng.normal(0, 1.0, 2)
    return u, points, goal


@settings(max_examples=150, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), spread=st.floats(0.1, 6.0),
       n=st.integers(0, 120), seed=st.integers(0, 10_000), eta=st.floats(0.1, 100.0),
       s_max=st.floats(0.05, 8.0), step=st.sampled_from([0.05, 0.1, 0.2]))
def test_project_local_minimum_kernel_is_the_reference(angle, spread, n, seed, eta, s_max,
                                                       step):
    u, points, goal = _ray_case(angle, spread, n, seed)
    x_t0 = np.array([0.3, -0.2])
    args = (x_t0, u, goal, points, 1.0, eta, 8.0, step, s_max)
    expected = project_local_minimum(*args)
    got = _project_local_minimum_fast(*args)
    assert (got is None) == (expected is None)
    if expected is not None:
        assert got == expected  # to the bit


@settings(max_examples=150, deadline=None)
@given(s=st.floats(0.0, 8.0), angle=st.floats(-math.pi, math.pi), seed=st.integers(0, 1000))
def test_force_along_kernel_is_the_reference(s, angle, seed):
    u, points, goal = _ray_case(angle, 3.0, 50, seed)
    x_t0 = np.array([1.0, 2.0])
    expected = force_along(s, x_t0, u, goal, points, 1.0, 20.0, 5.0)
    got = _force_along_kernel(s, 1.0, 2.0, u[0], u[1], goal[0], goal[1], points, 1.0, 20.0,
                              5.0)
    assert got == expected


@settings(max_examples=150, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), spread=st.floats(0.1, 6.0),
       n=st.integers(0, 120), seed=st.integers(0, 10_000), eta=st.floats(0.0, 100.0),
       s_a=st.floats(0.0, 6.0), length=st.floats(0.0, 4.0))
def test_force_lower_bound_is_a_lower_bound(angle, spread, n, seed, eta, s_a, length):
    # Where the bound is positive, every evaluation of the force on [s_a, s_b] is positive
    # (so the search may step over them); and it never exceeds the force.
    u, points, goal = _ray_case(angle, spread, n, seed)
    x_t0 = np.array([0.3, -0.2])
    s_b = s_a + length
    args = (0.3, -0.2, u[0], u[1], goal[0], goal[1], points, 1.0, eta, 8.0)
    bound = _force_along_lower_bound(*args, s_a, s_b)
    samples = np.linspace(s_a, s_b, 97)
    forces_ = np.array([_force_along_kernel(s, *args) for s in samples])
    assert bound <= forces_.min() + 1e-9 * (1.0 + abs(forces_.min()))
    if bound > 0.0:
        assert (forces_ > 0.0).all()
        assert all(force_along(s, x_t0, u, goal, points, 1.0, eta, 8.0) > 0.0
                   for s in samples[::8])


def test_force_lower_bound_is_minus_inf_on_an_obstacle():
    # a point on the segment: no bound (the force is unbounded there)
    points = np.array([[1.0, 0.0]])
    args = (0.0, 0.0, 1.0, 0.0, 10.0, 0.0, points, 1.0, 1.0, 5.0)
    assert _force_along_lower_bound(*args, 0.0, 2.0) == -math.inf
    assert _force_along_lower_bound(*args, 0.0, 0.5) > -math.inf
    assert _force_along_lower_bound(0.0, 0.0, 1.0, 0.0, 10.0, 0.0, points, 1.0, -1.0, 5.0,
                                    0.0, 0.5) == -math.inf  # eta < 0: cannot tell


@settings(max_examples=300, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), spread=st.floats(0.1, 6.0),
       n=st.integers(1, 120), seed=st.integers(0, 10_000), eta=st.floats(0.1, 100.0),
       xtol=st.sampled_from([1e-9, 1e-12, 1e-4]))
def test_brent_root_is_scipy_brentq(angle, spread, n, seed, eta, xtol):
    # the port takes scipy's steps: the same root, to the bit, on the bracketing of X_lm
    brentq = pytest.importorskip("scipy.optimize").brentq
    u, points, goal = _ray_case(angle, spread, n, seed)
    args = (0.3, -0.2, u[0], u[1], goal[0], goal[1], points, 1.0, eta, 8.0)
    s = np.linspace(0.0, 8.0, 161)
    f = np.array([_force_along_kernel(v, *args) for v in s])
    change = np.flatnonzero((f[:-1] > 0) & (f[1:] <= 0))
    if change.size == 0:
        return
    lo, hi = float(s[change[0]]), float(s[change[0] + 1])
    assert same(_brent_root(_force_along_kernel, lo, hi, args, xtol),
                brentq(_force_along_kernel, lo, hi, args=args, xtol=xtol))


@settings(max_examples=300, deadline=None)
@given(a=st.floats(-5.0, 0.0), b=st.floats(0.01, 5.0), roots=st.lists(
    st.floats(-6.0, 6.0), min_size=1, max_size=5), scale=st.floats(1e-30, 1e30))
def test_brent_root_is_scipy_brentq_on_polynomials(a, b, roots, scale):
    brentq = pytest.importorskip("scipy.optimize").brentq

    def f(x, *coeffs):
        return scale * math.prod(x - r for r in coeffs)

    try:
        expected = brentq(f, a, b, args=tuple(roots), xtol=1e-9)
    except (ValueError, RuntimeError) as error:  # no sign change, or no convergence
        with pytest.raises(type(error)):
            _brent_root(f, a, b, tuple(roots), 1e-9)
        return
    assert same(_brent_root(f, a, b, tuple(roots), 1e-9), expected)


def test_project_local_minimum_kernel_on_a_symmetric_wall():
    # the wall case's geometry: a row of points 4 m ahead, the goal behind it
    xs = np.linspace(-5.0, 5.0, 101)
    points = np.column_stack((xs, np.full_like(xs, 4.0)))
    args = (np.zeros(2), np.array([0.0, 1.0]), np.array([0.0, 10.0]), points, 1.0, 5.0, 8.0,
            0.1, 4.0)
    s_lm = _project_local_minimum_fast(*args)
    assert s_lm is not None and s_lm == project_local_minimum(*args)


# ------------------------------------------------------------------------- areas
fov_strategy = st.sampled_from([math.pi, 2.0 * math.pi, math.radians(270.0),
                                math.radians(60.0)])


def assert_aoi_fast_is(raster, centres, heading, rho0, fov, expected):
    """_aoi_fast gives the mask ``expected`` and its cells, to the bit."""
    aoi, idx, xs, ys = _aoi_fast(raster, centres, heading, rho0, fov)
    np.testing.assert_array_equal(aoi, expected)
    for got, want in zip((idx, xs, ys), _aoi_cells(raster, expected)):
        assert got.dtype == want.dtype and got.tobytes() == want.tobytes()


@settings(max_examples=60, deadline=None)
@given(x0=finite, y0=finite, angle=st.floats(-math.pi, math.pi), s_lm=st.floats(0.0, 6.0),
       rho0=st.floats(0.5, 5.0), fov=fov_strategy, step=st.sampled_from([0.1, 0.25, 0.5]))
def test_aoi_kernel_is_the_union_of_sector_masks(x0, y0, angle, s_lm, rho0, fov, step):
    x_t0 = np.array([x0, y0])
    u = np.array([math.cos(angle), math.sin(angle)])
    group_a = group_a_points(x_t0, u, s_lm, step)
    x_lm = x_t0 + s_lm * u
    lo, hi = np.minimum(x_t0, x_lm) - rho0, np.maximum(x_t0, x_lm) + rho0
    raster = AreaRaster.covering(lo[0], lo[1], hi[0], hi[1], 0.1)
    xs, ys = raster.centers()
    heading = math.atan2(u[1], u[0])
    expected = aoi_mask(xs, ys, group_a, heading, rho0, fov)
    assert_aoi_fast_is(raster, group_a, heading, rho0, fov, expected)
    assert expected.any()


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40), heading=st.floats(-math.pi, math.pi),
       rho0=st.floats(0.3, 4.0), fov=fov_strategy, order=st.sampled_from(["as drawn", "sorted"]))
def test_aoi_kernel_on_scattered_centres(seed, n, heading, rho0, fov, order):
    # centres anywhere (not on a line), as drawn or sorted by their projection on the
    # heading: the kernel's candidate cuts must still keep every centre that can hold a cell
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-3.0, 3.0, (n, 2))
    if order == "sorted":
        centres = centres[np.argsort(centres @ [math.cos(heading), math.sin(heading)])]
    raster = AreaRaster.covering(-3.0 - rho0, -3.0 - rho0, 3.0 + rho0, 3.0 + rho0, 0.1)
    assert_aoi_fast_is(raster, centres, heading, rho0, fov,
                       aoi_mask(*raster.centers(), centres, heading, rho0, fov))


def test_aoi_mask_is_the_loop_of_algorithm_1():
    # two sensing positions 1 m apart along +x, 180 deg, rho0 = 1: the union of two half discs
    xs, ys = AreaRaster.covering(-1.5, -1.5, 2.5, 1.5, 0.05).centers()
    group_a = np.array([[0.0, 0.0], [1.0, 0.0]])
    expected = (sector_mask(xs, ys, group_a[0], 0.0, 1.0, math.pi)
                | sector_mask(xs, ys, group_a[1], 0.0, 1.0, math.pi))
    np.testing.assert_array_equal(aoi_mask(xs, ys, group_a, 0.0, 1.0, math.pi), expected)


def _hypothesis_over(xs, ys, aoi):
    idx = np.flatnonzero(aoi)
    return dbf.Hypothesis(
        t0=0, x_t0=np.zeros(2), u=np.array([1.0, 0.0]), s_lm=1.0, x_lm=np.array([1.0, 0.0]),
        group_a=np.zeros((1, 2)), bel_t0=1.0, raster=None, aoi=aoi,
        ra=np.zeros(aoi.shape, dtype=bool), points_t0=np.zeros((0, 2)),
        _aoi_x=xs.ravel()[idx], _aoi_y=ys.ravel()[idx], _aoi_idx=idx,
        _ra_flat=np.zeros(idx.size, dtype=bool), _unseen=np.arange(idx.size),
        _n_unseen=idx.size)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(1, 12), fov=fov_strategy,
       occlusion=st.booleans())
def test_incremental_recognized_area_is_the_union_of_sector_masks(seed, steps, fov, occlusion):
    # RA after each step = the union of sector_mask over the AOI cells of every pose so far
    rng = np.random.default_rng(seed)
    xs, ys = AreaRaster.covering(-4.0, -4.0, 4.0, 4.0, 0.1).centers()
    aoi = (xs**2 + ys**2 <= 9.0) & (ys > -1.0)
    hyp = _hypothesis_over(xs, ys, aoi)
    rho0 = 2.5
    ray_angles = np.linspace(-fov / 2, fov / 2, 37) if fov < 2 * math.pi else np.linspace(
        -math.pi, math.pi, 37, endpoint=False)
    ra_ref = np.zeros(hyp._aoi_idx.size, dtype=bool)
    for _ in range(steps):
        position = rng.uniform(-3.0, 3.0, 2)
        heading = float(rng.uniform(-math.pi, math.pi))
        clip = ((rng.uniform(0.3, 4.0, 37), heading + ray_angles) if occlusion
                else (None, None))
        ra_ref |= sector_mask(hyp._aoi_x, hyp._aoi_y, position, heading, rho0, fov, *clip)
        _recognize_fast(hyp, position, heading, rho0, fov, *clip)
        np.testing.assert_array_equal(hyp._ra_flat, ra_ref)
        assert hyp._n_unseen == np.count_nonzero(~ra_ref)
        full = np.zeros(aoi.shape, dtype=bool)
        full.ravel()[hyp._aoi_idx] = ra_ref
        np.testing.assert_array_equal(hyp.ra, full)
        assert set(hyp._unseen[:hyp._n_unseen]) == set(np.flatnonzero(~ra_ref))


# ------------------------------------------------------------------------- Method I
@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(1, 400),
       heading=st.floats(-10.0, 10.0), fov_deg=st.floats(1.0, 360.0),
       beta_deg=st.floats(0.5, 180.0), w_pass=st.floats(0.05, 3.0),
       hit_fraction=st.floats(0.0, 1.0))
def test_method1_kernel_is_the_reference(seed, n, heading, fov_deg, beta_deg, w_pass,
                                         hit_fraction):
    rng = np.random.default_rng(seed)
    fov = math.radians(fov_deg)
    # rays as a LiDAR casts them (Lidar.relative_angles): a full circle does not cast its
    # first direction twice (the kernel's stated precondition: less than a full turn)
    full = fov >= 2 * math.pi
    angles = heading + (np.linspace(-fov / 2, fov / 2, n, endpoint=not full) if n > 1
                        else np.zeros(1))
    ranges = rng.uniform(0.05, 6.0, n)
    ranges[rng.random(n) >= hit_fraction] = np.inf
    position, goal = rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2)
    params = Method1Params(beta_deg=beta_deg, w_pass=w_pass)
    expected = method1_predicts(position, angles, ranges, goal, params)
    got = _method1_predicts_fast(position, angles, ranges, goal, params)
    assert got[0] == expected[0] and same(got[1], expected[1])


# ------------------------------------------------------------------------- the simulator
@settings(max_examples=300, deadline=None)
@given(x=st.floats(-0.2, 2.2), y=st.floats(-0.2, 1.2))
def test_blocked_is_contains_and_is_occupied(x, y):
    grid = rasterize(empty_grid(2.0, 1.0, 0.05), [Rectangle((0.5, 0.25), (1.0, 0.5))])
    p = np.array([x, y])
    expected = ("out_of_bounds" if not grid.contains(p)
                else "collision" if grid.is_occupied(p) else None)
    assert _blocked(grid, p) == expected
    assert _blocked_checker(grid)(x, y) == expected


def test_blocked_checker_on_cell_edges_and_odd_points():
    # cell boundaries (decimal multiples of 0.05: cell_of's EDGE_TOL), an offset origin, and
    # non-finite points (out of bounds, as NumPy's cast of nan / inf to an index makes them)
    grid = rasterize(empty_grid(2.0, 1.0, 0.05, origin=(-0.35, 0.15)),
                     [Rectangle((0.5, 0.25), (1.0, 0.5))])
    blocked = _blocked_checker(grid)
    for x in np.arange(-0.45, 1.8, 0.05):
        for y in np.arange(0.05, 1.3, 0.05):
            assert blocked(float(x), float(y)) == _blocked(grid, np.array([x, y]))
    for p in [(math.nan, 0.5), (0.5, math.inf), (-math.inf, 0.5)]:
        assert blocked(*p) == "out_of_bounds"


@settings(max_examples=300, deadline=None)
@given(att=st.tuples(finite, finite), rep=st.tuples(finite, finite))
def test_parallel_angle_is_angle_between(att, rep):
    f_att, f_rep = np.array(att), np.array(rep)
    assert same(_parallel_angle(f_att, f_rep), angle_between(f_att, -f_rep))


def test_blocked_on_cell_edges():
    # cell boundaries are multiples of 0.05: the edges of the map and of the block
    grid = rasterize(empty_grid(2.0, 1.0, 0.05), [Rectangle((0.5, 0.25), (1.0, 0.5))])
    for x in np.arange(-0.05, 2.1, 0.05):
        for y in np.arange(-0.05, 1.1, 0.05):
            p = np.array([x, y])
            expected = ("out_of_bounds" if not grid.contains(p)
                        else "collision" if grid.is_occupied(p) else None)
            assert _blocked(grid, p) == expected


# ------------------------------------------------------------------------- whole episodes
def _reference_total_force(position, goal, points, xi, eta, rho0):
    f_att = attractive_force(position, goal, xi)
    f_rep = repulsive_force(position, points, eta, rho0)
    return f_att, f_rep, f_att + f_rep


def _reference_recognize(hyp, position, heading, rho0, fov, ranges=None, ray_angles=None):
    hyp._ra_flat |= sector_mask(hyp._aoi_x, hyp._aoi_y, position, heading, rho0, fov, ranges,
                                ray_angles)
    hyp.ra.ravel()[hyp._aoi_idx] = hyp._ra_flat
    hyp._n_unseen = int(np.count_nonzero(~hyp._ra_flat))


def _reference_forces(x, y, goal_x, goal_y, points, xi, eta, rho0):
    f_att, f_rep, _ = _reference_total_force(np.array([x, y]), np.array([goal_x, goal_y]),
                                             points, xi, eta, rho0)
    return float(f_att[0]), float(f_att[1]), float(f_rep[0]), float(f_rep[1])


def _reference_sense(scanner, x, y, heading):
    # one scan and its hit points, the readable way: (angles, ranges, points)
    position = np.array((x, y))
    angles = scanner.lidar.angles(heading)
    ranges = scan(scanner.grid.grid, position, heading, scanner.lidar)
    return angles, ranges, hit_points(position, angles, ranges)


def _with_readable_references(monkeypatch):
    # the simulator: scan + hit_points, eq. 1 in NumPy, grid.cell_of for the move
    monkeypatch.setattr(Scanner, "sense", _reference_sense)
    monkeypatch.setattr(simulator, "_forces", _reference_forces)
    monkeypatch.setattr(simulator, "_blocked_checker",
                        lambda grid: lambda x, y: _blocked(grid, np.array([x, y])))
    # Algorithm 1
    monkeypatch.setattr(dbf, "_project_local_minimum_fast", project_local_minimum)
    monkeypatch.setattr(dbf, "_aoi_fast", lambda raster, *args: (
        lambda aoi: (aoi, *_aoi_cells(raster, aoi)))(aoi_mask(*raster.centers(), *args)))
    monkeypatch.setattr(dbf, "_recognize_fast", _reference_recognize)
    monkeypatch.setattr(dbf, "scan_range_along_fast", scan_range_along)
    monkeypatch.setattr(dbf, "_parallel_angle", lambda f_att, f_rep: angle_between(f_att, -f_rep))
    # Methods I and II
    monkeypatch.setattr(method1, "_method1_predicts_fast", method1_predicts)
    monkeypatch.setattr(method2, "scan_range_along_fast", scan_range_along)


def _run(scenario, occlusion=False):
    preds = default_predictors(scenario)
    if occlusion:
        preds["dbf"] = dbf.DbfPredictor(replace(scenario.dbf, occlusion=True))
        # the hazard read the DBF it was made with: a fresh one, adopting what is there now
        preds["hazard"] = spec("hazard").make(keep_areas=True)
        preds["hazard"].adopt({k: v for k, v in preds.items() if k != "hazard"})
    return simulate(scenario.grid, scenario.start, scenario.goal, apf=scenario.apf,
                    lidar=scenario.lidar, predictors=preds, max_steps=scenario.max_steps,
                    stuck=scenario.stuck)


def _assert_same_episode(a, b):
    assert (a.outcome, a.steps, a.stuck_step, a.stuck_reason) == (
        b.outcome, b.steps, b.stuck_step, b.stuck_reason)
    assert same(a.positions(), b.positions())
    for ra, rb in zip(a.records, b.records, strict=True):
        assert ra.t == rb.t and same(ra.position, rb.position) and same(ra.heading, rb.heading)
        assert same(ra.angles, rb.angles) and same(ra.points, rb.points)
        assert same(ra.ranges, rb.ranges) and same(ra.f_tot, rb.f_tot)
        assert same(ra.f_att, rb.f_att) and same(ra.f_rep, rb.f_rep)
    for name in a.predictors:
        pa, pb = a.predictors[name], b.predictors[name]
        assert (pa.alarm is None) == (pb.alarm is None)
        if pa.alarm is not None:
            assert pa.alarm.step == pb.alarm.step and pa.alarm.message == pb.alarm.message
        for x, y in zip(pa.records, pb.records, strict=True):
            for key, value in vars(x).items():
                other = getattr(y, key)
                if isinstance(value, np.ndarray) or isinstance(other, np.ndarray):
                    assert (value is None) == (other is None) and (
                        value is None or np.array_equal(value, other)), (name, key)
                elif isinstance(value, float):
                    assert same(value, other), (name, key, x.t)
                else:
                    assert value == other, (name, key, x.t)
    for ha, hb in zip(a.predictors["dbf"].hypotheses, b.predictors["dbf"].hypotheses,
                      strict=True):
        assert ha.t0 == hb.t0 and ha.s_lm == hb.s_lm
        np.testing.assert_array_equal(ha.aoi, hb.aoi)
        np.testing.assert_array_equal(ha.ra, hb.ra)


def test_warm_up_calls_are_the_numpy_versions(monkeypatch):
    # a fresh process: the first calls of each fast path go to its NumPy version
    monkeypatch.setattr(Warmup, "enabled", True)
    Warmup.restart()
    rng = np.random.default_rng(5)
    angles = np.linspace(-1.5, 1.5, 181)
    ranges = np.where(rng.random(181) < 0.5, rng.uniform(0.5, 6.0, 181), np.inf)
    position, goal = np.array([1.0, 2.0]), np.array([4.0, 9.0])
    assert _method1_predicts_fast(position, angles, ranges, goal) == method1_predicts(
        position, angles, ranges, goal)
    points = rng.uniform(-3.0, 3.0, (40, 2))
    assert same(_forces(1.0, 2.0, 4.0, 9.0, points, 1.0, 5.0, 4.0)[2:],
                repulsive_force(position, points, 5.0, 4.0))
    u, pts, goal = _ray_case(0.3, 3.0, 60, 1)
    args = (np.array([0.3, -0.2]), u, goal, pts, 1.0, 20.0, 8.0, 0.1, 6.0)
    assert _project_local_minimum_fast(*args) == project_local_minimum(*args)
    for warmup in (method1._METHOD1_WARMUP, simulator._FORCES_WARMUP, dbf._SEARCH_WARMUP):
        assert warmup.left == warmup.calls - 1  # each took the NumPy version once
    Warmup.restart()


@pytest.mark.parametrize("name", ["wall", "u_trap", "office"])
def test_bundled_episode_is_the_same_while_warming_up(name, bundled, monkeypatch):
    # the same episode, every fast path first in NumPy (a fresh process) or compiled at once
    scenario, _ = bundled(name)
    compiled = _run(scenario)
    monkeypatch.setattr(Warmup, "enabled", True)
    Warmup.restart()
    _assert_same_episode(compiled, _run(scenario))
    Warmup.restart()


@pytest.mark.parametrize("name", ["wall", "hallway", "u_trap", "office", "side_opening",
                                  "open_field"])
def test_bundled_episode_is_the_same_with_the_readable_references(name, bundled, monkeypatch):
    scenario, _ = bundled(name)
    fast = _run(scenario)
    _with_readable_references(monkeypatch)
    _assert_same_episode(fast, _run(scenario))


def test_occlusion_episode_is_the_same_with_the_readable_references(bundled, monkeypatch):
    scenario, _ = bundled("u_trap")
    fast = _run(scenario, occlusion=True)
    _with_readable_references(monkeypatch)
    _assert_same_episode(fast, _run(scenario, occlusion=True))
