"""Look-ahead (ours): the robot imagines its own next ``K`` steps and watches them for a stall.

At every step ``t`` the predictor rolls the robot's own controller forward: the field of eq. 1
(the same ``xi``, ``eta``, ``rho0``, :mod:`lmcore.method.forces`) and the same vehicle model
(``vehicle.model``, holonomic or unicycle, its ``max_turn`` and the step ``Delta``,
:mod:`lmcore.method.vehicle`), on the obstacle points the robot has **seen** so far; space it
has not seen is free. On the imagined path it runs the simulator's own stuck rule
(method.md section 4, :func:`lmcore.method.simulator.simulate`):

* **zero force**: ``F_tot = 0``;
* **reversal**: the angle between consecutive imagined ``F_tot`` above ``stuck.reverse_deg``;
* **stall**: the net displacement over the last ``stuck.window`` steps under
  ``min_progress_fraction * window * Delta``, on a trail that starts with the real positions
  the predictor has observed and continues with the imagined ones;

and it stops when the imagined robot reaches the goal (within the goal tolerance, by default
``Delta``). An imagined stall at imagined step ``k`` (``1 <= k <= K``) scores
``1 - (k - 1) / K``; none within ``K`` steps (goal reached, or still moving) scores 0. The
alarm is the first step whose score reaches ``threshold`` (0.71: a stall within 30 steps at
``K = 100``).

Imagined step 0 is the real pose ``X(t)``, ``psi_t``; the imagined force there is computed
from the memory like every other (so consecutive imagined forces are compared on one
footing). If it is exactly zero the robot cannot move: a stall at ``k = 1`` where it stands.
The imagined robot is never stopped by collisions (the map is not the predictor's to read;
the repulsion keeps it off what it has seen).

**Only what the sensor returned.** The memory holds the hit points of every scan
(``StepRecord.points``), deduplicated on a grid of ``memory_cell`` metres (one point per
cell: the first hit that fell in it, :class:`SeenMemory`), each with the weight its latest
scan gave it (below). The robot's own positions and headings, the goal and the parameters of
the context (``apf``, ``lidar``, ``stuck``, ``vehicle``) are the rest; ``context.grid`` and
``context.scanner`` are never read (tests/test_leakage.py).

**The imagined sensor: the scans' own ray counts.** Casting the ``n_rays`` rays of the LiDAR
at every imagined step would need surfaces to cast them on (the memory only holds sampled
points) and ``K`` scans per real step, each as costly as the simulator's own: far over the
budget of 100 us per step at ``K = 100``. Instead each memory point stands for the rays that
hit its cell. The real ``F_rep`` sums eq. 1 over one hit per ray; when the latest scan that
hit cell ``i`` did so with ``n_i`` rays from a distance ``d_i``, the cell spans
``n_i d_i dtheta`` metres across the line of sight (rays ``dtheta`` apart), and from a
distance ``d`` the same span is hit by about ``n_i d_i / d`` rays. The cell's weight is
``w_i = n_i d_i`` (ray-metres, :attr:`SeenMemory.weights`), and the imagined ``F_rep`` at
``x`` with heading ``psi`` is::

    F_rep(x) = sum over memory points p_i with 0 < d < rho0 and angle(p_i - x, psi) <= fov/2 of
               (w_i / d) * eta * (1/d - 1/rho0) / d^2 * (x - p_i) / d

(all points for a 360-degree sensor), with ``d = |x - p_i|``. At the pose of the scan this
gives back the scan's own ``F_rep`` up to where in its cell each hit fell (within 3 % facing a
wall, also one turned to the map's axes; tests/test_lookahead.py), and it keeps the angle at
which the surface was seen. What it leaves out:

* **occlusion**: a point behind a nearer obstacle still counts (the memory has no surfaces to
  occlude with);
* **a change of viewpoint**: a cell seen at a grazing angle, then met face on, keeps the
  weight of its latest scan until a scan hits it again; cells no ray reaches any more keep
  theirs.

A first version weighed every point as a cell of length ``c`` seen face on,
``w = c / dtheta``: on the benchmark's worlds (obstacles at any angle, on a 0.05 m map) that
counted 1.2 to 2.3 times the real force, because a surface at an angle to the memory's grid
fills more cells than its length over ``c`` and its hits straddle two rows of cells; the
imagined robot then stalled where the real one drove on (on 1,200 development worlds its
precision at an imagined stall within 3 steps was 0.81; with the scans' ray counts, 0.95).
``weights=None`` in :func:`imagine` still gives that face-on
weight (``Rollout.weight``) to points whose scans are not known.

The memory's grid is offset by a quarter cell (cell index ``floor(p / c + 1/4)``) so that an
obstacle face on a map cell edge (a multiple of the map resolution, 0.05 m on the bundled
maps, so of ``c = 0.1`` too) does not sit on a memory cell edge, where rounding in the hit
points would split one row of hits into two rows of cells and double its weight.

Distances in the rollout are ``sqrt(dx*dx + dy*dy)`` (the simulator uses ``hypot``; the two
differ at most in the last bit) so that the compiled kernel and its NumPy reference agree to
the bit on every platform.

**Fast path.** :func:`imagine` runs the compiled kernel :func:`_imagine_kernel`;
:func:`imagine_reference` is its readable NumPy version with the same arithmetic in the same
order (tests/test_lookahead.py checks them equal to the bit). The kernel crops the memory to
the points within ``rho0 + K Delta`` of ``X(t)``, then, every :data:`SEGMENT` imagined steps, to
those within ``rho0 + SEGMENT Delta`` of the imagined position: the imagined robot moves at
most ``Delta`` a step, so no point it drops could be within ``rho0`` during the segment, and
the sum (in memory order, over the same points) is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np

from lmcore.fastpath import Warmup, njit
from lmcore.method.simulator import Alarm, StepRecord, WorldContext
from lmcore.predictors.method2 import ray_half_spacing

__all__ = ["SCHEMA", "LookaheadParams", "SEGMENT", "SeenMemory", "Rollout", "Imagined",
           "imagine", "imagine_reference", "wrap_angle", "LookaheadRecord",
           "LookaheadPredictor"]

_PI = math.pi
_TAU = 2.0 * math.pi

#: Largest horizon ``K`` in steps: a rollout costs ``K`` force evaluations per real step.
MAX_HORIZON = 2000

#: Imagined steps between two crops of the memory around the imagined robot.
SEGMENT = 10


#: The JSON Schema of this predictor's section of a scenario file (``ours.lookahead``).
SCHEMA = {
    "description": "Look-ahead (ours): roll the robot's own controller forward on the seen "
                   "points and watch the imagined path for a stall.",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "horizon_steps": {
            "description": "K, the imagined steps per real step.",
            "type": "integer", "minimum": 1, "maximum": MAX_HORIZON},
        "memory_cell": {
            "description": "Cell size in metres of the grid the seen points are "
                           "deduplicated on (one point per cell).",
            "type": "number", "minimum": 1e-3, "maximum": 1e6,
            "x-limit": {"minimum": "MIN_RESOLUTION", "maximum": "MAX_COORDINATE"}},
        "threshold": {
            "description": "Alarm when the score 1 - (k - 1)/K of an imagined stall at "
                           "step k reaches this.",
            "type": "number", "exclusiveMinimum": 0, "maximum": 1},
    },
}


@dataclass(frozen=True)
class LookaheadParams:
    """The look-ahead predictor's parameters.

    Parameters
    ----------
    horizon_steps : int
        ``K``: imagined steps per real step, in ``[1, MAX_HORIZON]``.
    memory_cell : float
        Cell size ``c`` in metres of the grid the seen points are deduplicated on; also the
        length of surface each memory point stands for in the imagined sensor.
    threshold : float
        Alarm when the score reaches it, in (0, 1]; 0.71 is an imagined stall within 30
        steps at ``K = 100``.
    """

    horizon_steps: int = 100
    memory_cell: float = 0.1
    threshold: float = 0.71


# ============================================================================================
# The memory of seen points
# ============================================================================================

#: Multipliers of the cell hash (large odd numbers): only the low bits are used, which are the
#: same whether the products wrap at 64 bits (compiled) or not (plain Python), so the one table
#: serves both paths.
_HASH_X = 73856093
_HASH_Y = 19349663


@njit(cache=True, nogil=True, error_model="numpy")
def _cell_slot(cx, cy, keys_x, keys_y, used):
    """The slot of cell ``(cx, cy)`` in the open-addressing table: where it is, or the empty
    slot where it goes (linear probing; the table is never full)."""
    mask = used.shape[0] - 1
    h = ((cx * _HASH_X) ^ (cy * _HASH_Y)) & mask
    while used[h]:
        if keys_x[h] == cx and keys_y[h] == cy:
            return h
        h = (h + 1) & mask
    return h


@njit(cache=True, nogil=True, error_model="numpy")
def _remember_kernel(points, cell, memory, n, keys_x, keys_y, index, used, origin_x, origin_y,
                     scan, counts, last_scan, weights):
    """Remember one scan: append each point whose cell is new, and count the scan's rays per
    cell; returns the new number of points.

    ``memory`` (capacity rows, 2) holds ``n`` points; ``keys_x``, ``keys_y``, ``index``,
    ``used`` are an open-addressing hash table from a cell to its row of ``memory`` (the size
    a power of two, at least twice the number of cells: the caller grows it). The cell of
    ``(x, y)`` is ``(floor(x / cell + 1/4), floor(y / cell + 1/4))``. For the row ``i`` of
    every cell this scan hits, ``counts[i]`` becomes the number of its points (rays) in this
    scan (``last_scan[i] = scan``) and ``weights[i] = counts[i] * d`` with ``d`` the distance
    from ``(origin_x, origin_y)`` to the cell's last hit of the scan, metres; with a NaN
    origin the weights of new rows are NaN and the others are left alone.
    """
    counted = origin_x == origin_x and origin_y == origin_y  # not NaN
    for i in range(points.shape[0]):
        px = points[i, 0]
        py = points[i, 1]
        cx = int(math.floor(px / cell + 0.25))
        cy = int(math.floor(py / cell + 0.25))
        h = _cell_slot(cx, cy, keys_x, keys_y, used)
        if not used[h]:
            used[h] = True
            keys_x[h] = cx
            keys_y[h] = cy
            index[h] = n
            memory[n, 0] = px
            memory[n, 1] = py
            counts[n] = 0
            last_scan[n] = -1
            weights[n] = math.nan
            n += 1
        if counted:
            j = index[h]
            if last_scan[j] != scan:
                last_scan[j] = scan
                counts[j] = 0
            counts[j] += 1
            dx = px - origin_x
            dy = py - origin_y
            weights[j] = counts[j] * math.sqrt(dx * dx + dy * dy)
    return n


@njit(cache=True, nogil=True, error_model="numpy")
def _rehash_kernel(memory, n, cell, keys_x, keys_y, index, used):
    """Enter rows ``0 .. n - 1`` of ``memory`` (one point per cell) into an empty table."""
    for i in range(n):
        cx = int(math.floor(memory[i, 0] / cell + 0.25))
        cy = int(math.floor(memory[i, 1] / cell + 0.25))
        h = _cell_slot(cx, cy, keys_x, keys_y, used)
        used[h] = True
        keys_x[h] = cx
        keys_y[h] = cy
        index[h] = i


def _python(kernel):
    """The plain-Python function a kernel was compiled from (itself without numba)."""
    return getattr(kernel, "py_func", kernel)


class SeenMemory:
    """The hit points seen so far, one per cell of a ``cell``-metre grid (the first hit in it),
    each with the weight its latest scan gives it.

    The weight of a cell is ``n d``: the number ``n`` of rays of the latest scan that hit it
    times their distance ``d`` (metres; ray-metres). A cell of surface that ``n`` rays
    ``dtheta`` apart hit from ``d`` spans ``n d dtheta`` metres across the line of sight, so
    from a distance ``d'`` it would be hit by about ``n d / d'`` rays (module docstring).

    Deterministic: the points are kept in the order they were first seen. The arrays grow by
    doubling (amortised constant cost per point).

    Parameters
    ----------
    cell : float
        Cell size in metres.
    """

    def __init__(self, cell: float):
        self.cell = float(cell)
        self.n = 0
        self.scans = 0
        self._points = np.empty((256, 2))
        self._counts = np.zeros(256, dtype=np.int64)
        self._last = np.full(256, -1, dtype=np.int64)
        self._weights = np.full(256, np.nan)
        self._new_table(1024)

    def _new_table(self, size: int) -> None:
        self._keys_x = np.zeros(size, dtype=np.int64)
        self._keys_y = np.zeros(size, dtype=np.int64)
        self._index = np.zeros(size, dtype=np.int64)
        self._used = np.zeros(size, dtype=np.bool_)

    @property
    def points(self) -> np.ndarray:
        """The remembered points, shape (n, 2), metres (a view: copy to keep)."""
        return self._points[:self.n]

    @property
    def weights(self) -> np.ndarray:
        """Each point's weight ``n d`` from its latest scan, shape (n,), ray-metres (a view);
        NaN for a point added without an ``origin``."""
        return self._weights[:self.n]

    def add(self, points: np.ndarray, fast: bool = True, origin=None) -> None:
        """Remember the points of one scan whose cells are new, and weigh every cell it hits.

        Parameters
        ----------
        points : numpy.ndarray, shape (k, 2)
            Hit points in metres, C-contiguous float64 (``StepRecord.points``), one per ray
            that returned a hit.
        fast : bool
            Through the compiled kernel (else the same code as plain Python).
        origin : array_like, shape (2,), optional
            Where the scan was taken from, metres (``StepRecord.position``). Without it the
            points are remembered but not weighed.
        """
        k = points.shape[0]
        scan = self.scans
        self.scans += 1
        if k == 0:
            return
        kernel = _remember_kernel if fast else _python(_remember_kernel)
        need = self.n + k
        if need > self._points.shape[0]:
            size = max(need, 2 * self._points.shape[0])
            for name, fill in (("_points", None), ("_counts", 0), ("_last", -1),
                               ("_weights", np.nan)):
                old = getattr(self, name)
                grown = np.empty((size,) + old.shape[1:], dtype=old.dtype)
                grown[:self.n] = old[:self.n]
                setattr(self, name, grown)
        if 2 * need > self._used.shape[0]:
            # the remembered points are one per cell: entering them into a larger table
            # rebuilds the same map from a cell to its row
            size = self._used.shape[0]
            while 2 * need > size:
                size *= 2
            self._new_table(size)
            rehash = _rehash_kernel if fast else _python(_rehash_kernel)
            rehash(self._points, self.n, self.cell, self._keys_x, self._keys_y, self._index,
                   self._used)
        ox, oy = (math.nan, math.nan) if origin is None else (float(origin[0]),
                                                              float(origin[1]))
        self.n = kernel(points, self.cell, self._points, self.n, self._keys_x, self._keys_y,
                        self._index, self._used, ox, oy, scan, self._counts, self._last,
                        self._weights)


# ============================================================================================
# The rollout
# ============================================================================================


@dataclass(frozen=True)
class Rollout:
    """Everything a rollout needs besides the memory and the pose (plain floats and ints).

    Attributes
    ----------
    goal_x, goal_y : float
        ``X_g`` in metres.
    xi, eta : float
        The gains of eq. 1.
    rho0 : float
        Range and repulsion cut-off in metres.
    delta : float
        The step ``Delta`` in metres.
    weight : float
        ``c / dtheta`` in metres per radian: the weight of a point given without its scan's
        ray count (``weights=None`` in :func:`imagine`): a cell of length ``c`` seen face on,
        hit by ``weight / d`` rays from a distance ``d``.
    full_circle : bool
        A 360-degree sensor (every point is in view).
    cos_half_fov : float
        ``cos(fov / 2)``: a point is in view when the angle between ``p - x`` and the heading
        is at most ``fov / 2``.
    holonomic : bool
        The holonomic model (else the unicycle).
    max_turn : float
        The unicycle's largest turn per step in radians.
    cos_reverse : float
        ``cos(reverse_deg)``: a reversal when the cosine between consecutive forces is below.
    window : int
        ``W`` of the stall test, steps.
    min_progress : float
        ``min_progress_fraction * W * Delta`` in metres.
    goal_tolerance : float
        Metres.
    horizon : int
        ``K``, imagined steps.
    """

    goal_x: float
    goal_y: float
    xi: float
    eta: float
    rho0: float
    delta: float
    weight: float
    full_circle: bool
    cos_half_fov: float
    holonomic: bool
    max_turn: float
    cos_reverse: float
    window: int
    min_progress: float
    goal_tolerance: float
    horizon: int

    @classmethod
    def from_context(cls, context: WorldContext, params: LookaheadParams) -> "Rollout":
        """The rollout of an episode: the goal and the parameters of ``context`` (never its
        map) and the predictor's ``params``."""
        apf, lidar = context.apf, context.lidar
        stuck, vehicle = context.stuck, context.vehicle
        if vehicle.model not in ("holonomic", "unicycle"):
            raise ValueError(f"unknown vehicle model {vehicle.model!r}")
        half = ray_half_spacing(lidar)
        # the angle between two rays; a single ray below 360 degrees stands for the whole view
        dtheta = 2.0 * half if half > 0.0 else max(lidar.fov, 1e-12)
        delta = float(apf.step)
        return cls(
            goal_x=float(context.goal[0]), goal_y=float(context.goal[1]),
            xi=float(apf.xi), eta=float(apf.eta), rho0=float(lidar.range), delta=delta,
            weight=float(params.memory_cell) / dtheta,
            full_circle=bool(lidar.fov_deg >= 360.0),
            cos_half_fov=math.cos(lidar.fov / 2.0),
            holonomic=vehicle.model == "holonomic",
            max_turn=math.radians(vehicle.max_turn_deg),
            cos_reverse=math.cos(math.radians(stuck.reverse_deg)),
            window=int(stuck.window),
            min_progress=stuck.min_progress_fraction * stuck.window * delta,
            goal_tolerance=delta if vehicle.goal_tolerance is None
            else float(vehicle.goal_tolerance),
            horizon=int(params.horizon_steps))


