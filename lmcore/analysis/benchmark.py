"""Can the vehicle see the trap coming? ``lmcore benchmark``, the honest way (method.md section 7).

A run has two splits of seeded random worlds, drawn the same way from different seeds:

* the **development split** (``--dev-seed``, :data:`DEV_SEED`) on which every method's free
  parameters are chosen by the one rule of :func:`lmcore.analysis.evaluation.tune` (the
  highest recall at precision >= 0.9), written to ``tuning.json``;
* the **test split** (``--seed``, :data:`TEST_SEED`, stated in the README before the bundled
  run), never used for a choice and evaluated once, with the tuned parameters and with the
  defaults.

Episode ``i`` of a split seeded ``S`` is the world :func:`lmcore.analysis.worlds.generate_world`
draws for family ``families[i % len(families)]`` from :func:`lmcore.analysis.worlds.episode_seed`
``(S, i)``: its result depends on ``(S, i)`` alone, never on the worker, the worker count or
the scheduler. Every variant of every method (:mod:`lmcore.analysis.methods`) observes the
same trajectory; its per-step score is stored as the first step at which its running maximum
reaches each threshold of its grid, so every operating point (and so the tuning, the
precision-recall curves and every table) is computed from ``episodes.csv`` without
re-simulating.

Scoring (:mod:`lmcore.analysis.evaluation`): a hit needs lead >= 1 and at most ``H`` steps
(``--horizon``, default :data:`lmcore.analysis.evaluation.HORIZON`); an alarm on the stall step
is "at the stall", not a hit; stalls before step 10 are left out and reported apart.
Intervals: :data:`BOOTSTRAP` resamples of the test episodes, within each family, the same
resamples for every method (paired).

Files (``--out DIR``): ``episodes.csv`` (one row per episode, appended and flushed as episodes
finish, so a killed run keeps them; when the run ends it is rewritten sorted and compressed as
``episodes.csv.gz``), ``run.json`` (the run's configuration, checked by ``--resume``),
``tuning.json`` (the development split's choices), ``summary.json`` (every figure;
byte-identical for any worker count and scheduler) and the PNG figures. Every file but the
appended log is written to a temporary file and renamed. While a run lives the folder is
locked (:data:`LOCK_NAME`); a finished run is replaced only with ``overwrite``; ``--resume``
checks every row (:func:`read_checked_rows`). A run has at most :data:`MAX_EPISODES`
episodes; its tasks are made as they are needed.
"""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
import csv
from dataclasses import asdict, dataclass, field
import errno
import gzip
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

from lmcore.analysis import evaluation as ev
from lmcore.analysis.methods import GAMMAS, methods, method_colours, scored_methods, variants
from lmcore.analysis.worlds import FAMILIES, WorldRanges, episode_seed, generate_world, world_scenario
from lmcore.scenarios.files import write_atomically

__all__ = ["GAMMAS", "DEV_SEED", "TEST_SEED", "SPLITS", "BALANCE_WARN", "BOOTSTRAP",
           "methods", "method_colours", "base_columns", "columns", "RunConfig", "Task",
           "simulate_task", "run_task", "run_chunk", "read_rows", "read_checked_rows",
           "EpisodeTable", "summarize_rows", "format_table", "run_benchmark", "RunResult",
           "json_ready",
           "BenchmarkError", "compare_schedulers", "MAX_EPISODES", "LOCK_NAME",
           "stall_rate_interval", "TUNING_RULE", "tune_all", "variant_scores"]

#: The development split's seed (the bundled run's; every choice is made on it).
DEV_SEED = 1

#: The test split's seed, pre-registered: stated in the README before the bundled run and
#: never used for a choice. 2027 was the test split of our predictors' first version; after
#: it had been read, the look-ahead's imagined sensor was corrected (on the development
#: split), so the corrected version is judged on a split no one has looked at.
TEST_SEED = 2028

#: The splits, in episode order.
SPLITS = ("dev", "test")

#: A family whose stall rate is clearly outside this band (its 95 % interval entirely
#: outside) is warned about; the generator aims at 40-60 %.
BALANCE_WARN = (0.3, 0.7)

#: The one rule every method's free parameters are chosen by, on the development split
#: (:func:`lmcore.analysis.evaluation.tune`).
TUNING_RULE = (f"the highest recall among the operating points whose precision is at least "
               f"{ev.PRECISION_TARGET:g} with 95 % confidence (the low end of its Wilson "
               f"interval; ties: the larger median lead, then the first); if none is, the "
               f"highest such low end (ties: the higher recall)")

#: Bootstrap resamples of every interval.
BOOTSTRAP = 1000

#: Episodes per run at most, both splits together. The end of a run holds every row in memory
#: to sort the log and compute the summary (~3 kB per episode), far within the stated 2.5 GB
#: (:data:`lmcore.scenarios.limits.MEMORY_BOUND_BYTES`); a larger study is several runs.
MAX_EPISODES = 100_000

#: The lock file of a folder in use (``--out``): the owner's pid and start time, as JSON.
LOCK_NAME = "benchmark.lock"

#: Bytes of ``run.json`` read at most.
_RUN_JSON_BYTES = 1_000_000


def base_columns() -> tuple[str, ...]:
    """The columns of ``episodes.csv`` every episode has (before the variants')."""
    return ("episode", "split", "index", "seed", "family", "sensor_range", "eta", "fov_deg",
            "rays", "apf_step", "distance", "world", "outcome", "steps", "stuck_step",
            "stuck_reason", "stall_x", "stall_y", "error")


def columns() -> tuple[str, ...]:
    """Every column of ``episodes.csv``: :func:`base_columns`, then per variant its
    crossings (``name``: the first step the score's running maximum reaches each threshold,
    ``;``-separated, empty for never) and, for a variant that locates the trap, ``name_xlm``
    (``step:x:y`` of ``X_lm`` at each distinct crossing step, ``|``-separated) and
    ``name_peak`` (``belief:step`` of the peak score), and for a variant whose score is a
    probability ``name_rel``: its reliability counts over all steps
    (:func:`lmcore.analysis.evaluation.reliability_counts`, ``n:stalls:sum`` per bin,
    ``;``-separated)."""
    out = list(base_columns())
    for v in variants().values():
        out.append(v.name)
        if v.locates:
            out += [f"{v.name}_xlm", f"{v.name}_peak"]
        if v.probability:
            out.append(f"{v.name}_rel")
    return tuple(out)


class BenchmarkError(ValueError):
    """A run that cannot be done as asked (e.g. ``--resume`` with other settings)."""


@dataclass(frozen=True)
class Task:
    """One episode of a run.

    Attributes
    ----------
    episode : int
        Its number in the run (the development split first, then the test split).
    split : str
        ``"dev"`` or ``"test"``.
    index : int
        The episode index ``i`` of its split's seed.
    family : str
        The world family.
    seed : int
        The world's seed, ``episode_seed(split seed, index)``.
    """

    episode: int
    split: str
    index: int
    family: str
    seed: int


