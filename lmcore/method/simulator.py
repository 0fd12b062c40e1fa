"""The APF episode: sense, compute forces, let the predictors observe, move (method.md sections 1-4).

One time step ``t`` of :func:`simulate`:

1. goal test: the episode ends with ``goal`` when ``|X(t) - X_g|`` is at most the goal
   tolerance (``vehicle.goal_tolerance``, by default one step ``Delta``);
2. sense: a LiDAR scan from ``X(t)`` with heading ``psi_t`` gives the hit points ``S(t)``;
3. forces: ``F_att``, ``F_rep``, ``F_tot`` (eq. 1, :mod:`lmcore.method.forces`);
4. the predictors observe the step (they never steer);
5. ground truth: the episode is ``stuck`` when ``F_tot(t) = 0`` (Definition 1), when the
   heading reverses (angle between ``F_tot(t)`` and ``F_tot(t-1)`` above 150 deg) or when
   progress stalls (net displacement over the last ``W`` steps under ``W * Delta / 5``);
6. move by the vehicle model (:mod:`lmcore.method.vehicle`): eq. 2's holonomic step
   ``X(t+1) = X(t) + Delta * F_tot / |F_tot|``, or the unicycle's bounded turn and forward
   step; the episode ends with ``out_of_bounds`` when ``X(t+1)`` leaves the map and with
   ``collision`` when the segment ``X(t) -> X(t+1)`` crosses an occupied cell (the whole
   swept segment is tested, not only its end, so no step jumps over a thin wall). After
   ``max_steps`` moves it ends with ``max_steps``.

With a **response** (:mod:`lmcore.responses`: what the vehicle does about a trap) the loop
closes: at each step, after sensing, the response may move the attraction to a sub-goal
(``X_g`` of eq. 1 replaced by ``Steer.target``), add virtual obstacle points to ``S(t)`` for
``F_rep``, command the move's direction itself (a random move) or hold the vehicle still
(waiting for a human). The trigger predictor's first alarm is passed to it
(``Response.alarm``, acted on from the next step), and so is every stall of the stuck
detector (``Response.stalled``): when the response takes it, the vehicle stops for that step,
the stall is kept in ``Episode.stalls`` and the episode goes on; when it declines (its budget
is spent), the episode ends ``stuck`` as without a response. The goal test is always against
the true goal. Without a response the loop is the one above, to the bit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
import math
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from lmcore.config import ApfParams, Lidar, StuckParams, VehicleParams
from lmcore.fastpath import Warmup
from lmcore.method.forces import as_points, repulsive_force_xy, repulsive_force
from lmcore.method.sensor import Scanner
from lmcore.method.vehicle import vehicle_step

if TYPE_CHECKING:  # pragma: no cover
    from lmcore.method.world import OccupancyGrid

__all__ = [
    "OUTCOMES",
    "StepRecord",
    "Alarm",
    "WorldContext",
    "Predictor",
    "Steer",
    "Response",
    "Episode",
    "simulate",
]

#: Every outcome an episode can end with; ``halted`` only with ``halt_on``.
OUTCOMES = ("goal", "stuck", "collision", "out_of_bounds", "max_steps", "halted")


#: The simulator's F_rep: ~15 us a step in NumPy, ~1 us compiled, ~0.15 s to compile.
_FORCES_WARMUP = Warmup(500)


@dataclass
class StepRecord:
    """Everything the robot sensed and computed at one time step.

    Attributes
    ----------
    t : int
        Time step index (0 at the start position).
    position : numpy.ndarray, shape (2,)
        ``X(t)`` in metres.
    heading : float
        ``psi_t`` in radians: the direction of the last move (towards the goal at t = 0).
    angles : numpy.ndarray, shape (n_rays,)
        World-frame ray angles in radians.
    ranges : numpy.ndarray, shape (n_rays,)
        Ray ranges in metres, ``inf`` for no return within ``rho0``.
    points : numpy.ndarray, shape (k, 2)
        Hit points ``S(t)`` in metres.
    f_att, f_rep, f_tot : numpy.ndarray, shape (2,)
        The forces of eq. 1.
    """

    t: int
    position: np.ndarray
    heading: float
    angles: np.ndarray
    ranges: np.ndarray
    points: np.ndarray
    f_att: np.ndarray
    f_rep: np.ndarray
    f_tot: np.ndarray


@dataclass
class Alarm:
    """A predictor's announcement that the robot is heading into a local minimum.

    Attributes
    ----------
    step : int
        Time step at which the predictor fired.
    belief : float or None
        ``bel_LM`` at the alarm (Bayesian predictor only).
    x_lm : numpy.ndarray or None, shape (2,)
        Predicted local minimum in metres (Bayesian predictor only).
    steps_remaining : int or None
        ``ceil(|X_lm - X(t)| / Delta)`` (Bayesian predictor only).
    message : str
        A sentence for people.
    """

    step: int
    belief: float | None = None
    x_lm: np.ndarray | None = None
    steps_remaining: int | None = None
    message: str = ""

    def to_json(self) -> dict:
        """The contract's ``predictions.<method>`` object (plain floats and lists)."""
        return {
            "step": int(self.step),
            "belief": None if self.belief is None else float(self.belief),
            "x_lm": None if self.x_lm is None else [float(v) for v in self.x_lm],
            "steps_remaining": None if self.steps_remaining is None else int(self.steps_remaining),
        }


