"""The random-world generator and the benchmark (lmcore.analysis.worlds, lmcore.analysis.benchmark)."""

from __future__ import annotations

import json
import math
import multiprocessing
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from lmcore.analysis import benchmark as bm
from lmcore.analysis.benchmark import (GAMMAS, RunConfig, Task, calibration, format_table,
                                       read_rows, run_benchmark, run_task, simulate_task,
                                       summarize_rows)
from lmcore.analysis.methods import scored_methods, variants
from lmcore.cli import main
from lmcore.scenarios.scenario import load_scenario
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


# ------------------------------------------------------------------------- rows made by hand


def made_row(episode: int, split: str, family: str, stuck: int | None = None,
             steps: int = 200, alarms: dict | None = None) -> dict:
    """A row of ``episodes.csv`` as read back (strings), made by hand.

    ``alarms``: per variant, one step (its score crosses every threshold there) or a
    function ``k -> step or None`` of the threshold's index; every other variant never
    alarms."""
    row = {c: "" for c in bm.columns()}
    row.update(episode=str(episode), split=split, index=str(episode), seed=str(episode),
               family=family, sensor_range="3.0", eta="0.1", fov_deg="180.0", rays="181",
               distance="10.0", world="{}", outcome="goal" if stuck is None else "stuck",
               steps=str(steps))
    if stuck is not None:
        row.update(stuck_step=str(stuck), stuck_reason="no progress", stall_x="1.0",
                   stall_y="2.0")
    for v in variants().values():
        a = (alarms or {}).get(v.name)
        at = a if callable(a) else (lambda k, a=a: a)
        row[v.name] = ";".join("" if at(k) is None else str(at(k))
                               for k in range(len(v.thresholds)))
    return row


def test_columns_are_distinct():
    """Regression: the trivial baseline "step" and the APF step shared the column "step": the
    log lost the APF step and --resume refused every finished run ("step: not a finite
    number")."""
    cols = bm.columns()
    assert len(set(cols)) == len(cols)
    assert set(bm.base_columns()) <= set(cols)
    assert all(v in cols for v in variants())


def test_figures_of_hand_made_episodes():
    """Seven test episodes, the DBF's default threshold (gamma 0.85): a hit (lead 5), an
    alarm on the stall step, an early alarm (lead 80), a false alarm, a miss, a quiet episode
    and a stall before step 10 (left out)."""
    config = RunConfig(episodes=7, dev_episodes=2, families=("wall",))
    cases = [(40, 35), (30, 30), (100, 20), (None, 20), (50, None), (None, None), (5, 3)]
    rows = [made_row(0, "dev", "wall", stuck=40, alarms={"dbf": 35}),
            made_row(1, "dev", "wall")]
    rows += [made_row(2 + i, "test", "wall", stuck=s, alarms={"dbf": a})
             for i, (s, a) in enumerate(cases)]
    s = summarize_rows(rows, config)
    assert s["episodes"] == {"dev": 2, "test": 7, "errors": 0}
    d = s["test"]["default"]["dbf"]
    assert (d["hit"], d["at_stall"], d["early"], d["false_alarm"], d["miss"], d["quiet"]) \
        == (1, 1, 1, 1, 1, 1)
    assert d["n_early_stall"] == 1 and d["n_positive"] == 4 and d["n_negative"] == 2
    # precision = hits / (hits + early + false alarms) = 1/3; recall = hits / positives = 1/4
    assert d["precision"] == pytest.approx(1 / 3, abs=1e-6)
    assert d["recall"] == pytest.approx(0.25) and d["median_lead"] == 5.0
    assert s["tuning"]["dbf"]["variant"] == "dbf"
    assert s["worlds"]["splits"]["test"]["wall"]["early_stalls"] == 1
    assert s["worlds"]["splits"]["test"]["wall"]["stalled"] == 5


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


# ------------------------------------------------------------------- the test split is held out