@dataclass(frozen=True)
class RunConfig:
    """What a run computes: everything its results depend on (``run.json``).

    Parameters
    ----------
    episodes : int
        Test episodes.
    seed : int
        The test split's seed.
    dev_episodes : int
        Development episodes (``None``: as many as ``episodes``).
    dev_seed : int
        The development split's seed; must differ from ``seed``.
    families : tuple of str
        Families cycled through (episode ``i`` has ``families[i % len]``).
    ranges : WorldRanges
        Where the world parameters are drawn from.
    horizon : int
        ``H`` of the scoring, steps.
    """

    episodes: int
    seed: int = TEST_SEED
    dev_episodes: int | None = None
    dev_seed: int = DEV_SEED
    families: tuple = FAMILIES
    ranges: WorldRanges = WorldRanges()
    horizon: int = ev.HORIZON

    def __post_init__(self):
        if self.dev_episodes is None:
            object.__setattr__(self, "dev_episodes", self.episodes)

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

    def split_seed(self, split: str) -> int:
        """The seed of a split."""
        return self.dev_seed if split == "dev" else self.seed

    def tasks(self) -> list[Task]:
        """Every task of the run, in episode order (a list: :meth:`iter_tasks` streams them)."""
        return list(self.iter_tasks())

    def task_count(self) -> int:
        """How many tasks the run has (both splits)."""
        return self.dev_episodes + self.episodes

    def task(self, episode: int) -> Task:
        """The task of one episode number (``0 <= episode <`` :meth:`task_count`)."""
        if not 0 <= episode < self.task_count():
            raise IndexError(episode)
        split, i = (("dev", episode) if episode < self.dev_episodes
                    else ("test", episode - self.dev_episodes))
        return Task(episode, split, i, self.families[i % len(self.families)],
                    episode_seed(self.split_seed(split), i))

    def iter_tasks(self):
        """Every task of the run, in episode order, made one at a time."""
        return (self.task(e) for e in range(self.task_count()))


# =============================================================================================
# One episode
# =============================================================================================


def _predictors(scenario) -> dict:
    """A predictor for every variant that runs a registered one, with the variant's
    parameters (never halting: they all observe the same trajectory)."""
    from lmcore.predictors import spec

    made = {}
    for v in variants().values():
        if v.predictor is None:
            continue
        s = spec(v.predictor)
        params = scenario.params(s.name)
        if v.change is not None:
            params = v.change(params)
        made[v.name] = s.make(params, keep_areas=False)
        if hasattr(made[v.name], "adopt"):  # the hazard reads the variants made before it
            made[v.name].adopt({k: p for k, p in made.items() if k != v.name})
    return made


def simulate_task(task: Task, config: RunConfig):
    """The scenario and the simulated episode of a task, every variant observing.

    Returns
    -------
    scenario : Scenario
    episode : Episode
        Its ``predictors`` are keyed by variant name.
    world_params : dict
        The family's own drawn parameters (e.g. ``gap_width``).
    """
    from lmcore.method.simulator import simulate

    world = generate_world(task.family, task.seed, config.ranges)
    scenario = world_scenario(world)
    extra = {k: v for k, v in world.params.items()
             if k not in ("sensor_range", "eta", "fov_deg", "rays", "step", "distance")}
    ep = simulate(scenario.grid, scenario.start, scenario.goal, apf=scenario.apf,
                  lidar=scenario.lidar, predictors=_predictors(scenario),
                  max_steps=scenario.max_steps, stuck=scenario.stuck, vehicle=scenario.vehicle)
    return scenario, ep, extra


class _Timed:
    """A predictor whose ``observe`` calls are timed (``seconds``); everything else is the
    predictor's own."""

    def __init__(self, predictor):
        self.predictor, self.seconds = predictor, 0.0

    def __getattr__(self, name):
        return getattr(self.predictor, name)

    def reset(self, context) -> None:
        self.predictor.reset(context)

    def observe(self, record):
        t0 = time.perf_counter()
        try:
            return self.predictor.observe(record)
        finally:
            self.seconds += time.perf_counter() - t0


def predictor_costs(config: RunConfig, episodes: int = 12) -> dict:
    """Each variant's time per step, in this process, on the first development episodes.

    A measurement for the benchmark's footer (it moves with the machine's load), not a
    figure of ``summary.json``. The compiled kernels are timed, as a run's workers use
    them after their first episodes (the first episode is run once untimed, to compile).
    The hazard's time is its own: its sources (the DBF, Methods I and II, the look-ahead)
    are timed as their variants.

    Returns
    -------
    dict
        ``steps`` (the steps timed) and ``us_per_step``: variant name -> microseconds.
    """
    from lmcore.fastpath import HAVE_NUMBA, Warmup

    totals: dict = {}
    steps = 0
    warm, Warmup.enabled = Warmup.enabled, not HAVE_NUMBA
    try:
        _timed_episode(config, 0)  # compiles
        for e in range(min(episodes, config.dev_episodes)):
            n, seconds = _timed_episode(config, e)
            steps += n
            for k, v in seconds.items():
                totals[k] = totals.get(k, 0.0) + v
    finally:
        Warmup.enabled = warm
    return {"steps": steps,
            "us_per_step": {k: 1e6 * v / max(steps, 1) for k, v in totals.items()}}


def _timed_episode(config: RunConfig, e: int) -> tuple[int, dict]:
    """Episode ``e`` of ``config`` with every variant timed: its steps, and the seconds
    each variant's ``observe`` took."""
    from lmcore.method.simulator import simulate

    task = config.task(e)
    scenario = world_scenario(generate_world(task.family, task.seed, config.ranges))
    timed = {k: _Timed(p) for k, p in _predictors(scenario).items()}
    ep = simulate(scenario.grid, scenario.start, scenario.goal, apf=scenario.apf,
                  lidar=scenario.lidar, predictors=timed, max_steps=scenario.max_steps,
                  stuck=scenario.stuck, vehicle=scenario.vehicle)
    return len(ep.records), {k: p.seconds for k, p in timed.items()}


def _steps_text(steps) -> str:
    return ";".join("" if s < 0 else str(int(s)) for s in steps)


def _round(v: float, digits: int = 4) -> str:
    return repr(round(float(v), digits))


def variant_scores(ep, scenario) -> dict:
    """Every variant's per-step score in one simulated episode.

    Returns
    -------
    dict of str to (numpy.ndarray of int, numpy.ndarray of float)
        Per variant, the steps and the scores (``nan``: no alarm at any threshold).
    """
    out = {}
    for v in variants().values():
        p = ep.predictors.get(v.name)
        context = getattr(p, "context", None)  # a registered predictor need not keep it
        if context is None:
            context = _Context(scenario)
        out[v.name] = v.score(p, ep.records, context)
    return out


@dataclass(frozen=True)
class _Context:
    """What a baseline's score may read of the episode besides the records (the sensor)."""

    scenario: object

    @property
    def lidar(self):
        return self.scenario.lidar


def run_task(task: Task, config: RunConfig) -> dict:
    """Simulate one task and reduce every variant's score: its row of ``episodes.csv``.

    An exception is caught and recorded (its message in ``error``), never dropped.

    Returns
    -------
    dict
        Keyed by :func:`columns` (missing keys are empty).
    """
    from lmcore.analysis.baselines import first_crossings

    row = {"episode": task.episode, "split": task.split, "index": task.index,
           "seed": task.seed, "family": task.family}
    try:
        scenario, ep, extra = simulate_task(task, config)
        scores = variant_scores(ep, scenario)
    except Exception as err:  # recorded with its seed, never silently dropped
        row["error"] = f"{type(err).__name__}: {err}".replace("\n", " ")[:300]
        return row
    row.update(sensor_range=scenario.lidar.range, eta=scenario.apf.eta,
               fov_deg=scenario.lidar.fov_deg, rays=scenario.lidar.n_rays,
               apf_step=scenario.apf.step,  # not "step": the trivial baseline's column
               distance=round(float(np.hypot(*(scenario.goal - scenario.start))), 6),
               world=json.dumps({k: (round(v, 6) if isinstance(v, float) else v)
                                 for k, v in extra.items()}, sort_keys=True),
               outcome=ep.outcome, steps=ep.steps, stuck_step=ep.stuck_step,
               stuck_reason=ep.stuck_reason)
    if ep.stuck_step is not None:
        row["stall_x"], row["stall_y"] = (_round(c, 6) for c in ep.final_position)
    for v in variants().values():
        steps, score = scores[v.name]
        crossing = np.asarray(first_crossings(score, steps, v.thresholds), dtype=int)
        row[v.name] = _steps_text(crossing)
        if v.locates:
            recs = {r.t: r for r in ep.predictors[v.name].records}
            places = []
            for s in sorted({int(c) for c in crossing if c >= 0}):
                x = recs[s].x_lm
                if x is not None:
                    places.append(f"{s}:{_round(x[0])}:{_round(x[1])}")
            row[f"{v.name}_xlm"] = "|".join(places)
            if np.isfinite(score).any():
                k = int(np.nanargmax(score))
                row[f"{v.name}_peak"] = f"{_round(score[k], 6)}:{int(steps[k])}"
        if v.probability:  # against its own horizon (the hazard's h), else H
            own = getattr(ep.predictors.get(v.name), "probability_horizon", None)
            rel = ev.reliability_counts(score, steps, -1 if ep.stuck_step is None
                                        else int(ep.stuck_step),
                                        horizon=own or config.horizon)
            row[f"{v.name}_rel"] = ";".join(f"{int(a)}:{int(b)}:{_round(c, 4)}"
                                            for a, b, c in rel)
    return row


