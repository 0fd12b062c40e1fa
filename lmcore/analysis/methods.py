"""The methods the benchmark scores, each with a per-step score whose threshold is its alarm.

A **method** is what a table row names (Method I, Method II, the DBF with our hypothesis
life, the DBF with the paper's literal life, and the trivial baselines); a **variant** is one
setting of a method's free parameters other than its threshold (Method I's ``edge_runs`` and
``beta``). Every variant runs in every episode (they observe the same trajectory), and its
per-step score is reduced to the first step at which its running maximum reaches each
threshold of its grid (higher score = more alarm). The free parameters are then chosen on
the development split by the one rule of :func:`lmcore.analysis.evaluation.tune`, from
these stored crossings, without re-simulating.

=================  ===========================================  ===========================
method             score (alarm when score >= threshold)         threshold grid (default)
=================  ===========================================  ===========================
``method1``        ``-widest_gap`` (metres): alarm when the      ``-w_pass`` for ``w_pass``
                   widest gap is at most ``w_pass``              0.05 ... 3.0 m (0.6)
``method2``        ``-lambda_horizon / rho0``: alarm when the    ``-ratio`` for ``ratio``
                   horizon is under ``ratio * lambda_stag``      0.01 ... 1.0 (0.5)
``dbf``            ``bel_LM``                                    ``gamma`` 0.05 ... 0.99 (0.85)
``dbf_literal``    ``bel_LM``                                    as ``dbf``
``step``           ``t``                                         ``k`` 1 ... 300 (none)
``clearance``      fraction of rays returning a hit              0.05 ... 1.0 (none)
``force_ratio``    ``1 - |F_tot| / |F_att|``                     0.05 ... 1.0 (none)
``lookahead``      ``1 - (k - 1) / K`` for an imagined stall     ``k`` 1 ... 100 steps (30)
                   ``k`` steps ahead, 0 for none (ours)
``hazard``         ``P(stall within h steps)`` (ours)            0.01 ... 0.995 (0.5)
=================  ===========================================  ===========================

The default row of a method is its variant and threshold at the project's default
parameters (:class:`~lmcore.predictors.method1.Method1Params` and the others); the trivial
baselines have none. A predictor registered from outside (:func:`lmcore.predictors.register`)
is scored by its own alarm, one operating point, unless its spec names a ``score``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from lmcore.predictors import predictors, spec

__all__ = ["Variant", "Method", "GAMMAS", "W_PASS", "RATIOS", "LOOK_STEPS", "PROBABILITIES",
           "variants", "scored_methods", "methods", "method_colours", "registered"]

#: The DBF's thresholds ``gamma`` (0.85, the paper's, among them).
GAMMAS = tuple(round(0.05 * k, 2) for k in range(1, 20)) + (0.99,)

#: Method I's passage widths ``w_pass`` in metres (0.6, our default, among them; down to
#: 0.05 m, "no gap at all", so that a choice at the narrow end is not the grid's edge).
W_PASS = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0, 1.2, 1.5, 2.0, 2.5, 3.0)

#: Method II's ratios ``lambda_horizon / lambda_stagnation`` (0.5, Szczepanski's, among them).
RATIOS = (0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)

#: The look-ahead's alarm horizons ``k`` in imagined steps (30, our default, among them):
#: alarm when the imagined path stalls within ``k`` of its ``K`` steps.
LOOK_STEPS = (1, 2, 3, 5, 8, 10, 15, 20, 25, 30, 40, 50, 60, 70, 80, 90, 100)

#: The hazard's probability thresholds (0.5, our default, among them).
PROBABILITIES = (0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55,
                 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.88, 0.9, 0.92, 0.94, 0.95, 0.96, 0.97,
                 0.98, 0.99, 0.995)


@dataclass(frozen=True)
class Variant:
    """One setting of a method's parameters, run in every episode.

    Attributes
    ----------
    name : str
        Its column in ``episodes.csv``.
    method : str
        The method it belongs to.
    params : dict
        Its parameters other than the threshold, as shown in the tables.
    predictor : str or None
        The registered predictor it runs (``None``: a trivial baseline, scored from the
        simulator's records).
    change : callable or None
        ``params -> params`` of the registered predictor (``None``: its scenario's own).
    score : callable
        ``(predictor or None, step records, context) -> (steps, scores)``: the per-step
        score, higher meaning more alarm.
    thresholds : tuple of float
        Ascending.
    shown : tuple of float
        The threshold as its parameter reads (``w_pass`` for ``-w_pass``), same length.
    locates : bool
        Whether it predicts where the robot stalls (the DBF's ``X_lm``).
    probability : bool
        Whether its score is a probability of a stall to come, in [0, 1] (its per-step
        reliability is then kept: ``name_rel`` in ``episodes.csv``).
    """

    name: str
    method: str
    params: dict
    predictor: str | None
    change: Callable | None
    score: Callable
    thresholds: tuple
    shown: tuple
    locates: bool = False
    probability: bool = False


@dataclass(frozen=True)
class Method:
    """A row of the benchmark's tables.

    Attributes
    ----------
    name, label, colour : str
    parameter : str
        The name of its threshold as a parameter (``gamma``, ``w_pass``, ...).
    default : tuple or None
        ``(variant name, index into its thresholds)`` at the project's default parameters;
        ``None`` for the trivial baselines.
    trivial : bool
        A baseline a real predictor must beat.
    """

    name: str
    label: str
    colour: str
    parameter: str
    default: tuple | None
    trivial: bool = False


def _records_score(attr: str, sign: float = 1.0, scale=None):
    """The score of a predictor's records: ``sign * record.attr`` (divided by
    ``scale(context)``), ``nan`` (never an alarm) where the attribute is ``nan``."""
    def score(predictor, records, context):
        steps = np.array([r.t for r in predictor.records], dtype=int)
        v = np.array([getattr(r, attr) for r in predictor.records], dtype=float)
        if scale is not None:
            v = v / scale(context)
        v = sign * v
        v[~np.isfinite(v)] = np.nan  # an infinite horizon or no gap: no alarm
        return steps, v
    return score


def _baseline_score(name: str):
    def score(predictor, records, context):
        from lmcore.analysis.baselines import BASELINES

        steps = np.array([r.t for r in records], dtype=int)
        return steps, np.asarray(BASELINES[name][1](records), dtype=float)
    return score


def _dbf_life(literal: bool):
    return lambda p: replace(p, recheck_parallel=not literal, drop_when_passed=not literal)


def _method1(edge_runs: bool, beta_deg: float):
    return lambda p: replace(p, edge_runs=edge_runs, beta_deg=beta_deg)


def _builtin() -> tuple[tuple[Method, ...], tuple[Variant, ...]]:
    from lmcore.analysis.baselines import BASELINES

    ms, vs = [], []
    m1 = spec("method1")
    ms.append(Method("method1", m1.label, m1.colour, "w_pass", ("method1", len(W_PASS) - 1 - W_PASS.index(0.6))))
    thr = tuple(-w for w in reversed(W_PASS))
    for edge, beta, name in ((True, 90.0, "method1"), (False, 90.0, "method1_strict"),
                             (True, 45.0, "method1_b45"), (False, 45.0, "method1_b45_strict")):
        vs.append(Variant(name, "method1", {"edge_runs": edge, "beta_deg": beta}, "method1",
                          _method1(edge, beta), _records_score("widest_gap", -1.0),
                          thr, tuple(reversed(W_PASS))))
    m2 = spec("method2")
    ms.append(Method("method2", m2.label, m2.colour, "ratio",
                     ("method2", len(RATIOS) - 1 - RATIOS.index(0.5))))
    vs.append(Variant("method2", "method2", {}, "method2",
                      lambda p: replace(p, lambda_stagnation=None),
                      _records_score("horizon", -1.0, scale=lambda c: c.lidar.range),
                      tuple(-r for r in reversed(RATIOS)), tuple(reversed(RATIOS))))
    d = spec("dbf")
    ms.append(Method("dbf", "DBF (our hypothesis life)", d.colour, "gamma",
                     ("dbf", GAMMAS.index(0.85))))
    ms.append(Method("dbf_literal", "DBF (paper's literal life)", "#7b4173", "gamma",
                     ("dbf_literal", GAMMAS.index(0.85))))
    for literal, name in ((False, "dbf"), (True, "dbf_literal")):
        vs.append(Variant(name, name, {}, "dbf", _dbf_life(literal),
                          _records_score("bel_lm"), GAMMAS, GAMMAS, locates=True,
                          probability=True))
    look = spec("lookahead")
    k_max = look.params().horizon_steps
    ms.append(Method("lookahead", look.label, look.colour, "k",
                     ("lookahead", len(LOOK_STEPS) - 1 - LOOK_STEPS.index(30))))
    vs.append(Variant("lookahead", "lookahead", {}, "lookahead", None,
                      _records_score("score"),
                      tuple(1.0 - (k - 1) / k_max for k in reversed(LOOK_STEPS)),
                      tuple(reversed(LOOK_STEPS)), locates=True))
    hz = spec("hazard")
    ms.append(Method("hazard", hz.label, hz.colour, "p", ("hazard", PROBABILITIES.index(0.5))))
    vs.append(Variant("hazard", "hazard", {}, "hazard", None, _records_score("hazard"),
                      PROBABILITIES, PROBABILITIES, locates=True, probability=True))
    colours = {"step": "#7f7f7f", "clearance": "#bcbd22", "force_ratio": "#17becf"}
    short = {"step": ("alarm at step k (trivial)", "k"),
             "clearance": ("ray-hit fraction (trivial)", "fraction"),
             "force_ratio": ("force ratio (trivial)", "1-|F_tot|/|F_att|")}
    for name, (label, _fn, grid) in BASELINES.items():
        label, parameter = short.get(name, (f"{label} (trivial)", "threshold"))
        ms.append(Method(name, label, colours.get(name, "#aaaaaa"), parameter, None,
                         trivial=True))
        vs.append(Variant(name, name, {}, None, None, _baseline_score(name),
                          tuple(float(g) for g in grid), tuple(float(g) for g in grid)))
    return tuple(ms), tuple(vs)


def _own_alarm(predictor, records, context):
    """A registered predictor without a score: 1 at and after its alarm step, else 0."""
    steps = np.array([r.t for r in records], dtype=int)
    a = predictor.alarm
    return steps, (np.zeros(steps.size) if a is None else (steps >= a.step).astype(float))


def _catalogue():
    ms, vs = _builtin()
    known = {v.predictor for v in vs}
    extra_m, extra_v = [], []
    for s in predictors():
        if s.name in known:
            continue
        extra_m.append(Method(s.name, s.label, s.colour, "alarm", (s.name, 0)))
        if s.score is not None:
            fn = _records_score(s.score)
            grid = GAMMAS
        else:
            fn, grid = _own_alarm, (0.5,)
        extra_v.append(Variant(s.name, s.name, {}, s.name, None, fn, grid, grid))
    return ms + tuple(extra_m), vs + tuple(extra_v)


def scored_methods() -> dict[str, Method]:
    """Every method of the tables, in display order: the built-in predictors, the trivial
    baselines, then any registered from outside."""
    return {m.name: m for m in _catalogue()[0]}


def variants() -> dict[str, Variant]:
    """Every variant run in each episode (the columns of ``episodes.csv``), in order."""
    return {v.name: v for v in _catalogue()[1]}


def methods() -> dict[str, str]:
    """The methods' labels, in display order."""
    return {m.name: m.label for m in scored_methods().values()}


def method_colours() -> dict[str, str]:
    """Each method's colour (the registry's for the predictors)."""
    return {m.name: m.colour for m in scored_methods().values()}


def registered(method: str):
    """The registered predictor (:class:`~lmcore.predictors.PredictorSpec`) a method runs."""
    v = next(v for v in variants().values() if v.method == method)
    if v.predictor is None:
        raise KeyError(f"{method} is a trivial baseline, no registered predictor")
    return spec(v.predictor)

