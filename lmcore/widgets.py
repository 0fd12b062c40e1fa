"""Interactive labs for the notebooks: drag obstacles, start and goal, move sliders, read the result.

The contract is ``docs/lab_api.md``; three widgets implement it:

* :class:`ForceFieldLab` (notebook 01): the force field of one scene, an obstacle to drag;
* :class:`EpisodePlayer` (notebooks 02-04): play an episode step by step, with the LiDAR, the
  forces, the areas of Algorithm 1 and the belief;
* :class:`Explorer` (notebook 06): everything on one screen, with scenario files.

They share a small :class:`DragController` (matplotlib's ``DraggableRectangle`` pattern) and a
few habits, each learnt the hard way (``design/notebooks.md``):

* figures are made under ``plt.ioff()`` (ipympl in a notebook, Agg in the tests) and updated
  in place (``set_data``, ``set_offsets``, ``set_UVC``), then ``fig.canvas.draw_idle()``:
  never ``fig.canvas.draw()`` from a cell (ipympl #556 leaves such canvases blank);
* sliders have ``continuous_update=False`` and are wired with ``observe``;
* every callback runs inside a guard that shows an exception as one red line in the widget's
  ``status`` HTML: in JupyterLab an exception in a callback is otherwise lost in the log;
* a request that makes no sense (an obstacle dropped on the start, a goal dragged into a wall
  or off the map, a scenario file that does not load) is refused with a message, and the
  widget keeps its last valid scene;
* the simulation re-runs when a drag ends, never on every mouse move: during the drag only the
  dragged artist moves (blitted when the canvas can);
* the Explorer answers a drop with a blit too (:class:`FigureBlitter`): the axes' ticks and
  labels and the figure legend are drawn once and kept as pixels, the scene, the step and
  the belief are drawn over them; code run from a cell still asks for a full draw.

This module is imported by notebooks and tests only; nothing in the core imports it.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, replace
import functools
import html
import math
from pathlib import Path
from typing import Callable

import ipywidgets as widgets
from matplotlib import transforms as mtransforms
from matplotlib.colors import to_rgba
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
import matplotlib.pyplot as plt
from matplotlib.text import Text
import numpy as np

from .experiment import METHODS, run_scenario
from .plotting import (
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
    force_field_data,
    scan_segments,
)
from .scenario import (
    Scenario,
    ScenarioError,
    bundled_scenarios,
    data_dir,
    load_scenario,
    save_scenario,
)
from .world import Circle, Polygon, Rectangle, Segment

__all__ = [
    "DragTarget",
    "DragController",
    "FigureBlitter",
    "Refused",
    "translate_obstacle",
    "obstacle_distance",
    "ForceFieldLab",
    "EpisodePlayer",
    "Explorer",
]

#: Colours of the status line, by level.
_LEVEL_COLOURS = {"error": "#c62828", "warning": "#a15c00", "info": "#37474f"}
#: Method I and II alarm lines in the belief plot (the DBF one is COLORS["belief"]).
_METHOD_COLOURS = {"method1": "#ff7f0e", "method2": "#8c564b"}
#: The vehicle at the inspected step: hollow, so the goal shows through at the last step.
_VEHICLE_STYLE = dict(marker="o", ms=9, mfc="none", mec=COLORS["trajectory"], mew=2.0)


# ---------------------------------------------------------------------------------------------
# Obstacle geometry the drag needs: translate, and distance for hit-testing
# ---------------------------------------------------------------------------------------------


def _clean(v: float) -> float:
    """A coordinate rounded to 1e-9 m, so 5.0 + 0.1 is written 5.1 in a saved file."""
    return float(round(v, 9))


def translate_obstacle(obstacle, dx: float, dy: float):
    """The same shape moved by ``(dx, dy)`` metres.

    Parameters
    ----------
    obstacle : Rectangle, Circle, Polygon or Segment
    dx, dy : float
        Metres.

    Returns
    -------
    Obstacle
        A new frozen dataclass of the same type.
    """
    def move(p):
        return (_clean(p[0] + dx), _clean(p[1] + dy))

    if isinstance(obstacle, Rectangle):
        return Rectangle(move(obstacle.min), move(obstacle.max))
    if isinstance(obstacle, Circle):
        return Circle(move(obstacle.center), obstacle.radius)
    if isinstance(obstacle, Polygon):
        return Polygon(tuple(move(p) for p in obstacle.points))
    if isinstance(obstacle, Segment):
        return Segment(move(obstacle.start), move(obstacle.end), obstacle.thickness)
    raise TypeError(f"not an obstacle: {obstacle!r}")


def obstacle_distance(obstacle, x: float, y: float) -> float:
    """Distance in metres from the point ``(x, y)`` to the obstacle (0 inside it).

    Used to hit-test a mouse press with a tolerance: a thin wall is hard to hit exactly.
    """
    if isinstance(obstacle, Rectangle):
        (x0, y0), (x1, y1) = obstacle.min, obstacle.max
        return math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1))
    if isinstance(obstacle, Circle):
        cx, cy = obstacle.center
        return max(0.0, math.hypot(x - cx, y - cy) - obstacle.radius)
    if isinstance(obstacle, Segment):
        return max(0.0, float(obstacle.distance(x, y)) - obstacle.thickness / 2)
    if isinstance(obstacle, Polygon):
        if bool(obstacle.contains(x, y)):
            return 0.0
        pts = np.asarray(obstacle.points)
        return float(min(
            Segment(tuple(a), tuple(b), 0.0).distance(x, y)
            for a, b in zip(pts, np.roll(pts, -1, axis=0))
        ))
    raise TypeError(f"not an obstacle: {obstacle!r}")


def _kind(obstacle) -> str:
    return type(obstacle).__name__.lower()


# ---------------------------------------------------------------------------------------------
# Dragging
# ---------------------------------------------------------------------------------------------


@dataclass
class DragTarget:
    """One thing the mouse may drag.

    Attributes
    ----------
    key : object
        How the owner names it, e.g. ``("obstacle", 0)``, ``"start"``, ``"goal"``.
    artist : matplotlib.artist.Artist
        What moves on the screen during the drag (a patch or a marker).
    distance : callable
        ``distance(x, y) -> float``: metres from a point of the axes to the target (0 on it).
    priority : int
        Lower wins when several targets are within the tolerance (a marker sitting on a wall
        is picked before the wall).
    """

    key: object
    artist: object
    distance: Callable[[float, float], float]
    priority: int = 1


class DragController:
    """Drag artists of one axes with the mouse, one at a time (matplotlib's DraggableRectangle).

    A press within ``tolerance_px`` pixels of a target takes the lock; motion moves only that
    artist (by a translation added to its transform, blitted when the canvas supports it); the
    release gives the lock back, resets the artist and calls
    ``on_drop(key, dx, dy)`` with the displacement in metres. The owner then decides: it may
    accept (and redraw the moved artist from the new scene) or refuse (nothing to undo: the
    artist is already back where it started).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes whose data coordinates are metres.
    on_drop : callable
        ``on_drop(key, dx, dy)``.
    on_error : callable, optional
        ``on_error(exception)``: where a failure inside a handler goes (matplotlib would
        print it to a log nobody reads).
    tolerance_px : float
        Hit-test tolerance in screen pixels.
    snap : float
        The displacement is rounded to this many metres (mouse positions are arbitrary
        floats; a saved scene reads better with centimetres). 0 disables.
    blit : bool
        Blit the dragged artist during motion (when the canvas supports it) instead of
        redrawing the whole figure.
    frame : FigureBlitter, optional
        The figure's blitter, when it has one: the background under the dragged artist is
        then made from its saved fixed parts and the other changing artists of the axes
        (a few milliseconds), not from a draw of the axes or the figure.

    Notes
    -----
    Matplotlib holds callbacks weakly: keep a reference to the controller (the widgets do).
    Each handler does the least work it can; the expensive part (re-rasterising and
    re-simulating) belongs to ``on_drop``, once per drag.
    """

    def __init__(self, ax, on_drop, on_error=None, tolerance_px: float = 8.0,
                 snap: float = 0.01, blit: bool = True, frame: FigureBlitter | None = None):
        self.ax = ax
        self.canvas = ax.figure.canvas
        self.frame = frame
        self.on_drop = on_drop
        self.on_error = on_error
        self.tolerance_px = float(tolerance_px)
        self.snap = float(snap)
        self.blit = bool(blit)
        self.targets: list[DragTarget] = []
        self.active: DragTarget | None = None  # the lock: the target being dragged
        self._press_xy: tuple[float, float] | None = None
        self._was_animated = False  # the dragged artist's own setting, given back on release
        self._background = None
        self._frame_is_ours = False  # the canvas' buffer holds its own last full draw
        self._cids = [
            self.canvas.mpl_connect("draw_event", self._on_draw),
            self.canvas.mpl_connect("button_press_event", self._guard(self.on_press)),
            self.canvas.mpl_connect("motion_notify_event", self._guard(self.on_motion)),
            self.canvas.mpl_connect("button_release_event", self._guard(self.on_release)),
        ]

    def _guard(self, handler):
        @functools.wraps(handler)
        def guarded(event):
            try:
                handler(event)
            except Exception as exc:  # never leave a half-finished drag behind
                self._end_drag()
                if self.on_error is None:
                    raise
                self.on_error(exc)
        return guarded

    def _on_draw(self, event) -> None:
        # savefig draws the figure on a temporary canvas (and emits draw_event there too):
        # then this canvas' buffer is older than the figure's state.
        self._frame_is_ours = event.canvas is self.canvas

    def disconnect(self) -> None:
        """Stop listening to the canvas."""
        for cid in self._cids:
            self.canvas.mpl_disconnect(cid)
        self._cids = []

    def set_targets(self, targets: list[DragTarget]) -> None:
        """Replace the draggable targets (after the scene was redrawn)."""
        self._end_drag()
        self.targets = list(targets)

    # -- hit-testing ---------------------------------------------------------------------
    def to_data(self, event) -> tuple[float, float]:
        """The event's position in the axes' data coordinates (metres), even outside it."""
        x, y = self.ax.transData.inverted().transform((event.x, event.y))
        return float(x), float(y)

    def metres_per_pixel(self) -> float:
        """Size of one screen pixel in metres (``aspect='equal'``: the same on both axes)."""
        (x0, _), (x1, _) = self.ax.transData.inverted().transform([(0.0, 0.0), (1.0, 0.0)])
        return abs(float(x1 - x0))

    def pick(self, x: float, y: float) -> DragTarget | None:
        """The target under ``(x, y)`` (metres), within the pixel tolerance, or None."""
        tol = self.tolerance_px * self.metres_per_pixel()
        best, best_key = None, None
        for target in self.targets:
            d = target.distance(x, y)
            if d <= tol and (best_key is None or (target.priority, d) < best_key):
                best, best_key = target, (target.priority, d)
        return best

    # -- the three handlers --------------------------------------------------------------
    def on_press(self, event) -> None:
        """Take the lock when a left press hits a target."""
        if event.inaxes is not self.ax or event.button != 1:
            return
        toolbar = getattr(self.canvas, "toolbar", None)
        if toolbar is not None and str(getattr(toolbar, "mode", "")):
            return  # the user is panning or zooming
        if self.active is not None:
            self._end_drag()  # a release we never saw (the mouse left the canvas): forget it
        x, y = self.to_data(event)
        target = self.pick(x, y)
        if target is None:
            return
        self.active, self._press_xy = target, (x, y)
        self._was_animated = target.artist.get_animated()
        if self.blit and self._can_blit():
            if self.frame is not None:
                # nothing to show yet (the artist has not moved): ipympl would encode and
                # send a frame for nothing, the first motion paints the artist
                self._frame_background(target.artist)
            else:
                self._capture_background(target.artist)
                self.ax.draw_artist(target.artist)
                self.canvas.blit(self._blit_box())

    def _can_blit(self) -> bool:
        """Whether the canvas keeps a pixel buffer to copy from and paint into (Agg does).

        Not ``canvas.supports_blit``: ipympl says False (it is a WebAgg canvas) yet a manual
        ``restore_region`` / ``draw_artist`` / ``blit`` works there and sends only the
        changed pixels, instead of a full render per mouse move.
        """
        return all(hasattr(self.canvas, m) for m in ("copy_from_bbox", "restore_region",
                                                      "blit", "get_renderer"))

    def _capture_background(self, artist) -> None:
        """Keep an image of the axes without ``artist``; motion then paints only the artist.

        When the last frame is current (this canvas drew it and nothing changed since) only
        this axes is drawn
        again, into the frame, and the frame put back afterwards: about half the cost of
        the full draw of the DraggableRectangle recipe, which is the fallback.
        """
        fig = self.ax.figure
        if fig.stale or not self._frame_is_ours:
            artist.set_animated(True)
            self.canvas.draw()
        else:
            renderer = self.canvas.get_renderer()
            frame = self.canvas.copy_from_bbox(fig.bbox)
            artist.set_animated(True)
            self.ax.draw(renderer)  # its opaque background patch covers the old pixels
            self._background = self.canvas.copy_from_bbox(self._blit_box())
            self.canvas.restore_region(frame)  # ticks outside the box were drawn twice
            return
        self._background = self.canvas.copy_from_bbox(self._blit_box())

    def _frame_background(self, artist) -> None:
        """The background from the figure's blitter: its fixed parts, and the axes' other
        changing artists drawn over them. When its saved copy is out of date, a blit
        first (which refits a moved time axis) or else a full draw (the first press,
        after a zoom), whose draw_event handler saves a new copy."""
        if not self.frame.valid() and not self.frame.blit():
            self.canvas.draw()
        self._background = self.frame.axes_background(self.ax, exclude=artist)

    def _blit_box(self):
        """The axes box and a few pixels around it: clipping and the region copy round
        differently, and an edge line would leave a sliver outside an exact box."""
        return _blit_box(self.ax)

    def on_motion(self, event) -> None:
        """Move the dragged artist with the mouse (nothing else is recomputed)."""
        if self.active is None or self._press_xy is None:
            return
        x, y = self.to_data(event)
        dx, dy = x - self._press_xy[0], y - self._press_xy[1]
        artist = self.active.artist
        artist.set_transform(mtransforms.Affine2D().translate(dx, dy) + self.ax.transData)
        if self._background is not None:
            self.canvas.restore_region(self._background)
            self.ax.draw_artist(artist)
            self.canvas.blit(self._blit_box())
        else:
            self.canvas.draw_idle()

    def on_release(self, event) -> None:
        """Give the lock back and report the displacement to the owner."""
        if self.active is None or self._press_xy is None:
            return
        key = self.active.key
        x, y = self.to_data(event)
        dx, dy = x - self._press_xy[0], y - self._press_xy[1]
        if self.snap > 0:
            dx, dy = (round(v / self.snap) * self.snap for v in (dx, dy))
        self._end_drag()
        self.on_drop(key, _clean(dx), _clean(dy))

    def _end_drag(self) -> None:
        """Release the lock and put the artist back (the owner redraws it if accepted)."""
        if self.active is not None:
            artist = self.active.artist
            artist.set_animated(self._was_animated)
            artist.set_transform(self.ax.transData)
        self.active, self._press_xy, self._background = None, None, None


# ---------------------------------------------------------------------------------------------
# Blitting a whole figure: the fixed parts drawn once, the changing artists over them
# ---------------------------------------------------------------------------------------------


def _blit_box(ax):
    """The axes box and a few pixels around it (where the spines' line width reaches)."""
    return ax.bbox.padded(3)


class FigureBlitter:
    """Redraw only what changes in a figure, over a saved picture of its fixed parts.

    matplotlib's blitting recipe, applied to every axes of a lab. The *fixed* parts are the
    figure (background, legends) and, per axes, its background patch and its x and y axis:
    ticks, tick labels, axis labels, the text that makes a full draw slow. Every other
    child of the axes (data artists, spines, titles) *changes*: it is marked animated, so a
    full draw leaves it out; the ``draw_event`` handler then saves a copy of the fixed
    parts and draws the changing artists on top, so a full draw still shows everything.
    :meth:`blit` puts the copy back and draws the changing artists only, per axes in the
    order of a full draw (``zorder``): the same picture, for a fraction of the cost.

    Text is what costs most to draw (every glyph is rendered in Python): a text outside the
    axes (a title) that reads and sits as it did is put back from a small pixel cache
    instead of being drawn again.

    The copy is valid while the canvas size, the dpi, the axes' boxes and their view limits
    are those it was saved with. When only the limits of an axis listed in ``refit`` moved,
    :meth:`blit` redraws that axis into the copy (its ticks and labels, a few
    milliseconds); after any other change it does nothing and returns False, and the
    caller asks for a full draw (which saves a new copy).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    axes : list of matplotlib.axes.Axes
        The axes whose artists change (all axes of the figure with data).
    refit : list of matplotlib.axis.Axis, optional
        Axes' axes (``ax.xaxis``) whose limits change often, e.g. the belief's time axis
        that follows the episode's length. Only a bottom x axis or a left y axis, ticks
        pointing out, no grid, the axes' colour the figure's (else a full draw).

    Notes
    -----
    Call :meth:`sync` after making new artists and before the figure is drawn: an artist
    made after the last sync is drawn by a full draw as a fixed part, and the copy saved
    then is thrown away (the next :meth:`blit` falls back to a full draw).
    ``savefig`` draws animated artists itself (matplotlib does, while saving), so files and
    snapshots are complete. In ipympl ``canvas.supports_blit`` is False, yet
    ``restore_region`` / ``draw`` / ``canvas.blit`` work and send the changed pixels.
    """

    def __init__(self, fig, axes, refit=()):
        self.fig = fig
        self.canvas = fig.canvas
        self.axes = list(axes)
        self.refit = list(refit)
        self._background = None  # the whole figure's fixed parts
        self._boxes: dict = {}    # the same, per axes box (dragging restores one axes only)
        self._regions: dict = {}  # where each refit axis drew (display pixels), or None
        self._texts: dict = {}    # the pixels of texts outside the axes, by what they show
        self._key = None
        self._cid = self.canvas.mpl_connect("draw_event", self._on_draw)
        self.sync()

    def disconnect(self) -> None:
        """Stop listening to the canvas."""
        self.canvas.mpl_disconnect(self._cid)

    def changing(self, ax) -> list:
        """The changing artists of ``ax``, in the order ``Axes.draw`` draws them."""
        fixed = (ax.patch, ax.xaxis, ax.yaxis)
        if not (ax.axison and ax.get_frame_on()):
            fixed += tuple(ax.spines.values())  # Axes.draw leaves them out then
        return sorted((a for a in ax.get_children() if not any(a is f for f in fixed)),
                      key=lambda a: a.get_zorder())

    def sync(self) -> None:
        """Mark every changing artist animated (the ones made since the last call too)."""
        for ax in self.axes:
            for a in self.changing(ax):
                if not a.get_animated():
                    a.set_animated(True)

    def _state(self) -> tuple:
        """What the saved copy depends on: canvas size and dpi; per axes its box and limits."""
        w, h = self.canvas.get_width_height(physical=True)
        return (w, h, self.fig.dpi), tuple(
            (tuple(ax.bbox.bounds), tuple(ax.viewLim.intervalx), tuple(ax.viewLim.intervaly))
            for ax in self.axes)

    def _can_copy(self) -> bool:
        return all(hasattr(self.canvas, m) for m in ("copy_from_bbox", "restore_region",
                                                      "get_renderer"))

    def _save(self, renderer) -> None:
        """Copy the fixed parts the canvas holds now (nothing changing drawn yet)."""
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)
        self._boxes = {ax: self.canvas.copy_from_bbox(_blit_box(ax)) for ax in self.axes}
        self._regions = {axis: _axis_region(axis, renderer) for axis in self.refit}
        self._key = self._state()
        self._texts.clear()  # their pixels hold the fixed parts around them

    #: How many texts' pixels to keep (the titles of the last few states).
    TEXT_CACHE = 32

    def _text_key(self, artist, renderer):
        """What a text outside the axes' boxes shows (its pixels follow from it), with the
        box it covers; None for any other artist."""
        if (type(artist) is not Text or not artist.get_visible() or not artist.get_text()
                or artist.get_bbox_patch() is not None or artist.get_path_effects()
                or (artist.get_clip_on() and artist.get_clip_box() is not None)):
            return None
        box = artist.get_window_extent(renderer).padded(2)
        if any(box.overlaps(_blit_box(ax)) for ax in self.axes):
            return None  # changing artists may draw under or over it
        key = (artist.get_text(), tuple(round(v, 3) for v in box.bounds),
               artist.get_fontproperties(), to_rgba(artist.get_color(), artist.get_alpha()),
               artist.get_rotation(), artist.get_rotation_mode(),
               artist.get_horizontalalignment(), artist.get_verticalalignment(),
               artist.get_antialiased())
        return key, box

    def _draw(self, artist, renderer, fresh: bool = False) -> None:
        """Draw one changing artist; a text outside the axes from the cache when it can.
        ``fresh``: draw it anyway (a full draw), and keep its pixels."""
        found = self._text_key(artist, renderer)
        if found is None:
            artist.draw(renderer)
            return
        key, box = found
        region = None if fresh else self._texts.get(key)
        if region is not None:
            self.canvas.restore_region(region)
            return
        artist.draw(renderer)
        self._texts[key] = self.canvas.copy_from_bbox(box)
        if len(self._texts) > self.TEXT_CACHE:
            self._texts.pop(next(iter(self._texts)))  # the oldest

    def _on_draw(self, event) -> None:
        """After a full draw of the fixed parts: save them, then draw the changing artists."""
        if event.canvas is not self.canvas or self.canvas.is_saving():
            return  # savefig draws the animated artists itself
        renderer = event.renderer
        if "draw_path" in vars(renderer):
            return  # Figure.draw_without_rendering: drawing is switched off, nothing to save
        layers = [self.changing(ax) for ax in self.axes]
        stray = any(not a.get_animated() for layer in layers for a in layer)
        if stray or not self._can_copy():
            self._background, self._boxes, self._regions, self._key = None, {}, {}, None
        else:
            self._save(renderer)
        for layer in layers:
            for a in layer:
                if a.get_animated():  # a stray artist was drawn with the fixed parts
                    if self._key is not None:
                        self._draw(a, renderer, fresh=True)
                    else:
                        a.draw(renderer)
        if stray:
            self.sync()

    def valid(self) -> bool:
        """Whether the saved copy fits the figure as it is (else :meth:`blit` refits it or
        a full draw is needed)."""
        return self._background is not None and self._key == self._state()

    def _refit(self) -> bool:
        """Redraw the refit axes whose limits moved into the saved copy; False (nothing
        done) when anything else changed. Leaves the new fixed parts on the canvas."""
        if self._background is None:
            return False
        (fig_now, axes_now), (fig_then, axes_then) = self._state(), self._key
        if fig_now != fig_then:
            return False
        moved = []
        for ax, now, then in zip(self.axes, axes_now, axes_then):
            if now[0] != then[0]:
                return False  # a new layout
            for axis, i in ((ax.xaxis, 1), (ax.yaxis, 2)):
                if now[i] != then[i]:
                    if self._regions.get(axis) is None:
                        return False
                    moved.append(axis)
        renderer = self.canvas.get_renderer()
        self.canvas.restore_region(self._background)
        pixels = np.asarray(renderer.buffer_rgba())
        height = pixels.shape[0]
        colour = np.round(np.asarray(self.fig.patch.get_facecolor()) * 255).astype(np.uint8)
        for axis in moved:
            # Where the axis drew is the figure's plain background (and the edge of the
            # axes' patch, of the same colour): paint it so, then draw the axis anew.
            x0, y0, x1, y1 = self._regions[axis].extents
            rows = slice(max(0, height - math.ceil(y1)), max(0, height - math.floor(y0)))
            cols = slice(max(0, math.floor(x0)), max(0, math.ceil(x1)))
            pixels[rows, cols] = colour
        for axis in moved:
            axis.draw(renderer)
        self._save(renderer)
        return True

    def blit(self) -> bool:
        """Show the current state: the saved fixed parts, the changing artists over them.

        Returns
        -------
        bool
            False, with nothing drawn, when the saved copy does not fit the figure any more
            (the caller then asks for a full draw).
        """
        self.sync()
        if self.valid():
            self.canvas.restore_region(self._background)
        elif not self._refit():
            return False
        renderer = self.canvas.get_renderer()
        for ax in self.axes:
            for a in self.changing(ax):
                self._draw(a, renderer)
        self.canvas.blit(self.fig.bbox)
        return True

    def axes_background(self, ax, exclude=None):
        """The box of ``ax`` (:func:`_blit_box`) as it shows now without ``exclude``.

        The fixed parts put back in the box, the other changing artists of the axes drawn
        over them (its titles are outside the box and stay as they are), and the box
        copied: the background a drag paints the dragged artist on. None when the saved
        copy does not fit the figure any more.
        """
        self.sync()
        if not self.valid():
            return None
        self.canvas.restore_region(self._boxes[ax])
        renderer = self.canvas.get_renderer()
        outside = (ax.title, getattr(ax, "_left_title", None), getattr(ax, "_right_title", None))
        for a in self.changing(ax):
            if a is not exclude and not any(a is t for t in outside):
                a.draw(renderer)
        return self.canvas.copy_from_bbox(_blit_box(ax))


def _axis_region(axis, renderer):
    """The pixels outside its axes box where ``axis`` draws (tick marks, tick labels, axis
    label), as a display Bbox; None when it also draws inside the box or on a side this
    does not handle (a grid, ticks pointing in, a top x or right y axis), or when the
    axes' colour is not the figure's (the region's edge is painted in the figure's)."""
    from matplotlib import rcParams
    from matplotlib.colors import same_color
    from matplotlib.transforms import Bbox

    ax, name = axis.axes, axis.axis_name
    side = axis.get_ticks_position()
    direction = axis.get_tick_params().get("direction", rcParams[f"{name}tick.direction"])
    gridded = any(t.gridline.get_visible()
                  for t in (*axis.get_major_ticks(), *axis.get_minor_ticks()))
    face, ax_face = ax.figure.patch.get_facecolor(), ax.patch.get_facecolor()
    if (side != {"x": "bottom", "y": "left"}.get(name) or direction != "out" or gridded
            or face[3] != 1.0 or not same_color(face, ax_face) or not axis.get_visible()):
        return None
    box, margin = ax.bbox, 3.0  # the end ticks' line width reaches past the box's corners
    tight = axis.get_tightbbox(renderer)
    if name == "x":
        low = tight.y0 if tight is not None else box.y0 - 20.0
        strip = Bbox([[box.x0 - margin, low], [box.x1 + margin, box.y0]])
    else:
        low = tight.x0 if tight is not None else box.x0 - 20.0
        strip = Bbox([[low, box.y0 - margin], [box.x0, box.y1 + margin]])
    return strip if tight is None else Bbox.union([tight, strip])


# ---------------------------------------------------------------------------------------------
# What every lab has: a status line, guarded callbacks, a figure
# ---------------------------------------------------------------------------------------------


class Refused(Exception):
    """A user request the lab will not carry out; the message says why."""


def _guarded(default=None):
    """Decorator for everything a user can trigger: exceptions become a status message.

    A :class:`Refused` or :class:`~lmcore.scenario.ScenarioError` is the user's; anything else
    is a bug, shown with its type and kept in ``last_error`` for the tests.
    """
    def decorate(method):
        @functools.wraps(method)
        def wrapper(self, *args, **kwargs):
            try:
                return method(self, *args, **kwargs)
            except Refused as exc:
                self._say(f"Refused: {exc}", "error")
            except ScenarioError as exc:
                self._say("; ".join(exc.problems), "error")
            except Exception as exc:  # noqa: BLE001 - a callback must never fail silently
                self.last_error = exc
                first = (str(exc).strip().splitlines() or [""])[0]
                self._say(f"{type(exc).__name__}: {first} (the lab kept its last valid state)",
                          "error")
            return default
        return wrapper
    return decorate


class _Lab:
    """Status line, message helpers and the figure's life cycle, shared by the three labs."""

    def _init_status(self) -> None:
        self.status = widgets.HTML(value="")
        self.message = ""            # the status line as plain text
        self.message_level = "info"
        self.last_error: Exception | None = None  # the last unexpected exception (a bug)

    def _say(self, text: str, level: str = "info") -> None:
        """Show one message in ``status`` (red for errors and refusals)."""
        self.message, self.message_level = text, level
        colour = _LEVEL_COLOURS[level]
        body = "<br>".join(html.escape(line) for line in text.splitlines())
        self.status.value = f'<span style="color:{colour}">{body}</span>'

    # -- drops (ForceFieldLab, Explorer: a DragController's on_drop and on_error) -------------
    def _apply_drop(self, key, dx: float, dy: float) -> None:
        """Move the dropped artist ``key`` (``("obstacle", i)``, ``"start"`` or ``"goal"``) by
        ``(dx, dy)`` metres with the lab's own ``move_*`` methods (``_move_named`` for the
        two points); a click (no motion) or a refused move only redraws, which shows the
        artist back at its place."""
        if (dx, dy) == (0.0, 0.0):  # a click, not a drag: nothing to recompute
            self._redraw()
            return
        if isinstance(key, tuple):
            moved = self.move_obstacle(key[1], dx, dy)
        else:  # start or goal
            base = getattr(self.scenario, key)
            moved = self._move_named(key, base[0] + dx, base[1] + dy)
        if not moved:
            self._redraw()  # refused: show the artist back at its place

    def _on_drag_error(self, exc) -> None:
        """A drag the controller cancelled on an exception: keep it, say it, redraw."""
        self.last_error = exc
        self._say(f"{type(exc).__name__}: {exc} (drag cancelled)", "error")
        self._redraw()

    @staticmethod
    def _new_figure(width: float, height: float):
        """A pyplot figure (an ipympl canvas widget in a notebook) that is not shown yet."""
        with plt.ioff():
            fig = plt.figure(figsize=(width, height), layout="constrained")
        canvas = fig.canvas
        if hasattr(canvas, "header_visible"):  # ipympl: the "Figure 1" header is noise
            canvas.header_visible = False
        return fig

    @staticmethod
    def _canvas_children(fig) -> list:
        """The canvas, when it is a widget (ipympl); nothing under Agg."""
        return [fig.canvas] if isinstance(fig.canvas, widgets.DOMWidget) else []

    def _freeze_layout(self) -> None:
        """Lay the figure out once (constrained), then keep it fixed.

        The constrained layout costs about half of every full draw, and would also shift the
        axes by a fraction of a pixel between draws (under the mouse during a drag). Titles
        and legends change later, the layout need not: it is computed here without drawing
        (no ``canvas.draw()`` in a notebook cell), twice because it converges in two passes.
        """
        engine = getattr(self, "_layout", None) or self.fig.get_layout_engine()
        if engine is not None:
            self._layout = engine  # kept to lay out again for a map of another shape
            engine.execute(self.fig)
            engine.execute(self.fig)
            self.fig.set_layout_engine("none")

    def _redraw(self) -> None:
        """Ask for one redraw; ipympl coalesces, Agg draws at once (not before _finish).

        A lab with a :class:`FigureBlitter` (``self.frame``) answers a mouse drop with a
        blit instead (see :meth:`_dropping`); anything else asks for a full draw, which
        is what a notebook cell must do (ipympl #556).
        """
        if not getattr(self, "_ready", False):
            return
        frame = getattr(self, "frame", None)
        if frame is not None:
            frame.sync()  # new artists join the changing ones before any draw
            if getattr(self, "_blit_drop", False) and frame.blit():
                return
        self.fig.canvas.draw_idle()

    @contextlib.contextmanager
    def _dropping(self):
        """The handling of a mouse drop: the canvas is on screen and the user waits.

        Its redraw is a blit (the fixed parts put back, the changing artists drawn), and
        pyplot's redraw-when-stale is held off meanwhile: in an interactive session
        (``%matplotlib widget``) it would ask for a full draw of the state the blit
        already shows.
        """
        fig = self.fig
        callback, fig.stale_callback = fig.stale_callback, None
        self._blit_drop = True
        try:
            yield
        finally:
            self._blit_drop = False
            fig.stale_callback = callback

    def _finish(self) -> None:
        """End of a constructor: fix the layout, then the first draw."""
        self._freeze_layout()
        self._ready = True
        self._redraw()

    def close(self) -> None:
        """Close the figure (and free pyplot's reference to it)."""
        for helper in (getattr(self, "drag", None), getattr(self, "frame", None)):
            if helper is not None:
                helper.disconnect()
        plt.close(self.fig)

    def _ipython_display_(self):  # ``explorer`` alone in a cell shows the widget
        from IPython.display import display

        display(self.widget)


def _slider(kind, description, value, lo, hi, step, readout_format=None, **kw):
    """A slider that reports only when released (``continuous_update=False``)."""
    opts = dict(description=description, min=lo, max=hi, step=step, value=value,
                continuous_update=False, style={"description_width": "initial"},
                layout=widgets.Layout(width="280px"), **kw)
    if readout_format:
        opts["readout_format"] = readout_format
    return kind(**opts)


# ---------------------------------------------------------------------------------------------
# The scene on a map axes, and one step of an episode on it
# ---------------------------------------------------------------------------------------------


class _SceneView:
    """Map axes artists: the ROS map, obstacle patches, start and goal, trajectory, and the
    per-step layers (vehicle, scan, forces, areas of Algorithm 1, ``X_lm``), all updated in
    place. The belief axes (optional) holds ``bel_LM(t)``, ``gamma`` and a step cursor.

    ``belief_legend="axes"`` puts a legend in the belief axes whose labels carry the steps
    (``stuck at step 108``); ``"figure"`` leaves it out and :meth:`legend_handles` adds
    fixed entries for the figure's legend instead (the Explorer: its readout gives the
    numbers, and a fixed legend is drawn once, not at every drop)."""

    def __init__(self, ax, ax_belief=None, layers=("scan", "forces", "areas"),
                 ray_every: int = 4, belief_legend: str = "axes"):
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
        for name in ("method1", "method2"):
            self.belief_artists[name] = ax.axvline(0, color=_METHOD_COLOURS[name], ls="-.",
                                                   lw=1.2)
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
                      ("method1", METHODS["method1"], ep.predictions.get("method1")),
                      ("method2", METHODS["method2"], ep.predictions.get("method2")))]
        for key, step, label in lines:
            art[key].set_visible(step is not None)
            if step is not None:
                art[key].set_xdata([step, step])
                art[key].set_label(label.format(step))
        # Zoom on the life of the hypotheses, where the belief moves (show() widens the
        # view when the inspected step lies before it). The window starts at a whole ten
        # and ends 3 steps after one: an edit that shifts the episode by a step or two
        # keeps the axis and its ticks, and no tick label sits on the right end, where it
        # would stick out of the axes (by more or less, as the episode changes).
        active = [r.t for r in records if r.active]
        lo = max(0, active[0] - 10) if active else 0
        self._belief_xlim = (_tens_below(lo), _tens_above(max(ep.steps, 1)) + 3)
        _set_xlim(ax, self._belief_xlim)
        self.no_hypothesis.set_visible(not active)
        if self.belief_legend == "axes":
            shown = [a for key, a in art.items() if a.get_visible()]
            ax.legend(handles=shown, loc="best", fontsize=8)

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
        if self.cursor is not None:
            self.cursor.set_xdata([t, t])
            lo, hi = self._belief_xlim
            _set_xlim(self.ax_belief, (min(lo, _tens_below(max(0, t - 5))), hi))
            dbf = ep.predictors.get("dbf")
            b = dbf.records[t].bel_lm if dbf is not None and t < len(dbf.records) else math.nan
            belief = "no hypothesis" if math.isnan(b) else f"bel_LM = {b:.3f}"
            self.ax_belief.set_title(f"Dynamic Bayesian filter; step {t}: {belief}",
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
        if self.ax_belief is not None and self.belief_legend == "figure":
            # the belief axes' lines, with fixed labels (the steps are in the readout)
            h += [
                Line2D([], [], color=COLORS["belief"], lw=2, label="bel_LM(t)"),
                Line2D([], [], color=COLORS["gamma"], ls="--", lw=1, label="gamma (threshold)"),
                Line2D([], [], color=COLORS["stall"], lw=1, label="stuck step"),
                Line2D([], [], color=COLORS["belief"], ls=":", lw=1.5, label="DBF alarm"),
                *(Line2D([], [], color=_METHOD_COLOURS[name], ls="-.", lw=1.2,
                         label=METHODS[name] + " alarm") for name in ("method1", "method2")),
            ]
        return h


def _tens_below(t: float) -> int:
    return int(math.floor(t / 10.0) * 10)


def _tens_above(t: float) -> int:
    return int(math.ceil(t / 10.0) * 10)


def _set_xlim(ax, lim) -> None:
    """Set the x limits only when they change: setting them marks the axes stale (in a
    notebook, a full redraw) and would invalidate a blitter's saved copy for nothing."""
    if tuple(ax.get_xlim()) != tuple(float(v) for v in lim):
        ax.set_xlim(*lim)


def _key_step(episode) -> int:
    """The step worth looking at first: the DBF alarm, else the last step."""
    alarm = episode.predictions.get("dbf")
    return int(alarm.step) if alarm is not None else len(episode.records) - 1


def _outcome_text(episode) -> str:
    if episode.outcome == "goal":
        return f"goal reached after {episode.steps} steps"
    if episode.outcome == "stuck":
        return f"stuck at step {episode.stuck_step} ({episode.stuck_reason})"
    return f"{episode.outcome} at step {episode.steps}"


def _fmt_point(p) -> str:
    return f"({p[0]:.2f}, {p[1]:.2f})"


def _readout_rows(episode) -> list[tuple[str, str, str, str]]:
    """(method, first alarm, belief at alarm, X_lm) for every method, in display order."""
    rows = []
    for name, label in METHODS.items():
        alarm = episode.predictions.get(name)
        if alarm is None:
            rows.append((label, "no alarm", "", ""))
            continue
        lead = ""
        if episode.stuck_step is not None and alarm.step <= episode.stuck_step:
            lead = f" ({episode.stuck_step - alarm.step} before the stall)"
        rows.append((
            label, f"step {alarm.step}{lead}",
            "" if alarm.belief is None else f"{alarm.belief:.3f}",
            "" if alarm.x_lm is None else _fmt_point(alarm.x_lm) + " m",
        ))
    return rows


def _readout_html(episode) -> str:
    head = (f"<b>outcome:</b> {html.escape(_outcome_text(episode))}; "
            f"<b>stuck step:</b> {episode.stuck_step if episode.stuck_step is not None else '-'}; "
            f"final position {_fmt_point(episode.final_position)} m")
    cells = "".join(
        "<tr>" + "".join(f"<td style='padding:0 10px 0 0'>{html.escape(c)}</td>" for c in row)
        + "</tr>" for row in _readout_rows(episode))
    return (f"<div>{head}</div><table><tr><th align='left'>method</th>"
            "<th align='left'>first alarm</th><th align='left'>belief at alarm</th>"
            f"<th align='left'>X_lm</th></tr>{cells}</table>")


def _summary_text(episode) -> str:
    lines = [f"outcome: {_outcome_text(episode)}",
             f"stuck step: {episode.stuck_step if episode.stuck_step is not None else '-'}"]
    for label, step, belief, x_lm in _readout_rows(episode):
        extra = "".join(f", {k} {v}" for k, v in (("belief", belief), ("X_lm", x_lm)) if v)
        lines.append(f"{label}: {step}{extra}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Moving things in a scenario: the checks every lab applies
# ---------------------------------------------------------------------------------------------


def _extent_text(grid) -> str:
    xmin, xmax, ymin, ymax = grid.extent
    return f"x in [{xmin:g}, {xmax:g}), y in [{ymin:g}, {ymax:g})"


def _moved_obstacle(scenario: Scenario, i: int, dx: float, dy: float,
                    vehicle=None) -> Scenario:
    """The scenario with obstacle ``i`` translated, or :class:`Refused` saying why not."""
    if not 0 <= i < len(scenario.obstacles):
        raise Refused(f"there is no obstacle {i} (the scene has {len(scenario.obstacles)})")
    new = translate_obstacle(scenario.obstacles[i], dx, dy)
    what = f"obstacle {i} (a {_kind(new)})"
    points = [("the start", scenario.start), ("the goal", scenario.goal)]
    if vehicle is not None:
        points.append(("the vehicle", vehicle))
    for name, p in points:  # the shape itself first: its message names the culprit
        if bool(new.contains(p[0], p[1])):
            raise Refused(f"{what} would cover {name} at {_fmt_point(p)}; it snapped back")
    obstacles = list(scenario.obstacles)
    obstacles[i] = new
    try:
        moved = scenario.with_changes(obstacles=obstacles)
    except ScenarioError as exc:  # e.g. dragged entirely off the map, or a cell of the start
        raise Refused(f"{what} cannot go there ({'; '.join(_short(p) for p in exc.problems)});"
                      " it snapped back") from None
    if vehicle is not None and bool(moved.grid.is_occupied(vehicle)):
        raise Refused(f"{what} would cover the vehicle at {_fmt_point(vehicle)}; "
                      "it snapped back")
    return moved


def _moved_point(scenario: Scenario, which: str, x: float, y: float) -> Scenario:
    """The scenario with the start or the goal at ``(x, y)``, or :class:`Refused`."""
    p = np.array([_clean(x), _clean(y)])
    if not bool(scenario.grid.contains(p)):
        raise Refused(f"the {which} would be off the map ({_extent_text(scenario.grid)}) "
                      f"at {_fmt_point(p)}; it snapped back")
    if bool(scenario.grid.is_occupied(p)):
        culprit = next((f"obstacle {i} (a {_kind(o)})" for i, o in enumerate(scenario.obstacles)
                        if bool(o.contains(p[0], p[1]))), "an obstacle")
        raise Refused(f"the {which} would be inside {culprit} at {_fmt_point(p)}; "
                      "it snapped back")
    try:
        return scenario.with_changes(**{which: p})
    except ScenarioError as exc:  # e.g. the goal within one step of the start
        raise Refused(f"the {which} cannot go to {_fmt_point(p)} "
                      f"({'; '.join(_short(q) for q in exc.problems)}); it snapped back") from None


def _short(problem: str) -> str:
    """A ScenarioError line without its ``source:`` prefix (the source is the lab itself)."""
    parts = problem.split(": ", 1)
    return parts[1] if len(parts) == 2 and parts[0].startswith("<") else problem


def _param_notes(scenario: Scenario) -> list[str]:
    """Valid but surprising settings, explained (shown in the status line)."""
    notes = []
    if scenario.dbf.gamma >= 1.0:
        notes.append("gamma = 1: the alarm needs bel_LM = 1 exactly (a_t = 1 or L_t = 1 at "
                     "some step), so the DBF will rarely or never fire")
    if scenario.lidar.n_rays <= 2:
        notes.append(f"rays = {scenario.lidar.n_rays}: the LiDAR sees only the two edges of "
                     "its field of view, so walls ahead go unseen and repulsion is weak")
    return notes


# ---------------------------------------------------------------------------------------------
# ForceFieldLab (notebook 01)
# ---------------------------------------------------------------------------------------------


class ForceFieldLab(_Lab):
    """The force field of one scene, with one obstacle to drag (notebook 01).

    Draws the map, unit arrows of ``F_tot`` over a coarse lattice (at each lattice point the
    robot is imagined facing the goal and scanning, so the field is the one the LiDAR would
    feel: :func:`lmcore.plotting.force_field_data`), the trajectory, and ``F_att`` / ``F_rep``
    / ``F_tot`` at the vehicle at step ``sliders["step"]``.

    Parameters
    ----------
    scenario : Scenario
    obstacle : int
        Index of the obstacle the mouse may drag (outlined in orange); ``move_obstacle``
        moves any.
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
        xmin, xmax, ymin, ymax = scenario.grid.extent
        self.spacing = spacing or max(xmax - xmin, ymax - ymin) / 20
        gx = np.arange(xmin + self.spacing / 2, xmax, self.spacing)
        gy = np.arange(ymin + self.spacing / 2, ymax, self.spacing)
        self._lattice = np.meshgrid(gx, gy)

        self.fig = self._new_figure(7.0, 6.4)
        self.ax = self.fig.add_subplot()
        self.view = _SceneView(self.ax, None, layers=("forces",))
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
            "xi": _slider(widgets.FloatSlider, "xi", scenario.apf.xi, 0.1, 5.0, 0.05),
            "eta": _slider(widgets.FloatLogSlider, "eta", max(scenario.apf.eta, 1e-2), -2, 3,
                           0.05, readout_format=".3g", base=10),
            "rho0": _slider(widgets.FloatSlider, "rho0 (m)", scenario.lidar.range, 0.5,
                            max(20.0, scenario.lidar.range), 0.5),
            "step": _slider(widgets.IntSlider, "step t", 0, 0, 1, 1),
        }
        for name in ("xi", "eta", "rho0"):
            self.sliders[name].observe(self._on_param, names="value")
        self.sliders["step"].observe(self._on_step, names="value")
        self.drag = DragController(self.ax, self._on_drop, on_error=self._on_drag_error)
        self._simulate(scenario)
        self.widget = widgets.VBox([
            *self._canvas_children(self.fig),
            widgets.HBox([self.sliders[k] for k in ("xi", "eta", "rho0")]),
            self.sliders["step"], self.status,
        ])
        self._finish()

    def to_scenario(self) -> Scenario:
        """The edited scene."""
        return self.scenario

    def _simulate(self, scenario: Scenario) -> None:
        """Re-run the episode and the field for a new scene, then redraw once."""
        episode = run_scenario(scenario)
        xs, ys = self._lattice
        f = force_field_data(scenario.grid, scenario.goal, scenario.apf, scenario.lidar, xs, ys)
        norm = np.hypot(f[..., 0], f[..., 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.ma.masked_invalid(f[..., 0] / norm)
            v = np.ma.masked_invalid(f[..., 1] / norm)
        self.scenario, self.episode = scenario, episode
        self.field.set_UVC(u, v)
        self.view.set_scene(scenario, highlight=self.obstacle)
        self.view.set_episode(scenario, episode)
        self.drag.set_targets(self.view.drag_targets(
            [self.obstacle] if self.obstacle < len(scenario.obstacles) else []))
        step = self.sliders["step"]
        step.unobserve(self._on_step, names="value")
        step.max = max(len(episode.records) - 1, 1)
        step.value = min(_key_step(episode), step.max)
        step.observe(self._on_step, names="value")
        self.view.show(step.value)
        self.ax.set_title(f"{scenario.name}: {_outcome_text(episode)}", fontsize=10)
        notes = _param_notes(scenario)
        self._say("; ".join(notes) if notes else _outcome_text(episode),
                  "warning" if notes else "info")
        self._redraw()

    @_guarded(default=False)
    def move_obstacle(self, i: int, dx: float, dy: float) -> bool:
        """Translate obstacle ``i`` by ``(dx, dy)`` metres and re-simulate.

        Returns
        -------
        bool
            False when refused (the status says why; nothing changed).
        """
        self._simulate(_moved_obstacle(self.scenario, i, dx, dy, self._vehicle()))
        return True

    @_guarded(default=False)
    def move_point(self, which: str, x: float, y: float) -> bool:
        """Put the ``"start"`` or the ``"goal"`` at ``(x, y)`` metres and re-simulate."""
        if which not in ("start", "goal"):
            raise Refused(f"only the start or the goal can be placed (got {which!r})")
        self._simulate(_moved_point(self.scenario, which, float(x), float(y)))
        return True

    def _vehicle(self):
        t = min(self.sliders["step"].value, len(self.episode.records) - 1)
        return self.episode.records[t].position

    @_guarded()
    def _on_param(self, change) -> None:
        s = self.scenario
        self._simulate(s.with_changes(
            apf=replace(s.apf, xi=float(self.sliders["xi"].value),
                        eta=float(self.sliders["eta"].value)),
            lidar=replace(s.lidar, range=float(self.sliders["rho0"].value))))

    @_guarded()
    def _on_step(self, change) -> None:
        self.view.show(change["new"])
        self._redraw()

    @_guarded()
    def _on_drop(self, key, dx, dy) -> None:
        self._apply_drop(key, dx, dy)

    def _move_named(self, which: str, x: float, y: float) -> bool:
        return self.move_point(which, x, y)


# ---------------------------------------------------------------------------------------------
# EpisodePlayer (notebooks 02-04)
# ---------------------------------------------------------------------------------------------


class EpisodePlayer(_Lab):
    """Play an episode step by step: LiDAR, forces, the areas of Algorithm 1, the belief.

    Parameters
    ----------
    scenario : Scenario
    episode : Episode, optional
        Simulated with :func:`lmcore.experiment.run_scenario` when omitted.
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
                 layers=("scan", "forces", "areas", "belief"), interval: int = 150):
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
        self.view = _SceneView(self.ax, self.ax_belief, layers=layers)
        self.view.set_scene(scenario)
        self.view.set_episode(scenario, self.episode)
        self.fig.legend(handles=self.view.legend_handles(), loc="outside lower center",
                        ncols=7, fontsize=8, frameon=False)
        last = len(self.episode.records) - 1
        self.play = widgets.Play(value=0, min=0, max=last, step=1, interval=interval,
                                 description="play")
        self.slider = _slider(widgets.IntSlider, "step t", 0, 0, max(last, 1), 1)
        # A Python-side link: it works in tests and headless runs too (jslink needs a browser).
        self._link = widgets.link((self.play, "value"), (self.slider, "value"))
        self.slider.observe(self._on_step, names="value")
        self.show_step(_key_step(self.episode))
        self.widget = widgets.VBox([
            *self._canvas_children(self.fig),
            widgets.HBox([self.play, self.slider]), self.status,
        ])
        self._finish()

    @_guarded(default=None)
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
        self.ax.set_title(f"{self.scenario.name}, step {t} of {self.episode.steps}: X(t) = "
                          f"{_fmt_point(rec.position)} m", fontsize=9)
        self._say(f"step {t}: {_outcome_text(self.episode)}")
        self._redraw()

    @_guarded()
    def _on_step(self, change) -> None:
        self._draw_step(change["new"])


# ---------------------------------------------------------------------------------------------
# Explorer (notebook 06)
# ---------------------------------------------------------------------------------------------


class Explorer(_Lab):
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
        ``"rays"`` re-simulate; ``"step"`` chooses the inspected step (also
        ``step_slider``). All have ``continuous_update=False``.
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
        self.view = _SceneView(self.ax, self.ax_belief, layers=("scan", "forces", "areas"),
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
            "gamma": _slider(widgets.FloatSlider, "gamma", 0.85, 0.05, 1.0, 0.01),
            "xi": _slider(widgets.FloatSlider, "xi", 1.0, 0.1, 5.0, 0.05),
            "eta": _slider(widgets.FloatLogSlider, "eta", 10.0, -2, 3, 0.05,
                           readout_format=".3g", base=10),
            "rho0": _slider(widgets.FloatSlider, "rho0 (m)", 5.0, 0.5, 20.0, 0.5),
            "fov_deg": _slider(widgets.FloatSlider, "fov (deg)", 180.0, 10.0, 360.0, 5.0),
            "rays": _slider(widgets.IntSlider, "rays", 181, 2, 721, 1),
            "step": _slider(widgets.IntSlider, "inspect step t", 0, 0, 1, 1),
        }
        self.sliders["step"].layout.width = "95%"
        self.step_slider = self.sliders["step"]
        self.readout = widgets.HTML()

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

        for name in ("gamma", "xi", "eta", "rho0", "fov_deg", "rays"):
            self.sliders[name].observe(self._on_param, names="value")
        self.step_slider.observe(self._on_step, names="value")
        self.dropdown.observe(self._on_dropdown, names="value")
        self.save_button.on_click(self._on_save_clicked)

        params = [self.sliders[k] for k in ("gamma", "xi", "eta", "rho0", "fov_deg", "rays")]
        self.widget = widgets.VBox([
            widgets.HBox([self.dropdown, self.filename, self.save_button]),
            *self._canvas_children(self.fig),
            self.step_slider,
            widgets.HBox(params[:3]), widgets.HBox(params[3:]),
            self.readout, self.status,
        ])
        self._finish()

    # -- the scene --------------------------------------------------------------------------
    def to_scenario(self) -> Scenario:
        """The edited scene, as a :class:`~lmcore.scenario.Scenario`."""
        return self.scenario

    def summary(self) -> str:
        """The readout as plain text (outcome, stuck step, each method's first alarm)."""
        return _summary_text(self.episode)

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

        from .plotting import new_figure

        fig, (ax, ax_belief) = new_figure(11.5, 5.6, ncols=2)
        view = _SceneView(ax, ax_belief, layers=self.view.layers,
                          belief_legend=self.view.belief_legend)
        view.set_scene(self.scenario)
        view.set_episode(self.scenario, self.episode)
        t = view.show(self.step_slider.value)
        ax.set_title(f"{self.scenario.name}, step {t} of {self.episode.steps} "
                     f"({_outcome_text(self.episode)})", fontsize=9)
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

    @_guarded(default=False)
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
                      "fov_deg": scenario.lidar.fov_deg, "rays": scenario.lidar.n_rays}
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
                step.value = min(_key_step(episode), step.max)
        finally:
            self._syncing = False
        self._show(step.value)
        if new_map and getattr(self, "_ready", False):
            self._freeze_layout()  # a map of another shape: its tick labels need room
        self.readout.value = _readout_html(episode)
        notes = _param_notes(scenario)
        if notes:
            self._say("; ".join(notes), "warning")
        else:
            self._say(f"{scenario.name}: {_outcome_text(episode)}")
        self._redraw()

    def _show(self, t: int) -> None:
        t = self.view.show(t)
        self.ax.set_title(f"{self.scenario.name}, step {t} of {self.episode.steps} "
                          f"({_outcome_text(self.episode)})", fontsize=9)

    def _vehicle(self):
        t = min(self.step_slider.value, len(self.episode.records) - 1)
        return self.episode.records[t].position

    # -- actions (each also a control) -----------------------------------------------------
    @_guarded(default=False)
    def move_obstacle(self, i: int, dx: float, dy: float) -> bool:
        """Translate obstacle ``i`` by ``(dx, dy)`` metres, re-rasterise and re-simulate.

        Refused (False, with the reason in ``status``) when the obstacle would cover the
        start, the goal or the vehicle at the inspected step, or leave the map entirely.
        """
        self._simulate(_moved_obstacle(self.scenario, int(i), float(dx), float(dy),
                                       self._vehicle()))
        return True

    @_guarded(default=False)
    def move_start(self, x: float, y: float) -> bool:
        """Put the start at ``(x, y)`` metres; refused inside an obstacle or off the map."""
        self._simulate(_moved_point(self.scenario, "start", float(x), float(y)))
        return True

    @_guarded(default=False)
    def move_goal(self, x: float, y: float) -> bool:
        """Put the goal at ``(x, y)`` metres; refused inside an obstacle or off the map."""
        self._simulate(_moved_point(self.scenario, "goal", float(x), float(y)))
        return True

    @_guarded(default=None)
    def show_step(self, t: int) -> int:
        """Inspect step ``t`` (clamped to the episode); returns the step shown."""
        t = int(min(max(int(t), 0), len(self.episode.records) - 1))
        if self.step_slider.value != t:
            self.step_slider.value = t  # the observer draws it
        return t

    @_guarded(default=None)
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
    @_guarded()
    def _on_param(self, change) -> None:
        if self._syncing:
            return
        s, v = self.scenario, {k: sl.value for k, sl in self.sliders.items()}
        changed = s.with_changes(
            apf=replace(s.apf, xi=float(v["xi"]), eta=float(v["eta"])),
            lidar=replace(s.lidar, range=float(v["rho0"]), fov_deg=float(v["fov_deg"]),
                          n_rays=int(v["rays"])),
            dbf=replace(s.dbf, gamma=float(v["gamma"])),
        )
        self._simulate(changed, reset_step=True)

    @_guarded()
    def _on_step(self, change) -> None:
        if self._syncing:
            return
        self._show(change["new"])
        self._redraw()

    @_guarded()
    def _on_dropdown(self, change) -> None:
        if self._syncing or change["new"] is None:
            return
        self.load(change["new"])

    @_guarded()
    def _on_save_clicked(self, _button) -> None:
        self.save(self.filename.value)

    @_guarded()
    def _on_drop(self, key, dx, dy) -> None:
        with self._dropping():  # answered by a blit (FigureBlitter)
            self._apply_drop(key, dx, dy)

    def _move_named(self, which: str, x: float, y: float) -> bool:
        return (self.move_start if which == "start" else self.move_goal)(x, y)
