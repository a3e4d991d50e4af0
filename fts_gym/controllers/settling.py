r"""Exact continuous-time settling times of the paper's closed loops.

The *settling time* here is the time at which the continuous-time closed loop under
the **unclipped** law reaches zero error exactly (and stays), from a given initial
observation; it is what the theorems' bounds (``settling_time_bound``) bound. It is
not the benchmark's ``time_to_goal``, which is the sampled, clipped loop's time to
enter ``goal_tolerance`` and stay. Each function says how it is computed; none uses
finite differences, and the integrators run with a purely relative tolerance
(``rtol``, ``atol = 1e-300`` where a state tends to 0; the LTI and barrier states stay
away from 0 and use ``atol`` far below ``rtol`` times their size): the settling time depends on residual errors through
:math:`|e|^{1-\alpha}`, and residuals of 1e-40 still matter for ``alpha = 0.95``
(:math:`(10^{-40})^{0.05} = 0.01`), so an absolute tolerance would decide the result.
Measured on the default NIntegrator from the origin: ``atol = 1e-20`` gives 14.0244 s,
``atol <= 1e-40`` gives 13.8733463 s for ``rtol`` from 1e-6 to 1e-10 (DOP853, LSODA and
Radau agree to 1e-9 relative).

* :func:`lti_settling_time` (Theorem ``FTS Lin Sys``): closed form up to a
  one-dimensional smooth integral. With :math:`A_{cl} = A + BK_1` the loop is
  :math:`\dot x = A_{cl}x - x\|x\|^{\alpha-1}`; the fractional term is radial, so the
  direction follows the linear flow, :math:`x/\|x\| = e^{A_{cl}t}\hat x_0/\|e^{A_{cl}t}\hat x_0\|`,
  and :math:`w = \|x\|^{1-\alpha}` obeys the linear ODE :math:`\dot w = (1-\alpha)(q w - 1)`,
  :math:`q = \frac{d}{dt}\ln\|e^{A_{cl}t}\hat x_0\|`. Hence :math:`T` solves
  :math:`\int_0^T \|e^{A_{cl}s}\hat x_0\|^{\alpha-1} ds = \|x_0\|^{1-\alpha}/(1-\alpha)`
  (for :math:`A_{cl} = -\lambda I`: :math:`T = \ln(1+\lambda\|x_0\|^{1-\alpha})/(\lambda(1-\alpha))`).
  The integrand is smooth; it is integrated with ``solve_ivp`` (direction, log-norm
  and integral as states) and the root found by event detection.
* :func:`canonical_settling_time` (Theorem ``LT FTS``): the error cascade. In the
  virtual errors the closed loop is triangular, :math:`\dot e_i = e_{i+1} - k_i\,\mathrm{sig}(e_i)^\alpha`
  (:math:`i<n`), :math:`\dot e_n = -k_n\,\mathrm{sig}(e_n)^\alpha`, whatever ``a``. The last
  error reaches 0 in closed form at :math:`T_n = |e_n(0)|^{1-\alpha}/(k_n(1-\alpha))`
  (:func:`power_decay`); the others are integrated with ``solve_ivp`` (DOP853) on
  :math:`[0, T_n]` driven by that closed form; then :math:`e_{n-1}` decays in closed
  form from :math:`e_{n-1}(T_n)`, and so on down to :math:`T_1`, the settling time.
* :func:`tracking_settling_time` (Theorem ``PathUni``): the heading error decays in
  closed form, :math:`\dot\theta_e = -k_\omega\,\mathrm{sig}(\theta_e)^\alpha`, reaching 0 at
  :math:`T_\theta`; during :math:`[0, T_\theta]` the position error
  :math:`\dot r_e = R(\theta_e(t))F_p - \dot r_g(t)` is integrated with ``solve_ivp``
  (the reference ``r_g(t)`` is needed for that); after it,
  :math:`\dot r_e = -k r_e\|r_e\|^{\alpha-1}` (Lemma ``FT``) gives
  :math:`T = T_\theta + \|r_e(T_\theta)\|^{1-\alpha}/(k(1-\alpha))` in closed form.
* :func:`barrier_settling_time` (Theorem ``BF FTS``): time reparametrization. Along
  :math:`dx/d\sigma = -\nabla B` (the plain gradient flow, smooth) the loop's time is
  :math:`dt/d\sigma = \|\nabla B\|^{1-\alpha}/k_1`; it is integrated with ``solve_ivp`` until
  :math:`\|x-\tau\|` falls to ``rtol`` times its start, and the rest is the exact tail of
  the linearized flow at the goal (:math:`\nabla^2 B(\tau) = 2I/x_o(\tau)`), whose relative error
  is of the order of that ratio.

:func:`exact_settling_time` dispatches on the expert. The functions take one
observation (the env's, at the episode's start) and return a float (``inf`` if the
loop does not settle within ``t_max``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from fts_gym.controllers.barrier import BarrierExpert, barrier_gradient
from fts_gym.controllers.base import Expert
from fts_gym.controllers.canonical import CanonicalFormExpert
from fts_gym.controllers.lqr import LQRExpert
from fts_gym.controllers.lti import LinearSystemExpert
from fts_gym.controllers.tracking import TrackingExpert
from fts_gym.core.validation import positive_real, real_array

#: Default relative tolerance of the integrations.
RTOL = 1e-10
#: Absolute tolerance of the integrations: none to speak of (see the module docstring).
ATOL = 1e-300
#: Time resolution (s) of the cascade's early stop (:func:`canonical_cascade`).
TIME_TOL = 1e-5
#: Default horizon beyond which a loop counts as not settled (seconds).
T_MAX = 1e4


def power_decay_time(e0: float, k: float, alpha: float) -> float:
    r"""Time for :math:`\dot e = -k\,\mathrm{sig}(e)^\alpha` (or :math:`\dot x = -kx\|x\|^{\alpha-1}`) to reach 0 from ``|e0|``.

    Lemma ``FT``: :math:`T = |e_0|^{1-\alpha}/(k(1-\alpha))`.
    """
    return abs(e0) ** (1.0 - alpha) / (k * (1.0 - alpha))


def power_decay(e0: float, k: float, alpha: float, t: Any) -> Any:
    r"""Closed-form solution of :math:`\dot e = -k\,\mathrm{sig}(e)^\alpha`, :math:`e(0) = e_0`, at times ``t >= 0``.

    :math:`e(t) = \mathrm{sign}(e_0)\,\big(\max(|e_0|^{1-\alpha} - k(1-\alpha)t,\ 0)\big)^{1/(1-\alpha)}`.
    """
    base = np.maximum(abs(e0) ** (1.0 - alpha) - k * (1.0 - alpha) * np.asarray(t, dtype=np.float64), 0.0)
    return math.copysign(1.0, e0) * base ** (1.0 / (1.0 - alpha)) if e0 != 0.0 else 0.0 * base


def _observation(expert: Expert, observation: Any) -> np.ndarray:
    obs = real_array(type(expert).__name__, "observation", observation)
    if obs.shape != (expert.obs_dim,):
        raise ValueError(
            f"{type(expert).__name__}: observation must have shape ({expert.obs_dim},), got shape {obs.shape}"
        )
    return obs


def _sig(s: np.ndarray, alpha: float) -> np.ndarray:
    return np.sign(s) * np.abs(s) ** alpha


# ---------------------------------------------------------------------- Theorem LT FTS
def canonical_cascade(
    expert: CanonicalFormExpert, observation: Any, rtol: float = RTOL, time_tol: float | None = None
) -> tuple[np.ndarray, list[Any]]:
    r"""Settling times :math:`T_n \le \dots \le T_1` of the virtual errors, and the stage solutions.

    Stage ``m`` (0-based, ``m = n-1 .. 1``) integrates :math:`e_1..e_m` while :math:`e_{m+1}`
    decays in closed form. A driven error that follows its driver down to 0
    (quasi-static, :math:`k_i|e_i|^\alpha \approx |e_{i+1}|`) makes the loop stiff without
    bound; so the stage stops early once the top driven error and its quasi-static
    level :math:`(|e_{i+1}|/k_i)^{1/\alpha}` are both below
    :math:`\delta_i = (\epsilon_T k_i(1-\alpha))^{1/(1-\alpha)}` (the error whose own decay takes
    :math:`\epsilon_T` = ``time_tol`` seconds, default :data:`TIME_TOL`): by comparison it stays below
    :math:`\delta_i` and is taken as settled when its driver is, and the errors below it
    go on from there undriven (the neglected drive is at most :math:`\delta_i`). Measured on the
    n = 2, 3, 4 cases of ``tests/test_controllers_settling.py`` and the default chain from the
    origin: ``time_tol`` 1e-4 and 1e-6 give the same times to 1e-9 s, and ``rtol`` 1e-7 to 1e-11
    agree to 2e-8 relative; without the early stop the n = 2 case stalls (step sizes -> 0).

    Returns
    -------
    times : ndarray, shape (n,)
        ``times[i]`` is when :math:`e_{i+1}` reaches 0 for good (0-based ``i``).
    stages : list
        Per stage a tuple ``(t_start, t_stop, dense solution of e_1..e_m or None, e_{m+1}
        at t_start)``; :func:`canonical_errors_at` evaluates the trajectory from them.
    """
    e = np.array(expert.virtual_errors(_observation(expert, observation)), dtype=np.float64)
    k, alpha, n = expert.k, expert.alpha, expert.n
    eps_T = TIME_TOL if time_tol is None else time_tol
    delta = (eps_T * k * (1.0 - alpha)) ** (1.0 / (1.0 - alpha))
    times = np.zeros(n)
    stages: list[Any] = []
    t = 0.0
    for m in range(n - 1, -1, -1):  # 0-based: from t on, e_m decays in closed form
        t_end = t + power_decay_time(e[m], k[m], alpha)
        times[m] = t_end
        if m > 0 and t_end > t:
            e_m0, k_m, t_start = float(e[m]), float(k[m]), t

            def rhs(
                s: float, y: np.ndarray, m: int = m, e_m0: float = e_m0, k_m: float = k_m, t0: float = t_start
            ) -> np.ndarray:
                drive = np.append(y[1:], power_decay(e_m0, k_m, alpha, s - t0))
                return drive - k[:m] * _sig(y, alpha)

            def negligible(
                s: float, y: np.ndarray, m: int = m, e_m0: float = e_m0, k_m: float = k_m, t0: float = t_start
            ) -> float:
                level = (abs(float(power_decay(e_m0, k_m, alpha, s - t0))) / k[m - 1]) ** (1.0 / alpha)
                return max(abs(float(y[m - 1])), level) - float(delta[m - 1])

            negligible.terminal = True  # type: ignore[attr-defined]
            negligible.direction = -1  # type: ignore[attr-defined]
            sol = solve_ivp(
                rhs,
                (t, t_end),
                e[:m].copy(),
                method="DOP853",
                rtol=rtol,
                atol=ATOL,
                events=negligible,
                dense_output=True,
            )
            if not sol.success:
                raise RuntimeError(f"canonical_settling_time: integration failed: {sol.message}")
            e[:m] = sol.y[:, -1]
            t_stop = float(sol.t[-1])
            if (
                sol.t_events is not None and sol.t_events[0].size
            ):  # e_m is within delta of 0 and stays so: settled with its driver
                e[m - 1] = 0.0
            stages.append((t, t_stop, sol.sol, e_m0))
            t = t_stop
        else:
            stages.append((t, t_end, None, float(e[m])))
            t = t_end
        e[m] = 0.0
    # an error settles for good only once its driver has: T_1 >= T_2 >= ... >= T_n
    return np.maximum.accumulate(times[::-1])[::-1], stages


def canonical_errors_at(expert: CanonicalFormExpert, stages: list[Any], t: float) -> np.ndarray:
    """The virtual errors :math:`e(t)` of the continuous closed loop, from :func:`canonical_cascade`'s stages."""
    n, alpha = expert.n, expert.alpha
    out = np.zeros(n)
    for idx, (t0, t1, sol, e_m0) in enumerate(stages):
        m = n - 1 - idx
        if t < t0:
            break
        out[m] = power_decay(e_m0, float(expert.k[m]), alpha, t - t0)  # autonomous from its stage on
        if sol is not None and t <= t1:
            out[:m] = sol(t)
            break
    return out


