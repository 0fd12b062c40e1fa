"""How often does each predictor see the trap coming? ``lmcore benchmark`` (method.md section 7).

A run is a list of tasks, each one episode with all four predictors observing the same
trajectory: Method I, Method II, the Bayesian predictor with our hypothesis life (``dbf``:
dropped when ``F_att`` and ``-F_rep`` part by more than ``2 parallel_tol`` or the robot passed
``X_lm``) and with the paper's literal one (``dbf_literal``: a hypothesis lives to the end).

* ``random`` tasks: episode ``i`` of a run seeded ``S`` is the world
  :func:`lmcore.analysis.worlds.generate_world` draws for family ``families[i % len(families)]`` from
  the seed :func:`lmcore.analysis.worlds.episode_seed` ``(S, i)``: the result of an episode depends on
  ``(S, i)`` alone, never on the worker, the worker count or the scheduler.
* ``case`` tasks: the paper's wall and hallway scenarios over a grid of sensor range x ``eta``
  (:data:`CASE_RANGES` x :data:`CASE_ETAS`), for the sensitivity of Table 1.

Scoring (:mod:`lmcore.analysis.scoring`): per episode and method the first alarm is a hit, early,
false alarm, miss or quiet, with its lead; per method precision, recall and the lead's
quartiles, each with a bootstrap 95 % interval (:data:`BOOTSTRAP` resamples of the episodes,
paired across methods). The Bayesian predictors' belief traces are reduced once per episode
to the first step at which the belief reaches each ``gamma`` of :data:`GAMMAS` (its running
maximum crosses it), from which the gamma curves come without re-simulating. Calibration:
the belief at the alarm against whether a stall followed within ``H`` steps, binned in
:data:`CALIBRATION_BINS` equal bins, with the expected calibration error
``ECE = sum_k n_k / n |mean belief_k - stall fraction_k|``.

Files (``--out DIR``): ``episodes.csv`` (one row per episode and method: appended and
flushed as episodes finish, so a killed run keeps them; rewritten sorted when the run ends),
``run.json`` (the run's configuration, checked by ``--resume``), ``summary.json`` (the
figures; written only at the end, byte-identical for any worker count and scheduler) and the
PNG figures. Every file but the appended log is written to a temporary file and renamed.
While a run lives the folder is locked (:data:`LOCK_NAME`: the owner's pid and start time,
held with ``flock``; a lock whose owner died is taken over); a finished log is replaced only
with ``overwrite``; ``--resume`` checks every row (:func:`read_checked_rows`). A run has at
most :data:`MAX_EPISODES` random episodes; its tasks are made as they are needed.
"""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
import csv
from dataclasses import asdict, dataclass, field, replace
import errno
import io
from itertools import islice
import json
import math
import multiprocessing
import os
from pathlib import Path
import re
import signal
import sys
import threading
import time

import numpy as np

from lmcore.analysis.methods import (RUN_AS, VARIANTS, method_colours, methods, registered,
                                     scored_methods)
from lmcore.scenarios.files import write_atomically
from lmcore.analysis.scoring import CATEGORIES, score_alarm
from lmcore.analysis.worlds import (FAMILIES, OFFICE_ETA_SCALE, WorldRanges, episode_seed, generate_world,
                     world_scenario)

__all__ = ["METHODS", "RUN_AS", "VARIANTS", "methods", "method_colours", "scored_methods",
           "GAMMAS", "CASE_RANGES", "CASE_ETAS", "COLUMNS", "RunConfig", "Task",
           "simulate_task", "run_task", "run_chunk", "gamma_alarm_steps", "calibration",
           "bootstrap_summary", "summarize_rows", "read_rows", "run_benchmark", "RunResult",
           "BenchmarkError", "format_table", "compare_schedulers", "MAX_EPISODES", "LOCK_NAME",
           "read_checked_rows"]

#: The methods of the bundled run (the registry's built-in ones and the variants), for
#: readers of ``data/results``; the code reads :func:`methods`.
METHODS = methods()

#: Thresholds of the gamma curves.
GAMMAS = tuple(round(0.05 * k, 2) for k in range(1, 20)) + (0.99,)

#: The sensitivity grid of the paper's cases (and the default draws of the random worlds).
CASE_RANGES = (3.0, 5.0, 7.0, 10.0)
CASE_ETAS = (10.0, 25.0, 50.0, 100.0)
CASES = ("wall", "hallway")

#: Bootstrap resamples of the 95 % intervals.
BOOTSTRAP = 1000

#: Equal bins of the calibration diagram over [0, 1].
CALIBRATION_BINS = 10

#: Columns of ``episodes.csv``.
COLUMNS = ("episode", "kind", "index", "seed", "family", "sensor_range", "eta", "fov_deg",
           "rays", "step", "distance", "world", "outcome", "steps", "stuck_step",
           "stuck_reason", "method", "alarm_step", "belief", "lead", "class", "peak_belief",
           "peak_step", "gamma_alarms", "error")


#: Random episodes per run at most. The end of a run holds every row in memory to sort the log
#: and compute the summary (measured: ~16 kB per episode, 430 MB peak for 20,000 episodes), so
#: 100,000 episodes stay within the stated 2.5 GB (:data:`lmcore.scenarios.limits.MEMORY_BOUND_BYTES`);
#: a larger study is several runs with other seeds.
MAX_EPISODES = 100_000

#: The lock file of a folder in use (``--out``): the owner's pid and start time, as JSON.
LOCK_NAME = "benchmark.lock"

#: Bytes of ``run.json`` read at most.
_RUN_JSON_BYTES = 1_000_000


class BenchmarkError(ValueError):
    """A run that cannot be done as asked (e.g. ``--resume`` with other settings)."""


@dataclass(frozen=True)
class Task:
    """One episode of a run.

    Attributes
    ----------
    episode : int
        Its number in the run (random tasks first, then the cases).
    kind : str
        ``"random"`` or ``"case"``.
    index : int
        Random: the episode index ``i`` of its seed; case: its cell of the grid.
    family : str
        The world family, or ``"case:wall"`` / ``"case:hallway"``.
    seed : int or None
        The world's seed (random tasks).
    sensor_range, eta : float or None
        The grid cell of a case task.
    """

    episode: int
    kind: str
    index: int
    family: str
    seed: int | None = None
    sensor_range: float | None = None
    eta: float | None = None


