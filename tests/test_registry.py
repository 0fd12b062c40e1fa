"""One registry of predictors: a toy predictor written here, and registered here, shows up
in a scenario file's sections, an episode, ``lmcore run --json``, a benchmark row, the
figures' colours and the explorer's table, with no other file touched."""

from dataclasses import dataclass
import json

import pytest

from lmcore.method.simulator import Alarm
from lmcore.predictors import PredictorSpec, predictors, register, spec, unregister

# ---------------------------------------------------------------------------------------------
# The toy predictor: one module's worth (params, schema, the Predictor protocol)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ToyParams:
    """Alarm at a fixed step."""

    at_step: int = 3


TOY_SCHEMA = {"type": "object", "additionalProperties": False,
              "properties": {"at_step": {"type": "integer", "minimum": 0}}}


@dataclass
class ToyRecord:
    t: int
    score: float


class ToyPredictor:
    name = "toy"

    def __init__(self, params: ToyParams):
        self.params = params
        self.alarm, self.records = None, []

    def reset(self, context) -> None:
        self.alarm, self.records = None, []

    def observe(self, record):
        self.records.append(ToyRecord(record.t, float(record.t >= self.params.at_step)))
        if self.alarm is None and record.t >= self.params.at_step:
            self.alarm = Alarm(step=record.t, message="toy: the step has come")
            return self.alarm
        return None


TOY = PredictorSpec("toy", "Toy (alarm at a step)", "#17becf", ("baselines", "toy"), ToyParams,
                    TOY_SCHEMA, lambda params, keep_areas: ToyPredictor(params))


@pytest.fixture
def toy():
    register(TOY)
    try:
        yield TOY
    finally:
        unregister("toy")


# ---------------------------------------------------------------------------------------------


def test_the_built_in_predictors_are_registered_in_display_order():
    assert [s.name for s in predictors()] == ["method1", "method2", "dbf", "lookahead",
                                                 "hazard"]
    assert spec("dbf").threshold == "gamma" and spec("dbf").score == "bel_lm"
    with pytest.raises(KeyError, match="registered: method1, method2, dbf, lookahead"):
        spec("nope")
    with pytest.raises(ValueError, match="already registered"):
        register(spec("dbf"))
    with pytest.raises(ValueError, match="built in"):
        unregister("dbf")


def test_a_toy_predictor_reads_its_section_and_observes_the_episode(toy, bundled):
    from lmcore.analysis.experiment import run_scenario
    from lmcore.scenarios.scenario import load_scenario, scenario_from_dict, scenario_to_dict

    scenario, _ = bundled("wall")
    data = scenario_to_dict(load_scenario(scenario.path))
    assert data["baselines"]["toy"] == {"at_step": 3}  # its defaults are written
    data["baselines"]["toy"] = {"at_step": 7}
    changed = scenario_from_dict(data, base_dir=scenario.path.parent)
    assert changed.toy == ToyParams(at_step=7)
    data["baselines"]["toy"] = {"at_step": -1}  # its schema validates its section
    with pytest.raises(ValueError, match=r"baselines\.toy\.at_step"):
        scenario_from_dict(data, base_dir=scenario.path.parent)

    episode = run_scenario(changed)
    assert list(episode.predictors) == ["method1", "method2", "dbf", "lookahead", "hazard", "toy"]
    assert episode.predictions["toy"].step == 7
    assert episode.to_json("wall")["predictions"]["toy"]["step"] == 7


def test_a_toy_predictor_runs_from_the_command_line(toy, capsys):
    from lmcore.cli import main
    from lmcore.scenarios.scenario import bundled_scenarios

    assert main(["run", str(bundled_scenarios()["wall"]), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["predictions"]["toy"]["step"] == 3


def test_a_toy_predictor_gets_benchmark_rows_and_a_colour(toy):
    from lmcore.analysis import methods as scored
    from lmcore.analysis.benchmark import RunConfig, columns, run_task, summarize_rows

    assert list(scored.methods())[-1] == "toy"  # after the built-in ones and the baselines
    assert scored.method_colours()["toy"] == "#17becf"
    assert "toy" in columns()
    config = RunConfig(episodes=1, dev_episodes=1, seed=3, dev_seed=4, families=("wall",))
    rows = [run_task(task, config) for task in config.iter_tasks()]
    # scored by its own alarm: one operating point, crossed at its alarm step
    assert [r["toy"] for r in rows] == ["3", "3"]
    rows = [{c: "" if r.get(c) is None else str(r[c]) for c in columns()} for r in rows]
    summary = summarize_rows(rows, config)
    assert summary["methods"]["toy"]["label"] == "Toy (alarm at a step)"
    assert summary["tuning"]["toy"]["variant"] == "toy"
    assert summary["test"]["default"]["toy"]["hit"] + summary["test"]["default"]["toy"]["early"] \
        + summary["test"]["default"]["toy"]["false_alarm"] == 1  # it alarmed in the episode


def test_a_toy_predictor_is_a_row_of_the_explorers_table(toy):
    from lmcore.labs.widgets import Explorer

    ex = Explorer("wall")
    assert "Toy (alarm at a step)" in ex.readout.value
    assert "step 3" in ex.readout.value
    # its alarm is a line of its colour in the belief plot
    line = ex.view.belief_artists["toy"]
    assert line.get_color() == "#17becf" and line.get_visible()
