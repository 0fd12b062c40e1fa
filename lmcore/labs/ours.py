"""Helpers of notebook 08 (a predictor of ours) and exercise 05: why the paper's filter misses,
the look-ahead drawn step by step, and the benchmark's comparison of ours, read from
``summary.json``.

Everything simulated here is on the benchmark's **development** split (seed
:data:`~lmcore.analysis.benchmark.DEV_SEED`); the held-out test split (seed
:data:`~lmcore.analysis.benchmark.TEST_SEED`) is only ever read from the bundled results,
never simulated: :func:`dev_config` refuses its seed.

The failure classes of a stall the DBF does not announce 1 to ``H`` steps ahead
(:func:`dbf_failure`), in the order they are tested:

``alarm at the stall`` / ``alarm too early``
    an alarm, but on the stall step itself or more than ``H`` steps before it;
``(i) never parallel``
    the angle between ``F_att`` and ``-F_rep`` never came within ``parallel_tol_deg``
    before the stall, so no hypothesis ever started;
``(i') parallel, no X_lm``
    it did, but the force along ``u`` had no sign change within the sensor's reach (no
    ``X_lm``, no hypothesis);
``(ii) dropped: parallel recheck``
    a hypothesis started, but none lived at the stall, the last one dropped because the
    angle grew beyond ``2 parallel_tol_deg``;
``(ii') dropped: passed X_lm``
    the same, dropped because the robot moved past its ``X_lm``;
``(iv) belief collapsed to 0``
    the hypothesis living at the stall has ``bel_LM = 0`` exactly: one step with
    ``a_t = 0`` (or ``L_t = 0``) zeroes it, and Bayes' rule never brings it back;
``(iii) stalled before X_lm``
    the hypothesis lives, but the robot stalled more than one step ``Delta`` short of its
    ``X_lm`` (along ``u``): the area of interest up to ``X_lm`` was never seen, so ``L_t``
    stayed small;
``belief below gamma``
    anything else: a live hypothesis whose belief just never reached ``gamma``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from lmcore.analysis import evaluation as ev
from lmcore.analysis.benchmark import DEV_SEED, TEST_SEED, RunConfig, Task
from lmcore.labs import plotting

__all__ = ["DEV_EPISODES", "DBF_CLASSES", "OURS_CLASSES", "dev_config", "DevEpisode",
           "run_dev_episode", "run_dev_episodes", "first_alarm", "dbf_failure",
           "ours_failure", "count_classes", "format_counts", "tuned_threshold",
           "seen_points", "draw_failure", "lookahead_figure", "score_figure",
           "features_table", "format_features", "reliability_figure", "format_test_table",
           "format_families", "format_ours", "ours_figure", "collect_dev", "evaluate_features"]

#: Development episodes notebook 08 simulates (60 per family: about 20 s on one core).
DEV_EPISODES = 360

#: The classes of :func:`dbf_failure`, in the order of the notebook's table.
DBF_CLASSES = ("hit", "alarm at the stall", "alarm too early", "(i) never parallel",
               "(i') parallel, no X_lm", "(ii) dropped: parallel recheck",
               "(ii') dropped: passed X_lm", "(iii) stalled before X_lm",
               "(iv) belief collapsed to 0", "belief below gamma")

#: The classes of :func:`ours_failure` (all episodes, stalled or not).
OURS_CLASSES = ("hit", "miss: never alarms", "too late: at the stall", "too early",
                "false alarm", "quiet", "early stall")

_CLASS_OF = {"hit": "hit", "at_stall": "too late: at the stall", "early": "too early",
             "miss": "miss: never alarms", "false_alarm": "false alarm", "quiet": "quiet",
             "early_stall": "early stall"}


def dev_config(episodes: int = DEV_EPISODES, dev_seed: int = DEV_SEED) -> RunConfig:
    """A benchmark configuration whose development split is ``episodes`` long.

    Parameters
    ----------
    episodes : int
        Development episodes (the first ones of the split, cycling through the families).
    dev_seed : int
        The development seed; the test split's seed is refused.

    Returns
    -------
    RunConfig
        Only its development tasks (``config.task(e)``, ``e < episodes``) are meant to be
        run.

    Raises
    ------
    ValueError
        For ``dev_seed == TEST_SEED`` (the held-out split is never simulated here).
    """
    if int(dev_seed) == TEST_SEED:
        raise ValueError(f"seed {TEST_SEED} is the benchmark's held-out test split: the lab "
                         "works on development episodes only")
    return RunConfig(episodes=1, dev_episodes=int(episodes), dev_seed=int(dev_seed))


@dataclass
class DevEpisode:
    """One simulated development episode and its predictors.

    Attributes
    ----------
    task : Task
    scenario : Scenario
        The generated world.
    episode : Episode
        Its ``predictors``: ``dbf`` (the project's hypothesis life), ``dbf_literal`` (the
        paper's literal Algorithm 1), ``method1``, ``method2``, ``lookahead`` and
        ``hazard`` (reading the four before it), all at their default parameters.
    """

    task: Task
    scenario: object
    episode: object

    @property
    def stuck(self) -> int:
        """The stall step, ``-1`` for none."""
        return -1 if self.episode.stuck_step is None else int(self.episode.stuck_step)


def _predictors(keep_areas: bool, lookahead_params=None) -> dict:
    from lmcore.predictors.dbf import DbfParams, DbfPredictor
    from lmcore.predictors.hazard import HazardParams, HazardPredictor
    from lmcore.predictors.lookahead import LookaheadParams, LookaheadPredictor
    from lmcore.predictors.method1 import Method1Params, Method1Predictor
    from lmcore.predictors.method2 import Method2Params, Method2Predictor

    literal = DbfParams(recheck_parallel=False, drop_when_passed=False)
    made = {"dbf": DbfPredictor(DbfParams(), keep_areas=keep_areas),
            "dbf_literal": DbfPredictor(literal, keep_areas=keep_areas),
            "method1": Method1Predictor(Method1Params()),
            "method2": Method2Predictor(Method2Params()),
            "lookahead": LookaheadPredictor(lookahead_params or LookaheadParams(),
                                            keep_areas=keep_areas)}
    # the hazard reads the four observing before it (dict order is the observing order)
    made["hazard"] = HazardPredictor(HazardParams(), keep_areas=keep_areas,
                                     sources={k: made[k] for k in ("dbf", "method1",
                                                                   "method2", "lookahead")})
    return made


def run_dev_episode(task: Task, config: RunConfig, keep_areas: bool = False) -> DevEpisode:
    """Simulate one development task with the DBF (both lives), Method I and II, the
    look-ahead and the hazard observing.

    Parameters
    ----------
    task : Task
        A development task (``task.split == "dev"``).
    config : RunConfig
    keep_areas : bool
        Keep the predictors' drawing data (the DBF's areas, the imagined paths).

    Returns
    -------
    DevEpisode
    """
    from lmcore.analysis.worlds import generate_world, world_scenario
    from lmcore.method.simulator import simulate

    if task.split != "dev":
        raise ValueError("only development tasks are simulated here")
    world = generate_world(task.family, task.seed, config.ranges)
    sc = world_scenario(world)
    ep = simulate(sc.grid, sc.start, sc.goal, apf=sc.apf, lidar=sc.lidar,
                  predictors=_predictors(keep_areas), max_steps=sc.max_steps, stuck=sc.stuck,
                  vehicle=sc.vehicle)
    return DevEpisode(task, sc, ep)


def run_dev_episodes(episodes: int = DEV_EPISODES, dev_seed: int = DEV_SEED) -> list[DevEpisode]:
    """:func:`run_dev_episode` of the first ``episodes`` development tasks, in order."""
    config = dev_config(episodes, dev_seed)
    return [run_dev_episode(config.task(e), config) for e in range(episodes)]


def first_alarm(steps, scores, threshold: float) -> int:
    """The first step whose score reaches ``threshold``, ``-1`` for none (``nan`` never
    does)."""
    s = np.asarray(scores, dtype=float)
    hit = np.flatnonzero(np.nan_to_num(s, nan=-np.inf) >= threshold)
    return int(np.asarray(steps)[hit[0]]) if hit.size else -1


def _dbf_alarm(dbf, gamma: float) -> int:
    return first_alarm([r.t for r in dbf.records], [r.bel_lm for r in dbf.records], gamma)


def dbf_failure(dbf, stuck: int, final_position, step: float, gamma: float = 0.85,
                horizon: int = ev.HORIZON) -> str | None:
    """The class (:data:`DBF_CLASSES`) of a stalled episode for one DBF predictor.

    Parameters
    ----------
    dbf : DbfPredictor
        After the episode (its ``records`` and ``hypotheses``).
    stuck : int
        The stall step, ``-1`` for none.
    final_position : array_like, shape (2,)
        Where the robot stalled (metres).
    step : float
        ``Delta`` in metres.
    gamma : float
        The alarm threshold on ``bel_LM``.
    horizon : int
        ``H``: a hit is an alarm 1 to ``H`` steps before the stall.

    Returns
    -------
    str or None
        None when the episode does not count (no stall, or a stall before
        ``MIN_STALL_STEP``); else the first class that applies (module docstring).
    """
    if stuck < ev.MIN_STALL_STEP:
        return None
    code, _ = ev.classify([_dbf_alarm(dbf, gamma)], [stuck], horizon=horizon)
    name = ev.CLASSES[int(code[0])]
    if name == "hit":
        return "hit"
    if name == "at_stall":
        return "alarm at the stall"
    if name == "early":
        return "alarm too early"
    before = [r for r in dbf.records if r.t < stuck]
    events = [e for r in before for e in r.events]
    if "trigger" not in events:
        return "(i') parallel, no X_lm" if "no_root" in events else "(i) never parallel"
    last = before[-1]
    if not last.active:
        drops = [e for e in events if e.startswith("dropped_")]
        return ("(ii') dropped: passed X_lm" if drops and drops[-1] == "dropped_passed"
                else "(ii) dropped: parallel recheck")
    if last.bel_lm == 0.0:
        return "(iv) belief collapsed to 0"
    hyp = next(h for h in reversed(dbf.hypotheses) if h.t0 == last.t0)
    along = float(np.dot(np.asarray(final_position, dtype=float) - hyp.x_lm, hyp.u))
    if along < -step:
        return "(iii) stalled before X_lm"
    return "belief below gamma"


def tuned_threshold(summary: dict, method: str) -> tuple[str, float]:
    """A method's variant and threshold at its tuned point in ``summary.json``.

    Returns
    -------
    variant : str
    threshold : float
        On the variant's per-step score (:mod:`lmcore.analysis.methods`).
    """
    from lmcore.analysis.methods import variants

    pick = summary["tuning"][method]
    return pick["variant"], float(variants()[pick["variant"]].thresholds[int(pick["k"])])


def ours_failure(dev: DevEpisode, method: str, threshold: float,
                 horizon: int = ev.HORIZON) -> str:
    """The class (:data:`OURS_CLASSES`) of one episode for one of our predictors.

    Parameters
    ----------
    dev : DevEpisode
    method : str
        ``"lookahead"`` or ``"hazard"``.
    threshold : float
        On its per-step score (the look-ahead's ``score``, the hazard's probability).
    horizon : int
    """
    p = dev.episode.predictors[method]
    attr = "score" if method == "lookahead" else "hazard"
    alarm = first_alarm([r.t for r in p.records], [getattr(r, attr) for r in p.records],
                        threshold)
    code, _ = ev.classify([alarm], [dev.stuck], horizon=horizon)
    return _CLASS_OF[ev.CLASSES[int(code[0])]]


def count_classes(labels, classes) -> dict:
    """How often each class of ``classes`` occurs in ``labels`` (None left out), in order."""
    labels = [c for c in labels if c is not None]
    unknown = set(labels) - set(classes)
    if unknown:
        raise ValueError(f"unknown classes {sorted(unknown)}")
    return {c: labels.count(c) for c in classes}


def format_counts(columns: dict) -> str:
    """A plain-text table of class counts: ``{column: {class: count}}`` (same classes)."""
    names = list(columns)
    classes = list(next(iter(columns.values())))
    width = max(len(c) for c in classes + ["total"])
    lines = [f"{'':{width}s} " + " ".join(f"{n:>14s}" for n in names)]
    for c in classes:
        lines.append(f"{c:{width}s} " + " ".join(f"{columns[n][c]:14d}" for n in names))
    lines.append(f"{'total':{width}s} " + " ".join(f"{sum(columns[n].values()):14d}"
                                                  for n in names))
    return "\n".join(lines)


# =============================================================================================
# Drawing
# =============================================================================================


def _bounds(points, margin: float, min_ratio: float = 0.6):
    """``(xmin, xmax, ymin, ymax)`` around ``points`` with ``margin`` metres, the shorter side
    widened about its centre to at least ``min_ratio`` of the longer."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    lo, hi = p.min(axis=0) - margin, p.max(axis=0) + margin
    size = hi - lo
    need = np.maximum(size, min_ratio * size.max())
    centre = (lo + hi) / 2
    lo, hi = centre - need / 2, centre + need / 2
    return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))


