"""Trivial predictors a real one must beat.

Each baseline turns an episode's :class:`~lmcore.method.simulator.StepRecord` list into a
per-step score; it alarms at the first step whose score reaches a threshold. Every score
is causal: the score of step ``t`` uses the record of step ``t`` only (so nothing later).

* ``step``: score = ``t``. "Alarm at step k" is the threshold ``k``: a predictor that
  knows nothing but the clock.
* ``clearance``: the fraction of rays with a return (finite range) at step ``t``, in
  [0, 1]: "alarm when much of the scan sees an obstacle".
* ``force_ratio``: score = ``1 - |F_tot| / |F_att|``: "alarm when the repulsion cancels
  much of the attraction" (``|F_tot| / |F_att| < 1 - threshold``).

:func:`first_crossings` turns a score trace into the alarm step at every threshold of a
grid in one pass, the ``crossings`` row of :mod:`lmcore.analysis.evaluation`.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

__all__ = ["step_score", "clearance_score", "force_ratio_score", "BASELINES",
           "first_crossings", "baseline_crossings"]


def step_score(records: Sequence) -> np.ndarray:
    """The ``step`` baseline: the time step itself.

    Parameters
    ----------
    records : sequence of StepRecord, length T
        One episode's records.

    Returns
    -------
    numpy.ndarray of float, shape (T,)
        ``t`` of each record (steps).
    """
    return np.array([r.t for r in records], dtype=float)


def clearance_score(records: Sequence) -> np.ndarray:
    """The ``clearance`` baseline: the fraction of rays that return a hit.

    Parameters
    ----------
    records : sequence of StepRecord, length T
        One episode's records; a ray's range is ``inf`` when it saw nothing.

    Returns
    -------
    numpy.ndarray of float, shape (T,)
        ``(number of finite ranges) / (number of rays)`` at each step, in [0, 1]
        (dimensionless); 0 for a scan with no ray.
    """
    out = np.zeros(len(records))
    for i, r in enumerate(records):
        ranges = np.asarray(r.ranges, dtype=float)
        if ranges.size:
            out[i] = np.count_nonzero(np.isfinite(ranges)) / ranges.size
    return out


def force_ratio_score(records: Sequence) -> np.ndarray:
    """The ``force_ratio`` baseline: how much of the attraction the repulsion cancels.

    Parameters
    ----------
    records : sequence of StepRecord, length T
        One episode's records, with the forces ``f_att`` and ``f_tot`` (shape (2,)).

    Returns
    -------
    numpy.ndarray of float, shape (T,)
        ``1 - |F_tot| / |F_att|`` at each step (dimensionless): 0 when the total force is
        the attraction, 1 when it vanishes, negative when the repulsion pushes towards the
        goal. Always finite: a step with ``|F_att| = 0`` (or a non-finite ratio) scores 0,
        i.e. no evidence.
    """
    att = np.array([np.hypot(*np.asarray(r.f_att, dtype=float)) for r in records])
    tot = np.array([np.hypot(*np.asarray(r.f_tot, dtype=float)) for r in records])
    ratio = np.full(att.shape, np.nan)
    np.divide(tot, att, out=ratio, where=att > 0)
    score = 1.0 - ratio
    return np.where(np.isfinite(score), score, 0.0)


def _grid(step: float, n: int) -> tuple[float, ...]:
    """``(step, 2 step, ..., n step)`` rounded to 2 decimals (0.05, 0.1, ..., 1.0)."""
    return tuple(round(k * step, 2) for k in range(1, n + 1))


#: name -> (label, score function(records) -> (T,) floats, default thresholds, ascending)
BASELINES: dict[str, tuple[str, Callable[[Sequence], np.ndarray], tuple[float, ...]]] = {
    "step": ("alarm at step k", step_score,
             (1, 2, 3, 5, 8, 10, 15, 20, 30, 40, 50, 75, 100, 150, 200, 300)),
    "clearance": ("fraction of rays with a return", clearance_score, _grid(0.05, 20)),
    "force_ratio": ("1 - |F_tot| / |F_att|", force_ratio_score, _grid(0.05, 20)),
}


def first_crossings(scores, steps, thresholds) -> np.ndarray:
    """First step at which a score trace reaches each threshold, in one pass.

    The running maximum ``m_i = max(scores[0..i])`` is non-decreasing, so the first
    ``i`` with ``scores[i] >= thr`` is the first ``i`` with ``m_i >= thr``: a binary
    search (``numpy.searchsorted``) per threshold.

    Parameters
    ----------
    scores : array_like of float, shape (T,)
        Per-step score; ``nan`` counts as below every threshold.
    steps : array_like of int, shape (T,)
        The step index of each score.
    thresholds : array_like of float, shape (G,)
        Thresholds (any order; a grid is usually ascending).

    Returns
    -------
    numpy.ndarray of int64, shape (G,)
        ``steps[i]`` of the first ``i`` with ``scores[i] >= thresholds[k]``, ``-1`` if none.
    """
    s = np.asarray(scores, dtype=float)
    steps = np.asarray(steps, dtype=np.int64)
    thr = np.asarray(thresholds, dtype=float)
    if s.shape != steps.shape or s.ndim != 1:
        raise ValueError("scores and steps must both have shape (T,)")
    if s.size == 0:
        return np.full(thr.shape, -1, dtype=np.int64)
    running = np.maximum.accumulate(np.where(np.isnan(s), -np.inf, s))
    i = np.searchsorted(running, thr, side="left")        # first index with running >= thr
    found = i < s.size
    return np.where(found, steps[np.minimum(i, s.size - 1)], -1)


def baseline_crossings(name: str, records: Sequence, thresholds=None) -> np.ndarray:
    """One episode's alarm step at every threshold of a baseline.

    Parameters
    ----------
    name : str
        A key of :data:`BASELINES`.
    records : sequence of StepRecord, length T
        One episode's records.
    thresholds : array_like of float, shape (G,), optional
        Default: the baseline's own grid.

    Returns
    -------
    numpy.ndarray of int64, shape (G,)
        As :func:`first_crossings`.
    """
    _, score, grid = BASELINES[name]
    return first_crossings(score(records), [r.t for r in records],
                           grid if thresholds is None else thresholds)
