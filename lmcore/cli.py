"""Command line: ``lmcore run``, ``lmcore reproduce`` and ``lmcore benchmark``
(contracts.md).

Bad input (a missing file, invalid JSON, a schema or semantic error, an out-of-range
option) exits with status 2 and one clear message on stderr, never a traceback; a scenario
with several problems prints one line per problem (at most
:data:`lmcore.scenarios.limits.MAX_REPORTED_PROBLEMS`, then a count). A standard output that cannot be
written (a closed pipe, a full disk) ends with status 1 and one line, Ctrl-C with status 130
and one line. No warning reaches stderr (the stated limits keep the numbers in range).
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import signal
import sys
from pathlib import Path
import warnings

from lmcore.scenarios.files import shown_name, shown_text

__all__ = ["main"]


class UsageError(Exception):
    """Bad input from the user: reported on stderr, exit status 2."""


def _gamma(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number in (0, 1] (got {text!r})")
    if not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise argparse.ArgumentTypeError(f"must be in (0, 1] (got {text})")
    return value


class _OneLineParser(argparse.ArgumentParser):
    """argparse, with a usage error in one line (no usage block above it)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="lmcore",
        description="Local-minimum prediction for APF navigation (Lee et al. 2025).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run one scenario with every predictor observing")
    run.add_argument("scenario", metavar="SCENARIO.json", nargs="?", default=None,
                     help="the scenario file (or give --map, --start and --goal instead)")
    _add_map_options(run)
    run.add_argument("--gamma", type=_gamma, default=None,
                     help="alarm threshold of the Bayesian predictor, in (0, 1]")
    run.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    run.add_argument("--plot", metavar="OUT.png", default=None,
                     help="write the trajectory and belief figure to this PNG file")
    run.add_argument("--overwrite", action="store_true",
                     help="let --plot and --save-scenario replace an existing file lmcore did "
                          "not write (never an input of the run)")
    run.add_argument("--extent", metavar="XMIN,XMAX,YMIN,YMAX", type=_extent, default=None,
                     help="the map region the figure shows, in metres (default: the "
                          "trajectory, start, goal and the predictor's areas)")
    from lmcore.responses import BUILTIN as _RESPONSES

    run.add_argument("--response", choices=_RESPONSES, default=None, metavar="RESPONSE",
                     help="what the vehicle does about a trap: " + ", ".join(_RESPONSES)
                          + " (default: the scenario's response section, else none)")
    run.add_argument("--trigger", metavar="PREDICTOR", default=None,
                     help="the predictor whose alarm triggers the response, or 'stall' "
                          "(default: the response's own, e.g. hazard for replan)")

    rep = sub.add_parser("reproduce", help="the paper's Table 1 from the bundled scenarios")
    rep.add_argument("--out", metavar="DIR", default="results",
                     help="folder for the figures (default: results/); its own earlier "
                          "figures are replaced, another file of the same name is not")
    rep.add_argument("--overwrite", action="store_true",
                     help="let reproduce replace a file of DIR with one of its figures' names "
                          "that lmcore did not write")

    _add_benchmark_parser(sub)
    _add_train_hazard_parser(sub)
    _add_responses_parser(sub)
    return parser


def _load(path: str):
    from lmcore.scenarios.limits import MAX_REPORTED_PROBLEMS
    from lmcore.scenarios.scenario import ScenarioError, load_scenario

    try:
        return load_scenario(path)
    except ScenarioError as err:
        raise UsageError(_problem_lines(err, source=path)) from None
    except (ValueError, RuntimeError, OSError) as err:
        raise UsageError(f"{shown_name(path)}: map.ros_map: {_path_problem(err)}") from None


def _problem_lines(err, source: str | None = None) -> str:
    """The loader's problems, one line each (at most MAX_REPORTED_PROBLEMS, then a count):
    ``source`` at the start of a line shown as :func:`~lmcore.scenarios.files.shown_name`
    shows it, any control character left escaped (a problem never spans two lines)."""
    from lmcore.scenarios.limits import MAX_REPORTED_PROBLEMS

    lines = []
    for line in err.problems[:MAX_REPORTED_PROBLEMS]:
        if source is not None and line.startswith(f"{source}: "):
            line = shown_name(source) + line[len(source):]
        lines.append(shown_text(line))
    if len(err.problems) > len(lines):
        lines.append(f"... and {len(err.problems) - len(lines):,} more problems")
    return "\n".join(lines)


def _derived_name(stem: str) -> str:
    """The scenario name of a ``--map`` run, from the map file's stem: valid whatever the
    file is called (a byte that is not UTF-8 becomes U+FFFD, a control character '?', at
    most MAX_NAME_CHARS characters)."""
    from lmcore.scenarios.limits import MAX_NAME_CHARS

    text = stem.encode("utf-8", "surrogateescape").decode("utf-8", "replace")
    text = "".join(c if c.isprintable() else "?" for c in text)[:MAX_NAME_CHARS]
    return text or "map"


def _path_problem(err: Exception) -> str:
    """Why a ROS map path given by the user cannot be resolved, in words (the loader's
    ``Path.resolve`` raises these for the path of ``map.ros_map``)."""
    if isinstance(err, ValueError) and "null" in str(err):
        return "the path holds a NUL character"
    if isinstance(err, RuntimeError) or getattr(err, "errno", None) == errno.ELOOP:
        return "the path is a loop of symbolic links"
    return f"cannot resolve the path ({getattr(err, 'strerror', None) or err})"


