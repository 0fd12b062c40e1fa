"""The random-world generator and the benchmark (lmcore.analysis.worlds, lmcore.analysis.benchmark)."""

from __future__ import annotations

import json
import math
import multiprocessing
import os
from pathlib import Path
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from lmcore.analysis import benchmark as bm
from lmcore.analysis.benchmark import (METHODS, RunConfig, calibration, bootstrap_summary,
                              gamma_alarm_steps, read_rows, run_benchmark, run_task)
from lmcore.cli import main
from lmcore.scenarios.scenario import load_scenario
from lmcore.analysis.scoring import CATEGORIES
from lmcore.analysis.worlds import (FAMILIES, OFFICE_DISTANCE, WorldRanges, episode_seed,
                           generate_world, world_scenario, write_world)


# --------------------------------------------------------------------------------- generator


def _world_json(family: str, seed: int) -> str:
    return json.dumps(generate_world(family, seed).data, sort_keys=True)


def test_episode_seed_depends_on_run_seed_and_index_only():
    seeds = {episode_seed(7, i) for i in range(200)}
    assert len(seeds) == 200  # distinct streams per index
    assert episode_seed(7, 3) == episode_seed(7, 3)
    assert episode_seed(7, 3) != episode_seed(8, 3)
    assert all(0 <= s < 2 ** 63 for s in seeds)


def test_generator_is_the_same_in_another_process():
    """A fresh interpreter (spawned, no shared state) draws the same worlds, byte for byte."""
    cases = [(f, episode_seed(11, i)) for i, f in enumerate(FAMILIES)]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:
        theirs = pool.starmap(_world_json, cases)
    assert theirs == [_world_json(f, s) for f, s in cases]


@pytest.mark.parametrize("family", FAMILIES)
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(min_value=0, max_value=2 ** 63 - 1))
def test_every_family_gives_a_valid_scenario(family, seed, tmp_path_factory):
    world = generate_world(family, seed)
    sc = world_scenario(world, validate=True)  # raises ScenarioError if the contract is broken
    assert world_scenario(world) == sc  # the benchmark's direct build is the same scenario
    ranges = WorldRanges()
    low = OFFICE_DISTANCE[0] if family == "office" else ranges.distance[0]
    assert float(np.hypot(*(sc.goal - sc.start))) >= low - 1e-9
    assert not sc.grid.is_occupied(sc.start) and not sc.grid.is_occupied(sc.goal)
    assert sc.lidar.range in ranges.sensor_range
    # written as a scenario file, it loads back as the same scenario
    path = write_world(world, tmp_path_factory.mktemp("w") / "world.json")
    assert load_scenario(path) == sc


@pytest.mark.parametrize("family, seed", [("u_trap", 5423068296652900986),
                                          ("mixture", 4981426685851041855)])
def test_no_shape_wholly_outside_the_map(family, seed):
    """Regression: a segment's box was widened by its whole thickness instead of half, so a
    wall just outside the map was kept and the scenario check rejected the world (9 of the
    first 10,000 episodes of seed 2026 were recorded as errors)."""
    world = generate_world(family, seed)
    world_scenario(world, validate=True)


# ---------------------------------------------------------------------------------- scoring


def test_gamma_alarm_steps_by_hand():
    # steps 10..14, beliefs nan, .2, .5, .4, .9: the running maximum is -1, .2, .5, .5, .9,
    # so gamma .45 and .5 first hold at step 12, .85 at 14, .95 never
    steps = [10, 11, 12, 13, 14]
    got = gamma_alarm_steps([math.nan, 0.2, 0.5, 0.4, 0.9], steps, [0.1, 0.45, 0.5, 0.85, 0.95])
    assert got == [11, 12, 12, 14, None]
    assert gamma_alarm_steps([], [], [0.5]) == [None]


def test_figures_of_hand_made_episodes():
    # six episodes: hit (lead 3), hit (lead 7), early (lead 80), false alarm, miss, quiet
    code = {c: k for k, c in enumerate(CATEGORIES)}
    cat = np.array([code[c] for c in ("hit", "hit", "early", "false_alarm", "miss", "quiet")])
    lead = np.array([3.0, 7.0, 80.0, math.nan, math.nan, math.nan])
    s = bootstrap_summary({"m": cat}, {"m": lead}, np.random.default_rng(0), resamples=50)["m"]
    # precision = hits / alarms = 2 / (2 + 1 + 1); recall = hits / stuck = 2 / (2 + 1 + 1)
    assert s["precision"][0] == 0.5 and s["recall"][0] == 0.5
    assert s["lead_median"][0] == 5.0  # median of the hits' leads 3 and 7
    assert s["counts"] == {"hit": 2, "early": 1, "false_alarm": 1, "miss": 1, "quiet": 1}
    lo, hi = s["precision"][1:]
    assert 0.0 <= lo <= 0.5 <= hi <= 1.0


