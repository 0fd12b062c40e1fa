"""The benchmark's numbers in the README and docs/benchmark.md are the bundled run's, as the
code prints them from data/results/summary.json: never typed in."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lmcore.analysis.benchmark import format_table
from lmcore.analysis.methods import scored_methods
from lmcore.scenarios.scenario import data_dir

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def summary():
    return json.loads((data_dir() / "results" / "summary.json").read_text())


@pytest.mark.parametrize("page", ["README.md", "docs/benchmark.md"])
def test_the_table_in_the_page_is_the_bundled_runs(page, summary):
    text = (ROOT / page).read_text()
    assert format_table(summary) in text, (
        f"{page}: the benchmark's table differs from format_table(data/results/summary.json); "
        f"paste what `lmcore benchmark` printed for the bundled run")


def test_the_bundled_run_is_the_pre_registered_one(summary):
    readme = (ROOT / "README.md").read_text()
    config = summary["config"]
    assert f"seed **{config['seed']}**" in readme and f"seed **{config['dev_seed']}**" in readme
    assert summary["episodes"]["test"] >= 10_000 and summary["episodes"]["errors"] == 0
    # every method of the tables was scored, and tuned on the development split
    assert set(summary["tuning"]) == set(scored_methods())
    tuning = json.loads((data_dir() / "results" / "tuning.json").read_text())
    assert tuning["methods"] == summary["tuning"] and tuning["dev_seed"] == config["dev_seed"]


def test_the_instructors_answers_to_notebook_07_are_the_bundled_runs(summary):
    """docs/book/instructor.md's answers to notebook 07's exercises, computed here."""
    page = " ".join((ROOT / "docs" / "book" / "instructor.md").read_text().split())
    pct = lambda x: f"{100 * x:.1f} %"
    # 1: the highest recall at precision >= 0.7 on the development split, read on the test split
    dev, test = summary["curves"]["dev"]["dbf"], summary["curves"]["test"]["dbf"]
    k = max((k for k, p in enumerate(dev["precision"]) if p is not None and p >= 0.7),
            key=lambda k: dev["recall"][k])
    assert f"`gamma` = {dev['values'][k]:g} (development: precision {dev['precision'][k]:.3f}" in page
    assert f"recall {pct(test['recall'][k])} at precision {pct(test['precision'][k])}" in page
    tuned = summary["test"]["tuned"]["dbf"]
    assert f"{pct(tuned['recall'])} at {pct(tuned['precision'])}" in page
    # 2: the stall rates of the test split
    for fam, v in summary["worlds"]["splits"]["test"].items():
        assert f"{fam} {pct(v['stall_rate'][0])}" in page
    # 3: the alarms at the stall, and the recall if they counted
    for m, v in summary["test"]["default"].items():
        counted = (v["hit"] + v["at_stall"]) / v["n_positive"]
        assert f"{v['at_stall']} " in page and f"{pct(v['recall'])} -> {pct(counted)}" in page, m


@pytest.mark.parametrize("page", ["README.md", "docs/responses.md"])
def test_the_responses_table_in_the_page_is_the_bundled_runs(page):
    """The predictor x response table is what ``lmcore responses`` printed for the bundled
    run (data/results/responses/summary.json), and that run is the test split's."""
    from lmcore.analysis.benchmark import TEST_SEED
    from lmcore.analysis.responses import format_table

    summary = json.loads((data_dir() / "results" / "responses" / "summary.json").read_text())
    assert summary["run"]["seed"] == TEST_SEED and summary["episodes"] >= 1000
    assert not summary["errors"]
    text = (ROOT / page).read_text()
    table = format_table(summary)
    if page == "README.md":  # the front door: the goal rates and the targets only
        blocks = table.split("\n\n")
        table = "\n\n".join([blocks[0], blocks[1], blocks[3]])
        assert "targets" not in blocks[1] and "target >= 1.5" in blocks[3]
    assert table in text, (
        f"{page}: the responses' table differs from format_table(data/results/responses/"
        f"summary.json); paste what `lmcore responses` printed for the bundled run")