@dataclass(frozen=True)
class WorldContext:
    """The episode's world, as the simulator holds it: the map, the goal and the parameters
    of the field and sensor.

    A predictor may read the goal and the parameters (``apf``, ``lidar``, ``stuck``,
    ``vehicle``); the map (``grid``, ``scanner``) is the simulator's. It holds what the sensor
    never returned (obstacles between the rays, behind the robot, past the range), so a
    predictor that read it would see more than the robot: every registered predictor is
    checked for that (tests/test_leakage.py). ``stuck`` and ``vehicle`` are the episode's
    stuck detector and motion model (parameters, not map knowledge), for a predictor that
    rolls the robot's own controller forward (:mod:`lmcore.predictors.lookahead`); their
    defaults are those of :class:`~lmcore.config.StuckParams` and
    :class:`~lmcore.config.VehicleParams`, and :func:`simulate` sets the episode's."""

    grid: "OccupancyGrid"
    goal: np.ndarray
    apf: ApfParams
    lidar: Lidar
    stuck: StuckParams = StuckParams()
    vehicle: VehicleParams = VehicleParams()

    @cached_property
    def scanner(self) -> Scanner:
        """The robot's LiDAR on this map (:class:`lmcore.method.sensor.Scanner`), built on
        first use for the episode: the simulator scans with it and checks each move with
        ``scanner.cast(x, y, angle, max_range)``."""
        return Scanner(self.grid, self.lidar)


@runtime_checkable
class Predictor(Protocol):
    """The interface every local-minimum predictor implements.

    A predictor is reset once per episode with the :class:`WorldContext`, then sees every
    :class:`StepRecord` in order. It keeps its first alarm in ``alarm`` and its own per-step
    records in ``records``.
    """

    name: str
    alarm: Alarm | None
    records: list

    def reset(self, context: WorldContext) -> None: ...

    def observe(self, record: StepRecord) -> Alarm | None: ...


@dataclass(frozen=True)
class Steer:
    """What a response asks of one step (:class:`Response`); every field's default leaves the
    step to eq. 1 and the vehicle model.

    Attributes
    ----------
    target : tuple of float or None
        ``(x, y)`` in metres that replaces ``X_g`` in ``F_att = xi (X_g - X)`` for this step
        (a sub-goal of a plan, a human's waypoint); None: the goal.
    extra_points : numpy.ndarray or None, shape (m, 2)
        Virtual obstacle points in metres, added to ``S(t)`` for ``F_rep`` only (predictors
        see the sensor's points, not these).
    direction : float or None
        The move's direction in radians, in place of ``F_tot``'s (a random move): the vehicle
        model steps along it (the unicycle turns towards it first). The stuck detector does
        not look at such a step.
    hold : bool
        Stay in place this step (time passes; the stuck detector does not look).
    fresh : bool
        The stuck detector starts afresh at this step (its window and its last force are
        forgotten): after an escape, or when the target jumps to a new sub-goal.
    """

    target: tuple | None = None
    extra_points: np.ndarray | None = None
    direction: float | None = None
    hold: bool = False
    fresh: bool = False


