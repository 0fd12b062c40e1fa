"""Ask a human: halt, ask for a waypoint, drive to it, then the goal.

The paper's reason for predicting a local minimum early is to "ask for help from a human"
before the vehicle is stuck. This response does that. At the trigger's alarm (by default the
hazard predictor's) and at every stall, the vehicle **halts** (``Steer(hold=True)``: it stays
where it is while time passes) and asks a **helper** for a waypoint. When the answer comes the
vehicle drives to the waypoint by the APF itself, the waypoint in place of the goal
(``Steer(target=waypoint)``, the stuck detector fresh on the first step), until it is within
``max(2 Delta, 0.2 m)`` of it; then the goal again (``Steer(fresh=True)`` once, then None). A
stall on the way, or at the waypoint, is acted on like the first one: the vehicle halts and
asks again, as long as the budget lasts.

**The helper** is any callable ``helper(context, position, asked) -> waypoint or None``:
``context`` the episode's :class:`~lmcore.method.simulator.WorldContext`, ``position`` the
vehicle's ``(x, y)`` in metres, ``asked`` the number of the question (0 for the first of the
episode), the answer a point ``(2,)`` in metres or None. Its ``reset(context)``, when it has
one, is called at every episode's start. Its attribute ``waits`` says what None means:

- ``waits = False`` (:class:`SimulatedHelper`): "I know no way". At a stall the response
  declines it (``act`` returns False: the episode ends ``stuck`` there); at an alarm the
  vehicle goes on with the APF as if nothing had been said.
- ``waits = True`` (:class:`ScriptedHelper`): "no answer yet". The vehicle keeps holding and
  the helper is asked the same question again at every later step (event ``"waiting"``, once,
  when the wait begins). An episode that ends while waiting ends ``max_steps``;
  :attr:`AskHuman.waiting` then says so, and a caller that gets a new answer (a person's click
  in the explorer) gives it to the helper and runs the same episode again with a larger
  ``max_steps``: everything before the question is the same, step for step.

**The answer's delay.** The vehicle holds ``delay`` steps after the question before the answer
is used (the time a person takes): it asks at step ``T`` (an alarm's step ``T`` still moves, a
stall's step stands still), holds from ``T + 1`` to ``T + delay``, and drives from
``T + delay + 1``. The helper is called at ``T`` itself (the simulated person looks at once, so
that a stall with no answer is declined at once) and, while it waits, again at each step after
the delay.

**The simulated helper reads the true map.** :class:`SimulatedHelper` stands for a person who
knows the building. It is the one part of lmcore's responses that reads the cells of
``context.grid``, the world itself (every predictor and every other response uses only what
the sensor returned): a person who knows the building sees more than the robot, and a helper
that knows the map is an upper bound on what asking can do, not a robot's own skill. It finds
the shortest path from the vehicle to the goal on the true map
(:func:`lmcore.responses.paths.true_map_costs`, computed once per episode, then
:func:`~lmcore.responses.paths.shortest_path`; cells of ``cell`` metres, never within
``radius`` metres of an obstacle, and a cell ``c`` metres from that band costs
``max(1, margin / c)`` times more, so the path runs down the middle of free space rather than
along the walls, as a person would point: :func:`prefer_clearance`). The waypoint is the point
``ahead`` metres along the path (:func:`~lmcore.responses.paths.point_along`) when the straight
line from the vehicle to it is clear; when the path turns a corner before that, it is the
farthest point of the path the vehicle can drive to in a straight line (:func:`visible_along`:
"go to that corner"). The APF, driving straight at its target, cannot follow a path round a
corner; a waypoint behind a wall would stop it at the wall.

Why these defaults: ``ahead = 10`` m rather than a few metres, because the visibility rule
already stops the waypoint at the first corner, and inside a trap several metres wide (the
bundled ``u_trap`` is 8 m) a 3 m waypoint still lies inside it, by a wall, where the repulsion
stops the vehicle short; ``margin = 0.5`` m because the field keeps the vehicle off the walls,
so a waypoint in the wall's ``radius`` band is one it never reaches.

**A unicycle first faces its waypoint.** A unicycle stalled facing the back of a trap, told to
drive to a point behind it, would turn towards ``F_tot`` and back again as its 180-degree scan
swings over the walls, and never move. So, for each new waypoint, a unicycle first turns on the
spot (``Steer(direction=...)``, by its largest turn a step, no forward move) until it faces the
waypoint within that turn; from there the APF drives. The stuck detector does not look at the
turning steps.

Events: ``(t, "ask", {"why": ..., "position": [x, y], "asked": k})``,
``(t, "waypoint", {"point": [x, y], "from": "helper", "asked": k})`` when the answer is used,
``(t, "no_answer", {"asked": k})``, ``(t, "waiting", {"asked": k})``,
``(t, "reached", {"point": [x, y]})``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.ndimage import distance_transform_edt

from lmcore.method.vehicle import wrap_angle
from lmcore.responses import ResponseSpec, paths
from lmcore.responses.base import ResponseBase, Steer

__all__ = ["SCHEMA", "AskHumanParams", "SimulatedHelper", "ScriptedHelper", "AskHuman",
           "reach_distance", "prefer_clearance", "clear_line", "visible_along", "SPEC"]

#: The JSON Schema of this response's section of a scenario file.
SCHEMA = {
    "description": "Ask a human for a waypoint (the simulated helper knows the true map).",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "delay": {"description": "Steps the vehicle holds before the answer is used.",
                  "type": "integer", "minimum": 0, "maximum": 100000},
        "ahead": {"description": "Metres along the helper's shortest path to the waypoint.",
                  "type": "number", "exclusiveMinimum": 0, "maximum": 1e6},
        "cell": {"description": "The helper's planner cell in metres.",
                 "type": "number", "minimum": 0.01, "maximum": 100},
        "radius": {"description": "Clearance of the helper's path from obstacles, metres.",
                   "type": "number", "minimum": 0, "maximum": 100},
        "margin": {"description": "Metres more the helper's path prefers to keep.",
                   "type": "number", "minimum": 0, "maximum": 100},
        "budget": {"description": "Largest number of questions in one episode.",
                   "type": "integer", "minimum": 0, "maximum": 10000},
    },
}


@dataclass(frozen=True)
class AskHumanParams:
    """Asking a human for a waypoint.

    Parameters
    ----------
    delay : int
        Steps the vehicle holds after a question before the answer is used.
    ahead : float
        The simulated helper's waypoint lies this many metres along its shortest path from
        the vehicle to the goal (the goal itself when the path is shorter), or at the first
        corner of the path, when the straight line to that point is not clear.
    cell : float
        The simulated helper's planner cell in metres.
    radius : float
        The simulated helper's path keeps this many metres from every obstacle cell.
    margin : float
        The simulated helper's path prefers to keep this many metres more (a cell ``c``
        metres from the clearance band costs ``max(1, margin / c)``; 0: the plain shortest
        path).
    budget : int
        Largest number of questions in one episode (alarm and stalls together).
    """

    delay: int = 10
    ahead: float = 10.0
    cell: float = 0.1
    radius: float = 0.2
    margin: float = 0.5
    budget: int = 5


def reach_distance(step: float) -> float:
    """The distance in metres within which a waypoint counts as reached:
    ``max(2 step, 0.2)`` for the APF's step ``step`` (metres)."""
    return max(2.0 * float(step), 0.2)


