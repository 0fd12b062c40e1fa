"""The look-ahead predictor's cost per observe() on benchmark tasks (not a unit test: a figure).

Usage: ``python scripts/lookahead_cost.py [TASKS] [HORIZON]`` (defaults 40 and 100). Prints the
mean, median, 95th percentile and largest cost per step in microseconds, against the target of
100 us at K = 100 (:func:`lmcore.predictors.lookahead.per_step_cost_us`).
"""

from __future__ import annotations

import json
import sys

from lmcore.predictors.lookahead import LookaheadParams, per_step_cost_us


def main(argv: list[str]) -> int:
    tasks = int(argv[0]) if argv else 40
    horizon = int(argv[1]) if len(argv) > 1 else 100
    cost = per_step_cost_us(tasks, LookaheadParams(horizon_steps=horizon), repeats=3)
    print(json.dumps({k: round(v, 1) if isinstance(v, float) else v for k, v in cost.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
