"""The rule for eta from the map, and the warning when repulsion dominates (lmcore.gains)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from lmcore.config import ApfParams, Lidar
from lmcore.experiment import run_scenario
from lmcore.gains import eta_for_map, moving_away_warning, start_clearance, wall_push
from lmcore.scenario import bundled_scenarios, load_scenario, scenario_from_dict
from lmcore.world import OccupancyGrid, Rectangle, empty_grid, rasterize

ROOT = Path(__file__).resolve().parents[1]


def _lidar3():
    # 3 rays over 90 deg: -45, 0, +45 deg; rho0 = 2 m.
    return Lidar(fov_deg=90.0, n_rays=3, range=2.0)


def test_wall_push_by_hand():
    # c = 1: the middle ray hits at r = 1: (1/1 - 1/2) / 1^2 * cos 0 = 0.5; the two at 45 deg at
    # r = sqrt 2 = 1.41421 < 2: (0.70711 - 0.5) / 2 * 0.70711 = 0.073223 each. Sum 0.646447.
    assert wall_push(1.0, _lidar3()) == pytest.approx(0.646447, abs=1e-6)
    # c = 1.5: the side rays reach r = 2.1213 > rho0 and count nothing: (1/1.5 - 0.5) / 2.25 = 0.074074.
    assert wall_push(1.5, _lidar3()) == pytest.approx(0.074074, abs=1e-6)


def test_eta_rule_by_hand():
    # A wall whose near face is at y = 3, the start at (5, 2): clearance 1 m, inside
    # [rho0/4, rho0/2] = [0.5, 1]; eta = xi rho0 / W(1) = 1 * 2 / 0.646447 = 3.0938.
    grid = rasterize(empty_grid(10.0, 10.0, 0.05), [Rectangle((0.0, 3.0), (10.0, 3.5))])
    assert start_clearance(grid, (5.0, 2.0), 2.0) == pytest.approx(1.0)
    eta, c = eta_for_map(grid, (5.0, 2.0), _lidar3(), xi=1.0)
    assert c == pytest.approx(1.0) and eta == pytest.approx(3.0938, abs=1e-4)
    # xi doubles eta; a start 0.2 m from the wall is clipped to c = 0.5; in the open to c = 1.
    assert eta_for_map(grid, (5.0, 2.0), _lidar3(), xi=2.0)[0] == pytest.approx(2 * eta)
    assert eta_for_map(grid, (5.0, 2.8), _lidar3(), 1.0)[1] == pytest.approx(0.5)
    assert eta_for_map(empty_grid(10.0, 10.0), (5.0, 5.0), _lidar3(), 1.0)[1] == pytest.approx(1.0)


def test_bundled_scenarios_set_eta_so_the_rule_never_changes_them():
    for name, path in bundled_scenarios().items():
        assert "eta" in json.loads(path.read_text())["apf"], name


def test_blank_map_scenario_without_eta_keeps_the_default():
    s = scenario_from_dict({"version": 1, "map": {"width": 10, "height": 10},
                            "start": [1, 1], "goal": [8, 8]})
    assert s.apf.eta == ApfParams().eta == 10.0


def _office_without_eta():
    data = json.loads(bundled_scenarios()["office"].read_text())
    del data["apf"]["eta"]
    return scenario_from_dict(data, base_dir=bundled_scenarios()["office"].parent)


def test_office_map_rule():
    # The office start (10, 8.5) is 0.5 m below the corridor's upper wall: clipped up to
    # c = rho0/4 = 0.75 m with the 3 m LiDAR; W(0.75) over 181 rays gives eta = 0.0261
    # (the scenario's hand-set 0.1 is of the same order).
    s = _office_without_eta()
    assert s.apf.eta == pytest.approx(0.0261, abs=1e-4)
    ep = run_scenario(s)
    # It drives towards the goal, into the alcove, and all three predictors fire there.
    assert moving_away_warning(s, ep) is None
    assert ep.outcome == "stuck" and all(a is not None for a in ep.predictions.values())


def test_warning_names_the_gain_when_repulsion_dominates():
    s = load_scenario(bundled_scenarios()["office"])
    bad = s.with_changes(apf=ApfParams(xi=1.0, eta=10.0, step=0.05))
    ep = run_scenario(bad)
    text = moving_away_warning(bad, ep)
    assert text is not None and "\n" not in text
    assert "repulsion dominates; lower apf.eta (now 10;" in text and "sensor.range" in text
    assert "--set apf.eta=0.0261" in text
    assert moving_away_warning(s, run_scenario(s)) is None


def _make_large_map():
    spec = importlib.util.spec_from_file_location("make_large_map", ROOT / "scripts" / "make_large_map.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generated_large_map_rule(tmp_path):
    # 3000 x 3000 cells (150 m square): the start (20, 5) is 7.2 m from the first shelf, in the
    # open for a 3 m LiDAR: c = rho0/2 = 1.5 m. The robot approaches the shelf and stalls there.
    make = _make_large_map()
    yaml_path = make.write(tmp_path, 3000, 3000)
    s = scenario_from_dict({"version": 1, "map": {"ros_map": str(yaml_path)},
                            "start": list(make.START), "goal": list(make.GOAL),
                            "apf": {"step": 0.05}, "sensor": {"range": 3.0}})
    assert s.grid.shape == (3000, 3000) and s.grid.unknown.any()
    eta, c = eta_for_map(s.grid, s.start, s.lidar, 1.0)
    assert c == 1.5 and s.apf.eta == eta
    ep = run_scenario(s)
    assert moving_away_warning(s, ep) is None
    assert ep.outcome == "stuck" and ep.final_position[1] > 9.0  # in front of the shelf at 12.2 m
