"""Figures. Every ``draw_*`` function takes an ``ax`` and returns the artists it made, so the
widgets can update them in place (``set_data``, ``set_offsets``) instead of redrawing.

Nothing here imports pyplot: :func:`new_figure` builds a :class:`matplotlib.figure.Figure`
directly, which works the same under the Agg backend of the command line and under ipympl.

In a notebook (ipympl's backend loaded, ``%matplotlib widget``) importing this module sizes
pyplot's figures for the output area (:func:`fit_notebook_figures`).
"""

from __future__ import annotations

import sys

import matplotlib
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from lmcore.predictors import spec

__all__ = [
    "COLORS",
    "new_figure",
    "grid_image",
    "draw_grid",
    "episode_view",
    "draw_start_goal",
    "draw_trajectory",
    "draw_scan",
    "draw_forces",
    "force_arrow_data",
    "area_image",
    "aoi_edge",
    "draw_areas",
    "draw_hypothesis",
    "draw_belief",
    "episode_figure",
    "force_field_data",
    "draw_force_field",
    "draw_sector",
    "draw_force_along",
    "draw_method1",
    "draw_method2",
    "obstacle_patch",
    "draw_obstacles",
    "rgba",
    "NOTEBOOK_DPI",
    "NOTEBOOK_WIDTH_PX",
    "fit_notebook_figures",
]

#: The widest canvas, in screen pixels, a notebook figure may have: JupyterLab's output area
#: beside the open file browser in a 1280 px window (a laptop) is 848 px, and ipympl's
#: figure ends 8 px further right than its canvas is wide (measured in tests/browser).
NOTEBOOK_WIDTH_PX = 840
#: Pixels per inch of a figure in a notebook. The lab's widest figures are 11.5 in (three
#: panels side by side, the explorer): 11.5 x 72 = 828 px fits :data:`NOTEBOOK_WIDTH_PX`;
#: matplotlib's default of 100 made them 1100-1300 px, cut off at the right. Text and lines
#: scale with it (sizes are in points), so a figure reads the same, only smaller.
NOTEBOOK_DPI = 72


def fit_notebook_figures() -> bool:
    """Size pyplot's new figures for a notebook's output area, when in a notebook.

    Sets ``matplotlib.rcParams["figure.dpi"]`` to :data:`NOTEBOOK_DPI` when ipympl's backend
    is loaded (``%matplotlib widget`` ran); under any other backend (the command line, the
    tests, saved files) nothing changes. Called once when this module is imported.

    Returns
    -------
    bool
        Whether the figures were sized for a notebook.
    """
    if "ipympl.backend_nbagg" not in sys.modules:
        return False
    matplotlib.rcParams["figure.dpi"] = NOTEBOOK_DPI
    return True

#: One colour per concept, used by every figure and widget.
COLORS = {
    "obstacle": "#222222",
    "trajectory": "#1f77b4",
    "start": "#ff7f0e",
    "goal": "#2ca02c",
    "f_att": "#2ca02c",
    "f_rep": "#d62728",
    "f_tot": "#1f1f1f",
    "ray": "#ff9896",
    "hit": "#d62728",
    "aoi": "#9467bd",
    "ra": "#17becf",
    "ua": "#bcbd22",
    "x_lm": "#e377c2",
    "group_a": "#8c564b",
    "belief": spec("dbf").colour,  # the DBF's colour in the registry
    "gamma": "#7f7f7f",
    "stall": "#d62728",
}


def new_figure(width: float = 10.0, height: float = 5.0, ncols: int = 1, **subplot_kw):
    """A :class:`~matplotlib.figure.Figure` with ``ncols`` axes, made without pyplot.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : list of matplotlib.axes.Axes
    """
    fig = Figure(figsize=(width, height), layout="constrained")
    axes = fig.subplots(1, ncols, squeeze=False, **subplot_kw)[0]
    return fig, list(axes)


#: The most image pixels :func:`draw_grid` makes along either axis; a larger region is
#: downsampled by a whole factor (a figure is about 1,300 pixels wide at 110 dpi).
MAX_GRID_PIXELS = 1600

#: The fewest time steps the belief panel of :func:`episode_figure` spans (a 2-step episode
#: gets steps 0-10, not an axis a tenth of a step wide).
BELIEF_MIN_STEPS = 10

# RGBA of the three cell kinds of draw_grid's image: free is transparent (the areas and rays
# below show through), unknown a light grey, occupied near-black.
_GRID_RGBA = np.array([(0, 0, 0, 0), (150, 150, 150, 110), (34, 34, 34, 255)], dtype=np.uint8)


