r"""Finite-time stabilization of a multi-input LTI system with invertible ``B`` (Theorem ``FTS Lin Sys``).

Plant eq. ``sys 2``, :math:`\dot x = A x + B u` with square, full-rank ``B``; control law (eqs. ``u-FTS``, ``x-a``)

.. math:: u = K_1 x - B^{-1} x \|x\|^{\alpha-1},

where :math:`A + B K_1` is Hurwitz. By default :math:`K_1` is the LQR gain
(:func:`lqr_gain`, ``Q = I``, ``R = I``; convention :math:`u = K_1 x`, so
:math:`K_1 = -K_{lqr}`).

Settling-time bound
-------------------
The proof takes :math:`P \succ 0` with :math:`(A+BK_1)^T P + P (A+BK_1) = -Q`
(here ``Q = I``, :func:`lyapunov_matrix`), :math:`V = x^T P x`, and shows
:math:`\dot V \le -2 x^T P x_\alpha \le -c V^\beta` with
:math:`c = 2\lambda_{min}(P)/\lambda_{max}(P)^\beta`, :math:`\beta = (1+\alpha)/2`;
Theorem ``FTS Bhat`` then gives :math:`T \le V_0^{1-\beta}/(c(1-\beta))`
(:meth:`LinearSystemExpert.settling_time_bound`). The proof drops
:math:`-x^T Q x`, so the bound ignores the linear part's help. Example: with
:math:`A = 0, B = I, K_1 = -\lambda I`, :math:`P = I/(2\lambda)` and the bound is
:math:`r_0^{1-\alpha}/(1-\alpha)` while the true time is
:math:`\ln(1+\lambda r_0^{1-\alpha})/((1-\alpha)\lambda)`.

Singular point: :math:`x = 0` gives :math:`u = 0` (continuous extension of
:math:`x\|x\|^{\alpha-1}`, see :func:`~fts_gym.controllers.base.vector_power`).

Sampled-data caveats: the term :math:`-B^{-1}x\|x\|^{\alpha-1}` has infinite gain
at 0, so the held input makes the state chatter around the origin instead of
stopping (default env and gains: residual error <= 7.2e-4). With ``A = 0, B = I,
K1 = -lambda I`` the tolerance is reached within two periods of the closed-form
time at ``dt = 0.05`` (measured about one period early) and within 0.1 % at ``dt = 0.001``. Saturation breaks the
theorem: from ``start_spread = 30`` (input bound 10) 129 of 300 starts diverge on
the default saddle plant although the bound is finite for all.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize

from fts_gym.controllers.base import (
    Expert,
    GainError,
    bhat_settling_time,
    check_action_scale,
    check_alpha,
    row_exponent,
    scale_down,
    scale_up,
    vector_power,
    wide_rows,
)
from fts_gym.core.validation import real_array


def _square(owner: str, name: str, M: Any, n: int | None = None) -> np.ndarray:
    """``M`` as a finite real square matrix (of size ``n``), by :func:`fts_gym.core.validation.real_array`."""
    arr = real_array(owner, name, M)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or (n is not None and arr.shape[0] != n):
        want = f"({n}, {n})" if n is not None else "square"
        raise ValueError(f"{owner}: {name} must have shape {want}, got shape {arr.shape}: {M!r}")
    return arr


def lqr_gain(A: Any, B: Any, Q: Any = None, R: Any = None) -> np.ndarray:
    r"""Continuous-time LQR gain in the convention :math:`u = K_1 x` (so :math:`K_1 = -R^{-1}B^T S`).

    ``S`` solves the algebraic Riccati equation :math:`A^T S + S A - S B R^{-1} B^T S + Q = 0`
    (:func:`scipy.linalg.solve_continuous_are`).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    Q : array_like, shape (n, n), optional
        State weight (default identity).
    R : array_like, shape (m, m), optional
        Input weight (default identity).

    Returns
    -------
    K1 : ndarray, shape (m, n)

    Raises
    ------
    GainError
        If the Riccati equation has no stabilizing solution (e.g. ``(A, B)`` not stabilizable).
    """
    A = _square("lqr_gain", "A", A)
    B = real_array("lqr_gain", "B", B)
    n = A.shape[0]
    if B.ndim != 2 or B.shape[0] != n:
        raise ValueError(f"lqr_gain: B must have shape ({n}, m), got shape {B.shape}")
    m = B.shape[1]
    Q = np.eye(n) if Q is None else _square("lqr_gain", "Q", Q, n)
    R = np.eye(m) if R is None else _square("lqr_gain", "R", R, m)
    try:
        S = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise GainError(
            f"lqr_gain: no stabilizing Riccati solution for A={A.tolist()}, B={B.tolist()}: {exc}"
        ) from exc
    return -np.linalg.solve(R, B.T @ S)


def lyapunov_matrix(A_cl: Any, Q: Any = None) -> np.ndarray:
    r"""``P`` with :math:`A_{cl}^T P + P A_{cl} = -Q` (default ``Q = I``) for a Hurwitz :math:`A_{cl}`."""
    A_cl = _square("lyapunov_matrix", "A_cl", A_cl)
    n = A_cl.shape[0]
    Q = np.eye(n) if Q is None else _square("lyapunov_matrix", "Q", Q, n)
    P = scipy.linalg.solve_continuous_lyapunov(A_cl.T, -Q)
    return 0.5 * (P + P.T)


class LinearSystemExpert(Expert):
    r"""Theorem ``FTS Lin Sys``: :math:`u = K_1 x - B^{-1} x\|x\|^{\alpha-1}` (eqs. ``u-FTS``, ``x-a``).

    Parameters
    ----------
    A, B : array_like, shape (n, n)
        Plant; ``B`` must be invertible.
    K1 : array_like, shape (n, n), optional
        Linear gain with :math:`A + B K_1` Hurwitz; default :func:`lqr_gain` ``(A, B)``.
    alpha : float
        :math:`0 < \alpha < 1`.
    action_scale : float or array_like, shape (n,)
    Q : array_like, shape (n, n), optional
        Right-hand side of the Lyapunov equation for the settling-time bound (default ``I``).

    Raises
    ------
    GainError
        If :math:`A + B K_1` is not Hurwitz, or ``alpha`` is outside (0, 1).
    ValueError
        If ``B`` is singular or a shape is wrong.

    Observation: the state ``x``, shape ``(n,)`` (the LinearSystem env's).
    """

    def __init__(
        self, A: Any, B: Any, K1: Any = None, alpha: float = 0.5, action_scale: Any = 1.0, Q: Any = None
    ) -> None:
        name = type(self).__name__
        A = _square(name, "A", A)
        n = A.shape[0]
        B = _square(name, "B", B, n)
        if np.linalg.matrix_rank(B) < n:
            raise ValueError(f"{name}: Theorem FTS Lin Sys needs B invertible, got singular B={B.tolist()}")
        K1 = lqr_gain(A, B) if K1 is None else _square(name, "K1", K1, n)
        A_cl = A + B @ K1
        eig = np.linalg.eigvals(A_cl)
        if not np.all(eig.real < 0.0):
            raise GainError(
                f"{name}: A + B K1 must be Hurwitz; its eigenvalues are {np.round(eig, 6).tolist()} for K1={K1.tolist()}"
            )
        self.A, self.B, self.K1 = A, B, K1
        self.alpha = check_alpha(name, alpha)
        self.beta = 0.5 * (1.0 + self.alpha)
        self.obs_dim = n
        self.action_scale = check_action_scale(name, action_scale, n)
        self.K2 = -np.linalg.inv(B)  # K2 = -B^{-1}
        self.P = lyapunov_matrix(A_cl, Q)
        eig_P = np.linalg.eigvalsh(self.P)
        self.c = 2.0 * eig_P[0] / eig_P[-1] ** self.beta
        self._K1T = K1.T.copy()
        self._K2T = self.K2.T.copy()

    def gains(self) -> dict[str, Any]:
        return {"K1": self.K1.tolist(), "alpha": self.alpha}

    def _physical_action(self, obs: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            x_alpha = vector_power(obs, self.alpha)[0]  # eq. x-a
            u = obs @ self._K1T + x_alpha @ self._K2T  # eq. u-FTS
        wide = wide_rows(obs, u)
        if wide.any():
            u[wide] = self._scaled_action(obs[wide])
        return u

    def _scaled_action(self, obs: np.ndarray) -> np.ndarray:
        r"""Eq. ``u-FTS`` for huge states: :math:`u = s\,(K_1	ilde x - B^{-1}\hat x\,\|	ilde x\|^lpha s^{lpha-1})`, :math:`x = s	ilde x`.

        ``s`` is a power of two per row (:func:`~fts_gym.controllers.base.row_exponent`), so
        the linear part is exact; only the product with ``s`` may overflow, to ``+-inf``.
        """
        E = row_exponent(obs)
        x = scale_down(obs, E)
        x_alpha = vector_power(x, self.alpha)[0] * np.exp2(E * (self.alpha - 1.0))[:, None]
        return scale_up(x @ self._K1T + x_alpha @ self._K2T, E)

    def lyapunov(self, observation: Any) -> float | np.ndarray:
        """:math:`V = x^T P x` of the proof."""
        obs, single = self._as_batch(observation)
        V = np.einsum("ij,jk,ik->i", obs, self.P, obs)
        return float(V[0]) if single else V

    def settling_time_bound(self, observation: Any) -> float | None | np.ndarray:
        r""":math:`T \le V_0^{1-\beta}/(c(1-\beta))`, :math:`c = 2\lambda_{min}(P)/\lambda_{max}(P)^\beta` (proof of Theorem ``FTS Lin Sys``)."""
        obs, single = self._as_batch(observation)
        V0 = np.einsum("ij,jk,ik->i", obs, self.P, obs)
        return self._bounds_out(bhat_settling_time(V0, self.c, self.beta), single)


def ultimate_bound(expert: Any, d_norm: float) -> float:
    r"""The Lyapunov ultimate bound of Theorem ``FTS Lin Sys``'s law under a disturbance ``||d|| <= d_norm``.

    With :math:`A_{cl} = A + B K_1`, the expert's :math:`P` and :math:`Q = -(A_{cl}^T P + P A_{cl})`,
    :math:`V = x^T P x` obeys :math:`\dot V \le -\|x\|\,(\lambda_{min}(Q)\|x\| +
    2\lambda_{min}(P)\|x\|^\alpha - 2\|P B\|\,\|d\|)`, negative outside the ball of the root
    :math:`r^*` of the bracket; the smallest level set of ``V`` holding that ball bounds the error
    ultimately: :math:`\|x\| \le r^* \sqrt{\lambda_{max}(P)/\lambda_{min}(P)}`. Conservative.
    """

    if d_norm == 0.0:
        return 0.0
    A_cl = expert.A + expert.B @ expert.K1
    P = expert.P
    q_min = float(np.linalg.eigvalsh(-(A_cl.T @ P + P @ A_cl))[0])
    p_eig = np.linalg.eigvalsh(P)
    drive = 2.0 * float(np.linalg.norm(P @ expert.B, 2)) * d_norm

    def gap(r: float) -> float:
        return q_min * r + 2.0 * float(p_eig[0]) * r**expert.alpha - drive

    high = 1.0
    while gap(high) < 0.0:
        high *= 2.0
    root = scipy.optimize.brentq(gap, 0.0, high, xtol=1e-14, rtol=1e-12)
    return float(root * math.sqrt(p_eig[-1] / p_eig[0]))
