r"""LQR: the exponentially stabilizing baseline beside the finite-time experts.

For the linear envs (LinearSystem, eq. ``sys 2``; NIntegrator, eq. ``lin-sys``) the
state feedback

.. math:: u = u_{eq} + K (x - x^d),

with :math:`K` the LQR gain and :math:`u_{eq}` the constant input that holds the goal
(:math:`A x^d + B u_{eq} = 0`), drives the error to zero exponentially, never in finite
time: the comparison with the paper's fractional-power laws (Theorems ``FTS Lin Sys``
and ``LT FTS``) under the same input bounds is what it is for.

Two gains:

* ``discrete=True`` (default): the Riccati equation of the env's exact
  zero-order-hold model :math:`x_{k+1} = A_d x_k + B_d u_k`
  (:func:`~fts_gym.systems.zoh_discretize`, the matrices the env steps with), solved
  by :func:`scipy.linalg.solve_discrete_are` (:func:`discrete_lqr_gain`): optimal for
  the sampled loop the benchmark runs;
* ``discrete=False``: the continuous-time gain (:func:`~fts_gym.controllers.lti.lqr_gain`,
  :func:`scipy.linalg.solve_continuous_are`), applied through the hold.

Weights are in physical units, ``Q = I`` and ``R = I`` by default; :func:`check_lqr_weights`
admits any symmetric :math:`Q \succeq 0` and :math:`R \succ 0` (the conditions of the LQR
problem; stabilizability and detectability are left to the Riccati solver). The tuned baseline
(``make_expert(env, law="exponential", gains="tuned")``) uses :math:`Q = \mathrm{diag}(q)`,
:math:`R = I` with the ``q_i`` that ``fts-gym tune-expert --env ENV --law exponential`` found
(:func:`fts_gym.tasks.experts.search_space`): scaling ``Q`` and ``R`` together leaves the gain
unchanged, so ``R = I`` loses nothing for one input. :meth:`Expert.predict`
saturates the input at ``action_scale`` like every policy; saturation can break the
stability of an open-loop unstable plant from far away (as for the finite-time experts).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from fts_gym.controllers.base import Expert, GainError, check_action_scale
from fts_gym.controllers.lti import lqr_gain
from fts_gym.core.validation import finite_array
from fts_gym.systems import zoh_discretize


def _matrix(owner: str, name: str, M: Any, shape: tuple[int, int]) -> np.ndarray:
    try:
        arr = np.array(M, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: {name} must be a matrix of numbers, got {M!r}") from None
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}: {name} must be a finite array of shape {shape}, got {M!r}")
    return arr


#: Relative tolerance of the symmetry and definiteness checks of :func:`check_lqr_weights`.
WEIGHT_RTOL = 1e-12


def check_lqr_weights(owner: str, Q: Any, R: Any, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    r"""``(Q, R)`` as float64 arrays, checked to be LQR weights: :math:`Q = Q^T \succeq 0`, :math:`R = R^T \succ 0`.

    Parameters
    ----------
    owner : str
        Named in the messages.
    Q : array_like, shape (n, n), or None
        State weight (None: identity).
    R : array_like, shape (m, m), or None
        Input weight (None: identity).
    n, m : int
        State and input dimensions.

    Returns
    -------
    Q, R : ndarray

    Raises
    ------
    ValueError
        A wrong shape or a non-finite entry (quoting the value).
    GainError
        ``Q`` not symmetric positive semidefinite or ``R`` not symmetric positive definite
        (quoting the value and its smallest eigenvalue).
    """
    Q_arr = np.eye(n) if Q is None else _matrix(owner, "Q", Q, (n, n))
    R_arr = np.eye(m) if R is None else _matrix(owner, "R", R, (m, m))
    for name, M, strict in (("Q", Q_arr, False), ("R", R_arr, True)):
        scale = max(1.0, float(np.max(np.abs(M))))
        if np.max(np.abs(M - M.T)) > WEIGHT_RTOL * scale:
            raise GainError(f"{owner}: {name} must be symmetric, got {M.tolist()!r}")
        low = float(np.linalg.eigvalsh(0.5 * (M + M.T))[0])
        if (low <= 0.0) if strict else (low < -WEIGHT_RTOL * scale):
            what = "positive definite" if strict else "positive semidefinite"
            raise GainError(
                f"{owner}: {name} must be {what}, got {M.tolist()!r} (smallest eigenvalue {low!r})"
            )
    return Q_arr, R_arr


def dlqr(Ad: Any, Bd: Any, Q: Any = None, R: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Discrete-time LQR design: gain, Riccati solution and closed-loop eigenvalues, as plain arrays.

    Minimizes :math:`\sum_k x_k^T Q x_k + u_k^T R u_k` subject to :math:`x_{k+1} = A_d x_k + B_d u_k`.
    ``S`` solves the discrete algebraic Riccati equation
    :math:`S = A_d^T S A_d - A_d^T S B_d (R + B_d^T S B_d)^{-1} B_d^T S A_d + Q`
    (:func:`scipy.linalg.solve_discrete_are`), :math:`K = -(R + B_d^T S B_d)^{-1} B_d^T S A_d`.
    Like python-control's ``dlqr``, it returns ``(K, S, E)``, but in this package's convention
    :math:`u_k = K x_k` (python-control's gain is :math:`-K`).

    Parameters
    ----------
    Ad : array_like, shape (n, n)
    Bd : array_like, shape (n, m)
    Q : array_like, shape (n, n), optional
        State weight, symmetric positive semidefinite (default identity).
    R : array_like, shape (m, m), optional
        Input weight, symmetric positive definite (default identity).

    Returns
    -------
    K : ndarray, shape (m, n)
    S : ndarray, shape (n, n)
        The stabilizing solution of the Riccati equation (the cost-to-go :math:`x^T S x`).
    E : ndarray, shape (n,)
        Eigenvalues of :math:`A_d + B_d K` (inside the unit circle).

    Raises
    ------
    GainError
        Weights that are not LQR weights (:func:`check_lqr_weights`), or no stabilizing Riccati solution.
    ValueError
        If a shape is wrong or an entry is not finite.
    """
    Ad = np.asarray(Ad, dtype=np.float64)
    if Ad.ndim != 2 or Ad.shape[0] != Ad.shape[1]:
        raise ValueError(f"dlqr: Ad must be square, got shape {Ad.shape}")
    n = Ad.shape[0]
    Bd = np.asarray(Bd, dtype=np.float64)
    if Bd.ndim != 2 or Bd.shape[0] != n:
        raise ValueError(f"dlqr: Bd must have shape ({n}, m), got shape {Bd.shape}")
    Q, R = check_lqr_weights("dlqr", Q, R, n, Bd.shape[1])
    try:
        S = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise GainError(
            f"dlqr: no stabilizing Riccati solution for Ad={Ad.tolist()}, Bd={Bd.tolist()}, "
            f"Q={Q.tolist()}, R={R.tolist()}: {exc}"
        ) from exc
    K = -np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
    return K, S, np.linalg.eigvals(Ad + Bd @ K)


