"""Write notebooks/08-a-predictor-of-ours.ipynb (its cells, unexecuted).

The notebook's text is kept here so it can be read and changed as code; ``bash run.sh
refresh`` (scripts/refresh_notebooks.py) then executes and normalises it. Every number the
notebook states is printed by a code cell: the failure counts from development episodes
simulated in the notebook (seed 1, never the test seed), the comparison from
``data/results/summary.json``; the markdown holds no figure of a run.

    python scripts/make_notebook08.py                    # reads data/results/
    python scripts/make_notebook08.py --results DIR      # a benchmark of your own (development)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import nbformat

from notebook_file import write_notebook

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "notebooks" / "08-a-predictor-of-ours.ipynb"

md = nbformat.v4.new_markdown_cell
code = nbformat.v4.new_code_cell


def cells(results: str | None) -> list:
    """The notebook's cells; ``results`` a folder other than the bundled ``data/results/``."""
    where = ('data_dir() / "results"' if results is None else f"Path({str(results)!r})")
    return [
        md("""# 08 · A predictor of ours: seeing the trap by imagining the next steps

Notebook 07 ended with an uncomfortable result: on random worlds the paper's filter announces
only some of the stalls in time, and a trivial rule on the forces does about as well. This
notebook asks **why**, and builds two predictors of our own from the answer:

1. **Why the filter misses.** Each stall the DBF does not announce is put in one class: no
   hypothesis ever started, the hypothesis was dropped, the robot stalled before the predicted
   minimum, or the belief collapsed to 0. The counts come from development episodes simulated
   here (seed 1; the held-out test worlds are never simulated in this notebook).
2. **The look-ahead.** The robot imagines its own next `K` steps with its own controller on
   what it has seen so far, and watches the imagined path for a stall.
3. **The learned hazard.** A logistic regression on cues of all the methods (the look-ahead's
   among them), calibrated to a probability.
4. **The held-out comparison**, read from the benchmark's files, with intervals.
5. **Where ours still fails**, counted like the DBF's failures in part 1."""),
        code(f"""%matplotlib inline
import json
from pathlib import Path

from IPython.display import display

from lmcore.analysis.benchmark import DEV_SEED
from lmcore.analysis.evaluation import HORIZON
from lmcore.labs import ours
from lmcore.predictors.hazard import load_model
from lmcore.scenarios.scenario import data_dir

results = {where}
summary = json.loads((results / "summary.json").read_text())
labels = {{m: s["label"] for m, s in summary["methods"].items()}}
print(f"benchmark: {{summary['episodes']['dev']}} development and {{summary['episodes']['test']}} "
      f"test episodes; H = {{HORIZON}} steps; this notebook simulates development seed {{DEV_SEED}}")"""),
        md(r"""## 1 · Why the paper's filter misses

The DBF (notebook 04) announces a trap in a chain of steps, and each step can break:

* **Trigger.** A hypothesis starts only when $F_{att}$ and $-F_{rep}$ are nearly parallel:
  $\angle(F_{att}, -F_{rep}) \le$ `parallel_tol_deg` (2°). Then $X_{lm}$ is sought along
  $u = F_{tot}/|F_{tot}|$ where the force along $u$ changes sign.
* **Life.** Our default life drops the hypothesis when the angle grows beyond twice the
  tolerance (the *parallel recheck*) or once the robot is past $X_{lm}$; the paper's literal
  Algorithm 1 keeps its first hypothesis to the end.
* **Belief.** $bel_{LM}(t) \propto a_t\, L_t\, bel_{LM}(t-1)$ with $a_t$ the fraction of rays
  that return and $L_t$ the fraction of the area of interest (up to $X_{lm}$) seen so far.
  The alarm is $bel_{LM} \ge \gamma$ (0.85, the paper's).

So a stall can be missed because **(i)** no hypothesis ever starts (the angle never comes
within 2°; or, rarer, it does but the force along $u$ has no root); **(ii)** the hypothesis
is dropped by the parallel recheck before the stall; **(iii)** the robot stalls short of
$X_{lm}$, so $L_t$ never fills; **(iv)** in the literal mode, one step with $a_t = 0$ makes
$bel_{LM} = 0$ exactly, and Bayes' rule multiplies 0 forever. A stall that is none of these
had a live hypothesis whose belief stayed below $\gamma$.

The stalled development episodes, by class, for both lives of the filter:"""),
        code("""devs = ours.run_dev_episodes(ours.DEV_EPISODES, dev_seed=DEV_SEED)
classes = {}
for which in ("dbf", "dbf_literal"):
    classes[which] = [ours.dbf_failure(d.episode.predictors[which], d.stuck,
                                       d.episode.final_position, d.scenario.apf.step)
                      for d in devs]
stalled = sum(c is not None for c in classes["dbf"])
print(f"{len(devs)} development episodes (seed {DEV_SEED}), {stalled} stall at step 10 or later")
print(ours.format_counts({"our life": ours.count_classes(classes["dbf"], ours.DBF_CLASSES),
                          "literal life": ours.count_classes(classes["dbf_literal"], ours.DBF_CLASSES)}))
collapsed = [d for d in devs if any(r.active and r.bel_lm == 0.0
                                    for r in d.episode.predictors["dbf_literal"].records)]
print(f"the literal belief reached exactly 0 in {len(collapsed)} episodes; "
      f"{sum(d.stuck >= 0 for d in collapsed)} of them stalled")
for which, life in (("dbf", "our life"), ("dbf_literal", "literal life")):
    counts = ours.count_classes(classes[which], ours.DBF_CLASSES)
    worst = max((c for c in counts if c != "hit"), key=counts.get)
    print(f"{life}: the largest class of a stall not announced in time is {worst} "
          f"({counts[worst]} of {stalled - counts['hit']})")"""),
        md("""Class (i) is the trigger asking too much: it wants the robot on the line where the
pull and the push cancel, and a robot that approaches a trap a little off that line stalls
against the wall at an angle and never fires. Class (iv), in these worlds, struck episodes
that went on to the goal (the count of those that stalled is printed above): there a collapse
silences the filter where silence is right. One episode of each class: the path and where it stalled (left; the dashed
lines and crosses are the last hypotheses, their $X_{lm}$), and the belief with the angle
between the forces (right, grey; the dotted grey line is the 2° tolerance)."""),
        code("""def example(which, name):
    for d, c in zip(devs, classes[which]):
        if c == name:
            return d
    return None

shown = [("dbf", "(i) never parallel"), ("dbf", "(ii) dropped: parallel recheck"),
         ("dbf", "(iii) stalled before X_lm"), ("dbf_literal", "(iv) belief collapsed to 0")]
for which, name in shown:
    d = example(which, name)
    if d is None and name.startswith("(iv)") and collapsed:
        d = collapsed[0]
        name = "(iv) belief collapsed to 0 (an episode that did not stall)"
    if d is None:
        print(f"{name}: no episode of this class among the {len(devs)}")
        continue
    print(f"{name}: episode {d.task.index} ({d.task.family}), "
          + ("no stall" if d.stuck < 0 else f"stalled at step {d.stuck}"))
    display(ours.draw_failure(d, which, title=f"{name}, {which}"))"""),
        md(r"""## 2 · The look-ahead: imagine the next K steps

The filter's trouble is that it reads *one* cue (the forces parallel now) and then waits for
the sensor to fill an area. But the robot knows more than that: it knows its own controller.
If it drove on with what it has seen, where would it go? That question can be answered at
every step, by simulating the robot in its head.

At step $t$ the robot has a **memory** $M_t$ of the obstacle points its LiDAR returned so far
(one per 0.1 m cell); what it has not seen is free. From its real pose $\hat X_0 = X(t)$ it
rolls its own field forward,

$$\hat F_{tot}(\hat X_k) = \xi (X_g - \hat X_k) + \sum_{p \in M_t,\ d < \rho_0} w(d)\,
\eta \Big(\frac{1}{d} - \frac{1}{\rho_0}\Big) \frac{1}{d^2}\, \frac{\hat X_k - p}{d},
\qquad \hat X_{k+1} = \hat X_k + \Delta \frac{\hat F_{tot}}{|\hat F_{tot}|},$$

with $d = |\hat X_k - p|$ and $w(d) = n_p d_p / d$ the number of rays that would hit $p$'s cell
from a distance $d$: the latest scan that hit the cell did so with $n_p$ rays from a distance
$d_p$, so the cell spans $n_p d_p\, \delta\theta$ across the line of sight ($\delta\theta$ the
angle between rays). At the pose of that scan this is the real ray sum again. On the imagined path it applies the simulator's own stuck rule (the force
reverses, or the net motion over the last $W$ steps is too small). An imagined stall at step
$k \le K$ gives

$$\text{score}(t) = 1 - \frac{k - 1}{K}, \qquad 0 \text{ when there is none};$$

the alarm is $\text{score} \ge 0.71$, an imagined stall within 30 steps at $K = 100$.

Here it is on the bundled U-trap, at four steps: what it has seen (red), its real path, the
imagined path (orange, dashed) and the imagined stall (cross)."""),
        code("""from dataclasses import replace

from lmcore.labs.ours import lookahead_figure, score_figure
from lmcore.method.simulator import simulate
from lmcore.predictors.lookahead import LookaheadParams, LookaheadPredictor
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario

u_trap = load_scenario(bundled_scenarios()["u_trap"])
runs, scenes = {}, {}
for label, sc in (("8 m sensor", u_trap),
                  ("5 m sensor", u_trap.with_changes(lidar=replace(u_trap.lidar, range=5.0)))):
    look = LookaheadPredictor(LookaheadParams(), keep_areas=True)
    runs[label] = simulate(sc.grid, sc.start, sc.goal, apf=sc.apf, lidar=sc.lidar,
                           predictors={"lookahead": look}, max_steps=sc.max_steps,
                           stuck=sc.stuck, vehicle=sc.vehicle)
    scenes[label] = sc
    ep = runs[label]
    first = next(r.t for r in look.records if r.steps_ahead is not None)
    alarm = look.alarm.step if look.alarm else None
    print(f"{label}: stuck at step {ep.stuck_step}; first imagined stall at step {first} "
          f"({look.records[first].steps_ahead} steps ahead); alarm at step {alarm}"
          + ("" if alarm is None else f", {ep.stuck_step - alarm} steps before the stall"))"""),
        code("""def four_steps(label):
    ep, look = runs[label], runs[label].predictors["lookahead"]
    first = next(r.t for r in look.records if r.steps_ahead is not None)
    return [first - 20, first, look.alarm.step, ep.stuck_step - 5]

display(lookahead_figure(scenes["8 m sensor"], runs["8 m sensor"], four_steps("8 m sensor")))"""),
        md("""The same with a 5 m sensor, at its own four steps (20 steps before the first imagined
stall, the first, the alarm, 5 steps before the stall):"""),
        code("""display(lookahead_figure(scenes["5 m sensor"], runs["5 m sensor"], four_steps("5 m sensor")))"""),
        md("""Before the back wall is seen, the imagined robot drives on towards the goal straight
through it (nothing seen there: score 0). Once the back wall has been seen, the imagined
path runs into the U and stops: first far ahead (a low score), then nearer and nearer as the
real robot follows. With a 5 m sensor the back wall is
seen later, so the first imagined stall and the alarm come later too. The score against the
stall step:"""),
        code("""display(score_figure(runs, LookaheadParams().threshold))"""),
        md(r"""The look-ahead is only as good as its memory: a wall it has not seen cannot stop
the imagined robot, and its imagined force leaves out occlusion, and weighs a cell by the
angle its latest scan met it at (`lmcore/predictors/lookahead.py` says how much). It predicts *where* too: the
imagined stall point.

## 3 · The learned hazard

Each method so far reads one cue. The **hazard** reads them all, as causal features of the
current step (computed from the scans and poses so far, never the map), and combines them
with a logistic regression a student can read:

$$z_j = \frac{f_j - \mu_j}{\sigma_j}, \qquad s(t) = b + \sum_j w_j z_j(t), \qquad
p(t) = \frac{1}{1 + e^{-(A\, s(t) + B)}},$$

fitted on the benchmark's development split only (`lmcore train-hazard`). $A > 0$ and $B$
(Platt scaling) are fitted on the development episodes the regression did not see, so that
$p(t)$ is a probability of a stall within $h$ steps; $h$ itself is chosen on those episodes
by the benchmark's own rule (printed below). A map that only increases keeps the order of the
steps, so the alarm $p \ge$ threshold is a threshold on $s$. Its features, the largest
coefficients (per standard deviation of the feature) first:"""),
        code("""model = load_model()
print(ours.format_features(model))
info = model.info
top = ours.features_table(model)[:3]
print("largest three: " + ", ".join(f"{n} ({c:+.2f})" for n, _, c in top))
print(f"trained on {info.get('episodes')} development episodes (seed {info.get('dev_seed')}): "
      f"{info.get('rows')} steps, {info.get('positives')} of them within {model.horizon} steps "
      f"of a stall; h = {model.horizon} steps; Platt's A = {model.platt_a:.3f}, B = {model.platt_b:+.3f}")"""),
        md("""A coefficient is the change of the logit for one standard deviation of its feature,
the others held fixed; features that say nearly the same thing (the look-ahead's three) share
their weight between them, so read the signs of a group together, not one by one.

**Is it a probability?** Over every step of the test episodes, binned by the predicted
probability: the fraction of steps followed by a stall within the method's own horizon (the
hazard's $h$; $H$ for the DBF). A calibrated method
lies on the diagonal; the expected calibration error (ECE) is the steps' average distance from
it. The DBF's belief is not meant as such a probability, but it is the paper's "confidence",
so it is shown too."""),
        code("""display(ours.reliability_figure(summary))
for m in [m for m in summary["order"] if m in summary["calibration_steps"]]:
    cal = summary["calibration_steps"][m]
    print(f"{labels[m]:32s} ECE {cal['ece']:.3f} over {cal['n']} test steps")"""),
        md("""## 4 · On the held-out worlds

Every method tuned on the development split by the benchmark's one rule (the highest recall
with precision at least 0.9, with 95 % confidence), then tested once on the held-out worlds
(notebook 07 explains the design). Brackets: 95 % bootstrap intervals."""),
        code("""order = summary["order"]
print(ours.format_test_table(summary, order))
print()
print(ours.format_families(summary, order))"""),
        md("""**Ours against each.** Our best predictor is chosen on the development split, by the
same comparison as below without intervals: the one of ours that wins against the most
(method, group) pairs there, then the higher recall. Against each other
method: the paired bootstrap differences of recall (points) and of median lead (steps), with
their 95 % intervals. It **wins** when its own precision is at least the bar (the best paper
method's test precision, and not below 0.9) and either both intervals lie above 0, or the
other method's development pick never reached the precision target: that method has no
operating point at the bar, its recall there is 0 (its row shows its most precise point, for
comparison). Overall, in the wall and clutter families, and tuned without each family and
tested on it:"""),
        code("""print(ours.format_ours(summary, groups=("all", "wall", "clutter"), lofo=True))"""),
        code("""display(ours.ours_figure(summary, groups=("all", "wall", "clutter")))"""),
        md("""## 5 · Where ours still fails

The same count as in part 1, for our best predictor at its tuned threshold, on the same
development episodes: a stall it never announces, one it announces only on the stall step
(too late to act), and an alarm in an episode that does not stall."""),
        code("""best = summary["ours"]["best"]
variant, threshold = ours.tuned_threshold(summary, best)
mine = [ours.ours_failure(d, best, threshold) for d in devs]
pick = summary["tuning"][best]
print(f"{labels[best]} at its tuned point, {summary['methods'][best]['parameter']} = "
      f"{pick['value']:g} (a threshold of {threshold:.4g} on its per-step score):")
by_family = {fam: ours.count_classes([c for c, d in zip(mine, devs) if d.task.family == fam],
                                     ours.OURS_CLASSES)
             for fam in summary["config"]["families"]}
by_family["all"] = ours.count_classes(mine, ours.OURS_CLASSES)
print(ours.format_counts(by_family))
missed = [(d, c) for d, c in zip(devs, classes["dbf"]) if ours.ours_failure(d, best, threshold)
          == "miss: never alarms"]
caught = sum(c == "hit" for _, c in missed)
print(f"of the {len(missed)} stalls ours never announces, the DBF (our life) announces {caught}")"""),
        md("""What is left are mostly false alarms, the largest share of them in clutter, and a
few alarms too early. Both come from the look-ahead's picture of the world. It knows only
what it has seen: a trap whose back wall comes into view only in the last few steps gives it
nothing to go on until late. And it counts every remembered point as if nothing nearer hid it
(it leaves out occlusion, `lmcore/predictors/lookahead.py`): among many small obstacles the
robot remembers faces it no longer sees, so the imagined push can be stronger than the real
one, and the imagined robot stalls in a gap the real one gets through. That last reading is
our guess; exercise 05 is a place to test it.

## Exercises

1. **Exercise 05** (`notebooks/exercises/student/ex05-improve-the-hazard.ipynb`): add one
   feature of your own to the hazard and measure what it buys on a second development seed.
2. Count the failure classes of part 1 with the DBF at its *tuned* threshold
   (`ours.tuned_threshold(summary, "dbf")` gives the variant and the threshold): which class
   shrinks?
3. The look-ahead's threshold 0.71 means "an imagined stall within 30 steps". From
   `summary["curves"]["dev"]["lookahead"]`, which horizon would you choose, and why is the
   development split the place to choose it?"""),
    ]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", help="read this benchmark folder instead of data/results/")
    args = ap.parse_args(argv)
    write_notebook(cells(args.results), OUT, ROOT)


if __name__ == "__main__":
    main()
