"""The scene on a map axes, and one step of an episode on it (shared by the three labs)."""

from __future__ import annotations

import functools
import math

from matplotlib.lines import Line2D
from matplotlib.patches import Patch
import numpy as np

from lmcore.predictors import predictors
from lmcore.labs.plotting import (
    COLORS,
    aoi_edge,
    area_image,
    draw_belief,
    draw_forces,
    draw_grid,
    draw_obstacles,
    draw_start_goal,
    draw_trajectory,
    force_arrow_data,
    scan_segments,
)
from lmcore.scenarios.scenario import Scenario
from .drag import DragTarget
from .geometry import obstacle_distance

__all__ = ["SceneView", "record_at"]


def _other_predictors():
    """The registered predictors other than the DBF, whose first alarms are drawn as
    lines in the belief plot in their registry colour (the DBF's is COLORS["belief"])."""
    return [s for s in predictors() if s.name != "dbf"]


def _scored_predictors():
    """The registered predictors other than the DBF with a per-step score and a threshold
    on it (the look-ahead's ``score``, the hazard's ``p(t)``): their traces and threshold
    lines share the belief axes with ``bel_LM(t)`` (all are in [0, 1])."""
    return [s for s in _other_predictors() if s.score is not None and s.threshold is not None]


def _colour_of(name: str, fallback: str) -> str:
    """A registered predictor's colour, or ``fallback`` when it is not registered."""
    return next((s.colour for s in predictors() if s.name == name), fallback)


def record_at(predictor, t: int):
    """The predictor's record of step ``t``, or None (records are one per step from 0,
    ``.t == step``; a halted or shorter trace has none for the later steps)."""
    if predictor is None:
        return None
    records = predictor.records
    if t < len(records) and records[t].t == t:
        return records[t]
    return next((r for r in records if r.t == t), None)


#: The vehicle at the inspected step: hollow, so the goal shows through at the last step.
_VEHICLE_STYLE = dict(marker="o", ms=9, mfc="none", mec=COLORS["trajectory"], mew=2.0)


