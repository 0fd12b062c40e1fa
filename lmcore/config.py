"""Configuration dataclasses shared by the simulator, the predictors and the scenarios.

Every default is the one of ``method.md``; the scenario file's sections map one to one
onto these classes (``apf`` -> :class:`ApfParams`, ``sensor`` -> :class:`Lidar`,
``predictor`` -> :class:`DbfParams`, ``baselines.method1`` -> :class:`Method1Params`,
``baselines.method2`` -> :class:`Method2Params`, ``vehicle`` -> :class:`VehicleParams`).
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
    "VehicleParams",
    "VEHICLE_MODELS",
    "MAX_AREA_CELLS",
    "sector_resolution",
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
