"""lmcore.analysis.evaluation: the honest scoring, checked on traces scored by hand."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from lmcore.analysis import evaluation as ev

from lmcore.analysis.evaluation import (
    CLASSES, HIT, average_precision, bootstrap_differences, bootstrap_figures, classify, curve,
    location_error, operating_point, tune, weighted_median, wilson_interval)


def names(codes):
    return [CLASSES[c] for c in codes]


# --------------------------------------------------------------------------- classify
def test_alarm_on_the_stall_step_is_at_stall_not_a_hit():
    # stall at step 40; alarms at 40 (the stall itself), 39 (one step ahead), 41 (after)
    codes, lead = classify([40, 39, 41], [40, 40, 40])
    assert names(codes) == ["at_stall", "hit", "miss"]
    assert lead.tolist() == [0, 1, -1]
    op = operating_point([40], [40])
    assert op["at_stall"] == 1 and op["hit"] == 0
    assert op["recall"] == 0.0                    # a positive, but no hit
    assert math.isnan(op["precision"])           # at_stall is no alarm of the precision


def test_stall_at_step_5_is_left_out_of_recall():
    # ep 0 stalls at step 5 (early stall, alarm or not); ep 1 stalls at 50 and is hit
    op = operating_point([3, 45], [5, 50])
    assert op["n_early_stall"] == 1 and op["n_positive"] == 1
    assert op["recall"] == 1.0                    # 1 hit / 1 positive, not 1 / 2
    assert op["precision"] == 1.0                 # the alarm at 3 counts nowhere
    assert names(classify([3, -1], [5, 0])[0]) == ["early_stall", "early_stall"]
    assert names(classify([-1], [10])[0]) == ["miss"]   # step 10 is no longer early


def test_lead_equal_to_horizon_is_a_hit_and_one_more_is_early():
    codes, lead = classify([70, 69], [100, 100], horizon=30)
    assert names(codes) == ["hit", "early"] and codes[0] == HIT
    assert lead.tolist() == [30, 31]


def test_rates_on_six_episodes_by_hand():
    # H = 30, MIN_STALL_STEP = 10
    # ep  stuck alarm  class        lead
    # 0   50    40     hit          10
    # 1   50    10     early        40
    # 2   50    49     hit           1
    # 3   -1    20     false_alarm
    # 4   -1    -1     quiet
    # 5   -1    -1     quiet
    # positives 3, negatives 3
    # recall    = 2 hits / 3 positives                 = 2/3
    # precision = 2 / (2 hits + 1 early + 1 false)     = 1/2
    # far       = 1 false / 3 negatives                = 1/3
    # balanced  = (2/3) / (2/3 + 1/3)                  = 2/3
    # leads of the hits [1, 10]: median 5.5, q1 1 + 0.25 * 9 = 3.25, q3 7.75
    op = operating_point([40, 10, 49, 20, -1, -1], [50, 50, 50, -1, -1, -1])
    assert (op["hit"], op["early"], op["miss"], op["false_alarm"], op["quiet"],
            op["at_stall"]) == (2, 1, 0, 1, 2, 0)
    assert op["n_positive"] == 3 and op["n_negative"] == 3 and op["n_early_stall"] == 0
    assert op["recall"] == pytest.approx(2 / 3)
    assert op["precision"] == pytest.approx(1 / 2)
    assert op["far"] == pytest.approx(1 / 3)
    assert op["balanced_precision"] == pytest.approx(2 / 3)
    assert (op["lead_q1"], op["median_lead"], op["lead_q3"]) == (3.25, 5.5, 7.75)


def test_balanced_precision_is_nan_when_recall_and_far_are_zero():
    op = operating_point([-1, -1], [50, -1])
    assert op["recall"] == 0.0 and op["far"] == 0.0
    assert math.isnan(op["balanced_precision"]) and math.isnan(op["median_lead"])


# --------------------------------------------------------------------------- curve
# 4 episodes stall at step 50, 2 never do; H = 30. Three thresholds, ascending:
#  ep  col0 col1 col2
#  0   45   46   47      hit hit hit
#  1   45   46   -1      hit hit miss
#  2   45   46   -1      hit hit miss
#  3   45   -1   -1      hit miss miss
#  4   10   20   -1      false false quiet
#  5   10   -1   -1      false quiet quiet
# recall    1,   3/4, 1/4
# precision 4/6, 3/4, 1
# AP by recall ascending: 1/4 * 1 + (3/4 - 1/4) * 3/4 + (1 - 3/4) * 2/3 = 19/24
CROSSINGS = np.array([[45, 46, 47], [45, 46, -1], [45, 46, -1], [45, -1, -1],
                      [10, 20, -1], [10, -1, -1]])
STUCK = np.array([50, 50, 50, 50, -1, -1])


def test_pr_auc_by_hand_on_three_thresholds():
    c = curve(CROSSINGS, STUCK)
    np.testing.assert_allclose(c["recall"], [1, 3 / 4, 1 / 4])
    np.testing.assert_allclose(c["precision"], [4 / 6, 3 / 4, 1])
    np.testing.assert_allclose(c["far"], [1, 1 / 2, 0])
    np.testing.assert_allclose(c["median_lead"], [5, 4, 3])
    assert c["pr_auc"] == pytest.approx(19 / 24)
    # a fourth threshold that never fires: recall 0, precision nan, skipped
    c4 = curve(np.column_stack([CROSSINGS, np.full(6, -1)]), STUCK)
    assert math.isnan(c4["precision"][3]) and c4["pr_auc"] == pytest.approx(19 / 24)


def test_average_precision_ties_and_nans():
    # equal recall: the higher precision counts; nan skipped; anchored at recall 0
    assert average_precision([0.5, 1.0, np.nan], [0.5, 0.5, 0.0]) == pytest.approx(0.5)
    assert math.isnan(average_precision([np.nan], [0.0]))


def test_curve_columns_equal_operating_points():
    rng = np.random.default_rng(3)
    stuck = np.where(rng.random(200) < 0.5, rng.integers(0, 120, 200), -1)
    cross = np.where(rng.random((200, 5)) < 0.2, -1, rng.integers(0, 150, (200, 5)))
    c = curve(cross, stuck)
    for k in range(5):
        op = operating_point(cross[:, k], stuck)
        for key in ("precision", "recall", "far", "balanced_precision", "median_lead"):
            np.testing.assert_equal(c[key][k], op[key])
        assert c["hit"][k] == op["hit"] and c["at_stall"][k] == op["at_stall"]


# --------------------------------------------------------------------------- tune
def test_tune_picks_highest_recall_at_target_then_lead_then_first():
    table = [dict(id="a", precision=0.95, recall=0.3, median_lead=5),
             dict(id="b", precision=0.92, recall=0.5, median_lead=3),
             dict(id="c", precision=0.90, recall=0.5, median_lead=8),   # 0.9 reaches 0.9
             dict(id="d", precision=0.80, recall=0.9, median_lead=10),  # below target
             dict(id="e", precision=0.93, recall=0.5, median_lead=8)]   # ties c: c first
    chosen, reason = tune(table, key="precision")
    assert chosen["id"] == "c"
    assert reason == "recall at precision >= 0.9"


def test_tune_without_a_point_at_target_takes_highest_precision():
    table = [dict(id="a", precision=0.5, recall=0.9, median_lead=5),
             dict(id="b", precision=0.8, recall=0.2, median_lead=20),
             dict(id="c", precision=0.8, recall=0.4, median_lead=1),
             dict(id="d", precision=0.8, recall=0.4, median_lead=9),    # ties c: c first
             dict(id="e", precision=float("nan"), recall=1.0, median_lead=3)]
    chosen, reason = tune(table, key="precision")
    assert chosen["id"] == "c"
    assert reason == "no point reaches precision 0.9: highest precision"
    assert tune(table, target=0.5, key="precision")[0]["id"] == "a"


# --------------------------------------------------------------------------- location
def test_location_error():
    d = location_error([[0, 0], [1, 1], [np.nan, np.nan]], [[3, 4], [1, 1], [0, 0]])
    assert d[0] == 5.0 and d[1] == 0.0 and math.isnan(d[2])


# --------------------------------------------------------------------------- bootstrap
def _bootstrap_data():
    rng = np.random.default_rng(11)
    n = 900
    groups = np.array(["g0", "g1", "g2"])[rng.integers(0, 3, n)]
    stuck = np.where(rng.random(n) < 0.5, rng.integers(20, 200, n), -1)
    base = np.where(stuck >= 0, stuck - rng.integers(-3, 40, n), rng.integers(-1, 200, n))
    a = np.where(rng.random(n) < 0.2, -1, np.maximum(base, -1))
    b = np.where(stuck >= 0, stuck - rng.integers(1, 25, n), -1)
    # c equals a except in g1, where it stays silent on the episodes stalling at odd steps
    c = np.where((groups == "g1") & (stuck >= 0) & (stuck % 2 == 1), -1, a)
    alarms = {"a": a, "b": b, "a_copy": a.copy(), "c": c}
    pairs = [("a", "b"), ("a", "a_copy"), ("a", "c")]
    return alarms, stuck, groups, pairs


def test_bootstrap_intervals_contain_estimate_and_repeat_with_the_seed():
    alarms, stuck, groups, pairs = _bootstrap_data()
    r1 = bootstrap_differences(alarms, stuck, groups, pairs, np.random.default_rng(5),
                               resamples=300)
    r2 = bootstrap_differences(alarms, stuck, groups, pairs, np.random.default_rng(5),
                               resamples=300)
    assert r1 == r2                                # no nan anywhere, so == is exact
    assert set(r1[("a", "b")]) == {"g0", "g1", "g2", "all"}
    for pair in pairs:
        for group, res in r1[pair].items():
            for key in ("recall", "median_lead"):
                est, lo, hi = res[key]
                assert lo <= est <= hi, (pair, group, key, res[key])
    # the estimate for "all" is the difference of the plain operating points
    ra = operating_point(alarms["a"], stuck)["recall"]
    rb = operating_point(alarms["b"], stuck)["recall"]
    assert r1[("a", "b")]["all"]["recall"][0] == pytest.approx(ra - rb)
    r3 = bootstrap_differences(alarms, stuck, groups, pairs, np.random.default_rng(6),
                               resamples=300)
    assert r3 != r1


def test_bootstrap_identical_methods_and_one_group_difference():
    alarms, stuck, groups, pairs = _bootstrap_data()
    r = bootstrap_differences(alarms, stuck, groups, pairs, np.random.default_rng(1),
                              resamples=200)
    for group in ("g0", "g1", "g2", "all"):
        assert r[("a", "a_copy")][group]["recall"] == (0.0, 0.0, 0.0)
        assert r[("a", "a_copy")][group]["median_lead"] == (0.0, 0.0, 0.0)
    # a and c differ in g1 only: paired resamples give exactly 0 in g0 and g2
    for group in ("g0", "g2"):
        assert r[("a", "c")][group]["recall"] == (0.0, 0.0, 0.0)
        assert r[("a", "c")][group]["median_lead"] == (0.0, 0.0, 0.0)
    est, lo, hi = r[("a", "c")]["g1"]["recall"]
    assert est > 0 and lo > 0 and hi > lo        # c lost about half of a's hits in g1
    assert r[("a", "c")]["all"]["recall"][0] > 0


def test_bootstrap_figures_bracket_each_method_and_share_the_differences_resamples():
    alarms, stuck, groups, pairs = _bootstrap_data()
    figs = bootstrap_figures(alarms, stuck, groups, np.random.default_rng(5), resamples=300)
    assert set(figs) == set(alarms) and set(figs["a"]) == {"g0", "g1", "g2", "all"}
    for name, alarm in alarms.items():
        point = operating_point(alarm, stuck)
        for key in ("precision", "recall", "balanced_precision", "median_lead"):
            lo, hi = figs[name]["all"][key]
            assert lo <= point[key] <= hi, (name, key, point[key], lo, hi)
    # identical methods get identical intervals (paired resamples)
    assert figs["a"] == figs["a_copy"]
    # the same seed gives the same resamples as bootstrap_differences: a and c differ in g1
    # only, so their g0 intervals are the same numbers
    assert figs["a"]["g0"] == figs["c"]["g0"]
    assert figs["a"]["g1"]["recall"] != figs["c"]["g1"]["recall"]


def test_bootstrap_reserves_all():
    with pytest.raises(ValueError):
        bootstrap_differences({"a": [1]}, [5], ["all"], [], np.random.default_rng(0), 10)


# --------------------------------------------------------------------------- properties
def _classify_loop(alarm, stuck, horizon, min_stall):
    """The definitions, one episode at a time."""
    out = []
    for a, s in zip(alarm, stuck):
        if 0 <= s < min_stall:
            out.append(("early_stall", -1))
        elif s == -1:
            out.append(("false_alarm" if a >= 0 else "quiet", -1))
        elif a == -1 or a > s:
            out.append(("miss", -1))
        elif s - a == 0:
            out.append(("at_stall", 0))
        elif s - a <= horizon:
            out.append(("hit", s - a))
        else:
            out.append(("early", s - a))
    return out


episodes = st.lists(st.tuples(st.one_of(st.just(-1), st.integers(0, 120)),
                              st.one_of(st.just(-1), st.integers(0, 150))),
                    min_size=0, max_size=40)


@settings(max_examples=200, deadline=None)
@given(episodes, st.integers(1, 50), st.integers(0, 20))
def test_classify_equals_a_plain_loop(eps, horizon, min_stall):
    stuck = [s for s, _ in eps]
    alarm = [a for _, a in eps]
    codes, lead = classify(np.array(alarm, dtype=int), np.array(stuck, dtype=int),
                           horizon, min_stall)
    assert list(zip(names(codes), lead.tolist())) == _classify_loop(alarm, stuck, horizon,
                                                                     min_stall)


@settings(max_examples=200, deadline=None)
@given(episodes)
def test_recall_and_precision_in_unit_interval(eps):
    stuck = np.array([s for s, _ in eps], dtype=int)
    alarm = np.array([a for _, a in eps], dtype=int)
    op = operating_point(alarm, stuck)
    for key in ("precision", "recall", "far", "balanced_precision"):
        assert math.isnan(op[key]) or 0.0 <= op[key] <= 1.0
    assert op["n_positive"] == op["hit"] + op["at_stall"] + op["early"] + op["miss"]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.lists(st.integers(0, 4), min_size=6, max_size=6), min_size=1,
                max_size=5))
def test_weighted_median_equals_numpy_median(hists):
    hist = np.array(hists, dtype=float)
    got = weighted_median(hist)
    for row, value in zip(hist, got):
        sample = np.repeat(np.arange(1, 7), row.astype(int))
        if sample.size:
            assert value == np.median(sample)
        else:
            assert math.isnan(value)


def test_tune_by_default_asks_for_the_precision_with_95_percent_confidence():
    # two alarms, both hits: precision 1, but its Wilson low end is 0.34: no operating point
    # of "precision >= 0.9" (the bundled run's Method II chose such a point, recall 0.0,
    # under the plain rule); 600 hits of 605 alarms (low end 0.98) is one
    tiny = {"id": "tiny", "precision": 1.0, "precision_low": wilson_interval(2, 2)[1],
            "recall": 0.001, "median_lead": 1}
    solid = {"id": "solid", "precision": 600 / 605, "precision_low": wilson_interval(600, 605)[1],
             "recall": 0.13, "median_lead": 8}
    loose = {"id": "loose", "precision": 0.7, "precision_low": 0.68, "recall": 0.45,
             "median_lead": 15}
    assert wilson_interval(2, 2)[1] == pytest.approx(0.342, abs=1e-3)
    chosen, reason = tune([tiny, loose, solid])
    assert chosen["id"] == "solid" and "95 % confidence" in reason
    assert tune([tiny, loose], key="precision")[0]["id"] == "tiny"  # the plain rule is fooled
    assert tune([tiny, loose])[0]["id"] == "loose"  # none sure of 0.9: highest low end
    # Wilson by hand: 8 of 10 -> centre (0.8 + 1.92/20) / 1.384 = 0.6474, half
    # 1.96 sqrt(0.016 + 3.8415/400) / 1.384 = 0.2263
    p, lo, hi = wilson_interval(8, 10)
    assert p == 0.8 and lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


def test_step_reliability_counts_and_ece_by_hand():
    # an episode stalling at step 5 with H = 2: steps 3 and 4 are 1-2 steps ahead (label 1),
    # step 5 (the stall) is left out; p = 0.05 at 0-2, 0.95 at 3-4, 0.5 at 5
    p = [0.05, 0.05, 0.05, 0.95, 0.95, 0.5]
    c = ev.reliability_counts(p, range(6), 5, horizon=2, bins=10, min_stall_step=1)
    assert c[0].tolist() == [3, 0, pytest.approx(0.15)]
    assert c[9].tolist() == [2, 2, pytest.approx(1.9)]
    assert c[5].tolist() == [0, 0, 0]              # the stall step is not counted
    # an episode that never stalls, p = nan (says nothing: 0) and 1.0 (the last bin)
    c2 = ev.reliability_counts([math.nan, 1.0], [0, 1], -1, horizon=2, bins=10)
    assert c2[0].tolist() == [1, 0, 0] and c2[9].tolist() == [1, 0, 1.0]
    r = ev.reliability(c + c2)
    # bin 0: 4 steps, mean p 0.0375, none followed by a stall; bin 9: 3 steps, mean 0.9667,
    # 2 of 3 followed: ECE = 4/7 * 0.0375 + 3/7 * |0.96667 - 0.66667| = 0.15
    assert r["n"] == 7
    assert r["ece"] == pytest.approx(4 / 7 * 0.0375 + 3 / 7 * 0.3)
    assert r["bins"][9]["stall_fraction"] == pytest.approx(2 / 3)
    assert math.isnan(r["bins"][4]["mean_probability"])
    # an early stall (before min_stall_step) counts no step at all
    assert ev.reliability_counts(p, range(6), 5, horizon=2).sum() == 0