def canonical_settling_time(expert: CanonicalFormExpert, observation: Any, rtol: float = RTOL) -> float:
    """Exact settling time of Theorem ``LT FTS``'s loop by the error cascade (module docstring)."""
    rtol = positive_real("canonical_settling_time", "rtol", rtol)
    return float(canonical_cascade(expert, observation, rtol)[0][0])


# ---------------------------------------------------------------------- Theorem FTS Lin Sys
def lti_settling_time(
    expert: LinearSystemExpert, observation: Any, rtol: float = RTOL, t_max: float = T_MAX
) -> float:
    r"""Exact settling time of Theorem ``FTS Lin Sys``'s loop: the root ``T`` of
    :math:`\int_0^T \|e^{A_{cl}s}\hat x_0\|^{\alpha-1}ds = \|x_0\|^{1-\alpha}/(1-\alpha)` (module docstring).
    """
    rtol = positive_real("lti_settling_time", "rtol", rtol)
    x0 = _observation(expert, observation)
    r0 = float(np.linalg.norm(x0))
    if r0 == 0.0:
        return 0.0
    alpha = expert.alpha
    A_cl = expert.A + expert.B @ expert.K1
    target = r0 ** (1.0 - alpha) / (1.0 - alpha)
    n = x0.shape[0]

    def rhs(s: float, y: np.ndarray) -> np.ndarray:
        d = y[:n]
        Ad = A_cl @ d
        q = float(d @ Ad)  # d/ds ln ||e^{A s} x0_hat||
        return np.concatenate([Ad - q * d, [q, math.exp((alpha - 1.0) * y[n])]])

    def done(s: float, y: np.ndarray) -> float:
        return float(y[n + 1] - target)

    done.terminal = True  # type: ignore[attr-defined]
    y0 = np.concatenate([x0 / r0, [0.0, 0.0]])
    sol = solve_ivp(rhs, (0.0, t_max), y0, method="DOP853", rtol=rtol, atol=rtol * 1e-4, events=done)
    return float(sol.t_events[0][0]) if sol.t_events is not None and sol.t_events[0].size else math.inf