@dataclass(frozen=True)
class RunConfig:
    """What a run computes: everything its results depend on (``run.json``).

    Parameters
    ----------
    episodes : int
        Random episodes.
    seed : int
        Run seed ``S``.
    families : tuple of str
        Families cycled through (episode ``i`` has ``families[i % len]``).
    ranges : WorldRanges
        Where the world parameters are drawn from.
    gamma : float
        The Bayesian predictors' alarm threshold.
    horizon : int
        ``H`` of the scoring.
    cases : bool
        Add the paper's cases over the sensitivity grid.
    """

    episodes: int
    seed: int
    families: tuple = FAMILIES
    ranges: WorldRanges = WorldRanges()
    gamma: float = 0.85
    horizon: int = 50
    cases: bool = True

    def to_json(self) -> dict:
        """The JSON object of ``run.json`` (and of ``summary.json``'s ``config``)."""
        d = asdict(self)
        d["families"] = list(self.families)
        d["ranges"] = self.ranges.to_json()
        return d

    @classmethod
    def from_json(cls, d: dict) -> "RunConfig":
        """Inverse of :meth:`to_json`."""
        ranges = WorldRanges(**{k: tuple(v) if isinstance(v, list) else v
                                for k, v in d["ranges"].items()})
        return cls(**{**d, "families": tuple(d["families"]), "ranges": ranges})

    def tasks(self) -> list[Task]:
        """Every task of the run, in episode order (a list: :meth:`iter_tasks` streams them)."""
        return list(self.iter_tasks())

    def task_count(self) -> int:
        """How many tasks the run has."""
        return self.episodes + (len(CASES) * len(CASE_RANGES) * len(CASE_ETAS)
                                if self.cases else 0)

    def task(self, episode: int) -> Task:
        """The task of one episode number (``0 <= episode <`` :meth:`task_count`)."""
        if not 0 <= episode < self.task_count():
            raise IndexError(episode)
        if episode < self.episodes:
            return Task(episode, "random", episode, self.families[episode % len(self.families)],
                        seed=episode_seed(self.seed, episode))
        k = episode - self.episodes
        case, rest = divmod(k, len(CASE_RANGES) * len(CASE_ETAS))
        i, j = divmod(rest, len(CASE_ETAS))
        return Task(episode, "case", k, f"case:{CASES[case]}", sensor_range=CASE_RANGES[i],
                    eta=CASE_ETAS[j])

    def iter_tasks(self):
        """Every task of the run, in episode order, made one at a time."""
        return (self.task(e) for e in range(self.task_count()))


# =============================================================================================
# One episode
# =============================================================================================


def gamma_alarm_steps(beliefs, steps, gammas=GAMMAS) -> list:
    """The alarm step of a Bayesian predictor for every ``gamma``, from its belief trace.

    The first step whose belief reaches ``gamma`` is the first at which the running maximum
    of the trace does (``nan``, no hypothesis, counts as below every ``gamma``): one pass
    answers every threshold, as :func:`lmcore.analysis.scoring.dbf_alarm_step` answers one.

    Parameters
    ----------
    beliefs : sequence of float
        ``bel_LM`` per observed step.
    steps : sequence of int
        The step of each belief.
    gammas : sequence of float

    Returns
    -------
    list of int or None
        One per ``gamma``.
    """
    b = np.nan_to_num(np.asarray(beliefs, dtype=float), nan=-1.0)
    if b.size == 0:
        return [None] * len(gammas)
    running = np.maximum.accumulate(b)
    first = np.searchsorted(running, np.asarray(gammas, dtype=float), side="left")
    return [int(steps[i]) if i < b.size else None for i in first]


def _scenario_of(task: Task, config: RunConfig):
    """The scenario of a task, and the world parameters of its row."""
    if task.kind == "random":
        world = generate_world(task.family, task.seed, config.ranges)
        extra = {k: v for k, v in world.params.items()
                 if k not in ("sensor_range", "eta", "fov_deg", "rays", "step", "distance")}
        return world_scenario(world), extra
    from lmcore.scenarios.scenario import bundled_scenarios, load_scenario

    sc = load_scenario(bundled_scenarios()[task.family.split(":", 1)[1]])
    sc = sc.with_changes(apf=replace(sc.apf, eta=task.eta),
                         lidar=replace(sc.lidar, range=task.sensor_range),
                         method2=replace(sc.method2, lambda_stagnation=task.sensor_range))
    return sc, {}


def _predictors(scenario, gamma: float) -> dict:
    """Every method's predictor for one episode: the registered ones (as :data:`RUN_AS`
    says) and the :data:`VARIANTS`, the thresholded ones at ``gamma``."""
    made = {}
    for method in methods():
        base = registered(method)
        params = scenario.params(base.name)
        if method in VARIANTS:
            params = VARIANTS[method][3](RUN_AS.get(base.name, (None, lambda p: p))[1](params))
        elif method in RUN_AS:
            params = RUN_AS[method][1](params)
        if base.threshold is not None:
            params = replace(params, **{base.threshold: gamma})
        made[method] = base.make(params, keep_areas=False)
    return made


def simulate_task(task: Task, config: RunConfig):
    """The scenario and the simulated episode of a task, all four predictors observing.

    Returns
    -------
    scenario : Scenario
    episode : Episode
        Its ``predictors`` are keyed by :func:`methods`.
    world_params : dict
        The family's own drawn parameters (e.g. ``gap_width``).
    """
    from lmcore.method.simulator import simulate

    scenario, extra = _scenario_of(task, config)
    ep = simulate(scenario.grid, scenario.start, scenario.goal, apf=scenario.apf,
                  lidar=scenario.lidar, predictors=_predictors(scenario, config.gamma),
                  max_steps=scenario.max_steps, stuck=scenario.stuck, vehicle=scenario.vehicle)
    return scenario, ep, extra


def run_task(task: Task, config: RunConfig) -> list[dict]:
    """Simulate one task and score every method: its rows of ``episodes.csv``.

    An exception is caught and recorded (class ``error``, with its message, on every
    method's row), never dropped.

    Returns
    -------
    list of dict
        One row per method, keyed by :data:`COLUMNS`.
    """
    base = {"episode": task.episode, "kind": task.kind, "index": task.index,
            "seed": task.seed, "family": task.family}
    try:
        scenario, ep, extra = simulate_task(task, config)
        predictors = ep.predictors
    except Exception as err:  # recorded with its seed, never silently dropped
        message = f"{type(err).__name__}: {err}".replace("\n", " ")[:300]
        return [{**base, "method": m, "class": "error", "error": message} for m in methods()]
    base.update(sensor_range=scenario.lidar.range, eta=scenario.apf.eta,
                fov_deg=scenario.lidar.fov_deg, rays=scenario.lidar.n_rays,
                step=scenario.apf.step,
                distance=round(float(np.hypot(*(scenario.goal - scenario.start))), 6),
                world=json.dumps({k: (round(v, 6) if isinstance(v, float) else v)
                                  for k, v in extra.items()}, sort_keys=True),
                outcome=ep.outcome, steps=ep.steps, stuck_step=ep.stuck_step,
                stuck_reason=ep.stuck_reason)
    rows = []
    for name in methods():
        alarm = predictors[name].alarm
        score = score_alarm(None if alarm is None else alarm.step, ep.stuck_step,
                            config.horizon)
        row = {**base, "method": name, "alarm_step": None if alarm is None else alarm.step,
               "belief": None if alarm is None or alarm.belief is None
               else round(float(alarm.belief), 6),
               "lead": score.lead, "class": score.category}
        score_attr = registered(name).score
        if score_attr is not None:
            recs = predictors[name].records
            beliefs = np.array([getattr(r, score_attr) for r in recs], dtype=float)
            steps = [r.t for r in recs]
            row["gamma_alarms"] = ";".join("" if s is None else str(s)
                                           for s in gamma_alarm_steps(beliefs, steps))
            if np.isfinite(beliefs).any():
                k = int(np.nanargmax(beliefs))
                row["peak_belief"], row["peak_step"] = round(float(beliefs[k]), 6), steps[k]
        rows.append(row)
    return rows


