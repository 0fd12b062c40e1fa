"""What the vehicle does about a trap: the responses and their one registry.

The paper predicts a local minimum in order to act before the vehicle is stuck ("ask for
help from a human, or re-plan an alternate trajectory") and, after a stall, assumes random
moves. A **response** closes that loop inside :func:`lmcore.method.simulator.simulate`: it is
told the trigger predictor's first alarm and every stall of the stuck detector, and each step
it may steer (:class:`~lmcore.method.simulator.Steer`: a sub-goal in place of ``X_g``,
virtual obstacle points, a commanded direction, or holding still).

=====================  =====================================================  ==============
response               what it does                                           acts at
=====================  =====================================================  ==============
``random_walk``        seeded random moves for a stated number of steps, then  the stall
                       the APF again (Barraquand and Latombe's escape)
``virtual_obstacle``   a repulsive point where the vehicle stalled             the stall
``replan``             a minimum-cost path on the map seen so far, followed    the alarm
                       as APF sub-goals, re-planned when it is blocked
``ask_human``          halt, ask for a waypoint, drive to it, then the goal    the alarm
=====================  =====================================================  ==============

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

__all__ = ["ResponseSpec", "BUILTIN", "responses", "spec", "make"]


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
