"""AskHumanLab (notebook 09): the vehicle halts at the alarm and asks you for a waypoint.

The episode runs with the ask-a-human response (:mod:`lmcore.responses.ask_human`) whose
helper is you: a :class:`~lmcore.responses.ask_human.ScriptedHelper` holding the waypoints
clicked so far answers the k-th question with the k-th waypoint, and when it has none left
the vehicle holds, waiting. The lab shows the episode up to that moment: the halted robot,
the trap the predictor saw coming, what the LiDAR has seen so far and the trigger's trace.
A click on the map adds a waypoint and runs the episode again from the start (it is
deterministic, and about a tenth of a second long on the U-trap): the vehicle drives to the
waypoint, then on to the goal, and if it is trapped again it asks again.
"""

from __future__ import annotations

import math
import time

import ipywidgets as widgets
from matplotlib.lines import Line2D
import numpy as np

from lmcore.analysis.experiment import default_predictors
from lmcore.method.simulator import simulate
from lmcore.predictors import predictors, spec as predictor_spec
from lmcore.labs.plotting import COLORS, WAYPOINT_COLOUR
from lmcore.scenarios.scenario import Scenario, bundled_scenarios, load_scenario
from .blit import FigureBlitter
from .lab import LabBase, Refused, guarded, weak_callback
from .readout import format_point, outcome_text
from .scene import SceneView, record_at

__all__ = ["AskHumanLab", "AskHumanView", "waiting_step", "seen_points"]

#: Steps simulated past the last wait before looking again (:meth:`AskHumanLab._episode`).
HORIZON = 400

#: The colour of the waypoints and of the halted robot's ring.


def waiting_step(episode) -> int | None:
    """The step at which the vehicle began to wait for a waypoint nobody gave (the
    response's first ``"waiting"`` event), or None when it never waited."""
    response = episode.response
    for t, kind, _ in (response.events if response is not None else []):
        if kind == "waiting":
            return int(t)
    return None


def seen_points(records, cell: float = 0.1) -> np.ndarray:
    """Every LiDAR return of ``records``, one per ``cell``-metre square (shape (k, 2))."""
    pts = [r.points for r in records if len(r.points)]
    if not pts:
        return np.zeros((0, 2))
    cells = np.unique(np.floor(np.vstack(pts) / cell).astype(np.int64), axis=0)
    return (cells + 0.5) * cell


def _trace_name(trigger: str | None, episode) -> str | None:
    """The predictor whose per-step score the trace shows: the trigger's when it has one,
    else the look-ahead's (or None)."""
    for name in (trigger, "lookahead"):
        if name is not None and name in episode.predictors and predictor_spec(name).score:
            return name
    return None


