r"""Vector-field trajectory tracking for the unicycle (section "Example: Trajectory Tracking", Theorem ``PathUni``).

The field (eq. ``F-traj``) and the control law (eqs. ``path-u``, ``path-w``):

.. math::
    F_p = -k\, r_e \|r_e\|^{\alpha-1} + \dot r_g,\qquad
    u = \|F_p\|,\qquad
    \omega = -k_\omega\,\mathrm{sign}(\theta-\varphi_p)|\theta-\varphi_p|^\alpha + \dot\varphi_p,

with :math:`\varphi_p = \mathrm{atan2}(F_{py}, F_{px})` and the angle difference
wrapped to :math:`(-\pi, \pi]`.

Exact :math:`\dot\varphi_p`
-------------------------
:math:`\dot\varphi_p = (F_x \dot F_y - F_y \dot F_x)/\|F\|^2` with the total
time derivative along the closed loop

.. math::
    \dot F_p = -k \frac{d}{dt}\big(r_e\|r_e\|^{\alpha-1}\big) + \ddot r_g,\quad
    \frac{d}{dt}\big(r_e\|r_e\|^{\alpha-1}\big)
      = \|r_e\|^{\alpha-1}\big(\dot r_e + (\alpha-1)(\hat r_e\cdot\dot r_e)\hat r_e\big),

:math:`\dot r_e = u[\cos\theta, \sin\theta] - \dot r_g`, :math:`u = \|F_p\|`: all from
the observation (``r_g_ddot`` included), no finite differences.

Singular points (deliberate rules)
----------------------------------
* :math:`\|r_e\| \le` ``singular_threshold`` (default ``1e-12`` m): the exact
  derivative of the field term is infinite unless :math:`\dot r_e = 0`; it is
  taken as 0, its value along the settled motion :math:`r_e \equiv 0`. Then
  :math:`\dot\varphi_p` is the reference's own heading rate. At :math:`\alpha = 1` (the exponential
  baseline, :mod:`fts_gym.controllers.exponential`) the derivative is :math:`\dot r_e` everywhere
  and no rule is needed. The field itself,
  :math:`-k\,\hat r_e\|r_e\|^\alpha`, is continuous with value 0 at :math:`r_e = 0`.
* :math:`\|F_p\| \le` ``singular_threshold``: the field has no direction. The
  rule is :math:`\varphi_p := \theta` and :math:`\dot\varphi_p := 0`, so
  :math:`u = \|F_p\| \approx 0` and :math:`\omega = 0` (stop; do not turn).

Everywhere else the formulas are evaluated exactly (directions from a scaled
norm), so the output is finite for every finite observation of moderate size.

Settling-time bound
-------------------
The proof of Theorem ``PathUni`` bounds the heading error
:math:`\theta_e = \theta - \varphi_p`: :math:`V = \theta_e^2/2`,
:math:`\dot V = -k_\omega|\theta_e|^{1+\alpha} = -c V^\beta`, :math:`c = k_\omega 2^\beta`,
:math:`\beta = (1+\alpha)/2`, so
:math:`T_\theta = V_0^{1-\beta}/(c(1-\beta)) = |\theta_{e0}|^{1-\alpha}/(k_\omega(1-\alpha))`.
It says nothing about the position before :math:`T_\theta`. When the reference's
speed bound :math:`v \ge \sup\|\dot r_g\|` is known, during :math:`[0, T_\theta]`
:math:`\frac{d}{dt}\|r_e\| \le u + v \le k\|r_e\|^\alpha + 2v \le k\|r_e\| + k + 2v`
(since :math:`s^\alpha \le s + 1`), so by Gronwall
:math:`\|r_e(T_\theta)\| \le \rho = (\|r_{e0}\| + (k+2v)/k) e^{k T_\theta} - (k+2v)/k`.
After :math:`T_\theta` the heading equals :math:`\varphi_p`, so :math:`\dot r_e = F_p - \dot r_g
= -k r_e\|r_e\|^{\alpha-1}` and Lemma ``FT`` gives :math:`T_r = \rho^{1-\alpha}/(k(1-\alpha))`.
:meth:`TrackingExpert.settling_time_bound` returns :math:`T_\theta + T_r`, a bound on the
time at which the *continuous-time* closed loop reaches :math:`r_e = 0` (and stays),
or ``None`` when the reference has no ``speed_bound``. It is conservative (the
:math:`e^{k T_\theta}` factor). Like the proof it assumes that :math:`\varphi_p` stays defined
(:math:`F_p \ne 0` along the motion) and that neither input saturates; where
:math:`F_p \to 0` the exact :math:`\dot\varphi_p` is unbounded.

Sampled-data caveats
--------------------
With the inputs held over ``dt`` the fractional terms have infinite gain at 0 and
the errors settle on a floor instead of 0. Measured on the default env (gains
``k = 2, alpha = 0.7, k_omega = 5``, sinusoid; max over the last 10 s of a 20 s episode,
20 seeds agree to 3 digits; ``tests/test_closed_loop.py::test_tracking_sampled_residual_floor``):
position error 7.5e-4 (``dt = 0.05``), 1.46e-4 (0.02), 5.4e-5 (0.01), about
:math:`dt^{1.4..1.6}`; heading error 4.3e-2, 1.9e-3, 1.3e-4. The scale
:math:`(k\,dt/2)^{1/(1-\alpha)}` that a scalar chattering argument gives (and that this
docstring used to state) is 16x (``dt = 0.05``) to 250x (``dt = 0.01``) below the measured
position floor, so it is no estimate of it. Saturation of
:math:`u` or :math:`\omega` (``action_scale``) breaks the proof's identity
:math:`u = \|F_p\|`. Measured (``tests/test_closed_loop.py``, default env,
seeded starts; *time to goal*, i.e. the sampled loop entering the 0.05 tolerance): with the
default gains it never exceeded the bound (1000 starts, at most 0.51 of it; the exact
continuous-time settling time is 0.229-0.678 of the bound over 200 starts, see
:mod:`fts_gym.controllers.settling`); at ``dt = 0.2`` it exceeded the bound in
300 of 300 starts (10 never settled within 20 s); with ``k = 3, alpha = 0.6,
k_omega = 8`` (:math:`\omega` saturating) in 2 of 1000 starts, by up to 0.16 s.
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
    row_exponent,
    safe_norm,
    scale_down,
    scale_up,
    sig_power,
    vector_power,
    wide_rows,
)
from fts_gym.core.validation import real_float

#: Default threshold of the singular-point rules (see the module docstring).
SINGULAR_THRESHOLD = 1e-12
#: Observation columns that are lengths (r_e, r_g_dot, r_g_ddot), as opposed to the heading's cos/sin.
_LENGTHS = np.r_[0:2, 4:8]


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to ``(-pi, pi]``."""
    return math.pi - np.mod(math.pi - angle, 2.0 * math.pi)


