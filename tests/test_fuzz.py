"""Fuzz test of the command line's contract (hypothesis): the bundled scenarios and the bundled
ROS map, mutated with hostile values, give either exit 0 with one strict JSON object on
stdout, or exit 2 with one line per problem on stderr; never a traceback, a warning, a hang
(timeout) or unbounded memory (the subprocess runs under an address-space limit).

Bounded for CI: ``LMCORE_FUZZ_EXAMPLES`` inputs (default 30, ~1 s each), derandomised so a
CI run is reproducible. ``LMCORE_FUZZ_EXAMPLES=300 LMCORE_FUZZ_RANDOM=1`` explores further;
``LMCORE_FUZZ_LOG=file`` appends one JSON line per input (its mutations and outcome).

Concurrent runs too: two tiny ``lmcore benchmark`` runs started close together on one
``--out`` (``LMCORE_FUZZ_CONCURRENT`` pairs, default 4, ~5 s each): exactly one runs, the other
exits 2 with one line, and no episode is lost.
"""

import json
import math
import os
from pathlib import Path
import resource
import shutil
import subprocess
import sys

from hypothesis import HealthCheck, given, settings, strategies as st
import yaml

from lmcore.scenarios.scenario import bundled_scenarios, data_dir

EXAMPLES = int(os.environ.get("LMCORE_FUZZ_EXAMPLES", "30"))
AS_LIMIT = 3_500_000_000  # bytes of address space per run: the stated 2.5 GB and the runtime's
TIMEOUT = 120  # seconds per run: the slowest accepted input here takes ~10 s
OUTCOMES = {"goal", "stuck", "collision", "out_of_bounds", "max_steps", "halted"}

# Values a hostile user would try, for any number in a file.
HOSTILE_NUMBERS = [0, -1, 0.5, 1, 2, 1e-320, 1e-170, 1e-6, 1e6, 1e6 + 1, 1e15, 1e308, -1e308,
                   3600, 3601, 100_000, 100_001, 10 ** 30, 1.5e300, 75, 0.001]
HOSTILE_OTHERS = [None, True, "", "x", [], {}, [1], [1, 2, 3], "\ud800", "$\\bad$", "a" * 300]
NUMBER_PATHS = [
    ("map", "width"), ("map", "height"), ("map", "resolution"), ("start", 0), ("start", 1),
    ("goal", 0), ("goal", 1), ("apf", "xi"), ("apf", "eta"), ("apf", "step"),
    ("sensor", "fov_deg"), ("sensor", "rays"), ("sensor", "range"), ("predictor", "gamma"),
    ("predictor", "parallel_tol_deg"), ("predictor", "area_resolution"),
    ("baselines", "method1", "beta_deg"), ("baselines", "method1", "w_pass"),
    ("baselines", "method2", "lambda_stagnation"), ("stuck", "reverse_deg"),
    ("stuck", "window"), ("stuck", "min_progress_fraction"), ("max_steps",),
    ("map", "obstacles", 0, "radius"), ("map", "obstacles", 0, "thickness"),
    ("map", "obstacles", 0, "min", 0), ("map", "obstacles", 0, "max", 1),
    ("map", "obstacles", 0, "center", 0), ("map", "obstacles", 0, "from", 0),
    ("map", "obstacles", 0, "to", 1), ("map", "obstacles", 0, "points", 0, 0),
]
# Numbers beyond a float (OverflowError in float()), and one past int_max_str_digits.
HUGE_INTEGERS = [10 ** 309, -(10 ** 400), 10 ** 4400]
# map.ros_map values: a NUL, a symbolic link loop (made in the folder), control characters.
HOSTILE_PATHS = ["a\0b.yaml", "loop.yaml", "new\nline.yaml", "\x1b[31mred.yaml", "\x00"]
# --set of whole sections and of keys below a non-section.
SECTION_SETTINGS = ["map=5", "map=null", "apf=5", "apf=[]", "sensor=null", "map.ros_map=7",
                    "start=null", "name=null", "predictor=\"x\""]
ROS_KEYS = ["resolution", "origin", "negate", "occupied_thresh", "free_thresh", "image", "mode"]


def _get(data, path):
    """``data[path]``, or None when the file has no such value."""
    for key in path:
        try:
            data = data[key]
        except (KeyError, IndexError, TypeError):
            return None
    return data


def _set(data, path, value):
    """Set ``data[path]``, creating sections; False when the path does not fit the file."""
    target = data
    for key in path[:-1]:
        if isinstance(target, dict):
            target = target.setdefault(key, {})
        elif isinstance(target, list) and isinstance(key, int) and key < len(target):
            target = target[key]
        else:
            return False
    last = path[-1]
    if isinstance(target, dict):
        target[last] = value
    elif isinstance(target, list) and isinstance(last, int) and last < len(target):
        target[last] = value
    else:
        return False
    return True


