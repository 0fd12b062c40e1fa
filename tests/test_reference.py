"""lmcore.reference: the whole method on one screen, checked against the fast simulator."""

import numpy as np
import pytest

from lmcore.config import Lidar
from lmcore.method.sensor import scan
from lmcore.method.world import Rectangle, empty_grid, rasterize
from lmcore.reference import main, reference_cast_rays, reference_episode


def test_reference_ray_caster_is_within_one_sample_of_the_exact_one():
    # a wall 2 m ahead (cells from x = 3.0): rays at angle a hit at 2 / cos(a) (exactly, cast_rays)
    grid = rasterize(empty_grid(10.0, 10.0, 0.05), [Rectangle((3.0, 0.0), (3.5, 10.0))])
    lidar = Lidar()
    position = np.array([1.0, 5.0])
    exact = scan(grid, position, 0.0, lidar)
    sampled = reference_cast_rays(grid, position, lidar.angles(0.0), lidar.range)
    np.testing.assert_array_equal(np.isfinite(sampled), np.isfinite(exact))
    hit = np.isfinite(exact)
    assert hit.sum() > 100
    # the first sample inside the wall is at most one sample step (0.025 m) past its face
    assert np.all(sampled[hit] >= exact[hit] - 1e-9)
    assert np.all(sampled[hit] <= exact[hit] + 0.025 + 1e-9)



@pytest.mark.parametrize("case", ["wall", "hallway", "u_trap"])
def test_the_reference_episode_ends_as_the_simulator_does(bundled, case):
    scenario, episode = bundled(case)
    ref = reference_episode(scenario)
    # the sampled ranges move the robot a little differently: the stall comes near ours
    assert ref.outcome == episode.outcome
    assert abs(ref.steps - len(episode.records)) <= 10
    assert ref.positions.shape == (ref.steps, 2)
    np.testing.assert_allclose(ref.positions[0], scenario.start)
    assert len(ref.beliefs) == ref.steps and all(0.0 <= b <= 1.0 for b in ref.beliefs)
    # every predictor the reference writes out (the paper's three; ours have their own
    # references, tests/test_lookahead.py) fires (or stays silent) as the fast one does,
    # within a few steps
    for name, step in ref.alarms.items():
        alarm = episode.predictions[name]
        assert (step is None) == (alarm is None), (name, step, alarm)
        if step is not None:
            assert abs(step - alarm.step) <= 10, (name, step, alarm.step)


def test_the_reference_runs_alone(capsys):
    assert main(["wall"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("wall: stuck after ") and out[1].startswith("first alarms: method1")
    assert main(["no_such_case"]) == 2
