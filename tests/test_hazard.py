"""The learned hazard (lmcore.predictors.hazard) and its training (lmcore.analysis.hazard_training)."""

from __future__ import annotations

from dataclasses import replace
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from lmcore.analysis import hazard_training as ht
from lmcore.analysis.experiment import run_scenario
from lmcore.config import ApfParams, Lidar
from lmcore.method.simulator import StepRecord, WorldContext
from lmcore.predictors.hazard import (FEATURES, MODEL_FORMAT, FeatureState, HazardModel,
                                      HazardParams, HazardPredictor, load_model)
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario

N = len(FEATURES)


def _model_dict(coef=None, intercept=-1.0, a=1.0, b=0.0):
    return {"format": MODEL_FORMAT, "features": list(FEATURES), "mean": [0.0] * N,
            "scale": [1.0] * N, "coef": [0.0] * N if coef is None else list(coef),
            "intercept": intercept, "calibration": {"method": "platt", "a": a, "b": b},
            "horizon": 30}


def test_the_model_is_the_logistic_formula_by_hand():
    # one feature weighted 2 on (f - 1) / 2, intercept -1: f = 3 gives z = 1, s = -1 + 2 = 1,
    # p_raw = 1 / (1 + e^-1) = 0.7310585786; the identity calibration keeps it
    d = _model_dict(coef=[2.0] + [0.0] * (N - 1))
    d["mean"][0], d["scale"][0] = 1.0, 2.0
    m = HazardModel.from_json(d)
    f = np.zeros(N)
    f[0] = 3.0
    assert m.logit(f) == pytest.approx(1.0)
    assert m.raw(f) == pytest.approx(0.7310585786)
    assert m.probability(f) == pytest.approx(0.7310585786)
    assert m.contributions(f)[0] == pytest.approx(2.0)
    # Platt with A = 2, B = -1: p = 1 / (1 + e^-(2 * 1 - 1)) = 0.7310585786 again; A = 2,
    # B = 0: 1 / (1 + e^-2) = 0.8807970780
    d["calibration"] = {"method": "platt", "a": 2.0, "b": -1.0}
    assert HazardModel.from_json(d).probability(f) == pytest.approx(0.7310585786)
    d["calibration"]["b"] = 0.0
    assert HazardModel.from_json(d).probability(f) == pytest.approx(0.8807970780)


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(format="other"), "not a hazard model"),
    (lambda d: d.pop("coef"), "missing or bad"),
    (lambda d: d.update(coef=[0.0] * (N - 1)), "wrong shape"),
    (lambda d: d.update(features=["nope"] + list(FEATURES)[1:]), "unknown features"),
    (lambda d: d["scale"].__setitem__(0, 0.0), "scale <= 0"),
    (lambda d: d.update(calibration={"method": "platt", "a": -1.0, "b": 0.0}),
     "does not increase"),
    (lambda d: d.update(calibration={"method": "isotonic"}), "not 'platt'"),
    (lambda d: d.update(intercept=float("nan")), "non-finite"),
])
def test_a_bad_model_file_is_refused_in_one_line(change, message):
    d = _model_dict()
    change(d)
    with pytest.raises(ValueError, match=message):
        HazardModel.from_json(d)


def test_a_missing_model_file_names_the_command_that_writes_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="lmcore train-hazard"):
        load_model(tmp_path / "none.json")


def _fake_step(t, position, heading, f_att, f_rep, ranges):
    angles = heading + np.linspace(-math.pi / 2, math.pi / 2, len(ranges))
    f_att, f_rep = np.asarray(f_att, float), np.asarray(f_rep, float)
    return StepRecord(t, np.asarray(position, float), heading, angles, np.asarray(ranges, float),
                      np.zeros((0, 2)), f_att, f_rep, f_att + f_rep)


