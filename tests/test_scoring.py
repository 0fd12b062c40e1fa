"""Scoring rules of method.md section 7, case by case."""

import math

import numpy as np
import pytest

from lmcore.analysis.scoring import Score, dbf_alarm_step, gamma_sweep, score_alarm, summarize


@pytest.mark.parametrize("alarm, stuck, category, lead", [
    (100, 108, "hit", 8),          # 8 steps before the stall
    (108, 108, "hit", 0),          # at the stall step itself: a hit with lead 0
    (50, 108, "early", 58),        # more than H = 50 steps before
    (58, 108, "hit", 50),          # exactly H before
    (None, 108, "miss", None),
    (120, 108, "miss", None),      # after the stall does not count
    (30, None, "false_alarm", None),
    (None, None, "quiet", None),
])
def test_score_alarm(alarm, stuck, category, lead):
    s = score_alarm(alarm, stuck, horizon=50)
    assert s.category == category and s.lead == lead


def test_summarize():
    scores = [score_alarm(100, 108), score_alarm(60, 63), score_alarm(None, 70),
              score_alarm(5, None), score_alarm(None, None)]
    s = summarize(scores)
    assert s.counts == {"hit": 2, "early": 0, "false_alarm": 1, "miss": 1, "quiet": 1}
    # precision = 2 hits / 3 alarms; recall = 2 hits / 3 stuck episodes
    assert s.precision == pytest.approx(2 / 3) and s.recall == pytest.approx(2 / 3)
    # leads 8 and 3: median 5.5, quartiles 4.25 and 6.75 (linear interpolation)
    assert (s.lead_q1, s.lead_median, s.lead_q3) == pytest.approx((4.25, 5.5, 6.75))
    empty = summarize([])
    assert math.isnan(empty.precision) and math.isnan(empty.lead_median)


def test_dbf_alarm_step_reads_a_trace():
    trace = [math.nan, 0.1, 0.5, 0.86, 0.99]
    assert dbf_alarm_step(trace, 0.85) == 3
    assert dbf_alarm_step(trace, 0.5) == 2
    assert dbf_alarm_step(trace, 1.0) is None
    assert dbf_alarm_step(trace, 0.85, steps=[10, 11, 12, 13, 14]) == 13


def test_gamma_sweep_agrees_with_re_simulation(bundled):
    from lmcore.analysis.experiment import run_scenario

    scenario, ep = bundled("wall")
    gammas = [0.5, 0.85, 0.99]
    sweep = gamma_sweep([ep], gammas)
    for g, summary in zip(gammas, sweep):
        again = run_scenario(scenario, gamma=g)
        lead = again.stuck_step - again.predictions["dbf"].step
        assert summary.counts["hit"] == 1 and summary.lead_median == lead
    # a higher threshold never raises the alarm earlier
    leads = [s.lead_median for s in sweep]
    assert leads == sorted(leads, reverse=True)
