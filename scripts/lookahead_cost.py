"""The look-ahead predictor's cost per observe() on benchmark tasks (not a unit test: a figure).

Usage: ``python scripts/lookahead_cost.py [TASKS] [HORIZON]`` (defaults 40 and 100). Prints the
mean, median, 95th percentile and largest cost per step in microseconds, against the target of
100 us at K = 100 (:func:`per_step_cost_us`). It lives here, not in the package: a speed figure
is tooling, and it reads the benchmark's worlds (lmcore.analysis), which the predictors must not
import.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from lmcore.fastpath import Warmup
from lmcore.method.simulator import WorldContext
from lmcore.predictors.lookahead import LookaheadParams, LookaheadPredictor


def per_step_cost_us(tasks: int = 40, params: LookaheadParams = LookaheadParams(),
                     repeats: int = 3) -> dict:
    """The look-ahead's cost per ``observe()`` on benchmark tasks, in microseconds.

    Simulates the first ``tasks`` tasks of the benchmark's default run
    (:class:`lmcore.analysis.benchmark.RunConfig`: 181 rays over 180 degrees, ranges 3 to
    10 m, ``Delta`` 0.1 m, unicycle), records every step, then replays the records through a
    fresh predictor on its compiled kernels and times each ``observe()`` with
    ``time.perf_counter``, keeping the least of ``repeats`` replays of each step (so the first
    call's compilation or cache load falls out).

    Parameters
    ----------
    tasks : int
        How many benchmark tasks.
    params : LookaheadParams
        The predictor's parameters.
    repeats : int
        Replays per task (the least time of each step is kept).

    Returns
    -------
    dict
        ``mean_us``, ``p50_us``, ``p95_us``, ``max_us`` (microseconds per step), ``steps``
        and ``tasks`` (how many were timed).
    """
    import time

    from lmcore.analysis.benchmark import RunConfig
    from lmcore.analysis.worlds import generate_world, world_scenario
    from lmcore.method.simulator import simulate

    config = RunConfig(episodes=max(1, tasks))
    costs = []
    before = Warmup.enabled
    try:
        for task in config.tasks()[:tasks]:
            scenario = world_scenario(generate_world(task.family, task.seed, config.ranges))
            ep = simulate(scenario.grid, scenario.start, scenario.goal, apf=scenario.apf,
                          lidar=scenario.lidar, max_steps=scenario.max_steps,
                          stuck=scenario.stuck, vehicle=scenario.vehicle)
            context = WorldContext(grid=None, goal=np.asarray(scenario.goal, dtype=float),
                                   apf=scenario.apf, lidar=scenario.lidar, stuck=scenario.stuck,
                                   vehicle=scenario.vehicle)
            Warmup.enabled = False  # the compiled kernels from the first call
            best = np.full(len(ep.records), np.inf)
            for _ in range(repeats):
                predictor = LookaheadPredictor(params, keep_areas=False)
                predictor.reset(context)
                for i, record in enumerate(ep.records):
                    start = time.perf_counter()
                    predictor.observe(record)
                    best[i] = min(best[i], time.perf_counter() - start)
            Warmup.enabled = before
            costs.append(best * 1e6)
    finally:
        Warmup.enabled = before
    every = np.concatenate(costs) if costs else np.zeros(0)
    return {"mean_us": float(every.mean()), "p50_us": float(np.percentile(every, 50)),
            "p95_us": float(np.percentile(every, 95)), "max_us": float(every.max()),
            "steps": int(every.size), "tasks": len(costs)}


def main(argv: list[str]) -> int:
    tasks = int(argv[0]) if argv else 40
    horizon = int(argv[1]) if len(argv) > 1 else 100
    cost = per_step_cost_us(tasks, LookaheadParams(horizon_steps=horizon), repeats=3)
    print(json.dumps({k: round(v, 1) if isinstance(v, float) else v for k, v in cost.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
