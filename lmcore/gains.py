"""Gains that fit the map: the rule for ``eta`` and the warning when repulsion dominates.

The repulsive force of eq. 1 sums over every hit point of the scan, so the same ``eta``
that balances a 40 m outdoor scene with an 8 m LiDAR pins a robot to the spot in a 2 m
indoor corridor, where 181 hit points lie within a metre. The rule here picks ``eta``
from what the robot meets where it starts:

    c = clearance at the start (the shortest of 360 rays, 1 deg apart, within rho0),
        clipped to [rho0 / 4, rho0 / 2]
    W(c) = sum over the rays k with |phi_k| < 90 deg and r_k = c / cos(phi_k) < rho0 of
           (1 / r_k - 1 / rho0) / r_k^2 * cos(phi_k)
    eta = xi * rho0 / W(c)

``W(c)`` is eq. 1's repulsion per unit ``eta`` of a straight wall faced squarely at distance
``c``, summed over the sensor's own rays (``phi_k`` their angles from the heading); so the
rule says: *a wall faced at the start's clearance pushes back as hard as a goal one sensor
range away pulls* (``xi * rho0``, eq. 1's attraction at ``rho0``). The clearance is the
map's scale where the robot starts (half a corridor's width, the distance to the nearest
shelf); the clip keeps a start against a wall or in the open from giving an extreme gain.
The bundled office map (a 3 m LiDAR with 181 rays, the start 0.5 m from the corridor's
wall, so ``c`` = 0.75 m) gives ``eta`` = 0.026, beside the 0.1 its scenario sets by hand:
the robot drives into the alcove either way.

``lmcore.scenario`` uses the rule for a ROS map scenario that leaves ``apf.eta`` out
(scenarios on a blank map keep method.md's default, 10).
"""

from __future__ import annotations

import math

import numpy as np

from .config import Lidar
from .sensor import cast_rays

__all__ = ["wall_push", "start_clearance", "eta_for_map", "moving_away_warning"]

#: Rays of the clearance scan: 360, 1 deg apart.
CLEARANCE_RAYS = 360

#: Steps after which the warning checks whether the robot got any closer to the goal.
WARNING_STEPS = 5


def wall_push(clearance: float, lidar: Lidar) -> float:
    """``W(c)``: eq. 1's repulsion per unit ``eta`` from a wall faced squarely at ``c`` metres.

    Parameters
    ----------
    clearance : float
        Distance ``c`` in metres from the robot to the wall, ``0 < c < rho0``.
    lidar : Lidar
        Its ray angles (relative to the heading, which faces the wall) and ``rho0``.

    Returns
    -------
    float
        ``sum_k (1/r_k - 1/rho0) / r_k^2 * cos(phi_k)`` over the rays that hit the wall
        within ``rho0`` (``r_k = c / cos(phi_k)``), in 1/m^2 (force per unit ``eta``).
    """
    rho0 = lidar.rho0
    phi = lidar.relative_angles()
    cos_phi = np.cos(phi)
    ahead = cos_phi > 1e-12
    r = clearance / cos_phi[ahead]
    near = r < rho0
    # eq. 1 per hit point: (1/d - 1/rho0) / d^2 along (X - p)/d; its part along the normal is cos(phi).
    return float(np.sum((1.0 / r[near] - 1.0 / rho0) / r[near] ** 2 * cos_phi[ahead][near]))


def start_clearance(grid, start, rho0: float) -> float:
    """Distance in metres from ``start`` to the nearest occupied cell, at most ``rho0``.

    Parameters
    ----------
    grid : OccupancyGrid
        The map the robot drives in (``occupied`` only).
    start : array_like, shape (2,)
        Start ``(x, y)`` in metres.
    rho0 : float
        Sensor range in metres.

    Returns
    -------
    float
        The shortest of :data:`CLEARANCE_RAYS` rays (``rho0`` when none hits).
    """
    angles = np.arange(CLEARANCE_RAYS) * (2.0 * math.pi / CLEARANCE_RAYS)
    ranges = cast_rays(grid, np.asarray(start, dtype=float), angles, rho0)
    return float(min(np.min(ranges), rho0))


def eta_for_map(grid, start, lidar: Lidar, xi: float) -> tuple[float, float]:
    """The rule's ``eta`` (module docstring) for a robot starting at ``start``.

    Parameters
    ----------
    grid : OccupancyGrid
    start : array_like, shape (2,)
        Start ``(x, y)`` in metres.
    lidar : Lidar
    xi : float
        Attractive gain, ``> 0``.

    Returns
    -------
    eta : float
        ``xi * rho0 / W(c)``.
    clearance : float
        ``c`` in metres, after clipping to ``[rho0/4, rho0/2]``.
    """
    rho0 = lidar.rho0
    c = min(max(start_clearance(grid, start, rho0), rho0 / 4.0), rho0 / 2.0)
    return xi * rho0 / wall_push(c, lidar), c


def moving_away_warning(scenario, episode, steps: int = WARNING_STEPS) -> str | None:
    """A one-line warning when the first ``steps`` steps end farther from the goal than the start.

    Parameters
    ----------
    scenario : Scenario
    episode : Episode
    steps : int
        How many steps to look at (fewer when the episode is shorter).

    Returns
    -------
    str or None
        The warning, naming the gains to change and the rule's ``eta``; None when the robot
        got closer (or the episode ended at once).
    """
    positions = episode.positions()
    k = min(steps, len(positions) - 1)
    if k < 1:
        return None
    goal = np.asarray(scenario.goal, dtype=float)
    before = float(np.hypot(*(positions[0] - goal)))
    after = float(np.hypot(*(positions[k] - goal)))
    if after <= before:
        return None
    suggested, _c = eta_for_map(scenario.grid, scenario.start, scenario.lidar, scenario.apf.xi)
    return (f"the first {k} steps move away from the goal ({before:.2f} m -> {after:.2f} m): "
            f"repulsion dominates; lower apf.eta (now {scenario.apf.eta:g}; the map's rule gives "
            f"{suggested:.3g}, used when eta is left out) or sensor.range "
            f"(now {scenario.lidar.range:g} m), e.g. --set apf.eta={suggested:.3g}")
