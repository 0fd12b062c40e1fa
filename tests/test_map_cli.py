"""map.unknown in scenarios, ``lmcore run --map ...`` and the zoomed, bounded map figure."""

import json
import subprocess
import sys
import warnings

import numpy as np
from PIL import Image
import pytest
import yaml

from lmcore.cli import main
from lmcore.labs.plotting import episode_figure, episode_view, grid_image
from lmcore.scenarios.scenario import ScenarioError, bundled_scenarios, scenario_from_dict, scenario_to_dict
from lmcore.method.sensor import cast_rays
from lmcore.method.world import OccupancyGrid
from lmcore.scenarios.rosmap import MapWarning

OFFICE = bundled_scenarios()["office"]
OFFICE_MAP = OFFICE.parent.parent / "maps" / "office.yaml"


def _room(tmp_path):
    """A 10 x 10 m room at 0.1 m: free, with an unknown 2 m band x in [6, 8) (grey 205)."""
    pixels = np.full((100, 100), 254, dtype=np.uint8)
    pixels[:, 60:80] = 205
    Image.fromarray(pixels).save(tmp_path / "room.pgm")
    meta = {"image": "room.pgm", "resolution": 0.1, "origin": [0.0, 0.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196}
    (tmp_path / "room.yaml").write_text(yaml.safe_dump(meta))
    return tmp_path / "room.yaml"


def _scenario(tmp_path, unknown=None, start=(1.0, 5.0), goal=(9.0, 5.0)):
    map_d = {"ros_map": str(_room(tmp_path))}
    if unknown is not None:
        map_d["unknown"] = unknown
    return scenario_from_dict({"version": 1, "map": map_d, "start": list(start),
                               "goal": list(goal), "apf": {"eta": 0.1}, "sensor": {"range": 8.0}})


# -- map.unknown ----------------------------------------------------------------------------


def test_unknown_free_lets_rays_through_and_occupied_stops_them(tmp_path):
    # A ray from (1, 5) along +x: with unknown free it reaches rho0 = 8 m (nothing occupied);
    # with unknown occupied it enters the band's first cell at x = 6: range 5 m.
    free = _scenario(tmp_path)
    occupied = _scenario(tmp_path, "occupied")
    assert cast_rays(free.grid, free.start, [0.0], 8.0)[0] == np.inf
    assert cast_rays(occupied.grid, occupied.start, [0.0], 8.0)[0] == pytest.approx(5.0)
    assert occupied.base_grid == free.base_grid  # the map as loaded, its unknown mask kept
    assert occupied.grid.is_occupied((6.5, 5.0)) and not free.grid.is_occupied((6.5, 5.0))


def test_start_or_goal_in_unknown(tmp_path):
    # unknown occupied: an error naming unknown space; unknown free: a warning line only.
    with pytest.raises(ScenarioError, match=r"goal: inside unknown space of the ROS map"):
        _scenario(tmp_path, "occupied", goal=(7.0, 5.0))
    with pytest.warns(MapWarning, match=r"goal: \[7, 5\] is in unknown space of the ROS map, driven as free"):
        _scenario(tmp_path, goal=(7.0, 5.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _scenario(tmp_path)  # start and goal known: no warning


def test_unknown_round_trips_and_with_changes_regrids(tmp_path):
    s = _scenario(tmp_path)
    d = scenario_to_dict(s)
    assert d["map"]["unknown"] == "free"
    assert scenario_from_dict(d) == s
    t = s.with_changes(unknown="occupied")
    assert t.unknown == "occupied" and t.grid.is_occupied((6.5, 5.0))
    with pytest.raises(ScenarioError, match=r"map.unknown: must be one of free, occupied"):
        scenario_from_dict({**d, "map": {**d["map"], "unknown": "maybe"}})


# -- lmcore run --map -----------------------------------------------------------------------


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_run_map_office_and_saved_scenario_reproduces(tmp_path, capsys):
    saved = tmp_path / "office_run.json"
    code, out, err = _run(capsys, "run", "--map", str(OFFICE_MAP), "--start", "10,8.5",
                          "--goal", "10,2", "--set", "sensor.range=3", "--set", "apf.step=0.05",
                          "--set", "apf.eta=0.1", "--save-scenario", str(saved), "--json")
    assert code == 0, err
    first = json.loads(out)
    assert first["outcome"] == "stuck" and first["scenario"] == "office"
    data = json.loads(saved.read_text())
    assert data["apf"]["eta"] == 0.1 and data["sensor"]["range"] == 3.0
    code, out, err = _run(capsys, "run", str(saved), "--json")
    assert code == 0 and json.loads(out) == first
    # The bundled office scenario is the same run (it sets the same fields).
    code, out, _ = _run(capsys, "run", str(OFFICE), "--json")
    assert {k: v for k, v in json.loads(out).items() if k != "scenario"} == {
        k: v for k, v in first.items() if k != "scenario"}


def test_run_map_without_eta_uses_the_rule_and_says_so(tmp_path, capsys):
    code, out, err = _run(capsys, "run", "--map", str(OFFICE_MAP), "--start", "10,8.5",
                          "--goal", "10,2", "--set", "sensor.range=3", "--json")
    assert code == 0
    assert "apf.eta = 0.00342 from the map's rule" in err


def test_run_warns_when_repulsion_dominates(capsys):
    code, out, err = _run(capsys, "run", str(OFFICE), "--set", "apf.eta=10")
    assert code == 0
    lines = [line for line in err.splitlines() if "warning" in line]
    assert len(lines) == 1 and "repulsion dominates; lower apf.eta (now 10)" in lines[0]


@pytest.mark.parametrize("argv, message", [
    (["run", str(OFFICE_MAP)], "this is a ROS map, not a scenario: run it with lmcore run --map"),
    (["run", "--map", str(OFFICE_MAP), "--start", "10,8.5"], "--map needs --goal"),
    (["run"], "give a scenario file, or --map MAP.yaml"),
    (["run", str(OFFICE), "--map", str(OFFICE_MAP)], "not both"),
    (["run", str(OFFICE), "--set", "apf.eta=-1"], "apf.eta: must be >= 0 (got -1)"),
    (["run", str(OFFICE), "--set", "apf.etta=1"], "apf: unknown key 'etta'"),
    (["run", str(OFFICE), "--set", "name.x=1"], "--set name.x: name is not a section"),
    (["run", "--map", str(OFFICE_MAP).replace(".yaml", ".pgm"), "--start", "1,1", "--goal", "2,2"],
     "this is the map's image; give its YAML file instead (try the .yaml beside it)"),
])
def test_run_errors_are_one_line_exit_2(capsys, argv, message):
    code, out, err = _run(capsys, *argv)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err


def test_scenario_naming_the_image_says_try_the_yaml(tmp_path, capsys):
    scenario = tmp_path / "s.json"
    scenario.write_text(json.dumps({"version": 1, "map": {"ros_map": str(OFFICE_MAP.with_suffix(".pgm"))},
                                    "start": [10, 8.5], "goal": [10, 2]}))
    code, _, err = _run(capsys, "run", str(scenario))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "try the .yaml" in err


def test_bad_options_exit_2():
    for bad in (["--start", "1"], ["--extent", "0,1,2"], ["--set", "noequals"]):
        res = subprocess.run([sys.executable, "-m", "lmcore", "run", str(OFFICE), *bad],
                             capture_output=True, text=True)
        assert res.returncode == 2 and "Traceback" not in res.stderr



def test_negative_coordinates_as_written(tmp_path, capsys):
    # The room moved to origin (-5, -5): --start -4,0 used to stop argparse ("expected one
    # argument"); now it is the same run as --start=-4,0, and --extent takes negatives too.
    yaml_path = _room(tmp_path)
    meta = yaml.safe_load(yaml_path.read_text())
    meta["origin"] = [-5.0, -5.0, 0.0]
    yaml_path.write_text(yaml.safe_dump(meta))
    common = ["--set", "apf.eta=0.1", "--set", "sensor.range=3", "--json"]
    code, out, err = _run(capsys, "run", "--map", str(yaml_path), "--start", "-4,0",
                          "--goal", "-1,-0.5", *common)
    assert code == 0, err
    code, joined, _ = _run(capsys, "run", "--map", str(yaml_path), "--start=-4,0",
                           "--goal=-1,-0.5", *common)
    assert code == 0 and json.loads(out) == json.loads(joined)
    assert json.loads(out)["outcome"] == "goal"
    png = tmp_path / "neg.png"
    code, _, err = _run(capsys, "run", "--map", str(yaml_path), "--start", "-4,0", "--goal",
                        "-1,-0.5", "--extent", "-5,0,-2.5,2.5", "--plot", str(png), "--set",
                        "apf.eta=0.1")
    assert code == 0 and png.exists(), err


def test_negative_value_that_is_no_point_is_left_to_argparse():
    # One number, or an option after --start, is not joined: argparse's own usage errors.
    for bad, says in ((["--start", "-4", "--goal", "1,1"], "expected X,Y in metres"),
                      (["--start", "--goal", "1,1"], "expected one argument")):
        res = subprocess.run([sys.executable, "-m", "lmcore", "run", "--map", str(OFFICE_MAP),
                              *bad], capture_output=True, text=True)
        assert res.returncode == 2 and "--start" in res.stderr and says in res.stderr
        assert "Traceback" not in res.stderr

# -- the figure -----------------------------------------------------------------------------


def test_grid_image_crops_and_downsamples():
    # 4 x 6 cells at 1 m: occupied [0, 5], unknown [3, 0]. max_pixels 3: k = ceil(6/3) = 2, so
    # 2 x 3 pixels; pixel [0, 2] covers cells rows 0-1, cols 4-5: occupied; pixel [1, 0] rows 2-3,
    # cols 0-1: unknown; the rest free (transparent).
    occupied = np.zeros((4, 6), dtype=bool)
    occupied[0, 5] = True
    unknown = np.zeros((4, 6), dtype=bool)
    unknown[3, 0] = True
    grid = OccupancyGrid(occupied, 1.0, (10.0, 20.0), unknown)
    rgba, extent = grid_image(grid, max_pixels=3)
    assert rgba.dtype == np.uint8 and rgba.shape == (2, 3, 4) and extent == (10.0, 16.0, 20.0, 24.0)
    assert rgba[0, 2, 3] == 255 and 0 < rgba[1, 0, 3] < 255
    assert rgba[..., 3].astype(bool).sum() == 2
    # Cropping to x in [14, 16], y in [20, 21]: cells row 0, cols 4-5 only.
    rgba, extent = grid_image(grid, bounds=(14.0, 16.0, 20.0, 21.0))
    assert rgba.shape == (1, 2, 4) and extent == (14.0, 16.0, 20.0, 21.0)
    assert rgba[0, 1, 3] == 255 and rgba[0, 0, 3] == 0


def test_large_map_figure_draws_only_the_region(tmp_path):
    # 3000 x 3000 cells at 0.05 m; a view of 20 m x 20 m is 400 x 400 cells.
    big = OccupancyGrid(np.zeros((3000, 3000), dtype=bool), 0.05)
    rgba, _ = grid_image(big, bounds=(10.0, 30.0, 10.0, 30.0))
    assert rgba.shape == (400, 400, 4)
    rgba, _ = grid_image(big)  # the whole map: downsampled by 2 to 1500 pixels a side
    assert rgba.shape == (1500, 1500, 4)


def test_episode_figure_zooms_and_puts_the_legend_outside(bundled):
    scenario, episode = bundled("office")
    view = episode_view(scenario, episode)
    path = episode.positions()
    assert view[0] <= path[:, 0].min() and view[1] >= path[:, 0].max()
    assert view[1] - view[0] < scenario.grid.width  # not the whole 20 m floor
    fig = episode_figure(scenario, episode)
    ax = fig.axes[0]
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    assert legend.x0 >= ax.get_window_extent().x1  # right of the map axes, off the data
    fig = episode_figure(scenario, episode, extent=scenario.grid.extent)
    assert fig.axes[0].get_xlim() == pytest.approx(scenario.grid.extent[:2])


def test_moved_map_warns_in_one_line_and_runs(tmp_path, capsys):
    # ROS 1's map_saver wrote an absolute image path; the map was copied here since.
    (tmp_path / "office.pgm").write_bytes(OFFICE_MAP.with_suffix(".pgm").read_bytes())
    meta = yaml.safe_load(OFFICE_MAP.read_text())
    meta["image"] = "/home/robot/maps/office.pgm"
    (tmp_path / "office.yaml").write_text(yaml.safe_dump(meta))
    code, out, err = _run(capsys, "run", "--map", str(tmp_path / "office.yaml"), "--start",
                          "10,8.5", "--goal", "10,2", "--set", "apf.eta=0.1", "--json")
    assert code == 0 and json.loads(out)["outcome"] == "stuck"
    lines = [line for line in err.splitlines() if "warning" in line]
    assert len(lines) == 1 and "does not exist; using" in lines[0] and "beside the YAML" in lines[0]


def test_image_as_scenario_hint(capsys):
    code, _, err = _run(capsys, "run", str(OFFICE_MAP.with_suffix(".pgm")))
    assert code == 2 and "this is a map image, not a scenario" in err


def test_short_episode_belief_axis_starts_at_zero():
    # A goal 0.35 m away with 0.1 m steps: reached at step 4, no hypothesis. The belief panel
    # spans steps 0 to max(4 + 3, 0 + BELIEF_MIN_STEPS) = 10 (it was 3.8-4.2 around the points).
    from lmcore.analysis.experiment import run_scenario

    s = scenario_from_dict({"version": 1, "map": {"width": 5, "height": 5},
                            "start": [1.0, 1.0], "goal": [1.35, 1.0]})
    ep = run_scenario(s)
    assert ep.outcome == "goal" and ep.steps < 7
    fig = episode_figure(s, ep)
    assert fig.axes[-1].get_xlim() == (0.0, 10.0)


def test_belief_of_a_one_step_hypothesis_is_drawn():
    # Beliefs nan, nan, 1.0, nan, 0.3, 0.4: step 2 has no neighbour to draw a line to and gets
    # a marker; steps 4-5 are a line.
    from types import SimpleNamespace

    import matplotlib.pyplot as plt

    from lmcore.labs.plotting import draw_belief

    beliefs = [np.nan, np.nan, 1.0, np.nan, 0.3, 0.4]
    records = [SimpleNamespace(t=t, bel_lm=b) for t, b in enumerate(beliefs)]
    fig, ax = plt.subplots()
    artists = draw_belief(ax, records, 0.85)
    assert list(artists["lone"].get_xdata()) == [2.0] and list(artists["lone"].get_ydata()) == [1.0]
    assert "lone" not in draw_belief(ax, records[3:], 0.85)
    plt.close(fig)


def test_view_follows_the_drawn_rays_not_the_range_disc(tmp_path):
    # A 6 m room with a 5 m LiDAR: every ray hits a wall within 3 m of the start, so the view is
    # the room (its rays' ends, with the margin), not the 10 m square round the scan.
    from lmcore.analysis.experiment import run_scenario
    from lmcore.method.world import Rectangle

    walls = [Rectangle((0.0, 0.0), (6.0, 0.2)), Rectangle((0.0, 5.8), (6.0, 6.0)),
             Rectangle((0.0, 0.0), (0.2, 6.0)), Rectangle((5.8, 0.0), (6.0, 6.0))]
    s = scenario_from_dict({"version": 1, "map": {"width": 30, "height": 30, "obstacles": [
        {"type": "rectangle", "min": list(w.min), "max": list(w.max)} for w in walls]},
        "start": [3.0, 3.0], "goal": [3.0, 3.35], "apf": {"eta": 0.01}})
    ep = run_scenario(s)
    view = episode_view(s, ep, scan=ep.records[-1])
    assert view[1] - view[0] < 9.0 and view[3] - view[2] < 9.0
    wide = episode_view(s, ep, scan_at=ep.records[-1].position)
    assert wide[1] - wide[0] > 10.0
