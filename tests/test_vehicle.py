"""The vehicle models: eq. 2's holonomic point and the unicycle (lmcore/method/vehicle.py)."""

from dataclasses import replace
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from lmcore.config import VehicleParams
from lmcore.analysis.experiment import run_scenario
from lmcore.scenarios.scenario import ScenarioError, bundled_scenarios, load_scenario, scenario_from_dict
from lmcore.method.simulator import simulate
from lmcore.method.vehicle import holonomic_step, unicycle_step, vehicle_step, wrap_angle
from lmcore.method.world import empty_grid


def test_unicycle_turns_by_at_most_the_bound_and_slows_while_turning():
    # psi = 0, F_tot straight up (theta = 90 deg), max_turn = 30 deg, Delta = 0.1:
    # psi' = 30 deg; v = 0.1 cos(90 - 30 deg) = 0.05; X' = 0.05 (cos 30, sin 30) = (0.0433, 0.025)
    x, y, psi = unicycle_step(0.0, 0.0, 0.0, 0.0, 2.0, 0.1, math.radians(30.0))
    assert math.degrees(psi) == pytest.approx(30.0)
    assert (x, y) == pytest.approx((0.05 * math.sqrt(3) / 2, 0.025), abs=1e-12)


def test_unicycle_turns_on_the_spot_when_the_force_points_behind():
    # psi = 0, F_tot at 150 deg, max_turn = 30 deg: psi' = 30 deg, still 120 deg off:
    # v = 0.1 max(0, cos 120 deg) = 0, the vehicle turns on the spot
    x, y, psi = unicycle_step(1.0, 2.0, 0.0, math.cos(math.radians(150)),
                              math.sin(math.radians(150)), 0.1, math.radians(30.0))
    assert (x, y) == (1.0, 2.0) and math.degrees(psi) == pytest.approx(30.0)


def test_unicycle_within_the_bound_drives_the_full_step_along_the_force():
    # psi = 0, F_tot at 20 deg, max_turn = 30 deg: psi' = 20 deg, v = 0.1 cos 0 = 0.1
    x, y, psi = unicycle_step(0.0, 0.0, 0.0, math.cos(math.radians(20)),
                              math.sin(math.radians(20)), 0.1, math.radians(30.0))
    assert math.degrees(psi) == pytest.approx(20.0)
    assert (x, y) == pytest.approx((0.1 * math.cos(math.radians(20)),
                                    0.1 * math.sin(math.radians(20))), abs=1e-15)


def test_unicycle_turns_the_short_way_round_across_the_seam():
    # psi = 170 deg, F_tot at -170 deg: the error is +20 deg (not -340), psi' = -170 deg
    _, _, psi = unicycle_step(0.0, 0.0, math.radians(170), math.cos(math.radians(-170)),
                              math.sin(math.radians(-170)), 0.1, math.radians(30.0))
    assert math.degrees(psi) == pytest.approx(-170.0)


def test_holonomic_step_is_eq_2():
    # F_tot = (3, 4): theta = atan2(4, 3); X' = X + 0.1 (0.6, 0.8)
    x, y, psi = holonomic_step(1.0, 1.0, 2.0, 3.0, 4.0, 0.1)
    assert (x, y) == pytest.approx((1.06, 1.08), abs=1e-15)
    assert psi == pytest.approx(math.atan2(4.0, 3.0))
    with pytest.raises(ValueError, match="unknown vehicle model"):
        vehicle_step("tank", 0.0, 0.0, 0.0, 1.0, 0.0, 0.1, 1.0)


angles = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(psi=angles, theta=angles, magnitude=st.floats(1e-6, 1e6),
       max_turn_deg=st.floats(0.1, 180.0), delta=st.floats(1e-3, 1.0))
