"""How ``F_tot`` moves the vehicle: the holonomic point of eq. 2 and a unicycle (differential drive).

The paper moves a point a fixed step ``Delta`` along the direction ``theta`` of ``F_tot``
(eq. 2) and says it validated on "the differential wheel drive model of a non-holonomic UGV"
(Siegwart, Nourbakhsh and Scaramuzza, *Introduction to Autonomous Mobile Robots*, 2nd ed.,
MIT Press 2011, section 3.2). Both are offered (scenario section ``vehicle.model``):

**holonomic** (eq. 2)::

    X(t+1)   = X(t) + Delta [cos theta, sin theta]
    psi(t+1) = theta                      (the heading is the direction of the last move)

**unicycle**: the differential-drive kinematics of Siegwart et al. (section 3.2,
``x' = v cos psi``, ``y' = v sin psi``, ``psi' = omega``), integrated over one time step
with the turn first (so the vehicle drives along its new heading), and ``F_tot`` turned into a
turn and a speed command::

    e        = wrap(theta - psi(t))                        heading error, in (-pi, pi]
    omega    = clip(e, -max_turn, +max_turn)               turn command (rad per step)
    psi(t+1) = psi(t) + omega
    v        = Delta * max(0, cos(theta - psi(t+1)))       speed command (m per step)
    X(t+1)   = X(t) + v [cos psi(t+1), sin psi(t+1)]

The turn is the heading error, saturated at the vehicle's largest turn rate (a proportional
heading controller with unit gain per step); the speed is the component of eq. 2's step
``Delta F_tot/|F_tot|`` along the new heading, so the vehicle drives the full ``Delta`` when it
points along ``F_tot``, slows as it turns, and turns on the spot (``v = 0``) while ``F_tot``
points more than 90 degrees away. This is the usual way of steering a differential-drive robot
by a potential field: project the force on the heading for the speed, turn towards it for the
rate. The LiDAR is fixed to the body: it looks along ``psi``. With ``max_turn = 180`` degrees the
unicycle turns at once to ``theta`` and drives ``Delta``: eq. 2 again.
"""

from __future__ import annotations

import math

__all__ = ["wrap_angle", "holonomic_step", "unicycle_step", "vehicle_step"]


def wrap_angle(angle: float) -> float:
    """An angle in radians wrapped into ``(-pi, pi]``."""
    wrapped = math.remainder(angle, 2.0 * math.pi)  # in [-pi, pi]
    return math.pi if wrapped == -math.pi else wrapped


def holonomic_step(x: float, y: float, psi: float, f_x: float, f_y: float,
                   delta: float) -> tuple[float, float, float]:
    """One step of eq. 2: ``Delta`` along ``F_tot``; the heading becomes its direction.

    Parameters
    ----------
    x, y : float
        ``X(t)`` in metres.
    psi : float
        Heading ``psi(t)`` in radians (unused: the point has no heading state).
    f_x, f_y : float
        ``F_tot(t)``, not zero.
    delta : float
        The step ``Delta`` in metres.

    Returns
    -------
    x, y, psi : float
        ``X(t+1)`` in metres and ``psi(t+1) = theta`` in radians.
    """
    norm = math.hypot(f_x, f_y)
    # X(t+1) = X(t) + Delta * F_tot / |F_tot|   (eq. 2)
    return x + delta * f_x / norm, y + delta * f_y / norm, math.atan2(f_y, f_x)


def unicycle_step(x: float, y: float, psi: float, f_x: float, f_y: float, delta: float,
                  max_turn: float) -> tuple[float, float, float]:
    """One step of the unicycle: turn towards ``F_tot`` by at most ``max_turn``, then drive.

    Parameters
    ----------
    x, y : float
        ``X(t)`` in metres.
    psi : float
        Heading ``psi(t)`` in radians.
    f_x, f_y : float
        ``F_tot(t)``, not zero.
    delta : float
        The largest forward step ``Delta`` in metres.
    max_turn : float
        The largest heading change per step in radians, in (0, pi].

    Returns
    -------
    x, y, psi : float
        ``X(t+1)`` in metres and ``psi(t+1)`` in radians, wrapped into ``(-pi, pi]``.
    """
    theta = math.atan2(f_y, f_x)
    error = wrap_angle(theta - psi)                       # e = wrap(theta - psi(t))
    omega = max(-max_turn, min(max_turn, error))          # omega = clip(e, +-max_turn)
    new_psi = wrap_angle(psi + omega)                     # psi(t+1) = psi(t) + omega
    v = delta * max(0.0, math.cos(error - omega))         # v = Delta max(0, cos(theta - psi(t+1)))
    return x + v * math.cos(new_psi), y + v * math.sin(new_psi), new_psi


def vehicle_step(model: str, x: float, y: float, psi: float, f_x: float, f_y: float,
                 delta: float, max_turn: float) -> tuple[float, float, float]:
    """:func:`holonomic_step` or :func:`unicycle_step`, by ``model`` (see
    :class:`lmcore.config.VehicleParams`); ``max_turn`` in radians."""
    if model == "holonomic":
        return holonomic_step(x, y, psi, f_x, f_y, delta)
    if model == "unicycle":
        return unicycle_step(x, y, psi, f_x, f_y, delta, max_turn)
    raise ValueError(f"unknown vehicle model {model!r} (have 'holonomic', 'unicycle')")