def grid_image(grid, bounds=None, max_pixels: int = MAX_GRID_PIXELS):
    """The uint8 RGBA image of the part of ``grid`` within ``bounds``, downsampled to fit.

    Parameters
    ----------
    grid : OccupancyGrid
    bounds : tuple of float, optional
        ``(xmin, xmax, ymin, ymax)`` in metres; default the whole map. Clipped to the map.
    max_pixels : int
        Most pixels along either axis; a region of more cells is downsampled by the whole
        factor ``k = ceil(cells / max_pixels)``, each pixel covering ``k x k`` cells and
        taking the strongest kind among them (occupied over unknown over free, so a wall
        one cell thick stays visible).

    Returns
    -------
    rgba : ndarray of uint8, shape (ny, nx, 4)
        Row 0 at the bottom (``imshow(..., origin="lower")``); free cells transparent,
        unknown grey, occupied near-black. Memory is 4 bytes a pixel plus one byte a cell
        of the region, never the whole map's when ``bounds`` is smaller.
    extent : tuple of float
        ``(xmin, xmax, ymin, ymax)`` in metres that the image covers (whole cells).
    """
    rows, cols = grid.shape
    res, (ox, oy) = grid.resolution, grid.origin
    c0, c1, r0, r1 = 0, cols, 0, rows
    if bounds is not None:
        xmin, xmax, ymin, ymax = bounds
        c0 = min(max(0, int(np.floor((xmin - ox) / res))), cols - 1)
        c1 = max(min(cols, int(np.ceil((xmax - ox) / res))), c0 + 1)
        r0 = min(max(0, int(np.floor((ymin - oy) / res))), rows - 1)
        r1 = max(min(rows, int(np.ceil((ymax - oy) / res))), r0 + 1)
    k = max(1, -(-max(r1 - r0, c1 - c0) // int(max_pixels)))
    # one byte a cell: 0 free, 1 unknown, 2 occupied
    kind = grid.occupied[r0:r1, c0:c1].view(np.uint8) * np.uint8(2)
    if grid.unknown is not None:
        np.maximum(kind, grid.unknown[r0:r1, c0:c1].view(np.uint8), out=kind)
    if k > 1:
        ny, nx = -(-(r1 - r0) // k), -(-(c1 - c0) // k)
        padded = np.zeros((ny * k, nx * k), dtype=np.uint8)
        padded[: r1 - r0, : c1 - c0] = kind
        kind = padded.reshape(ny, k, nx, k).max(axis=(1, 3))
        r1, c1 = min(rows, r0 + ny * k), min(cols, c0 + nx * k)
        extent = (ox + c0 * res, ox + (c0 + nx * k) * res, oy + r0 * res, oy + (r0 + ny * k) * res)
    else:
        extent = (ox + c0 * res, ox + c1 * res, oy + r0 * res, oy + r1 * res)
    return _GRID_RGBA[kind], extent


def draw_grid(ax, grid, bounds=None, max_pixels: int = MAX_GRID_PIXELS, **kwargs):
    """Occupied cells in near-black and unknown ones grey (``aspect='equal'``).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    grid : OccupancyGrid
    bounds : tuple of float, optional
        ``(xmin, xmax, ymin, ymax)`` in metres: draw only this region and set the axes'
        limits to it (default: the whole map).
    max_pixels : int
        Downsampling bound of :func:`grid_image`.

    Returns
    -------
    matplotlib.image.AxesImage
    """
    rgba, extent = grid_image(grid, bounds, max_pixels)
    # above the area shading and the rays, below the hit points
    kwargs.setdefault("zorder", 2.5)
    img = ax.imshow(rgba, origin="lower", extent=extent, interpolation="nearest", **kwargs)
    xmin, xmax, ymin, ymax = grid.extent if bounds is None else bounds
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return img


def draw_start_goal(ax, start, goal):
    """Start (orange square) and goal (green circle) markers.

    Returns
    -------
    start_artist, goal_artist : matplotlib.lines.Line2D
    """
    (s,) = ax.plot([start[0]], [start[1]], "s", color=COLORS["start"], ms=8,
                   label="start", zorder=6)
    (g,) = ax.plot([goal[0]], [goal[1]], "o", color=COLORS["goal"], ms=10,
                   label="goal", zorder=6)
    return s, g


def draw_trajectory(ax, positions, **kwargs):
    """The robot's path.

    Parameters
    ----------
    positions : numpy.ndarray, shape (T, 2)
        Metres.

    Returns
    -------
    matplotlib.lines.Line2D
    """
    positions = np.asarray(positions).reshape(-1, 2)
    kwargs.setdefault("color", COLORS["trajectory"])
    kwargs.setdefault("lw", 1.5)
    (line,) = ax.plot(positions[:, 0], positions[:, 1], label="trajectory", zorder=4, **kwargs)
    return line


def scan_segments(record, rho0: float) -> np.ndarray:
    """Ray segments of one scan, shape (n_rays, 2, 2): from the robot to the hit or to ``rho0``."""
    r = np.where(np.isfinite(record.ranges), record.ranges, rho0)
    ends = record.position[None, :] + r[:, None] * np.column_stack(
        [np.cos(record.angles), np.sin(record.angles)])
    starts = np.broadcast_to(record.position, ends.shape)
    return np.stack([starts, ends], axis=1)


def draw_scan(ax, record, rho0: float, every: int = 1):
    """The LiDAR rays of one step (light) and their hit points ``S(t)`` (red).

    Parameters
    ----------
    record : StepRecord
    rho0 : float
        Sensor range in metres (length of the rays with no return).
    every : int
        Draw every ``every``-th ray only.

    Returns
    -------
    rays : matplotlib.collections.LineCollection
    hits : matplotlib.collections.PathCollection
    """
    rays = LineCollection(scan_segments(record, rho0)[::every], colors=COLORS["ray"],
                          linewidths=0.5, alpha=0.6, zorder=2)
    ax.add_collection(rays)
    pts = record.points if len(record.points) else np.zeros((0, 2))
    hits = ax.scatter(pts[:, 0], pts[:, 1], s=4, color=COLORS["hit"], zorder=3, label="S(t)")
    return rays, hits


def force_arrow_data(record, length: float = 2.0) -> dict:
    """Arrow vectors of ``F_att``, ``F_rep``, ``F_tot`` at one step, scaled for display.

    All three share one scale, so their lengths compare: the largest is drawn ``length``
    metres long.

    Returns
    -------
    dict of str to numpy.ndarray, shape (2,)
    """
    forces = {"f_att": record.f_att, "f_rep": record.f_rep, "f_tot": record.f_tot}
    biggest = max(float(np.hypot(*f)) for f in forces.values())
    scale = length / biggest if biggest > 0 else 0.0
    return {k: np.asarray(v) * scale for k, v in forces.items()}


def draw_forces(ax, record, length: float = 2.0):
    """``F_att`` (green), ``F_rep`` (red) and ``F_tot`` (black) as arrows at the robot.

    Returns
    -------
    matplotlib.quiver.Quiver
        One quiver with three arrows, in the order att, rep, tot (update with
        ``set_offsets`` and ``set_UVC``).
    """
    vec = force_arrow_data(record, length)
    u = [vec[k][0] for k in ("f_att", "f_rep", "f_tot")]
    v = [vec[k][1] for k in ("f_att", "f_rep", "f_tot")]
    xy = np.repeat(record.position[None, :], 3, axis=0)
    return ax.quiver(xy[:, 0], xy[:, 1], u, v, angles="xy", scale_units="xy", scale=1.0,
                     color=[COLORS["f_att"], COLORS["f_rep"], COLORS["f_tot"]],
                     width=0.006, zorder=7)


def area_image(hypothesis, ra: np.ndarray | None = None, outline: str | None = None,
               outline_mask: np.ndarray | None = None) -> np.ndarray:
    """RGBA image of the areas on the hypothesis raster: RA in cyan, UA in olive.

    Parameters
    ----------
    hypothesis : Hypothesis
    ra : numpy.ndarray of bool, optional
        ``RA ∩ AOI`` to show (a :class:`~lmcore.predictors.dbf.DbfRecord` snapshot); default the
        hypothesis' current one.
    outline : str, optional
        A colour: the AOI's edge cells (:func:`aoi_edge`) are painted in it, opaque. One
        image instead of an image and a contour: the widgets redraw it at every drop.
    outline_mask : numpy.ndarray of bool, optional
        ``aoi_edge(hypothesis.aoi)``, when the caller keeps it (the AOI of a hypothesis is
        fixed).

    Returns
    -------
    numpy.ndarray, shape raster.shape + (4,)
    """
    ra = hypothesis.ra if ra is None else ra
    ua = hypothesis.aoi & ~ra
    img = np.zeros(hypothesis.aoi.shape + (4,))
    img[ra & hypothesis.aoi] = rgba(COLORS["ra"], 0.35)
    img[ua] = rgba(COLORS["ua"], 0.45)
    if outline is not None:
        edge = aoi_edge(hypothesis.aoi) if outline_mask is None else outline_mask
        img[edge] = rgba(outline, 1.0)
    return img


def aoi_edge(aoi: np.ndarray) -> np.ndarray:
    """The cells of ``aoi`` with a 4-neighbour outside it (or on the raster's border).

    Parameters
    ----------
    aoi : numpy.ndarray of bool, shape (ny, nx)

    Returns
    -------
    numpy.ndarray of bool, the same shape: the AOI's outline, one cell wide.
    """
    aoi = np.asarray(aoi, dtype=bool)
    inner = np.zeros_like(aoi)
    inner[1:-1, 1:-1] = (aoi[1:-1, 1:-1] & aoi[:-2, 1:-1] & aoi[2:, 1:-1]
                         & aoi[1:-1, :-2] & aoi[1:-1, 2:])
    return aoi & ~inner


def rgba(color: str, alpha: float) -> tuple:
    """``color`` (any Matplotlib colour) as an RGBA tuple of floats in [0, 1] with ``alpha``."""
    from matplotlib.colors import to_rgba

    r, g, b, _ = to_rgba(color)
    return (r, g, b, alpha)


def draw_areas(ax, hypothesis, ra: np.ndarray | None = None):
    """AOI shading split into the recognised part RA (cyan) and the unknown part UA (olive),
    plus the AOI outline.

    Returns
    -------
    image : matplotlib.image.AxesImage
    outline : matplotlib.contour.QuadContourSet
    """
    extent = hypothesis.raster.extent
    img = ax.imshow(area_image(hypothesis, ra), origin="lower", extent=extent,
                    interpolation="nearest", zorder=1.5)
    xs, ys = hypothesis.raster.centers()
    outline = ax.contour(xs, ys, hypothesis.aoi.astype(float), levels=[0.5],
                         colors=[COLORS["aoi"]], linewidths=1.0, zorder=2)
    return img, outline


def draw_hypothesis(ax, hypothesis):
    """``X_t0``, the projection ray to ``X_lm``, Group A and ``X_lm``.

    Returns
    -------
    line, group_a, x_lm : artists
    """
    seg = np.array([hypothesis.x_t0, hypothesis.x_lm])
    (line,) = ax.plot(seg[:, 0], seg[:, 1], "--", color=COLORS["x_lm"], lw=1, zorder=5)
    ga = ax.scatter(hypothesis.group_a[:, 0], hypothesis.group_a[:, 1], s=6,
                    color=COLORS["group_a"], zorder=5, label="Group A")
    (xlm,) = ax.plot([hypothesis.x_lm[0]], [hypothesis.x_lm[1]], "X", color=COLORS["x_lm"],
                     ms=10, mec="k", zorder=8, label="X_lm")
    return line, ga, xlm


def draw_belief(ax, dbf_records, gamma: float, stuck_step: int | None = None,
                alarm_step: int | None = None):
    """``bel_LM`` over time with the ``gamma`` line, the stall and the alarm.

    Parameters
    ----------
    dbf_records : list of DbfRecord
    gamma : float
    stuck_step, alarm_step : int, optional

    Returns
    -------
    dict of str to artist
        ``belief``, ``gamma``, and ``stall`` / ``alarm`` when given; ``lone``, the markers of
        the steps whose belief has no neighbour to draw a line to, when there are any.
    """
    t = np.array([r.t for r in dbf_records], dtype=float)
    b = np.array([r.bel_lm for r in dbf_records], dtype=float)
    artists = {}
    (artists["belief"],) = ax.plot(t, b, color=COLORS["belief"], lw=2, label="bel_LM(t)")
    # a hypothesis that lives one step is one point between gaps: a line cannot show it
    known = np.isfinite(b)
    lone = known & ~np.r_[False, known[:-1]] & ~np.r_[known[1:], False]
    if lone.any():
        (artists["lone"],) = ax.plot(t[lone], b[lone], "o", color=COLORS["belief"], ms=5)
    artists["gamma"] = ax.axhline(gamma, color=COLORS["gamma"], ls="--", lw=1,
                                  label=f"gamma = {gamma:.2f}")
    if stuck_step is not None:
        artists["stall"] = ax.axvline(stuck_step, color=COLORS["stall"], lw=1,
                                      label=f"stuck at step {stuck_step}")
    if alarm_step is not None:
        artists["alarm"] = ax.axvline(alarm_step, color=COLORS["belief"], ls=":", lw=1.5,
                                      label=f"alarm at step {alarm_step}")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("time step t")
    ax.set_ylabel("belief in a local minimum")
    ax.legend(loc="upper left", fontsize=8)
    return artists


def episode_view(scenario, episode, hypothesis=None, scan_at=None, margin: float = 1.0,
                 scan=None):
    """The region an episode figure shows: what happened, not the whole map.

    Parameters
    ----------
    scenario : Scenario
    episode : Episode
    hypothesis : Hypothesis, optional
        Its area raster is included (the predictor's AOI, RA and UA).
    scan_at : array_like, shape (2,), optional
        A position whose scan is drawn: the disc of radius ``rho0`` round it is included.
    scan : StepRecord, optional
        A scan that is drawn: the ends of its rays (:func:`scan_segments`) are included,
        the hits where they hit (a robot among pillars is not shown a 2 ``rho0`` square).
    margin : float
        Metres added on every side, plus 5 % of the larger span.

    Returns
    -------
    tuple of float
        ``(xmin, xmax, ymin, ymax)`` in metres: the bounding box of the trajectory, start,
        goal and the above, with the margin, clipped to the map where the map is larger.
    """
    points = [episode.positions(), np.asarray(scenario.start)[None], np.asarray(scenario.goal)[None]]
    if hypothesis is not None:
        x0, x1, y0, y1 = hypothesis.raster.extent
        points.append(np.array([[x0, y0], [x1, y1]]))
    if scan_at is not None:
        r = scenario.lidar.range
        points.append(np.asarray(scan_at, dtype=float) + np.array([[-r, -r], [r, r]]))
    if scan is not None:
        points.append(scan_segments(scan, scenario.lidar.range)[:, 1])
    xy = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 2) for p in points])
    (xmin, ymin), (xmax, ymax) = xy.min(axis=0), xy.max(axis=0)
    pad = margin + 0.05 * max(xmax - xmin, ymax - ymin)
    gx0, gx1, gy0, gy1 = scenario.grid.extent
    # clipped to the map, but never so far that a drawn point falls outside the view
    return (max(xmin - pad, min(gx0, xmin)), min(xmax + pad, max(gx1, xmax)),
            max(ymin - pad, min(gy0, ymin)), min(ymax + pad, max(gy1, ymax)))