mutation = st.one_of(
    st.tuples(st.just("scale"), st.sampled_from(NUMBER_PATHS),
              st.sampled_from([0.01, 0.1, 0.5, 0.9, 1.1, 2, 10, 100])),
    st.tuples(st.just("number"), st.sampled_from(NUMBER_PATHS),
              st.sampled_from(HOSTILE_NUMBERS) | st.floats(allow_nan=False, allow_infinity=False)),
    st.tuples(st.just("other"), st.sampled_from(NUMBER_PATHS), st.sampled_from(HOSTILE_OTHERS)),
    st.tuples(st.just("delete"), st.sampled_from(["map", "start", "goal", "version", "apf",
                                                  "sensor", "name"]), st.none()),
    st.tuples(st.just("unknown key"), st.sampled_from(["", "gama", "\n", "x" * 100]), st.none()),
    st.tuples(st.just("copies"), st.sampled_from([2, 50, 10_001]), st.none()),
    st.tuples(st.just("kind"), st.sampled_from(["circle", "polygon", "segment", "rectangle",
                                                "blob", 7]), st.none()),
    st.tuples(st.just("name"), st.sampled_from(HOSTILE_OTHERS[4:] + ["ok", "$x$ and $y$"]),
              st.none()),
    st.tuples(st.just("ros"), st.sampled_from(ROS_KEYS),
              st.sampled_from(HOSTILE_NUMBERS + HOSTILE_OTHERS + [[0, 0, 0], [1e308, 0, 0],
                                                                  [0, 0, 1], "../../etc/passwd"]
                              + HUGE_INTEGERS + [[10 ** 400, 0, 0]])),
    st.tuples(st.just("ros deep"), st.sampled_from([60, 5000, 50_000]), st.none()),
    st.tuples(st.just("ros path"), st.sampled_from(HOSTILE_PATHS), st.none()),
    st.tuples(st.just("set"), st.sampled_from(SECTION_SETTINGS), st.none()),
)


def _mutate(data, mutations, folder: Path):
    """``data`` mutated, and the extra command-line arguments the mutations ask for."""
    ros, deep, args = None, None, []
    for kind, where, value in mutations:
        if kind in ("number", "other"):
            _set(data, where, value)
        elif kind == "scale":  # a plausible change of a value the file has
            old = _get(data, where)
            if isinstance(old, (int, float)) and not isinstance(old, bool):
                _set(data, where, type(old)(old * value) if isinstance(old, float) else
                     max(1, round(old * value)))
        elif kind == "delete":
            data.pop(where, None)
        elif kind == "unknown key":
            data[where] = 1
        elif kind == "copies" and isinstance(data.get("map"), dict):
            obstacles = data["map"].get("obstacles") or [{"type": "circle", "center": [1, 1],
                                                          "radius": 0.5}]
            data["map"]["obstacles"] = (obstacles * where)[:where]
        elif kind == "kind" and isinstance(data.get("map"), dict) and data["map"].get("obstacles"):
            data["map"]["obstacles"][0]["type"] = where
        elif kind == "name":
            data["name"] = where
        elif kind == "ros":
            if ros is None:
                ros = yaml.safe_load((data_dir() / "maps" / "office.yaml").read_text())
            ros[where] = value if value != "\ud800" else "\u00e9"  # YAML has no surrogates
        elif kind == "ros deep":
            deep = where
        elif kind == "ros path" and isinstance(data.get("map"), dict):
            if where == "loop.yaml" and not (folder / where).is_symlink():
                os.symlink(where, folder / where)
            data["map"] = {"ros_map": where}
        elif kind == "set":
            args += ["--set", where]
    if deep is not None and ros is None:
        ros = yaml.safe_load((data_dir() / "maps" / "office.yaml").read_text())
    if ros is not None:  # a mutated copy of the bundled ROS map beside the scenario
        shutil.copy(data_dir() / "maps" / "office.pgm", folder / "office.pgm")
        text = yaml.safe_dump(ros, allow_unicode=True)
        if deep is not None:
            text += "deep: " + "[" * deep + "]" * deep + "\n"
        (folder / "mutated.yaml").write_text(text)
        data["map"] = {"ros_map": "mutated.yaml"}
        data["start"], data["goal"] = data.get("start", [1, 1]), data.get("goal", [2, 2])
    return data, args


def _limited():
    resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT, AS_LIMIT))


def _strict(constant):
    raise ValueError(f"not strict JSON: {constant}")