def prefer_clearance(costs: np.ndarray, cell: float, margin: float) -> np.ndarray:
    """Costs that keep a path off the walls: a passable cell whose centre lies ``c`` metres
    from the nearest impassable cell's centre costs ``max(1, margin / c)`` times its own.

    Parameters
    ----------
    costs : numpy.ndarray, shape (rows, cols)
        Cost per metre (``inf``: impassable), as :func:`lmcore.responses.paths.true_map_costs`.
    cell : float
        Cell side in metres.
    margin : float
        Metres; 0 leaves ``costs`` as they are.

    Returns
    -------
    numpy.ndarray, shape (rows, cols), float64
        A new array (``inf`` where ``costs`` is).
    """
    costs = np.array(costs, dtype=float)
    blocked = ~np.isfinite(costs)
    if margin <= 0 or not blocked.any():
        return costs
    c = distance_transform_edt(~blocked) * cell
    factor = np.maximum(1.0, margin / np.where(blocked, np.inf, c))
    return np.where(blocked, np.inf, costs * factor)


def clear_line(grid, costs: np.ndarray, a, b) -> bool:
    """Whether the straight segment from ``a`` to ``b`` (metres, shape (2,)) crosses only
    finite-cost cells of ``costs`` (shape ``grid.shape``; samples every half cell, ends
    included, points off the grid count as blocked). The cell holding ``a`` itself is not
    looked at (a stalled vehicle may stand in a wall's clearance band)."""
    a = np.asarray(a, dtype=float).reshape(2)
    b = np.asarray(b, dtype=float).reshape(2)
    n = max(1, int(math.ceil(math.hypot(*(b - a)) / (0.5 * grid.cell))))
    pts = a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)
    row, col = grid.index(pts)
    start = (row == row[0]) & (col == col[0])
    row, col = row[~start], col[~start]
    inside = grid.inside(row, col)
    if not inside.all():
        return False
    return bool(np.isfinite(costs[row, col]).all())


