"""Command line: ``lmcore run``, ``lmcore reproduce`` and ``lmcore bench`` (contracts.md).

Bad input (a missing file, invalid JSON, a schema or semantic error, an out-of-range
option) exits with status 2 and one clear message on stderr, never a traceback; a scenario
with several problems prints one line per problem (at most
:data:`lmcore.limits.MAX_REPORTED_PROBLEMS`, then a count). A standard output that cannot be
written (a closed pipe, a full disk) ends with status 1 and one line, Ctrl-C with status 130
and one line. No warning reaches stderr (the stated limits keep the numbers in range).
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import sys
from pathlib import Path
import warnings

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
    run.add_argument("scenario", metavar="SCENARIO.json")
    run.add_argument("--gamma", type=_gamma, default=None,
                     help="alarm threshold of the Bayesian predictor, in (0, 1]")
    run.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    run.add_argument("--plot", metavar="OUT.png", default=None,
                     help="write the trajectory and belief figure to this PNG file")

    rep = sub.add_parser("reproduce", help="the paper's Table 1 from the bundled scenarios")
    rep.add_argument("--out", metavar="DIR", default="results",
                     help="folder for the figures (default: results/)")

    bench = sub.add_parser("bench", help="speed figures against a NumPy reference")
    bench.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    bench.add_argument("--quick", action="store_true",
                       help="few repetitions: proves the benchmark works, figures are rough")
    return parser


def _load(path: str):
    from .limits import MAX_REPORTED_PROBLEMS
    from .scenario import ScenarioError, load_scenario

    try:
        return load_scenario(path)
    except ScenarioError as err:
        lines = err.problems[:MAX_REPORTED_PROBLEMS]
        if len(err.problems) > len(lines):
            lines.append(f"... and {len(err.problems) - len(lines):,} more problems")
        raise UsageError("\n".join(lines)) from None


def _save_png(fig, path: Path) -> None:
    """Write ``fig`` as a PNG through a temporary file: the old file survives any failure."""
    from .files import write_atomically

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    except OSError as err:
        raise UsageError(f"{path}: cannot write the figure ({err.strerror or err})") from None


def cmd_run(args) -> int:
    """``lmcore run``: one episode, a summary or the contract's JSON."""
    from .experiment import run_scenario

    scenario = _load(args.scenario)
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise UsageError(f"--plot: the figure is written as PNG, name it *.png (got {args.plot})")
    episode = run_scenario(scenario, gamma=args.gamma)
    if args.plot is not None:
        from .plotting import episode_figure

        _save_png(episode_figure(scenario, episode, title=scenario.name), Path(args.plot))
    if args.json:
        print(json.dumps(episode.to_json(scenario.name)))
        return 0
    print(f"scenario {scenario.name}: {episode.outcome} after {episode.steps} steps"
          + (f" (stuck at step {episode.stuck_step}, {episode.stuck_reason})"
             if episode.stuck_step is not None else ""))
    print(f"final position ({episode.final_position[0]:.2f}, {episode.final_position[1]:.2f}) m")
    for name, alarm in episode.predictions.items():
        if alarm is None:
            print(f"  {name:8s} no alarm")
        else:
            print(f"  {name:8s} alarm at step {alarm.step}: {alarm.message}")
    if args.plot is not None:
        print(f"figure written to {args.plot}")
    return 0


def cmd_reproduce(args) -> int:
    """``lmcore reproduce``: Table 1 beside the paper's numbers, and the figures."""
    from .experiment import format_table1, paper_table1, run_scenario, table1
    from .plotting import episode_figure
    from .scenario import data_dir, load_scenario

    reference = paper_table1()
    out = Path(args.out)
    episodes, scenarios = {}, {}
    cases = list(reference["cases"].items())
    for i, (case, ref) in enumerate(cases, 1):
        path = data_dir() / "scenarios" / ref["scenario"]
        print(f"[{i}/{len(cases)}] simulating {ref['label']} ({path.name}) ...",
              file=sys.stderr, flush=True)
        scenarios[case] = load_scenario(path)
        episodes[case] = run_scenario(scenarios[case], gamma=reference["gamma"])
    rows = table1(episodes, reference)
    print(f"Table 1: time steps to local-minimum detection (gamma = {reference['gamma']})")
    print(format_table1(rows))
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
    print(f"\nfigures written to {out}/ ({', '.join(f'{c}.png' for c in episodes)})")
    print("open the lab: jupyter lab notebooks/  (after `source .venv/bin/activate`)")
    return 0


def cmd_bench(args) -> int:
    """``lmcore bench``: the speed figures (see :mod:`lmcore.bench`)."""
    from .bench import main as bench_main

    return bench_main(json_output=args.json, quick=args.quick)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m lmcore`` and the ``lmcore`` console script."""
    try:
        args = _parser().parse_args(argv)
    except KeyboardInterrupt:
        return _interrupted("lmcore")
    commands = {"run": cmd_run, "reproduce": cmd_reproduce, "bench": cmd_bench}
    try:
        with warnings.catch_warnings():
            # the stated limits keep NumPy's numbers finite; no stray warning may break the
            # promise of one line on stderr
            warnings.simplefilter("ignore")
            status = commands[args.command](args)
            if sys.stdout is not None:  # None when the shell closed it (>&-)
                sys.stdout.flush()  # a full disk or closed pipe shows here, not at exit
        return status
    except UsageError as err:
        print(f"lmcore {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _interrupted(f"lmcore {args.command}")
    except OSError as err:
        if not _is_stdout_error(err):
            raise
        _silence_stdout()
        print(f"lmcore {args.command}: error: cannot write to standard output "
              f"({err.strerror or err})", file=sys.stderr)
        return 1


_STREAM_ERRNOS = {errno.ENOSPC, errno.EIO, errno.EDQUOT, errno.EFBIG, errno.EBADF, errno.EPIPE}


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