# ---------------------------------------------------------------------- Theorem PathUni
def tracking_settling_time(
    expert: TrackingExpert,
    observation: Any,
    reference: Any,
    t0: float = 0.0,
    rtol: float = RTOL,
) -> float:
    r"""Exact settling time of Theorem ``PathUni``'s loop: :math:`T_\theta + \|r_e(T_\theta)\|^{1-\alpha}/(k(1-\alpha))`.

    Parameters
    ----------
    expert : TrackingExpert
    observation : array_like, shape (8,)
        The UnicycleTracking observation at time ``t0``.
    reference : callable
        ``reference(t) -> (r_g, r_g_dot, r_g_ddot)`` (the env's ``reference``).
    t0 : float
        Time of ``observation`` on the reference's clock.
    rtol : float
    """
    rtol = positive_real("tracking_settling_time", "rtol", rtol)
    obs = _observation(expert, observation)
    k, alpha, k_w = expert.k, expert.alpha, expert.k_omega
    theta_e0 = float(expert.heading_error(obs))
    T_theta = power_decay_time(theta_e0, k_w, alpha)
    r_e = obs[0:2].copy()
    if T_theta > 0.0:

        def rhs(s: float, r: np.ndarray) -> np.ndarray:
            _, v, _ = reference(t0 + s)
            F = v - k * r * (np.linalg.norm(r) ** (alpha - 1.0) if np.any(r) else 0.0)  # eq. F-traj
            th = float(power_decay(theta_e0, k_w, alpha, s))  # theta - phi_p
            c, sn = math.cos(th), math.sin(th)
            # heading theta = phi_p + theta_e and speed ||F_p|| (eq. path-u): velocity R(theta_e) F_p
            return np.array([c * F[0] - sn * F[1], sn * F[0] + c * F[1]]) - v

        sol = solve_ivp(rhs, (0.0, T_theta), r_e, method="DOP853", rtol=rtol, atol=ATOL)
        if not sol.success:
            raise RuntimeError(f"tracking_settling_time: integration failed: {sol.message}")
        r_e = sol.y[:, -1]
    return T_theta + power_decay_time(float(np.linalg.norm(r_e)), k, alpha)


