"""lmcore.analysis.baselines: the trivial predictors, scored by hand on short traces."""

import numpy as np
from hypothesis import given, settings, strategies as st

from lmcore.analysis.baselines import (
    BASELINES, baseline_crossings, clearance_score, first_crossings, force_ratio_score,
    step_score)
from lmcore.method.simulator import StepRecord

INF = np.inf
ANGLES = np.radians([0.0, 45.0, 90.0, 135.0])


def record(t, ranges, f_att, f_tot):
    """A StepRecord with 4 rays; only t, ranges and the forces matter to the baselines."""
    ranges = np.array(ranges, dtype=float)
    f_att = np.array(f_att, dtype=float)
    f_tot = np.array(f_tot, dtype=float)
    hit = np.isfinite(ranges)
    points = np.column_stack([ranges[hit] * np.cos(ANGLES[hit]),
                              ranges[hit] * np.sin(ANGLES[hit])])
    return StepRecord(t=t, position=np.zeros(2), heading=0.0, angles=ANGLES, ranges=ranges,
                      points=points, f_att=f_att, f_rep=f_tot - f_att, f_tot=f_tot)


# trace 1: the robot closes in on a wall until the forces cancel
#  t  rays hit  clearance  |F_att|  |F_tot|  force_ratio
#  0  0 / 4     0          1        1        1 - 1/1     = 0
#  1  1 / 4     0.25       2        1        1 - 1/2     = 0.5
#  2  3 / 4     0.75       5        0.5      1 - 0.5/5   = 0.9
#  3  4 / 4     1          0        0        |F_att| = 0 -> 0
TRACE1 = [record(0, [INF, INF, INF, INF], [1, 0], [1, 0]),
          record(1, [1.0, INF, INF, INF], [0, 2], [0, 1]),
          record(2, [1.0, 2.0, INF, 3.0], [3, 4], [0.3, 0.4]),
          record(3, [1.0, 1.0, 1.0, 1.0], [0, 0], [0, 0])]

# trace 2: repulsion pushing towards the goal (score below 0), then a dip
#  t  rays hit  clearance  |F_att|  |F_tot|  force_ratio
#  0  2 / 4     0.5        1        2        1 - 2       = -1
#  1  4 / 4     1          4        1        1 - 1/4     = 0.75
#  2  1 / 4     0.25       4        4        0
TRACE2 = [record(0, [1.0, INF, 2.0, INF], [1, 0], [0, 2]),
          record(1, [1.0, 1.0, 1.0, 1.0], [4, 0], [0, 1]),
          record(2, [INF, INF, INF, 0.5], [0, 4], [4, 0])]

# trace 3: steps starting at 7 (a clipped record list)
#  t  clearance  force_ratio
#  7  0.25       1 - 3/4 = 0.25   (F_att (0, 4), F_tot (0, 3))
#  8  0.5        1 - 0/4 = 1      (F_tot = 0: the stall)
TRACE3 = [record(7, [INF, 1.0, INF, INF], [0, 4], [0, 3]),
          record(8, [INF, 1.0, 1.0, INF], [0, 4], [0, 0])]


def test_scores_by_hand():
    np.testing.assert_allclose(step_score(TRACE1), [0, 1, 2, 3])
    np.testing.assert_allclose(clearance_score(TRACE1), [0, 0.25, 0.75, 1])
    np.testing.assert_allclose(force_ratio_score(TRACE1), [0, 0.5, 0.9, 0])
    np.testing.assert_allclose(step_score(TRACE2), [0, 1, 2])
    np.testing.assert_allclose(clearance_score(TRACE2), [0.5, 1, 0.25])
    np.testing.assert_allclose(force_ratio_score(TRACE2), [-1, 0.75, 0])
    np.testing.assert_allclose(step_score(TRACE3), [7, 8])
    np.testing.assert_allclose(clearance_score(TRACE3), [0.25, 0.5])
    np.testing.assert_allclose(force_ratio_score(TRACE3), [0.25, 1])


def test_first_alarm_steps_at_given_thresholds():
    # step: threshold k alarms at step k (trace 3 starts at 7, so k <= 7 alarms at 7)
    assert baseline_crossings("step", TRACE1, [1, 3, 4]).tolist() == [1, 3, -1]
    assert baseline_crossings("step", TRACE3, [2, 8, 9]).tolist() == [7, 8, -1]
    # clearance
    assert baseline_crossings("clearance", TRACE1, [0.25, 0.5, 1.0]).tolist() == [1, 2, 3]
    assert baseline_crossings("clearance", TRACE2, [0.5, 0.9]).tolist() == [0, 1]
    assert baseline_crossings("clearance", TRACE3, [0.3, 0.55]).tolist() == [8, -1]
    # force_ratio: the dip at trace 1's t = 3 does not undo the alarm at t = 2
    assert baseline_crossings("force_ratio", TRACE1, [0.5, 0.6, 0.95]).tolist() == [1, 2, -1]
    assert baseline_crossings("force_ratio", TRACE2, [0.05, 0.8]).tolist() == [1, -1]
    assert baseline_crossings("force_ratio", TRACE3, [0.25, 0.3]).tolist() == [7, 8]


def test_default_grids():
    for name, (label, score, grid) in BASELINES.items():
        assert isinstance(label, str) and callable(score)
        assert list(grid) == sorted(grid) and len(set(grid)) == len(grid)
    assert BASELINES["clearance"][2][0] == 0.05 and BASELINES["clearance"][2][-1] == 1.0
    assert len(BASELINES["force_ratio"][2]) == 20
    # on its default grid, clearance's 0.25 (index 4) and 0.75 (index 14) hit exactly
    got = baseline_crossings("clearance", TRACE1)
    assert got[4] == 1 and got[5] == 2 and got[14] == 2 and got[15] == 3 and got[19] == 3


def test_first_crossings_nan_and_empty():
    assert first_crossings([np.nan, 0.2, np.nan], [0, 1, 2], [0.1, 0.3]).tolist() == [1, -1]
    assert first_crossings([], [], [0.1]).tolist() == [-1]


def _plain_first_crossings(scores, steps, thresholds):
    out = []
    for thr in thresholds:
        step = -1
        for s, t in zip(scores, steps):
            if not np.isnan(s) and s >= thr:
                step = t
                break
        out.append(step)
    return out


scores = st.lists(st.one_of(st.floats(-2, 2), st.just(float("nan"))), max_size=30)


@settings(max_examples=300, deadline=None)
@given(scores, st.lists(st.floats(-2, 2), min_size=1, max_size=10), st.integers(0, 50))
def test_first_crossings_equals_a_plain_loop(values, thresholds, start):
    steps = list(range(start, start + len(values)))
    thresholds = sorted(thresholds)
    got = first_crossings(np.array(values, dtype=float), np.array(steps, dtype=int),
                          thresholds)
    assert got.tolist() == _plain_first_crossings(values, steps, thresholds)
