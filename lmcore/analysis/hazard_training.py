"""Fit the learned hazard (:mod:`lmcore.predictors.hazard`) on the benchmark's development split.

``lmcore train-hazard`` (the one command) does three things, on the development split's
worlds only (seed :data:`~lmcore.analysis.benchmark.DEV_SEED`, the same episodes the
benchmark tunes its thresholds on; the test split is never read):

1. **collect**: simulate each development episode with the hazard's feature recorder
   observing (:class:`~lmcore.predictors.hazard.HazardPredictor` with ``model=False``), and
   label every step ``t`` of an episode that stalls at ``S`` (``S >= MIN_STALL_STEP``) with
   ``1`` when ``1 <= S - t <= H``, else ``0``; the stall step itself (an alarm there is a
   miss, :mod:`lmcore.analysis.evaluation`) and episodes that stall before
   ``MIN_STALL_STEP`` are left out;
2. **fit**: standardise the features and fit a logistic regression (scikit-learn,
   L2-regularised, ``C = 1``) on the episodes with an even index;
3. **calibrate**: fit Platt's map ``p = sigmoid(A s + B)`` of the regression's logit ``s``
   to the labels of the episodes with an odd index (a one-feature logistic regression), so
   the output is a probability on episodes the regression did not see;
4. **choose the label horizon** ``h`` (a stall within ``h`` steps; :data:`LABEL_HORIZONS`):
   steps 1-3 for each, scoring each model's alarm on the odd-index episodes as the benchmark
   scores it (its own rule), and keeping the best (:func:`choose_horizon`). A short ``h``
   alarms later and surer, a long one earlier and more often wrong.

The file it writes is plain JSON (coefficients rounded to 12 significant digits, keys
sorted): the same data give the same bytes.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import json
import math
import multiprocessing
import os
from pathlib import Path
import sys
import time

import numpy as np

from lmcore.analysis import evaluation as ev
from lmcore.analysis.benchmark import RunConfig, DEV_SEED, TEST_SEED
from lmcore.predictors.hazard import FEATURES, MODEL_FORMAT, HazardModel

__all__ = ["collect_task", "collect", "labels", "fit", "alarm_point", "choose_horizon",
           "write_model", "train", "DEFAULT_EPISODES", "C", "LABEL_HORIZONS"]

#: Development episodes ``lmcore train-hazard`` simulates by default (all of the bundled
#: benchmark's development split).
DEFAULT_EPISODES = 10000

#: The logistic regression's inverse L2 strength on standardised features.
C = 1.0

#: The label horizons ``h`` tried: the model is of a stall within ``h`` steps; the one whose
#: alarm does best by the benchmark's rule on the held-back half is kept.
LABEL_HORIZONS = (5, 10, 15, 20, 30)


def collect_task(task, config: RunConfig) -> dict:
    """One development episode's features, steps and stall step.

    Returns
    -------
    dict
        ``features`` shape (T, n_features), ``t`` shape (T,), ``stuck`` (int, ``-1`` for
        none), ``index``, ``family``.
    """
    from lmcore.analysis.worlds import generate_world, world_scenario
    from lmcore.method.simulator import simulate
    from lmcore.predictors.hazard import HazardParams, HazardPredictor

    world = generate_world(task.family, task.seed, config.ranges)
    sc = world_scenario(world)
    hazard = HazardPredictor(HazardParams(), keep_areas=False, model=False)
    ep = simulate(sc.grid, sc.start, sc.goal, apf=sc.apf, lidar=sc.lidar,
                  predictors={"hazard": hazard}, max_steps=sc.max_steps, stuck=sc.stuck,
                  vehicle=sc.vehicle)
    f = np.array([r.features for r in hazard.records], dtype=float).reshape(-1, len(FEATURES))
    return {"features": f, "t": np.array([r.t for r in hazard.records], dtype=np.int64),
            "stuck": -1 if ep.stuck_step is None else int(ep.stuck_step),
            "index": task.index, "family": task.family}


def _collect_chunk(tasks, config_json):
    config = RunConfig.from_json(config_json)
    return [collect_task(t, config) for t in tasks]


def collect(config: RunConfig, episodes: int | None = None, jobs: int = 1,
            progress=sys.stderr) -> list[dict]:
    """:func:`collect_task` of the first ``episodes`` development tasks of ``config``, in
    order, on ``jobs`` processes, printing progress to ``progress`` (None: quiet)."""
    n = config.dev_episodes if episodes is None else int(episodes)
    tasks = [config.task(e) for e in range(min(n, config.dev_episodes))]
    size = max(1, min(50, len(tasks) // (8 * max(jobs, 1)) or 1))
    chunks = [tasks[i:i + size] for i in range(0, len(tasks), size)]
    out: list = [None] * len(chunks)
    start, done, shown = time.monotonic(), 0, [-1]

    def report():
        percent = 100 * done // max(len(tasks), 1)
        if progress is not None and percent != shown[0]:
            shown[0] = percent
            print(f"\r   collected {done}/{len(tasks)} development episodes ({percent} %, "
                  f"{time.monotonic() - start:.0f} s)", end="", file=progress, flush=True)

    if jobs <= 1:
        for i, c in enumerate(chunks):
            out[i] = _collect_chunk(c, config.to_json())
            done += len(c)
            report()
    else:
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context(method)) as pool:
            futures = [pool.submit(_collect_chunk, c, config.to_json()) for c in chunks]
            for i, fut in enumerate(futures):
                out[i] = fut.result()
                done += len(chunks[i])
                report()
    if progress is not None:
        print(file=progress)
    return [ep for chunk in out for ep in chunk]


def labels(episodes: list[dict], horizon: int,
           min_stall_step: int = ev.MIN_STALL_STEP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The training rows: features, labels and each row's episode index.

    Returns
    -------
    X : numpy.ndarray, shape (n, n_features)
    y : numpy.ndarray of int, shape (n,)
        1 where the episode stalls within ``1..horizon`` steps after the row's step.
    index : numpy.ndarray of int, shape (n,)
        The row's episode index (its split's ``i``).
    """
    xs, ys, idx = [], [], []
    for ep in episodes:
        s, t = ep["stuck"], ep["t"]
        if 0 <= s < min_stall_step:
            continue  # left out of the scoring too
        keep = t != s  # the stall step itself: an alarm there is a miss
        lead = s - t
        y = (s >= 0) & (lead >= 1) & (lead <= horizon)
        xs.append(ep["features"][keep])
        ys.append(y[keep].astype(np.int64))
        idx.append(np.full(int(keep.sum()), ep["index"], dtype=np.int64))
    if not xs:
        raise ValueError("no training rows: every episode stalled before step "
                         f"{min_stall_step}, or there were none")
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(idx)