# ---------------------------------------------------------------------- Theorem BF FTS
def barrier_settling_time(
    expert: BarrierExpert, observation: Any, rtol: float = RTOL, sigma_max: float = 1e6
) -> float:
    r"""Exact settling time of Theorem ``BF FTS``'s loop by time reparametrization (module docstring).

    ``inf`` when the gradient flow does not reach the goal (e.g. a start on the ray
    beyond the obstacle, which flows to the saddle of Lemma ``BF NZ``).
    """
    rtol = positive_real("barrier_settling_time", "rtol", rtol)
    obs = _observation(expert, observation)
    n, k1, alpha = expert.n, expert.k1, expert.alpha
    d_c, eps = expert.safe_distance, expert.epsilon
    x_tau = obs[:n]
    o_tau = x_tau - obs[n:]  # o - tau (constant)
    a0 = float(np.linalg.norm(x_tau))
    if a0 == 0.0:
        return 0.0
    h = 2.0 / (float(np.linalg.norm(o_tau)) - d_c + 1.0 / eps)  # Hessian of B at the goal: h I

    def grad(x: np.ndarray) -> np.ndarray:
        return barrier_gradient(x[None, :], (x - o_tau)[None, :], d_c, eps)[0]

    def rhs(s: float, y: np.ndarray) -> np.ndarray:
        g = grad(y[:n])
        return np.append(-g, float(np.linalg.norm(g)) ** (1.0 - alpha) / k1)

    def near(s: float, y: np.ndarray) -> float:
        return float(np.linalg.norm(y[:n])) - rtol * a0

    near.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(
        rhs,
        (0.0, sigma_max),
        np.append(x_tau, 0.0),
        method="DOP853",
        rtol=rtol,
        atol=np.append(np.full(n, rtol * rtol * a0), rtol * 1e-6),  # positions stay >= rtol a0 from 0
        events=near,
    )
    if sol.t_events is None or sol.y_events is None or not sol.t_events[0].size:
        return math.inf
    y_end = sol.y_events[0][0]
    g_end = float(np.linalg.norm(grad(y_end[:n])))
    # tail: ||grad B(sigma)|| = g_end e^{-h (sigma - sigma_end)}, so the rest is g_end^(1-alpha) / (k1 h (1-alpha))
    return float(y_end[n]) + g_end ** (1.0 - alpha) / (k1 * h * (1.0 - alpha))


