"""Write notebooks/07-how-often-does-it-work.ipynb (its cells, unexecuted).

The notebook's text is kept here so it can be read and changed as code; ``bash run.sh
refresh`` (scripts/refresh_notebooks.py) then executes and normalises it. Every number the
notebook states is printed by a code cell from ``data/results/``; the markdown holds no
figure of the run.
"""

from __future__ import annotations

from pathlib import Path

import nbformat

from notebook_file import write_notebook

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "notebooks" / "07-how-often-does-it-work.ipynb"

md = nbformat.v4.new_markdown_cell
code = nbformat.v4.new_code_cell

CELLS = [
    md("""# 07 · How often does it work? Every predictor on held-out random worlds

The paper shows two hand-made cases, and notebook 05 reproduces them. This notebook asks the
question a careful reader asks next: **on worlds nobody chose, does each predictor announce
the trap before the robot is stuck, more often than a trivial rule would?**

A benchmark can only answer that if it could also say "no". So this one is built to be
hard to fool:

- **Worlds that are half traps.** Each family of random worlds (a wall, a gap, a U-trap,
  clutter, a mixture, an office map) is drawn so that about half of its episodes stall; the
  first table below shows how close each family came. On worlds that nearly always stall,
  any alarm is "precise".
- **Prediction, not detection.** A hit is an alarm 1 to H steps *before* the stall (H = 30
  by default). An alarm on the stall step itself is reported apart, "at the stall", and
  counts as a miss. Stalls in the first 10 steps are left out: nothing could have seen them
  coming.
- **Every method tuned alike, on a development split.** Each method has a per-step score
  whose threshold is its alarm (the DBF's belief; Method II's horizon over the sensor range;
  Method I's widest gap), and its free parameters are chosen on development worlds (seed 1)
  by one rule: the highest recall among the operating points with precision >= 0.9.
- **One held-out test.** The test worlds (seed 2028, written in the README before the run)
  are used for nothing but the table, evaluated once with the tuned parameters, and once
  with the defaults.
- **Trivial baselines** a real predictor must beat: alarm at step k, alarm once a fraction
  of the rays return a hit, and alarm once `|F_tot| / |F_att|` falls below a value.

Everything here is read from the files one command wrote into `data/results/`
(`bash run.sh results`: the learned hazard fitted on the development split, then the
benchmark, about 25 minutes on two cores; see `docs/benchmark.md`). The two predictors of
ours in the table, the look-ahead and the learned hazard, are the subject of notebook 08."""),
    code("""%matplotlib inline
import json

import numpy as np
from IPython.display import display

from lmcore.analysis import benchmark_figures as bf
from lmcore.analysis.benchmark import (RunConfig, format_table, read_rows, run_task,
                                       stall_rate_interval)
from lmcore.analysis.evaluation import HORIZON, MIN_STALL_STEP
from lmcore.scenarios.scenario import data_dir

results = data_dir() / "results"
summary = json.loads((results / "summary.json").read_text())
tuning = json.loads((results / "tuning.json").read_text())
config = RunConfig.from_json(summary["config"])
rows = read_rows(results / "episodes.csv.gz")
labels = {m: s["label"] for m, s in summary["methods"].items()}
order = summary["order"]  # the methods in display order (summary.json sorts its keys)
print(f"{summary['episodes']['dev']} development episodes (seed {config.dev_seed}), "
      f"{summary['episodes']['test']} test episodes (seed {config.seed}), "
      f"{summary['episodes']['errors']} errors; H = {config.horizon} steps")"""),
    md("""## The worlds: how often does each family trap the robot?

The stall rate of each family on both splits, with its 95 % interval (Wilson). The
generator aims at 40-60 %; the command warns when a family's interval lies wholly outside
30-70 %."""),
    code("""splits = summary["worlds"]["splits"]
print(f"{'family':8s} " + "  ".join(f"{s + ' stall % [95 % interval]':>30s}" for s in splits)
      + "   stalls before step 10 (test)")
for fam in config.families:
    cells = []
    for s in splits:
        v = splits[s][fam]
        r = v["stall_rate"]
        cells.append(f"{100 * r[0]:9.1f} [{100 * r[1]:.1f}, {100 * r[2]:.1f}] of {v['episodes']:5d}")
    print(f"{fam:8s} " + "  ".join(f"{c:>30s}" for c in cells)
          + f"   {splits['test'][fam]['early_stalls']}")
print("warnings:", summary["worlds"]["warnings"] or "none")"""),
    code("""display(bf.worlds_figure(summary))"""),
    md("""## The held-out table

As `lmcore benchmark` printed it. Each method's first row is its operating point chosen on
the development split (its parameters in the second column), the rows marked "(default)" the
project's default parameters. Brackets: 95 % bootstrap intervals (1,000 resamples of the
test episodes within each family, the same resamples for every method). Balanced precision
is the precision each method would have if half of the episodes stalled. PR AUC is the
average precision over the method's whole threshold grid on the test split."""),
    code("""print(format_table(summary))"""),
    code("""display(bf.headline_figure(summary))"""),
    md("""## Precision-recall curves

Every method over its own threshold, on the test split (the variant chosen on the
development split). The filled dot is the tuned operating point, the open one the default.
A curve above and to the right of another is better at every threshold."""),
    code("""display(bf.pr_figure(summary))
for m in order:
    c = summary["curves"]["test"][m]
    dev_auc = summary["curves"]["dev"][m]["pr_auc"]
    print(f"{labels[m]:32s} average precision: development {dev_auc:.3f}, test {c['pr_auc']:.3f}")"""),
    md("""## Does a real predictor beat the trivial baselines?

The rule: a method beats a baseline when its recall is higher with the 95 % interval of the
paired difference above zero, at a precision at least the baseline's. The sentences below
are printed from the data."""),
    code("""t = summary["test"]["tuned"]
for m in [m for m in order if m in summary["verdict"]]:
    v = summary["verdict"][m]
    print(f"{labels[m]}: precision {100 * t[m]['precision']:.1f} %, recall {100 * t[m]['recall']:.1f} %")
    for b in v["beats"] + v["does_not_beat"]:
        d = summary["differences"].get(f"{m} - {b}")
        est, lo, hi = d["all"]["recall"]
        lead, llo, lhi = d["all"]["median_lead"]
        word = "beats" if b in v["beats"] else "does not beat"
        print(f"  {word} {labels[b]} (precision {100 * t[b]['precision']:.1f} %): "
              f"recall difference {100 * est:+.1f} points [{100 * lo:+.1f}, {100 * hi:+.1f}], "
              f"median lead difference {lead:+.0f} steps [{llo:+.0f}, {lhi:+.0f}]")"""),
    md("""## How far ahead?

A hit may come 1 to 30 steps before the stall. An alarm one step ahead is barely more than a
detection; the robot needs room to act on it (notebook 09's question). So beside the recall,
the fraction of stalls announced at least 10 steps (1 m at the bundled step) ahead, and the
median lead, at the tuned and at the default operating points:"""),
    code("""print(f"{'method':40s} {'recall %':>9s} {'>= 10 ahead %':>14s} {'median lead':>12s}")
for which in ("tuned", "default"):
    for m in [m for m in order if m in summary["test"][which]]:
        v = summary["test"][which][m]
        name = labels[m] + ("" if which == "tuned" else " (default)")
        lead = "n/a" if v["median_lead"] is None else f"{v['median_lead']:.0f}"
        print(f"{name:40s} {100 * v['recall']:9.1f} {100 * v['recall_lead_10']:14.1f} {lead:>12s}")
best = max((m for m in order if m in t), key=lambda m: t[m]["recall_lead_10"])
print(f"most stalls announced >= 10 steps ahead at its tuned point: {labels[best]} "
      f"({100 * t[best]['recall_lead_10']:.1f} %)")"""),
    md("""## Per family, and tuned without the family

Recall per family on the test split at the tuned operating points (bars), and with every
choice made on the development split *without* that family (leave one family out, dots): a
method whose dot falls far below its bar was tuned to the family it is tested on."""),
    code("""fams = summary["families"]
lofo = summary["leave_one_family_out"]
print(f"{'family':8s} " + " ".join(f"{m[:11]:>11s}" for m in order))
for fam in config.families:
    print(f"{fam:8s} " + " ".join(
        "        n/a" if fams[fam][m]['recall'] is None else
        f"{100 * fams[fam][m]['recall']:5.1f}/{100 * (lofo[fam][m]['recall'] or 0):5.1f}"
        for m in order))
print("(recall %: tuned on all families / tuned without this family)")"""),
    code("""display(bf.families_figure(summary))"""),
    md("""## Held-out sensors and gains

Tuned without the longest sensor range and without each family's largest repulsive gain,
then tested on the episodes that have either: do the choices travel to a sensor and a gain
they never saw?"""),
    code("""h = summary["held_out_cells"]
print(f"held out: sensor range {h['sensor_range']:g} m and each family's largest eta; "
      f"{h['test_episodes']} test episodes")
for m in order:
    v, full = h["methods"][m], t[m]
    prec = "n/a" if v["precision"] is None else f"{100 * v['precision']:.1f} %"
    print(f"  {labels[m]:32s} recall {100 * (v['recall'] or 0):5.1f} % (tuned on all: "
          f"{100 * (full['recall'] or 0):5.1f} %), precision {prec}")"""),
    md("""## Where does the DBF say the trap is?

The DBF also predicts *where* the robot will stall (`X_lm`, where the ray along the
robot's motion meets the obstacle). Its error against where the robot did stall, over the
hits on the test split:"""),
    code("""for m in [m for m in order if m in summary["location"]]:
    loc = summary["location"][m]
    if loc["n"]:
        print(f"{labels[m]}: {loc['n']} hits, X_lm error median {loc['median_m']:.2f} m "
              f"(quartiles {loc['q1_m']:.2f}-{loc['q3_m']:.2f} m)")"""),
    md("""## The numbers come from the worlds

Every row of `episodes.csv.gz` is one episode, and any of them can be simulated again from
its seed. The first test episodes of every family, re-run here, give the file's rows exactly
(outcome, stall step, and every method's threshold crossings)."""),
    code("""test_rows = [r for r in rows if r["split"] == "test"][:6]
for r in test_rows:
    again = run_task(config.task(int(r["episode"])), config)
    same = all(str("" if again.get(k) is None else again[k]) == r[k] for k in r)
    print(f"episode {r['episode']} ({r['family']}, seed {r['seed']}): {r['outcome']}, "
          f"same row: {same}")
    assert same"""),
    md("""## What this says about the paper's question

Printed from the summary, so that it stays true if the run changes:"""),
    code("""real = [m for m in order if m in summary["verdict"]]
trivial = [m for m in order if summary["methods"][m]["trivial"]]
best_real = max(real, key=lambda m: t[m]["recall"])
best_trivial = max(trivial, key=lambda m: t[m]["recall"])
winners = [m for m in real if not summary["verdict"][m]["does_not_beat"]]
print(f"On {summary['episodes']['test']} held-out worlds, tuned on others by one rule:")
print(f"- the real predictor announcing the most stalls 1 to {config.horizon} steps ahead is "
      f"{labels[best_real]}: {100 * t[best_real]['recall']:.1f} % at precision "
      f"{100 * t[best_real]['precision']:.1f} %, median lead {t[best_real]['median_lead']:.0f} steps;")
print(f"- the best trivial baseline is {labels[best_trivial]}: {100 * t[best_trivial]['recall']:.1f} % "
      f"at precision {100 * t[best_trivial]['precision']:.1f} %, median lead "
      f"{t[best_trivial]['median_lead']:.0f} steps;")
print("- a real predictor that beats every trivial baseline: "
      + (", ".join(labels[m] for m in winners) if winners else "none."))"""),
    md("""## Exercises

Each needs only the notebook's own data (`summary`, `tuning`, `rows`), no new run.

1. **Another rule.** `tuning["methods"]["dbf"]` holds the DBF's choice on the development
   split and the rule's `reason`: no `gamma` gave it a precision of 0.9. Pick instead the
   `gamma` with the highest recall at a precision of at least 0.7 on the development split,
   from `summary["curves"]["dev"]["dbf"]` (`values`, `precision`, `recall`), and read its test
   figures at the same index of `summary["curves"]["test"]["dbf"]`. What does the looser rule
   buy in recall on the test split, and what does it cost in precision?
2. **Base rate.** Imagine a predictor that fires 5 steps before every stall and at some step
   of every episode that does not stall. From the test split's stall rates
   (`summary["worlds"]["splits"]["test"]`), what would its precision be in each family? Its
   recall and false-alarm rate are both 1: what is its balanced precision, and why is that the
   fairer number to compare across families?
3. **Detection or prediction?** From `summary["test"]["default"]`, count each method's alarms
   "at the stall" (`at_stall`) at its default parameters. What would its recall be if they
   counted as hits (`(hit + at_stall) / n_positive`)? Which method gains the most?"""),
]


def main() -> None:
    write_notebook(CELLS, OUT, ROOT)


if __name__ == "__main__":
    main()
