r"""Minimum-time bracket for UnicycleTracking (non-holonomic, moving reference).

Lower bound
-----------
With :math:`|u| \le V`, :math:`|\omega| \le W` (``action_scale``) the position moves along
:math:`\dot r = u (\cos\theta, \sin\theta)` and the heading turns at most :math:`W` per
second; the zero-order-hold arcs are such motions, so continuous-time bounds apply to
the samples. For a unit direction ``d`` at angle :math:`\varphi`, let :math:`\delta_0 \in
[0, \pi/2]` be the angle between :math:`\theta_0` and the nearer of :math:`\varphi,
\varphi + \pi` (the vehicle may reverse). The heading needs :math:`\delta_0 / W` to align,
so :math:`d^T (r(t) - r_0) \le V \int_0^t \cos(\max(0, \delta_0 - W s))\,ds =: B_d(t)`
(:math:`d^T\dot r = u\cos(\theta - \varphi) \le V\cos\delta(s)` with
:math:`\delta(s) \ge \max(0, \delta_0 - W s)`, the heading turning at most :math:`W`).
Being in the tolerance at sample ``k`` (time :math:`t_k`) needs
:math:`d^T(r_g(t_k) - r_0) - \varepsilon \le B_d(t_k)` for **every** unit ``d`` (the disc's
nearest point along ``d``); each ``d`` is a necessary condition, so checking any finite set of
them is still certified. :func:`heading_reach_bound` checks ``d`` along
:math:`r_g(t_k) - r_0` and :data:`LOWER_BOUND_DIRECTIONS` evenly spaced directions: a direction
a little off the target that needs more turning can rule a sample out where the target's own
direction does not (default env, seeds 0..99: one more step on 33 starts). ``lower`` is one
sample after the last ``k`` of the horizon where this fails (reach and stay needs it at every
later sample).

Upper bound
-----------
Direct shooting: for a candidate step ``N`` the normalized actions of the first
``N + hold`` steps (``hold`` = 20) minimize :math:`\sum_{k \ge N} \max(0, \|e_k\|^2 - \rho^2)^2`
(:math:`\rho = 0.8\,\varepsilon`) with L-BFGS-B in the box ``[-1, 1]``; the gradient is
exact, by the adjoint of the exact arc step (eq. ``uni-sys`` integrated with held
inputs, :func:`~fts_gym.systems.unicycle_step`). The search starts from the
paper's tracking expert (its closed-loop actions, replayed, give the first upper
bound and the first guess, followed by ``restarts`` seeded uniform random guesses
while none succeeds; after the optimized steps its feedback, run on the replayed
state and stored open loop, holds the tolerance, helped by a small penalty on the
final heading's mismatch with the reference's direction) and bisects ``N`` between the lower bound and the best
replayed time. Every candidate is replayed in the env; ``upper`` is the best replayed
settling time, so it is achieved, and the gap is reported.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.optimize

from fts_gym.optimal.common import MinimumTime, replay
from fts_gym.systems import SCALAR


def _reference(env: Any, steps: int) -> np.ndarray:
    """``r_g(t_k)`` for ``k = 0..steps`` from the env's own table, shape (steps + 1, 2)."""
    return np.array([env._reference_at(k, SCALAR)[:2] for k in range(steps + 1)])


#: Evenly spaced directions ``d`` checked by :func:`heading_reach_bound` besides the target's own.
LOWER_BOUND_DIRECTIONS = 360


def _reach(delta: np.ndarray, times: np.ndarray, V: float, W: float) -> np.ndarray:
    r""":math:`B_d(t) = V\int_0^t \cos(\max(0, \delta_0 - W s))\,ds` (broadcast over ``delta`` and ``times``)."""
    t1 = np.minimum(times, delta / W)
    return V * ((np.sin(delta) - np.sin(delta - W * t1)) / W + (times - t1))


def _turn(theta0: float, phi: np.ndarray) -> np.ndarray:
    """Angle in [0, pi/2] from ``theta0`` to the nearer of ``phi`` and ``phi + pi``."""
    return np.abs((theta0 - phi + 0.5 * math.pi) % math.pi - 0.5 * math.pi)