class AskHumanView:
    """The map and the trigger's trace of an ask-a-human episode at one step, in place.

    The lab draws on its canvas with one; :meth:`AskHumanLab.snapshot` on a figure of its
    own with another. The map (a :class:`~lmcore.labs.widgets.scene.SceneView` with the
    scan at the step) adds what the LiDAR has seen up to the step, the waypoints given, the
    predicted trap and, while the vehicle waits, a ring round it; the trace axes hold the
    trigger's score up to the step with its threshold and the steps at which it asked.
    """

    def __init__(self, ax, ax_trace):
        self.ax, self.ax_trace = ax, ax_trace
        self.scene = SceneView(ax, None, layers=("scan",))
        self._made = False

    def _make(self) -> None:
        ax, tr = self.ax, self.ax_trace
        self.seen = ax.scatter(np.zeros(0), np.zeros(0), s=3, color=COLORS["hit"], alpha=0.5,
                               zorder=3, label="seen so far")
        (self.trap,) = ax.plot([], [], ls="none", marker="X", ms=13, color=COLORS["x_lm"],
                               mec="k", zorder=8, label="predicted trap")
        (self.route,) = ax.plot([], [], ls=":", lw=1.2, color=WAYPOINT_COLOUR, zorder=6)
        (self.waypoints,) = ax.plot([], [], ls="none", marker="*", ms=15, mec="k", mew=0.8,
                                    color=WAYPOINT_COLOUR, zorder=9, label="your waypoints")
        (self.halted,) = ax.plot([], [], ls="none", marker="o", ms=22, mfc="none",
                                 mec=WAYPOINT_COLOUR, mew=2.5, zorder=9.5,
                                 label="halted: asking you")
        (self.score,) = tr.plot([], [], lw=1.6, color=COLORS["belief"])
        self.threshold = tr.axhline(0, ls="--", lw=1, color=COLORS["gamma"])
        self.asks = tr.vlines([], 0, 1, colors=WAYPOINT_COLOUR, lw=1.2)
        self.alarm = tr.axvline(0, ls=":", lw=1.5, color=COLORS["stall"], visible=False)
        self.cursor = tr.axvline(0, color="k", lw=0.8, alpha=0.6)
        tr.set_ylim(-0.02, 1.02)
        tr.set_xlabel("step t", fontsize=9)
        self._made = True

    def update(self, scenario: Scenario, episode, t: int, waypoints, trigger: str | None,
               asking: bool) -> None:
        """Show ``episode`` at step ``t``: the trajectory up to it, the scan and the vehicle
        at it, the returns seen so far, the waypoints; ``asking``: the vehicle waits."""
        if self.scene.scenario is not scenario:
            self.scene.set_scene(scenario)
        if not self._made:
            self._make()
        self.scene.set_episode(scenario, episode)
        t = self.scene.show(t)
        positions = episode.positions()
        self.scene.trajectory.set_data(*(positions if not asking else positions[:t + 1]).T)
        seen = seen_points(episode.records[:t + 1])
        self.seen.set_offsets(seen if len(seen) else np.zeros((0, 2)))
        wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        self.waypoints.set_data(wp[:, 0], wp[:, 1])
        asks = _ask_positions(episode, len(wp))
        route = [p for pair in zip(asks, wp) for p in (*pair, (np.nan, np.nan))]
        route = np.asarray(route, dtype=float).reshape(-1, 2)
        self.route.set_data(route[:, 0], route[:, 1])
        here = episode.records[t].position
        self.halted.set_visible(asking)
        self.halted.set_data([here[0]], [here[1]])
        trap = _predicted_trap(episode, trigger, t)
        self.trap.set_visible(trap is not None)
        if trap is not None:
            self.trap.set_data([trap[0]], [trap[1]])
        self._update_trace(episode, t, trigger)

    def _update_trace(self, episode, t: int, trigger: str | None) -> None:
        tr = self.ax_trace
        name = _trace_name(trigger, episode)
        self.score.set_visible(name is not None)
        self.threshold.set_visible(name is not None)
        if name is not None:
            entry = predictor_spec(name)
            records = [r for r in episode.predictors[name].records if r.t <= t]
            self.score.set_data([r.t for r in records],
                                [getattr(r, entry.score) for r in records])
            self.score.set_color(entry.colour)
            level = float(getattr(episode.predictors[name].params, entry.threshold))
            self.threshold.set_ydata([level, level])
            label = f"{entry.label}: {entry.score}"
            if tr.get_ylabel() != label:  # a fixed part of a blit: set once
                tr.set_ylabel(label, fontsize=9)
        alarm = episode.predictions.get(trigger) if trigger else None
        fired = alarm is not None and alarm.step <= t
        self.alarm.set_visible(fired)
        if fired:
            self.alarm.set_xdata([alarm.step, alarm.step])
        asked = [s for s in _ask_steps(episode) if s <= t]
        self.asks.set_segments([[(s, 0), (s, 1)] for s in asked])
        self.cursor.set_xdata([t, t])
        hi = max(50, int(math.ceil((t + 10) / 50.0)) * 50)
        if tuple(tr.get_xlim()) != (0.0, float(hi)):
            tr.set_xlim(0, hi)

    def legend_handles(self) -> list:
        """Proxy artists for the figure's legend (fixed: drawn once)."""
        return [
            Line2D([], [], color=COLORS["trajectory"], lw=1.5, label="trajectory"),
            Line2D([], [], ls="none", marker="s", color=COLORS["start"], label="start"),
            Line2D([], [], ls="none", marker="o", color=COLORS["goal"], label="goal"),
            Line2D([], [], ls="none", marker=".", color=COLORS["hit"], label="seen so far"),
            Line2D([], [], ls="none", marker="X", ms=9, color=COLORS["x_lm"], mec="k",
                   label="predicted trap"),
            Line2D([], [], ls="none", marker="*", ms=11, color=WAYPOINT_COLOUR, mec="k",
                   label="your waypoints"),
            Line2D([], [], ls="none", marker="o", ms=11, mfc="none", mec=WAYPOINT_COLOUR,
                   mew=2, label="halted, asking"),
            Line2D([], [], color=COLORS["gamma"], ls="--", lw=1, label="threshold"),
            Line2D([], [], color=COLORS["stall"], ls=":", lw=1.5, label="the trigger's alarm"),
            Line2D([], [], color=WAYPOINT_COLOUR, lw=1.2, label="asked for help"),
        ]


