"""The two comparison methods of the paper, as this project reconstructs them (method.md section 6).

Neither source paper could be read in full; these are the readings the whole project uses,
with their parameters exposed as options:

* **Method I** (Szczepanski et al. 2021, *Energies* 14:6642, "APF supported by augmented
  reality"): look for a passage in the scan near the goal direction; predict a local minimum
  when the sector holds a hit and no gap is wide enough for the robot. The rays of the
  sector are taken in the order of their angle to the goal direction, so a sector that
  straddles the scan's seam (a 360-degree LiDAR, whose first and last rays are neighbours)
  joins neighbours, never rays half a turn apart.

  **A departure from Szczepanski et al.** (option ``edge_runs``, on by default): besides the
  gaps between neighbouring hits, the no-return runs at the two edges of the sector count as
  gaps, measured as the chord ``2 r sin(dphi / 2)`` at the outermost hit. Their passages lie
  between two obstacles; ours also open on a side where the scan sees nothing, which is why
  Method I stays silent in front of the paper's wall (its ends fall out of the sector).
  ``edge_runs: false`` is the stricter reading: only gaps between neighbouring hits.
* **Method II** (Szczepanski et al. 2022, *IEEE Access*, "predictive artificial potential
  field"): cast a ray along ``F_tot``; predict a local minimum when its horizon
  ``lambda_horizon`` is shorter than ``lambda_stagnation / 2``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from lmcore.config import Method1Params, Method2Params
from lmcore.fastpath import Warmup, njit
from lmcore.method.sensor import cast_rays
from lmcore.method.simulator import Alarm, StepRecord, WorldContext

__all__ = [
    "passage_gaps",
    "method1_predicts",
    "method2_horizon",
    "Method1Record",
    "Method2Record",
    "Method1Predictor",
    "Method2Predictor",
]


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return np.mod(np.asarray(angle) + math.pi, 2.0 * math.pi) - math.pi


def passage_gaps(
    position: np.ndarray,
    angles: np.ndarray,
    ranges: np.ndarray,
    goal_direction: float,
    beta: float,
    edge_runs: bool = True,
) -> tuple[np.ndarray, int]:
    """Gaps between obstacles seen within ``+-beta`` of the goal direction (Method I).

    The rays in the sector are ordered by their angle relative to the goal direction,
    wrapped into ``[-pi, pi)``: angular neighbours, also across the seam of a full-circle
    scan.

    Parameters
    ----------
    position : numpy.ndarray, shape (2,)
        Robot position in metres.
    angles : numpy.ndarray, shape (n_rays,)
        World-frame ray angles in radians, increasing.
    ranges : numpy.ndarray, shape (n_rays,)
        Ray ranges in metres, ``inf`` for no return.
    goal_direction : float
        Direction from the robot to the goal in radians.
    beta : float
        Half-width of the searched sector in radians.
    edge_runs : bool
        Append the two edge chords (our reading; see the module docstring).

    Returns
    -------
    gaps : numpy.ndarray, shape (g,)
        In metres: the distances between angularly adjacent hit points, then (with
        ``edge_runs``) the two edge chords ``2 r sin(dphi/2)`` of the open angular runs
        between the outermost hits and the sector's edges (``r`` the outermost hit's
        range). Empty when there is no hit.
    n_hits : int
        Number of hits in the sector.
    """
    angles = np.asarray(angles)
    rel_all = _wrap(angles - goal_direction)
    in_sector = np.abs(rel_all) <= beta + 1e-12
    order = np.argsort(rel_all[in_sector], kind="stable")  # angular neighbours, seam or not
    sector_angles = angles[in_sector][order]
    sector_rel = rel_all[in_sector][order]
    sector_ranges = np.asarray(ranges)[in_sector][order]
    hit = np.isfinite(sector_ranges)
    n_hits = int(np.count_nonzero(hit))
    if n_hits == 0:
        return np.zeros(0), 0
    phi = sector_angles[hit]
    r = sector_ranges[hit]
    px = position[0] + r * np.cos(phi)
    py = position[1] + r * np.sin(phi)
    between = np.hypot(np.diff(px), np.diff(py))
    if not edge_runs:
        return between, n_hits
    # the open runs at the two edges of the sector, measured as chords at the outermost hits
    rel = sector_rel[hit]
    dphi_first = rel[0] - sector_rel[0]
    dphi_last = sector_rel[-1] - rel[-1]
    edges = np.array([2.0 * r[0] * math.sin(dphi_first / 2.0),
                      2.0 * r[-1] * math.sin(dphi_last / 2.0)])
    return np.concatenate([between, edges]), n_hits


def method1_predicts(
    position: np.ndarray,
    angles: np.ndarray,
    ranges: np.ndarray,
    goal: np.ndarray,
    params: Method1Params = Method1Params(),
) -> tuple[bool, float]:
    """Method I: a local minimum when the goal sector holds a hit and no passage.

    Parameters
    ----------
    position, goal : numpy.ndarray, shape (2,)
        Robot and goal positions in metres.
    angles, ranges : numpy.ndarray, shape (n_rays,)
        The scan (radians, metres).
    params : Method1Params
        ``beta_deg`` and the passage width ``w_pass`` (metres).

    Returns
    -------
    predicted : bool
        Whether Method I predicts a local minimum.
    widest_gap : float
        The widest gap in metres (``nan`` when the sector holds no hit).
    """
    goal_direction = math.atan2(goal[1] - position[1], goal[0] - position[0])
    gaps, n_hits = passage_gaps(position, angles, ranges, goal_direction,
                                math.radians(params.beta_deg), params.edge_runs)
    if n_hits == 0:
        return False, float("nan")
    widest = float(gaps.max()) if gaps.size else 0.0  # a single hit and no edge runs
    return widest < params.w_pass, widest


# Fast path of method1_predicts (numba): passage_gaps costs ~25 us of NumPy calls on one
# scan, this loop ~1 us. The same gaps with the same arithmetic (so the same widest gap to
# the bit, tests/test_fast_paths.py); only their maximum is kept.


@njit(cache=True, nogil=True, error_model="numpy")
def _widest_gap_kernel(x, y, angles, ranges, goal_direction, beta, edge_runs):
    """``(widest gap, n_hits)`` of :func:`passage_gaps` (``nan`` when no hit).

    The rays' angles increase over less than a full turn, so their angles relative to the
    goal direction, wrapped, increase but for at most one drop of 2 pi: walking the rays
    from the one after that drop, round to it, visits them in passage_gaps' sorted order.
    """
    two_pi = 2.0 * math.pi
    limit = beta + 1e-12
    n = angles.shape[0]
    rel = np.empty(n)
    start = 0
    for i in range(n):
        # _wrap(phi - goal_direction): Python's % on floats is NumPy's np.mod; it leaves a
        # value in [0, 2 pi) as it is, so only the others need the (slow) division
        shifted = angles[i] - goal_direction + math.pi
        if not 0.0 <= shifted < two_pi:
            shifted = shifted % two_pi
        rel[i] = shifted - math.pi
        if i > 0 and rel[i] < rel[i - 1]:
            start = i  # the wrap: the sorted order starts here
    n_hits = 0
    widest = -np.inf
    in_sector = 0  # rays in the sector so far
    sector_first = sector_last = 0.0  # relative angles of the first and last ray in it
    first_rel = first_r = last_rel = last_r = 0.0  # the outermost hits
    prev_x = prev_y = 0.0
    for k in range(n):
        i = (start + k) % n
        if not abs(rel[i]) <= limit:
            continue
        if in_sector == 0:
            sector_first = rel[i]
        sector_last = rel[i]
        in_sector += 1
        r = ranges[i]
        if not math.isfinite(r):
            continue
        phi = angles[i]
        px = x + r * math.cos(phi)
        py = y + r * math.sin(phi)
        if n_hits == 0:
            first_rel, first_r = rel[i], r
        else:  # the gap to the angularly previous hit
            widest = max(widest, math.hypot(px - prev_x, py - prev_y))
        prev_x, prev_y = px, py
        last_rel, last_r = rel[i], r
        n_hits += 1
    if n_hits == 0:
        return np.nan, 0
    if edge_runs:  # the open runs at the two edges of the sector, chords at the outermost hits
        widest = max(widest, 2.0 * first_r * math.sin((first_rel - sector_first) / 2.0))
        widest = max(widest, 2.0 * last_r * math.sin((sector_last - last_rel) / 2.0))
    return max(widest, 0.0), n_hits


#: Method I at every step: ~25 us in NumPy, ~2 us compiled, ~0.2 s to compile.
_METHOD1_WARMUP = Warmup(500)


def _method1_predicts_fast(position, angles, ranges, goal, params=Method1Params()):
    """:func:`method1_predicts` through :func:`_widest_gap_kernel` (same result); itself
    while warming up (see :class:`lmcore.fastpath.Warmup`)."""
    if _METHOD1_WARMUP():
        return method1_predicts(position, angles, ranges, goal, params)
    goal_direction = math.atan2(goal[1] - position[1], goal[0] - position[0])
    widest, n_hits = _widest_gap_kernel(float(position[0]), float(position[1]),
                                        np.asarray(angles, dtype=float),
                                        np.asarray(ranges, dtype=float), goal_direction,
                                        math.radians(params.beta_deg), params.edge_runs)
    if n_hits == 0:
        return False, float("nan")
    return widest < params.w_pass, widest


def method2_horizon(grid, position: np.ndarray, f_tot: np.ndarray, rho0: float) -> float:
    """Method II's horizon: the range of a ray cast from the robot along ``F_tot``.

    Parameters
    ----------
    grid : OccupancyGrid
        The world (the same ray caster as the LiDAR).
    position : numpy.ndarray, shape (2,)
        Robot position in metres.
    f_tot : numpy.ndarray, shape (2,)
        Total force; only its direction is used.
    rho0 : float
        Sensor range in metres.

    Returns
    -------
    float
        ``lambda_horizon`` in metres, ``inf`` when nothing is hit within ``rho0``.
    """
    direction = math.atan2(f_tot[1], f_tot[0])
    return float(cast_rays(grid, position, np.array([direction]), rho0)[0])


def _method2_horizon_fast(context, position, f_tot, rho0) -> float:
    """:func:`method2_horizon` on the episode's prepared grid (one compiled scalar call, the
    same range); ``context`` is the predictor's :class:`WorldContext`."""
    direction = math.atan2(f_tot[1], f_tot[0])
    return context._prepared_grid.cast(float(position[0]), float(position[1]), direction,
                                       float(rho0))