def visible_along(grid, costs: np.ndarray, path, ahead: float) -> np.ndarray:
    """The waypoint a person who sees the map points at: the point ``ahead`` metres along
    ``path`` (:func:`lmcore.responses.paths.point_along`) when the straight line from the
    path's first point to it is clear (:func:`clear_line`); else the farthest vertex of the
    path before it to which the line is clear (the corner the path turns round).

    Parameters
    ----------
    grid : PlanGrid
    costs : numpy.ndarray, shape grid.shape
    path : numpy.ndarray, shape (k, 2)
        From the vehicle (first point) to the goal, metres.
    ahead : float
        Metres along the path.

    Returns
    -------
    numpy.ndarray, shape (2,)
        Metres.
    """
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    target = paths.point_along(p, ahead)
    if len(p) < 2 or clear_line(grid, costs, p[0], target):
        return target
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    for i in range(int(np.searchsorted(cum, ahead, side="right")) - 1, 0, -1):
        if clear_line(grid, costs, p[0], p[i]):
            return p[i].copy()
    return p[1].copy()


#: The last map's costs, ``{id(grid): (grid, (cell, radius, margin), (PlanGrid, costs))}``:
#: the many runs of one world in ``lmcore responses`` build them once. The entry holds the
#: grid itself, so its id cannot be reused by another map while it is cached. A map is
#: read-only while an episode runs on it (a new scenario makes a new grid).
_COSTS: dict = {}