def discrete_lqr_gain(Ad: Any, Bd: Any, Q: Any = None, R: Any = None) -> np.ndarray:
    r"""Discrete-time LQR gain in the convention :math:`u_k = K x_k` (the ``K`` of :func:`dlqr`).

    Parameters
    ----------
    Ad : array_like, shape (n, n)
    Bd : array_like, shape (n, m)
    Q : array_like, shape (n, n), optional
        State weight (default identity).
    R : array_like, shape (m, m), optional
        Input weight (default identity).

    Returns
    -------
    K : ndarray, shape (m, n)

    Raises
    ------
    GainError
        Bad weights, or no stabilizing Riccati solution.
    ValueError
        If a shape is wrong or an entry is not finite.
    """
    return dlqr(Ad, Bd, Q, R)[0]


class LQRExpert(Expert):
    r"""Exponentially stabilizing LQR state feedback :math:`u = u_{eq} + K (x - x^d)`.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    dt : float
        Control period of the hold (the env's ``dt``); used by ``discrete=True``.
    target : array_like, shape (n,), optional
        :math:`x^d` (default the origin); it must be an equilibrium under a constant input.
    observation : {"error", "state"}
        What the env observes: ``x - x^d`` (NIntegrator) or ``x`` (LinearSystem).
    Q, R : array_like, optional
        LQR weights in physical units (default identities).
    discrete : bool
        Riccati equation of the exact ZOH model (default) or the continuous one.
    action_scale : float or array_like, shape (m,)

    Raises
    ------
    GainError
        Weights that are not LQR weights (:func:`check_lqr_weights`), no stabilizing Riccati
        solution, or a target that no constant input holds.
    ValueError
        A wrong shape, a non-finite entry, a non-positive ``dt``, or an unknown ``observation``.
    """

    finite_time = False

    def __init__(
        self,
        A: Any,
        B: Any,
        dt: float,
        target: Any = None,
        observation: str = "error",
        Q: Any = None,
        R: Any = None,
        discrete: bool = True,
        action_scale: Any = 1.0,
    ) -> None:
        name = type(self).__name__
        A_arr = np.asarray(A, dtype=np.float64)
        if A_arr.ndim != 2 or A_arr.shape[0] != A_arr.shape[1] or not np.all(np.isfinite(A_arr)):
            raise ValueError(f"{name}: A must be a finite square matrix, got {A!r}")
        n = A_arr.shape[0]
        B_arr = np.asarray(B, dtype=np.float64)
        if B_arr.ndim != 2 or B_arr.shape[0] != n or not np.all(np.isfinite(B_arr)):
            raise ValueError(f"{name}: B must be a finite matrix with {n} rows, got {B!r}")
        m = B_arr.shape[1]
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (0.0 < float(dt) < np.inf):
            raise ValueError(f"{name}: dt must be a finite number > 0, got {dt!r}")
        if observation not in ("error", "state"):
            raise ValueError(f"{name}: observation must be 'error' or 'state', got {observation!r}")
        x_d = np.zeros(n) if target is None else finite_array(name, "target", target, (n,))
        self.A, self.B, self.dt, self.target = A_arr, B_arr, float(dt), x_d
        self.discrete, self.observation = bool(discrete), observation
        self.Q, self.R = check_lqr_weights(name, Q, R, n, m)
        if self.discrete:
            Ad, Bd = zoh_discretize(A_arr, B_arr, self.dt)
            self.K = discrete_lqr_gain(Ad, Bd, self.Q, self.R)
        else:
            self.K = lqr_gain(A_arr, B_arr, self.Q, self.R)
        rhs = -A_arr @ x_d
        u_eq, *_ = np.linalg.lstsq(B_arr, rhs, rcond=None)
        if np.linalg.norm(B_arr @ u_eq - rhs) > 1e-9 * max(1.0, float(np.linalg.norm(rhs))):
            raise GainError(
                f"{name}: no constant input holds target {x_d.tolist()} (A x_d is not in the range of B)"
            )
        self.u_eq = u_eq
        self.obs_dim = n
        self.action_scale = check_action_scale(name, action_scale, m)
        self._KT = self.K.T.copy()

    def gains(self) -> dict[str, Any]:
        """The design (weights ``Q``, ``R``, ``discrete``) and the resulting gain ``K``."""
        return {"Q": self.Q.tolist(), "R": self.R.tolist(), "discrete": self.discrete, "K": self.K.tolist()}

    def _physical_action(self, obs: np.ndarray) -> np.ndarray:
        error = obs if self.observation == "error" else obs - self.target
        return self.u_eq + error @ self._KT