def draw_failure(dev: DevEpisode, which: str = "dbf", gamma: float = 0.85, title: str = ""):
    """One episode's trajectory, stall and DBF state (left), and its belief (right).

    Parameters
    ----------
    dev : DevEpisode
    which : str
        ``"dbf"`` or ``"dbf_literal"``.
    gamma : float
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    ep, sc = dev.episode, dev.scenario
    dbf = ep.predictors[which]
    positions = np.array([r.position for r in ep.records])
    fig, (ax, ax_b) = plotting.new_figure(10.0, 3.8, ncols=2)
    keep = [positions, sc.start[None], sc.goal[None]]
    keep += [h.x_lm[None] for h in dbf.hypotheses]
    plotting.draw_grid(ax, sc.grid, bounds=_bounds(np.concatenate(keep), 2.0))
    plotting.draw_trajectory(ax, positions)
    plotting.draw_start_goal(ax, sc.start, sc.goal)
    for h in dbf.hypotheses[-3:]:
        plotting.draw_hypothesis(ax, h)
    if ep.stuck_step is not None:
        ax.plot(*ep.final_position, "*", color=plotting.COLORS["stall"], ms=14, mec="k",
                zorder=9, label=f"stalled (step {ep.stuck_step})")
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    ax.legend(unique.values(), unique.keys(), fontsize=7, loc="best")
    ax.set_title(title, fontsize=9)
    alarm = _dbf_alarm(dbf, gamma)
    plotting.draw_belief(ax_b, dbf.records, gamma, stuck_step=ep.stuck_step,
                         alarm_step=None if alarm < 0 else alarm)
    angle = np.array([r.parallel_angle_deg for r in dbf.records], dtype=float)
    ax_a = ax_b.twinx()
    ax_a.plot([r.t for r in dbf.records], np.minimum(angle, 30.0), color="#7f7f7f", lw=0.8)
    ax_a.axhline(dbf.params.parallel_tol_deg, color="#7f7f7f", ls=":", lw=0.8)
    ax_a.set_ylim(0, 31)
    ax_a.set_ylabel("angle F_att, -F_rep (deg, cut at 30)", fontsize=8, color="#7f7f7f")
    return fig


def seen_points(episode, t: int, cell: float = 0.1) -> np.ndarray:
    """The look-ahead's memory after observing steps ``0..t``: one hit point per cell.

    Parameters
    ----------
    episode : Episode
    t : int
    cell : float
        The memory's cell (``LookaheadParams.memory_cell``).

    Returns
    -------
    numpy.ndarray, shape (n, 2)
    """
    from lmcore.predictors.lookahead import SeenMemory

    memory = SeenMemory(cell)
    for r in episode.records[:t + 1]:
        memory.add(np.ascontiguousarray(np.asarray(r.points, dtype=float).reshape(-1, 2)))
    return memory.points.copy()


def lookahead_figure(scenario, episode, steps, predictor: str = "lookahead"):
    """The look-ahead at a few steps: the map faint, what the robot has seen, its real path
    so far, the imagined path and its imagined stall.

    Parameters
    ----------
    scenario : Scenario
    episode : Episode
        Simulated with a look-ahead that kept its paths (``keep_areas=True``).
    steps : sequence of int
    predictor : str
        Its name in ``episode.predictors``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    look = episode.predictors[predictor]
    positions = np.array([r.position for r in episode.records])
    fig, axes = plotting.new_figure(3.4 * len(steps), 3.6, ncols=len(steps))
    last = seen_points(episode, max(steps), look.params.memory_cell)
    near = last[np.hypot(*(last - positions[-1]).T) <= 2 * scenario.lidar.range]
    bounds = _bounds(np.concatenate([positions, scenario.goal[None], near]), 1.5)
    for ax, t in zip(axes, steps):
        rec = look.records[t]
        plotting.draw_grid(ax, scenario.grid, bounds=bounds, alpha=0.15)
        seen = seen_points(episode, t, look.params.memory_cell)
        ax.scatter(seen[:, 0], seen[:, 1], s=2, color=plotting.COLORS["hit"], zorder=5,
                   label="seen so far")
        plotting.draw_trajectory(ax, positions[:t + 1])
        ax.plot(rec.path[:, 0], rec.path[:, 1], "--", color="#ff7f0e", lw=1.5, zorder=6,
                label="imagined path")
        if rec.x_lm is not None:
            ax.plot(*rec.x_lm, "X", color=plotting.COLORS["x_lm"], ms=10, mec="k", zorder=8,
                    label="imagined stall")
        plotting.draw_start_goal(ax, scenario.start, scenario.goal)
        k = ("none" if rec.steps_ahead is None else
             f"{rec.steps_ahead} step{'s' if rec.steps_ahead != 1 else ''} ahead")
        ax.set_title(f"t = {t}: imagined stall {k}, score {rec.score:.2f}", fontsize=8)
        ax.set_xlabel("x (m)", fontsize=8)
    axes[0].legend(fontsize=7, loc="lower left")
    return fig


