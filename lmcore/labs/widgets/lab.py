"""What every lab has: a status line, guarded callbacks, a figure and its life cycle.

:class:`LabBase` is the base of the three labs; :func:`guarded` turns an exception in
anything a user can trigger into one line in the status (in JupyterLab an exception in a
callback is otherwise lost in the log).
"""

from __future__ import annotations

import contextlib
import functools
import html
import math
import weakref

import ipywidgets as widgets
import matplotlib.pyplot as plt

from lmcore.scenarios.scenario import ScenarioError

from . import edits
from .edits import Refused

__all__ = ["Refused", "guarded", "LabBase", "make_slider", "weak_callback", "widen_to"]

#: Colours of the status line, by level.
_LEVEL_COLOURS = {"error": "#c62828", "warning": "#a15c00", "info": "#37474f"}


def guarded(default=None):
    """Decorator for everything a user can trigger: exceptions become a status message.

    A :class:`Refused` or :class:`~lmcore.scenarios.scenario.ScenarioError` is the user's; anything else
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
                first = (str(exc).strip().splitlines() or [""])[0][:300]
                self._say(f"{type(exc).__name__}: {first} (the lab kept its last valid state)",
                          "error")
            return default
        return wrapper
    return decorate


class LabBase:
    """Status line, message helpers and the figure's life cycle, shared by the three labs."""

    def _init_status(self) -> None:
        self.status = widgets.HTML(value="")
        self.status.add_class("lmcore-status")  # how a browser test finds it
        self.message = ""            # the status line as plain text
        self.message_level = "info"
        self.last_error: Exception | None = None  # the last unexpected exception (a bug)

    def _say(self, text: str, level: str = "info") -> None:
        """Show one message in ``status`` (red for errors and refusals)."""
        self.message, self.message_level = text, level
        colour = _LEVEL_COLOURS[level]
        body = "<br>".join(html.escape(line) for line in text.splitlines())
        self.status.value = f'<span style="color:{colour}">{body}</span>'

    # -- parameter sliders (ForceFieldLab, Explorer: observers of ``self.sliders``) -------------
    @guarded()
    def _on_param(self, change) -> None:
        """A parameter slider moved: re-simulate with that one parameter changed.

        Only the slider the user moved is read: the others may show a value the scene does
        not hold exactly (a log slider cannot show ``eta = 0``), which must never be written
        back. When the change is refused, the slider goes back to the scene's value.
        """
        if self._syncing:
            return
        name = next(k for k, sl in self.sliders.items() if sl is change["owner"])
        try:
            self._simulate(edits.with_param(self.scenario, name, change["new"]))
        except BaseException:
            self._syncing = True
            try:
                change["owner"].value = change["old"]
            finally:
                self._syncing = False
            raise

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

        A lab with a :class:`FigureBlitter` (``self.frame``) answers a mouse drop or a
        step of its player with a blit instead (see :meth:`_blitting`); anything else asks
        for a full draw, which is what a notebook cell must do (ipympl #556).
        """
        if not getattr(self, "_ready", False):
            return
        frame = getattr(self, "frame", None)
        if frame is not None:
            frame.sync()  # new artists join the changing ones before any draw
            if getattr(self, "_blit_now", False) and frame.blit():
                return
        self.fig.canvas.draw_idle()

    @contextlib.contextmanager
    def _blitting(self):
        """The handling of a mouse drop or of a step of a player (the slider, Play): the
        canvas is on screen and the user waits.

        Its redraw is a blit (the fixed parts put back, the changing artists drawn), and
        pyplot's redraw-when-stale is held off meanwhile: in an interactive session
        (``%matplotlib widget``) it would ask for a full draw of the state the blit
        already shows.
        """
        fig = self.fig
        callback, fig.stale_callback = fig.stale_callback, None
        self._blit_now = True
        try:
            yield
        finally:
            self._blit_now = False
            fig.stale_callback = callback

    def _finish(self) -> None:
        """End of a constructor: fix the layout, then the first draw."""
        self._freeze_layout()
        self._ready = True
        self._redraw()

    def _free_figure_with_lab(self) -> None:
        """Close the figure when the lab is garbage (``del lab``), as :meth:`close` does.

        Only weak references lead from the widgets and the canvas back to the lab
        (:func:`weak_callback`), so a lab nobody holds is freed, and pyplot's reference to
        its figure with it.
        """
        self._finalizer = weakref.finalize(self, plt.close, self.fig)

    def close(self) -> None:
        """Close the figure (and free pyplot's reference to it)."""
        for helper in (getattr(self, "drag", None), getattr(self, "frame", None)):
            if helper is not None:
                helper.disconnect()
        plt.close(self.fig)

    def _ipython_display_(self):  # ``explorer`` alone in a cell shows the widget
        from IPython.display import display

        display(self.widget)


def weak_callback(method):
    """A function calling the bound ``method`` while its object lives, doing nothing after.

    Widget observers and matplotlib's wrapped handlers hold their callbacks strongly, and
    ipywidgets keeps every widget in a registry: a bound method given to them directly
    would keep the lab (and so its figure) alive forever.
    """
    ref = weakref.WeakMethod(method)

    def call(*args, **kwargs):  # no functools.wraps: its __wrapped__ would hold the method
        bound = ref()
        return None if bound is None else bound(*args, **kwargs)
    call.__name__ = call.__qualname__ = method.__name__
    return call


def widen_to(slider, value) -> None:
    """Set ``slider`` to ``value``, widening its range first so that it holds the value as
    it is (a slider clips to its range: a file's ``eta = 5000`` would become 1000).

    A :class:`ipywidgets.FloatLogSlider`'s ``min`` and ``max`` are exponents; it cannot show
    0 (or less), which it leaves at its lowest value: the labs read a slider only when the
    user moves it, so the scene's own value is kept.
    """
    if isinstance(slider, widgets.FloatLogSlider):
        if not value > 0:
            slider.value = slider.base ** slider.min
            return
        e = math.log(value, slider.base)
        slider.min, slider.max = min(slider.min, math.floor(e)), max(slider.max, math.ceil(e))
    else:
        slider.min, slider.max = min(slider.min, value), max(slider.max, value)
    slider.value = value


def make_slider(kind, description, value, lo, hi, step, readout_format=None, **kw):
    """A slider that reports only when released (``continuous_update=False``)."""
    opts = dict(description=description, min=lo, max=hi, step=step, value=value,
                continuous_update=False, style={"description_width": "initial"},
                layout=widgets.Layout(width="280px"), **kw)
    if readout_format:
        opts["readout_format"] = readout_format
    return kind(**opts)
