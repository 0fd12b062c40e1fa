"""The command line exactly as contracts.md says, run as a user would (a subprocess)."""

import json
import subprocess
import sys

import pytest

from lmcore.scenarios.scenario import bundled_scenarios


def lmcore(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "lmcore", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_run_json_matches_the_contract_field_by_field(bundled):
    _, ep = bundled("wall")
    res = lmcore("run", str(bundled_scenarios()["wall"]), "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)  # exactly one JSON object on stdout
    assert list(out) == ["scenario", "outcome", "steps", "stuck_step", "final_position",
                         "predictions", "distance_to_goal"]
    assert out["scenario"] == "wall" and out["outcome"] == "stuck"
    assert out["distance_to_goal"] == pytest.approx(ep.distance_to_goal)
    assert out["steps"] == ep.steps and out["stuck_step"] == ep.stuck_step
    assert out["final_position"] == pytest.approx(list(ep.final_position))
    dbf = out["predictions"]["dbf"]
    alarm = ep.predictions["dbf"]
    assert dbf["step"] == alarm.step and dbf["belief"] == pytest.approx(alarm.belief)
    assert dbf["x_lm"] == pytest.approx(list(alarm.x_lm))
    assert dbf["steps_remaining"] == alarm.steps_remaining
    for name in ("method1", "method2"):
        assert out["predictions"][name] == {"step": None, "belief": None, "x_lm": None,
                                            "steps_remaining": None}


def test_run_gamma_and_plot(tmp_path):
    png = tmp_path / "sub" / "wall.png"
    res = lmcore("run", str(bundled_scenarios()["wall"]), "--gamma", "0.99", "--json",
                 "--plot", str(png))
    assert res.returncode == 0, res.stderr
    late = json.loads(res.stdout)["predictions"]["dbf"]
    assert late["belief"] >= 0.99
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_without_json_prints_a_summary():
    res = lmcore("run", str(bundled_scenarios()["open_field"]))
    assert res.returncode == 0 and "goal after" in res.stdout


@pytest.mark.parametrize("content, message", [
    (None, "no_such.json: (root): file not found"),
    ("{not json", "invalid JSON at line 1"),
    ('{"version": 1, "map": {"width": 10, "height": 10}, "start": [1, 1], "goal": [5, 5], '
     '"sensor": {"rays": 1}}', "sensor.rays: must be"),
    ('{"version": 1, "map": {"width": 10, "height": 10}, "start": [1, 1], "goal": [50, 5]}',
     "goal"),
])
def test_bad_input_exits_2_with_one_clear_message(tmp_path, content, message):
    path = tmp_path / ("no_such.json" if content is None else "bad.json")
    if content is not None:
        path.write_text(content)
    res = lmcore("run", path.name, "--json", cwd=tmp_path)
    assert res.returncode == 2
    assert res.stdout == ""
    assert message in res.stderr and "Traceback" not in res.stderr
    assert res.stderr.startswith("lmcore run: error:")


def test_a_sector_too_narrow_for_the_area_raster_exits_2(tmp_path):
    # the wall case with fov_deg 0.1 passed validation and died in dbf.py with a
    # ZeroDivisionError traceback (exit 1): its AOI raster held no cell (issue 9)
    data = json.loads(bundled_scenarios()["wall"].read_text())
    data["sensor"]["fov_deg"] = 0.1
    (tmp_path / "narrow.json").write_text(json.dumps(data))
    res = lmcore("run", "narrow.json", cwd=tmp_path)
    assert res.returncode == 2 and res.stdout == "" and "Traceback" not in res.stderr
    assert res.stderr.count("\n") == 1
    assert res.stderr.startswith("lmcore run: error: narrow.json: sensor.fov_deg: ")
    assert "more than the 4,000,000 the area raster allows" in res.stderr


@pytest.mark.parametrize("gamma", ["0", "1.5", "abc", "nan"])
def test_bad_gamma_exits_2(gamma):
    res = lmcore("run", str(bundled_scenarios()["wall"]), "--gamma", gamma)
    assert res.returncode == 2 and "--gamma" in res.stderr and "Traceback" not in res.stderr


def test_plot_must_be_png():
    res = lmcore("run", str(bundled_scenarios()["wall"]), "--plot", "out.jpg")
    assert res.returncode == 2 and "PNG" in res.stderr


def test_reproduce_prints_table1_and_writes_figures(tmp_path):
    res = lmcore("reproduce", "--out", str(tmp_path / "res"))
    assert res.returncode == 0, res.stderr
    assert "Table 1" in res.stdout and "108 (stall)" in res.stdout
    assert "100 (belief 0.89)" in res.stdout and "54 (belief 0.90)" in res.stdout
    for case in ("wall", "hallway"):
        assert (tmp_path / "res" / f"{case}.png").stat().st_size > 10_000
    # Table 1 under both vehicle models (the files drive the unicycle)
    assert "(wall: unicycle, hallway: unicycle)" in res.stdout
    # the closing hint names the run script's lab, which works as root and headless
    assert res.stdout.rstrip().splitlines()[-1].startswith("open the lab: bash run.sh lab")
    assert "(wall: holonomic, hallway: holonomic)" in res.stdout
    assert res.stdout.count("stall step               | 108") == 2
    # an analogue of every figure of the paper, each its own PNG, <= 960 px wide
    from PIL import Image

    for name in ("fig1_apf_view", "fig2_areas", "fig3_occupied_angle", "fig4_maps",
                 "fig5_methods", "fig6_belief"):
        with Image.open(tmp_path / "res" / f"{name}.png") as image:
            assert image.width <= 960 and image.height >= 300, name
    assert "[1/2]" in res.stderr  # progress is shown


def test_reproduce_out_replaces_its_own_figures_only(tmp_path):
    """Issue 20, item 13 for ``reproduce --out DIR``: the rule of ``--plot``. A user's own
    file with one of reproduce's names (here a PNG lmcore did not draw) is refused before
    anything is simulated, in one line, and kept; ``--overwrite`` replaces it; reproduce's
    own earlier figures (lmcore's ``Software`` chunk) are replaced without it."""
    from PIL import Image

    from lmcore.cli import PNG_SOFTWARE
    from lmcore.labs.paper import PAPER_FIGURE_NAMES
    from lmcore.scenarios.files import png_text

    out = tmp_path / "res"
    out.mkdir()
    mine = out / "fig4_maps.png"
    Image.new("RGB", (8, 8), "red").save(mine)
    kept = mine.read_bytes()
    res = lmcore("reproduce", "--out", str(out))
    assert res.returncode == 2, res.stdout
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr, res.stderr
    assert "fig4_maps.png exists and is not a figure lmcore wrote" in res.stderr
    assert "--overwrite" in res.stderr and "[1/2]" not in res.stderr  # nothing simulated
    assert mine.read_bytes() == kept and [p.name for p in out.iterdir()] == ["fig4_maps.png"]
    # a file where the folder should be
    res = lmcore("reproduce", "--out", str(mine))
    assert res.returncode == 2 and "is not a folder" in res.stderr and mine.read_bytes() == kept

    res = lmcore("reproduce", "--out", str(out), "--overwrite")
    assert res.returncode == 0, res.stderr
    assert png_text(mine, "Software") == PNG_SOFTWARE
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["wall.png", "hallway.png", *PAPER_FIGURE_NAMES])  # all checked
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    res = lmcore("reproduce", "--out", str(out))  # its own earlier outputs: replaced
    assert res.returncode == 0, res.stderr
    assert all(p.stat().st_mtime_ns != before[p.name] for p in out.iterdir())