#: The ``Software`` text chunk of every PNG lmcore draws: ``--plot`` replaces a file that has it.
PNG_SOFTWARE = "lmcore (https://github.com/lmcore; a figure of lmcore run or reproduce)"


def _save_png(fig, path: Path) -> None:
    """Write ``fig`` as a PNG through a temporary file: the old file survives any failure."""
    from lmcore.scenarios.files import write_atomically

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110,
                                                       metadata={"Software": PNG_SOFTWARE}))
    except OSError as err:
        raise UsageError(f"{shown_name(path)}: cannot write the figure ({err.strerror or err})") from None


def cmd_run(args) -> int:
    """``lmcore run``: one episode, a summary or the contract's JSON."""
    from lmcore.analysis.experiment import run_scenario
    from lmcore.scenarios.gains import moving_away_warning, stopped_short_note

    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise UsageError(f"--plot: the figure is written as PNG, name it *.png (got {shown_name(args.plot)})")
    scenario = _with_map_warnings(_scenario_of, args)
    _check_outputs(args, scenario)
    response = _response_choice(scenario, args)
    if response != scenario.response:  # the scenario that runs, --save-scenario included
        scenario = scenario.with_changes(response=response)
    if args.save_scenario is not None:
        _save_scenario(scenario, args.save_scenario)
    episode = run_scenario(scenario, gamma=args.gamma, response=response)
    for name, p in episode.predictors.items():  # e.g. the hazard without its model file
        if getattr(p, "unavailable", None):
            print(f"lmcore run: note: {name}: {p.unavailable}", file=sys.stderr)
    warning = moving_away_warning(scenario, episode)
    if warning is not None:
        print(f"lmcore run: warning: {warning}", file=sys.stderr)
    # a map run that ends short of a goal in plain sight says why, on stderr (stdout of
    # --json stays one JSON object)
    note = stopped_short_note(scenario, episode) if scenario.ros_map is not None else None
    if note is not None:
        print(f"lmcore run: note: {note}", file=sys.stderr)
    if args.plot is not None:
        from lmcore.labs.plotting import episode_figure

        fig = episode_figure(scenario, episode, title=scenario.name, extent=args.extent)
        _save_png(fig, Path(args.plot))
    if args.json:
        print(json.dumps(episode.to_json(scenario.name)))
        return 0
    print(f"scenario {scenario.name}: {episode.outcome} after {episode.steps} steps"
          + (f" (stuck at step {episode.stuck_step}, {episode.stuck_reason})"
             if episode.stuck_step is not None else ""))
    print(f"final position ({episode.final_position[0]:.2f}, {episode.final_position[1]:.2f}) m, "
          f"{episode.distance_to_goal:.2f} m from the goal")
    if episode.response is not None:
        print(_response_line(episode))
    for name, alarm in episode.predictions.items():
        if alarm is None:
            print(f"  {name:8s} no alarm")
        else:
            print(f"  {name:8s} alarm at step {alarm.step}: {alarm.message}")
    if args.plot is not None:
        print(f"figure written to {shown_name(args.plot)}")
    return 0


def _response_choice(scenario, args):
    """The response of ``lmcore run``: ``--response`` / ``--trigger``, else the scenario's."""
    from lmcore.predictors import predictors
    from lmcore.responses import STALL, ResponseChoice

    if args.trigger is not None and args.response is None and scenario.response is None:
        raise UsageError("--trigger needs a response (--response NAME, or a response "
                         "section in the scenario)")
    names = [s.name for s in predictors()]
    if args.trigger is not None and args.trigger != STALL and args.trigger not in names:
        raise UsageError(f"--trigger: no predictor {args.trigger!r} (have {', '.join(names)}, "
                         f"or {STALL})")
    if args.response is None:
        choice = scenario.response
        if choice is not None and args.trigger is not None:
            choice = ResponseChoice.of(choice.name, args.trigger, choice.params)
        return choice
    if scenario.halt_on_prediction:
        raise UsageError("the scenario sets halt_on_prediction (the vehicle stops at the "
                         "alarm); a response acts on the alarm instead: drop one")
    params = (scenario.response.params if scenario.response is not None
              and scenario.response.name == args.response else None)
    return ResponseChoice.of(args.response, "default" if args.trigger is None else args.trigger,
                             params)


def _response_line(episode) -> str:
    """One line on what the response did."""
    r = episode.response
    kinds: dict = {}
    for _t, kind, _d in r.events:
        kinds[kind] = kinds.get(kind, 0) + 1
    trigger = episode.trigger or "the stall"
    done = ", ".join(f"{k} x{n}" for k, n in kinds.items()) or "nothing"
    extra = ""
    summary = getattr(r, "summary", None)
    if callable(summary):
        ms = summary().get("replan_ms")
        if ms:
            extra = f"; replanning {max(ms):.1f} ms at most ({len(ms)} plans)"
    stalls = f", stalls at {episode.stalls}" if episode.stalls else ""
    return (f"response {r.name} (triggered by {trigger}): {done}{stalls}; path "
            f"{episode.path_length():.2f} m{extra}")


def _point_option(text: str) -> list[float]:
    """``X,Y`` in metres, for ``--start`` and ``--goal``."""
    parts = text.split(",")
    try:
        point = [float(p) for p in parts]
    except ValueError:
        point = []
    if len(point) != 2 or not all(math.isfinite(v) for v in point):
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, e.g. 1.5,2 (got {text!r})")
    return point