@runtime_checkable
class Response(Protocol):
    """What the vehicle does about a trap: one of :mod:`lmcore.responses`.

    Reset once per episode with the :class:`WorldContext`; like a predictor it must use only
    what the sensor returned, the robot's own state and the goal, never the cells of
    ``context.grid``. Two stated exceptions: the map's outer rectangle
    (``context.grid.extent``, the arena the robot is told it drives in) may be read, and a
    simulated helper that stands for a person who knows the building reads the map itself
    (:mod:`lmcore.responses.ask_human`). Each step :func:`simulate` calls ``steer`` after
    sensing, then ``alarm`` once when the trigger predictor first fires, and ``stalled``
    when the stuck detector fires. ``events`` keeps what it did, as
    ``(t, kind, detail)`` tuples for drawing and ``--json``.
    """

    name: str
    events: list

    def reset(self, context: WorldContext) -> None: ...

    def steer(self, t: int, position: np.ndarray, heading: float, angles: np.ndarray,
              ranges: np.ndarray, points: np.ndarray) -> Steer | None: ...

    def alarm(self, record: StepRecord, alarm: Alarm) -> None: ...

    def stalled(self, record: StepRecord, reason: str) -> bool: ...


@dataclass
class Episode:
    """The result of one simulated episode.

    Attributes
    ----------
    outcome : str
        One of :data:`OUTCOMES`.
    steps : int
        Index of the last time step simulated (the stuck step when stuck).
    stuck_step : int or None
        First step at which the ground-truth detector declared the robot stuck.
    stuck_reason : str or None
        ``"zero_force"``, ``"reversal"`` or ``"stall"``.
    records : list of StepRecord
        One record per simulated step, ``records[t].t == t``.
    predictors : dict of str to Predictor
        The predictors that observed, with their per-step records.
    final_position : numpy.ndarray, shape (2,)
        Where the robot ended, in metres.
    distance_to_goal : float
        ``|final_position - X_g|`` in metres.
    stalls : list of int
        Every step at which the stuck detector fired (with a response the episode can go on
        after one; ``stuck_step`` is the first).
    response : Response or None
        The response that acted, with its ``events``.
    trigger : str or None
        The predictor whose first alarm was passed to the response.
    """

    outcome: str
    steps: int
    stuck_step: int | None
    stuck_reason: str | None
    records: list[StepRecord]
    predictors: dict[str, Predictor]
    final_position: np.ndarray
    distance_to_goal: float = float("nan")
    stalls: list = field(default_factory=list)
    response: "Response | None" = None
    trigger: str | None = None

    def path_length(self) -> float:
        """The length of the trajectory (:meth:`positions`) in metres."""
        p = self.positions()
        return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0

    @property
    def predictions(self) -> dict[str, Alarm | None]:
        """The first alarm of every predictor (``None`` when it never fired)."""
        return {name: p.alarm for name, p in self.predictors.items()}

    def positions(self) -> np.ndarray:
        """The trajectory, shape (steps + 1, 2), in metres.

        The positions of every recorded step, plus the final position when the episode
        ended on reaching the goal (that step is not sensed, so it has no record).
        """
        pts = [r.position for r in self.records]
        if not pts or not np.array_equal(pts[-1], self.final_position):
            pts.append(self.final_position)
        return np.array(pts, dtype=float).reshape(-1, 2)

    def to_json(self, scenario_name: str) -> dict:
        """The object ``lmcore run --json`` prints (contracts.md)."""
        null = {"step": None, "belief": None, "x_lm": None, "steps_remaining": None}
        return {
            "scenario": scenario_name,
            "outcome": self.outcome,
            "steps": int(self.steps),
            "stuck_step": None if self.stuck_step is None else int(self.stuck_step),
            "final_position": [float(v) for v in self.final_position],
            "predictions": {
                name: (dict(null) if alarm is None else alarm.to_json())
                for name, alarm in self.predictions.items()
            },
            "distance_to_goal": float(self.distance_to_goal),  # an extension of contracts.md
            **({} if self.response is None else {"response": self._response_json()}),
        }

    def _response_json(self) -> dict:
        r = self.response
        out = {"name": r.name, "trigger": self.trigger,
               "stalls": [int(t) for t in self.stalls],
               "path_length": self.path_length(),
               "events": [{"step": int(t), "kind": kind, **_plain(detail)}
                          for t, kind, detail in r.events]}
        summary = getattr(r, "summary", None)
        if callable(summary):
            out.update(_plain(summary()))
        return out


