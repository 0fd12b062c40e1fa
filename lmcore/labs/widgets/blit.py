"""Blitting a whole figure: the fixed parts drawn once, the changing artists over them.

Generic ipympl machinery, independent of any lab (:class:`FigureBlitter`).
"""

from __future__ import annotations

import math

from matplotlib.colors import to_rgba
from matplotlib.text import Text
import numpy as np

__all__ = ["blit_box", "FigureBlitter"]

def blit_box(ax):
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
    fixed : list of matplotlib.artist.Artist, optional
        Children of the axes that do not change either (drawn once, with the ticks): e.g.
        the titles of a player, which outside the axes' box would otherwise be put back
        from the text cache or drawn again at every blit. A change to one of them needs a
        full draw.

    Notes
    -----
    Call :meth:`sync` after making new artists and before the figure is drawn: an artist
    made after the last sync is drawn by a full draw as a fixed part, and the copy saved
    then is thrown away (the next :meth:`blit` falls back to a full draw).
    ``savefig`` draws animated artists itself (matplotlib does, while saving), so files and
    snapshots are complete. In ipympl ``canvas.supports_blit`` is False, yet
    ``restore_region`` / ``draw`` / ``canvas.blit`` work and send the changed pixels.
    """

    def __init__(self, fig, axes, refit=(), fixed=()):
        self.fig = fig
        self.canvas = fig.canvas
        self.axes = list(axes)
        self.refit = list(refit)
        self.fixed = tuple(fixed)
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
        fixed = (ax.patch, ax.xaxis, ax.yaxis, *self.fixed)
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
        self._boxes = {ax: self.canvas.copy_from_bbox(blit_box(ax)) for ax in self.axes}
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
        if any(box.overlaps(blit_box(ax)) for ax in self.axes):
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
        self._shown()

    def _shown(self) -> None:
        """The canvas now shows the figure as it is: say so (``fig.stale = False``).

        Drawing the changing artists after ``Figure.draw`` has cleared the flag marks the
        figure stale again (a spine's extent updates its axis' ticks, and ticks are not
        animated, so they report it). pyplot's post-execute hook, which ipykernel runs after
        every comm message (the front end's draw request is one), asks for a draw of every
        stale figure: a figure stale after its own draw was drawn again and again, forever.
        """
        self.fig.stale = False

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
        self._shown()  # every changing artist drawn over current fixed parts
        return True

    def axes_background(self, ax, exclude=None):
        """The box of ``ax`` (:func:`blit_box`) as it shows now without ``exclude``.

        The fixed parts put back in the box, the other changing artists of the axes drawn
        over them (its titles are outside the box and stay as they are), and the box
        copied: the background a drag paints the dragged artist on. None when the saved
        copy does not fit the figure any more.
        """
        self.sync()
        if not self.valid():
            return None
        stale = self.fig.stale  # drawing into the buffer changes nothing the user sees
        self.canvas.restore_region(self._boxes[ax])
        renderer = self.canvas.get_renderer()
        outside = (ax.title, getattr(ax, "_left_title", None), getattr(ax, "_right_title", None))
        for a in self.changing(ax):
            if a is not exclude and not any(a is t for t in outside):
                a.draw(renderer)
        self.fig.stale = stale
        return self.canvas.copy_from_bbox(blit_box(ax))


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

