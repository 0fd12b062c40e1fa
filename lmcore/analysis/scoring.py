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
           "dbf_alarm_step", "gamma_sweep", "RescoreError", "rescore_dbf",
           "rescored_episode"]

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


# --------------------------------------------------------------------------- another gamma
class RescoreError(ValueError):
    """A stored episode cannot say what the DBF would do at another ``gamma``: simulate
    the scenario again at that ``gamma`` instead (``run_scenario(scenario, gamma=...)``).

    Raised when the episode has no ``"dbf"`` predictor (or one without its world), and when
    the DBF's alarm stopped the robot (``halt_on="dbf"``): the trajectory itself then
    depends on ``gamma``.
    """


def _dbf_of(episode):
    """The episode's DBF predictor, or :class:`RescoreError`."""
    dbf = episode.predictors.get("dbf")
    if dbf is None:
        raise RescoreError("the episode has no 'dbf' predictor to re-score")
    if getattr(dbf, "context", None) is None:
        raise RescoreError("the episode's DBF predictor never saw an episode (no context)")
    return dbf


def _halted_by_dbf(episode, dbf) -> bool:
    """Whether the DBF's alarm may be what stopped the episode (outcome ``halted`` at the
    DBF's alarm step): then its records end at that alarm."""
    return (episode.outcome == "halted" and dbf.alarm is not None
            and dbf.alarm.step == episode.steps)


def rescore_dbf(episode: Episode, gamma: float) -> Alarm | None:
    """The alarm the DBF would have raised at threshold ``gamma``, from the stored records.

    Nothing in the Bayesian predictor but its alarm depends on ``gamma`` (it only observes),
    so the belief trace it stored (``episode.predictors["dbf"].records``) answers every
    ``gamma`` without simulating again: the alarm is at the first step whose hypothesis
    lives with ``bel_LM >= gamma``, and every field is what
    :class:`~lmcore.predictors.dbf.DbfPredictor` builds there (its ``_make_alarm``): the
    same ``step``, ``belief``, ``x_lm``, ``steps_remaining`` and ``message``, equal to the
    alarm of ``run_scenario(scenario, gamma=gamma)`` (tests/test_rescore.py).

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
    dbf = _dbf_of(episode)
    if _halted_by_dbf(episode, dbf):
        raise RescoreError(
            f"the episode was stopped by the DBF's alarm at step {episode.steps} "
            "(halt_on='dbf'): at another gamma the trajectory differs; simulate again")
    for rec in dbf.records:
        if rec.active and rec.bel_lm >= gamma:
            return _alarm_at(episode, dbf, rec, gamma)
    return None


def _alarm_at(episode, dbf, rec, gamma: float) -> Alarm:
    """What the DBF builds at its record ``rec`` for ``gamma`` (its own function)."""
    return dbf_alarm(rec.t, episode.records[rec.t].position, rec.x_lm, rec.bel_lm, gamma,
                     dbf.context.apf.step)


def rescored_episode(episode: Episode, gamma: float, halt_on: str | None = None) -> Episode:
    """The episode as a simulation at threshold ``gamma`` would have given it, re-scored.

    A copy of ``episode`` whose ``"dbf"`` predictor is a copy with ``params.gamma``,
    ``alarm`` (:func:`rescore_dbf`) and the records' ``alarm`` flags of ``gamma``. The
    trajectory, the ground truth, the other predictors, the DBF's beliefs and hypotheses
    are the same objects as in ``episode`` (shared, not copied: nothing of them depends on
    ``gamma``). ``episode`` itself is not changed.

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
    if halt_on == "dbf":
        raise RescoreError("the DBF's alarm stops this episode (halt_on='dbf'): at another "
                           "gamma the trajectory differs; simulate again")
    dbf = _dbf_of(episode)
    alarm = rescore_dbf(episode, gamma)
    new = copy.copy(dbf)  # the same hypotheses and context; its own params, alarm, records
    new.params = replace(dbf.params, gamma=gamma)
    new.alarm = alarm
    records = []
    for rec in dbf.records:
        flag = rec.active and rec.bel_lm >= gamma  # DbfPredictor.observe's alarm flag
        records.append(rec if rec.alarm == flag else replace(rec, alarm=flag))
    new.records = records
    return replace(episode, predictors={**episode.predictors, "dbf": new})