def test_the_features_of_a_constructed_step_by_hand():
    ctx = WorldContext(grid=None, goal=np.array([10.0, 0.0]), apf=ApfParams(eta=1.0, step=0.1),
                       lidar=Lidar(n_rays=3, range=5.0))
    state = FeatureState(ctx)
    dbf = SimpleNamespace(active=False, a_t=math.nan, bel_lm=math.nan)
    m1 = SimpleNamespace(widest_gap=2.0)
    m2 = SimpleNamespace(horizon=math.inf)
    look = SimpleNamespace(score=0.0, steps_ahead=None, end=np.array([1.0, 0.0]))
    # steps 0..5 along x, 0.1 m each: the goal distance falls 0.1 per step
    for t in range(6):
        rec = _fake_step(t, (0.1 * t, 0.0), 0.0, (10 - 0.1 * t, 0.0), (-(10 - 0.1 * t) * 0.75, 0.0),
                         [math.inf, 2.5, math.inf])
        f = dict(zip(FEATURES, state.features(rec, dbf, m1, m2, look, 100)))
    assert f["force_ratio"] == pytest.approx(0.75)       # |F_tot| = 0.25 |F_att|
    assert f["force_cos"] == pytest.approx(1.0)          # F_tot along F_att
    assert f["push_ratio"] == pytest.approx(math.log1p(0.75))
    assert f["progress_5"] == pytest.approx(1.0)         # 0.5 m in 5 steps of 0.1 m
    assert f["progress_10"] == pytest.approx(0.5)        # 0.5 m over "10" steps (5 seen)
    assert f["motion_10"] == pytest.approx(0.5)
    assert f["turn_5"] == 0.0
    assert (f["dbf_active"], f["dbf_a"], f["dbf_belief"]) == (0.0, 1.0, 0.0)
    assert f["front_clear"] == pytest.approx(0.5)        # 2.5 m of 5 along the heading
    assert f["goal_clear"] == pytest.approx(0.5)         # the goal lies ahead
    assert f["widest_gap"] == pytest.approx(0.4)         # 2 m / 5 m
    assert f["horizon"] == 1.0                           # no return along F_tot
    assert f["hit_fraction"] == pytest.approx(1 / 3)
    assert (f["lookahead"], f["look_soon"], f["look_any"]) == (0.0, 0.0, 0.0)
    # the imagined path ends at x = 1 m, from x = 0.5: 0.5 m gained over K Delta = 10 m
    assert f["imagined_progress"] == pytest.approx(0.05)
    assert f["range"] == 0.5 and f["log_eta"] == 0.0
    assert f["log_goal"] == pytest.approx(math.log1p(9.5))
    assert f["log_step"] == pytest.approx(math.log1p(5))
    look = SimpleNamespace(score=0.9, steps_ahead=11, end=np.array([1.0, 0.0]))
    f = dict(zip(FEATURES, state.features(rec, dbf, m1, m2, look, 100)))
    assert f["look_soon"] == pytest.approx(math.exp(-1.0)) and f["look_any"] == 1.0


def _synthetic(n_episodes=40, seed=0):
    rng = np.random.default_rng(seed)
    eps = []
    for i in range(n_episodes):
        T = 60
        f = rng.normal(size=(T, N))
        stuck = 50 if i % 3 else -1
        if stuck > 0:
            f[20:stuck, 0] += 2.0  # feature 0 rises before the stall
        eps.append({"features": f, "t": np.arange(T), "stuck": stuck, "index": i,
                    "family": "wall"})
    return eps


def test_labels_mark_the_steps_within_h_of_a_stall_and_leave_out_the_stall_step():
    f = np.zeros((12, N))
    eps = [{"features": f, "t": np.arange(12), "stuck": 11, "index": 0, "family": "w"},
           {"features": f[:5], "t": np.arange(5), "stuck": 4, "index": 1, "family": "w"},
           {"features": f[:3], "t": np.arange(3), "stuck": -1, "index": 2, "family": "w"}]
    X, y, idx = ht.labels(eps, horizon=3, min_stall_step=10)
    # episode 0: steps 0..10 kept (11 is the stall), 8, 9, 10 are 1..3 ahead; episode 1 stalls
    # at 4 < 10 and is left out; episode 2 never stalls
    assert y.tolist() == [0] * 8 + [1, 1, 1] + [0, 0, 0]
    assert idx.tolist() == [0] * 11 + [2] * 3 and X.shape == (14, N)


