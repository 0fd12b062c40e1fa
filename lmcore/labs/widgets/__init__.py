"""Interactive labs for the notebooks: drag obstacles, start and goal, move sliders, read the result.

The contract is ``docs/lab_api.md``; three widgets implement it:

* :class:`ForceFieldLab` (notebook 01, :mod:`lmcore.labs.widgets.forcefield`): the force field of
  one scene, an obstacle to drag;
* :class:`EpisodePlayer` (notebooks 02-04, :mod:`lmcore.labs.widgets.player`): play an episode
  step by step, with the LiDAR, the forces, the areas of Algorithm 1 and the belief;
* :class:`Explorer` (notebook 06, :mod:`lmcore.labs.widgets.explorer`): everything on one screen,
  with scenario files.

The package is in layers. The reusable interaction layer knows nothing of the labs:
:mod:`~lmcore.labs.widgets.drag` (:class:`DragController`, matplotlib's ``DraggableRectangle``
pattern), :mod:`~lmcore.labs.widgets.blit` (:class:`FigureBlitter`) and
:mod:`~lmcore.labs.widgets.geometry` (moving and hit-testing obstacles). The labs share
:mod:`~lmcore.labs.widgets.lab` (status line, guarded callbacks, the figure's life cycle),
:mod:`~lmcore.labs.widgets.scene` (the scene and one step of an episode on a map axes),
:mod:`~lmcore.labs.widgets.readout` (an episode in words) and :mod:`~lmcore.labs.widgets.edits` (the
checks a move must pass). A few habits, each learnt the hard way:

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

This package is imported by notebooks and tests only; nothing in the core imports it.
"""

from .askhuman import AskHumanLab
from .blit import FigureBlitter
from .drag import DragController, DragTarget
from .explorer import Explorer
from .forcefield import ForceFieldLab
from .geometry import obstacle_distance, translate_obstacle
from .lab import Refused
from .player import EpisodePlayer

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
