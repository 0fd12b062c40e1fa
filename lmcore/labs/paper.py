"""The paper's own results, reproduced: Table 1 and an analogue of every figure.

``lmcore reproduce`` runs the paper's two cases (the bundled ``wall`` and ``hallway``
scenarios), prints :func:`format_table1` of :func:`table1` beside the paper's numbers
(:func:`paper_table1`, from ``data/reference``) and saves :func:`paper_figures`.
Notebook 05 shows the same table.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import json

import numpy as np

from lmcore.labs.plotting import (COLORS, draw_areas, draw_belief, draw_grid, draw_hypothesis,
                                  draw_method1, draw_method2, draw_scan, draw_sector,
                                  draw_start_goal, draw_trajectory, new_figure, rgba)
from lmcore.method.simulator import Episode
from lmcore.predictors import predictors

__all__ = ["paper_table1", "Table1Row", "table1", "format_table1", "with_vehicle_model",
           "with_obstacle_ii", "PAPER_FIGURE_WIDTH", "PAPER_FIGURE_NAMES", "draw_vehicle", "draw_apf_view",
           "occupied_runs", "draw_occupied_angle", "draw_paper_steps", "paper_figures"]


# --------------------------------------------------------------------------- Table 1
def paper_table1() -> dict:
    """The paper's Table 1 (steps to detection at ``gamma = 0.85``), from ``data/reference``.

    Returns
    -------
    dict
        ``{"cases": {case: {"scenario", "stall_step", "methods": {name: {"step", "belief"}}}}}``.
    """
    from lmcore.scenarios.scenario import data_dir

    return json.loads((data_dir() / "reference" / "paper_table1.json").read_text())


@dataclass(frozen=True)
class Table1Row:
    """One method on one case of Table 1, the paper's numbers beside ours.

    ``detection`` is the step at which the method "detects" the local minimum: its first
    alarm, or the stall itself when it did not fire before (the paper's convention);
    ``fired`` says which.
    """

    case: str
    method: str
    paper_step: int
    paper_belief: float | None
    paper_stall: int
    our_stall: int | None
    alarm_step: int | None
    detection: int | None
    fired: bool
    belief: float | None
    steps_remaining: int | None
    lead: int | None


def table1(episodes: dict[str, Episode], reference: dict | None = None) -> list[Table1Row]:
    """Build the Table 1 comparison from simulated episodes.

    Parameters
    ----------
    episodes : dict of str to Episode
        Keyed by case name (``"wall"``, ``"hallway"``), simulated by :func:`run_scenario`.
    reference : dict, optional
        :func:`paper_table1` (read when omitted).

    Returns
    -------
    list of Table1Row
    """
    reference = paper_table1() if reference is None else reference
    rows = []
    for case, ref in reference["cases"].items():
        ep = episodes[case]
        for method, paper in ref["methods"].items():
            alarm = ep.predictions[method]
            fired = alarm is not None and (ep.stuck_step is None or alarm.step <= ep.stuck_step)
            detection = alarm.step if fired else ep.stuck_step
            rows.append(Table1Row(
                case=case, method=method, paper_step=paper["step"],
                paper_belief=paper.get("belief"), paper_stall=ref["stall_step"],
                our_stall=ep.stuck_step, alarm_step=alarm.step if alarm else None,
                detection=detection, fired=fired,
                belief=alarm.belief if alarm else None,
                steps_remaining=alarm.steps_remaining if alarm else None,
                lead=(ep.stuck_step - alarm.step) if fired and ep.stuck_step is not None else None,
            ))
    return rows


def format_table1(rows: list[Table1Row]) -> str:
    """Table 1 as plain text: per method and case, the paper's step beside ours.

    A method that did not fire before the stall "detects" at the stall step, as in the
    paper; the text says so with ``(stall)``.
    """
    cases = list(dict.fromkeys(r.case for r in rows))
    by = {(r.case, r.method): r for r in rows}
    methods = list(dict.fromkeys(r.method for r in rows))

    def cell(r: Table1Row, ours: bool) -> str:
        if not ours:
            b = f" (belief {r.paper_belief:.2f})" if r.paper_belief is not None else ""
            return f"{r.paper_step}{b}"
        if r.detection is None:
            return "no stall"
        if not r.fired:
            return f"{r.detection} (stall)"
        b = f" (belief {r.belief:.2f})" if r.belief is not None else ""
        return f"{r.detection}{b}"

    labels = {s.name: s.label for s in predictors()}
    header = ["method"] + [f"{c}: paper" for c in cases] + [f"{c}: ours" for c in cases]
    lines = [header]
    for m in methods:
        lines.append([labels.get(m, m)]
                     + [cell(by[(c, m)], False) for c in cases]
                     + [cell(by[(c, m)], True) for c in cases])
    stall = ["stall step"] + [str(by[(c, methods[0])].paper_stall) for c in cases] + [
        str(by[(c, methods[0])].our_stall) for c in cases]
    lines.append(stall)
    widths = [max(len(row[i]) for row in lines) for i in range(len(header))]
    fmt = lambda row: " | ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip()
    out = [fmt(lines[0]), "-+-".join("-" * w for w in widths)]
    out += [fmt(r) for r in lines[1:]]
    return "\n".join(out)


def with_vehicle_model(scenario, model: str):
    """The scenario driven by another vehicle model (``"holonomic"`` or ``"unicycle"``),
    every other parameter, ``vehicle.max_turn_deg`` included, unchanged."""
    return scenario.with_changes(vehicle=replace(scenario.vehicle, model=model),
                                 name=f"{scenario.name} ({model})")


def with_obstacle_ii(scenario):
    """The wall case with a second obstacle, the paper's Fig. 1 "Obstacle II".

    A disc of 1 m radius at (26.5, 23.5) m, in front of the wall and 6.5 m to the right of
    the line to the goal, 8.4 m from the robot when the forces first become parallel: the
    hypothesis starts at t0 = 71 as in the wall case, then Obstacle II comes into range,
    its repulsion from the right turns ``F_rep`` off the line and breaks the parallelism of
    ``F_att`` and ``-F_rep`` at step 83 (the hypothesis is dropped). Here the wall still
    traps the robot (a new hypothesis at step 106, stuck at 108). Found by a search over
    discs beside the wall; most start no hypothesis at t0 = 71, or break it only at the stall.
    """
    from lmcore.method.world import Circle

    return scenario.with_changes(obstacles=[*scenario.obstacles, Circle((26.5, 23.5), 1.0)],
                                 name=f"{scenario.name} + Obstacle II")


# --------------------------------------------------------------------------- paper figures
# Added for `lmcore reproduce` (issue 9): an analogue of every figure of the paper, each
# drawn by a function that takes an ax and returns its artists; paper_figures() lays them
# out, one figure per paper figure, at most 8.5 in (935 px at the 110 dpi of reproduce) wide.

#: Width in inches of the paper figures: 935 px at the 110 dpi ``lmcore reproduce`` saves at,
#: under the ~960 px a notebook shows without scaling.
PAPER_FIGURE_WIDTH = 8.5


def draw_vehicle(ax, position, heading: float, size: float = 0.6, **kwargs):
    """The vehicle as a triangle pointing along its heading (the LiDAR looks that way).

    Parameters
    ----------
    position : array_like, shape (2,)
        Metres.
    heading : float
        Radians.
    size : float
        Length of the triangle in metres.

    Returns
    -------
    matplotlib.patches.Polygon
    """
    from matplotlib.patches import Polygon as PolygonPatch

    p = np.asarray(position, dtype=float)
    h = np.array([np.cos(heading), np.sin(heading)])
    n = np.array([-h[1], h[0]])
    corners = [p + 0.6 * size * h, p - 0.4 * size * h + 0.35 * size * n,
               p - 0.4 * size * h - 0.35 * size * n]
    kwargs.setdefault("facecolor", COLORS["trajectory"])
    kwargs.setdefault("edgecolor", "k")
    kwargs.setdefault("zorder", 8)
    return ax.add_patch(PolygonPatch(corners, closed=True, label="vehicle", **kwargs))


def draw_apf_view(ax, scenario, episode, step: int, labels=(), force_length: float = 3.0):
    """Fig. 1 of the paper: a bird's-eye view of APF navigation.

    The map, the path, the vehicle at ``step`` with its scan and ``F_att``, ``F_rep``,
    ``F_tot``, the goal, and text labels for the obstacles.

    Parameters
    ----------
    scenario : Scenario
    episode : Episode
    step : int
        The step whose pose and forces are drawn.
    labels : sequence of (str, (x, y))
        Obstacle labels and where to write them (metres).
    force_length : float
        Length in metres of every force arrow: the arrows show directions only.

    Returns
    -------
    dict of str to artist
        ``grid``, ``path``, ``start``, ``goal``, ``scan`` (rays, hits), ``vehicle``,
        ``forces``, ``labels`` (list).
    """
    record = episode.records[step]
    path = episode.positions()
    artists = {"grid": draw_grid(ax, scenario.grid),
               "path": draw_trajectory(ax, path[: step + 1])}
    (artists["later"],) = ax.plot(path[step:, 0], path[step:, 1], ":", lw=1.5,
                                  color=COLORS["trajectory"], alpha=0.7, zorder=4,
                                  label="later path")
    artists["start"], artists["goal"] = draw_start_goal(ax, scenario.start, scenario.goal)
    artists["scan"] = draw_scan(ax, record, scenario.lidar.range, every=4)
    artists["vehicle"] = draw_vehicle(ax, record.position, record.heading)
    # directions only, each force_length long: near the wall F_rep and F_tot are far
    # smaller than F_att, and the angle between F_att and -F_rep is what the figure shows
    keys = ("f_att", "f_rep", "f_tot")
    vectors = [np.asarray(getattr(record, k), dtype=float) for k in keys]
    units = [v / np.hypot(*v) * force_length if np.hypot(*v) > 0 else v * 0 for v in vectors]
    artists["forces"] = ax.quiver(
        [record.position[0]] * 3, [record.position[1]] * 3, [u[0] for u in units],
        [u[1] for u in units], angles="xy", scale_units="xy", scale=1.0,
        color=[COLORS[k] for k in keys], width=0.006, zorder=7)
    artists["labels"] = [ax.annotate(text, xy, fontsize=9, ha="center", va="center",
                                     color="k", zorder=9,
                                     bbox={"boxstyle": "round", "fc": "w", "alpha": 0.8})
                         for text, xy in labels]
    return artists


def occupied_runs(ranges) -> list[tuple[int, int]]:
    """The runs of consecutive rays with a return, as ``(first, last)`` ray indices.

    Parameters
    ----------
    ranges : numpy.ndarray, shape (n_rays,)
        Metres, ``inf`` for no return.

    Returns
    -------
    list of (int, int)
        Inclusive index ranges, in ray order.
    """
    hit = np.isfinite(np.asarray(ranges))
    runs, start = [], None
    for i, h in enumerate(hit):
        if h and start is None:
            start = i
        if not h and start is not None:
            runs.append((start, i - 1))
            start = None
    if start is not None:
        runs.append((start, len(hit) - 1))
    return runs


def draw_occupied_angle(ax, record, rho0: float, radius: float | None = None):
    """Fig. 3 of the paper: the occupied-points angle ``alpha`` drawn as an angle.

    Every run of rays with a return becomes a red wedge at the robot spanning those rays
    (half a ray spacing beyond each end, so ``n`` rays span ``n`` spacings); their total
    is ``alpha``, and ``a_t = alpha / pi`` is the fraction of rays with a return
    (Definition 4). The free rays' angle is drawn grey.

    Parameters
    ----------
    record : StepRecord
    rho0 : float
        Sensor range in metres.
    radius : float, optional
        Wedge radius in metres (default ``rho0 / 3``).

    Returns
    -------
    dict of str to artist
        ``fov`` (the whole field of view), ``wedges`` (list, one per occupied run),
        ``hits``, ``text``; and ``a_t`` (float).
    """
    from matplotlib.patches import Wedge

    from lmcore.predictors.dbf import occupied_ratio

    radius = rho0 / 3 if radius is None else radius
    angles = np.degrees(np.asarray(record.angles))
    spacing = (angles[-1] - angles[0]) / (len(angles) - 1)
    pos = tuple(record.position)
    fov = Wedge(pos, radius, angles[0] - spacing / 2, angles[-1] + spacing / 2,
                facecolor=rgba(COLORS["gamma"], 0.15), edgecolor=COLORS["gamma"], lw=0.8,
                zorder=3)
    artists = {"fov": ax.add_patch(fov), "wedges": []}
    for first, last in occupied_runs(record.ranges):
        wedge = Wedge(pos, radius, angles[first] - spacing / 2, angles[last] + spacing / 2,
                      facecolor=rgba(COLORS["hit"], 0.45), edgecolor=COLORS["hit"], lw=1.0,
                      zorder=4)
        artists["wedges"].append(ax.add_patch(wedge))
    pts = record.points if len(record.points) else np.zeros((0, 2))
    artists["hits"] = ax.scatter(pts[:, 0], pts[:, 1], s=4, color=COLORS["hit"], zorder=5,
                                 label="occupied points")
    a_t = occupied_ratio(record.ranges)
    artists["a_t"] = a_t
    artists["text"] = ax.text(0.02, 0.98, f"step {record.t}: alpha = {a_t * 180:.0f} deg, "
                              f"a_t = alpha/pi = {a_t:.2f}", transform=ax.transAxes,
                              fontsize=8, va="top",
                              bbox={"boxstyle": "round", "fc": "w", "alpha": 0.85})
    return artists


def draw_paper_steps(ax, alarm_step: int | None, stall_step: int | None):
    """Fig. 6 of the paper, its numbers: the paper's alarm and stall steps as grey
    vertical lines, beside ours drawn by :func:`draw_belief`.

    Returns
    -------
    dict of str to artist
        ``alarm`` and ``stall`` when given.
    """
    artists = {}
    if alarm_step is not None:
        artists["alarm"] = ax.axvline(alarm_step, color="0.35", ls=":", lw=1.5,
                                      label=f"paper: alarm at step {alarm_step}")
    if stall_step is not None:
        artists["stall"] = ax.axvline(stall_step, color="0.35", ls="-", lw=1, alpha=0.7,
                                      label=f"paper: stuck at step {stall_step}")
    return artists


def _zoom(ax, center, half_width: float, aspect: float = 0.8):
    ax.set_xlim(center[0] - half_width, center[0] + half_width)
    ax.set_ylim(center[1] - half_width * aspect, center[1] + half_width * aspect)


#: The file names of :func:`paper_figures`, in its order (``lmcore reproduce`` checks them
#: before it draws anything).
PAPER_FIGURE_NAMES = ("fig1_apf_view.png", "fig2_areas.png", "fig3_occupied_angle.png",
                      "fig4_maps.png", "fig5_methods.png", "fig6_belief.png")


def paper_figures(scenarios: dict, episodes: dict, reference: dict, obstacle_ii=None) -> dict:
    """An analogue of every figure of the paper, one :class:`~matplotlib.figure.Figure` each.

    Parameters
    ----------
    scenarios, episodes : dict
        ``{"wall": ..., "hallway": ...}``: the paper's two cases and their episodes
        (:func:`lmcore.analysis.experiment.run_scenario`, areas kept).
    reference : dict
        :func:`lmcore.labs.paper.paper_table1`.
    obstacle_ii : tuple of (Scenario, Episode), optional
        Fig. 1's scene: the wall case with a second obstacle; without it Fig. 1 shows the
        wall case alone.

    Returns
    -------
    dict of str to Figure
        Keyed by file name: ``fig1_apf_view.png`` ... ``fig6_belief.png``.
    """
    figs = {}
    wall, wall_ep = scenarios["wall"], episodes["wall"]
    dbf = wall_ep.predictors["dbf"]
    hyp = dbf.hypotheses[0]

    # Fig. 1: the bird's-eye APF view, Obstacle II breaking the parallelism
    fig, (ax,) = new_figure(PAPER_FIGURE_WIDTH * 0.75, 5.0)
    scene, ep = obstacle_ii if obstacle_ii is not None else (wall, wall_ep)
    events = [(r.t, r.events) for r in ep.predictors["dbf"].records if r.events]
    broken = next((t for t, ev in events if "dropped_parallel" in ev), None)
    step = broken if broken is not None else ep.steps
    labels = [("Obstacle I", (12.0, 25.25))]
    if obstacle_ii is not None:
        ob = scene.obstacles[-1]
        labels.append(("Obstacle II", (ob.center[0] + 1.0, ob.center[1] - 2.0)))
    draw_apf_view(ax, scene, ep, step, labels)
    _zoom(ax, (20.0, 19.0), 11.0)
    angle = ep.predictors["dbf"].records[step].parallel_angle_deg
    ax.set_title(f"Fig. 1: APF navigation, step {step}: angle(F_att, -F_rep) = {angle:.2f} deg"
                 + (", Obstacle II breaks the parallelism" if broken is not None else ""),
                 fontsize=9)
    ax.text(0.98, 0.02, "arrows: directions of F_att (green), F_rep (red), F_tot (black)",
            transform=ax.transAxes, ha="right", va="bottom", fontsize=7)
    ax.legend(loc="lower left", fontsize=7)
    figs["fig1_apf_view.png"] = fig

    # Fig. 2: AOI, RA(X_t0), UA(X_t0) at t0 (wall case)
    fig, (ax,) = new_figure(PAPER_FIGURE_WIDTH * 0.75, 5.0)
    draw_grid(ax, wall.grid)
    draw_areas(ax, hyp, dbf.records[hyp.t0].ra)
    draw_hypothesis(ax, hyp)
    heading_u = float(np.arctan2(hyp.u[1], hyp.u[0]))
    draw_sector(ax, hyp.x_t0, heading_u, wall.lidar.range, wall.lidar.fov,
                edgecolor=COLORS["ra"], lw=1.5, ls="-", label="SA(X_t0) = RA(X_t0)")
    draw_sector(ax, hyp.x_lm, heading_u, wall.lidar.range, wall.lidar.fov,
                edgecolor=COLORS["x_lm"], lw=1.0, ls="--", label="SA(X_lm)")
    draw_vehicle(ax, hyp.x_t0, wall_ep.records[hyp.t0].heading)
    _zoom(ax, (hyp.x_t0 + hyp.x_lm + wall.lidar.range * hyp.u) / 2, 10.0)  # the whole AOI
    ax.set_title(f"Fig. 2: at t0 = {hyp.t0}, AOI (outline) = RA(X_t0) (cyan) + UA(X_t0) "
                 "(olive)", fontsize=9)
    ax.legend(loc="lower left", fontsize=7)
    figs["fig2_areas.png"] = fig

    # Fig. 3: the occupied-points angle alpha, both cases, at our alarm step
    fig, axes = new_figure(PAPER_FIGURE_WIDTH, 4.2, ncols=2)
    for ax, case in zip(axes, ("wall", "hallway")):
        sc, ep = scenarios[case], episodes[case]
        alarm = ep.predictions["dbf"]
        record = ep.records[alarm.step if alarm is not None else ep.steps]
        draw_grid(ax, sc.grid)
        draw_scan(ax, record, sc.lidar.range, every=3)
        draw_occupied_angle(ax, record, sc.lidar.range)
        draw_vehicle(ax, record.position, record.heading)
        _zoom(ax, record.position + np.array([0.0, 3.5]), 9.0, aspect=1.0)
        ax.set_title(f"({'ab'[case == 'hallway']}) {reference['cases'][case]['label']}",
                     fontsize=9)
    fig.suptitle("Fig. 3: occupied-points angle alpha (red wedges), at the DBF alarm",
                 fontsize=10)
    figs["fig3_occupied_angle.png"] = fig

    # Fig. 4: the two occupancy maps
    fig, axes = new_figure(PAPER_FIGURE_WIDTH, 4.2, ncols=2)
    for ax, case in zip(axes, ("wall", "hallway")):
        sc, ep = scenarios[case], episodes[case]
        draw_grid(ax, sc.grid)
        draw_trajectory(ax, ep.positions(), alpha=0.8)
        draw_start_goal(ax, sc.start, sc.goal)
        ax.set_title(f"({'ab'[case == 'hallway']}) {reference['cases'][case]['label']}",
                     fontsize=9)
    axes[0].legend(loc="lower left", fontsize=7)
    fig.suptitle("Fig. 4: the two occupancy maps (40 m x 40 m, 0.05 m cells)", fontsize=10)
    figs["fig4_maps.png"] = fig

    # Fig. 5: Methods I and II on their scans, each at the step it came closest to firing
    fig, axes = new_figure(PAPER_FIGURE_WIDTH, 4.4, ncols=2)
    hall, hall_ep = scenarios["hallway"], episodes["hallway"]
    m1_records = [r for r in hall_ep.predictors["method1"].records if np.isfinite(r.widest_gap)]
    rec = hall_ep.records[min(m1_records, key=lambda r: r.widest_gap).t]
    draw_grid(axes[0], hall.grid)
    m1 = draw_method1(axes[0], rec.position, rec.angles, rec.ranges, hall.goal, hall.method1,
                      hall.lidar.range)
    draw_vehicle(axes[0], rec.position, rec.heading)
    _zoom(axes[0], rec.position + np.array([0.0, 4.0]), 9.0, aspect=1.0)
    verdict = "no prediction" if m1["widest"] >= hall.method1.w_pass else "a prediction"
    axes[0].set_title(f"(a) Method I, hallway, step {rec.t}:\nwidest gap {m1['widest']:.2f} m "
                      f"vs w_pass {hall.method1.w_pass:g} m: {verdict}", fontsize=8)
    m2 = wall_ep.predictors["method2"]
    closest = min(m2.records, key=lambda r: r.horizon)
    rec, horizon, lam = wall_ep.records[closest.t], closest.horizon, m2.lambda_stagnation
    draw_grid(axes[1], wall.grid)
    draw_method2(axes[1], rec.position, rec.f_tot, horizon, wall.lidar.range, lam)
    draw_vehicle(axes[1], rec.position, rec.heading)
    _zoom(axes[1], rec.position + np.array([0.0, 2.0]), 6.0, aspect=1.0)
    axes[1].legend(loc="lower left", fontsize=7)
    verdict = "no prediction" if horizon >= lam / 2 else "a prediction"
    axes[1].set_title(f"(b) Method II, wall, step {rec.t}:\nhorizon {horizon:.2f} m vs "
                      f"lambda_stagnation/2 = {lam / 2:g} m: {verdict}", fontsize=8)
    fig.suptitle("Fig. 5: the two comparison methods, each at the step it came closest to "
                 "firing", fontsize=10)
    figs["fig5_methods.png"] = fig

    # Fig. 6: the belief of both cases, the paper's alarm and stall beside ours
    fig, axes = new_figure(PAPER_FIGURE_WIDTH, 3.8, ncols=2)
    for ax, case in zip(axes, ("wall", "hallway")):
        ep, ref = episodes[case], reference["cases"][case]
        d = ep.predictors["dbf"]
        alarm = d.alarm
        draw_belief(ax, d.records, d.params.gamma, ep.stuck_step,
                    alarm.step if alarm is not None else None)
        draw_paper_steps(ax, ref["methods"]["dbf"]["step"], ref["stall_step"])
        active = [r.t for r in d.records if r.active]
        if active:
            ax.set_xlim(max(0, active[0] - 5), max(ep.steps, ref["stall_step"]) + 3)
        ax.legend(loc="upper left", fontsize=7)
        ax.set_title(f"({'ab'[case == 'hallway']}) {ref['label']}", fontsize=9)
    fig.suptitle("Fig. 6: belief in a local minimum (ours coloured, the paper's steps grey)",
                 fontsize=10)
    figs["fig6_belief.png"] = fig
    return figs
