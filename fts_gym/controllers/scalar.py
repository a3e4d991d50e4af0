r"""Finite-time tracking of a time-varying reference by a scalar linear plant (Lemma ``Sclr FT``).

Plant :math:`\dot x = a x + b u`, :math:`b \ne 0`; control law eq. ``scrl u``

.. math:: u = \frac{1}{b}\left(-a x - k\,\mathrm{sign}(x - x^d)|x - x^d|^\alpha + \dot x^d(t)\right),

with :math:`k > 0`, :math:`0 < \alpha < 1`. In continuous time the error
:math:`e = x - x^d` then obeys :math:`\dot e = -k\,\mathrm{sign}(e)|e|^\alpha` exactly.

Settling time
-------------
The proof takes :math:`V = e^2/2` and finds :math:`\dot V = -cV^\beta` with
:math:`c = k 2^\beta`, :math:`\beta = (1+\alpha)/2`; Theorem ``FTS Bhat`` gives
:math:`T \le V_0^{1-\beta}/(c(1-\beta)) = |e_0|^{1-\alpha}/(k(1-\alpha))`. Because
:math:`\dot V` equals (not merely is bounded by) :math:`-cV^\beta`, this bound *is*
the exact continuous-time settling time of the unclipped law
(:meth:`ScalarTrackingExpert.settling_time_bound`).

Sampled-data caveat: with the input held over ``dt`` the error does not stop at 0
but chatters. For ``a = 0`` and a constant reference the held law is the map
:math:`e^+ = e - k\,dt\,\mathrm{sign}(e)|e|^\alpha`, whose 2-cycle :math:`e \to -e` has
amplitude :math:`(k\,dt/2)^{1/(1-\alpha)}`. On the default env (``a = 1``, sinusoid,
``k = 2``, ``alpha = 0.5``) the measured residual, the largest error over the last 2 s of
10 s episodes from 50 seeded starts, is 3.8e-3 at ``dt = 0.05`` and 1.5e-4 at
``dt = 0.01``: about 1.5 times that amplitude (2.5e-3, 1e-4); the drift and the moving
reference add to it (``tests/test_scalar_tracking.py`` checks the factor stays in [1, 2]).
From those starts the input never saturates (``action_scale = 10``); saturation is
outside the lemma.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fts_gym.controllers.base import (
    Expert,
    bhat_settling_time,
    check_action_scale,
    check_alpha,
    check_positive,
    sig_power,
)


class ScalarTrackingExpert(Expert):
    r"""Eq. ``scrl u`` of Lemma ``Sclr FT``: :math:`u = (-a x - k\,\mathrm{sign}(e)|e|^\alpha + \dot x^d)/b`.

    Observation (ScalarTracking): ``[e, x_d, x_d_dot]`` with ``e = x - x_d``, so
    ``x = e + x_d``.

    Parameters
    ----------
    a, b : float
        The plant's coefficients (``b != 0``).
    k : float
        Gain, ``> 0``.
    alpha : float
        Exponent in ``(0, 1)``.
    action_scale : float or array_like, shape (1,)
        The env's input per unit of normalized action.

    Raises
    ------
    ValueError
        Non-finite ``a`` or ``b``, ``b = 0``, or a bad ``action_scale``.
    GainError
        ``k`` or ``alpha`` outside the lemma's range.
    """

    obs_dim = 3

    def __init__(
        self, a: float, b: float, k: float = 2.0, alpha: float = 0.5, action_scale: Any = 1.0
    ) -> None:
        name = type(self).__name__
        for label, value in (("a", a), ("b", b)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f"{name}: {label} must be a number, got {value!r}")
            if not math.isfinite(float(value)):
                raise ValueError(f"{name}: {label} must be finite, got {value!r}")
        if float(b) == 0.0:
            raise ValueError(f"{name}: b must be nonzero (Lemma Sclr FT needs b != 0), got {b!r}")
        self.a, self.b = float(a), float(b)
        self.k = check_positive(name, "k", k)
        self.alpha = check_alpha(name, alpha)
        self.action_scale = check_action_scale(name, action_scale, 1)

    def gains(self) -> dict[str, Any]:
        """``k`` and ``alpha`` (and the plant's ``a``, ``b``)."""
        return {"a": self.a, "b": self.b, "k": self.k, "alpha": self.alpha}

    def _physical_action(self, obs: np.ndarray) -> np.ndarray:
        e, x_d, x_d_dot = obs[:, 0], obs[:, 1], obs[:, 2]
        x = e + x_d
        u = (-self.a * x - self.k * sig_power(e, self.alpha) + x_d_dot) / self.b  # eq. scrl u
        return u[:, None]

    def settling_time_bound(self, observation: Any) -> float | None | np.ndarray:
        r"""Theorem ``FTS Bhat`` with the proof's constants: :math:`|e_0|^{1-\alpha}/(k(1-\alpha))`.

        Exact (not only a bound) for the unclipped law in continuous time; see the module docstring.

        Parameters
        ----------
        observation : array_like, shape (3,) or (N, 3)

        Returns
        -------
        float or ndarray
        """
        obs, single = self._as_batch(observation)
        beta = 0.5 * (1.0 + self.alpha)
        V0 = 0.5 * obs[:, 0] ** 2
        return self._bounds_out(bhat_settling_time(V0, self.k * 2.0**beta, beta), single)
