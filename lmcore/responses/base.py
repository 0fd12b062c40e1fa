"""The plumbing every response shares: its events, its budget and when it acts.

A response subclasses :class:`ResponseBase` and writes ``act(record, why)`` (what to do at
an alarm or a stall, returning whether it took it) and ``steer(...)`` (each step's
:class:`~lmcore.method.simulator.Steer`, or None to leave the step to eq. 1).
"""

from __future__ import annotations

import numpy as np

from lmcore.method.simulator import Alarm, StepRecord, Steer, WorldContext

__all__ = ["ResponseBase", "Steer"]


class ResponseBase:
    """A response's shared state.

    Parameters
    ----------
    params : dataclass
        The response's parameters; ``params.budget`` is the largest number of times it acts
        in one episode (alarm and stalls together).

    Attributes
    ----------
    name : str
    events : list of tuple
        ``(t, kind, detail)``: what it did, for drawing and ``lmcore run --json``; ``kind``
        is the response's own word (``"alarm"``, ``"stall"``, ``"plan"``, ...), ``detail`` a
        dict of numbers, lists and strings.
    acts : int
        How many times it acted this episode.
    """

    name = "response"

    def __init__(self, params):
        self.params = params
        self.events: list = []
        self.acts = 0
        self.context: WorldContext | None = None
        self.goal = None

    def reset(self, context: WorldContext) -> None:
        """Start an episode: forget everything of the last one."""
        self.context = context
        self.goal = np.asarray(context.goal, dtype=float)
        self.events = []
        self.acts = 0

    def steer(self, t: int, position: np.ndarray, heading: float, angles: np.ndarray,
              ranges: np.ndarray, points: np.ndarray) -> Steer | None:
        """This step's steering (None: eq. 1 towards the goal)."""
        return None

    def alarm(self, record: StepRecord, alarm: Alarm) -> None:
        """The trigger predictor fired at ``record.t``."""
        if self.acts < self.params.budget:
            self.events.append((record.t, "alarm", {"x_lm": None if alarm.x_lm is None
                                                    else [float(v) for v in alarm.x_lm]}))
            if self.act(record, "alarm"):
                self.acts += 1

    def stalled(self, record: StepRecord, reason: str) -> bool:
        """The stuck detector fired at ``record.t``: act (True) or let the episode end."""
        if self.acts >= self.params.budget:
            self.events.append((record.t, "gave_up", {"reason": reason}))
            return False
        self.events.append((record.t, "stall", {"reason": reason}))
        taken = self.act(record, "stall")
        if taken:
            self.acts += 1
        return taken

    def act(self, record: StepRecord, why: str) -> bool:  # pragma: no cover - abstract
        """Do what the response does, from the next step; ``why`` is ``"alarm"`` or
        ``"stall"``. Returns whether it acted."""
        raise NotImplementedError
