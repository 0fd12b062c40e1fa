"""lmcore without numba: the kernels' decorator, the warm-up policy, and whole episodes that
come out the same to the bit with numba hidden (tests/no_numba/sitecustomize.py).

``bash run.sh test`` also runs the core tests with numba hidden; this file checks the switch
itself in the ordinary suite.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np

from lmcore import fastpath
from lmcore.fastpath import Warmup

ROOT = Path(__file__).resolve().parents[1]
HIDE_NUMBA = ROOT / "tests" / "no_numba"

# One episode with all three predictors, reduced to exact numbers (float.hex): what a
# process with numba and one without must agree on.
EPISODE_DIGEST = r'''
import json, sys
from lmcore import fastpath
from lmcore.analysis.experiment import run_scenario
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario

def digest(name):
    episode = run_scenario(load_scenario(bundled_scenarios()[name]))
    dbf = episode.predictors["dbf"]
    return {
        "outcome": episode.outcome, "stuck_step": episode.stuck_step,
        "positions": [[float(v).hex() for v in r.position] for r in episode.records],
        "f_tot": [[float(v).hex() for v in r.f_tot] for r in episode.records],
        "alarms": {k: None if a is None else a.step for k, a in episode.predictions.items()},
        "dbf": [[float(v).hex() for v in (r.a_t, r.l_t, r.bel_lm)] for r in dbf.records],
    }

print(json.dumps({"have_numba": fastpath.HAVE_NUMBA, "numba_imported": "numba" in sys.modules,
                  "episodes": {n: digest(n) for n in sys.argv[1:]}}))
'''


def _run(code: str, *args: str, hide_numba: bool) -> dict:
    env = dict(os.environ)
    env.pop("LMCORE_NO_NUMBA", None)
    if hide_numba:
        env["PYTHONPATH"] = os.pathsep.join([str(HIDE_NUMBA), env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, "-c", code, *args], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_numba_hidden_is_an_import_error():
    out = _run("import json, sys\ntry:\n    import numba\n    r = 'imported'\n"
               "except ImportError as e:\n    r = str(e)\nprint(json.dumps({'r': r}))",
               hide_numba=True)
    assert "hidden by tests/no_numba" in out["r"]


def test_episodes_are_the_same_without_numba():
    names = ("wall", "u_trap")
    with_numba = _run(EPISODE_DIGEST, *names, hide_numba=False)
    without = _run(EPISODE_DIGEST, *names, hide_numba=True)
    assert with_numba["have_numba"] and with_numba["numba_imported"]
    assert not without["have_numba"] and not without["numba_imported"]
    for name in names:
        a, b = with_numba["episodes"][name], without["episodes"][name]
        assert a["outcome"] == "stuck" and len(a["positions"]) > 100
        assert a == b, f"{name}: the episode differs without numba"


def test_no_numba_environment_variable():
    env = dict(os.environ, LMCORE_NO_NUMBA="1")
    done = subprocess.run([sys.executable, "-c", "from lmcore import fastpath\nfrom lmcore.method import forces, sensor\n"
                           "print(fastpath.HAVE_NUMBA, type(forces.repulsive_force_xy))"],
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["False", "<class", "'function'>"], done.stderr


def test_njit_is_numbas_when_numba_is_there():
    assert fastpath.HAVE_NUMBA  # the ordinary suite runs with numba installed
    import numba

    @fastpath.njit(cache=False)
    def double(x):
        return 2.0 * x

    assert isinstance(double, numba.core.registry.CPUDispatcher) and double(1.5) == 3.0
    assert isinstance(fastpath.njit(lambda x: x), numba.core.registry.CPUDispatcher)


def test_hypot_is_the_c_library_one():
    # CPython's math.hypot is correctly rounded; C's hypot (NumPy's, and numba's) may differ
    # by one unit in the last place. The kernels must use the latter, with or without numba.
    x, y = 2.0, 2.964  # a pair where the two differ (found by hypothesis, test_fast_paths.py)
    assert float(np.hypot(x, y)) == fastpath.njit(lambda a, b: fastpath.hypot(a, b))(x, y)


def test_warmup_counts_then_hands_over(monkeypatch):
    monkeypatch.setattr(Warmup, "enabled", True)
    warmup = Warmup(2)
    assert [warmup() for _ in range(4)] == [True, True, False, False]
    Warmup.restart()
    assert warmup.left == 2
    monkeypatch.setattr(Warmup, "enabled", False)
    assert warmup() is False and warmup.left == 2


def test_warmup_without_numba_always_takes_the_reference(monkeypatch):
    monkeypatch.setattr(fastpath, "HAVE_NUMBA", False)
    monkeypatch.setattr(Warmup, "enabled", True)
    warmup = Warmup(1)
    assert [warmup() for _ in range(3)] == [True, True, True]