class SimulatedHelper:
    """A person who knows the building: a waypoint on the true map's shortest path.

    Reads ``context.grid``, the world itself: the one stated exception to "a response never
    reads the map" (see the module's docstring).

    Parameters
    ----------
    ahead : float
        Metres along the shortest path from the vehicle to the goal.
    cell : float
        Planner cell in metres (:func:`lmcore.responses.paths.true_map_costs`).
    radius : float
        Clearance in metres: the path never comes closer to an obstacle cell.
    margin : float
        The path prefers to keep this many metres more (:func:`prefer_clearance`; 0: the
        plain shortest path).
    """

    waits = False

    def __init__(self, ahead: float = 10.0, cell: float = 0.1, radius: float = 0.2,
                 margin: float = 0.5):
        self.ahead, self.cell, self.radius = float(ahead), float(cell), float(radius)
        self.margin = float(margin)
        self._context = None
        self._costs = None
        self.last_path = None

    def reset(self, context) -> None:
        """Forget the last episode's costs (they are computed at the first question)."""
        self._context, self._costs, self.last_path = context, None, None

    def costs(self, context):
        """``(PlanGrid, costs)`` of the true map, computed once per episode (context):
        :func:`lmcore.responses.paths.true_map_costs`, then :func:`prefer_clearance` with
        ``margin``."""
        if self._costs is None or self._context is not context:
            self._context = context
            key = (self.cell, self.radius, self.margin)
            cached = _COSTS.get(id(context.grid))
            if cached is not None and cached[0] is context.grid and cached[1] == key:
                self._costs = cached[2]  # the same map object again (the benchmark's runs)
            else:
                grid, costs = paths.true_map_costs(context.grid, self.cell, self.radius)
                self._costs = grid, prefer_clearance(costs, grid.cell, self.margin)
                _COSTS.clear()  # one map at a time: a reference to it, never a stale id
                _COSTS[id(context.grid)] = (context.grid, key, self._costs)
        return self._costs

    def __call__(self, context, position, asked: int):
        """The waypoint on the true map's shortest path from ``position`` to the goal:
        ``ahead`` metres along it, or its first corner (:func:`visible_along`); shape (2,) in
        metres, None when there is no path. The path is kept in ``last_path``."""
        grid, costs = self.costs(context)
        path = paths.shortest_path(grid, costs, position, context.goal)
        self.last_path = path
        if path is None:
            return None
        return visible_along(grid, costs, path, self.ahead)


class ScriptedHelper:
    """Answers the ``k``-th question with the ``k``-th of its waypoints (a person clicking in
    the explorer, or a test); with none left it has no answer yet (``waits``: the vehicle
    holds and asks again each step).

    Parameters
    ----------
    waypoints : sequence of array_like, shape (2,)
        The answers in metres, in order; :meth:`add` appends one.
    """

    waits = True

    def __init__(self, waypoints=()):
        self.waypoints = [np.asarray(w, dtype=float).reshape(2) for w in waypoints]

    def add(self, waypoint) -> None:
        """Append an answer (metres, shape (2,))."""
        self.waypoints.append(np.asarray(waypoint, dtype=float).reshape(2))

    def __call__(self, context, position, asked: int):
        """The ``asked``-th waypoint (a copy), or None when there are not that many."""
        return self.waypoints[asked].copy() if asked < len(self.waypoints) else None


