"""Command line: ``lmcore run``, ``lmcore reproduce`` and ``lmcore bench`` (contracts.md).

Bad input (a missing file, invalid JSON, a schema or semantic error, an out-of-range
option) exits with status 2 and one clear message on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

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


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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
    from .scenario import ScenarioError, load_scenario

    try:
        return load_scenario(path)
    except ScenarioError as err:
        raise UsageError(str(err)) from None


def _save_png(fig, path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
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
    print(f"final position ({episode.final_position[0]:.2f}, {episode.final_position[1]:.2f}) m, "
          f"{episode.distance_to_goal:.2f} m from the goal")
    for name, alarm in episode.predictions.items():
        if alarm is None:
            print(f"  {name:8s} no alarm")
        else:
            print(f"  {name:8s} alarm at step {alarm.step}: {alarm.message}")
    if args.plot is not None:
        print(f"figure written to {args.plot}")
    return 0


def cmd_reproduce(args) -> int:
    """``lmcore reproduce``: Table 1 beside the paper's numbers under both vehicle models,
    and an analogue of every figure of the paper."""
    from .experiment import (format_table1, paper_table1, run_scenario, table1,
                             with_obstacle_ii, with_vehicle_model)
    from .plotting import episode_figure, paper_figures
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
    print("open the lab: jupyter lab notebooks/  (after `source .venv/bin/activate`)")
    return 0


def cmd_bench(args) -> int:
    """``lmcore bench``: the speed figures (see :mod:`lmcore.bench`)."""
    from .bench import main as bench_main

    return bench_main(json_output=args.json, quick=args.quick)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m lmcore`` and the ``lmcore`` console script."""
    args = _parser().parse_args(argv)
    commands = {"run": cmd_run, "reproduce": cmd_reproduce, "bench": cmd_bench}
    try:
        return commands[args.command](args)
    except UsageError as err:
        print(f"lmcore {args.command}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `lmcore run ... | head`
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
