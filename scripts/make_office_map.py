"""Build the bundled office floor plan and write it as a ROS map (data/maps/office.yaml + .pgm).

The plan is 20 m x 15 m at 0.05 m/cell (400 x 300 cells), walls 0.2 m thick::

    y=15 +--------------------------------------------------------------+
         |   room 1          |   room 2              |   room 3         |
         |                   |                       |                  |
    y=9.2+----[ ]------------+--------------[ ]------+-----[ ]----------+
         |                     corridor       S                         |
    y=6.8+------[ ]------------------+     +-----------------[ ]--------+
         |                           |alc- |                            |
         |   room 4 (open plan)      |ove  |                            |
         |      o pillar             +-----+  back wall y = 3.6 .. 3.8  |
         |                                G                             |
    y=0  +--------------------------------------------------------------+
        x=0                        x=8.8  x=11.2                       x=20

``[ ]`` are 1 m door openings. The alcove is a U-shaped dead end, 2 m wide and 3.2 m deep,
opening north onto the corridor. A robot at ``START`` heading for ``GOAL`` drives straight
south into it and meets the closed back wall: the goal is behind it, reachable only the long
way round through room 4's door. That is the local-minimum trap of the paper's hallway case.

Run from anywhere: ``python scripts/make_office_map.py [--out DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lmcore.method.world import Circle, OccupancyGrid, Rectangle, empty_grid, rasterize
from lmcore.scenarios.rosmap import save_ros_map

WIDTH = 20.0  # m, x extent of the building
HEIGHT = 15.0  # m, y extent
RESOLUTION = 0.05  # m per cell
WALL = 0.2  # m, wall thickness

CORRIDOR_Y = (7.0, 9.0)  # m, free band of the corridor between its two walls
ALCOVE_X = (9.0, 11.0)  # m, free width of the dead-end alcove
ALCOVE_BACK_Y = 3.8  # m, inner face of the alcove's back wall (its depth: 7.0 - 3.8 = 3.2 m)

START = (10.0, 8.5)  # m, in the corridor, facing the alcove's opening
GOAL = (10.0, 2.0)  # m, in room 4, 1.6 m behind the alcove's back wall

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "data" / "maps"


def horizontal_wall(y0: float, x0: float, x1: float, doors=()) -> list[Rectangle]:
    """A wall of thickness ``WALL`` from ``y0`` up, spanning ``[x0, x1]``, minus door gaps.

    ``doors`` is a list of ``(xa, xb)`` openings in metres.
    """
    pieces, x = [], x0
    for xa, xb in sorted(doors):
        pieces.append(Rectangle((x, y0), (xa, y0 + WALL)))
        x = xb
    pieces.append(Rectangle((x, y0), (x1, y0 + WALL)))
    return pieces


def vertical_wall(x0: float, y0: float, y1: float) -> Rectangle:
    """A wall of thickness ``WALL`` from ``x0`` to the right, spanning ``[y0, y1]``."""
    return Rectangle((x0, y0), (x0 + WALL, y1))


def office_obstacles() -> list:
    """The shapes of the office plan (see the module docstring), in metres."""
    south_y, north_y = CORRIDOR_Y[0] - WALL, CORRIDOR_Y[1]  # lower edges of the corridor walls
    ax0, ax1 = ALCOVE_X
    return [
        # Outer walls.
        Rectangle((0.0, 0.0), (WIDTH, WALL)),
        Rectangle((0.0, HEIGHT - WALL), (WIDTH, HEIGHT)),
        Rectangle((0.0, 0.0), (WALL, HEIGHT)),
        Rectangle((WIDTH - WALL, 0.0), (WIDTH, HEIGHT)),
        # Corridor, north side: doors into rooms 1, 2, 3 (1 m wide), none across the alcove.
        *horizontal_wall(north_y, 0.0, WIDTH, doors=[(2.5, 3.5), (12.0, 13.0), (16.0, 17.0)]),
        # Partitions between rooms 1 | 2 | 3.
        vertical_wall(6.6, north_y, HEIGHT),
        vertical_wall(13.4, north_y, HEIGHT),
        # Corridor, south side: two doors into room 4 and the alcove's opening.
        *horizontal_wall(south_y, 0.0, WIDTH, doors=[(3.0, 4.0), (ax0, ax1), (16.0, 17.0)]),
        # The alcove: a U of two side walls and a closed back wall, opening onto the corridor.
        vertical_wall(ax0 - WALL, ALCOVE_BACK_Y - WALL, south_y),
        vertical_wall(ax1, ALCOVE_BACK_Y - WALL, south_y),
        Rectangle((ax0 - WALL, ALCOVE_BACK_Y - WALL), (ax1 + WALL, ALCOVE_BACK_Y)),
        # Furniture in room 4, away from the start-goal line: a pillar and a desk.
        Circle((4.0, 3.0), 0.3),
        Rectangle((14.0, 2.0), (16.0, 3.0)),
    ]


def build_office_grid() -> OccupancyGrid:
    """The office plan rasterised on a 20 m x 15 m grid at 0.05 m/cell, origin (0, 0)."""
    return rasterize(empty_grid(WIDTH, HEIGHT, RESOLUTION), office_obstacles())


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory (default: data/maps)")
    args = parser.parse_args(argv)
    grid = build_office_grid()
    yaml_path = save_ros_map(grid, args.out / "office.yaml")
    print(f"wrote {yaml_path} and {yaml_path.with_suffix('.pgm')}: {grid!r}")
    print(f"start {START}, goal {GOAL}: the line between them ends at the alcove's back wall")


if __name__ == "__main__":
    main()
