"""Obstacle geometry a drag needs: move a shape, and measure how far a point is from it.

The labs hit-test a mouse press with :func:`obstacle_distance` (with a pixel tolerance: a
thin wall is hard to hit exactly) and apply a drop with :func:`translate_obstacle`.
"""

from __future__ import annotations

import math

import numpy as np

from lmcore.method.world import Circle, Polygon, Rectangle, Segment

__all__ = ["clean_coordinate", "translate_obstacle", "obstacle_distance", "obstacle_kind"]

def clean_coordinate(v: float) -> float:
    """A coordinate rounded to 1e-9 m, so 5.0 + 0.1 is written 5.1 in a saved file."""
    return float(round(v, 9))


def translate_obstacle(obstacle, dx: float, dy: float):
    """The same shape moved by ``(dx, dy)`` metres.

    Parameters
    ----------
    obstacle : Rectangle, Circle, Polygon or Segment
    dx, dy : float
        Metres.

    Returns
    -------
    Obstacle
        A new frozen dataclass of the same type.
    """
    def move(p):
        return (clean_coordinate(p[0] + dx), clean_coordinate(p[1] + dy))

    if isinstance(obstacle, Rectangle):
        return Rectangle(move(obstacle.min), move(obstacle.max))
    if isinstance(obstacle, Circle):
        return Circle(move(obstacle.center), obstacle.radius)
    if isinstance(obstacle, Polygon):
        return Polygon(tuple(move(p) for p in obstacle.points))
    if isinstance(obstacle, Segment):
        return Segment(move(obstacle.start), move(obstacle.end), obstacle.thickness)
    raise TypeError(f"not an obstacle: {obstacle!r}")


def obstacle_distance(obstacle, x: float, y: float) -> float:
    """Distance in metres from the point ``(x, y)`` to the obstacle (0 inside it).

    Used to hit-test a mouse press with a tolerance: a thin wall is hard to hit exactly.
    """
    if isinstance(obstacle, Rectangle):
        (x0, y0), (x1, y1) = obstacle.min, obstacle.max
        return math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1))
    if isinstance(obstacle, Circle):
        cx, cy = obstacle.center
        return max(0.0, math.hypot(x - cx, y - cy) - obstacle.radius)
    if isinstance(obstacle, Segment):
        return max(0.0, float(obstacle.distance(x, y)) - obstacle.thickness / 2)
    if isinstance(obstacle, Polygon):
        if bool(obstacle.contains(x, y)):
            return 0.0
        pts = np.asarray(obstacle.points)
        return float(min(
            Segment(tuple(a), tuple(b), 0.0).distance(x, y)
            for a, b in zip(pts, np.roll(pts, -1, axis=0))
        ))
    raise TypeError(f"not an obstacle: {obstacle!r}")


def obstacle_kind(obstacle) -> str:
    """The obstacle's type in words: ``"rectangle"``, ``"circle"``, ``"polygon"``, ``"segment"``."""
    return type(obstacle).__name__.lower()
