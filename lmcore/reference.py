"""The whole method on one screen: one episode in plain NumPy, every predictor observing.

:func:`reference_episode` is a per-step Python loop over the readable version of every
equation of ``docs/method.md``, in the order a step runs:

1. sense: a LiDAR scan by :func:`reference_cast_rays` (fixed-step sampling of every ray, the
   simplest ray caster there is) and its hit points ``S(t)`` (section 2);
2. forces: ``F_att``, ``F_rep``, ``F_tot`` of eq. 1 (section 3);
3. Method I (a passage in the scan) and Method II (a ray along ``F_tot``) (section 6);
4. Algorithm 1: the hypothesis life, the parallel trigger, ``X_lm``, Group A and the AOI,
   then ``RA``, ``a_t``, ``L_t`` and the two-state filter (section 5);
5. the ground-truth stuck detector, then the vehicle's step (sections 1 and 4).

It is the readable twin of :func:`lmcore.method.simulator.simulate` with the predictors of
:mod:`lmcore.predictors` observing, written out again on purpose: those are tuned for speed
(compiled kernels, an exact grid traversal, cached rasters), this one for reading, and the
speed bench (``bash run.sh bench``) times one against the other. Because the sampled ranges
differ from the exact ones by up to half a cell, the trajectory differs slightly from
``simulate``'s; ``tests/test_reference.py`` checks how little.

Run it alone::

    python -m lmcore.reference            # the bundled wall case
    python -m lmcore.reference hallway
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import sys

import numpy as np

from lmcore.method.forces import angle_between, attractive_force, repulsive_force
from lmcore.method.vehicle import vehicle_step
from lmcore.predictors.dbf import (AreaRaster, bayes_update, group_a_points, occupied_ratio,
                                   project_local_minimum, sector_mask)
from lmcore.predictors.method1 import method1_predicts

__all__ = ["ReferenceEpisode", "reference_cast_rays", "reference_episode"]


def reference_cast_rays(grid, position, angles, max_range, samples_per_cell: int = 2):
    """Ranges by sampling every ray at fixed steps (the plain NumPy ray caster).

    Every ray is sampled at ``t = k * resolution / samples_per_cell``, ``0 < t <= max_range``;
    the range is the first sample that falls in an occupied cell (``inf`` for none, or when
    the samples leave the map, which is free). An approximation of the exact traversal of
    :func:`lmcore.method.sensor.cast_rays`, within one sample step.

    Parameters
    ----------
    grid : OccupancyGrid
    position : array_like, shape (2,)
        Ray origin in metres.
    angles : array_like, shape (n,)
        World-frame ray angles in radians.
    max_range : float
        Range in metres.
    samples_per_cell : int
        Samples per cell length.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Ranges in metres.
    """
    angles = np.asarray(angles, dtype=float).reshape(-1)
    res = grid.resolution
    step = res / samples_per_cell
    t = np.arange(1, int(math.floor(max_range / step)) + 1) * step  # (m,)
    xs = position[0] + np.cos(angles)[:, None] * t[None, :]  # (n, m)
    ys = position[1] + np.sin(angles)[:, None] * t[None, :]
    col = np.floor((xs - grid.origin[0]) / res).astype(np.intp)
    row = np.floor((ys - grid.origin[1]) / res).astype(np.intp)
    rows, cols = grid.occupied.shape
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    hit = np.zeros(xs.shape, dtype=bool)
    hit[inside] = grid.occupied[row[inside], col[inside]]
    first = hit.argmax(axis=1)
    found = hit[np.arange(angles.size), first]
    return np.where(found, t[first], np.inf)


@dataclass
class ReferenceEpisode:
    """What :func:`reference_episode` returns.

    Attributes
    ----------
    steps : int
        Steps sensed (the length of ``positions``).
    outcome : str
        ``goal``, ``stuck``, ``collision``, ``out_of_bounds`` or ``max_steps``.
    positions : numpy.ndarray, shape (steps, 2)
        ``X(t)`` of every sensed step, in metres.
    alarms : dict of str to int or None
        The first alarm step of ``method1``, ``method2`` and ``dbf`` (None: never fired).
    beliefs : list of float
        ``bel_LM(t)`` of every step (0 while no hypothesis lives).
    """

    steps: int
    outcome: str
    positions: np.ndarray
    alarms: dict = field(default_factory=dict)
    beliefs: list = field(default_factory=list)


def _hypothesis(grid, x, f_tot, points, goal, apf, lidar, area_resolution):
    """Algorithm 1's initialisation (method.md section 5, steps 1-5), or None: no root."""
    u = f_tot / math.hypot(f_tot[0], f_tot[1])
    heading_u = math.atan2(u[1], u[0])
    s_obstacle = reference_cast_rays(grid, x, [heading_u], lidar.range)[0]
    s_max = s_obstacle if math.isfinite(s_obstacle) else lidar.range
    s_lm = project_local_minimum(x, u, goal, points, apf.xi, apf.eta, lidar.range, apf.step,
                                 s_max)                                   # step 2: X_lm
    if s_lm is None:
        return None
    x_lm = x + s_lm * u
    group_a = group_a_points(x, u, s_lm, apf.step)                        # step 5
    lo = np.minimum(x, x_lm) - lidar.range
    hi = np.maximum(x, x_lm) + lidar.range
    raster = AreaRaster.covering(lo[0], lo[1], hi[0], hi[1], area_resolution)
    xs, ys = raster.centers()
    aoi = np.zeros(raster.shape, dtype=bool)
    for centre in group_a:                                                # step 4: the AOI
        aoi |= sector_mask(xs, ys, centre, heading_u, lidar.range, lidar.fov)
    bel_t0 = 1.0 / len(group_a)
    log_n = math.log(1.0 - bel_t0) if bel_t0 < 1.0 else -math.inf
    return {"u": u, "x_lm": x_lm, "aoi_x": xs[aoi], "aoi_y": ys[aoi],
            "ra": np.zeros(int(aoi.sum()), dtype=bool), "log_bel": (math.log(bel_t0), log_n)}


