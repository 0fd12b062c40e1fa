"""``bash run.sh bench`` (``python -m tools.bench``): the quick mode runs and prints its figures (no timing is asserted)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from tools.bench import BatchWorkers
from lmcore.config import Lidar
from lmcore.method.sensor import scan
from lmcore.method.world import Rectangle, empty_grid, rasterize

KEYS = {"scan_us", "episode_ms", "drag_ms_median", "drag_ms_p95", "steps_per_s_1core",
        "steps_per_s_2cores", "first_call_s", "reference_scan_us", "reference_episode_ms"}


def test_quick_bench_prints_every_figure_as_json():
    # the browser figures have their own suite (tests/browser); not timed here
    done = subprocess.run([sys.executable, "-m", "tools.bench", "--json", "--quick"],
                          capture_output=True, text=True, timeout=900,
                          env=dict(os.environ, LMCORE_BENCH_BROWSER="0"))
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout)  # stdout holds the one object, progress goes to stderr
    assert KEYS <= set(figures)
    for key, value in figures.items():
        assert isinstance(value, float) and math.isfinite(value) and value > 0, (key, value)
    assert "[6/6]" in done.stderr


def test_two_workers_share_the_queue_and_run_every_task_once():
    # the control's tasks return their iteration counts: distinct counts, summed, show every
    # task ran exactly once between the two workers (a task run twice or skipped changes it)
    tasks = [1000 + k for k in range(20)]
    with BatchWorkers(2) as workers:
        run = workers.run("control", tasks, tasks, 2)
        again = workers.run("control", tasks, tasks, 2)  # the counter starts again at 0
        one = workers.run("control", tasks, tasks, 1)
    for r in (run, again, one):
        assert r.work == sum(tasks)
    assert len(run.worker_s) == 2 and len(one.worker_s) == 1


def test_batch_harness_gives_a_positive_finite_rate_on_one_process(bundled):
    scenario, episode = bundled("wall")
    steps = len(episode.records)
    with BatchWorkers(1) as workers:
        run = workers.run("episodes", ["wall", "wall"], [steps, steps], 1)
        control = workers.run("control", [1000, 1000], [1000, 1000], 1)
    assert run.work == 2 * steps
    assert math.isfinite(run.rate) and run.rate > 0
    assert len(run.worker_s) == 1 and run.worker_s[0] > 0
    assert control.work == 2000 and math.isfinite(control.rate) and control.rate > 0


def test_the_browser_trend_is_met_within_a_display_frame():
    from tools.bench import FRAME_MS, _met

    assert _met("browser_drag_trend", 0.9, 0, growth_ms=-9.0) == "yes"
    assert _met("browser_drag_trend", 1.1, 0, growth_ms=FRAME_MS - 0.1) == "yes (within a frame)"
    assert _met("browser_drag_trend", 1.3, 0, growth_ms=FRAME_MS + 0.1) == "NO"
    assert _met("browser_drag_trend", 1.3, 0) == "NO"  # no difference known: the ratio alone


def test_explorer_run_figures_by_hand():
    from tools.browser import DragTiming, ExplorerRun

    ms = [80, 90, 100, 70, 60] + [75] * 10 + [100, 110, 90, 120, 95]
    run = ExplorerRun(drags=[DragTiming(50.0, float(v)) for v in ms],
                      gamma=[DragTiming(v, v) for v in (30.0, 40.0, 50.0)])
    f = run.figures()
    assert f["browser_drag_ms_median"] == 75.0
    # first five 60 70 80 90 100 -> 80; last five 90 95 100 110 120 -> 100
    assert f["browser_drag_trend"] == 100 / 80
    assert f["browser_drag_growth_ms"] == 20.0
    assert f["browser_gamma_ms"] == 40.0
    assert f["browser_drag_ms_p95"] == pytest.approx(110.5)  # 19 * 0.95 = 18.05 -> 110 + 0.05 * 10