def episode_figure(scenario, episode, title: str | None = None, zoom: float | None = None,
                   extent=None):
    """The two figures of ``lmcore reproduce`` side by side for one episode.

    Left: the map, trajectory, the scan and forces at the DBF's alarm step (or the last
    step), AOI / RA / UA shading, ``X_lm`` and Group A. Right: the belief over time.

    Parameters
    ----------
    scenario : Scenario
    episode : Episode
    title : str, optional
    zoom : float, optional
        Half-width in metres of a view centred on the hypothesis.
    extent : tuple of float, optional
        ``(xmin, xmax, ymin, ymax)`` in metres: the view (``scenario.grid.extent`` for the
        whole map). Default: :func:`episode_view`, the trajectory, start, goal, the scan
        and the predictor's areas. Only the cells in view are drawn, downsampled where a
        pixel covers several (:func:`grid_image`), so a large map costs what its visible
        part costs.

    Returns
    -------
    matplotlib.figure.Figure
        The legend sits outside the map axes, to their right.
    """
    fig, (ax_map, ax_bel) = new_figure(12.0, 5.5, ncols=2)
    dbf = episode.predictors.get("dbf")
    alarm = dbf.alarm if dbf is not None else None
    show_t = alarm.step if alarm is not None else episode.records[-1].t
    record = episode.records[show_t]
    hyp = None
    if dbf is not None:
        rec = dbf.records[show_t]
        live = [h for h in dbf.hypotheses if rec.t0 is not None and h.t0 == rec.t0]
        hyp = live[0] if live else (dbf.hypotheses[-1] if dbf.hypotheses else None)
        if hyp is not None:
            draw_areas(ax_map, hyp, rec.ra if rec.ra is not None and rec.t0 == hyp.t0 else None)
            draw_hypothesis(ax_map, hyp)
    if extent is None and zoom is not None and hyp is not None:
        cx, cy = (hyp.x_t0 + hyp.x_lm) / 2
        extent = (cx - zoom, cx + zoom, cy - zoom * 0.8, cy + zoom * 0.8)
    if extent is None:
        extent = episode_view(scenario, episode, hyp, scan=record)
    draw_grid(ax_map, scenario.grid, bounds=extent)
    draw_scan(ax_map, record, scenario.lidar.range, every=3)
    path = episode.positions()
    draw_trajectory(ax_map, path[: show_t + 1])
    if len(path) > show_t + 1:  # where the robot goes on after the alarm, observed only
        (after,) = ax_map.plot(path[show_t:, 0], path[show_t:, 1], ":", lw=1.5,
                               color=COLORS["trajectory"], alpha=0.7, zorder=4)
    ax_map.plot(*record.position, "o", color=COLORS["trajectory"], mec="k", ms=7, zorder=7)
    if episode.stuck_step is not None:  # where it first stalled (a response may go on)
        stall_at = (episode.records[episode.stuck_step].position
                    if episode.stuck_step < len(episode.records) else episode.final_position)
        ax_map.plot(*stall_at, "x", color=COLORS["stall"], ms=9, mew=2,
                    zorder=8, label=f"stuck (step {episode.stuck_step})")
    draw_start_goal(ax_map, scenario.start, scenario.goal)
    draw_forces(ax_map, record, length=min(2.0, scenario.lidar.range / 2))
    if getattr(episode, "response", None) is not None:
        draw_response_events(ax_map, episode)
        ax_map.plot([], [], " ", label=f"response {episode.response.name}: {episode.outcome}")
    ax_map.set_xlim(extent[0], extent[1])  # the arrows and areas must not widen the view
    ax_map.set_ylim(extent[2], extent[3])
    ax_map.set_title(f"step {show_t}" + (" (the alarm)" if alarm is not None else "")
                     + ": forces (green att, red rep, black tot), RA cyan, UA olive",
                     fontsize=9)
    ax_map.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7)
    if dbf is not None:
        draw_belief(ax_bel, dbf.records, dbf.params.gamma, episode.stuck_step,
                    alarm.step if alarm else None)
        ax_bel.legend(loc="best", fontsize=8)  # off the belief, which may be high early
        active = [r.t for r in dbf.records if r.active]
        # from 10 steps before the first hypothesis (or step 0), at least BELIEF_MIN_STEPS wide
        first = max(0, active[0] - 10) if active else 0
        ax_bel.set_xlim(first, max(episode.steps + 3, first + BELIEF_MIN_STEPS))
    ax_bel.set_title("Dynamic Bayesian filter", fontsize=9)
    if title:
        fig.suptitle(title, parse_math=False)  # a scenario name is text, never mathtext
    return fig