def _asks(episode) -> list:
    """The response's questions: its ``"ask"`` events ``(t, detail)``, in order."""
    response = episode.response
    return [(int(t), d) for t, kind, d in (response.events if response is not None else [])
            if kind == "ask"]


def _ask_steps(episode) -> list[int]:
    """The steps at which the response asked for help."""
    return [t for t, _ in _asks(episode)]


def _ask_positions(episode, n: int) -> list:
    """Where the vehicle was when it asked its first ``n`` questions (metres)."""
    return [d["position"] for _, d in _asks(episode)[:n]]


def _predicted_trap(episode, trigger: str | None, t: int):
    """The trap as predicted by step ``t``: the trigger's alarm's ``x_lm`` once it fired,
    else the look-ahead's imagined stall point at ``t`` (or None)."""
    alarm = episode.predictions.get(trigger) if trigger else None
    if alarm is not None and alarm.step <= t and alarm.x_lm is not None:
        return alarm.x_lm
    rec = record_at(episode.predictors.get("lookahead"), t)
    return None if rec is None else rec.x_lm


class AskHumanLab(LabBase):
    """The vehicle halts at the alarm and asks you for a waypoint (notebook 09).

    Parameters
    ----------
    scenario : str, path-like or Scenario
        A bundled scenario name (``"u_trap"``), a scenario file or a Scenario.
    trigger : str or None
        The registered predictor whose first alarm makes the vehicle ask (default
        ``"hazard"``); None: it asks only when it stalls.
    params : AskHumanParams, optional
        The response's parameters (:mod:`lmcore.responses.ask_human`; its defaults).
    waypoints : sequence of (x, y), optional
        Waypoints to start with, in metres.

    Attributes
    ----------
    widget : ipywidgets.VBox
        Display this: the canvas, the reset button and the status line.
    fig : matplotlib.figure.Figure
        Left the map, right the trigger's score against the step.
    waypoints : list of tuple
        The waypoints given so far, in metres (the k-th answers the k-th question).
    episode : Episode
        The latest run, from the start with :attr:`waypoints`.
    asking : bool
        Whether the vehicle is waiting for a waypoint (then :attr:`step` is where it waits).
    step : int
        The step shown: where the vehicle waits, else the episode's last.
    last_latency_ms : float or None
        The last click's handling, from the event to the redraw asked for (under Agg the
        draw itself is included), milliseconds; ``last_simulate_ms`` the simulation's share.
    reset_button : ipywidgets.Button
    status : ipywidgets.HTML
        The prompt, the outcome, refusals (red).

    Notes
    -----
    A left click inside the map (:meth:`click` from code) adds a waypoint, refused outside
    the map, inside an obstacle or while the vehicle is not waiting; :meth:`reset` forgets
    the waypoints. Like the other labs, neither raises: a refusal is a red status line and
    the lab keeps its last state.
    """

    def __init__(self, scenario="u_trap", trigger: str | None = "hazard", params=None,
                 waypoints=()):
        self._init_status()
        self.scenario = _scenario(scenario)
        if trigger is not None and trigger not in {s.name for s in predictors()}:
            raise ValueError(f"no predictor {trigger!r} (have "
                             f"{', '.join(s.name for s in predictors())})")
        self.trigger = trigger
        self.params = params
        self.waypoints: list[tuple[float, float]] = [(float(x), float(y)) for x, y in waypoints]
        self.last_latency_ms: float | None = None
        self.last_simulate_ms: float | None = None
        self._last_wait: int | None = None  # where the last run waited (its horizon)
        self._first = None  # the run without waypoints
        self.fig = self._new_figure(11.0, 5.6)
        self.ax, self.ax_trace = self.fig.subplots(1, 2, width_ratios=[1.25, 1.0])
        self.view = AskHumanView(self.ax, self.ax_trace)
        self.ax.set_title(f"{self.scenario.name}: click a waypoint when the vehicle asks",
                          fontsize=9, parse_math=False)
        self.ax_trace.set_title(_trace_title(trigger), fontsize=9, parse_math=False)
        self.fig.legend(handles=self.view.legend_handles(), loc="outside lower center",
                        ncols=5, fontsize=8, frameon=False)
        # A click is answered by a blit: the ticks, labels, titles and the legend are drawn
        # once, the episode over them (FigureBlitter); code run from a cell draws in full.
        self.frame = FigureBlitter(self.fig, [self.ax, self.ax_trace],
                                   refit=[self.ax_trace.xaxis],
                                   fixed=[self.ax.title, self.ax_trace.title])
        self.reset_button = widgets.Button(description="reset", icon="undo",
                                           tooltip="forget the waypoints, start again")
        self.reset_button.on_click(weak_callback(self._on_reset))
        self._cid = self.fig.canvas.mpl_connect("button_press_event",
                                                weak_callback(self._on_press))
        self._run()
        self.widget = widgets.VBox([*self._canvas_children(self.fig),
                                    widgets.HBox([self.reset_button]), self.status])
        self._finish()
        self._free_figure_with_lab()

    # -- the episode -----------------------------------------------------------------------
    def _simulate(self, waypoints, max_steps: int):
        """The episode from the start, the helper answering from ``waypoints``, for at most
        ``max_steps`` moves."""
        from lmcore.responses.ask_human import AskHuman, AskHumanParams, ScriptedHelper

        s = self.scenario
        response = AskHuman(self.params if self.params is not None else AskHumanParams(),
                            helper=ScriptedHelper(waypoints))
        return simulate(s.grid, s.start, s.goal, apf=s.apf, lidar=s.lidar,
                        predictors=self._predictors(),
                        max_steps=max_steps, stuck=s.stuck, vehicle=s.vehicle,
                        response=response, trigger=self.trigger)

    def _predictors(self) -> dict:
        """The predictors the lab needs, fresh: the trigger and the look-ahead (the
        imagined stall point, the trace without a scored trigger); all of them when the
        trigger is the hazard, which reads the others. Fewer predictors, a faster click."""
        made = default_predictors(self.scenario, keep_areas=False)
        if self.trigger == "hazard":
            return made
        return {k: p for k, p in made.items() if k in (self.trigger, "lookahead")}

    def _episode(self, waypoints):
        """The episode with ``waypoints``, simulated only as far as the lab needs it.

        A helper out of waypoints holds the vehicle until ``max_steps``, which would cost
        as much again as the drive. An episode is the same, step for step, whatever its
        ``max_steps``, up to where that ends it; so it is simulated to a shorter horizon
        first (the last wait plus :data:`HORIZON` steps), and to twice that while it ends
        there without having waited, up to the scenario's ``max_steps``.
        """
        cap = int(self.scenario.max_steps)
        horizon = min(cap, (self._last_wait or 0) + HORIZON)
        while True:
            episode = self._simulate(waypoints, horizon)
            if (horizon >= cap or waiting_step(episode) is not None
                    or episode.outcome != "max_steps"):
                return episode
            horizon = min(cap, 2 * horizon)

    def _run(self) -> None:
        """Simulate with :attr:`waypoints`, then show it and say what it means."""
        t0 = time.perf_counter()
        if self.waypoints or self._first is None:
            episode = self._episode(self.waypoints)
        else:  # no waypoint: the first run, kept (a reset answers at once)
            episode = self._first
        if not self.waypoints:
            self._first = episode
        self.last_simulate_ms = (time.perf_counter() - t0) * 1000
        self.episode = episode
        wait = waiting_step(episode)
        self.asking = wait is not None
        self._last_wait = wait
        self.step = wait if wait is not None else len(episode.records) - 1
        self.view.update(self.scenario, episode, self.step, self.waypoints, self.trigger,
                         self.asking)
        self._say(self.outcome())
        self._redraw()

    def outcome(self) -> str:
        """The status line's sentence: the prompt while the vehicle waits, else the outcome."""
        ep, n = self.episode, len(self.waypoints)
        given = f"{n} waypoint{'s' if n != 1 else ''}"
        if self.asking:
            where = format_point(ep.records[self.step].position)
            return (f"the vehicle halted at {where} m ({self._why()}) and asks for help: "
                    f"click a waypoint on the map (waypoint {n + 1})")
        return (f"{outcome_text(ep)}, path length {ep.path_length():.1f} m, with {given}")

    def _why(self) -> str:
        """Why the vehicle asked its last question: the trigger's alarm or a stall."""
        asks = [(t, d) for t, d in _asks(self.episode) if t <= self.step]
        if not asks:
            return "it is waiting"
        t, detail = asks[-1]
        if detail.get("why") == "alarm" and self.trigger is not None:
            return f"the {predictor_spec(self.trigger).label} alarm at step {t}"
        return f"it stalled at step {t}"

    # -- actions ---------------------------------------------------------------------------
    @guarded(default=False)
    def click(self, x: float, y: float) -> bool:
        """A waypoint at ``(x, y)`` metres, as a click there: the episode runs again from
        the start with it. Refused (False) outside the map, inside an obstacle or while the
        vehicle is not waiting for one."""
        t0 = time.perf_counter()
        x, y = float(x), float(y)
        grid = self.scenario.grid
        if not (math.isfinite(x) and math.isfinite(y)) or not grid.contains((x, y)):
            raise Refused(f"({x:.2f}, {y:.2f}) m is off the map; click inside it")
        if grid.is_occupied((x, y)):
            raise Refused(f"({x:.2f}, {y:.2f}) m is inside an obstacle; click on free ground")
        if not self.asking:
            raise Refused(f"the vehicle is not waiting for a waypoint ({outcome_text(self.episode)}); "
                          "press reset to start again")
        self.waypoints.append((x, y))
        try:
            self._run()
        except BaseException:
            self.waypoints.pop()
            raise
        self.last_latency_ms = (time.perf_counter() - t0) * 1000
        return True

    @guarded(default=False)
    def reset(self) -> bool:
        """Forget the waypoints: the episode from the start, the vehicle asking again."""
        self.waypoints = []
        self._run()
        return True

    def snapshot(self, title: str | None = None, dpi: int = 72) -> bytes:
        """What the lab shows, as a PNG drawn on a separate figure (for the book and HTML
        exports; the live canvas is not touched: ipympl #556)."""
        from lmcore.labs.plotting import new_figure, png

        fig, (ax, ax_trace) = new_figure(11.0, 5.6, ncols=2, width_ratios=[1.25, 1.0])
        view = AskHumanView(ax, ax_trace)
        view.update(self.scenario, self.episode, self.step, self.waypoints, self.trigger,
                    self.asking)
        ax.set_title(self.outcome() if len(self.outcome()) < 70 else self.scenario.name,
                     fontsize=9, parse_math=False)
        ax_trace.set_title(_trace_title(self.trigger), fontsize=9, parse_math=False)
        fig.legend(handles=view.legend_handles(), loc="outside lower center", ncols=5,
                   fontsize=8, frameon=False)
        if title:
            fig.suptitle(title, parse_math=False)
        return png(fig, dpi=dpi)

    # -- callbacks -------------------------------------------------------------------------
    @guarded()
    def _on_press(self, event) -> None:
        """A left click inside the map (not while the toolbar pans or zooms): a waypoint."""
        if event.inaxes is not self.ax or event.button != 1 or event.xdata is None:
            return
        toolbar = getattr(self.fig.canvas, "toolbar", None)
        if toolbar is not None and str(getattr(toolbar, "mode", "")):
            return
        with self._blitting():  # the canvas is on screen: answered by a blit
            self.click(event.xdata, event.ydata)

    @guarded()
    def _on_reset(self, _button) -> None:
        self.reset()

    def close(self) -> None:
        self.fig.canvas.mpl_disconnect(self._cid)
        super().close()


def _trace_title(trigger: str | None) -> str:
    if trigger is None:
        return "no trigger: the vehicle asks when it stalls"
    return f"the trigger: {predictor_spec(trigger).label}"


def _scenario(scenario) -> Scenario:
    """A Scenario from a bundled name, a file or a Scenario."""
    if isinstance(scenario, Scenario):
        return scenario
    bundled = bundled_scenarios()
    return load_scenario(bundled.get(str(scenario), scenario))


# --------------------------------------------------------------------------- a static figure
