"""More hostile input (issue 20, items 11-18), run as a user would: one line and exit 2 for
every failure that is the user's, no file lost, bounded work."""

import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest

from lmcore.scenarios.scenario import bundled_scenarios, data_dir

from tests.test_hostile import assert_one_line_error, lmcore


def office(folder: Path, **changes) -> Path:
    """A copy of the bundled ROS map in ``folder``, its YAML lines changed by ``changes``."""
    shutil.copy(data_dir() / "maps" / "office.pgm", folder / "office.pgm")
    lines = (data_dir() / "maps" / "office.yaml").read_text().splitlines()
    for key, value in changes.items():
        lines = [f"{key}: {value}" if line.startswith(f"{key}:") else line for line in lines]
    path = folder / "office.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def scenario(folder: Path, file="s.json", **extra) -> Path:
    data = {"version": 1, "map": {"ros_map": "office.yaml"}, "start": [1, 1], "goal": [2, 2],
            "max_steps": 5, "apf": {"eta": 0.01}, **extra}
    office(folder)
    path = folder / file
    path.write_text(json.dumps(data))
    return path


# ---------------------------------------------------------------------------------------------
# 11. One reader for every scenario path (--set, --start, --goal, --save-scenario too)
# ---------------------------------------------------------------------------------------------


def test_a_device_with_set_is_refused_without_reading():
    res = lmcore("run", "/dev/zero", "--set", "apf.eta=1", timeout=30)  # grew to 3 GB before
    assert_one_line_error(res)
    assert "is a device, not a regular file" in res.stderr


def test_a_fifo_with_start_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "s.fifo"
    os.mkfifo(fifo)
    res = lmcore("run", str(fifo), "--start", "1,1", timeout=30)  # blocked forever before
    assert_one_line_error(res)
    assert "is a FIFO (named pipe), not a regular file" in res.stderr


def test_the_size_limit_holds_with_set(tmp_path):
    path = scenario(tmp_path)
    with open(path, "a") as f:  # valid JSON of 60 MB: trailing white space
        f.truncate(60_000_000)
    path.write_bytes(path.read_bytes().replace(b"\0", b" "))
    res = lmcore("run", str(path), "--set", "max_steps=3", timeout=60)  # ran before
    assert_one_line_error(res)
    assert "more than the 50,000,000 accepted" in res.stderr


# ---------------------------------------------------------------------------------------------
# 12. Tracebacks on user input become one line, exit 2
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("key,value", [("resolution", "1" + "0" * 400),
                                       ("origin", "[1" + "0" * 400 + ", 0, 0]"),
                                       ("free_thresh", "-1" + "0" * 400)])
def test_a_huge_integer_in_a_map_yaml_is_one_line(tmp_path, key, value):
    yaml_path = office(tmp_path, **{key: value})
    res = lmcore("run", "--map", str(yaml_path), "--start", "1,1", "--goal", "2,2")
    assert_one_line_error(res)  # OverflowError before
    assert f"{key}: must be a finite number" in res.stderr


def test_a_map_yaml_nested_50000_deep_is_one_line(tmp_path):
    yaml_path = office(tmp_path)
    with open(yaml_path, "a") as f:
        f.write("deep: " + "[" * 50_000 + "]" * 50_000 + "\n")
    res = lmcore("run", "--map", str(yaml_path), "--start", "1,1", "--goal", "2,2")
    assert_one_line_error(res)  # RecursionError before
    assert "nested too deeply" in res.stderr


def test_a_nul_in_a_map_path_is_one_line(tmp_path):
    res = lmcore("run", str(scenario(tmp_path)), "--set", 'map.ros_map="a\\u0000b.yaml"')
    assert_one_line_error(res)  # ValueError: embedded null byte before
    assert "ros_map" in res.stderr and "\0" not in res.stderr


def test_a_symlink_loop_as_map_is_one_line(tmp_path):
    os.symlink("loop.yaml", tmp_path / "loop.yaml")
    res = lmcore("run", "--map", str(tmp_path / "loop.yaml"), "--start", "1,1", "--goal", "2,2")
    assert_one_line_error(res)  # RuntimeError: Symlink loop before
    res = lmcore("run", str(scenario(tmp_path)), "--set", "map.ros_map=loop.yaml")
    assert_one_line_error(res)


@pytest.mark.parametrize("setting", ["map=5", "map=null", "apf=5", "apf=null"])
def test_set_of_a_whole_section_is_one_line(tmp_path, setting):
    res = lmcore("run", str(scenario(tmp_path)), "--set", setting)
    assert_one_line_error(res)  # TypeError before


