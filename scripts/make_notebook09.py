"""Write notebooks/09-when-the-alarm-rings.ipynb (its cells, unexecuted).

The notebook's text is kept here so it can be read and changed as code; ``bash run.sh
refresh`` (scripts/refresh_notebooks.py) then executes and normalises it:

    python scripts/make_notebook09.py
    python scripts/refresh_notebooks.py notebooks/09-when-the-alarm-rings.ipynb

Every number the notebook states is printed by a code cell: the four responses on the trap
are simulated in the notebook (deterministic: no randomness but the random walk's, which is
seeded), the predictor x response table is read from the response benchmark's
``data/results/responses/summary.json`` (``lmcore responses``). The live lab's cells are
``# NBVAL_IGNORE_OUTPUT``; a click made from code (``lab.click(x, y)``) prints its outcome in
a plain cell, which nbval compares. No cell prints a time: the notebook's outputs are the
same at every run (the browser suite saves it after Run All and compares with git).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import nbformat

from notebook_file import write_notebook

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "notebooks" / "09-when-the-alarm-rings.ipynb"

#: The trap of parts 1 and 3, and the predictor whose alarm makes the vehicle ask.
SCENARIO = "u_trap"
TRIGGER = "lookahead"
#: The waypoint the notebook clicks from code (metres): beside the trap's open side, from
#: where the goal's pull leads round the U.
WAYPOINT = (10.0, 18.0)

md = nbformat.v4.new_markdown_cell
code = nbformat.v4.new_code_cell


def cells() -> list:
    return [
        md(f"""# 09 · When the alarm rings: what the vehicle does about the trap

Notebooks 04-08 asked whether a predictor sees a local minimum coming. This one asks what the
warning is **for**. The paper says the vehicle could "ask for help from a human, or re-plan
an alternate trajectory"; once it is stuck, it assumes random moves. Here the loop is closed:
a **response** (`lmcore.responses`) is told the trigger predictor's first alarm and every
stall, and steers the vehicle from then on.

1. **One trap, four ways.** The bundled U-trap with each response: a random walk after the
   stall, a virtual obstacle where it stalled, a re-plan on the map seen so far, and asking a
   (simulated) human for a waypoint.
2. **What an early warning buys**, on the benchmark's held-out worlds: every predictor with
   every response, and the goal-reach rate against how early the alarm rang
   (`lmcore responses`).
3. **You are the human.** The vehicle halts at the alarm and asks *you*: click a waypoint on
   the map, and it drives there, then on to the goal."""),
        code(f"""%matplotlib widget
from IPython.display import Image, display

from lmcore.analysis.experiment import run_scenario
from lmcore.labs.plotting import png
from lmcore.labs.widgets import AskHumanLab
from lmcore.labs.plotting import responses_figure
from lmcore.responses import ResponseChoice, responses, spec
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario

trap = load_scenario(bundled_scenarios()[{SCENARIO!r}])
TRIGGER = {TRIGGER!r}  # the predictor whose alarm the two alarm-driven responses are told
print(f"{{trap.name}}: start {{trap.start.tolist()}} m, goal {{trap.goal.tolist()}} m, at most {{trap.max_steps}} steps")"""),
        md("""## 1 · One trap, four ways