def _plain(d) -> dict:
    """A JSON-ready copy of a dict of numbers, arrays and strings."""
    out = {}
    for k, v in (d or {}).items():
        if isinstance(v, np.ndarray):
            v = v.tolist()
        elif isinstance(v, (np.floating, np.integer)):
            v = v.item()
        elif isinstance(v, dict):
            v = _plain(v)
        elif isinstance(v, (list, tuple)):
            v = [x.tolist() if isinstance(x, np.ndarray) else x for x in v]
        out[k] = v
    return out


def simulate(
    grid: "OccupancyGrid",
    start: np.ndarray,
    goal: np.ndarray,
    apf: ApfParams = ApfParams(),
    lidar: Lidar = Lidar(),
    predictors: dict[str, Predictor] | None = None,
    max_steps: int = 1000,
    stuck: StuckParams = StuckParams(),
    halt_on: str | None = None,
    vehicle: VehicleParams = VehicleParams(),
    response: "Response | None" = None,
    trigger: str | None = None,
) -> Episode:
    """Run one APF episode with the predictors observing.

    Parameters
    ----------
    grid : OccupancyGrid
        The world.
    start, goal : array_like, shape (2,)
        Start ``X(0)`` and goal ``X_g`` in metres.
    apf : ApfParams
        ``xi``, ``eta`` and the step ``Delta`` (metres).
    lidar : Lidar
        Field of view, ray count and range ``rho0``.
    predictors : dict of str to Predictor, optional
        Observers, reset here before the first step.
    max_steps : int
        Largest number of moves.
    stuck : StuckParams
        Thresholds of the ground-truth stuck detector.
    halt_on : str, optional
        Name of a predictor whose first alarm stops the robot (the paper's behaviour);
        the outcome is then ``halted``. By default predictors only observe, so every
        method is scored against the same trajectory.
    vehicle : VehicleParams
        The motion model (``holonomic`` or ``unicycle``), its largest turn per step and
        the goal tolerance.
    response : Response, optional
        What the vehicle does about a trap (:mod:`lmcore.responses`); reset here. Without
        one a stall ends the episode (``stuck``).
    trigger : str, optional
        The predictor whose first alarm is passed to ``response`` (None: the response acts
        at stalls only). Needs a response; not with ``halt_on``.

    Returns
    -------
    Episode
    """
    predictors = dict(predictors or {})
    if halt_on is not None and halt_on not in predictors:
        raise ValueError(f"halt_on={halt_on!r} names no predictor (have {sorted(predictors)})")
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    context = WorldContext(grid=grid, goal=goal, apf=apf, lidar=lidar, stuck=stuck,
                           vehicle=vehicle)
    for p in predictors.values():
        p.reset(context)
    observers = list(predictors.values())
    halting = predictors[halt_on] if halt_on is not None else None
    if trigger is not None and response is None:
        raise ValueError(f"trigger={trigger!r} needs a response")
    if trigger is not None and trigger not in predictors:
        raise ValueError(f"trigger={trigger!r} names no predictor (have {sorted(predictors)})")
    if response is not None and halt_on is not None:
        raise ValueError("halt_on stops the vehicle at the alarm; a response acts on it: "
                         "choose one")
    if response is not None:
        response.reset(context)
    triggering = predictors[trigger] if trigger is not None else None
    passed_on = False  # the trigger's alarm was given to the response
    stalls: list[int] = []
    fresh_from = 0  # the stuck detector looks at steps from here on

    # The loop keeps the position and the forces as Python floats: the same IEEE arithmetic
    # as the NumPy expressions in the comments, without a small array per operation.
    x, y = float(start[0]), float(start[1])  # X(t)
    goal_x, goal_y = float(goal[0]), float(goal[1])
    xi, eta, rho0, delta = float(apf.xi), float(apf.eta), float(lidar.range), apf.step
    heading = math.atan2(goal_y - y, goal_x - x)  # at t = 0 it faces the goal
    goal_tolerance = delta if vehicle.goal_tolerance is None else float(vehicle.goal_tolerance)
    max_turn = math.radians(vehicle.max_turn_deg)
    cos_reverse = math.cos(math.radians(stuck.reverse_deg))
    min_progress = stuck.min_progress_fraction * stuck.window * delta
    scanner = context.scanner
    blocked = _blocked_checker(grid)

    records: list[StepRecord] = []
    trail: list[tuple[float, float]] = []  # X(t) of every step, for the stall test
    outcome, stuck_step, stuck_reason = "max_steps", None, None
    first_reason = None
    prev_tot: tuple[float, float] | None = None
    t = 0
    while True:
        if math.hypot(goal_x - x, goal_y - y) <= goal_tolerance:
            outcome = "goal"
            break
        if t == 0:  # what scan() checks (later positions are finite: see _blocked_checker)
            scanner.check_origin(x, y)
        # sense: angles = lidar.angles(heading), ranges = scan(...), points = S(t)
        angles, ranges, points = scanner.sense(x, y, heading)
        steer = None
        if response is not None:
            steer = response.steer(t, np.array((x, y)), heading, angles, ranges, points)
        if steer is None:
            att_x, att_y, rep_x, rep_y = _forces(x, y, goal_x, goal_y, points, xi, eta, rho0)
        else:
            if steer.fresh:
                prev_tot, fresh_from = None, t
            target_x, target_y = ((goal_x, goal_y) if steer.target is None
                                  else (float(steer.target[0]), float(steer.target[1])))
            rep_points = points
            if steer.extra_points is not None and len(steer.extra_points):
                rep_points = np.vstack([as_points(points), as_points(steer.extra_points)])
            att_x, att_y, rep_x, rep_y = _forces(x, y, target_x, target_y, rep_points, xi,
                                                 eta, rho0)
        tot_x, tot_y = att_x + rep_x, att_y + rep_y  # F_tot = F_att + F_rep (eq. 1)
        record = StepRecord(t, np.array((x, y)), heading, angles, ranges, points,
                            np.array((att_x, att_y)), np.array((rep_x, rep_y)),
                            np.array((tot_x, tot_y)))
        records.append(record)
        trail.append((x, y))
        for p in observers:
            p.observe(record)
        if halting is not None and halting.alarm is not None:
            outcome = "halted"
            break
        if triggering is not None and not passed_on and triggering.alarm is not None:
            passed_on = True
            response.alarm(record, triggering.alarm)
        commanded = steer is not None and (steer.hold or steer.direction is not None)

        # ground truth (method.md section 4)
        if not commanded:
            norm = math.hypot(tot_x, tot_y)
            if norm == 0.0:
                stuck_reason = "zero_force"  # Definition 1 holds exactly
            elif prev_tot is not None and _cos_angle(tot_x, tot_y, *prev_tot) < cos_reverse:
                stuck_reason = "reversal"
            elif t - fresh_from >= stuck.window:
                back_x, back_y = trail[t - stuck.window]
                if math.hypot(x - back_x, y - back_y) < min_progress:
                    stuck_reason = "stall"
        if stuck_reason is not None:
            stalls.append(t)
            if stuck_step is None:
                stuck_step, first_reason = t, stuck_reason
            if response is None or not response.stalled(record, stuck_reason):
                outcome = "stuck"
                break
            # the response takes over from the next step; the vehicle stops for this one
            stuck_reason, prev_tot, fresh_from = None, None, t + 1
            if t >= max_steps:
                break
            t += 1
            continue
        if t >= max_steps:
            outcome = "max_steps"
            break
        if steer is not None and steer.hold:
            prev_tot = None
            t += 1
            continue
        if steer is not None and steer.direction is not None:
            tot_x, tot_y = math.cos(steer.direction), math.sin(steer.direction)

        # eq. 2 (holonomic: X(t+1) = X(t) + Delta * F_tot / |F_tot|) or the unicycle's step
        next_x, next_y, next_heading = vehicle_step(vehicle.model, x, y, heading, tot_x,
                                                    tot_y, delta, max_turn)
        ended = blocked(next_x, next_y) or _swept_collision(context, x, y, next_x, next_y)
        if ended is not None:
            outcome = ended
            break
        heading = next_heading
        x, y = next_x, next_y
        prev_tot = None if commanded else (tot_x, tot_y)
        t += 1

    return Episode(
        outcome=outcome,
        steps=t,
        stuck_step=stuck_step,
        stuck_reason=first_reason,
        records=records,
        predictors=predictors,
        final_position=np.array((x, y)),
        distance_to_goal=math.hypot(goal_x - x, goal_y - y),
        stalls=stalls,
        response=response,
        trigger=trigger,
    )


