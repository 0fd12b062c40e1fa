"""Gains that fit the map: the rule for ``eta`` and the warning when repulsion dominates.

The repulsive force of eq. 1 sums over every hit point of the scan, so the same ``eta``
that balances a 40 m outdoor scene with an 8 m LiDAR pins a robot to the spot in a 2 m
indoor corridor, where 181 hit points lie within a metre. The rule here picks ``eta``
from what the robot meets where it starts and round the goal:

    A    = xi * min(|X_g - X_0|, rho0)       the attraction at the start (eq. 1), or one
                                              sensor range from the goal when it is farther
    P_0  = |F_rep(X_0)| / eta                the push of the robot's own first scan (from X_0,
                                              facing the goal), per unit eta
    W(c) = sum over the rays k with |phi_k| < 90 deg and r_k = c / cos(phi_k) < rho0 of
           (1 / r_k - 1 / rho0) / r_k^2 * cos(phi_k)
                                              the push of a straight wall faced squarely at the
                                              start's clearance c, per unit eta (the map's scale)
    eta  = min(A / (SAFETY * max(P_0, W(c))), goal_cap),    SAFETY = 2

with ``c`` the shortest of 360 rays from the start (1 deg apart, within ``rho0``), clipped
to ``[res / 2, rho0 / 2]`` (``res`` the map's resolution) and ``phi_k`` the sensor's ray
angles from the heading. So the strongest push at the start, whether from what the robot
sees ahead (``P_0``) or from the nearest obstacle in any direction turned to face it
(``W(c)``), is at most half the pull towards the goal: the robot starts towards the goal
and keeps a margin for the obstacles it meets on the way. The clip to ``rho0 / 2`` gives a
start in the open a scale (a wall at half the range); the floor at half a cell keeps a
start on a cell's edge finite.

The goal's surroundings push too: on the warehouse and depot maps of nav2 and on the
TurtleBot3 world, a goal 0.4-0.7 m from a wall held the robot 0.3-1.9 m short of it, with
nothing in the way, at the formula's ``eta``: near the goal the pull ``xi d`` shrinks while the
wall's push does not. So ``eta`` is at most :func:`goal_cap`, the largest value at which, at
points round the goal on the start's side (up to half the goal's clearance out, facing the
goal), the push away from the goal is at most ``1/SAFETY`` of the pull ``xi d`` there.

Last, the first :data:`WARNING_STEPS` steps are simulated (no predictors: they never
steer): while they end farther from the goal than the start, ``eta`` is halved (at most
:data:`MAX_HALVINGS` times). The rule's ``eta`` therefore never draws the warning below.
On the bundled office map (a 3 m LiDAR with 181 rays, the start 0.5 m below the corridor's
wall: ``W(0.5)`` = 438 against ``P_0`` = 1.8, ``A`` = 3) the rule gives 0.0034 (the scenario
sets 0.1 by hand: the robot drives into the alcove either way); on the TurtleBot3 arena (a
5 m LiDAR, pillars 1.1 m apart) 0.0004-0.004, the smallest for a start 0.25 m from a
pillar. (The former rule clipped ``c`` to at least ``rho0 / 4`` and compared the wall with
``xi * rho0``: 0.2 on that arena, where the robot turned back at its first step.)

``lmcore.scenarios.scenario`` uses the rule for a ROS map scenario that leaves ``apf.eta`` out
(scenarios on a blank map keep method.md's default, 10). When the first steps move away
from the goal, :func:`moving_away_warning` names a smaller ``eta`` that has been tried:
with the value it prints, the first steps get closer to the goal.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import numpy as np

from lmcore.config import ApfParams, Lidar, StuckParams, VehicleParams
from lmcore.method.forces import repulsive_force
from lmcore.method.sensor import cast_rays, hit_points, scan
from lmcore.method.simulator import simulate

__all__ = ["EtaChoice", "wall_push", "start_clearance", "scan_push", "goal_cap", "moves_away",
           "eta_for_map", "suggested_eta", "moving_away_warning", "stopped_short_note"]

#: Rays of the clearance scan: 360, 1 deg apart.
CLEARANCE_RAYS = 360

#: Steps after which the warning checks whether the robot got any closer to the goal.
WARNING_STEPS = 5

#: The rule's margin: the strongest push at the start is at most 1/SAFETY of the pull.
SAFETY = 2.0

#: Directions (within 90 deg of the start's, evenly spaced) and distances of the points round
#: the goal that :func:`goal_cap` checks.
GOAL_DIRECTIONS = 9
GOAL_RADII = 6

#: Most halvings of eta while the first steps move away from the goal.
MAX_HALVINGS = 30

#: Within this distance (m) of the goal, a map run that stopped with nothing between the
#: robot and the goal says why (:func:`stopped_short_note`).
SHORT_OF_GOAL = 2.0


@dataclass(frozen=True)
class EtaChoice:
    """The rule's ``eta`` and the numbers it came from (module docstring).

    Attributes
    ----------
    eta : float
        The chosen gain, after the halvings.
    formula : float
        ``A / (SAFETY * max(P_0, W(c)))``, before them.
    attraction : float
        ``A`` (units of ``xi`` times metres).
    scan_push : float
        ``P_0`` in 1/m^2.
    clearance : float
        ``c`` in metres, after clipping.
    wall : float
        ``W(c)`` in 1/m^2.
    halvings : int
        How many times ``formula`` (or ``goal_cap``, when smaller) was halved.
    goal_cap : float
        The largest ``eta`` whose push on the approach to the goal stays below half the
        pull there (:func:`goal_cap`); ``inf`` when nothing near the goal pushes back.
    """

    eta: float
    formula: float
    attraction: float
    scan_push: float
    clearance: float
    wall: float
    halvings: int
    goal_cap: float = math.inf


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


def scan_push(grid, start, goal, lidar: Lidar) -> float:
    """``P_0``: ``|F_rep|`` per unit ``eta`` of the first scan, from ``start`` facing ``goal``.

    Parameters
    ----------
    grid : OccupancyGrid
    start, goal : array_like, shape (2,)
        ``X_0`` and ``X_g`` in metres; the heading at ``t = 0`` faces the goal (method.md §1).
    lidar : Lidar

    Returns
    -------
    float
        ``|sum_p (1/d - 1/rho0) / d^2 * (X_0 - p)/d|`` over the scan's hit points (eq. 1 with
        ``eta = 1``), in 1/m^2; 0 when the scan sees nothing within ``rho0``.
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    heading = math.atan2(goal[1] - start[1], goal[0] - start[0])
    ranges = scan(grid, start, heading, lidar)
    points = hit_points(start, lidar.angles(heading), ranges)
    return float(np.hypot(*repulsive_force(start, points, 1.0, lidar.rho0)))