def test_an_ascii_terminal_shows_a_non_ascii_name(tmp_path):
    path = scenario(tmp_path, file="caf\u00e9.json", name="caf\u00e9")
    env = dict(os.environ, PYTHONIOENCODING="ascii")
    res = subprocess.run([sys.executable, "-m", "lmcore", "run", str(path)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr  # UnicodeEncodeError before
    assert "caf\\xe9" in res.stdout and "Traceback" not in res.stderr


def test_a_deleted_working_directory_is_one_line(tmp_path):
    gone = tmp_path / "gone"
    gone.mkdir()
    path = scenario(tmp_path)
    proc = subprocess.Popen(
        [sys.executable, "-c", "import os, sys, subprocess; os.chdir(sys.argv[1]); "
         "os.rmdir(sys.argv[1]); sys.exit(subprocess.call([sys.executable, '-m', 'lmcore', "
         "'run', sys.argv[2]]))", str(gone), str(path)],
        stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1])))
    out, err = proc.communicate(timeout=120)

    class Res:
        returncode, stderr = proc.returncode, err

    assert_one_line_error(Res)  # FileNotFoundError from numba's import before
    assert "working folder" in err


#: Runs ``python -m lmcore ARGV`` with a KeyboardInterrupt raised where argv[1] says: when a
#: module is first imported (as Ctrl-C lands during the imports), or after the run has ended.
_INTERRUPTER = """
import atexit, os, runpy, signal, sys, time
where, sys.argv = sys.argv[1], ["lmcore", *sys.argv[2:]]
if where == "exit":
    atexit.register(lambda: (os.kill(os.getpid(), signal.SIGINT), time.sleep(0.3)))
else:
    class Interrupt:
        def find_spec(self, name, path=None, target=None):
            if name == where:
                raise KeyboardInterrupt
    sys.meta_path.insert(0, Interrupt())
runpy.run_module("lmcore", run_name="__main__", alter_sys=True)
"""


@pytest.mark.parametrize("where", ["lmcore.cli", "argparse", "numpy", "exit"])
def test_an_interrupt_while_importing_or_exiting_is_one_line(where):
    path = str(bundled_scenarios()["open_field"])
    res = subprocess.run([sys.executable, "-c", _INTERRUPTER, where, "run", path,
                          "--set", "max_steps=3"], capture_output=True, text=True, timeout=120)
    assert "Traceback" not in res.stderr and "Exception ignored" not in res.stderr, res.stderr
    if where == "exit":  # the run had ended: its own status, nothing on stderr
        assert res.returncode == 0 and res.stderr == "", res.stderr
    else:
        assert_one_line_error(res, status=130)
        assert res.stderr.endswith(": interrupted\n")


# ---------------------------------------------------------------------------------------------
# 13. --plot and --save-scenario never write over an input, nor over a file lmcore did not write
# ---------------------------------------------------------------------------------------------


def png_map(folder: Path) -> Path:
    """The bundled map with a PNG image, as many ROS maps have."""
    from PIL import Image

    Image.open(data_dir() / "maps" / "office.pgm").save(folder / "office.png")
    text = (data_dir() / "maps" / "office.yaml").read_text().replace("office.pgm", "office.png")
    (folder / "office.yaml").write_text(text)
    return folder / "office.yaml"


RUN = ("--start", "1,1", "--goal", "2,2", "--set", "max_steps=3", "--set", "apf.eta=0.01")


@pytest.mark.parametrize("overwrite", [[], ["--overwrite"]])
def test_plot_never_replaces_the_map_image(tmp_path, overwrite):
    yaml_path = png_map(tmp_path)
    image = (tmp_path / "office.png").read_bytes()
    res = lmcore("run", "--map", str(yaml_path), *RUN, "--plot", str(tmp_path / "office.png"),
                 *overwrite, cwd=tmp_path)
    assert_one_line_error(res)  # exit 0 and the map replaced by the figure before
    assert "an input of this run" in res.stderr
    assert (tmp_path / "office.png").read_bytes() == image


def test_plot_and_save_scenario_to_one_file_is_refused(tmp_path):
    yaml_path = png_map(tmp_path)
    res = lmcore("run", "--map", str(yaml_path), *RUN, "--save-scenario", "x.png",
                 "--plot", "x.png", cwd=tmp_path)
    assert_one_line_error(res)  # "scenario written", then the figure over it, before
    assert not (tmp_path / "x.png").exists()


def test_save_scenario_never_replaces_the_scenario(tmp_path):
    path = scenario(tmp_path)
    before = path.read_bytes()
    res = lmcore("run", str(path), "--set", "max_steps=3", "--save-scenario", str(path),
                 "--overwrite")
    assert_one_line_error(res)
    assert "an input of this run" in res.stderr and path.read_bytes() == before