def run_chunk(tasks: list, config_json: dict) -> tuple[list[dict], float]:
    """Run several tasks in a worker (process pool or Dask).

    Returns
    -------
    rows : list of dict
        Each task's row (:func:`run_task`), in the order of ``tasks``.
    cpu_s : float
        The worker's CPU time for them, seconds (``time.process_time``).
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
    cols = columns()
    writer = csv.DictWriter(buf, cols, lineterminator="\n")
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row[k] for k in cols})
    return buf.getvalue()


def _header() -> str:
    return ",".join(columns()) + "\n"


def _log_text(path: Path) -> str:
    """The text of a log, plain or gzip-compressed (``.gz``)."""
    if path.suffix == ".gz":
        with gzip.open(path, "rt", encoding="utf-8", newline="") as f:
            return f.read()
    return path.read_text(encoding="utf-8")


def read_rows(path: str | os.PathLike) -> list[dict]:
    """The rows of an ``episodes.csv`` (or ``episodes.csv.gz``), complete lines only.

    A run killed while writing may leave a torn last line: it is left out (the episode is
    redone by ``--resume``).

    Returns
    -------
    list of dict
        Values as strings (``""`` for none), in file order.
    """
    text = _log_text(Path(path))
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a torn last line
    return [r for r in csv.DictReader(io.StringIO(text))
            if None not in r and None not in r.values()]


def _write_atomic(path: Path, data: str | bytes) -> None:
    """Write a file whole or not at all (:func:`lmcore.scenarios.files.write_atomically`)."""
    if isinstance(data, bytes):
        write_atomically(path, lambda tmp: tmp.write_bytes(data))
    else:
        write_atomically(path, lambda tmp: tmp.write_text(data, encoding="utf-8"))


def _gzip_bytes(text: str) -> bytes:
    """Deterministic gzip (no time stamp, no file name): the same rows give the same bytes."""
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0, compresslevel=9) as f:
        f.write(text.encode("utf-8"))
    return buf.getvalue()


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


def _has_episodes(out: Path) -> bool:
    """Whether a folder holds a run's episodes: a log with anything after its header line,
    or the compressed log of a finished run."""
    if (out / "episodes.csv.gz").exists():
        return True
    try:
        with open(out / "episodes.csv", "rb") as f:
            f.readline(1 << 16)
            return bool(f.read(1))
    except FileNotFoundError:
        return False


_WHOLE = re.compile(r"-?[0-9]{1,18}")


def _whole(text: str) -> int | None:
    return int(text) if _WHOLE.fullmatch(text) else None


def _finite(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and len(text) < 40 else None


def _crossings_problem(text: str, count: int, steps: int) -> str | None:
    """What is wrong with a crossings field (``None``: nothing)."""
    parts = text.split(";")
    if len(parts) != count:
        return f"expected {count} steps (or empty) separated by ';'"
    last, ended = -1, False
    for p in parts:
        if p == "":
            ended = True
            continue
        s = _whole(p)
        if s is None or not 0 <= s <= steps:
            return f"a step that is not a whole number in 0 to {steps}"
        if ended or s < last:
            return "steps that do not grow with the threshold"
        last = s
    return None


def _row_problem(row: list, config: RunConfig, seen: set) -> str | None:
    """What is wrong with one row of ``episodes.csv`` for this run (``None``: nothing).
    Never quotes the file's content, only what the row should hold."""
    cols = columns()
    if len(row) != len(cols):
        return f"{len(row)} fields, expected {len(cols)}"
    r = dict(zip(cols, row))
    episode = _whole(r["episode"])
    if episode is None:
        return "episode: not a whole number"
    n = config.task_count()
    if not 0 <= episode < n:
        return f"episode {episode} is not in this run (episodes 0 to {n - 1})"
    if episode in seen:
        return f"a second row of episode {episode}"
    seen.add(episode)
    task = config.task(episode)
    for key, want in (("split", task.split), ("index", str(task.index)),
                      ("family", task.family), ("seed", str(task.seed))):
        if r[key] != want:
            return f"{key}: not that of episode {episode} of this run (expected {want})"
    if r["error"]:
        return None
    from lmcore.method.simulator import OUTCOMES

    if r["outcome"] not in OUTCOMES:
        return f"outcome: unknown (expected one of {', '.join(OUTCOMES)})"
    for key in ("sensor_range", "eta", "fov_deg", "apf_step", "distance"):
        if _finite(r[key]) is None:
            return f"{key}: not a finite number"
    for key in ("rays", "steps"):
        value = _whole(r[key])
        if value is None or value < 0:
            return f"{key}: not a whole number >= 0"
    steps = int(r["steps"])
    stuck = r["outcome"] == "stuck"
    if stuck != (r["stuck_step"] != ""):
        return "stuck_step: given exactly when the outcome is stuck"
    if stuck:
        s = _whole(r["stuck_step"])
        if s is None or not 0 <= s <= steps:
            return f"stuck_step: not a whole number in 0 to {steps}"
        if _finite(r["stall_x"]) is None or _finite(r["stall_y"]) is None:
            return "stall_x, stall_y: not finite numbers (the robot's stall position)"
    elif r["stall_x"] or r["stall_y"]:
        return "stall_x, stall_y: given without a stall"
    for v in variants().values():
        problem = _crossings_problem(r[v.name], len(v.thresholds), steps)
        if problem is not None:
            return f"{v.name}: {problem}"
        if v.locates:
            for place in filter(None, r[f"{v.name}_xlm"].split("|")):
                bits = place.split(":")
                if (len(bits) != 3 or _whole(bits[0]) is None
                        or any(_finite(b) is None for b in bits[1:])):
                    return f"{v.name}_xlm: expected step:x:y separated by '|'"
            peak = r[f"{v.name}_peak"]
            if peak:
                bits = peak.split(":")
                if (len(bits) != 2 or _finite(bits[0]) is None or _whole(bits[1]) is None):
                    return f"{v.name}_peak: expected belief:step"
        if v.probability and _reliability_problem(r[f"{v.name}_rel"], steps):
            return (f"{v.name}_rel: expected {ev.RELIABILITY_BINS} n:stalls:sum separated by "
                    f"';', with stalls <= n, n summing to at most {steps + 1} steps and "
                    "0 <= sum <= n")
    return None