#: The colour of a waypoint (the ask-a-human lab's clicks and the helper's answers).
WAYPOINT_COLOUR = "#e6007e"

#: How :func:`draw_response_events` marks each kind of response event.
_RESPONSE_MARKS = {
    "virtual_obstacle": dict(marker="x", ms=8, mew=2, color=COLORS["stall"]),
    "waypoint": dict(marker="*", ms=15, mec="k", mew=0.8, color=WAYPOINT_COLOUR),
    "walk": dict(marker="^", ms=6, color="#555555"),
    "alarm": dict(marker="D", ms=7, mec="k", color=COLORS["x_lm"]),
    "stall": dict(marker="o", ms=4, color=COLORS["stall"]),
}
_RESPONSE_LABELS = {"virtual_obstacle": "virtual obstacle", "waypoint": "waypoint",
                    "walk": "random walk starts", "alarm": "alarm", "stall": "stall"}


def draw_response_events(ax, episode, labels: bool = True) -> list:
    """What a response did (:mod:`lmcore.responses`) over an episode's map: every plan it
    made (dashed; the last one solid), virtual obstacle points (x), waypoints (stars), the
    starts of random walks (triangles), the alarm it was told (diamond) and the stalls it
    answered (red dots).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    episode : Episode
        With ``episode.response`` set (its ``events``: ``(t, kind, detail)``).
    labels : bool
        Give the artists legend labels.

    Returns
    -------
    list of matplotlib.artist.Artist
    """
    r = episode.response
    if r is None:
        return []
    records = episode.records
    artists = []
    plans = [d["path"] for _t, kind, d in r.events if kind == "plan" and (d or {}).get("path")]
    for i, path in enumerate(plans):
        p = np.asarray(path, dtype=float).reshape(-1, 2)
        last = i == len(plans) - 1
        (line,) = ax.plot(p[:, 0], p[:, 1], "-" if last else "--", color="#555555",
                          lw=1.4 if last else 0.9, alpha=0.9 if last else 0.6, zorder=4.5,
                          label=f"plans ({len(plans)})" if last and labels else None)
        artists.append(line)
    marks: dict = {}
    for t, kind, detail in r.events:
        detail = detail or {}
        if kind in ("virtual_obstacle", "waypoint") and detail.get("point") is not None:
            marks.setdefault(kind, []).append(detail["point"])
        elif kind in ("walk", "alarm", "stall") and records:
            marks.setdefault(kind, []).append(records[min(int(t), len(records) - 1)].position)
    for kind, style in _RESPONSE_MARKS.items():
        if kind in marks:
            p = np.asarray(marks[kind], dtype=float).reshape(-1, 2)
            (m,) = ax.plot(p[:, 0], p[:, 1], ls="none", zorder=8,
                           label=_RESPONSE_LABELS[kind] if labels else None, **style)
            artists.append(m)
    return artists