def test_plot_replaces_only_its_own_figures_unless_told(tmp_path):
    yaml_path = png_map(tmp_path)
    other = tmp_path / "notes.png"
    other.write_bytes(b"\x89PNG\r\n\x1a\n someone else's picture")
    res = lmcore("run", "--map", str(yaml_path), *RUN, "--plot", str(other))
    assert_one_line_error(res)
    assert "--overwrite" in res.stderr and other.read_bytes().endswith(b"picture")
    res = lmcore("run", "--map", str(yaml_path), *RUN, "--plot", str(other), "--overwrite")
    assert res.returncode == 0, res.stderr
    assert b"lmcore" in other.read_bytes()[:200]  # the text chunk that marks lmcore's figures


def test_plot_replaces_a_figure_lmcore_wrote(tmp_path):
    from PIL import Image, PngImagePlugin

    from lmcore.cli import PNG_SOFTWARE
    from lmcore.scenarios.files import png_text

    yaml_path = png_map(tmp_path)
    figure = tmp_path / "figure.png"
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", PNG_SOFTWARE)
    Image.new("L", (4, 4)).save(figure, pnginfo=info)  # as a previous --plot wrote it
    assert png_text(figure, "Software") == PNG_SOFTWARE
    res = lmcore("run", "--map", str(yaml_path), *RUN, "--plot", str(figure))
    assert res.returncode == 0, res.stderr
    with Image.open(figure) as image:
        assert image.size != (4, 4)
    assert png_text(figure, "Software") == PNG_SOFTWARE


def test_save_scenario_replaces_a_scenario_but_not_another_file(tmp_path):
    yaml_path = png_map(tmp_path)
    saved = tmp_path / "saved.json"
    for _ in range(2):  # the second run replaces the first's scenario (refused before)
        res = lmcore("run", "--map", str(yaml_path), *RUN, "--save-scenario", str(saved))
        assert res.returncode == 0, res.stderr
    notes = tmp_path / "notes.json"
    notes.write_text('{"mine": true}')
    res = lmcore("run", "--map", str(yaml_path), *RUN, "--save-scenario", str(notes))
    assert_one_line_error(res)
    assert notes.read_text() == '{"mine": true}'


# ---------------------------------------------------------------------------------------------
# 15. Names reach the terminal quoted; --map derives a valid scenario name
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["bad\nname.json", "e\x1b[31mred.json", "tab\there.json"])
def test_a_control_character_in_a_scenario_name_is_escaped(tmp_path, name):
    (tmp_path / name).write_text('{"version": 1')  # invalid JSON: an error naming the file
    res = lmcore("run", str(tmp_path / name))
    assert_one_line_error(res)  # the newline split the message, the escape reached the terminal
    assert "\x1b" not in res.stderr and "\t" not in res.stderr
    assert repr(name)[1:-1] in res.stderr


def test_a_control_character_in_map_and_image_names_is_escaped(tmp_path):
    yaml_path = office(tmp_path, image='"no\\nsuch\\x1b.pgm"')
    weird = tmp_path / "my\nmap.yaml"
    yaml_path.rename(weird)
    res = lmcore("run", "--map", str(weird), *RUN)
    assert_one_line_error(res)
    assert "\x1b" not in res.stderr and "my\\nmap.yaml" in res.stderr
    assert "no\\nsuch\\x1b.pgm" in res.stderr
    res = lmcore("run", str(scenario(tmp_path)), "--set", 'map.ros_map="x\\u001by\\nz.yaml"')
    assert_one_line_error(res)
    assert "\x1b" not in res.stderr


def test_map_says_why_a_latin1_file_name_is_refused(tmp_path):
    office(tmp_path)
    latin = os.fsdecode(b"caf\xe9.yaml")
    (tmp_path / "office.yaml").rename(tmp_path / latin)
    res = lmcore("run", "--map", latin, *RUN, "--json", cwd=tmp_path)
    # before: "name: must be valid Unicode text", a name the user never typed
    assert_one_line_error(res)
    assert "the file name is not UTF-8 text" in res.stderr and "name:" not in res.stderr
    assert "'caf\\xe9.yaml'" in res.stderr


