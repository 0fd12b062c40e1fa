"""Explorer (notebook 06): everything on one screen, with scenario files."""

from __future__ import annotations

from dataclasses import replace
import math
import os
from pathlib import Path

import ipywidgets as widgets

import lmcore

from lmcore.config import VEHICLE_MODELS
from lmcore.analysis.experiment import run_scenario
from lmcore.analysis.scoring import RescoreError, rescorable, rescored
from lmcore.predictors import predictors, spec as predictor_spec
from lmcore.scenarios.scenario import (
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
from .lab import LabBase, Refused, guarded, make_slider, weak_callback, widen_to
from .readout import (caption_html, key_step, outcome_text, readout_html, step_html,
                      step_title, summary_text)
from .scene import SceneView

__all__ = ["Explorer"]

#: The range of a threshold slider by predictor (the default is [0.01, 1]): a hazard of 1
#: is a certainty no calibrated model gives, so its slider stops at 0.99.
THRESHOLD_RANGES = {"hazard": (0.01, 0.99)}


def threshold_slider_key(name: str) -> str:
    """The key in ``Explorer.sliders`` of predictor ``name``'s threshold: ``"gamma"`` for
    the DBF (its parameter's name), ``"<name>_threshold"`` for the others
    (``"lookahead_threshold"``, ``"hazard_threshold"``)."""
    return "gamma" if name == "dbf" else f"{name}_threshold"


def _scored_names() -> list[str]:
    """The registered predictors whose stored trace answers any threshold (the DBF first)."""
    return [s.name for s in predictors() if rescorable(s.name)]


class Explorer(LabBase):
    """Everything on one screen: drag obstacles, start and goal; tune; read; save (notebook 06).

    Parameters
    ----------
    name_or_path : str or path-like
        A bundled scenario name (``lmcore.scenarios.scenario.bundled_scenarios()``) or a scenario file.
        When it does not load, the explorer opens ``"wall"`` and says why in ``status``.

    Attributes
    ----------
    widget : ipywidgets.VBox
        Display this.
    fig : matplotlib.figure.Figure
        Left the map (obstacles, trajectory, start and goal, the vehicle, LiDAR, forces,
        AOI / RA / UA, ``X_lm`` and Group A, the look-ahead's imagined path and its stall
        point at the inspected step); right ``bel_LM(t)`` with the ``gamma`` line, every
        other scored predictor's trace and threshold line (the hazard's ``p(t)``, the
        look-ahead's score) in its registry colour, the stall and every method's alarm.
    sliders : dict of str to ipywidgets slider
        ``"xi"``, ``"eta"``, ``"rho0"`` (sensor range, m), ``"fov_deg"``, ``"rays"``,
        ``"max_turn_deg"`` (the unicycle's largest turn per step) re-simulate; ``"gamma"``
        (the DBF's alarm threshold) re-scores the episode's stored belief trace
        (:meth:`set_gamma`); ``"lookahead_threshold"`` (in [0.01, 1]) and
        ``"hazard_threshold"`` (in [0.01, 0.99]), one for every other registered predictor
        with a score and a threshold (:func:`threshold_slider_key`), re-score that
        predictor's stored trace the same way (:meth:`set_threshold`); ``"step"`` chooses
        the inspected step (also ``step_slider``). All have ``continuous_update=False``.
    vehicle : ipywidgets.ToggleButtons
        The vehicle model, ``"holonomic"`` or ``"unicycle"`` (``lmcore.method.vehicle``);
        re-simulates.
    dropdown : ipywidgets.Dropdown
        The bundled scenarios (plus files loaded by path).
    filename : ipywidgets.Text
        Where the save button writes (relative to the current directory).
    save_button : ipywidgets.Button
    readout : ipywidgets.HTML
        Outcome, stuck step, the thresholds, every method's first alarm, its score at the
        alarm and its predicted place (``X_lm``; the look-ahead's and the hazard's imagined
        stall point); then, at the inspected step, the look-ahead's imagined stall and the
        hazard's ``p`` with its largest feature contributions
        (:func:`~lmcore.labs.widgets.readout.step_lines`).
    status : ipywidgets.HTML
        Messages: refusals and errors in red, notes in amber.
    episode : Episode
        The latest simulation of :meth:`to_scenario` (after a gamma change, the stored one
        re-scored at that gamma: what a simulation at that gamma gives).

    Notes
    -----
    Every action has a method as well as a control (:meth:`move_obstacle`,
    :meth:`move_start`, :meth:`move_goal`, :meth:`set_gamma`, :meth:`set_threshold`,
    :meth:`show_step`,
    :meth:`load`, :meth:`save`);
    like the controls they never raise on a bad request: they return False (or None) and
    say why in ``status``, keeping the last valid scene.
    """

    def __init__(self, name_or_path="wall"):
        self._init_status()
        self._syncing = False  # True while the code itself sets control values
        self.fig = self._new_figure(11.5, 5.6)
        self.ax, self.ax_belief = self.fig.subplots(1, 2, width_ratios=[1.05, 1.0])
        self.view = SceneView(self.ax, self.ax_belief,
                              layers=("scan", "forces", "areas", "lookahead"),
                              belief_legend="figure", step_titles=False, score_traces=True)
        # Titles that stay, and the step in an HTML caption above the canvas: text is what
        # costs most to draw (a 40-character title took 7.5 ms at the lab's 72 dpi, both
        # titles a sixth of a drop's answer), and the browser sets HTML text for nothing.
        self.ax.set_title("the scene: drag an obstacle, the start or the goal", fontsize=9)
        self.ax_belief.set_title("Dynamic Bayesian filter", fontsize=9)
        self.caption = widgets.HTML()
        self.caption.add_class("lmcore-caption")
        # A drop is answered by a blit: the axes' ticks and labels, the titles and the figure
        # legend are drawn once, the scene, the step and the belief over them (FigureBlitter).
        self.frame = FigureBlitter(self.fig, [self.ax, self.ax_belief],
                                   refit=[self.ax_belief.xaxis],
                                   fixed=[self.ax.title, self.ax_belief.title])
        self.drag = DragController(self.ax, weak_callback(self._on_drop),
                                   on_error=weak_callback(self._on_drag_error), frame=self.frame)

        names = list(bundled_scenarios())
        self.dropdown = widgets.Dropdown(options=names, description="scenario",
                                         layout=widgets.Layout(width="240px"))
        self.filename = widgets.Text(description="file", placeholder="my_scene.json",
                                     layout=widgets.Layout(width="300px"))
        self.save_button = widgets.Button(description="save", icon="save",
                                          tooltip="write the edited scene as a scenario file")
        self.overwrite = widgets.Checkbox(value=False, description="overwrite",
                                          indent=False, layout=widgets.Layout(width="100px"),
                                          tooltip="let save replace an existing file")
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
        # One threshold slider per other scored predictor (the registry's, at construction)
        self._thresholds = {"gamma": "dbf"}  # slider key -> predictor name
        for name in _scored_names():
            key = threshold_slider_key(name)
            if key in self.sliders:
                continue
            entry = predictor_spec(name)
            lo, hi = THRESHOLD_RANGES.get(name, (0.01, 1.0))
            self.sliders[key] = make_slider(
                widgets.FloatSlider, f"{entry.label} {entry.threshold}",
                getattr(entry.params(), entry.threshold), lo, hi, 0.01)
            self._thresholds[key] = name
        self.vehicle = widgets.ToggleButtons(options=list(VEHICLE_MODELS), description="vehicle",
                                             style={"button_width": "90px"})
        self.sliders["step"].layout.width = "95%"
        self.step_slider = self.sliders["step"]
        self.readout = widgets.HTML()
        self.readout.add_class("lmcore-readout")  # how a browser test finds it

        self.fig.legend(handles=self.view.legend_handles(), loc="outside lower center",
                        ncols=7, fontsize=8, frameon=False)
        # Whatever the file does (a scenario that fails to load, to simulate or to draw), the
        # constructor shows the wall and says why: docs/lab_api.md promises that fallback.
        first, problem = self._open(name_or_path), None
        if first is None:
            problem = self.message
        elif not self.load(first):
            problem = self.message
            first = None
        if first is None:
            self._set_scenario(load_scenario(bundled_scenarios()["wall"]))
            self._say(f"{problem} (showing 'wall' instead)", "error")

        for name in ("xi", "eta", "rho0", "fov_deg", "rays", "max_turn_deg"):
            self.sliders[name].observe(weak_callback(self._on_param), names="value")
        self.sliders["gamma"].observe(weak_callback(self._on_gamma), names="value")
        for key in self._thresholds:
            if key != "gamma":
                self.sliders[key].observe(weak_callback(self._on_threshold), names="value")
        self.vehicle.observe(weak_callback(self._on_vehicle), names="value")
        self.step_slider.observe(weak_callback(self._on_step), names="value")
        self.dropdown.observe(weak_callback(self._on_dropdown), names="value")
        self.save_button.on_click(weak_callback(self._on_save_clicked))

        params = [self.sliders[k] for k in ("gamma", "xi", "eta", "rho0", "fov_deg", "rays")]
        self.widget = widgets.VBox([
            widgets.HBox([self.dropdown, self.filename, self.save_button, self.overwrite]),
            self.caption,
            *self._canvas_children(self.fig),
            self.step_slider,
            widgets.HBox(params[:3]), widgets.HBox(params[3:]),
            widgets.HBox([self.vehicle, self.sliders["max_turn_deg"]]),
            *([widgets.HBox([self.sliders[k] for k in self._thresholds if k != "gamma"])]
              if len(self._thresholds) > 1 else []),
            self.readout, self.status,
        ])
        self._finish()
        self._free_figure_with_lab()

    # -- the scene --------------------------------------------------------------------------
    def to_scenario(self) -> Scenario:
        """The edited scene, as a :class:`~lmcore.scenarios.scenario.Scenario`."""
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

        from lmcore.labs.plotting import new_figure

        fig, (ax, ax_belief) = new_figure(11.5, 5.6, ncols=2)
        view = SceneView(ax, ax_belief, layers=self.view.layers,
                         belief_legend=self.view.belief_legend,
                         score_traces=self.view.score_traces)
        view.set_scene(self.scenario)
        view.set_episode(self.scenario, self.episode)
        t = view.show(self.step_slider.value)
        ax.set_title(step_title(self.scenario.name, t, self.episode), fontsize=9,
                     parse_math=False)
        fig.legend(handles=view.legend_handles(), loc="outside lower center", ncols=7,
                   fontsize=8, frameon=False)
        if title:
            fig.suptitle(title, parse_math=False)
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=dpi)
        return buffer.getvalue()

    def _open(self, name_or_path) -> Scenario | None:
        """Load a bundled name or a file; None (and a status message) when it fails."""
        bundled = bundled_scenarios()
        if not isinstance(name_or_path, (str, os.PathLike)):  # Explorer(None), Explorer(3)
            self._say(f"not a scenario name or file path: {name_or_path!r} (give a bundled "
                      f"name such as 'wall' or a .json file)", "error")
            return None
        key = str(name_or_path)
        path = bundled.get(key, Path(name_or_path))
        if key not in bundled and not path.exists() and not path.suffix:
            self._say(f"no bundled scenario named {key!r} (have {', '.join(bundled)}) "
                      "and no such file", "error")
            return None
        try:
            return load_scenario(path)
        except ScenarioError as exc:
            self._say("could not load the scenario: " + "; ".join(exc.problems[:5])
                      + (f"; and {len(exc.problems) - 5} more" if len(exc.problems) > 5 else ""),
                      "error")
        except Exception as exc:  # noqa: BLE001 - e.g. Pillow's DecompressionBombError
            first = (str(exc).strip().splitlines() or [""])[0][:300]
            self._say(f"could not load the scenario: {type(exc).__name__}: {first}", "error")
        return None

    @guarded(default=False)
    def load(self, name_or_path) -> bool:
        """Open a bundled scenario or a file (or adopt a Scenario); on failure keep the
        current scene, controls and figure as they were.

        Returns
        -------
        bool
            False when it did not load, simulate or draw (``status`` says why).
        """
        scenario = name_or_path if isinstance(name_or_path, Scenario) else self._open(name_or_path)
        if scenario is None:
            return False
        self._set_scenario(scenario)
        return True

    def _controls(self) -> dict:
        """What :meth:`_set_scenario` changes in the controls, to put it back on a failure."""
        state = {name: (sl.min, sl.max, sl.value) for name, sl in self.sliders.items()}
        state["dropdown"] = (self.dropdown.options, self.dropdown.value)
        state["filename"] = self.filename.value
        return state

    def _restore_controls(self, state: dict) -> None:
        self._syncing = True
        try:
            for name, sl in self.sliders.items():
                lo, hi, value = state[name]
                sl.min, sl.max = min(lo, sl.min), max(hi, sl.max)  # widen, set, then narrow
                sl.value = value
                sl.min, sl.max = lo, hi
            self.dropdown.options, self.dropdown.value = state["dropdown"]
            self.filename.value = state["filename"]
        finally:
            self._syncing = False

    def _set_scenario(self, scenario: Scenario) -> None:
        """Adopt a freshly loaded scenario: controls follow it, then simulate; when anything
        fails, the controls are put back and the old scene stays (see :meth:`_simulate`)."""
        before = self._controls()
        self._syncing = True
        try:
            self._sync_dropdown(scenario)
            values = {"gamma": scenario.dbf.gamma, "xi": scenario.apf.xi,
                      "eta": scenario.apf.eta, "rho0": scenario.lidar.range,
                      "fov_deg": scenario.lidar.fov_deg, "rays": scenario.lidar.n_rays,
                      "max_turn_deg": scenario.vehicle.max_turn_deg}
            for key, name in self._thresholds.items():
                if key != "gamma":
                    values[key] = getattr(scenario.params(name),
                                          predictor_spec(name).threshold)
            for name, value in values.items():
                widen_to(self.sliders[name], value)  # never clip the file's value
            self.vehicle.value = scenario.vehicle.model
            self.filename.value = f"{scenario.name}_edited.json"  # in the current directory
        finally:
            self._syncing = False
        try:
            self._simulate(scenario, reset_step=True)
        except BaseException:
            self._restore_controls(before)
            raise

    def _sync_dropdown(self, scenario: Scenario) -> None:
        """The dropdown lists the bundled scenarios, and the scene's own file while it is
        one of the user's that exists (a file loaded earlier, then deleted, is dropped)."""
        bundled = bundled_scenarios()
        options = [(n, n) for n in bundled]
        path = scenario.path.resolve() if scenario.path is not None else None
        mine = path is not None and path.is_file() and all(path != p.resolve()
                                                            for p in bundled.values())
        if mine:  # a file of the user's: list it too
            options.append((path.name, str(path)))
        if list(self.dropdown.options) != options:
            self.dropdown.options = options
        for name, p in bundled.items():
            if path == p.resolve():
                self.dropdown.value = name
                return
        if mine:
            self.dropdown.value = str(path)

    def _simulate(self, scenario: Scenario, reset_step: bool = True, key: str = "dbf") -> None:
        """Simulate ``scenario``; only then adopt it. A failure while simulating changes
        nothing; one while drawing puts the last valid scene back before it propagates.

        ``run_scenario`` keeps what only drawing needs (``keep_areas=True``): the DBF's
        areas, the look-ahead's imagined paths, the hazard's contributions."""
        self._adopt_or_restore(scenario, run_scenario(scenario, keep_areas=True), reset_step,
                               key)

    def _adopt_or_restore(self, scenario: Scenario, episode, reset_step: bool,
                          key: str = "dbf") -> None:
        """:meth:`_adopt`; when drawing fails, the last valid scene is put back first."""
        old = (getattr(self, "scenario", None), getattr(self, "episode", None),
               self.step_slider.value)
        try:
            self._adopt(scenario, episode, reset_step, key=key)
        except BaseException:
            if old[0] is not None:
                self._adopt(old[0], old[1], reset_step=False, show_t=old[2])
            raise

    def _adopt(self, scenario: Scenario, episode, reset_step: bool, show_t: int | None = None,
               key: str = "dbf"):
        """Show ``scenario`` and its ``episode``: the view, the drag targets, the controls;
        with ``reset_step``, the inspected step is predictor ``key``'s alarm."""
        self.scenario, self.episode = scenario, episode
        self._readout_table = readout_html(episode)
        new_map = self.view.set_scene(scenario)
        self.view.set_episode(scenario, episode)
        self.drag.set_targets(self.view.drag_targets())
        step = self.step_slider
        self._syncing = True
        try:
            step.max = max(len(episode.records) - 1, 1)
            if show_t is not None:
                step.value = min(show_t, step.max)
            elif reset_step or step.value >= len(episode.records):
                step.value = min(key_step(episode, key), step.max)
        finally:
            self._syncing = False
        self._show(step.value)
        if new_map and getattr(self, "_ready", False):
            self._freeze_layout()  # a map of another shape: its tick labels need room
        notes = param_notes(scenario)
        if notes:
            self._say("; ".join(notes), "warning")
        else:
            self._say(f"{scenario.name}: {outcome_text(episode)}")
        self._redraw()

    def _show(self, t: int) -> None:
        t = self.view.show(t)
        self.caption.value = caption_html(self.scenario.name, t, self.episode,
                                          self.view.belief_text)
        # the episode's table, then what the look-ahead and the hazard say at this step
        readout = self._readout_table + step_html(self.episode, t)
        if self.readout.value != readout:
            self.readout.value = readout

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

    @guarded(default=False)
    def set_gamma(self, gamma: float) -> bool:
        """Judge the DBF's alarm by the threshold ``gamma``, without simulating again.

        Nothing in the Bayesian predictor but its alarm depends on ``gamma``, so the
        episode's stored belief trace is re-scored
        (:func:`lmcore.analysis.scoring.rescored_episode`): the readout, the ``gamma`` line,
        the DBF's alarm line and the inspected step (the new alarm, as after any change)
        follow, and ``to_scenario().dbf.gamma`` is ``gamma`` (the scene is not validated
        again: nothing else in it changed). The gamma slider calls this (and shows
        ``gamma``); only when the DBF's alarm stops the robot (the scenario's
        ``halt_on_prediction``) does the trajectory depend on ``gamma``, and the scenario
        is simulated again. :meth:`set_threshold` for the DBF.

        Parameters
        ----------
        gamma : float
            The alarm threshold on ``bel_LM``, in (0, 1] (dimensionless).

        Returns
        -------
        bool
            False when refused (``status`` says why): ``gamma`` outside (0, 1].
        """
        return self._set_threshold("dbf", gamma)

    @guarded(default=False)
    def set_threshold(self, name: str, value: float) -> bool:
        """Judge predictor ``name``'s alarm by the threshold ``value``, without simulating
        again.

        For a registered predictor with a per-step ``score`` and a ``threshold`` in its
        registry entry (the DBF's ``gamma`` on ``bel_LM``, the look-ahead's ``threshold``
        on its ``score``, the hazard's ``threshold`` on ``p(t)``), only the alarm depends
        on the threshold, so the episode's stored trace is re-scored
        (:func:`lmcore.analysis.scoring.rescored`): the readout, the predictor's threshold
        and alarm lines, and the inspected step (its new alarm, else the last step) follow;
        ``to_scenario()`` holds the new value (its section of the file, e.g.
        ``ours.lookahead.threshold``). Its slider (``sliders[threshold_slider_key(name)]``)
        calls this and shows ``value``. When that predictor's alarm stops the robot (the
        DBF's, with the scenario's ``halt_on_prediction``) the scenario is simulated again.

        Parameters
        ----------
        name : str
            ``"dbf"``, ``"lookahead"``, ``"hazard"`` or any other re-scorable predictor
            (:func:`lmcore.analysis.scoring.rescorable`).
        value : float
            The threshold (dimensionless), within its schema's bounds ((0, 1] for all
            three).

        Returns
        -------
        bool
            False when refused (``status`` says why): an unknown predictor, or ``value``
            out of bounds.
        """
        return self._set_threshold(name, value)

    def _set_threshold(self, name: str, value: float) -> bool:
        """:meth:`set_threshold` unguarded (the two public methods guard it)."""
        if not rescorable(name) or threshold_slider_key(name) not in self._thresholds:
            raise Refused(f"{name!r} has no threshold slider here (have "
                          f"{', '.join(self._thresholds.values())})")
        entry = predictor_spec(name)
        value = float(value)
        _check_threshold(entry, value)
        s = self.scenario
        try:
            episode = rescored(self.episode, name, value,
                               halt_on="dbf" if s.halt_on_prediction else None)
        except RescoreError:  # its alarm stops the robot: the trajectory changes
            changed = replace(s.params(name), **{entry.threshold: value})
            self._simulate(s.with_changes(**{name: changed}), key=name)
        else:
            # the readout first: a browser shows it while the canvas is being redrawn
            self.readout.value = (readout_html(episode)
                                  + step_html(episode, key_step(episode, name)))
            self._adopt_or_restore(_with_threshold(s, name, value), episode, reset_step=True,
                                   key=name)
        slider = self.sliders[threshold_slider_key(name)]
        if slider.value != value:
            self._syncing = True
            try:
                widen_to(slider, value)
            finally:
                self._syncing = False
        return True

    @guarded(default=None)
    def show_step(self, t: int) -> int:
        """Inspect step ``t`` (clamped to the episode); returns the step shown."""
        t = int(min(max(int(t), 0), len(self.episode.records) - 1))
        if self.step_slider.value != t:
            self.step_slider.value = t  # the observer draws it
        return t

    @guarded(default=None)
    def save(self, path, overwrite: bool | None = None) -> Path | None:
        """Write the edited scene as a scenario file (``lmcore.scenarios.scenario.save_scenario``).

        Parameters
        ----------
        path : str or path-like
            Relative paths are relative to the current directory; ``.json`` is added when
            the name has no extension, and any other extension is refused (a scenario file
            is JSON: a notebook, a map or a module is never written over). Nothing is
            written inside the lmcore package or the repository's ``data`` folder.
        overwrite : bool, optional
            Replace an existing file (default: the ``overwrite`` checkbox, unticked: an
            existing file is refused).

        Returns
        -------
        pathlib.Path or None
            The file written, or None when refused (``status`` says why).
        """
        text = str(path).strip()
        if not text:
            raise Refused("give a file name to save to, e.g. my_scene.json")
        target = Path(text).expanduser()
        if target.is_dir():
            raise Refused(f"{target} is a folder; give a file name, e.g. {target / 'scene.json'}")
        if not target.suffix:
            target = target.with_suffix(".json")
        if target.suffix.lower() != ".json":
            raise Refused(f"{target.name}: a scenario file ends in .json (got "
                          f"{target.suffix!r}); choose a name like my_scene.json")
        target = (Path.cwd() / target) if not target.is_absolute() else target
        where = target.resolve()
        for protected, what in ((data_dir().resolve(), "the repository's data folder"),
                                (Path(lmcore.__file__).resolve().parent, "the lmcore package")):
            if where == protected or protected in where.parents:
                raise Refused(f"{target.name} would go into {what} ({protected}); choose a "
                              "file of your own, e.g. in the current directory")
        if target.is_dir():  # e.g. a folder named "x.json"
            raise Refused(f"{target} is a folder; give a file name, e.g. {target / 'scene.json'}")
        if not target.parent.is_dir():
            raise Refused(f"the folder {target.parent} does not exist")
        overwrite = self.overwrite.value if overwrite is None else bool(overwrite)
        if target.exists() and not overwrite:
            raise Refused(f"{target} exists; tick 'overwrite' (or pass overwrite=True) to "
                          "replace it")
        try:
            save_scenario(self.scenario, target, overwrite=overwrite)
        except FileExistsError:
            raise Refused(f"{target} exists; tick 'overwrite' (or pass overwrite=True) to "
                          "replace it") from None
        except OSError as exc:
            raise Refused(f"cannot write {target}: {exc.strerror or exc}") from None
        self._say(f"saved {self.scenario.name!r} to {target}")
        return target

    # -- callbacks ---------------------------------------------------------------------------
    @guarded()
    def _on_gamma(self, change) -> None:
        """The gamma slider moved: re-score (:meth:`set_gamma`), answered by a blit (the
        canvas is on screen: only the belief axes and the step's layers change); refused,
        the slider goes back."""
        self._rescore_from(change, self.set_gamma)

    @guarded()
    def _on_threshold(self, change) -> None:
        """A threshold slider of another scored predictor moved: re-score that predictor
        (:meth:`set_threshold`), answered by a blit as the gamma slider is; refused, the
        slider goes back."""
        if self._syncing:
            return
        name = next(n for k, n in self._thresholds.items()
                    if self.sliders[k] is change["owner"])
        self._rescore_from(change, lambda value: self.set_threshold(name, value))

    def _rescore_from(self, change, rescore) -> None:
        """Re-score by ``rescore(new value)`` inside a blit; put the slider back if refused."""
        if self._syncing:
            return
        with self._blitting():
            done = rescore(change["new"])
        if not done:
            self._syncing = True
            try:
                change["owner"].value = change["old"]
            finally:
                self._syncing = False

    @guarded()
    def _on_vehicle(self, change) -> None:
        """The vehicle model toggled: re-simulate with that model (max_turn_deg as the scene has it)."""
        if self._syncing:
            return
        s = self.scenario
        self._simulate(s.with_changes(vehicle=replace(s.vehicle, model=change["new"])))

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
        with self._blitting():  # answered by a blit (FigureBlitter)
            self._apply_drop(key, dx, dy)

    def _move_named(self, which: str, x: float, y: float) -> bool:
        return (self.move_start if which == "start" else self.move_goal)(x, y)