def reference_episode(scenario) -> ReferenceEpisode:
    """One episode of ``scenario`` in plain NumPy, Methods I and II and the DBF observing.

    Parameters
    ----------
    scenario : Scenario
        A loaded scenario (:func:`lmcore.scenarios.scenario.load_scenario`); its map,
        start, goal, ``apf``, ``sensor``, ``predictor``, ``baselines``, ``stuck``,
        ``vehicle`` and ``max_steps`` are used.

    Returns
    -------
    ReferenceEpisode
    """
    grid, apf, lidar, dbf = scenario.grid, scenario.apf, scenario.lidar, scenario.dbf
    goal = np.asarray(scenario.goal, dtype=float)
    x = np.asarray(scenario.start, dtype=float).copy()
    rho0, delta = lidar.range, apf.step
    tol = math.radians(dbf.parallel_tol_deg)
    lam = scenario.method2.lambda_stagnation
    lam = rho0 if lam is None else lam
    window = scenario.stuck.window
    min_progress = scenario.stuck.min_progress_fraction * window * delta
    cos_reverse = math.cos(math.radians(scenario.stuck.reverse_deg))
    heading = math.atan2(goal[1] - x[1], goal[0] - x[0])  # at t = 0 it faces the goal
    vehicle = scenario.vehicle
    goal_tolerance = delta if vehicle.goal_tolerance is None else vehicle.goal_tolerance
    max_turn = math.radians(vehicle.max_turn_deg)
    rel_angles = lidar.relative_angles()
    trail, prev_f_tot, hyp, outcome = [], None, None, "max_steps"
    alarms = {"method1": None, "method2": None, "dbf": None}
    beliefs = []
    for t in range(scenario.max_steps + 1):
        if math.hypot(goal[0] - x[0], goal[1] - x[1]) <= goal_tolerance:
            outcome = "goal"
            break
        trail.append(x)
        # 1. sense
        angles = heading + rel_angles
        ranges = reference_cast_rays(grid, x, angles, rho0)
        hit = np.isfinite(ranges)
        points = x + ranges[hit, None] * np.column_stack((np.cos(angles[hit]),
                                                          np.sin(angles[hit])))
        # 2. forces (eq. 1)
        f_att = attractive_force(x, goal, apf.xi)
        f_rep = repulsive_force(x, points, apf.eta, rho0)
        f_tot = f_att + f_rep
        norm = math.hypot(f_tot[0], f_tot[1])

        # 3. Methods I and II
        if method1_predicts(x, angles, ranges, goal, scenario.method1)[0]:
            alarms["method1"] = t if alarms["method1"] is None else alarms["method1"]
        if norm > 0.0:
            horizon = reference_cast_rays(grid, x, [math.atan2(f_tot[1], f_tot[0])], rho0)[0]
            if horizon < lam / 2 and alarms["method2"] is None:
                alarms["method2"] = t

        # 4. Algorithm 1: hypothesis life, trigger, RA, a_t, L_t and the filter
        rep_norm = math.hypot(f_rep[0], f_rep[1])
        angle = angle_between(f_att, -f_rep) if rep_norm > 0.0 else float("nan")
        if hyp is not None and ((dbf.recheck_parallel and not angle <= 2.0 * tol)
                                or (dbf.drop_when_passed
                                    and float(np.dot(x - hyp["x_lm"], hyp["u"])) > delta)):
            hyp = None                                                    # dropped
        if hyp is None and rep_norm > 0.0 and angle <= tol and norm > 0.0:
            hyp = _hypothesis(grid, x, f_tot, points, goal, apf, lidar,
                              dbf.resolution_for(lidar))                  # triggered
        belief = 0.0
        if hyp is not None:
            # RA(X_t) = RA(X_{t-1}) U SA(X_t, psi_t), inside the AOI
            hyp["ra"] |= sector_mask(hyp["aoi_x"], hyp["aoi_y"], x, heading, rho0, lidar.fov)
            a_t = occupied_ratio(ranges)                                  # Definition 4
            l_t = float(np.count_nonzero(hyp["ra"])) / hyp["ra"].size     # Definition 5
            hyp["log_bel"] = bayes_update(*hyp["log_bel"], a_t, l_t)      # predict, correct
            belief = math.exp(hyp["log_bel"][0])
            if belief >= dbf.gamma and alarms["dbf"] is None:
                alarms["dbf"] = t
        beliefs.append(belief)

        # 5. ground truth, then the vehicle's step (eq. 2 or the unicycle)
        if norm == 0.0 or (prev_f_tot is not None and float(np.dot(f_tot, prev_f_tot)) < (
                cos_reverse * norm * math.hypot(prev_f_tot[0], prev_f_tot[1]))) or (
                t >= window and math.hypot(*(x - trail[t - window])) < min_progress):
            outcome = "stuck"
            break
        if t >= scenario.max_steps:
            break
        nx, ny, next_heading = vehicle_step(vehicle.model, float(x[0]), float(x[1]), heading,
                                            float(f_tot[0]), float(f_tot[1]), delta, max_turn)
        nxt = np.array((nx, ny))
        if not grid.contains(nxt):
            outcome = "out_of_bounds"
            break
        if grid.is_occupied(nxt):
            outcome = "collision"
            break
        heading = next_heading
        x, prev_f_tot = nxt, f_tot
    return ReferenceEpisode(steps=len(trail), outcome=outcome,
                            positions=np.array(trail, dtype=float).reshape(-1, 2),
                            alarms=alarms, beliefs=beliefs)


def main(argv: list[str] | None = None) -> int:
    """``python -m lmcore.reference [CASE]``: one bundled case, printed in three lines."""
    from lmcore.scenarios.scenario import bundled_scenarios, load_scenario

    argv = sys.argv[1:] if argv is None else argv
    name = argv[0] if argv else "wall"
    cases = bundled_scenarios()
    if name not in cases:
        print(f"reference: no bundled case {name!r} (have {', '.join(sorted(cases))})",
              file=sys.stderr)
        return 2
    episode = reference_episode(load_scenario(cases[name]))
    print(f"{name}: {episode.outcome} after {episode.steps} steps")
    print("first alarms: " + ", ".join(f"{k} {v}" for k, v in episode.alarms.items()))
    print(f"peak belief: {max(episode.beliefs, default=0.0):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
