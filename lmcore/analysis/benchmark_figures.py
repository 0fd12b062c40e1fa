"""The benchmark's figures, drawn from ``summary.json`` alone (``lmcore benchmark``, notebook 07).

Every function takes the summary's dictionary and returns a
:class:`matplotlib.figure.Figure` made without pyplot, :data:`WIDTH` inches wide: 830 px at
the 100 dpi the command saves with, so it fits the lab's 848 px output area.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

__all__ = ["WIDTH", "worlds_figure", "pr_figure", "headline_figure", "families_figure",
           "reliability_figure", "all_figures"]

#: Figure width in inches (830 px at 100 dpi).
WIDTH = 8.3


def _nan(v) -> float:
    return math.nan if v is None else float(v)


def _short(summary: dict, m: str) -> str:
    """A method's label short enough for a tick."""
    label = summary["methods"][m]["label"]
    return (label.replace("hypothesis ", "").replace("paper's ", "")
            .replace(" (trivial)", "*"))


def _order(summary: dict, names) -> list:
    """``names`` in the run's display order (``summary.json`` has its keys sorted)."""
    order = summary.get("order", [])
    return sorted(names, key=lambda m: order.index(m) if m in order else len(order))


def worlds_figure(summary: dict) -> Figure:
    """Each family's stall rate on both splits, with its Wilson 95 % interval, against the
    40-60 % the generator aims at and the 30-70 % outside which the command warns."""
    fig = Figure(figsize=(WIDTH, 2.8), layout="constrained")
    ax = fig.subplots()
    splits = summary["worlds"]["splits"]
    fams = [f for f in summary["config"]["families"] if f in splits["test"]]
    ax.axhspan(40, 60, color="0.9", zorder=0, label="aim: 40-60 %")
    for y in (30, 70):
        ax.axhline(y, color="0.6", lw=0.8, ls="--", zorder=0)
    for j, (split, colour) in enumerate((("dev", "#1f77b4"), ("test", "#d62728"))):
        x = np.arange(len(fams)) + (j - 0.5) * 0.3
        v = np.array([[_nan(a) * 100 for a in splits[split][f]["stall_rate"]] for f in fams])
        ax.errorbar(x, v[:, 0], yerr=[v[:, 0] - v[:, 1], v[:, 2] - v[:, 0]], fmt="o",
                    color=colour, capsize=3,
                    label=f"{split} split ({sum(splits[split][f]['episodes'] for f in fams)} "
                          f"episodes)")
    ax.set_xticks(range(len(fams)), fams)
    ax.set_ylim(0, 100)
    ax.set_ylabel("episodes that stall (%)")
    ax.set_title("How often each family of random worlds traps the robot", fontsize=10)
    ax.legend(fontsize=8, loc="upper left", ncols=3)
    return fig


def pr_figure(summary: dict) -> Figure:
    """Precision against recall on the test split, every method over its own threshold
    (the variant chosen on the development split), the tuned point filled and the default
    one open; trivial baselines dashed."""
    fig = Figure(figsize=(WIDTH, 4.4), layout="constrained")
    ax = fig.subplots()
    curves = summary["curves"].get("test", {})
    for m in _order(summary, curves):
        c = curves[m]
        meta = summary["methods"][m]
        r = np.array([_nan(x) for x in c["recall"]]) * 100
        p = np.array([_nan(x) for x in c["precision"]]) * 100
        ok = np.isfinite(r) & np.isfinite(p)
        auc = c["pr_auc"]
        ax.plot(r[ok], p[ok], ls="--" if meta["trivial"] else "-", color=meta["colour"],
                marker=".", ms=4, lw=1.2,
                label=f"{_short(summary, m)} (AP {auc:.2f})" if auc is not None
                else _short(summary, m))
        t = summary["test"]["tuned"].get(m)
        if t is not None:
            ax.plot(_nan(t["recall"]) * 100, _nan(t["precision"]) * 100, "o",
                    color=meta["colour"], ms=8, mec="k")
        d = summary["test"]["default"].get(m)
        if d is not None:
            ax.plot(_nan(d["recall"]) * 100, _nan(d["precision"]) * 100, "o", mfc="white",
                    color=meta["colour"], ms=8, mew=1.5)
    ax.axhline(90, color="0.6", lw=0.8, ls=":")
    ax.set_xlim(0, 100)
    ax.set_ylim(0, 102)
    ax.set_xlabel("recall: stalls announced 1 to H steps ahead (%)")
    ax.set_ylabel("precision (%)")
    ax.set_title("Held-out test split: filled = tuned on the development split, "
                 "open = default, * = trivial", fontsize=9)
    fig.legend(fontsize=7, loc="outside lower center", ncols=4)
    return fig