def test_unicycle_heading_change_never_exceeds_the_bound(psi, theta, magnitude, max_turn_deg,
                                                         delta):
    max_turn = math.radians(max_turn_deg)
    x, y, new_psi = unicycle_step(0.0, 0.0, psi, magnitude * math.cos(theta),
                                  magnitude * math.sin(theta), delta, max_turn)
    assert abs(wrap_angle(new_psi - psi)) <= max_turn + 1e-12
    step = math.hypot(x, y)
    assert step <= delta * (1 + 1e-12)
    if step > 0:  # it drives along its new heading, never sideways, never backwards
        assert math.atan2(y, x) == pytest.approx(new_psi, abs=1e-9) or abs(
            wrap_angle(math.atan2(y, x) - new_psi)) < 1e-9


def test_unicycle_with_a_half_turn_bound_is_the_holonomic_model():
    # max_turn = 180 deg: the vehicle turns at once to theta and drives Delta (eq. 2)
    grid = empty_grid(10.0, 10.0)
    start, goal = np.array([1.0, 1.0]), np.array([8.0, 6.0])
    a = simulate(grid, start, goal, vehicle=VehicleParams(model="holonomic"))
    b = simulate(grid, start, goal, vehicle=VehicleParams(model="unicycle", max_turn_deg=180.0))
    assert a.outcome == b.outcome == "goal" and a.steps == b.steps
    np.testing.assert_allclose(a.positions(), b.positions(), atol=1e-12)


def _heading_flips(episode, limit_deg=60.0) -> int:
    headings = [r.heading for r in episode.records]
    return sum(abs(wrap_angle(b - a)) > math.radians(limit_deg)
               for a, b in zip(headings, headings[1:]))


def test_side_opening_heading_never_flips_under_the_unicycle_model():
    side = load_scenario(bundled_scenarios()["side_opening"])
    holonomic = run_scenario(side.with_changes(vehicle=replace(side.vehicle, model="holonomic")))
    unicycle = run_scenario(side.with_changes(vehicle=replace(side.vehicle, model="unicycle")))
    # the holonomic point whips its LiDAR round: 85 flips of more than 60 deg in one step
    assert _heading_flips(holonomic) == 85
    assert _heading_flips(unicycle) == 0
    bound = math.radians(side.vehicle.max_turn_deg)
    headings = [r.heading for r in unicycle.records]
    assert max(abs(wrap_angle(b - a)) for a, b in zip(headings, headings[1:])) <= bound + 1e-12
    assert unicycle.outcome == "goal"


def test_the_papers_cases_drive_the_unicycle():
    # the paper validates on a differential-drive UGV (its section 6, Siegwart et al. 2011)
    for name in ("wall", "hallway"):
        assert load_scenario(bundled_scenarios()[name]).vehicle.model == "unicycle"


def _scene(**vehicle):
    return {"version": 1, "map": {"width": 10.0, "height": 10.0}, "start": [1.0, 1.0],
            "goal": [8.0, 8.0], "vehicle": vehicle}


def test_vehicle_section_is_checked():
    s = scenario_from_dict(_scene(model="unicycle", max_turn_deg=15.0, goal_tolerance=0.3))
    assert s.vehicle == VehicleParams(model="unicycle", max_turn_deg=15.0, goal_tolerance=0.3)
    bad = {
        "model": (_scene(model="tank"), "vehicle.model"),
        "turn 0": (_scene(max_turn_deg=0), "vehicle.max_turn_deg: must be in (0, 180] (got 0)"),
        "turn 181": (_scene(max_turn_deg=181), "vehicle.max_turn_deg: must be in (0, 180] (got 181)"),
        "tolerance": (_scene(goal_tolerance=20.0), "vehicle.goal_tolerance: must be less than"),
        "typo": (_scene(max_turn=10), "vehicle"),
    }
    for label, (data, message) in bad.items():
        with pytest.raises(ScenarioError) as err:
            scenario_from_dict(data, source="v.json")
        assert message in str(err.value), (label, str(err.value))