def score_figure(runs: dict, threshold: float):
    """The look-ahead's score over time for several runs, with their stalls.

    Parameters
    ----------
    runs : dict of str to Episode
        Label -> episode with a ``lookahead`` predictor.
    threshold : float

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (ax,) = plotting.new_figure(8.0, 3.2)
    colours = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")
    for (label, ep), colour in zip(runs.items(), colours):
        look = ep.predictors["lookahead"]
        ax.plot([r.t for r in look.records], [r.score for r in look.records], color=colour,
                lw=1.8, label=f"score, {label}")
        if ep.stuck_step is not None:
            ax.axvline(ep.stuck_step, color=colour, ls=":", lw=1.2,
                       label=f"stuck at step {ep.stuck_step} ({label})")
    ax.axhline(threshold, color="#7f7f7f", ls="--", lw=1, label=f"threshold {threshold:.2f}")
    ax.set_xlabel("time step t")
    ax.set_ylabel("1 - (k - 1) / K")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=7, loc="upper left")
    return fig


# =============================================================================================
# The learned model and the benchmark's figures
# =============================================================================================


def features_table(model) -> list[tuple[str, str, float]]:
    """The hazard's features with their coefficients, largest ``|coef|`` first.

    Parameters
    ----------
    model : HazardModel

    Returns
    -------
    list of (name, description, coefficient)
        The coefficient is on the standardised feature (one standard deviation of it).
    """
    from lmcore.predictors.hazard import FEATURES

    rows = [(n, FEATURES[n], float(c)) for n, c in zip(model.features, model.coef)]
    return sorted(rows, key=lambda r: (-abs(r[2]), r[0]))


def format_features(model) -> str:
    """:func:`features_table` as plain text."""
    lines = [f"{'feature':18s} {'coef':>7s}  what it is"]
    for name, text, coef in features_table(model):
        lines.append(f"{name:18s} {coef:+7.3f}  {text}")
    lines.append(f"{'(intercept)':18s} {model.intercept:+7.3f}")
    return "\n".join(lines)


def _probability_methods(summary: dict) -> list[str]:
    order = summary.get("order", sorted(summary["calibration_steps"]))
    return [m for m in order if m in summary.get("calibration_steps", {})]


def reliability_figure(summary: dict):
    """The reliability diagram over all steps (``summary["calibration_steps"]``): per bin
    the mean probability against the fraction of steps followed by a stall within ``H``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (ax, ax_n) = plotting.new_figure(10.0, 3.8, ncols=2)
    ax.plot([0, 1], [0, 1], color="#7f7f7f", ls="--", lw=1, label="calibrated")
    for m in _probability_methods(summary):
        cal = summary["calibration_steps"][m]
        bins = [b for b in cal["bins"] if b["n"]]
        x = [b["mean_probability"] for b in bins]
        y = [b["stall_fraction"] for b in bins]
        colour = summary["methods"][m]["colour"]
        ax.plot(x, y, "o-", color=colour,
                label=f"{summary['methods'][m]['label']} (ECE {cal['ece']:.3f})")
        ax_n.semilogy([(b["lo"] + b["hi"]) / 2 for b in bins], [b["n"] for b in bins], "o-",
                      color=colour)
    ax.set_xlabel("predicted probability (bin mean)")
    ax.set_ylabel("fraction of steps followed by a stall")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="upper left")
    ax_n.set_xlabel("probability bin")
    ax_n.set_ylabel("steps in the bin")
    ax.set_title("reliability over all test steps", fontsize=9)
    return fig


