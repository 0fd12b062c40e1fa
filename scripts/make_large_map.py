"""Write a large generated warehouse as a ROS map (YAML + PGM), for timing and memory checks.

The floor is ``cols x rows`` cells at 0.05 m (default 3000 x 3000, a 150 m square) with the
grey values ROS map_saver writes: 0 occupied, 254 free, 205 unknown. An unknown band 2 m wide
runs round the outside of a 0.2 m outer wall; inside, shelves 2 m deep and 20 m long stand in
rows with 3 m aisles, each shelf a 0.2 m occupied rim round an unknown interior (a mapping
robot never saw inside). The robot of the suggested run starts 7 m in front of the first row
of shelves with its goal straight behind a 20 m shelf: it drives into a local minimum within
about 120 steps, a few metres of a large map.

Run from anywhere: ``python scripts/make_large_map.py OUT_DIR [--cols N] [--rows N]``; it
prints the suggested ``lmcore run --map`` line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image
import yaml

RESOLUTION = 0.05  # m per cell
BAND = 40  # cells of unknown outside the outer wall (2 m)
WALL = 4  # cells (0.2 m)
SHELF_DEEP, SHELF_LONG, AISLE, GAP = 40, 400, 60, 60  # cells: 2 m, 20 m, 3 m, 3 m
FREE, UNKNOWN, OCCUPIED = 254, 205, 0
START = (20.0, 5.0)  # m, 7 m in front of the first row of shelves
GOAL = (20.0, 16.5)  # m, in the aisle behind a 20 m shelf: a local minimum


def warehouse(cols: int, rows: int) -> np.ndarray:
    """Grey values, shape (rows, cols), row 0 at the **bottom** (flipped when written)."""
    grey = np.full((rows, cols), UNKNOWN, dtype=np.uint8)
    inner = slice(BAND, rows - BAND), slice(BAND, cols - BAND)
    grey[inner] = OCCUPIED
    grey[BAND + WALL:rows - BAND - WALL, BAND + WALL:cols - BAND - WALL] = FREE
    first = BAND + WALL + 200  # cells: the first shelf row 10 m in from the outer wall
    for r0 in range(first, rows - BAND - WALL - SHELF_DEEP - AISLE, SHELF_DEEP + AISLE):
        for c0 in range(first, cols - BAND - WALL - SHELF_LONG - GAP, SHELF_LONG + GAP):
            grey[r0:r0 + SHELF_DEEP, c0:c0 + SHELF_LONG] = OCCUPIED
            grey[r0 + WALL:r0 + SHELF_DEEP - WALL, c0 + WALL:c0 + SHELF_LONG - WALL] = UNKNOWN
    return grey


def write(out: Path, cols: int, rows: int) -> Path:
    """Write ``warehouse.yaml`` and ``warehouse.pgm`` into ``out``; the YAML's path."""
    out.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.flipud(warehouse(cols, rows))).save(out / "warehouse.pgm")
    meta = {"image": "warehouse.pgm", "resolution": RESOLUTION, "origin": [0.0, 0.0, 0.0],
            "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196}
    path = out / "warehouse.yaml"
    path.write_text(yaml.safe_dump(meta, sort_keys=False, default_flow_style=None))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--cols", type=int, default=3000)
    parser.add_argument("--rows", type=int, default=3000)
    args = parser.parse_args()
    path = write(args.out, args.cols, args.rows)
    print(f"wrote {path} ({args.cols} x {args.rows} cells)")
    print(f"lmcore run --map {path} --start {START[0]},{START[1]} --goal {GOAL[0]},{GOAL[1]} "
          "--set sensor.range=3 --set apf.step=0.05 --plot warehouse.png")


if __name__ == "__main__":
    main()
