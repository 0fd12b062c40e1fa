"""ForceFieldLab (notebook 01): the force field of one scene, with one obstacle to drag."""

from __future__ import annotations

import ipywidgets as widgets
from matplotlib.lines import Line2D
import numpy as np

from lmcore.analysis.experiment import run_scenario
from lmcore.labs.plotting import force_field_data
from lmcore.scenarios.scenario import Scenario
from .drag import DragController
from .edits import moved_obstacle, moved_point, param_notes
from .lab import LabBase, Refused, guarded, make_slider, weak_callback, widen_to
from .readout import key_step, outcome_text
from .scene import SceneView

__all__ = ["ForceFieldLab"]


class ForceFieldLab(LabBase):
    """The force field of one scene, with one obstacle to drag (notebook 01).

    Draws the map, unit arrows of ``F_tot`` over a coarse lattice (at each lattice point the
    robot is imagined facing the goal and scanning, so the field is the one the LiDAR would
    feel: :func:`lmcore.labs.plotting.force_field_data`), the trajectory, and ``F_att`` / ``F_rep``
    / ``F_tot`` at the vehicle at step ``sliders["step"]``.

    Parameters
    ----------
    scenario : Scenario
    obstacle : int
        Index of the obstacle the mouse may drag (outlined in orange); ``move_obstacle``
        moves any. An index the scene does not have (e.g. -1) leaves none draggable, and
        the status says so.
    spacing : float, optional
        Lattice spacing of the field in metres (default: 1/20 of the map's larger side).

    Attributes
    ----------
    widget : ipywidgets.VBox
        Display this.
    fig : matplotlib.figure.Figure
    sliders : dict of str to ipywidgets slider
        ``"xi"``, ``"eta"``, ``"rho0"`` (re-simulate) and ``"step"`` (the time step ``t``
        whose forces are drawn; not the step length ``Delta``).
    status : ipywidgets.HTML
        Messages and errors.
    episode : Episode
        The latest simulation.
    scenario : Scenario
        The edited scene (:meth:`to_scenario`).
    """

    def __init__(self, scenario: Scenario, obstacle: int = 0, spacing: float | None = None):
        self._init_status()
        self.scenario = scenario
        self.obstacle = int(obstacle)
        n = len(scenario.obstacles)
        bad_index = not 0 <= self.obstacle < n  # -1 would be Python's "the last one"
        if bad_index:
            self.obstacle = None
        xmin, xmax, ymin, ymax = scenario.grid.extent
        self.spacing = spacing or max(xmax - xmin, ymax - ymin) / 20
        gx = np.arange(xmin + self.spacing / 2, xmax, self.spacing)
        gy = np.arange(ymin + self.spacing / 2, ymax, self.spacing)
        self._lattice = np.meshgrid(gx, gy)

        self.fig = self._new_figure(7.0, 6.4)
        self.ax = self.fig.add_subplot()
        self.view = SceneView(self.ax, None, layers=("forces",))
        self.view.set_scene(scenario, highlight=self.obstacle)
        xs, ys = self._lattice
        zeros = np.zeros_like(xs)
        self.field = self.ax.quiver(xs, ys, zeros, zeros, color="#9e9e9e", angles="xy",
                                    scale_units="xy", scale=1.1 / self.spacing, width=0.003,
                                    pivot="mid", zorder=2)
        self.ax.legend(handles=self.view.legend_handles()
                       + [Line2D([], [], color="#9e9e9e", label="F_tot direction (field)")],
                       loc="lower left", fontsize=7, ncols=2, framealpha=0.85)

        self.sliders = {
            "xi": make_slider(widgets.FloatSlider, "xi", 1.0, 0.1, 5.0, 0.05),
            "eta": make_slider(widgets.FloatLogSlider, "eta", 10.0, -2, 3,
                           0.05, readout_format=".3g", base=10),
            "rho0": make_slider(widgets.FloatSlider, "rho0 (m)", 5.0, 0.5, 20.0, 0.5),
            "step": make_slider(widgets.IntSlider, "step t", 0, 0, 1, 1),
        }
        # the file's values as they are: the ranges widen to hold them (never clipped)
        for name, value in (("xi", scenario.apf.xi), ("eta", scenario.apf.eta),
                            ("rho0", scenario.lidar.range)):
            widen_to(self.sliders[name], value)
        self._syncing = False
        for name in ("xi", "eta", "rho0"):
            self.sliders[name].observe(weak_callback(self._on_param), names="value")
        self._step_observer = weak_callback(self._on_step)
        self.sliders["step"].observe(self._step_observer, names="value")
        self.drag = DragController(self.ax, weak_callback(self._on_drop),
                                   on_error=weak_callback(self._on_drag_error))
        self._simulate(scenario)
        if bad_index:
            self._say(f"obstacle={obstacle}: the scene has no such obstacle (it has {n}, "
                      f"numbered 0 to {n - 1}); none is draggable", "warning")
        self.widget = widgets.VBox([
            *self._canvas_children(self.fig),
            widgets.HBox([self.sliders[k] for k in ("xi", "eta", "rho0")]),
            self.sliders["step"], self.status,
        ])
        self._finish()
        self._free_figure_with_lab()

    def to_scenario(self) -> Scenario:
        """The edited scene."""
        return self.scenario

    def _simulate(self, scenario: Scenario) -> None:
        """Re-run the episode and the field for a new scene, then redraw once."""
        episode = run_scenario(scenario)
        u, v = self._field_directions(scenario)
        old = getattr(self, "scenario", None), getattr(self, "episode", None)
        try:
            self._adopt(scenario, episode, u, v)
        except BaseException:
            if old[1] is not None:  # put the last valid scene back, then say what failed
                self._adopt(old[0], old[1], *self._field_directions(old[0]))
            raise

    def _field_directions(self, scenario: Scenario):
        xs, ys = self._lattice
        f = force_field_data(scenario.grid, scenario.goal, scenario.apf, scenario.lidar, xs, ys)
        norm = np.hypot(f[..., 0], f[..., 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            return (np.ma.masked_invalid(f[..., 0] / norm),
                    np.ma.masked_invalid(f[..., 1] / norm))

    def _adopt(self, scenario: Scenario, episode, u, v) -> None:
        """Show ``scenario``, its ``episode`` and its field directions ``u``, ``v``."""
        self.scenario, self.episode = scenario, episode
        self.field.set_UVC(u, v)
        self.view.set_scene(scenario, highlight=self.obstacle)
        self.view.set_episode(scenario, episode)
        self.drag.set_targets(self.view.drag_targets(
            [self.obstacle] if self.obstacle is not None
            and self.obstacle < len(scenario.obstacles) else []))
        step = self.sliders["step"]
        step.unobserve(self._step_observer, names="value")
        step.max = max(len(episode.records) - 1, 1)
        step.value = min(key_step(episode), step.max)
        step.observe(self._step_observer, names="value")
        self.view.show(step.value)
        self.ax.set_title(f"{scenario.name}: {outcome_text(episode)}", fontsize=10,
                          parse_math=False)
        notes = param_notes(scenario)
        self._say("; ".join(notes) if notes else outcome_text(episode),
                  "warning" if notes else "info")
        self._redraw()

    @guarded(default=False)
    def move_obstacle(self, i: int, dx: float, dy: float) -> bool:
        """Translate obstacle ``i`` by ``(dx, dy)`` metres and re-simulate.

        Returns
        -------
        bool
            False when refused (the status says why; nothing changed).
        """
        self._simulate(moved_obstacle(self.scenario, i, dx, dy, self._vehicle()))
        return True

    @guarded(default=False)
    def move_point(self, which: str, x: float, y: float) -> bool:
        """Put the ``"start"`` or the ``"goal"`` at ``(x, y)`` metres and re-simulate."""
        if which not in ("start", "goal"):
            raise Refused(f"only the start or the goal can be placed (got {which!r})")
        self._simulate(moved_point(self.scenario, which, float(x), float(y)))
        return True

    def _vehicle(self):
        t = min(self.sliders["step"].value, len(self.episode.records) - 1)
        return self.episode.records[t].position

    @guarded()
    def _on_step(self, change) -> None:
        self.view.show(change["new"])
        self._redraw()

    @guarded()
    def _on_drop(self, key, dx, dy) -> None:
        self._apply_drop(key, dx, dy)

    def _move_named(self, which: str, x: float, y: float) -> bool:
        return self.move_point(which, x, y)