def run_chunk(tasks: list, config_json: dict) -> tuple[list[list[dict]], float]:
    """Run several tasks in a worker (process pool or Dask).

    Returns
    -------
    rows : list of list of dict
        Each task's rows (:func:`run_task`), in the order of ``tasks``.
    cpu_s : float
        The worker's CPU time for them, seconds (``time.process_time``): on a shared machine
        a steadier measure of the work than the wall clock.
    """
    config = RunConfig.from_json(config_json)
    t0 = time.process_time()
    rows = [run_task(t, config) for t in tasks]
    return rows, time.process_time() - t0


# =============================================================================================
# The CSV log
# =============================================================================================


def _csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row[k] for k in COLUMNS})
    return buf.getvalue()


def _header() -> str:
    return ",".join(COLUMNS) + "\n"


def read_rows(path: str | os.PathLike) -> list[dict]:
    """The rows of an ``episodes.csv``, of complete episodes only.

    A run killed while writing may leave a torn last line, or an episode with fewer rows than
    methods: both are left out (the episode is redone by ``--resume``).

    Returns
    -------
    list of dict
        Values as strings (``""`` for none), in file order.
    """
    text = Path(path).read_text(encoding="utf-8")
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a torn last line
    rows = [r for r in csv.DictReader(io.StringIO(text))
            if None not in r and None not in r.values()]
    count: dict[str, int] = {}
    for r in rows:
        count[r["episode"]] = count.get(r["episode"], 0) + 1
    return [r for r in rows if count[r["episode"]] == len(methods())]


def _write_atomic(path: Path, data: str | bytes) -> None:
    """Write a file whole or not at all (:func:`lmcore.scenarios.files.write_atomically`)."""
    if isinstance(data, bytes):
        write_atomically(path, lambda tmp: tmp.write_bytes(data))
    else:
        write_atomically(path, lambda tmp: tmp.write_text(data, encoding="utf-8"))


# =============================================================================================
# The folder's lock and the checks of --resume
# =============================================================================================


def _process_start(pid: int) -> str | None:
    """The start time of a live process (field 22 of ``/proc/PID/stat``, clock ticks since
    boot), ``None`` when it is gone or a zombie; ``""`` where there is no ``/proc``."""
    if not os.path.isdir("/proc/self"):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return None
        except OSError:
            pass  # alive, another user's
        return ""
    try:
        text = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    fields = text[text.rfind(")") + 2:].split()
    if len(fields) < 20 or fields[0] in ("Z", "X"):
        return None
    return fields[19]


def _lock_owner(fd: int) -> dict | None:
    """The owner recorded in a lock file (``pid``, ``start``, ``since``), or ``None`` when it
    records none that is well formed."""
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if not (isinstance(data, dict) and isinstance(data.get("pid"), int)
            and not isinstance(data.get("pid"), bool) and data["pid"] > 0):
        return None
    return data


def _owner_alive(owner: dict | None) -> bool:
    """Whether a recorded owner still runs: its pid is alive and started when recorded (a
    reused pid started later)."""
    if owner is None or owner["pid"] == os.getpid():
        return False
    start = _process_start(owner["pid"])
    return start is not None and (start == "" or start == str(owner.get("start")))


def _in_use(out: Path, owner: dict | None) -> BenchmarkError:
    who = (f"pid {owner['pid']}, since {owner.get('since', '?')}" if owner is not None
           else "another process")
    return BenchmarkError(f"{out}: in use by another lmcore benchmark ({who}): wait for it to "
                          f"end, or give another --out")


def _lock_folder(out: Path) -> int:
    """Take ``out``'s lock, or raise :class:`BenchmarkError` when another run holds it.

    The lock file holds its owner's pid and start time. It is held with ``flock`` (which the
    kernel releases when its owner dies, ``kill -9`` included), and a recorded owner that is
    still alive is respected even where ``flock`` is not shared (e.g. some network
    filesystems); an owner that is dead, or a pid now another process's, is stale and taken
    over.

    Returns
    -------
    int
        The lock's file descriptor, for :func:`_unlock_folder`.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not Linux or macOS
        fcntl = None
    path = out / LOCK_NAME
    for _ in range(20):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        except OSError as err:
            raise BenchmarkError(f"{path}: cannot create the lock "
                                 f"({err.strerror or err})") from None
        try:
            if fcntl is not None:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError as err:
                    if err.errno not in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES):
                        raise
                    raise _in_use(out, _lock_owner(fd)) from None
            try:  # the previous owner may have removed the file between open and flock
                same = os.fstat(fd).st_ino == os.stat(path).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            owner = _lock_owner(fd)
            if _owner_alive(owner):
                raise _in_use(out, owner)
            record = {"pid": os.getpid(), "start": _process_start(os.getpid()),
                      "since": time.strftime("%Y-%m-%d %H:%M:%S")}
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(record) + "\n").encode(), 0)
            return fd
        except BaseException:
            try:
                os.close(fd)
            except OSError:
                pass
            raise
    raise BenchmarkError(f"{path}: cannot take the lock (it keeps being replaced)")


def _unlock_folder(out: Path, fd: int) -> None:
    """Remove the lock file, then release it."""
    try:
        os.unlink(out / LOCK_NAME)
    except OSError:
        pass
    os.close(fd)


def _has_episodes(log: Path) -> bool:
    """Whether a log holds anything after its header line."""
    try:
        with open(log, "rb") as f:
            f.readline(1 << 16)
            return bool(f.read(1))
    except FileNotFoundError:
        return False


def _read_run_json(path: Path) -> dict:
    """``run.json``'s object, or a one-line :class:`BenchmarkError`."""
    from lmcore.scenarios.files import read_regular_text

    try:
        data = json.loads(read_regular_text(path, _RUN_JSON_BYTES))
    except UnicodeDecodeError:
        raise BenchmarkError(f"{path}: not UTF-8 text: cannot resume") from None
    except RecursionError:
        raise BenchmarkError(f"{path}: arrays or objects nested too deep: cannot resume") from None
    except ValueError as err:
        where = f" (line {err.lineno} column {err.colno})" if hasattr(err, "lineno") else ""
        raise BenchmarkError(f"{path}: not valid JSON{where}: cannot resume") from None
    except OSError as err:
        raise BenchmarkError(f"{path}: {err.strerror or err}: cannot resume") from None
    if not isinstance(data, dict):
        raise BenchmarkError(f"{path}: expected a JSON object (the run's settings): cannot resume")
    return data


