"""lmcore.labs.ours (notebook 08, exercise 05): development episodes only, the DBF's failure
classes on hand-made records, ours' classes, and the summary.json readers and figures on a
small hand-made summary."""

from __future__ import annotations

from types import SimpleNamespace
import math

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from lmcore.analysis.benchmark import DEV_SEED, TEST_SEED, Task
from lmcore.labs import ours


def test_dev_config_refuses_the_test_seed():
    with pytest.raises(ValueError, match="held-out"):
        ours.dev_config(10, dev_seed=TEST_SEED)
    config = ours.dev_config(12)
    assert config.dev_seed == DEV_SEED and config.dev_episodes == 12
    assert {config.task(e).split for e in range(12)} == {"dev"}


def test_first_alarm_and_counts():
    assert ours.first_alarm([3, 4, 5], [0.1, float("nan"), 0.9], 0.5) == 5
    assert ours.first_alarm([3, 4, 5], [0.1, float("nan"), 0.2], 0.5) == -1
    assert ours.first_alarm([3, 4], [0.5, 0.9], 0.5) == 3  # reaching the threshold counts
    counts = ours.count_classes(["hit", None, "hit", "quiet"], ours.OURS_CLASSES)
    assert counts["hit"] == 2 and counts["quiet"] == 1 and sum(counts.values()) == 3
    assert list(counts) == list(ours.OURS_CLASSES)
    with pytest.raises(ValueError, match="unknown"):
        ours.count_classes(["nonsense"], ours.OURS_CLASSES)
    text = ours.format_counts({"a": counts, "b": counts})
    assert text.splitlines()[-1].split() == ["total", "3", "3"]


def _rec(t, events=(), active=False, bel=float("nan"), t0=None):
    return SimpleNamespace(t=t, events=tuple(events), active=active, bel_lm=bel, t0=t0)


def _dbf(records, hypotheses=()):
    return SimpleNamespace(records=records, hypotheses=list(hypotheses))


def _hyp(t0, x_lm, u):
    return SimpleNamespace(t0=t0, x_lm=np.array(x_lm, float), u=np.array(u, float))


@pytest.mark.parametrize("records,hyps,final,expected", [
    # no stall, or one before MIN_STALL_STEP: not counted
    ([_rec(t) for t in range(50)], (), (0, 0), None),
    # an alarm 5 steps ahead: a hit; on the stall step: at the stall; 40 ahead: too early
    ([_rec(t, active=t >= 40, bel=0.9 if t >= 45 else 0.1, t0=40) for t in range(51)],
     [_hyp(40, (5, 0), (1, 0))], (5, 0), "hit"),
    ([_rec(t, active=t >= 40, bel=0.9 if t == 50 else 0.1, t0=40) for t in range(51)],
     [_hyp(40, (5, 0), (1, 0))], (5, 0), "alarm at the stall"),
    ([_rec(t, active=t >= 5, bel=0.9, t0=5) for t in range(51)],
     [_hyp(5, (5, 0), (1, 0))], (5, 0), "alarm too early"),
    # never a trigger; a parallel step without a root
    ([_rec(t) for t in range(51)], (), (0, 0), "(i) never parallel"),
    ([_rec(t, ("no_root",) if t == 20 else ()) for t in range(51)], (), (0, 0),
     "(i') parallel, no X_lm"),
    # started, dropped by each rule, none live at the stall
    ([_rec(t, ("trigger",) if t == 20 else ("dropped_parallel",) if t == 30 else (),
           active=20 <= t < 30, bel=0.2, t0=20) for t in range(51)],
     [_hyp(20, (5, 0), (1, 0))], (0, 0), "(ii) dropped: parallel recheck"),
    ([_rec(t, ("trigger",) if t == 20 else ("dropped_passed",) if t == 30 else (),
           active=20 <= t < 30, bel=0.2, t0=20) for t in range(51)],
     [_hyp(20, (5, 0), (1, 0))], (0, 0), "(ii') dropped: passed X_lm"),
    # live at the stall: collapsed to 0; short of X_lm; else below gamma
    ([_rec(t, ("trigger",) if t == 20 else (), active=t >= 20,
           bel=0.0 if t >= 25 else 0.3, t0=20) for t in range(51)],
     [_hyp(20, (5, 0), (1, 0))], (0, 0), "(iv) belief collapsed to 0"),
    ([_rec(t, ("trigger",) if t == 20 else (), active=t >= 20, bel=0.3, t0=20)
      for t in range(51)], [_hyp(20, (5, 0), (1, 0))], (3.5, 0), "(iii) stalled before X_lm"),
    ([_rec(t, ("trigger",) if t == 20 else (), active=t >= 20, bel=0.3, t0=20)
      for t in range(51)], [_hyp(20, (5, 0), (1, 0))], (4.5, 0), "belief below gamma"),
])
def test_dbf_failure_classes(records, hyps, final, expected):
    stuck = 50 if expected is not None else -1
    got = ours.dbf_failure(_dbf(records, hyps), stuck, final, step=0.1 * 10, gamma=0.85)
    assert got == expected
    assert got is None or got in ours.DBF_CLASSES
    assert ours.dbf_failure(_dbf(records, hyps), 5, final, 1.0) is None  # an early stall


