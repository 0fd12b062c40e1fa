"""Tests of lmcore.analysis.worlds' balance: every family stalls in about half its episodes.

The benchmark scores predictors of APF local minima, so its worlds must trap the robot about
as often as they let it through; before the layouts (``World.params["layout"]``) gap, office,
mixture and U-trap worlds stalled in 97-100 % of their episodes. Every world here comes from
development run seed 150 or 160 (via ``episode_seed``), never from the project's
development or pre-registered test run seeds.
"""

from __future__ import annotations

import functools
import math
import statistics

import numpy as np
import pytest

from lmcore.analysis import worlds
from lmcore.analysis.worlds import (FAMILIES, LAYOUTS, MAX_TRIES, OFFICE_ETA_SCALE, WorldRanges,
                                    episode_seed, generate_world, passable_width, world_scenario)
from lmcore.method.simulator import simulate

#: Episodes per family of the balance test (run seed 150, indices 0..N-1).
N = 60


@functools.lru_cache(maxsize=None)
def _episodes(family: str) -> tuple:
    """``(world, outcome, steps, stuck_step)`` of the first ``N`` episodes of run seed 150."""
    out = []
    for i in range(N):
        world = generate_world(family, episode_seed(150, i))
        sc = world_scenario(world)
        ep = simulate(sc.grid, sc.start, sc.goal, apf=sc.apf, lidar=sc.lidar, predictors={},
                      max_steps=sc.max_steps, stuck=sc.stuck, vehicle=sc.vehicle)
        out.append((world, ep.outcome, ep.steps, ep.stuck_step))
    return tuple(out)


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_stalls_in_about_half_its_episodes(family):
    eps = _episodes(family)
    stuck = [e for e in eps if e[1] == "stuck"]
    # 15-85 %: wide enough for 60 episodes (tuned to ~45-55 % on seeds 100-199, a binomial
    # 95 % interval of 60 draws at 50 % is 37-63 %); the old generator stalled 97-100 % of
    # gap, office, mixture and U-trap episodes and fails it
    assert 0.15 * N <= len(stuck) <= 0.85 * N, f"{family}: {len(stuck)} of {N} stalled"
    # short episodes (the benchmark runs 20,000 with every predictor in minutes)
    assert statistics.median(e[2] for e in eps) < 250
    # stalls at steps 0-9 are left out of the benchmark's recall: few of them
    early = [e for e in stuck if e[3] < 10]
    assert len(early) <= max(2, 0.1 * len(stuck)), f"{family}: {len(early)} early stalls"


@pytest.mark.parametrize("family", FAMILIES)
def test_every_layout_is_drawn_and_trap_layouts_stall_more(family):
    eps = _episodes(family)
    by = {k: [e[1] == "stuck" for e in eps if e[0].params["layout"] == k] for k in LAYOUTS}
    assert all(by[k] for k in LAYOUTS), {k: len(v) for k, v in by.items()}
    rate = {k: sum(v) / len(v) for k, v in by.items()}
    # the geometry decides: a trap layout stalls far more often than a clear one
    assert rate["trap"] >= rate["clear"] + 0.4, rate


# ---------------------------------------------------------------------------- the generator


@pytest.mark.parametrize("family", FAMILIES)
def test_a_world_depends_on_family_seed_and_ranges_only(family):
    seeds = [episode_seed(160, i) for i in range(5)]
    first = [generate_world(family, s) for s in seeds]
    again = [generate_world(family, s, WorldRanges()) for s in reversed(seeds)][::-1]
    assert [w.data for w in first] == [w.data for w in again]
    assert [w.params for w in first] == [w.params for w in again]
    assert len({str(w.data["start"]) + str(w.data["goal"]) for w in first}) == len(seeds)
    # other ranges, another world (the gap sizes itself to the drawn eta)
    other = generate_world(family, seeds[0], WorldRanges(eta=(0.3,)))
    assert other.params["eta"] == 0.3 and other.data != first[0].data