class Imagined(NamedTuple):
    """One rollout.

    Attributes
    ----------
    steps_ahead : int or None
        ``k`` of the imagined stall (1..K), None when there is none.
    path : numpy.ndarray, shape (m, 2)
        The imagined positions in metres, ``path[0] = X(t)``, ``path[k]`` after ``k`` steps,
        up to the stall, the goal or step ``K``.
    """

    steps_ahead: int | None
    path: np.ndarray


@njit(cache=True, nogil=True, error_model="numpy")
def wrap_angle(angle):
    """``angle`` (radians) wrapped into ``(-pi, pi]``: :func:`lmcore.method.vehicle.wrap_angle`
    to the bit for ``|angle| <= 3 pi`` (numba has no ``math.remainder``).

    ``math.remainder(a, 2 pi)`` is ``a - n 2 pi`` with ``n`` the integer nearest
    ``a / 2 pi``; for ``pi < |a| <= 3 pi`` that is ``n = +-1``, and ``a -+ 2 pi`` is exact there
    (Sterbenz: ``2 pi / 2 <= |a| <= 2 * 2 pi``), so the subtraction gives the remainder itself.
    The rollout's angles are differences and sums of two wrapped angles, within ``2 pi``.
    Larger angles are reduced by repeated subtraction (not exact).
    """
    while angle > 3.0 * _PI:
        angle -= _TAU
    while angle < -3.0 * _PI:
        angle += _TAU
    if angle > _PI:
        angle -= _TAU
    elif angle < -_PI:
        angle += _TAU
    return _PI if angle == -_PI else angle


