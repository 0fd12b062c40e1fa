"""The labs never break: every entry point says what it could not do and really keeps its last
valid state (a draw after each failure works), saves lose no file, sliders never change a
value the user did not touch, and a lab nobody holds frees its figure."""

from __future__ import annotations

import gc
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pytest

import lmcore
from lmcore.scenarios.scenario import bundled_scenarios, data_dir, load_scenario
from lmcore.labs.widgets import Explorer, ForceFieldLab
from lmcore.labs.widgets import edits, explorer as explorer_module


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def wall_dict() -> dict:
    return json.loads(bundled_scenarios()["wall"].read_text())


def write(folder: Path, data: dict, name="scene.json") -> Path:
    path = folder / name
    path.write_text(json.dumps(data))
    return path


def draws(lab) -> bool:
    lab.fig.canvas.draw()  # raises when the lab's figure holds a broken state
    return True


# ---------------------------------------------------------------------------------------------
# Explorer.load and Explorer(path): the last valid state, for real
# ---------------------------------------------------------------------------------------------


def test_a_failing_load_keeps_the_scene_the_controls_and_the_figure(tmp_path, monkeypatch):
    ex = Explorer("wall")
    before = (ex.scenario, ex.episode, {k: s.value for k, s in ex.sliders.items()},
              ex.dropdown.value, ex.filename.value)
    data = wall_dict()
    data["name"], data["apf"]["eta"] = "other", 5000.0
    path = write(tmp_path, data)

    def broken(*args, **kwargs):  # drawing the new scene fails half-way
        raise ZeroDivisionError("a bug while drawing")

    monkeypatch.setattr(ex.view, "set_episode", broken)
    assert ex.load(path) is False
    assert "the lab kept its last valid state" in ex.message
    monkeypatch.undo()
    # the scene was adopted and every draw raised before: now all is as it was
    assert ex.scenario is before[0] and ex.episode is before[1]
    assert {k: s.value for k, s in ex.sliders.items()} == before[2]
    assert (ex.dropdown.value, ex.filename.value) == before[3:]
    assert draws(ex)
    assert ex.load("u_trap") and ex.scenario.name == "u_trap" and draws(ex)


def test_a_mathtext_name_loads_and_draws(tmp_path):
    data = wall_dict()
    data["name"] = "$\\undefinedcommand$"  # a ParseFatalException at every draw before
    ex = Explorer("wall")
    assert ex.load(write(tmp_path, data)), ex.message
    assert ex.scenario.name == "$\\undefinedcommand$" and draws(ex)


def test_the_constructor_never_lets_an_exception_escape(tmp_path, monkeypatch):
    bad = write(tmp_path, {"version": 1})
    ex = Explorer(bad)
    assert ex.scenario.name == "wall" and "showing 'wall' instead" in ex.message
    assert draws(ex)

    real = explorer_module.run_scenario

    def fails_once(scenario, *args, **kwargs):  # e.g. the empty-AOI ZeroDivisionError
        if scenario.name == "u_trap":
            raise ZeroDivisionError("division by zero")
        return real(scenario, *args, **kwargs)

    monkeypatch.setattr(explorer_module, "run_scenario", fails_once)
    ex = Explorer("u_trap")  # escaped to the notebook before
    assert ex.scenario.name == "wall" and "ZeroDivisionError" in ex.message and draws(ex)


def test_a_decompression_bomb_is_a_status_line(monkeypatch):
    from PIL import Image

    real = explorer_module.load_scenario

    def bomb(path):
        if Path(path).stem == "office":
            raise Image.DecompressionBombError("Image size (81000000 pixels) exceeds limit")
        return real(path)

    monkeypatch.setattr(explorer_module, "load_scenario", bomb)
    ex = Explorer("office")
    assert ex.scenario.name == "wall" and "DecompressionBombError" in ex.message and draws(ex)


# ---------------------------------------------------------------------------------------------
# Saving: no file lost
# ---------------------------------------------------------------------------------------------


@pytest.fixture
def explorer():
    return Explorer("wall")


