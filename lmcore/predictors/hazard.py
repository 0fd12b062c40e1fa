"""A learned hazard: the probability that the vehicle stalls within ``H`` steps (ours).

The paper's filter and the two earlier methods each read one cue of a trap: the DBF the
alignment of ``F_att`` and ``-F_rep`` and how much of the way ahead the sensor sees, Method I
the widest gap, Method II the free range along ``F_tot``. The hazard reads them all, with a
few cues of the vehicle's own motion and the look-ahead's imagined path
(:mod:`lmcore.predictors.lookahead`), as **causal per-step features** (each computed from
the scans and poses up to the current step, never from the map), and combines them by a
logistic regression a student can read::

    z_j(t)   = (f_j(t) - mean_j) / scale_j               standardised feature j
    s(t)     = b + sum_j w_j z_j(t)                      the logit
    p_raw(t) = 1 / (1 + exp(-s(t)))                      the logistic model
    p(t)     = 1 / (1 + exp(-(A s(t) + B)))              calibrated: P(stall within h | features)

``A`` and ``B`` (Platt scaling) are fitted on episodes the regression did not see, so ``p`` is
a probability: of the steps with ``p`` near 0.3, about 30 % are followed by a stall within
``h`` steps. Platt's map is strictly increasing, so it keeps the order of the steps (an
isotonic map would merge the highest scores into one plateau, and the alarm lives there).
``w_j z_j(t)`` is feature ``j``'s contribution to the logit at step ``t``; the explorer shows
the largest three.

The coefficients live in a JSON file (``data/models/hazard.json``, written by
``lmcore train-hazard`` from the benchmark's development split only:
:mod:`lmcore.analysis.hazard_training`). Inference needs NumPy only; fitting needs
scikit-learn.

The alarm is ``p(t) >= threshold``. Its predicted place is the look-ahead's imagined stall
point at that step, when it has one.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import json
import math
from pathlib import Path

import numpy as np

from lmcore.method.simulator import Alarm, StepRecord, WorldContext
from lmcore.predictors.dbf import DbfParams, DbfPredictor
from lmcore.predictors.lookahead import LookaheadParams, LookaheadPredictor
from lmcore.predictors.method1 import Method1Params, Method1Predictor
from lmcore.predictors.method2 import Method2Params, Method2Predictor, scan_range_along_fast

__all__ = ["SCHEMA", "FEATURES", "MODEL_FORMAT", "HazardParams", "HazardModel",
           "bundled_model_path", "load_model", "sigmoid", "HazardRecord", "HazardPredictor",
           "FeatureState"]

#: The features, in the model's order, with what each is (units in brackets).
FEATURES = {
    "force_ratio": "1 - |F_tot| / |F_att|: how much of the pull the push cancels [1]",
    "force_cos": "cos of the angle between F_tot and F_att [1]",
    "push_ratio": "log(1 + |F_rep| / |F_att|) [1]",
    "progress_5": "goal distance gained over the last 5 steps / (5 Delta) [1]",
    "progress_10": "goal distance gained over the last 10 steps / (10 Delta) [1]",
    "motion_10": "net displacement over the last 10 steps / (10 Delta) [1]",
    "turn_5": "|heading change| over the last 5 steps / pi [1]",
    "dbf_active": "1 while a DBF hypothesis lives, else 0",
    "dbf_a": "the DBF's a_t (1 when no hypothesis lives) [1]",
    "dbf_belief": "the DBF's bel_LM (0 when no hypothesis lives) [1]",
    "front_clear": "range along the heading / rho0 (1 for no return) [1]",
    "goal_clear": "range towards the goal / rho0 (1 for no return or unseen) [1]",
    "widest_gap": "Method I's widest gap / rho0, at most 1 (0 with no hit) [1]",
    "horizon": "Method II's horizon along F_tot / rho0 (1 for no return) [1]",
    "hit_fraction": "fraction of rays that return a hit [1]",
    "lookahead": "the look-ahead's score (1: it imagines a stall next step, 0: none) [1]",
    "look_soon": "exp(-(k - 1) / 10) for an imagined stall k steps ahead, 0 for none [1]",
    "look_any": "1 when the look-ahead imagines a stall within its K steps, else 0",
    "imagined_progress": "goal distance the imagined path gains / (K Delta) [1]",
    "range": "sensor range rho0 / 10 m [1]",
    "log_eta": "log10 of the repulsive gain eta (at least 1e-6) [1]",
    "log_goal": "log(1 + |X_g - X(t)| / 1 m) [1]",
    "log_step": "log(1 + t) [1]",
}

#: The smallest ``eta`` the ``log_eta`` feature reads (a field without repulsion, ``eta = 0``,
#: reads as this).
ETA_FLOOR = 1e-6

#: The ``format`` of a model file this module reads.
MODEL_FORMAT = "lmcore-hazard-1"

#: The JSON Schema of this predictor's section of a scenario file (``ours.hazard``).
SCHEMA = {
    "description": "The learned hazard (ours): alarm when P(stall within H steps) >= threshold.",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "threshold": {"description": "Alarm when the hazard reaches this probability.",
                      "type": "number", "exclusiveMinimum": 0, "maximum": 1},
    },
}


@dataclass(frozen=True)
class HazardParams:
    """The learned hazard's parameters.

    Parameters
    ----------
    threshold : float
        Alarm when the calibrated probability of a stall within ``H`` steps is at least
        this, in (0, 1].
    """

    threshold: float = 0.5


def bundled_model_path() -> Path:
    """``data/models/hazard.json`` of the repository, located from the package."""
    import lmcore

    return Path(lmcore.__file__).resolve().parent.parent / "data" / "models" / "hazard.json"


@dataclass(frozen=True)
class HazardModel:
    """A fitted hazard: standardisation, logistic coefficients and Platt's calibration.

    Attributes
    ----------
    features : tuple of str
        The feature names, in order (a subset or reordering of :data:`FEATURES`).
    mean, scale : numpy.ndarray, shape (n_features,)
        The standardisation ``z = (f - mean) / scale``.
    coef : numpy.ndarray, shape (n_features,)
        ``w``, on the standardised features.
    intercept : float
        ``b``.
    platt_a, platt_b : float
        Platt's ``A`` (positive) and ``B``: ``p = sigmoid(A s + B)``.
    horizon : int
        ``h``, steps: the model's ``p`` is of a stall within ``h`` steps.
    info : dict
        How it was trained (split, seed, episodes, steps, the development figures).
    """

    features: tuple
    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: float
    platt_a: float
    platt_b: float
    horizon: int
    info: dict

    @classmethod
    def from_json(cls, data: dict) -> "HazardModel":
        """A model from the dict of its JSON file (ValueError naming what is wrong)."""
        if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
            raise ValueError(f"not a hazard model file (format is not {MODEL_FORMAT!r})")
        try:
            names = tuple(str(f) for f in data["features"])
            arrays = {k: np.asarray(data[k], dtype=float) for k in ("mean", "scale", "coef")}
            cal = data["calibration"]
            if cal.get("method") != "platt":
                raise ValueError("calibration.method is not 'platt'")
            a, b = float(cal["a"]), float(cal["b"])
            intercept, horizon = float(data["intercept"]), int(data["horizon"])
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"hazard model file: missing or bad entry ({err})") from None
        unknown = [f for f in names if f not in FEATURES]
        if unknown:
            raise ValueError(f"hazard model file: unknown features {unknown}")
        n = len(names)
        if any(v.shape != (n,) for v in arrays.values()):
            raise ValueError("hazard model file: arrays of the wrong shape")
        if not all(np.all(np.isfinite(v)) for v in arrays.values()) \
                or not all(math.isfinite(v) for v in (intercept, a, b)) \
                or np.any(arrays["scale"] <= 0) or a <= 0 or horizon < 1:
            raise ValueError("hazard model file: non-finite values, a scale <= 0, a "
                             "calibration that does not increase (A <= 0) or a horizon < 1")
        return cls(names, arrays["mean"], arrays["scale"], arrays["coef"], intercept,
                   a, b, horizon, dict(data.get("training", {})))

    def logit(self, f: np.ndarray) -> np.ndarray:
        """``s = b + w . z`` for features ``f``, shape (..., n_features) -> (...)."""
        z = (np.asarray(f, dtype=float) - self.mean) / self.scale
        return self.intercept + z @ self.coef

    def raw(self, f: np.ndarray) -> np.ndarray:
        """``p_raw``: the logistic model's probability (what scikit-learn's
        ``predict_proba(z)[:, 1]`` gives with these coefficients), shape (...)."""
        return sigmoid(self.logit(f))

    def calibrated(self, s) -> np.ndarray:
        """``p = sigmoid(A s + B)`` of logits ``s``, shape (...)."""
        return sigmoid(self.platt_a * np.asarray(s, dtype=float) + self.platt_b)

    def probability(self, f: np.ndarray) -> np.ndarray:
        """``p``: the calibrated probability of a stall within ``h`` steps, shape (...)."""
        return self.calibrated(self.logit(f))

    def contributions(self, f: np.ndarray) -> np.ndarray:
        """``w_j z_j``: each feature's share of the logit, shape (n_features,)."""
        return self.coef * (np.asarray(f, dtype=float) - self.mean) / self.scale