def test_run_task_scores_every_method_against_its_own_alarm():
    config = RunConfig(episodes=6, seed=7, cases=False)
    for task in config.tasks():
        rows = run_task(task, config)
        assert [r["method"] for r in rows] == list(METHODS)
        for r in rows:
            stuck, alarm = r["stuck_step"], r["alarm_step"]
            if stuck is None:
                assert r["class"] == ("quiet" if alarm is None else "false_alarm")
            elif alarm is None:
                assert r["class"] == "miss"
            else:
                assert r["lead"] == stuck - alarm
                assert r["class"] == ("hit" if r["lead"] <= config.horizon else "early")
        for r in rows[2:]:  # the Bayesian ones: the trace at gamma 0.85 gives the alarm
            k = bm.GAMMAS.index(0.85)
            at = r["gamma_alarms"].split(";")[k]
            assert (at == "") == (r["alarm_step"] is None)
            if at:
                assert int(at) == r["alarm_step"]


def test_calibration_binning_by_hand():
    beliefs = [0.05, 0.15, 0.12, 0.95, 1.0]
    stalled = [False, True, False, True, True]
    cal = calibration(beliefs, stalled, bins=10)
    b = cal["bins"]
    assert [x["n"] for x in b] == [1, 2, 0, 0, 0, 0, 0, 0, 0, 2]  # 1.0 falls in the last bin
    assert b[1]["mean_belief"] == pytest.approx(0.135) and b[1]["stall_fraction"] == 0.5
    assert math.isnan(b[2]["mean_belief"])
    # ECE = (1 |.05 - 0| + 2 |.135 - .5| + 2 |.975 - 1|) / 5 = (.05 + .73 + .05) / 5 = .166
    assert cal["ece"] == pytest.approx(0.166)


# ------------------------------------------------------------------------------ the run


def test_a_crashed_episode_is_recorded_with_its_seed(tmp_path, monkeypatch):
    real = bm.generate_world

    def flaky(family, seed, ranges):
        if seed == episode_seed(3, 1):
            raise RuntimeError("boom")
        return real(family, seed, ranges)

    monkeypatch.setattr(bm, "generate_world", flaky)
    res = run_benchmark(RunConfig(episodes=3, seed=3, cases=False), tmp_path, progress=False,
                        figures=False)
    assert res.summary["episodes"]["errors"] == 1
    err = res.summary["errors"][0]
    assert err["episode"] == 1 and err["seed"] == str(episode_seed(3, 1))
    assert "boom" in err["error"]
    rows = read_rows(tmp_path / "episodes.csv")
    assert sum(r["class"] == "error" for r in rows) == len(METHODS)


def test_read_rows_drops_a_torn_line_and_an_incomplete_episode(tmp_path):
    run_benchmark(RunConfig(episodes=2, seed=1, cases=False), tmp_path, progress=False,
                  figures=False)
    log = tmp_path / "episodes.csv"
    lines = log.read_text().splitlines(keepends=True)
    # the second episode's first two rows, and half of its third
    log.write_text("".join(lines[:1 + len(METHODS) + 2]) + lines[1 + len(METHODS) + 2][:20])
    rows = read_rows(log)
    assert {r["episode"] for r in rows} == {"0"} and len(rows) == len(METHODS)


_KILLED_RUN = """
import sys
from lmcore.analysis.benchmark import RunConfig, run_benchmark
run_benchmark(RunConfig(episodes=24, seed=5, cases=False), sys.argv[1], jobs=1,
              progress=False, figures=False, chunk_size=1)
"""


def test_resume_after_a_killed_run_equals_an_uninterrupted_one(tmp_path):
    config = RunConfig(episodes=24, seed=5, cases=False)
    whole = run_benchmark(config, tmp_path / "whole", progress=False, figures=False)
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_RUN, str(out)])
    log = out / "episodes.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if log.exists() and len(read_rows(log)) >= 5 * len(METHODS):
            break
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    kept = len(read_rows(log)) // len(METHODS)
    assert kept >= 5
    with open(log, "a") as f:
        f.write("24,random,24,1")  # a torn line, as a kill in the middle of a write leaves
    resumed = run_benchmark(config, out, resume=True, progress=False, figures=False)
    assert resumed.ran == 24 - kept  # the finished episodes were not redone
    assert (out / "summary.json").read_bytes() == (tmp_path / "whole" / "summary.json").read_bytes()
    assert (out / "episodes.csv").read_bytes() == (tmp_path / "whole" / "episodes.csv").read_bytes()