def _round(v, digits: int = 12):
    """Floats rounded to ``digits`` significant digits (the file's bytes do not depend on
    the last bits of the solver)."""
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_round(x, digits) for x in v]
    return float(f"{float(v):.{digits}g}")


def fit(X: np.ndarray, y: np.ndarray, index: np.ndarray, horizon: int, info: dict) -> dict:
    """Fit, calibrate and describe the hazard: the model file's JSON object.

    Parameters
    ----------
    X, y, index
        As :func:`labels` returns them.
    horizon : int
        ``H``, steps.
    info : dict
        What to record of the training run (seed, episodes).

    Returns
    -------
    dict
        The model file (:class:`~lmcore.predictors.hazard.HazardModel` reads it).
    """
    from sklearn import __version__ as sklearn_version
    from sklearn.linear_model import LogisticRegression

    fit_rows, cal_rows = index % 2 == 0, index % 2 == 1
    if len(set(y[fit_rows].tolist())) < 2 or len(set(y[cal_rows].tolist())) < 2:
        raise ValueError("training needs steps followed by a stall within the label horizon "
                         "and steps not, among the episodes of even index and among those "
                         "of odd index (more episodes)")
    mean = X[fit_rows].mean(axis=0)
    scale = X[fit_rows].std(axis=0)
    scale[scale == 0] = 1.0  # a constant feature (one sensor range, say) stays 0
    z = (X - mean) / scale
    lr = LogisticRegression(C=C, max_iter=2000, tol=1e-8)
    lr.fit(z[fit_rows], y[fit_rows])
    raw = lr.predict_proba(z)[:, 1]
    logit = lr.decision_function(z)
    platt = LogisticRegression(C=1e6, max_iter=2000, tol=1e-10)  # unregularised: 2 numbers
    platt.fit(logit[cal_rows, None], y[cal_rows])
    p = platt.predict_proba(logit[:, None])[:, 1]

    def ece(prob, lab, bins=10):
        k = np.minimum((prob * bins).astype(int), bins - 1)
        return float(sum(abs(prob[k == j].mean() - lab[k == j].mean()) * (k == j).sum()
                         for j in range(bins) if (k == j).any()) / prob.size)

    model = {
        "format": MODEL_FORMAT,
        "features": list(FEATURES),
        "descriptions": dict(FEATURES),
        "mean": _round(mean), "scale": _round(scale),
        "coef": _round(lr.coef_[0]), "intercept": _round(lr.intercept_[0]),
        "calibration": {"method": "platt", "a": _round(platt.coef_[0, 0]),
                        "b": _round(platt.intercept_[0])},
        "horizon": int(horizon),
        "training": {**info, "rows": int(y.size), "positives": int(y.sum()),
                     "fit_rows": int(fit_rows.sum()), "calibration_rows": int(cal_rows.sum()),
                     "C": C, "scikit_learn": sklearn_version,
                     "calibration_ece_before": _round(ece(raw[cal_rows], y[cal_rows]), 4),
                     "calibration_ece_after": _round(ece(p[cal_rows], y[cal_rows]), 4)},
    }
    HazardModel.from_json(model)  # what it wrote, it can read
    return model