def sigmoid(s):
    """``1 / (1 + exp(-s))``, written as ``(1 + tanh(s / 2)) / 2`` so that no ``exp``
    overflows for a large ``|s|`` (the same value to about 1e-16)."""
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(s, dtype=float)))


@functools.lru_cache(maxsize=8)
def _load(path: str, mtime_ns: int) -> HazardModel:
    with open(path, encoding="utf-8") as fh:
        return HazardModel.from_json(json.load(fh))


def load_model(path: str | Path | None = None) -> HazardModel:
    """The hazard model in ``path`` (default: the bundled :func:`bundled_model_path`).

    Raises
    ------
    FileNotFoundError
        With the command that writes it, when the file is missing.
    ValueError
        When it is not a valid model file.
    """
    p = Path(bundled_model_path() if path is None else path)
    if not p.is_file():
        raise FileNotFoundError(f"no hazard model at {p}: `lmcore train-hazard` writes it")
    return _load(str(p.resolve()), p.stat().st_mtime_ns)


class FeatureState:
    """The per-episode memory the features need (past goal distances, positions, headings)
    and the computation of one step's features from the step and the sub-predictors'
    records of it."""

    #: how far back the motion features look (steps)
    MEMORY = 10

    def __init__(self, context: WorldContext):
        self.context = context
        self.goal_dist: list[float] = []
        self.positions: list[tuple[float, float]] = []
        self.headings: list[float] = []
        self.goal = (float(context.goal[0]), float(context.goal[1]))

    def _back(self, series: list, k: int):
        """The value ``k`` steps back (the first one when the episode is younger)."""
        return series[max(0, len(series) - 1 - k)]

    def features(self, record: StepRecord, dbf, m1, m2, look, k_steps: int) -> np.ndarray:
        """The features of :data:`FEATURES` at ``record``'s step, shape (n_features,).

        Parameters
        ----------
        record : StepRecord
        dbf, m1, m2, look
            The step's records of the DBF, Method I, Method II and the look-ahead.
        k_steps : int
            The look-ahead's horizon ``K`` (steps).
        """
        ctx = self.context
        rho0, delta = float(ctx.lidar.range), float(ctx.apf.step)
        # plain floats: math on NumPy scalars costs ~10 times more (this runs every step)
        x, y = record.position.tolist()
        gx, gy = self.goal
        (ax, ay), (tx, ty) = record.f_att.tolist(), record.f_tot.tolist()
        att, tot = math.hypot(ax, ay), math.hypot(tx, ty)
        rep = math.hypot(*record.f_rep.tolist())
        d_goal = math.hypot(gx - x, gy - y)
        self.goal_dist.append(d_goal)
        self.positions.append((x, y))
        heading = float(record.heading)
        self.headings.append(heading)
        if len(self.goal_dist) > self.MEMORY + 1:
            del self.goal_dist[0], self.positions[0], self.headings[0]

        force_ratio = 1.0 - tot / att if att > 0 else 0.0
        force_cos = (tx * ax + ty * ay) / (tot * att) if tot > 0 and att > 0 else -1.0
        push = math.log1p(rep / att) if att > 0 else 0.0
        prog5 = (self._back(self.goal_dist, 5) - d_goal) / (5 * delta)
        prog10 = (self._back(self.goal_dist, 10) - d_goal) / (10 * delta)
        px, py = self._back(self.positions, 10)
        motion10 = math.hypot(x - px, y - py) / (10 * delta)
        turn = math.remainder(heading - self._back(self.headings, 5), 2 * math.pi)
        active = 1.0 if dbf.active else 0.0
        a_t = float(dbf.a_t) if math.isfinite(dbf.a_t) else 1.0
        bel = float(dbf.bel_lm) if math.isfinite(dbf.bel_lm) else 0.0
        front = scan_range_along_fast(record.angles, record.ranges, heading, ctx.lidar)
        towards = scan_range_along_fast(record.angles, record.ranges,
                                        math.atan2(gy - y, gx - x), ctx.lidar)
        gap = m1.widest_gap
        gap = 0.0 if not math.isfinite(gap) or gap != gap else min(gap / rho0, 1.0)
        horizon = m2.horizon
        hits = int(np.isfinite(record.ranges).sum()) / max(record.ranges.size, 1)
        soon = 0.0 if look.steps_ahead is None else math.exp(-(look.steps_ahead - 1) / 10.0)
        end = look.end
        ex, ey = end.tolist()
        imagined = (d_goal - math.hypot(gx - ex, gy - ey)) / (k_steps * delta)
        return np.array([
            force_ratio, force_cos, push, prog5, prog10, motion10, abs(turn) / math.pi,
            active, a_t, bel,
            min(front / rho0, 1.0), min(towards / rho0, 1.0), gap,
            min(horizon / rho0, 1.0), hits,
            float(look.score), soon, 0.0 if look.steps_ahead is None else 1.0, imagined,
            rho0 / 10.0, math.log10(max(float(ctx.apf.eta), ETA_FLOOR)), math.log1p(d_goal),
            math.log1p(record.t)])


