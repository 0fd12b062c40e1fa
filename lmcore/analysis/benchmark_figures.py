"""The benchmark's figures, drawn from ``summary.json`` alone (``lmcore benchmark``, notebook 07).

Every function takes the summary's dictionary and returns a
:class:`matplotlib.figure.Figure` made without pyplot, 9.5 in wide: 950 px at the 100 dpi
the command saves with, so it fits JupyterLab's ~960 px output area.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from lmcore.analysis import methods as scored

__all__ = ["WIDTH", "headline_figure", "gamma_figure", "calibration_figure",
           "sensitivity_figure", "cases_figure", "cases_gamma_figure", "outcomes_figure", "all_figures"]

#: Figure width in inches (950 px at 100 dpi).
WIDTH = 9.5


def _labels() -> dict:
    """Each method's label for a figure: the benchmark's (:func:`lmcore.analysis.methods.methods`),
    with "hypothesis " dropped to fit a tick."""
    return {m: label.replace("hypothesis ", "").replace("paper's ", "")
            for m, label in scored.methods().items()}


def _nan(v):
    return math.nan if v is None else v


def headline_figure(summary: dict) -> Figure:
    """Precision, recall and median lead per method, with their bootstrap 95 % intervals."""
    fig = Figure(figsize=(WIDTH, 3.4), layout="constrained")
    axes = fig.subplots(1, 3)
    methods = list(summary["methods"])
    for ax, key, title, scale in zip(axes, ("precision", "recall", "lead_median"),
                                     ("precision (%)", "recall (%)", "median lead (steps)"),
                                     (100, 100, 1)):
        for k, m in enumerate(methods):
            v, lo, hi = (_nan(x) * scale for x in summary["methods"][m][key])
            ax.bar(k, v, color=scored.method_colours()[m])
            if math.isfinite(lo) and math.isfinite(hi):
                ax.errorbar(k, v, yerr=[[v - lo], [hi - v]], color="k", capsize=4)
        ax.set_xticks(range(len(methods)), [_labels()[m] for m in methods], rotation=25,
                      ha="right", fontsize=8)
        ax.set_title(title, fontsize=10)
    n = summary["episodes"]["random"]
    fig.suptitle(f"{n} random episodes: first alarm of each method, 95 % bootstrap intervals",
                 fontsize=10)
    return fig


def gamma_figure(summary: dict) -> Figure:
    """Precision, recall and median lead of both Bayesian predictors against ``gamma``."""
    fig = Figure(figsize=(WIDTH, 3.2), layout="constrained")
    axes = fig.subplots(1, 3)
    gamma = summary["config"]["gamma"]
    for m, curve in summary["gamma_curves"].items():
        g = [c["gamma"] for c in curve]
        for ax, key in zip(axes, ("precision", "recall", "lead_median")):
            ax.plot(g, [_nan(c[key]) for c in curve], "o-", ms=3, color=scored.method_colours()[m],
                    label=_labels()[m])
    for ax, title in zip(axes, ("precision", "recall", "median lead (steps)")):
        ax.axvline(gamma, color="0.5", ls=":", lw=1)
        ax.set_xlabel("gamma")
        ax.set_title(title, fontsize=10)
    axes[0].legend(fontsize=8)
    return fig


def calibration_figure(summary: dict) -> Figure:
    """Reliability diagrams: the belief at the alarm and the peak belief of each episode."""
    fig = Figure(figsize=(WIDTH, 3.6), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, key, title in zip(axes, ("at_alarm", "at_peak"),
                              ("belief at the alarm", "peak belief of the episode")):
        ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--")
        for m, cal in summary["calibration"].items():
            bins = [b for b in cal[key]["bins"] if b["n"]]
            ece = cal[key]["ece"]
            ax.plot([b["mean_belief"] for b in bins], [b["stall_fraction"] for b in bins],
                    "o-", color=scored.method_colours()[m],
                    label=f"{_labels()[m]}: ECE {'n/a' if ece is None else f'{ece:.2f}'}, "
                          f"n={cal[key]['n']}")
        ax.set_xlim(0, 1)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("belief (bin mean)")
        ax.set_ylabel(f"stall within H={summary['config']['horizon']} steps")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7, loc="lower right")
    return fig


def _heat(ax, values, xlabels, ylabels, fmt, vmin=None, vmax=None, cmap="viridis"):
    a = np.array([[_nan(v) for v in row] for row in values], dtype=float)
    im = ax.imshow(a, origin="lower", cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto")
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            v = a[i, j]
            if math.isfinite(v):  # black on light cells, white on dark ones
                r, g, b, _ = im.cmap(im.norm(v))
                color = "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w"
            else:
                color = "k"
            ax.text(j, i, fmt(v) if math.isfinite(v) else "-", ha="center", va="center",
                    fontsize=7, color=color)
    ax.set_xticks(range(len(xlabels)), xlabels, fontsize=7)
    ax.set_yticks(range(len(ylabels)), ylabels, fontsize=7)
    return im


def sensitivity_figure(summary: dict, method: str = "dbf", key: str = "recall") -> Figure:
    """Per family: the Bayesian predictor's recall (or median lead, ``key="lead_median"``)
    over sensor range x ``eta`` (heat maps), and its recall per family against ``gamma``."""
    sens = summary["sensitivity"]
    fams = list(sens["families"])
    fig = Figure(figsize=(WIDTH, 5.6), layout="constrained")
    axes = fig.subplots(2, 4).ravel()
    etas = [f"{e:g}" for e in sens["etas"]]
    ranges = [f"{r:g}" for r in sens["ranges"]]
    for ax, fam in zip(axes, fams):
        if key == "recall":
            _heat(ax, sens["families"][fam][method]["recall"], etas, ranges,
                  lambda v: f"{100 * v:.0f}", 0, 1)
            ax.set_title(f"{fam}: recall %", fontsize=9)
        else:
            _heat(ax, sens["families"][fam][method][key], etas, ranges, lambda v: f"{v:.0f}",
                  0, 20, "magma")
            ax.set_title(f"{fam}: median lead of hits", fontsize=9)
        ax.set_xlabel("eta" + (" (x 0.01)" if fam == "office" else ""), fontsize=8)
        ax.set_ylabel("range (m)", fontsize=8)
    ax = axes[len(fams)]
    rec = [sens["dbf_recall_by_gamma"][f] for f in fams]
    gammas = sens["gammas"]
    keep = [k for k, g in enumerate(gammas) if k % 3 == 2 or g >= 0.95]
    _heat(ax, [[row[k] for k in keep] for row in rec], [f"{gammas[k]:g}" for k in keep], fams,
          lambda v: f"{100 * v:.0f}", 0, 1)
    ax.set_title("DBF recall % by gamma", fontsize=9)
    ax.set_xlabel("gamma", fontsize=8)
    for ax in axes[len(fams) + 1:]:
        ax.set_axis_off()
    what = ("share of stalls caught within H steps" if key == "recall"
            else "median lead (steps) of the alarms that came within H steps")
    fig.suptitle(f"{_labels()[method]}: {what}", fontsize=10)
    return fig


def cases_gamma_figure(summary: dict) -> Figure:
    """The paper's cases: the Bayesian lead (our life) over sensor range x ``gamma``, at each
    case's own ``eta`` of the grid closest to the bundled scenario's (50)."""
    sens = summary["sensitivity"]
    cases = list(sens["cases"])
    fig = Figure(figsize=(WIDTH, 3.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, max(1, len(cases))))
    gammas = sens["gammas"]
    j = sens["case_etas"].index(50.0) if 50.0 in sens["case_etas"] else 0
    keep = [k for k, g in enumerate(gammas) if k % 2 == 1 or g >= 0.95]
    for ax, case in zip(axes, cases):
        lead = sens["cases"][case]["dbf_lead_by_gamma"]  # [gamma][range][eta]
        grid = [[lead[k][i][j] for k in keep] for i in range(len(sens["case_ranges"]))]
        _heat(ax, grid, [f"{gammas[k]:g}" for k in keep],
              [f"{r:g}" for r in sens["case_ranges"]], lambda v: f"{v:.0f}", 0, 40, "magma")
        ax.set_title(f"{case}: DBF lead (steps) at eta = {sens['case_etas'][j]:g}", fontsize=9)
        ax.set_xlabel("gamma", fontsize=8)
        ax.set_ylabel("range (m)", fontsize=8)
    return fig


def cases_figure(summary: dict) -> Figure:
    """The paper's wall and hallway over sensor range x ``eta``: each method's lead (steps
    before the stall; '-' = no alarm before it) and the stall step."""
    sens = summary["sensitivity"]
    cases = list(sens["cases"])
    methods = [m for m in scored.methods() if all(m in sens["cases"][c] for c in cases)]
    fig = Figure(figsize=(WIDTH, 2.5 * max(1, len(cases))), layout="constrained")
    axes = np.atleast_2d(fig.subplots(max(1, len(cases)), len(methods) + 1))
    etas = [f"{e:g}" for e in sens["case_etas"]]
    ranges = [f"{r:g}" for r in sens["case_ranges"]]
    for row, case in zip(axes, cases):
        t = sens["cases"][case]
        for ax, m in zip(row, methods):
            _heat(ax, t[m]["lead"], etas, ranges, lambda v: f"{v:.0f}", 0, 100, "magma")
            ax.set_title(f"{case}: {_labels()[m]}", fontsize=8)
            ax.set_xlabel("eta", fontsize=7)
            ax.set_ylabel("range (m)", fontsize=7)
        _heat(row[-1], t["dbf"]["stuck_step"], etas, ranges, lambda v: f"{v:.0f}", None, None,
              "Greys")
        row[-1].set_title(f"{case}: stall step", fontsize=8)
    return fig


def outcomes_figure(summary: dict) -> Figure:
    """Outcome mix per family, and per family and method the share of each class."""
    fams = summary["families"]
    fig = Figure(figsize=(WIDTH, 3.4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    names = list(fams)
    outcomes = sorted({o for f in fams.values() for o in f["outcomes"]})
    bottom = np.zeros(len(names))
    for o in outcomes:
        v = np.array([fams[f]["outcomes"].get(o, 0) / max(1, fams[f]["episodes"])
                      for f in names])
        ax1.bar(range(len(names)), v, bottom=bottom, label=o)
        bottom += v
    ax1.set_xticks(range(len(names)), names, rotation=25, fontsize=8)
    ax1.set_title("outcome per family", fontsize=10)
    ax1.legend(fontsize=7)
    width = 0.2
    for k, m in enumerate(scored.methods()):
        rec = [_nan(fams[f]["methods"][m]["recall"]) if fams[f]["methods"] else math.nan
               for f in names]
        ax2.bar(np.arange(len(names)) + (k - 1.5) * width, rec, width, color=scored.method_colours()[m],
                label=_labels()[m])
    ax2.set_xticks(range(len(names)), names, rotation=25, fontsize=8)
    ax2.set_title("recall per family", fontsize=10)
    ax2.legend(fontsize=7)
    return fig


def all_figures(summary: dict) -> dict:
    """Every figure of a run, by file name."""
    figs = {"headline.png": headline_figure(summary), "gamma_curves.png": gamma_figure(summary),
            "calibration.png": calibration_figure(summary),
            "sensitivity_families.png": sensitivity_figure(summary),
            "sensitivity_families_lead.png": sensitivity_figure(summary, key="lead_median"),
            "outcomes.png": outcomes_figure(summary)}
    if summary["sensitivity"]["cases"]:
        figs["sensitivity_cases.png"] = cases_figure(summary)
        figs["sensitivity_cases_gamma.png"] = cases_gamma_figure(summary)
    return figs
