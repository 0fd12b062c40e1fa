"""What an early warning buys: every predictor x response pair on the benchmark's worlds.

``lmcore responses`` runs the honest benchmark's worlds (:mod:`lmcore.analysis.benchmark`,
the **test** split by default) three ways:

1. **no response**: plain APF, every method observing, as the benchmark runs it. This run
   says which episodes are **trap episodes** (the stuck detector fires: ``S`` is the stall
   step) and which would reach the goal anyway (**free** episodes), and gives every method's
   alarm step at its operating point chosen on the development split (the benchmark's
   ``tuning``: its first step whose score reaches the tuned threshold, exactly the crossing
   the benchmark scores);
2. **each response after each trigger**: the same world again with a response
   (:mod:`lmcore.responses`) told an alarm at that step. Until the alarm the run is the
   no-response run step for step (predictors only observe), so the trigger is a fixed-step
   alarm (:class:`AtStep`) instead of the predictor itself: the same episode at a fraction of
   the cost (``tests/test_response_benchmark.py`` checks the two are equal). A method that
   never fires leaves the response to act at the stall. Two bounds: ``stall`` (no
   predictor: act at the stall, the paper's assumption) and ``oracle`` (knows the stall of
   the no-response run and acts ``H`` steps before it, the longest lead the benchmark
   counts; never a false alarm);
3. **the lead sweep**: in trap episodes, ``replan`` and ``ask_human`` told an alarm exactly
   ``L`` steps before the stall, for the leads of :data:`LEADS`: the figure of goal-reach rate
   against alarm lead.

Per pair, over the test episodes (95 % intervals from :data:`BOOTSTRAP` resamples of the
episodes within each family):

- **goal rate in trap episodes** (and overall);
- **steps to goal** (median over the episodes that reach it);
- **path ratio**: path length over the shortest path on the true map (0.1 m cells, 0.2 m
  clearance; :func:`lmcore.responses.paths.true_map_costs`), median over the trap episodes
  that reach the goal;
- **steps in the trap**: steps spent within :data:`TRAP_RADIUS` of the no-response run's
  stall point, mean over trap episodes;
- **false-alarm cost**: on the free episodes, the extra path length the response's
  detours cost (total path over the no-response run's total, minus 1, over the free episodes
  that still reach the goal), and how many free episodes no longer reach it.

No parameter of a response was tuned on these episodes: their defaults were set from the
method (``docs/responses.md``) before the test split was run.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import csv
import io
import json
import os
from pathlib import Path
import sys
import time

import numpy as np

from lmcore.analysis import benchmark as bm
from lmcore.analysis import evaluation as ev
from lmcore.analysis.baselines import first_crossings
from lmcore.analysis.methods import variants
from lmcore.method.simulator import Alarm, simulate
from lmcore.responses import BUILTIN as RESPONSES, make
from lmcore.responses.paths import path_length, shortest_path, true_map_costs

__all__ = ["AtStep", "tuning_problem", "LEADS", "TRAP_RADIUS", "BOOTSTRAP", "TRIGGERS", "episode_rows",
           "run", "summarize", "format_table", "goal_vs_lead_figure", "main_rows_columns"]

#: Leads of the sweep, steps before the stall (0: at the stall step itself).
LEADS = (0, 1, 2, 5, 10, 20, 30)

#: A step counts as "in the trap" within this distance of the no-response stall, metres.
TRAP_RADIUS = 1.0

#: Bootstrap resamples for the intervals.
BOOTSTRAP = 1000

#: Planner cell and clearance of the shortest path on the true map (the path ratio's
#: denominator), metres.
SHORTEST_CELL, SHORTEST_RADIUS = 0.1, 0.2

#: The triggers of the table besides the tuned methods: no predictor, and the oracle.
BOUNDS = ("stall", "oracle")

#: The methods whose tuned alarms trigger the responses (the benchmark's rows; the literal
#: DBF, the step count and the ray-hit fraction are left out: they never reach the
#: precision target and add nothing the DBF and the force ratio do not show).
TRIGGERS = ("method1", "method2", "dbf", "lookahead", "hazard", "force_ratio")

#: The sweep's responses.
SWEPT = ("replan", "ask_human")


class AtStep:
    """A predictor that fires at one given step: the trigger of a response run.

    Parameters
    ----------
    step : int
        The alarm step.
    x_lm : array_like, shape (2,), optional
        The predicted trap (metres), passed on with the alarm.
    """

    name = "trigger"

    def __init__(self, step: int, x_lm=None):
        self.step = int(step)
        self.x_lm = None if x_lm is None else np.asarray(x_lm, dtype=float)
        self.alarm = None
        self.records = []

    def reset(self, context) -> None:
        self.alarm = None

    def observe(self, record):
        if self.alarm is None and record.t >= self.step:
            self.alarm = Alarm(record.t, x_lm=self.x_lm,
                               message=f"the alarm of step {self.step}")
            return self.alarm
        return None


def _tuned_alarms(scenario, ep, tuning: dict) -> dict:
    """Each trigger's alarm step (or None) at its tuned operating point, and its ``x_lm``."""
    scores = bm.variant_scores(ep, scenario)
    vs = variants()
    out = {}
    for method in TRIGGERS:
        pick = tuning[method]
        v = vs[pick["variant"]]
        steps, score = scores[v.name]
        k = int(pick["k"])
        crossing = int(first_crossings(score, steps, [v.thresholds[k]])[0])
        if crossing < 0:
            out[method] = (None, None)
            continue
        x_lm = None
        if v.locates:
            rec = next((r for r in ep.predictors[v.name].records if r.t == crossing), None)
            x_lm = None if rec is None else getattr(rec, "x_lm", None)
        out[method] = (crossing, x_lm)
    return out