@njit(cache=True, nogil=True, error_model="numpy")
def _move(holonomic, x, y, psi, f_x, f_y, delta, max_turn):
    """One vehicle step from ``F_tot = (f_x, f_y)`` (not zero): the formulas of
    :func:`lmcore.method.vehicle.holonomic_step` and :func:`~lmcore.method.vehicle.unicycle_step`
    (with ``sqrt`` for the norm); returns ``(x, y, psi)`` after the step."""
    if holonomic:
        norm = math.sqrt(f_x * f_x + f_y * f_y)
        # X(t+1) = X(t) + Delta F_tot / |F_tot| (eq. 2); psi(t+1) = theta
        return x + delta * f_x / norm, y + delta * f_y / norm, math.atan2(f_y, f_x)
    theta = math.atan2(f_y, f_x)
    error = wrap_angle(theta - psi)                     # e = wrap(theta - psi(t))
    omega = max(-max_turn, min(max_turn, error))        # clip(e, +-max_turn)
    new_psi = wrap_angle(psi + omega)                   # psi(t+1) = psi(t) + omega
    v = delta * max(0.0, math.cos(error - omega))       # Delta max(0, cos(theta - psi(t+1)))
    return x + v * math.cos(new_psi), y + v * math.sin(new_psi), new_psi