def _extent(text: str) -> tuple[float, float, float, float]:
    """``XMIN,XMAX,YMIN,YMAX`` in metres, for ``--extent``."""
    try:
        box = tuple(float(p) for p in text.split(","))
    except ValueError:
        box = ()
    if len(box) != 4 or not all(math.isfinite(v) for v in box) or not (
            box[0] < box[1] and box[2] < box[3]):
        raise argparse.ArgumentTypeError(
            f"expected XMIN,XMAX,YMIN,YMAX in metres with XMIN < XMAX and YMIN < YMAX (got {text!r})")
    return box  # type: ignore[return-value]


def _setting(text: str) -> tuple[list[str], object]:
    """``key.path=value`` for ``--set``: the value as JSON when it parses, else a string."""
    key, sep, raw = text.partition("=")
    path = key.strip().split(".")
    if not sep or not all(path):
        raise argparse.ArgumentTypeError(
            f"expected key.path=value, e.g. apf.eta=0.1 or map.unknown=occupied (got {text!r})")
    try:
        value = json.loads(raw)
    except ValueError:
        value = raw
    return path, value


#: The options whose value may start with '-' (a negative coordinate), and its number count.
_POINT_OPTIONS = {"--start": 2, "--goal": 2, "--extent": 4}


def _joined_points(argv: list[str]) -> list[str]:
    """``argv`` with ``--start -2,-0.5`` written as ``--start=-2,-0.5`` (also ``--goal``, ``--extent``).

    argparse takes a value starting with '-' for an option and stops with "expected one
    argument"; a value that reads as numbers separated by commas, as many as the option
    wants, is joined to its option here so that negative coordinates work as written.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        count = _POINT_OPTIONS.get(token)
        if count is not None and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            parts = argv[i + 1].split(",")
            try:
                numbers = len(parts) == count and all(math.isfinite(float(p)) for p in parts)
            except ValueError:
                numbers = False
            if numbers:
                out.append(f"{token}={argv[i + 1]}")
                i += 2
                continue
        out.append(token)
        i += 1
    return out


def _add_map_options(run) -> None:
    """The options of ``lmcore run`` that build or change a scenario on the command line."""
    run.add_argument("--map", metavar="MAP.yaml", default=None,
                     help="a ROS map (map_server YAML) to run on instead of a scenario file")
    run.add_argument("--start", metavar="X,Y", type=_point_option, default=None,
                     help="start position in metres (needed with --map), e.g. --start -1.5,2")
    run.add_argument("--goal", metavar="X,Y", type=_point_option, default=None,
                     help="goal position in metres (needed with --map)")
    run.add_argument("--set", metavar="KEY.PATH=VALUE", type=_setting, action="append",
                     default=[], dest="settings",
                     help="set any scenario field, e.g. --set apf.eta=0.1 --set sensor.range=3 "
                          "--set map.unknown=occupied (repeatable; the value is JSON or a string)")
    run.add_argument("--save-scenario", metavar="OUT.json", default=None,
                     help="write the scenario that runs (every field explicit) to this file")


def _with_map_warnings(function, *args):
    """``function(*args)``, printing each map warning it raises as one line on stderr."""
    import warnings

    from lmcore.scenarios.rosmap import MapWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MapWarning)
        try:
            return function(*args)
        finally:
            for w in caught:  # other warnings as Python shows them
                if issubclass(w.category, MapWarning):
                    print(f"lmcore run: warning: {shown_text(w.message)}", file=sys.stderr)
                else:
                    warnings.showwarning(w.message, w.category, w.filename, w.lineno)


def _scenario_data(path: str) -> dict:
    """The JSON object of a scenario file, or the loader's one-line error."""
    from lmcore.scenarios.files import read_regular_text
    from lmcore.scenarios.limits import MAX_SCENARIO_BYTES

    try:  # the loader's reader: no FIFO, device or folder, at most MAX_SCENARIO_BYTES
        data = json.loads(read_regular_text(path, MAX_SCENARIO_BYTES))
    except (OSError, ValueError, RecursionError):
        data = None
    if not isinstance(data, dict):
        _load(path)  # raises the loader's own message
        raise UsageError(f"{shown_name(path)}: expected a JSON object")
    return data


