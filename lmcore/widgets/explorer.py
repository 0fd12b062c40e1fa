"""Explorer (notebook 06): everything on one screen, with scenario files."""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

import ipywidgets as widgets

from ..config import VEHICLE_MODELS
from ..experiment import run_scenario
from ..scenario import (
    Scenario,
    ScenarioError,
    bundled_scenarios,
    data_dir,
    load_scenario,
    save_scenario,
)
from .blit import FigureBlitter
from .drag import DragController
from .edits import moved_obstacle, moved_point, param_notes
from .lab import LabBase, Refused, guarded, make_slider
from .readout import key_step, outcome_text, readout_html, summary_text
from .scene import SceneView

__all__ = ["Explorer"]


class Explorer(LabBase):
    """Everything on one screen: drag obstacles, start and goal; tune; read; save (notebook 06).

    Parameters
    ----------
    name_or_path : str or path-like
        A bundled scenario name (``lmcore.scenario.bundled_scenarios()``) or a scenario file.
        When it does not load, the explorer opens ``"wall"`` and says why in ``status``.

    Attributes
    ----------
    widget : ipywidgets.VBox
        Display this.
    fig : matplotlib.figure.Figure
        Left the map (obstacles, trajectory, start and goal, the vehicle, LiDAR, forces,
        AOI / RA / UA, ``X_lm`` and Group A at the inspected step); right ``bel_LM(t)`` with
        the ``gamma`` line, the stall and every method's alarm.
    sliders : dict of str to ipywidgets slider
        ``"gamma"``, ``"xi"``, ``"eta"``, ``"rho0"`` (sensor range, m), ``"fov_deg"``,
        ``"rays"``, ``"max_turn_deg"`` (the unicycle's largest turn per step) re-simulate;
        ``"step"`` chooses the inspected step (also ``step_slider``). All have
        ``continuous_update=False``.
    vehicle : ipywidgets.ToggleButtons
        The vehicle model, ``"holonomic"`` or ``"unicycle"`` (``lmcore.vehicle``);
        re-simulates.
    dropdown : ipywidgets.Dropdown
        The bundled scenarios (plus files loaded by path).
    filename : ipywidgets.Text
        Where the save button writes (relative to the current directory).
    save_button : ipywidgets.Button
    readout : ipywidgets.HTML
        Outcome, stuck step, every method's first alarm, the DBF belief at alarm and ``X_lm``.
    status : ipywidgets.HTML
        Messages: refusals and errors in red, notes in amber.
    episode : Episode
        The latest simulation of :meth:`to_scenario`.

    Notes
    -----
    Every action has a method as well as a control (:meth:`move_obstacle`,
    :meth:`move_start`, :meth:`move_goal`, :meth:`show_step`, :meth:`load`, :meth:`save`);
    like the controls they never raise on a bad request: they return False (or None) and
    say why in ``status``, keeping the last valid scene.
    """

    def __init__(self, name_or_path="wall"):
        self._init_status()
        self._syncing = False  # True while the code itself sets control values
        self.fig = self._new_figure(11.5, 5.6)
        self.ax, self.ax_belief = self.fig.subplots(1, 2, width_ratios=[1.05, 1.0])
        self.view = SceneView(self.ax, self.ax_belief, layers=("scan", "forces", "areas"),
                               belief_legend="figure")
        # A drop is answered by a blit: the axes' ticks and labels and the figure legend are
        # drawn once, the scene, the step and the belief over them (FigureBlitter).
        self.frame = FigureBlitter(self.fig, [self.ax, self.ax_belief],
                                   refit=[self.ax_belief.xaxis])
        self.drag = DragController(self.ax, self._on_drop, on_error=self._on_drag_error,
                                   frame=self.frame)

        names = list(bundled_scenarios())
        self.dropdown = widgets.Dropdown(options=names, description="scenario",
                                         layout=widgets.Layout(width="240px"))
        self.filename = widgets.Text(description="file", placeholder="my_scene.json",
                                     layout=widgets.Layout(width="300px"))
        self.save_button = widgets.Button(description="save", icon="save",
                                          tooltip="write the edited scene as a scenario file")
        self.sliders = {
            "gamma": make_slider(widgets.FloatSlider, "gamma", 0.85, 0.05, 1.0, 0.01),
            "xi": make_slider(widgets.FloatSlider, "xi", 1.0, 0.1, 5.0, 0.05),
            "eta": make_slider(widgets.FloatLogSlider, "eta", 10.0, -2, 3, 0.05,
                           readout_format=".3g", base=10),
            "rho0": make_slider(widgets.FloatSlider, "rho0 (m)", 5.0, 0.5, 20.0, 0.5),
            "fov_deg": make_slider(widgets.FloatSlider, "fov (deg)", 180.0, 10.0, 360.0, 5.0),
            "rays": make_slider(widgets.IntSlider, "rays", 181, 2, 721, 1),
            "max_turn_deg": make_slider(widgets.FloatSlider, "max turn (deg)", 30.0, 1.0,
                                        180.0, 1.0),
            "step": make_slider(widgets.IntSlider, "inspect step t", 0, 0, 1, 1),
        }
        self.vehicle = widgets.ToggleButtons(options=list(VEHICLE_MODELS), description="vehicle",
                                             style={"button_width": "90px"})
        self.sliders["step"].layout.width = "95%"
        self.step_slider = self.sliders["step"]
        self.readout = widgets.HTML()
        self.readout.add_class("lmcore-readout")  # how a browser test finds it

        first = self._open(name_or_path)
        if first is None:  # the requested file does not load: say so, and show the wall
            problem = self.message
            first = load_scenario(bundled_scenarios()["wall"])
        else:
            problem = None
        self.fig.legend(handles=self.view.legend_handles(), loc="outside lower center",
                        ncols=7, fontsize=8, frameon=False)
        self._set_scenario(first)
        if problem:
            self._say(f"{problem} (showing 'wall' instead)", "error")

        for name in ("gamma", "xi", "eta", "rho0", "fov_deg", "rays", "max_turn_deg"):
            self.sliders[name].observe(self._on_param, names="value")
        self.vehicle.observe(self._on_param, names="value")
        self.step_slider.observe(self._on_step, names="value")
        self.dropdown.observe(self._on_dropdown, names="value")
        self.save_button.on_click(self._on_save_clicked)

        params = [self.sliders[k] for k in ("gamma", "xi", "eta", "rho0", "fov_deg", "rays")]
        self.widget = widgets.VBox([
            widgets.HBox([self.dropdown, self.filename, self.save_button]),
            *self._canvas_children(self.fig),
            self.step_slider,
            widgets.HBox(params[:3]), widgets.HBox(params[3:]),
            widgets.HBox([self.vehicle, self.sliders["max_turn_deg"]]),
            self.readout, self.status,
        ])
        self._finish()

    # -- the scene --------------------------------------------------------------------------
    def to_scenario(self) -> Scenario:
        """The edited scene, as a :class:`~lmcore.scenario.Scenario`."""
        return self.scenario

    def summary(self) -> str:
        """The readout as plain text (outcome, stuck step, each method's first alarm)."""
        return summary_text(self.episode)

    def snapshot(self, title: str | None = None, dpi: int = 72) -> bytes:
        """What the explorer shows, as a PNG, drawn on a separate figure.

        For static pages (a saved notebook, an HTML export), where the live canvas is not
        there. The widget's own canvas is not touched (drawing it from a notebook cell is
        what leaves ipympl canvases blank, ipympl #556).

        Parameters
        ----------
        title : str, optional
            A title above both axes.
        dpi : int
            Resolution of the PNG.

        Returns
        -------
        bytes
            PNG data (``IPython.display.Image(explorer.snapshot())`` shows it).
        """
        import io

        from ..plotting import new_figure

        fig, (ax, ax_belief) = new_figure(11.5, 5.6, ncols=2)
        view = SceneView(ax, ax_belief, layers=self.view.layers,
                          belief_legend=self.view.belief_legend)
        view.set_scene(self.scenario)
        view.set_episode(self.scenario, self.episode)
        t = view.show(self.step_slider.value)
        ax.set_title(f"{self.scenario.name}, step {t} of {self.episode.steps} "
                     f"({outcome_text(self.episode)})", fontsize=9)
        fig.legend(handles=view.legend_handles(), loc="outside lower center", ncols=7,
                   fontsize=8, frameon=False)
        if title:
            fig.suptitle(title)
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=dpi)
        return buffer.getvalue()

    def _open(self, name_or_path) -> Scenario | None:
        """Load a bundled name or a file; None (and a status message) when it fails."""
        bundled = bundled_scenarios()
        key = str(name_or_path)
        path = bundled.get(key, Path(name_or_path))
        if key not in bundled and not path.exists() and not path.suffix:
            self._say(f"no bundled scenario named {key!r} (have {', '.join(bundled)}) "
                      "and no such file", "error")
            return None
        try:
            return load_scenario(path)
        except ScenarioError as exc:
            self._say("could not load the scenario: " + "; ".join(exc.problems), "error")
            return None

    @guarded(default=False)
    def load(self, name_or_path) -> bool:
        """Open a bundled scenario or a file; on failure keep the current scene.

        Returns
        -------
        bool
            False when it did not load (``status`` shows the ScenarioError text).
        """
        scenario = self._open(name_or_path)
        if scenario is None:
            return False
        self._set_scenario(scenario)
        return True

    def _set_scenario(self, scenario: Scenario) -> None:
        """Adopt a freshly loaded scenario: controls follow it, then simulate."""
        self._syncing = True
        try:
            self._sync_dropdown(scenario)
            s = self.sliders
            values = {"gamma": scenario.dbf.gamma, "xi": scenario.apf.xi,
                      "eta": scenario.apf.eta, "rho0": scenario.lidar.range,
                      "fov_deg": scenario.lidar.fov_deg, "rays": scenario.lidar.n_rays,
                      "max_turn_deg": scenario.vehicle.max_turn_deg}
            for name, value in values.items():
                sl = s[name]
                if isinstance(sl, widgets.FloatLogSlider):
                    # widen the exponent range to hold the file's value (never clip it)
                    if value > 0:
                        e = math.log10(value)
                        sl.min, sl.max = min(sl.min, math.floor(e)), max(sl.max, math.ceil(e))
                else:
                    sl.min, sl.max = min(sl.min, value), max(sl.max, value)
                sl.value = value
            self.vehicle.value = scenario.vehicle.model
            self.filename.value = f"{scenario.name}_edited.json"  # in the current directory
        finally:
            self._syncing = False
        self._simulate(scenario, reset_step=True)

    def _sync_dropdown(self, scenario: Scenario) -> None:
        bundled = bundled_scenarios()
        path = scenario.path.resolve() if scenario.path is not None else None
        for name, p in bundled.items():
            if path == p.resolve():
                self.dropdown.value = name
                return
        if path is not None:  # a file of the user's: list it too
            options = [(n, n) for n in bundled] + [(path.name, str(path))]
            self.dropdown.options = options
            self.dropdown.value = str(path)

    def _simulate(self, scenario: Scenario, reset_step: bool = True) -> None:
        """Simulate ``scenario``; only then adopt it (a failure keeps the old state)."""
        episode = run_scenario(scenario)
        self.scenario, self.episode = scenario, episode
        new_map = self.view.set_scene(scenario)
        self.view.set_episode(scenario, episode)
        self.drag.set_targets(self.view.drag_targets())
        step = self.step_slider
        self._syncing = True
        try:
            step.max = max(len(episode.records) - 1, 1)
            if reset_step or step.value >= len(episode.records):
                step.value = min(key_step(episode), step.max)
        finally:
            self._syncing = False
        self._show(step.value)
        if new_map and getattr(self, "_ready", False):
            self._freeze_layout()  # a map of another shape: its tick labels need room
        self.readout.value = readout_html(episode)
        notes = param_notes(scenario)
        if notes:
            self._say("; ".join(notes), "warning")
        else:
            self._say(f"{scenario.name}: {outcome_text(episode)}")
        self._redraw()

    def _show(self, t: int) -> None:
        t = self.view.show(t)
        self.ax.set_title(f"{self.scenario.name}, step {t} of {self.episode.steps} "
                          f"({outcome_text(self.episode)})", fontsize=9)

    def _vehicle(self):
        t = min(self.step_slider.value, len(self.episode.records) - 1)
        return self.episode.records[t].position

    # -- actions (each also a control) -----------------------------------------------------
    @guarded(default=False)
    def move_obstacle(self, i: int, dx: float, dy: float) -> bool:
        """Translate obstacle ``i`` by ``(dx, dy)`` metres, re-rasterise and re-simulate.

        Refused (False, with the reason in ``status``) when the obstacle would cover the
        start, the goal or the vehicle at the inspected step, or leave the map entirely.
        """
        self._simulate(moved_obstacle(self.scenario, int(i), float(dx), float(dy),
                                       self._vehicle()))
        return True

    @guarded(default=False)
    def move_start(self, x: float, y: float) -> bool:
        """Put the start at ``(x, y)`` metres; refused inside an obstacle or off the map."""
        self._simulate(moved_point(self.scenario, "start", float(x), float(y)))
        return True

    @guarded(default=False)
    def move_goal(self, x: float, y: float) -> bool:
        """Put the goal at ``(x, y)`` metres; refused inside an obstacle or off the map."""
        self._simulate(moved_point(self.scenario, "goal", float(x), float(y)))
        return True

    @guarded(default=None)
    def show_step(self, t: int) -> int:
        """Inspect step ``t`` (clamped to the episode); returns the step shown."""
        t = int(min(max(int(t), 0), len(self.episode.records) - 1))
        if self.step_slider.value != t:
            self.step_slider.value = t  # the observer draws it
        return t

    @guarded(default=None)
    def save(self, path) -> Path | None:
        """Write the edited scene as a scenario file (``lmcore.scenario.save_scenario``).

        Parameters
        ----------
        path : str or path-like
            Relative paths are relative to the current directory; ``.json`` is added when
            the name has no extension. Files in the bundled ``data/scenarios`` folder are
            never written.

        Returns
        -------
        pathlib.Path or None
            The file written, or None when refused (``status`` says why).
        """
        text = str(path).strip()
        if not text:
            raise Refused("give a file name to save to, e.g. my_scene.json")
        target = Path(text).expanduser()
        if not target.suffix:
            target = target.with_suffix(".json")
        target = (Path.cwd() / target) if not target.is_absolute() else target
        bundled_dir = (data_dir() / "scenarios").resolve()
        if target.resolve().parent == bundled_dir:
            raise Refused(f"{target.name} would go into the bundled scenarios folder "
                          f"({bundled_dir}); choose a file of your own, e.g. in the current "
                          "directory")
        if not target.parent.is_dir():
            raise Refused(f"the folder {target.parent} does not exist")
        try:
            save_scenario(self.scenario, target)
        except OSError as exc:
            raise Refused(f"cannot write {target}: {exc.strerror or exc}") from None
        self._say(f"saved {self.scenario.name!r} to {target}")
        return target

    # -- callbacks ---------------------------------------------------------------------------
    @guarded()
    def _on_param(self, change) -> None:
        if self._syncing:
            return
        s, v = self.scenario, {k: sl.value for k, sl in self.sliders.items()}
        changed = s.with_changes(
            apf=replace(s.apf, xi=float(v["xi"]), eta=float(v["eta"])),
            lidar=replace(s.lidar, range=float(v["rho0"]), fov_deg=float(v["fov_deg"]),
                          n_rays=int(v["rays"])),
            dbf=replace(s.dbf, gamma=float(v["gamma"])),
            vehicle=replace(s.vehicle, model=self.vehicle.value,
                            max_turn_deg=float(v["max_turn_deg"])),
        )
        self._simulate(changed, reset_step=True)

    @guarded()
    def _on_step(self, change) -> None:
        if self._syncing:
            return
        self._show(change["new"])
        self._redraw()

    @guarded()
    def _on_dropdown(self, change) -> None:
        if self._syncing or change["new"] is None:
            return
        self.load(change["new"])

    @guarded()
    def _on_save_clicked(self, _button) -> None:
        self.save(self.filename.value)

    @guarded()
    def _on_drop(self, key, dx, dy) -> None:
        with self._dropping():  # answered by a blit (FigureBlitter)
            self._apply_drop(key, dx, dy)

    def _move_named(self, which: str, x: float, y: float) -> bool:
        return (self.move_start if which == "start" else self.move_goal)(x, y)
