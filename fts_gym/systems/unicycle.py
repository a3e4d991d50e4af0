"""Unicycle kinematics (paper eq. ``uni-sys``) and its exact zero-order-hold step."""

from __future__ import annotations

from typing import Any


def unicycle_step(
    x: Any,
    y: Any,
    theta: Any,
    cos_theta: Any,
    sin_theta: Any,
    u: Any,
    omega: Any,
    dt: float,
    ops: Any,
    small_turn: bool = False,
) -> list[Any]:
    r"""Advance the unicycle exactly over one period with ``(u, omega)`` held.

    Integrating :math:`\dot x = u\cos\theta,\ \dot y = u\sin\theta,\ \dot\theta = \omega`
    (eq. ``uni-sys``) with constant inputs gives the circular arc

    .. math::
        x^+ = x + u\,dt\,\mathrm{sinc}(h)\cos(\theta + h),\quad
        y^+ = y + u\,dt\,\mathrm{sinc}(h)\sin(\theta + h),\quad
        \theta^+ = \theta + 2h,\qquad h = \omega\,dt/2,

    which is the usual ``u/omega (sin(theta + omega dt) - sin theta)`` form written
    without the cancellation at ``omega -> 0`` (sinc(0) = 1 gives the straight line).
    The heading's cosine and sine are carried along and rotated by ``h`` twice
    (angle addition), so a step costs one sine instead of five trigonometric calls.

    Parameters
    ----------
    x, y, theta : float or ndarray
        Position and heading (rad, not wrapped).
    cos_theta, sin_theta : float or ndarray
        ``cos(theta)`` and ``sin(theta)``.
    u, omega : float or ndarray
        Linear speed and angular velocity, held over the period.
    dt : float
        Control period in seconds.
    ops : ScalarOps or ArrayOps
        Arithmetic back end.
    small_turn : bool
        The caller guarantees ``|omega| dt < pi/2`` (an input bound does), so the
        half-turn's cosine is taken from its sine without a range test.

    Returns
    -------
    list
        ``[x, y, theta, cos(theta), sin(theta)]`` after ``dt``.
    """
    # Each augmented assignment below updates a temporary that the line before created, so on
    # arrays it runs in place (a third fewer allocations) and on floats it is the plain operation;
    # the operations and their order are those of the formulas above (a + b == b + a in IEEE 754).
    turn = omega * dt
    half_turn = 0.5 * turn  # exact (a power of two), so equal to (0.5 omega) dt
    sin_h = ops.sin(half_turn)
    cos_h = ops.cos_given_small_sin(sin_h) if small_turn else ops.cos_given_sin(half_turn, sin_h)
    cos_mid = cos_theta * cos_h
    cos_mid -= sin_theta * sin_h
    sin_mid = sin_theta * cos_h
    sin_mid += cos_theta * sin_h
    chord = u * dt
    chord *= ops.sinc_given_sin(half_turn, sin_h)
    x_next = chord * cos_mid
    x_next += x
    cos_next = cos_mid * cos_h
    cos_next -= sin_mid * sin_h
    # The last use of each temporary below overwrites it (on arrays; floats are rebound).
    y_next = chord
    y_next *= sin_mid
    y_next += y
    sin_next = sin_mid
    sin_next *= cos_h
    cos_mid *= sin_h
    sin_next += cos_mid
    theta_next = turn
    theta_next += theta
    return [x_next, y_next, theta_next, cos_next, sin_next]