def _pct(v) -> str:
    return "  n/a" if v is None or not math.isfinite(v) else f"{100 * v:5.1f}"


def _steps(v) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.0f}"


def format_test_table(summary: dict, methods=None) -> str:
    """The held-out table at the tuned points: precision, recall and median lead with their
    95 % bootstrap intervals.

    Parameters
    ----------
    summary : dict
        ``summary.json``.
    methods : sequence of str, optional
        Default: every method in display order.
    """
    t = summary["test"]["tuned"]
    methods = [m for m in (methods or summary["order"]) if m in t]
    lines = [f"{'method':34s} {'precision % [95 %]':>22s} {'recall % [95 %]':>22s} "
             f"{'median lead [95 %]':>19s}"]
    for m in methods:
        v, iv = t[m], t[m].get("intervals", {})
        p, r, lead = (iv.get(k, [None, None]) for k in ("precision", "recall", "median_lead"))
        lines.append(f"{summary['methods'][m]['label']:34s} "
                     f"{_pct(v['precision'])} [{_pct(p[0])}, {_pct(p[1])}] "
                     f"{_pct(v['recall'])} [{_pct(r[0])}, {_pct(r[1])}] "
                     f"{_steps(v['median_lead']):>8s} [{_steps(lead[0])}, {_steps(lead[1])}]")
    return "\n".join(lines)