@njit(cache=True, nogil=True, error_model="numpy")
def _force_kernel(px, py, pw, n, x, y, psi, goal_x, goal_y, xi, eta, rho0_sq, inv_rho0,
                  full_circle, cos_half_fov):
    """Imagined ``F_tot`` at ``(x, y)``, heading ``psi``, from the ``n`` points ``(px, py)``
    of weights ``pw`` (see the module docstring); returns ``(F_x, F_y)``."""
    c = math.cos(psi)
    s = math.sin(psi)
    fx = 0.0
    fy = 0.0
    for i in range(n):
        dx = x - px[i]
        dy = y - py[i]
        d2 = dx * dx + dy * dy
        if not (d2 > 0.0 and d2 < rho0_sq):  # squared first: most points are out of range
            continue
        d = math.sqrt(d2)
        # in view: the angle between p - x = -(dx, dy) and the heading is at most fov / 2
        if not full_circle and -(c * dx + s * dy) < cos_half_fov * d:
            continue
        # (w / d) eta (1/d - 1/rho0) / d^2 / d = w eta (1/d - 1/rho0) / d^4, times (dx, dy)
        # below: one division per point
        inv_d = 1.0 / d
        inv_d2 = inv_d * inv_d
        g = (pw[i] * eta) * (inv_d - inv_rho0) * (inv_d2 * inv_d2)
        fx += g * dx
        fy += g * dy
    return xi * (goal_x - x) + fx, xi * (goal_y - y) + fy