def alarm_point(model: dict, episodes: list[dict], horizon: int) -> dict:
    """The hazard's alarm scored as the benchmark scores it, on ``episodes``.

    Each episode's first step with ``p >= threshold`` for every threshold of
    :data:`lmcore.analysis.methods.PROBABILITIES`, classified with the scoring horizon
    ``horizon`` (:func:`lmcore.analysis.evaluation.curve`), and the operating point the
    benchmark's rule (:func:`lmcore.analysis.evaluation.tune`) picks among them.

    Returns
    -------
    dict
        ``threshold``, ``precision``, ``precision_low``, ``recall``, ``median_lead`` of the
        pick, and the rule's ``reason``.
    """
    from lmcore.analysis.baselines import first_crossings
    from lmcore.analysis.methods import PROBABILITIES

    m = HazardModel.from_json(model)
    order = [list(FEATURES).index(f) for f in m.features]
    crossings = np.array([first_crossings(m.probability(ep["features"][:, order]), ep["t"],
                                          PROBABILITIES) for ep in episodes], dtype=np.int64)
    stuck = np.array([ep["stuck"] for ep in episodes], dtype=np.int64)
    c = ev.curve(crossings, stuck, horizon=horizon)
    table = []
    for k, thr in enumerate(PROBABILITIES):
        alarms = int(c["hit"][k]) + int(c["early"][k]) + int(c["false_alarm"][k])
        table.append({"threshold": thr, "precision": c["precision"][k],
                      "precision_low": ev.wilson_interval(int(c["hit"][k]), alarms)[1],
                      "recall": c["recall"][k], "median_lead": c["median_lead"][k]})
    chosen, reason = ev.tune(table)
    return {**{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
               for k, v in chosen.items()}, "reason": reason}


