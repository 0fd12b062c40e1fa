"""The two comparison methods of the paper, as this project reconstructs them (method.md section 6).

Neither source paper could be read in full; these are the readings the whole project uses,
with their parameters exposed as options:

* **Method I** (Szczepanski et al. 2021, *Energies* 14:6642, "APF supported by augmented
  reality"): look for a passage in the scan near the goal direction; predict a local minimum
  when the sector holds a hit and no gap is wide enough for the robot.
* **Method II** (Szczepanski et al. 2022, *IEEE Access*, "predictive artificial potential
  field"): cast a ray along ``F_tot``; predict a local minimum when its horizon
  ``lambda_horizon`` is shorter than ``lambda_stagnation / 2``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .config import Method1Params, Method2Params
from .fastpath import Warmup, njit
from .sensor import cast_rays
from .simulator import Alarm, StepRecord, WorldContext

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
) -> tuple[np.ndarray, int]:
    """Gaps between obstacles seen within ``+-beta`` of the goal direction (Method I).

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

    Returns
    -------
    gaps : numpy.ndarray, shape (g,)
        In metres: the distances between angularly adjacent hit points, then the two edge
        chords ``2 r sin(dphi/2)`` of the open angular runs between the outermost hits and
        the sector's edges (``r`` the outermost hit's range). Empty when there is no hit.
    n_hits : int
        Number of hits in the sector.
    """
    in_sector = np.abs(_wrap(np.asarray(angles) - goal_direction)) <= beta + 1e-12
    sector_angles = np.asarray(angles)[in_sector]
    sector_ranges = np.asarray(ranges)[in_sector]
    hit = np.isfinite(sector_ranges)
    n_hits = int(np.count_nonzero(hit))
    if n_hits == 0:
        return np.zeros(0), 0
    phi = sector_angles[hit]
    r = sector_ranges[hit]
    px = position[0] + r * np.cos(phi)
    py = position[1] + r * np.sin(phi)
    between = np.hypot(np.diff(px), np.diff(py))
    # the open runs at the two edges of the sector, measured as chords at the outermost hits
    dphi_first = phi[0] - sector_angles[0]
    dphi_last = sector_angles[-1] - phi[-1]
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
                                math.radians(params.beta_deg))
    if n_hits == 0:
        return False, float("nan")
    widest = float(gaps.max())
    return widest < params.w_pass, widest


# Fast path of method1_predicts (numba): passage_gaps costs ~25 us of NumPy calls on one
# scan, this loop ~1 us. The same gaps with the same arithmetic (so the same widest gap to
# the bit, tests/test_fast_paths.py); only their maximum is kept.


@njit(cache=True, nogil=True, error_model="numpy")
def _widest_gap_kernel(x, y, angles, ranges, goal_direction, beta):
    """``(widest gap, n_hits)`` of :func:`passage_gaps` (``nan`` when no hit)."""
    two_pi = 2.0 * math.pi
    limit = beta + 1e-12
    n_hits = 0
    widest = -np.inf
    in_sector = 0  # rays in the sector so far
    sector_first = sector_last = 0.0  # angles of the first and last ray in the sector
    first_phi = first_r = last_phi = last_r = 0.0  # the outermost hits
    prev_x = prev_y = 0.0
    for i in range(angles.shape[0]):
        phi = angles[i]
        # _wrap(phi - goal_direction): Python's % on floats is NumPy's np.mod; it leaves a
        # value in [0, 2 pi) as it is, so only the others need the (slow) division
        shifted = phi - goal_direction + math.pi
        if not 0.0 <= shifted < two_pi:
            shifted = shifted % two_pi
        if not abs(shifted - math.pi) <= limit:
            continue
        if in_sector == 0:
            sector_first = phi
        sector_last = phi
        in_sector += 1
        r = ranges[i]
        if not math.isfinite(r):
            continue
        px = x + r * math.cos(phi)
        py = y + r * math.sin(phi)
        if n_hits == 0:
            first_phi, first_r = phi, r
        else:  # the gap to the angularly previous hit
            widest = max(widest, math.hypot(px - prev_x, py - prev_y))
        prev_x, prev_y = px, py
        last_phi, last_r = phi, r
        n_hits += 1
    if n_hits == 0:
        return np.nan, 0
    # the open runs at the two edges of the sector, chords at the outermost hits
    widest = max(widest, 2.0 * first_r * math.sin((first_phi - sector_first) / 2.0))
    widest = max(widest, 2.0 * last_r * math.sin((sector_last - last_phi) / 2.0))
    return widest, n_hits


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
                                        math.radians(params.beta_deg))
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
