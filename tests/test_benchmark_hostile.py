"""The benchmark's folder against a hostile or careless user (issue 20, items 10, 12, 14, 18):
two runs on one folder, a finished run replaced, damaged files resumed, a bad scheduler, a
huge episode count, and pool workers outliving a killed benchmark. Every failure that is the
user's exits 2 with one line on stderr."""

from __future__ import annotations

import gzip
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest

from lmcore.analysis import benchmark as bm
from lmcore.analysis.methods import variants
from lmcore.analysis.benchmark import BenchmarkError, RunConfig, read_rows, run_benchmark
from lmcore.cli import main

CONFIG = RunConfig(episodes=6, dev_episodes=6)
ARGS = ["benchmark", "--episodes", "6", "--dev-episodes", "6", "--jobs", "1"]


def one_line(capsys, code, status=2) -> str:
    err = capsys.readouterr().err
    assert code == status, err
    assert err.startswith("lmcore benchmark: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished run of 6 + 6 episodes (no figures), copied by each test that damages it."""
    out = tmp_path_factory.mktemp("finished")
    run_benchmark(CONFIG, out, progress=False, figures=False)
    return out


def copy_of(finished: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    return out


def log_text(out: Path) -> str:
    """The text of a finished run's log (``episodes.csv.gz``)."""
    return gzip.decompress((out / "episodes.csv.gz").read_bytes()).decode("utf-8")


def write_log(out: Path, text: str | bytes, form: str = "episodes.csv") -> Path:
    """Leave ``text`` as the run's only log: plain (as a killed run leaves it) or compressed
    (as a finished run does)."""
    for name in ("episodes.csv", "episodes.csv.gz"):
        (out / name).unlink(missing_ok=True)
    data = text.encode("utf-8") if isinstance(text, str) else text
    path = out / form
    path.write_bytes(gzip.compress(data) if form.endswith(".gz") else data)
    return path


def _start_ticks(pid: int) -> str:
    text = Path(f"/proc/{pid}/stat").read_text()
    return text[text.rfind(")") + 2:].split()[19]


def _wait_for(predicate, timeout: float, proc=None) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if proc is not None and proc.poll() is not None:
            return False
        time.sleep(0.05)
    return False


def _has_rows(log: Path) -> bool:
    """Whether a running benchmark's log holds a row after its header."""
    try:
        return log.read_text().count("\n") > 1
    except (OSError, UnicodeDecodeError):
        return False


def _stop(proc: subprocess.Popen) -> None:
    proc.kill()
    proc.wait()
    if proc.stderr is not None:
        proc.stderr.close()


def _benchmark(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "lmcore", "benchmark", "--out", str(out),
                             *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


# ------------------------------------------------------------------------- item 10: the lock


def test_a_second_run_on_a_folder_in_use_refuses_in_one_line(tmp_path, capsys):
    """Two runs on one --out both exited 0, the second wiping the first's episodes."""
    out = tmp_path / "run"
    first = _benchmark(out, "--episodes", "15", "--dev-episodes", "15", "--jobs", "1")
    try:
        assert _wait_for(lambda: _has_rows(out / "episodes.csv"), 60, first), \
            first.stderr.read() if first.poll() is not None else "no rows"
        code = main([*ARGS, "--out", str(out)])
        err = one_line(capsys, code)
        assert "in use" in err and f"pid {first.pid}" in err
        assert first.wait(timeout=120) == 0, first.stderr.read()
    finally:
        _stop(first)
    summary = json.loads((out / "summary.json").read_text())
    e = summary["episodes"]
    assert e["dev"] + e["test"] + e["errors"] == 30
    assert len(read_rows(out / "episodes.csv.gz")) == 30
    assert not (out / "episodes.csv").exists()
    assert not (out / bm.LOCK_NAME).exists()  # released at the end


def test_a_lock_left_by_kill_9_is_stale_and_taken_over(tmp_path):
    out = tmp_path / "run"
    proc = _benchmark(out, "--episodes", "2000", "--jobs", "1")
    try:
        assert _wait_for(lambda: _has_rows(out / "episodes.csv"), 60, proc)
        lock = json.loads((out / bm.LOCK_NAME).read_text())
        assert lock["pid"] == proc.pid and lock["start"] == _start_ticks(proc.pid)
    finally:
        _stop(proc)  # SIGKILL: no finally clause of the run releases the lock
    assert (out / bm.LOCK_NAME).exists()
    assert len(bm.read_rows(out / "episodes.csv")) >= 1
    res = run_benchmark(RunConfig(episodes=2, dev_episodes=1), out, progress=False,
                        figures=False, overwrite=True)
    assert res.ran == 3 and not (out / bm.LOCK_NAME).exists()
    assert len(read_rows(out / "episodes.csv.gz")) == 3


def test_a_lock_names_its_owner_by_pid_and_start_time(tmp_path):
    """A lock whose pid is dead, or alive but started at another time (the pid reused), is
    stale; one whose pid and start time match a live process is not."""
    out = tmp_path / "run"
    out.mkdir()
    small = RunConfig(episodes=1, dev_episodes=1)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    (out / bm.LOCK_NAME).write_text(json.dumps({"pid": gone.pid, "start": "1"}))
    run_benchmark(small, out, progress=False, figures=False)
    (out / bm.LOCK_NAME).write_text(json.dumps({"pid": os.getpid(), "start": "1"}))  # reused
    run_benchmark(small, out, progress=False, figures=False, overwrite=True)
    (out / bm.LOCK_NAME).write_text("\x00 garbage")
    run_benchmark(small, out, progress=False, figures=False, overwrite=True)
    with subprocess.Popen(["sleep", "30"]) as alive:
        try:
            (out / bm.LOCK_NAME).write_text(json.dumps({"pid": alive.pid,
                                                        "start": _start_ticks(alive.pid)}))
            before = (out / "episodes.csv.gz").read_bytes()
            with pytest.raises(BenchmarkError, match=f"in use .*pid {alive.pid}"):
                run_benchmark(small, out, progress=False, figures=False, overwrite=True)
            assert (out / "episodes.csv.gz").read_bytes() == before
        finally:
            alive.kill()


def test_a_finished_run_is_replaced_only_with_overwrite(finished, tmp_path, capsys):
    out = copy_of(finished, tmp_path)
    before = (out / "episodes.csv.gz").read_bytes()
    err = one_line(capsys, main([*ARGS, "--out", str(out)]))
    assert "--overwrite" in err and "--resume" in err and "episodes.csv.gz" in err
    assert (out / "episodes.csv.gz").read_bytes() == before
    one_line(capsys, main([*ARGS, "--out", str(out), "--resume", "--overwrite"]))
    small = RunConfig(episodes=2, dev_episodes=1)
    with pytest.raises(BenchmarkError, match="--overwrite"):
        run_benchmark(small, out, progress=False, figures=False)
    assert (out / "episodes.csv.gz").read_bytes() == before
    # a killed run's plain log is protected the same way
    write_log(out, log_text(finished))
    err = one_line(capsys, main([*ARGS, "--out", str(out)]))
    assert "episodes.csv: holds the episodes" in err
    res = run_benchmark(small, out, progress=False, figures=False, overwrite=True)
    assert res.ran == 3 and len(read_rows(out / "episodes.csv.gz")) == 3
    assert not (out / "episodes.csv").exists()
    assert json.loads((out / "run.json").read_text()) == small.to_json()


# --------------------------------------------------- items 10 and 12: --resume on damaged files


def _edit_row(line: int, column: str, value):
    """Set one field of one line (``value``: a string, or a function of the row)."""
    def edit(lines: list[str]) -> list[str]:
        import csv
        import io

        row = next(csv.reader([lines[line - 1]]))
        j = bm.columns().index(column)
        row[j] = value(dict(zip(bm.columns(), row))) if callable(value) else value
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(row)
        lines[line - 1] = buf.getvalue()
        return lines
    return edit


def _gammas(steps: str) -> str:
    """A DBF crossings field: ``steps`` for the first thresholds, then never."""
    parts = steps.split(";")
    return ";".join(parts + [""] * (len(bm.GAMMAS) - len(parts)))


ROWS = 12  # 6 + 6 episodes: lines 2 to 13

DAMAGED_LOGS = {
    "episode 999": (lambda ls: ls + _edit_row(1, "episode", "999")([ls[1]]), ROWS + 2,
                    "episode 999 is not in this run (episodes 0 to 11)"),
    "a second row of an episode": (lambda ls: ls + [ls[3]], ROWS + 2,
                                   "a second row of episode 2"),
    "garbage steps": (_edit_row(3, "steps", "abc"), 3, "steps: not a whole number"),
    "non-integer episode": (_edit_row(2, "episode", "x"), 2, "episode: not a whole number"),
    "unknown outcome": (_edit_row(4, "outcome", "bogus"), 4, "outcome: unknown"),
    "the split of another episode": (_edit_row(5, "split", "test"), 5,
                                     "split: not that of episode 3"),
    "other seed": (_edit_row(6, "seed", "12"), 6, "seed: not that of episode 4"),
    "other family": (_edit_row(9, "family", "moon"), 9, "family: not that of episode 7"),
    "not a number": (_edit_row(10, "sensor_range", "nan"), 10, "sensor_range: not a finite"),
    "a stall step against the outcome": (
        _edit_row(7, "stuck_step", lambda r: "" if r["stuck_step"] else "5"), 7,
        "stuck_step: given exactly when the outcome is stuck"),
    "a crossing after the episode's end": (_edit_row(8, "dbf", _gammas("99999")), 8,
                                           "dbf: a step that is not a whole number in 0 to"),
    "crossings that shrink": (_edit_row(11, "dbf", _gammas("2;1")), 11,
                              "dbf: steps that do not grow with the threshold"),
    "too few crossings": (_edit_row(12, "method2", "1;2"), 12,
                          f"method2: expected {len(variants()['method2'].thresholds)} steps"),
    "a damaged X_lm": (_edit_row(13, "dbf_xlm", "garbage"), 13, "dbf_xlm: expected step:x:y"),
    "a damaged peak": (_edit_row(2, "dbf_literal_peak", "1:2:3"), 2,
                       "dbf_literal_peak: expected belief:step"),
    "too few fields": (lambda ls: ls[:3] + ["0,dev\n"] + ls[3:], 4, "2 fields, expected"),
    "not the header": (lambda ls: ["a,b,c\n"] + ls[1:], 1, "not the header of this version"),
    "the old header": (lambda ls: [ls[0].replace("apf_step", "step")] + ls[1:], 1,
                       "not the header of this version"),
}


@pytest.mark.parametrize("form", ["episodes.csv", "episodes.csv.gz"])
@pytest.mark.parametrize("damage", DAMAGED_LOGS)
def test_resume_refuses_damaged_rows_naming_file_line_and_problem(damage, form, finished,
                                                                 tmp_path, capsys):
    out = copy_of(finished, tmp_path)
    edit, line, what = DAMAGED_LOGS[damage]
    lines = log_text(out).splitlines(keepends=True)
    assert len(lines) == 1 + ROWS
    log = write_log(out, "".join(edit(lines)), form)
    before = log.read_bytes()
    err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume"]))
    assert f"{form}: line {line}: {what}" in err, err
    assert err.rstrip().endswith("cannot resume"), err
    assert log.read_bytes() == before  # nothing rewritten
    assert sorted(p.name for p in out.iterdir()) == sorted(
        {p.name for p in finished.iterdir()} - {"episodes.csv", "episodes.csv.gz"} | {form})


def test_the_damage_cases_leave_a_run_that_resumes_when_undone(finished, tmp_path):
    """The log of a finished run, as it is, resumes (so every refusal above is the damage)."""
    out = copy_of(finished, tmp_path)
    for form in ("episodes.csv", "episodes.csv.gz"):
        write_log(out, log_text(finished), form)
        assert len(bm.read_checked_rows(out / form, CONFIG)) == ROWS
        res = run_benchmark(CONFIG, out, resume=True, progress=False, figures=False)
        assert res.ran == 0
        for name in ("episodes.csv.gz", "summary.json", "tuning.json"):
            assert (out / name).read_bytes() == (finished / name).read_bytes(), name
        assert not (out / "episodes.csv").exists()


def test_resume_refuses_random_bytes_in_the_log(finished, tmp_path, capsys):
    out = copy_of(finished, tmp_path)
    lines = log_text(out).encode().splitlines(keepends=True)
    noise = bytes(b for b in range(256) if b not in b"\r\n") * 4  # NUL first, then non-UTF-8
    for form in ("episodes.csv", "episodes.csv.gz"):
        write_log(out, b"".join(lines[:3]) + noise + b"\n" + b"".join(lines[3:]), form)
        err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume"]))
        assert f"{form}: line 4: " in err, err
        write_log(out, b"\x00" * 500 + b"\n", form)
        err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume"]))
        assert f"{form}: line 1: " in err, err
    # a compressed log that is not gzip, or is cut short
    packed = (finished / "episodes.csv.gz").read_bytes()
    for data in (noise, packed[: len(packed) // 2], b""):
        write_log(out, b"", "episodes.csv.gz")
        (out / "episodes.csv.gz").write_bytes(data)
        err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume"]))
        assert "episodes.csv.gz: " in err and "cannot resume" in err, err


def test_resume_refuses_a_compressed_log_that_inflates_past_what_the_run_can_hold(
        finished, tmp_path, capsys):
    # a gzip bomb: small on disk (within the compressed-size cap), huge once inflated; it
    # is refused after reading at most the cap, never inflated whole
    import gzip

    out = copy_of(finished, tmp_path)
    write_log(out, b"", "episodes.csv.gz")
    (out / "episodes.csv.gz").write_bytes(gzip.compress(b"0" * 50_000_000, 9))
    err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume"]))
    assert "inflates to more than" in err and "cannot resume" in err, err
    # two members (as a concatenated gzip) are read as one log
    text = log_text(finished).encode()
    cut = text.index(b"\n", len(text) // 2) + 1
    (out / "episodes.csv.gz").write_bytes(gzip.compress(text[:cut]) + gzip.compress(text[cut:]))
    assert main([*ARGS, "--out", str(out), "--resume"]) == 0


@pytest.mark.parametrize("content", [b'{\n  "episodes": 6, "se', b"[1, 2]\n",
                                     b"\xff\xfe\x00garbage", b"", b"[" * 100000])
def test_resume_refuses_a_damaged_run_json(content, finished, tmp_path, capsys):
    out = copy_of(finished, tmp_path)
    (out / "run.json").write_bytes(content)
    err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume"]))
    assert "run.json" in err


def test_resume_redoes_a_torn_last_line(finished, tmp_path):
    """What a kill leaves is not damage: the torn line's episode is redone."""
    out = copy_of(finished, tmp_path)
    lines = log_text(out).splitlines(keepends=True)
    write_log(out, "".join(lines[:-1]) + lines[-1][:15])
    res = run_benchmark(CONFIG, out, resume=True, progress=False, figures=False)
    assert res.ran == 1
    for name in ("episodes.csv.gz", "summary.json", "tuning.json"):
        assert (out / name).read_bytes() == (finished / name).read_bytes(), name


def test_a_bad_scheduler_is_one_line_and_touches_nothing(finished, tmp_path, capsys):
    out = copy_of(finished, tmp_path)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume",
                                 "--scheduler", "garbage://x"]))
    assert "--scheduler" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


# ------------------------------------------------------- item 14: a huge number of episodes


def test_an_episode_count_over_the_limit_is_one_line_at_once(tmp_path, capsys):
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-m", "lmcore", "benchmark", "--episodes", "100000000",
                          "--out", str(tmp_path / "big")], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert f"at most {bm.MAX_EPISODES:,}" in res.stderr
    assert time.monotonic() - t0 < 30
    assert not (tmp_path / "big").exists()
    # the limit counts both splits: half of it each is one too many
    half = bm.MAX_EPISODES // 2
    err = one_line(capsys, main(["benchmark", "--episodes", str(half + 1),
                                 "--out", str(tmp_path / "big")]))
    assert f"at most {bm.MAX_EPISODES:,}" in err and "both splits" in err
    err = one_line(capsys, main(["benchmark", "--episodes", "1", "--dev-episodes",
                                 str(bm.MAX_EPISODES), "--out", str(tmp_path / "big")]))
    assert f"--dev-episodes {bm.MAX_EPISODES}" in err
    assert not (tmp_path / "big").exists()
    assert RunConfig(episodes=half, dev_episodes=bm.MAX_EPISODES - half).task_count() \
        == bm.MAX_EPISODES


def test_the_task_list_is_streamed(tmp_path, monkeypatch):
    """The run never builds the list of every task (1e8 tasks took 850 MB before a line)."""
    from lmcore.analysis.worlds import FAMILIES, episode_seed

    def no_list(self):
        raise AssertionError("the whole task list was built")

    monkeypatch.setattr(RunConfig, "tasks", no_list)
    big = RunConfig(episodes=bm.MAX_EPISODES - 7, dev_episodes=7)
    t0 = time.monotonic()
    first = [t for _, t in zip(range(9), big.iter_tasks())]
    assert [t.episode for t in first] == list(range(9)) and time.monotonic() - t0 < 1
    assert [t.split for t in first] == ["dev"] * 7 + ["test"] * 2
    assert big.task_count() == bm.MAX_EPISODES
    last = big.task(bm.MAX_EPISODES - 1)
    n = bm.MAX_EPISODES - 8
    assert (last.split, last.index, last.family, last.seed) == \
        ("test", n, FAMILIES[n % len(FAMILIES)], episode_seed(bm.TEST_SEED, n))
    with pytest.raises(IndexError):
        big.task(bm.MAX_EPISODES)
    res = run_benchmark(RunConfig(episodes=3, dev_episodes=2), tmp_path, progress=False,
                        figures=False, chunk_size=2)
    assert res.summary["episodes"] == {"dev": 2, "test": 3, "errors": 0}


def test_progress_shows_promptly_at_the_limit(tmp_path):
    half = bm.MAX_EPISODES // 2
    proc = subprocess.Popen([sys.executable, "-m", "lmcore", "benchmark",
                             "--episodes", str(half), "--dev-episodes", str(half),
                             "--out", str(tmp_path / "big"), "--jobs", "1"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        t0 = time.monotonic()
        seen = b""
        want = f"/{bm.MAX_EPISODES} [".encode()
        while want not in seen and time.monotonic() - t0 < 30:
            seen += os.read(proc.stderr.fileno(), 4096)
        assert want in seen, seen[-300:]
        assert time.monotonic() - t0 < 15
        rss = [l for l in Path(f"/proc/{proc.pid}/status").read_text().splitlines()
               if l.startswith("VmHWM")]
        assert int(rss[0].split()[1]) < 500_000  # kB
    finally:
        _stop(proc)


# -------------------------------------------------------- item 18: workers die with the run


def _children(pid: int) -> list[int]:
    kids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                text = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(text[text.rfind(")") + 2:].split()[1]) == pid:
                kids.append(int(entry))
    return kids


def _running(pid: int) -> bool:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return text[text.rfind(")") + 2:].split()[0] not in ("Z", "X")


def test_pool_workers_exit_when_the_benchmark_is_killed(tmp_path):
    out = tmp_path / "run"
    proc = _benchmark(out, "--episodes", "10000", "--jobs", "2")
    kids: list[int] = []
    try:
        assert _wait_for(lambda: _has_rows(out / "episodes.csv")
                         and len(_children(proc.pid)) >= 2, 60, proc)
        kids = _children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert _wait_for(lambda: not any(_running(k) for k in kids), 5), \
            [k for k in kids if _running(k)]
    finally:
        _stop(proc)
        for k in kids:  # our own descendants, if the test failed
            if _running(k):
                os.kill(k, signal.SIGKILL)


def test_resume_never_crashes_on_mutated_rows(finished, tmp_path, monkeypatch):
    """Seeded fuzz of the log: one to three fields of a finished run replaced by hostile values
    (or another row's): the checks refuse it in one line, or the summary is computed."""
    import csv
    import io
    import random

    monkeypatch.setattr(bm, "BOOTSTRAP", 20)  # the checks are under test, not the intervals
    rows = list(csv.reader(io.StringIO(log_text(finished))))
    cols = bm.columns()
    values = ["", "x", "-1", "0", "1", "999", "1e400", "nan", "inf", "0.5", "2", "1.5",
              "12345678901234567890", ";;;", "stuck", "goal", "error", "dev", "test", "\x00",
              "\u00e9", "1;2", "1:2:3", "1:2", "3:0.5:0.5|4:x:1", "wall", "Error: boom",
              ";".join(["3"] * len(bm.GAMMAS)), ";".join(["3"] * 13)]
    rng = random.Random(20)
    log = tmp_path / "episodes.csv"
    refused = computed = 0
    for _ in range(200):
        mutated = [list(r) for r in rows]
        for _ in range(rng.randint(1, 3)):
            i, j = rng.randrange(1, len(mutated)), rng.randrange(len(cols))
            mutated[i][j] = rng.choice(values + [mutated[rng.randrange(1, len(mutated))][j]])
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(mutated)
        log.write_text(buf.getvalue())
        try:
            kept = bm.read_checked_rows(log, CONFIG)
        except BenchmarkError as err:
            assert "\n" not in str(err) and str(err).startswith(str(log))
            refused += 1
            continue
        summary = bm.summarize_rows(kept, CONFIG)
        bm.format_table(summary)
        computed += 1
    assert refused > 50 and computed > 5, (refused, computed)
