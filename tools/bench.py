"""Speed figures of lmcore, each measured against a plain NumPy reference (``bash run.sh bench``).

The figures and their targets (2-core machine, medians unless said):

=====================  ===============================================================  ==========
figure                 what is timed                                                    target
=====================  ===============================================================  ==========
``scan_us``            one ``scan()`` (181 rays, 180 deg, 5 m) on the 0.05 m maps of     <= 40 us
                       the bundled scenarios, from the poses of their episodes, as a
                       caller scanning a map again and again makes it (from its second
                       call on an array, ``scan`` reuses the array's free-space map)
``episode_ms``         the wall case (Table 1, case 1) simulated to its end with all     <= 20 ms
                       three predictors observing
``drag_ms_median``     the explorer (``lmcore.labs.widgets.Explorer("wall")``, Agg backend):  <= 50 ms
``drag_ms_p95``        a synthesised press / motion / release on the wall, until the     <= 100 ms
                       canvas holds the new picture (the explorer's blit, or a full
                       ``fig.canvas.draw()`` when it asks for one; see time_drags)
``gamma_ms``           the explorer on the wall (Agg): the gamma slider set in code,    <= 30 ms
                       until the readout and the alarm line show the new gamma and the
                       canvas holds the picture (the stored belief trace re-scored,
                       nothing simulated; see time_gamma)
``steps_per_s_1core``  simulated steps per second over the bundled scenarios, each       >= 20 000
                       run to its end with all predictors observing
                       (``run_scenario(scenario, keep_areas=False)``: no per-step copy of
                       the DBF's raster, which only drawing needs), the set repeated to
                       ~17 000 steps (~0.65 s), one process; median of 15 runs
``steps_per_s_2cores`` the same shared by two processes (``multiprocessing``,          >= 1.7 x
                       spawn); median of 15 runs, each paired with a one-process one;
                       the target is on the ratio of the two medians
``first_call_s``       a fresh ``python -c "import lmcore ...; run one episode"`` with   <= 5 s
                       numba's on-disk cache empty (compilation included)
=====================  ===============================================================  ==========

The reference is :mod:`lmcore.reference`, the whole method on one screen in plain NumPy: a
fixed-step sampling ray caster (``reference_cast_rays``) and an episode written as a per-step
Python loop over the readable versions of every equation (``reference_episode``). It runs in
the same process,
so every speed-up is a ratio measured now (``reference_scan_us``, ``reference_episode_ms``).

The batch figures come from one harness (:class:`BatchWorkers`): two spawned workers, warmed
before any clock runs, each sent the whole list of episodes in one message, released together
by a barrier, then taking the episodes one by one, longest first, from a counter in shared
memory (a work queue the parent takes no part in); the parent's clock runs from that start
signal until the last worker reports, and the parent sleeps meanwhile. One-process and
two-process runs alternate (15 pairs: the host's speed moves within seconds, so many short
pairs estimate the ratio better than a few long ones).
The same harness and pairs also time a control, a pure-Python loop (no NumPy), on one and two
processes: its scaling (``machine_scaling`` in the table's footer) is what this machine gives
any CPU-bound work, the ceiling beside ours. It is context only, no target.

The benchmark is not a test: CI runs ``bash run.sh bench --quick`` once to prove that it works
(few repetitions, rough figures).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import gc
import json
import math
import multiprocessing
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from lmcore.cli import StickyInterrupt
from lmcore.config import Lidar
from lmcore.analysis.experiment import run_scenario
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario
from lmcore.method.sensor import scan
from lmcore.reference import reference_cast_rays, reference_episode

__all__ = ["TARGETS", "Figures",
           "BatchRun", "BatchWorkers", "time_batch", "measure", "format_table", "main"]

#: The issue's targets: (comparison, value, unit) per figure.
TARGETS = {
    "scan_us": ("<=", 40.0, "us"),
    "episode_ms": ("<=", 20.0, "ms"),
    "drag_ms_median": ("<=", 50.0, "ms"),
    "drag_ms_p95": ("<=", 100.0, "ms"),
    "gamma_ms": ("<=", 30.0, "ms"),
    "steps_per_s_1core": (">=", 20_000.0, "steps/s"),
    "steps_per_s_2cores": (">=", 1.7, "x one core"),  # relative to steps_per_s_1core
    "first_call_s": ("<=", 5.0, "s"),
    # The explorer as a student gets it: JupyterLab in headless Chromium (time_browser)
    "browser_drag_ms_median": ("<=", 150.0, "ms"),
    "browser_drag_ms_p95": ("<=", 300.0, "ms"),
    # last 5 / first 5; or their medians within one display frame (FRAME_MS), the
    # resolution of a canvas time (read at an animation frame)
    "browser_drag_trend": ("<=", 1.0, "last 5/first 5, or within a frame"),
    "browser_gamma_ms": ("<=", 60.0, "ms"),
    "kernel_idle_s": ("<=", 1.0, "s"),
    # notebook 02's episode player: Play, steps shown per second (tools.browser.drive_player)
    "browser_player_steps_per_s": (">=", 10.0, "steps/s"),
}
#: The browser figures, in the order of the table.
BROWSER_KEYS = ("browser_drag_ms_median", "browser_drag_ms_p95", "browser_drag_trend",
                "browser_drag_growth_ms", "browser_gamma_ms", "kernel_idle_s",
                "browser_player_steps_per_s")
#: One display frame at 60 Hz (ms): the resolution of a canvas time in the browser, which
#: is read at an animation frame. Two medians closer than this cannot be told apart.
FRAME_MS = 1000.0 / 60.0

#: The case of the episode and drag figures.
CASE = "wall"


#: Ctrl-C, remembered: an interrupt Python swallowed (it landed in a weakref callback) still
#: ends the run at the next stage (see :class:`lmcore.cli.StickyInterrupt`).
_INTERRUPT = StickyInterrupt()


def _progress(text: str) -> None:
    """Progress goes to stderr, so ``--json`` keeps stdout to the one object."""
    _INTERRUPT.check()
    print(text, file=sys.stderr, flush=True)


# =============================================================================================
# The figures
# =============================================================================================


@dataclass
class Figures:
    """Every figure of one run (the JSON object's keys, plus a few details for the table)."""

    scan_us: float
    reference_scan_us: float
    episode_ms: float
    reference_episode_ms: float
    drag_ms_median: float
    drag_ms_p95: float
    steps_per_s_1core: float
    steps_per_s_2cores: float
    first_call_s: float            # numba's cache empty: compilation included
    first_call_warm_s: float       # numba's cache filled by the cold run
    detail: dict
    #: The browser figures (:data:`BROWSER_KEYS`), empty when no Chromium is here.
    browser: dict = field(default_factory=dict)
    #: A gamma change in the explorer, in process (:func:`time_gamma`), ms.
    gamma_ms: float = math.nan

    def to_json(self) -> dict:
        """The object ``bash run.sh bench --json`` prints (with the browser figures when
        Chromium was there)."""
        keys = ("scan_us", "episode_ms", "drag_ms_median", "drag_ms_p95", "steps_per_s_1core",
                "steps_per_s_2cores", "first_call_s", "reference_scan_us",
                "reference_episode_ms", "first_call_warm_s")
        out = {k: float(getattr(self, k)) for k in keys}
        if math.isfinite(self.gamma_ms):
            out["gamma_ms"] = float(self.gamma_ms)
        out.update({k: float(self.browser[k]) for k in BROWSER_KEYS if k in self.browser})
        return out


def _scenarios() -> dict:
    return {name: load_scenario(path) for name, path in bundled_scenarios().items()}


def _scan_poses(scenarios: dict) -> list:
    """``(grid, position, heading)`` of every step of every bundled episode."""
    poses = []
    for sc in scenarios.values():
        for rec in run_scenario(sc, keep_areas=False).records:
            poses.append((sc.grid, rec.position, rec.heading))
    return poses


def time_scan(poses: list, reps: int, ref_reps: int) -> tuple[float, float]:
    """Median microseconds of one scan, ours and the reference's, over the poses."""
    lidar = Lidar()  # 181 rays, 180 deg, 5 m
    out = np.empty(lidar.n_rays)
    for grid, p, h in poses[:50]:
        scan(grid, p, h, lidar, out)  # warm: compiled, caches filled
    clock = time.perf_counter_ns
    ours = np.empty(reps)
    for k in range(reps):
        grid, p, h = poses[k % len(poses)]
        t0 = clock()
        scan(grid, p, h, lidar, out)
        ours[k] = clock() - t0
    ref = np.empty(ref_reps)
    stride = max(1, len(poses) // ref_reps)
    for k in range(ref_reps):
        grid, p, h = poses[(k * stride) % len(poses)]
        t0 = clock()
        reference_cast_rays(grid, p, lidar.angles(h), lidar.range)
        ref[k] = clock() - t0
    return float(np.median(ours)) / 1e3, float(np.median(ref)) / 1e3


def time_episode(scenario, reps: int, ref_reps: int) -> tuple[float, float, int, int]:
    """Median milliseconds of one episode, ours and the reference's, and their steps."""
    run_scenario(scenario)  # warm
    ours = []
    for _ in range(reps):
        t0 = time.perf_counter()
        steps = len(run_scenario(scenario).records)
        ours.append(time.perf_counter() - t0)
    ref = []
    for _ in range(ref_reps):
        t0 = time.perf_counter()
        ref_steps = reference_episode(scenario).steps
        ref.append(time.perf_counter() - t0)
    return float(np.median(ours)) * 1e3, float(np.median(ref)) * 1e3, steps, ref_steps


def time_drags(drags: int, name: str = CASE) -> tuple[float, float, dict]:
    """Median and 95th percentile milliseconds of one drag of the wall in the explorer.

    Each drag is a synthesised left press on the first obstacle, one motion and a release
    0.3 m to the side (alternately left and right, so the scene stays alike), sent through
    ``fig.canvas.callbacks.process``. The time runs from the press until the canvas' buffer
    holds the finished picture of the new state, which is what a user's screen gets: the
    explorer answers a drop by re-rasterising, re-simulating, updating its artists and
    blitting them over the saved fixed parts of the figure (``FigureBlitter``); in a
    notebook ipympl then sends that very buffer (``canvas.blit``), as it does after a full
    draw. When the explorer asks for a full draw instead (``draw_idle``, e.g. its saved copy
    no longer fits the figure), that one draw is done and timed here too, as an interactive
    canvas coalesces it (Agg's own ``draw_idle`` would draw at once, maybe twice).

    The picture is checked, outside the timing: after the warm-up drag and after the last
    one the buffer must equal a full redraw of the same state (:func:`_blit_matches_draw`),
    else a RuntimeError.
    """
    import matplotlib

    if matplotlib.get_backend().lower() != "agg":
        matplotlib.use("Agg", force=True)
    from matplotlib.backend_bases import MouseEvent

    from lmcore.labs.widgets import Explorer

    explorer = Explorer(name)
    try:
        fig, ax = explorer.fig, explorer.ax
        canvas = fig.canvas
        canvas.draw()  # aspect='equal': the axes box is final only after a draw

        def send(kind, x, y):
            px, py = ax.transData.transform((x, y))
            canvas.callbacks.process(kind, MouseEvent(kind, canvas, px, py, button=1))

        requested = []  # draw_idle calls, done once after the release (see above)
        canvas.draw_idle = lambda *args, **kwargs: requested.append(True)

        times, split = [], {"press_ms": [], "release_ms": [], "draw_ms": []}
        full_draws = 0
        for k in range(drags + 1):  # the first drag warms the caches; not counted
            wall = explorer.scenario.obstacles[0]
            cx, cy = (np.asarray(wall.min) + np.asarray(wall.max)) / 2.0
            dx = 0.3 if k % 2 == 0 else -0.3
            requested.clear()
            t0 = time.perf_counter()
            send("button_press_event", cx, cy)
            send("motion_notify_event", cx + dx / 2, cy)
            t1 = time.perf_counter()
            send("button_release_event", cx + dx, cy)
            t2 = time.perf_counter()
            if requested:
                canvas.draw()
            t3 = time.perf_counter()
            if explorer.scenario.obstacles[0] == wall:
                raise RuntimeError(f"the drag did not move the wall: {explorer.message}")
            if k == 0 or k == drags:
                _blit_matches_draw(canvas)
            if k > 0:
                full_draws += bool(requested)
                times.append(t3 - t0)
                split["press_ms"].append(t1 - t0)
                split["release_ms"].append(t2 - t1)
                split["draw_ms"].append(t3 - t2)
        detail = {k: float(np.median(v)) * 1e3 for k, v in split.items()}
        detail["drag_full_draws"] = full_draws
    finally:
        vars(explorer.fig.canvas).pop("draw_idle", None)
        explorer.close()
    times = np.asarray(times) * 1e3
    return float(np.median(times)), float(np.percentile(times, 95)), detail


#: The gamma values :func:`time_gamma` steps through, in turn: each differs from the last,
#: and the DBF's alarm of the wall moves between them (step 98 at 0.85, later at 0.95).
GAMMA_VALUES = (0.95, 0.5, 0.86, 0.3, 0.99, 0.85)


def time_gamma(changes: int, name: str = CASE) -> tuple[float, dict]:
    """Median milliseconds of one change of the explorer's gamma slider, to the picture.

    The slider's value is set in code (what ipywidgets does on a key press or a release),
    stepping through :data:`GAMMA_VALUES`. The time runs from the change until the readout
    holds the new threshold and alarm and the canvas' buffer holds the finished picture:
    the explorer's own redraw (a blit), or, when it asks for a full draw (``draw_idle``),
    that one draw, as in :func:`time_drags`.

    Checked outside the timing: after every change the readout names the new gamma and
    the DBF alarm line stands at the alarm of the explorer's episode; after the warm-up
    change and the last one that alarm is the one a re-simulation at that gamma raises
    and the buffer equals a full redraw (:func:`_blit_matches_draw`); else a RuntimeError.

    Parameters
    ----------
    changes : int
        Timed changes (one more, first, warms the caches).
    name : str
        The bundled scenario the explorer opens.

    Returns
    -------
    median_ms : float
        Median milliseconds of a change (ms).
    detail : dict
        ``gamma_ms_p95`` (ms), ``gamma_handler_ms`` (median ms until the slider's observer
        returned), ``gamma_draw_ms`` (median ms of the full draw when asked for) and
        ``gamma_full_draws`` (how many of the timed changes asked for one).
    """
    import matplotlib

    if matplotlib.get_backend().lower() != "agg":
        matplotlib.use("Agg", force=True)

    from lmcore.labs.widgets import Explorer

    explorer = Explorer(name)
    try:
        canvas = explorer.fig.canvas
        canvas.draw()
        requested = []  # draw_idle calls, done once after the change (see time_drags)
        canvas.draw_idle = lambda *args, **kwargs: requested.append(True)
        slider = explorer.sliders["gamma"]
        times, handler, draws = [], [], []
        full_draws = 0
        for k in range(changes + 1):  # the first change warms the caches; not counted
            g = GAMMA_VALUES[k % len(GAMMA_VALUES)]
            if abs(slider.value - g) < 1e-9:
                g = GAMMA_VALUES[(k + 1) % len(GAMMA_VALUES)]
            requested.clear()
            t0 = time.perf_counter()
            slider.value = g
            t1 = time.perf_counter()
            if requested:
                canvas.draw()
            t2 = time.perf_counter()
            _check_gamma(explorer, g, resimulate=(k == 0 or k == changes))
            if k == 0 or k == changes:
                _blit_matches_draw(canvas)
            if k > 0:
                full_draws += bool(requested)
                times.append(t2 - t0)
                handler.append(t1 - t0)
                if requested:
                    draws.append(t2 - t1)
    finally:
        vars(explorer.fig.canvas).pop("draw_idle", None)
        explorer.close()
    times = np.asarray(times) * 1e3
    detail = {"gamma_ms_p95": float(np.percentile(times, 95)),
              "gamma_handler_ms": float(np.median(handler)) * 1e3,
              "gamma_draw_ms": float(np.median(draws)) * 1e3 if draws else 0.0,
              "gamma_full_draws": full_draws}
    return float(np.median(times)), detail


def _check_gamma(explorer, gamma: float, resimulate: bool) -> None:
    """Raise unless the explorer shows ``gamma``: its readout and DBF alarm line; with
    ``resimulate``, also that the alarm is a re-simulation's at that gamma."""
    if explorer.last_error is not None or explorer.message_level == "error":
        raise RuntimeError(f"the gamma change failed: {explorer.message}")
    if f"gamma = {gamma:.2f}" not in explorer.readout.value:
        raise RuntimeError(f"the readout does not show gamma = {gamma:.2f}")
    alarm = explorer.episode.predictions["dbf"]
    line = explorer.view.belief_artists["alarm"]
    if (alarm is None) == line.get_visible() or (
            alarm is not None and line.get_xdata()[0] != alarm.step):
        raise RuntimeError(f"the alarm line does not show the DBF alarm {alarm}")
    if resimulate:
        fresh = run_scenario(explorer.scenario, gamma=gamma).predictions["dbf"]
        if (fresh is None) != (alarm is None) or (
                fresh is not None and (fresh.step, fresh.belief) != (alarm.step, alarm.belief)):
            raise RuntimeError(f"the explorer shows the alarm {alarm}; a re-simulation at "
                               f"gamma = {gamma} raises {fresh}")


#: How far the blitted picture may be from a full redraw: at most this fraction of the
#: pixels may differ, by at most this much (0-255, any channel). The blit draws the
#: changing artists in the order of a full draw, over the very pixels a full draw puts
#: under them: the two are equal byte for byte with matplotlib 3.11. The sliver allowed
#: is for antialiased edge pixels (a tick mark meeting a clipped artist) that another
#: rasteriser could blend in another order; a missing artist changes thousands of pixels.
DRAG_PIXEL_FRACTION = 1e-4
DRAG_PIXEL_TOLERANCE = 64


def _blit_matches_draw(canvas) -> None:
    """Raise unless the canvas' buffer equals a full redraw of the same state."""
    shown = np.asarray(canvas.buffer_rgba()).copy()
    canvas.draw()
    full = np.asarray(canvas.buffer_rgba())
    diff = np.abs(shown.astype(int) - full.astype(int)).max(axis=2)
    if diff.max() > DRAG_PIXEL_TOLERANCE or np.mean(diff > 0) > DRAG_PIXEL_FRACTION:
        raise RuntimeError(f"the drag's picture differs from a full draw: {np.sum(diff > 0)} "
                           f"pixels, by up to {diff.max()} of 255")


# -- batch over processes -----------------------------------------------------------------
#
# The harness: ``BatchWorkers`` spawns the worker processes once and warms them (numba's
# cache loaded, every bundled episode run once, the heap frozen). A timed run sends each
# worker the whole task list, longest first, in one message; each worker then waits at a
# barrier, which the parent joins too: its opening is the start signal, and the clock starts
# there. The workers take the tasks one by one through a shared counter (a work queue in
# shared memory, under its lock: the parent takes no part), so a worker whose core runs
# slower for a while simply takes fewer tasks, and the two finish within one short task of
# each other. The parent blocks on its pipes (a read, not a poll) until every worker has
# sent back, once, when the list is done, its count, its own start and end and its CPU
# seconds. So while the clock runs the parent sleeps, leaving both cores to the workers.

#: Simulated steps in one timed batch run, about: the bundled set is repeated
#: ``copies = round(BATCH_STEPS / steps of the set)`` times (at least once), a run of
#: 0.85 s at the 20 000 steps/s target. ``--quick`` (CI) uses ``BATCH_STEPS_QUICK``.
BATCH_STEPS = 17_000
BATCH_STEPS_QUICK = 4_000

#: 1-process / 2-process pairs of timed runs (alternated), in full mode and with ``--quick``.
BATCH_PAIRS = 15
BATCH_PAIRS_QUICK = 1

#: The control's work is cut into this many equal tasks (handed out as the episodes are).
CONTROL_CHUNKS = 64

#: A timed run in which a worker got less of its time on a CPU than this was disturbed by
#: another process of the machine (the table says so; the run still counts).
CPU_SHARE_DISTURBED = 0.9

#: Seconds any party waits at the start barrier before giving up (a worker died).
BATCH_TIMEOUT_S = 600.0

_WORKER_SCENARIOS: dict = {}


def _worker_init() -> None:
    """Load the bundled scenarios and run each once (numba's cache loaded, caches warm).

    Then freeze the heap as it stands: the ~2.5e5 objects that importing numba and SciPy
    leaves would otherwise be rescanned by every full pass of the cyclic garbage collector
    (~0.1 s each, one every few dozen episodes, as the episodes' records age), which would
    time the collector rather than the simulation. A long-running batch worker does the same.
    """
    _WORKER_SCENARIOS.update(_scenarios())
    for sc in _WORKER_SCENARIOS.values():
        run_scenario(sc, keep_areas=False)
    gc.collect()
    gc.freeze()


def _worker_episode(name: str) -> int:
    """One episode with all predictors observing; returns its simulated steps.

    ``keep_areas=False``: the DBF predictor would otherwise store a copy of its ``RA``
    raster at every step, for drawing only; a batch study draws nothing.
    """
    return len(run_scenario(_WORKER_SCENARIOS[name], keep_areas=False).records)


def _spin(iterations: int) -> int:
    """The control: a pure-Python CPU-bound loop (integers only, no NumPy); returns its
    iteration count."""
    x = 0
    for i in range(iterations):
        x = (x * 31 + i) & 0xFFFF
    return iterations


_TASKS = {"episodes": _worker_episode, "control": _spin}


def _worker_main(conn, barriers: dict, next_task) -> None:
    """A batch worker: warm up, then run one task list per message until told to stop (None).

    A message is ``(kind, tasks, processes)``; the worker waits at ``barriers[processes]``
    (the start signal), then takes task after task by their index from the shared counter
    ``next_task`` (a ``multiprocessing.Value``, reset by the parent before the message) until
    the list is done, and sends ``(work, start, end, cpu)`` (its ``time.perf_counter()``
    readings and the CPU seconds it got meanwhile) or ``("error", traceback)``.
    """
    import signal
    import traceback

    # Ctrl-C in a terminal reaches the whole process group: the parent handles it (one line,
    # status 130) and ends the workers, which must not print tracebacks of their own
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        _worker_init()
        conn.send(("ready", os.getpid()))
    except BaseException:
        conn.send(("error", traceback.format_exc()))
        return
    clock = time.perf_counter
    while (message := conn.recv()) is not None:
        kind, tasks, processes = message
        barrier = barriers[processes]
        try:
            task = _TASKS[kind]
            gc.collect()  # the last run's garbage, collected outside the clock
            barrier.wait(BATCH_TIMEOUT_S)
            t0, cpu0 = clock(), time.process_time()
            work = 0
            while True:
                with next_task.get_lock():  # the work queue: take the next index
                    k = next_task.value
                    next_task.value = k + 1
                if k >= len(tasks):
                    break
                work += task(tasks[k])
            t1, cpu1 = clock(), time.process_time()
        except BaseException:
            barrier.abort()  # the parent stops waiting for the start
            conn.send(("error", traceback.format_exc()))
            return
        conn.send((work, t0, t1, cpu1 - cpu0))


@dataclass
class BatchRun:
    """One timed batch run.

    Attributes
    ----------
    work : int
        Work done by all workers: simulated steps (``"episodes"``) or loop iterations
        (``"control"``).
    elapsed_s : float
        Seconds on the parent's clock, from the start signal to the last worker's report.
    worker_s : list of float
        Each worker's own seconds, from its start until the list was done.
    worker_cpu_s : list of float
        The CPU seconds each worker got meanwhile (``time.process_time``): below its
        ``worker_s`` when another process of this machine took its core for a while.
    """

    work: int
    elapsed_s: float
    worker_s: list
    worker_cpu_s: list

    @property
    def rate(self) -> float:
        """Work per second of the parent's clock (steps/s or iterations/s)."""
        return self.work / self.elapsed_s

    @property
    def imbalance(self) -> float:
        """The workers' spread: ``1 - shortest / longest`` of their own seconds (0: even)."""
        return 1.0 - min(self.worker_s) / max(self.worker_s)

    @property
    def cpu_share(self) -> float:
        """The lowest share of a worker's own seconds that it spent on a CPU (1: all)."""
        return min(c / w for c, w in zip(self.worker_cpu_s, self.worker_s))


def _start_ignoring_sigint(proc) -> None:
    """``proc.start()`` with SIGINT ignored meanwhile, so that the spawned interpreter starts
    with it ignored (Python installs its KeyboardInterrupt handler only where SIGINT is at its
    default): a Ctrl-C while a worker still imports would otherwise print its traceback."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        proc.start()  # signal handlers can only be set from the main thread
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        proc.start()
    finally:
        signal.signal(signal.SIGINT, previous)


class BatchWorkers:
    """Spawned, warmed batch worker processes and the timed runs over them.

    Parameters
    ----------
    processes : int
        Worker processes to start (``multiprocessing``, spawn), >= 1. A run may use fewer:
        the others stay blocked on their pipes, idle.

    Notes
    -----
    Use as a context manager; the workers stop on exit. Starting them takes a few seconds
    (importing lmcore, loading numba's cache, one warm-up episode per bundled scenario).
    """

    def __init__(self, processes: int = 2):
        if processes < 1:
            raise ValueError(f"processes must be >= 1, got {processes}")
        ctx = multiprocessing.get_context("spawn")
        # one barrier per run size: the parent and the workers of the run
        self._barriers = {k: ctx.Barrier(k + 1) for k in range(1, processes + 1)}
        self._next_task = ctx.Value("q", 0)  # the work queue's next index (under its lock)
        self._conns, self._procs = [], []
        try:
            for _ in range(processes):
                parent_end, child_end = ctx.Pipe()
                proc = ctx.Process(target=_worker_main,
                                   args=(child_end, self._barriers, self._next_task),
                                   daemon=True)
                _start_ignoring_sigint(proc)
                child_end.close()  # the worker's death then shows as EOF here
                self._conns.append(parent_end)
                self._procs.append(proc)
            for conn in self._conns:
                self._reply(conn)  # "ready": warmed, blocked on its pipe
        except BaseException:
            self.close()
            raise

    @staticmethod
    def _reply(conn):
        try:
            reply = conn.recv()
        except EOFError:
            raise RuntimeError("a batch worker died") from None
        if reply[0] == "error":
            raise RuntimeError(f"a batch worker failed:\n{reply[1]}")
        return reply

    def run(self, kind: str, tasks: list, costs: list, processes: int) -> BatchRun:
        """Time one run of ``tasks`` on ``processes`` workers, longest task first.

        Parameters
        ----------
        kind : {"episodes", "control"}
            ``"episodes"``: each task is a bundled scenario's name, simulated to its end with
            all predictors observing (``run_scenario(scenario, keep_areas=False)``).
            ``"control"``: each task is an iteration count of a pure-Python loop.
        tasks : list
            The tasks, names or iteration counts.
        costs : list of float
            Each task's expected cost (steps or iterations): the tasks are handed out in
            decreasing cost, so the workers finish within one short task of each other.
        processes : int
            Workers to use, 1 up to the number started.

        Returns
        -------
        BatchRun
        """
        if kind not in _TASKS:
            raise ValueError(f"unknown kind {kind!r}")
        if processes not in self._barriers:
            raise ValueError(f"processes must be 1 to {len(self._conns)}, got {processes}")
        order = sorted(range(len(tasks)), key=lambda i: costs[i], reverse=True)
        queue = [tasks[i] for i in order]
        conns = self._conns[:processes]
        self._next_task.value = 0
        for conn in conns:
            conn.send((kind, queue, processes))  # the whole list, in one message
        clock = time.perf_counter
        try:
            self._barriers[processes].wait(BATCH_TIMEOUT_S)  # the start signal
        except threading.BrokenBarrierError:
            for conn in conns:
                self._reply(conn)  # raises with the worker's error
            raise RuntimeError("a batch worker did not reach the start") from None
        t0 = clock()
        replies = [self._reply(conn) for conn in conns]  # blocks until each one's report
        t1 = clock()
        # The parent may get its core back after the workers started (they may hold both
        # cores by then): the clock starts at the first start any process saw. perf_counter
        # is one system-wide monotonic clock (CLOCK_MONOTONIC on Linux), so the workers'
        # readings compare with the parent's.
        start = min([t0] + [r[1] for r in replies])
        return BatchRun(work=sum(r[0] for r in replies), elapsed_s=t1 - start,
                        worker_s=[float(r[2] - r[1]) for r in replies],
                        worker_cpu_s=[float(r[3]) for r in replies])

    def close(self) -> None:
        """Stop the workers (each finishes its current message first)."""
        for conn in self._conns:
            try:
                conn.send(None)
            except OSError:
                pass
        for proc in self._procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
                proc.join()
        for conn in self._conns:
            conn.close()
        self._conns, self._procs = [], []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _spin_rate() -> float:
    """The control loop's iterations per second in this process (best of a few tries)."""
    n, best = 200_000, math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        _spin(n)
        best = min(best, time.perf_counter() - t0)
    return n / best


def time_batch(scenarios: dict, pairs: int, batch_steps: int) -> tuple[float, float, dict]:
    """Batch throughput on one and two processes, and the same harness's control.

    The bundled set is repeated ``round(batch_steps / its steps)`` times (at least once,
    see ``BATCH_STEPS``). Each round times the batch on one process and on two,
    then the control (:func:`_spin`, about as long on one process as the batch, in
    ``CONTROL_CHUNKS`` equal tasks) on one and on two, all over the same warmed workers; one
    process goes first in even rounds, two in odd ones. A first round warms up
    and is not counted (the first runs after the workers' start were up to 2 x slower
    here); ``pairs`` rounds follow.

    Parameters
    ----------
    scenarios : dict of str to Scenario
        The bundled scenarios, by name (each worker loads its own copy by the same names).
    pairs : int
        Rounds of runs, >= 1.
    batch_steps : int
        About how many simulated steps one run should hold (see ``BATCH_STEPS``).

    Returns
    -------
    steps_per_s_1core : float
        Median simulated steps per second of the one-process runs (steps/s).
    steps_per_s_2cores : float
        Median simulated steps per second of the two-process runs (steps/s).
    detail : dict
        ``batch_steps`` (steps per run), ``batch_copies``, ``batch_pairs``;
        ``batch_1core_s``, ``batch_2cores_s`` (median seconds of a run);
        ``steps_per_s_1core_min``, ``steps_per_s_1core_max`` (steps/s); ``scaling``
        (``steps_per_s_2cores / steps_per_s_1core``, the figure the target is on),
        ``scaling_min``, ``scaling_max`` (min and max over the pairs of two-process rate /
        one-process rate); ``batch_imbalance`` (median over the two-process runs of
        ``1 - shortest / longest`` of the workers' own seconds); ``batch_overhead_s`` (median
        seconds of the parent's clock beyond the slowest worker's own);
        ``batch_cpu_share_min`` (over every timed run, batch or control, the lowest
        :attr:`BatchRun.cpu_share`: well below 1, another process of this machine took a
        worker's core for a while, e.g. a compilation); ``batch_disturbed_runs`` of
        ``batch_timed_runs`` (those runs whose ``cpu_share`` is below
        ``CPU_SHARE_DISTURBED``); ``control_iterations`` (loop iterations per control
        run); ``control_rate_1core`` (median iterations per second of the control on one
        process: the machine's own speed in this run, to compare runs by); ``machine_scaling``,
        ``machine_scaling_min``, ``machine_scaling_max`` (the control's ratios, as
        ``scaling``).
    """
    lengths = {name: len(run_scenario(sc, keep_areas=False).records)
               for name, sc in scenarios.items()}
    set_steps = sum(lengths.values())
    copies = max(1, round(batch_steps / set_steps))
    names = list(lengths) * copies
    costs = [lengths[n] for n in names]
    total = sum(costs)
    spin_rate = _spin_rate()
    runs = {key: [] for key in ("one", "two", "control_one", "control_two")}
    with BatchWorkers(2) as workers:
        chunks = None
        for round_ in range(pairs + 1):  # alternated, so a busy spell hits both alike
            # one process first in even rounds, two first in odd ones: a steady drift of the
            # host's speed then favours neither
            sizes = (1, 2) if round_ % 2 == 0 else (2, 1)
            timed = {p: workers.run("episodes", names, costs, p) for p in sizes}
            one, two = timed[1], timed[2]
            if chunks is None:  # the control: about as long as the simulation on one core
                size = max(1, int(spin_rate * one.elapsed_s / CONTROL_CHUNKS))
                chunks = [size] * CONTROL_CHUNKS
            timed = {p: workers.run("control", chunks, chunks, p) for p in sizes}
            control_one, control_two = timed[1], timed[2]
            if round_ == 0:
                continue  # the warm-up round: the first runs after the start are slower
            for key, run in zip(runs, (one, two, control_one, control_two)):
                runs[key].append(run)
    for run in runs["one"] + runs["two"]:
        if run.work != total:
            raise RuntimeError(f"a batch run simulated {run.work} steps, not {total}")
    ratios = [t.rate / o.rate for o, t in zip(runs["one"], runs["two"])]
    control = [t.rate / o.rate for o, t in zip(runs["control_one"], runs["control_two"])]
    ones = [r.rate for r in runs["one"]]
    one, two = float(np.median(ones)), float(np.median([r.rate for r in runs["two"]]))
    detail = dict(
        batch_steps=total, batch_copies=copies, batch_pairs=pairs,
        batch_1core_s=float(np.median([r.elapsed_s for r in runs["one"]])),
        batch_2cores_s=float(np.median([r.elapsed_s for r in runs["two"]])),
        steps_per_s_1core_min=min(ones), steps_per_s_1core_max=max(ones),
        scaling=two / one, scaling_min=min(ratios), scaling_max=max(ratios),
        batch_imbalance=float(np.median([r.imbalance for r in runs["two"]])),
        # the parent's clock beyond the slowest worker's own: start, wake-up, reports
        batch_overhead_s=float(np.median([r.elapsed_s - max(r.worker_s)
                                          for r in runs["one"] + runs["two"]])),
        batch_cpu_share_min=min(r.cpu_share for rs in runs.values() for r in rs),
        batch_disturbed_runs=sum(r.cpu_share < CPU_SHARE_DISTURBED
                                 for rs in runs.values() for r in rs),
        batch_timed_runs=sum(len(rs) for rs in runs.values()),
        control_iterations=sum(chunks),
        # the machine's own speed in this run, to compare runs: this host's speed drifts by
        # a third over minutes, and the batch figures with it
        control_rate_1core=float(np.median([r.rate for r in runs["control_one"]])),
        machine_scaling=float(np.median(control)), machine_scaling_min=min(control),
        machine_scaling_max=max(control))
    return one, two, detail


# -- first call in a fresh interpreter ----------------------------------------------------

_FIRST_CALL = """
import time
t0 = time.perf_counter()
from lmcore.analysis.experiment import run_scenario
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario
t1 = time.perf_counter()
run_scenario(load_scenario(bundled_scenarios()["wall"]))
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def first_call(cache_dir) -> tuple[float, float, float]:
    """Wall time in seconds of a fresh ``python -c`` that imports lmcore and runs the wall
    episode, with ``NUMBA_CACHE_DIR=cache_dir``; also its import and episode parts."""
    root = str(Path(__file__).resolve().parents[1])
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True,
                          text=True)
    total = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"the first-call subprocess failed:\n{done.stderr}")
    t_import, t_episode = map(float, done.stdout.split())
    return total, t_import, t_episode


# -- all together -------------------------------------------------------------------------


def measure(quick: bool = False) -> Figures:
    """Run every figure (``quick``: few repetitions, rough figures)."""
    reps = dict(scan=2_000 if quick else 20_000, ref_scan=20 if quick else 200,
                episode=3 if quick else 30, ref_episode=1 if quick else 3,
                drags=3 if quick else 40, gammas=3 if quick else 40,
                batch_steps=BATCH_STEPS_QUICK if quick else BATCH_STEPS,
                batch_pairs=BATCH_PAIRS_QUICK if quick else BATCH_PAIRS,
                first=1 if quick else 3)
    detail: dict = {}
    _progress("[1/6] loading the bundled scenarios ...")
    scenarios = _scenarios()

    _progress("[2/6] timing scans ...")
    poses = _scan_poses(scenarios)
    scan_us, ref_scan_us = time_scan(poses, reps["scan"], reps["ref_scan"])

    _progress(f"[3/6] timing the {CASE} episode ...")
    episode_ms, ref_episode_ms, steps, ref_steps = time_episode(
        scenarios[CASE], reps["episode"], reps["ref_episode"])
    detail.update(episode_steps=steps, reference_episode_steps=ref_steps)

    _progress("[4/6] timing drags and gamma changes in the explorer ...")
    drag_median, drag_p95, drag_detail = time_drags(reps["drags"])
    detail.update(drag_detail)
    gamma_ms, gamma_detail = time_gamma(reps["gammas"])
    detail.update(gamma_detail)

    _progress("[5/6] timing the batch on 1 and 2 processes, and the control ...")
    one, two, batch_detail = time_batch(scenarios, reps["batch_pairs"], reps["batch_steps"])
    detail.update(batch_detail)

    _progress("[6/6] timing first calls in fresh interpreters ...")
    cold, warm = [], []
    for _ in range(reps["first"]):
        with tempfile.TemporaryDirectory(prefix="lmcore-numba-") as cache:
            cold.append(first_call(cache))  # empty cache: numba compiles and writes it
            warm.append(first_call(cache))  # filled cache: numba loads
    cold_total = float(np.median([c[0] for c in cold]))
    warm_total = float(np.median([w[0] for w in warm]))
    detail.update(first_import_cold_s=float(np.median([c[1] for c in cold])),
                  first_episode_cold_s=float(np.median([c[2] for c in cold])),
                  # the interpreter's start and exit (its final garbage collections)
                  first_rest_cold_s=float(np.median([c[0] - c[1] - c[2] for c in cold])),
                  first_import_warm_s=float(np.median([w[1] for w in warm])),
                  first_episode_warm_s=float(np.median([w[2] for w in warm])))

    _progress("[+] the explorer in JupyterLab in headless Chromium ...")
    browser, reason = time_browser(drags=5 if quick else 20)
    detail.update(browser_skipped=reason or "", **browser.pop("series", {}))

    return Figures(scan_us=scan_us, reference_scan_us=ref_scan_us, episode_ms=episode_ms,
                   reference_episode_ms=ref_episode_ms, drag_ms_median=drag_median,
                   drag_ms_p95=drag_p95, steps_per_s_1core=one, steps_per_s_2cores=two,
                   first_call_s=cold_total, first_call_warm_s=warm_total, detail=detail,
                   browser=browser, gamma_ms=gamma_ms)


#: The notebook whose episode player ``browser_player_steps_per_s`` plays.
PLAYER_NOTEBOOK = "02-lidar-and-local-minima.ipynb"


def time_browser(drags: int = 20, keys: int = 4) -> tuple[dict, str | None]:
    """The explorer as a student gets it: notebook 06 in JupyterLab in headless Chromium.

    Run All, then ``drags`` drags (obstacle 0 and the start in turn) and ``keys`` presses of
    the right arrow on the gamma slider (:func:`tools.browser.drive_explorer`). A drag is
    timed from the mouse's release to the last change of the canvas' pixels; a key press to
    the readout's change; ``kernel_idle_s`` from the last key press to the kernel's last
    "idle", once it stayed idle for a second. Then notebook 02 (:data:`PLAYER_NOTEBOOK`):
    Run All and Play its episode player's last 30 steps; ``browser_player_steps_per_s`` is
    the steps its readout showed per second (:func:`tools.browser.drive_player`; the browser
    suite only checks that Play plays). ``browser_drag_trend`` is the median of the
    last five drags over the median of the first five (no upward trend: <= 1), and
    ``browser_drag_growth_ms`` their difference: the table counts a trend above 1 as met
    when the difference is within one display frame (:data:`FRAME_MS`).

    Returns
    -------
    figures : dict
        :data:`BROWSER_KEYS`, and ``series`` (the per-drag milliseconds); empty when skipped.
    reason : str or None
        Why it was skipped (no Chromium, no playwright, no notebooks here), or None.
    """
    from tools import browser as lb

    notebooks = Path(__file__).resolve().parents[1] / "notebooks"
    reason = lb.available()
    if os.environ.get("LMCORE_BENCH_BROWSER") == "0":
        reason = "LMCORE_BENCH_BROWSER=0"

    if reason is None and not (notebooks / "06-explorer.ipynb").is_file():
        reason = f"no notebooks at {notebooks}"
    if reason is not None:
        return {}, reason
    with lb.LabServer(notebooks) as server, lb.Browser() as chromium:
        page = lb.NotebookPage(chromium, server, "notebooks/06-explorer.ipynb")
        try:
            page.run_all()
            run = lb.drive_explorer(page, drags=drags, keys=keys)
            t_key = page.page.evaluate("() => __lm.keys.at(-1)")
            figures = run.figures()
            figures["kernel_idle_s"] = page.seconds_to_rest(t_key)
        finally:
            page.close()
        if (notebooks / PLAYER_NOTEBOOK).is_file():
            page = lb.NotebookPage(chromium, server, f"notebooks/{PLAYER_NOTEBOOK}")
            try:
                page.run_all()
                page.settle()  # the canvases' first draws, before the player is driven
                # as the browser suite does before it drives a player (without it the
                # player's first drag went unanswered for 20 s)
                page.figure_report()
                figures["browser_player_steps_per_s"] = lb.drive_player(page)["fps"]
            finally:
                page.close()
    figures["series"] = {"browser_drag_ms": [round(v, 1) for v in run.canvas_ms()],
                         "browser_readout_ms": [round(d.readout_ms, 1) for d in run.drags],
                         "browser_gamma_series_ms": [round(g.readout_ms, 1) for g in run.gamma]}
    return figures, None


def _met(key: str, value: float, one_core: float, growth_ms: float | None = None) -> str:
    if key == "browser_drag_growth_ms":
        return ""  # judged with browser_drag_trend
    if key == "browser_drag_trend" and value > 1.0 and growth_ms is not None:
        return "yes (within a frame)" if growth_ms <= FRAME_MS else "NO"
    op, target, _ = TARGETS[key]
    if key == "steps_per_s_2cores":
        value = value / one_core
    ok = value <= target if op == "<=" else value >= target
    return "yes" if ok else "NO"


def format_table(f: Figures) -> str:
    """The figures as a plain-text table: ours, the reference, the ratio, the target."""
    d = f.detail
    rows = [("figure", "ours", "reference", "speed-up", "target", "met")]

    def target(key):
        op, value, unit = TARGETS[key]
        return f"{op} {value:g} {unit}"

    rows.append(("scan (us)", f"{f.scan_us:.1f}", f"{f.reference_scan_us:.0f}",
                 f"{f.reference_scan_us / f.scan_us:.0f} x", target("scan_us"),
                 _met("scan_us", f.scan_us, 0)))
    rows.append((f"{CASE} episode (ms)", f"{f.episode_ms:.1f}", f"{f.reference_episode_ms:.0f}",
                 f"{f.reference_episode_ms / f.episode_ms:.0f} x", target("episode_ms"),
                 _met("episode_ms", f.episode_ms, 0)))
    rows.append(("drag, median (ms)", f"{f.drag_ms_median:.1f}", "", "",
                 target("drag_ms_median"), _met("drag_ms_median", f.drag_ms_median, 0)))
    rows.append(("drag, p95 (ms)", f"{f.drag_ms_p95:.1f}", "", "", target("drag_ms_p95"),
                 _met("drag_ms_p95", f.drag_ms_p95, 0)))
    if math.isfinite(f.gamma_ms):
        rows.append(("gamma change, median (ms)", f"{f.gamma_ms:.1f}", "", "",
                     target("gamma_ms"), _met("gamma_ms", f.gamma_ms, 0)))
    rows.append(("batch, 1 core (steps/s)", f"{f.steps_per_s_1core:,.0f}", "", "",
                 target("steps_per_s_1core"),
                 _met("steps_per_s_1core", f.steps_per_s_1core, 0)))
    rows.append(("batch, 2 cores (steps/s)", f"{f.steps_per_s_2cores:,.0f}", "",
                 f"{d['scaling']:.2f} x 1 core", target("steps_per_s_2cores"),
                 _met("steps_per_s_2cores", f.steps_per_s_2cores, f.steps_per_s_1core)))
    rows.append(("first call, cold cache (s)", f"{f.first_call_s:.2f}", "", "",
                 target("first_call_s"), _met("first_call_s", f.first_call_s, 0)))
    rows.append(("first call, warm cache (s)", f"{f.first_call_warm_s:.2f}", "", "", "", ""))
    browser_labels = {"browser_drag_ms_median": "browser drag, median (ms)",
                      "browser_drag_ms_p95": "browser drag, p95 (ms)",
                      "browser_drag_trend": "browser drag, trend",
                      "browser_drag_growth_ms": "  last 5 - first 5 (ms)",
                      "browser_gamma_ms": "browser gamma key (ms)",
                      "kernel_idle_s": "kernel idle after (s)",
                      "browser_player_steps_per_s": "browser player (steps/s)"}
    for key in BROWSER_KEYS:
        if key in f.browser:
            value = f.browser[key]
            rows.append((browser_labels[key], f"{value:.2f}" if abs(value) < 10
                         else f"{value:.0f}", "", "", target(key) if key in TARGETS else "",
                         _met(key, value, 0, f.browser.get("browser_drag_growth_ms"))))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(v.rjust(w) if i in (1, 2, 3) else v.ljust(w)
                       for i, (v, w) in enumerate(zip(r, widths))).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines.append("")
    lines.append(f"episode: {d['episode_steps']} steps (reference: {d['reference_episode_steps']}"
                 f" steps)")
    lines.append(f"batch: {d['batch_steps']:,} steps per run ({d['batch_copies']} copies of the "
                 f"bundled set), {d['batch_pairs']} pairs of 1- and 2-process runs alternated; "
                 f"a run takes {d['batch_1core_s']:.2f} s on 1 process, "
                 f"{d['batch_2cores_s']:.2f} s on 2 (medians)")
    lines.append(f"batch spread: 1 core {d['steps_per_s_1core_min']:,.0f} to "
                 f"{d['steps_per_s_1core_max']:,.0f} steps/s; 2 cores / 1 core per pair "
                 f"{d['scaling_min']:.2f} to {d['scaling_max']:.2f}; "
                 f"workers' imbalance {100 * d['batch_imbalance']:.1f} %, parent's clock "
                 f"beyond the slowest worker {1e3 * d['batch_overhead_s']:.2f} ms (medians); "
                 f"lowest CPU share of a worker {100 * d['batch_cpu_share_min']:.0f} %")
    if d["batch_disturbed_runs"]:
        lines.append(f"batch: in {d['batch_disturbed_runs']} of the {d['batch_timed_runs']} "
                     f"timed runs (batch and control) a worker had its core less than "
                     f"{100 * CPU_SHARE_DISTURBED:.0f} % of the time: another process was "
                     f"busy, the batch figures are low; run again")
    lines.append(f"machine control (a pure-Python loop, same harness and pairs; context, not a "
                 f"target): {d['control_rate_1core'] / 1e6:.1f} M iterations/s on 1 process; "
                 f"2 processes / 1 process {d['machine_scaling']:.2f} (median of the pairs; "
                 f"min {d['machine_scaling_min']:.2f}, max {d['machine_scaling_max']:.2f})")
    lines.append(f"drag split (median ms): press + motion {d['press_ms']:.1f}, release "
                 f"(re-rasterise, re-simulate, update artists, blit) {d['release_ms']:.1f}, "
                 f"full draw when asked for {d['draw_ms']:.1f} "
                 f"({d['drag_full_draws']} of the timed drags)")
    if "gamma_handler_ms" in d:
        lines.append(f"gamma change (median ms): the slider's observer (re-score, update artists, "
                     f"blit) {d['gamma_handler_ms']:.1f}, full draw when asked for "
                     f"{d['gamma_draw_ms']:.1f} ({d['gamma_full_draws']} of the timed changes); "
                     f"p95 {d['gamma_ms_p95']:.1f}")
    if d.get("browser_skipped"):
        lines.append(f"browser figures: skipped ({d['browser_skipped']})")
    elif "browser_drag_ms" in d:
        lines.append("browser (notebook 06 in JupyterLab, headless Chromium): release -> canvas "
                     f"settled per drag (ms) {d['browser_drag_ms']}; gamma key -> readout (ms) "
                     f"{d['browser_gamma_series_ms']}")
    lines.append(f"first call, cold: import {d['first_import_cold_s']:.2f} s + episode "
                 f"{d['first_episode_cold_s']:.2f} s (numba compiles) + interpreter start and "
                 f"exit {d['first_rest_cold_s']:.2f} s; warm: import "
                 f"{d['first_import_warm_s']:.2f} s + episode {d['first_episode_warm_s']:.2f} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m tools.bench [--json] [--quick]`` (``bash run.sh bench``): measure, then print
    the table (or one JSON object). Exit 0; 130 with one line on Ctrl-C."""
    import argparse

    parser = argparse.ArgumentParser(prog="bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--quick", action="store_true",
                        help="few repetitions: proves the benchmark works, figures are rough")
    args = parser.parse_args(argv)
    try:
        with _INTERRUPT:
            status = _run(args.json, args.quick)
            _INTERRUPT.check()
            return status
    except KeyboardInterrupt:
        print("bench: interrupted", file=sys.stderr)
        return 130
    except Exception:
        if not _INTERRUPT.pending:
            raise
        # the interrupt landed inside a callback that swallowed it (matplotlib's), and the
        # half-done work failed after it: the Ctrl-C is the cause, not a bug
        print("bench: interrupted", file=sys.stderr)
        return 130


def _run(json_output: bool, quick: bool) -> int:
    figures = measure(quick=quick)
    if json_output:
        print(json.dumps(figures.to_json()))
    else:
        print(format_table(figures))
        if quick:
            print("(--quick: few repetitions, the figures are rough)")
    return 0


if __name__ == "__main__":
    import signal

    status = main()
    # The run has ended (or was interrupted and said so): a second Ctrl-C of the terminal's
    # process group would only break the interpreter's shutdown (multiprocessing's atexit
    # join of the workers) with a traceback after our one line.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(status)