_WHOLE = re.compile(r"-?[0-9]{1,18}")


def _whole(text: str) -> int | None:
    return int(text) if _WHOLE.fullmatch(text) else None


def _finite(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and len(text) < 40 else None


def _row_problem(row: list, config: RunConfig, seen: set) -> str | None:
    """What is wrong with one row of ``episodes.csv`` for this run (``None``: nothing).
    Never quotes the file's content, only what the row should hold."""
    if len(row) != len(COLUMNS):
        return f"{len(row)} fields, expected {len(COLUMNS)}"
    r = dict(zip(COLUMNS, row))
    episode = _whole(r["episode"])
    if episode is None:
        return "episode: not a whole number"
    n = config.task_count()
    if not 0 <= episode < n:
        return f"episode {episode} is not in this run (episodes 0 to {n - 1})"
    task = config.task(episode)
    for key, want in (("kind", task.kind), ("index", str(task.index)),
                      ("family", task.family), ("seed", "" if task.seed is None else str(task.seed))):
        if r[key] != want:
            return f"{key}: not that of episode {episode} of this run (expected {want})"
    if r["method"] not in methods():
        return f"method: unknown (expected one of {', '.join(methods())})"
    if (episode, r["method"]) in seen:
        return f"a second {r['method']} row of episode {episode}"
    seen.add((episode, r["method"]))
    classes = CATEGORIES + ("error",)
    if r["class"] not in classes:
        return f"class: unknown (expected one of {', '.join(classes)})"
    if r["class"] == "error":
        return None
    from lmcore.method.simulator import OUTCOMES

    if r["outcome"] not in OUTCOMES:
        return f"outcome: unknown (expected one of {', '.join(OUTCOMES)})"
    for key in ("sensor_range", "eta", "fov_deg", "step", "distance"):
        if _finite(r[key]) is None:
            return f"{key}: not a finite number"
    for key in ("rays", "steps"):
        value = _whole(r[key])
        if value is None or value < 0:
            return f"{key}: not a whole number >= 0"
    if task.kind == "case" and (float(r["sensor_range"]) != task.sensor_range
                                or float(r["eta"]) != task.eta):
        return f"sensor_range and eta: not those of episode {episode} of this run"
    got = {}
    for key in ("stuck_step", "alarm_step", "lead", "peak_step"):
        got[key] = None if r[key] == "" else _whole(r[key])
        if r[key] != "" and got[key] is None:
            return f"{key}: not a whole number"
    for key in ("belief", "peak_belief"):
        if r[key] != "" and not 0.0 <= (_finite(r[key]) if _finite(r[key]) is not None
                                        else -1.0) <= 1.0:
            return f"{key}: not a number in [0, 1]"
    if (r["peak_belief"] == "") != (r["peak_step"] == ""):
        return "peak_belief and peak_step: one without the other"
    score = score_alarm(got["alarm_step"], got["stuck_step"], config.horizon)
    if r["class"] != score.category or got["lead"] != score.lead:
        return (f"class and lead: the alarm and stall steps of the row give {score.category}"
                + ("" if score.lead is None else f" with lead {score.lead}"))
    if registered(r["method"]).score is not None:
        if r["alarm_step"] != "" and r["belief"] == "":
            return "belief: missing for an alarm"
        parts = r["gamma_alarms"].split(";")
        if len(parts) != len(GAMMAS) or any(p != "" and _whole(p) is None for p in parts):
            return f"gamma_alarms: expected {len(GAMMAS)} steps (or empty) separated by ';'"
    return None


def read_checked_rows(path: str | os.PathLike, config: RunConfig) -> list[dict]:
    """The rows of a run's ``episodes.csv`` for ``--resume``, each checked against the run.

    What a killed run leaves is accepted and left out, as by :func:`read_rows`: a torn last
    line (no newline) and an episode with fewer rows than methods. Anything else that a run
    cannot have written (bytes that are not UTF-8, a row of another episode, seed or method,
    a number that is not one, a class its steps do not give) is refused.

    Raises
    ------
    BenchmarkError
        One line naming the file, the line and what is wrong.
    """
    from lmcore.scenarios.files import read_regular_bytes

    path = Path(path)
    # the largest log of MAX_EPISODES episodes with long error messages
    limit = (config.task_count() + 1) * len(methods()) * 2048 + 4096
    try:
        data = read_regular_bytes(path, limit)
    except OSError as err:
        raise BenchmarkError(f"{path}: {err.strerror or err}: cannot resume") from None
    data = data[: data.rfind(b"\n") + 1]  # a torn last line
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[:err.start].count(b"\n") + 1
        raise BenchmarkError(f"{path}: line {line}: not UTF-8 text: cannot resume") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    rows: list[dict] = []
    seen: set = set()
    line = 1
    try:
        if next(reader, None) != list(COLUMNS):
            raise BenchmarkError(f"{path}: line 1: not the header of an episodes.csv "
                                 f"(expected {','.join(COLUMNS[:3])},...): cannot resume")
        line = reader.line_num + 1
        for fields in reader:
            problem = _row_problem(fields, config, seen)
            if problem is not None:
                raise BenchmarkError(f"{path}: line {line}: {problem}: cannot resume")
            rows.append(dict(zip(COLUMNS, fields)))
            line = reader.line_num + 1
    except csv.Error:
        raise BenchmarkError(f"{path}: line {line}: not a CSV row: cannot resume") from None
    by_episode: dict[str, list] = {}
    for r in rows:
        by_episode.setdefault(r["episode"], []).append(r)
    for e, rs in by_episode.items():
        errors = sum(r["class"] == "error" for r in rs)
        if len(rs) == len(methods()) and 0 < errors < len(rs):
            raise BenchmarkError(f"{path}: episode {e}: some rows are errors and some not: "
                                 f"cannot resume")
    return [r for r in rows if len(by_episode[r["episode"]]) == len(methods())]


# =============================================================================================
# Scoring over many episodes
# =============================================================================================


def _num(v) -> float:
    return math.nan if v in ("", None) else float(v)


def _clean(x):
    """JSON-ready: floats rounded to 6 digits, ``nan`` as null, tuples as lists."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return None if not math.isfinite(x) else round(float(x), 6)
    if isinstance(x, np.integer):
        return int(x)
    return x


def _figures(cat: np.ndarray, lead: np.ndarray) -> tuple:
    """Precision, recall and lead quartiles from category codes (CATEGORIES order) and leads."""
    n = np.bincount(cat, minlength=len(CATEGORIES))
    hit, early, false, miss = n[0], n[1], n[2], n[3]
    alarms, stuck = hit + early + false, hit + early + miss
    leads = lead[cat == 0]
    q = np.percentile(leads, [25, 50, 75]) if leads.size else [math.nan] * 3
    return (hit / alarms if alarms else math.nan, hit / stuck if stuck else math.nan,
            float(q[1]), float(q[0]), float(q[2]))


def bootstrap_summary(cats: dict, leads: dict, rng: np.random.Generator,
                      resamples: int = BOOTSTRAP) -> dict:
    """Per method: counts, precision, recall and lead quartiles, each ``[value, low, high]``
    with the bootstrap 95 % interval (percentiles 2.5 and 97.5 of the resampled figure).

    Parameters
    ----------
    cats : dict of str to numpy.ndarray of int, shape (n,)
        Per method, each episode's category as an index into
        :data:`lmcore.analysis.scoring.CATEGORIES`; the same episodes in the same order for every
        method (the resamples are paired).
    leads : dict of str to numpy.ndarray of float, shape (n,)
        Per method, each episode's lead in steps (``nan`` where none).
    rng : numpy.random.Generator
        Draws the resamples.
    resamples : int

    Returns
    -------
    dict
    """
    n = len(next(iter(cats.values()))) if cats else 0
    idx = rng.integers(0, n, size=(resamples, n)) if n else np.zeros((resamples, 0), int)
    out = {}
    for m, cat in cats.items():
        value = _figures(cat, leads[m])
        boot = np.array([_figures(cat[i], leads[m][i]) for i in idx]) if n else None
        entry = {"counts": {c: int(np.sum(cat == k)) for k, c in enumerate(CATEGORIES)}}
        for j, key in enumerate(("precision", "recall", "lead_median", "lead_q1", "lead_q3")):
            if n:
                col = boot[:, j]
                col = col[np.isfinite(col)]
                lo, hi = (np.percentile(col, [2.5, 97.5]) if col.size else (math.nan,) * 2)
            else:
                lo = hi = math.nan
            entry[key] = [value[j], float(lo), float(hi)]
        out[m] = entry
    return out


def calibration(beliefs, stalled, bins: int = CALIBRATION_BINS) -> dict:
    """A reliability diagram: binned belief against the fraction followed by a stall.

    Parameters
    ----------
    beliefs : array_like, shape (n,)
        The belief at each alarm, in [0, 1].
    stalled : array_like of bool, shape (n,)
        Whether a stall followed within ``H`` steps.
    bins : int
        Equal bins over [0, 1]; bin ``k`` holds ``k/bins <= b < (k+1)/bins`` (the last one
        includes 1).

    Returns
    -------
    dict
        ``bins``: per bin ``lo``, ``hi``, ``n``, ``mean_belief``, ``stall_fraction``
        (``nan`` when empty); ``ece``: ``sum_k n_k/n |mean_belief_k - stall_fraction_k|``;
        ``n``.
    """
    b = np.asarray(beliefs, dtype=float)
    y = np.asarray(stalled, dtype=bool)
    k = np.minimum((b * bins).astype(int), bins - 1)
    rows, ece = [], 0.0
    for j in range(bins):
        sel = k == j
        count = int(sel.sum())
        mean_b = float(b[sel].mean()) if count else math.nan
        frac = float(y[sel].mean()) if count else math.nan
        if count:
            ece += count / b.size * abs(mean_b - frac)
        rows.append({"lo": j / bins, "hi": (j + 1) / bins, "n": count, "mean_belief": mean_b,
                     "stall_fraction": frac})
    return {"bins": rows, "ece": ece if b.size else math.nan, "n": int(b.size)}


def _gamma_steps(row: dict) -> list:
    return [None if s == "" else int(s) for s in row["gamma_alarms"].split(";")]


def summarize_rows(rows: list[dict], config: RunConfig) -> dict:
    """``summary.json``: every figure of a run from its rows (strings, as read back).

    The rows are sorted by episode first, so the summary does not depend on the order the
    episodes finished in; the bootstrap draws from a generator seeded with the run seed.
    """
    order = {m: i for i, m in enumerate(methods())}
    rows = sorted(rows, key=lambda r: (int(r["episode"]), order[r["method"]]))
    by_ep: dict[int, dict] = {}
    for r in rows:
        by_ep.setdefault(int(r["episode"]), {})[r["method"]] = r
    errors = [{"episode": e, "seed": m[next(iter(m))]["seed"], "family": m[next(iter(m))]["family"],
               "error": m[next(iter(m))]["error"]}
              for e, m in by_ep.items() if m[next(iter(m))]["class"] == "error"]
    good = {e: m for e, m in by_ep.items() if m[next(iter(m))]["class"] != "error"}
    random_eps = [m for m in good.values() if m[next(iter(m))]["kind"] == "random"]
    code = {c: k for k, c in enumerate(CATEGORIES)}
    H = config.horizon

    def arrays(eps):
        cats = {m: np.array([e[m]["class"] for e in eps]) for m in methods()}
        cats = {m: np.array([code[c] for c in v], dtype=int) for m, v in cats.items()}
        leads = {m: np.array([_num(e[m]["lead"]) for e in eps]) for m in methods()}
        return cats, leads

    summary: dict = {"config": config.to_json(),
                     "episodes": {"random": len([m for m in by_ep.values()
                                                 if m[next(iter(m))]["kind"] == "random"]),
                                  "case": len([m for m in by_ep.values()
                                               if m[next(iter(m))]["kind"] == "case"]),
                                  "errors": len(errors)},
                     "errors": errors}
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 0xB007]))
    cats, leads = arrays(random_eps)
    summary["methods"] = bootstrap_summary(cats, leads, rng)

    # per family: outcomes and the figures (no intervals: the headline carries them)
    fams = {}
    for fam in config.families:
        eps = [e for e in random_eps if e[next(iter(e))]["family"] == fam]
        c, l = arrays(eps)
        outcomes: dict[str, int] = {}
        reasons: dict[str, int] = {}
        for e in eps:
            outcomes[e[next(iter(e))]["outcome"]] = outcomes.get(e[next(iter(e))]["outcome"], 0) + 1
            if e[next(iter(e))]["stuck_reason"]:
                why = e[next(iter(e))]["stuck_reason"]
                reasons[why] = reasons.get(why, 0) + 1
        fams[fam] = {"episodes": len(eps), "outcomes": dict(sorted(outcomes.items())),
                     "stuck_reasons": dict(sorted(reasons.items())),
                     "methods": {m: dict(zip(("precision", "recall", "lead_median", "lead_q1",
                                              "lead_q3"), _figures(c[m], l[m])))
                                 | {"counts": {cc: int(np.sum(c[m] == k))
                                               for k, cc in enumerate(CATEGORIES)}}
                                 for m in methods()} if eps else {}}
    summary["families"] = fams

    # gamma curves from the reduced traces, never by re-simulating
    curves = {}
    for m in scored_methods():
        steps = [_gamma_steps(e[m]) for e in random_eps]
        stuck = [None if e[m]["stuck_step"] == "" else int(e[m]["stuck_step"])
                 for e in random_eps]
        curve = []
        for j, g in enumerate(GAMMAS):
            sc = [score_alarm(s[j], st, H) for s, st in zip(steps, stuck)]
            c = np.array([code[x.category] for x in sc], dtype=int)
            l = np.array([math.nan if x.lead is None else x.lead for x in sc])
            p, r, med, q1, q3 = _figures(c, l)
            curve.append({"gamma": g, "precision": p, "recall": r, "lead_median": med,
                          "lead_q1": q1, "lead_q3": q3,
                          "alarms": int(np.sum((c == 0) | (c == 1) | (c == 2)))})
        curves[m] = curve
    summary["gamma_curves"] = curves

    # calibration: the belief at the alarm, and the peak belief of each episode
    cal = {}
    for m in scored_methods():
        fired = [e[m] for e in random_eps if e[m]["alarm_step"] != ""]
        hit = [r["class"] == "hit" for r in fired]  # a stall within H steps of the alarm
        peaks = [e[m] for e in random_eps if e[m]["peak_belief"] != ""]
        peak_hit = [r["stuck_step"] != "" and 0 <= int(r["stuck_step"]) - int(r["peak_step"])
                    <= H for r in peaks]
        cal[m] = {"at_alarm": calibration([float(r["belief"]) for r in fired], hit),
                  "at_peak": calibration([float(r["peak_belief"]) for r in peaks], peak_hit)}
    summary["calibration"] = cal

    # sensitivity: sensor range x eta per family (random draws), and the paper's cases
    sens = {}
    ranges, etas = config.ranges.sensor_range, config.ranges.eta
    for fam in config.families:
        eps = [e for e in random_eps if e[next(iter(e))]["family"] == fam]
        grid = {}
        for m in methods():
            recall = np.full((len(ranges), len(etas)), math.nan)
            lead = np.full_like(recall, math.nan)
            count = np.zeros_like(recall)
            for i, rho0 in enumerate(ranges):
                for j, eta in enumerate(etas):
                    cell = [e[m] for e in eps if float(e[m]["sensor_range"]) == rho0
                            and _num(e[m]["eta"]) == eta * (OFFICE_ETA_SCALE if fam == "office" else 1.0)]
                    stuck = [r for r in cell if r["class"] in ("hit", "early", "miss")]
                    hits = [int(r["lead"]) for r in stuck if r["class"] == "hit"]
                    count[i, j] = len(cell)
                    if stuck:
                        recall[i, j] = len(hits) / len(stuck)
                    if hits:
                        lead[i, j] = float(np.median(hits))
            grid[m] = {"recall": recall.tolist(), "lead_median": lead.tolist(),
                       "episodes": count.astype(int).tolist()}
        sens[fam] = grid
    cases = {}
    for case in CASES:
        eps = [e for e in good.values() if e[next(iter(e))]["family"] == f"case:{case}"]
        if not eps:
            continue
        table = {}
        for m in methods():
            lead = np.full((len(CASE_RANGES), len(CASE_ETAS)), math.nan)
            stall = np.full_like(lead, math.nan)
            for e in eps:
                r = e[m]
                i, j = CASE_RANGES.index(float(r["sensor_range"])), CASE_ETAS.index(float(r["eta"]))
                stall[i, j] = _num(r["stuck_step"])
                if r["class"] in ("hit", "early"):
                    lead[i, j] = float(r["lead"])
            table[m] = {"lead": lead.tolist(), "stuck_step": stall.tolist()}
        # the Bayesian lead over gamma at each cell, from the reduced trace
        by_gamma = np.full((len(GAMMAS), len(CASE_RANGES), len(CASE_ETAS)), math.nan)
        for e in eps:
            r = e["dbf"]
            i, j = CASE_RANGES.index(float(r["sensor_range"])), CASE_ETAS.index(float(r["eta"]))
            if r["stuck_step"] != "":
                for k, s in enumerate(_gamma_steps(r)):
                    if s is not None and s <= int(r["stuck_step"]):
                        by_gamma[k, i, j] = int(r["stuck_step"]) - s
        table["dbf_lead_by_gamma"] = by_gamma.tolist()
        cases[case] = table
    fam_gamma = {}
    for fam in config.families:
        eps = [e for e in random_eps if e[next(iter(e))]["family"] == fam]
        rec = []
        for j in range(len(GAMMAS)):
            sc = [score_alarm(_gamma_steps(e["dbf"])[j],
                              None if e["dbf"]["stuck_step"] == "" else int(e["dbf"]["stuck_step"]),
                              H) for e in eps]
            stuck = [x for x in sc if x.category in ("hit", "early", "miss")]
            rec.append(sum(x.category == "hit" for x in stuck) / len(stuck) if stuck else math.nan)
        fam_gamma[fam] = rec
    summary["sensitivity"] = {"ranges": list(ranges), "etas": list(etas),
                              "families": sens, "case_ranges": list(CASE_RANGES),
                              "case_etas": list(CASE_ETAS), "cases": cases,
                              "gammas": list(GAMMAS), "dbf_recall_by_gamma": fam_gamma}
    return _clean(summary)


def format_table(summary: dict) -> str:
    """The headline table: per method precision, recall and median lead with 95 % intervals."""
    def iv(v, pct=False):
        if v[0] is None:
            return "n/a"
        f = (lambda x: f"{100 * x:.1f}") if pct else (lambda x: f"{x:.0f}")
        lo = "?" if v[1] is None else f(v[1])
        hi = "?" if v[2] is None else f(v[2])
        return f"{f(v[0])} [{lo}, {hi}]"

    lines = [["method", "precision %", "recall %", "median lead (steps)", "hit", "early",
              "false", "miss", "quiet"]]
    for m, label in methods().items():
        s = summary["methods"][m]
        c = s["counts"]
        lines.append([label, iv(s["precision"], True), iv(s["recall"], True),
                      iv(s["lead_median"]), str(c["hit"]), str(c["early"]),
                      str(c["false_alarm"]), str(c["miss"]), str(c["quiet"])])
    widths = [max(len(r[i]) for r in lines) for i in range(len(lines[0]))]
    fmt = lambda r: " | ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip()
    return "\n".join([fmt(lines[0]), "-+-".join("-" * w for w in widths)]
                     + [fmt(r) for r in lines[1:]])


# =============================================================================================
# Running
# =============================================================================================


def _chunks(tasks, size: int):
    """The tasks in lists of ``size``, made as they are asked for (a run of
    :data:`MAX_EPISODES` never holds its task list)."""
    tasks = iter(tasks)
    while True:
        chunk = list(islice(tasks, size))
        if not chunk:
            return
        yield chunk


def _die_with_parent(parent: int) -> None:
    """End this worker process when its parent, the benchmark, dies (a ``kill -9`` leaves no
    one to stop the pool): Linux's ``PR_SET_PDEATHSIG``, and a thread that watches
    ``os.getppid()`` (the parent's death re-parents the worker) on every platform."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # it died before this line
        os._exit(1)

    def watch():
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="lmcore-parent-watch", daemon=True).start()


def _worker_start(parent: int, lock_fd: int | None) -> None:
    """Initializer of the local pool's workers."""
    if lock_fd is not None:  # a forked worker's copy of the folder's lock
        try:
            os.close(lock_fd)
        except OSError:
            pass
    _die_with_parent(parent)


def _local_results(chunks, config_json, jobs, lock_fd=None):
    """Yield each chunk's results as it finishes, from ``jobs`` local processes (at most
    ``4 jobs`` chunks in flight)."""
    if jobs <= 1:
        for chunk in chunks:
            yield chunk, run_chunk(chunk, config_json)
        return
    # Forked workers start with this process's modules imported (numba's kernels included),
    # where spawned ones import everything again (~2-5 s each on a busy machine); fork where
    # the platform has it (Linux), spawn elsewhere.
    from lmcore.method import simulator  # noqa: F401
    from lmcore.predictors import dbf, method1, method2  # noqa: F401  (imported before the fork)

    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    ctx = multiprocessing.get_context(method)
    chunks = iter(chunks)
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_start,
                             initargs=(os.getpid(), lock_fd if method == "fork" else None)) as pool:
        pending = {}

        def fill():
            while len(pending) < 4 * jobs:
                chunk = next(chunks, None)
                if chunk is None:
                    return
                pending[pool.submit(run_chunk, chunk, config_json)] = chunk

        fill()
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                chunk = pending.pop(fut)
                yield chunk, _result_or_errors(fut, chunk)
            fill()