@njit(cache=True, nogil=True, error_model="numpy")
def _crop(src_x, src_y, src_w, n, x, y, radius_sq, dst_x, dst_y, dst_w):
    """Copy, in order, the points of ``(src_x, src_y)[:n]`` within ``sqrt(radius_sq)`` of
    ``(x, y)``, and their weights ``src_w``, into ``dst``; returns their count."""
    m = 0
    for i in range(n):
        dx = x - src_x[i]
        dy = y - src_y[i]
        if dx * dx + dy * dy <= radius_sq:
            dst_x[m] = src_x[i]
            dst_y[m] = src_y[i]
            dst_w[m] = src_w[i]
            m += 1
    return m


@njit(cache=True, nogil=True, error_model="numpy")
def _imagine_kernel(points, weights, x, y, psi, past, t, goal_x, goal_y, xi, eta, rho0, delta,
                    full_circle, cos_half_fov, holonomic, max_turn, cos_reverse, window,
                    min_progress, goal_tolerance, horizon, path):
    """The rollout, compiled (:func:`imagine_reference` is the readable version).

    Writes the imagined positions into ``path`` (at least ``horizon + 1`` rows) and returns
    ``(k, m)``: the step of the imagined stall (0 for none) and the number of rows written.
    """
    n = points.shape[0]
    rho0_sq = rho0 * rho0
    inv_rho0 = 1.0 / rho0
    # the memory within reach of the whole rollout, then of each segment (module docstring);
    # the radii have a relative margin for the rounding of the steps' lengths
    all_x = np.empty(n)
    all_y = np.empty(n)
    for i in range(n):
        all_x[i] = points[i, 0]
        all_y[i] = points[i, 1]
    reach = rho0 + horizon * delta * 1.000001
    near_x = np.empty(n)
    near_y = np.empty(n)
    near_w = np.empty(n)
    n_near = _crop(all_x, all_y, weights, n, x, y, reach * reach, near_x, near_y, near_w)
    seg_x = np.empty(n_near)
    seg_y = np.empty(n_near)
    seg_w = np.empty(n_near)
    seg_reach = rho0 + SEGMENT * delta * 1.000001
    seg_reach_sq = seg_reach * seg_reach
    n_seg = _crop(near_x, near_y, near_w, n_near, x, y, seg_reach_sq, seg_x, seg_y, seg_w)
    n_past = past.shape[0]
    first = t - n_past + 1  # the trail index of past[0]

    path[0, 0] = x
    path[0, 1] = y
    fx, fy = _force_kernel(seg_x, seg_y, seg_w, n_seg, x, y, psi, goal_x, goal_y, xi, eta,
                           rho0_sq, inv_rho0, full_circle, cos_half_fov)
    if fx == 0.0 and fy == 0.0:  # it cannot move: stuck where it stands
        path[1, 0] = x
        path[1, 1] = y
        return 1, 2
    for k in range(1, horizon + 1):
        x, y, psi = _move(holonomic, x, y, psi, fx, fy, delta, max_turn)
        path[k, 0] = x
        path[k, 1] = y
        gx = goal_x - x
        gy = goal_y - y
        if math.sqrt(gx * gx + gy * gy) <= goal_tolerance:
            return 0, k + 1
        if k % SEGMENT == 0:
            n_seg = _crop(near_x, near_y, near_w, n_near, x, y, seg_reach_sq, seg_x, seg_y,
                          seg_w)
        prev_x, prev_y = fx, fy
        fx, fy = _force_kernel(seg_x, seg_y, seg_w, n_seg, x, y, psi, goal_x, goal_y, xi,
                               eta, rho0_sq, inv_rho0, full_circle, cos_half_fov)
        norm = math.sqrt(fx * fx + fy * fy)
        if norm == 0.0:
            return k, k + 1
        cos = (fx * prev_x + fy * prev_y) / (norm * math.sqrt(prev_x * prev_x
                                                               + prev_y * prev_y))
        if cos < cos_reverse:
            return k, k + 1
        j = t + k - window  # the trail index W steps back
        if j >= 0:
            if j <= t:
                bx = past[j - first, 0]
                by = past[j - first, 1]
            else:
                bx = path[j - t, 0]
                by = path[j - t, 1]
            ex = x - bx
            ey = y - by
            if math.sqrt(ex * ex + ey * ey) < min_progress:
                return k, k + 1
    return 0, horizon + 1


