"""Artificial potential field forces (paper eq. 1, signs made consistent; method.md section 3).

The paper writes ``F_att = xi (X - X_g)`` and ``F_tot = F_att - F_rep``; read literally that
drives the robot away from its goal. It means Khatib's (1986) field, in which the robot
descends the potential, so we use::

    F_att(t) = xi * (X_g - X(t))
    F_rep(t) = sum_{p in S(t), d < rho0} eta * (1/d - 1/rho0) * (1/d^2) * (X(t) - p)/d
    F_tot(t) = F_att(t) + F_rep(t)

with ``d = |X(t) - p|``. Every LiDAR hit point counts as one obstacle point.
"""

from __future__ import annotations


import numpy as np
from lmcore.fastpath import hypot, njit

__all__ = ["attractive_force", "repulsive_force", "total_force", "angle_between", "unit",
           "repulsive_force_xy", "as_points"]


def attractive_force(position: np.ndarray, goal: np.ndarray, xi: float) -> np.ndarray:
    """Attractive force towards the goal, ``F_att = xi * (X_g - X)`` (eq. 1).

    Parameters
    ----------
    position : array_like, shape (2,)
        Robot position ``X(t)`` in metres.
    goal : array_like, shape (2,)
        Goal position ``X_g`` in metres.
    xi : float
        Attractive gain.

    Returns
    -------
    numpy.ndarray, shape (2,)
        The force (units of ``xi`` times metres).
    """
    return xi * (np.asarray(goal, dtype=float) - np.asarray(position, dtype=float))


def repulsive_force(
    position: np.ndarray, points: np.ndarray, eta: float, rho0: float
) -> np.ndarray:
    """Repulsive force of the sensed obstacle points (eq. 1).

    ``F_rep = sum_p eta * (1/d - 1/rho0) / d^2 * (X - p)/d`` over the points with
    ``0 < d < rho0``; points at ``d >= rho0`` contribute nothing (the cut-off).

    Parameters
    ----------
    position : array_like, shape (2,)
        Robot position ``X(t)`` in metres.
    points : array_like, shape (k, 2)
        Obstacle points ``S(t)`` in metres (LiDAR hit points); ``k`` may be 0.
    eta : float
        Repulsive gain.
    rho0 : float
        Influence distance ``rho0`` in metres (the sensor range).

    Returns
    -------
    numpy.ndarray, shape (2,)
        The summed force, pointing away from the obstacles.

    Notes
    -----
    A point at ``d = 0`` (the robot on an obstacle boundary) would give an infinite
    force; it is skipped, which the simulator never meets because a move into an
    occupied cell ends the episode as a collision first.
    """
    x = np.asarray(position, dtype=float)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    diff = x - pts  # (k, 2), vectors from each obstacle point to the robot
    d = np.hypot(diff[:, 0], diff[:, 1])
    near = (d > 0.0) & (d < rho0)
    d = d[near]
    # eta (1/d - 1/rho0) (1/d^2) times the unit vector diff/d
    magnitude = eta * (1.0 / d - 1.0 / rho0) / d**2
    return (magnitude[:, None] * diff[near] / d[:, None]).sum(axis=0)


def total_force(
    position: np.ndarray,
    goal: np.ndarray,
    points: np.ndarray,
    xi: float,
    eta: float,
    rho0: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``F_att``, ``F_rep`` and ``F_tot = F_att + F_rep`` at one position (eq. 1).

    Parameters
    ----------
    position, goal : array_like, shape (2,)
        Robot and goal positions in metres.
    points : array_like, shape (k, 2)
        Obstacle points in metres.
    xi, eta, rho0 : float
        Gains and influence distance (metres), as in :func:`attractive_force` and
        :func:`repulsive_force`.

    Returns
    -------
    f_att, f_rep, f_tot : numpy.ndarray, each shape (2,)

    Notes
    -----
    ``F_rep`` comes from the compiled :func:`repulsive_force_xy`, ``F_att`` from the same
    float arithmetic in Python: the values of ``attractive_force(position, goal, xi)``,
    ``repulsive_force(position, points, eta, rho0)`` and their sum, to the bit.
    """
    x, y = float(position[0]), float(position[1])
    xi = float(xi)
    att_x, att_y = xi * (float(goal[0]) - x), xi * (float(goal[1]) - y)
    rep_x, rep_y = repulsive_force_xy(x, y, as_points(points), float(eta), float(rho0))
    return (np.array((att_x, att_y)), np.array((rep_x, rep_y)),
            np.array((att_x + rep_x, att_y + rep_y)))


# --------------------------------------------------------------------------------------------
# Fast path (numba) of F_rep in eq. 1, used by total_force and by the simulator at every step:
# NumPy spends ~15 us on the small arrays of one scan, this loop ~1 us. Same arithmetic in the
# same order (NumPy sums the (k, 2) rows one after another), so the result is bit for bit that
# of repulsive_force; tests/test_fast_paths.py checks it.
# --------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True, error_model="numpy")
def repulsive_force_xy(x, y, points, eta, rho0):
    """:func:`repulsive_force` on plain floats, compiled: the simulator's fast path.

    Parameters
    ----------
    x, y : float
        Robot position ``X(t)`` in metres.
    points : numpy.ndarray, shape (k, 2)
        Obstacle points in metres, C-contiguous float64 (see :func:`as_points`).
    eta : float
        Repulsive gain.
    rho0 : float
        Influence distance in metres.

    Returns
    -------
    tuple of float
        ``(F_rep_x, F_rep_y)``, bit for bit the components of :func:`repulsive_force`.
    """
    fx = 0.0
    fy = 0.0
    for i in range(points.shape[0]):
        dx = x - points[i, 0]
        dy = y - points[i, 1]
        d = hypot(dx, dy)
        if d > 0.0 and d < rho0:
            magnitude = eta * (1.0 / d - 1.0 / rho0) / d**2
            fx += magnitude * dx / d
            fy += magnitude * dy / d
    return fx, fy


def as_points(points) -> np.ndarray:
    """``points`` (array_like, metres) as a C-contiguous float64 array of shape (k, 2), as the
    compiled kernels take it (no copy when it already is one)."""
    if (type(points) is not np.ndarray or points.dtype != np.float64 or points.ndim != 2
            or not points.flags.c_contiguous):
        points = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
    return points


def unit(v: np.ndarray) -> np.ndarray:
    """The unit vector along ``v`` (shape (2,)); the zero vector stays zero."""
    v = np.asarray(v, dtype=float)
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 0.0 else np.zeros(2)


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Unsigned angle between two 2-D vectors, in radians, in [0, pi].

    Returns ``nan`` when either vector is zero (no direction to compare).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    na = float(np.hypot(a[0], a[1]))
    nb = float(np.hypot(b[0], b[1]))
    if na == 0.0 or nb == 0.0:
        return float("nan")
    # atan2 of cross and dot is accurate at small angles, where arccos is not
    cross = a[0] * b[1] - a[1] * b[0]
    dot = a[0] * b[0] + a[1] * b[1]
    return float(abs(np.arctan2(cross, dot)))