def goal_cap(grid, start, goal, lidar: Lidar, xi: float, tolerance: float) -> float:
    """The largest ``eta`` at which the goal's surroundings never hold the robot back on its approach.

    Parameters
    ----------
    grid : OccupancyGrid
    start, goal : array_like, shape (2,)
        ``X_0`` and ``X_g`` in metres.
    lidar : Lidar
    xi : float
        The attraction gain.
    tolerance : float
        The episode's goal tolerance in metres: the approach is checked from there out.

    Returns
    -------
    float
        ``min_p xi d_p / (SAFETY * B_p)`` over the points ``p`` at :data:`GOAL_RADII` distances
        ``d_p`` from ``tolerance`` to ``R = min(|X_g - X_0|, rho0, c_g / 2)`` (``c_g`` the goal's
        clearance, so every point is free and sees the goal) in :data:`GOAL_DIRECTIONS`
        directions within 90 deg of the start's, seen from the goal; ``B_p`` is the part of
        the scan's push per unit ``eta`` (from ``p``, facing the goal) that points away from
        the goal. With ``eta`` at most this, the pull ``xi d_p`` there is at least ``SAFETY``
        times the push back of what surrounds the goal, so the robot does not settle short of
        a free goal near a wall. ``inf`` when no point is pushed back (or ``R <= tolerance``).
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    length = float(np.hypot(*(start - goal)))
    # the goal's neighbourhood: half its clearance (points there are at least that far from any
    # obstacle), so that obstacles on the way, which the robot passes, do not count
    reach = min(length, lidar.rho0, start_clearance(grid, goal, lidar.rho0) / 2.0)
    if length == 0.0 or reach <= tolerance:
        return math.inf
    approach = math.atan2(start[1] - goal[1], start[0] - goal[0])
    # the side of the goal the robot comes from: within 90 deg of the start's direction
    directions = approach + np.linspace(-0.5 * math.pi, 0.5 * math.pi, GOAL_DIRECTIONS)
    cap = math.inf
    for direction in directions:
        back = np.array([math.cos(direction), math.sin(direction)])  # from the goal outwards
        heading = direction + math.pi  # facing the goal
        for d in np.linspace(tolerance, reach, GOAL_RADII):
            p = goal + d * back
            ranges = scan(grid, p, heading, lidar)
            force = repulsive_force(p, hit_points(p, lidar.angles(heading), ranges), 1.0,
                                    lidar.rho0)
            push_back = float(np.dot(force, back))
            if push_back > 0.0:
                cap = min(cap, xi * d / (SAFETY * push_back))
    return cap


def _moved_away(positions: np.ndarray, goal, steps: int):
    """``(k, before, after)`` when step ``k = min(steps, len - 1)`` ends farther from ``goal``
    than ``positions[0]`` (distances in metres), else None."""
    k = min(steps, len(positions) - 1)
    if k < 1:
        return None
    goal = np.asarray(goal, dtype=float)
    before = float(np.hypot(*(positions[0] - goal)))
    after = float(np.hypot(*(positions[k] - goal)))
    return (k, before, after) if after > before else None


def moves_away(grid, start, goal, apf: ApfParams, lidar: Lidar,
               stuck: StuckParams = StuckParams(), steps: int = WARNING_STEPS,
               vehicle: VehicleParams = VehicleParams()) -> bool:
    """Whether the first ``steps`` steps of the episode end farther from the goal than the start.

    Parameters
    ----------
    grid : OccupancyGrid
    start, goal : array_like, shape (2,)
        In metres.
    apf : ApfParams
    lidar : Lidar
    stuck : StuckParams
        The episode's stuck detector (it may end the episode within ``steps``).
    steps : int
    vehicle : VehicleParams
        The episode's vehicle model, so that the trial drives as the run will.

    Returns
    -------
    bool
        The test of :func:`moving_away_warning`, on a ``steps``-step simulation without
        predictors (they only observe, so the first steps are those of the full episode).
    """
    episode = simulate(grid, start, goal, apf=apf, lidar=lidar, max_steps=steps, stuck=stuck,
                       vehicle=vehicle)
    return _moved_away(episode.positions(), goal, steps) is not None


def eta_for_map(grid, start, goal, lidar: Lidar, apf: ApfParams = ApfParams(),
                stuck: StuckParams = StuckParams(),
                vehicle: VehicleParams = VehicleParams()) -> EtaChoice:
    """The rule's ``eta`` (module docstring) for a robot going from ``start`` to ``goal``.

    Parameters
    ----------
    grid : OccupancyGrid
        The map as the robot drives it.
    start, goal : array_like, shape (2,)
        ``X_0`` and ``X_g`` in metres.
    lidar : Lidar
    apf : ApfParams
        ``xi`` and the step (its ``eta`` is ignored).
    stuck : StuckParams
        The episode's stuck detector, for the first-steps test.
    vehicle : VehicleParams
        The episode's vehicle model, for the first-steps test.

    Returns
    -------
    EtaChoice
    """
    rho0 = lidar.rho0
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    attraction = apf.xi * min(float(np.hypot(*(goal - start))), rho0)
    clearance = min(max(start_clearance(grid, start, rho0), grid.resolution / 2.0), rho0 / 2.0)
    wall = wall_push(clearance, lidar)
    push = scan_push(grid, start, goal, lidar)
    formula = attraction / (SAFETY * max(push, wall))
    delta = apf.step if vehicle.goal_tolerance is None else float(vehicle.goal_tolerance)
    cap = goal_cap(grid, start, goal, lidar, apf.xi, delta)
    eta, halvings = min(formula, cap), 0
    while halvings < MAX_HALVINGS and moves_away(grid, start, goal, replace(apf, eta=eta),
                                                 lidar, stuck, vehicle=vehicle):
        eta, halvings = eta / 2.0, halvings + 1
    return EtaChoice(eta, formula, attraction, push, clearance, wall, halvings, cap)


def suggested_eta(scenario) -> float:
    """A smaller ``eta``, as :func:`moving_away_warning` prints it, whose first steps approach.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    float
        Starting from the smaller of the rule's ``eta`` and half the scenario's, halved
        until the value rounded to two significant digits (the value printed) passes
        :func:`moves_away` (at most :data:`MAX_HALVINGS` times).
    """
    where = (scenario.grid, scenario.start, scenario.goal)
    rule = eta_for_map(*where, scenario.lidar, scenario.apf, scenario.stuck, scenario.vehicle).eta
    eta = min(rule, scenario.apf.eta / 2.0)
    for _ in range(MAX_HALVINGS):
        printed = float(f"{eta:.2g}")
        if not moves_away(*where, replace(scenario.apf, eta=printed), scenario.lidar,
                          scenario.stuck, vehicle=scenario.vehicle):
            break
        eta /= 2.0
    return printed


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
        The warning, naming the gains to change and an ``eta`` (:func:`suggested_eta`) with
        which the first steps get closer to the goal; None when the robot got closer (or the
        episode ended at once).
    """
    away = _moved_away(episode.positions(), scenario.goal, steps)
    if away is None:
        return None
    k, before, after = away
    suggested = suggested_eta(scenario)
    return (f"the first {k} steps move away from the goal ({before:.2f} m -> {after:.2f} m): "
            f"repulsion dominates; lower apf.eta (now {scenario.apf.eta:.3g}) or sensor.range "
            f"(now {scenario.lidar.range:g} m): with --set apf.eta={suggested:g} the first "
            "steps get closer to the goal")