def _check_past(past, t: int, window: int) -> np.ndarray:
    """The last ``min(t + 1, window)`` rows of ``past`` (the real trail the stall test reads),
    C-contiguous float64; ValueError when ``past`` has fewer."""
    past = np.ascontiguousarray(np.asarray(past, dtype=float).reshape(-1, 2))
    need = max(0, min(t + 1, window))
    if past.shape[0] < need:
        raise ValueError(f"past needs the last min(t + 1, window) = {need} positions, "
                         f"got {past.shape[0]}")
    return past[past.shape[0] - need:]


def _check_weights(weights, n: int, rollout: Rollout) -> np.ndarray:
    """The points' weights as C-contiguous float64, shape (n,): ``rollout.weight`` for each
    when ``weights`` is None; ValueError when they are not ``n`` finite values >= 0."""
    if weights is None:
        return np.full(n, rollout.weight)
    w = np.ascontiguousarray(np.asarray(weights, dtype=float).reshape(-1))
    if w.shape[0] != n:
        raise ValueError(f"weights needs one value per point ({n}), got {w.shape[0]}")
    if not np.all(np.isfinite(w) & (w >= 0.0)):
        raise ValueError("weights must be finite and >= 0 (a point remembered without the "
                         "origin of its scan has none: SeenMemory.add(..., origin=...))")
    return w


def imagine(points: np.ndarray, position, heading: float, past: np.ndarray, t: int,
            rollout: Rollout, out: np.ndarray | None = None, weights=None) -> Imagined:
    """The look-ahead rollout through the compiled kernel: :func:`imagine_reference` to the bit.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        The remembered obstacle points in metres (:attr:`SeenMemory.points`).
    position : array_like, shape (2,)
        The real ``X(t)`` in metres.
    heading : float
        The real ``psi_t`` in radians.
    past : array_like, shape (L, 2)
        The real positions up to ``X(t)`` in metres, ``L >= min(t + 1, W)``.
    t : int
        The real step.
    rollout : Rollout
        Goal, field, sensor, vehicle and stuck parameters, horizon.
    out : numpy.ndarray, shape (at least K + 1, 2), optional
        A buffer for the path (the returned ``path`` is then a view of it: copy to keep).
    weights : array_like, shape (n,), optional
        Each point's weight ``n d`` in ray-metres (:attr:`SeenMemory.weights`); None: every
        point the face-on ``rollout.weight``.

    Returns
    -------
    Imagined
        The step of the imagined stall (None when none within ``K``) and the imagined path.
    """
    points = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
    weights = _check_weights(weights, points.shape[0], rollout)
    past = _check_past(past, t, rollout.window)
    if out is None:
        out = np.empty((rollout.horizon + 1, 2))
    r = rollout
    k, m = _imagine_kernel(points, weights, float(position[0]), float(position[1]),
                           float(heading), past, int(t), r.goal_x, r.goal_y, r.xi, r.eta,
                           r.rho0, r.delta, r.full_circle, r.cos_half_fov, r.holonomic, r.max_turn,
                           r.cos_reverse, r.window, r.min_progress, r.goal_tolerance,
                           r.horizon, out)
    return Imagined(None if k == 0 else int(k), out[:m])


