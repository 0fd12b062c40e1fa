"""The random walk, the virtual obstacle and asking a human (lmcore.responses), on hand-made
scenes: a cup facing the robot between its start and its goal, and a small map with one
wall."""

import math

import jsonschema
import numpy as np
import pytest

from lmcore.config import ApfParams, Lidar, VehicleParams
from lmcore.method.simulator import WorldContext, simulate
from lmcore.method.world import Rectangle, empty_grid, rasterize
from lmcore.responses import paths, spec
from lmcore.responses.ask_human import (AskHuman, AskHumanParams, ScriptedHelper,
                                        SimulatedHelper, clear_line, reach_distance)
from lmcore.responses.random_walk import RandomWalk, RandomWalkParams, nearest_ray_range
from lmcore.responses.virtual_obstacle import VirtualObstacle, VirtualObstacleParams

MODELS = ("holonomic", "unicycle")
OURS = ("random_walk", "virtual_obstacle", "ask_human")

# The cup: inside 2 m wide (x 4..6) and 1.5 m deep (y 5..6.5), walls 0.2 m thick, open
# towards the start below it; the goal lies behind its back wall. Room-scale gains (the
# office scenario's eta = 0.1, a 3 m LiDAR): the field pulls the robot into the cup, where
# it stalls about 1.1 m before the back wall. The start is 0.3 m off the cup's axis (an
# exactly symmetric approach is a measure-zero case; see virtual_obstacle's limits).
CUP = [Rectangle((3.8, 6.5), (6.2, 6.7)),   # back wall
       Rectangle((3.8, 5.0), (4.0, 6.7)),   # left arm
       Rectangle((6.0, 5.0), (6.2, 6.7))]   # right arm
START, GOAL = (5.3, 1.5), (5.0, 9.0)
APF, LIDAR = ApfParams(eta=0.1), Lidar(range=3.0)
MAX_STEPS = 3000


@pytest.fixture(scope="module")
def cup():
    return rasterize(empty_grid(10.0, 10.0), CUP)


def run(grid, model, response=None, max_steps=MAX_STEPS, **kw):
    return simulate(grid, START, GOAL, APF, LIDAR, max_steps=max_steps,
                    vehicle=VehicleParams(model=model), response=response, **kw)


def kinds(response):
    return [kind for _, kind, _ in response.events]


# -- the trap and the three escapes ---------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_plain_apf_is_stuck_in_the_cup(cup, model):
    ep = run(cup, model)
    assert ep.outcome == "stuck"
    x, y = ep.final_position
    assert 4.0 < x < 6.0 and 5.0 < y < 6.5  # inside the cup


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("name", OURS)
def test_each_response_with_its_defaults_reaches_the_goal(cup, model, name):
    response = spec(name).make()
    ep = run(cup, model, response)
    assert ep.outcome == "goal", (name, model, ep.outcome, response.events[-3:])
    assert ep.stalls and ep.stalls[0] == run(cup, model).stuck_step  # it did act on the trap
    assert response.acts <= response.params.budget
    json = ep.to_json("cup")["response"]
    assert json["name"] == name and json["stalls"] == ep.stalls


def test_ask_human_triggered_by_the_hazard_alarm_reaches_the_goal(cup):
    from lmcore.predictors import predictors
    preds = {s.name: s.make() for s in predictors()}
    response = spec("ask_human").make()
    ep = run(cup, "unicycle", response, predictors=preds, trigger=spec("ask_human").trigger)
    assert ep.outcome == "goal"
    first = response.events[0]
    assert first[1] == "alarm" and kinds(response)[1] == "ask"
    assert response.events[1][2]["why"] == "alarm"
    assert first[0] < run(cup, "unicycle").stuck_step  # asked before the vehicle was stuck


def test_specs_name_colour_trigger_and_schema_of_the_defaults():
    expected = {"random_walk": ("Random walk after the stall", "#d62728", None),
                "virtual_obstacle": ("Virtual obstacle at the stall", "#ff9896", None),
                "ask_human": ("Ask a human", "#1f77b4", "hazard")}
    for name, (label, colour, trigger) in expected.items():
        s = spec(name)
        assert (s.name, s.label, s.colour, s.trigger) == (name, label, colour, trigger)
        assert s.schema["type"] == "object" and s.schema["additionalProperties"] is False
        defaults = {k: getattr(s.params(), k) for k in s.params.__dataclass_fields__}
        assert set(defaults) == set(s.schema["properties"])
        jsonschema.validate(defaults, s.schema)
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate({**defaults, "budget": -1}, s.schema)
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate({**defaults, "nonsense": 1}, s.schema)
        assert s.make().name == name and callable(s.make().summary)