def check_contract(res, path: Path) -> str:
    """The outcome (``exit 0 <outcome>`` or ``exit 2``) when ``res`` keeps the contract."""
    assert "Traceback" not in res.stderr and "Warning" not in res.stderr, res.stderr
    if res.returncode == 0:
        out = json.loads(res.stdout, parse_constant=_strict)  # one object, no NaN
        assert isinstance(out, dict) and out["outcome"] in OUTCOMES, res.stdout
        assert res.stderr == ""
        assert all(math.isfinite(v) for v in out["final_position"])
        return f"exit 0 {out['outcome']}"
    assert res.returncode == 2, (res.returncode, res.stderr)
    lines = res.stderr.splitlines()
    assert lines and lines[0].startswith("lmcore run: error: "), res.stderr
    assert len(lines) <= 21  # at most MAX_REPORTED_PROBLEMS lines, then a count
    for line in lines[1:]:  # one line per problem, each naming the file, or the count
        assert line.startswith((str(path), "... and ")), res.stderr
    return "exit 2"


@settings(max_examples=EXAMPLES, deadline=None, derandomize=not os.environ.get("LMCORE_FUZZ_RANDOM"),
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(sorted(bundled_scenarios())),
       mutations=st.lists(mutation, min_size=1, max_size=2))
def test_mutated_scenarios_keep_the_cli_contract(tmp_path_factory, name, mutations):
    folder = tmp_path_factory.mktemp("fuzz")
    data = json.loads(bundled_scenarios()[name].read_text())
    if "ros_map" in data.get("map", {}):  # the copy lives elsewhere: point at the bundled map
        data["map"]["ros_map"] = str(data_dir() / "maps" / "office.yaml")
    data, args = _mutate(data, mutations, folder)
    path = folder / "mutated.json"
    path.write_text(json.dumps(data, ensure_ascii=True))
    res = subprocess.run([sys.executable, "-m", "lmcore", "run", str(path), "--json", *args],
                         capture_output=True, text=True, timeout=TIMEOUT, preexec_fn=_limited)
    outcome = check_contract(res, path)
    log = os.environ.get("LMCORE_FUZZ_LOG")
    if log:
        with open(log, "a") as f:
            f.write(json.dumps({"scenario": name, "mutations": repr(mutations),
                                "outcome": outcome, "stderr": res.stderr[:300]}) + "\n")


# -- concurrent benchmark runs on one --out (issue 20, item 10) -------------------------------
#: A tiny benchmark: 2 development and 2 test episodes on one worker (~1.5 s of work).
TINY = ["benchmark", "--episodes", "2", "--dev-episodes", "2", "--jobs", "1"]
CONCURRENT_EXAMPLES = int(os.environ.get("LMCORE_FUZZ_CONCURRENT", "4"))


@settings(max_examples=CONCURRENT_EXAMPLES, deadline=None,
          derandomize=not os.environ.get("LMCORE_FUZZ_RANDOM"),
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(delay=st.sampled_from([0.0, 0.05, 0.3, 0.8]),
       seeds=st.sampled_from([(2027, 2027), (2027, 5), (11, 12)]),
       dev_seeds=st.sampled_from([(1, 1), (1, 3)]))
def test_concurrent_benchmarks_on_one_out_one_runs(tmp_path_factory, delay, seeds, dev_seeds):
    """Two ``lmcore benchmark`` runs started ``delay`` seconds apart on one fresh ``--out``
    (the same or different seeds): exactly one runs (exit 0); the other exits 2 with one
    line (the folder is in use, or already holds the first's finished run); the folder then
    holds the winner's whole run (its seeds, 2 + 2 episodes in ``episodes.csv.gz``, no error)
    and no lock or partial log. Before the lock both exited 0 with 0 episodes."""
    import time

    from lmcore.analysis.benchmark import LOCK_NAME, read_rows

    out = tmp_path_factory.mktemp("concurrent") / "run"
    procs = []
    for seed, dev_seed in zip(seeds, dev_seeds):
        args = [*TINY, "--seed", str(seed), "--dev-seed", str(dev_seed), "--out", str(out)]
        procs.append(subprocess.Popen([sys.executable, "-m", "lmcore", *args],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                      preexec_fn=_limited))
        time.sleep(delay)
    results = [(p.returncode, o, e) for p in procs for o, e in [p.communicate(timeout=TIMEOUT)]]
    codes = sorted(code for code, _, _ in results)
    assert codes == [0, 2], [(c, e[-500:]) for c, _, e in results]
    winner = next(i for i, (code, _, _) in enumerate(results) if code == 0)
    _, _, refused = results[1 - winner]
    assert refused.count("\n") == 1 and refused.startswith("lmcore benchmark: error: "), refused
    assert "Traceback" not in refused
    assert "in use by another lmcore benchmark" in refused or "holds the episodes of a run" \
        in refused, refused
    run = json.loads((out / "run.json").read_text())
    assert (run["seed"], run["dev_seed"]) == (seeds[winner], dev_seeds[winner])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == {"dev": 2, "test": 2, "errors": 0}
    assert len(read_rows(out / "episodes.csv.gz")) == 4
    assert not (out / "episodes.csv").exists() and not (out / LOCK_NAME).exists()
