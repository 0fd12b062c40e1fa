"""What re-planning costs on the bundled office map (not a unit test: a figure).

Usage: ``python scripts/replan_cost.py [REPEATS] [SCENARIO]`` (defaults 5 and ``office``: the
ROS map of ``data/maps/office.yaml``, 20 x 15 m, a 3 m LiDAR). Runs the scenario with the
``replan`` response triggered by ``dbf`` and at the stall only, ``REPEATS`` times each (the
first run of a process also loads the compiled kernels and warms up: the times of the later
runs are kept), and prints

- the time of every planning call (the seen map's costs, the search box, scikit-image's
  ``MCP_Geometric`` and the path; the least over the repeats of the same plan) in
  milliseconds: median and largest, against the target of 20 ms;
- the cost of one step's seen-map update (:meth:`lmcore.responses.replan.SeenMap.update`:
  the observed walk of every ray and the hits), replaying the episode's scans on the
  compiled kernel and on the NumPy version, in microseconds (the least of ``REPEATS``
  replays of each step), against the target of 50 us.

It lives here, not in the package: a speed figure is tooling.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from lmcore.fastpath import HAVE_NUMBA
from lmcore.method.simulator import simulate
from lmcore.predictors import spec as predictor_spec
from lmcore.responses.replan import ReplanParams, ReplanResponse, SeenMap
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario


def episode(scenario, trigger: str | None, params: ReplanParams = ReplanParams()):
    """One episode of ``scenario`` with the replan response (``trigger``: a predictor's
    name, or None for the stall); returns ``(episode, response)``."""
    response = ReplanResponse(params)
    predictors = {} if trigger is None else {trigger: predictor_spec(trigger).make()}
    ep = simulate(scenario.grid, scenario.start, scenario.goal, apf=scenario.apf,
                  lidar=scenario.lidar, predictors=predictors, max_steps=scenario.max_steps,
                  stuck=scenario.stuck, vehicle=scenario.vehicle, response=response,
                  trigger=trigger)
    return ep, response


def replan_ms(scenario, trigger: str | None, repeats: int = 5) -> dict:
    """Planning times (ms) of ``repeats`` episodes after a warm-up one.

    The episodes are the same to the bit (the simulator and the response are
    deterministic), so their plans are the same plans: each plan's time is the least over
    the repeats (a busy machine's pauses fall out).

    Returns
    -------
    dict
        ``outcome``, ``steps``, ``plans`` (planning calls per episode), ``median_ms``,
        ``max_ms`` and ``all_ms`` (each plan's least time).
    """
    episode(scenario, trigger)  # warm-up: kernels loaded, NumPy versions passed
    best, ep = None, None
    for _ in range(max(1, repeats)):
        ep, response = episode(scenario, trigger)
        ms = np.asarray(response.plan_ms)
        best = ms if best is None or len(best) != len(ms) else np.minimum(best, ms)
    return {"outcome": ep.outcome, "steps": ep.steps, "plans": len(best),
            "median_ms": float(np.median(best)) if best.size else float("nan"),
            "max_ms": float(best.max()) if best.size else float("nan"),
            "all_ms": best}


def update_us(scenario, records, repeats: int = 5, fast: bool = True) -> dict:
    """The seen map's update per step (us), replaying ``records`` (the least of ``repeats``
    replays of each step): ``median_us``, ``p95_us``, ``max_us``."""
    best = np.full(len(records), np.inf)
    for _ in range(max(1, repeats)):
        seen = SeenMap(scenario.grid.extent, ReplanParams().cell, scenario.lidar.range)
        for i, r in enumerate(records):
            start = time.perf_counter()
            seen.update(r.position, r.angles, r.ranges, r.points, fast=fast)
            best[i] = min(best[i], time.perf_counter() - start)
    us = best * 1e6
    return {"median_us": float(np.median(us)), "p95_us": float(np.percentile(us, 95)),
            "max_us": float(us.max())}


def main(argv: list[str]) -> int:
    repeats = int(argv[1]) if len(argv) > 1 else 5
    name = argv[2] if len(argv) > 2 else "office"
    scenario = load_scenario(bundled_scenarios()[name])
    rows, cols = scenario.grid.shape
    print(f"{name}: {scenario.grid.width:g} x {scenario.grid.height:g} m, "
          f"{scenario.lidar.n_rays} rays, range {scenario.lidar.range:g} m, "
          f"planner cell {ReplanParams().cell:g} m; numba: {HAVE_NUMBA}")
    records = None
    for trigger in ("dbf", None):
        out = replan_ms(scenario, trigger, repeats)
        label = trigger or "stall"
        print(f"  replan triggered by {label:5s}: {out['outcome']} in {out['steps']} steps, "
              f"{out['plans']} plans per episode; per plan median {out['median_ms']:.1f} ms, "
              f"max {out['max_ms']:.1f} ms (target 20 ms)")
        if records is None:
            records = episode(scenario, trigger)[0].records
    kernel = update_us(scenario, records, repeats, fast=True)
    numpy_ = update_us(scenario, records, repeats, fast=False)
    print(f"  seen-map update per step ({len(records)} steps): compiled median "
          f"{kernel['median_us']:.1f} us, p95 {kernel['p95_us']:.1f} us, max "
          f"{kernel['max_us']:.1f} us (target 50 us); NumPy median {numpy_['median_us']:.0f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