def format_families(summary: dict, methods=None) -> str:
    """Recall per family on the test split at the tuned points (``summary["families"]``)."""
    fams = summary["families"]
    methods = [m for m in (methods or summary["order"]) if m in next(iter(fams.values()))]
    lines = [f"{'family':8s} " + " ".join(f"{m[:11]:>11s}" for m in methods)]
    for fam, row in fams.items():
        lines.append(f"{fam:8s} " + " ".join(f"{_pct(row[m]['recall']):>11s}" for m in methods))
    lines.append("(recall %, test split, tuned on the development split)")
    return "\n".join(lines)


def _diff_line(summary: dict, other: str, d: dict) -> str:
    r, lead = d["recall"], d["median_lead"]
    fmt_r = lambda v: "  n/a" if v is None else f"{100 * v:+5.1f}"
    fmt_l = lambda v: "n/a" if v is None else f"{int(round(v)):+d}"
    return (f"  vs {summary['methods'][other]['label']:34s} recall {fmt_r(r[0])} "
            f"[{fmt_r(r[1])}, {fmt_r(r[2])}] points, lead {fmt_l(lead[0])} "
            f"[{fmt_l(lead[1])}, {fmt_l(lead[2])}] steps, precision "
            f"{_pct(d['precision_ours'])} vs {_pct(d['precision_theirs'])} %"
            + (_why_wins(d) if d["wins"] else ""))