@pytest.mark.parametrize("family", FAMILIES)
def test_the_layout_parameters_are_recorded(family):
    for i in range(12):
        world = generate_world(family, episode_seed(160, i))
        p = world.params
        assert p["layout"] in LAYOUTS
        scale = OFFICE_ETA_SCALE if family == "office" else 1.0
        assert world.data["apf"]["eta"] == p["eta"] * scale  # what the benchmark matches
        base = p.get("base", family)
        if base == "wall":
            assert {"wall_length", "end_margin", "wall_angle_deg"} <= set(p)
        if base == "gap":
            assert {"gap_width", "gap_depth", "offset", "passable_width"} <= set(p)
            assert abs(p["offset"]) <= p["gap_width"] / 2  # the line passes through the gap
        if base == "u_trap":
            assert {"u_width", "u_depth", "u_splay_deg", "offset"} <= set(p)
        if family in ("clutter", "mixture"):
            assert {"density", "shapes"} <= set(p)


def test_gap_widths_straddle_the_passable_width():
    bands = {"trap": (0.3, 0.85), "near_miss": (0.85, 1.3), "clear": (1.3, 2.0)}
    seen = set()
    for i in range(40):
        p = generate_world("gap", episode_seed(160, i)).params
        lo, hi = bands[p["layout"]]
        ratio = p["gap_width"] / passable_width(p["eta"])
        assert lo - 1e-9 <= ratio <= hi + 1e-9 or p["gap_width"] == 0.3
        seen.add(p["layout"])
    assert seen == set(LAYOUTS)
    assert passable_width(1.0) == pytest.approx(3.0)
    assert passable_width(0.125) == pytest.approx(1.5)  # the cube root: 3 * 0.5


def _segment_distance(a, b, c, d) -> float:
    """Least distance between the segments ``a-b`` and ``c-d`` (metres), by sampling one."""
    ts = np.linspace(0.0, 1.0, 2001)[:, None]
    pts = a + ts * (b - a)
    cd = d - c
    t = np.clip(((pts - c) @ cd) / (cd @ cd), 0.0, 1.0)
    return float(np.min(np.hypot(*(c + t[:, None] * cd - pts).T)))


def test_wall_layouts_differ_in_geometry():
    """A clear wall leaves the straight route open; a trap wall crosses it away from its
    ends (what a student sees on the map)."""
    seen = set()
    for i in range(40):
        world = generate_world("wall", episode_seed(160, i))
        p, (wall,) = world.params, world.data["map"]["obstacles"]
        start, goal = np.array(world.data["start"]), np.array(world.data["goal"])
        gap = _segment_distance(start, goal, np.array(wall["from"]), np.array(wall["to"]))
        if p["layout"] == "clear":
            assert p["end_margin"] <= -1.5 and gap > 1.0
        elif p["layout"] == "trap":
            assert p["end_margin"] >= 2.0 and gap < 1e-2
        seen.add(p["layout"])
    assert seen == set(LAYOUTS)


def test_office_layouts_are_the_straight_routes():
    seen = set()
    for i in range(30):
        world = generate_world("office", episode_seed(160, i))
        start, goal = np.array(world.data["start"]), np.array(world.data["goal"])
        assert worlds._office_route(start, goal) == world.params["layout"]
        assert 6.0 - 1e-9 <= world.params["distance"] <= 14.0 + 1e-9
        seen.add(world.params["layout"])
    assert seen == set(LAYOUTS)


@pytest.mark.parametrize("family", ["wall", "clutter", "office"])
def test_no_free_start_and_goal_raises_after_max_tries(family):
    seed = episode_seed(160, 0)
    with pytest.raises(ValueError, match=rf"{family}.*{seed}.*{MAX_TRIES} tries"):
        generate_world(family, seed, WorldRanges(clearance=40.0))  # nowhere is 40 m clear


def test_max_tries_counts_the_draws(monkeypatch):
    draws = []
    real = worlds._start_goal

    def counting(*args):
        draws.append(1)
        return real(*args)

    monkeypatch.setattr(worlds, "_start_goal", counting)
    monkeypatch.setattr(worlds, "MAX_TRIES", 7)
    with pytest.raises(ValueError, match="7 tries"):
        generate_world("u_trap", episode_seed(160, 1), WorldRanges(clearance=40.0))
    assert len(draws) == 7
    assert math.isfinite(generate_world("u_trap", episode_seed(160, 1)).params["distance"])