# -- random walk ----------------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_random_walk_is_deterministic_for_a_seed(cup, model):
    a = run(cup, model, RandomWalk(RandomWalkParams(seed=3)))
    b = run(cup, model, RandomWalk(RandomWalkParams(seed=3)))
    c = run(cup, model, RandomWalk(RandomWalkParams(seed=4)))
    np.testing.assert_array_equal(a.positions(), b.positions())
    assert a.response.events == b.response.events
    assert not np.array_equal(a.positions()[:len(c.positions())],
                              c.positions()[:len(a.positions())])
    # the same response object run twice: reset gives it a fresh generator
    r = RandomWalk(RandomWalkParams(seed=3))
    first, second = run(cup, model, r).positions(), run(cup, model, r).positions()
    np.testing.assert_array_equal(first, second)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("seed", range(4))
def test_random_walk_never_moves_into_what_the_scan_shows_close(cup, model, seed):
    params = RandomWalkParams(seed=seed)
    r = RandomWalk(params)
    ep = run(cup, model, r)
    assert ep.outcome not in ("collision", "out_of_bounds")
    walking = set()
    for t, kind, detail in r.events:
        if kind == "walk":
            walking.update(range(t + 1, t + 1 + detail["steps"]))
            assert detail["steps"] == round(params.steps * params.growth ** detail["walk"])
    assert walking and r.summary()["walks"] == kinds(r).count("walk")
    p = ep.positions()
    clear = params.clearance * APF.step
    for t in sorted(walking):
        if t + 1 >= len(p):
            break
        move = p[t + 1] - p[t]
        if np.hypot(*move) < 1e-12:
            continue  # a unicycle turning on the spot
        rec = ep.records[t]
        seen = nearest_ray_range(rec.angles, rec.ranges, math.atan2(move[1], move[0]),
                                 LIDAR.fov_deg)
        assert seen > clear, (t, seen)  # nan (outside the field of view) fails too


def test_random_walk_after_the_walk_the_apf_again(cup):
    r = RandomWalk(RandomWalkParams(steps=4, run=2, growth=1.0, budget=1))
    ep = run(cup, "holonomic", r)
    (t0, _, walk), = [e for e in r.events if e[1] == "walk"]
    assert walk["steps"] == 4
    (t1, _, _), = [e for e in r.events if e[1] == "walk_end"]
    assert t1 == t0 + 5  # four moves from t0 + 1, then the fresh step
    # the walk's moves are not eq. 1's: F_tot's direction and the move differ at least once
    p = ep.positions()
    assert any(abs(math.atan2(*(p[t + 1] - p[t])[::-1])
                   - math.atan2(*ep.records[t].f_tot[::-1])) > 1e-6
               for t in range(t0 + 1, t0 + 5))


def test_nearest_ray_range_and_the_field_of_view():
    angles = np.radians([-90.0, 0.0, 90.0])
    ranges = np.array([1.0, 2.0, np.inf])
    assert nearest_ray_range(angles, ranges, 0.1, 180.0) == 2.0
    assert nearest_ray_range(angles, ranges, math.radians(89.0), 180.0) == np.inf
    assert math.isnan(nearest_ray_range(angles, ranges, math.pi, 180.0))  # behind: unknown
    assert nearest_ray_range(angles, ranges, -math.pi / 2, 360.0) == 1.0
    assert math.isnan(nearest_ray_range(np.zeros(0), np.zeros(0), 0.0, 180.0))


