"""Scoring a predictor against the ground truth (method.md section 7).

Per episode, the first alarm of each method counts (a real robot would stop there):

* **hit**: the episode gets stuck and the alarm came at most ``H`` steps (default 50) before
  ``stuck_step``; ``lead = stuck_step - alarm_step``. An alarm at ``stuck_step`` itself is a
  hit with lead 0.
* **early**: stuck, but the alarm came more than ``H`` steps before.
* **false_alarm**: an alarm in an episode that does not get stuck.
* **miss**: stuck with no alarm up to ``stuck_step``.
* **quiet**: not stuck and no alarm (a true negative).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Iterable, Sequence

import numpy as np

__all__ = ["Score", "score_alarm", "score_episode", "Summary", "summarize",
           "dbf_alarm_step", "gamma_sweep"]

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
