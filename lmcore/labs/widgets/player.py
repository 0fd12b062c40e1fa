"""EpisodePlayer (notebooks 02-04): play an episode step by step."""

from __future__ import annotations

import ipywidgets as widgets

from lmcore.analysis.experiment import run_scenario
from lmcore.scenarios.scenario import Scenario
from .blit import FigureBlitter
from .lab import LabBase, guarded, make_slider, weak_callback
from .readout import format_point, key_step, outcome_text
from .scene import SceneView

__all__ = ["EpisodePlayer"]


class EpisodePlayer(LabBase):
    """Play an episode step by step: LiDAR, forces, the areas of Algorithm 1, the belief.

    Parameters
    ----------
    scenario : Scenario
    episode : Episode, optional
        Simulated with :func:`lmcore.analysis.experiment.run_scenario` when omitted.
    layers : tuple of str
        Any of ``"scan"`` (rays and hits ``S(t)``), ``"forces"`` (``F_att``, ``F_rep``,
        ``F_tot`` at the vehicle), ``"areas"`` (``X_lm``, Group A, AOI / RA / UA of the
        live hypothesis) and ``"belief"`` (a second axes with ``bel_LM(t)`` and a cursor).
    interval : int
        Milliseconds between frames of the Play button.

    Attributes
    ----------
    widget : ipywidgets.VBox
    fig : matplotlib.figure.Figure
    play : ipywidgets.Play
    slider : ipywidgets.IntSlider
        The step shown (``continuous_update=False``; the Play button drives it).
    status : ipywidgets.HTML
    episode : Episode
    """

    LAYERS = ("scan", "forces", "areas", "belief")

    def __init__(self, scenario: Scenario, episode=None,
                 layers=("scan", "forces", "areas", "belief"), interval: int = 60):
        unknown = set(layers) - set(self.LAYERS)
        if unknown:
            raise ValueError(f"unknown layers {sorted(unknown)}; choose from {self.LAYERS}")
        self._init_status()
        self.scenario = scenario
        self.episode = run_scenario(scenario) if episode is None else episode
        with_belief = "belief" in layers
        self.fig = self._new_figure(11.0 if with_belief else 6.5, 5.4)
        if with_belief:
            self.ax, self.ax_belief = self.fig.subplots(1, 2, width_ratios=[1.1, 1.0])
        else:
            self.ax, self.ax_belief = self.fig.add_subplot(), None
        # the belief's legend in the figure's, fixed: an axes legend is redrawn at every
        # step (two thirds of a step's blit); the status line gives the steps
        # and titles that stay: text is what costs most to draw; the status line names the
        # step, X(t) and bel_LM instead
        self.view = SceneView(self.ax, self.ax_belief, layers=layers, belief_legend="figure",
                              step_titles=False)
        self.view.set_scene(scenario)
        self.view.set_episode(scenario, self.episode)
        self.ax.set_title(f"{scenario.name}: {outcome_text(self.episode)}", fontsize=9,
                          parse_math=False)
        if self.ax_belief is not None:
            self.ax_belief.set_title("Dynamic Bayesian filter", fontsize=9)
        self.fig.legend(handles=self.view.legend_handles(), loc="outside lower center",
                        ncols=7, fontsize=8, frameon=False)
        # A step (the slider, Play) is answered by a blit: the axes' ticks and labels and the
        # figure legend drawn once, the step's artists over them (FigureBlitter). Play at
        # 60 ms a step (up to 16 steps a second) then keeps 10 or more in a browser.
        axes = [a for a in (self.ax, self.ax_belief) if a is not None]
        self.frame = FigureBlitter(
            self.fig, axes, refit=[self.ax_belief.xaxis] if self.ax_belief is not None else [],
            fixed=[a.title for a in axes])  # the titles name the episode, not the step
        last = len(self.episode.records) - 1
        self.play = widgets.Play(value=0, min=0, max=last, step=1, interval=interval,
                                 description="play")
        self.slider = make_slider(widgets.IntSlider, "step t", 0, 0, max(last, 1), 1)
        self.slider.add_class("lmcore-step")  # how a browser test finds it
        # A Python-side link: it works in tests and headless runs too (jslink needs a browser).
        self._link = widgets.link((self.play, "value"), (self.slider, "value"))
        self.slider.observe(weak_callback(self._on_step), names="value")
        self.show_step(key_step(self.episode))
        self.widget = widgets.VBox([
            *self._canvas_children(self.fig),
            widgets.HBox([self.play, self.slider]), self.status,
        ])
        self._finish()
        self._free_figure_with_lab()

    @guarded(default=None)
    def show_step(self, t: int) -> int:
        """Show step ``t`` (clamped to the episode); returns the step shown."""
        t = int(min(max(int(t), 0), len(self.episode.records) - 1))
        if self.slider.value != t:
            self.slider.value = t  # the observer draws it
        else:
            self._draw_step(t)
        return t

    def _draw_step(self, t: int) -> None:
        t = self.view.show(t)
        rec = self.episode.records[t]
        belief = f"; {self.view.belief_text}" if self.ax_belief is not None else ""
        self._say(f"step {t} of {self.episode.steps}: X(t) = {format_point(rec.position)} m"
                  f"{belief} ({outcome_text(self.episode)})")
        self._redraw()

    @guarded()
    def _on_step(self, change) -> None:
        with self._blitting():  # answered by a blit once the canvas has been drawn
            self._draw_step(change["new"])
