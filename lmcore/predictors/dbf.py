"""Local-minimum prediction by Dynamic Bayesian filtering: Algorithm 1 of Lee et al. (2025).

The reading of every step is fixed in ``method.md`` section 5; the names below are the
paper's. In short:

* **Trigger** (the parallel condition): ``|F_rep| > 0`` and the angle between ``F_att`` and
  ``-F_rep`` is at most ``parallel_tol``.
* **Initialisation** at ``t0``: ``u = F_tot/|F_tot|``; ``X_lm`` is the first root of the force
  component along ``u`` on the ray ``X_t0 + s u`` with the obstacles seen at ``t0`` held fixed
  (:func:`project_local_minimum`); ``AOI`` is the union of the sensing areas ``SA(X)`` along
  ``X_t0 -> X_lm``; Group A are the points ``X_t0 + k Delta u``; ``bel_t0 = 1/|Group A|``.
* **Recursion** over the two states {LocalMin, NotLocalMin} (:func:`bayes_update`)::

      prediction     bbar_LM = a_t bel_LM(t-1)          bbar_N = (1 - a_t) bel_N(t-1)
      correction     b_LM = L_t bbar_LM                 b_N = (1 - L_t) bbar_N
      normalisation  bel_LM = b_LM/(b_LM + b_N)         bel_N = b_N/(b_LM + b_N)

  with ``a_t = alpha/pi`` (Definition 4: the fraction of rays with a return) and
  ``L_t = |RA(X_t) ∩ AOI| / |AOI|`` (Definition 5).
* **Alarm** at the first step with ``bel_LM >= gamma``.

Areas are measured on a raster of ``area_resolution`` metres laid over the AOI's bounding
box. By default its cell is the coarsest (at most 0.1 m) that measures one sensing sector's
area within 1 % of ``rho0^2 fov / 2`` (:func:`lmcore.predictors.dbf.sector_resolution`): 0.1 m for
the bundled 8 m, 180-degree sensor, finer for short ranges and narrow sectors. A sensor whose
sector that raster cannot resolve is rejected (:meth:`lmcore.predictors.dbf.DbfParams.area_problem`),
so the AOI always holds cells and ``L_t`` is always defined.

**Hypothesis life.** Algorithm 1 never drops a hypothesis. Two drop rules of ours can be
switched on and off apart: ``recheck_parallel`` (drop when the angle between ``F_att`` and
``-F_rep`` exceeds ``2 parallel_tol``) and ``drop_when_passed`` (drop once the robot is more
than ``Delta`` past ``X_lm``). Both are on by default (Table 1 uses them); both off is the
paper's literal algorithm.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from lmcore.fastpath import Warmup, hypot, njit
from lmcore.method.forces import as_points, repulsive_force
from lmcore.method.simulator import Alarm, StepRecord, WorldContext
from lmcore.predictors.method2 import scan_range_along_fast

__all__ = [
    "SCHEMA",
    "DbfParams",
    "MAX_AREA_CELLS",
    "sector_resolution",
    "occupied_ratio",
    "project_local_minimum",
    "group_a_points",
    "AreaRaster",
    "sector_mask",
    "aoi_mask",
    "bayes_update",
    "Hypothesis",
    "DbfRecord",
    "DbfPredictor",
]


#: The JSON Schema of this predictor's section of a scenario file (``predictor``); bounds that
#: are stated limits name them (``x-limit``, :mod:`lmcore.scenarios.limits`).
SCHEMA = {
    "description": "Dynamic Bayesian filtering predictor (Algorithm 1).",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "gamma": {"description": "Alarm threshold on bel_LM.", "type": "number",
                  "exclusiveMinimum": 0, "maximum": 1},
        "parallel_tol_deg": {"description": "Trigger tolerance in degrees.", "type": "number",
                             "minimum": 0, "maximum": 180},
        "recheck_parallel": {"type": "boolean"},
        "area_resolution": {
            "description": "Raster cell size in metres for SA, AOI and RA (extension); null "
                           "means the coarsest cell, at most 0.1 m, that measures one sensing "
                           "sector within 1 %; the raster of one hypothesis has at most 1e6 "
                           "cells.",
            "type": ["number", "null"], "exclusiveMinimum": 0, "maximum": 1e6,
            "x-limit": {"maximum": "MAX_COORDINATE"}},
        "occlusion": {"description": "Clip sensing sectors by the ray ranges (extension).",
                      "type": "boolean"},
        "drop_when_passed": {
            "description": "Drop the hypothesis once the robot is more than one step past X_lm "
                           "(extension; Algorithm 1 never drops one).",
            "type": "boolean"},
    },
}


#: The largest area raster over one sensing sector's bounding square (2 rho0 x 2 rho0),
#: in cells: ~26 bytes a cell for the AOI, RA and their cell lists, ~100 MB at the limit.
MAX_AREA_CELLS = 4_000_000

#: The coarsest area raster cell, metres (the raster the project has always used).
MAX_AREA_RESOLUTION = 0.1

#: The finest area raster cell, metres: a sensor whose sector needs finer cells (a range
#: under ~0.05 mm) is rejected, as its raster would be one of cells of no size.
MIN_AREA_RESOLUTION = 1e-6


def sector_resolution(rho0: float, fov: float) -> float:
    """The default area raster cell: the coarsest, at most 0.1 m, that measures one sensing
    sector's area ``rho0^2 fov / 2`` within 1 %.

    A raster count errs by the cells cut by the sector's boundary, so its relative error
    grows with the cell size times perimeter / area. Measured over random placements and
    headings (tests/test_dbf.py), ``res = area / (16 perimeter)`` keeps it under 1 % over the
    whole range the scenario schema allows (the worst seen is about 0.15 res perimeter /
    area); the perimeter is ``rho0 fov + 2 rho0`` (the arc and both radii; the arc alone for a
    full circle).

    Parameters
    ----------
    rho0 : float
        Sensor range in metres.
    fov : float
        Field of view in radians, in (0, 2 pi].

    Returns
    -------
    float
        Cell size in metres.
    """
    # area / (16 perimeter) with rho0 taken out of both (no underflow of rho0^2):
    # (rho0^2 fov / 2) / (16 rho0 (fov + 2)) = rho0 fov / (32 (fov + 2)), rho0 / 32 for a circle
    full = fov >= 2.0 * math.pi
    return min(MAX_AREA_RESOLUTION, rho0 * (1.0 / 32.0 if full else fov / (32.0 * (fov + 2.0))))


@dataclass(frozen=True)
class DbfParams:
    """Dynamic Bayesian filtering predictor (Algorithm 1, method.md section 5).

    Parameters
    ----------
    gamma : float
        Alarm threshold on ``bel_LM``, in (0, 1].
    parallel_tol_deg : float
        Trigger when the angle between ``F_att`` and ``-F_rep`` is at most this (degrees).
    recheck_parallel : bool
        Drop the hypothesis when that angle exceeds ``2 * parallel_tol_deg`` (our
        extension; Algorithm 1 never re-checks).
    drop_when_passed : bool
        Drop the hypothesis once the robot has moved more than ``Delta`` past ``X_lm``
        along ``u`` (our extension). With both drop rules ``False`` a hypothesis lives to
        the end of the episode: the paper's literal Algorithm 1.
    area_resolution : float or None
        Cell size in metres of the raster on which SA, AOI and RA are measured; ``None``
        (the default) picks the coarsest cell, at most 0.1 m, that measures one sensing
        sector within 1 % (:func:`lmcore.predictors.dbf.default_area_resolution`).
    occlusion : bool
        Clip sensing sectors by the rays' ranges (option; the default is the geometric
        footprint).
    """

    gamma: float = 0.85
    parallel_tol_deg: float = 2.0
    recheck_parallel: bool = True
    area_resolution: float | None = None
    occlusion: bool = False
    drop_when_passed: bool = True

    def resolution_for(self, lidar: "Lidar") -> float:
        """The area raster's cell size in metres for this sensor: ``area_resolution``, or
        when that is ``None`` the default :func:`sector_resolution` of the sensor."""
        if self.area_resolution is not None:
            return float(self.area_resolution)
        return sector_resolution(lidar.range, lidar.fov)

    def area_problem(self, lidar: "Lidar") -> str | None:
        """Why the area raster cannot measure this sensor's sector within 1 %, or None.

        Two reasons: an ``area_resolution`` coarser than :func:`sector_resolution`, or a
        raster of more than :data:`MAX_AREA_CELLS` cells over one sector's bounding square
        (a very narrow or very long sector). Without this check a narrow sector could hold
        no raster cell at all, and ``L_t = |RA ∩ AOI| / |AOI|`` would divide by zero.
        """
        needed = sector_resolution(lidar.range, lidar.fov)
        res = self.resolution_for(lidar)
        sensor = f"a sensor of range {lidar.range:g} m and field of view {lidar.fov_deg:g} deg"
        if self.area_resolution is not None and res > needed * (1.0 + 1e-9):
            return (f"{res:g} m cells cannot measure the sensing sector of {sensor} within "
                    f"1 % (at most {needed:.3g} m; leave area_resolution out for that value)")
        if res < MIN_AREA_RESOLUTION:
            return (f"{sensor} needs area cells of {res:.3g} m, finer than the "
                    f"{MIN_AREA_RESOLUTION:g} m the area raster allows")
        cells = (2.0 * lidar.range / res) ** 2
        if cells > MAX_AREA_CELLS:
            return (f"{sensor} needs area cells of {res:.3g} m, {cells:,.0f} over one sector's "
                    f"bounding square, more than the {MAX_AREA_CELLS:,} the area raster allows")
        return None


_NEG_INF = float("-inf")


# --------------------------------------------------------------------------- Definition 4
def occupied_ratio(ranges: np.ndarray) -> float:
    """State transition probability ``a_t = alpha / pi`` (Definition 4).

    The fraction of the LiDAR's rays that return a hit (the paper's "angle of occupied
    points" over the sensor's angle).

    Parameters
    ----------
    ranges : numpy.ndarray, shape (n_rays,)
        Ray ranges in metres, ``inf`` for no return.

    Returns
    -------
    float
        ``(# finite ranges) / n_rays`` in [0, 1].
    """
    ranges = np.asarray(ranges)
    return float(np.count_nonzero(np.isfinite(ranges))) / ranges.size


# --------------------------------------------------------------------------- X_lm
def force_along(
    s: float,
    x_t0: np.ndarray,
    u: np.ndarray,
    goal: np.ndarray,
    points: np.ndarray,
    xi: float,
    eta: float,
    rho0: float,
) -> float:
    """Component along ``u`` of ``F_tot(X_t0 + s u)`` with the obstacle points held fixed.

    Parameters
    ----------
    s : float
        Distance along ``u`` in metres.
    x_t0 : numpy.ndarray, shape (2,)
        Where the hypothesis starts, metres.
    u : numpy.ndarray, shape (2,)
        Unit direction of ``F_tot(t0)``.
    goal : numpy.ndarray, shape (2,)
        Goal in metres.
    points : numpy.ndarray, shape (k, 2)
        Obstacle points seen at ``t0``, metres.
    xi, eta, rho0 : float
        Gains and cut-off distance (metres), as in eq. 1.

    Returns
    -------
    float
        ``F_tot(X_t0 + s u) . u``.
    """
    x = x_t0 + s * u
    f = xi * (goal - x) + repulsive_force(x, points, eta, rho0)
    return float(f[0] * u[0] + f[1] * u[1])


def project_local_minimum(
    x_t0: np.ndarray,
    u: np.ndarray,
    goal: np.ndarray,
    points: np.ndarray,
    xi: float,
    eta: float,
    rho0: float,
    step: float,
    s_max: float,
) -> float | None:
    """Distance ``s_lm`` from ``X_t0`` along ``u`` to the projected local minimum ``X_lm``.

    ``X_lm`` is "the projected point where ``F_tot = 0``" of Algorithm 1, read as the first
    ``s > 0`` where the force component along ``u`` changes sign (method.md section 5,
    step 2). The sign change is bracketed by stepping ``s`` by ``Delta / 2`` up to
    ``s_max`` (the nearest obstacle along ``u`` as the scan at ``t0`` returned it) and solved
    with :func:`scipy.optimize.brentq`.

    Parameters
    ----------
    x_t0, u, goal : numpy.ndarray, shape (2,)
        Start of the hypothesis, unit direction of ``F_tot(t0)``, goal (metres).
    points : numpy.ndarray, shape (k, 2)
        Obstacle points seen at ``t0`` (metres), held fixed in the world.
    xi, eta, rho0 : float
        Gains and cut-off (metres).
    step : float
        The robot's step ``Delta`` in metres.
    s_max : float
        Search limit in metres: the predictor passes the range the scan at ``t0`` returned
        along ``u`` (:func:`lmcore.predictors.method2.scan_range_along`), ``rho0`` when it
        has none.

    Returns
    -------
    float or None
        ``s_lm`` in metres, or ``None`` when the component does not change sign before
        ``s_max`` (no hypothesis).
    """
    args = (x_t0, u, goal, points, xi, eta, rho0)
    found, s_lo, s_hi = _first_sign_change(force_along, args, step / 2.0, s_max)
    if found == 0:
        return None  # the component does not change sign before s_max
    if found == 1:
        return s_hi  # an exact zero on the way
    from scipy.optimize import brentq  # here: its import costs ~0.2 s

    return float(brentq(force_along, s_lo, s_hi, args=args, xtol=1e-9))


def _first_sign_change(f, args: tuple, h: float, s_max: float) -> tuple[int, float, float]:
    """Bracket the first sign change of ``f(s, *args)`` for ``s`` from 0 in steps of ``h``
    up to ``s_max`` (the search of :func:`project_local_minimum`).

    Returns ``(found, s_lo, s_hi)``: ``found`` 0 for no sign change before ``s_max`` (or a
    non-positive ``f(0)``), 1 for an exact zero at ``s_hi``, 2 for a sign change inside
    ``[s_lo, s_hi]``.
    """
    s_lo, f_lo = 0.0, f(0.0, *args)
    if f_lo <= 0.0:
        return (1, 0.0, 0.0) if f_lo == 0.0 else (0, 0.0, 0.0)
    while s_lo < s_max:
        s_hi = min(s_lo + h, s_max)
        f_hi = f(s_hi, *args)
        if f_hi <= 0.0:
            return (1, s_hi, s_hi) if f_hi == 0.0 else (2, s_lo, s_hi)
        s_lo, f_lo = s_hi, f_hi
    return 0, 0.0, 0.0


# Fast path of force_along / project_local_minimum (numba). The search above evaluates the
# force ~2 s_max/Delta times with NumPy (~30 us each, ~5 ms a trigger); the kernels do the
# same arithmetic in the same order, so the root is bit for bit the same
# (tests/test_fast_paths.py). The root is then refined by _brent_root, SciPy's brentq
# operation for operation (so no scipy.optimize import on the way).


@njit(cache=True, nogil=True, error_model="numpy")
def _force_along_kernel(s, x0, y0, ux, uy, gx, gy, points, xi, eta, rho0):
    """``F_tot(X_t0 + s u) . u`` with scalar arguments; accelerates :func:`force_along`.

    Eq. 1 is written out here rather than calling ``forces.repulsive_force_xy``: numba's
    on-disk cache would not notice a change to a kernel of another module.
    """
    x = x0 + s * ux
    y = y0 + s * uy
    rep_x = rep_y = 0.0
    for i in range(points.shape[0]):  # repulsive_force(x, points, eta, rho0)
        dx = x - points[i, 0]
        dy = y - points[i, 1]
        d = hypot(dx, dy)
        if d > 0.0 and d < rho0:
            magnitude = eta * (1.0 / d - 1.0 / rho0) / d**2
            rep_x += magnitude * dx / d
            rep_y += magnitude * dy / d
    fx = xi * (gx - x) + rep_x
    fy = xi * (gy - y) + rep_y
    return fx * ux + fy * uy


# The bracketing steps s = Delta/2, Delta, ... up to s_max evaluate the force at every one
# (~2 s_max/Delta evaluations of ~k hit points each); where the force is far from zero that
# is wasted. So the kernel first tries a cheap lower bound of the force over a run of steps
# (_force_along_lower_bound): when it is positive, with a margin far above rounding, every
# evaluation in the run would be positive too and the loop would step over them, so the run
# is stepped over unevaluated (its s values accumulated as the loop does). Near a root the
# bound fails and the steps are evaluated one by one. Same bracket, so the same root.

#: Relative and absolute (metres) safety margin of the lower bound: far above the rounding
#: of the force (~1e-14 relative) and of the positions (~1e-14 m).
_BOUND_MARGIN = 1e-9


@njit(cache=True, nogil=True, error_model="numpy")
def _force_along_lower_bound(x0, y0, ux, uy, gx, gy, points, xi, eta, rho0, s_a, s_b):
    """A lower bound of ``F_tot(X_t0 + s u) . u`` over ``s`` in ``[s_a, s_b]``, less a margin
    for the rounding of its evaluation: positive only when every evaluation there is.

    Attraction: linear in ``s``, its smaller end. Repulsion (eta >= 0): a point contributes
    ``m(d) (X - p).u / d`` with ``m(d) = eta (1/d - 1/rho0) / d^2`` decreasing in ``d``, so
    nothing negative while ``(X - p).u >= 0`` (behind the robot), and at least
    ``-m(d_min) min(1, w_max / d_min)`` otherwise, ``d_min`` the distance from ``p`` to the
    segment and ``w_max`` the largest ``|(X - p).u|`` on it; nothing beyond ``rho0``.
    Returns ``-inf`` when it cannot tell (``eta < 0``, a point on the segment).
    """
    if not (eta >= 0.0 and s_b >= s_a):
        return -np.inf
    m = _BOUND_MARGIN
    xa = x0 + s_a * ux
    ya = y0 + s_a * uy
    xb = x0 + s_b * ux
    yb = y0 + s_b * uy
    att_a = xi * (gx - xa) * ux + xi * (gy - ya) * uy
    att_b = xi * (gx - xb) * ux + xi * (gy - yb) * uy
    bound = att_a if att_a < att_b else att_b
    # magnitudes that bound the rounding of an evaluation (its terms before they cancel)
    scale = abs(xi) * (abs(gx - xa) + abs(gy - ya) + abs(gx - xb) + abs(gy - yb))
    slack = m * (1.0 + abs(x0) + abs(y0) + abs(s_b))  # metres, the positions' rounding
    for i in range(points.shape[0]):
        px = points[i, 0]
        py = points[i, 1]
        w_a = (xa - px) * ux + (ya - py) * uy  # (X - p).u at both ends, linear in s
        w_b = (xb - px) * ux + (yb - py) * uy
        # distance from p to the segment: the closest point's s, clamped to [s_a, s_b]
        s_c = s_a - w_a
        s_c = s_a if s_c < s_a else (s_b if s_c > s_b else s_c)
        cx = x0 + s_c * ux - px
        cy = y0 + s_c * uy - py
        d_min = math.sqrt(cx * cx + cy * cy) * (1.0 - m) - slack
        if d_min > rho0 * (1.0 + m):
            continue  # never within the cut-off: contributes nothing
        if not d_min > 0.0:
            return -np.inf
        strength = eta * (1.0 / d_min - 1.0 / rho0) / (d_min * d_min)
        strength = (strength if strength > 0.0 else 0.0) * (1.0 + m)
        scale += strength
        if w_a >= slack and w_b >= slack:
            continue  # behind the robot all along: pushes it on, never back
        w_max = (abs(w_a) if abs(w_a) > abs(w_b) else abs(w_b)) * (1.0 + m) + slack
        ratio = w_max / d_min
        bound -= strength * (ratio if ratio < 1.0 else 1.0)
    return bound - m * scale


@njit(cache=True, nogil=True, error_model="numpy")
def _bracket_sign_change_kernel(x0, y0, ux, uy, gx, gy, points, xi, eta, rho0, h, s_max):
    """The bracketing loop of :func:`project_local_minimum`.

    Returns ``(found, s_lo, s_hi)``: ``found`` 0 for no sign change before ``s_max``, 1 for
    an exact zero at ``s_hi``, 2 for a sign change inside ``[s_lo, s_hi]``.
    """
    s_lo = 0.0
    f_lo = _force_along_kernel(0.0, x0, y0, ux, uy, gx, gy, points, xi, eta, rho0)
    if f_lo <= 0.0:
        return (1, 0.0, 0.0) if f_lo == 0.0 else (0, 0.0, 0.0)
    run = 32  # steps the next lower bound tries to cover
    while s_lo < s_max:
        if run >= 2:  # step over a run of steps whose forces are certainly positive
            s_end = s_lo
            n = 0
            while n < run and s_end < s_max:
                s_end = min(s_end + h, s_max)  # the loop's own steps
                n += 1
            if n >= 2 and _force_along_lower_bound(x0, y0, ux, uy, gx, gy, points, xi, eta,
                                                   rho0, s_lo, s_end) > 0.0:
                s_lo = s_end
                continue
            run //= 2
        else:
            run += 1  # tried again after a few evaluations one by one
        s_hi = min(s_lo + h, s_max)
        f_hi = _force_along_kernel(s_hi, x0, y0, ux, uy, gx, gy, points, xi, eta, rho0)
        if f_hi <= 0.0:
            return (1, s_hi, s_hi) if f_hi == 0.0 else (2, s_lo, s_hi)
        s_lo = s_hi
    return 0, 0.0, 0.0


#: The search for X_lm at a trigger (or a parallel step without a root): a few ms in NumPy,
#: ~50 us compiled, ~0.6 s to compile.
_SEARCH_WARMUP = Warmup(16)


def _project_local_minimum_fast(x_t0, u, goal, points, xi, eta, rho0, step, s_max):
    """:func:`project_local_minimum` through the kernels above (same arguments, same result);
    while warming up (see :class:`lmcore.fastpath.Warmup`) its own NumPy search, with the
    root refined by :func:`_brent_root` as here (no ``scipy.optimize`` to import)."""
    if _SEARCH_WARMUP():
        f, args = force_along, (x_t0, u, goal, points, xi, eta, rho0)
        found, s_lo, s_hi = _first_sign_change(f, args, step / 2.0, s_max)
    else:
        f = _force_along_kernel
        args = (float(x_t0[0]), float(x_t0[1]), float(u[0]), float(u[1]), float(goal[0]),
                float(goal[1]), as_points(points), float(xi), float(eta), float(rho0))
        found, s_lo, s_hi = _bracket_sign_change_kernel(*args, step / 2.0, float(s_max))
    if found == 0:
        return None
    if found == 1:
        return s_hi
    return _brent_root(f, s_lo, s_hi, args, xtol=1e-9)


def _signbit(v: float) -> bool:
    """C's ``signbit``: whether the sign bit of ``v`` is set (``-0.0`` included)."""
    return math.copysign(1.0, v) < 0.0


#: scipy.optimize.brentq's default relative tolerance and iteration limit.
_BRENT_RTOL = 4.0 * float(np.finfo(float).eps)
_BRENT_MAXITER = 100


def _brent_root(f, a: float, b: float, args: tuple, xtol: float) -> float:
    """``scipy.optimize.brentq(f, a, b, args=args, xtol=xtol)``, in Python.

    Brent's method (R. P. Brent, *Algorithms for Minimization Without Derivatives*, 1973,
    ch. 4): keep a bracket ``[x_cur, x_blk]`` of the root with ``|f(x_cur)| <= |f(x_blk)|``;
    step from ``x_cur`` by inverse quadratic (or secant) interpolation when that step is short
    enough, else bisect. Written to take the same steps with the same float operations as
    SciPy's C implementation, so the same root to the bit (tests/test_fast_paths.py): the
    fast path then needs no ``scipy.optimize``, whose import costs ~0.2 s of the first call.

    Raises ValueError when ``f(a)`` and ``f(b)`` have the same sign or ``f`` is NaN, and
    RuntimeError when 100 iterations do not converge, as ``brentq`` does.
    """
    def value(x):
        fx = float(f(x, *args))
        if math.isnan(fx):
            raise ValueError(f"The function value at x={x} is NaN; solver cannot continue.")
        return fx

    x_pre, x_cur = float(a), float(b)  # the previous and the current estimate
    f_pre, f_cur = value(x_pre), value(x_cur)
    x_blk = f_blk = 0.0  # the other end of the bracket
    s_pre = s_cur = 0.0  # the step before the last one, and the last one
    if f_pre == 0.0:
        return x_pre
    if f_cur == 0.0:
        return x_cur
    if _signbit(f_pre) == _signbit(f_cur):
        raise ValueError("f(a) and f(b) must have different signs")
    for _ in range(_BRENT_MAXITER):
        if f_pre != 0.0 and f_cur != 0.0 and _signbit(f_pre) != _signbit(f_cur):
            x_blk, f_blk = x_pre, f_pre  # the root lies between x_pre and x_cur
            s_pre = s_cur = x_cur - x_pre
        if abs(f_blk) < abs(f_cur):  # keep |f(x_cur)| the smallest
            x_pre, x_cur, x_blk = x_cur, x_blk, x_cur
            f_pre, f_cur, f_blk = f_cur, f_blk, f_cur
        delta = (xtol + _BRENT_RTOL * abs(x_cur)) / 2
        s_bis = (x_blk - x_cur) / 2
        if f_cur == 0.0 or abs(s_bis) < delta:
            return x_cur
        if abs(s_pre) > delta and abs(f_cur) < abs(f_pre):
            if x_pre == x_blk:  # secant through the two ends
                s_try = -f_cur * (x_cur - x_pre) / (f_cur - f_pre)
            else:  # inverse quadratic through the three points
                d_pre = (f_pre - f_cur) / (x_pre - x_cur)
                d_blk = (f_blk - f_cur) / (x_blk - x_cur)
                s_try = -f_cur * (f_blk * d_blk - f_pre * d_pre) / (d_blk * d_pre * (f_blk - f_pre))
            limit = 3 * abs(s_bis) - delta
            if 2 * abs(s_try) < (abs(s_pre) if abs(s_pre) < limit else limit):
                s_pre, s_cur = s_cur, s_try  # a short interpolation step
            else:
                s_pre = s_cur = s_bis
        else:
            s_pre = s_cur = s_bis
        x_pre, f_pre = x_cur, f_cur
        if abs(s_cur) > delta:
            x_cur += s_cur
        else:
            x_cur += delta if s_bis > 0 else -delta
        f_cur = value(x_cur)
    raise RuntimeError(f"Failed to converge after {_BRENT_MAXITER} iterations.")


def group_a_points(x_t0: np.ndarray, u: np.ndarray, s_lm: float, step: float) -> np.ndarray:
    """Group A: the points ``X_t0 + k Delta u``, ``k = 0..floor(s_lm/Delta)``, and ``X_lm``.

    ``X_lm`` is appended when it is not one of them (method.md section 5, step 5).

    Returns
    -------
    numpy.ndarray, shape (m, 2)
        The points in metres; the initial belief is ``1/m``.
    """
    k_max = int(math.floor(s_lm / step + 1e-9))
    ks = np.arange(k_max + 1) * step
    if not math.isclose(ks[-1], s_lm, abs_tol=1e-9):
        ks = np.append(ks, s_lm)
    return x_t0[None, :] + ks[:, None] * u[None, :]


# --------------------------------------------------------------------------- areas
@dataclass(frozen=True)
class AreaRaster:
    """A square raster on which the sensing areas are measured.

    Attributes
    ----------
    origin : tuple of float
        (x, y) of the lower-left corner in metres.
    resolution : float
        Cell size in metres.
    shape : tuple of int
        (rows, cols).
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    @classmethod
    def covering(cls, xmin: float, ymin: float, xmax: float, ymax: float, resolution: float):
        """The raster of cell size ``resolution`` covering a bounding box (metres)."""
        cols = max(1, int(math.ceil((xmax - xmin) / resolution)))
        rows = max(1, int(math.ceil((ymax - ymin) / resolution)))
        return cls((float(xmin), float(ymin)), float(resolution), (rows, cols))

    @property
    def cell_area(self) -> float:
        """Area of one cell in square metres."""
        return self.resolution**2

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The cell centres along each axis, in metres: ``x`` of every column, shape
        ``(cols,)``, and ``y`` of every row, shape ``(rows,)``."""
        rows, cols = self.shape
        xs = self.origin[0] + (np.arange(cols) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(rows) + 0.5) * self.resolution
        return xs, ys

    def centers(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell centres ``(X, Y)``, each of shape ``(rows, cols)``, in metres:
        ``X[r, c] = axes()[0][c]``, ``Y[r, c] = axes()[1][r]``."""
        return np.meshgrid(*self.axes())

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` in metres, for ``imshow``."""
        rows, cols = self.shape
        x0, y0 = self.origin
        return (x0, x0 + cols * self.resolution, y0, y0 + rows * self.resolution)


def sector_mask(
    xs: np.ndarray,
    ys: np.ndarray,
    center: np.ndarray,
    heading: float,
    rho0: float,
    fov: float,
    ranges: np.ndarray | None = None,
    ray_angles: np.ndarray | None = None,
) -> np.ndarray:
    """Which points lie in the sensing area ``SA(X)`` (Definition 2).

    The geometric footprint of the LiDAR: the circular sector of radius ``rho0`` and angle
    ``fov`` centred on ``heading`` (occlusion ignored, method.md's reading). With ``ranges``
    and ``ray_angles`` given, the sector is clipped by what each ray saw (the occlusion
    option): a point counts when it is no farther than the range of the ray nearest its
    bearing.

    Parameters
    ----------
    xs, ys : numpy.ndarray, any shape (the same)
        Point coordinates in metres.
    center : numpy.ndarray, shape (2,)
        Sensor position ``X`` in metres.
    heading : float
        Sensor heading in radians.
    rho0 : float
        Sensor range in metres.
    fov : float
        Field of view in radians.
    ranges, ray_angles : numpy.ndarray, shape (n_rays,), optional
        A scan taken from ``center``, for the occlusion option.

    Returns
    -------
    numpy.ndarray of bool, the shape of ``xs``
    """
    dx = xs - center[0]
    dy = ys - center[1]
    d2 = dx * dx + dy * dy
    inside = d2 <= rho0 * rho0
    if fov < 2.0 * math.pi:
        # angle to the heading <= fov/2  <=>  (p - X).h >= |p - X| cos(fov/2), no arctan
        along = dx * math.cos(heading) + dy * math.sin(heading)
        inside &= along >= np.sqrt(d2) * math.cos(fov / 2.0)
    if ranges is not None and ray_angles is not None:
        n = len(ray_angles)
        first = ray_angles[0]
        spacing = (ray_angles[-1] - first) / (n - 1)
        rel = np.mod(np.arctan2(dy, dx) - first + 0.5 * spacing, 2.0 * math.pi) - 0.5 * spacing
        idx = np.clip(np.rint(rel / spacing).astype(int), 0, n - 1)
        reach = np.minimum(np.asarray(ranges)[idx], rho0)
        inside &= np.sqrt(d2) <= reach
    return inside


def aoi_mask(xs: np.ndarray, ys: np.ndarray, group_a: np.ndarray, heading: float, rho0: float,
             fov: float) -> np.ndarray:
    """The area of interest, ``AOI = union of SA(X)`` for ``X`` in Group A (method.md §5, step 4).

    Parameters
    ----------
    xs, ys : numpy.ndarray, any shape (the same)
        Raster cell centres in metres.
    group_a : numpy.ndarray, shape (m, 2)
        The sensor positions ``X`` (metres), all with heading ``heading`` (radians).
    heading, rho0, fov : float
        As in :func:`sector_mask`.

    Returns
    -------
    numpy.ndarray of bool, the shape of ``xs``
    """
    aoi = np.zeros(np.shape(xs), dtype=bool)
    for centre in group_a:
        aoi |= sector_mask(xs, ys, centre, heading, rho0, fov)
    return aoi


# Fast paths of sector_mask (numba), for the geometric footprint (the default). The AOI is
# the union of up to ~100 sectors over a raster of ~50 000 cells, and RA is updated over the
# AOI cells at every step: ~10 ms and ~0.5 ms with NumPy. Same test, same arithmetic as
# sector_mask (so the same cells, tests/test_fast_paths.py); a cell leaves the work once
# inside, since a union only grows.


@njit(cache=True, nogil=True, error_model="numpy")
def _in_sector(dx, dy, r2, cos_h, sin_h, check_fov, cos_half):
    """sector_mask's test for one point at ``(dx, dy)`` from the sensor."""
    d2 = dx * dx + dy * dy
    if not d2 <= r2:
        return False
    if check_fov:
        return dx * cos_h + dy * sin_h >= math.sqrt(d2) * cos_half
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def _union_of_sectors_kernel(col_x, row_y, centres, cos_h, sin_h, r2, check_fov, cos_half,
                             out, cell_idx, cell_x, cell_y):
    """``out |= sector_mask(X, Y, c, ...)`` for every row ``c`` of ``centres``, over the cells
    ``X[r, c] = col_x[c]``, ``Y[r, c] = row_y[r]`` of a raster (``out`` its raveled mask, C
    order); accelerates the AOI of :meth:`DbfPredictor._initialise`. Also writes the cells of
    ``out`` in raster order, their flat indices to ``cell_idx`` and their centres to
    ``cell_x``, ``cell_y`` (each as long as ``out``), and returns how many there are.

    A cell farther than ``rho0`` from the centres' bounding box is skipped. The others are
    tested against the centres that can hold them only, by their projections
    ``t_k = c_k . heading`` when those are sorted (Group A's are, along ``u``): for a cell at
    projection ``a``, a centre with ``t_k < a - rho0`` is farther than ``rho0``, and with a
    field of view of at most 180 deg one with ``t_k > a`` has the cell behind it. The centres
    are tried from the one just behind the cell backwards, which for a cell inside the AOI is
    usually the first. All cuts keep a 1e-6 m margin, far above rounding (~1e-13 m), so no
    centre whose test would accept the cell is left out: the same cells as the loop over
    every centre (tests/test_fast_paths.py).
    """
    margin = 1e-6
    rho0 = math.sqrt(r2)
    reach2 = (rho0 + margin) ** 2
    n = centres.shape[0]
    ahead_only = check_fov and cos_half >= 0.0  # every sector lies ahead of its centre
    x_lo = y_lo = np.inf  # the centres' bounding box
    x_hi = y_hi = -np.inf
    sorted_t = True
    previous = -np.inf
    for k in range(n):
        cx, cy = centres[k, 0], centres[k, 1]
        x_lo = cx if cx < x_lo else x_lo
        x_hi = cx if cx > x_hi else x_hi
        y_lo = cy if cy < y_lo else y_lo
        y_hi = cy if cy > y_hi else y_hi
        t_k = cx * cos_h + cy * sin_h
        sorted_t = sorted_t and t_k >= previous
        previous = t_k
    cols = col_x.shape[0]
    top = n - 1  # the last candidate centre: with ahead_only, t_top <= a + margin
    count = 0
    for r in range(row_y.shape[0]):
        y = row_y[r]
        gap_y = y_lo - y if y < y_lo else (y - y_hi if y > y_hi else 0.0)
        for c in range(cols):
            i = r * cols + c
            x = col_x[c]
            if not out[i]:
                if ahead_only and sorted_t:  # the candidates end at t_k <= a + margin
                    top = _last_centre_behind(centres, top, x * cos_h + y * sin_h + margin,
                                              cos_h, sin_h)
                out[i] = _in_some_sector(x, y, gap_y, x_lo, x_hi, reach2, centres, sorted_t,
                                         top, cos_h, sin_h, r2, rho0, check_fov, cos_half,
                                         margin)
            if out[i]:
                cell_idx[count] = i
                cell_x[count] = x
                cell_y[count] = y
                count += 1
    return count


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _last_centre_behind(centres, top, limit, cos_h, sin_h):
    """The last index ``k`` with ``centres[k] . heading <= limit`` (-1 for none), for
    projections sorted in ascending order, found by moving from ``top``."""
    n = centres.shape[0]
    while top + 1 < n and centres[top + 1, 0] * cos_h + centres[top + 1, 1] * sin_h <= limit:
        top += 1
    while top >= 0 and centres[top, 0] * cos_h + centres[top, 1] * sin_h > limit:
        top -= 1
    return top


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _in_some_sector(x, y, gap_y, x_lo, x_hi, reach2, centres, sorted_t, top, cos_h, sin_h,
                    r2, rho0, check_fov, cos_half, margin):
    """Whether the cell centre ``(x, y)`` lies in one of the sectors, trying (with sorted
    projections) the centres ``top, top - 1, ...`` (see :func:`_union_of_sectors_kernel` for
    the cuts)."""
    # distance from the cell to the centres' bounding box, per axis (0 inside it)
    gap_x = x_lo - x if x < x_lo else (x - x_hi if x > x_hi else 0.0)
    if gap_x * gap_x + gap_y * gap_y > reach2:
        return False
    n = centres.shape[0]
    if not sorted_t:
        for k in range(n):
            if _in_sector(x - centres[k, 0], y - centres[k, 1], r2, cos_h, sin_h, check_fov,
                          cos_half):
                return True
        return False
    a = x * cos_h + y * sin_h
    for k in range(top, -1, -1):
        cx, cy = centres[k, 0], centres[k, 1]
        if cx * cos_h + cy * sin_h < a - rho0 - margin:
            return False  # this centre and all before it are farther than rho0
        if _in_sector(x - cx, y - cy, r2, cos_h, sin_h, check_fov, cos_half):
            return True
    return False


@njit(cache=True, nogil=True, error_model="numpy")
def _recognize_kernel(aoi_x, aoi_y, unseen, n_unseen, cx, cy, cos_h, sin_h, r2, check_fov,
                      cos_half, ra_flat, ra, aoi_idx):
    """Test the AOI cells ``unseen[:n_unseen]`` against ``SA(X_t)``; accelerates the RA update
    of :meth:`DbfPredictor._recursive_step`.

    The cells found inside are set in ``ra_flat`` (over the AOI cells) and ``ra`` (the raster,
    raveled; cell ``aoi_idx[j]``), the others moved to the front of ``unseen``; returns the
    number left unseen.
    """
    kept = 0
    for k in range(n_unseen):
        j = unseen[k]
        if _in_sector(aoi_x[j] - cx, aoi_y[j] - cy, r2, cos_h, sin_h, check_fov, cos_half):
            ra_flat[j] = True
            ra[aoi_idx[j]] = True
        else:
            unseen[kept] = j
            kept += 1
    return kept


def _sector_constants(heading: float, rho0: float, fov: float) -> tuple:
    """``(cos_h, sin_h, r2, check_fov, cos_half)`` of the sector test, as sector_mask
    computes them."""
    return (math.cos(heading), math.sin(heading), rho0 * rho0, fov < 2.0 * math.pi,
            math.cos(fov / 2.0))


#: The AOI at a trigger: ~10 ms in NumPy, ~0.3 ms compiled, ~0.3 s to compile.
_AOI_WARMUP = Warmup(4)
#: The RA update at every step of a hypothesis: ~0.5 ms in NumPy, ~10 us compiled, ~0.15 s.
_RECOGNIZE_WARMUP = Warmup(64)


def _aoi_cells(raster, aoi):
    """``(idx, x, y)``: the flat indices of the cells of ``aoi`` (a mask on ``raster``) and
    their centres in metres, ``raster.centers()`` at ``idx``; each of shape ``(n,)``."""
    idx = np.flatnonzero(aoi)
    xs, ys = raster.centers()
    return idx, xs.ravel()[idx], ys.ravel()[idx]


def _aoi_fast(raster, group_a, heading, rho0, fov):
    """``(aoi, idx, x, y)``: ``aoi = aoi_mask(*raster.centers(), group_a, heading, rho0,
    fov)`` and :func:`_aoi_cells` of it, from one pass of :func:`_union_of_sectors_kernel`
    (the same values, without the centres' full arrays); the two functions themselves while
    warming up (see :class:`lmcore.fastpath.Warmup`)."""
    if _AOI_WARMUP():
        aoi = aoi_mask(*raster.centers(), group_a, heading, rho0, fov)
        return (aoi, *_aoi_cells(raster, aoi))
    col_x, row_y = raster.axes()
    aoi = np.zeros(raster.shape, dtype=bool)
    size = aoi.size
    idx, xs, ys = np.empty(size, dtype=np.int64), np.empty(size), np.empty(size)
    n = _union_of_sectors_kernel(col_x, row_y,
                                 np.ascontiguousarray(group_a, dtype=float).reshape(-1, 2),
                                 *_sector_constants(heading, rho0, fov), aoi.reshape(-1),
                                 idx, xs, ys)
    return aoi, idx[:n].copy(), xs[:n].copy(), ys[:n].copy()


def _recognize_fast(hyp, position, heading, rho0, fov, ranges=None, ray_angles=None):
    """``RA |= SA(X_t, psi_t)`` over the AOI cells of ``hyp`` not recognised yet.

    The same cells as ``hyp._ra_flat |= sector_mask(hyp._aoi_x, hyp._aoi_y, position,
    heading, rho0, fov, ranges, ray_angles)``; only the cells still unseen are tested (RA only
    grows), the geometric footprint by :func:`_recognize_kernel`, the occlusion option (and
    the footprint while warming up, see :class:`lmcore.fastpath.Warmup`) by
    :func:`sector_mask` itself. Updates ``hyp._ra_flat``, ``hyp.ra`` and ``hyp._n_unseen``.
    """
    if (ranges is not None and ray_angles is not None) or _RECOGNIZE_WARMUP():
        unseen = hyp._unseen[:hyp._n_unseen]
        seen = sector_mask(hyp._aoi_x[unseen], hyp._aoi_y[unseen], position, heading, rho0,
                           fov, ranges, ray_angles)
        newly, left = unseen[seen], unseen[~seen]
        hyp._unseen[:left.size] = left
        hyp._n_unseen = left.size
        hyp._ra_flat[newly] = True
        hyp.ra.reshape(-1)[hyp._aoi_idx[newly]] = True
    else:
        hyp._n_unseen = _recognize_kernel(
            hyp._aoi_x, hyp._aoi_y, hyp._unseen, hyp._n_unseen, float(position[0]),
            float(position[1]), *_sector_constants(heading, rho0, fov), hyp._ra_flat,
            hyp.ra.reshape(-1), hyp._aoi_idx)


def _parallel_angle(f_att, f_rep) -> float:
    """``angle_between(f_att, -f_rep)`` on Python floats: the same operations (a vector is
    zero when both components are; cross and dot in the same order; NumPy's arctan2)."""
    ax, ay = float(f_att[0]), float(f_att[1])
    bx, by = -float(f_rep[0]), -float(f_rep[1])
    if (ax == 0.0 and ay == 0.0) or (bx == 0.0 and by == 0.0):
        return float("nan")
    return float(abs(np.arctan2(ax * by - ay * bx, ax * bx + ay * by)))


# --------------------------------------------------------------------------- the filter
def _log(p: float) -> float:
    return math.log(p) if p > 0.0 else _NEG_INF


def bayes_update(
    log_bel_lm: float, log_bel_n: float, a_t: float, l_t: float
) -> tuple[float, float]:
    """One step of the two-state Dynamic Bayesian filter, in log space.

    Parameters
    ----------
    log_bel_lm, log_bel_n : float
        ``log bel_LM(t-1)`` and ``log bel_N(t-1)`` (``-inf`` for a zero belief).
    a_t : float
        State transition probability ``alpha/pi`` (Definition 4), in [0, 1].
    l_t : float
        Observation likelihood ``|RA ∩ AOI| / |AOI|`` (Definition 5), in [0, 1].

    Returns
    -------
    log_bel_lm, log_bel_n : float
        The normalised log beliefs at ``t``; the previous ones unchanged when
        ``b_LM + b_N = 0``.

    Notes
    -----
    Long hypotheses multiply many small factors; in log space they never underflow to an
    exact 0, while ``a_t = 1`` or ``L_t = 1`` still gives ``bel_LM = 1`` exactly.
    """
    # prediction (Definition 4):  bbar_LM = a_t bel_LM,  bbar_N = (1 - a_t) bel_N
    log_bbar_lm = log_bel_lm + _log(a_t)
    log_bbar_n = log_bel_n + _log(1.0 - a_t)
    # correction (Definition 5):  b_LM = L_t bbar_LM,  b_N = (1 - L_t) bbar_N
    log_b_lm = log_bbar_lm + _log(l_t)
    log_b_n = log_bbar_n + _log(1.0 - l_t)
    # normalisation:  nu = 1/(b_LM + b_N)
    log_sum = np.logaddexp(log_b_lm, log_b_n)
    if log_sum == _NEG_INF:
        return log_bel_lm, log_bel_n
    return float(log_b_lm - log_sum), float(log_b_n - log_sum)


def dbf_alarm(t: int, position: np.ndarray, x_lm: np.ndarray, bel_lm: float, gamma: float,
              step: float) -> Alarm:
    """The DBF's alarm at step ``t`` (method.md section 5, "Alarm").

    Parameters
    ----------
    t : int
        The alarm's time step.
    position : numpy.ndarray, shape (2,)
        ``X(t)`` in metres.
    x_lm : numpy.ndarray, shape (2,)
        The hypothesis' ``X_lm`` in metres (copied into the alarm).
    bel_lm : float
        ``bel_LM(t)``, at least ``gamma``.
    gamma : float
        The threshold, in (0, 1].
    step : float
        The step ``Delta`` in metres.

    Returns
    -------
    Alarm
        With ``steps_remaining = ceil(|X_lm - X(t)| / Delta)`` and the paper's sentence
        "UGV is likely to get stuck in X_lm with gamma*100 % confidence".
    """
    steps_remaining = int(math.ceil(float(np.hypot(*(x_lm - position))) / step - 1e-9))
    return Alarm(
        step=t, belief=bel_lm, x_lm=np.array(x_lm, dtype=float), steps_remaining=steps_remaining,
        message=(f"UGV is likely to get stuck in X_lm = ({x_lm[0]:.2f}, "
                 f"{x_lm[1]:.2f}) with {gamma * 100:.0f} % confidence, "
                 f"in about {steps_remaining} steps"),
    )


@dataclass
class Hypothesis:
    """A live local-minimum hypothesis: everything Algorithm 1's initialisation built.

    Attributes
    ----------
    t0 : int
        Step at which the parallel condition started it.
    x_t0 : numpy.ndarray, shape (2,)
        Robot position at ``t0`` (metres).
    u : numpy.ndarray, shape (2,)
        Unit direction of ``F_tot(t0)``.
    s_lm : float
        Distance from ``X_t0`` to ``X_lm`` along ``u`` (metres).
    x_lm : numpy.ndarray, shape (2,)
        The projected local minimum (metres).
    group_a : numpy.ndarray, shape (m, 2)
        Group A (metres).
    bel_t0 : float
        Initial belief ``1/m``.
    raster : AreaRaster
        The raster the areas are measured on.
    aoi : numpy.ndarray of bool, shape raster.shape
        Area of interest.
    ra : numpy.ndarray of bool, shape raster.shape
        Recognised area so far, within the AOI (``RA ∩ AOI``).
    points_t0 : numpy.ndarray, shape (k, 2)
        The obstacle points seen at ``t0`` that ``X_lm`` was projected from.
    """

    t0: int
    x_t0: np.ndarray
    u: np.ndarray
    s_lm: float
    x_lm: np.ndarray
    group_a: np.ndarray
    bel_t0: float
    raster: AreaRaster
    aoi: np.ndarray
    ra: np.ndarray
    points_t0: np.ndarray
    log_bel_lm: float = 0.0
    log_bel_n: float = 0.0
    # flattened AOI cell centres and RA membership over them: the per-step work
    _aoi_x: np.ndarray = field(default=None, repr=False)
    _aoi_y: np.ndarray = field(default=None, repr=False)
    _aoi_idx: np.ndarray = field(default=None, repr=False)
    _ra_flat: np.ndarray = field(default=None, repr=False)
    # AOI cells (indices into _aoi_x) not yet in RA, in unseen[:n_unseen]: each step tests
    # only those, as RA only grows
    _unseen: np.ndarray = field(default=None, repr=False)
    _n_unseen: int = 0

    def release_work_arrays(self) -> None:
        """Free the per-step work arrays of a dropped hypothesis (~25 bytes per AOI cell);
        ``aoi``, ``ra`` and ``aoi_area`` stay for drawing. Every hypothesis of an episode is
        kept, so this bounds an episode's memory (``lmcore.scenarios.limits``)."""
        self._aoi_x = self._aoi_y = self._ra_flat = self._unseen = None

    @property
    def aoi_area(self) -> float:
        """``|AOI|`` in square metres."""
        return float(self._aoi_idx.size) * self.raster.cell_area

    @property
    def ua(self) -> np.ndarray:
        """Unknown area ``UA = AOI \\ RA`` (bool, raster.shape)."""
        return self.aoi & ~self.ra


@dataclass
class DbfRecord:
    """The Bayesian predictor's state after observing one step.

    Attributes
    ----------
    t : int
        Time step.
    parallel_angle_deg : float
        Angle between ``F_att`` and ``-F_rep`` in degrees (``nan`` when ``F_rep = 0``).
    event : str or None
        The last of ``events`` (None when there is none).
    active : bool
        Whether a hypothesis lives after this step.
    t0 : int or None
        Its start step.
    x_lm : numpy.ndarray or None, shape (2,)
        Its projected local minimum (metres).
    a_t, l_t : float
        Definitions 4 and 5 (``nan`` when no hypothesis lives).
    bel_lm, bel_n : float
        The normalised beliefs (``nan`` when no hypothesis lives).
    alarm : bool
        ``bel_lm >= gamma``.
    ra : numpy.ndarray of bool or None
        Snapshot of ``RA ∩ AOI`` on the hypothesis raster (when ``keep_areas``).
    events : tuple of str
        What happened to the hypotheses at this step, in order: ``"dropped_parallel"`` or
        ``"dropped_passed"`` (the live one was dropped), then ``"trigger"`` (a new one
        started) or ``"no_root"`` (parallel, but no sign change of the force along ``u``).
        A step may drop one hypothesis and start the next: both are recorded.
    """

    t: int
    parallel_angle_deg: float
    event: str | None
    active: bool
    t0: int | None = None
    x_lm: np.ndarray | None = None
    a_t: float = float("nan")
    l_t: float = float("nan")
    bel_lm: float = float("nan")
    bel_n: float = float("nan")
    alarm: bool = False
    ra: np.ndarray | None = None
    events: tuple[str, ...] = ()


class DbfPredictor:
    """Algorithm 1 of Lee et al. (2025) as an observer of the simulator.

    Parameters
    ----------
    params : DbfParams
        ``gamma``, ``parallel_tol_deg``, ``recheck_parallel``, ``drop_when_passed``,
        ``area_resolution``, ``occlusion``.
    keep_areas : bool
        Store a copy of ``RA ∩ AOI`` in every record (for drawing); costs memory only.

    Attributes
    ----------
    alarm : Alarm or None
        The first alarm.
    records : list of DbfRecord
        One per observed step.
    hypotheses : list of Hypothesis
        Every hypothesis started, in order.
    """

    name = "dbf"

    def __init__(self, params: DbfParams = DbfParams(), keep_areas: bool = True):
        self.params = params
        self.keep_areas = keep_areas
        self.alarm: Alarm | None = None
        self.records: list[DbfRecord] = []
        self.hypotheses: list[Hypothesis] = []
        self.hypothesis: Hypothesis | None = None
        self.context: WorldContext | None = None

    def reset(self, context: WorldContext) -> None:
        """Forget everything and take the world of a new episode.

        Raises
        ------
        ValueError
            When the area raster cannot measure the sensor's sector within 1 %
            (:meth:`lmcore.predictors.dbf.DbfParams.area_problem`).
        """
        problem = self.params.area_problem(context.lidar)
        if problem is not None:
            raise ValueError(problem)
        self.context = context
        self.alarm = None
        self.records = []
        self.hypotheses = []
        self.hypothesis = None

    # ------------------------------------------------------------------ one step
    def observe(self, record: StepRecord) -> Alarm | None:
        """Observe one simulator step; returns the alarm if it fires at this step."""
        p = self.params
        tol = math.radians(p.parallel_tol_deg)
        rep_norm = math.hypot(record.f_rep[0], record.f_rep[1])
        # angle_between(f_att, -f_rep), on floats
        angle = _parallel_angle(record.f_att, record.f_rep) if rep_norm > 0.0 else float("nan")
        events = []

        hyp = self.hypothesis
        if hyp is not None:
            # hypothesis life: our two drop rules, each an option (Algorithm 1 has neither)
            if p.recheck_parallel and not (angle <= 2.0 * tol):
                events.append("dropped_parallel")
            elif (p.drop_when_passed and float(np.dot(record.position - hyp.x_lm, hyp.u))
                  > self.context.apf.step):
                events.append("dropped_passed")
            if events:
                hyp.release_work_arrays()  # kept for drawing: aoi, ra and the record
                hyp = self.hypothesis = None

        if hyp is None and rep_norm > 0.0 and angle <= tol:
            hyp = self._initialise(record)
            events.append("trigger" if hyp is not None else "no_root")
            self.hypothesis = hyp

        fired = None
        event = events[-1] if events else None
        if hyp is None:
            rec = DbfRecord(record.t, math.degrees(angle), event, False, events=tuple(events))
        else:
            a_t, l_t = self._recursive_step(hyp, record)
            bel_lm = math.exp(hyp.log_bel_lm)
            rec = DbfRecord(record.t, math.degrees(angle), event, True, t0=hyp.t0,
                            x_lm=hyp.x_lm, a_t=a_t, l_t=l_t, bel_lm=bel_lm,
                            bel_n=math.exp(hyp.log_bel_n), alarm=bel_lm >= p.gamma,
                            ra=hyp.ra.copy() if self.keep_areas else None,
                            events=tuple(events))
            if rec.alarm and self.alarm is None:
                fired = self.alarm = self._make_alarm(record, hyp, bel_lm)
        self.records.append(rec)
        return fired

    # ------------------------------------------------------------------ initialisation
    def _initialise(self, record: StepRecord) -> Hypothesis | None:
        """Algorithm 1, initialisation step (method.md section 5, steps 1-5)."""
        ctx = self.context
        apf, lidar = ctx.apf, ctx.lidar
        x_t0 = record.position
        f_tot = record.f_tot
        norm = math.hypot(f_tot[0], f_tot[1])
        if norm == 0.0:
            return None
        u = f_tot / norm
        # search X_lm up to the nearest obstacle along u as the scan at t0 returned it
        # (scan_range_along: the ray nearest to u; none outside the field of view): never
        # a ray cast on the map, which would see what no LiDAR ray reached
        heading_u = math.atan2(u[1], u[0])
        s_obstacle = scan_range_along_fast(record.angles, record.ranges, heading_u, lidar)
        s_max = s_obstacle if math.isfinite(s_obstacle) else lidar.range
        s_lm = _project_local_minimum_fast(
            x_t0, u, ctx.goal, record.points, apf.xi, apf.eta, lidar.range, apf.step, s_max
        )
        if s_lm is None:
            return None
        x_lm = x_t0 + s_lm * u
        group_a = group_a_points(x_t0, u, s_lm, apf.step)

        # AOI: union of SA(X) along X_t0 -> X_lm every Delta, X_lm included (heading u)
        rho0 = lidar.range
        res = self.params.resolution_for(lidar)
        lo = np.minimum(x_t0, x_lm) - rho0
        hi = np.maximum(x_t0, x_lm) + rho0
        raster = AreaRaster.covering(lo[0], lo[1], hi[0], hi[1], res)
        # aoi_mask over the raster's cell centres, and its cells (compiled)
        aoi, idx, aoi_x, aoi_y = _aoi_fast(raster, group_a, heading_u, rho0, lidar.fov)
        hyp = Hypothesis(
            t0=record.t, x_t0=x_t0.copy(), u=u, s_lm=float(s_lm), x_lm=x_lm, group_a=group_a,
            bel_t0=1.0 / len(group_a), raster=raster, aoi=aoi,
            ra=np.zeros(raster.shape, dtype=bool), points_t0=record.points,
            _aoi_x=aoi_x, _aoi_y=aoi_y, _aoi_idx=idx,
            _ra_flat=np.zeros(idx.size, dtype=bool),
            _unseen=np.arange(idx.size), _n_unseen=idx.size,
        )
        # bel_LM(t0 - 1) = bel_t0, bel_N(t0 - 1) = 1 - bel_t0
        hyp.log_bel_lm = math.log(hyp.bel_t0)
        hyp.log_bel_n = _log(1.0 - hyp.bel_t0)
        self.hypotheses.append(hyp)
        return hyp

    # ------------------------------------------------------------------ recursion
    def _recursive_step(self, hyp: Hypothesis, record: StepRecord) -> tuple[float, float]:
        """Algorithm 1, recursive step: update RA, then a_t, L_t and the beliefs."""
        lidar = self.context.lidar
        clip = (record.ranges, record.angles) if self.params.occlusion else (None, None)
        # RA(X_t) = RA(X_{t-1}) ∪ SA(X_t, psi_t), kept only inside the AOI: the new cells of
        # sector_mask(AOI cells, X_t, psi_t), compiled
        _recognize_fast(hyp, record.position, record.heading, lidar.range, lidar.fov, *clip)
        n_aoi = hyp._aoi_idx.size
        n_ra = n_aoi - hyp._n_unseen  # |RA ∩ AOI| in cells
        a_t = occupied_ratio(record.ranges)                                # Definition 4
        l_t = float(n_ra) / n_aoi                                          # Definition 5
        hyp.log_bel_lm, hyp.log_bel_n = bayes_update(hyp.log_bel_lm, hyp.log_bel_n, a_t, l_t)
        return a_t, l_t

    def _make_alarm(self, record: StepRecord, hyp: Hypothesis, bel_lm: float) -> Alarm:
        return dbf_alarm(record.t, record.position, hyp.x_lm, bel_lm, self.params.gamma,
                         self.context.apf.step)