def _force_reference(points, x, y, psi, r: Rollout, weights=None) -> tuple[float, float]:
    """Imagined ``F_tot`` (module docstring) in NumPy: the points in range and in view, their
    terms summed in memory order (NumPy sums the rows of a (k, 2) array one after another).
    ``weights``: one float per point, already checked (:func:`imagine_reference` checks them
    once per rollout); None: the face-on ``r.weight``."""
    w = np.full(points.shape[0], r.weight) if weights is None else weights
    dx = x - points[:, 0]
    dy = y - points[:, 1]
    d2 = dx * dx + dy * dy
    near = (d2 > 0.0) & (d2 < r.rho0 * r.rho0)
    dx, dy, d2, w = dx[near], dy[near], d2[near], w[near]
    d = np.sqrt(d2)
    if not r.full_circle:
        seen = -(math.cos(psi) * dx + math.sin(psi) * dy) >= r.cos_half_fov * d
        dx, dy, d2, d, w = dx[seen], dy[seen], d2[seen], d[seen], w[seen]
    inv_d = 1.0 / d
    inv_d2 = inv_d * inv_d
    # (w / d) eta (1/d - 1/rho0) / d^2 / d = w eta (1/d - 1/rho0) / d^4
    g = (w * r.eta) * (inv_d - 1.0 / r.rho0) * (inv_d2 * inv_d2)
    rep = np.column_stack((g * dx, g * dy)).sum(axis=0)
    return r.xi * (r.goal_x - x) + float(rep[0]), r.xi * (r.goal_y - y) + float(rep[1])


def imagine_reference(points: np.ndarray, position, heading: float, past: np.ndarray, t: int,
                      rollout: Rollout, weights=None) -> Imagined:
    """The look-ahead rollout, readable: ``K`` steps of the robot's own controller on the
    remembered points, watched by the simulator's stuck rule (module docstring).

    Parameters
    ----------
    points : array_like, shape (n, 2)
        The remembered obstacle points in metres (:attr:`SeenMemory.points`).
    position : array_like, shape (2,)
        The real ``X(t)`` in metres.
    heading : float
        The real ``psi_t`` in radians.
    past : array_like, shape (L, 2)
        The real positions ``X(t - L + 1) .. X(t)`` in metres, ``L >= min(t + 1, W)`` (the
        last ``min(t + 1, W)`` are used): the start of the stall test's trail.
    t : int
        The real step (the trail index of ``X(t)``).
    rollout : Rollout
        Goal, field, sensor, vehicle and stuck parameters, horizon.
    weights : array_like, shape (n,), optional
        Each point's weight in ray-metres (:attr:`SeenMemory.weights`); None: every point
        the face-on ``rollout.weight``.

    Returns
    -------
    Imagined
        The step of the imagined stall (None when none within ``K``) and the imagined path.
    """
    r = rollout
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    weights = _check_weights(weights, points.shape[0], r)
    past = _check_past(past, t, r.window)
    move = _python(_move)
    x, y, psi = float(position[0]), float(position[1]), float(heading)
    path = [(x, y)]
    first = t - past.shape[0] + 1
    fx, fy = _force_reference(points, x, y, psi, r, weights)
    if fx == 0.0 and fy == 0.0:
        return Imagined(1, np.array([(x, y), (x, y)]))
    for k in range(1, r.horizon + 1):
        x, y, psi = move(r.holonomic, x, y, psi, fx, fy, r.delta, r.max_turn)
        path.append((x, y))
        if math.sqrt((r.goal_x - x) ** 2 + (r.goal_y - y) ** 2) <= r.goal_tolerance:
            return Imagined(None, np.array(path))  # goal reached in imagination
        prev_x, prev_y = fx, fy
        fx, fy = _force_reference(points, x, y, psi, r, weights)
        norm = math.sqrt(fx * fx + fy * fy)
        stalled = norm == 0.0  # zero force
        if not stalled:  # reversal: the angle between consecutive forces above reverse_deg
            cos = (fx * prev_x + fy * prev_y) / (norm * math.sqrt(prev_x * prev_x
                                                                   + prev_y * prev_y))
            stalled = cos < r.cos_reverse
        j = t + k - r.window  # stall: net displacement over the last W steps of the trail
        if not stalled and j >= 0:
            bx, by = past[j - first] if j <= t else path[j - t]
            stalled = math.sqrt((x - bx) * (x - bx) + (y - by) * (y - by)) < r.min_progress
        if stalled:
            return Imagined(k, np.array(path))
    return Imagined(None, np.array(path))


