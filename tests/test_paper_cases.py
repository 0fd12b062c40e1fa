"""End to end: every bundled scenario does what its description says; Table 1 holds.

The paper's own numbers come from data/reference/paper_table1.json; ours are computed here.
"""

from dataclasses import replace
import math

import numpy as np
import pytest

from lmcore.analysis.experiment import run_scenario
from lmcore.labs.paper import format_table1, paper_table1, table1

REFERENCE = paper_table1()


@pytest.mark.parametrize("case", ["wall", "hallway"])
def test_paper_case_stalls_near_the_papers_step(bundled, case):
    _, ep = bundled(case)
    paper_stall = REFERENCE["cases"][case]["stall_step"]
    assert ep.outcome == "stuck"
    assert abs(ep.stuck_step - paper_stall) <= 0.15 * paper_stall


@pytest.mark.parametrize("case", ["wall", "hallway"])
def test_bayesian_alarm_precedes_the_stall(bundled, case):
    scenario, ep = bundled(case)
    alarm = ep.predictions["dbf"]
    assert alarm is not None
    assert ep.stuck_step - alarm.step >= 5
    assert alarm.belief >= scenario.dbf.gamma
    # steps_remaining = ceil(|X_lm - X(t)| / Delta)
    x = ep.records[alarm.step].position
    assert alarm.steps_remaining == math.ceil(np.linalg.norm(alarm.x_lm - x) / scenario.apf.step)


@pytest.mark.parametrize("case", ["wall", "hallway"])
def test_methods_one_and_two_stay_silent_before_the_stall(bundled, case):
    # our reading of both methods: the equilibrium lies beyond lambda_stagnation / 2 and
    # the sector always holds a gap wider than w_pass (see method.md section 6)
    scenario, ep = bundled(case)
    assert ep.predictions["method1"] is None and ep.predictions["method2"] is None
    horizons = [r.horizon for r in ep.predictors["method2"].records]
    assert min(horizons) >= scenario.lidar.range / 2
    gaps = [r.widest_gap for r in ep.predictors["method1"].records if not math.isnan(r.widest_gap)]
    assert min(gaps) >= scenario.method1.w_pass


def test_the_trigger_and_the_hypothesis_of_the_wall_case(bundled):
    scenario, ep = bundled("wall")
    dbf = ep.predictors["dbf"]
    (hyp,) = dbf.hypotheses
    # the trigger needs |F_rep| > 0: the wall face is 15 m ahead and the sensor reaches 8 m,
    # so the first return comes at step (15 - 8) / 0.1 = 70, exactly at rho0, where eq. 1's
    # factor (1/d - 1/rho0) is 0; the first push, and the trigger, come one step later
    first_hit = next(r.t for r in ep.records if len(r.points))
    first_push = next(r.t for r in ep.records if np.any(r.f_rep != 0))
    assert (first_hit, first_push) == (70, 71)
    assert hyp.t0 == first_push
    # symmetric scene: X_lm straight ahead, on the line x = 20, between robot and wall
    assert hyp.x_lm[0] == pytest.approx(20.0, abs=1e-9)
    assert hyp.x_t0[1] < hyp.x_lm[1] < 25.0
    assert len(hyp.group_a) == math.floor(hyp.s_lm / scenario.apf.step + 1e-9) + 2
    assert hyp.bel_t0 == pytest.approx(1 / len(hyp.group_a))
    recs = [r for r in dbf.records if r.active]
    # L_t never decreases: RA only grows inside a fixed AOI
    l = np.array([r.l_t for r in recs])
    assert np.all(np.diff(l) >= 0) and 0 < l[0] < 1
    # the first two steps follow the two-state recursion from bel_t0
    b_lm, b_n = hyp.bel_t0, 1 - hyp.bel_t0
    for r in recs[:2]:
        lm, n = r.a_t * b_lm * r.l_t, (1 - r.a_t) * b_n * (1 - r.l_t)
        b_lm, b_n = lm / (lm + n), n / (lm + n)
        assert r.bel_lm == pytest.approx(b_lm, rel=1e-9)
        assert r.bel_n == pytest.approx(b_n, rel=1e-9)


def test_side_opening_is_a_would_be_false_alarm(bundled):
    scenario, ep = bundled("side_opening")
    assert ep.outcome == "goal" and ep.predictions["dbf"] is None
    events = [r.event for r in ep.predictors["dbf"].records if r.event]
    assert events[:2] == ["trigger", "dropped_parallel"]
    # the paper's literal behaviour (no re-check of parallelism) raises a false alarm
    literal = run_scenario(scenario.with_changes(dbf=replace(scenario.dbf, recheck_parallel=False)))
    assert literal.outcome == "goal" and literal.predictions["dbf"] is not None
    assert "dropped_passed" in [r.event for r in literal.predictors["dbf"].records]


def test_open_field_reaches_the_goal_quietly(bundled):
    _, ep = bundled("open_field")
    assert ep.outcome == "goal"
    assert all(a is None for a in ep.predictions.values())


def test_u_trap_and_office_are_traps(bundled):
    for name in ("u_trap", "office"):
        _, ep = bundled(name)
        assert ep.outcome == "stuck"
        alarm = ep.predictions["dbf"]
        assert alarm is not None and alarm.step < ep.stuck_step


def test_table1_rows_put_the_papers_numbers_beside_ours(bundled):
    episodes = {case: bundled(case)[1] for case in REFERENCE["cases"]}
    rows = table1(episodes, REFERENCE)
    assert len(rows) == 6
    for r in rows:
        assert r.paper_step == REFERENCE["cases"][r.case]["methods"][r.method]["step"]
        assert r.our_stall == episodes[r.case].stuck_step
        if r.method == "dbf":
            assert r.fired and r.detection == episodes[r.case].predictions["dbf"].step
        else:
            assert not r.fired and r.detection == r.our_stall
    text = format_table1(rows)
    assert "DBF" in text and "(stall)" in text and "100 (belief 0.89)" in text