def _why_wins(d: dict) -> str:
    """`` WINS`` and why: both intervals above 0, or the other method's development pick
    never reached the precision target (it has no operating point at the bar)."""
    if d.get("wins_both_intervals", True):
        return "  WINS"
    return "  WINS (theirs never reached the precision target)"


def format_ours(summary: dict, groups=("all", "wall", "clutter"), lofo: bool = True) -> str:
    """Our best predictor against every other method (``summary["ours"]``): the paired
    differences of recall and median lead with their 95 % intervals, and whether it wins
    (``WINS``; with the reason when it is not both intervals above 0), in each of ``groups``
    and (``lofo``) in leave-one-family-out."""
    ours = summary["ours"]
    best = ours["best"]
    dev = ours.get("dev_wins") or {}
    won = "; ".join(f"{summary['methods'][m]['label']} wins against {n}"
                    for m, n in dev.items())
    lines = [f"our best (chosen on the development split): {summary['methods'][best]['label']}; "
             f"precision bar {100 * ours['precision_bar']:.1f} %"]
    if won:
        lines.append(f"on the development split, (method, group) pairs: {won}")
    for g in groups:
        if g not in ours["groups"]:
            continue
        row = ours["groups"][g]
        wins = [m for m in row if row[m]["wins"]]
        lines.append(f"{'all test episodes' if g == 'all' else g + ' episodes'}: wins against "
                     f"{len(wins)} of {len(row)}")
        lines += [_diff_line(summary, m, row[m]) for m in summary["order"] if m in row]
    if lofo:
        for fam, row in ours.get("leave_one_family_out", {}).items():
            wins = [m for m in row if row[m]["wins"]]
            lines.append(f"tuned without {fam}, tested on {fam}: wins against {len(wins)} of "
                         f"{len(row)}")
            lines += [_diff_line(summary, m, row[m]) for m in summary["order"] if m in row]
    return "\n".join(lines)