def choose_horizon(episodes: list[dict], horizon: int, info: dict,
                   candidates=LABEL_HORIZONS, progress=None) -> tuple[dict, list[dict]]:
    """Fit a model per label horizon ``h`` and keep the one the benchmark's rule likes best.

    Each model is fitted on the even-index episodes and calibrated on the odd ones
    (:func:`fit`); its alarm is scored on the odd ones (:func:`alarm_point`, scoring horizon
    ``horizon``); the kept one has the highest recall at the rule's pick among those whose
    pick reaches the precision target, then the longer median lead (if none reaches it,
    the highest ``precision_low``). All on the development split.

    Returns
    -------
    model : dict
        The kept model file (its ``horizon`` is its ``h``).
    table : list of dict
        Per candidate ``h``: its pick on the held-back half.
    """
    held_back = [ep for ep in episodes if ep["index"] % 2 == 1]
    models, table = {}, []
    for h in candidates:
        X, y, index = labels(episodes, h)
        try:
            models[h] = fit(X, y, index, h, info)
        except ValueError as err:  # too few episodes for this h: not a candidate
            table.append({"h": int(h), "skipped": str(err)})
            continue
        point = alarm_point(models[h], held_back, horizon)
        table.append({"h": int(h), **point})
        if progress is not None:
            print(f"   h = {h:2d}: alarm at p >= {point['threshold']}: precision "
                  f"{point['precision']:.3f}, recall {point['recall']:.3f}, median lead "
                  f"{point['median_lead']} on the held-back half", file=progress)
    fitted = [r for r in table if "skipped" not in r]
    if not fitted:
        raise ValueError(table[-1]["skipped"])
    ok = [r for r in fitted if (r["precision_low"] or 0.0) >= ev.PRECISION_TARGET]
    if ok:
        best = max(ok, key=lambda r: (r["recall"] or 0.0, r["median_lead"] or 0.0))
    else:
        best = max(fitted, key=lambda r: (r["precision_low"] or 0.0, r["recall"] or 0.0))
    model = models[best["h"]]
    model["training"]["label_horizon_choice"] = {
        "candidates": table, "kept": best["h"],
        "rule": "highest recall at the benchmark's pick (precision >= 0.9 with 95 % "
                "confidence), then the longer lead, on the held-back half"}
    return model, table


def write_model(model: dict, path: str | os.PathLike) -> Path:
    """Write the model file (sorted keys, one trailing newline), atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(model, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def train(out: str | os.PathLike, episodes: int = DEFAULT_EPISODES, dev_seed: int = DEV_SEED,
          horizon: int = ev.HORIZON, jobs: int = 1, progress=sys.stderr,
          label_horizons=LABEL_HORIZONS) -> dict:
    """Collect, fit, calibrate and write the hazard model: ``lmcore train-hazard``.

    Parameters
    ----------
    out : path
        The model file to write.
    episodes : int
        Development episodes to simulate (the first ones of the split).
    dev_seed : int
        The development split's seed.
    horizon : int
        ``H`` of the benchmark's scoring, steps (an alarm 1 to ``H`` steps ahead is a hit).
    jobs : int
        Worker processes.
    label_horizons : sequence of int
        The label horizons ``h`` to choose from (:func:`choose_horizon`).

    Returns
    -------
    dict
        The model written.
    """
    if int(dev_seed) == TEST_SEED:
        raise ValueError(f"seed {TEST_SEED} is the benchmark's held-out test split: the "
                         "hazard is trained on the development split only")
    if int(episodes) < 2:
        raise ValueError("training needs at least 2 episodes (one fits, one calibrates)")
    config = RunConfig(episodes=1, dev_episodes=int(episodes), dev_seed=int(dev_seed),
                       seed=TEST_SEED, horizon=int(horizon))
    t0 = time.monotonic()
    eps = collect(config, episodes, jobs=jobs, progress=progress)
    info = {"split": "dev", "dev_seed": int(dev_seed), "episodes": int(episodes),
            "scoring_horizon": int(horizon)}
    model, _table = choose_horizon(eps, horizon, info, candidates=label_horizons,
                                   progress=progress)
    write_model(model, out)
    if progress is not None:
        tr = model["training"]
        print(f"   kept h = {model['horizon']}: {tr['rows']} steps of {len(eps)} development "
              f"episodes ({tr['positives']} within {model['horizon']} steps of a stall); "
              f"{time.monotonic() - t0:.0f} s; Platt calibration: ECE "
              f"{tr['calibration_ece_before']:.3f} -> {tr['calibration_ece_after']:.3f} on "
              "the held-back half", file=progress)
    return model
