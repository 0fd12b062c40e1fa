"""Hostile input and careless use, run as a user would (subprocesses): one line and exit 2 for
every failure that is the user's, 1 or 130 for a broken stdout or Ctrl-C, no file lost, no
file content quoted, only regular files read; and files written atomically (lmcore.scenarios.files)."""

import json
import os
from pathlib import Path
import resource
import signal
import subprocess
import sys
import time

import pytest

from lmcore.scenarios.files import FileRefused, read_regular_text, write_atomically
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario, save_scenario

#: Memory each CLI subprocess may take (address space): the stated bound plus the
#: interpreter's and numba's own mappings.
AS_LIMIT = 3_500_000_000


def _limited():
    resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT, AS_LIMIT))


def lmcore(*args, cwd=None, timeout=120, stdout=subprocess.PIPE):
    """``python -m lmcore ARGS`` with bounded memory and time."""
    return subprocess.run([sys.executable, "-m", "lmcore", *args], stdout=stdout,
                          stderr=subprocess.PIPE, text=True, cwd=cwd, timeout=timeout,
                          preexec_fn=_limited)


def assert_one_line_error(res, status=2):
    assert res.returncode == status, res.stderr
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("lmcore"), res.stderr
    assert "Traceback" not in res.stderr and "Warning" not in res.stderr


def wall() -> dict:
    return json.loads(bundled_scenarios()["wall"].read_text())