def _reliability_problem(text: str, steps: int) -> bool:
    """Whether a ``name_rel`` field is not what :func:`run_task` writes."""
    parts = text.split(";")
    if len(parts) != ev.RELIABILITY_BINS:
        return True
    total = 0
    for p in parts:
        bits = p.split(":")
        if len(bits) != 3:
            return True
        n, y, v = _whole(bits[0]), _whole(bits[1]), _finite(bits[2])
        if n is None or y is None or v is None or y > n or not -1e-3 <= v <= n + 1e-3:
            return True
        total += n
    return total > steps + 1


def _gunzip_at_most(data: bytes, limit: int, path: Path) -> bytes:
    """``data`` decompressed (gzip, one or more members), refused in one line past ``limit``
    bytes: a small file that would inflate to gigabytes never fills the memory."""
    import zlib

    out, rest = [], data
    size = 0
    while rest:
        d = zlib.decompressobj(16 + zlib.MAX_WBITS)
        try:
            chunk = d.decompress(rest, limit + 1 - size)
        except zlib.error as err:
            raise OSError(f"not a gzip file ({err})") from None
        size += len(chunk)
        out.append(chunk)
        if size > limit or d.unconsumed_tail:
            raise BenchmarkError(f"{path}: inflates to more than {limit:,} bytes, more than "
                                 f"this run's rows can hold: cannot resume")
        if not d.eof:
            raise EOFError("compressed file ended before the end-of-stream marker was reached")
        rest = d.unused_data
    return b"".join(out)


def read_checked_rows(path: str | os.PathLike, config: RunConfig) -> list[dict]:
    """The rows of a run's ``episodes.csv`` (or ``.csv.gz``) for ``--resume``, each checked
    against the run.

    What a killed run leaves is accepted and left out, as by :func:`read_rows`: a torn last
    line (no newline). Anything else that a run cannot have written (bytes that are not
    UTF-8, a row of another episode or seed, a number that is not one, crossings that do not
    grow with the threshold) is refused.

    Raises
    ------
    BenchmarkError
        One line naming the file, the line and what is wrong.
    """
    from lmcore.scenarios.files import read_regular_bytes

    path = Path(path)
    limit = (config.task_count() + 1) * 8192 + 4096  # the longest rows, with error messages
    try:
        data = read_regular_bytes(path, limit)
        if path.suffix == ".gz":
            data = _gunzip_at_most(data, limit, path)
    except (OSError, EOFError) as err:
        why = getattr(err, "strerror", None) or err
        raise BenchmarkError(f"{path}: {why}: cannot resume") from None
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
    cols = columns()
    try:
        if next(reader, None) != list(cols):
            raise BenchmarkError(f"{path}: line 1: not the header of this version's "
                                 f"episodes.csv (expected {','.join(cols[:3])},...): "
                                 f"cannot resume")
        line = reader.line_num + 1
        for fields in reader:
            problem = _row_problem(fields, config, seen)
            if problem is not None:
                raise BenchmarkError(f"{path}: line {line}: {problem}: cannot resume")
            rows.append(dict(zip(cols, fields)))
            line = reader.line_num + 1
    except csv.Error:
        raise BenchmarkError(f"{path}: line {line}: not a CSV row: cannot resume") from None
    return rows


# =============================================================================================
# Scoring over many episodes
# =============================================================================================


def json_ready(x):
    """JSON-ready: floats rounded to 6 digits, ``nan`` as null, tuples and arrays as lists
    (the summaries of ``lmcore benchmark`` and ``lmcore responses``)."""
    if isinstance(x, dict):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist())
    if isinstance(x, (float, np.floating)):
        return None if not math.isfinite(x) else round(float(x), 6)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


@dataclass
class EpisodeTable:
    """The episodes of a run as arrays (the rows of ``episodes.csv`` parsed once).

    Attributes
    ----------
    episode : numpy.ndarray of int, shape (n,)
    split, family, outcome : numpy.ndarray of str, shape (n,)
    sensor_range, eta : numpy.ndarray of float, shape (n,)
        Metres; the repulsive gain as simulated.
    stuck : numpy.ndarray of int, shape (n,)
        The stall step, -1 where the episode did not stall.
    stall : numpy.ndarray of float, shape (n, 2)
        Where the robot stalled, metres (``nan`` where it did not).
    crossings : dict of str to numpy.ndarray of int, shape (n, G)
        Per variant, the first step its score reaches each threshold (-1 never).
    xlm : dict of str to list of dict
        Per locating variant and episode, ``{step: (x, y)}`` of ``X_lm`` at its crossings.
    peak : dict of str to numpy.ndarray of float, shape (n, 2)
        Per locating variant, the peak score and its step (``nan`` without one).
    reliability : dict of str to numpy.ndarray of float, shape (n, bins, 3)
        Per probability variant, each episode's reliability counts over all its steps.
    """

    episode: np.ndarray
    split: np.ndarray
    family: np.ndarray
    outcome: np.ndarray
    sensor_range: np.ndarray
    eta: np.ndarray
    stuck: np.ndarray
    stall: np.ndarray
    crossings: dict
    xlm: dict
    peak: dict
    reliability: dict

    @classmethod
    def from_rows(cls, rows: list[dict]) -> "EpisodeTable":
        """The table of the rows without an error, sorted by episode."""
        rows = sorted((r for r in rows if not r["error"]), key=lambda r: int(r["episode"]))
        n = len(rows)

        def col(key, kind=str):
            return np.array([kind(r[key]) for r in rows], dtype=object if kind is str else kind)

        stuck = np.array([int(r["stuck_step"]) if r["stuck_step"] else -1 for r in rows],
                         dtype=int)
        stall = np.array([[float(r["stall_x"]), float(r["stall_y"])] if r["stall_x"]
                          else [math.nan, math.nan] for r in rows], dtype=float).reshape(n, 2)
        crossings, xlm, peak, rel = {}, {}, {}, {}
        for v in variants().values():
            if v.probability:
                empty = [[0.0] * 3] * ev.RELIABILITY_BINS  # a row made without it
                rel[v.name] = np.array(
                    [[[float(x) for x in b.split(":")] for b in r[f"{v.name}_rel"].split(";")]
                     if r.get(f"{v.name}_rel") else empty
                     for r in rows], dtype=float).reshape(n, ev.RELIABILITY_BINS, 3)
            g = len(v.thresholds)
            crossings[v.name] = np.array(
                [[int(s) if s else -1 for s in r[v.name].split(";")] for r in rows],
                dtype=int).reshape(n, g)
            if v.locates:
                xlm[v.name] = [{int(a): (float(b), float(c)) for a, b, c in
                                (p.split(":") for p in r[f"{v.name}_xlm"].split("|") if p)}
                               for r in rows]
                peak[v.name] = np.array(
                    [[float(x) for x in r[f"{v.name}_peak"].split(":")]
                     if r[f"{v.name}_peak"] else [math.nan, math.nan] for r in rows],
                    dtype=float).reshape(n, 2)
        return cls(col("episode", int), col("split"), col("family"), col("outcome"),
                   col("sensor_range", float), col("eta", float), stuck, stall, crossings,
                   xlm, peak, rel)

    def __len__(self) -> int:
        return int(self.episode.size)

    def select(self, mask) -> "EpisodeTable":
        """The episodes where ``mask`` holds."""
        mask = np.asarray(mask, dtype=bool)
        idx = np.flatnonzero(mask)
        return EpisodeTable(
            self.episode[mask], self.split[mask], self.family[mask], self.outcome[mask],
            self.sensor_range[mask], self.eta[mask], self.stuck[mask], self.stall[mask],
            {k: v[mask] for k, v in self.crossings.items()},
            {k: [v[i] for i in idx] for k, v in self.xlm.items()},
            {k: v[mask] for k, v in self.peak.items()},
            {k: v[mask] for k, v in self.reliability.items()})

    def alarm(self, variant: str, k: int) -> np.ndarray:
        """The first alarm of a variant at its threshold ``k``, -1 where none, shape (n,)."""
        return self.crossings[variant][:, k]