def _pattern(first: int, split: str, false_below: int, n: int = 20) -> list[dict]:
    """``n`` episodes, half stalling at step 50 with the DBF crossing every threshold at step
    45 (a hit, lead 5), half not stalling with the DBF crossing its thresholds below index
    ``false_below`` at step 20 (false alarms): the rule picks threshold ``false_below``."""
    out = []
    for i in range(n):
        fam = ("wall", "gap")[(i // 2) % 2]
        if i % 2 == 0:
            out.append(made_row(first + i, split, fam, stuck=50, alarms={"dbf": 45}))
        else:
            out.append(made_row(first + i, split, fam,
                                alarms={"dbf": lambda k: 20 if k < false_below else None}))
    return out


def test_tuning_reads_the_development_split_only():
    """The test split is held out: its rows, changed or deleted, never move the tuning; the
    development split's rows do."""
    config = RunConfig(episodes=40, dev_episodes=20, families=("wall", "gap"))
    dev_a, dev_b = _pattern(0, "dev", 10), _pattern(0, "dev", 15)
    test_a, test_b = _pattern(20, "test", 10, 40), _pattern(20, "test", 15, 40)
    tuned = summarize_rows(dev_a + test_a, config)["tuning"]
    assert tuned["dbf"]["value"] == GAMMAS[10] and tuned["dbf"]["k"] == 10
    # the test split told otherwise (its best threshold is index 15), or nothing at all
    assert summarize_rows(dev_a + test_b, config)["tuning"] == tuned
    assert summarize_rows(dev_a, config)["tuning"] == tuned
    assert summarize_rows(dev_a + test_b[:7], config)["tuning"] == tuned
    # ... but the test split is what the table reads
    assert summarize_rows(dev_a + test_b, config)["test"]["tuned"]["dbf"]["precision"] \
        == pytest.approx(0.5)
    # the development split moves the tuning
    moved = summarize_rows(dev_b + test_a, config)["tuning"]
    assert moved["dbf"]["value"] == GAMMAS[15] and moved["dbf"]["k"] == 15
    assert summarize_rows(dev_b + test_a, config)["test"]["tuned"]["dbf"]["precision"] == 1.0


def test_tuning_of_a_real_run_ignores_its_test_rows():
    config = RunConfig(episodes=6, dev_episodes=6, seed=21, dev_seed=22)
    rows = [run_task(t, config) for t in config.iter_tasks()]
    rows = [{c: "" if r.get(c) is None else str(r[c]) for c in bm.columns()} for r in rows]
    tuned = summarize_rows(rows, config)["tuning"]
    dev = [r for r in rows if r["split"] == "dev"]
    assert summarize_rows(dev, config)["tuning"] == tuned
    # every test row's crossings replaced by another test row's (and its outcome kept)
    test = [r for r in rows if r["split"] == "test"]
    names = list(variants())
    shuffled = [{**r, **{n: test[(i + 1) % len(test)][n] for n in names}} for i, r in
                enumerate(test)]
    assert shuffled != test
    assert summarize_rows(dev + shuffled, config)["tuning"] == tuned


def test_a_test_seed_equal_to_the_development_seed_exits_2_in_one_line(tmp_path, capsys):
    for argv in (["--seed", "5", "--dev-seed", "5"], ["--seed", str(bm.DEV_SEED)]):
        out = tmp_path / "run"
        code = main(["benchmark", "--episodes", "2", *argv, "--jobs", "1", "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert "held out" in err and "--dev-seed" in err and "Traceback" not in err
        assert not out.exists()
    with pytest.raises(bm.BenchmarkError, match="held out"):
        run_benchmark(RunConfig(episodes=1, seed=3, dev_seed=3), tmp_path / "api",
                      progress=False, figures=False)


# ------------------------------------------------------------------------ the balance warning


def test_a_family_far_from_balanced_is_warned_about():
    """200 test episodes per family: wall stalls in 95 %, u_trap in 5 %, gap in 50 %, and
    clutter in 6 of 8 (75 %, but its interval reaches into 30-70 %): only the first two are
    warned about, in the summary and in the printed table."""
    fams = ("wall", "gap", "u_trap", "clutter")
    config = RunConfig(episodes=608, dev_episodes=16, families=fams)
    rows, e = [], 0
    for i in range(16):  # a balanced development split
        rows.append(made_row(e, "dev", fams[i % 4], stuck=50 if i % 8 < 4 else None,
                             alarms={"dbf": 45}))
        e += 1
    for fam, stalled, n in (("wall", 190, 200), ("gap", 100, 200), ("u_trap", 10, 200),
                            ("clutter", 6, 8)):
        for i in range(n):
            rows.append(made_row(e, "test", fam, stuck=60 if i < stalled else None,
                                 alarms={"dbf": 50}))
            e += 1
    s = summarize_rows(rows, config)
    test = s["worlds"]["splits"]["test"]
    assert test["wall"]["stall_rate"][0] == pytest.approx(0.95)
    assert test["wall"]["stall_rate"][1] > 0.7 and test["u_trap"]["stall_rate"][2] < 0.3
    warnings = s["worlds"]["warnings"]
    assert len(warnings) == 2, warnings
    assert warnings[0].startswith("test split: wall stalls in 95.0 %")
    assert warnings[1].startswith("test split: u_trap stalls in 5.0 %")
    assert not any("gap" in w or "clutter" in w or "dev split" in w for w in warnings)
    table = format_table(s).splitlines()
    warned = [line for line in table if line.startswith("warning: ")]
    assert warned == [f"warning: {w}" for w in warnings]
    assert "200 episodes" in warned[0] and "30-70 %" in warned[0]


# ------------------------------------------------------------------------------- one episode


def _own_alarm_agrees(name, value, crossing, predictor, scores) -> bool:
    """Whether a variant's crossing at a threshold equals a predictor's own first alarm;
    Methods I and II alarm on a strict inequality, their score crossing on ``>=``: an exact
    tie at the crossing step is the one allowed difference."""
    own = predictor.alarm
    own = -1 if own is None else own.step
    if own == crossing:
        return True
    if not name.startswith(("method1", "method2")) or crossing < 0:
        return False
    steps, score = scores
    v = variants()[name]
    thr = v.thresholds[v.shown.index(value)]
    return (own == -1 or own > crossing) and math.isclose(
        score[list(steps).index(crossing)], thr, rel_tol=0, abs_tol=1e-12)


def _highest_reached(name: str, scores) -> float | None:
    """The highest threshold of a variant its score reaches in an episode, as its parameter
    reads (``None``: none)."""
    v = variants()[name]
    score = scores[1]
    top = np.nanmax(score) if np.isfinite(score).any() else -math.inf
    reached = [k for k, t in enumerate(v.thresholds) if t <= top]
    return v.shown[reached[-1]] if reached else None


def test_run_task_crossings_agree_with_each_predictors_own_alarm():
    """The DBF's crossing at gamma 0.85 is the DBF's own alarm, Method II's at ratio 0.5 and
    Method I's at w_pass 0.6 theirs (their default parameters, the ones each episode's
    predictors run with); a predictor made at the highest threshold its score reaches,
    observing the same trajectory, alarms at that threshold's crossing too (so that every
    predictor is compared on alarms, not only on "never")."""
    from dataclasses import replace

    from lmcore.method.simulator import simulate
    from lmcore.predictors import spec

    config = RunConfig(episodes=12, dev_episodes=0, seed=31,
                       families=("u_trap", "mixture", "gap", "clutter"))
    alarms: dict = {}
    for task in config.iter_tasks():
        row = run_task(task, config)
        assert not row.get("error"), row
        scenario, ep, _ = simulate_task(task, config)
        scores = bm.variant_scores(ep, scenario)
        ps = ep.predictors
        assert ps["dbf"].params.gamma == 0.85 and ps["dbf_literal"].params.gamma == 0.85
        assert ps["method1"].params.w_pass == 0.6 and ps["method2"].params.lambda_stagnation is None
        checks = [("dbf", 0.85, ps["dbf"]), ("dbf_literal", 0.85, ps["dbf_literal"]),
                  ("method2", 0.5, ps["method2"]), ("method1", 0.6, ps["method1"])]
        # the same predictors at the highest threshold each score reaches
        extra = {}
        for name in ("dbf", "dbf_literal", "method1", "method2"):
            x = _highest_reached(name, scores[name])
            if x is None:
                continue
            if name == "method1":
                params = replace(ps[name].params, w_pass=x)
            elif name == "method2":  # alarm when horizon < lambda_stagnation / 2 = x rho0
                params = replace(ps[name].params, lambda_stagnation=2 * x * scenario.lidar.range)
            else:
                params = replace(ps[name].params, gamma=x)
            extra[(name, x)] = spec(variants()[name].predictor).make(params, keep_areas=False)
        again = simulate(scenario.grid, scenario.start, scenario.goal, apf=scenario.apf,
                         lidar=scenario.lidar,
                         predictors={f"{n}@{x}": p for (n, x), p in extra.items()},
                         max_steps=scenario.max_steps, stuck=scenario.stuck,
                         vehicle=scenario.vehicle)
        assert again.steps == ep.steps and again.stuck_step == ep.stuck_step
        checks += [(n, x, again.predictors[f"{n}@{x}"]) for n, x in extra]
        for name, value, predictor in checks:
            v = variants()[name]
            at = row[name].split(";")[v.shown.index(value)]
            crossing = int(at) if at else -1
            assert _own_alarm_agrees(name, value, crossing, predictor, scores[name]), \
                (task, name, value, crossing, predictor.alarm)
            alarms[name] = alarms.get(name, 0) + (crossing >= 0)
        assert row["outcome"] == ep.outcome and row["steps"] == ep.steps
        assert row["stuck_step"] == ep.stuck_step
    # the comparison saw alarms of every predictor (not only "never" equal to "never")
    assert all(alarms[n] > 0 for n in ("dbf", "dbf_literal", "method1", "method2")), alarms


def test_run_task_row_is_every_variants_first_crossings():
    from lmcore.analysis.baselines import first_crossings

    config = RunConfig(episodes=3, dev_episodes=1, seed=41, dev_seed=42)
    for task in config.iter_tasks():
        row = run_task(task, config)
        assert (row["episode"], row["split"], row["index"], row["seed"], row["family"]) == \
            (task.episode, task.split, task.index, task.seed, task.family)
        scenario, ep, _ = simulate_task(task, config)
        for name, (steps, score) in bm.variant_scores(ep, scenario).items():
            want = first_crossings(score, steps, variants()[name].thresholds)
            assert row[name] == ";".join("" if s < 0 else str(s) for s in want)
        assert set(row) <= set(bm.columns())


def test_tasks_put_the_development_split_first():
    config = RunConfig(episodes=3, dev_episodes=2, seed=9, dev_seed=4, families=("wall", "gap"))
    assert config.tasks() == [
        Task(0, "dev", 0, "wall", episode_seed(4, 0)), Task(1, "dev", 1, "gap", episode_seed(4, 1)),
        Task(2, "test", 0, "wall", episode_seed(9, 0)), Task(3, "test", 1, "gap", episode_seed(9, 1)),
        Task(4, "test", 2, "wall", episode_seed(9, 2))]
    assert RunConfig(episodes=5).dev_episodes == 5
    assert RunConfig.from_json(config.to_json()) == config


# ------------------------------------------------------------------------------ the run


def test_a_crashed_episode_is_recorded_with_its_seed(tmp_path, monkeypatch):
    real = bm.generate_world

    def flaky(family, seed, ranges):
        if seed == episode_seed(3, 1):
            raise RuntimeError("boom")
        return real(family, seed, ranges)

    monkeypatch.setattr(bm, "generate_world", flaky)
    res = run_benchmark(RunConfig(episodes=3, dev_episodes=2, seed=3), tmp_path,
                        progress=False, figures=False)
    assert res.summary["episodes"] == {"dev": 2, "test": 2, "errors": 1}
    err = res.summary["errors"]
    assert len(err) == 1 and "boom" in err[0]["error"]
    assert (err[0]["episode"], err[0]["split"], err[0]["seed"]) == (3, "test", episode_seed(3, 1))
    rows = read_rows(tmp_path / "episodes.csv.gz")
    assert not (tmp_path / "episodes.csv").exists()
    bad = [r for r in rows if r["error"]]
    assert [r["episode"] for r in rows] == ["0", "1", "2", "3", "4"]
    assert len(bad) == 1 and bad[0]["seed"] == str(episode_seed(3, 1))
    assert bad[0]["outcome"] == "" and "boom" in bad[0]["error"]


def test_read_rows_drops_a_torn_line(tmp_path):
    log = tmp_path / "episodes.csv"
    rows = [made_row(0, "dev", "wall"), made_row(1, "dev", "gap", stuck=30)]
    text = bm._header() + bm._csv_text(rows)
    log.write_text(text + bm._csv_text([made_row(2, "test", "wall")])[:20])
    assert read_rows(log) == rows
    log.write_text(text)
    assert read_rows(log) == rows


_KILLED_RUN = """
import sys
import time
from lmcore.analysis import benchmark as bm
real = bm.run_task

def slow(task, config):  # slower episodes, the same rows: the kill lands mid-run
    time.sleep(0.2)
    return real(task, config)

bm.run_task = slow
bm.run_benchmark(bm.RunConfig(episodes=12, dev_episodes=12, seed=5, dev_seed=6), sys.argv[1],
                 jobs=1, progress=False, figures=False, chunk_size=1)
"""


def test_resume_after_a_killed_run_equals_an_uninterrupted_one(tmp_path):
    config = RunConfig(episodes=12, dev_episodes=12, seed=5, dev_seed=6)
    whole = tmp_path / "whole"
    run_benchmark(config, whole, progress=False, figures=False)
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_RUN, str(out)])
    log = out / "episodes.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if log.exists() and len(read_rows(log)) >= 5:
            break
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    kept = len(read_rows(log))
    assert 5 <= kept < 24 and not (out / "episodes.csv.gz").exists()
    with open(log, "a") as f:
        f.write("24,test,12,1")  # a torn line, as a kill in the middle of a write leaves
    resumed = run_benchmark(config, out, resume=True, progress=False, figures=False)
    assert resumed.ran == 24 - kept  # the finished episodes were not redone
    for name in ("episodes.csv.gz", "summary.json", "tuning.json", "run.json"):
        assert (out / name).read_bytes() == (whole / name).read_bytes(), name
    assert not log.exists()
    # a finished run resumed again runs nothing and writes the same files
    again = run_benchmark(config, out, resume=True, progress=False, figures=False)
    assert again.ran == 0
    for name in ("episodes.csv.gz", "summary.json", "tuning.json"):
        assert (out / name).read_bytes() == (whole / name).read_bytes(), name


def test_resume_retries_error_episodes_only_when_asked(tmp_path, monkeypatch, capsys):
    config = RunConfig(episodes=3, dev_episodes=3, seed=3)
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
    assert [e["episode"] for e in first.summary["errors"]] == [2]
    monkeypatch.setattr(bm, "simulate_task", real)
    # --resume alone keeps the error: nothing to run
    kept = run_benchmark(config, out, resume=True, progress=False, figures=False)
    assert kept.ran == 0 and kept.summary["episodes"]["errors"] == 1
    # with --retry-errors the one episode runs again, and the run equals an uninterrupted one
    retried = run_benchmark(config, out, resume=True, retry_errors=True, progress=False,
                            figures=False)
    assert retried.ran == 1 and retried.summary["episodes"]["errors"] == 0
    for name in ("episodes.csv.gz", "summary.json", "tuning.json"):
        assert (out / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name
    # the option alone completes nothing: one line, exit 2
    code = main(["benchmark", "--episodes", "3", "--dev-episodes", "3", "--seed", "3",
                 "--jobs", "1", "--out", str(out), "--retry-errors"])
    err = capsys.readouterr().err
    assert code == 2 and "needs --resume" in err and len(err.strip().splitlines()) == 1
    assert whole.summary["episodes"]["errors"] == 0


@pytest.mark.parametrize("argv, differ", [
    (["--episodes", "3", "--dev-episodes", "2"], "episodes"),
    (["--episodes", "2", "--dev-episodes", "3"], "dev_episodes"),
    (["--episodes", "2", "--dev-episodes", "2", "--dev-seed", "4"], "dev_seed"),
    (["--episodes", "2", "--dev-episodes", "2", "--horizon", "20"], "horizon")])
def test_resume_refuses_other_settings(argv, differ, tmp_path, capsys):
    run_benchmark(RunConfig(episodes=2, dev_episodes=2, seed=11), tmp_path, progress=False,
                  figures=False)
    before = (tmp_path / "episodes.csv.gz").read_bytes()
    code = main(["benchmark", *argv, "--seed", "11", "--jobs", "1", "--out", str(tmp_path),
                 "--resume"])
    err = capsys.readouterr().err
    assert code == 2 and f"differ in: {differ}" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "episodes.csv.gz").read_bytes() == before


@pytest.mark.parametrize("argv", [["--episodes", "0"], ["--seed", "-1"], ["--jobs", "x"],
                                  ["--families", "moon"], ["--dev-episodes", "0"],
                                  ["--dev-seed", "-1"], ["--horizon", "0"], ["--no-cases"]])
def test_bad_options_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["benchmark", *argv])
    assert exc.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_the_held_out_table_is_printed(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["benchmark", "--episodes", "6", "--dev-episodes", "6", "--seed", "11",
                 "--dev-seed", "12", "--jobs", "1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    summary = json.loads((out / "summary.json").read_text())
    head = lines[0]
    assert head.startswith("lmcore benchmark: 6 development episodes (seed 12")
    assert "6 held-out test episodes (seed 11" in head and "a hit is 1 to 30 steps" in head
    table = format_table(summary).splitlines()
    assert lines[1:1 + len(table)] == table  # the table, as format_table makes it
    assert [c.strip() for c in lines[1].split(" | ")[:3]] == ["method", "parameters (dev)",
                                                         "precision %"]
    labels = [line.split(" | ")[0].rstrip() for line in lines[3:]]
    real = [m for m, s in scored_methods().items() if not s.trivial]
    for m, s in scored_methods().items():
        assert s.label in labels
        assert (f"{s.label} (default)" in labels) == (not s.trivial)
    # the tuned rows in the methods' order, then the default rows (also from summary.json)
    order = [s.label for s in scored_methods().values()]
    assert labels[:len(order)] == order
    assert labels[len(order):len(order) + len(real)] == [
        f"{scored_methods()[m].label} (default)" for m in real]
    assert labels.index(scored_methods()["dbf"].label + " (default)") \
        > labels.index(scored_methods()["force_ratio"].label)
    dbf_default = next(line for line in lines if line.startswith("DBF (our hypothesis life) (default)"))
    assert "gamma=0.85" in dbf_default
    m1_default = next(line for line in lines if line.startswith("Method I (default)"))
    assert "w_pass=0.6" in m1_default
    for split in ("dev", "test"):
        rate = [line for line in lines if line.startswith(f"stall rate, {split} split: ")]
        assert len(rate) == 1 and all(f in rate[0] for f in FAMILIES)
    assert any(line.startswith("stalls before step 10 left out of the test split: ")
               for line in lines)
    verdicts = [line for line in lines if " beat" in line and " | " not in line]
    assert len(verdicts) == len(real)
    for m in real:
        label = scored_methods()[m].label
        assert sum(v.startswith(f"{label} beats every trivial baseline")
                   or v.startswith(f"{label} does not beat the trivial baseline(s)")
                   for v in verdicts) == 1, (label, verdicts)
    assert any(line.startswith(f"files in {out}/: episodes.csv.gz, tuning.json, summary.json")
               for line in lines)
    tuning = json.loads((out / "tuning.json").read_text())
    assert tuning["dev_seed"] == 12 and tuning["methods"] == summary["tuning"]
    assert tuning["rule"] == bm.TUNING_RULE
    # ours against every other method, with the wins per group, and the calibration
    ours = summary["ours"]
    assert ours["best"] in bm.OURS and ours["precision_bar"] >= 0.9
    others = [m for m in scored_methods() if m not in bm.OURS]
    assert set(ours["groups"]["all"]) == set(others)
    assert set(ours["groups"]) == set(FAMILIES) | {"all"}
    vs = [line for line in lines if line.startswith("  vs ")]
    assert len(vs) == len(others) and all("wins in" in v for v in vs)
    assert set(summary["calibration_steps"]) == {"dbf", "dbf_literal", "hazard"}
    assert any(line.startswith("calibration over every test step") for line in lines)
    cost = next(line for line in lines if line.startswith("per-step cost in this process"))
    assert " lookahead " in cost and " hazard " in cost
    assert (out / "reliability.png").is_file()


def test_summary_identical_for_one_and_two_processes_and_a_dask_cluster(tmp_path):
    """The issue's check: one run with --jobs 1, --jobs 2 and a LocalCluster (two worker
    processes on the loopback, started and stopped here) gives one summary.json, one
    tuning.json and one episodes.csv.gz, byte for byte."""
    from distributed import LocalCluster
    from PIL import Image

    base = ["benchmark", "--episodes", "6", "--dev-episodes", "6", "--seed", "7"]
    assert main([*base, "--jobs", "1", "--out", str(tmp_path / "j1")]) == 0
    assert main([*base, "--jobs", "2", "--out", str(tmp_path / "j2")]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, host="127.0.0.1") as cluster:
        assert main([*base, "--scheduler", cluster.scheduler_address,
                     "--out", str(tmp_path / "dask")]) == 0
    for name in ("summary.json", "tuning.json", "episodes.csv.gz"):
        one = (tmp_path / "j1" / name).read_bytes()
        assert (tmp_path / "j2" / name).read_bytes() == one, name
        assert (tmp_path / "dask" / name).read_bytes() == one, name
    summary = json.loads((tmp_path / "j1" / "summary.json").read_text())
    assert summary["episodes"] == {"dev": 6, "test": 6, "errors": 0}
    pngs = sorted(p.name for p in (tmp_path / "j1").glob("*.png"))
    assert pngs == ["families.png", "headline.png", "pr_curves.png", "reliability.png",
                    "worlds.png"]
    for name in pngs:
        with Image.open(tmp_path / "j1" / name) as im:
            assert im.width <= 848, name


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


class _FakeTable:
    """What :func:`lmcore.analysis.benchmark._dev_wins` reads of an episode table: the
    families, the stall steps and each variant's first alarms (one threshold each)."""

    def __init__(self, stuck, family, alarms):
        self.stuck = np.asarray(stuck)
        self.family = np.asarray(family)
        self.alarms = {v: np.asarray(a) for v, a in alarms.items()}

    def __len__(self):
        return len(self.stuck)

    def alarm(self, variant, k):
        return self.alarms[variant]


def test_ours_is_the_one_that_wins_on_the_development_split_not_the_higher_recall():
    # 20 episodes stall at step 50, 20 do not. By hand:
    #   "long" (ours): 18 stalls announced at step 40 (lead 10), one false alarm:
    #                  precision 18/19 = 0.947, recall 0.9, lead 10;
    #   "soon" (ours): all 20 at step 46 (lead 4), no false alarm: precision 1, recall 1;
    #   "paper": 4 stalls at step 42 (lead 8) and one false alarm: precision 0.8, recall 0.2,
    #            so the bar is 0.9 (its precision is lower).
    # Against "paper" in each group (the family and "all"): "long" has the higher recall
    # and the longer lead (2 wins); "soon" the higher recall but the shorter lead (0 wins)
    stuck = [50] * 20 + [-1] * 20
    family = ["wall"] * 40
    none = [-1] * 20
    table = _FakeTable(stuck, family, {
        "long": [40] * 18 + [-1] * 2 + [30] + [-1] * 19,
        "soon": [46] * 20 + none,
        "paper": [42] * 4 + [-1] * 16 + [30] + [-1] * 19})
    reached = "recall at precision >= 0.9 with 95 % confidence"
    tuned = {"lookahead": {"variant": "long", "k": 0, "reason": reached},
             "hazard": {"variant": "soon", "k": 0, "reason": reached},
             "method1": {"variant": "paper", "k": 0, "reason": reached}}
    wins = {m: bm._dev_wins(table, tuned, m, ["method1"], ["method1"], 30)
            for m in ("lookahead", "hazard")}
    assert wins == {"lookahead": 2, "hazard": 0}
    # a method whose pick never reached the precision target has no point at the bar: both
    # of ours win against it wherever their own precision holds the bar
    tuned["method1"]["reason"] = "no point reaches the precision target: the most precise"
    wins = {m: bm._dev_wins(table, tuned, m, ["method1"], ["method1"], 30)
            for m in ("lookahead", "hazard")}
    assert wins == {"lookahead": 2, "hazard": 2}
    # under the bar, no win: two more false alarms take "long" to 18/21 = 0.857
    table.alarms["long"][21] = 30
    table.alarms["long"][22] = 30
    assert bm._dev_wins(table, tuned, "lookahead", ["method1"], ["method1"], 30) == 0
