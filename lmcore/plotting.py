"""Figures. Every ``draw_*`` function takes an ``ax`` and returns the artists it made, so the
widgets can update them in place (``set_data``, ``set_offsets``) instead of redrawing.

Nothing here imports pyplot: :func:`new_figure` builds a :class:`matplotlib.figure.Figure`
directly, which works the same under the Agg backend of the command line and under ipympl.
"""

from __future__ import annotations

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

__all__ = [
    "COLORS",
    "new_figure",
    "draw_grid",
    "draw_start_goal",
    "draw_trajectory",
    "draw_scan",
    "draw_forces",
    "force_arrow_data",
    "area_image",
    "draw_areas",
    "draw_hypothesis",
    "draw_belief",
    "episode_figure",
]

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
    "belief": "#9467bd",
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


def draw_grid(ax, grid, **kwargs):
    """Occupied cells in black over the map extent (``aspect='equal'``).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    grid : OccupancyGrid

    Returns
    -------
    matplotlib.image.AxesImage
    """
    xmin, xmax, ymin, ymax = grid.extent
    rgba = np.zeros(grid.occupied.shape + (4,))
    rgba[grid.occupied] = (0.13, 0.13, 0.13, 1.0)
    img = ax.imshow(rgba, origin="lower", extent=(xmin, xmax, ymin, ymax),
                    interpolation="nearest", zorder=1, **kwargs)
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


def area_image(hypothesis, ra: np.ndarray | None = None) -> np.ndarray:
    """RGBA image of the areas on the hypothesis raster: RA in cyan, UA in olive.

    Parameters
    ----------
    hypothesis : Hypothesis
    ra : numpy.ndarray of bool, optional
        ``RA ∩ AOI`` to show (a :class:`~lmcore.dbf.DbfRecord` snapshot); default the
        hypothesis' current one.

    Returns
    -------
    numpy.ndarray, shape raster.shape + (4,)
    """
    ra = hypothesis.ra if ra is None else ra
    ua = hypothesis.aoi & ~ra
    img = np.zeros(hypothesis.aoi.shape + (4,))
    img[ra & hypothesis.aoi] = _rgba(COLORS["ra"], 0.35)
    img[ua] = _rgba(COLORS["ua"], 0.45)
    return img


def _rgba(color: str, alpha: float) -> tuple:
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
        ``belief``, ``gamma``, and ``stall`` / ``alarm`` when given.
    """
    t = np.array([r.t for r in dbf_records], dtype=float)
    b = np.array([r.bel_lm for r in dbf_records], dtype=float)
    artists = {}
    (artists["belief"],) = ax.plot(t, b, color=COLORS["belief"], lw=2, label="bel_LM(t)")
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


def episode_figure(scenario, episode, title: str | None = None, zoom: float | None = 12.0):
    """The two figures of ``lmcore reproduce`` side by side for one episode.

    Left: the map, trajectory, the scan and forces at the DBF's alarm step (or the last
    step), AOI / RA / UA shading, ``X_lm`` and Group A. Right: the belief over time.

    Parameters
    ----------
    scenario : Scenario
    episode : Episode
    title : str, optional
    zoom : float, optional
        Half-width in metres of the view around the hypothesis (``None``: the whole map).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (ax_map, ax_bel) = new_figure(12.0, 5.5, ncols=2)
    draw_grid(ax_map, scenario.grid)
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
    draw_scan(ax_map, record, scenario.lidar.range, every=3)
    draw_trajectory(ax_map, episode.positions())
    draw_start_goal(ax_map, scenario.start, scenario.goal)
    draw_forces(ax_map, record, length=min(2.0, scenario.lidar.range / 2))
    if zoom is not None and hyp is not None:
        cx, cy = (hyp.x_t0 + hyp.x_lm) / 2
        ax_map.set_xlim(cx - zoom, cx + zoom)
        ax_map.set_ylim(cy - zoom * 0.8, cy + zoom * 0.8)
    ax_map.set_title(f"step {show_t}: forces (green att, red rep, black tot), "
                     "RA cyan, UA olive", fontsize=9)
    if dbf is not None:
        draw_belief(ax_bel, dbf.records, dbf.params.gamma, episode.stuck_step,
                    alarm.step if alarm else None)
        active = [r.t for r in dbf.records if r.active]
        if active:
            ax_bel.set_xlim(max(0, active[0] - 10), episode.steps + 3)
    ax_bel.set_title("Dynamic Bayesian filter", fontsize=9)
    if title:
        fig.suptitle(title)
    return fig