# ============================================================================================
# The predictor
# ============================================================================================


@dataclass
class LookaheadRecord:
    """The look-ahead at one step.

    Attributes
    ----------
    t : int
        The real step.
    score : float
        ``1 - (k - 1) / K`` for an imagined stall at imagined step ``k``, 0 for none.
    steps_ahead : int or None
        ``k``, None when the imagined robot reached the goal or still moved after ``K`` steps.
    x_lm : numpy.ndarray or None, shape (2,)
        The imagined stall point (the imagined position at step ``k``), metres.
    end : numpy.ndarray, shape (2,)
        The last imagined position, metres.
    path : numpy.ndarray or None, shape (m, 2)
        The imagined positions from the real pose on (only with ``keep_areas``), metres.
    alarm : bool
        Whether the score reached the threshold at this step.
    """

    t: int
    score: float
    steps_ahead: int | None
    x_lm: np.ndarray | None
    end: np.ndarray
    path: np.ndarray | None
    alarm: bool


#: The look-ahead at every step: ~1 ms in NumPy at K = 100, tens of microseconds compiled.
_LOOKAHEAD_WARMUP = Warmup(100)


class LookaheadPredictor:
    """The look-ahead predictor as an observer of the simulator (module docstring).

    Parameters
    ----------
    params : LookaheadParams
        ``horizon_steps``, ``memory_cell``, ``threshold``.
    keep_areas : bool
        Keep the imagined path in every record (for drawing).

    Attributes
    ----------
    alarm : Alarm or None
        The first alarm.
    records : list of LookaheadRecord
        One per observed step.
    context : WorldContext or None
        The episode's context (its goal and parameters are read, never its map).
    memory : SeenMemory
        The points seen so far.
    """

    name = "lookahead"

    def __init__(self, params: LookaheadParams = LookaheadParams(), keep_areas: bool = True):
        self.params = params
        self.keep_areas = keep_areas
        self.alarm: Alarm | None = None
        self.records: list[LookaheadRecord] = []
        self.context: WorldContext | None = None
        self.memory = SeenMemory(params.memory_cell)

    def reset(self, context: WorldContext) -> None:
        """Forget everything and take the world of a new episode."""
        self.context, self.alarm, self.records = context, None, []
        self.rollout = Rollout.from_context(context, self.params)
        self.memory = SeenMemory(self.params.memory_cell)
        self._trail = np.empty((256, 2))  # the real positions observed, X(0) .. X(t)
        self._n_trail = 0
        self._path = np.empty((self.rollout.horizon + 1, 2))

    def observe(self, record: StepRecord) -> Alarm | None:
        """Observe one step; returns the alarm if it fires at this step."""
        reference = _LOOKAHEAD_WARMUP()
        points = record.points
        if (type(points) is not np.ndarray or points.dtype != np.float64
                or not points.flags.c_contiguous or points.ndim != 2):
            points = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
        self.memory.add(points, fast=not reference, origin=record.position)
        if self._n_trail == self._trail.shape[0]:
            self._trail = np.concatenate((self._trail, np.empty_like(self._trail)))
        t = self._n_trail  # the trail index of X(t) (== record.t in the simulator)
        self._trail[t] = record.position
        self._n_trail += 1
        r = self.rollout
        past = self._trail[max(0, t + 1 - r.window):t + 1]
        if reference:
            steps_ahead, path = imagine_reference(self.memory.points, record.position,
                                                  record.heading, past, t, r,
                                                  weights=self.memory.weights)
        else:
            steps_ahead, path = imagine(self.memory.points, record.position, record.heading,
                                        past, t, r, out=self._path,
                                        weights=self.memory.weights)
        score = 0.0 if steps_ahead is None else 1.0 - (steps_ahead - 1) / r.horizon
        x_lm = None if steps_ahead is None else path[steps_ahead].copy()
        alarm = score >= self.params.threshold
        self.records.append(LookaheadRecord(
            t=record.t, score=score, steps_ahead=steps_ahead, x_lm=x_lm, end=path[-1].copy(),
            path=path.copy() if self.keep_areas else None, alarm=alarm))
        if alarm and self.alarm is None:
            self.alarm = Alarm(step=record.t, belief=score, x_lm=x_lm.copy(),
                               steps_remaining=steps_ahead, message=(
                                   f"Look-ahead: the imagined robot stalls {steps_ahead} steps "
                                   f"ahead at ({x_lm[0]:.2f}, {x_lm[1]:.2f}) m (score "
                                   f"{score:.2f} >= {self.params.threshold:.2f})"))
            return self.alarm
        return None


# ============================================================================================
# Cost
# ============================================================================================
