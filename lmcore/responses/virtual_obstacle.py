"""Virtual obstacle at the stall: the classic local-minimum fix.

A local minimum of the APF is a place where the attraction of the goal and the repulsion of
the obstacles cancel. The **virtual obstacle** fix (Park and Lee, "A new technique to escape
local minimum in artificial potential field based path planning", *KSME Int. J.* 17(12), 2003,
and many after them) changes the field there: when the vehicle is stuck, it pretends there is
an obstacle at the spot where it stalled. The spot's potential rises, the minimum is no longer
a minimum, and the vehicle is pushed out of it. The virtual obstacle is remembered for the
rest of the episode, so the vehicle never settles there again; if the push only carries it
to a neighbouring minimum, it stalls again and a second virtual obstacle is put there, and so
on: the trap's potential well is *filled* until the field leads round the obstacle.

**What this module does.** At ``act`` (a stall, or the trigger's alarm when one is given) it
places one virtual point where the vehicle stalled (``record.position``, see ``offset``), and
from the next step on every step's :class:`~lmcore.method.simulator.Steer` adds all the points
placed so far to ``S(t)`` (``extra_points``) for ``F_rep`` of eq. 1; the step after a placement
is also ``fresh`` (the stuck detector forgets the stall). Predictors never see the virtual
points: they are in the force only. (One point, not a ring or a cluster round the stall: the
vehicle stands at the centre, where the pushes of a ring cancel.)

**How strong is one point?** Eq. 1 sums over points: a virtual point counts like one LiDAR hit
point, ``eta (1/d - 1/rho0) / d^2`` with the same ``eta``, and the wall that stopped the vehicle
is a hundred hit points or more. One point of the hit points' weight pushes only where
``eta / d^2`` beats the attraction ``xi |X_g - X|`` (in the tests' cup, ``eta = 0.1`` with the
goal 3.6 m away: within 17 cm): the vehicle steps off, stalls again next to it, and ten stalls
fill nothing (``weight = 1``, the textbook point, does just that in the tests' cup). So each
virtual point is replicated ``weight`` times in ``extra_points``; by default (``weight =
None``) as many times as the scan at the stall had hit points: the virtual obstacle is **as
strong as the obstacle that stopped the vehicle**. At the stall that obstacle's repulsion
balances the attraction from its distance ``d_w``, so a point of the same total weight
balances it from about the same distance: it fills the pocket between the vehicle and the
wall, and the next stall, if any, is outside it.

**Where exactly?** At the stall position for a holonomic vehicle (``offset = None`` -> 0): eq. 2
always moves it ``Delta``, so it steps off the point at once and is pushed on along the way it
left. A unicycle stalls by turning back and forth on the spot; a point under it would never
push (eq. 1 skips a point at ``d = 0``), so for it the point goes one step ``Delta`` towards the
goal (``offset = None`` -> ``Delta``): just ahead, where eq. 1 kept trying to take it. A number
``offset`` places the point that many metres from the stall position towards the goal for
either model.

**Its limits.** A virtual point pushes away from itself: in an exactly symmetric trap, met head
on, the push is along the axis and the vehicle retreats and comes back along it, and a row of
points grows towards the start without ever leading round the trap; so does a holonomic
vehicle whose stalls all fall on one line. The random walk (:mod:`lmcore.responses.random_walk`)
breaks such a symmetry; a virtual obstacle does not.

Only the robot's own positions and scans are read, never the map. Events:
``(t, "virtual_obstacle", {"point": [x, y], "weight": k})``, one per placement.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from lmcore.responses import ResponseSpec
from lmcore.responses.base import ResponseBase, Steer

__all__ = ["SCHEMA", "VirtualObstacleParams", "VirtualObstacle", "placed_point", "SPEC"]

#: The JSON Schema of this response's section of a scenario file.
SCHEMA = {
    "description": "Virtual obstacle points where the vehicle stalled (Park and Lee 2003).",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "weight": {"description": "How many hit points one virtual point counts as; null: "
                                  "as many as the scan at the stall had.",
                   "type": ["integer", "null"], "minimum": 1, "maximum": 100000},
        "offset": {"description": "Metres from the stall position towards the goal; null: 0 "
                                  "for a holonomic vehicle, one step for a unicycle.",
                   "type": ["number", "null"], "minimum": 0, "maximum": 1e6},
        "budget": {"description": "Largest number of placements in one episode.",
                   "type": "integer", "minimum": 0, "maximum": 10000},
    },
}


@dataclass(frozen=True)
class VirtualObstacleParams:
    """A virtual obstacle point at each stall.

    Parameters
    ----------
    weight : int or None
        Each virtual point counts as this many hit points of eq. 1 (it is replicated this
        many times in ``extra_points``); None: as many as the scan at the stall returned
        (at least 1).
    offset : float or None
        Metres from the stall position towards the goal; None: 0 for a holonomic vehicle,
        one step ``Delta`` for a unicycle (see the module's docstring).
    budget : int
        Largest number of placements in one episode (alarm and stalls together).
    """

    weight: int | None = None
    offset: float | None = None
    budget: int = 10


def placed_point(position, goal, offset: float) -> np.ndarray:
    """Where one virtual point goes.

    Parameters
    ----------
    position : array_like, shape (2,)
        Where the vehicle stalled, metres.
    goal : array_like, shape (2,)
        The goal, metres.
    offset : float
        Metres from ``position`` towards ``goal`` (``position`` itself at the goal).

    Returns
    -------
    numpy.ndarray, shape (2,)
        The point in metres.
    """
    p = np.asarray(position, dtype=float).reshape(2)
    g = np.asarray(goal, dtype=float).reshape(2) - p
    n = math.hypot(g[0], g[1])
    if offset == 0 or n == 0.0:
        return p.copy()
    return p + offset * g / n


class VirtualObstacle(ResponseBase):
    """Virtual repulsive points where the vehicle stalled (see the module's docstring).

    Parameters
    ----------
    params : VirtualObstacleParams
    """

    name = "virtual_obstacle"

    def __init__(self, params: VirtualObstacleParams = VirtualObstacleParams()):
        super().__init__(params)
        self.points = np.zeros((0, 2))
        self.weights = np.zeros(0, dtype=np.int64)
        self._extra = None
        self._fresh = False

    def reset(self, context) -> None:
        """Start an episode without virtual points."""
        super().reset(context)
        self.points = np.zeros((0, 2))
        self.weights = np.zeros(0, dtype=np.int64)
        self._extra = None
        self._fresh = False

    def act(self, record, why: str) -> bool:
        """Place this stall's point (kept for the episode); always taken."""
        offset = self.params.offset
        if offset is None:
            c = self.context
            offset = float(c.apf.step) if c.vehicle.model == "unicycle" else 0.0
        point = placed_point(record.position, self.goal, offset)
        w = self.params.weight
        w = max(1, len(record.points)) if w is None else int(w)
        self.events.append((record.t, "virtual_obstacle",
                            {"point": [float(point[0]), float(point[1])], "weight": w,
                             "why": why}))
        self.points = np.vstack([self.points, point.reshape(1, 2)])
        self.weights = np.append(self.weights, w)
        self._extra = np.repeat(self.points, self.weights, axis=0)
        self._fresh = True
        return True

    def steer(self, t, position, heading, angles, ranges, points):
        """The virtual points in ``extra_points`` (None before the first placement)."""
        if self._extra is None:
            return None
        fresh, self._fresh = self._fresh, False
        return Steer(extra_points=self._extra, fresh=fresh)

    def summary(self) -> dict:
        """``{"virtual_points": points placed, "virtual_weight": hit points they count as}``."""
        return {"virtual_points": int(len(self.points)),
                "virtual_weight": int(self.weights.sum())}


SPEC = ResponseSpec("virtual_obstacle", "Virtual obstacle at the stall", "#ff9896",
                    VirtualObstacleParams, SCHEMA, VirtualObstacle, trigger=None)
