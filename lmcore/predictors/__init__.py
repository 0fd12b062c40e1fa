"""The local-minimum predictors (method.md sections 5-6) and their one registry.

A predictor is one module that implements the
:class:`~lmcore.method.simulator.Predictor` protocol (``reset(context)``,
``observe(record) -> Alarm | None``, ``alarm``, ``records``), with a frozen dataclass of its
parameters and the JSON Schema of its section of a scenario file. One
:class:`PredictorSpec` in :data:`BUILTIN` (or one call of :func:`register`) makes it known to
everything else: scenario files (its section is read, validated and written), the episodes
of :func:`lmcore.analysis.experiment.run_scenario`, ``lmcore run --json``, the benchmark's
rows, the figures' colours and the labs' tables all read :func:`predictors`.

>>> [spec.name for spec in predictors()]
['method1', 'method2', 'dbf', 'lookahead', 'hazard']
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from lmcore.predictors import dbf, hazard, lookahead, method1, method2

__all__ = ["PredictorSpec", "BUILTIN", "register", "unregister", "predictors", "spec"]


@dataclass(frozen=True)
class PredictorSpec:
    """Everything the rest of lmcore needs to know of one predictor.

    Attributes
    ----------
    name : str
        Its key: in ``Episode.predictors``, ``lmcore run --json``'s ``predictions``, the
        benchmark's ``method`` column and ``Scenario.predictor_params``.
    label : str
        Its name for people (tables, legends, the explorer).
    colour : str
        Its one colour in every figure and lab (a Matplotlib colour).
    section : tuple of str
        Where its parameters live in a scenario file, e.g. ``("predictor",)`` or
        ``("baselines", "method1")``.
    params : type
        The frozen dataclass of its parameters; ``params()`` gives the method's defaults, and
        the section's JSON keys are its field names.
    schema : Mapping
        The JSON Schema of its section (an object with ``additionalProperties: false``).
    factory : callable
        ``factory(params, keep_areas) -> Predictor``: a fresh predictor for one episode
        (``keep_areas``: keep per-step copies of what only drawing needs).
    score : str or None
        The attribute of its per-step records that its threshold is applied to (the DBF's
        ``bel_lm``), or None when it has no such score.
    threshold : str or None
        The parameter that is that threshold (the DBF's ``gamma``), or None.
    """

    name: str
    label: str
    colour: str
    section: tuple
    params: type
    schema: Mapping = field(repr=False)
    factory: Callable[[Any, bool], Any] = field(repr=False)
    score: str | None = None
    threshold: str | None = None

    def make(self, params=None, keep_areas: bool = True):
        """A fresh predictor with ``params`` (default: the method's defaults)."""
        return self.factory(self.params() if params is None else params, keep_areas)


#: The predictors lmcore ships, in display order.
BUILTIN = (
    PredictorSpec("method1", "Method I", "#ff7f0e", ("baselines", "method1"),
                  method1.Method1Params, method1.SCHEMA,
                  lambda params, keep_areas: method1.Method1Predictor(params)),
    PredictorSpec("method2", "Method II", "#8c564b", ("baselines", "method2"),
                  method2.Method2Params, method2.SCHEMA,
                  lambda params, keep_areas: method2.Method2Predictor(params)),
    PredictorSpec("dbf", "DBF (the paper's method)", "#9467bd", ("predictor",),
                  dbf.DbfParams, dbf.SCHEMA,
                  lambda params, keep_areas: dbf.DbfPredictor(params, keep_areas=keep_areas),
                  score="bel_lm", threshold="gamma"),
    PredictorSpec("lookahead", "Look-ahead (ours)", "#637939", ("ours", "lookahead"),
                  lookahead.LookaheadParams, lookahead.SCHEMA,
                  lambda params, keep_areas: lookahead.LookaheadPredictor(
                      params, keep_areas=keep_areas),
                  score="score", threshold="threshold"),
    PredictorSpec("hazard", "Hazard (ours, learned)", "#393b79", ("ours", "hazard"),
                  hazard.HazardParams, hazard.SCHEMA,
                  lambda params, keep_areas: hazard.HazardPredictor(
                      params, keep_areas=keep_areas),
                  score="hazard", threshold="threshold"),
)

_REGISTRY: dict[str, PredictorSpec] = {s.name: s for s in BUILTIN}


def register(new: PredictorSpec) -> PredictorSpec:
    """Add a predictor (after the built-in ones, in the order of registration).

    Raises
    ------
    ValueError
        For a name already registered, or a section another predictor or the scenario
        format already uses.
    """
    if new.name in _REGISTRY:
        raise ValueError(f"a predictor named {new.name!r} is already registered")
    taken = {s.section for s in _REGISTRY.values()}
    if new.section in taken or new.section[:1] in {(k,) for k in _RESERVED}:
        raise ValueError(f"the scenario section {'.'.join(new.section)} is already taken")
    _REGISTRY[new.name] = new
    return new


def unregister(name: str) -> None:
    """Remove a registered predictor (the built-in ones stay)."""
    if name in {s.name for s in BUILTIN}:
        raise ValueError(f"{name!r} is built in")
    _REGISTRY.pop(name, None)


def predictors() -> tuple[PredictorSpec, ...]:
    """Every registered predictor, in display order."""
    return tuple(_REGISTRY.values())


def spec(name: str) -> PredictorSpec:
    """The registered predictor ``name`` (KeyError naming the registered ones)."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"no predictor {name!r} (registered: {', '.join(_REGISTRY)})") from None


#: Top-level keys of a scenario file that are not predictor sections.
_RESERVED = ("version", "name", "description", "map", "start", "goal", "apf", "sensor", "stuck",
             "vehicle", "halt_on_prediction", "max_steps", "response")