def heading_reach_bound(
    r0: np.ndarray,
    theta0: float,
    targets: np.ndarray,
    times: np.ndarray,
    V: float,
    W: float,
    tol: float,
    directions: int = LOWER_BOUND_DIRECTIONS,
) -> np.ndarray:
    """Whether each target may be within ``tol`` at its time (the necessary conditions above).

    ``d`` along each target's direction and ``directions`` evenly spaced unit vectors (0: only the former).
    """
    w = targets - r0
    dist = np.linalg.norm(w, axis=1)
    phi = np.arctan2(w[:, 1], w[:, 0])
    ok = dist - tol <= _reach(_turn(theta0, phi), times, V, W)
    if directions:
        psi = np.linspace(-math.pi, math.pi, directions, endpoint=False)
        along = w @ np.stack([np.cos(psi), np.sin(psi)])  # d(psi)^T (r_g(t_k) - r0), shape (K, directions)
        ok &= np.all(along - tol <= _reach(_turn(theta0, psi)[None, :], times[:, None], V, W), axis=1)
    return ok


def lower_bound_steps(
    x0: np.ndarray,
    ref: np.ndarray,
    dt: float,
    V: float,
    W: float,
    tol: float,
    directions: int = LOWER_BOUND_DIRECTIONS,
) -> int:
    """One step after the last sample ``k`` of ``ref`` (``r_g(t_k)``) that :func:`heading_reach_bound` rules out."""
    ok = heading_reach_bound(x0[:2], float(x0[2]), ref, np.arange(len(ref)) * dt, V, W, tol, directions)
    failing = np.flatnonzero(~ok)
    return 0 if failing.size == 0 else int(failing[-1] + 1)


