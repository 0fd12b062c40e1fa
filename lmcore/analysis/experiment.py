"""Running scenarios with every predictor observing, and the paper's Table 1 comparison."""

from __future__ import annotations

from dataclasses import dataclass, replace
import json
import math
from pathlib import Path

from lmcore.method.simulator import Episode, simulate
from lmcore.predictors import predictors

__all__ = ["methods", "default_predictors", "run_scenario", "paper_table1",
           "Table1Row", "table1", "format_table1", "with_vehicle_model", "with_obstacle_ii"]

def methods() -> dict[str, str]:
    """Every registered predictor's name and label, in display order
    (:func:`lmcore.predictors.predictors`)."""
    return {s.name: s.label for s in predictors()}


def default_predictors(scenario, gamma: float | None = None, keep_areas: bool = True) -> dict:
    """Every registered predictor (:mod:`lmcore.predictors`) with the scenario's parameters.

    Parameters
    ----------
    scenario : Scenario
    gamma : float, optional
        Overrides the scenario's ``predictor.gamma``.
    keep_areas : bool
        Let the Bayesian predictor keep a copy of ``RA`` per step (for drawing).

    Returns
    -------
    dict of str to Predictor
        ``{"method1": ..., "method2": ..., "dbf": ...}`` and any registered predictor, by
        name, in display order.
    """
    made = {}
    for spec in predictors():
        params = scenario.params(spec.name)
        if gamma is not None and spec.name == "dbf":
            params = replace(params, gamma=gamma)
        made[spec.name] = spec.make(params, keep_areas=keep_areas)
    return made


def run_scenario(scenario, gamma: float | None = None, keep_areas: bool = True,
                 halt_on: str | None = None) -> Episode:
    """Simulate one scenario with every registered predictor observing.

    Parameters
    ----------
    scenario : Scenario
        A loaded scenario (:func:`lmcore.scenarios.scenario.load_scenario`).
    gamma : float, optional
        Overrides the scenario's ``predictor.gamma``.
    keep_areas : bool
        See :func:`default_predictors`.
    halt_on : str, optional
        Predictor whose alarm stops the robot; defaults to ``"dbf"`` when the scenario
        sets ``halt_on_prediction`` and to none otherwise.

    Returns
    -------
    Episode
    """
    if halt_on is None and scenario.halt_on_prediction:
        halt_on = "dbf"
    return simulate(
        scenario.grid, scenario.start, scenario.goal, apf=scenario.apf, lidar=scenario.lidar,
        predictors=default_predictors(scenario, gamma, keep_areas),
        max_steps=scenario.max_steps, stuck=scenario.stuck, halt_on=halt_on,
        vehicle=scenario.vehicle,
    )


def paper_table1() -> dict:
    """The paper's Table 1 (steps to detection at ``gamma = 0.85``), from ``data/reference``.

    Returns
    -------
    dict
        ``{"cases": {case: {"scenario", "stall_step", "methods": {name: {"step", "belief"}}}}}``.
    """
    from lmcore.scenarios.scenario import data_dir

    return json.loads((data_dir() / "reference" / "paper_table1.json").read_text())


@dataclass(frozen=True)
class Table1Row:
    """One method on one case of Table 1, the paper's numbers beside ours.

    ``detection`` is the step at which the method "detects" the local minimum: its first
    alarm, or the stall itself when it did not fire before (the paper's convention);
    ``fired`` says which.
    """

    case: str
    method: str
    paper_step: int
    paper_belief: float | None
    paper_stall: int
    our_stall: int | None
    alarm_step: int | None
    detection: int | None
    fired: bool
    belief: float | None
    steps_remaining: int | None
    lead: int | None


