"""Method II (Szczepanski et al. 2022), as this project reconstructs it (method.md section 6).

Szczepanski et al. 2022 (*IEEE Access*, "predictive artificial potential field") could not be
read in full; this is the reading the whole project uses, with its parameter exposed as an
option: the horizon ``lambda_horizon`` is the range the LiDAR returned along ``F_tot``; predict
a local minimum when it is shorter than ``lambda_stagnation / 2``.

**Only what the sensor returned.** The horizon is read off the current scan
(:func:`scan_range_along`: the ray nearest in angle to ``F_tot``, "no return" outside the field
of view), never cast on the map: a ray along ``F_tot`` cast on the true map would see
obstacles between the LiDAR's rays and behind the robot that the robot has never sensed
(tests/test_leakage.py).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from lmcore.fastpath import Warmup, njit
from lmcore.method.simulator import Alarm, StepRecord, WorldContext

__all__ = ["SCHEMA", "Method2Params", "ray_half_spacing", "scan_range_along",
           "scan_range_along_fast", "method2_scan_horizon", "Method2Record",
           "Method2Predictor"]

_TAU = 2.0 * math.pi


#: The JSON Schema of this predictor's section of a scenario file (``baselines.method2``); bounds that
#: are stated limits name them (``x-limit``, :mod:`lmcore.scenarios.limits`).
SCHEMA = {
    "description": "Method II (horizon along F_tot), our reconstruction.",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "lambda_stagnation": {
            "description": "lambda_stagnation in metres; null means the sensor range.",
            "type": ["number", "null"], "exclusiveMinimum": 0, "maximum": 1e6,
            "x-limit": {"maximum": "MAX_COORDINATE"}},
    },
}


@dataclass(frozen=True)
class Method2Params:
    """Method II (horizon along ``F_tot``, Szczepanski et al. 2022), our reconstruction.

    Parameters
    ----------
    lambda_stagnation : float or None
        ``lambda_stagnation`` in metres; ``None`` means the sensor range ``rho0``.
        A local minimum is predicted when ``lambda_horizon < lambda_stagnation / 2``.
    """

    lambda_stagnation: float | None = None


def ray_half_spacing(lidar) -> float:
    """Half the angle between two neighbouring rays of ``lidar``, in radians.

    Parameters
    ----------
    lidar : Lidar
        Field of view and ray count (:class:`lmcore.config.Lidar`).

    Returns
    -------
    float
        ``fov / (n_rays - 1) / 2`` below 360 degrees, ``pi / n_rays`` for a full circle
        (whose rays are ``2 pi / n_rays`` apart, the last and the first included), and 0 for a
        single ray below 360 degrees (it stands for its own direction only).
    """
    n = int(lidar.n_rays)
    if lidar.fov_deg >= 360.0:
        return math.pi / n
    return 0.0 if n < 2 else lidar.fov / (n - 1) / 2.0


def scan_range_along(angles: np.ndarray, ranges: np.ndarray, direction: float, lidar) -> float:
    """What one scan says about the free distance along ``direction``: the range of the ray
    nearest to it in angle, or "no return" when ``direction`` is outside the field of view.

    The readable version (NumPy); the predictors call :func:`scan_range_along_fast`, the same
    value to the bit. Only the scan is read, never the map, so the answer is what the robot
    sensed.

    Each ray stands for the directions within half a ray spacing of it (the sensor's angular
    resolution): the answer is one real return, the one measured closest to ``direction``,
    and is off by at most half a spacing in angle. (The smaller range of the two rays either
    side would be a bound instead of a measurement, and would shorten the horizon whenever a
    neighbouring ray meets an obstacle the direction itself clears.) A direction more than
    half a spacing outside the outermost rays is outside the field of view: nothing was seen
    there, so the answer is ``inf``, as for a ray without a return. A full circle has no
    outside. On an exact tie between two rays the first in scan order (clockwise-most) counts.

    Parameters
    ----------
    angles : numpy.ndarray, shape (n_rays,)
        World-frame ray angles of the scan in radians (``StepRecord.angles``).
    ranges : numpy.ndarray, shape (n_rays,)
        Their ranges in metres, ``inf`` for no return (``StepRecord.ranges``).
    direction : float
        World-frame direction in radians (any real number; wrapped here).
    lidar : Lidar
        The sensor that made the scan (its field of view and ray count give the spacing,
        :func:`ray_half_spacing`).

    Returns
    -------
    float
        The range in metres; ``inf`` with no return along the nearest ray, or outside the
        field of view, or for an empty scan.
    """
    angles = np.asarray(angles, dtype=float)
    if angles.size == 0:
        return math.inf
    # angle between each ray and the direction, wrapped to [0, pi]
    off = np.abs(np.remainder(angles - direction + math.pi, _TAU) - math.pi)
    nearest = int(np.argmin(off))
    if lidar.fov_deg < 360.0 and off[nearest] > ray_half_spacing(lidar):
        return math.inf  # outside the field of view: nothing seen there
    return float(np.asarray(ranges, dtype=float)[nearest])


@njit(cache=True, nogil=True)
def _nearest_ray_kernel(angles, direction):  # pragma: no cover - compiled
    """``(i, off)``: the index of the first ray with the least ``off``, the wrapped angle
    between ray and ``direction`` (radians), and that ``off``: :func:`scan_range_along`'s
    ``argmin``, in one pass with the same float operations."""
    best, best_off = -1, math.inf
    for i in range(angles.size):
        off = abs((angles[i] - direction + math.pi) % _TAU - math.pi)
        if off != off:  # NaN: argmin takes the first NaN
            return i, off
        if off < best_off:
            best, best_off = i, off
    return best, best_off


#: Method II at every step: ~11 us in NumPy, ~1 us compiled.
_SCAN_RANGE_WARMUP = Warmup(500)


def scan_range_along_fast(angles, ranges, direction, lidar) -> float:
    """:func:`scan_range_along` through :func:`_nearest_ray_kernel`: the same value to the
    bit (tests/test_leakage.py), ~1 us instead of ~11 us; :func:`scan_range_along` itself
    while warming up (see :class:`lmcore.fastpath.Warmup`). Method II and the DBF's search
    limit call it. Same parameters and return value as :func:`scan_range_along`."""
    if _SCAN_RANGE_WARMUP():
        return scan_range_along(angles, ranges, direction, lidar)
    angles = np.asarray(angles, dtype=float)
    if angles.size == 0:
        return math.inf
    nearest, off = _nearest_ray_kernel(angles, float(direction))
    if lidar.fov_deg < 360.0 and off > ray_half_spacing(lidar):
        return math.inf
    return float(ranges[nearest])


def method2_scan_horizon(angles: np.ndarray, ranges: np.ndarray, f_tot: np.ndarray,
                         lidar) -> float:
    """Method II's horizon ``lambda_horizon``: what the scan returned along ``F_tot``.

    Parameters
    ----------
    angles : numpy.ndarray, shape (n_rays,)
        World-frame ray angles of the current scan in radians (``StepRecord.angles``).
    ranges : numpy.ndarray, shape (n_rays,)
        Their ranges in metres, ``inf`` for no return (``StepRecord.ranges``).
    f_tot : numpy.ndarray, shape (2,)
        Total force; only its direction is used (``atan2(0, 0) = 0`` for a zero force).
    lidar : Lidar
        The sensor (field of view, ray count).

    Returns
    -------
    float
        ``lambda_horizon`` in metres: :func:`scan_range_along` in the direction of
        ``F_tot``, ``inf`` with no return there or outside the field of view.
    """
    direction = math.atan2(f_tot[1], f_tot[0])
    return scan_range_along(angles, ranges, direction, lidar)


@dataclass
class Method2Record:
    """Method II at one step: ``horizon`` in metres (``inf`` when the scan has no return
    along ``F_tot``, or ``F_tot`` points outside the field of view), ``predicted``."""

    t: int
    horizon: float
    predicted: bool


class Method2Predictor:
    """Method II (horizon along ``F_tot``) as an observer of the simulator; a reconstruction.

    It reads only the step records (the current scan and ``F_tot``) and the sensor's
    parameters from the :class:`WorldContext`, never its map.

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
        # method2_scan_horizon: the current scan's return along F_tot (never the map)
        horizon = scan_range_along_fast(record.angles, record.ranges,
                                         math.atan2(record.f_tot[1], record.f_tot[0]),
                                         self.context.lidar)
        predicted = horizon < self.lambda_stagnation / 2.0
        self.records.append(Method2Record(record.t, horizon, predicted))
        if predicted and self.alarm is None:
            self.alarm = Alarm(step=record.t, message=(
                f"Method II: horizon {horizon:.2f} m along F_tot is under "
                f"lambda_stagnation/2 = {self.lambda_stagnation / 2.0:.2f} m"))
            return self.alarm
        return None
