"""Moving things in a scenario: the checks every lab applies before it re-simulates.

A move that makes no sense (an obstacle dropped on the start, a goal dragged into a wall or
off the map) raises :class:`Refused` with the reason.
"""

from __future__ import annotations

import numpy as np

from lmcore.scenarios.scenario import Scenario, ScenarioError
from lmcore.scenarios.sections import section, with_value
from .geometry import clean_coordinate, obstacle_kind, translate_obstacle
from .readout import format_point

__all__ = ["Refused", "moved_obstacle", "moved_point", "param_notes", "with_param"]


class Refused(Exception):
    """A user request the lab will not carry out; the message says why."""


#: Slider name -> (the section's Scenario attribute, its JSON key): the scenario file's own
#: names, converted by the one table of :mod:`lmcore.scenarios.sections`.
SLIDERS = {
    "gamma": ("dbf", "gamma"),
    "xi": ("apf", "xi"),
    "eta": ("apf", "eta"),
    "rho0": ("lidar", "range"),
    "fov_deg": ("lidar", "fov_deg"),
    "rays": ("lidar", "rays"),
    "max_turn_deg": ("vehicle", "max_turn_deg"),
}


def with_param(scenario: Scenario, name: str, value) -> Scenario:
    """The scenario with the one parameter a lab's slider ``name`` sets changed to ``value``
    (every other value as the scene has it), re-validated.

    Parameters
    ----------
    scenario : Scenario
    name : str
        ``"gamma"``, ``"xi"``, ``"eta"``, ``"rho0"`` (the sensor range, metres),
        ``"fov_deg"``, ``"rays"`` or ``"max_turn_deg"`` (the unicycle's largest turn per
        step, degrees).
    value : float or int

    Raises
    ------
    ScenarioError
        When the changed scenario is invalid (e.g. beyond a stated limit).
    """
    attr, json_key = SLIDERS[name]
    return scenario.with_changes(**{attr: with_value(getattr(scenario, attr), section(attr),
                                                     json_key, value)})


def _extent_text(grid) -> str:
    xmin, xmax, ymin, ymax = grid.extent
    return f"x in [{xmin:g}, {xmax:g}), y in [{ymin:g}, {ymax:g})"


def moved_obstacle(scenario: Scenario, i: int, dx: float, dy: float,
                    vehicle=None) -> Scenario:
    """The scenario with obstacle ``i`` translated, or :class:`Refused` saying why not."""
    if not 0 <= i < len(scenario.obstacles):
        raise Refused(f"there is no obstacle {i} (the scene has {len(scenario.obstacles)})")
    new = translate_obstacle(scenario.obstacles[i], dx, dy)
    what = f"obstacle {i} (a {obstacle_kind(new)})"
    points = [("the start", scenario.start), ("the goal", scenario.goal)]
    if vehicle is not None:
        points.append(("the vehicle", vehicle))
    for name, p in points:  # the shape itself first: its message names the culprit
        if bool(new.contains(p[0], p[1])):
            raise Refused(f"{what} would cover {name} at {format_point(p)}; it snapped back")
    obstacles = list(scenario.obstacles)
    obstacles[i] = new
    try:
        moved = scenario.with_changes(obstacles=obstacles)
    except ScenarioError as exc:  # e.g. dragged entirely off the map, or a cell of the start
        raise Refused(f"{what} cannot go there ({'; '.join(_short(p) for p in exc.problems)});"
                      " it snapped back") from None
    if vehicle is not None and bool(moved.grid.is_occupied(vehicle)):
        raise Refused(f"{what} would cover the vehicle at {format_point(vehicle)}; "
                      "it snapped back")
    return moved


def moved_point(scenario: Scenario, which: str, x: float, y: float) -> Scenario:
    """The scenario with the start or the goal at ``(x, y)``, or :class:`Refused`."""
    p = np.array([clean_coordinate(x), clean_coordinate(y)])
    if not bool(scenario.grid.contains(p)):
        raise Refused(f"the {which} would be off the map ({_extent_text(scenario.grid)}) "
                      f"at {format_point(p)}; it snapped back")
    if bool(scenario.grid.is_occupied(p)):
        culprit = next((f"obstacle {i} (a {obstacle_kind(o)})" for i, o in enumerate(scenario.obstacles)
                        if bool(o.contains(p[0], p[1]))), "an obstacle")
        raise Refused(f"the {which} would be inside {culprit} at {format_point(p)}; "
                      "it snapped back")
    try:
        return scenario.with_changes(**{which: p})
    except ScenarioError as exc:  # e.g. the goal within one step of the start
        raise Refused(f"the {which} cannot go to {format_point(p)} "
                      f"({'; '.join(_short(q) for q in exc.problems)}); it snapped back") from None


def _short(problem: str) -> str:
    """A ScenarioError line without its ``source:`` prefix (the source is the lab itself)."""
    parts = problem.split(": ", 1)
    return parts[1] if len(parts) == 2 and parts[0].startswith("<") else problem


def param_notes(scenario: Scenario) -> list[str]:
    """Valid but surprising settings, explained (shown in the status line)."""
    notes = []
    if scenario.dbf.gamma >= 1.0:
        notes.append("gamma = 1: the alarm needs bel_LM = 1 exactly (a_t = 1 or L_t = 1 at "
                     "some step), so the DBF will rarely or never fire")
    if scenario.lidar.n_rays <= 2:
        notes.append(f"rays = {scenario.lidar.n_rays}: the LiDAR sees only the two edges of "
                     "its field of view, so walls ahead go unseen and repulsion is weak")
    return notes
