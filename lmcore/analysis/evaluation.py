"""Honest, vectorised scoring of alarms over many episodes.

This module replaces the per-episode loops of :mod:`lmcore.analysis.scoring` with array
code, and it is stricter about what counts as a *prediction*.

Data model
----------
There are ``n`` episodes.

* ``stuck`` : int array, shape (n,). The step the episode stalled at, ``-1`` if it did not.
* ``alarm`` : int array, shape (n,). A method's first alarm step, ``-1`` if it never fired.
* ``crossings`` : int array, shape (n, G). The first step at which the method's per-step
  score reaches each of ``G`` ascending thresholds (``-1`` never): column ``k`` is the
  ``alarm`` array at threshold ``k``.

Definitions (``H`` = ``horizon``, default :data:`HORIZON` steps)
-----------------------------------------------------------------
* **early stall**: ``0 <= stuck < MIN_STALL_STEP``. Such an episode stalls before any
  predictor had a fair chance; it is left out of every rate and only counted.
* **positive**: ``stuck >= MIN_STALL_STEP``. **negative**: ``stuck == -1``.
* For a positive with alarm ``a``, ``lead = stuck - a`` (steps):

  - ``hit``: ``1 <= lead <= H`` (announced before the stall, at most ``H`` steps early);
  - ``at_stall``: ``lead == 0``. That is a *detection*, not a prediction: not a hit,
    counted apart;
  - ``early``: ``lead > H``;
  - ``miss``: ``a == -1`` or ``a > stuck`` (no alarm up to the stall).

* For a negative: ``false_alarm`` if ``a >= 0``, else ``quiet``.

Rates
-----
* recall = hits / positives;
* precision = hits / (hits + early + false alarms), ``nan`` with no such alarm;
* false-alarm rate (far) = false alarms / negatives;
* balanced precision = recall / (recall + far): the precision the method would have if
  half of the episodes were positive, ``nan`` if both are 0;
* median lead and its quartiles over the hits (steps), ``nan`` with no hit.

``at_stall`` alarms are in no rate: they are neither a hit (no warning) nor a false alarm
(the robot did stall).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

__all__ = ["HORIZON", "MIN_STALL_STEP", "PRECISION_TARGET", "CLASSES",
           "HIT", "AT_STALL", "EARLY", "MISS", "FALSE_ALARM", "QUIET", "EARLY_STALL",
           "classify", "operating_point", "curve", "average_precision", "tune", "wilson_interval",
           "location_error", "weighted_median", "bootstrap_differences",
           "bootstrap_figures", "RELIABILITY_BINS", "step_labels", "reliability_counts",
           "reliability"]

#: Default horizon ``H`` in steps: an alarm more than ``H`` steps before the stall is early.
HORIZON = 30
#: A stall before this step is an *early stall*, left out of every rate.
MIN_STALL_STEP = 10
#: The precision :func:`tune` asks for.
PRECISION_TARGET = 0.9

#: The class names; :func:`classify` returns indices into this tuple.
CLASSES = ("hit", "at_stall", "early", "miss", "false_alarm", "quiet", "early_stall")
HIT, AT_STALL, EARLY, MISS, FALSE_ALARM, QUIET, EARLY_STALL = range(len(CLASSES))


# --------------------------------------------------------------------------- one episode each
def classify(alarm, stuck, horizon: int = HORIZON, min_stall_step: int = MIN_STALL_STEP):
    """Class and lead of every episode's first alarm.

    Parameters
    ----------
    alarm : array_like of int, shape (n,) or (n, G)
        First alarm step of each episode, ``-1`` if none. A 2-D ``crossings`` array is
        classified column by column (``stuck`` broadcasts against it).
    stuck : array_like of int, shape (n,)
        Stall step of each episode, ``-1`` if it did not stall.
    horizon : int
        ``H`` in steps.
    min_stall_step : int
        A stall at a step below this is an early stall.

    Returns
    -------
    codes : numpy.ndarray of int8, shape of ``alarm``
        Index into :data:`CLASSES` (``CLASSES[codes[i]]`` is the name).
    lead : numpy.ndarray of int64, shape of ``alarm``
        ``stuck - alarm`` in steps for ``hit``, ``at_stall`` and ``early``; ``-1`` elsewhere.

    Raises
    ------
    ValueError
        If a step is below ``-1`` or ``horizon < 1``.
    """
    a = np.asarray(alarm, dtype=np.int64)
    s = np.asarray(stuck, dtype=np.int64)
    if a.ndim == 2 and s.ndim == 1:
        s = s[:, None]                       # one stall step per row, for every column
    a, s = np.broadcast_arrays(a, s)
    if (a < -1).any() or (s < -1).any():
        raise ValueError("steps must be >= 0, or -1 for 'none'")
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")

    positive = s >= min_stall_step
    negative = s == -1
    alarmed_in_time = positive & (a >= 0) & (a <= s)       # an alarm up to the stall
    lead = np.where(alarmed_in_time, s - a, -1)

    codes = np.full(a.shape, EARLY_STALL, dtype=np.int8)   # what is left: 0 <= stuck < min
    codes[alarmed_in_time & (lead >= 1) & (lead <= horizon)] = HIT
    codes[alarmed_in_time & (lead == 0)] = AT_STALL
    codes[alarmed_in_time & (lead > horizon)] = EARLY
    codes[positive & ~alarmed_in_time] = MISS
    codes[negative & (a >= 0)] = FALSE_ALARM
    codes[negative & (a == -1)] = QUIET
    return codes, lead


# --------------------------------------------------------------------------- rates
def _ratio(num, den):
    """``num / den`` elementwise, ``nan`` where ``den == 0`` (no warning)."""
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    out = np.full(np.broadcast(num, den).shape, np.nan)
    np.divide(num, den, out=out, where=den != 0)
    return out


def _rates(counts: Mapping[str, np.ndarray]) -> dict:
    """Precision, recall, far and balanced precision from class counts (arrays or ints)."""
    hit, early, fa = counts["hit"], counts["early"], counts["false_alarm"]
    n_pos = hit + counts["at_stall"] + early + counts["miss"]
    n_neg = fa + counts["quiet"]
    recall = _ratio(hit, n_pos)
    far = _ratio(fa, n_neg)
    return {"precision": _ratio(hit, hit + early + fa), "recall": recall, "far": far,
            "balanced_precision": _ratio(recall, recall + far),
            "n_positive": n_pos, "n_negative": n_neg}


def _lead_quartiles(leads: np.ndarray) -> tuple[float, float, float]:
    """(q1, median, q3) of ``leads`` (``numpy.percentile``, linear); nans if empty."""
    if leads.size == 0:
        return math.nan, math.nan, math.nan
    q1, med, q3 = np.percentile(leads, [25, 50, 75])
    return float(q1), float(med), float(q3)


def operating_point(alarm, stuck, horizon: int = HORIZON,
                    min_stall_step: int = MIN_STALL_STEP) -> dict:
    """Counts, rates and lead of one method at one threshold.

    Parameters
    ----------
    alarm : array_like of int, shape (n,)
        First alarm step per episode, ``-1`` if none.
    stuck : array_like of int, shape (n,)
        Stall step per episode, ``-1`` if none.
    horizon, min_stall_step : int
        As in :func:`classify` (steps).

    Returns
    -------
    dict
        ``hit``, ``at_stall``, ``early``, ``miss``, ``false_alarm``, ``quiet`` (int counts);
        ``precision``, ``recall``, ``far``, ``balanced_precision`` (floats in [0, 1] or
        ``nan``); ``median_lead``, ``lead_q1``, ``lead_q3`` (steps, over the hits, ``nan``
        with none); ``n_positive``, ``n_negative``, ``n_early_stall`` (ints).
    """
    codes, lead = classify(alarm, stuck, horizon, min_stall_step)
    counts = {name: int(np.count_nonzero(codes == k)) for k, name in enumerate(CLASSES)}
    out = {name: counts[name] for name in CLASSES if name != "early_stall"}
    rates = _rates(counts)
    for key in ("precision", "recall", "far", "balanced_precision"):
        out[key] = float(rates[key])
    q1, med, q3 = _lead_quartiles(lead[codes == HIT])
    out.update(median_lead=med, lead_q1=q1, lead_q3=q3,
               n_positive=int(rates["n_positive"]), n_negative=int(rates["n_negative"]),
               n_early_stall=counts["early_stall"])
    return out


def average_precision(precision, recall) -> float:
    """Area under precision over recall, as *average precision*.

    The points ``(recall_k, precision_k)`` with a finite precision and recall are sorted
    by recall ascending (equal recalls: the higher precision first) and joined as a step
    function anchored at ``(0, precision of the point of least recall)``::

        AP = sum_k (r_k - r_{k-1}) * p_k,   r_0 = 0

    so each precision counts over the recall it adds; no interpolation between points.

    Parameters
    ----------
    precision, recall : array_like of float, shape (G,)
        One operating point per threshold (``nan`` precisions are skipped).

    Returns
    -------
    float
        In [0, 1]; ``nan`` with no usable point.
    """
    p = np.asarray(precision, dtype=float)
    r = np.asarray(recall, dtype=float)
    keep = np.isfinite(p) & np.isfinite(r)
    p, r = p[keep], r[keep]
    if p.size == 0:
        return math.nan
    order = np.lexsort((-p, r))              # by recall, then precision descending
    p, r = p[order], r[order]
    steps = np.diff(np.concatenate(([0.0], r)))
    return float(np.sum(steps * p))


def curve(crossings, stuck, horizon: int = HORIZON,
          min_stall_step: int = MIN_STALL_STEP) -> dict:
    """Operating points of one method over ``G`` thresholds, and its PR area.

    Parameters
    ----------
    crossings : array_like of int, shape (n, G)
        First step whose score reaches threshold ``k`` (column ``k``), ``-1`` never.
    stuck : array_like of int, shape (n,)
        Stall step per episode, ``-1`` if none.
    horizon, min_stall_step : int
        As in :func:`classify` (steps).

    Returns
    -------
    dict
        ``precision``, ``recall``, ``far``, ``balanced_precision``, ``median_lead``
        (float arrays, shape (G,)); the class counts (int arrays, shape (G,)); ``pr_auc``
        (float, :func:`average_precision` of the G points); ``n_positive``,
        ``n_negative``, ``n_early_stall`` (ints).
    """
    c = np.asarray(crossings, dtype=np.int64)
    if c.ndim != 2:
        raise ValueError(f"crossings must be (n, G), got shape {c.shape}")
    codes, lead = classify(c, stuck, horizon, min_stall_step)
    counts = {name: np.count_nonzero(codes == k, axis=0) for k, name in enumerate(CLASSES)}
    rates = _rates(counts)
    # median lead per threshold; G is small, one np.median per column
    median_lead = np.array([_lead_quartiles(lead[codes[:, k] == HIT, k])[1]
                            for k in range(c.shape[1])])
    out = {name: counts[name] for name in CLASSES if name != "early_stall"}
    out.update({key: rates[key] for key in ("precision", "recall", "far",
                                            "balanced_precision")})
    out["median_lead"] = median_lead
    out["pr_auc"] = average_precision(rates["precision"], rates["recall"])
    # the positives, negatives and early stalls do not depend on the threshold
    s = np.asarray(stuck)
    out["n_positive"] = int(np.count_nonzero(s >= min_stall_step))
    out["n_negative"] = int(np.count_nonzero(s == -1))
    out["n_early_stall"] = int(np.count_nonzero((s >= 0) & (s < min_stall_step)))
    return out


# --------------------------------------------------------------------------- tuning
def _key(value) -> float:
    """A float for comparisons: ``nan`` (and ``None``) rank below everything."""
    if value is None:
        return -math.inf
    value = float(value)
    return -math.inf if math.isnan(value) else value


def wilson_interval(successes, n, z: float = 1.959964) -> tuple[float, float, float]:
    """A proportion with its Wilson score interval (95 % for the default ``z``).

    Parameters
    ----------
    successes, n : int
        ``successes`` of ``n`` trials.
    z : float
        The normal quantile of the interval.

    Returns
    -------
    (float, float, float)
        ``(p, low, high)`` with ``p = successes / n``; all ``nan`` for ``n = 0``.
    """
    if n == 0:
        return math.nan, math.nan, math.nan
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return p, max(0.0, centre - half), min(1.0, centre + half)


def tune(table: Sequence[Mapping], target: float = PRECISION_TARGET,
         key: str = "precision_low"):
    """Pick one operating point by the one stated rule.

    Rule: among the candidates whose precision is at least ``target`` *with 95 %
    confidence* (the low end of its Wilson interval, ``precision_low``), the highest recall;
    ties go to the larger median lead, then to the first in ``table``. If no candidate
    reaches the target: the highest ``precision_low``; ties go to the higher recall, then to
    the first. A ``nan`` ranks below every number. The confidence keeps a point of two
    alarms, both right, from "reaching" 0.9: its precision is 1, its ``precision_low`` 0.34.

    Parameters
    ----------
    table : sequence of dict
        Candidates with at least ``key`` (in [0, 1] or ``nan``), ``recall``,
        ``median_lead`` (steps) and an identifier of the caller's choosing. Give
        ``key="precision"`` to rank by the plain precision.
    target : float
        Precision required, in [0, 1].
    key : str
        The candidates' precision figure the rule reads.

    Returns
    -------
    chosen : dict
        The chosen candidate (the very object of ``table``).
    reason : str
        ``"recall at precision >= 0.9"`` or
        ``"no point reaches precision 0.9: highest precision"`` (with ``target``; "with 95 %
        confidence" added for ``precision_low``).

    Raises
    ------
    ValueError
        If ``table`` is empty.
    """
    table = list(table)
    if not table:
        raise ValueError("tune needs at least one candidate")
    sure = " with 95 % confidence" if key == "precision_low" else ""
    good = [c for c in table if _key(c[key]) >= target]
    if good:
        # max() keeps the first of equal keys, so "then the first in order" comes free
        chosen = max(good, key=lambda c: (_key(c["recall"]), _key(c["median_lead"])))
        return chosen, f"recall at precision >= {target:g}{sure}"
    chosen = max(table, key=lambda c: (_key(c[key]), _key(c["recall"])))
    return chosen, f"no point reaches precision {target:g}{sure}: highest precision"


# --------------------------------------------------------------------------- where
def location_error(xlm, stall_position) -> np.ndarray:
    """Distance between a predicted local-minimum position and where the robot stalled.

    Parameters
    ----------
    xlm : array_like of float, shape (n, 2)
        Predicted positions in metres (a row of ``nan`` where the method gave none).
    stall_position : array_like of float, shape (n, 2)
        Stall positions in metres (``nan`` where the episode did not stall).

    Returns
    -------
    numpy.ndarray of float, shape (n,)
        Euclidean distances in metres, ``nan`` where either position is unknown.
    """
    d = np.asarray(xlm, dtype=float) - np.asarray(stall_position, dtype=float)
    if d.ndim != 2 or d.shape[1] != 2:
        raise ValueError(f"positions must be (n, 2), got shape {d.shape}")
    return np.hypot(d[:, 0], d[:, 1])


# --------------------------------------------------------------------------- bootstrap
def weighted_median(hist) -> np.ndarray:
    """Median of integer leads given as histograms, row by row.

    Row ``b`` holds ``hist[b, j]`` copies of the lead ``j + 1`` (steps). The median is
    that of the expanded sample, as ``numpy.median`` defines it: the middle value, or the
    mean of the two middle values when the total is even.

    Parameters
    ----------
    hist : array_like of float (whole numbers), shape (B, H)
        Counts per lead ``1..H``.

    Returns
    -------
    numpy.ndarray of float, shape (B,)
        Median lead in steps, ``nan`` for an empty row.
    """
    hist = np.atleast_2d(np.asarray(hist, dtype=float))
    cum = np.cumsum(hist, axis=1)                  # cum[b, j]: how many leads are <= j + 1
    total = cum[:, -1]
    # 0-based positions of the two middle values of the sorted sample (equal when odd)
    lo = np.floor((total - 1) / 2)
    hi = np.floor(total / 2)
    # the value at sorted position i is 1 + (number of j with cum[b, j] <= i)
    v_lo = 1 + np.sum(cum <= lo[:, None], axis=1)
    v_hi = 1 + np.sum(cum <= hi[:, None], axis=1)
    return np.where(total > 0, (v_lo + v_hi) / 2.0, np.nan)


def _interval(values: np.ndarray, level: float) -> tuple[float, float]:
    """Percentile interval of the finite values (nans if none)."""
    values = values[np.isfinite(values)]
    if values.size == 0:
        return math.nan, math.nan
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(values, [tail, 100 - tail])
    return float(lo), float(hi)


def bootstrap_differences(alarms: Mapping[str, np.ndarray], stuck, groups,
                          pairs: Sequence[tuple[str, str]], rng: np.random.Generator,
                          resamples: int = 1000, horizon: int = HORIZON,
                          min_stall_step: int = MIN_STALL_STEP, level: float = 0.95) -> dict:
    """Paired, stratified bootstrap of recall and median-lead differences between methods.

    Every resample draws episodes with replacement *within each group*, and the same
    draw serves every method (paired). A draw is a weight vector: ``w[b, i]`` = how often
    episode ``i`` was drawn in resample ``b`` (``rng.multinomial(n_g, [1/n_g] * n_g)``),
    so the hits of a resample are a matrix product ``w @ hit`` and its leads a histogram
    ``w @ onehot(lead)`` (B x H), whose :func:`weighted_median` is the median lead.
    ``"all"`` adds the groups' counts, a stratified resample of every episode.

    Parameters
    ----------
    alarms : dict of str to array_like of int, shape (n,)
        First alarm step of each method per episode, ``-1`` if none.
    stuck : array_like of int, shape (n,)
        Stall step per episode, ``-1`` if none.
    groups : array_like, shape (n,)
        A label per episode (e.g. the world family). ``"all"`` is reserved.
    pairs : sequence of (str, str)
        Method pairs ``(a, b)``; the differences are ``a - b``.
    rng : numpy.random.Generator
        Source of the resamples; the same seed gives the same result.
    resamples : int
        ``B``, resamples per group.
    horizon, min_stall_step : int
        As in :func:`classify` (steps).
    level : float
        Coverage of the percentile interval (0.95: the 2.5 % and 97.5 % percentiles).

    Returns
    -------
    dict
        ``result[(a, b)][group]`` for every pair and every group label (sorted) plus
        ``"all"``, a dict with ``recall`` and ``median_lead``: each a tuple
        ``(estimate, low, high)``; the estimate is the difference on the data themselves
        (recall as a fraction, median lead in steps), ``low`` and ``high`` the percentile
        interval over the resamples in which both sides are defined (``nan`` if none).
        Also ``n_positive``: the group's positives.
    """
    for a, b in pairs:
        if a not in alarms or b not in alarms:
            raise KeyError(f"unknown method in pair {(a, b)}")
    names = list(alarms)
    resampled = _resampled_figures(alarms, stuck, groups, rng, resamples, horizon,
                                   min_stall_step)
    result = {tuple(pair): {} for pair in pairs}
    for label, (data, boot) in resampled.items():
        for a, b in pairs:
            i, j = names.index(a), names.index(b)
            result[(a, b)][label] = {
                key: (float(data[key][i] - data[key][j]),
                      *_interval(boot[key][:, i] - boot[key][:, j], level))
                for key in ("recall", "median_lead")}
            result[(a, b)][label]["n_positive"] = int(data["n_positive"])
    return result


def bootstrap_figures(alarms: Mapping[str, np.ndarray], stuck, groups,
                      rng: np.random.Generator, resamples: int = 1000,
                      horizon: int = HORIZON, min_stall_step: int = MIN_STALL_STEP,
                      level: float = 0.95) -> dict:
    """Bootstrap intervals of each method's own figures, from the same paired, stratified
    resamples as :func:`bootstrap_differences`.

    Parameters
    ----------
    alarms, stuck, groups, rng, resamples, horizon, min_stall_step, level
        As in :func:`bootstrap_differences`.

    Returns
    -------
    dict
        ``result[method][group]`` for every group label (sorted) plus ``"all"``: per figure
        (``precision``, ``recall``, ``balanced_precision``, ``median_lead``) the percentile
        interval ``[low, high]`` over the resamples where it is defined.
    """
    names = list(alarms)
    result = {name: {} for name in names}
    for label, (_data, boot) in _resampled_figures(alarms, stuck, groups, rng, resamples,
                                                   horizon, min_stall_step).items():
        for m, name in enumerate(names):
            result[name][label] = {key: list(_interval(boot[key][:, m], level))
                                   for key in _FIGURES}
    return result


#: The figures :func:`_resampled_figures` resamples.
_FIGURES = ("precision", "recall", "balanced_precision", "median_lead")


def _resampled_figures(alarms, stuck, groups, rng, resamples, horizon, min_stall_step):
    """Every method's figures on the data and on each resample, per group and ``"all"``.

    Every resample draws episodes with replacement within each group, the same draw for
    every method: a weight vector ``w[b, i]`` (how often episode ``i`` was drawn), so a
    resample's counts are a matrix product ``w @ X`` with one column per count (positives,
    negatives, and per method hits, alarms of the precision, false alarms and the onehot
    leads ``1..H``).

    Returns
    -------
    dict
        ``label -> (data, boot)``: ``data[figure]`` shape (M,) (and ``data["n_positive"]``),
        ``boot[figure]`` shape (B, M).
    """
    s = np.asarray(stuck, dtype=np.int64)
    g = np.asarray(groups)
    if g.shape != s.shape:
        raise ValueError("groups and stuck must have the same shape (n,)")
    labels = sorted(set(g.tolist()), key=str)
    if "all" in labels:
        raise ValueError("'all' is reserved for the pooled result; rename that group")
    names = list(alarms)
    n_m = len(names)

    # one matrix of columns per episode: [positive, negative | per method: hit, alarm
    # of the precision, false alarm | per method: lead onehots]
    counts, onehots = [], []
    for name in names:
        codes, lead = classify(alarms[name], s, horizon, min_stall_step)
        hit = codes == HIT
        counts += [hit, hit | (codes == EARLY) | (codes == FALSE_ALARM), codes == FALSE_ALARM]
        onehot = np.zeros((s.size, horizon))
        onehot[np.flatnonzero(hit), lead[hit] - 1] = 1.0    # lead 1..H -> column 0..H-1
        onehots.append(onehot)
    X = np.column_stack([s >= min_stall_step, s == -1] + counts + onehots).astype(float)

    def figures(sums):
        """The figures, shape (..., M), from column sums, shape (..., columns)."""
        pos, neg = sums[..., 0:1], sums[..., 1:2]
        c = sums[..., 2:2 + 3 * n_m].reshape(sums.shape[:-1] + (n_m, 3))
        hist = sums[..., 2 + 3 * n_m:].reshape(sums.shape[:-1] + (n_m, horizon))
        recall, far = _ratio(c[..., 0], pos), _ratio(c[..., 2], neg)
        lead = np.stack([weighted_median(hist[..., m, :].reshape(-1, horizon))
                         for m in range(n_m)], axis=-1).reshape(recall.shape)
        return {"precision": _ratio(c[..., 0], c[..., 1]), "recall": recall,
                "balanced_precision": _ratio(recall, recall + far), "median_lead": lead}

    sums_b, sums_0 = {}, {}
    for label in labels:
        idx = np.flatnonzero(g == label)
        n_g = idx.size
        w = rng.multinomial(n_g, np.full(n_g, 1.0 / n_g), size=resamples).astype(float)
        sums_b[label] = w @ X[idx]                          # (B, columns)
        sums_0[label] = X[idx].sum(axis=0)                  # the data themselves
    sums_b["all"] = sum(sums_b[label] for label in labels)
    sums_0["all"] = sum(sums_0[label] for label in labels)
    out = {}
    for label in labels + ["all"]:
        data = {k: v[0] for k, v in figures(sums_0[label][None, :]).items()}
        data["n_positive"] = sums_0[label][0]
        out[label] = (data, figures(sums_b[label]))
    return out


# =============================================================================================
# Calibration over all steps
# =============================================================================================

#: Equal-width bins of a reliability diagram over [0, 1].
RELIABILITY_BINS = 10


def step_labels(steps, stuck: int, horizon: int = HORIZON,
                min_stall_step: int = MIN_STALL_STEP):
    """Which steps of one episode are followed by a stall within ``horizon`` steps.

    Parameters
    ----------
    steps : array_like of int, shape (T,)
        The episode's steps.
    stuck : int
        Its stall step, ``-1`` if it did not stall.
    horizon, min_stall_step : int
        As in :func:`classify`.

    Returns
    -------
    label : numpy.ndarray of bool, shape (T,)
        ``1 <= stuck - t <= horizon``.
    counted : numpy.ndarray of bool, shape (T,)
        The steps that count: all but the stall step itself (an alarm there is a miss), and
        none of an episode that stalls before ``min_stall_step`` (left out of the scoring).
    """
    t = np.asarray(steps, dtype=np.int64)
    if 0 <= stuck < min_stall_step:
        return np.zeros(t.shape, bool), np.zeros(t.shape, bool)
    lead = stuck - t
    label = (stuck >= 0) & (lead >= 1) & (lead <= horizon)
    return label, t != stuck


def reliability_counts(scores, steps, stuck: int, horizon: int = HORIZON,
                       bins: int = RELIABILITY_BINS,
                       min_stall_step: int = MIN_STALL_STEP) -> np.ndarray:
    """One episode's share of a reliability diagram over all its steps.

    Parameters
    ----------
    scores : array_like of float, shape (T,)
        A probability of a stall within ``horizon`` steps at each step; ``nan`` counts as 0
        (the method says nothing of a trap there: the DBF without a hypothesis).
    steps : array_like of int, shape (T,)
    stuck : int
        The stall step, ``-1`` for none.
    horizon, bins, min_stall_step : int

    Returns
    -------
    numpy.ndarray of float, shape (bins, 3)
        Per bin ``k`` (``k/bins <= p < (k+1)/bins``, the last holding 1): the counted steps,
        those followed by a stall within ``horizon``, and the sum of their ``p``.
    """
    p = np.clip(np.nan_to_num(np.asarray(scores, dtype=float), nan=0.0), 0.0, 1.0)
    label, counted = step_labels(steps, stuck, horizon, min_stall_step)
    k = np.minimum((p * bins).astype(int), bins - 1)[counted]
    out = np.zeros((bins, 3))
    out[:, 0] = np.bincount(k, minlength=bins)
    out[:, 1] = np.bincount(k, weights=label[counted].astype(float), minlength=bins)
    out[:, 2] = np.bincount(k, weights=p[counted], minlength=bins)
    return out


def reliability(counts) -> dict:
    """The reliability diagram and expected calibration error of summed counts.

    Parameters
    ----------
    counts : array_like, shape (bins, 3)
        :func:`reliability_counts` summed over episodes.

    Returns
    -------
    dict
        ``bins``: per bin ``lo``, ``hi``, ``n``, ``mean_probability``, ``stall_fraction``
        (``nan`` when empty); ``ece = sum_k n_k / n |mean_k - fraction_k|``; ``n``.
    """
    c = np.asarray(counts, dtype=float)
    bins = c.shape[0]
    n = float(c[:, 0].sum())
    rows, ece = [], 0.0
    for j in range(bins):
        nj = c[j, 0]
        mean = c[j, 2] / nj if nj else math.nan
        frac = c[j, 1] / nj if nj else math.nan
        if nj:
            ece += nj / n * abs(mean - frac)
        rows.append({"lo": j / bins, "hi": (j + 1) / bins, "n": int(nj),
                     "mean_probability": mean, "stall_fraction": frac})
    return {"bins": rows, "ece": ece if n else math.nan, "n": int(n)}
