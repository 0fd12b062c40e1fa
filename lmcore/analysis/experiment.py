"""Running scenarios with every registered predictor observing (the paper's Table 1 is
:mod:`lmcore.labs.paper`)."""

from __future__ import annotations

from dataclasses import replace

from lmcore.method.simulator import Episode, simulate
from lmcore.predictors import predictors

__all__ = ["methods", "default_predictors", "run_scenario"]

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
        if hasattr(made[spec.name], "adopt"):  # the hazard reads the ones made before it
            made[spec.name].adopt({k: v for k, v in made.items() if k != spec.name})
    return made


def run_scenario(scenario, gamma: float | None = None, keep_areas: bool = True,
                 halt_on: str | None = None, response="scenario") -> Episode:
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
    response : ResponseChoice or None
        What the vehicle does about a trap (:class:`lmcore.responses.ResponseChoice`);
        by default the scenario's ``response`` section; None: no response.

    Returns
    -------
    Episode
    """
    if isinstance(response, str) and response == "scenario":
        response = getattr(scenario, "response", None)
    if halt_on is None and scenario.halt_on_prediction and response is None:
        halt_on = "dbf"
    return simulate(
        scenario.grid, scenario.start, scenario.goal, apf=scenario.apf, lidar=scenario.lidar,
        predictors=default_predictors(scenario, gamma, keep_areas),
        max_steps=scenario.max_steps, stuck=scenario.stuck, halt_on=halt_on,
        vehicle=scenario.vehicle,
        response=None if response is None else response.make(),
        trigger=None if response is None else response.trigger,
    )