def tuning_problem(tuning) -> str | None:
    """What is wrong with a benchmark's ``tuning`` for the triggers (None: nothing): every
    method of :data:`TRIGGERS` needs a ``variant`` this lmcore runs and a whole ``k`` that is
    an index into its thresholds."""
    if not isinstance(tuning, dict):
        return "its tuning is not an object"
    vs = variants()
    for method in TRIGGERS:
        pick = tuning.get(method)
        if not isinstance(pick, dict):
            return f"no operating point for {method}"
        v = vs.get(pick.get("variant"))
        k = pick.get("k")
        if v is None or v.method != method:
            return f"{method}: no variant {pick.get('variant')!r} of it"
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < len(v.thresholds):
            return f"{method}: k = {k!r} is not one of its {len(v.thresholds)} thresholds"
    return None


def _in_trap(positions: np.ndarray, stall) -> int:
    if stall is None:
        return 0
    d = np.hypot(positions[:, 0] - stall[0], positions[:, 1] - stall[1])
    return int((d <= TRAP_RADIUS).sum())


def _respond(scenario, response: str, alarm_step, x_lm=None):
    predictors = {} if alarm_step is None else {"trigger": AtStep(alarm_step, x_lm)}
    t0 = time.perf_counter()
    ep = simulate(scenario.grid, scenario.start, scenario.goal, apf=scenario.apf,
                  lidar=scenario.lidar, predictors=predictors, max_steps=scenario.max_steps,
                  stuck=scenario.stuck, vehicle=scenario.vehicle,
                  response=make(response), trigger=None if alarm_step is None else "trigger")
    return ep, time.perf_counter() - t0


def main_rows_columns() -> tuple[str, ...]:
    """The columns of ``responses.csv`` (one row per episode, trigger and response)."""
    return ("episode", "family", "trap", "stall_step", "trigger", "response", "lead",
            "alarm_step", "outcome", "steps", "path_length", "shortest", "in_trap", "acts",
            "plan_ms_max", "seconds", "error")


