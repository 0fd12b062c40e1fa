"""The APF episode: sense, compute forces, let the predictors observe, move (method.md sections 1-4).

One time step ``t`` of :func:`simulate`:

1. goal test: the episode ends with ``goal`` when ``|X(t) - X_g| <= Delta``;
2. sense: a LiDAR scan from ``X(t)`` with heading ``psi_t`` gives the hit points ``S(t)``;
3. forces: ``F_att``, ``F_rep``, ``F_tot`` (eq. 1, :mod:`lmcore.forces`);
4. the predictors observe the step (they never steer);
5. ground truth: the episode is ``stuck`` when ``F_tot(t) = 0`` (Definition 1), when the
   heading reverses (angle between ``F_tot(t)`` and ``F_tot(t-1)`` above 150 deg) or when
   progress stalls (net displacement over the last ``W`` steps under ``W * Delta / 5``);
6. move (eq. 2): ``X(t+1) = X(t) + Delta * F_tot / |F_tot|``; the episode ends with
   ``out_of_bounds`` when ``X(t+1)`` leaves the map and with ``collision`` when it lies in an
   occupied cell. After ``max_steps`` moves it ends with ``max_steps``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from .config import ApfParams, Lidar, StuckParams
from .forces import total_force
from .sensor import _hit_points_fast, scan

if TYPE_CHECKING:  # pragma: no cover
    from .world import OccupancyGrid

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
    """What a predictor may use besides the step records: the map (to cast extra rays with
    the robot's own sensor model), the goal and the parameters of the field and sensor."""

    grid: "OccupancyGrid"
    goal: np.ndarray
    apf: ApfParams
    lidar: Lidar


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
    """

    outcome: str
    steps: int
    stuck_step: int | None
    stuck_reason: str | None
    records: list[StepRecord]
    predictors: dict[str, Predictor]
    final_position: np.ndarray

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

    Returns
    -------
    Episode
    """
    predictors = dict(predictors or {})
    if halt_on is not None and halt_on not in predictors:
        raise ValueError(f"halt_on={halt_on!r} names no predictor (have {sorted(predictors)})")
    x = np.asarray(start, dtype=float).copy()
    goal = np.asarray(goal, dtype=float)
    context = WorldContext(grid=grid, goal=goal, apf=apf, lidar=lidar)
    for p in predictors.values():
        p.reset(context)

    delta = apf.step
    heading = math.atan2(goal[1] - x[1], goal[0] - x[0])  # at t = 0 it faces the goal
    cos_reverse = math.cos(math.radians(stuck.reverse_deg))
    min_progress = stuck.min_progress_fraction * stuck.window * delta
    rel_angles = lidar.relative_angles()

    records: list[StepRecord] = []
    outcome, stuck_step, stuck_reason = "max_steps", None, None
    prev_f_tot: np.ndarray | None = None
    t = 0
    while True:
        if math.hypot(goal[0] - x[0], goal[1] - x[1]) <= delta:
            outcome = "goal"
            break
        angles = heading + rel_angles
        ranges = scan(grid, x, heading, lidar)
        points = _hit_points_fast(x, angles, ranges)  # hit_points, compiled
        f_att, f_rep, f_tot = total_force(x, goal, points, apf.xi, apf.eta, lidar.range)
        record = StepRecord(t, x.copy(), heading, angles, ranges, points, f_att, f_rep, f_tot)
        records.append(record)
        for p in predictors.values():
            p.observe(record)
        if halt_on is not None and predictors[halt_on].alarm is not None:
            outcome = "halted"
            break

        # ground truth (method.md section 4)
        norm = math.hypot(f_tot[0], f_tot[1])
        if norm == 0.0:
            stuck_reason = "zero_force"  # Definition 1 holds exactly
        elif prev_f_tot is not None and _cos_angle(f_tot, prev_f_tot) < cos_reverse:
            stuck_reason = "reversal"
        elif t >= stuck.window:
            back = records[t - stuck.window].position
            if math.hypot(x[0] - back[0], x[1] - back[1]) < min_progress:
                stuck_reason = "stall"
        if stuck_reason is not None:
            outcome, stuck_step = "stuck", t
            break
        if t >= max_steps:
            outcome = "max_steps"
            break

        # eq. 2: a fixed step along F_tot
        nxt = x + delta * f_tot / norm
        blocked = _blocked(grid, nxt)
        if blocked is not None:
            outcome = blocked
            break
        heading = math.atan2(f_tot[1], f_tot[0])
        x = nxt
        prev_f_tot = f_tot
        t += 1

    return Episode(
        outcome=outcome,
        steps=t,
        stuck_step=stuck_step,
        stuck_reason=stuck_reason,
        records=records,
        predictors=predictors,
        final_position=x,
    )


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


def _cos_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Cosine of the angle between two non-zero 2-D vectors."""
    return float(
        (a[0] * b[0] + a[1] * b[1]) / (math.hypot(a[0], a[1]) * math.hypot(b[0], b[1]))
    )