def _dask_results(chunks, config_json, client, workers: int = 1):
    """Yield each chunk's results as it finishes, from a Dask distributed client (at most
    ``4 workers`` chunks in flight)."""
    from distributed import as_completed as dask_completed

    chunks = iter(chunks)
    first = list(islice(chunks, 4 * max(1, workers)))
    if not first:
        return
    futures = client.map(run_chunk, first, config_json=config_json, pure=False)
    owner = {f.key: chunk for f, chunk in zip(futures, first)}
    running = dask_completed(futures)
    del futures, first
    for fut in running:
        chunk = owner.pop(fut.key)
        result = _result_or_errors(fut, chunk)
        fut.release()
        nxt = next(chunks, None)
        if nxt is not None:
            new = client.submit(run_chunk, nxt, config_json=config_json, pure=False)
            owner[new.key] = nxt
            running.add(new)
        yield chunk, result


def _result_or_errors(fut, chunk):
    """A chunk's rows and CPU time, or error rows for each of its tasks when its worker
    died."""
    try:
        return fut.result()
    except Exception as err:  # a worker lost (killed, out of memory): recorded, not dropped
        message = f"worker failed: {type(err).__name__}: {err}".replace("\n", " ")[:300]
        return [[{"episode": t.episode, "kind": t.kind, "index": t.index, "seed": t.seed,
                  "family": t.family, "method": m, "class": "error", "error": message}
                 for m in methods()] for t in chunk], 0.0