def stall_rate_interval(stalled: int, n: int) -> list:
    """The stall rate with its Wilson 95 % interval, ``[rate, low, high]`` (``nan`` for
    ``n = 0``; :func:`lmcore.analysis.evaluation.wilson_interval`)."""
    return list(ev.wilson_interval(stalled, n))


def _worlds(t: EpisodeTable, config: RunConfig) -> dict:
    """Per split and family: outcomes, the stall rate with its interval, early stalls, and
    the stall rate per sensor range and per gain; the families outside
    :data:`BALANCE_WARN`."""
    out, warnings = {}, []
    for split in SPLITS:
        fams = {}
        for fam in config.families:
            s = t.select((t.split == split) & (t.family == fam))
            n = len(s)
            stalled = int(np.sum(s.stuck >= 0))
            outcomes = {o: int(np.sum(s.outcome == o)) for o in sorted(set(s.outcome))}
            rate = stall_rate_interval(stalled, n)
            by = {}
            for key, values in (("sensor_range", s.sensor_range), ("eta", s.eta)):
                by[key] = {f"{x:g}": stall_rate_interval(int(np.sum((values == x) & (s.stuck >= 0))),
                                                         int(np.sum(values == x)))[:1]
                           + [int(np.sum(values == x))] for x in sorted(set(values))}
            fams[fam] = {"episodes": n, "stalled": stalled, "stall_rate": rate,
                         "early_stalls": int(np.sum((s.stuck >= 0)
                                                    & (s.stuck < ev.MIN_STALL_STEP))),
                         "outcomes": outcomes, "by": by}
            if n and (rate[2] < BALANCE_WARN[0] or rate[1] > BALANCE_WARN[1]):
                warnings.append(f"{split} split: {fam} stalls in {100 * rate[0]:.1f} % "
                                f"[{100 * rate[1]:.1f}, {100 * rate[2]:.1f}] of its {n} "
                                f"episodes, outside {100 * BALANCE_WARN[0]:.0f}-"
                                f"{100 * BALANCE_WARN[1]:.0f} %: its precision mostly "
                                f"measures the base rate")
        out[split] = fams
    return {"splits": out, "warnings": warnings}


def _candidates(t: EpisodeTable, method: str, horizon: int) -> list[dict]:
    """Every operating point of a method (each variant at each threshold) on ``t``."""
    out = []
    for v in variants().values():
        if v.method != method:
            continue
        c = ev.curve(t.crossings[v.name], t.stuck, horizon=horizon)
        for k in range(len(v.thresholds)):
            hits = int(c["hit"][k])
            alarms = hits + int(c["early"][k]) + int(c["false_alarm"][k])
            out.append({"variant": v.name, "k": k, "params": v.params,
                        "value": v.shown[k], "precision": c["precision"][k],
                        "precision_low": ev.wilson_interval(hits, alarms)[1],
                        "recall": c["recall"][k], "median_lead": c["median_lead"][k]})
    return out


def tune_all(t: EpisodeTable, horizon: int) -> dict:
    """Every method's operating point chosen on ``t`` by :func:`lmcore.analysis.evaluation.tune`.

    Returns
    -------
    dict of str to dict
        Per method: ``variant``, ``k`` (index of its threshold), ``params``, ``value`` (the
        threshold as its parameter reads), the development figures and the rule's ``reason``.
    """
    out = {}
    for m in scored_methods():
        chosen, reason = ev.tune(_candidates(t, m, horizon))
        out[m] = {**chosen, "reason": reason}
    return out


#: The lead, steps, of the stricter recall ``recall_lead_10`` (one metre at a 0.1 m step).
LONG_LEAD = 10


def _point(t: EpisodeTable, variant: str, k: int, horizon: int) -> dict:
    """The operating point of a variant at threshold ``k``
    (:func:`lmcore.analysis.evaluation.operating_point`), and ``recall_lead_10``: the
    fraction of the stalls announced at least :data:`LONG_LEAD` steps ahead (and at most
    ``H``)."""
    alarm = t.alarm(variant, k)
    out = ev.operating_point(alarm, t.stuck, horizon=horizon)
    codes, lead = ev.classify(alarm, t.stuck, horizon=horizon)
    n = out["n_positive"]
    out["recall_lead_10"] = (float(np.sum(_is(codes, "hit") & (lead >= LONG_LEAD))) / n
                             if n else math.nan)
    return out


def _location(t: EpisodeTable, variant: str, k: int, horizon: int) -> dict | None:
    """The error of ``X_lm`` at the alarm against where the robot stalled, over the hits."""
    if variant not in t.xlm:
        return None
    alarm = t.alarm(variant, k)
    codes, _lead = ev.classify(alarm, t.stuck, horizon=horizon)
    hit = _is(codes, "hit")
    xlm = np.full((len(t), 2), math.nan)
    for i in np.flatnonzero(hit):
        place = t.xlm[variant][i].get(int(alarm[i]))
        if place is not None:
            xlm[i] = place
    err = ev.location_error(xlm[hit], t.stall[hit])
    err = err[np.isfinite(err)]
    if err.size == 0:
        return {"n": 0, "median_m": math.nan, "q1_m": math.nan, "q3_m": math.nan}
    q1, med, q3 = np.percentile(err, [25, 50, 75])
    return {"n": int(err.size), "median_m": float(med), "q1_m": float(q1), "q3_m": float(q3)}


def _is(codes, name: str) -> np.ndarray:
    """Where the class codes of :func:`lmcore.analysis.evaluation.classify` are ``name``."""
    codes = np.asarray(codes)
    if codes.dtype.kind in "iu":
        return codes == ev.CLASSES.index(name)
    return codes == name


def calibration(beliefs, stalled, bins: int = 10) -> dict:
    """A reliability diagram: binned belief against the fraction followed by a stall.

    Parameters
    ----------
    beliefs : array_like, shape (n,)
        A probability-like score per episode, in [0, 1].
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


def _evaluate(test: EpisodeTable, picks: dict, horizon: int, rng, with_intervals=True) -> dict:
    """Every method at its picked operating point on ``test``: the figures, and their
    bootstrap intervals (paired resamples within each family)."""
    out = {m: _point(test, p["variant"], p["k"], horizon) for m, p in picks.items()}
    if with_intervals and len(test):
        alarms = {m: test.alarm(p["variant"], p["k"]) for m, p in picks.items()}
        iv = ev.bootstrap_figures(alarms, test.stuck, test.family, rng, resamples=BOOTSTRAP,
                                  horizon=horizon)
        for m in out:
            out[m]["intervals"] = iv[m]["all"]
    return out


def _defaults() -> dict:
    """Each method's operating point at the project's default parameters (none for the
    trivial baselines)."""
    out = {}
    for name, m in scored_methods().items():
        if m.default is not None:
            v = variants()[m.default[0]]
            out[name] = {"variant": v.name, "k": m.default[1], "params": v.params,
                         "value": v.shown[m.default[1]]}
    return out


def _verdict(test_table: dict, differences: dict) -> dict:
    """Per real method, the trivial baselines it beats and those it does not: it beats one
    when its recall is higher (the 95 % interval of the paired difference above 0) at a
    precision at least the baseline's."""
    trivial = [m for m, s in scored_methods().items() if s.trivial]
    out = {}
    for m, s in scored_methods().items():
        if s.trivial:
            continue
        beats, not_beats = [], []
        for b in trivial:
            d = differences.get(f"{m} - {b}", {}).get("all")
            if d is None:
                continue
            lo = d["recall"][1]
            pm, pb = test_table[m]["precision"], test_table[b]["precision"]
            ok = (lo is not None and math.isfinite(lo) and lo > 0
                  and pm is not None and math.isfinite(pm)
                  and (pb is None or not math.isfinite(pb) or pm >= pb))
            (beats if ok else not_beats).append(b)
        out[m] = {"beats": beats, "does_not_beat": not_beats}
    return out


