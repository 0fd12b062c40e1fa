"""Configuration dataclasses of the robot: its field, sensor, stuck detector and vehicle.

Every default is the one of ``method.md``; the scenario file's sections map one to one
onto these classes (``apf`` -> :class:`ApfParams`, ``sensor`` -> :class:`Lidar`,
``stuck`` -> :class:`StuckParams`, ``vehicle`` -> :class:`VehicleParams`; the table is
:data:`lmcore.scenarios.sections.SECTIONS`). Each predictor's parameters live in its own
module (e.g. :class:`lmcore.predictors.dbf.DbfParams`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

__all__ = [
    "ApfParams",
    "Lidar",
    "StuckParams",
    "VehicleParams",
    "VEHICLE_MODELS",
]


@dataclass(frozen=True)
class ApfParams:
    """Gains and step of the artificial potential field (paper eqs. 1-2).

    Parameters
    ----------
    xi : float
        Attractive gain ``xi`` (1/s in force units per metre; dimensionless here).
    eta : float
        Repulsive gain ``eta`` (force * m^3 per hit point).
    step : float
        Fixed step ``Delta`` the robot moves each time step, in metres.
    """

    xi: float = 1.0
    eta: float = 10.0
    step: float = 0.1


@dataclass(frozen=True)
class Lidar:
    """A 2-D LiDAR centred on the heading (method.md section 2).

    Parameters
    ----------
    fov_deg : float
        Field of view in degrees, in (0, 360].
    n_rays : int
        Number of rays, evenly spaced, both edges included (for a 360 deg field of
        view the duplicate edge is dropped).
    range : float
        Maximum range ``rho0`` in metres; also the repulsion cut-off of eq. 1.
    """

    fov_deg: float = 180.0
    n_rays: int = 181
    range: float = 5.0

    @property
    def rho0(self) -> float:
        """Sensor range ``rho0`` in metres (alias of :attr:`range`)."""
        return self.range

    @property
    def fov(self) -> float:
        """Field of view in radians."""
        return math.radians(self.fov_deg)

    def relative_angles(self) -> np.ndarray:
        """Ray angles relative to the heading.

        Returns
        -------
        numpy.ndarray, shape (n_rays,)
            Angles in radians, from ``-fov/2`` to ``+fov/2`` (counter-clockwise positive).
        """
        half = self.fov / 2.0
        if self.fov_deg >= 360.0:
            return np.linspace(-math.pi, math.pi, self.n_rays, endpoint=False)
        return np.linspace(-half, half, self.n_rays)

    def angles(self, heading: float) -> np.ndarray:
        """Absolute ray angles for a robot with heading ``heading`` (radians).

        Returns
        -------
        numpy.ndarray, shape (n_rays,)
            World-frame angles in radians.
        """
        return heading + self.relative_angles()


@dataclass(frozen=True)
class StuckParams:
    """Ground-truth stuck detector (method.md section 4).

    Parameters
    ----------
    reverse_deg : float
        The episode is stuck when the angle between ``F_tot(t)`` and ``F_tot(t-1)``
        exceeds this many degrees.
    window : int
        ``W``: progress is checked over the last ``window`` steps.
    min_progress_fraction : float
        Stuck when the net displacement over the window is below
        ``min_progress_fraction * window * Delta`` (default 1/5).
    """

    reverse_deg: float = 150.0
    window: int = 20
    min_progress_fraction: float = 0.2


#: The motion models of :class:`VehicleParams`.
VEHICLE_MODELS = ("holonomic", "unicycle")


@dataclass(frozen=True)
class VehicleParams:
    """How ``F_tot`` moves the vehicle (method.md section 1; :mod:`lmcore.method.vehicle`).

    Parameters
    ----------
    model : str
        ``"holonomic"``: a point that steps ``Delta`` along ``F_tot`` (paper eq. 2), its
        heading the direction of the last move. ``"unicycle"``: a differential-drive
        vehicle with a heading state ``psi`` that turns towards ``F_tot`` by at most
        ``max_turn_deg`` a step and drives forward along its heading.
    max_turn_deg : float
        Largest heading change per step of the unicycle, in degrees, in (0, 180]
        (unused by the holonomic model).
    goal_tolerance : float or None
        The episode ends with ``goal`` when the robot is this close to the goal, in
        metres; ``None`` (the default) means one step ``Delta``.
    """

    model: str = "holonomic"
    max_turn_deg: float = 30.0
    goal_tolerance: float | None = None
