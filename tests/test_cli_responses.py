"""``lmcore run --response`` and the scenario file's ``response`` section, end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lmcore.cli import main
from lmcore.responses import BUILTIN, ResponseChoice
from lmcore.scenarios.scenario import ScenarioError, load_scenario, save_scenario, scenario_from_dict

DATA = Path(__file__).resolve().parents[1] / "data" / "scenarios"


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_run_with_replan_reaches_the_office_goal_and_reports_each_plan(capsys):
    plain = _json(capsys, ["run", str(DATA / "office.json"), "--json"])
    assert plain["outcome"] == "stuck" and "response" not in plain
    out = _json(capsys, ["run", str(DATA / "office.json"), "--json", "--response", "replan",
                         "--trigger", "dbf"])
    r = out["response"]
    assert out["outcome"] == "goal"
    assert r["name"] == "replan" and r["trigger"] == "dbf"
    plans = [e for e in r["events"] if e["kind"] == "plan"]
    assert plans and len(r["replan_ms"]) == r["replans"] >= len(plans) > 0
    assert all(ms > 0 for ms in r["replan_ms"])
    assert r["path_length"] > 0
    # the first plan is made at the DBF's alarm, which comes before the plain run's stall
    assert plans[0]["step"] == out["predictions"]["dbf"]["step"] < plain["stuck_step"]


@pytest.mark.parametrize("response", BUILTIN)
def test_every_response_runs_from_the_command_line_with_its_line(response, capsys, tmp_path):
    png = tmp_path / "r.png"
    assert main(["run", str(DATA / "u_trap.json"), "--response", response, "--trigger", "stall",
                 "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert f"response {response} (triggered by the stall)" in text
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("argv, message", [
    (["--trigger", "dbf"], "--trigger needs a response"),
    (["--response", "replan", "--trigger", "oracle"], "--trigger: no predictor 'oracle'"),
    (["--response", "teleport"], "invalid choice"),
])
def test_bad_response_options_are_one_line(argv, message, capsys):
    try:
        status = main(["run", str(DATA / "u_trap.json"), *argv])
    except SystemExit as done:  # argparse's own refusal
        status = done.code
    assert status == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_the_response_section_round_trips_and_runs(tmp_path, capsys):
    d = json.loads((DATA / "u_trap.json").read_text())
    d["response"] = {"name": "ask_human", "trigger": "lookahead", "ask_human": {"delay": 3}}
    s = scenario_from_dict(d)
    assert s.response == ResponseChoice.of("ask_human", "lookahead",
                                           ResponseChoice.of("ask_human").params.__class__(delay=3))
    path = save_scenario(s, tmp_path / "s.json")
    assert load_scenario(path).response == s.response
    out = _json(capsys, ["run", str(path), "--json"])
    assert out["response"]["name"] == "ask_human" and out["response"]["trigger"] == "lookahead"
    # the plain file is written without a response section
    plain = save_scenario(load_scenario(DATA / "u_trap.json"), tmp_path / "p.json")
    assert "response" not in json.loads(plain.read_text())


@pytest.mark.parametrize("section, message", [
    ({"name": "replan", "trigger": "nobody"}, "response.trigger: names no predictor"),
    ({"name": "fly"}, "response.name: must be one of"),
    ({"name": "replan", "replan": {"cell": 0}}, "response.replan.cell"),
    ({"name": "replan", "replan": {"colour": 1}}, "response.replan"),
    ({"trigger": "dbf"}, "response"),
])
def test_bad_response_sections_are_refused_by_name(section, message):
    d = json.loads((DATA / "u_trap.json").read_text())
    d["response"] = section
    with pytest.raises(ScenarioError, match=message.replace(".", r"\.")):
        scenario_from_dict(d)


def test_a_response_and_halt_on_prediction_are_refused_together():
    d = json.loads((DATA / "u_trap.json").read_text())
    d["response"] = {"name": "replan"}
    d["halt_on_prediction"] = True
    with pytest.raises(ScenarioError, match="choose one"):
        scenario_from_dict(d)


def test_save_scenario_keeps_the_response_that_ran(tmp_path, capsys):
    out = tmp_path / "ran.json"
    assert main(["run", str(DATA / "u_trap.json"), "--response", "virtual_obstacle",
                 "--save-scenario", str(out), "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    saved = json.loads(out.read_text())
    assert saved["response"]["name"] == "virtual_obstacle" and saved["response"]["trigger"] is None
    again = _json(capsys, ["run", str(out), "--json"])
    assert again["response"] == first["response"] | {}  # the same run, event for event
    assert again["outcome"] == first["outcome"] and again["steps"] == first["steps"]