class TrackingExpert(Expert):
    r"""Theorem ``PathUni``: vector-field tracking controller (eqs. ``F-traj``, ``path-u``, ``path-w``).

    Parameters
    ----------
    k : float
        Field gain :math:`k > 0`.
    alpha : float
        Exponent :math:`0 < \alpha < 1` (used in the field and in :math:`\omega`, as in the paper).
    k_omega : float
        Heading gain :math:`k_\omega > 0`.
    action_scale : float or array_like, shape (2,)
        Physical ``(u, omega)`` per unit normalized action.
    speed_bound : float, optional
        :math:`\sup_t\|\dot r_g(t)\|` of the reference, for the settling-time bound.
    singular_threshold : float
        See the module docstring.

    Observation: ``[r_e (2), cos theta, sin theta, r_g_dot (2), r_g_ddot (2)]`` (the
    UnicycleTracking env's). Action: ``(u, omega)``.
    """

    obs_dim = 8

    def __init__(
        self,
        k: float = 1.0,
        alpha: float = 0.5,
        k_omega: float = 1.0,
        action_scale: Any = 1.0,
        speed_bound: float | None = None,
        singular_threshold: float = SINGULAR_THRESHOLD,
    ) -> None:
        name = type(self).__name__
        self.k = check_positive(name, "k", k)
        self.alpha = check_alpha(name, alpha)
        self.k_omega = check_positive(name, "k_omega", k_omega)
        self.beta = 0.5 * (1.0 + self.alpha)
        self.action_scale = check_action_scale(name, action_scale, 2)
        if speed_bound is not None:
            speed_bound = real_float(name, "speed_bound", speed_bound)
            if speed_bound < 0.0:
                raise ValueError(
                    f"{name}: speed_bound must be a finite number >= 0 or None, got {speed_bound!r}"
                )
        self.speed_bound = speed_bound
        self.singular_threshold = check_positive(name, "singular_threshold", singular_threshold)

    def gains(self) -> dict[str, Any]:
        return {"k": self.k, "alpha": self.alpha, "k_omega": self.k_omega}

    def field(self, observation: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""Return :math:`F_p`, :math:`\varphi_p` and the exact :math:`\dot\varphi_p` (single or batch)."""
        obs, single = self._as_batch(observation)
        F, _, phi, phi_dot, _ = self._field(obs)
        return (F[0], phi[0], phi_dot[0]) if single else (F, phi, phi_dot)

    def _field(
        self, obs: np.ndarray, E: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r"""Return ``(F_p, ||F_p||, phi_p, phi_p_dot, theta)`` for a batch.

        With ``E`` (one integer per row) the lengths of ``obs`` (``r_e``, ``r_g_dot``,
        ``r_g_ddot``) are given in units of :math:`s = 2^E` and ``F_p``, ``||F_p||`` are
        returned in those units; the fractional terms then carry the factor
        :math:`s^{lpha-1}` (:math:`r_e\|r_e\|^{lpha-1} = s\,	ilde r\|	ilde r\|^{lpha-1} s^{lpha-1}`,
        and likewise :math:`\|r_e\|^{lpha-1}`), and :math:`arphi_p`, :math:`\dotarphi_p` are
        scale-free. This is the wide-range path of :meth:`_physical_action`.
        """
        k, alpha = self.k, self.alpha
        eps: float | np.ndarray = self.singular_threshold
        r_e = obs[:, 0:2]
        heading = obs[:, 2:4]
        vg = obs[:, 4:6]
        ag = obs[:, 6:8]
        theta = np.arctan2(obs[:, 3], obs[:, 2])
        term, r_norm, r_hat = vector_power(r_e, alpha)
        if E is not None:
            power_factor = np.exp2(E * (alpha - 1.0))  # s^(alpha - 1)
            term = term * power_factor[:, None]
            eps = np.ldexp(eps, -E.astype(np.int32))  # thresholds are in meters (and m/s): in units of s
        F = vg - k * term  # eq. F-traj
        F_norm, F_hat = safe_norm(F)
        u = F_norm  # eq. path-u
        r_e_dot = u[:, None] * heading - vg
        # d/dt (r_e |r_e|^(alpha-1)) = |r_e|^(alpha-1) (r_e_dot + (alpha-1)(r_hat . r_e_dot) r_hat)
        regular_r = (r_norm > eps) | (alpha == 1.0)  # alpha = 1 (the exponential baseline): no singular point
        gain = np.where(regular_r, np.where(regular_r, r_norm, 1.0) ** (alpha - 1.0), 0.0)
        if E is not None:
            gain = gain * power_factor
        radial = np.einsum("ij,ij->i", r_hat, r_e_dot)
        d_term = gain[:, None] * (r_e_dot + (alpha - 1.0) * radial[:, None] * r_hat)
        F_dot = ag - k * d_term
        regular_F = F_norm > eps
        phi = np.where(regular_F, np.arctan2(F[:, 1], F[:, 0]), theta)
        cross = F_hat[:, 0] * F_dot[:, 1] - F_hat[:, 1] * F_dot[:, 0]
        phi_dot = np.where(regular_F, cross / np.where(regular_F, F_norm, 1.0), 0.0)
        return F, u, phi, phi_dot, theta

    def _physical_action(self, obs: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            u = self._action(obs)
        wide = wide_rows(obs[:, _LENGTHS], u)
        if wide.any():  # huge lengths: the same law in units of a power of two, then u scaled back
            part = obs[wide]
            E = row_exponent(part[:, _LENGTHS])
            part[:, _LENGTHS] = scale_down(part[:, _LENGTHS], E)
            scaled = self._action(part, E)
            scaled[:, :1] = scale_up(scaled[:, :1], E)
            u[wide] = scaled
        return u

    def _action(self, obs: np.ndarray, E: np.ndarray | None = None) -> np.ndarray:
        _, u, phi, phi_dot, theta = self._field(obs, E)
        theta_e = wrap_angle(theta - phi)
        omega = -self.k_omega * sig_power(theta_e, self.alpha) + phi_dot  # eq. path-w
        return np.stack([u, omega], axis=1)

    def heading_error(self, observation: Any) -> float | np.ndarray:
        r"""Wrapped heading error :math:`\theta_e = \theta - \varphi_p \in (-\pi, \pi]`."""
        obs, single = self._as_batch(observation)
        _, _, phi, _, theta = self._field(obs)
        th = wrap_angle(theta - phi)
        return float(th[0]) if single else th

    def settling_time_bound(self, observation: Any) -> float | None | np.ndarray:
        r"""Bound :math:`T_\theta + T_r` of the module docstring, or ``None`` without a speed bound.

        :math:`T_\theta = |\theta_{e0}|^{1-\alpha}/(k_\omega(1-\alpha))` is Theorem
        ``FTS Bhat`` with the proof's constants; :math:`T_r = \rho^{1-\alpha}/(k(1-\alpha))`
        is Lemma ``FT`` from the Gronwall bound :math:`\rho` on :math:`\|r_e(T_\theta)\|`.
        """
        obs, single = self._as_batch(observation)
        if self.speed_bound is None:
            return None if single else np.full(obs.shape[0], np.nan)
        k = self.k
        _, _, phi, _, theta = self._field(obs)
        theta_e = wrap_angle(theta - phi)
        # heading error, proof of Theorem PathUni: V = theta_e^2 / 2, c = k_omega 2^beta
        T_theta = bhat_settling_time(0.5 * theta_e**2, self.k_omega * 2.0**self.beta, self.beta)
        r0 = safe_norm(obs[:, 0:2])[0]
        shift = (k + 2.0 * self.speed_bound) / k
        with np.errstate(over="ignore"):
            rho = (r0 + shift) * np.exp(k * T_theta) - shift  # Gronwall bound on |r_e(T_theta)|
        # Lemma FT: V = rho^2 / 2, c = k 2^beta
        T_r = bhat_settling_time(0.5 * rho**2, k * 2.0**self.beta, self.beta)
        return self._bounds_out(T_theta + T_r, single)