def ours_figure(summary: dict, groups=("all", "wall", "clutter")):
    """The recall and median-lead differences of our best against each other method, with
    their 95 % intervals, in each group.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ours = summary["ours"]
    others = [m for m in summary["order"] if m in ours["groups"]["all"]]
    groups = [g for g in groups if g in ours["groups"]]
    fig, (ax_r, ax_l) = plotting.new_figure(10.0, 0.45 * len(others) + 1.6, ncols=2,
                                            sharey=True)
    y = np.arange(len(others))
    offsets = np.linspace(-0.25, 0.25, len(groups)) if len(groups) > 1 else [0.0]
    colours = ("#1f1f1f", "#1f77b4", "#ff7f0e", "#2ca02c")
    for g, dy, colour in zip(groups, offsets, colours):
        for ax, key, scale in ((ax_r, "recall", 100.0), (ax_l, "median_lead", 1.0)):
            est, lo, hi = (np.array([np.nan if ours["groups"][g][m][key][i] is None
                                     else ours["groups"][g][m][key][i] * scale
                                     for m in others]) for i in range(3))
            ax.errorbar(est, y + dy, xerr=[est - lo, hi - est], fmt="o", color=colour,
                        ms=4, capsize=2, label=g)
    for ax in (ax_r, ax_l):
        ax.axvline(0, color="#7f7f7f", lw=1)
    ax_r.set_yticks(y, [summary["methods"][m]["label"] for m in others], fontsize=8)
    ax_r.invert_yaxis()
    ax_r.set_xlabel("recall difference, ours - other (points)")
    ax_l.set_xlabel("median lead difference, ours - other (steps)")
    ax_r.legend(fontsize=7, loc="lower right", title="test episodes", title_fontsize=7)
    ax_r.set_title(f"{summary['methods'][ours['best']]['label']} against each", fontsize=9)
    return fig


# =============================================================================================
# Exercise 05: a feature of one's own
# =============================================================================================


def collect_dev(episodes: int, dev_seed: int = DEV_SEED) -> list[dict]:
    """The hazard's features of the first ``episodes`` development episodes of ``dev_seed``
    (:func:`lmcore.analysis.hazard_training.collect`, quietly, on one process).

    Returns
    -------
    list of dict
        Per episode ``features`` (T, n_features) in the order of
        :data:`lmcore.predictors.hazard.FEATURES`, ``t`` (T,), ``stuck`` (``-1`` for none),
        ``index``, ``family``.
    """
    from lmcore.analysis.hazard_training import collect

    return collect(dev_config(episodes, dev_seed), episodes, jobs=1, progress=None)


def evaluate_features(train: list[dict], check: list[dict], horizon: int = ev.HORIZON) -> dict:
    """Fit the hazard's logistic regression on ``train`` and score its steps on ``check``.

    The rows and labels are those of ``lmcore train-hazard``
    (:func:`lmcore.analysis.hazard_training.labels`: a step is positive when a stall follows
    within ``horizon`` steps), the fit its regression (standardised features, L2, ``C``) on
    every row of ``train``; no calibration (a monotone map changes neither figure).

    Parameters
    ----------
    train, check : list of dict
        Episodes as :func:`collect_dev` returns them; every episode's ``features`` with the
        same number of columns.
    horizon : int

    Returns
    -------
    dict
        ``pr_area``: the average precision of the steps of ``check`` (the area under their
        precision-recall curve); ``recall_at_90``: the largest recall at a precision of at
        least 0.9 (0 if none); ``precision``, ``recall``: the curve; ``rows``, ``positives``
        of ``check``; ``coef``: the fitted coefficients (one per column).
    """
    from sklearn.linear_model import LogisticRegression
    from sklearn.metrics import average_precision_score, precision_recall_curve

    from lmcore.analysis.hazard_training import C, labels

    X, y, _ = labels(train, horizon)
    Xc, yc, _ = labels(check, horizon)
    if X.shape[1] != Xc.shape[1]:
        raise ValueError(f"train has {X.shape[1]} feature columns, check {Xc.shape[1]}")
    mean, scale = X.mean(axis=0), X.std(axis=0)
    scale[scale == 0] = 1.0
    lr = LogisticRegression(C=C, max_iter=2000, tol=1e-8)
    lr.fit((X - mean) / scale, y)
    p = lr.predict_proba((Xc - mean) / scale)[:, 1]
    precision, recall, _ = precision_recall_curve(yc, p)
    good = precision >= 0.9
    return {"pr_area": float(average_precision_score(yc, p)),
            "recall_at_90": float(recall[good].max()) if good.any() else 0.0,
            "precision": precision, "recall": recall, "rows": int(yc.size),
            "positives": int(yc.sum()), "coef": lr.coef_[0].copy()}