def _swept_collision(context, x, y, next_x, next_y) -> str | None:
    """``"collision"`` when the segment ``(x, y) -> (next_x, next_y)`` enters an occupied
    cell, else None: one ray of the LiDAR's own exact traversal along the move, as long as
    the move (a range shorter than the move is an occupied cell on the way)."""
    length = math.hypot(next_x - x, next_y - y)
    if length == 0.0:
        return None
    hit = context.scanner.cast(x, y, math.atan2(next_y - y, next_x - x), length)
    return "collision" if hit < length else None


def _forces(x, y, goal_x, goal_y, points, xi, eta, rho0):
    """``(F_att_x, F_att_y, F_rep_x, F_rep_y)`` of eq. 1 (floats): what
    :func:`lmcore.method.forces.total_force` computes, without its arrays; F_rep by
    :func:`lmcore.method.forces.repulsive_force` while warming up (see :class:`lmcore.fastpath.Warmup`)."""
    if _FORCES_WARMUP():
        rep_x, rep_y = repulsive_force(np.array((x, y)), points, eta, rho0)
        rep_x, rep_y = float(rep_x), float(rep_y)
    else:
        rep_x, rep_y = repulsive_force_xy(x, y, as_points(points), eta, rho0)
    return xi * (goal_x - x), xi * (goal_y - y), rep_x, rep_y


