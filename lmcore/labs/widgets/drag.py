"""Dragging artists of one axes with the mouse (matplotlib's ``DraggableRectangle`` pattern).

Generic ipympl machinery, independent of any lab: a :class:`DragController` takes the lock on
a press near one of its :class:`DragTarget` objects, moves only that artist while the mouse
moves (blitted when the canvas can) and reports the displacement when the mouse is released.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import time
from typing import Callable

from matplotlib import transforms as mtransforms

from .blit import FigureBlitter, blit_box
from .geometry import clean_coordinate

__all__ = ["DragTarget", "DragController"]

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
        #: The clock of the motion pacing (seconds; a test may give its own).
        self.clock = time.perf_counter
        self._next_paint = 0.0  # no motion is painted before this time (clock's seconds)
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
        return blit_box(self.ax)

    def on_motion(self, event) -> None:
        """Move the dragged artist with the mouse (nothing else is recomputed)."""
        if self.active is None or self._press_xy is None:
            return
        x, y = self.to_data(event)
        dx, dy = x - self._press_xy[0], y - self._press_xy[1]
        artist = self.active.artist
        stale = self.ax.figure.stale
        artist.set_transform(mtransforms.Affine2D().translate(dx, dy) + self.ax.transData)
        if self._background is not None:
            start = self.clock()
            if start < self._next_paint:
                return  # the last paint is still being sent: the next motion shows this one
            self.canvas.restore_region(self._background)
            self.ax.draw_artist(artist)
            self.canvas.blit(self._blit_box())
            # Pacing: in a notebook a paint (blit, and the PNG ipympl makes of it) can cost
            # more than the ~33 ms between mouse moves, which then queue up in the kernel
            # and hold the release back. After a paint that took T, motions for the next T
            # only move the artist; the release is never held back by more than one paint.
            end = self.clock()
            self._next_paint = end + (end - start)
            # The blit shows the move: the figure is no staler than before it (a stale
            # figure is redrawn in full after every comm message of a notebook, and each
            # mouse move is one)
            self.ax.figure.stale = stale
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
        self.on_drop(key, clean_coordinate(dx), clean_coordinate(dy))

    def _end_drag(self) -> None:
        """Release the lock and put the artist back (the owner redraws it if accepted)."""
        if self.active is not None:
            artist = self.active.artist
            artist.set_animated(self._was_animated)
            artist.set_transform(self.ax.transData)
        self.active, self._press_xy, self._background = None, None, None
