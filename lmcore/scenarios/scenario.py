"""Scenario files: JSON Schema and semantic checks, load and save (``contracts.md``).

A scenario is one JSON object (version 1): a map (a blank ``width`` x ``height`` grid or a ROS
``map_server`` map, with obstacles rasterised on top), a start and a goal, and optional
sections that map one to one onto the dataclasses of :mod:`lmcore.config`:

==============================  ===========================================
scenario key                    :class:`Scenario` attribute
==============================  ===========================================
``apf``                         ``apf`` (:class:`~lmcore.config.ApfParams`)
``sensor`` (``rays``)           ``lidar`` (:class:`~lmcore.config.Lidar`, ``n_rays``)
``predictor``                   ``dbf`` (:class:`~lmcore.predictors.dbf.DbfParams`)
``baselines.method1``           ``method1`` (:class:`~lmcore.predictors.method1.Method1Params`)
``baselines.method2``           ``method2`` (:class:`~lmcore.predictors.method2.Method2Params`)
a registered predictor's        its name (its ``params``; :mod:`lmcore.predictors`)
section
``stuck``                       ``stuck`` (:class:`~lmcore.config.StuckParams`)
``vehicle``                     ``vehicle`` (:class:`~lmcore.config.VehicleParams`)
``halt_on_prediction``          ``halt_on_prediction``
``max_steps``                   ``max_steps`` (default 1000)
==============================  ===========================================

Every problem is reported, each as ``"{source}: {json.path}: {message}"``, e.g.
``wall.json: map.obstacles[2].radius: must be > 0 (got -1)``, in one :class:`ScenarioError`.
Validation runs in two phases: the JSON Schema ``lmcore/scenarios/schema/scenario.schema.json`` (plus a
walk that rejects non-finite numbers and duplicate keys), then, once the structure is sound,
the semantic checks that need geometry (see :func:`scenario_from_dict`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import difflib
import functools
import importlib.resources
import json
import math
import os
from pathlib import Path
import re
import sys
import warnings
from typing import Any, Mapping

import numpy as np

import lmcore
from lmcore.scenarios import limits
from lmcore.config import ApfParams, Lidar, StuckParams, VehicleParams
from lmcore.predictors import predictors
from lmcore.scenarios.problems import (DEFAULT_MAX_STEPS, GOT_MAX_CHARS, fidelity_problems, got_text,
                                       limit_problems, map_problems, num_text,
                                       obstacle_problems, point_text, ros_map_limits,
                                       too_deep, too_many_obstacles)
from lmcore.scenarios.sections import params_from_json, params_to_json, section, sections
from lmcore.scenarios.gains import eta_for_map
from lmcore.method.world import EDGE_TOL, OccupancyGrid, empty_grid, obstacle_from_dict, obstacle_to_dict, rasterize
from lmcore.method.world import raster_work
from lmcore.scenarios.limits import MAX_RASTER_CELL_TESTS
from lmcore.scenarios.rosmap import MapWarning, MapError, load_ros_map
from lmcore.scenarios.files import FileRefused, read_regular_text, write_atomically


def _import_validator_class():
    """jsonschema's ``Draft202012Validator``, imported without ``rfc3987_syntax``.

    jsonschema imports ``rfc3987_syntax``, when it is installed (Jupyter's jupyter-events
    installs it), only to check the ``iri`` and ``iri-reference`` formats, and building its
    grammar takes ~1 s: a fifth of a fresh process's first episode. The scenario schema uses
    no ``format`` (tests/test_scenario.py checks that), so while jsonschema is imported here the
    module is marked as missing, and unmarked afterwards: ``import rfc3987_syntax`` works as
    usual later. Only when lmcore is the first to import jsonschema in a process does that
    process's jsonschema lack the two (opt-in, ``format_checker``) iri checks.
    """
    marked = "rfc3987_syntax" not in sys.modules and "jsonschema" not in sys.modules
    if marked:
        sys.modules["rfc3987_syntax"] = None  # an import of it raises ImportError
    try:
        from jsonschema import Draft202012Validator
    finally:
        if marked and sys.modules.get("rfc3987_syntax", False) is None:
            del sys.modules["rfc3987_syntax"]
    return Draft202012Validator


Draft202012Validator = _import_validator_class()

__all__ = [
    "SCENARIO_VERSION",
    "Scenario",
    "ScenarioError",
    "bundled_scenarios",
    "data_dir",
    "load_scenario",
    "save_scenario",
    "scenario_from_dict",
    "scenario_schema",
    "scenario_to_dict",
]

SCENARIO_VERSION = 1
DEFAULT_RESOLUTION = 0.05  # m per cell (method.md section 1)
MAX_CELLS = limits.MAX_MAP_CELLS  # a larger blank map is almost surely a unit mistake
_ROOT = "(root)"

JsonPath = tuple  # a JSON path: keys (str) and indices (int), e.g. ("map", "obstacles", 2)


class ScenarioError(ValueError):
    """A scenario file or dictionary that cannot be used.

    Parameters
    ----------
    problems : list of str or str
        One line per problem, each ``"{source}: {json.path}: {message}"``.

    Attributes
    ----------
    problems : list of str
        Every problem found; ``str(error)`` joins them with newlines.
    """

    def __init__(self, problems: list[str] | str):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        super().__init__("\n".join(self.problems))

    def __str__(self) -> str:
        return "\n".join(self.problems)


# ---------------------------------------------------------------------------------------------
# The Scenario dataclass
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False, repr=False, kw_only=True)
class Scenario:
    """One navigation episode's world and parameters, validated.

    Build it with :func:`load_scenario` or :func:`scenario_from_dict`, change it with
    :meth:`with_changes` (which re-validates and re-rasterises).

    Attributes
    ----------
    name : str
        Short name; the file name without extension when the file gives none.
    description : str
        Free text ("" when absent).
    grid : OccupancyGrid
        The map the robot drives in: ``obstacles`` rasterised on top of ``base_grid``.
    base_grid : OccupancyGrid
        The ROS map, or an empty grid of ``width`` x ``height`` metres at origin (0, 0).
    obstacles : list of Obstacle
        The geometric shapes of ``map.obstacles``, in file order (treat as read-only; use
        :meth:`with_changes`).
    ros_map : str or None
        ``map.ros_map`` exactly as written (relative to the scenario file), or None.
    start, goal : numpy.ndarray, shape (2,)
        Start and goal positions [x, y] in metres (float64).
    apf : ApfParams
    lidar : Lidar
    predictor_params : dict of str to dataclass
        Every registered predictor's parameters by its name (:mod:`lmcore.predictors`),
        also read as attributes: ``scenario.dbf`` (``DbfParams``), ``scenario.method1``,
        ``scenario.method2``; a predictor registered after the scenario was built gets its
        defaults (:meth:`params`).
    stuck : StuckParams
    vehicle : VehicleParams
    halt_on_prediction : bool
        Stop the episode at the first alarm (default False: predictors only observe).
    max_steps : int
        Episode length limit in steps (default 1000).
    response : ResponseChoice or None
        The ``response`` section (:class:`lmcore.responses.ResponseChoice`): what the
        vehicle does about a trap, and which predictor triggers it; None (default): nothing,
        a stall ends the episode.
    path : pathlib.Path or None
        The file the scenario was loaded from (None when built from a dictionary).
    ros_map_path : pathlib.Path or None
        Absolute path of the ROS map YAML that ``ros_map`` resolved to, or None.
    unknown : str
        ``map.unknown``: ``"free"`` (default) drives a ROS map's unknown cells as free;
        ``"occupied"`` makes them occupied in ``grid`` (rays stop there, the robot collides,
        start and goal may not lie there). ``base_grid`` keeps the map as loaded, its
        ``unknown`` mask included.

    Notes
    -----
    Two scenarios are equal when everything but ``path`` and ``ros_map_path`` (where the
    files happen to live) is equal; grids compare cell by cell.
    """

    name: str
    description: str = ""
    grid: OccupancyGrid
    base_grid: OccupancyGrid
    obstacles: list = field(default_factory=list)
    ros_map: str | None = None
    start: np.ndarray
    goal: np.ndarray
    apf: ApfParams = ApfParams()
    lidar: Lidar = Lidar()
    predictor_params: Mapping = field(default_factory=dict)
    stuck: StuckParams = StuckParams()
    vehicle: VehicleParams = VehicleParams()
    halt_on_prediction: bool = False
    max_steps: int = DEFAULT_MAX_STEPS
    response: Any = None
    path: Path | None = None
    ros_map_path: Path | None = None
    unknown: str = "free"

    def __getattr__(self, name: str):
        # scenario.dbf, scenario.method1, ...: a registered predictor's parameters
        if not name.startswith("__"):
            params = self.__dict__.get("predictor_params")
            if params is not None and name in params:
                return params[name]
            if params is not None and name in {s.name for s in predictors()}:
                return self.params(name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def params(self, name: str):
        """The parameters of the registered predictor ``name`` (its defaults when the
        scenario was built before it was registered)."""
        params = self.predictor_params.get(name)
        if params is None:
            from lmcore.predictors import spec

            params = spec(name).params()
        return params

    def with_changes(self, **changes: Any) -> "Scenario":
        """A copy with some fields replaced, re-validated like a loaded file.

        The grid is rasterised again when ``obstacles``, ``base_grid`` or ``ros_map``
        change; changing ``ros_map`` alone loads that ROS map (relative to the folder of
        ``path``, or the current directory when ``path`` is None).

        Parameters
        ----------
        **changes
            Any field but ``grid`` (which is computed), e.g. ``start=[1.0, 2.0]``,
            ``obstacles=[*s.obstacles, Circle((3.0, 3.0), 0.5)]``,
            ``dbf=replace(s.dbf, gamma=0.9)`` (a registered predictor's name sets its
            parameters).

        Returns
        -------
        Scenario

        Raises
        ------
        ScenarioError
            When the changed scenario is invalid (e.g. the new start is inside an obstacle).
        TypeError
            For ``grid`` or an unknown field.
        """
        if "grid" in changes:
            raise TypeError("grid is computed from base_grid and obstacles: change those instead")
        names = {s.name for s in predictors()}
        moved = {k: changes.pop(k) for k in list(changes) if k in names}
        if moved:  # dbf=..., method1=...: a predictor's parameters
            changes["predictor_params"] = {**self.predictor_params,
                                           **changes.get("predictor_params", {}), **moved}
        new = replace(self, **changes)
        reload_ros_map = "ros_map" in changes and "base_grid" not in changes
        regrid = bool({"obstacles", "base_grid", "ros_map", "unknown"} & changes.keys())
        data = scenario_to_dict(new)
        base_dir = new.path.parent if new.path is not None else None
        return _build(
            data,
            source=str(new.path) if new.path is not None else f"<{new.name}>",
            base_dir=base_dir,
            path=new.path,
            default_name=new.name,
            base_grid=None if reload_ros_map else new.base_grid,
            ros_map_path=None if "ros_map" in changes else new.ros_map_path,
            grid=None if regrid else self.grid,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scenario):
            return NotImplemented
        # the same map file is the same scene, however the relative path to it is written
        # (saving to another folder rewrites it); the grids are compared cell by cell below
        if self.ros_map_path is not None and other.ros_map_path is not None:
            if Path(self.ros_map_path).resolve() != Path(other.ros_map_path).resolve():
                return False
            skip = ("path", "ros_map_path", "ros_map")
        else:
            skip = ("path", "ros_map_path")
        for f in fields(self):
            if f.name in skip:
                continue
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, OccupancyGrid) or isinstance(b, OccupancyGrid):
                if not _grids_equal(a, b):
                    return False
            elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not np.array_equal(np.asarray(a), np.asarray(b)):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # mutable arrays inside

    def __repr__(self) -> str:
        rows, cols = self.grid.occupied.shape
        where = f"ros_map={self.ros_map!r}" if self.ros_map is not None else "blank map"
        return (
            f"Scenario(name={self.name!r}, {where}, grid={rows}x{cols} cells of "
            f"{self.grid.resolution:g} m, obstacles={len(self.obstacles)}, "
            f"start={self.start.tolist()}, goal={self.goal.tolist()}, "
            f"max_steps={self.max_steps})"
        )


def _grids_equal(a: object, b: object) -> bool:
    """Cell by cell, with resolution and origin (OccupancyGrid's own equality)."""
    return isinstance(a, OccupancyGrid) and isinstance(b, OccupancyGrid) and a == b


# ---------------------------------------------------------------------------------------------
# Public functions
# ---------------------------------------------------------------------------------------------


def data_dir() -> Path:
    """The repository's ``data`` folder, located from the package (never the current directory).

    Returns
    -------
    pathlib.Path
        ``<repo>/data`` (holds ``scenarios/`` and ``maps/``).
    """
    return Path(lmcore.__file__).resolve().parent.parent / "data"


def bundled_scenarios() -> dict[str, Path]:
    """The scenario files shipped in ``data/scenarios``, by name.

    Returns
    -------
    dict of str to pathlib.Path
        File stem (``"wall"``) to absolute path, sorted by name.

    Raises
    ------
    FileNotFoundError
        When the data folder is not there (lmcore installed without its repository).
    """
    folder = data_dir() / "scenarios"
    if not folder.is_dir():
        raise FileNotFoundError(
            f"bundled scenarios not found: {folder} does not exist (the data folder ships "
            "with the lmcore repository; install it from a checkout with 'pip install -e .')"
        )
    return {p.stem: p for p in sorted(folder.glob("*.json"))}


@functools.lru_cache(maxsize=1)
def _schema_text() -> str:
    return (importlib.resources.files("lmcore.scenarios") / "schema" / "scenario.schema.json").read_text(
        encoding="utf-8"
    )


def scenario_schema() -> dict:
    """The JSON Schema (draft 2020-12) of scenario version 1, as a fresh dictionary.

    The robot's sections come from ``lmcore/scenarios/schema/scenario.schema.json``; every
    registered predictor's section is its ``schema`` (:mod:`lmcore.predictors`), placed at
    its ``section`` path, after ``sensor``.
    """
    schema = json.loads(_schema_text())
    props = schema["properties"]
    placed: dict = {}
    for spec in sorted(predictors(), key=lambda s: s.section[0] != "predictor"):
        target = placed
        for key in spec.section[:-1]:
            target = target.setdefault(key, {"type": "object", "additionalProperties": False,
                                              "properties": {}})["properties"]
        target[spec.section[-1]] = json.loads(json.dumps(spec.schema))
    from lmcore.responses import section_schema

    props["response"] = section_schema()
    keys = list(props)
    at = keys.index("sensor") + 1
    schema["properties"] = {**{k: props[k] for k in keys[:at]}, **placed,
                            **{k: props[k] for k in keys[at:]}}
    return schema


def _validator() -> Draft202012Validator:
    return _validator_for(tuple(s.name for s in predictors()))


@functools.lru_cache(maxsize=4)
def _validator_for(_registered: tuple) -> Draft202012Validator:
    # one validator per set of registered predictors (their sections are part of the schema)
    return Draft202012Validator(scenario_schema())


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read, validate and build a scenario file.

    Parameters
    ----------
    path : str or path-like
        The JSON file. Problems are reported under this name as given; a relative
        ``map.ros_map`` is resolved against the file's folder.

    Returns
    -------
    Scenario
        With ``path`` set; ``name`` defaults to the file stem.

    Raises
    ------
    ScenarioError
        Missing or unreadable file, invalid JSON (with line and column), schema or
        semantic problems (all of them).
    """
    source = os.fspath(path)
    file = Path(path)
    if file.is_dir():
        raise ScenarioError(f"{source}: {_ROOT}: is a folder, not a scenario file")
    try:
        text = read_regular_text(file, limits.MAX_SCENARIO_BYTES)
    except FileNotFoundError:
        raise ScenarioError(f"{source}: {_ROOT}: file not found") from None
    except IsADirectoryError:
        raise ScenarioError(f"{source}: {_ROOT}: is a folder, not a scenario file") from None
    except FileRefused as exc:  # a FIFO, a device, a folder, a file too large
        raise ScenarioError(f"{source}: {_ROOT}: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{source}: {_ROOT}: not UTF-8 text (bad byte at offset {exc.start})"
        ) from None
    except OSError as exc:
        raise ScenarioError(f"{source}: {_ROOT}: cannot read the file ({exc.strerror})") from None
    try:
        data = json.loads(text, object_pairs_hook=_json_object)
    except json.JSONDecodeError as exc:
        raise ScenarioError(
            f"{source}: {_ROOT}: invalid JSON at line {exc.lineno}, column {exc.colno}: "
            f"{exc.msg}"
        ) from None
    except RecursionError:
        raise ScenarioError(f"{source}: {_ROOT}: invalid JSON: nested too deeply") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits (int_max_str_digits)
        raise ScenarioError(f"{source}: {_ROOT}: invalid JSON: {got_text(str(exc))}") from None
    return _build(data, source=source, base_dir=file.parent, path=file, default_name=file.stem)


def scenario_from_dict(
    data: Mapping,
    source: str = "<dict>",
    base_dir: str | os.PathLike | None = None,
) -> Scenario:
    """Validate and build a scenario from its JSON form.

    Checks, all reported together:

    - the JSON Schema: required keys, unknown keys (with a "did you mean"), types, ranges
      (``rays >= 2``, ``fov_deg`` in (0, 360], ``range``, ``step``, sizes, radius and
      thickness > 0, ``gamma`` in (0, 1], ...), obstacle fields per ``type``;
    - every number finite (no NaN or Infinity, which Python's ``json`` accepts), no key
      given twice in the file;
    - then, once the structure is sound: the ROS map exists and loads; a blank map is a
      whole number of cells and not absurdly large; each rectangle has ``min < max`` on both
      axes; no polygon is degenerate (zero area); no obstacle lies entirely outside the map;
      start and goal are inside the map and not in an occupied cell (after rasterisation);
      the goal is more than one step ``apf.step`` away from the start.

    Parameters
    ----------
    data : mapping
        The scenario's JSON object (tuples and NumPy arrays are accepted as arrays).
    source : str
        Name used in problem messages (and for the default ``name``, its stem).
    base_dir : str or path-like, optional
        Folder a relative ``map.ros_map`` is resolved against (default: the current
        directory).

    Returns
    -------
    Scenario
        With ``path=None``.

    Raises
    ------
    ScenarioError
        With every problem found.
    """
    default_name = "unnamed" if source.startswith("<") else Path(source).stem
    return _build(
        data,
        source=source,
        base_dir=Path(base_dir) if base_dir is not None else None,
        path=None,
        default_name=default_name,
    )


def scenario_to_dict(scenario: Scenario) -> dict:
    """The full, explicit JSON form of a scenario: every section, every default written out.

    ``scenario_from_dict(scenario_to_dict(s), base_dir=...)`` equals ``s``, and converting
    that again gives the same dictionary. Floats stay floats; a ROS map scenario keeps its
    ``ros_map`` as written.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    dict
        JSON-ready (only dicts, lists, str, float, int, bool and None).

    Raises
    ------
    ValueError
        When a scenario without ``ros_map`` has a base grid that a ``width``/``height`` map
        cannot express (occupied cells or an origin other than (0, 0)).
    """
    s = scenario
    obstacles = [_floatify(_plain(obstacle_to_dict(o))) for o in s.obstacles]
    if s.ros_map is not None:
        map_d: dict = {"ros_map": s.ros_map, "unknown": s.unknown, "obstacles": obstacles}
    else:
        base = s.base_grid
        if bool(np.any(base.occupied)) or tuple(map(float, base.origin)) != (0.0, 0.0):
            raise ValueError(
                f"scenario {s.name!r}: a base grid with occupied cells or a non-zero origin "
                "needs a ROS map: write it with lmcore.scenarios.rosmap.save_ros_map and set ros_map"
            )
        rows, cols = base.occupied.shape
        res = float(base.resolution)
        map_d = {
            "width": _map_size(cols, res),
            "height": _map_size(rows, res),
            "resolution": res,
            "obstacles": obstacles,
        }
        if s.unknown != "free":
            map_d["unknown"] = s.unknown
    out: dict = {
        "version": SCENARIO_VERSION,
        "name": s.name,
        "description": s.description,
        "map": map_d,
        "start": [float(v) for v in np.asarray(s.start).reshape(-1)],
        "goal": [float(v) for v in np.asarray(s.goal).reshape(-1)],
    }
    for sec in sections():
        params = s.params(sec.attr) if sec.predictor else getattr(s, sec.attr)
        target = out
        for key in sec.path[:-1]:
            target = target.setdefault(key, {})
        target[sec.path[-1]] = params_to_json(params, sec)
    out["halt_on_prediction"] = bool(s.halt_on_prediction)
    out["max_steps"] = int(s.max_steps)
    if s.response is not None:
        out["response"] = s.response.to_json()
    return out


def save_scenario(scenario: Scenario, path: str | os.PathLike, *, overwrite: bool = False) -> Path:
    """Write a scenario as pretty JSON (indent 2, newline at the end), atomically.

    A relative ``ros_map`` is kept as written when it still resolves from the new folder to
    the same map; otherwise it is rewritten relative to the new file's folder. The file is
    written to a temporary file beside it and renamed into place
    (:func:`lmcore.scenarios.files.write_atomically`), so a failed save leaves no half file.

    Parameters
    ----------
    scenario : Scenario
    path : str or path-like
        Destination file (its folder must exist).
    overwrite : bool
        Replace an existing file (default False: an existing file is an error).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    FileExistsError
        When ``path`` exists and ``overwrite`` is False.
    OSError
        When the file cannot be written (the destination is then unchanged).
    """
    path = Path(path)
    data = scenario_to_dict(scenario)
    if scenario.ros_map is not None and scenario.ros_map_path is not None:
        written = Path(scenario.ros_map)
        target = scenario.ros_map_path.resolve()
        folder = path.parent.resolve()
        if not written.is_absolute() and (folder / written).resolve() != target:
            try:
                data["map"]["ros_map"] = Path(os.path.relpath(target, folder)).as_posix()
            except ValueError:  # another drive (Windows): no relative path exists
                data["map"]["ros_map"] = str(target)
    text = _pretty_json(data)
    write_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"),
                     overwrite=overwrite)
    return path


# ---------------------------------------------------------------------------------------------
# Building: schema phase, then semantic phase
# ---------------------------------------------------------------------------------------------


def _build(
    data: Any,
    *,
    source: str,
    base_dir: Path | None,
    path: Path | None,
    default_name: str,
    base_grid: OccupancyGrid | None = None,
    ros_map_path: Path | None = None,
    grid: OccupancyGrid | None = None,
) -> Scenario:
    map_d = data.get("map") if isinstance(data, Mapping) else None
    obstacles = map_d.get("obstacles") if isinstance(map_d, Mapping) else None
    if isinstance(obstacles, (list, tuple)) and len(obstacles) > limits.MAX_OBSTACLES:
        raise ScenarioError(_format(source, [too_many_obstacles(len(obstacles))]))
    deep = too_deep(data, limits.MAX_JSON_DEPTH)
    if deep is not None:
        raise ScenarioError(_format(source, [deep]))
    data = _plain(data)
    found = _structural_problems(data)
    if found:
        raise ScenarioError(_format(source, found))

    map_d = data["map"]
    problems: list[tuple[JsonPath, str]] = limit_problems(data)

    # The base grid: a ROS map or a blank grid.
    ros_map = map_d.get("ros_map")
    if ros_map is not None:
        if ros_map_path is None:
            ros_map_path = _resolve(ros_map, base_dir)
        if base_grid is None:
            base_grid = _load_ros_map(ros_map, ros_map_path, problems)
    else:
        ros_map_path = None
        if base_grid is None:
            base_grid = _blank_grid(map_d, problems)

    # The obstacles: geometry that needs no grid.
    obstacles = []
    sound: list[tuple[int, Any]] = []  # (index, obstacle) of the obstacles without problems
    for i, obstacle_d in enumerate(map_d.get("obstacles", [])):
        where: JsonPath = ("map", "obstacles", i)
        obstacle_d = _floatify(obstacle_d)
        own = obstacle_problems(obstacle_d, where)  # before the constructor's own checks
        if not own:
            try:
                obstacles.append(obstacle_from_dict(obstacle_d))
            except (ValueError, TypeError, KeyError) as exc:  # a last line of defence
                own = [(where, str(exc))]
            else:
                sound.append((i, obstacles[-1]))
        problems.extend(own)

    start = np.array(data["start"], dtype=float)
    goal = np.array(data["goal"], dtype=float)
    apf = params_from_json(data, section("apf"))
    distance = float(np.hypot(*(goal - start)))
    if distance <= apf.step:
        problems.append(
            (
                ("goal",),
                f"must be more than one step (apf.step = {num_text(apf.step)} m) away from start "
                f"(distance {num_text(distance)} m)",
            )
        )

    problems.extend(fidelity_problems(data, distance))
    response = None
    if "response" in data:
        response = _response_choice(data, problems)

    unknown = map_d.get("unknown", "free")
    if base_grid is not None and (grid is None or len(sound) < len(obstacles)):
        work = raster_work(_driven_map(base_grid, unknown), [o for _i, o in sound])
        if work > MAX_RASTER_CELL_TESTS:
            # its own line, before any cell is drawn (issue 20, item 14)
            raise ScenarioError(_format(source, problems + [(("map", "obstacles"), (
                f"drawing them into the map would take {work:,} cell tests, more than "
                f"{MAX_RASTER_CELL_TESTS:,}, the stated limit "
                "lmcore.scenarios.limits.MAX_RASTER_CELL_TESTS (each shape costs its bounding "
                "box on the map: use fewer or smaller shapes)"))]))
    if base_grid is not None:
        if grid is None or len(sound) < len(obstacles):
            checked_grid = rasterize(_driven_map(base_grid, unknown), [o for _i, o in sound])
        else:
            checked_grid = grid
        problems.extend(map_problems(base_grid, checked_grid, sound, start, goal))
        if grid is None:
            grid = checked_grid

    if problems:
        raise ScenarioError(_format(source, problems))

    params = {sec.attr: params_from_json(data, sec) for sec in sections() if not sec.predictor}
    params["predictor_params"] = {sec.attr: params_from_json(data, sec)
                                  for sec in sections() if sec.predictor}
    if ros_map is not None and "eta" not in data.get("apf", {}):
        # a ROS map without apf.eta: the rule of lmcore.scenarios.gains, not method.md's 10 (outdoor scale)
        choice = eta_for_map(grid, start, goal, params["lidar"], params["apf"], params["stuck"],
                             params["vehicle"])
        params["apf"] = replace(params["apf"], eta=choice.eta)
    _warn_unknown(source, base_grid, unknown, start, goal)
    return Scenario(
        name=data.get("name", default_name),
        description=data.get("description", ""),
        grid=grid,
        base_grid=base_grid,
        obstacles=obstacles,
        ros_map=ros_map,
        start=start,
        goal=goal,
        **params,
        halt_on_prediction=bool(data.get("halt_on_prediction", False)),
        max_steps=int(data.get("max_steps", DEFAULT_MAX_STEPS)),
        response=response,
        path=path,
        ros_map_path=ros_map_path,
        unknown=unknown,
    )


def _response_choice(data: Mapping, problems: list):
    """The ``response`` section as a :class:`~lmcore.responses.ResponseChoice` (its trigger
    must name a registered predictor), or None with a problem."""
    from lmcore.responses import ResponseChoice

    section_d = data["response"]
    trigger = section_d.get("trigger")
    names = [s.name for s in predictors()]
    if trigger is not None and trigger != "stall" and trigger not in names:
        problems.append((("response", "trigger"),
                         f"names no predictor: {got_text(trigger)} (have {', '.join(names)}, "
                         "or null / \"stall\" for none)"))
        return None
    if data.get("halt_on_prediction"):
        problems.append((("response",), "halt_on_prediction stops the vehicle at the alarm, "
                                        "a response acts on it: choose one"))
        return None
    return ResponseChoice.from_json(section_d)


def _driven_map(base_grid: OccupancyGrid, unknown: str) -> OccupancyGrid:
    """The base grid as the robot drives it: unknown cells occupied under ``"occupied"``."""
    if unknown == "occupied" and base_grid.unknown is not None:
        return base_grid.with_unknown_occupied()
    return base_grid


def _warn_unknown(source: str, base_grid, unknown: str, start, goal) -> None:
    """One warning line for a start or goal in unknown space that is driven as free."""
    if unknown != "free" or base_grid is None:
        return
    for key, point in (("start", start), ("goal", goal)):
        if base_grid.is_unknown(point):
            warnings.warn(
                f"{source}: {key}: {point_text(point.tolist())} is in unknown space of the ROS map, "
                "driven as free (set map.unknown to \"occupied\" to refuse it)",
                MapWarning, stacklevel=4)


def _resolve(ros_map: str, base_dir: Path | None) -> Path:
    p = Path(ros_map)
    if not p.is_absolute():
        p = (base_dir if base_dir is not None else Path.cwd()) / p
    return p.resolve()


def _load_ros_map(written: str, yaml_path: Path, problems: list) -> OccupancyGrid | None:
    where = ("map", "ros_map")
    if not yaml_path.is_file():
        problems.append((where, f"ROS map not found: {written!r} (looked for {yaml_path})"))
        return None
    try:
        grid = load_ros_map(yaml_path)
    except MapError as exc:
        problems.append((where, f"invalid ROS map: {exc}"))
    except OSError as exc:
        problems.append((where, f"cannot read the ROS map {yaml_path}: {exc.strerror or exc}"))
    else:
        unusable = ros_map_limits(grid)
        if unusable is None:
            return grid
        problems.append((where, f"invalid ROS map: {yaml_path}: {unusable}"))
    return None


def _blank_grid(map_d: Mapping, problems: list) -> OccupancyGrid | None:
    res = float(map_d.get("resolution", DEFAULT_RESOLUTION))
    counts = []
    for key in ("width", "height"):
        size = float(map_d[key])
        cells = size / res
        n = round(cells)
        if n < 1:
            problems.append(
                (("map", key), f"must be at least one cell ({num_text(res)} m) (got {num_text(size)})")
            )
        elif abs(cells - n) > EDGE_TOL:  # the tolerance of empty_grid: it then makes n cells
            problems.append(
                (
                    ("map", key),
                    f"must be a whole number of {num_text(res)} m cells "
                    f"(got {num_text(size)} = {cells:.6g} cells)",
                )
            )
        counts.append(n)
    if problems:
        return None
    cols, rows = counts
    if rows * cols > MAX_CELLS:
        problems.append(
            (
                ("map",),
                f"a {num_text(float(map_d['width']))} x {num_text(float(map_d['height']))} m map at "
                f"{num_text(res)} m has {rows * cols:,} cells (more than {MAX_CELLS:,}): "
                "use a coarser resolution (or check the units are metres)",
            )
        )
        return None
    return empty_grid(float(map_d["width"]), float(map_d["height"]), res)


# ---------------------------------------------------------------------------------------------
# Structural problems: the schema, non-finite numbers, duplicate keys
# ---------------------------------------------------------------------------------------------


class _JsonObject(dict):
    """A JSON object that remembers the keys the file gave more than once."""

    duplicates: list[str]


def _json_object(pairs: list[tuple[str, Any]]) -> _JsonObject:
    obj = _JsonObject()
    obj.duplicates = []
    for key, value in pairs:
        if key in obj and key not in obj.duplicates:
            obj.duplicates.append(key)
        obj[key] = value
    return obj


def _plain(value: Any) -> Any:
    """JSON-like Python values: mappings to dicts, tuples and arrays to lists, NumPy scalars
    to Python numbers (a file's duplicate-key record is kept)."""
    if isinstance(value, Mapping):
        out = _JsonObject() if isinstance(value, _JsonObject) else {}
        for k, v in value.items():
            out[k] = _plain(v)
        if isinstance(value, _JsonObject):
            out.duplicates = list(value.duplicates)
        return out
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _floatify(value: Any) -> Any:
    """Numbers to float (bools and strings untouched), recursively."""
    if isinstance(value, Mapping):
        return {k: _floatify(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_floatify(v) for v in value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return value


def _raw_problems(value: Any, path: JsonPath = ()) -> list[tuple[JsonPath, str]]:
    """Non-finite numbers and duplicate keys, which JSON Schema cannot see."""
    found: list[tuple[JsonPath, str]] = []
    if isinstance(value, dict):
        for key in getattr(value, "duplicates", []):
            found.append((path, f"key {_key(key)} is given more than once"))
        for key, v in value.items():
            if _SURROGATE.search(key):
                found.append((path, f"key {_key(key)} must be valid Unicode text"))
            found.extend(_raw_problems(v, path + (key,)))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            found.extend(_raw_problems(v, path + (i,)))
    elif isinstance(value, float) and not math.isfinite(value):
        found.append((path, f"must be a finite number (got {got_text(value)})"))
    elif isinstance(value, str) and _SURROGATE.search(value):
        found.append((path, f"must be valid Unicode text (got {got_text(value)}, a lone surrogate)"))
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > 1e300:
        found.append((path, f"number too large (got {got_text(value)})"))
    return found


def _inline_refs(node: Any, defs: Mapping) -> Any:
    """``node`` with every ``{"$ref": "#/$defs/x", ...}`` replaced by ``x`` (and its sibling
    keys): the obstacle subschemas hold no cycle, and resolving refs is half of jsonschema's
    time per obstacle."""
    if isinstance(node, dict):
        if "$ref" in node:
            target = _inline_refs(defs[node["$ref"].rsplit("/", 1)[-1]], defs)
            return {**target, **{k: _inline_refs(v, defs) for k, v in node.items() if k != "$ref"}}
        return {k: _inline_refs(v, defs) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline_refs(v, defs) for v in node]
    return node


@functools.lru_cache(maxsize=None)
def _obstacle_validator(kind: str | None) -> Draft202012Validator:
    """A validator of one obstacle: of its ``type``'s own branch when the type is known
    (the errors are the full schema's, without evaluating the other three ``if``s)."""
    defs = scenario_schema()["$defs"]
    for branch in defs["obstacle"]["allOf"]:
        if branch["if"]["properties"]["type"]["const"] == kind:
            return Draft202012Validator(_inline_refs(branch["then"], defs))
    return Draft202012Validator(_inline_refs(defs["obstacle"], defs))


def _schema_problems(data: Any) -> list[tuple[JsonPath, str, str]]:
    """``(path, message, keyword)`` of every schema error.

    The obstacles are validated one by one, each distinct obstacle once (jsonschema takes
    ~0.5 ms per obstacle, so 10,000 copies of one bad obstacle cost one validation), and not
    at all beyond :data:`lmcore.scenarios.limits.MAX_OBSTACLES`: that one problem is reported instead.
    """
    map_d = data.get("map") if isinstance(data, dict) else None
    obstacles = map_d.get("obstacles") if isinstance(map_d, dict) else None
    if not isinstance(obstacles, list):
        return [(w, m, e.validator) for e in _validator().iter_errors(data) for w, m in _translate(e)]
    rest = {**data, "map": {**map_d, "obstacles": []}}
    found = [(w, m, e.validator) for e in _validator().iter_errors(rest) for w, m in _translate(e)]
    where = ("map", "obstacles")
    if len(obstacles) > limits.MAX_OBSTACLES:
        return [*found, (*too_many_obstacles(len(obstacles)), "maxItems")]
    known: dict[str, list[tuple[JsonPath, str, str]]] = {}
    for i, obstacle in enumerate(obstacles):
        key = json.dumps(obstacle, sort_keys=True, default=repr)
        if key not in known:
            kind = obstacle.get("type") if isinstance(obstacle, dict) else None
            validator = _obstacle_validator(kind if isinstance(kind, str) else None)
            known[key] = [(w, m, e.validator) for e in validator.iter_errors(obstacle)
                          for w, m in _translate(e)]
        found.extend((where + (i,) + w, m, v) for w, m, v in known[key])
    return found


def _structural_problems(data: Any) -> list[tuple[JsonPath, str]]:
    raw = _raw_problems(data)
    schema_found = _schema_problems(data)
    typed = {where for where, _m, validator in schema_found if validator == "type"}
    nonfinite = {where for where, m in raw if m.startswith("must be a finite")}
    found = [(w, m) for w, m in raw if not (w in typed and m.startswith("must be a finite"))]
    # A non-finite number's bound errors ("must be > 0 (got NaN)") are noise beside it.
    found += [
        (w, m)
        for w, m, validator in schema_found
        if not (w in nonfinite and validator != "type")
    ]
    return found


_TYPE_PHRASES = {
    "number": "a number",
    "integer": "an integer",
    "string": "a string",
    "boolean": "true or false",
    "object": "an object",
    "array": "an array",
    "null": "null",
}
_BOUNDS = ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum")


def _translate(error) -> list[tuple[JsonPath, str]]:
    """One jsonschema error as short human messages, each with its JSON path."""
    where: JsonPath = tuple(error.absolute_path)
    schema = error.schema if isinstance(error.schema, dict) else {}
    validator, value, instance = error.validator, error.validator_value, error.instance
    hint = f" ({schema['x-hint']})" if "x-hint" in schema else ""

    if validator == "additionalProperties":
        allowed = list(schema.get("properties", {}))
        messages = []
        for key in instance:
            if key in allowed:
                continue
            close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
            suggestion = f" (did you mean '{close[0]}'?)" if close else ""
            messages.append((where, f"unknown key {_key(key)}{suggestion}"))
        return messages
    if validator == "required":
        return [(where, f"missing required key '{k}'{hint}") for k in value if k not in instance]

    got = f" (got {got_text(instance)})"
    if "x-message" in schema:
        message = schema["x-message"].replace("{got}", got_text(instance))
    elif validator == "type":
        kinds = [value] if isinstance(value, str) else list(value)
        message = "must be " + " or ".join(_TYPE_PHRASES.get(k, k) for k in kinds) + got
    elif validator in _BOUNDS:
        message = _bounds_message(schema, validator) + got
    elif validator == "enum":
        choices = ", ".join(v if isinstance(v, str) else json.dumps(v) for v in value)
        message = f"must be one of {choices}{got}"
    elif validator == "const":
        message = f"must be {json.dumps(value)}{got}"
    elif validator == "minItems":
        message = f"must have at least {value} items (got {len(instance)})"
    elif validator == "maxItems":
        message = f"must have at most {value} items (got {len(instance)})"
    elif validator == "maxLength":  # the value itself may be megabytes: only its length
        message = f"must have at most {value} characters (got {len(instance):,})"
    elif validator == "minLength":
        message = "must not be empty" if value == 1 else f"must have at least {value} characters"
    elif validator is None:  # a `false` subschema
        message = "is not allowed here"
    else:  # a keyword this translator does not know yet: jsonschema's own words, shortened
        message = error.message if len(error.message) <= 200 else error.message[:197] + "..."
    return [(where, message + hint)]


def _bounds_message(schema: Mapping, violated: str) -> str:
    """``must be > 0`` or, with both bounds, ``must be in (0, 360]``; a bound that is a
    stated limit (``x-limit``, naming its constant in :mod:`lmcore.scenarios.limits`) is reported alone,
    with the limit's name."""
    limit = schema.get("x-limit", {}).get(violated)
    if limit is not None:
        op = {"minimum": ">=", "exclusiveMinimum": ">", "maximum": "<=",
              "exclusiveMaximum": "<"}[violated]
        return (f"must be {op} {num_text(schema[violated])}, the stated limit "
                f"lmcore.scenarios.limits.{limit.lstrip('-')}")
    if violated in ("minimum", "exclusiveMinimum") and "x-limit" in schema:
        schema = {violated: schema[violated]}  # the other bound is a limit: not this problem
    low = ("(", schema["exclusiveMinimum"]) if "exclusiveMinimum" in schema else (
        ("[", schema["minimum"]) if "minimum" in schema else None
    )
    high = (")", schema["exclusiveMaximum"]) if "exclusiveMaximum" in schema else (
        ("]", schema["maximum"]) if "maximum" in schema else None
    )
    if low and high:
        return f"must be in {low[0]}{got_text(low[1])}, {got_text(high[1])}{high[0]}"
    if low:
        return f"must be {'>' if low[0] == '(' else '>='} {got_text(low[1])}"
    return f"must be {'<' if high[0] == ')' else '<='} {got_text(high[1])}"


# ---------------------------------------------------------------------------------------------
# Formatting
# ---------------------------------------------------------------------------------------------

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _format_path(path: JsonPath) -> str:
    """``("map", "obstacles", 2, "radius")`` -> ``map.obstacles[2].radius``; ``()`` -> (root)."""
    if not path:
        return _ROOT
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        elif _IDENTIFIER.match(part):
            out += f".{part}" if out else part
        else:
            out += f"[{json.dumps(part)}]"
    return out


def _sort_key(item: tuple[JsonPath, str]) -> tuple:
    where, message = item
    return tuple((0, p, "") if isinstance(p, int) else (1, 0, p) for p in where), message


def _format(source: str, problems: list[tuple[JsonPath, str]]) -> list[str]:
    """Sorted by path, deduplicated, each ``"{source}: {json.path}: {message}"``."""
    lines: list[str] = []
    seen: set[str] = set()  # a set, not the list: 100,000 problems must not take minutes
    for where, message in sorted(problems, key=_sort_key):
        line = f"{source}: {_format_path(where)}: {message}"
        if line not in seen:
            seen.add(line)
            lines.append(line)
    return lines


_SURROGATE = re.compile("[\ud800-\udfff]")


def _key(key: str) -> str:
    """A key for a message: ``'gama'``, or JSON-escaped and shortened when it is not plain
    printable text (a newline, a lone surrogate, 10 MB of it)."""
    if key.isprintable() and not _SURROGATE.search(key) and len(key) <= GOT_MAX_CHARS:
        return f"'{key}'"
    return got_text(key)


def _map_size(cells: int, res: float) -> float:
    """``cells * res`` in metres, written 40.05 rather than 40.050000000000004 when the
    rounded value still gives exactly ``cells`` cells."""
    size = cells * res
    rounded = float(round(size, 9))
    return rounded if abs(rounded / res - cells) <= EDGE_TOL / 2 else size


_NUMBER_LIST = re.compile(r"\[\n\s+(-?[\d.eE+-]+(?:,\n\s+-?[\d.eE+-]+)*)\n\s*\]")


def _pretty_json(data: Mapping) -> str:
    """Indent 2, with short lists of numbers (points) kept on one line."""
    text = json.dumps(data, indent=2, allow_nan=False)
    text = _NUMBER_LIST.sub(lambda m: "[" + re.sub(r",\n\s+", ", ", m.group(1)) + "]", text)
    return text + "\n"
