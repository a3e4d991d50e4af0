r"""The scalar plant of Lemma ``Sclr FT``, :math:`\dot x = a x + b u`, and its exact zero-order-hold step."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class ScalarZOH:
    r"""Exact sampled-data step of :math:`\dot x = a x + b u` with ``u`` held over ``dt``.

    Solving the linear ODE over one period gives

    .. math::
        x^+ = e^{a\,dt} x + b\,\frac{e^{a\,dt} - 1}{a}\, u,

    with :math:`(e^{a\,dt} - 1)/a` written as ``expm1(a dt) / a`` (no cancellation
    for small :math:`a\,dt`) and equal to ``dt`` at :math:`a = 0`. It is the
    ``n = m = 1`` case of :func:`fts_gym.systems.zoh_discretize`, in closed form.
    Both coefficients are computed once; the step is one multiply-add per term,
    the same operations for Python floats and NumPy arrays (so single and vector
    envs agree bitwise).

    Parameters
    ----------
    a : float
        Drift coefficient (any sign: ``a > 0`` is unstable).
    b : float
        Input gain, nonzero.
    dt : float
        Control period in seconds.

    Attributes
    ----------
    ad, bd : float
        :math:`e^{a\,dt}` and :math:`b\,(e^{a\,dt} - 1)/a`.
    """

    a: float
    b: float
    dt: float
    _ad: float = field(init=False, repr=False, compare=False)
    _bd: float = field(init=False, repr=False, compare=False)

    @property
    def ad(self) -> float:
        """:math:`e^{a\\,dt}`."""
        return math.exp(self.a * self.dt)

    @property
    def bd(self) -> float:
        """:math:`b\\,(e^{a\\,dt} - 1)/a` (``b dt`` at ``a = 0``)."""
        if self.a == 0.0:
            return self.b * self.dt
        return self.b * (math.expm1(self.a * self.dt) / self.a)

    def step(self, x: Any, u: Any) -> Any:
        """Return ``ad * x + bd * u`` for a float or an array of states and held inputs."""
        return self._ad * x + self._bd * u

    def __post_init__(self) -> None:
        object.__setattr__(self, "_ad", self.ad)
        object.__setattr__(self, "_bd", self.bd)


def sinusoid_reference(
    t: Any, amplitude: float, frequency: float, offset: float, ops: Any
) -> tuple[Any, Any]:
    r"""The default reference of ScalarTracking: :math:`x^d(t) = o + A\sin(\omega t)` and its derivative.

    Parameters
    ----------
    t : float or ndarray
        Time(s) in seconds.
    amplitude, frequency, offset : float
        :math:`A`, :math:`\omega` (rad/s) and :math:`o`.
    ops : ScalarOps or ArrayOps
        Arithmetic back end (``sin`` and ``cos`` agree bitwise between the two).

    Returns
    -------
    x_d, x_d_dot : float or ndarray
        :math:`x^d(t)` and :math:`\dot x^d(t) = A\omega\cos(\omega t)`.
    """
    phase = frequency * t
    return offset + amplitude * ops.sin(phase), (amplitude * frequency) * ops.cos(phase)