def test_resume_retries_error_episodes_only_when_asked(tmp_path, monkeypatch, capsys):
    config = RunConfig(episodes=6, seed=3, cases=False)
    whole = run_benchmark(config, tmp_path / "whole", progress=False, figures=False)
    real = bm.simulate_task

    def flaky(task, cfg):  # episode 2 fails as a host's MemoryError would
        if task.episode == 2:
            raise MemoryError("no memory left")
        return real(task, cfg)
    monkeypatch.setattr(bm, "simulate_task", flaky)
    out = tmp_path / "run"
    first = run_benchmark(config, out, progress=False, figures=False)  # jobs=1: this process
    assert first.summary["episodes"]["errors"] == 1
    assert [int(e["episode"]) for e in first.summary["errors"]] == [2]
    monkeypatch.setattr(bm, "simulate_task", real)
    # --resume alone keeps the error: nothing to run
    kept = run_benchmark(config, out, resume=True, progress=False, figures=False)
    assert kept.ran == 0 and kept.summary["episodes"]["errors"] == 1
    # with --retry-errors the one episode runs again, and the run equals an uninterrupted one
    retried = run_benchmark(config, out, resume=True, retry_errors=True, progress=False,
                            figures=False)
    assert retried.ran == 1 and retried.summary["episodes"]["errors"] == 0
    assert (out / "summary.json").read_bytes() == (tmp_path / "whole" / "summary.json").read_bytes()
    assert (out / "episodes.csv").read_bytes() == (tmp_path / "whole" / "episodes.csv").read_bytes()
    # the option alone completes nothing: one line, exit 2
    code = main(["benchmark", "--episodes", "6", "--seed", "3", "--no-cases", "--jobs", "1",
                 "--out", str(out), "--retry-errors"])
    err = capsys.readouterr().err
    assert code == 2 and "needs --resume" in err and len(err.strip().splitlines()) == 1
    assert whole.summary["episodes"]["errors"] == 0


def test_resume_refuses_other_settings(tmp_path, capsys):
    run_benchmark(RunConfig(episodes=2, seed=1, cases=False), tmp_path, progress=False,
                  figures=False)
    code = main(["benchmark", "--episodes", "3", "--seed", "1", "--no-cases", "--jobs", "1",
                 "--out", str(tmp_path), "--resume"])
    err = capsys.readouterr().err
    assert code == 2 and "differ in: episodes" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv", [["--episodes", "0"], ["--seed", "-1"], ["--jobs", "x"],
                                  ["--families", "moon"]])
def test_bad_options_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["benchmark", *argv])
    assert exc.value.code == 2


def test_summary_identical_for_one_and_two_processes_and_a_dask_cluster(tmp_path):
    """The issue's check: --episodes 40 --seed 7 with --jobs 1, --jobs 2 and a LocalCluster
    (two worker processes on the loopback, started and stopped here) give one summary.json."""
    from distributed import LocalCluster

    base = ["benchmark", "--episodes", "40", "--seed", "7"]
    assert main([*base, "--jobs", "1", "--out", str(tmp_path / "j1")]) == 0
    assert main([*base, "--jobs", "2", "--out", str(tmp_path / "j2")]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, host="127.0.0.1") as cluster:
        assert main([*base, "--scheduler", cluster.scheduler_address,
                     "--out", str(tmp_path / "dask")]) == 0
    one = (tmp_path / "j1" / "summary.json").read_bytes()
    assert (tmp_path / "j2" / "summary.json").read_bytes() == one
    assert (tmp_path / "dask" / "summary.json").read_bytes() == one
    summary = json.loads(one)
    assert summary["episodes"] == {"random": 40, "case": 32, "errors": 0}
    for name in ("headline.png", "gamma_curves.png", "calibration.png",
                 "sensitivity_families.png", "sensitivity_cases.png", "outcomes.png"):
        from PIL import Image

        with Image.open(tmp_path / "j1" / name) as im:
            assert im.width <= 960


@pytest.mark.parametrize("family", ["u_trap", "office"])
def test_a_written_world_reopens_in_the_explorer(family, tmp_path, monkeypatch):
    """The gallery's promise: any episode opens in the explorer from its family and seed (the
    office's map path is rewritten relative to the new file)."""
    import matplotlib

    matplotlib.use("Agg")
    from lmcore.labs.widgets import Explorer

    monkeypatch.chdir(tmp_path)  # the map must resolve from the file, not the folder we are in
    world = generate_world(family, episode_seed(2026, 2))
    path = write_world(world, tmp_path / "example.json")
    explorer = Explorer(path)
    try:
        assert explorer.scenario == world_scenario(world)
    finally:
        explorer.close()