class AskHuman(ResponseBase):
    """Halt, ask the helper, drive to its waypoint, then the goal (see the module's
    docstring).

    Parameters
    ----------
    params : AskHumanParams
    helper : callable, optional
        ``helper(context, position, asked) -> waypoint (2,) or None``; default a
        :class:`SimulatedHelper` built from ``params``.

    Attributes
    ----------
    state : str
        ``"apf"``, ``"holding"`` (waiting out the delay), ``"waiting"`` (no answer yet),
        ``"driving"`` (to the waypoint).
    waypoint : numpy.ndarray or None
        The waypoint being driven to, metres.
    """

    name = "ask_human"

    def __init__(self, params: AskHumanParams = AskHumanParams(), helper=None):
        super().__init__(params)
        self.helper = (SimulatedHelper(params.ahead, params.cell, params.radius, params.margin)
                       if helper is None else helper)
        self._clear()

    def _clear(self) -> None:
        self.state = "apf"
        self.waypoint = None
        self.answer = None
        self.asked = 0
        self.answered = 0
        self.hold_steps = 0
        self.asked_at = None
        self.position = None
        self._first_drive = False
        self._facing = False

    def reset(self, context) -> None:
        """Start an episode: no question asked; the helper reset too (when it can be)."""
        super().reset(context)
        self._clear()
        reset = getattr(self.helper, "reset", None)
        if callable(reset):
            reset(context)

    @property
    def waiting(self) -> bool:
        """Whether the vehicle is holding for an answer the helper has not given yet."""
        return self.state == "waiting"

    def act(self, record, why: str) -> bool:
        """Ask the helper from ``record.position``; False (not taken) when a helper that does
        not wait has no answer."""
        if why == "alarm" and self.state != "apf":
            return False  # a question is already out (a stall came first)
        k = self.asked
        position = np.asarray(record.position, dtype=float)
        self.events.append((record.t, "ask", {"why": why, "position": [float(v) for v in position],
                                              "asked": k}))
        answer = self.helper(self.context, position, k)
        if answer is None and not getattr(self.helper, "waits", False):
            self.events.append((record.t, "no_answer", {"asked": k}))
            return False  # nothing known: at a stall the episode ends, at an alarm APF goes on
        self.asked += 1
        self.asked_at, self.position = record.t, position
        self.answer = None if answer is None else np.asarray(answer, dtype=float).reshape(2)
        self.waypoint = None
        self.state = "holding"
        return True

    def steer(self, t, position, heading, angles, ranges, points):
        """Hold while asking, drive to the waypoint, then back to the goal."""
        p = np.asarray(position, dtype=float)
        if self.state == "holding":
            if t - self.asked_at <= self.params.delay:
                self.hold_steps += 1
                return Steer(hold=True)
            if self.answer is not None:
                return self._start_driving(t, self.answer, p, heading)
            self.state = "waiting"
            self.events.append((t, "waiting", {"asked": self.asked - 1}))
        if self.state == "waiting":
            answer = self.helper(self.context, self.position, self.asked - 1)
            if answer is None:
                self.hold_steps += 1
                return Steer(hold=True)
            return self._start_driving(t, answer, p, heading)
        if self.state == "driving":
            return self._drive(t, p, heading)
        return None

    def _start_driving(self, t, waypoint, position, heading) -> Steer:
        self.waypoint = np.asarray(waypoint, dtype=float).reshape(2)
        self.answered += 1
        self.events.append((t, "waypoint", {"point": [float(v) for v in self.waypoint],
                                            "from": "helper", "asked": self.asked - 1}))
        self.state, self._first_drive, self._facing = "driving", True, True
        return self._drive(t, position, heading)

    def _drive(self, t, position, heading) -> Steer:
        """Towards the waypoint (fresh on the first step), or the goal once it is reached; a
        unicycle facing away first turns on the spot."""
        if math.hypot(*(position - self.waypoint)) <= reach_distance(self.context.apf.step):
            self.events.append((t, "reached", {"point": [float(v) for v in self.waypoint]}))
            self.state, self.waypoint = "apf", None
            return Steer(fresh=True)  # the goal again: the stuck detector starts afresh
        turn = self._turn(position, heading)
        if turn is not None:
            return Steer(direction=turn)
        fresh, self._first_drive = self._first_drive, False
        return Steer(target=(float(self.waypoint[0]), float(self.waypoint[1])), fresh=fresh)

    def _turn(self, position, heading) -> float | None:
        """While a unicycle starts for a new waypoint and its heading is more than its
        largest turn off the waypoint's bearing: a direction that turns it towards the
        waypoint on the spot (by its largest turn, no forward move); else None (and no more
        turning for this waypoint: from here on the APF drives)."""
        v = self.context.vehicle
        max_turn = math.radians(v.max_turn_deg)
        if not self._facing or v.model != "unicycle" or max_turn >= math.pi / 2:
            self._facing = False
            return None
        d = self.waypoint - position
        error = wrap_angle(math.atan2(d[1], d[0]) - heading)
        if abs(error) <= max_turn:
            self._facing = False
            return None
        # |error - omega| >= 90 deg with omega = max_turn: the unicycle turns by max_turn and
        # its speed Delta max(0, cos(error - omega)) is 0
        swing = max(abs(error), math.pi / 2 + max_turn + 1e-6)
        return heading + math.copysign(swing, error)

    def summary(self) -> dict:
        """``{"asks": questions, "answers": waypoints used, "hold_steps": steps held,
        "waiting": whether it ended waiting}``."""
        return {"asks": self.asked, "answers": self.answered, "hold_steps": self.hold_steps,
                "waiting": self.waiting}


def _make(params: AskHumanParams) -> AskHuman:
    return AskHuman(params)


SPEC = ResponseSpec("ask_human", "Ask a human", "#1f77b4", AskHumanParams, SCHEMA, _make,
                    trigger="hazard")