#: Our predictors (issue: a predictor of ours), and the paper's methods whose best sets the
#: precision our best must hold.
OURS = ("lookahead", "hazard")
PAPER_METHODS = ("method1", "method2", "dbf", "dbf_literal")


def _precision_bar(points: dict, paper) -> tuple:
    """The paper method of ``paper`` with the highest recall in ``points`` (an operating
    point per method), and the precision bar: its precision, and not less than
    :data:`~lmcore.analysis.evaluation.PRECISION_TARGET`. Returns ``(leader, bar)``."""
    leader = max(paper, key=lambda m: points[m]["recall"] or 0.0) if paper else None
    bar = max(ev.PRECISION_TARGET, (points[leader]["precision"] or 0.0) if leader else 0.0)
    return leader, bar


def _reaches_target(pick: dict) -> bool:
    """Whether a tuned pick reached the precision target (:func:`~lmcore.analysis.evaluation.tune`
    says so in its ``reason``; else the pick is the method's most precise point)."""
    return pick.get("reason", "").startswith("recall at precision")


def _holds(precision, bar: float) -> bool:
    """Whether a precision (None or NaN: no alarm) is at least ``bar``."""
    return precision is not None and math.isfinite(precision) and precision >= bar


def _dev_wins(dev: EpisodeTable, tuned: dict, candidate: str, others, paper, horizon: int) -> int:
    """How many (method, group) pairs ``candidate`` wins on the development split, by point
    estimates: the groups are ``all`` and every family; it wins against ``m`` in a group when
    its precision there is at least the development bar (0.9, or the development precision of
    the paper method with the highest development recall, if higher) and either its recall
    and its median lead are both higher than ``m``'s, or ``m``'s pick never reached the
    precision target. The same comparison as on the test split, without intervals, so that
    which of ours is "our best" is settled before the test split is read."""
    if not len(dev):
        return 0
    _, bar = _precision_bar({m: _point(dev, tuned[m]["variant"], tuned[m]["k"], horizon)
                             for m in tuned}, paper)
    alarms = {m: dev.alarm(tuned[m]["variant"], tuned[m]["k"]) for m in [candidate, *others]}
    wins = 0
    for g in sorted(set(np.asarray(dev.family).tolist())) + ["all"]:
        sel = np.ones(len(dev), bool) if g == "all" else np.asarray(dev.family) == g
        point = {m: ev.operating_point(a[sel], dev.stuck[sel], horizon=horizon)
                 for m, a in alarms.items()}
        ours = point[candidate]
        if not _holds(ours["precision"], bar):
            continue
        for m in others:
            theirs = point[m]

            def higher(key):
                a, b = ours[key], theirs[key]
                return a is not None and math.isfinite(a) and (
                    b is None or not math.isfinite(b) or a > b)
            wins += bool(not _reaches_target(tuned[m])
                         or (higher("recall") and higher("median_lead")))
    return wins


def _ours(dev: EpisodeTable, test: EpisodeTable, tuned: dict, horizon: int, rng,
          families) -> dict:
    """Our best predictor against every other method, on the test split.

    Our best is chosen on the development split, never the test, by the comparison itself
    (:func:`_dev_wins`): the one of :data:`OURS` that wins against the most (method, group)
    pairs there, then the one with the higher development recall. The precision bar is the test
    precision of the best of :data:`PAPER_METHODS` (the highest test recall) at its tuned
    point, and not less than :data:`~lmcore.analysis.evaluation.PRECISION_TARGET`. Against
    each other method ``m`` and in each group (``all`` and every family), and in
    leave-one-family-out (tuned without the family, tested on it), it gives the paired
    bootstrap intervals of the recall and median-lead differences. Ours ``wins`` against
    ``m`` in a group when its precision there is at least the bar and either both intervals
    lie above 0 (``wins_both_intervals``) or ``m``'s development pick never reached the
    precision target (``theirs_reaches_target`` false: ``m`` has no operating point at the
    bar, its recall there is 0; its tuned point, shown for comparison, is its most precise).
    """
    ours = [m for m in OURS if m in tuned]
    if not ours or not len(test):
        return {}
    paper = [m for m in PAPER_METHODS if m in tuned]
    test_pt = {m: _point(test, tuned[m]["variant"], tuned[m]["k"], horizon) for m in tuned}
    leader, bar = _precision_bar(test_pt, paper)
    others = [m for m in tuned if m not in OURS]
    dev_wins = {m: _dev_wins(dev, tuned, m, others, paper, horizon) for m in ours}
    best = max(ours, key=lambda m: (dev_wins[m], tuned[m].get("recall") or 0.0))

    def compare(t: EpisodeTable, picks: dict, groups) -> dict:
        reaches = {m: _reaches_target(p) for m, p in picks.items()}
        alarms = {m: t.alarm(p["variant"], p["k"]) for m, p in picks.items()
                  if m == best or m in others}
        diffs = ev.bootstrap_differences(alarms, t.stuck, groups, [(best, m) for m in others],
                                         rng, resamples=BOOTSTRAP, horizon=horizon)
        out = {}
        labels = sorted(set(np.asarray(groups).tolist())) + ["all"]
        for g in labels:
            sel = np.ones(len(t), bool) if g == "all" else np.asarray(groups) == g
            point = {m: ev.operating_point(a[sel], t.stuck[sel], horizon=horizon)
                     for m, a in alarms.items()}
            row = {}
            for m in others:
                d = diffs[(best, m)][g]
                pb, pm = point[best]["precision"], point[m]["precision"]
                lo_r, lo_l = d["recall"][1], d["median_lead"][1]
                held = _holds(pb, bar)
                both = all(v is not None and math.isfinite(v) and v > 0 for v in (lo_r, lo_l))
                # a method whose development pick never reached the precision target has no
                # operating point at the bar: its recall there is 0
                theirs = reaches.get(m, False)
                row[m] = {"recall": list(d["recall"]), "median_lead": list(d["median_lead"]),
                          "precision_ours": pb, "precision_theirs": pm,
                          "theirs_reaches_target": theirs,
                          "wins_both_intervals": bool(held and both),
                          "wins": bool(held and (both or not theirs))}
            out[g] = row
        return out

    groups = compare(test, tuned, test.family)
    lofo = {}
    for fam in families:
        if not len(dev):
            break
        picks = tune_all(dev.select(dev.family != fam), horizon)
        s = test.select(test.family == fam)
        if len(s):
            lofo[fam] = compare(s, picks, s.family)["all"]
    return {"best": best, "dev_wins": dev_wins,
            "chosen_by": "development split: the most (method, group) wins, then recall",
            "precision_bar": bar, "paper_leader": leader,
            "precision": test_pt[best]["precision"],
            "meets_bar": bool(test_pt[best]["precision"] is not None
                              and test_pt[best]["precision"] >= bar),
            "groups": groups, "leave_one_family_out": lofo}