def episode_rows(task, config, tuning: dict, sweep: bool = True) -> list[dict]:
    """Every row of one task: the no-response run, every trigger x response, the sweep.

    Parameters
    ----------
    task : lmcore.analysis.benchmark.Task
    config : lmcore.analysis.benchmark.RunConfig
    tuning : dict
        The benchmark's tuned operating points (``summary.json``'s ``tuning``).
    sweep : bool
        Also the lead sweep (trap episodes only).

    Returns
    -------
    list of dict
        Keyed by :func:`main_rows_columns`; an exception is one row with ``error`` set.
    """
    base = {"episode": task.index, "family": task.family}
    try:
        scenario, ep, _extra = bm.simulate_task(task, config)
        alarms = _tuned_alarms(scenario, ep, tuning)
    except Exception as err:  # recorded, never dropped
        return [{**base, "error": f"{type(err).__name__}: {err}"[:300]}]
    trap = ep.stuck_step is not None
    stall_step = ep.stuck_step
    stall_xy = ep.final_position if trap else None
    grid, costs = true_map_costs(scenario.grid, SHORTEST_CELL, SHORTEST_RADIUS)
    best = shortest_path(grid, costs, scenario.start, scenario.goal)
    shortest = path_length(best) if best is not None else float("nan")
    base.update(trap=int(trap), stall_step="" if stall_step is None else int(stall_step),
                shortest=round(shortest, 4))

    def row(trigger, response, alarm_step, run, lead=""):
        e, secs = run
        summary = e.response.summary() if e.response is not None and hasattr(
            e.response, "summary") else {}
        return {**base, "trigger": trigger, "response": response, "lead": lead,
                "alarm_step": "" if alarm_step is None else int(alarm_step),
                "outcome": e.outcome, "steps": int(e.steps),
                "path_length": round(e.path_length(), 4),
                "in_trap": _in_trap(e.positions(), stall_xy),
                "acts": int(getattr(e.response, "acts", 0)),
                "plan_ms_max": round(float(summary.get("replan_ms_max", 0.0) or 0.0), 3),
                "seconds": round(secs, 4), "error": ""}

    rows = [row("none", "none", None, (ep, 0.0))]
    oracle = None if not trap else max(0, stall_step - config.horizon)
    plan = {"stall": (None, None), "oracle": (oracle, stall_xy)}
    plan.update(alarms)
    cache: dict = {}
    for response in RESPONSES:
        for trigger, (step, x_lm) in plan.items():
            if trigger == "oracle" and not trap:
                step = None  # the oracle never fires where the robot never stalls
            key = (response, step)
            try:
                if key not in cache:
                    cache[key] = _respond(scenario, response, step, x_lm)
                lead = "" if step is None or not trap else int(stall_step - step)
                rows.append(row(trigger, response, step, cache[key], lead))
            except Exception as err:
                rows.append({**base, "trigger": trigger, "response": response,
                             "error": f"{type(err).__name__}: {err}"[:300]})
        if sweep and trap and response in SWEPT:
            for lead in LEADS:
                step = max(0, stall_step - lead)
                key = (response, step)
                try:
                    if key not in cache:
                        cache[key] = _respond(scenario, response, step, stall_xy)
                    rows.append(row(f"lead_{lead}", response, step, cache[key], lead))
                except Exception as err:
                    rows.append({**base, "trigger": f"lead_{lead}", "response": response,
                                 "error": f"{type(err).__name__}: {err}"[:300]})
    return rows


def _chunk(args):
    tasks, config_json, tuning, sweep = args
    config = bm.RunConfig.from_json(config_json)
    out = []
    for t in tasks:
        out.extend(episode_rows(t, config, tuning, sweep))
    return out


