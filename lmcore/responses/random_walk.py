"""Random walk after the stall: the paper's assumption, Barraquand and Latombe's escape.

The paper says what happens once the vehicle is stuck: it "moves randomly" until it is out.
That is the escape of Barraquand and Latombe's randomized path planner (*Int. J. Robotics
Research* 10(6), 1991): when gradient descent on the potential stops in a local minimum, a
random walk of some length shakes the robot out of the minimum's basin, and the descent starts
again from wherever the walk ended. If the walk was too short the descent slides back into the
same minimum, the stuck detector fires again, and a new walk starts.

**What this module does.** At ``act`` (a stall, or the trigger's alarm when one is given) the
response starts a walk of ``steps`` moves; the ``k``-th walk of an episode (``k = 0, 1, ...``)
is ``steps * growth**k`` moves long, so a basin larger than the first walk's reach is left by a
later, longer one (``growth = 1``: every walk the same length). A walk is a chain of straight
**runs**: a direction drawn uniformly from ``[-pi, pi)`` is held for ``run`` steps (a walk of
single-step moves would shuffle on the spot: its reach grows only as ``sqrt(n) Delta``), then a
new one is drawn. Each move goes through ``Steer(direction=...)``, so the vehicle model makes
it (the unicycle turns towards the direction first) and the stuck detector does not look at
it. After the walk comes one ``Steer(fresh=True)`` (the detector forgets the walk) and then
None: the APF again.

**Never into what the scan shows close.** Before each move the response predicts the move the
vehicle model will make for the direction (:func:`lmcore.method.vehicle.vehicle_step`) and
looks up the current scan's ray nearest in angle to the move (``ranges`` over ``angles``). The
move is *safe* when it is no move at all (a unicycle turning on the spot, which it does while
the direction is more than 90 degrees off its heading), or when that ray lies inside the field
of view and its range exceeds ``clearance`` steps ``Delta`` (``context.apf.step``). A direction
outside the field of view is *unknown* and not safe for a move: the robot has not looked there.
So a holonomic vehicle, whose moves go straight along the direction, walks inside its field of
view (which turns with every move); a unicycle is free to draw any direction, since a direction
behind it only turns it on the spot, towards where it can look. When the held direction stops
being safe, a new one is drawn (up to ``tries`` draws from the episode's generator); when no draw
is safe, the unicycle turns on the spot (the direction opposite its heading), and the holonomic
vehicle takes the ray of the scan with the longest range if that one is clear, else steps back
along its last move (the segment it has just crossed), else holds.

**Deterministic.** The generator is ``numpy.random.default_rng(seed)``, created afresh at every
``reset``: the same episode with the same seed walks the same walk.

**The arena's edge.** A walk must not leave the map's rectangle either (the simulator ends
such an episode ``out_of_bounds``, and outside the map the scan sees nothing): a move that
ends within ``clearance`` steps of the edge of ``context.grid.extent`` and closer to it than
the vehicle is now is not safe. The rectangle is the arena the robot is told it drives in (a
geofence), not what is in it: no obstacle of the map is read.

Only the scan, the robot's own state, the episode's parameters and the arena's rectangle are
read, never the map's cells.
Events: ``(t, "walk", {"steps": n, "walk": k})`` when a walk starts, ``(t, "walk_end", {})``
when it is over.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from lmcore.method.vehicle import vehicle_step
from lmcore.responses import ResponseSpec
from lmcore.responses.base import ResponseBase, Steer

__all__ = ["SCHEMA", "RandomWalkParams", "RandomWalk", "nearest_ray_range", "SPEC"]

_TAU = 2.0 * math.pi

#: The JSON Schema of this response's section of a scenario file.
SCHEMA = {
    "description": "Random walk after the stall (Barraquand and Latombe's escape).",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "steps": {"description": "Moves of the first walk.",
                  "type": "integer", "minimum": 1, "maximum": 100000},
        "seed": {"description": "Seed of the episode's random generator.",
                 "type": "integer", "minimum": 0, "maximum": 4294967295},
        "budget": {"description": "Largest number of walks in one episode.",
                   "type": "integer", "minimum": 0, "maximum": 10000},
        "run": {"description": "Steps one random direction is held.",
                "type": "integer", "minimum": 1, "maximum": 100000},
        "growth": {"description": "Each walk is this many times longer than the last.",
                   "type": "number", "minimum": 1, "maximum": 10},
        "clearance": {"description": "A move needs a scan range above this many steps.",
                      "type": "number", "minimum": 1, "maximum": 1000},
        "tries": {"description": "Directions drawn before the fallback.",
                  "type": "integer", "minimum": 1, "maximum": 1000},
    },
}


@dataclass(frozen=True)
class RandomWalkParams:
    """The random walk after a stall.

    Parameters
    ----------
    steps : int
        Moves of the first walk of an episode (each ``Delta`` metres at most).
    seed : int
        Seed of ``numpy.random.default_rng``, created at every ``reset``.
    budget : int
        Largest number of walks in one episode (alarm and stalls together).
    run : int
        Steps a drawn direction is held before a new one is drawn.
    growth : float
        The ``k``-th walk (from 0) has ``round(steps * growth**k)`` moves (>= 1).
    clearance : float
        A move is safe when the scan's ray nearest to it has a range above
        ``clearance * Delta`` metres.
    tries : int
        Directions drawn for one move before the fallback.
    """

    steps: int = 30
    seed: int = 0
    budget: int = 10
    run: int = 5
    growth: float = 2.0
    clearance: float = 3.0
    tries: int = 20


def nearest_ray_range(angles: np.ndarray, ranges: np.ndarray, direction: float,
                      fov_deg: float) -> float:
    """The scan's range along ``direction``: the range of the ray nearest to it in angle, or
    ``nan`` when ``direction`` is outside the field of view (nothing known there).

    Parameters
    ----------
    angles : numpy.ndarray, shape (n_rays,)
        World-frame ray angles in radians.
    ranges : numpy.ndarray, shape (n_rays,)
        Their ranges in metres (``inf``: no return).
    direction : float
        World-frame direction in radians.
    fov_deg : float
        The sensor's field of view in degrees; a direction more than half a ray spacing
        outside the outermost rays is outside it (never for 360 degrees).

    Returns
    -------
    float
        Metres, ``inf`` for no return, ``nan`` outside the field of view or for an empty scan.
    """
    angles = np.asarray(angles, dtype=float)
    n = angles.size
    if n == 0:
        return math.nan
    off = np.abs(np.remainder(angles - direction + math.pi, _TAU) - math.pi)
    nearest = int(np.argmin(off))
    if fov_deg < 360.0:
        half = 0.0 if n < 2 else math.radians(fov_deg) / (n - 1) / 2.0
        if off[nearest] > half + 1e-12:
            return math.nan
    return float(np.asarray(ranges, dtype=float)[nearest])


def _inset(extent, x: float, y: float) -> float:
    """Distance in metres from ``(x, y)`` to the nearest edge of the rectangle
    ``extent = (xmin, xmax, ymin, ymax)`` (negative outside)."""
    xmin, xmax, ymin, ymax = extent
    return min(x - xmin, xmax - x, y - ymin, ymax - y)


class RandomWalk(ResponseBase):
    """Seeded random walks after a stall (see the module's docstring).

    Parameters
    ----------
    params : RandomWalkParams
    """

    name = "random_walk"

    def __init__(self, params: RandomWalkParams = RandomWalkParams()):
        super().__init__(params)
        self.rng = None
        self._clear()

    def _clear(self) -> None:
        """No walk yet, none under way."""
        self.walks = 0
        self.walk_steps = 0
        self.left = 0
        self.end_pending = False
        self.direction = None
        self.run_left = 0
        self.first = None
        self.moved = False

    def reset(self, context) -> None:
        """Start an episode: a fresh generator from ``params.seed``, no walk."""
        super().reset(context)
        self.rng = np.random.default_rng(self.params.seed)
        self._clear()

    def act(self, record, why: str) -> bool:
        """Start a walk from the next step; always taken (the budget is the base's)."""
        n = max(1, int(round(self.params.steps * self.params.growth ** self.walks)))
        self.events.append((record.t, "walk", {"steps": n, "walk": self.walks, "why": why}))
        self.walks += 1
        self.left = n
        self.end_pending = False
        self.direction = None
        self.run_left = 0
        return True

    def steer(self, t, position, heading, angles, ranges, points):
        """A random move while a walk lasts, ``Steer(fresh=True)`` once after it, then
        None."""
        self._note(position)
        if self.left > 0:
            self.left -= 1
            self.walk_steps += 1
            if self.left == 0:
                self.end_pending = True
            return self._move(position, heading, angles, ranges)
        if self.end_pending:
            self.end_pending = False
            self.events.append((t, "walk_end", {}))
            return Steer(fresh=True)
        return None

    # -- one move -------------------------------------------------------------------------

    def _note(self, position) -> None:
        """Remember whether the vehicle has moved this episode (then a holonomic heading is
        the direction of its last move)."""
        if self.first is None:
            self.first = (float(position[0]), float(position[1]))
        elif not self.moved and (float(position[0]), float(position[1])) != self.first:
            self.moved = True

    def _safe(self, direction, position, heading, angles, ranges) -> bool:
        """Whether the move the vehicle model makes for ``direction`` stays clear of what
        the scan shows (a move of length zero is safe; an unseen one is not)."""
        c = self.context
        model, delta = c.vehicle.model, float(c.apf.step)
        x, y = float(position[0]), float(position[1])
        nx, ny, _ = vehicle_step(model, x, y, float(heading), math.cos(direction),
                                 math.sin(direction), delta, math.radians(c.vehicle.max_turn_deg))
        if math.hypot(nx - x, ny - y) < 1e-12:
            return True  # turning on the spot
        clear = self.params.clearance * delta
        inset = _inset(c.grid.extent, nx, ny)
        if inset <= clear and inset < _inset(c.grid.extent, x, y):
            return False  # towards the arena's edge (the geofence)
        r = nearest_ray_range(angles, ranges, math.atan2(ny - y, nx - x), c.lidar.fov_deg)
        return r == r and r > clear  # nan (unseen) is not safe

    def _move(self, position, heading, angles, ranges) -> Steer:
        if (self.direction is not None and self.run_left > 0
                and self._safe(self.direction, position, heading, angles, ranges)):
            self.run_left -= 1
            return Steer(direction=self.direction)
        for _ in range(self.params.tries):
            d = float(self.rng.uniform(-math.pi, math.pi))
            if self._safe(d, position, heading, angles, ranges):
                self.direction, self.run_left = d, self.params.run - 1
                return Steer(direction=d)
        self.direction, self.run_left = None, 0
        return self._fallback(position, heading, angles, ranges)

    def _fallback(self, position, heading, angles, ranges) -> Steer:
        """No draw was safe: turn on the spot (unicycle), the longest clear ray, back along
        the last move, or hold."""
        if self.context.vehicle.model == "unicycle":
            back = heading + math.pi
            if self._safe(back, position, heading, angles, ranges):
                return Steer(direction=back)
        r = np.asarray(ranges, dtype=float)
        if r.size:
            i = int(np.argmax(np.where(np.isfinite(r), r, np.finfo(float).max)))
            if self._safe(float(angles[i]), position, heading, angles, ranges):
                return Steer(direction=float(angles[i]))
        if self.context.vehicle.model == "holonomic" and self.moved:
            # the holonomic heading is the direction of the last move: back along it is the
            # segment just crossed (the simulator's sweep found it free)
            return Steer(direction=heading + math.pi)
        return Steer(hold=True)

    def summary(self) -> dict:
        """``{"walks": number of walks, "walk_steps": steps spent walking}``."""
        return {"walks": self.walks, "walk_steps": self.walk_steps}


SPEC = ResponseSpec("random_walk", "Random walk after the stall", "#d62728", RandomWalkParams,
                    SCHEMA, RandomWalk, trigger=None)