def _scenario_of(args):
    """The scenario to run: a file, or ``--map`` with ``--start`` and ``--goal``, then ``--set``."""
    from lmcore.scenarios.scenario import ScenarioError, scenario_from_dict

    if args.scenario is not None and args.scenario.lower().endswith((".yaml", ".yml")):
        raise UsageError(f"{shown_name(args.scenario)}: this is a ROS map, not a scenario: run "
                         f"it with lmcore run --map {shown_name(args.scenario)} --start X,Y "
                         "--goal X,Y")
    if args.scenario is not None and args.scenario.lower().endswith((".pgm", ".png")):
        raise UsageError(f"{shown_name(args.scenario)}: this is a map image, not a scenario: run its YAML "
                         "with lmcore run --map MAP.yaml --start X,Y --goal X,Y")
    if args.scenario is not None and args.map is not None:
        raise UsageError("give a scenario file or --map, not both (change a scenario's map "
                         "with --set map.ros_map=PATH)")
    if args.scenario is None and args.map is None:
        raise UsageError("give a scenario file, or --map MAP.yaml --start X,Y --goal X,Y")
    if args.map is not None:
        missing = [o for o, v in (("--start", args.start), ("--goal", args.goal)) if v is None]
        if missing:
            raise UsageError(f"--map needs {' and '.join(missing)} (X,Y in metres)")
        try:
            args.map.encode("utf-8")
        except UnicodeEncodeError:  # a byte of a Latin-1 name: os.fsdecode's lone surrogate
            raise UsageError(f"--map {shown_name(args.map)}: the file name is not UTF-8 text, "
                             "which a scenario's map.ros_map must be; rename the file (or link "
                             "to it under a UTF-8 name)") from None
        data: dict = {"version": 1, "name": _derived_name(Path(args.map).stem),
                      "map": {"ros_map": args.map}}
        source, base_dir = args.map, Path.cwd()
    elif not (args.settings or args.start or args.goal or args.save_scenario):
        return _load(args.scenario)  # exactly as contracts.md: the file as it is
    else:
        data = _scenario_data(args.scenario)
        source, base_dir = args.scenario, Path(args.scenario).parent
    for key, point in (("start", args.start), ("goal", args.goal)):
        if point is not None:
            data[key] = point
    for path, value in args.settings:
        target = data
        for key in path[:-1]:
            if not isinstance(target.get(key, {}), dict):
                raise UsageError(f"--set {'.'.join(path)}: {key} is not a section")
            target = target.setdefault(key, {})
        target[path[-1]] = value
    map_d, apf_d = data.get("map"), data.get("apf", {})  # any JSON after --set map=5
    eta_rule = (isinstance(map_d, dict) and "ros_map" in map_d
                and isinstance(apf_d, dict) and "eta" not in apf_d)
    try:
        scenario = scenario_from_dict(data, source=shown_name(source), base_dir=base_dir)
    except ScenarioError as err:
        raise UsageError(_problem_lines(err)) from None
    except (ValueError, RuntimeError, OSError) as err:
        raise UsageError(f"{shown_name(source)}: map.ros_map: {_path_problem(err)}") from None
    if eta_rule:
        print(f"lmcore run: apf.eta = {scenario.apf.eta:.3g} from the map's rule (lmcore.scenarios.gains; "
              "set it with --set apf.eta=...)", file=sys.stderr)
    return scenario


def _save_scenario(scenario, out: str) -> None:
    """``--save-scenario``: :func:`_check_outputs` has allowed replacing ``out``."""
    from lmcore.scenarios.scenario import save_scenario

    try:
        save_scenario(scenario, out, overwrite=True)
    except OSError as err:
        raise UsageError(f"{shown_name(out)}: cannot write the scenario ({err.strerror or err})") from None
    print(f"scenario written to {shown_name(out)}", file=sys.stderr)


def _same_file(a, b) -> bool:
    """Whether two paths name one file (the same inode, or the same path once resolved)."""
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        pass
    try:
        return os.path.realpath(a) == os.path.realpath(b)
    except (OSError, ValueError):
        return False


def _inputs(args, scenario) -> list[tuple[str, object]]:
    """The files this run reads: the scenario, the ROS map's YAML and its image."""
    from lmcore.scenarios.rosmap import read_map_yaml

    found: list[tuple[str, object]] = []
    if args.scenario is not None:
        found.append(("the scenario file", args.scenario))
    yaml_path = getattr(scenario, "ros_map_path", None)
    if yaml_path is not None:
        found.append(("the ROS map's YAML", yaml_path))
        try:
            found.append(("the ROS map's image", read_map_yaml(yaml_path).image_path))
        except Exception:  # the map was read a moment ago; a changed file only loses this check
            pass
    return found


def _written_by_lmcore(option: str, path: str) -> bool:
    """Whether the existing file ``path`` is a previous output of ``option``: for ``--plot``
    a PNG with lmcore's ``Software`` text chunk, for ``--save-scenario`` a JSON object with
    ``"version": 1`` (a scenario file)."""
    from lmcore.scenarios.files import png_text, read_regular_text
    from lmcore.scenarios.limits import MAX_SCENARIO_BYTES

    if option == "--plot":
        return png_text(path, "Software") == PNG_SOFTWARE
    try:
        data = json.loads(read_regular_text(path, MAX_SCENARIO_BYTES))
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(data, dict) and data.get("version") == 1


def _check_outputs(args, scenario) -> None:
    """Refuse, before anything is written, an output that is an input of the run, that the
    other output names too, or that exists and is no previous output of its option (unless
    ``--overwrite``)."""
    outputs = [(o, v) for o, v in (("--save-scenario", args.save_scenario), ("--plot", args.plot))
               if v is not None]
    if len(outputs) == 2 and _same_file(outputs[0][1], outputs[1][1]):
        raise UsageError(f"--save-scenario and --plot name one file ({shown_name(outputs[1][1])}): give "
                         "each its own")
    inputs = _inputs(args, scenario)
    for option, out in outputs:
        for what, path in inputs:
            if _same_file(out, path):
                raise UsageError(f"{option} {shown_name(out)}: is {what}, an input of this run; lmcore "
                                 "never writes over its inputs (choose another name)")
        if os.path.lexists(out) and not args.overwrite and not _written_by_lmcore(option, out):
            kind = "figure" if option == "--plot" else "scenario"
            raise UsageError(f"{option} {shown_name(out)}: exists and is not a {kind} lmcore wrote; give "
                             "--overwrite to replace it, or another name")


