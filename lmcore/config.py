"""Configuration dataclasses shared by the simulator, the predictors and the scenarios.

Every default is the one of ``method.md``; the scenario file's sections map one to one
onto these classes (``apf`` -> :class:`ApfParams`, ``sensor`` -> :class:`Lidar`,
``predictor`` -> :class:`DbfParams`, ``baselines.method1`` -> :class:`Method1Params`,
``baselines.method2`` -> :class:`Method2Params`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

__all__ = [
    "ApfParams",
    "Lidar",
    "StuckParams",
    "DbfParams",
    "Method1Params",
    "Method2Params",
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
        extension); ``False`` gives the paper's literal behaviour.
    area_resolution : float
        Cell size in metres of the raster on which SA, AOI and RA are measured.
    occlusion : bool
        Clip sensing sectors by the rays' ranges (option; the default is the geometric
        footprint).
    """

    gamma: float = 0.85
    parallel_tol_deg: float = 2.0
    recheck_parallel: bool = True
    area_resolution: float = 0.1
    occlusion: bool = False


@dataclass(frozen=True)
class Method1Params:
    """Method I (passage search, Szczepanski et al. 2021), our reconstruction.

    Parameters
    ----------
    beta_deg : float
        Half-width in degrees of the sector around the goal direction that is searched.
    w_pass : float
        Minimum passage width in metres (robot width 0.5 m + 20 %).
    """

    beta_deg: float = 90.0
    w_pass: float = 0.6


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
