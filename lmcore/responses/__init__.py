"""What the vehicle does about a trap: the responses and their one registry.

The paper predicts a local minimum in order to act before the vehicle is stuck ("ask for
help from a human, or re-plan an alternate trajectory") and, after a stall, assumes random
moves. A **response** closes that loop inside :func:`lmcore.method.simulator.simulate`: it is
told the trigger predictor's first alarm and every stall of the stuck detector, and each step
it may steer (:class:`~lmcore.method.simulator.Steer`: a sub-goal in place of ``X_g``,
virtual obstacle points, a commanded direction, or holding still).

=====================  =========================================================  ==========
response               what it does                                               acts at
=====================  =========================================================  ==========
``random_walk``        seeded random moves for a stated number of steps, then     the stall
                       the APF again (Barraquand and Latombe's escape)
``virtual_obstacle``   a repulsive point where the vehicle stalled                the stall
``replan``             a minimum-cost path on the map seen so far, followed as    the alarm
                       APF sub-goals, re-planned when it is blocked
``ask_human``          halt, ask for a waypoint, drive to it, then the goal       the alarm
=====================  =========================================================  ==========

Every response also acts at a stall (an alarm that never came is a stall), and the predictor
that triggers it is a free choice (``trigger``): the response and the predictor are
independent. One module per response, each with a frozen dataclass of its parameters, the
JSON Schema of its section and a ``SPEC``; :func:`responses` lists them.

>>> [s.name for s in responses()]
['random_walk', 'virtual_obstacle', 'replan', 'ask_human']
"""

from __future__ import annotations

from dataclasses import dataclass, field
import importlib
from typing import Any, Callable, Mapping

__all__ = ["ResponseSpec", "ResponseChoice", "BUILTIN", "responses", "spec", "make",
           "section_schema", "STALL"]


@dataclass(frozen=True)
class ResponseSpec:
    """Everything the rest of lmcore needs to know of one response.

    Attributes
    ----------
    name : str
        Its key (``response.name`` in a scenario file, ``lmcore run --response``).
    label : str
        Its name for people.
    colour : str
        Its colour in figures.
    params : type
        The frozen dataclass of its parameters (field names are the JSON keys of its section).
    schema : Mapping
        The JSON Schema of its section.
    factory : callable
        ``factory(params) -> Response``.
    trigger : str or None
        The predictor whose alarm triggers it by default (None: it acts at stalls only).
    """

    name: str
    label: str
    colour: str
    params: type
    schema: Mapping = field(repr=False)
    factory: Callable[[Any], Any] = field(repr=False)
    trigger: str | None = None

    def make(self, params=None):
        """A fresh response with ``params`` (default: its defaults)."""
        return self.factory(self.params() if params is None else params)


#: The trigger that means "no predictor: act at the stall" (``--trigger stall``, JSON null).
STALL = "stall"


@dataclass(frozen=True)
class ResponseChoice:
    """A scenario's ``response`` section: which response, triggered by whom, with what.

    Attributes
    ----------
    name : str
        The response (:data:`BUILTIN`).
    trigger : str or None
        The registered predictor whose first alarm it acts on (None: at stalls only).
    params : dataclass
        Its parameters (:attr:`ResponseSpec.params`).
    """

    name: str
    trigger: str | None
    params: Any

    def make(self):
        """A fresh response for one episode."""
        return spec(self.name).make(self.params)

    @classmethod
    def of(cls, name: str, trigger: str | None = "default", params=None) -> "ResponseChoice":
        """The response ``name`` with its default trigger (``trigger="default"``), no
        trigger (None or ``"stall"``) or the predictor ``trigger``; default parameters."""
        s = spec(name)
        if trigger == "default":
            trigger = s.trigger
        if trigger == STALL:
            trigger = None
        return cls(name, trigger, s.params() if params is None else params)

    @classmethod
    def from_json(cls, data: Mapping) -> "ResponseChoice":
        """From a validated ``response`` object: ``{"name": ..., "trigger": ...,
        "<name>": {...parameters...}}`` (a missing trigger: the response's default)."""
        s = spec(data["name"])
        trigger = data.get("trigger", s.trigger)
        given = dict(data.get(s.name, {}))
        return cls(s.name, None if trigger in (None, STALL) else str(trigger),
                   s.params(**given))

    def to_json(self) -> dict:
        """The ``response`` object of a scenario file (every parameter written)."""
        from dataclasses import asdict

        return {"name": self.name, "trigger": self.trigger, self.name: asdict(self.params)}


def section_schema() -> dict:
    """The JSON Schema of a scenario file's ``response`` section, from every response's
    ``schema``."""
    import json

    specs = responses()
    props = {"name": {"description": "The response: " + ", ".join(s.name for s in specs) + ".",
                      "enum": [s.name for s in specs]},
             "trigger": {"description": "The predictor whose first alarm it acts on; null or "
                                        "\"stall\": at stalls only; absent: the response's "
                                        "default.",
                         "type": ["string", "null"], "minLength": 1, "maxLength": 100}}
    for s in specs:
        props[s.name] = json.loads(json.dumps(s.schema))
    return {"description": "What the vehicle does about a trap (extension; "
                           "docs/responses.md).",
            "type": "object", "additionalProperties": False, "required": ["name"],
            "properties": props}


#: The responses lmcore ships, in display order (one module each).
BUILTIN = ("random_walk", "virtual_obstacle", "replan", "ask_human")


def responses() -> tuple[ResponseSpec, ...]:
    """Every response, in display order."""
    return tuple(importlib.import_module(f"lmcore.responses.{n}").SPEC for n in BUILTIN)


def spec(name: str) -> ResponseSpec:
    """The response ``name`` (ValueError naming the known ones)."""
    if name not in BUILTIN:
        raise ValueError(f"no response {name!r} (have {', '.join(BUILTIN)})")
    return importlib.import_module(f"lmcore.responses.{name}").SPEC


def make(name: str, params=None):
    """A fresh response ``name`` with ``params`` (default: its defaults)."""
    return spec(name).make(params)