def _check_reproduce_outputs(out: Path, names, inputs, overwrite: bool) -> None:
    """Refuse, before anything is simulated, a ``--out`` that is no folder, a figure name in
    it that is an input of the run (a link to a bundled scenario), or an existing file of a
    figure's name that is no figure lmcore wrote (unless ``overwrite``): the rule of
    ``--plot`` (:func:`_written_by_lmcore`)."""
    if os.path.lexists(out) and not out.is_dir():
        raise UsageError(f"--out {shown_name(out)}: exists and is not a folder; give a folder "
                         "for the figures")
    foreign = []
    for name in names:
        path = out / name
        for inp in inputs:
            if _same_file(path, inp):
                raise UsageError(f"--out {shown_name(out)}: {shown_name(name)} is the bundled "
                                 f"scenario {shown_name(Path(inp).name)}, an input of this "
                                 "run; lmcore never writes over its inputs (choose another "
                                 "--out)")
        if os.path.lexists(path) and not overwrite and not _written_by_lmcore("--plot", path):
            foreign.append(name)
    if foreign:
        more = f" (and {len(foreign) - 1} more of its names)" if len(foreign) > 1 else ""
        raise UsageError(f"--out {shown_name(out)}: {shown_name(foreign[0])} exists and is not "
                         f"a figure lmcore wrote{more}; give --overwrite to replace it, or "
                         "another --out")


def cmd_reproduce(args) -> int:
    """``lmcore reproduce``: Table 1 beside the paper's numbers under both vehicle models,
    and an analogue of every figure of the paper."""
    from lmcore.analysis.experiment import run_scenario
    from lmcore.labs.paper import (PAPER_FIGURE_NAMES, format_table1, paper_figures,
                                   paper_table1, table1, with_obstacle_ii, with_vehicle_model)
    from lmcore.labs.plotting import episode_figure
    from lmcore.scenarios.scenario import data_dir, load_scenario

    reference = paper_table1()
    out = Path(args.out)
    episodes, scenarios = {}, {}
    cases = list(reference["cases"].items())
    _check_reproduce_outputs(
        out, [f"{case}.png" for case, _ in cases] + list(PAPER_FIGURE_NAMES),
        [data_dir() / "scenarios" / ref["scenario"] for _, ref in cases],
        getattr(args, "overwrite", False))
    for i, (case, ref) in enumerate(cases, 1):
        path = data_dir() / "scenarios" / ref["scenario"]
        print(f"[{i}/{len(cases)}] simulating {ref['label']} ({path.name}) ...",
              file=sys.stderr, flush=True)
        scenarios[case] = load_scenario(path)
        episodes[case] = run_scenario(scenarios[case], gamma=reference["gamma"])
    # the other vehicle model: holonomic when the file drives the unicycle, and back
    models = {case: sc.vehicle.model for case, sc in scenarios.items()}
    other_model = {"unicycle": "holonomic", "holonomic": "unicycle"}
    others = {}
    for case, sc in scenarios.items():
        print(f"simulating {case} with the {other_model[models[case]]} vehicle ...",
              file=sys.stderr, flush=True)
        others[case] = run_scenario(with_vehicle_model(sc, other_model[models[case]]),
                                    gamma=reference["gamma"], keep_areas=False)
    rows = table1(episodes, reference)
    for label, eps, model_of in (("the scenario files' vehicle", episodes, models),
                                 ("the other vehicle model", others,
                                  {c: other_model[m] for c, m in models.items()})):
        named = ", ".join(f"{c}: {m}" for c, m in model_of.items())
        print(f"Table 1: time steps to local-minimum detection (gamma = {reference['gamma']}), "
              f"{label} ({named})")
        print(format_table1(table1(eps, reference)))
        print()
    for r in rows:
        if r.method == "dbf" and r.fired:
            print(f"{r.case}: the Bayesian alarm comes {r.lead} steps before the stall "
                  f"(belief {r.belief:.2f}, {r.steps_remaining} steps to X_lm predicted)")
        elif r.method != "dbf":
            verdict = (f"fires at step {r.alarm_step}, {r.lead} steps before the stall"
                       if r.fired else "does not fire before the stall")
            print(f"{r.case}: {r.method} {verdict}")
    for i, (case, ep) in enumerate(episodes.items(), 1):
        path = out / f"{case}.png"
        print(f"[{i}/{len(episodes)}] drawing {path} ...", file=sys.stderr, flush=True)
        fig = episode_figure(scenarios[case], ep, title=reference["cases"][case]["label"])
        _save_png(fig, path)
    scene_ii = with_obstacle_ii(scenarios["wall"])
    figures = paper_figures(scenarios, episodes, reference,
                            obstacle_ii=(scene_ii, run_scenario(scene_ii, keep_areas=False)))
    for name, fig in figures.items():
        print(f"drawing {out / name} ...", file=sys.stderr, flush=True)
        _save_png(fig, out / name)
    written = [f"{c}.png" for c in episodes] + list(figures)
    print(f"\nfigures written to {out}/ ({', '.join(written)})")
    print("open the lab: bash run.sh lab  (the notebooks in JupyterLab; the book: bash run.sh book)")
    return 0