def run(episodes: int = 600, seed: int = bm.TEST_SEED, families=None, jobs: int = 1,
        tuning: dict | None = None, sweep: bool = True, progress=sys.stderr) -> list[dict]:
    """Every row of the first ``episodes`` episodes of the split seeded ``seed``.

    Parameters
    ----------
    episodes : int
        Episodes (the first of the split, the families cycled as in the benchmark).
    seed : int
        The split's seed (the benchmark's test seed by default).
    families : sequence of str, optional
        The world families (default: the benchmark's).
    jobs : int
        Worker processes.
    tuning : dict, optional
        The tuned operating points (default: the bundled benchmark's,
        ``data/results/summary.json``).
    sweep : bool
        Also the lead sweep.
    progress : file or None
        Where a progress line goes every few seconds.

    Returns
    -------
    list of dict
        The rows, in episode order.
    """
    if tuning is None:
        tuning = bundled_summary()["tuning"]
    kw = {} if families is None else {"families": tuple(families)}
    config = bm.RunConfig(episodes=episodes, seed=seed, dev_episodes=0, dev_seed=seed + 1, **kw)
    tasks = [config.task(e) for e in range(config.task_count())]
    size = max(1, min(8, len(tasks) // max(1, jobs * 4)))
    chunks = [tasks[i:i + size] for i in range(0, len(tasks), size)]
    args = [(c, config.to_json(), tuning, sweep) for c in chunks]
    rows: list[dict] = []
    t0, last = time.perf_counter(), 0.0
    done = 0

    def report(final=False):
        nonlocal last
        now = time.perf_counter() - t0
        if progress is not None and (final or now - last >= 10.0):
            last = now
            print(f"lmcore responses: {done}/{len(tasks)} episodes, {now:.0f} s",
                  file=progress, flush=True)

    if jobs <= 1:
        for a in args:
            rows.extend(_chunk(a))
            done += len(a[0])
            report()
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for a, out in zip(args, pool.map(_chunk, args)):
                rows.extend(out)
                done += len(a[0])
                report()
    report(final=True)
    return rows


def bundled_summary() -> dict:
    """The bundled benchmark's ``summary.json`` (its tuned operating points)."""
    path = Path(__file__).resolve().parents[2] / "data" / "results" / "summary.json"
    return json.loads(path.read_text(encoding="utf-8"))


# ---------------------------------------------------------------------------------------------
# The summary
# ---------------------------------------------------------------------------------------------


class _Table:
    """The rows as arrays, one entry per (episode, trigger, response)."""

    def __init__(self, rows):
        good = [r for r in rows if not r.get("error")]
        self.errors = [r for r in rows if r.get("error")]
        self.episodes = sorted({int(r["episode"]) for r in good if r["trigger"] == "none"})
        self.family = {int(r["episode"]): r["family"] for r in good}
        self.rows = {}
        for r in good:
            self.rows[(int(r["episode"]), r["trigger"], r["response"])] = r

    def get(self, e, trigger, response):
        return self.rows.get((e, trigger, response))


def _pair_arrays(t: _Table, trigger: str, response: str):
    """Per episode (in ``t.episodes`` order): trap, reached, path ratio, in-trap steps,
    path length, no-response path length and whether the no-response run reached the goal."""
    n = len(t.episodes)
    trap = np.zeros(n, bool)
    reached = np.zeros(n, bool)
    ratio = np.full(n, np.nan)
    steps = np.full(n, np.nan)
    in_trap = np.zeros(n)
    length = np.full(n, np.nan)
    base_length = np.full(n, np.nan)
    base_goal = np.zeros(n, bool)
    present = np.zeros(n, bool)
    lead = np.full(n, np.nan)
    for i, e in enumerate(t.episodes):
        none = t.get(e, "none", "none")
        r = none if trigger == "none" else t.get(e, trigger, response)
        if r is None or none is None:
            continue
        present[i] = True
        trap[i] = int(none["trap"]) == 1
        base_goal[i] = none["outcome"] == "goal"
        base_length[i] = float(none["path_length"])
        reached[i] = r["outcome"] == "goal"
        length[i] = float(r["path_length"])
        in_trap[i] = float(r["in_trap"])
        shortest = float(r["shortest"])
        if reached[i]:
            steps[i] = float(r["steps"])
            if shortest > 0:
                ratio[i] = length[i] / shortest
        if trap[i]:
            lead[i] = float(r["lead"]) if r.get("lead", "") != "" else 0.0
    return dict(trap=trap, reached=reached, ratio=ratio, steps=steps, in_trap=in_trap,
                length=length, base_length=base_length, base_goal=base_goal,
                present=present, lead=lead)


def _figures(a: dict, idx=None) -> dict:
    """The pair's figures on episodes ``idx`` (default all present)."""
    if idx is None:
        idx = np.nonzero(a["present"])[0]
    trap = a["trap"][idx]
    reached = a["reached"][idx]
    free = ~trap & a["base_goal"][idx]
    ratio = a["ratio"][idx][trap & reached]
    kept = free & reached
    base = a["base_length"][idx][kept].sum()
    return {
        "trap_episodes": int(trap.sum()),
        "trap_goals": int((trap & reached).sum()),
        "goal_rate_trap": float(reached[trap].mean()) if trap.any() else float("nan"),
        "goal_rate": float(reached.mean()) if idx.size else float("nan"),
        "median_steps": float(np.nanmedian(a["steps"][idx])) if np.isfinite(
            a["steps"][idx]).any() else float("nan"),
        "median_path_ratio": float(np.median(ratio)) if ratio.size else float("nan"),
        "in_trap_steps": float(a["in_trap"][idx][trap].mean()) if trap.any() else float("nan"),
        "free_episodes": int(free.sum()),
        "false_alarm_extra": float(a["length"][idx][kept].sum() / base - 1.0) if base > 0
        else float("nan"),
        "free_lost": int((free & ~reached).sum()),
    }


def _resamples(t: _Table, rng, resamples: int):
    """Index arrays of bootstrap resamples of the episodes, within each family."""
    fam = np.array([t.family[e] for e in t.episodes])
    groups = [np.nonzero(fam == f)[0] for f in sorted(set(fam))]
    for _ in range(resamples):
        yield np.concatenate([g[rng.integers(0, g.size, g.size)] for g in groups if g.size])


def _interval(values) -> list:
    v = np.asarray([x for x in values if np.isfinite(x)])
    if v.size == 0:
        return [float("nan"), float("nan")]
    return [float(np.quantile(v, 0.025)), float(np.quantile(v, 0.975))]


def summarize(rows: list[dict], best: str = "hazard", resamples: int = BOOTSTRAP,
              seed: int = 0) -> dict:
    """The table, the targets and the sweep from the rows of :func:`run`.

    Parameters
    ----------
    rows : list of dict
    best : str
        Our best predictor, as the benchmark chose it on the development split.
    resamples : int
        Bootstrap resamples.
    seed : int
        Seed of the resampling.

    Returns
    -------
    dict
        ``pairs[trigger][response]``: the figures of :func:`_figures` with ``*_ci``
        intervals; ``none``: the no-response figures; ``sweep[response][lead]``;
        ``targets``; ``plan_ms``; ``errors``.
    """
    t = _Table(rows)
    rng = np.random.default_rng(seed)
    boots = list(_resamples(t, rng, resamples))
    triggers = list(BOUNDS) + [m for m in TRIGGERS]
    pairs: dict = {}
    arrays: dict = {}
    for trig in triggers:
        pairs[trig] = {}
        for resp in RESPONSES:
            a = _pair_arrays(t, trig, resp)
            arrays[(trig, resp)] = a
            f = _figures(a)
            draws = [_figures(a, b) for b in boots]
            for key in ("goal_rate_trap", "median_path_ratio", "false_alarm_extra",
                        "in_trap_steps"):
                f[key + "_ci"] = _interval([d[key] for d in draws])
            leads = a["lead"][a["trap"] & a["present"]]
            f["median_lead"] = float(np.median(leads)) if leads.size else float("nan")
            pairs[trig][resp] = f
    none = _figures(_pair_arrays(t, "none", "none"))
    sweep = {}
    for resp in SWEPT:
        sweep[resp] = {}
        for lead in LEADS:
            a = _pair_arrays(t, f"lead_{lead}", resp)
            a["present"] &= a["trap"]
            f = _figures(a)
            _p, lo, hi = ev.wilson_interval(f["trap_goals"], f["trap_episodes"])
            sweep[resp][str(lead)] = {"goal_rate_trap": f["goal_rate_trap"],
                                      "trap_episodes": f["trap_episodes"],
                                      "ci": [lo, hi]}
    # what acting early buys, per response: paired differences on the same trap episodes
    early: dict = {}
    for resp in RESPONSES:
        early[resp] = {}
        for trig in ("oracle", best):
            a, b = arrays[(trig, resp)], arrays[("stall", resp)]
            early[resp][f"{trig}_minus_stall"] = _difference(a, b, boots)
    for resp in SWEPT:
        a = _pair_arrays(t, f"lead_{max(LEADS)}", resp)
        b = _pair_arrays(t, f"lead_{min(LEADS)}", resp)
        early[resp][f"lead_{max(LEADS)}_minus_lead_{min(LEADS)}"] = _difference(a, b, boots)
    # the targets of the issue
    rp, rw = arrays[(best, "replan")], arrays[("stall", "random_walk")]
    ratio_draws = []
    for b in boots:
        x, y = _figures(rp, b)["trap_goals"], _figures(rw, b)["trap_goals"]
        ratio_draws.append(x / y if y else float("inf"))
    x0, y0 = pairs[best]["replan"]["trap_goals"], pairs["stall"]["random_walk"]["trap_goals"]
    plan_ms = [float(r["plan_ms_max"]) for r in rows if not r.get("error")
               and r.get("response") == "replan" and float(r.get("plan_ms_max") or 0) > 0]
    targets = {
        "best": best,
        "replan_vs_random_walk": x0 / y0 if y0 else float("inf"),
        "replan_vs_random_walk_ci": _interval(ratio_draws),
        "replan_trap_goals": x0, "random_walk_trap_goals": y0,
        "replan_median_path_ratio": pairs[best]["replan"]["median_path_ratio"],
        "replan_false_alarm_extra": pairs[best]["replan"]["false_alarm_extra"],
    }
    targets["met"] = {
        "goal_1_5x": bool(targets["replan_vs_random_walk_ci"][0] >= 1.5),
        "path_ratio_1_3": bool(targets["replan_median_path_ratio"] <= 1.3),
        "false_alarm_5pct": bool(targets["replan_false_alarm_extra"] <= 0.05),
    }
    return {"episodes": len(t.episodes), "trap_episodes": none["trap_episodes"],
            "none": none, "pairs": pairs, "sweep": sweep, "targets": targets,
            "early": early,
            "plan_ms": {"episodes": len(plan_ms),
                        "median_of_max": float(np.median(plan_ms)) if plan_ms else None,
                        "max": max(plan_ms) if plan_ms else None},
            "errors": [{k: r.get(k) for k in ("episode", "trigger", "response", "error")}
                       for r in t.errors]}


def _difference(a: dict, b: dict, boots) -> dict:
    """Pair ``a`` minus pair ``b`` on the same episodes: the goal rate in trap episodes
    (points) and the median path ratio, each with its bootstrap interval."""
    whole = (_figures(a), _figures(b))
    drawn = [(_figures(a, i), _figures(b, i)) for i in boots]
    out = {}
    for key in ("goal_rate_trap", "median_path_ratio"):
        out[key] = float(whole[0][key] - whole[1][key])
        out[key + "_ci"] = _interval([fa[key] - fb[key] for fa, fb in drawn])
    return out


def _pct(v) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{100 * v:.1f}"


#: The responses' short names in the table's header.
_SHORT = {"random_walk": "random walk", "virtual_obstacle": "virtual obst.",
          "replan": "replan", "ask_human": "ask a human"}


def format_table(summary: dict) -> str:
    """The predictor x response tables as text, at most 94 characters wide: the goal rate in
    trap episodes (%, with its 95 % interval), then the median path ratio and the false
    alarms' extra path (%), the targets, and the paired differences of acting early."""
    from lmcore.analysis.methods import methods

    labels = {"stall": "none (at the stall)", "oracle": "oracle (H ahead)", **methods()}
    order = [k for k in (*BOUNDS, *TRIGGERS) if k in summary["pairs"]]
    order += [k for k in summary["pairs"] if k not in order]  # in the order of the file
    name = lambda trig: f"{labels.get(trig, trig)[:26]:26s}"
    head = f"{'trigger':26s}" + "".join(f"{_SHORT.get(r, r)[:17]:>17s}" for r in RESPONSES)
    lines = [f"{summary['episodes']} test episodes, {summary['trap_episodes']} trap episodes "
             f"(plain APF reaches the goal in {_pct(summary['none']['goal_rate'])} % of all)",
             "", "goal reached in trap episodes, % [95 % CI]", head]
    for trig in order:
        cells = []
        for resp in RESPONSES:
            f = summary["pairs"][trig][resp]
            lo, hi = f["goal_rate_trap_ci"]
            cells.append(f"{_pct(f['goal_rate_trap'])} [{_pct(lo)},{_pct(hi)}]")
        lines.append(name(trig) + "".join(f"{c:>17s}" for c in cells))
    lines += ["", "median path ratio (trap episodes reaching the goal) / false alarms' extra "
                  "path, %", head]
    for trig in order:
        cells = []
        for resp in RESPONSES:
            f = summary["pairs"][trig][resp]
            ratio = f["median_path_ratio"]
            shown = "-" if ratio is None or not np.isfinite(ratio) else f"{ratio:.2f}"
            cells.append(f"{shown} / {_pct(f['false_alarm_extra'])}")
        lines.append(name(trig) + "".join(f"{c:>17s}" for c in cells))
    tg = summary["targets"]
    lo, hi = tg["replan_vs_random_walk_ci"]
    lines += ["",
              f"replan at the {tg['best']}'s alarm reaches the goal in {tg['replan_trap_goals']} "
              f"trap episodes, the random walk",
              f"  after the stall in {tg['random_walk_trap_goals']}: "
              f"x{tg['replan_vs_random_walk']:.2f} [{lo:.2f}, {hi:.2f}] (target >= 1.5);",
              f"  median path ratio {tg['replan_median_path_ratio']:.2f} (target <= 1.3); "
              f"false alarms cost {_pct(tg['replan_false_alarm_extra'])} % extra path "
              f"(target <= 5)"]
    early = summary.get("early", {})
    if early:
        lines += ["", "acting early minus acting at the stall, on the same trap episodes: "
                      "goal points, path ratio"]
    for resp in [r for r in RESPONSES if r in early]:
        diffs = early[resp]
        names = sorted(diffs, key=lambda n: (not n.startswith("oracle"), n.startswith("lead"), n))
        for key in names:
            d = diffs[key]
            lo, hi = d["goal_rate_trap_ci"]
            plo, phi = d["median_path_ratio_ci"]
            what = key.replace("_minus_", " - ").replace("_", " ")
            lines.append(f"  {resp:17s} {what:20s} {100 * d['goal_rate_trap']:+5.1f} "
                         f"[{100 * lo:+5.1f}, {100 * hi:+5.1f}]   "
                         f"{d['median_path_ratio']:+.2f} [{plo:+.2f}, {phi:+.2f}]")
    pm = summary["plan_ms"]
    if pm["max"] is not None:
        lines += ["", f"replanning: the slowest plan of a run took {pm['median_of_max']:.1f} ms "
                      f"(median over {pm['episodes']} runs), {pm['max']:.1f} ms at most"]
    if summary["errors"]:
        lines.append(f"{len(summary['errors'])} runs raised an error (listed in summary.json)")
    return "\n".join(lines)


def goal_vs_lead_figure(summary: dict, ax=None):
    """Goal-reach rate in trap episodes against the alarm's lead: the sweep (an alarm
    exactly ``L`` steps before the stall) for ``replan`` and ``ask_human``, with the tuned
    predictors placed at their median lead (a miss counts as lead 0: the response then acts
    at the stall). Returns the figure."""
    import matplotlib.pyplot as plt

    from lmcore.analysis.methods import method_colours, methods
    from lmcore.responses import spec

    if ax is None:
        fig, ax = plt.subplots(figsize=(7.0, 4.2), layout="constrained")
    else:
        fig = ax.figure
    for resp, marker in zip(SWEPT, ("o", "s")):
        pts = summary["sweep"][resp]
        leads = [int(k) for k in pts]
        rate = [100 * pts[k]["goal_rate_trap"] for k in pts]
        lo = [100 * pts[k]["ci"][0] for k in pts]
        hi = [100 * pts[k]["ci"][1] for k in pts]
        colour = spec(resp).colour
        ax.plot(leads, rate, marker=marker, color=colour,
                label=f"{spec(resp).label}: alarm L steps ahead")
        ax.fill_between(leads, lo, hi, color=colour, alpha=0.15)
        for trig in TRIGGERS:
            f = summary["pairs"][trig][resp]
            ax.scatter([f["median_lead"]], [100 * f["goal_rate_trap"]], marker=marker,
                       color=method_colours().get(trig, "k"), edgecolor="k", zorder=3,
                       label=methods().get(trig, trig) if resp == SWEPT[0] else None)
    rw = summary["pairs"]["stall"]["random_walk"]["goal_rate_trap"]
    ax.axhline(100 * rw, color=spec("random_walk").colour, ls="--",
               label="random walk after the stall")
    ax.set_xlabel("alarm lead (steps before the stall)")
    ax.set_ylabel("goal reached in trap episodes (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("What an early warning buys")
    return fig


# ---------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------


def write_rows(rows: list[dict], path: Path) -> None:
    """``responses.csv.gz``: one row per episode, trigger and response (gzip without a
    time stamp: the same rows give the same bytes)."""
    import gzip

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=main_rows_columns(), extrasaction="ignore",
                       lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in main_rows_columns()})
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0,
                                               filename="") as fh:
        fh.write(buf.getvalue().encode("utf-8"))
    os.replace(tmp, path)


def read_rows(path: Path) -> list[dict]:
    """The rows of a ``responses.csv.gz``."""
    import gzip

    with gzip.open(path, "rt", newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def write_outputs(rows: list[dict], out: Path, best: str = "hazard",
                  resamples: int = BOOTSTRAP, meta: dict | None = None) -> dict:
    """Write ``responses.csv.gz``, ``summary.json`` and ``goal_vs_lead.png`` into ``out``.

    Returns
    -------
    dict
        The summary (:func:`summarize`), with ``meta`` under ``run``.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    out.mkdir(parents=True, exist_ok=True)
    write_rows(rows, out / "responses.csv.gz")
    summary = summarize(rows, best=best, resamples=resamples)
    summary["run"] = dict(meta or {})
    text = json.dumps(bm.json_ready(summary), indent=1, sort_keys=True) + "\n"
    tmp = out / "summary.json.tmp"
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, out / "summary.json")
    fig = goal_vs_lead_figure(summary)
    fig.savefig(out / "goal_vs_lead.png", dpi=110, metadata={"Software": "lmcore"})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return summary