def test_save_refuses_to_overwrite_unless_asked(explorer, tmp_path):
    target = tmp_path / "mine.json"
    target.write_text("precious")
    assert explorer.save(target) is None and "exists" in explorer.message
    assert target.read_text() == "precious"
    assert explorer.save(target, overwrite=True) == target
    assert load_scenario(target) == explorer.scenario
    explorer.overwrite.value = True  # the lab's confirm control
    assert explorer.save(target) == target


@pytest.mark.parametrize("name", ["office.yaml", "06-explorer.ipynb", "__init__.py", "x.txt"])
def test_save_writes_only_json(explorer, tmp_path, name):
    target = tmp_path / name
    target.write_text("precious")
    assert explorer.save(target, overwrite=True) is None and ".json" in explorer.message
    assert target.read_text() == "precious"


def test_save_never_writes_inside_the_package_or_the_data_folder(explorer):
    for target in (Path(lmcore.__file__).parent / "new_scene.json",
                   data_dir() / "maps" / "new_scene.json",
                   data_dir() / "scenarios" / "deeper" / "x.json"):
        assert explorer.save(target, overwrite=True) is None, target
        assert not target.exists()


def test_save_to_a_folder_is_refused(explorer, tmp_path):
    (tmp_path / "folder").mkdir()
    assert explorer.save(tmp_path / "folder") is None  # silently wrote folder.json before
    assert "folder" in explorer.message and not (tmp_path / "folder.json").exists()


# ---------------------------------------------------------------------------------------------
# Sliders: ranges widen to the file, untouched values stay
# ---------------------------------------------------------------------------------------------


def test_explorer_sliders_never_change_an_untouched_value(tmp_path):
    data = wall_dict()
    data["apf"]["eta"] = 0.0  # a log slider cannot show 0
    ex = Explorer(write(tmp_path, data))
    assert ex.scenario.apf.eta == 0.0
    ex.sliders["gamma"].value = 0.9
    assert ex.scenario.dbf.gamma == 0.9
    assert ex.scenario.apf.eta == 0.0  # became 0.01 before
    assert draws(ex)


def test_force_field_lab_widens_its_ranges_to_the_file(tmp_path):
    data = wall_dict()
    data["apf"].update(xi=10.0, eta=5000.0)
    scenario = load_scenario(write(tmp_path, data))
    lab = ForceFieldLab(scenario)
    assert lab.sliders["xi"].value == 10.0 and lab.sliders["eta"].value == pytest.approx(5000.0)
    lab.sliders["rho0"].value = 6.0
    # xi became 5 and eta 1000 before: the sliders clipped them to their ranges
    assert (lab.scenario.apf.xi, lab.scenario.apf.eta) == (10.0, 5000.0)
    assert lab.scenario.lidar.range == 6.0 and draws(lab)


def test_a_refused_slider_move_puts_the_slider_back(monkeypatch):
    from lmcore.scenarios.scenario import ScenarioError

    ex = Explorer("wall")
    eta = ex.scenario.apf.eta

    def refused(scenario, name, value):
        raise ScenarioError(f"<wall>: apf.eta: refused ({value})")

    monkeypatch.setattr(edits, "with_param", refused)
    ex.sliders["eta"].value = 300.0
    assert ex.scenario.apf.eta == eta and ex.sliders["eta"].value == pytest.approx(eta)
    assert "refused (300.0)" in ex.message and draws(ex)


def test_force_field_lab_with_obstacle_minus_one_drags_nothing(tmp_path):
    scenario = load_scenario(bundled_scenarios()["u_trap"])
    lab = ForceFieldLab(scenario, obstacle=-1)  # made the last obstacle draggable before
    assert lab.obstacle is None and {t.key for t in lab.drag.targets} == {"start", "goal"}
    assert "no such obstacle" in lab.message and draws(lab)


# ---------------------------------------------------------------------------------------------
# Figures freed
# ---------------------------------------------------------------------------------------------


def test_deleting_or_closing_labs_frees_their_figures():
    before = len(plt.get_fignums())
    labs = [Explorer("wall") for _ in range(3)]
    labs.append(ForceFieldLab(load_scenario(bundled_scenarios()["wall"])))
    assert len(plt.get_fignums()) == before + 4
    labs[0].close()
    assert len(plt.get_fignums()) == before + 3
    del labs  # 5 Explorers kept 5 figures before, none freed on del
    gc.collect()
    assert len(plt.get_fignums()) == before