def _whole_number(least: int):
    """An argparse type: a whole number of at least ``least`` (a one-line error otherwise)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number (got {text!r})")
        if value < least:
            raise argparse.ArgumentTypeError(f"must be at least {least} (got {value})")
        return value
    return parse


def _add_benchmark_parser(sub) -> None:
    """``lmcore benchmark``: the predictors scored on random worlds (:mod:`lmcore.analysis.benchmark`)."""
    from lmcore.analysis.worlds import FAMILIES

    positive = _whole_number(1)

    b = sub.add_parser("benchmark", help="score the predictors on seeded random worlds")
    from lmcore.analysis.benchmark import DEV_SEED, MAX_EPISODES, TEST_SEED
    from lmcore.analysis.evaluation import HORIZON

    b.add_argument("--episodes", type=positive, default=1000,
                   help=f"test episodes (1000; at most {MAX_EPISODES:,} per run with the "
                        f"development split)")
    b.add_argument("--dev-episodes", type=positive, default=None, metavar="N",
                   help="development episodes, on which every method is tuned (default: as "
                        "many as --episodes)")
    b.add_argument("--seed", type=_whole_number(0), default=TEST_SEED,
                   help=f"the test split's seed ({TEST_SEED}, the pre-registered one)")
    b.add_argument("--dev-seed", type=_whole_number(0), default=DEV_SEED,
                   help=f"the development split's seed ({DEV_SEED})")
    b.add_argument("--horizon", type=positive, default=HORIZON, metavar="H",
                   help=f"an alarm counts as a hit 1 to H steps before the stall ({HORIZON})")
    b.add_argument("--jobs", type=positive, default=os.cpu_count() or 1,
                   help="local worker processes (default: the core count)")
    b.add_argument("--families", nargs="+", choices=FAMILIES, default=list(FAMILIES),
                   metavar="FAMILY", help=f"world families ({', '.join(FAMILIES)})")
    b.add_argument("--out", metavar="DIR", default="results/benchmark",
                   help="folder of episodes.csv.gz, tuning.json, summary.json and the "
                        "figures")
    b.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run on this Dask distributed scheduler instead of local processes")
    b.add_argument("--resume", action="store_true",
                   help="keep the finished episodes in --out and run only the others")
    b.add_argument("--retry-errors", action="store_true",
                   help="with --resume: run the episodes recorded as errors again too")
    b.add_argument("--overwrite", action="store_true",
                   help="replace the episodes of a run already in --out (refused otherwise)")
    b.add_argument("--compare-dask", type=positive, default=None, metavar="N",
                   help="then time the first N episodes of each split on --jobs local "
                        "processes and on a Dask LocalCluster of as many workers, and print "
                        "both")


def cmd_benchmark(args) -> int:
    """``lmcore benchmark``: run, print the headline table and the speed footer."""
    from lmcore.analysis.benchmark import BenchmarkError, RunConfig, compare_schedulers, format_table
    from lmcore.analysis.benchmark import run_benchmark

    config = RunConfig(episodes=args.episodes, seed=args.seed,
                       dev_episodes=args.dev_episodes, dev_seed=args.dev_seed,
                       families=tuple(args.families), horizon=args.horizon)
    try:
        result = run_benchmark(config, Path(args.out), jobs=args.jobs,
                               scheduler=args.scheduler, resume=args.resume,
                               retry_errors=args.retry_errors, overwrite=args.overwrite)
    except BenchmarkError as err:
        raise UsageError(str(err)) from None
    except OSError as err:
        raise UsageError(f"{args.out}: {err.strerror or err}") from None
    s = result.summary
    print(f"lmcore benchmark: {s['episodes']['dev']} development episodes (seed "
          f"{config.dev_seed}: every choice made there), {s['episodes']['test']} held-out "
          f"test episodes (seed {config.seed}: the table), {s['episodes']['errors']} errors; "
          f"families {', '.join(config.families)}; a hit is 1 to {config.horizon} steps "
          f"ahead")
    print(format_table(s))
    print(f"files in {args.out}/: episodes.csv.gz, tuning.json, summary.json, "
          + ", ".join(result.figures))
    rate = result.ran / result.seconds if result.seconds > 0 else float("nan")
    where = (f"Dask scheduler {args.scheduler}" if args.scheduler
             else f"{args.jobs} local process{'es' if args.jobs > 1 else ''}")
    print(f"speed: {result.ran} episodes in {result.seconds:.1f} s = {rate:.1f} episodes/s on "
          f"{result.workers} workers ({where}), {os.cpu_count()} cores")
    if result.ran:
        per = result.cpu_s / result.ran
        print(f"worker CPU time {result.cpu_s:.1f} s = {1e3 * per:.1f} ms per episode, i.e. "
              f"{result.workers / per:.1f} episodes/s on {result.workers} idle cores "
              f"(the wall clock above includes the workers' start and any other load)")
    if result.ran:
        from lmcore.analysis.benchmark import predictor_costs

        cost = predictor_costs(config)
        us = cost["us_per_step"]
        print(f"per-step cost in this process ({cost['steps']} steps of the first development "
              "episodes): " + ", ".join(f"{k} {v:.0f} us" for k, v in us.items())
              + " (the hazard's own time; it reads the DBF, Methods I and II and the "
                "look-ahead, timed as their rows)")
    if args.compare_dask:
        from dataclasses import replace

        c = compare_schedulers(replace(config, episodes=args.compare_dask,
                                       dev_episodes=args.compare_dask),
                               jobs=args.jobs)
        secs = lambda v: ", ".join(f"{x:.1f}" for x in v)
        print(f"scheduler comparison on the same {c['episodes']} episodes, "
              f"{len(c['local_s'])} alternated pairs: {args.jobs} local processes "
              f"{secs(c['local_s'])} s; Dask LocalCluster of {args.jobs} workers "
              f"{secs(c['dask_s'])} s (cluster start {secs(c['dask_startup_s'])} s included); "
              f"ratio of medians {c['ratio']:.2f} x; summaries identical: {c['identical']}")
    return 0


def _add_train_hazard_parser(sub) -> None:
    """``lmcore train-hazard``: fit the learned hazard on the development split."""
    from lmcore.analysis.benchmark import DEV_SEED
    from lmcore.analysis.evaluation import HORIZON
    from lmcore.analysis.hazard_training import DEFAULT_EPISODES

    t = sub.add_parser("train-hazard", help="fit the learned hazard on the benchmark's "
                                            "development split (never the test split)")
    t.add_argument("--episodes", type=_whole_number(2), default=DEFAULT_EPISODES,
                   help=f"development episodes to learn from ({DEFAULT_EPISODES})")
    t.add_argument("--dev-seed", type=_whole_number(0), default=DEV_SEED,
                   help=f"the development split's seed ({DEV_SEED}; the test seed is refused)")
    t.add_argument("--horizon", type=_whole_number(1), default=HORIZON, metavar="H",
                   help=f"the hazard is of a stall within H steps ({HORIZON})")
    t.add_argument("--jobs", type=_whole_number(1), default=os.cpu_count() or 1,
                   help="worker processes (default: the core count)")
    t.add_argument("--out", metavar="FILE", default=None,
                   help="the model file (default: the bundled data/models/hazard.json)")


def cmd_train_hazard(args) -> int:
    """``lmcore train-hazard``: collect, fit, calibrate, write; print where."""
    from lmcore.analysis.hazard_training import train
    from lmcore.predictors.hazard import bundled_model_path

    out = Path(args.out) if args.out else bundled_model_path()
    try:
        import sklearn  # noqa: F401
    except ImportError:
        raise UsageError("fitting needs scikit-learn (pip install scikit-learn; "
                         "`bash run.sh setup` installs it)") from None
    try:
        model = train(out, episodes=args.episodes, dev_seed=args.dev_seed,
                      horizon=args.horizon, jobs=args.jobs)
    except ValueError as err:
        raise UsageError(str(err)) from None
    except OSError as err:
        raise UsageError(f"{out}: {err.strerror or err}") from None
    top = sorted(zip(model["features"], model["coef"]), key=lambda fc: -abs(fc[1]))[:5]
    print(f"lmcore train-hazard: wrote {out} ({len(model['features'])} features, "
          f"{model['training']['rows']} steps); largest coefficients: "
          + ", ".join(f"{f} {c:+.2f}" for f, c in top))
    return 0


def _add_responses_parser(sub) -> None:
    """``lmcore responses``: every predictor x response pair (:mod:`lmcore.analysis.responses`)."""
    from lmcore.analysis.benchmark import TEST_SEED
    from lmcore.analysis.worlds import FAMILIES

    r = sub.add_parser("responses", help="what an early warning buys: every predictor x "
                                         "response pair on the benchmark's test worlds")
    r.add_argument("--episodes", type=_whole_number(1), default=600,
                   help="test episodes, the first of the split (600)")
    r.add_argument("--seed", type=_whole_number(0), default=TEST_SEED,
                   help=f"the split's seed ({TEST_SEED}, the benchmark's test split)")
    r.add_argument("--families", nargs="+", choices=FAMILIES, default=list(FAMILIES),
                   metavar="FAMILY", help=f"world families ({', '.join(FAMILIES)})")
    r.add_argument("--jobs", type=_whole_number(1), default=os.cpu_count() or 1,
                   help="worker processes (default: the core count)")
    r.add_argument("--tuning", metavar="SUMMARY.json", default=None,
                   help="the benchmark summary whose tuned operating points trigger the "
                        "responses (default: the bundled data/results/summary.json)")
    r.add_argument("--no-sweep", action="store_true",
                   help="skip the lead sweep (the figure's curves)")
    r.add_argument("--out", metavar="DIR", default="results/responses",
                   help="folder of responses.csv.gz, summary.json and goal_vs_lead.png")


def cmd_responses(args) -> int:
    """``lmcore responses``: run, write, print the table."""
    import time as _time

    from lmcore.analysis import responses as rs

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {shown_name(args.out)}: is a file, not a folder")
    if args.tuning is not None:
        try:
            bench = json.loads(Path(args.tuning).read_text(encoding="utf-8"))
            tuning, best = bench["tuning"], bench.get("ours", {}).get("best", "hazard")
        except OSError as err:
            raise UsageError(f"--tuning {shown_name(args.tuning)}: cannot read it "
                             f"({err.strerror or err})") from None
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            raise UsageError(f"--tuning {shown_name(args.tuning)}: not a benchmark summary "
                             f"(no {err} in it)" if isinstance(err, KeyError) else
                             f"--tuning {shown_name(args.tuning)}: not a benchmark summary "
                             f"({type(err).__name__})") from None
    else:
        bench = rs.bundled_summary()
        tuning, best = bench["tuning"], bench["ours"]["best"]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"--out {shown_name(args.out)}: {err.strerror or err}") from None
    problem = rs.tuning_problem(tuning)
    if problem is not None:
        raise UsageError(f"--tuning {shown_name(args.tuning or 'the bundled summary')}: {problem}")
    t0 = _time.perf_counter()
    rows = rs.run(args.episodes, seed=args.seed, families=args.families, jobs=args.jobs,
                  tuning=tuning, sweep=not args.no_sweep)
    seconds = _time.perf_counter() - t0
    meta = {"episodes": args.episodes, "seed": args.seed, "families": list(args.families),
            "jobs": args.jobs, "seconds": round(seconds, 1), "best": best}
    try:
        summary = rs.write_outputs(rows, out, best=best, meta=meta)
    except OSError as err:
        raise UsageError(f"{args.out}: {err.strerror or err}") from None
    print(rs.format_table(summary))
    print(f"files in {args.out}/: responses.csv.gz, summary.json, goal_vs_lead.png "
          f"({len(rows)} runs of {args.episodes} episodes in {seconds:.1f} s on {args.jobs} "
          f"process{'es' if args.jobs > 1 else ''})")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m lmcore`` and the ``lmcore`` console script."""
    argv = sys.argv[1:] if argv is None else argv
    commands = {"run": cmd_run, "reproduce": cmd_reproduce,
                "benchmark": cmd_benchmark, "train-hazard": cmd_train_hazard,
                "responses": cmd_responses}
    try:
        os.getcwd()
    except FileNotFoundError:  # numba's import (the benchmark's parser imports it), relative
        # paths: all need it, so it is checked before the parser is built
        named = next((a for a in argv if a in commands), None)
        print(f"lmcore{' ' + named if named else ''}: error: the working folder no longer "
              "exists (it was deleted); cd to an existing folder and run again",
              file=sys.stderr)
        return 2
    try:
        args = _parser().parse_args(_joined_points(argv))
    except KeyboardInterrupt:
        return _interrupted("lmcore")
    _tolerant_stdout()
    _quiet_matplotlib()
    guard = None
    try:
        with warnings.catch_warnings():
            # the stated limits keep NumPy's numbers finite; no stray warning may break the
            # promise of one line on stderr
            warnings.simplefilter("ignore")
            guard = StickyInterrupt()
            with guard:
                status = commands[args.command](args)
                guard.check()
            if sys.stdout is not None:  # None when the shell closed it (>&-)
                sys.stdout.flush()  # a full disk or closed pipe shows here, not at exit
        return status
    except UsageError as err:
        lines = "\n".join(shown_text(line) for line in str(err).split("\n"))
        print(f"lmcore {args.command}: error: {lines}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _interrupted(f"lmcore {args.command}")
    except OSError as err:
        if guard is not None and guard.pending:
            return _interrupted(f"lmcore {args.command}")
        if not _is_stdout_error(err):
            raise
        _silence_stdout()
        print(f"lmcore {args.command}: error: cannot write to standard output "
              f"({err.strerror or err})", file=sys.stderr)
        return 1
    except Exception:
        if guard is not None and guard.pending:
            # the interrupt landed in a callback that swallowed it, and the half-done work
            # failed after it: the Ctrl-C is the cause, not a bug
            return _interrupted(f"lmcore {args.command}")
        raise


def _quiet_matplotlib() -> None:
    """No matplotlib log line on stderr: an unwritable ``MPLCONFIGDIR`` made it log two
    warnings (its cache goes to a temporary folder, which works)."""
    import logging

    logging.getLogger("matplotlib").setLevel(logging.ERROR)


def _tolerant_stdout() -> None:
    """A character the terminal's encoding lacks (``PYTHONIOENCODING=ascii`` and a name
    ``café``) is printed as ``\\xe9``, not a UnicodeEncodeError."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError, OSError):
            pass


_STREAM_ERRNOS = {errno.ENOSPC, errno.EIO, errno.EDQUOT, errno.EFBIG, errno.EBADF, errno.EPIPE}


class StickyInterrupt:
    """A SIGINT handler that remembers: Ctrl-C ends the run even when it lands in a weakref
    callback or a ``__del__``.

    Python's own handler raises ``KeyboardInterrupt`` in whatever Python code runs at that
    moment; raised in a garbage-collector callback, it is printed as "Exception ignored" and
    the run goes on to its end with status 0. This handler raises it too, and also sets
    ``pending``; :meth:`check` (called between stages and once at the end) raises it again.
    While the guard is on, such a swallowed interrupt prints nothing (``sys.unraisablehook``),
    so the run still ends with its one line.

    Use as a context manager around a command's body; the previous handler and hook come
    back on exit.
    """

    def __init__(self) -> None:
        self.pending = False
        self._previous = None
        self._previous_hook = None

    def _unraisable(self, unraisable) -> None:
        if self.pending and issubclass(unraisable.exc_type, KeyboardInterrupt):
            return  # remembered: check() raises it again where it can end the run
        self._previous_hook(unraisable)

    def _handler(self, signum, frame) -> None:
        self.pending = True
        raise KeyboardInterrupt

    def check(self) -> None:
        """Raise ``KeyboardInterrupt`` if a Ctrl-C came since the guard was entered."""
        if self.pending:
            raise KeyboardInterrupt

    def __enter__(self) -> "StickyInterrupt":
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            self._previous = signal.signal(signal.SIGINT, self._handler)
            self._previous_hook = sys.unraisablehook
            sys.unraisablehook = self._unraisable
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            sys.unraisablehook = self._previous_hook
            self._previous = None


def _interrupted(prog: str) -> int:
    """Ctrl-C: one line and status 130 (128 + SIGINT), as shells report it."""
    _silence_stdout()
    print(f"{prog}: interrupted", file=sys.stderr)
    return 130


def _is_stdout_error(err: OSError) -> bool:
    """Whether ``err`` is a failed write to standard output: a closed pipe, or a stream
    error with no file name (every file lmcore opens names itself in its errors)."""
    return isinstance(err, BrokenPipeError) or (
        err.filename is None and err.errno in _STREAM_ERRNOS)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush of the unwritable
    buffer raises nothing ("Exception ignored ... BrokenPipeError") after our one line."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
