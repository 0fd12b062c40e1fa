"""The methods the benchmark scores: every registered predictor (:mod:`lmcore.predictors`),
run as :data:`RUN_AS` says, and the benchmark's own :data:`VARIANTS` of them, with their
labels and colours (read by :mod:`lmcore.analysis.benchmark` and its figures)."""

from __future__ import annotations

from dataclasses import replace

from lmcore.predictors import predictors, spec

__all__ = ["RUN_AS", "VARIANTS", "methods", "method_colours", "scored_methods", "registered"]


#: How the benchmark runs a registered predictor when not with the scenario's parameters:
#: name -> (label, change of its parameters). The DBF runs with our hypothesis life.
RUN_AS = {"dbf": ("DBF (our hypothesis life)",
                  lambda p: replace(p, recheck_parallel=True, drop_when_passed=True))}

#: Runs of a registered predictor with other parameters, scored as methods of their own:
#: name -> (the registered predictor, label, colour, change of its parameters).
VARIANTS = {"dbf_literal": ("dbf", "DBF (paper's literal life)", "#7b4173",
                            lambda p: replace(p, recheck_parallel=False, drop_when_passed=False))}


def methods() -> dict[str, str]:
    """The methods scored, in display order, with their labels: every registered predictor
    (:mod:`lmcore.predictors`), then the :data:`VARIANTS`."""
    out = {s.name: RUN_AS.get(s.name, (s.label,))[0] for s in predictors()}
    out.update({name: v[1] for name, v in VARIANTS.items()})
    return out


def method_colours() -> dict[str, str]:
    """Each method's colour: the registry's, and the variants' own."""
    out = {s.name: s.colour for s in predictors()}
    out.update({name: v[2] for name, v in VARIANTS.items()})
    return out


def scored_methods() -> tuple[str, ...]:
    """The methods with a per-step score (the DBF's ``bel_lm``): their rows carry the score
    trace reduced to the first crossing of every threshold of :data:`GAMMAS`."""
    return tuple(m for m in methods() if registered(m).score is not None)


def registered(method: str):
    """The registered predictor (:class:`~lmcore.predictors.PredictorSpec`) a method runs."""
    return spec(VARIANTS[method][0] if method in VARIANTS else method)