def headline_figure(summary: dict) -> Figure:
    """Precision, recall and median lead of every method on the test split at its tuned
    operating point, with the bootstrap 95 % intervals."""
    fig = Figure(figsize=(WIDTH, 3.3), layout="constrained")
    axes = fig.subplots(1, 3)
    tuned = summary["test"]["tuned"]
    names = _order(summary, tuned)
    for ax, key, title, scale in zip(axes, ("precision", "recall", "median_lead"),
                                     ("precision (%)", "recall (%)", "median lead (steps)"),
                                     (100, 100, 1)):
        for k, m in enumerate(names):
            v = _nan(tuned[m][key]) * scale
            ax.barh(k, v, color=summary["methods"][m]["colour"])
            iv = tuned[m].get("intervals", {}).get(key)
            if iv is not None and None not in iv and math.isfinite(v):
                lo, hi = iv[0] * scale, iv[1] * scale
                ax.errorbar(v, k, xerr=[[max(0.0, v - lo)], [max(0.0, hi - v)]], color="k",
                            capsize=3)
        ax.set_yticks(range(len(names)), [_short(summary, m) for m in names]
                      if ax is axes[0] else [""] * len(names), fontsize=7)
        ax.invert_yaxis()
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"Held-out test split ({summary['episodes']['test']} episodes), tuned "
                 f"operating points, 95 % bootstrap intervals", fontsize=9)
    return fig


def families_figure(summary: dict) -> Figure:
    """Recall per family on the test split: tuned on all families (bars) and tuned without
    the family (leave one family out, dots)."""
    fig = Figure(figsize=(WIDTH, 3.2), layout="constrained")
    ax = fig.subplots()
    fams = [f for f in summary["config"]["families"] if f in summary["families"]]
    names = _order(summary, summary["test"]["tuned"])
    width = 0.8 / max(1, len(names))
    for k, m in enumerate(names):
        x = np.arange(len(fams)) + (k - (len(names) - 1) / 2) * width
        colour = summary["methods"][m]["colour"]
        ax.bar(x, [_nan(summary["families"][f][m]["recall"]) * 100 for f in fams], width,
               color=colour, label=_short(summary, m))
        lofo = summary["leave_one_family_out"]
        ax.plot(x, [_nan(lofo[f].get(m, {}).get("recall")) * 100 for f in fams], "o",
                color="k", ms=2.5)
    ax.set_xticks(range(len(fams)), fams)
    ax.set_ylabel("recall (%)")
    ax.set_ylim(0, 100)
    ax.set_title("Recall per family (test split); dots: tuned without that family",
                 fontsize=9)
    fig.legend(fontsize=7, ncols=7, loc="outside lower center")
    return fig


def reliability_figure(summary: dict) -> Figure:
    """The reliability diagram over all steps of the test split (``calibration_steps``): for
    every method whose score is a probability, the mean probability of each bin against the
    fraction of its steps followed by a stall, with the bin's share of the steps below."""
    cal = summary.get("calibration_steps", {})
    fig = Figure(figsize=(WIDTH, 3.6), layout="constrained")
    ax, ax_n = fig.subplots(1, 2, width_ratios=(1.4, 1))
    ax.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls="--", label="calibrated")
    for m in _order(summary, cal):
        rows = cal[m]["bins"]
        x = [_nan(r["mean_probability"]) for r in rows]
        y = [_nan(r["stall_fraction"]) for r in rows]
        colour = summary["methods"].get(m, {}).get("colour", "0.3")
        ax.plot(x, y, "o-", color=colour, ms=4,
                label=f"{_short(summary, m)} (ECE {_nan(cal[m]['ece']):.3f})")
        n = np.array([r["n"] for r in rows], dtype=float)
        ax_n.plot([(r["lo"] + r["hi"]) / 2 for r in rows], n / max(n.sum(), 1.0), "o-",
                  color=colour, ms=3)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("probability of a stall to come (bin mean)")
    ax.set_ylabel("fraction of the steps followed by a stall")
    ax.set_title("Calibration over every step of the test split", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    ax_n.set_yscale("log")
    ax_n.set_xlabel("probability bin")
    ax_n.set_ylabel("share of the steps")
    ax_n.set_title("Where the steps are", fontsize=10)
    return fig


def all_figures(summary: dict) -> dict:
    """Every figure of a run, by file name."""
    figs = {"worlds.png": worlds_figure(summary)}
    if summary["test"]["tuned"]:
        figs.update({"pr_curves.png": pr_figure(summary),
                     "headline.png": headline_figure(summary),
                     "families.png": families_figure(summary)})
    if summary.get("calibration_steps"):
        figs["reliability.png"] = reliability_figure(summary)
    return figs