| response | what it does | acts at |
|---|---|---|
| `random_walk` | seeded random moves for a number of steps, then the APF again (Barraquand and Latombe's escape); a longer walk each time | the stall |
| `virtual_obstacle` | a repulsive point where the vehicle stalled, kept for the rest of the episode (Park and Lee) | the stall |
| `replan` | a minimum-cost path on the map *seen so far*, followed as sub-goals of the APF; re-planned when it is blocked | the alarm |
| `ask_human` | halt, ask for a waypoint, drive to it, then to the goal; here the helper is simulated and answers from the true map | the alarm |

The two classic fixes act only when the vehicle is already stuck; the other two act at an
alarm. Their default trigger is the hazard, but on this trap (an 8 m sensor) the hazard rings
only a few steps before the stall, so here they are told the look-ahead's alarm
(`ResponseChoice.of(name, "lookahead")`), which rings about 30 steps before it. The outcome, the
steps and the path length:"""),
        code("""runs = {}
print(f"{'response':18s} {'trigger':10s} {'outcome':10s} {'steps':>5s} {'path (m)':>8s} {'stalls':>6s}")
for s in responses():
    choice = ResponseChoice.of(s.name, None if s.trigger is None else TRIGGER)
    ep = run_scenario(trap, keep_areas=False, response=choice)
    runs[s.name] = ep
    print(f"{s.name:18s} {str(choice.trigger or 'stall'):10s} {ep.outcome:10s} {ep.steps:5d} "
          f"{ep.path_length():8.1f} {len(ep.stalls):6d}")"""),
        md("""Their paths, with what each response did (its `events`): the re-planned paths
(dashed), the virtual obstacle points (x), the waypoint the helper gave (star), where random
walks began (triangles), the alarm (diamond) and the stalls (red dots):"""),
        code("""titles = {name: f"{spec(name).label}\\n{ep.outcome}, {ep.steps} steps" for name, ep in runs.items()}
Image(png(responses_figure(trap, {titles[n]: ep for n, ep in runs.items()})))"""),
        md("""The order of the events is the point. The two fixes that wait for the stall begin
inside the U, where the field pulls the vehicle back in; the two told the alarm begin 30
steps earlier, before the vehicle is deep in it. Each response's events, in words (the
step at which each kind of event happened):"""),
        code("""for name, ep in runs.items():
    kinds = {}
    for t, kind, _ in ep.response.events:
        kinds.setdefault(kind, []).append(t)
    print(f"{name}: " + "; ".join(f"{k} at {v[:6]}{' ...' if len(v) > 6 else ''}"
                                  for k, v in kinds.items()))"""),
        md("""## 2 · What an early warning buys

One trap is an anecdote. `lmcore responses` runs the benchmark's held-out worlds
(notebook 07) with every predictor as the trigger of every response, plus two bounds:
`stall` (no predictor, act at the stall: the paper's assumption) and `oracle` (acts a fixed
lead before the stall the no-response run had, never a false alarm). It writes
`data/results/responses/summary.json` and the figure `goal_vs_lead.png`.

