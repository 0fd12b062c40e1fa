"""Peak memory and wall time of ``lmcore run --map ... --plot`` on generated large maps.

Writes the warehouse maps of ``make_large_map.py`` (3000 x 3000 and 3000 x 2248 = 6.7 M
cells) into a temporary folder, runs the suggested ``lmcore run --map`` line on each in a
fresh interpreter, ``--repeat`` times, and prints the peak resident memory (the child's
``ru_maxrss``, as ``/usr/bin/time -v`` reports it) and the wall and CPU times. The figures move
with the machine's load; the memory does not.

Run from anywhere: ``python scripts/measure_map_plot.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent
SIZES = [(3000, 3000), (3000, 2248)]


def _make_large_map():
    spec = importlib.util.spec_from_file_location("make_large_map", HERE / "make_large_map.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def measure(argv: list[str]) -> tuple[float, float, float]:
    """``(peak MB, wall s, cpu s)`` of one child process running ``argv``."""
    t0 = time.perf_counter()
    child = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _pid, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"failed: {' '.join(argv)}")
    return usage.ru_maxrss / 1024.0, wall, usage.ru_utime + usage.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    make = _make_large_map()
    with tempfile.TemporaryDirectory() as tmp:
        for cols, rows in SIZES:
            folder = Path(tmp) / f"{cols}x{rows}"
            yaml_path = make.write(folder, cols, rows)
            argv = [sys.executable, "-m", "lmcore", "run", "--map", str(yaml_path),
                    "--start", "{},{}".format(*make.START), "--goal", "{},{}".format(*make.GOAL),
                    "--set", "sensor.range=3", "--set", "apf.step=0.05",
                    "--plot", str(folder / "run.png")]
            for i in range(args.repeat):
                peak, wall, cpu = measure(argv)
                print(f"{cols} x {rows} ({cols * rows / 1e6:.1f} M cells), run {i + 1}: "
                      f"peak {peak:.0f} MB, wall {wall:.2f} s, cpu {cpu:.2f} s", flush=True)


if __name__ == "__main__":
    main()
