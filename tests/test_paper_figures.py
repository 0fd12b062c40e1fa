"""The paper's figures as `lmcore reproduce` draws them (lmcore/labs/plotting.py, issue 9)."""

import math

import numpy as np
import pytest

from lmcore.analysis.experiment import run_scenario
from lmcore.labs.paper import paper_table1, with_obstacle_ii
from lmcore.labs.plotting import new_figure
from lmcore.labs.paper import PAPER_FIGURE_WIDTH, draw_occupied_angle, occupied_runs, paper_figures
from lmcore.method.simulator import StepRecord


def test_occupied_runs():
    # rays 0-1 and 4 return, 2-3 and 5 do not: runs (0, 1) and (4, 4)
    assert occupied_runs(np.array([1.0, 2.0, np.inf, np.inf, 3.0, np.inf])) == [(0, 1), (4, 4)]
    assert occupied_runs(np.full(3, np.inf)) == []
    assert occupied_runs(np.ones(3)) == [(0, 2)]


def test_the_occupied_angle_wedges_add_up_to_alpha():
    # 181 rays over 180 deg (1 deg apart), rays 10-39 and 100-119 return: 30 + 20 = 50 of
    # 181 rays; each run's wedge spans its rays plus half a spacing at each end, so the
    # wedges add up to 50 deg, and a_t = 50 / 181
    angles = np.radians(np.linspace(0.0, 180.0, 181))
    ranges = np.full(181, np.inf)
    ranges[10:40] = 3.0
    ranges[100:120] = 4.0
    hit = np.isfinite(ranges)
    points = np.column_stack([ranges[hit] * np.cos(angles[hit]), ranges[hit] * np.sin(angles[hit])])
    z = np.zeros(2)
    record = StepRecord(0, z, math.pi / 2, angles, ranges, points, z, z, z)
    fig, (ax,) = new_figure(4.0, 4.0)
    artists = draw_occupied_angle(ax, record, rho0=5.0)
    spans = [w.theta2 - w.theta1 for w in artists["wedges"]]
    assert spans == pytest.approx([30.0, 20.0])
    assert artists["a_t"] == pytest.approx(50 / 181)


def test_paper_figures_one_per_figure_and_fig1_breaks_the_parallelism(bundled):
    scenarios = {case: bundled(case)[0] for case in ("wall", "hallway")}
    episodes = {case: bundled(case)[1] for case in ("wall", "hallway")}
    scene = with_obstacle_ii(scenarios["wall"])
    ep = run_scenario(scene, keep_areas=False)
    # Obstacle II: the wall case's hypothesis starts at t0 = 71, then is dropped when the
    # forces stop being parallel (step 83)
    events = [(r.t, r.events) for r in ep.predictors["dbf"].records if r.events]
    assert events[:2] == [(71, ("trigger",)), (83, ("dropped_parallel",))]
    figs = paper_figures(scenarios, episodes, paper_table1(), obstacle_ii=(scene, ep))
    assert list(figs) == ["fig1_apf_view.png", "fig2_areas.png", "fig3_occupied_angle.png",
                          "fig4_maps.png", "fig5_methods.png", "fig6_belief.png"]
    for name, fig in figs.items():
        assert fig.get_figwidth() <= PAPER_FIGURE_WIDTH, name  # 935 px at 110 dpi
