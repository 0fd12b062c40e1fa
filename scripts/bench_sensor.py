"""Benchmark of the LiDAR ray caster (lmcore.method.sensor).

Times ``scan()`` for the default LiDAR (181 rays over 180 deg, 5 m range) on a 0.05 m grid of a
40 m x 40 m world holding one wall and some circles, from a fixed set of random free poses:
median and 95th percentile per scan in microseconds, after warm-up. Also times the plain-Python
reference, a worst case (empty world: every ray runs its full 5 m), and the first call in a
fresh interpreter (numba compile, or load from numba's on-disk cache).

Run: ``.venv/bin/python scripts/bench_sensor.py [--reps N]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lmcore.config import Lidar  # noqa: E402
from lmcore.method.sensor import cast_rays_reference, scan  # noqa: E402
from lmcore.method.world import Circle, Segment, empty_grid, rasterize  # noqa: E402

WORLD_SIZE = 40.0  # m, square world
RESOLUTION = 0.05  # m per cell -> 800 x 800 cells
SEED = 1


def make_world():
    """The benchmark world: a 20 m wall across the middle and 25 circles (r 0.3-1.5 m)."""
    rng = np.random.default_rng(SEED)
    obstacles = [Segment((25.0, 10.0), (25.0, 30.0), 0.2)]
    for _ in range(25):
        centre = rng.uniform(2.0, WORLD_SIZE - 2.0, 2)
        obstacles.append(Circle((float(centre[0]), float(centre[1])), float(rng.uniform(0.3, 1.5))))
    return rasterize(empty_grid(WORLD_SIZE, WORLD_SIZE, RESOLUTION), obstacles)


def free_poses(grid, n, rng):
    """``n`` random (position, heading) pairs in free cells, 1 m or more inside the map."""
    poses = []
    while len(poses) < n:
        p = rng.uniform(1.0, WORLD_SIZE - 1.0, 2)
        if not grid.is_occupied(p):
            poses.append((p, float(rng.uniform(-np.pi, np.pi))))
    return poses


def time_scans(grid, poses, lidar, reps):
    """Per-call times (microseconds) of ``scan`` over ``reps`` calls cycling through ``poses``."""
    out = np.empty(lidar.n_rays)
    for p, h in poses[:200]:  # warm-up: compiled, caches and branch predictors warm
        scan(grid, p, h, lidar, out)
    times = np.empty(reps)
    clock = time.perf_counter_ns
    for k in range(reps):
        p, h = poses[k % len(poses)]
        t0 = clock()
        scan(grid, p, h, lidar, out)
        times[k] = clock() - t0
    return times / 1e3


FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
from lmcore.config import Lidar
from lmcore.method.sensor import scan
from lmcore.method.world import empty_grid
t1 = time.perf_counter()
grid = empty_grid(40.0, 40.0, 0.05)
t2 = time.perf_counter()
scan(grid, (20.0, 20.0), 0.0, Lidar())
t3 = time.perf_counter()
print(t1 - t0, t3 - t2)
"""


def first_call(cache_dir):
    """(import s, first scan s) in a fresh interpreter with ``NUMBA_CACHE_DIR=cache_dir``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-c", FIRST_CALL], env=env, cwd=ROOT,
                          capture_output=True, text=True, check=True)
    t_import, t_first = map(float, done.stdout.split())
    return t_import, t_first


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=20000, help="timed scans (default 20000)")
    args = parser.parse_args(argv)

    lidar = Lidar()  # 181 rays, 180 deg, 5 m
    rng = np.random.default_rng(SEED)
    print("building the 40 m x 40 m world ...", flush=True)
    world = make_world()
    poses = free_poses(world, 1000, rng)
    empty = empty_grid(WORLD_SIZE, WORLD_SIZE, RESOLUTION)
    empty.occupied[:] = False  # write every page: an untouched np.zeros maps one zero page

    rows = []
    print(f"timing {args.reps} scans per world ...", flush=True)
    for name, grid in (("world: wall + 25 circles", world), ("empty world (worst case)", empty)):
        t = time_scans(grid, poses, lidar, args.reps)
        hits = np.mean([np.isfinite(scan(grid, p, h, lidar)).mean() for p, h in poses[:200]])
        rows.append((f"scan, {name}", np.median(t), np.percentile(t, 95), f"{hits:.0%} rays hit"))

    print("timing the reference ...", flush=True)
    ref = []
    for p, h in poses[:30]:
        t0 = time.perf_counter_ns()
        cast_rays_reference(world, p, lidar.angles(h), lidar.range)
        ref.append((time.perf_counter_ns() - t0) / 1e3)
    rows.append(("cast_rays_reference, world", np.median(ref), np.percentile(ref, 95), "pure Python"))

    print("timing first calls in fresh interpreters ...", flush=True)
    with tempfile.TemporaryDirectory() as cache:
        imp_cold, cold = first_call(cache)  # empty cache dir: numba compiles (and writes it)
        imp_warm, warm = first_call(cache)  # same dir: numba loads the compiled kernel
    first = [("first scan, no numba cache (compile)", cold, imp_cold),
             ("first scan, numba cache present (load)", warm, imp_warm)]

    print()
    print(f"{'per call':<42} {'median us':>10} {'p95 us':>10}  note")
    print("-" * 88)
    for what, med, p95, note in rows:
        print(f"{what:<42} {med:10.1f} {p95:10.1f}  {note}")
    print()
    print(f"{'fresh interpreter (one run each)':<42} {'ms':>10}")
    print("-" * 88)
    for what, t_first, t_import in first:
        print(f"{what:<42} {t_first * 1e3:10.0f}  (before it: imports incl. numba {t_import * 1e3:.0f} ms)")
    print(f"\n181 rays, 180 deg, 5 m, {RESOLUTION} m grid ({int(WORLD_SIZE / RESOLUTION)}^2 cells); "
          f"{len(poses)} random free poses; python {sys.version.split()[0]}; "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (timings rise with load)")


if __name__ == "__main__":
    main()
