"""Method II (Szczepanski et al. 2022), as this project reconstructs it (method.md section 6).

Szczepanski et al. 2022 (*IEEE Access*, "predictive artificial potential field") could not be
read in full; this is the reading the whole project uses, with its parameter exposed as an
option: cast a ray along ``F_tot``; predict a local minimum when its horizon
``lambda_horizon`` is shorter than ``lambda_stagnation / 2``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from lmcore.method.sensor import cast_rays
from lmcore.method.simulator import Alarm, StepRecord, WorldContext

__all__ = ["SCHEMA", "Method2Params", "method2_horizon", "Method2Record", "Method2Predictor"]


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
    return context.scanner.cast(float(position[0]), float(position[1]), direction,
                                       float(rho0))


@dataclass
class Method2Record:
    """Method II at one step: ``horizon`` in metres (``inf`` with no hit), ``predicted``."""

    t: int
    horizon: float
    predicted: bool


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