def draw_response_run(ax, scenario, episode, title: str | None = None, bounds=None) -> None:
    """One run with a response on ``ax``: the map, the trajectory in the response's colour
    and what the response did (:func:`draw_response_events`).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    scenario : Scenario
    episode : Episode
    title : str, optional
        Default: the response's name.
    bounds : tuple of float, optional
        ``(xmin, xmax, ymin, ymax)`` in metres of the map drawn.
    """
    from lmcore.responses import spec as response_spec

    draw_grid(ax, scenario.base_grid, bounds=bounds)
    draw_obstacles(ax, scenario.obstacles)
    draw_start_goal(ax, scenario.start, scenario.goal)
    response = episode.response
    colour = COLORS["trajectory"] if response is None else response_spec(response.name).colour
    draw_trajectory(ax, episode.positions(), color=colour, lw=1.6)
    draw_response_events(ax, episode, labels=False)
    ax.set_title(title or (response.name if response is not None else scenario.name),
                 fontsize=9, parse_math=False)


def responses_figure(scenario, runs: dict, margin: float = 2.0):
    """``runs`` (``{title: Episode}``, one per response) side by side on ``scenario``'s map,
    zoomed on where they went (:func:`draw_response_run`), with one legend of the marks.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.lines import Line2D

    fig, axes = new_figure(11.0, 4.2, ncols=len(runs))
    pts = np.vstack([ep.positions() for ep in runs.values()]
                    + [np.asarray([scenario.start, scenario.goal], dtype=float)])
    (xmin, ymin), (xmax, ymax) = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    x0, x1, y0, y1 = scenario.grid.extent
    bounds = (max(xmin, x0), min(xmax, x1), max(ymin, y0), min(ymax, y1))
    for ax, (title, ep) in zip(axes, runs.items()):
        draw_response_run(ax, scenario, ep, title=title, bounds=bounds)
        ax.tick_params(labelsize=8)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
    handles = [Line2D([], [], color="#555555", ls="--", lw=0.9, label="re-planned path")]
    handles += [Line2D([], [], ls="none", label=_RESPONSE_LABELS[k], **style)
                for k, style in _RESPONSE_MARKS.items()]
    fig.legend(handles=handles, loc="outside lower center", ncols=6, fontsize=8,
               frameon=False)
    return fig


# --------------------------------------------------------------------------- notebook figures
# Added for the lab notebooks (01, 03, 05): the force field over a map, a sensing sector,
# the force profile along u that X_lm is projected from, and the two comparison methods.


def force_field_data(grid, goal, apf, lidar, xs, ys):
    """``F_tot`` over a set of points, each sensed by the LiDAR facing the goal.

    At every point the robot is imagined standing still with its heading towards the goal
    (its heading at ``t = 0``), scanning with ``lidar``; the hit points of that scan give
    ``F_rep`` exactly as in the simulator (eq. 1). Points inside an obstacle get ``nan``.

    Parameters
    ----------
    grid : OccupancyGrid
    goal : array_like, shape (2,)
        Goal in metres.
    apf : ApfParams
        ``xi`` and ``eta``.
    lidar : Lidar
        Field of view, ray count and range ``rho0`` (also the repulsion cut-off).
    xs, ys : numpy.ndarray, the same shape
        Points in metres.

    Returns
    -------
    f_tot : numpy.ndarray, shape xs.shape + (2,)
        The total force at every point.
    """
    from lmcore.method.forces import total_force
    from lmcore.method.sensor import hit_points, scan

    goal = np.asarray(goal, dtype=float)
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    out = np.full(xs.shape + (2,), np.nan)
    rel = lidar.relative_angles()
    for idx in np.ndindex(xs.shape):
        x = np.array([xs[idx], ys[idx]])
        if grid.is_occupied(x):
            continue
        heading = float(np.arctan2(goal[1] - x[1], goal[0] - x[0]))
        ranges = scan(grid, x, heading, lidar)
        points = hit_points(x, heading + rel, ranges)
        out[idx] = total_force(x, goal, points, apf.xi, apf.eta, lidar.range)[2]
    return out


def draw_force_field(ax, grid, goal, apf, lidar, spacing: float = 1.0, bounds=None):
    """Unit arrows of ``F_tot`` on a coarse lattice (see :func:`force_field_data`).

    Arrows show the direction only (the magnitude spans orders of magnitude near
    obstacles); their colour is ``log10 |F_tot|``.

    Parameters
    ----------
    spacing : float
        Lattice spacing in metres.
    bounds : tuple of float, optional
        ``(xmin, xmax, ymin, ymax)`` in metres; default the map's extent.

    Returns
    -------
    matplotlib.quiver.Quiver
    """
    xmin, xmax, ymin, ymax = grid.extent if bounds is None else bounds
    gx = np.arange(xmin + spacing / 2, xmax, spacing)
    gy = np.arange(ymin + spacing / 2, ymax, spacing)
    xs, ys = np.meshgrid(gx, gy)
    f = force_field_data(grid, goal, apf, lidar, xs, ys)
    norm = np.hypot(f[..., 0], f[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        u, v = f[..., 0] / norm, f[..., 1] / norm
        colour = np.log10(norm)
    ok = np.isfinite(u) & np.isfinite(v)
    q = ax.quiver(xs[ok], ys[ok], u[ok], v[ok], colour[ok], cmap="viridis",
                  angles="xy", scale_units="xy", scale=1.1 / spacing, width=0.005,
                  pivot="mid", zorder=3)
    q.set_clim(0.0, 3.0)  # |F_tot| from 1 to 1000: beyond that only the wall's skin
    return q


def draw_sector(ax, center, heading: float, rho0: float, fov: float, **kwargs):
    """The sensing area ``SA(X)`` outline: a sector of radius ``rho0`` and angle ``fov``.

    Parameters
    ----------
    center : array_like, shape (2,)
        Sensor position in metres.
    heading, fov : float
        Radians.
    rho0 : float
        Metres.

    Returns
    -------
    matplotlib.patches.Wedge
    """
    from matplotlib.patches import Wedge

    kwargs.setdefault("fill", False)
    kwargs.setdefault("edgecolor", COLORS["aoi"])
    kwargs.setdefault("lw", 1.0)
    theta = np.degrees(heading)
    half = np.degrees(fov) / 2
    wedge = Wedge(tuple(center), rho0, theta - half, theta + half, zorder=4, **kwargs)
    ax.add_patch(wedge)
    return wedge


def draw_force_along(ax, hypothesis, goal, apf, rho0: float, s_max: float | None = None,
                     n: int = 400):
    """The force component along ``u`` against ``s``, with its root ``s_lm`` and Group A.

    ``F_tot(X_t0 + s u) . u`` computed from the obstacle points seen at ``t0``
    (:func:`lmcore.predictors.dbf.force_along`): positive where the field still pushes the robot on,
    negative beyond ``X_lm``.

    Parameters
    ----------
    hypothesis : Hypothesis
    goal : array_like, shape (2,)
    apf : ApfParams
    rho0 : float
        Repulsion cut-off in metres.
    s_max : float, optional
        Right end of the plot in metres (default ``1.5 s_lm``, stopping short of the
        nearest obstacle point ahead).
    n : int
        Number of samples.

    Returns
    -------
    dict of str to artist
        ``curve``, ``zero``, ``root``, ``group_a``.
    """
    from lmcore.predictors.dbf import force_along

    h = hypothesis
    goal = np.asarray(goal, dtype=float)
    if s_max is None:
        ahead = (h.points_t0 - h.x_t0) @ h.u
        wall = float(ahead[ahead > 0].min()) if np.any(ahead > 0) else 2.0 * h.s_lm
        s_max = min(1.5 * h.s_lm, h.s_lm + 0.6 * (wall - h.s_lm))
    s = np.linspace(0.0, s_max, n)
    args = (h.x_t0, h.u, goal, h.points_t0, apf.xi, apf.eta, rho0)
    f = np.array([force_along(v, *args) for v in s])
    artists = {}
    (artists["curve"],) = ax.plot(s, f, color=COLORS["f_tot"], lw=1.5,
                                  label="F_tot(X_t0 + s u) . u")
    artists["zero"] = ax.axhline(0.0, color=COLORS["gamma"], lw=0.8)
    s_group = (h.group_a - h.x_t0) @ h.u
    artists["group_a"] = ax.scatter(s_group, np.zeros_like(s_group), s=8, marker="|",
                                    color=COLORS["group_a"], zorder=5,
                                    label=f"Group A ({len(s_group)} points)")
    (artists["root"],) = ax.plot([h.s_lm], [0.0], "X", color=COLORS["x_lm"], ms=10, mec="k",
                                 zorder=6, label=f"X_lm: s = {h.s_lm:.3f} m")
    f0 = abs(f[0]) if f[0] != 0 else 1.0
    ax.set_ylim(-1.5 * f0, 1.3 * f0)  # the repulsion blows up near the wall: keep the root in view
    ax.set_xlabel("s, distance from X_t0 along u (m)")
    ax.set_ylabel("force along u")
    ax.legend(loc="lower left", fontsize=8)
    return artists


def _sector_hits(position, angles, ranges, goal_direction, beta):
    """Angles, ranges and points of the hits within ``+-beta`` of the goal direction,
    with the sector's first and last ray angles (the geometry behind
    :func:`lmcore.predictors.method1.passage_gaps`, in its order: by angle to the goal direction)."""
    wrapped = np.mod(np.asarray(angles) - goal_direction + np.pi, 2 * np.pi) - np.pi
    in_sector = np.abs(wrapped) <= beta + 1e-12
    order = np.argsort(wrapped[in_sector], kind="stable")
    a, r = np.asarray(angles)[in_sector][order], np.asarray(ranges)[in_sector][order]
    hit = np.isfinite(r)
    phi, rr = a[hit], r[hit]
    pts = np.column_stack([position[0] + rr * np.cos(phi), position[1] + rr * np.sin(phi)])
    return phi, rr, pts, (a[0], a[-1]) if a.size else (goal_direction, goal_direction)


def draw_method1(ax, position, angles, ranges, goal, params, rho0: float):
    """Method I on one scan: the searched sector, its hits, and every gap coloured by
    whether the robot fits (green: at least ``w_pass``; red: narrower).

    Parameters
    ----------
    position, goal : array_like, shape (2,)
        Metres.
    angles, ranges : numpy.ndarray, shape (n_rays,)
        The scan (radians, metres; ``inf`` for no return).
    params : Method1Params
        ``beta_deg`` and ``w_pass``.
    rho0 : float
        Sensor range in metres (radius of the drawn sector).

    Returns
    -------
    dict of str to artist
        ``sector``, ``hits``, ``gaps`` (a LineCollection: the between-hit gaps, then the two
        edge chords), ``widest`` (float, metres; ``nan`` with no hit).
    """
    from lmcore.predictors.method1 import passage_gaps

    position = np.asarray(position, dtype=float)
    goal_dir = float(np.arctan2(goal[1] - position[1], goal[0] - position[0]))
    beta = np.radians(params.beta_deg)
    edge_runs = getattr(params, "edge_runs", True)
    gaps, n_hits = passage_gaps(position, angles, ranges, goal_dir, beta, edge_runs)
    artists = {"sector": draw_sector(ax, position, goal_dir, rho0, 2 * beta, fill=True,
                                     facecolor=rgba(COLORS["goal"], 0.08),
                                     edgecolor=COLORS["goal"], ls="--")}
    phi, r, pts, (a_first, a_last) = _sector_hits(position, angles, ranges, goal_dir, beta)
    artists["hits"] = ax.scatter(pts[:, 0], pts[:, 1], s=5, color=COLORS["hit"], zorder=5,
                                 label="hits in the sector")
    segs = []
    if n_hits:
        segs = [pts[i:i + 2] for i in range(len(pts) - 1)]
        # edge chords: from the outermost hit to the same range on the sector's edge
        for p, rr, a_edge in ((pts[0], r[0], a_first), (pts[-1], r[-1], a_last))[
                :2 if edge_runs else 0]:
            edge = position + rr * np.array([np.cos(a_edge), np.sin(a_edge)])
            segs.append(np.array([p, edge]))
    colours = [COLORS["goal"] if g >= params.w_pass else COLORS["hit"] for g in gaps]
    widths = [2.5 if g >= params.w_pass else 1.0 for g in gaps]
    artists["gaps"] = LineCollection(segs, colors=colours, linewidths=widths, zorder=6)
    ax.add_collection(artists["gaps"])
    artists["widest"] = (float(gaps.max()) if gaps.size else 0.0) if n_hits else float("nan")
    ax.plot([position[0]], [position[1]], "s", color=COLORS["start"], ms=7, zorder=7)
    return artists


def draw_method2(ax, position, f_tot, horizon: float, rho0: float, lambda_stagnation: float):
    """Method II on one step: the ray along ``F_tot`` up to its horizon and the circle of
    radius ``lambda_stagnation / 2`` (red ray: the horizon is inside, a prediction).

    Parameters
    ----------
    position, f_tot : array_like, shape (2,)
    horizon : float
        ``lambda_horizon`` in metres (``inf`` when nothing is hit within ``rho0``).
    rho0, lambda_stagnation : float
        Metres.

    Returns
    -------
    dict of str to artist
        ``ray``, ``circle``, and ``hit`` when the ray hits.
    """
    from matplotlib.patches import Circle as CirclePatch

    position = np.asarray(position, dtype=float)
    d = np.asarray(f_tot, dtype=float) / np.hypot(*f_tot)
    predicted = horizon < lambda_stagnation / 2
    length = horizon if np.isfinite(horizon) else rho0
    end = position + length * d
    artists = {}
    (artists["ray"],) = ax.plot([position[0], end[0]], [position[1], end[1]],
                                "-" if np.isfinite(horizon) else ":", lw=2,
                                color=COLORS["hit"] if predicted else COLORS["f_tot"],
                                zorder=6, label=f"ray along F_tot: horizon {horizon:.2f} m")
    artists["circle"] = CirclePatch(tuple(position), lambda_stagnation / 2, fill=False,
                                    ls="--", edgecolor=COLORS["gamma"], zorder=4,
                                    label=f"lambda_stagnation/2 = {lambda_stagnation / 2:.2f} m")
    ax.add_patch(artists["circle"])
    if np.isfinite(horizon):
        (artists["hit"],) = ax.plot([end[0]], [end[1]], "o", color=COLORS["hit"], ms=6,
                                    zorder=7)
    ax.plot([position[0]], [position[1]], "s", color=COLORS["start"], ms=7, zorder=7)
    return artists


# --------------------------------------------------------------------------- obstacle shapes
# Added for lmcore.labs.widgets: the obstacles as vector patches (exact geometry, drawn over the
# raster), so a dragged obstacle can move on its own before the map is rasterised again.


def obstacle_patch(obstacle, **kwargs):
    """A :class:`matplotlib.patches.Patch` with the exact outline of one obstacle.

    A :class:`~lmcore.method.world.Segment` becomes its capsule (the points within
    ``thickness/2`` of the centre line); a zero-thickness segment is drawn as its edge line.

    Parameters
    ----------
    obstacle : Rectangle, Circle, Polygon or Segment
        Metres.
    **kwargs
        Patch properties (default: filled in ``COLORS["obstacle"]``).

    Returns
    -------
    matplotlib.patches.Patch
        Not yet added to an axes.
    """
    from matplotlib import patches

    from lmcore.method.world import Circle, Polygon, Rectangle, Segment

    kwargs.setdefault("facecolor", COLORS["obstacle"])
    kwargs.setdefault("edgecolor", COLORS["obstacle"])
    kwargs.setdefault("linewidth", 1.0)
    kwargs.setdefault("zorder", 1.2)
    if isinstance(obstacle, Rectangle):
        (x0, y0), (x1, y1) = obstacle.min, obstacle.max
        return patches.Rectangle((x0, y0), x1 - x0, y1 - y0, **kwargs)
    if isinstance(obstacle, Circle):
        return patches.Circle(obstacle.center, obstacle.radius, **kwargs)
    if isinstance(obstacle, Polygon):
        return patches.Polygon(np.asarray(obstacle.points), closed=True, **kwargs)
    if isinstance(obstacle, Segment):
        return patches.Polygon(_capsule(obstacle), closed=True, **kwargs)
    raise TypeError(f"not an obstacle: {obstacle!r}")


def _capsule(segment, n_cap: int = 12) -> np.ndarray:
    """Outline of a thick segment, shape (2 * n_cap, 2): two half circles joined."""
    start, end = np.asarray(segment.start), np.asarray(segment.end)
    r = segment.thickness / 2
    d = end - start
    length = float(np.hypot(*d))
    u = d / length if length > 0 else np.array([1.0, 0.0])
    n = np.array([-u[1], u[0]])
    a = np.linspace(-np.pi / 2, np.pi / 2, n_cap)
    cap_end = end + r * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * n)
    cap_start = start - r * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * n)
    return np.vstack([cap_end, cap_start])


def draw_obstacles(ax, obstacles, **kwargs):
    """Every obstacle as a patch (see :func:`obstacle_patch`).

    Returns
    -------
    list of matplotlib.patches.Patch
        In the order of ``obstacles``.
    """
    out = []
    for obstacle in obstacles:
        out.append(ax.add_patch(obstacle_patch(obstacle, **kwargs)))
    return out


# --------------------------------------------------------------------------- static pictures
def png(fig, dpi: int = 72) -> bytes:
    """A figure made with :func:`new_figure` as PNG data, for a static picture of a widget.

    A notebook shows it with ``IPython.display.Image(png(fig))``: a plain image that an HTML
    export, the book and GitHub's notebook viewer keep, where a live canvas is lost.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure not shown by a widget (its canvas is not an ipympl one).
    dpi : int
        Resolution in dots per inch.

    Returns
    -------
    bytes
        The PNG file's contents.
    """
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


#: What each colour of :data:`COLORS` stands for, in the legends of artists drawn without a
#: label (the force arrows of one quiver, the shaded areas of one image).
LEGEND_LABELS = {
    "f_att": "F_att (attraction)",
    "f_rep": "F_rep (repulsion)",
    "f_tot": "F_tot (total)",
    "ra": "RA ∩ AOI (recognised)",
    "ua": "UA (unknown)",
    "aoi": "AOI outline",
}


def legend(ax, keys=(), **kwargs):
    """A legend of the axes' labelled artists plus one entry per colour key in ``keys``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    keys : sequence of str
        Keys of :data:`LEGEND_LABELS`: lines for the forces and the AOI outline, patches
        for the shaded areas ``ra`` and ``ua``.
    **kwargs
        Passed to ``ax.legend``.

    Returns
    -------
    matplotlib.legend.Legend
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles, labels = ax.get_legend_handles_labels()
    for key in keys:
        if key in ("ra", "ua"):
            handles.append(Patch(facecolor=COLORS[key], alpha=0.6))
        else:
            handles.append(Line2D([], [], color=COLORS[key], lw=2))
        labels.append(LEGEND_LABELS[key])
    return ax.legend(handles, labels, **kwargs)
fit_notebook_figures()  # a notebook's `from lmcore import plotting`
