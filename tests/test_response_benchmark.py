"""The response benchmark (lmcore.analysis.responses): its figures by hand, its fixed-step
trigger against the predictor itself, and ``lmcore responses`` end to end on two worlds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lmcore.analysis import responses as rs
from lmcore.method.simulator import simulate
from lmcore.responses import BUILTIN, make


def _row(e, family, trap, trigger, response, outcome, length, shortest=10.0, lead="",
         in_trap=0, steps=100):
    return {"episode": e, "family": family, "trap": int(trap), "stall_step": 50 if trap else "",
            "trigger": trigger, "response": response, "lead": lead, "alarm_step": "",
            "outcome": outcome, "steps": steps, "path_length": length, "shortest": shortest,
            "in_trap": in_trap, "acts": 1, "plan_ms_max": 3.0 if response == "replan" else 0.0,
            "seconds": 0.01, "error": ""}


def _synthetic():
    """Four episodes: 0 and 1 trap episodes, 2 and 3 free (plain APF reaches the goal)."""
    rows = []
    base = {0: (True, "stuck", 8.0), 1: (True, "stuck", 6.0), 2: (False, "goal", 10.0),
            3: (False, "goal", 12.0)}
    for e, (trap, outcome, length) in base.items():
        rows.append(_row(e, "wall", trap, "none", "none", outcome, length))
    for trig in list(rs.BOUNDS) + list(rs.TRIGGERS):
        for resp in BUILTIN:
            for e, (trap, outcome, length) in base.items():
                if resp == "replan" and trig == "hazard":
                    # reaches both traps' goals (paths 12 and 15 against 10), detours 10 -> 11
                    # on episode 2, same on 3
                    out, ln = {0: ("goal", 12.0), 1: ("goal", 15.0), 2: ("goal", 11.0),
                               3: ("goal", 12.0)}[e]
                    lead = {0: 4, 1: 6}.get(e, "")
                elif resp == "random_walk":
                    out, ln = {0: ("goal", 20.0), 1: ("stuck", 9.0), 2: ("goal", 10.0),
                               3: ("goal", 12.0)}[e]
                    lead = {0: 0, 1: 0}.get(e, "")
                else:
                    out, ln, lead = ("stuck", length, 0 if trap else "") if trap else (
                        "goal", length, "")
                rows.append(_row(e, "wall", trap, trig, resp, out, ln, lead=lead,
                                 in_trap=5 if trap else 0))
    return rows


def test_the_figures_of_a_pair_by_hand():
    s = rs.summarize(_synthetic(), best="hazard", resamples=50)
    f = s["pairs"]["hazard"]["replan"]
    assert f["trap_episodes"] == 2 and f["trap_goals"] == 2
    assert f["goal_rate_trap"] == 1.0
    assert f["median_path_ratio"] == pytest.approx(np.median([1.2, 1.5]))
    # free episodes 2 and 3: 11 + 12 against 10 + 12
    assert f["false_alarm_extra"] == pytest.approx(23 / 22 - 1)
    assert f["free_lost"] == 0
    assert f["median_lead"] == 5.0
    rw = s["pairs"]["stall"]["random_walk"]
    assert rw["trap_goals"] == 1 and rw["goal_rate_trap"] == 0.5
    assert rw["median_path_ratio"] == pytest.approx(2.0)
    t = s["targets"]
    assert t["replan_vs_random_walk"] == 2.0
    assert t["met"]["path_ratio_1_3"] is False  # the median of 1.2 and 1.5 is 1.35
    assert s["none"]["goal_rate"] == 0.5 and s["trap_episodes"] == 2


def test_the_table_prints_the_targets():
    s = rs.summarize(_synthetic(), best="hazard", resamples=20)
    text = rs.format_table(s)
    assert "4 test episodes, 2 trap episodes" in text
    assert "x2.00" in text and "target >= 1.5" in text


def _trap_scene():
    from lmcore.scenarios.scenario import load_scenario
    from pathlib import Path

    return load_scenario(Path(__file__).resolve().parents[1] / "data" / "scenarios" / "u_trap.json")


@pytest.mark.parametrize("response", ["random_walk", "replan"])
def test_a_fixed_step_trigger_is_the_predictor_itself(response):
    """Until the alarm the response run is the plain run, so a trigger that fires at the
    predictor's alarm step gives the same episode as the predictor."""
    from lmcore.analysis.experiment import default_predictors

    sc = _trap_scene()
    preds = default_predictors(sc, keep_areas=False)
    real = simulate(sc.grid, sc.start, sc.goal, apf=sc.apf, lidar=sc.lidar, predictors=preds,
                    max_steps=sc.max_steps, stuck=sc.stuck, vehicle=sc.vehicle,
                    response=make(response), trigger="dbf")
    alarm = real.predictors["dbf"].alarm
    assert alarm is not None
    fixed = simulate(sc.grid, sc.start, sc.goal, apf=sc.apf, lidar=sc.lidar,
                     predictors={"trigger": rs.AtStep(alarm.step, alarm.x_lm)},
                     max_steps=sc.max_steps, stuck=sc.stuck, vehicle=sc.vehicle,
                     response=make(response), trigger="trigger")
    assert real.outcome == fixed.outcome and real.steps == fixed.steps
    np.testing.assert_array_equal(real.positions(), fixed.positions())


def test_lmcore_responses_end_to_end(tmp_path, capsys):
    from lmcore.cli import main

    out = tmp_path / "r"
    assert main(["responses", "--episodes", "3", "--jobs", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "3 test episodes" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 3 and not summary["errors"]
    rows = rs.read_rows(out / "responses.csv.gz")
    assert {r["response"] for r in rows} == {"none", *BUILTIN}
    assert (out / "goal_vs_lead.png").stat().st_size > 1000


def _tuning_file(tmp_path, change):
    d = rs.bundled_summary()
    change(d)
    path = tmp_path / "t.json"
    path.write_text(json.dumps(d))
    return str(path)


def _k999(d):
    d["tuning"]["dbf"]["k"] = 999


def _nope(d):
    d["tuning"]["hazard"]["variant"] = "nope"


def _gone(d):
    del d["tuning"]["method1"]


@pytest.mark.parametrize("change, message", [
    (_k999, "dbf: k = 999 is not one of its 20 thresholds"),
    (_nope, "hazard: no variant 'nope' of it"),
    (_gone, "no operating point for method1"),
])
def test_a_bad_tuning_file_is_refused_before_any_world_runs(tmp_path, capsys, change, message):
    from lmcore.cli import main

    out = tmp_path / "out"
    assert main(["responses", "--episodes", "2", "--tuning", _tuning_file(tmp_path, change),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (out / "summary.json").exists()


def test_out_that_is_a_file_is_refused_before_any_world_runs(tmp_path, capsys):
    from lmcore.cli import main

    f = tmp_path / "f"
    f.write_text("mine")
    assert main(["responses", "--episodes", "2", "--out", str(f)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert f.read_text() == "mine"