@dataclass
class RunResult:
    """What :func:`run_benchmark` did.

    Attributes
    ----------
    summary : dict
        ``summary.json``'s object.
    ran : int
        Episodes simulated by this call (the rest were already done).
    seconds : float
        Wall-clock time of the simulation (start of the workers included).
    workers : int
        Local processes or Dask workers.
    cpu_s : float
        The workers' CPU time for the episodes, seconds.
    figures : list of str
        The PNG files written.
    """

    summary: dict
    ran: int
    seconds: float
    workers: int
    cpu_s: float = 0.0
    figures: list = field(default_factory=list)


def run_benchmark(config: RunConfig, out: str | os.PathLike, jobs: int = 1,
                  scheduler: str | None = None, resume: bool = False, progress: bool = True,
                  figures: bool = True, chunk_size: int = 8, client=None,
                  retry_errors: bool = False, overwrite: bool = False) -> RunResult:
    """Run (or complete) a benchmark and write its files into ``out``.

    The folder is locked for the run (:data:`LOCK_NAME`, holding this process's pid and
    start time): a second run on it is refused while this one lives, and a lock left by a
    run that died (``kill -9``) is taken over. The local pool's workers end when this process
    dies.

    Parameters
    ----------
    config : RunConfig
        At most :data:`MAX_EPISODES` random episodes.
    out : path-like
        Folder of ``episodes.csv``, ``run.json``, ``summary.json`` and the figures.
    jobs : int
        Local processes (1: in this process). Ignored with ``scheduler`` or ``client``.
    scheduler : str, optional
        Address of a Dask distributed scheduler, e.g. ``tcp://127.0.0.1:8786``.
    resume : bool
        Keep the finished episodes of ``out/episodes.csv`` and run only the others; the
        configuration must equal ``out/run.json``'s, and every row is checked
        (:func:`read_checked_rows`). An episode recorded as an error counts as finished (its
        error stays in the summary), unless ``retry_errors``.
    progress : bool
        A tqdm bar on stderr.
    figures : bool
        Write the PNG figures.
    chunk_size : int
        Episodes per work item sent to a worker.
    client : distributed.Client, optional
        An existing client (instead of ``scheduler``).
    retry_errors : bool
        With ``resume``: run the episodes recorded as errors again (e.g. after a fix, or an
        error of the host such as a ``MemoryError``); their old rows are dropped.
    overwrite : bool
        Without ``resume``: replace an ``episodes.csv`` that holds episodes (refused
        otherwise).

    Returns
    -------
    RunResult

    Raises
    ------
    BenchmarkError
        In one line: ``--resume`` with another configuration or a damaged folder,
        ``retry_errors`` without ``resume``, ``resume`` with ``overwrite``, a finished run
        without ``overwrite``, too many episodes, a folder in use, or a scheduler that cannot
        be reached.
    """
    if retry_errors and not resume:
        raise BenchmarkError("--retry-errors completes a run: it needs --resume")
    if resume and overwrite:
        raise BenchmarkError("--resume keeps the run's episodes and --overwrite replaces them: "
                             "give one of them")
    if not 0 <= config.episodes <= MAX_EPISODES:
        raise BenchmarkError(f"--episodes {config.episodes}: at most {MAX_EPISODES:,} random "
                             f"episodes per run (the end of a run holds every row in memory, "
                             f"~16 kB per episode); run more seeds for a larger study")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lock = _lock_folder(out)
    own_client = None
    bar = None
    try:
        log, run_json = out / "episodes.csv", out / "run.json"
        config_json = config.to_json()
        done: list[dict] = []
        if resume and log.exists():
            if not run_json.exists():
                raise BenchmarkError(f"{out}: no run.json: nothing to resume")
            before = _read_run_json(run_json)
            if before != config_json:
                diff = sorted(k for k in config_json if before.get(k) != config_json[k])
                raise BenchmarkError(f"{out}: --resume needs the settings of the run it "
                                     f"completes (they differ in: "
                                     f"{', '.join(diff) or 'keys of their own'})")
            done = read_checked_rows(log, config)
            if retry_errors:
                failed = {r["episode"] for r in done if r["class"] == "error"}
                done = [r for r in done if r["episode"] not in failed]
        elif not resume and not overwrite and _has_episodes(log):
            raise BenchmarkError(f"{log}: holds the episodes of a run: complete it with "
                                 f"--resume, or replace it with --overwrite")
        if scheduler is not None and client is None:
            try:
                from distributed import Client

                client = own_client = Client(scheduler, timeout=10)
            except Exception as err:  # a bad address (ValueError), unreachable (OSError), ...
                why = f"{type(err).__name__}: {err}".replace("\n", " ")[:200]
                raise BenchmarkError(f"--scheduler {scheduler}: cannot connect ({why})") from None
        _write_atomic(run_json, json.dumps(config_json, indent=2, sort_keys=True) + "\n")
        # the log holds exactly the complete episodes before anything is appended
        _write_atomic(log, _header() + _csv_text(done))
        finished = {int(r["episode"]) for r in done}
        del done
        todo = (t for t in config.iter_tasks() if t.episode not in finished)
        chunks = _chunks(todo, chunk_size)

        if progress:
            from tqdm import tqdm

            tqdm.monitor_interval = 0  # no monitor thread (the local workers are forked)
            bar = tqdm(total=config.task_count(), initial=len(finished), unit="ep",
                       desc="benchmark", file=sys.stderr, smoothing=0.1)
            bar.refresh()
        t0 = time.perf_counter()
        ran = 0
        cpu_s = 0.0
        if client is not None:
            workers = len(client.scheduler_info()["workers"])
            results = _dask_results(chunks, config_json, client, workers)
        else:
            workers = max(1, jobs)
            results = _local_results(chunks, config_json, jobs, lock)
        with open(log, "a", encoding="utf-8") as f:
            for _chunk, (per_task, chunk_cpu) in results:
                cpu_s += chunk_cpu
                for task_rows in per_task:
                    f.write(_csv_text(task_rows))  # one write per episode: whole rows
                ran += len(per_task)
                f.flush()
                os.fsync(f.fileno())
                if bar is not None:
                    bar.update(len(per_task))
        if bar is not None:
            bar.close()
            bar = None
        seconds = time.perf_counter() - t0

        rows = read_rows(log)
        order = {m: i for i, m in enumerate(methods())}
        rows.sort(key=lambda r: (int(r["episode"]), order[r["method"]]))
        _write_atomic(log, _header() + "".join(_csv_text([r]) for r in rows))
        summary = summarize_rows(rows, config)
        del rows
        _write_atomic(out / "summary.json", json.dumps(summary, indent=1, sort_keys=True) + "\n")
        written = []
        if figures:
            from lmcore.analysis.benchmark_figures import all_figures

            for name, fig in all_figures(summary).items():
                buf = io.BytesIO()
                fig.savefig(buf, format="png", dpi=100)
                _write_atomic(out / name, buf.getvalue())
                written.append(name)
    finally:
        if bar is not None:
            bar.close()
        if own_client is not None:
            own_client.close()
        _unlock_folder(out, lock)
    return RunResult(summary, ran, seconds, workers, cpu_s, written)