def table1(episodes: dict[str, Episode], reference: dict | None = None) -> list[Table1Row]:
    """Build the Table 1 comparison from simulated episodes.

    Parameters
    ----------
    episodes : dict of str to Episode
        Keyed by case name (``"wall"``, ``"hallway"``), simulated by :func:`run_scenario`.
    reference : dict, optional
        :func:`paper_table1` (read when omitted).

    Returns
    -------
    list of Table1Row
    """
    reference = paper_table1() if reference is None else reference
    rows = []
    for case, ref in reference["cases"].items():
        ep = episodes[case]
        for method, paper in ref["methods"].items():
            alarm = ep.predictions[method]
            fired = alarm is not None and (ep.stuck_step is None or alarm.step <= ep.stuck_step)
            detection = alarm.step if fired else ep.stuck_step
            rows.append(Table1Row(
                case=case, method=method, paper_step=paper["step"],
                paper_belief=paper.get("belief"), paper_stall=ref["stall_step"],
                our_stall=ep.stuck_step, alarm_step=alarm.step if alarm else None,
                detection=detection, fired=fired,
                belief=alarm.belief if alarm else None,
                steps_remaining=alarm.steps_remaining if alarm else None,
                lead=(ep.stuck_step - alarm.step) if fired and ep.stuck_step is not None else None,
            ))
    return rows


def format_table1(rows: list[Table1Row]) -> str:
    """Table 1 as plain text: per method and case, the paper's step beside ours.

    A method that did not fire before the stall "detects" at the stall step, as in the
    paper; the text says so with ``(stall)``.
    """
    cases = list(dict.fromkeys(r.case for r in rows))
    by = {(r.case, r.method): r for r in rows}
    methods = list(dict.fromkeys(r.method for r in rows))

    def cell(r: Table1Row, ours: bool) -> str:
        if not ours:
            b = f" (belief {r.paper_belief:.2f})" if r.paper_belief is not None else ""
            return f"{r.paper_step}{b}"
        if r.detection is None:
            return "no stall"
        if not r.fired:
            return f"{r.detection} (stall)"
        b = f" (belief {r.belief:.2f})" if r.belief is not None else ""
        return f"{r.detection}{b}"

    labels = {s.name: s.label for s in predictors()}
    header = ["method"] + [f"{c}: paper" for c in cases] + [f"{c}: ours" for c in cases]
    lines = [header]
    for m in methods:
        lines.append([labels.get(m, m)]
                     + [cell(by[(c, m)], False) for c in cases]
                     + [cell(by[(c, m)], True) for c in cases])
    stall = ["stall step"] + [str(by[(c, methods[0])].paper_stall) for c in cases] + [
        str(by[(c, methods[0])].our_stall) for c in cases]
    lines.append(stall)
    widths = [max(len(row[i]) for row in lines) for i in range(len(header))]
    fmt = lambda row: " | ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip()
    out = [fmt(lines[0]), "-+-".join("-" * w for w in widths)]
    out += [fmt(r) for r in lines[1:]]
    return "\n".join(out)


def with_vehicle_model(scenario, model: str):
    """The scenario driven by another vehicle model (``"holonomic"`` or ``"unicycle"``),
    every other parameter, ``vehicle.max_turn_deg`` included, unchanged."""
    return scenario.with_changes(vehicle=replace(scenario.vehicle, model=model),
                                 name=f"{scenario.name} ({model})")


def with_obstacle_ii(scenario):
    """The wall case with a second obstacle, the paper's Fig. 1 "Obstacle II".

    A disc of 1 m radius at (26.5, 23.5) m, in front of the wall and 6.5 m to the right of
    the line to the goal, 8.4 m from the robot when the forces first become parallel: the
    hypothesis starts at t0 = 71 as in the wall case, then Obstacle II comes into range,
    its repulsion from the right turns ``F_rep`` off the line and breaks the parallelism of
    ``F_att`` and ``-F_rep`` at step 83 (the hypothesis is dropped). Here the wall still
    traps the robot (a new hypothesis at step 106, stuck at 108). Found by a search over
    discs beside the wall; most start no hypothesis at t0 = 71, or break it only at the stall.
    """
    from lmcore.method.world import Circle

    return scenario.with_changes(obstacles=[*scenario.obstacles, Circle((26.5, 23.5), 1.0)],
                                 name=f"{scenario.name} + Obstacle II")