class SceneView:
    """Map axes artists: the ROS map, obstacle patches, start and goal, trajectory, and the
    per-step layers (vehicle, scan, forces, areas of Algorithm 1, ``X_lm``, the look-ahead's
    imagined path), all updated in place. The belief axes (optional) holds ``bel_LM(t)``,
    ``gamma`` and a step cursor; with ``score_traces`` also every other scored predictor's
    trace and threshold (:func:`_scored_predictors`: the hazard's ``p(t)``, the look-ahead's
    score), in its registry colour.

    The ``"lookahead"`` layer draws, at the inspected step, the path the look-ahead
    imagined from the real pose (``LookaheadRecord.path``, kept when the episode was
    simulated with ``keep_areas=True``) as a dashed line in its registry colour, and its
    imagined stall point ``x_lm`` as an ``x`` (or, when it imagines no stall, its last
    imagined position ``end`` as a small dot).

    ``belief_legend="axes"`` puts a legend in the belief axes whose labels carry the steps
    (``stuck at step 108``); ``"figure"`` leaves it out and :meth:`legend_handles` adds
    fixed entries for the figure's legend instead (the Explorer: its readout gives the
    numbers, and a fixed legend is drawn once, not at every drop)."""

    def __init__(self, ax, ax_belief=None, layers=("scan", "forces", "areas"),
                 ray_every: int = 4, belief_legend: str = "axes", step_titles: bool = True,
                 score_traces: bool = False):
        self.step_titles = step_titles
        self.score_traces = score_traces  # the belief axes' title names the step and bel_LM
        if belief_legend not in ("axes", "figure"):
            raise ValueError(f"belief_legend is 'axes' or 'figure', not {belief_legend!r}")
        self.ax, self.ax_belief = ax, ax_belief
        self.layers = set(layers)
        self.ray_every = ray_every
        self.belief_legend = belief_legend
        self.scenario: Scenario | None = None
        self.episode = None
        self.base_image = None
        self.obstacle_patches: list = []
        self._edge_hyp = None   # the hypothesis whose AOI outline (edge cells) ...
        self._edge = None       # ... this is
        self.cursor = None
        self._extent = None
        self._belief_xlim = None  # the belief axes' window (steps), kept across episodes

    # -- the scene ------------------------------------------------------------------------
    def set_scene(self, scenario: Scenario, highlight: int | None = None) -> bool:
        """Draw (or redraw in place) what belongs to the scene, not the episode.

        Returns
        -------
        bool
            Whether the map's extent changed (the figure may need a new layout).
        """
        ax = self.ax
        if self.base_image is None:
            self.base_image = draw_grid(ax, scenario.base_grid)
            self.start_artist, self.goal_artist = draw_start_goal(
                ax, scenario.start, scenario.goal)
            self.trajectory = draw_trajectory(ax, np.zeros((0, 2)))
            (self.vehicle,) = ax.plot([], [], ls="none", zorder=9, label="vehicle",
                                      **_VEHICLE_STYLE)
            self._make_step_artists()
        elif scenario.base_grid is not self.scenario.base_grid:
            # a new map (edits keep the base grid object): the image draw_grid makes
            g = scenario.base_grid
            rgba = np.zeros(g.occupied.shape + (4,))
            rgba[g.occupied] = (0.13, 0.13, 0.13, 1.0)
            self.base_image.set_data(rgba)
            self.base_image.set_extent(g.extent)
        self.start_artist.set_data([scenario.start[0]], [scenario.start[1]])
        self.goal_artist.set_data([scenario.goal[0]], [scenario.goal[1]])
        # A blank base map is all transparent: skip its 800 x 800 resampling at every draw.
        self.base_image.set_visible(bool(scenario.base_grid.occupied.any()))
        extent = tuple(scenario.grid.extent)
        new_extent = extent != self._extent
        if new_extent:  # a new map: fit it (an edit keeps the user's zoom)
            ax.set_xlim(extent[0], extent[1])
            ax.set_ylim(extent[2], extent[3])
            self._extent = extent
        for p in self.obstacle_patches:
            p.remove()
        self.obstacle_patches = draw_obstacles(ax, scenario.obstacles)
        if highlight is not None and 0 <= highlight < len(self.obstacle_patches):
            self.obstacle_patches[highlight].set_edgecolor(COLORS["start"])
            self.obstacle_patches[highlight].set_linewidth(2.0)
        self.scenario = scenario
        return new_extent

    def drag_targets(self, obstacles=None) -> list[DragTarget]:
        """Start, goal and the obstacles (all, or the indices given) as drag targets."""
        s = self.scenario
        px = self._distance
        targets = [
            DragTarget("start", self.start_artist, lambda x, y: px(s.start, x, y), 0),
            DragTarget("goal", self.goal_artist, lambda x, y: px(s.goal, x, y), 0),
        ]
        indices = range(len(s.obstacles)) if obstacles is None else obstacles
        for i in indices:
            o = s.obstacles[i]
            targets.append(DragTarget(("obstacle", i), self.obstacle_patches[i],
                                      functools.partial(obstacle_distance, o), 1))
        return targets

    @staticmethod
    def _distance(point, x, y) -> float:
        return math.hypot(x - point[0], y - point[1])

    # -- the episode -----------------------------------------------------------------------
    def _make_step_artists(self) -> None:
        ax = self.ax
        # AOI / RA / UA shading: a 1x1 transparent image until a hypothesis exists
        self.area_img = ax.imshow(np.zeros((1, 1, 4)), origin="lower", extent=(0, 1, 0, 1),
                                  interpolation="nearest", zorder=1.5, visible=False)
        (self.projection,) = ax.plot([], [], "--", color=COLORS["x_lm"], lw=1, zorder=5)
        self.group_a = ax.scatter(np.zeros(0), np.zeros(0), s=3, color=COLORS["group_a"],
                                  zorder=4.5, label="Group A")
        (self.x_lm,) = ax.plot([], [], "X", color=COLORS["x_lm"], ms=11, mec="k", zorder=8,
                               label="X_lm")
        if "scan" in self.layers:
            from matplotlib.collections import LineCollection

            self.rays = LineCollection([], colors=COLORS["ray"], linewidths=0.5, alpha=0.6,
                                       zorder=2)
            ax.add_collection(self.rays)
            self.hits = ax.scatter(np.zeros(0), np.zeros(0), s=4, color=COLORS["hit"],
                                   zorder=3, label="S(t)")
        if "lookahead" in self.layers:
            colour = _colour_of("lookahead", COLORS["trajectory"])
            (self.look_path,) = ax.plot([], [], "--", color=colour, lw=1.4, zorder=6.5,
                                        label="imagined path")
            (self.look_stall,) = ax.plot([], [], ls="none", marker="x", ms=10, mew=2.5,
                                         color=colour, zorder=8.5, label="imagined stall")
            (self.look_end,) = ax.plot([], [], ls="none", marker="o", ms=4, color=colour,
                                       zorder=8.5, label="imagined end")
        self.forces = None  # a quiver needs a record: made at the first step shown

    def set_episode(self, scenario: Scenario, episode) -> None:
        """Trajectory and belief trace of a new episode (the step layers follow in show)."""
        self.scenario, self.episode = scenario, episode
        self.trajectory.set_data(*episode.positions().T)
        if self.ax_belief is not None:
            self._draw_belief_axes()

    def _make_belief_artists(self, gamma: float) -> None:
        """The belief axes' artists, made once with the existing helper and then updated in
        place (clearing the axes would rebuild its ticks: a third of a redraw)."""
        ax = self.ax_belief
        self.belief_artists = draw_belief(ax, [], gamma, stuck_step=0, alarm_step=0)
        if self.belief_legend != "axes":
            ax.get_legend().remove()
        for spec in _other_predictors():
            self.belief_artists[spec.name] = ax.axvline(0, color=spec.colour, ls="-.", lw=1.2)
        if self.score_traces:
            for spec in _scored_predictors():
                (self.belief_artists[spec.name + "_score"],) = ax.plot(
                    [], [], color=spec.colour, lw=1.3, alpha=0.9, label=spec.label)
                self.belief_artists[spec.name + "_threshold"] = ax.axhline(
                    0, color=spec.colour, ls=":", lw=1.2)
        self.cursor = ax.axvline(0, color="k", lw=0.8, alpha=0.6)
        self.no_hypothesis = ax.text(0.5, 0.5, "no hypothesis: Algorithm 1 never started one",
                                     transform=ax.transAxes, ha="center", va="center",
                                     fontsize=9, color=COLORS["gamma"])

    def _draw_belief_axes(self) -> None:
        """``bel_LM(t)``, ``gamma``, the stall and every method's first alarm of the episode."""
        ax, ep = self.ax_belief, self.episode
        dbf = ep.predictors.get("dbf")
        records = dbf.records if dbf is not None else []
        gamma = dbf.params.gamma if dbf is not None else self.scenario.dbf.gamma
        if self.cursor is None:
            self._make_belief_artists(gamma)
        art = self.belief_artists
        art["belief"].set_data([r.t for r in records], [r.bel_lm for r in records])
        art["gamma"].set_ydata([gamma, gamma])
        art["gamma"].set_label(f"gamma = {gamma:.2f}")
        lines = [("stall", ep.stuck_step, "stuck at step {}")]
        lines += [(name, a.step if a is not None else None, label + " alarm at step {}")
                  for name, label, a in (
                      ("alarm", "DBF", dbf.alarm if dbf is not None else None),
                      *((s.name, s.label, ep.predictions.get(s.name))
                        for s in _other_predictors()))]
        for key, step, label in lines:
            if key not in art:  # a predictor registered after these artists were made
                continue
            art[key].set_visible(step is not None)
            if step is not None:
                art[key].set_xdata([step, step])
                art[key].set_label(label.format(step))
        if self.score_traces:
            self._draw_score_traces()
        # Zoom on the life of the hypotheses, where the belief moves (show() widens the
        # view when the inspected step lies before it). The window starts at a whole ten
        # and ends 3 steps after one: an edit that shifts the episode by a step or two
        # keeps the axis and its ticks, and no tick label sits on the right end, where it
        # would stick out of the axes (by more or less, as the episode changes).
        # The window grows to hold the new episode and is kept while the episode fills most
        # of it: a drag back and forth then keeps the axis (else its ticks are redrawn, a
        # fifth of the answer to a drop in the lab).
        active = [r.t for r in records if r.active]
        lo = max(0, active[0] - 10) if active else 0
        self._belief_xlim = _belief_window((_tens_below(lo), _tens_above(max(ep.steps, 1)) + 3),
                                           self._belief_xlim)
        _set_xlim(ax, self._belief_xlim)
        self.no_hypothesis.set_visible(not active)
        if self.belief_legend == "axes":
            shown = [a for key, a in art.items() if a.get_visible()]
            ax.legend(handles=shown, loc="best", fontsize=8)

    def _draw_score_traces(self) -> None:
        """Each scored predictor's trace and threshold line, updated in place (hidden when
        the episode has no such predictor)."""
        art, ep = self.belief_artists, self.episode
        for spec in _scored_predictors():
            trace, line = art.get(spec.name + "_score"), art.get(spec.name + "_threshold")
            if trace is None:  # registered after these artists were made
                continue
            predictor = ep.predictors.get(spec.name)
            shown = predictor is not None
            trace.set_visible(shown)
            line.set_visible(shown)
            if not shown:
                continue
            records = predictor.records
            trace.set_data([r.t for r in records], [getattr(r, spec.score) for r in records])
            level = float(getattr(predictor.params, spec.threshold))
            line.set_ydata([level, level])
            line.set_label(f"{spec.label} {spec.threshold} = {level:.2f}")

    def show(self, t: int) -> int:
        """The layers of step ``t`` (clamped to the episode), in place."""
        ep = self.episode
        t = int(min(max(t, 0), len(ep.records) - 1))
        rec = ep.records[t]
        self.vehicle.set_data([rec.position[0]], [rec.position[1]])
        rho0 = self.scenario.lidar.range
        if "scan" in self.layers:
            self.rays.set_segments(scan_segments(rec, rho0)[::self.ray_every])
            self.hits.set_offsets(rec.points if len(rec.points) else np.zeros((0, 2)))
        if "forces" in self.layers:
            self._show_forces(rec, length=min(4.0, rho0 / 2))
        if "areas" in self.layers:
            self._show_areas(t)
        if "lookahead" in self.layers:
            self._show_lookahead(t)
        if self.cursor is not None:
            self.cursor.set_xdata([t, t])
            lo, hi = self._belief_xlim
            _set_xlim(self.ax_belief, (min(lo, _tens_below(max(0, t - 5))), hi))
            dbf = ep.predictors.get("dbf")
            b = dbf.records[t].bel_lm if dbf is not None and t < len(dbf.records) else math.nan
            belief = "no hypothesis" if math.isnan(b) else f"bel_LM = {b:.3f}"
            self.belief_text = f"step {t}: {belief}"
            if self.step_titles:
                self.ax_belief.set_title(f"Dynamic Bayesian filter; {self.belief_text}",
                                         fontsize=9)
        return t

    def _show_forces(self, rec, length: float) -> None:
        vec = force_arrow_data(rec, length)
        u = [vec[k][0] for k in ("f_att", "f_rep", "f_tot")]
        v = [vec[k][1] for k in ("f_att", "f_rep", "f_tot")]
        if self.forces is None:
            self.forces = draw_forces(self.ax, rec, length)
            self.forces.width = 0.009  # a little bolder than the static figures: read at a glance
        else:
            self.forces.set_offsets(np.repeat(rec.position[None, :], 3, axis=0))
            self.forces.set_UVC(u, v)

    def _show_lookahead(self, t: int) -> None:
        """The look-ahead's imagined path and its stall point (or end) at step ``t``."""
        rec = record_at(self.episode.predictors.get("lookahead"), t)
        path = None if rec is None else rec.path
        self.look_path.set_visible(path is not None)
        if path is not None:
            self.look_path.set_data(path[:, 0], path[:, 1])
        stall = rec is not None and rec.x_lm is not None
        self.look_stall.set_visible(stall)
        self.look_end.set_visible(rec is not None and not stall)
        if stall:
            self.look_stall.set_data([rec.x_lm[0]], [rec.x_lm[1]])
        elif rec is not None:
            self.look_end.set_data([rec.end[0]], [rec.end[1]])

    def _show_areas(self, t: int) -> None:
        dbf = self.episode.predictors.get("dbf")
        hyp, rec = None, None
        if dbf is not None and t < len(dbf.records):
            rec = dbf.records[t]
            if rec.active:
                hyp = next((h for h in dbf.hypotheses if h.t0 == rec.t0), None)
        for artist in (self.area_img, self.projection, self.group_a, self.x_lm):
            artist.set_visible(hyp is not None)
        if hyp is None:
            return
        if self._edge_hyp is not hyp:  # the AOI is fixed for a hypothesis: outline it once
            self._edge_hyp, self._edge = hyp, aoi_edge(hyp.aoi)
        # The AOI outline is the AOI's edge cells, in the same image as RA and UA: one
        # image is cheaper to redraw than an image and a contour (and needs no contouring).
        self.area_img.set_data(area_image(hyp, rec.ra, outline=COLORS["aoi"],
                                          outline_mask=self._edge))
        self.area_img.set_extent(hyp.raster.extent)
        self.projection.set_data([hyp.x_t0[0], hyp.x_lm[0]], [hyp.x_t0[1], hyp.x_lm[1]])
        self.group_a.set_offsets(hyp.group_a)
        self.x_lm.set_data([hyp.x_lm[0]], [hyp.x_lm[1]])

    def legend_handles(self) -> list:
        """Proxy artists for a figure legend of the map, and of the belief axes with
        ``belief_legend="figure"`` (fixed, so drawn once)."""
        h = [
            Patch(facecolor=COLORS["obstacle"], label="obstacle"),
            Line2D([], [], color=COLORS["trajectory"], lw=1.5, label="trajectory"),
            Line2D([], [], ls="none", marker="s", color=COLORS["start"], label="start"),
            Line2D([], [], ls="none", marker="o", color=COLORS["goal"], label="goal"),
            Line2D([], [], ls="none", label="vehicle at step t", **_VEHICLE_STYLE),
        ]
        if "scan" in self.layers:
            h.append(Line2D([], [], ls="none", marker=".", color=COLORS["hit"],
                            label="LiDAR hits S(t)"))
        if "forces" in self.layers:
            h += [Line2D([], [], color=COLORS[k], lw=2, label=lab) for k, lab in
                  (("f_att", "F_att"), ("f_rep", "F_rep"), ("f_tot", "F_tot"))]
        if "areas" in self.layers:
            h += [
                Patch(facecolor=COLORS["ra"], alpha=0.35, label="RA (recognised)"),
                Patch(facecolor=COLORS["ua"], alpha=0.45, label="UA (unknown)"),
                Line2D([], [], color=COLORS["aoi"], lw=1, label="AOI outline"),
                Line2D([], [], ls="none", marker="X", color=COLORS["x_lm"], mec="k",
                       label="X_lm"),
                Line2D([], [], ls="none", marker=".", color=COLORS["group_a"],
                       label="Group A"),
            ]
        if "lookahead" in self.layers:
            colour = self.look_path.get_color() if hasattr(self, "look_path") else \
                _colour_of("lookahead", COLORS["trajectory"])
            h += [Line2D([], [], color=colour, ls="--", lw=1.4, label="imagined path"),
                  Line2D([], [], ls="none", marker="x", mew=2, color=colour,
                         label="imagined stall")]
        if self.ax_belief is not None and self.belief_legend == "figure":
            # the belief axes' lines, with fixed labels (the steps are in the readout)
            h += [
                Line2D([], [], color=COLORS["belief"], lw=2, label="bel_LM(t)"),
                Line2D([], [], color=COLORS["gamma"], ls="--", lw=1, label="gamma (threshold)"),
                Line2D([], [], color=COLORS["stall"], lw=1, label="stuck step"),
                Line2D([], [], color=COLORS["belief"], ls=":", lw=1.5, label="DBF alarm"),
                *(Line2D([], [], color=spec.colour, ls="-.", lw=1.2, label=spec.label + " alarm")
                  for spec in _other_predictors()),
            ]
            if self.score_traces:
                h += [Line2D([], [], color=spec.colour, lw=1.3,
                             label=f"{spec.label} score")
                      for spec in _scored_predictors()]
        return h


def _tens_below(t: float) -> int:
    return int(math.floor(t / 10.0) * 10)


def _tens_above(t: float) -> int:
    return int(math.ceil(t / 10.0) * 10)


def _belief_window(needed: tuple, kept: tuple | None) -> tuple:
    """The belief axes' x limits (steps): the union of ``kept`` (the current window) and
    ``needed`` while that is at most 1.5 times as wide as ``needed`` plus 20 steps, else
    ``needed``. Both start at a whole ten and end 3 steps after one, and so does the union."""
    if kept is None:
        return needed
    (lo, hi), (k_lo, k_hi) = needed, kept
    union = (min(lo, k_lo), max(hi, k_hi))
    return union if union[1] - union[0] <= 1.5 * (hi - lo) + 20 else needed


def _set_xlim(ax, lim) -> None:
    """Set the x limits only when they change: setting them marks the axes stale (in a
    notebook, a full redraw) and would invalidate a blitter's saved copy for nothing."""
    if tuple(ax.get_xlim()) != tuple(float(v) for v in lim):
        ax.set_xlim(*lim)