def compare_schedulers(config: RunConfig, jobs: int = 2, rounds: int = 3,
                       progress: bool = True) -> dict:
    """Time the same episodes on ``jobs`` local processes and on a Dask ``LocalCluster`` of
    ``jobs`` single-threaded worker processes, in alternated pairs.

    Each side is timed from the start of its workers (a fresh pool or a fresh cluster, so
    both start cold) to its last episode, into temporary folders. The pairs alternate which
    side goes first (local first in even rounds), so a drift of the host's speed, which on a
    shared machine moves by a third within seconds, favours neither; the ratio is that of
    the medians. The summaries of every run must be equal.

    Returns
    -------
    dict
        ``episodes``; ``local_s`` and ``dask_s`` (lists, wall-clock seconds per round);
        ``dask_startup_s`` (the cluster's start, per round, included in ``dask_s``);
        ``ratio`` (median ``dask_s`` / median ``local_s``); ``identical``.
    """
    import tempfile

    from distributed import Client, LocalCluster

    local_s, dask_s, startup, summaries = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(rounds):
            for side in (("local", "dask") if k % 2 == 0 else ("dask", "local")):
                where = Path(tmp) / f"{side}{k}"
                t0 = time.perf_counter()
                if side == "local":
                    res = run_benchmark(config, where, jobs=jobs, progress=progress,
                                        figures=False)
                    local_s.append(time.perf_counter() - t0)
                else:
                    with LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                      dashboard_address=None, host="127.0.0.1") as cluster, \
                            Client(cluster) as client:
                        startup.append(time.perf_counter() - t0)
                        res = run_benchmark(config, where, client=client, progress=progress,
                                            figures=False)
                    dask_s.append(time.perf_counter() - t0)
                summaries.append(res.summary)
    return {"episodes": config.task_count(), "local_s": local_s, "dask_s": dask_s,
            "dask_startup_s": startup,
            "ratio": float(np.median(dask_s) / np.median(local_s)),
            "identical": all(s == summaries[0] for s in summaries)}
