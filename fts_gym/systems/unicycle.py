"""Unicycle kinematics (paper eq. ``uni-sys``) and its exact zero-order-hold step."""

from __future__ import annotations

from typing import Any


def unicycle_step(
    x: Any, y: Any, theta: Any, u: Any, omega: Any, dt: float, ops: Any
) -> list[Any]:
    r"""Advance the unicycle exactly over one period with ``(u, omega)`` held.

    Integrating :math:`\dot x = u\cos\theta,\ \dot y = u\sin\theta,\ \dot\theta = \omega`
    (eq. ``uni-sys``) with constant inputs gives the circular arc

    .. math::
        x^+ = x + u\,dt\,\mathrm{sinc}(\omega dt/2)\cos(\theta + \omega dt/2),\\
        y^+ = y + u\,dt\,\mathrm{sinc}(\omega dt/2)\sin(\theta + \omega dt/2),\quad
        \theta^+ = \theta + \omega dt,

    which is the usual ``u/omega (sin(theta+omega dt) - sin theta)`` form written
    without the cancellation at ``omega -> 0`` (sinc(0) = 1 gives the straight line).

    Parameters
    ----------
    x, y, theta : float or ndarray
        Position and heading (rad, not wrapped).
    u, omega : float or ndarray
        Linear speed and angular velocity, held over the period.
    dt : float
        Control period in seconds.
    ops : ScalarOps or ArrayOps
        Arithmetic back end.

    Returns
    -------
    list
        ``[x, y, theta]`` after ``dt``.
    """
    half_turn = 0.5 * omega * dt
    chord = u * dt * ops.sinc(half_turn)
    mid_heading = theta + half_turn
    return [x + chord * ops.cos(mid_heading), y + chord * ops.sin(mid_heading), theta + omega * dt]

