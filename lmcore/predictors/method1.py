"""Method I (Szczepanski et al. 2021), as this project reconstructs it (method.md section 6).

Szczepanski et al. 2021 (*Energies* 14:6642, "APF supported by augmented reality") could not
be read in full; this is the reading the whole project uses, with its parameters exposed as
options. Look for a passage in the scan near the goal direction; predict a local minimum
when the sector holds a hit and no gap is wide enough for the robot. The rays of the sector
are taken in the order of their angle to the goal direction, so a sector that straddles the
scan's seam (a 360-degree LiDAR, whose first and last rays are neighbours) joins neighbours,
never rays half a turn apart.

**A departure from Szczepanski et al.** (option ``edge_runs``, on by default): besides the
gaps between neighbouring hits, the no-return runs at the two edges of the sector count as
gaps, measured as the chord ``2 r sin(dphi / 2)`` at the outermost hit. Their passages lie
between two obstacles; ours also open on a side where the scan sees nothing, which is why
Method I stays silent in front of the paper's wall (its ends fall out of the sector).
``edge_runs: false`` is the stricter reading: only gaps between neighbouring hits.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from lmcore.fastpath import Warmup, njit
from lmcore.method.simulator import Alarm, StepRecord, WorldContext

__all__ = ["SCHEMA", "Method1Params", "passage_gaps", "method1_predicts", "Method1Record",
           "Method1Predictor"]


#: The JSON Schema of this predictor's section of a scenario file (``baselines.method1``); bounds that
#: are stated limits name them (``x-limit``, :mod:`lmcore.scenarios.limits`).
SCHEMA = {
    "description": "Method I (passage search), our reconstruction.",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "beta_deg": {"description": "Half-width in degrees of the searched sector.",
                     "type": "number", "exclusiveMinimum": 0, "maximum": 180},
        "w_pass": {"description": "Minimum passage width in metres.", "type": "number",
                   "exclusiveMinimum": 0, "maximum": 1e6,
                   "x-limit": {"maximum": "MAX_COORDINATE"}},
        "edge_runs": {"description": "Count the no-return runs at the sector's edges as gaps "
                                     "(our reading; false: only gaps between hits).",
                      "type": "boolean"},
    },
}


@dataclass(frozen=True)
class Method1Params:
    """Method I (passage search, Szczepanski et al. 2021), our reconstruction.

    Parameters
    ----------
    beta_deg : float
        Half-width in degrees of the sector around the goal direction that is searched.
    w_pass : float
        Minimum passage width in metres (robot width 0.5 m + 20 %).
    edge_runs : bool
        Count the no-return runs at the two edges of the sector as gaps (chords at the
        outermost hits): our reading, a departure from Szczepanski et al., whose passages
        lie between two obstacles. ``False`` is the stricter reading: only gaps between
        angularly adjacent hits count.
    """

    beta_deg: float = 90.0
    w_pass: float = 0.6
    edge_runs: bool = True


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


@dataclass
class Method1Record:
    """Method I at one step: ``widest_gap`` in metres (``nan`` with no hit), ``predicted``."""

    t: int
    widest_gap: float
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