@dataclass
class Method1Record:
    """Method I at one step: ``widest_gap`` in metres (``nan`` with no hit), ``predicted``."""

    t: int
    widest_gap: float
    predicted: bool


@dataclass
class Method2Record:
    """Method II at one step: ``horizon`` in metres (``inf`` with no hit), ``predicted``."""

    t: int
    horizon: float
    predicted: bool


class Method1Predictor:
    """Method I (passage search) as an observer of the simulator; a reconstruction.

    Parameters
    ----------
    params : Method1Params
    """

    name = "method1"

    def __init__(self, params: Method1Params = Method1Params()):
        self.params = params
        self.alarm: Alarm | None = None
        self.records: list[Method1Record] = []
        self.context: WorldContext | None = None

    def reset(self, context: WorldContext) -> None:
        """Forget everything and take the world of a new episode."""
        self.context, self.alarm, self.records = context, None, []

    def observe(self, record: StepRecord) -> Alarm | None:
        """Observe one step; returns the alarm if it fires at this step."""
        predicted, widest = _method1_predicts_fast(record.position, record.angles,
                                                   record.ranges, self.context.goal, self.params)
        self.records.append(Method1Record(record.t, widest, predicted))
        if predicted and self.alarm is None:
            self.alarm = Alarm(step=record.t, message=(
                f"Method I: no passage of {self.params.w_pass:.2f} m towards the goal "
                f"(widest gap {widest:.2f} m)"))
            return self.alarm
        return None