# ---------------------------------------------------------------------- dispatch
def _exponential_error(expert: Expert, obs: np.ndarray) -> float:
    """The error norm an exponential baseline drives to zero, read from its observation."""
    if isinstance(expert, LQRExpert):
        err = obs if expert.observation == "error" else obs - expert.target
    elif isinstance(expert, TrackingExpert):
        err = obs[:2]
    elif isinstance(expert, BarrierExpert):
        err = obs[: expert.n]
    else:  # scalar tracking: [e, x_d, x_d_dot]
        err = obs[:1]
    return float(np.linalg.norm(err))


def exact_settling_time(expert: Expert, observation: Any, **context: Any) -> float:
    """Exact continuous-time settling time of ``expert``'s unclipped closed loop from ``observation``.

    ``context``: ``reference`` and ``t0`` for the tracking expert (the env's
    ``reference`` and the episode's start time), ``rtol`` for all. See the module
    docstring for how each is computed; an expert class of another task provides its own
    ``exact_settling_time(observation, **context)`` method. The exponential baselines
    (:mod:`fts_gym.controllers.exponential`, ``alpha = 1``) never reach zero from a nonzero
    error: ``inf`` (0 from zero error).
    """
    if not expert.finite_time:
        obs = np.asarray(observation, dtype=np.float64)
        at_goal = _exponential_error(expert, obs) == 0.0
        return 0.0 if at_goal else math.inf
    if isinstance(expert, CanonicalFormExpert):
        return canonical_settling_time(expert, observation, **context)
    if isinstance(expert, LinearSystemExpert):
        return lti_settling_time(expert, observation, **context)
    if isinstance(expert, TrackingExpert):
        return tracking_settling_time(expert, observation, **context)
    if isinstance(expert, BarrierExpert):
        return barrier_settling_time(expert, observation, **context)
    own = getattr(expert, "exact_settling_time", None)  # an expert of a task defined outside the package
    if callable(own):
        return float(own(observation, **context))
    raise TypeError(f"exact_settling_time: no settling-time computation for {type(expert).__name__}")