def summarize_rows(rows: list[dict], config: RunConfig) -> dict:
    """``summary.json``: every figure of a run from its rows (strings, as read back).

    The rows are sorted by episode first, so the summary does not depend on the order the
    episodes finished in; the bootstrap draws from a generator seeded with the two seeds.
    Tuning reads the development split only; the test split is evaluated once with the
    tuned operating points (and once with the defaults).
    """
    H = config.horizon
    errors = sorted(({"episode": int(r["episode"]), "split": r["split"], "seed": int(r["seed"]),
                      "family": r["family"], "error": r["error"]}
                     for r in rows if r["error"]), key=lambda e: e["episode"])
    t = EpisodeTable.from_rows(rows)
    dev, test = t.select(t.split == "dev"), t.select(t.split == "test")
    rng = np.random.default_rng(np.random.SeedSequence([config.dev_seed, config.seed, 0xB007]))
    summary: dict = {"config": config.to_json(),
                     "episodes": {"dev": int(len(dev)), "test": int(len(test)),
                                  "errors": len(errors)},
                     "errors": errors, "worlds": _worlds(t, config),
                     "methods": {m: {"label": s.label, "colour": s.colour,
                                     "parameter": s.parameter, "trivial": s.trivial}
                                 for m, s in scored_methods().items()},
                     "order": list(scored_methods())}  # summary.json sorts its keys
    tuned = tune_all(dev, H) if len(dev) else {}
    defaults = _defaults()
    summary["tuning"] = tuned
    test_tuned = _evaluate(test, tuned, H, rng) if tuned else {}
    test_default = _evaluate(test, defaults, H, rng)
    summary["test"] = {"tuned": test_tuned, "default": test_default}

    curves = {}
    for split, s in (("dev", dev), ("test", test)):
        curves[split] = {}
        for m, p in tuned.items():
            v = variants()[p["variant"]]
            c = ev.curve(s.crossings[v.name], s.stuck, horizon=H)
            curves[split][m] = {"variant": v.name, "values": list(v.shown),
                                **{k: c[k] for k in ("precision", "recall", "far",
                                                     "balanced_precision", "median_lead")},
                                "pr_auc": c["pr_auc"]}
    summary["curves"] = curves

    fams = {}
    for fam in config.families:
        s = test.select(test.family == fam)
        fams[fam] = {m: _point(s, p["variant"], p["k"], H) for m, p in tuned.items()}
    summary["families"] = fams

    if tuned and len(test):
        alarms = {m: test.alarm(p["variant"], p["k"]) for m, p in tuned.items()}
        names = list(tuned)
        pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
        diffs = {f"{a} - {b}": d for (a, b), d in ev.bootstrap_differences(
            alarms, test.stuck, test.family, pairs, rng, resamples=BOOTSTRAP,
            horizon=H).items()}
        summary["differences"] = diffs
        summary["verdict"] = _verdict(test_tuned, diffs)
    else:
        summary["differences"], summary["verdict"] = {}, {}

    lofo = {}
    for fam in config.families:
        picks = tune_all(dev.select(dev.family != fam), H) if len(dev) else {}
        s = test.select(test.family == fam)
        lofo[fam] = {m: {"variant": p["variant"], "value": p["value"],
                         **_point(s, p["variant"], p["k"], H)} for m, p in picks.items()}
    summary["leave_one_family_out"] = lofo

    held = {}
    if len(dev) and len(test):
        r_star = float(max(config.ranges.sensor_range))
        e_star = {f: float(np.max(t.eta[t.family == f])) for f in config.families
                  if np.any(t.family == f)}
        e_of = lambda s: np.array([e_star.get(f, math.nan) for f in s.family])
        out_dev = (dev.sensor_range == r_star) | (dev.eta == e_of(dev))
        in_test = (test.sensor_range == r_star) | (test.eta == e_of(test))
        picks = tune_all(dev.select(~out_dev), H)
        s = test.select(in_test)
        held = {"sensor_range": r_star, "eta_largest_per_family": e_star,
                "test_episodes": int(len(s)),
                "methods": {m: {"variant": p["variant"], "value": p["value"],
                                **_point(s, p["variant"], p["k"], H)} for m, p in picks.items()}}
    summary["held_out_cells"] = held

    summary["location"] = {m: _location(test, p["variant"], p["k"], H)
                           for m, p in tuned.items() if p["variant"] in test.xlm}
    cal = {}
    for name, peak in test.peak.items():
        ok = np.isfinite(peak[:, 0])
        followed = (test.stuck >= 0) & (test.stuck - np.nan_to_num(peak[:, 1], nan=-10**9)
                                        <= H) & (test.stuck >= np.nan_to_num(peak[:, 1]))
        cal[name] = calibration(np.clip(peak[ok, 0], 0.0, 1.0), followed[ok])
    summary["calibration"] = cal
    summary["calibration_steps"] = {
        name: ev.reliability(counts.sum(axis=0)) for name, counts in test.reliability.items()}
    summary["ours"] = _ours(dev, test, tuned, H, rng, config.families) if tuned else {}
    return json_ready(summary)


def _pct(v) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:.1f}"


def _iv(point, iv, pct=True) -> str:
    f = (lambda x: "?" if x is None or not math.isfinite(x) else f"{100 * x:.1f}") if pct \
        else (lambda x: "?" if x is None or not math.isfinite(x) else f"{x:.0f}")
    if point is None or not math.isfinite(point):
        return "n/a"
    if iv is None:
        return f(point)
    return f"{f(point)} [{f(iv[0])}, {f(iv[1])}]"


def _param_text(pick: dict, parameter: str) -> str:
    shown = variants().get(pick.get("variant"))
    bits = [f"{k}={v}" for k, v in _in_order(pick.get("params", {}),
                                            shown.params if shown is not None else ())]
    value = pick.get("value")
    if value is not None:
        bits.append(f"{parameter}={value:g}")
    return ", ".join(bits)


def _in_order(d: dict, order) -> list:
    """``d``'s items, its keys in ``order`` first (``summary.json`` has its keys sorted)."""
    order = list(order)
    return sorted(d.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order
                  else len(order))


def format_table(summary: dict) -> str:
    """The held-out table (tuned and default rows), the worlds' stall rates and the
    verdict, as printed by ``lmcore benchmark`` (the same from ``summary.json`` read back)."""
    meth = summary["methods"]
    head = ["method", "parameters (dev)", "precision %", "bal. prec. %", "recall %",
            "median lead", "PR AUC", "hit", "at stall", "early", "false", "miss", "quiet"]
    lines = [head]
    for which in ("tuned", "default"):
        for m, s in _in_order(summary["test"][which], scored_methods()):
            pick = (summary["tuning"] if which == "tuned" else _defaults()).get(m, {})
            iv = s.get("intervals", {})
            auc = summary["curves"].get("test", {}).get(m, {}).get("pr_auc")
            c = s
            lines.append([meth[m]["label"] + ("" if which == "tuned" else " (default)"),
                          _param_text(pick, meth[m]["parameter"]),
                          _iv(s["precision"], iv.get("precision")),
                          _pct(s["balanced_precision"]),
                          _iv(s["recall"], iv.get("recall")),
                          _iv(s["median_lead"], iv.get("median_lead"), pct=False),
                          "" if which == "default" or auc is None else f"{auc:.3f}",
                          str(c["hit"]), str(c["at_stall"]), str(c["early"]),
                          str(c["false_alarm"]), str(c["miss"]), str(c["quiet"])])
    widths = [max(len(r[i]) for r in lines) for i in range(len(head))]
    fmt = lambda r: " | ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip()
    out = [fmt(lines[0]), "-+-".join("-" * w for w in widths)] + [fmt(r) for r in lines[1:]]
    for split in SPLITS:
        fams = summary["worlds"]["splits"][split]
        out.append(f"stall rate, {split} split: " + "; ".join(
            f"{f} {_pct(v['stall_rate'][0])} % [{_pct(v['stall_rate'][1])}, "
            f"{_pct(v['stall_rate'][2])}]"
            for f, v in _in_order(fams, summary["config"]["families"]) if v["episodes"]))
    early = sum(v["early_stalls"] for v in summary["worlds"]["splits"]["test"].values())
    out.append(f"stalls before step {ev.MIN_STALL_STEP} left out of the test split: {early}")
    for w in summary["worlds"]["warnings"]:
        out.append(f"warning: {w}")
    for m, v in _in_order(summary.get("verdict", {}), scored_methods()):
        label = meth[m]["label"]
        names = lambda xs: ", ".join(meth[x]["label"].removesuffix(" (trivial)") for x in xs)
        if v["does_not_beat"]:
            out.append(f"{label} does not beat the trivial baseline(s) {names(v['does_not_beat'])}"
                       + (f" (it beats {names(v['beats'])})" if v["beats"] else ""))
        else:
            out.append(f"{label} beats every trivial baseline ({names(v['beats'])})")
    out += _ours_lines(summary)
    cal = summary.get("calibration_steps", {})
    if cal:
        out.append("calibration over every test step (expected calibration error): " + "; ".join(
            f"{meth[m]['label']} {v['ece']:.3f}" for m, v in _in_order(cal, scored_methods())
            if v.get("ece") is not None))
    return "\n".join(out)