def _check_threshold(entry, value: float) -> None:
    """:class:`Refused` unless ``value`` is within the bounds the predictor's schema gives
    its threshold (the same check a scenario file's value gets)."""
    rule = entry.schema.get("properties", {}).get(entry.threshold, {})
    lo = rule.get("exclusiveMinimum", rule.get("minimum", -math.inf))
    hi = rule.get("maximum", rule.get("exclusiveMaximum", math.inf))
    ok = (math.isfinite(value)
          and (value > lo if "exclusiveMinimum" in rule else value >= lo)
          and (value < hi if "exclusiveMaximum" in rule else value <= hi))
    if not ok:
        what = entry.threshold if entry.name == "dbf" else f"the {entry.label} {entry.threshold}"
        left = "(" if "exclusiveMinimum" in rule else "["
        right = ")" if "exclusiveMaximum" in rule else "]"
        raise Refused(f"{what} must be in {left}{lo:g}, {hi:g}{right} (got {value:g})")


def _with_threshold(scenario: Scenario, name: str, value: float) -> Scenario:
    """``scenario`` with predictor ``name``'s threshold replaced, everything else the same
    objects.

    A ``dataclasses.replace`` of the frozen scenario: no re-validation, no re-rasterising
    (``Scenario.with_changes`` does both, ~ms); a threshold within its schema's bounds
    (:func:`_check_threshold`) is valid in any scenario.
    """
    params = replace(scenario.params(name), **{predictor_spec(name).threshold: value})
    return replace(scenario, predictor_params={**scenario.predictor_params, name: params})