def test_map_derives_a_valid_name_from_a_long_file_name(tmp_path):
    office(tmp_path)
    long = "a" * 230 + ".yaml"
    (tmp_path / "office.yaml").rename(tmp_path / long)
    res = lmcore("run", "--map", long, *RUN, "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr  # "name: must have at most 200 characters" before
    assert json.loads(res.stdout)["scenario"] == "a" * 200


# ---------------------------------------------------------------------------------------------
# 16. Maps in UTM coordinates run
# ---------------------------------------------------------------------------------------------


def test_a_map_in_utm_coordinates_runs(tmp_path):
    yaml_path = office(tmp_path, origin="[651990.0, 5771990.0, 0.0]")
    res = lmcore("run", "--map", str(yaml_path), "--start", "651991,5771991", "--goal",
                 "651992,5771992", "--set", "max_steps=3", "--set", "apf.eta=0.01", "--json")
    assert res.returncode == 0, res.stderr  # start and goal: must be <= 1000000 before
    final = json.loads(res.stdout)["final_position"]
    assert abs(final[0] - 651991) < 1 and abs(final[1] - 5771991) < 1
    res = lmcore("run", "--map", str(yaml_path), "--start", "1.1e7,0", "--goal", "651992,5771992")
    assert_one_line_error(res)
    assert "MAX_POSITION" in res.stderr


# ---------------------------------------------------------------------------------------------
# 18. Temporaries, matplotlib's warnings, Explorer(None), long names
# ---------------------------------------------------------------------------------------------


def test_a_stale_temporary_of_a_killed_write_is_cleaned_on_the_next(tmp_path):
    from lmcore.scenarios.files import write_atomically

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a pid that no longer runs, as after kill -9
    stale = tmp_path / f".lmcore-{dead.pid}-abcdefgh.tmp"
    stale.write_bytes(b"")
    old = time.time() - 120
    os.utime(stale, (old, old))
    mine = tmp_path / f".lmcore-{os.getpid()}-abcdefgh.tmp"  # a write of a running process
    mine.write_bytes(b"")
    other = tmp_path / ".notes.png.abcdefgh.tmp"  # not ours by its name: kept
    other.write_bytes(b"")
    write_atomically(tmp_path / "figure.png", lambda tmp: tmp.write_bytes(b"new"))
    assert not stale.exists() and mine.exists() and other.exists()
    assert (tmp_path / "figure.png").read_bytes() == b"new"


def test_a_252_character_figure_name_is_written(tmp_path):
    yaml_path = png_map(tmp_path)
    name = "f" * 248 + ".png"  # 252 characters: the temporary's name was longer than 255
    res = lmcore("run", "--map", str(yaml_path), *RUN, "--plot", name, cwd=tmp_path)
    assert res.returncode == 0, res.stderr  # "File name too long" before
    assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"


def test_an_unwritable_mplconfigdir_puts_nothing_on_stderr(tmp_path):
    yaml_path = png_map(tmp_path)
    env = dict(os.environ, MPLCONFIGDIR="/proc/no/such/folder")
    res = subprocess.run([sys.executable, "-m", "lmcore", "run", "--map", str(yaml_path), *RUN,
                          "--plot", str(tmp_path / "f.png")], capture_output=True, text=True,
                         env=env, timeout=120)
    assert res.returncode == 0 and res.stderr == "", res.stderr  # two matplotlib lines before


def test_explorer_of_none_falls_back_to_the_wall():
    import matplotlib

    matplotlib.use("Agg")
    from lmcore.labs.widgets.explorer import Explorer

    ex = Explorer(None)  # TypeError before
    assert ex.scenario.name == "wall" and "showing 'wall' instead" in ex.message


def test_a_swallowed_ctrl_c_still_ends_the_command(monkeypatch, capsys):
    # Python prints "Exception ignored" for a KeyboardInterrupt raised in a weakref callback
    # and goes on; the guard remembers it, so the command still ends with 130 and one line
    from lmcore import cli

    class Finalised:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)  # the handler raises here, inside __del__: Python swallows it

    def swallowing_command(args):
        Finalised()
        return 0

    monkeypatch.setattr(cli, "cmd_run", swallowing_command)
    # as in a terminal's interpreter (a test worker may run with SIGINT ignored)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        assert cli.main(["run", "wall"]) == 130
        assert capsys.readouterr().err == "lmcore run: interrupted\n"
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)


def test_the_interrupt_guard_leaves_a_foreign_handler_alone():
    from lmcore.cli import StickyInterrupt

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with StickyInterrupt() as guard:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            guard.check()  # nothing pending: no raise
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_failure_after_a_swallowed_ctrl_c_is_the_interrupt(monkeypatch, capsys):
    # CI saw it in bench: Ctrl-C landed in a matplotlib callback that swallowed it, the
    # half-done drag then failed with a ValueError; the interrupt is the cause, not a bug
    from lmcore import cli

    class Finalised:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)

    def failing_after_the_interrupt(args):
        Finalised()
        raise ValueError("list.remove(x): x not in list")

    monkeypatch.setattr(cli, "cmd_run", failing_after_the_interrupt)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        assert cli.main(["run", "wall"]) == 130
        assert capsys.readouterr().err == "lmcore run: interrupted\n"
        # without an interrupt the same failure is a bug: its traceback is not hidden
        monkeypatch.setattr(cli, "cmd_run", lambda args: [].remove(1))
        with pytest.raises(ValueError):
            cli.main(["run", "wall"])
    finally:
        signal.signal(signal.SIGINT, previous)
