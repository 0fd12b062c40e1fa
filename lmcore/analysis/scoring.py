"""Scoring a predictor against the ground truth (method.md section 7).

Per episode, the first alarm of each method counts (a real robot would stop there):

* **hit**: the episode gets stuck and the alarm came at most ``H`` steps (default 50) before
  ``stuck_step``; ``lead = stuck_step - alarm_step``. An alarm at ``stuck_step`` itself is a
  hit with lead 0.
* **early**: stuck, but the alarm came more than ``H`` steps before.
* **false_alarm**: an alarm in an episode that does not get stuck.
* **miss**: stuck with no alarm up to ``stuck_step``.
* **quiet**: not stuck and no alarm (a true negative).

These are the classes of one episode as the labs and exercises show it, with the convention
of the paper's Table 1 (a method "detects" at the stall step). The benchmark over many
episodes is stricter (:mod:`lmcore.analysis.evaluation`, method.md section 7): a hit there
needs a lead of at least 1 step and at most ``H`` = 30, an alarm on the stall step is "at
the stall" (no hit), and stalls before step 10 are left out.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
import math
from typing import Iterable, Sequence

import numpy as np

from lmcore.method.simulator import Alarm, Episode
from lmcore.predictors.dbf import dbf_alarm

__all__ = ["Score", "score_alarm", "score_episode", "Summary", "summarize",
           "dbf_alarm_step", "gamma_sweep", "RescoreError", "ALARM_BUILDERS", "rescorable",
           "rescore", "rescored", "rescore_dbf", "rescored_episode"]

CATEGORIES = ("hit", "early", "false_alarm", "miss", "quiet")


@dataclass(frozen=True)
class Score:
    """One method on one episode.

    Attributes
    ----------
    category : str
        One of ``hit``, ``early``, ``false_alarm``, ``miss``, ``quiet``.
    alarm_step : int or None
        First alarm step (``None`` when it never fired).
    stuck_step : int or None
        Ground-truth stuck step.
    lead : int or None
        ``stuck_step - alarm_step`` in steps, for hits and early alarms.
    """

    category: str
    alarm_step: int | None
    stuck_step: int | None
    lead: int | None


def score_alarm(alarm_step: int | None, stuck_step: int | None, horizon: int = 50) -> Score:
    """Classify one first alarm against the ground truth.

    Parameters
    ----------
    alarm_step : int or None
        The method's first alarm step, ``None`` if it never fired.
    stuck_step : int or None
        The step the episode got stuck at, ``None`` if it did not.
    horizon : int
        ``H``: an alarm more than ``H`` steps before the stall is ``early``.

    Returns
    -------
    Score
    """
    if stuck_step is None:
        return Score("quiet" if alarm_step is None else "false_alarm", alarm_step, None, None)
    if alarm_step is None or alarm_step > stuck_step:
        return Score("miss", None, stuck_step, None)
    lead = stuck_step - alarm_step
    return Score("hit" if lead <= horizon else "early", alarm_step, stuck_step, lead)


def score_episode(episode, horizon: int = 50) -> dict[str, Score]:
    """Score every predictor of an :class:`~lmcore.method.simulator.Episode`.

    Returns
    -------
    dict of str to Score
        Keyed by predictor name.
    """
    return {
        name: score_alarm(None if alarm is None else alarm.step, episode.stuck_step, horizon)
        for name, alarm in episode.predictions.items()
    }


@dataclass(frozen=True)
class Summary:
    """Precision, recall and lead of one method over many episodes.

    Attributes
    ----------
    counts : dict of str to int
        Episodes per category.
    precision : float
        ``hits / (hits + early + false alarms)``; ``nan`` with no alarm at all.
    recall : float
        ``hits / (stuck episodes)``; ``nan`` with no stuck episode.
    lead_median, lead_q1, lead_q3 : float
        Quartiles of the hits' lead in steps (``nan`` with no hit).
    """

    counts: dict
    precision: float
    recall: float
    lead_median: float
    lead_q1: float
    lead_q3: float


def summarize(scores: Iterable[Score]) -> Summary:
    """Aggregate :class:`Score` objects of one method into a :class:`Summary`."""
    scores = list(scores)
    counts = {c: sum(s.category == c for s in scores) for c in CATEGORIES}
    alarms = counts["hit"] + counts["early"] + counts["false_alarm"]
    stuck = counts["hit"] + counts["early"] + counts["miss"]
    precision = counts["hit"] / alarms if alarms else math.nan
    recall = counts["hit"] / stuck if stuck else math.nan
    leads = np.array([s.lead for s in scores if s.category == "hit"], dtype=float)
    if leads.size:
        q1, med, q3 = (float(v) for v in np.percentile(leads, [25, 50, 75]))
    else:
        q1 = med = q3 = math.nan
    return Summary(counts, precision, recall, med, q1, q3)


def dbf_alarm_step(beliefs: Sequence[float], gamma: float, steps: Sequence[int] | None = None):
    """First step whose belief reaches ``gamma``, from a recorded belief trace.

    The Bayesian predictor only observes, and nothing in it but the alarm depends on
    ``gamma``, so a recorded trace answers the alarm step for every ``gamma`` without
    re-simulating.

    Parameters
    ----------
    beliefs : sequence of float
        ``bel_LM`` per step (``nan`` where no hypothesis lived).
    gamma : float
        Threshold in (0, 1].
    steps : sequence of int, optional
        The step index of each belief (default ``0..len-1``).

    Returns
    -------
    int or None
    """
    b = np.asarray(beliefs, dtype=float)
    above = np.flatnonzero(np.nan_to_num(b, nan=-1.0) >= gamma)
    if above.size == 0:
        return None
    i = int(above[0])
    return i if steps is None else int(steps[i])


def gamma_sweep(episodes, gammas: Sequence[float], horizon: int = 50) -> list[Summary]:
    """The Bayesian predictor's :class:`Summary` for every ``gamma`` over a set of episodes.

    Parameters
    ----------
    episodes : sequence of Episode
        Episodes simulated with a ``"dbf"`` predictor observing.
    gammas : sequence of float
        Thresholds to evaluate.
    horizon : int
        ``H`` of :func:`score_alarm`.

    Returns
    -------
    list of Summary
        One per ``gamma``.
    """
    traces = []
    for ep in episodes:
        recs = ep.predictors["dbf"].records
        traces.append(([r.bel_lm for r in recs], [r.t for r in recs], ep.stuck_step))
    out = []
    for g in gammas:
        out.append(summarize(score_alarm(dbf_alarm_step(b, g, t), stuck, horizon)
                             for b, t, stuck in traces))
    return out


# --------------------------------------------------------------------------- another threshold
class RescoreError(ValueError):
    """A stored episode cannot say what a predictor would do at another threshold: simulate
    the scenario again at that threshold instead (``run_scenario(scenario, gamma=...)``, or
    the scenario with the predictor's parameters changed).

    Raised when the episode has no such predictor (or one without its world), when the
    predictor has no score and threshold in its :class:`~lmcore.predictors.PredictorSpec`
    or no way to rebuild its alarm (:data:`ALARM_BUILDERS`), and when its alarm stopped
    the robot (``halt_on`` it): the trajectory itself then depends on the threshold.
    """


def _dbf_builder(episode, dbf, rec, gamma: float) -> Alarm:
    """What :class:`~lmcore.predictors.dbf.DbfPredictor` builds at its record ``rec`` (its
    own function, :func:`~lmcore.predictors.dbf.dbf_alarm`)."""
    return dbf_alarm(rec.t, episode.records[rec.t].position, rec.x_lm, rec.bel_lm, gamma,
                     dbf.context.apf.step)


def _lookahead_builder(episode, look, rec, threshold: float) -> Alarm:
    """What :class:`~lmcore.predictors.lookahead.LookaheadPredictor` builds at ``rec`` (the
    same fields and sentence as its ``observe``)."""
    x_lm = rec.x_lm
    return Alarm(step=rec.t, belief=rec.score, x_lm=np.array(x_lm, dtype=float),
                 steps_remaining=rec.steps_ahead, message=(
                     f"Look-ahead: the imagined robot stalls {rec.steps_ahead} steps ahead at "
                     f"({x_lm[0]:.2f}, {x_lm[1]:.2f}) m (score {rec.score:.2f} >= "
                     f"{threshold:.2f})"))


def _hazard_builder(episode, hazard, rec, threshold: float) -> Alarm:
    """What :class:`~lmcore.predictors.hazard.HazardPredictor` builds at ``rec`` (the same
    fields and sentence as its ``observe``)."""
    steps = x_lm = None
    if rec.x_lm is not None:
        x_lm = np.array(rec.x_lm, dtype=float)
        position = episode.records[rec.t].position
        steps = int(math.ceil(math.hypot(*(x_lm - position)) / hazard.context.apf.step))
    return Alarm(step=rec.t, belief=rec.hazard, x_lm=x_lm, steps_remaining=steps,
                 message=(f"hazard: P(stall within {hazard.model.horizon} steps) "
                          f"= {rec.hazard:.2f} >= {threshold:.2f}"))


#: How each re-scorable predictor builds its alarm from one of its records, by name:
#: ``builder(episode, predictor, record, threshold) -> Alarm``, the very fields its
#: ``observe`` gives (an Alarm is more than its step: the readout shows its belief, place
#: and sentence). A predictor registered elsewhere adds its own here; one without a builder
#: is not re-scored (:class:`RescoreError`: callers simulate again).
ALARM_BUILDERS = {"dbf": _dbf_builder, "lookahead": _lookahead_builder,
                  "hazard": _hazard_builder}


def rescorable(name: str) -> bool:
    """Whether a stored episode answers predictor ``name``'s alarm at any threshold: its
    registry entry names a per-step ``score`` and the parameter that is its ``threshold``,
    and :data:`ALARM_BUILDERS` can rebuild its alarm.

    Parameters
    ----------
    name : str
        A registered predictor's name (False for any other).

    Returns
    -------
    bool
    """
    from lmcore.predictors import predictors

    entry = next((s for s in predictors() if s.name == name), None)
    return (entry is not None and entry.score is not None and entry.threshold is not None
            and name in ALARM_BUILDERS)


def _who(name: str) -> str:
    """The predictor in a sentence (``"the DBF"``, ``"the Look-ahead (ours)"``)."""
    if name == "dbf":
        return "the DBF"
    from lmcore.predictors import predictors

    entry = next((s for s in predictors() if s.name == name), None)
    return f"the {entry.label if entry is not None else repr(name)}"


def _spec_of(name: str):
    """The registry entry of a re-scorable ``name``, or :class:`RescoreError`."""
    from lmcore.predictors import predictors

    entry = next((s for s in predictors() if s.name == name), None)
    if entry is None or entry.score is None or entry.threshold is None:
        raise RescoreError(f"{name!r} has no per-step score and threshold in the registry: "
                           "simulate again")
    if name not in ALARM_BUILDERS:
        raise RescoreError(f"no way to rebuild {_who(name)}'s alarm from its records "
                           "(scoring.ALARM_BUILDERS): simulate again")
    return entry


def _predictor_of(episode, name: str):
    """The episode's predictor ``name``, or :class:`RescoreError`."""
    predictor = episode.predictors.get(name)
    if predictor is None:
        raise RescoreError(f"the episode has no {name!r} predictor to re-score")
    if getattr(predictor, "context", None) is None:
        raise RescoreError(f"the episode's {name!r} predictor never saw an episode (no context)")
    return predictor


def _halted_by(episode, predictor) -> bool:
    """Whether the predictor's alarm may be what stopped the episode (outcome ``halted``
    at its alarm step): then its records end at that alarm."""
    return (episode.outcome == "halted" and predictor.alarm is not None
            and predictor.alarm.step == episode.steps)


def _fires(rec, score: str, threshold: float) -> bool:
    """A record's alarm flag at ``threshold``: its score reaches it (a missing or ``nan``
    score never does), and, for a record with an ``active`` flag (the DBF's), it is
    active: the rule every re-scorable predictor's ``observe`` applies."""
    value = getattr(rec, score)
    return (getattr(rec, "active", True) and value is not None and not math.isnan(value)
            and value >= threshold)


def rescore(episode: Episode, name: str, threshold: float) -> Alarm | None:
    """The alarm predictor ``name`` would have raised at ``threshold``, from its stored
    records.

    For a predictor whose registry entry (:class:`~lmcore.predictors.PredictorSpec`) names
    a ``score`` and a ``threshold``, nothing but the alarm depends on the threshold (the
    entry says so), so the per-step scores it stored answer every threshold without
    simulating again: the alarm is at the first step whose score reaches it, built as the
    predictor builds it (:data:`ALARM_BUILDERS`), equal to the alarm of a simulation at that
    threshold (tests/test_rescore.py, tests/test_explorer_ours.py).

    Parameters
    ----------
    episode : Episode
        An episode simulated with predictor ``name`` observing, at any threshold.
    name : str
        A re-scorable predictor (:func:`rescorable`): ``"dbf"`` (its ``gamma`` on
        ``bel_lm``), ``"lookahead"`` (``threshold`` on ``score``), ``"hazard"``
        (``threshold`` on ``hazard``).
    threshold : float
        The threshold on its score (dimensionless).

    Returns
    -------
    Alarm or None
        None when no step reaches ``threshold``.

    Raises
    ------
    RescoreError
        When the stored records cannot answer: no such predictor, not re-scorable, or the
        episode was stopped by this predictor's alarm (outcome ``"halted"`` at its alarm
        step): its records then end at the old alarm. Callers catch it and simulate again.
    """
    entry = _spec_of(name)
    predictor = _predictor_of(episode, name)
    if _halted_by(episode, predictor):
        raise RescoreError(
            f"the episode was stopped by {_who(name)}'s alarm at step {episode.steps} "
            f"(halt_on={name!r}): at another {entry.threshold} the trajectory differs; "
            "simulate again")
    build = ALARM_BUILDERS[name]
    for rec in predictor.records:
        if _fires(rec, entry.score, threshold):
            return build(episode, predictor, rec, threshold)
    return None


def rescored(episode: Episode, name: str, threshold: float,
             halt_on: str | None = None) -> Episode:
    """The episode as a simulation at predictor ``name``'s ``threshold`` would have given
    it, re-scored.

    A copy of ``episode`` whose predictor ``name`` is a copy with its threshold parameter
    (the registry's ``threshold``, e.g. the DBF's ``gamma``) set, its ``alarm``
    (:func:`rescore`) and its records' ``alarm`` flags of ``threshold``. The trajectory,
    the ground truth, the other predictors and everything else the predictor stored are
    the same objects as in ``episode`` (shared, not copied: nothing of them depends on the
    threshold). ``episode`` itself is not changed.

    Parameters
    ----------
    episode : Episode
        An episode simulated with predictor ``name`` observing.
    name : str
        A re-scorable predictor (:func:`rescorable`).
    threshold : float
        Its new threshold (dimensionless).
    halt_on : str, optional
        The ``halt_on`` the episode was simulated with (an Episode does not record it).

    Returns
    -------
    Episode
        Equal, field by field, to a simulation at that threshold.

    Raises
    ------
    RescoreError
        With ``halt_on=name`` (the predictor's alarm stops the robot, so the trajectory
        depends on the threshold), and whenever :func:`rescore` raises. Callers simulate
        again.
    """
    entry = _spec_of(name)
    if halt_on == name:
        raise RescoreError(f"{_who(name)}'s alarm stops this episode (halt_on={name!r}): at "
                           f"another {entry.threshold} the trajectory differs; simulate again")
    old = _predictor_of(episode, name)
    alarm = rescore(episode, name, threshold)
    new = copy.copy(old)  # the same context and state; its own params, alarm and records
    new.params = replace(old.params, **{entry.threshold: threshold})
    new.alarm = alarm
    records = []
    for rec in old.records:
        flag = _fires(rec, entry.score, threshold)  # the predictor's own alarm flag
        records.append(rec if rec.alarm == flag else replace(rec, alarm=flag))
    new.records = records
    return replace(episode, predictors={**episode.predictors, name: new})


def rescore_dbf(episode: Episode, gamma: float) -> Alarm | None:
    """The alarm the DBF would have raised at threshold ``gamma``, from the stored records.

    :func:`rescore` for the DBF. Nothing in the Bayesian predictor but its alarm depends
    on ``gamma`` (it only observes), so the belief trace it stored
    (``episode.predictors["dbf"].records``) answers every ``gamma`` without simulating
    again: the alarm is at the first step whose hypothesis lives with ``bel_LM >= gamma``,
    and every field is what :class:`~lmcore.predictors.dbf.DbfPredictor` builds there (its
    ``_make_alarm``): the same ``step``, ``belief``, ``x_lm``, ``steps_remaining`` and
    ``message``, equal to the alarm of ``run_scenario(scenario, gamma=gamma)``
    (tests/test_rescore.py).

    Parameters
    ----------
    episode : Episode
        An episode simulated with a ``"dbf"`` predictor observing
        (:func:`lmcore.analysis.experiment.run_scenario`), at any ``gamma``.
    gamma : float
        The threshold on ``bel_LM``, in (0, 1] (dimensionless).

    Returns
    -------
    Alarm or None
        ``step`` (time step), ``belief`` (``bel_LM`` there), ``x_lm`` (metres, shape (2,),
        a copy), ``steps_remaining`` (``ceil(|X_lm - X(t)| / Delta)`` steps) and
        ``message``; None when no step reaches ``gamma``.

    Raises
    ------
    RescoreError
        When the stored trace cannot answer: no ``"dbf"`` predictor, or the episode was
        stopped by the DBF's own alarm (``run_scenario(..., halt_on="dbf")``, or a scenario
        with ``halt_on_prediction``; seen as the outcome ``"halted"`` at the DBF's alarm
        step). Then the trace ends at the old alarm, and at another ``gamma`` the robot
        would have stopped elsewhere or gone on: the re-scored episode would not be the
        re-simulated one. Callers catch it and simulate again.

    Notes
    -----
    An episode stopped by another predictor's alarm (``halt_on="method1"``) re-scores
    exactly: its trajectory does not depend on ``gamma``. Which predictor halted is not
    stored in an :class:`~lmcore.method.simulator.Episode`, so a halt at the DBF's own alarm
    step is taken to be the DBF's. Only the stored records are read; the episode is not
    changed. Cost: one pass over the records (~0.1 ms for a thousand steps).
    """
    return rescore(episode, "dbf", gamma)


def rescored_episode(episode: Episode, gamma: float, halt_on: str | None = None) -> Episode:
    """The episode as a simulation at threshold ``gamma`` would have given it, re-scored.

    :func:`rescored` for the DBF: a copy of ``episode`` whose ``"dbf"`` predictor is a
    copy with ``params.gamma``, ``alarm`` (:func:`rescore_dbf`) and the records' ``alarm``
    flags of ``gamma``. The trajectory, the ground truth, the other predictors, the DBF's
    beliefs and hypotheses are the same objects as in ``episode`` (shared, not copied:
    nothing of them depends on ``gamma``). ``episode`` itself is not changed.

    Parameters
    ----------
    episode : Episode
        An episode simulated with a ``"dbf"`` predictor observing.
    gamma : float
        The threshold on ``bel_LM``, in (0, 1] (dimensionless).
    halt_on : str, optional
        The ``halt_on`` the episode was simulated with (``run_scenario`` halts on
        ``"dbf"`` when the scenario sets ``halt_on_prediction``); an Episode does not
        record it.

    Returns
    -------
    Episode
        Equal, field by field, to ``run_scenario(scenario, gamma=gamma)`` (the records'
        arrays are the same values).

    Raises
    ------
    RescoreError
        With ``halt_on="dbf"`` (the DBF's alarm stops the robot, so the trajectory depends
        on ``gamma``), and whenever :func:`rescore_dbf` raises. Callers simulate again.
    """
    return rescored(episode, "dbf", gamma, halt_on=halt_on)