@dataclass
class HazardRecord:
    """The hazard at one step.

    Attributes
    ----------
    t : int
        Time step.
    hazard : float
        ``p(t)``, the calibrated probability of a stall within ``H`` steps, in [0, 1].
    logit : float
        ``s(t)``.
    x_lm : numpy.ndarray or None, shape (2,)
        The look-ahead's imagined stall point at this step (metres), if any.
    alarm : bool
        ``hazard >= threshold``.
    features : numpy.ndarray or None, shape (n_features,)
        The raw features (kept with ``keep_areas``, or when the predictor has no model).
    contributions : tuple of (str, float) or None
        The three largest ``w_j z_j`` by size, largest first (with ``keep_areas``).
    """

    t: int
    hazard: float
    logit: float
    x_lm: np.ndarray | None
    alarm: bool
    features: np.ndarray | None = None
    contributions: tuple | None = None


class HazardPredictor:
    """The learned hazard as an observer of the simulator.

    It runs its own DBF, Method I, Method II and look-ahead (their default parameters) for
    the features, unless ``sources`` hands it predictors that observe the same steps before
    it (the benchmark does, so that no computation runs twice).

    Parameters
    ----------
    params : HazardParams
    keep_areas : bool
        Keep each step's features and top contributions (for drawing).
    model : HazardModel or None
        Default: the bundled model (:func:`load_model`). ``model=False`` computes and keeps
        the features only (``hazard`` is ``nan``, never an alarm): what training records.
        When the bundled model cannot be read, the predictor does the same and says why in
        ``unavailable`` (every other predictor still runs; ``lmcore run`` prints it).
    sources : dict, optional
        ``{"dbf": ..., "method1": ..., "method2": ..., "lookahead": ...}``: predictors,
        observing before this one, whose last record of each step is read instead of
        running its own.
    """

    name = "hazard"

    def __init__(self, params: HazardParams = HazardParams(), keep_areas: bool = True,
                 model=None, sources: dict | None = None):
        self.params = params
        self.keep_areas = keep_areas
        self.unavailable: str | None = None
        if model is None:
            try:
                model = load_model()
            except (OSError, ValueError) as err:  # never stop the other predictors
                model, self.unavailable = False, f"the hazard is off: {err}"
        self.model = model or None
        self.sources = dict(sources or {})
        self.own = {}
        for name, make in (("dbf", lambda: DbfPredictor(DbfParams(), keep_areas=False)),
                           ("method1", lambda: Method1Predictor(Method1Params())),
                           ("method2", lambda: Method2Predictor(Method2Params())),
                           ("lookahead", lambda: LookaheadPredictor(LookaheadParams(),
                                                                    keep_areas=keep_areas))):
            if name not in self.sources:
                self.own[name] = make()
        if self.model is not None:
            missing = [f for f in self.model.features if f not in FEATURES]
            if missing:  # pragma: no cover - from_json refuses these already
                raise ValueError(f"unknown features {missing}")
            self._order = np.array([list(FEATURES).index(f) for f in self.model.features])
        self.alarm: Alarm | None = None
        self.records: list[HazardRecord] = []
        self.context: WorldContext | None = None
        self.state: FeatureState | None = None

    def adopt(self, others) -> None:
        """Read the records of predictors already made for the same episode instead of running
        its own, where one is the same predictor with the same parameters.

        Parameters
        ----------
        others : dict of str to Predictor
            By name (``"dbf"``, ``"method1"``, ``"method2"``, ``"lookahead"``); they must
            observe every step before this one (they come first in the simulator's dict).
        """
        for name in list(self.own):
            p = others.get(name)
            if (p is not None and type(p) is type(self.own[name])
                    and p.params == self.own[name].params):
                self.sources[name] = p
                del self.own[name]

    @property
    def probability_horizon(self) -> int | None:
        """``h``: the hazard is the probability of a stall within this many steps (None
        without a model)."""
        return None if self.model is None else self.model.horizon

    def reset(self, context: WorldContext) -> None:
        """Forget everything and take the world of a new episode."""
        self.context, self.alarm, self.records = context, None, []
        self.state = FeatureState(context)
        for p in self.own.values():
            p.reset(context)
        look = self.own.get("lookahead") or self.sources["lookahead"]
        self._k_steps = int(look.params.horizon_steps)

    def _last(self, name: str, t: int):
        p = self.own.get(name) or self.sources[name]
        if not p.records or p.records[-1].t != t:
            raise RuntimeError(
                f"the hazard's source {name!r} has not observed step {t}: it must observe "
                "before the hazard in the same episode (make the hazard, or call its adopt(), "
                "after the predictors it reads, as default_predictors does)")
        return p.records[-1]

    def observe(self, record: StepRecord) -> Alarm | None:
        """Observe one step; returns the alarm if it fires at this step."""
        for p in self.own.values():
            p.observe(record)
        t = record.t
        look = self._last("lookahead", t)
        f = self.state.features(record, self._last("dbf", t), self._last("method1", t),
                                self._last("method2", t), look, self._k_steps)
        if self.model is None:
            self.records.append(HazardRecord(t, math.nan, math.nan, look.x_lm, False, f))
            return None
        fm = f[self._order]
        logit = float(self.model.logit(fm))
        hazard = float(self.model.calibrated(logit))
        alarm = hazard >= self.params.threshold
        contributions = None
        if self.keep_areas:
            c = self.model.contributions(fm)
            top = np.argsort(-np.abs(c), kind="stable")[:3]
            contributions = tuple((self.model.features[j], float(c[j])) for j in top)
        self.records.append(HazardRecord(t, hazard, logit, look.x_lm, alarm,
                                         f if self.keep_areas else None, contributions))
        if alarm and self.alarm is None:
            steps = None
            if look.x_lm is not None:
                steps = int(math.ceil(math.hypot(*(np.asarray(look.x_lm) - record.position))
                                      / self.context.apf.step))
            self.alarm = Alarm(step=t, belief=hazard, x_lm=look.x_lm, steps_remaining=steps,
                               message=(f"hazard: P(stall within {self.model.horizon} steps) "
                                        f"= {hazard:.2f} >= {self.params.threshold:.2f}"))
            return self.alarm
        return None
