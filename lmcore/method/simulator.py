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
"""

from __future__ import annotations

from dataclasses import dataclass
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
    """

    outcome: str
    steps: int
    stuck_step: int | None
    stuck_reason: str | None
    records: list[StepRecord]
    predictors: dict[str, Predictor]
    final_position: np.ndarray
    distance_to_goal: float = float("nan")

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
        }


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
        att_x, att_y, rep_x, rep_y = _forces(x, y, goal_x, goal_y, points, xi, eta, rho0)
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

        # ground truth (method.md section 4)
        norm = math.hypot(tot_x, tot_y)
        if norm == 0.0:
            stuck_reason = "zero_force"  # Definition 1 holds exactly
        elif prev_tot is not None and _cos_angle(tot_x, tot_y, *prev_tot) < cos_reverse:
            stuck_reason = "reversal"
        elif t >= stuck.window:
            back_x, back_y = trail[t - stuck.window]
            if math.hypot(x - back_x, y - back_y) < min_progress:
                stuck_reason = "stall"
        if stuck_reason is not None:
            outcome, stuck_step = "stuck", t
            break
        if t >= max_steps:
            outcome = "max_steps"
            break

        # eq. 2 (holonomic: X(t+1) = X(t) + Delta * F_tot / |F_tot|) or the unicycle's step
        next_x, next_y, next_heading = vehicle_step(vehicle.model, x, y, heading, tot_x,
                                                    tot_y, delta, max_turn)
        ended = blocked(next_x, next_y) or _swept_collision(context, x, y, next_x, next_y)
        if ended is not None:
            outcome = ended
            break
        heading = next_heading
        x, y = next_x, next_y
        prev_tot = (tot_x, tot_y)
        t += 1

    return Episode(
        outcome=outcome,
        steps=t,
        stuck_step=stuck_step,
        stuck_reason=stuck_reason,
        records=records,
        predictors=predictors,
        final_position=np.array((x, y)),
        distance_to_goal=math.hypot(goal_x - x, goal_y - y),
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