def test_a_development_episode_is_classified_for_every_predictor():
    config = ours.dev_config(6)
    dev = ours.run_dev_episode(config.task(2), config)
    assert dev.task.split == "dev" and dev.task.family == "u_trap"
    assert set(dev.episode.predictors) == {"dbf", "dbf_literal", "method1", "method2",
                                          "lookahead", "hazard"}
    for which in ("dbf", "dbf_literal"):
        c = ours.dbf_failure(dev.episode.predictors[which], dev.stuck,
                             dev.episode.final_position, dev.scenario.apf.step)
        assert (c is None) == (dev.stuck < 10) and (c is None or c in ours.DBF_CLASSES)
    for method, thr in (("lookahead", 0.71), ("hazard", 0.5)):
        assert ours.ours_failure(dev, method, thr) in ours.OURS_CLASSES
    # a threshold above every score never alarms: a stall is a miss, else quiet
    expected = "miss: never alarms" if dev.stuck >= 10 else "quiet"
    assert ours.ours_failure(dev, "lookahead", 2.0) == expected
    test_task = Task(0, "test", 0, "wall", 1)
    with pytest.raises(ValueError, match="development"):
        ours.run_dev_episode(test_task, config)


def test_seen_points_are_the_look_aheads_memory_and_the_figures_draw():
    from lmcore.method.simulator import simulate
    from lmcore.predictors.lookahead import LookaheadParams, LookaheadPredictor
    from lmcore.scenarios.scenario import bundled_scenarios, load_scenario

    sc = load_scenario(bundled_scenarios()["u_trap"])
    look = LookaheadPredictor(LookaheadParams(), keep_areas=True)
    ep = simulate(sc.grid, sc.start, sc.goal, apf=sc.apf, lidar=sc.lidar,
                  predictors={"lookahead": look}, max_steps=sc.max_steps, stuck=sc.stuck,
                  vehicle=sc.vehicle)
    last = len(ep.records) - 1
    assert np.array_equal(ours.seen_points(ep, last), look.memory.points)
    assert len(ours.seen_points(ep, 10)) <= len(ours.seen_points(ep, last))
    fig = ours.lookahead_figure(sc, ep, [10, look.alarm.step])
    assert len(fig.axes) == 2 and "score" in fig.axes[1].get_title()
    fig = ours.score_figure({"8 m": ep}, 0.71)
    assert len(fig.axes) == 1


def test_features_table_is_sorted_by_size():
    from lmcore.predictors.hazard import FEATURES, load_model

    model = load_model()
    rows = ours.features_table(model)
    assert sorted(r[0] for r in rows) == sorted(model.features)
    assert all(r[1] == FEATURES[r[0]] for r in rows)
    sizes = [abs(r[2]) for r in rows]
    assert sizes == sorted(sizes, reverse=True)
    text = ours.format_features(model)
    assert text.splitlines()[1].startswith(rows[0][0]) and "(intercept)" in text


def _summary():
    """A hand-made summary.json with the keys notebook 08 reads."""
    order = ["dbf", "hazard", "step"]
    methods = {m: {"label": m.upper(), "colour": c, "parameter": "p", "trivial": m == "step"}
               for m, c in zip(order, ("#9467bd", "#d62728", "#7f7f7f"))}
    point = lambda r: {"precision": 0.9, "recall": r, "median_lead": 7.0,
                       "intervals": {"precision": [0.8, 1.0], "recall": [r - 0.1, r + 0.1],
                                     "median_lead": [5.0, 9.0]}}
    diff = lambda wins: {"recall": [0.1, -0.02, 0.2], "median_lead": [3.0, -0.4, 6.0],
                         "precision_ours": 0.95, "precision_theirs": None, "wins": wins,
                         "wins_both_intervals": False, "theirs_reaches_target": not wins}
    bins = [{"lo": k / 10, "hi": (k + 1) / 10, "n": 0 if k == 5 else 10 + k,
             "mean_probability": math.nan if k == 5 else k / 10 + 0.05,
             "stall_fraction": math.nan if k == 5 else k / 10} for k in range(10)]
    return {"order": order, "methods": methods,
            "test": {"tuned": {"dbf": point(0.4), "hazard": point(0.5), "step": point(0.2)}},
            "families": {"wall": {m: {"recall": 0.3} for m in order},
                         "clutter": {m: {"recall": None} for m in order}},
            "calibration_steps": {"dbf": {"bins": bins, "ece": 0.12, "n": 100},
                                  "hazard": {"bins": bins, "ece": 0.01, "n": 100}},
            "tuning": {"hazard": {"variant": "hazard", "k": 13, "value": 0.5}},
            "ours": {"best": "hazard", "precision_bar": 0.9,
                     "groups": {"all": {"dbf": diff(True), "step": diff(False)},
                                "wall": {"dbf": diff(False), "step": diff(False)}},
                     "leave_one_family_out": {"wall": {"dbf": diff(False), "step": diff(True)}}}}


def test_summary_readers_and_figures():
    s = _summary()
    table = ours.format_test_table(s).splitlines()
    assert len(table) == 4 and table[2].startswith("HAZARD") and "50.0 [ 40.0,  60.0]" in table[2]
    fam = ours.format_families(s).splitlines()
    assert fam[1].split()[0] == "wall" and "n/a" in fam[2]
    text = ours.format_ours(s, groups=("all", "wall", "clutter"))
    assert "wins against 1 of 2" in text
    assert "WINS (theirs never reached the precision target)" in text
    assert "clutter episodes" not in text  # a group the summary lacks is left out
    assert "tuned without wall, tested on wall: wins against 1 of 2" in text
    assert "lead +3 [+0, +6]" in text  # a lead rounds to a whole step, never "-0"
    from lmcore.analysis.methods import variants

    assert ours.tuned_threshold(s, "hazard") == ("hazard", variants()["hazard"].thresholds[13])
    fig = ours.reliability_figure(s)
    assert "ECE 0.010" in " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    fig = ours.ours_figure(s)
    assert len(fig.axes) == 2