def write(tmp_path, data, name="s.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


# ---------------------------------------------------------------------------------------------
# One line, exit 2
# ---------------------------------------------------------------------------------------------


def test_argparse_errors_take_one_line():
    # argparse printed its usage block above the error: two lines
    assert_one_line_error(lmcore("run", "x.json", "--gamma", "2"))
    assert_one_line_error(lmcore("frobnicate"))
    assert_one_line_error(lmcore())


def test_no_numpy_warning_before_the_error(tmp_path):
    data = wall()
    data["goal"] = [1e308, 1e308]  # gave 9 lines: RuntimeWarnings, then the error
    res = lmcore("run", str(write(tmp_path, data)))
    assert res.returncode == 2 and "RuntimeWarning" not in res.stderr
    assert all(line.startswith(("lmcore run: error:", str(tmp_path)))
               for line in res.stderr.splitlines())


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "scenario.fifo"
    os.mkfifo(fifo)
    res = lmcore("run", str(fifo), timeout=30)  # blocked forever before
    assert_one_line_error(res)
    assert "is a FIFO (named pipe), not a regular file" in res.stderr


def test_a_device_is_refused_without_reading():
    res = lmcore("run", "/dev/zero", timeout=30)  # read past 3 GB before
    assert_one_line_error(res)
    assert "is a device, not a regular file" in res.stderr


def test_a_ros_map_error_never_quotes_the_file(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("password: hunter2\n  oops: [\n")  # invalid YAML with a secret in it
    data = {"version": 1, "map": {"ros_map": str(secret)}, "start": [1, 1], "goal": [5, 5]}
    res = lmcore("run", str(write(tmp_path, data)))
    assert_one_line_error(res)
    assert "hunter2" not in res.stderr and "password" not in res.stderr
    assert "invalid YAML at line" in res.stderr


def test_a_yaml_alias_bomb_is_refused_fast(tmp_path):
    # 600 bytes that expand to 9^9 values; formatting the expanded origin took 2 GB and 60 s
    lines = ['a: &a ["x","x","x","x","x","x","x","x","x"]']
    for prev, name in zip("abcdefgh", "bcdefghi"):
        lines.append(f"{name}: &{name} [*{prev},*{prev},*{prev},*{prev},*{prev},*{prev},"
                     f"*{prev},*{prev},*{prev}]")
    lines += ["image: map.pgm", "resolution: 0.05", "origin: *i", "negate: 0",
              "occupied_thresh: 0.65", "free_thresh: 0.196"]
    (tmp_path / "bomb.yaml").write_text("\n".join(lines) + "\n")
    data = {"version": 1, "map": {"ros_map": "bomb.yaml"}, "start": [1, 1], "goal": [5, 5]}
    start = time.perf_counter()
    res = lmcore("run", str(write(tmp_path, data)), timeout=60)
    assert_one_line_error(res)
    assert "values once its aliases are expanded" in res.stderr
    assert time.perf_counter() - start < 30  # a hang guard, not a speed figure


def test_an_integer_of_5000_digits_is_one_line(tmp_path):
    text = json.dumps(wall()).replace('"max_steps": 1000', '"max_steps": ' + "9" * 5000)
    res = lmcore("run", str(write(tmp_path, text)))
    assert_one_line_error(res)
    assert "invalid JSON" in res.stderr


def test_many_problems_print_at_most_the_stated_number_of_lines(tmp_path):
    data = wall()
    data["map"]["obstacles"] = [{"type": "circle", "center": [1, 1], "radius": -1 - i}
                                for i in range(500)]
    res = lmcore("run", str(write(tmp_path, data)))
    lines = res.stderr.splitlines()
    assert res.returncode == 2 and len(lines) == 21
    assert lines[-1] == "... and 480 more problems"


@pytest.mark.parametrize("name", ["$\\undefinedcommand$", "cost $5 and $6", "a" * 200])
def test_names_are_text_in_figures(tmp_path, name):
    data = wall()
    data["name"] = name
    data["max_steps"] = 20
    png = tmp_path / "out.png"
    res = lmcore("run", str(write(tmp_path, data)), "--json", "--plot", str(png))
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["scenario"] == name and png.read_bytes()[:4] == b"\x89PNG"


# ---------------------------------------------------------------------------------------------
# Broken stdout and Ctrl-C
# ---------------------------------------------------------------------------------------------


def test_a_full_stdout_ends_with_status_1_and_one_line():
    with open("/dev/full", "w") as full:
        res = lmcore("run", str(bundled_scenarios()["open_field"]), "--json", stdout=full)
    assert_one_line_error(res, status=1)  # was an OSError traceback
    assert "cannot write to standard output (No space left on device)" in res.stderr


def test_a_closed_pipe_ends_with_status_1_and_one_line():
    proc = subprocess.Popen([sys.executable, "-m", "lmcore", "run",
                             str(bundled_scenarios()["open_field"])],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # like `| head -0`
    with proc:
        stderr = proc.stderr.read()
    assert proc.wait(timeout=120) == 1
    assert stderr.count("\n") == 1 and "Broken pipe" in stderr, stderr


def _default_sigint() -> None:
    """In a child before it executes: SIGINT at its default disposition, as a shell gives."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_while_writing_figures_keeps_the_old_file(tmp_path):
    out = tmp_path / "results"
    out.mkdir()
    # an old figure of reproduce's (lmcore's Software chunk: replaced without --overwrite)
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    from lmcore.cli import PNG_SOFTWARE

    info = PngInfo()
    info.add_text("Software", PNG_SOFTWARE)
    Image.new("RGB", (4, 4)).save(out / "wall.png", pnginfo=info)
    old = (out / "wall.png").read_bytes()
    proc = subprocess.Popen([sys.executable, "-m", "lmcore", "reproduce", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    lines = []
    with proc:
        for line in proc.stderr:  # progress lines; interrupt while the first figure is drawn
            lines.append(line)
            if "drawing" in line:
                proc.send_signal(signal.SIGINT)
                break
        lines += proc.stderr.readlines()
    assert proc.wait(timeout=120) == 130, lines
    assert lines[-1] == "lmcore reproduce: interrupted\n" and "Traceback" not in "".join(lines)
    figure = (out / "wall.png").read_bytes()
    assert figure == old or figure[:8] == b"\x89PNG\r\n\x1a\n"  # the old file or a whole new one
    assert not list(out.glob(".*.tmp"))  # no temporary file left behind


# ---------------------------------------------------------------------------------------------
# Files: read only regular files, write atomically, never overwrite unasked
# ---------------------------------------------------------------------------------------------


def test_read_regular_text_refuses_what_is_not_a_regular_file(tmp_path):
    with pytest.raises(FileRefused, match="is a folder"):
        read_regular_text(tmp_path, 100)
    with pytest.raises(FileRefused, match="is a device"):
        read_regular_text("/dev/null", 100)
    big = tmp_path / "big.json"
    big.write_text("x" * 101)
    with pytest.raises(FileRefused, match="101 bytes, more than the 100 accepted"):
        read_regular_text(big, 100)
    assert read_regular_text(big, 101) == "x" * 101


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "figure.png"
    path.write_bytes(b"old")

    def fails(tmp):
        tmp.write_bytes(b"half")
        raise KeyboardInterrupt  # Ctrl-C in the middle of savefig

    with pytest.raises(KeyboardInterrupt):
        write_atomically(path, fails)
    assert path.read_bytes() == b"old" and os.listdir(tmp_path) == ["figure.png"]


def test_write_atomically_replaces_only_when_asked(tmp_path):
    path = tmp_path / "a.txt"
    write_atomically(path, lambda tmp: tmp.write_text("one"))
    with pytest.raises(FileExistsError):
        write_atomically(path, lambda tmp: tmp.write_text("two"), overwrite=False)
    assert path.read_text() == "one"
    write_atomically(path, lambda tmp: tmp.write_text("three"))
    assert path.read_text() == "three" and os.listdir(tmp_path) == ["a.txt"]
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's 0600


def test_write_atomically_never_replaces_a_device_or_folder(tmp_path):
    with pytest.raises(FileRefused, match="a folder"):
        write_atomically(tmp_path, lambda tmp: tmp.write_text("x"))
    with pytest.raises(FileRefused, match="a device"):  # as root, os.replace would succeed
        write_atomically("/dev/null", lambda tmp: tmp.write_text("x"))


def test_save_scenario_refuses_to_overwrite_unless_asked(tmp_path):
    scenario = load_scenario(bundled_scenarios()["wall"])
    path = save_scenario(scenario, tmp_path / "wall.json")
    first = path.read_text()
    with pytest.raises(FileExistsError):
        save_scenario(scenario.with_changes(max_steps=5), path)
    assert path.read_text() == first
    save_scenario(scenario.with_changes(max_steps=5), path, overwrite=True)
    assert load_scenario(path).max_steps == 5


def test_ctrl_c_in_a_terminal_ends_bench_with_one_line():
    # a terminal's Ctrl-C signals the whole process group: the batch workers too
    # as from a terminal, SIGINT at its default in the child: a test worker may run with it
    # ignored (a child inherits that, and Python then installs no KeyboardInterrupt at all)
    with subprocess.Popen([sys.executable, "-m", "tools.bench", "--quick"],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          start_new_session=True, preexec_fn=_default_sigint) as proc:
        first = proc.stderr.readline()  # the first progress line: the benchmark is running
        time.sleep(3.0)
        os.killpg(proc.pid, signal.SIGINT)
        rest = proc.stderr.read()
    assert proc.returncode == 130, first + rest
    assert "Traceback" not in rest and rest.endswith("bench: interrupted\n"), rest