<!-- the benchmark's cell: lmcore.analysis.responses.format_table(summary) -->"""),
        code("""# The response benchmark (lmcore responses -> data/results/responses/)
import json

from lmcore.analysis.responses import format_table
from lmcore.scenarios.scenario import data_dir

bench = data_dir() / "results" / "responses"
if (bench / "summary.json").is_file():
    summary = json.loads((bench / "summary.json").read_text())
    print(format_table(summary))
else:
    summary = None
    print("no data/results/responses/summary.json yet: run `lmcore responses`, then this notebook again")"""),
        md("""How to read the table: each cell is the share of **trap episodes** (plain APF
stalls there) in which the vehicle reached the goal, with its 95 % interval, then the median
path length over the shortest path on the true map, then what false alarms cost on the
episodes plain APF finishes anyway (extra path, %). The lines under it are paired
differences on the same trap episodes: acting at an alarm minus acting at the stall.

Two things stand out. **The response matters far more than the warning**: after the stall,
re-planning on the seen map gets several times more trapped vehicles home than the random
walk the paper assumes. **An early warning mostly buys a shorter path**: an alarm 30 steps
ahead (the oracle) adds few goals to re-planning, but its paths are shorter; asking a human
gains more from the early alarm, because a waypoint given before the vehicle is deep in the
trap is easier to reach. Our look-ahead rings about 8 steps ahead, the paper's methods fewer:
they buy a part of either, the oracle's 30 steps more."""),
        md("""The goal-reach rate in trap episodes against the alarm's lead (how many steps
before the stall it rang), for the responses that act at the alarm:"""),
        code("""if (bench / "goal_vs_lead.png").is_file():
    display(Image(filename=str(bench / "goal_vs_lead.png")))
else:
    print("no goal_vs_lead.png yet")"""),
        md(f"""## 3 · You are the human

Now the vehicle asks **you**. `AskHumanLab` runs the trap with the `ask_human` response whose
helper is your list of waypoints (`ScriptedHelper`), triggered by the
{"look-ahead" if TRIGGER == "lookahead" else TRIGGER}'s alarm. When the alarm rings, the
vehicle halts and waits; the figure shows

* the halted vehicle (the pink ring) and the trap the predictor saw coming (X),
* what its LiDAR has seen so far (red dots): you know no more of the map than the robot does,
  unless you look at the whole picture,
* the trigger's score up to now, with its threshold, on the right.

**Click a waypoint on the map** (a left click on free ground). The episode runs again from
the start with your waypoints, in a few tens of milliseconds: the vehicle drives to the
waypoint, then on towards the goal. If it is trapped again, it asks again: click once more.
The status line under the figure says what happened (the goal reached, after how many steps
and how long a path). **reset** forgets your waypoints. A click inside an obstacle or off the
map is refused, with the reason in red.

(The toolbar's pan and zoom modes take the clicks while they are on.)"""),
        code(f"""# NBVAL_IGNORE_OUTPUT
lab = AskHumanLab({SCENARIO!r}, trigger={TRIGGER!r})
lab.widget"""),
        md("""What the lab says now, as text:"""),
        code("""print(lab.message)
print("asking:", lab.asking, "at step", lab.step)"""),
        md("""A still of the lab as it opens, for readers without a kernel:"""),
        code("""Image(lab.snapshot("the vehicle halted at the alarm, asking for a waypoint"))"""),
        md(f"""The same click from code: `lab.click(x, y)` (metres) does what a click on the map does.
A waypoint left of the U, level with its open side, {WAYPOINT} m:"""),
        code(f"""print(lab.click({WAYPOINT[0]}, {WAYPOINT[1]}))
print(lab.message)
print("waypoints:", lab.waypoints)"""),
        code("""Image(lab.snapshot("after one waypoint"))"""),
        md("""A click inside the U's back wall is refused, and the lab keeps what it had:"""),
        code("""print(lab.click(20.0, 25.2))
print(lab.message)"""),
        md("""Then `lab.reset()` starts again: the vehicle halts at the alarm, asking. (The live lab
above follows these cells: scroll up and try your own waypoints. `lab.last_latency_ms` holds
how long the last click took to answer, in milliseconds.)"""),
        code("""lab.reset()
print(lab.message)"""),
        md("""## Checks

These cells fail if the facts above change (nbval runs them on every commit)."""),
        code("""assert set(runs) == {"random_walk", "virtual_obstacle", "replan", "ask_human"}
# the alarm-driven responses acted before the stall of the classic ones
first = {n: ep.response.events[0][0] for n, ep in runs.items()}
assert first["replan"] < first["random_walk"] and first["ask_human"] < first["random_walk"]
assert lab.asking and not lab.waypoints and lab.last_error is None"""),
        md("""## Exercises

1. **The best waypoint.** Find, by clicking, a waypoint that gets the vehicle to the goal in
   the fewest steps. Is it the one that makes the shortest path?
2. **Too late.** Open the lab with `trigger=None`: the vehicle asks only when it is stuck.
   How many more steps does the same waypoint cost? Where is the vehicle when it asks?
3. **Which trigger?** `AskHumanLab("u_trap", trigger="dbf")` and `trigger="hazard"`: when
   does each ask, and what does the table of part 2 say about asking early on many worlds?"""),
    ]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.parse_args(argv)
    write_notebook(cells(), OUT, ROOT)


if __name__ == "__main__":
    main()