# -- virtual obstacle -----------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_virtual_obstacle_points_are_kept_and_added_to_the_field(cup, model):
    r = VirtualObstacle()
    ep = run(cup, model, r)
    placed = [e for e in r.events if e[1] == "virtual_obstacle"]
    assert len(placed) == r.acts == len(r.points) == len(ep.stalls) >= 1
    for (t, _, d), point in zip(placed, r.points):
        rec = ep.records[t]
        # as strong as the scan at the stall (at least one hit point: a unicycle stopped by
        # the virtual points alone may face away from every wall)
        assert d["weight"] == max(1, len(rec.points))
        np.testing.assert_allclose(d["point"], point)
        offset = APF.step if model == "unicycle" else 0.0
        assert np.hypot(*(point - rec.position)) == pytest.approx(offset, abs=1e-12)
    assert r.summary() == {"virtual_points": len(placed),
                           "virtual_weight": sum(d["weight"] for _, _, d in placed)}
    # eq. 1 at the step after the first placement, with the virtual points, is F_rep
    from lmcore.method.forces import repulsive_force
    t = placed[0][0] + 1
    rec = ep.records[t]
    extra = np.repeat(r.points[:1], r.weights[:1], axis=0)
    expected = repulsive_force(rec.position, np.vstack([rec.points, extra]), APF.eta,
                               LIDAR.range)
    np.testing.assert_allclose(rec.f_rep, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("model", MODELS)
def test_virtual_obstacle_of_one_hit_points_weight_fills_nothing(cup, model):
    # why the default weight is the scan's: the textbook point (weight 1) pushes only within
    # ~17 cm here, and the budget runs out in the cup
    r = VirtualObstacle(VirtualObstacleParams(weight=1))
    ep = run(cup, model, r)
    assert ep.outcome == "stuck" and r.acts == r.params.budget
    assert np.all(np.abs(r.points[:, 0] - 5.0) < 1.0)  # all of them in front of the cup


def test_virtual_obstacle_weight_replicates_the_point(cup):
    r = VirtualObstacle(VirtualObstacleParams(weight=3, offset=0.05))
    r.reset(WorldContext(grid=cup, goal=np.array(GOAL), apf=APF, lidar=LIDAR))
    ep = run(cup, "holonomic")
    assert r.act(ep.records[-1], "stall")
    s = r.steer(0, np.array(START), 0.0, None, None, None)
    assert s.fresh and s.extra_points.shape == (3, 2)
    p = ep.records[-1].position
    np.testing.assert_allclose(s.extra_points[0], p + 0.05 * (np.array(GOAL) - p)
                               / np.hypot(*(np.array(GOAL) - p)))
    assert not r.steer(1, np.array(START), 0.0, None, None, None).fresh


# -- ask a human ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def one_wall():
    # 3 x 3 m, one wall from the left edge to x = 2.0 at y 1.4..1.6; the way from
    # (0.5, 0.5) to (0.5, 2.5) goes round the wall's right end
    grid = rasterize(empty_grid(3.0, 3.0), [Rectangle((0.0, 1.4), (2.0, 1.6))])
    return WorldContext(grid=grid, goal=np.array([0.5, 2.5]), apf=ApfParams(), lidar=Lidar())


def test_simulated_helpers_waypoint_by_hand(one_wall):
    start = np.array([0.5, 0.5])
    # The planner's cells (0.1 m) that hold a wall cell's centre are rows 14-15 (y 1.4-1.6),
    # cols 0-19 (x < 2.0); with radius 0.2 the band covers y 1.2..1.8 below x = 2.0 and
    # reaches x = 2.2 at the wall's height: the path must pass right of x = 2.2.
    h = SimulatedHelper(ahead=1.0, margin=0.0)
    h.reset(one_wall)
    w = h(one_wall, start, 0)
    path = h.last_path
    assert paths.path_length(path) > 4.0  # round the wall's end: much more than 2 m
    assert path[:, 0].max() > 2.2
    # 1 m along, still on the first leg, below the band, towards the wall's end
    np.testing.assert_allclose(w, paths.point_along(path, 1.0))
    assert w[1] < 1.2 and start[0] < w[0] < 2.0
    assert 0.9 <= np.hypot(*(w - start)) <= 1.0 + 1e-12
    # 3 m along lies past the corner, behind the wall as seen from the start: the helper
    # points at the corner instead, the farthest point of the path it can see
    h3 = SimulatedHelper(ahead=3.0, margin=0.0)
    w3 = h3(one_wall, start, 0)
    assert not clear_line(*h3.costs(one_wall), start, paths.point_along(h3.last_path, 3.0))
    assert clear_line(*h3.costs(one_wall), start, w3)
    assert np.hypot(*(w3 - [2.0, 1.4])) < 0.4 and w3[1] < 1.4  # at the wall's end, below it
    # with the default margin the path keeps off the wall: the waypoint is beside its end
    wd = SimulatedHelper(ahead=3.0)(one_wall, start, 0)
    assert wd[0] > 2.2 and 1.2 < wd[1] < 1.8
    # the costs are computed once per episode
    assert h.costs(one_wall) is h.costs(one_wall)


def test_simulated_helper_without_a_path_declines_the_stall():
    # the goal is walled in: no path, the stall is not taken and the episode ends stuck
    box = [Rectangle((3.0, 6.0), (7.0, 6.2)), Rectangle((3.0, 8.0), (7.0, 8.2)),
           Rectangle((3.0, 6.0), (3.2, 8.2)), Rectangle((6.8, 6.0), (7.0, 8.2))]
    grid = rasterize(empty_grid(10.0, 10.0), box)
    r = AskHuman()
    ep = simulate(grid, START, (5.0, 7.1), APF, LIDAR, max_steps=MAX_STEPS, response=r)
    assert ep.outcome == "stuck" and r.acts == 0
    assert kinds(r) == ["stall", "ask", "no_answer"]
    assert r.helper.last_path is None


def test_scripted_helper_answers_in_order():
    h = ScriptedHelper([(1.0, 2.0), (3.0, 4.0)])
    assert h.waits
    np.testing.assert_array_equal(h(None, np.zeros(2), 0), [1.0, 2.0])
    np.testing.assert_array_equal(h(None, np.zeros(2), 1), [3.0, 4.0])
    assert h(None, np.zeros(2), 2) is None
    h.add((5.0, 6.0))
    np.testing.assert_array_equal(h(None, np.zeros(2), 2), [5.0, 6.0])


def test_ask_human_with_a_scripted_helper_holds_drives_and_asks_in_order(cup):
    # first answer: a point inside the cup next to the stall (the vehicle drives there and
    # stalls again), second: out of the cup past its right arm
    first, second = (5.2, 5.0), (7.2, 4.5)
    r = AskHuman(AskHumanParams(delay=7), helper=ScriptedHelper([first, second]))
    ep = run(cup, "holonomic", r)
    asks = [e for e in r.events if e[1] == "ask"]
    answers = [e for e in r.events if e[1] == "waypoint"]
    assert [a[2]["asked"] for a in asks[:2]] == [0, 1]
    np.testing.assert_allclose([a[2]["point"] for a in answers[:2]], [first, second])
    assert all(a[2]["from"] == "helper" for a in answers)
    # holding: from the question to the answer the vehicle stands still for `delay` steps
    p = ep.positions()
    for (ta, _, _), (tw, _, _) in zip(asks, answers):
        assert tw == ta + 7 + 1
        assert np.all(p[ta:tw + 1] == p[ta])
    # the first step towards a waypoint has it as the target: F_att = xi (waypoint - X)
    tw = answers[0][0]
    np.testing.assert_allclose(ep.records[tw].f_att, APF.xi * (np.array(first) - p[tw]))
    reached = [e for e in r.events if e[1] == "reached"]
    assert reached and np.hypot(*(p[reached[0][0]] - first)) <= reach_distance(APF.step)
    assert ep.outcome == "goal"
    assert r.summary()["asks"] == len(asks) and r.summary()["answers"] == len(answers)


def test_ask_human_waits_while_the_scripted_helper_has_no_answer(cup):
    h = ScriptedHelper([])
    r = AskHuman(AskHumanParams(delay=5), helper=h)
    ep = run(cup, "holonomic", r, max_steps=150)
    stall = ep.stalls[0]
    assert ep.outcome == "max_steps" and r.waiting and r.summary()["waiting"]
    assert kinds(r) == ["stall", "ask", "waiting"]
    assert r.events[2][0] == stall + 5 + 1  # the wait begins when the delay is over
    p = ep.positions()
    assert np.all(p[stall:] == p[stall])  # held from the question to the end
    # a person answers: the same episode again, longer, is the same up to the question
    h.add((7.2, 4.5))
    ep2 = run(cup, "holonomic", r, max_steps=MAX_STEPS)
    np.testing.assert_array_equal(ep2.positions()[:stall + 1], p[:stall + 1])
    assert ep2.outcome == "goal" and not r.waiting


def test_ask_human_unicycle_turns_on_the_spot_to_face_the_waypoint(cup):
    behind = (5.3, 3.0)  # below the stalled vehicle, which faces the back wall
    r = AskHuman(AskHumanParams(delay=0), helper=ScriptedHelper([behind]))
    ep = run(cup, "unicycle", r)
    (tw, _, _), = [e for e in r.events if e[1] == "waypoint"][:1]
    p = ep.positions()
    turned = 0
    while np.all(p[tw + turned + 1] == p[tw]):
        turned += 1
    assert turned >= 3  # a half turn at 30 degrees a step, standing
    heading = ep.records[tw + turned].heading
    bearing = math.atan2(behind[1] - p[tw][1], behind[0] - p[tw][0])
    assert abs(math.remainder(heading - bearing, 2 * math.pi)) <= math.radians(30.0)


# -- budgets --------------------------------------------------------------------------------

@pytest.mark.parametrize("make", [
    lambda: RandomWalk(RandomWalkParams(steps=1, budget=1)),
    lambda: VirtualObstacle(VirtualObstacleParams(weight=1, budget=1)),
    lambda: AskHuman(AskHumanParams(budget=1), helper=ScriptedHelper([(5.3, 5.3)])),
])
def test_budget_exhaustion_ends_the_episode_stuck(cup, make):
    r = make()
    ep = run(cup, "holonomic", r)
    assert ep.outcome == "stuck" and r.acts == 1 and len(ep.stalls) == 2
    assert kinds(r)[-1] == "gave_up" and ep.stuck_step == ep.stalls[0]
    assert r.stalled(ep.records[-1], "stall") is False


def test_budget_zero_is_plain_apf(cup):
    plain = run(cup, "holonomic")
    for name in OURS:
        params = spec(name).params(budget=0)
        ep = run(cup, "holonomic", spec(name).make(params))
        assert ep.outcome == "stuck" and ep.stuck_step == plain.stuck_step
        np.testing.assert_array_equal(ep.positions(), plain.positions())