class Method2Predictor:
    """Method II (horizon along ``F_tot``) as an observer of the simulator; a reconstruction.

    Parameters
    ----------
    params : Method2Params
        ``lambda_stagnation`` (``None``: the sensor range).
    """

    name = "method2"

    def __init__(self, params: Method2Params = Method2Params()):
        self.params = params
        self.alarm: Alarm | None = None
        self.records: list[Method2Record] = []
        self.context: WorldContext | None = None

    def reset(self, context: WorldContext) -> None:
        """Forget everything and take the world of a new episode."""
        self.context, self.alarm, self.records = context, None, []

    @property
    def lambda_stagnation(self) -> float:
        """``lambda_stagnation`` in metres."""
        lam = self.params.lambda_stagnation
        return self.context.lidar.range if lam is None else lam

    def observe(self, record: StepRecord) -> Alarm | None:
        """Observe one step; returns the alarm if it fires at this step."""
        horizon = _method2_horizon_fast(self.context, record.position, record.f_tot,
                                        self.context.lidar.range)  # method2_horizon
        predicted = horizon < self.lambda_stagnation / 2.0
        self.records.append(Method2Record(record.t, horizon, predicted))
        if predicted and self.alarm is None:
            self.alarm = Alarm(step=record.t, message=(
                f"Method II: horizon {horizon:.2f} m along F_tot is under "
                f"lambda_stagnation/2 = {self.lambda_stagnation / 2.0:.2f} m"))
            return self.alarm
        return None