def _rollout(
    s0: np.ndarray, a: np.ndarray, V: float, W: float, dt: float
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """States ``(x, y, theta)`` of the arc step for actions ``a`` (K, 2), and what the adjoint needs."""
    K = len(a)
    u, w = V * a[:, 0], W * a[:, 1]
    h = 0.5 * dt * w
    small = np.abs(h) < 1e-4
    sinc = np.where(small, 1.0 - h * h / 6.0, np.sin(h) / np.where(small, 1.0, h))
    dsinc = np.where(small, -h / 3.0 + h**3 / 30.0, (h * np.cos(h) - np.sin(h)) / np.where(small, 1.0, h * h))
    chord = u * dt * sinc
    s = np.empty((K + 1, 3))
    s[0] = s0
    theta = s0[2] + np.concatenate([[0.0], np.cumsum(2.0 * h)])
    mid = theta[:-1] + h
    c, sn = np.cos(mid), np.sin(mid)
    s[1:, 0] = s0[0] + np.cumsum(chord * c)
    s[1:, 1] = s0[1] + np.cumsum(chord * sn)
    s[:, 2] = theta
    return s, {"chord": chord, "c": c, "s": sn, "sinc": sinc, "dsinc": dsinc, "u": u}


def _objective(
    a_flat: np.ndarray,
    s0: np.ndarray,
    ref: np.ndarray,
    N: int,
    rho: float,
    V: float,
    W: float,
    dt: float,
    heading_end: float | None = None,
    heading_weight: float = 1e-4,
) -> tuple[float, np.ndarray]:
    """``J`` and its exact gradient by the adjoint of the arc step.

    With ``heading_end`` (the reference velocity's angle at the last sample),
    ``heading_weight * (1 - cos(theta_E - heading_end))`` is added, so that the
    expert taking over after the window finds the vehicle driving forward along the reference.
    """
    a = a_flat.reshape(-1, 2)
    s, q = _rollout(s0, a, V, W, dt)
    e = s[:, :2] - ref
    excess = np.maximum(0.0, np.einsum("ij,ij->i", e, e) - rho * rho)
    excess[:N] = 0.0
    J = float(np.sum(excess**2))
    grad_pos = (4.0 * excess)[:, None] * e  # dJ/d(x, y) at each sample
    # Positions are cumulative sums of the chords, so the adjoint of (x, y) is a suffix sum;
    # theta_k = theta_0 + sum_{j<k} 2 h_j, and the chord of step j depends on theta_j + h_j.
    lam = np.cumsum(grad_pos[::-1], axis=0)[::-1]  # lam[k] = sum_{i >= k} dJ/dpos_i
    lam_next = lam[1:]  # adjoint of the position after step j
    chord, c, sn = q["chord"], q["c"], q["s"]
    d_mid = lam_next[:, 0] * (-chord * sn) + lam_next[:, 1] * (chord * c)  # dJ/d(mid angle of step j)
    # mid_j = theta_j + h_j, theta_j = theta_0 + sum_{i<j} 2 h_i: dJ/dh_i gets d_mid_i + 2 sum_{j>i} d_mid_j
    later = np.concatenate([np.cumsum(d_mid[::-1])[::-1][1:], [0.0]])
    d_chord = lam_next[:, 0] * c + lam_next[:, 1] * sn
    dh = d_mid + 2.0 * later + d_chord * q["u"] * dt * q["dsinc"]
    if heading_end is not None:  # theta_E = theta_0 + sum_j 2 h_j
        mismatch = s[-1, 2] - heading_end
        J += heading_weight * (1.0 - math.cos(mismatch))
        dh = dh + 2.0 * heading_weight * math.sin(mismatch)
    du = d_chord * dt * q["sinc"]
    grad = np.column_stack([du * V, dh * 0.5 * dt * W])
    return J, grad.ravel()


def _closed_loop(env: Any, expert: Any, x0: np.ndarray, planned: np.ndarray, steps: int) -> np.ndarray:
    """``planned`` followed by the expert's closed-loop actions up to ``steps``, stepped on the env's transition."""
    state = env._augment(x0[None, :])[0].tolist()
    out = []
    for k in range(steps):
        if k < len(planned):
            a = planned[k]
        else:
            a = np.asarray(expert.predict(np.array(env._measure(state, k, SCALAR)[0]))[0], dtype=np.float64)
        out.append(a)
        state = env._transition(state, k, a.tolist(), SCALAR)[0]
    return np.array(out)


def unicycle_bracket(
    env: Any,
    x0: np.ndarray,
    horizon_steps: int,
    expert: Any,
    max_iter: int = 300,
    hold: int = 20,
    restarts: int = 3,
) -> MinimumTime:
    """Bracket for UnicycleTracking from ``x0 = (x, y, theta)`` (see the module docstring).

    ``expert`` is the paper's tracking expert for ``env``: its closed loop is the shooting's first guess.
    """
    V, W = (float(v) for v in env.action_scale)
    dt, tol = float(env.dt), float(env.goal_tolerance)
    K = horizon_steps
    ref = _reference(env, K)
    n_low = lower_bound_steps(x0, ref, dt, V, W, tol)

    best = _closed_loop(env, expert, x0, np.zeros((0, 2)), K)
    settled = replay(env, x0, best).settling_index(tol)
    best_n = K + 1 if settled is None else settled
    expert_n = best_n
    lo, hi, shots = n_low - 1, best_n, 0
    while hi - lo > 1:
        N = (lo + hi) // 2
        E = min(N + hold, K)  # optimized steps; the expert's feedback holds afterwards
        vx, vy = env._reference_at(E, SCALAR)[2:4]
        rng = np.random.default_rng(N)  # deterministic restarts
        starts = [best[:E]] + [rng.uniform(-1.0, 1.0, (E, 2)) for _ in range(restarts)]
        got = None
        for guess in starts:
            res = scipy.optimize.minimize(
                _objective,
                guess.ravel(),
                args=(x0, ref[: E + 1], N, 0.8 * tol, V, W, dt, math.atan2(vy, vx)),
                jac=True,
                method="L-BFGS-B",
                bounds=[(-1.0, 1.0)] * (2 * E),
                options={"maxiter": max_iter},
            )
            shots += 1
            candidate = _closed_loop(env, expert, x0, np.clip(res.x.reshape(E, 2), -1.0, 1.0), K)
            got = replay(env, x0, candidate).settling_index(tol)
            if got is not None and got < best_n:
                best, best_n = candidate, got
            if got is not None and got <= N:
                break
        if got is not None and got <= N:
            hi = got
        else:
            lo = N
    upper = math.inf if best_n > K else best_n * dt
    return MinimumTime(
        lower=n_low * dt,
        upper=upper,
        actions=best,
        dt=dt,
        method="unicycle: heading/speed lower bound, direct shooting (L-BFGS-B, adjoint gradient) upper",
        diagnostics={"shots": shots, "expert_steps": expert_n},
    )