def _ours_lines(summary: dict) -> list[str]:
    """The table's lines on our best predictor against every other method (``ours``)."""
    o = summary.get("ours") or {}
    if not o:
        return []
    meth = summary["methods"]
    best = meth[o["best"]]["label"]
    sign = lambda v: "n/a" if v is None else f"{v:+.1f}"
    dev = o.get("dev_wins") or {}
    chosen = "chosen on the development split"
    if o["best"] in dev:
        rest = "".join(f", {meth[m]['label']} {n}" for m, n in dev.items() if m != o["best"])
        chosen += (f": it wins against {dev[o['best']]} (method, group) pairs there{rest}")
    out = [f"ours: {best} ({chosen}), precision "
           f"{_pct(o['precision'])} % against the bar {_pct(o['precision_bar'])} % (the best "
           f"paper method's, at least {100 * ev.PRECISION_TARGET:.0f} %); against each method, "
           "the recall (points) and median-lead (steps) differences with 95 % intervals, and "
           "the groups where ours wins (precision at the bar and both intervals above 0, or "
           "the other has no point at the bar):"]
    for m, d in _in_order(o["groups"].get("all", {}), scored_methods()):
        r, ld = d["recall"], d["median_lead"]
        wins = [g for g in ["all"] + list(summary["config"]["families"])
                if o["groups"].get(g, {}).get(m, {}).get("wins")]
        lofo = [f for f, row in o.get("leave_one_family_out", {}).items()
                if row.get(m, {}).get("wins")]
        never = "" if d.get("theirs_reaches_target", True) else (
            " (its development pick never reached the precision target: no point at the bar)")
        out.append(
            f"  vs {meth[m]['label']}{never}: recall "
            f"{sign(None if r[0] is None else 100 * r[0])} "
            f"[{sign(None if r[1] is None else 100 * r[1])}, "
            f"{sign(None if r[2] is None else 100 * r[2])}], lead {sign(ld[0])} "
            f"[{sign(ld[1])}, {sign(ld[2])}]; wins in {', '.join(wins) or 'no group'}"
            f"; leave-one-family-out: {len(lofo)} of {len(o.get('leave_one_family_out', {}))}")
    return out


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
    """A chunk's rows and CPU time, or an error row for each of its tasks when its worker
    died."""
    try:
        return fut.result()
    except Exception as err:  # a worker lost (killed, out of memory): recorded, not dropped
        message = f"worker failed: {type(err).__name__}: {err}".replace("\n", " ")[:300]
        return [{"episode": t.episode, "split": t.split, "index": t.index, "seed": t.seed,
                 "family": t.family, "error": message} for t in chunk], 0.0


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
        At most :data:`MAX_EPISODES` episodes (both splits); the splits' seeds differ.
    out : path-like
        Folder of ``episodes.csv.gz``, ``run.json``, ``tuning.json``, ``summary.json`` and
        the figures.
    jobs : int
        Local processes (1: in this process). Ignored with ``scheduler`` or ``client``.
    scheduler : str, optional
        Address of a Dask distributed scheduler, e.g. ``tcp://127.0.0.1:8786``.
    resume : bool
        Keep the finished episodes of ``out/episodes.csv`` (or of the finished run's
        ``episodes.csv.gz``) and run only the others; the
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
        Without ``resume``: replace a run's episodes (refused otherwise).

    Returns
    -------
    RunResult

    Raises
    ------
    BenchmarkError
        In one line: ``--resume`` with another configuration or a damaged folder,
        ``retry_errors`` without ``resume``, ``resume`` with ``overwrite``, a finished run
        without ``overwrite``, too many episodes, a test seed equal to the development
        seed, a folder in use, or a scheduler that cannot be reached.
    """
    if retry_errors and not resume:
        raise BenchmarkError("--retry-errors completes a run: it needs --resume")
    if resume and overwrite:
        raise BenchmarkError("--resume keeps the run's episodes and --overwrite replaces them: "
                             "give one of them")
    if not 0 <= config.task_count() <= MAX_EPISODES:
        raise BenchmarkError(f"--episodes {config.episodes} and --dev-episodes "
                             f"{config.dev_episodes}: at most {MAX_EPISODES:,} episodes per "
                             f"run, both splits together (the end of a run holds every row "
                             f"in memory); run more seeds for a larger study")
    if config.seed == config.dev_seed:
        raise BenchmarkError(f"--seed {config.seed} is also --dev-seed: the test split must "
                             f"be held out from the development split (give another seed)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lock = _lock_folder(out)
    own_client = None
    bar = None
    try:
        log, run_json = out / "episodes.csv", out / "run.json"
        packed = out / "episodes.csv.gz"
        config_json = config.to_json()
        done: list[dict] = []
        if resume and (log.exists() or packed.exists()):
            if not run_json.exists():
                raise BenchmarkError(f"{out}: no run.json: nothing to resume")
            before = _read_run_json(run_json)
            if before != config_json:
                diff = sorted(k for k in config_json if before.get(k) != config_json[k])
                raise BenchmarkError(f"{out}: --resume needs the settings of the run it "
                                     f"completes (they differ in: "
                                     f"{', '.join(diff) or 'keys of their own'})")
            done = read_checked_rows(log if log.exists() else packed, config)
            if retry_errors:
                done = [r for r in done if not r["error"]]
        elif not resume and not overwrite and _has_episodes(out):
            where = log if log.exists() else packed
            raise BenchmarkError(f"{where}: holds the episodes of a run: complete it with "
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
                for task_row in per_task:
                    f.write(_csv_text([task_row]))  # one write per episode: a whole row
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
        rows.sort(key=lambda r: int(r["episode"]))
        _write_atomic(packed, _gzip_bytes(_header() + _csv_text(rows)))
        log.unlink()
        summary = summarize_rows(rows, config)
        del rows
        _write_atomic(out / "summary.json", json.dumps(summary, indent=1, sort_keys=True) + "\n")
        _write_atomic(out / "tuning.json", json.dumps(
            {"rule": TUNING_RULE, "dev_seed": config.dev_seed,
             "dev_episodes": summary["episodes"]["dev"], "horizon": config.horizon,
             "methods": summary["tuning"]}, indent=1, sort_keys=True) + "\n")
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