def _blocked(grid, point) -> str | None:
    """``"out_of_bounds"`` when ``point`` leaves the map, ``"collision"`` when it lies in an
    occupied cell, else None: ``grid.contains`` and ``grid.is_occupied`` from one
    ``grid.cell_of`` instead of two (a few microseconds a step)."""
    row, col = grid.cell_of(point)
    rows, cols = grid.occupied.shape
    if not (0 <= row < rows and 0 <= col < cols):
        return "out_of_bounds"
    if grid.occupied[row, col]:
        return "collision"
    return None


def _blocked_checker(grid):
    """``blocked(x, y)``: :func:`_blocked` of the point ``(x, y)``, on Python floats.

    For an :class:`~lmcore.method.world.OccupancyGrid` (whose ``cell_of`` floors
    ``(p - origin) / res + EDGE_TOL``) the cell is computed here with the same float
    arithmetic (``math.floor`` of the same value as ``np.floor``), ~0.3 us instead of ~6 us;
    a non-finite point is out of bounds, as NumPy's cast of ``nan`` / ``inf`` to an index
    makes it. Any other grid goes through :func:`_blocked`.
    """
    from lmcore.method.world import EDGE_TOL, OccupancyGrid

    if type(grid).cell_of is not OccupancyGrid.cell_of:
        return lambda x, y: _blocked(grid, np.array((x, y)))
    ox, oy = float(grid.origin[0]), float(grid.origin[1])
    res = float(grid.resolution)
    occupied = grid.occupied
    rows, cols = occupied.shape

    def blocked(x: float, y: float) -> str | None:
        if not (math.isfinite(x) and math.isfinite(y)):
            return "out_of_bounds"
        col = math.floor((x - ox) / res + EDGE_TOL)
        row = math.floor((y - oy) / res + EDGE_TOL)
        if not (0 <= row < rows and 0 <= col < cols):
            return "out_of_bounds"
        if occupied[row, col]:
            return "collision"
        return None

    return blocked


def _cos_angle(ax: float, ay: float, bx: float, by: float) -> float:
    """Cosine of the angle between two non-zero 2-D vectors ``a`` and ``b``."""
    return (ax * bx + ay * by) / (math.hypot(ax, ay) * math.hypot(bx, by))