def stopped_short_note(scenario, episode, radius: float = SHORT_OF_GOAL) -> str | None:
    """One plain line when the robot stopped short of a goal it could see (issue 20, item 17).

    The goal cap of :func:`eta_for_map` keeps the rule's ``eta`` from settling short of a
    free goal near a wall, but an ``eta`` set by hand (``--set apf.eta=...``), or a goal the
    cap's points miss, can still let the obstacles round the goal balance the pull ``xi d``,
    which shrinks near the goal.

    Parameters
    ----------
    scenario : Scenario
        A scenario on a map (``scenario.grid``).
    episode : Episode
        Its episode.
    radius : float
        Only a run that ends within this many metres of the goal gets the note.

    Returns
    -------
    str or None
        The note, with the distance to the goal, ``eta``, the pull and the push back at the
        final position and a smaller ``eta`` to try (the pull at least :data:`SAFETY` times
        the push there and on the way in, :func:`goal_cap` from the final position), or a
        goal farther from the obstacles; None when the episode did
        not end ``stuck`` or ``max_steps``, ended farther than ``radius`` (or within the
        goal tolerance), something lies between the robot and the goal, or the push back
        there (``eta`` times its part away from the goal) is under ``1/SAFETY`` of the
        pull (then repulsion is not why it stopped, e.g. ``max_steps`` ran out on the way).
    """
    if episode.outcome not in ("stuck", "max_steps"):
        return None
    p = np.asarray(episode.final_position, dtype=float)
    goal = np.asarray(scenario.goal, dtype=float)
    d = float(np.hypot(*(goal - p)))
    tolerance = scenario.vehicle.goal_tolerance
    if tolerance is None:
        tolerance = scenario.apf.step
    if not (tolerance < d <= radius) or not math.isfinite(d):
        return None
    toward = math.atan2(goal[1] - p[1], goal[0] - p[0])
    if float(cast_rays(scenario.grid, p, np.array([toward]), d)[0]) < d:
        return None  # an obstacle between: a local minimum, not a goal out of reach
    lidar = scenario.lidar
    force = repulsive_force(p, hit_points(p, lidar.angles(toward),
                                          scan(scenario.grid, p, toward, lidar)),
                            1.0, lidar.rho0)
    back = float(np.dot(force, (p - goal) / d))  # per unit eta, away from the goal
    eta, xi = scenario.apf.eta, scenario.apf.xi
    if not eta * back >= xi * d / SAFETY:
        return None  # the push back is small beside the pull: repulsion is not why it stopped
    # a smaller eta: the pull at least SAFETY times the push here and, as the rule's cap
    # checks, on the way in from here to the goal tolerance
    here = xi * d / (SAFETY * back)
    hint = float(f"{min(here, goal_cap(scenario.grid, p, goal, lidar, xi, tolerance)):.2g}")
    return (f"stopped {d:.2f} m short of the goal ({episode.outcome}) with nothing between "
            f"the robot and it: there the repulsion of the obstacles near the goal "
            f"(apf.eta = {eta:.3g}, a push back of {eta * back:.3g}) matches the pull "
            f"(apf.xi x {d:.2f} m = {xi * d:.3g}); lower it (e.g. --set apf.eta={hint:g}) "
            "or move the goal away from them")
