"""The benchmark's folder against a hostile or careless user (issue 20, items 10, 12, 14, 18):
two runs on one folder, a finished run replaced, damaged files resumed, a bad scheduler, a
huge episode count, and pool workers outliving a killed benchmark. Every failure that is the
user's exits 2 with one line on stderr."""

from __future__ import annotations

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
from lmcore.analysis.benchmark import BenchmarkError, RunConfig, read_rows, run_benchmark
from lmcore.cli import main

CONFIG = RunConfig(episodes=6, seed=1, cases=False)
ARGS = ["benchmark", "--episodes", "6", "--seed", "1", "--no-cases", "--jobs", "1"]
N_METHODS = len(bm.methods())


def one_line(capsys, code, status=2) -> str:
    err = capsys.readouterr().err
    assert code == status, err
    assert err.startswith("lmcore benchmark: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished 6-episode run (no figures), copied by each test that damages it."""
    out = tmp_path_factory.mktemp("finished")
    run_benchmark(CONFIG, out, progress=False, figures=False)
    return out


def copy_of(finished: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    return out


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
    try:
        return log.read_text().count("\n") > N_METHODS
    except (OSError, UnicodeDecodeError):
        return False


def _stop(proc: subprocess.Popen) -> None:
    proc.kill()
    proc.wait()
    if proc.stderr is not None:
        proc.stderr.close()


def _benchmark(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "lmcore", "benchmark", "--seed", "1",
                             "--no-cases", "--out", str(out), *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


# ------------------------------------------------------------------------- item 10: the lock


def test_a_second_run_on_a_folder_in_use_refuses_in_one_line(tmp_path, capsys):
    """Two runs on one --out both exited 0, the second wiping the first's episodes."""
    out = tmp_path / "run"
    first = _benchmark(out, "--episodes", "80", "--jobs", "1")
    try:
        assert _wait_for(lambda: _has_rows(out / "episodes.csv"), 60, first), \
            first.stderr.read() if first.poll() is not None else "no rows"
        code = main([*ARGS[:2], "80", *ARGS[3:], "--out", str(out)])
        err = one_line(capsys, code)
        assert "in use" in err and f"pid {first.pid}" in err
        assert first.wait(timeout=120) == 0, first.stderr.read()
    finally:
        _stop(first)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"]["random"] == 80
    assert len(read_rows(out / "episodes.csv")) == 80 * N_METHODS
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
    config = RunConfig(episodes=2000, seed=1, cases=False)
    kept = len(bm.read_rows(out / "episodes.csv")) // N_METHODS
    res = run_benchmark(replace_episodes(config, kept + 3), out, progress=False, figures=False,
                        overwrite=True)
    assert res.ran == kept + 3 and not (out / bm.LOCK_NAME).exists()


def replace_episodes(config, n):
    from dataclasses import replace

    return replace(config, episodes=n)


def test_a_lock_names_its_owner_by_pid_and_start_time(tmp_path):
    """A lock whose pid is dead, or alive but started at another time (the pid reused), is
    stale; one whose pid and start time match a live process is not."""
    out = tmp_path / "run"
    out.mkdir()
    small = RunConfig(episodes=1, seed=1, cases=False)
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
            before = (out / "episodes.csv").read_bytes()
            with pytest.raises(BenchmarkError, match=f"in use .*pid {alive.pid}"):
                run_benchmark(small, out, progress=False, figures=False, overwrite=True)
            assert (out / "episodes.csv").read_bytes() == before
        finally:
            alive.kill()


def test_a_finished_run_is_replaced_only_with_overwrite(finished, tmp_path, capsys):
    out = copy_of(finished, tmp_path)
    before = (out / "episodes.csv").read_bytes()
    err = one_line(capsys, main([*ARGS, "--out", str(out)]))
    assert "--overwrite" in err and "--resume" in err and "episodes.csv" in err
    assert (out / "episodes.csv").read_bytes() == before
    one_line(capsys, main([*ARGS, "--out", str(out), "--resume", "--overwrite"]))
    with pytest.raises(BenchmarkError, match="--overwrite"):
        run_benchmark(replace_episodes(CONFIG, 2), out, progress=False, figures=False)
    res = run_benchmark(replace_episodes(CONFIG, 2), out, progress=False, figures=False,
                        overwrite=True)
    assert res.ran == 2 and len(read_rows(out / "episodes.csv")) == 2 * N_METHODS


# --------------------------------------------------- items 10 and 12: --resume on damaged files


def _edit_row(line: int, column: str, value: str):
    def edit(lines: list[str]) -> list[str]:
        import csv
        import io

        row = next(csv.reader([lines[line - 1]]))
        row[bm.COLUMNS.index(column)] = value
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(row)
        lines[line - 1] = buf.getvalue()
        return lines
    return edit


def _episode_999(lines):
    return lines + [_edit_row(1, "episode", "999")([l])[0] for l in lines[1:1 + N_METHODS]]


DAMAGED_LOGS = {
    "episode 999": (_episode_999, 1 + 6 * N_METHODS + 1, "episode 999 is not in this run"),
    "garbage steps": (_edit_row(3, "steps", "abc"), 3, "steps"),
    "non-integer episode": (_edit_row(2, "episode", "x"), 2, "episode"),
    "unknown method": (_edit_row(4, "method", "bogus"), 4, "method"),
    "unknown class": (_edit_row(5, "class", "bogus"), 5, "class"),
    "class against the steps": (_edit_row(2, "class", "hit"), 2, "class"),
    "other seed": (_edit_row(6, "seed", "12"), 6, "seed"),
    "too few fields": (lambda ls: ls[:3] + ["0,random\n"] + ls[3:], 4, "fields"),
    "not the header": (lambda ls: ["a,b,c\n"] + ls[1:], 1, "header"),
}


@pytest.mark.parametrize("damage", DAMAGED_LOGS)
def test_resume_refuses_damaged_rows_naming_file_line_and_problem(damage, finished, tmp_path,
                                                                 capsys):
    out = copy_of(finished, tmp_path)
    log = out / "episodes.csv"
    edit, line, what = DAMAGED_LOGS[damage]
    log.write_text("".join(edit(log.read_text().splitlines(keepends=True))))
    before = log.read_bytes()
    err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume"]))
    assert f"episodes.csv: line {line}: " in err and what in err, err
    assert log.read_bytes() == before  # nothing rewritten


def test_resume_refuses_random_bytes_in_the_log(finished, tmp_path, capsys):
    out = copy_of(finished, tmp_path)
    log = out / "episodes.csv"
    lines = log.read_bytes().splitlines(keepends=True)
    noise = bytes(b for b in range(256) if b not in b"\r\n") * 4  # NUL first, then non-UTF-8
    log.write_bytes(b"".join(lines[:3]) + noise + b"\n" + b"".join(lines[3:]))
    err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume"]))
    assert "episodes.csv: line 4: " in err, err
    log.write_bytes(b"\x00" * 500 + b"\n")
    err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume"]))
    assert "episodes.csv: line 1: " in err, err


@pytest.mark.parametrize("content", [b'{\n  "cases": fal', b"[1, 2]\n", b"\xff\xfe\x00garbage",
                                     b"", b"[" * 100000])
def test_resume_refuses_a_damaged_run_json(content, finished, tmp_path, capsys):
    out = copy_of(finished, tmp_path)
    (out / "run.json").write_bytes(content)
    err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume"]))
    assert "run.json" in err


def test_resume_keeps_a_torn_last_line_and_an_incomplete_episode(finished, tmp_path):
    """What a kill leaves is not damage: the torn line and the incomplete episode are redone."""
    out = copy_of(finished, tmp_path)
    log = out / "episodes.csv"
    lines = log.read_text().splitlines(keepends=True)
    log.write_text("".join(lines[:-2]) + lines[-2][:15])
    res = run_benchmark(CONFIG, out, resume=True, progress=False, figures=False)
    assert res.ran == 1
    assert (out / "summary.json").read_bytes() == (finished / "summary.json").read_bytes()


def test_a_bad_scheduler_is_one_line_and_touches_nothing(finished, tmp_path, capsys):
    out = copy_of(finished, tmp_path)
    before = (out / "episodes.csv").read_bytes()
    err = one_line(capsys, main([*ARGS, "--out", str(out), "--resume",
                                 "--scheduler", "garbage://x"]))
    assert "--scheduler" in err
    assert (out / "episodes.csv").read_bytes() == before


# ------------------------------------------------------- item 14: a huge number of episodes


def test_an_episode_count_over_the_limit_is_one_line_at_once(tmp_path):
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-m", "lmcore", *ARGS[:2], "100000000",
                          "--out", str(tmp_path / "big")], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert f"at most {bm.MAX_EPISODES:,}" in res.stderr
    assert time.monotonic() - t0 < 30
    assert not (tmp_path / "big" / "episodes.csv").exists()


def test_the_task_list_is_streamed(tmp_path, monkeypatch):
    """The run never builds the list of every task (1e8 tasks took 850 MB before a line)."""
    def no_list(self):
        raise AssertionError("the whole task list was built")

    monkeypatch.setattr(RunConfig, "tasks", no_list)
    big = RunConfig(episodes=bm.MAX_EPISODES, seed=1)
    t0 = time.monotonic()
    first = [t for _, t in zip(range(3), big.iter_tasks())]
    assert [t.episode for t in first] == [0, 1, 2] and time.monotonic() - t0 < 1
    assert big.task_count() == bm.MAX_EPISODES + 32
    assert big.task(bm.MAX_EPISODES + 31).family == "case:hallway"
    res = run_benchmark(RunConfig(episodes=5, seed=1), tmp_path, progress=False,
                        figures=False, chunk_size=2)
    assert res.summary["episodes"] == {"random": 5, "case": 32, "errors": 0}


def test_progress_shows_promptly_at_the_limit(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "lmcore", *ARGS[:2], str(bm.MAX_EPISODES),
                             "--out", str(tmp_path / "big"), "--jobs", "1", "--no-cases"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        t0 = time.monotonic()
        seen = b""
        while b"/100000 [" not in seen and time.monotonic() - t0 < 30:
            seen += os.read(proc.stderr.fileno(), 4096)
        assert b"/100000 [" in seen, seen[-300:]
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
    proc = _benchmark(out, "--episodes", "20000", "--jobs", "2")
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


def test_resume_never_crashes_on_mutated_rows(finished, tmp_path):
    """Seeded fuzz of the log: one to three fields of a finished run replaced by hostile values
    (or another row's): the checks refuse it in one line, or the summary is computed."""
    import csv
    import io
    import random

    rows = list(csv.reader(io.StringIO((finished / "episodes.csv").read_text())))
    values = ["", "x", "-1", "0", "1", "999", "1e400", "nan", "inf", "0.5", "2", "1.5",
              "12345678901234567890", ";;;", "hit", "error", "goal", "\x00", "\u00e9", "1;2"]
    rng = random.Random(20)
    log = tmp_path / "episodes.csv"
    for _ in range(300):
        mutated = [list(r) for r in rows]
        for _ in range(rng.randint(1, 3)):
            i, j = rng.randrange(1, len(mutated)), rng.randrange(len(bm.COLUMNS))
            mutated[i][j] = rng.choice(values + [mutated[rng.randrange(1, len(mutated))][j]])
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(mutated)
        log.write_text(buf.getvalue())
        try:
            kept = bm.read_checked_rows(log, CONFIG)
        except BenchmarkError as err:
            assert "\n" not in str(err) and str(err).startswith(str(log))
            continue
        bm.summarize_rows(kept, CONFIG)