def test_the_saved_model_gives_scikit_learns_probabilities():
    from sklearn.linear_model import LogisticRegression

    X, y, idx = ht.labels(_synthetic(), horizon=30)
    m = HazardModel.from_json(ht.fit(X, y, idx, 30, {}))
    fit_rows = idx % 2 == 0
    z = (X - X[fit_rows].mean(axis=0)) / X[fit_rows].std(axis=0)
    lr = LogisticRegression(C=ht.C, max_iter=2000, tol=1e-8).fit(z[fit_rows], y[fit_rows])
    ours = m.raw(X)
    np.testing.assert_allclose(ours, lr.predict_proba(z)[:, 1], rtol=1e-9, atol=1e-11)
    # the same regression with the saved (rounded) coefficients: predict_proba to the bit
    lr.coef_, lr.intercept_ = m.coef[None, :], np.array([m.intercept])
    zs = (X - m.mean) / m.scale
    np.testing.assert_allclose(ours, lr.predict_proba(zs)[:, 1], rtol=1e-12, atol=1e-14)
    # Platt's map as fit() fits it: a logistic regression of the labels of the odd-index
    # episodes on the logit; with the saved A and B, its predict_proba is the model's p
    lr0 = LogisticRegression(C=ht.C, max_iter=2000, tol=1e-8).fit(z[fit_rows], y[fit_rows])
    s0 = lr0.decision_function(z)
    platt = LogisticRegression(C=1e6, max_iter=2000, tol=1e-10).fit(s0[~fit_rows, None],
                                                                     y[~fit_rows])
    assert m.platt_a == pytest.approx(platt.coef_[0, 0], rel=1e-6)
    assert m.platt_b == pytest.approx(platt.intercept_[0], rel=1e-6, abs=1e-9)
    platt.coef_, platt.intercept_ = np.array([[m.platt_a]]), np.array([m.platt_b])
    np.testing.assert_allclose(m.probability(X), platt.predict_proba(m.logit(X)[:, None])[:, 1],
                               rtol=1e-12, atol=1e-14)
    assert m.coef[0] > 1.0  # it found the feature that rises before the stall


def test_training_twice_writes_the_same_file_and_refuses_the_test_seed(tmp_path):
    a = ht.train(tmp_path / "a.json", episodes=12, jobs=1, progress=None)
    ht.train(tmp_path / "b.json", episodes=12, jobs=1, progress=None)
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    assert json.loads((tmp_path / "a.json").read_text())["training"]["dev_seed"] == 1
    assert a["training"]["rows"] > 0
    from lmcore.analysis.benchmark import TEST_SEED

    with pytest.raises(ValueError, match="held-out test split"):
        ht.train(tmp_path / "c.json", episodes=6, dev_seed=TEST_SEED, progress=None)


def test_the_bundled_model_reads_and_is_calibrated_on_the_held_back_half():
    m = load_model()
    assert m.features == tuple(FEATURES) and m.info["scoring_horizon"] == 30
    assert m.info["split"] == "dev" and m.info["calibration_ece_after"] < 0.05
    assert m.horizon == m.info["label_horizon_choice"]["kept"]


def test_the_bundled_u_trap_with_a_5_m_sensor_is_announced_before_its_stall():
    sc = load_scenario(bundled_scenarios()["u_trap"])
    sc = replace(sc, lidar=replace(sc.lidar, range=5.0))
    ep = run_scenario(sc)
    assert ep.outcome == "stuck"
    for name in ("hazard", "lookahead"):
        alarm = ep.predictions[name]
        assert alarm is not None and alarm.step < ep.stuck_step, name


def test_the_hazard_reads_its_sources_or_runs_its_own_with_the_same_result():
    sc = load_scenario(bundled_scenarios()["wall"])
    alone = run_scenario(sc).predictors["hazard"]
    from lmcore.method.simulator import simulate
    from lmcore.predictors import spec

    made = {n: spec(n).make(keep_areas=False) for n in ("dbf", "method1", "method2", "lookahead")}
    shared = HazardPredictor(HazardParams(), keep_areas=False, sources=made)
    simulate(sc.grid, sc.start, sc.goal, apf=sc.apf, lidar=sc.lidar,
             predictors={**made, "hazard": shared}, max_steps=sc.max_steps, stuck=sc.stuck,
             vehicle=sc.vehicle)
    assert [r.hazard for r in shared.records] == [r.hazard for r in alone.records]
    assert shared.own == {}


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=N, max_size=N))
def test_the_hazard_is_a_probability_for_any_features(values):
    m = load_model()
    p = float(m.probability(np.array(values)))
    assert 0.0 <= p <= 1.0 and math.isfinite(p)
