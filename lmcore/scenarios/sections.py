"""The one table between a scenario file's sections and the configuration dataclasses.

Scenario loading and saving (:mod:`lmcore.scenarios.scenario`), the random worlds
(:mod:`lmcore.analysis.worlds`) and the labs' sliders (:mod:`lmcore.labs.widgets.edits`) all
read this table, so a JSON key and the field it sets are written down once:

==============================  ======================  =====================================
scenario key                    ``Section.attr``        dataclass
==============================  ======================  =====================================
``apf``                         ``apf``                 :class:`~lmcore.config.ApfParams`
``sensor`` (``rays``)           ``lidar`` (``n_rays``)  :class:`~lmcore.config.Lidar`
``stuck``                       ``stuck``               :class:`~lmcore.config.StuckParams`
``vehicle``                     ``vehicle``             :class:`~lmcore.config.VehicleParams`
each predictor's ``section``    its ``name``            its ``params`` (:mod:`lmcore.predictors`)
==============================  ======================  =====================================

A predictor's JSON keys are its parameter dataclass's field names (``predictor.gamma`` is
``DbfParams.gamma``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, Callable, Mapping

from lmcore.config import ApfParams, Lidar, StuckParams, VehicleParams
from lmcore.predictors import predictors

__all__ = ["Section", "ROBOT_SECTIONS", "sections", "section", "params_from_json",
           "params_to_json", "with_value"]


@dataclass(frozen=True)
class Section:
    """One section of a scenario file and the dataclass it fills.

    Attributes
    ----------
    path : tuple of str
        Its JSON path, e.g. ``("sensor",)`` or ``("baselines", "method1")``.
    attr : str
        The :class:`~lmcore.scenarios.scenario.Scenario` attribute that holds it (for a
        predictor, its registry name).
    params : type
        The frozen dataclass.
    keys : Mapping of str to (str, callable)
        JSON key -> (dataclass field, converter of a JSON value that is not null).
    predictor : bool
        Whether it is a registered predictor's section.
    """

    path: tuple
    attr: str
    params: type
    keys: Mapping[str, tuple[str, Callable]]
    predictor: bool = False


#: The robot's own sections, in the order a scenario file is written.
ROBOT_SECTIONS = (
    Section(("apf",), "apf", ApfParams,
            {"xi": ("xi", float), "eta": ("eta", float), "step": ("step", float)}),
    Section(("sensor",), "lidar", Lidar,
            {"fov_deg": ("fov_deg", float), "rays": ("n_rays", int), "range": ("range", float)}),
    Section(("stuck",), "stuck", StuckParams,
            {"reverse_deg": ("reverse_deg", float), "window": ("window", int),
             "min_progress_fraction": ("min_progress_fraction", float)}),
    Section(("vehicle",), "vehicle", VehicleParams,
            {"model": ("model", str), "max_turn_deg": ("max_turn_deg", float),
             "goal_tolerance": ("goal_tolerance", float)}),
)

#: A dataclass field's annotation -> the converter of its (non-null) JSON value.
_CONVERTERS = {"float": float, "float | None": float, "int": int, "int | None": int,
               "bool": bool, "str": str, "str | None": str}


def _predictor_section(spec) -> Section:
    keys = {}
    for f in fields(spec.params):
        annotation = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        keys[f.name] = (f.name, _CONVERTERS.get(annotation, _same))
    return Section(tuple(spec.section), spec.name, spec.params, keys, predictor=True)


def _same(value: Any) -> Any:
    return value


def sections() -> tuple[Section, ...]:
    """Every section: ``apf`` and ``sensor``, the registered predictors' (the DBF's
    ``predictor`` first, as the scenario format writes it, then the others in registry
    order), then ``stuck`` and ``vehicle``: the order in which a scenario file is written."""
    robot = ROBOT_SECTIONS
    ours = sorted((_predictor_section(s) for s in predictors()),
                  key=lambda sec: sec.path[0] != "predictor")
    return robot[:2] + tuple(ours) + robot[2:]


def section(attr: str) -> Section:
    """The section whose ``attr`` is ``attr`` (``"lidar"``, ``"dbf"``, ...); KeyError if none."""
    for s in sections():
        if s.attr == attr:
            return s
    raise KeyError(attr)


def _json_section(data: Mapping, path: tuple) -> Mapping:
    for key in path:
        data = data.get(key, {})
    return data


def params_from_json(data: Mapping, sec: Section):
    """The dataclass of ``sec`` from a (validated) scenario object ``data``: the keys the
    file gives, the dataclass's defaults for the rest."""
    given = _json_section(data, sec.path)
    return sec.params(**{sec.keys[k][0]: None if v is None else sec.keys[k][1](v)
                         for k, v in given.items()})


def params_to_json(params, sec: Section) -> dict:
    """The JSON object of section ``sec`` for the dataclass ``params`` (every key written)."""
    out = {}
    for json_key, (name, convert) in sec.keys.items():
        value = getattr(params, name)
        out[json_key] = None if value is None else convert(value)
    return out


def with_value(params, sec: Section, json_key: str, value):
    """A copy of ``params`` with the field of ``json_key`` (in section ``sec``) set to the
    converted ``value`` (not validated: the scenario's checks do that)."""
    name, convert = sec.keys[json_key]
    return replace(params, **{name: None if value is None else convert(value)})
