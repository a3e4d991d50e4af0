"""LQR: the exponentially stabilizing baseline beside the finite-time experts (issue 13 item 3)."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from fts_gym.controllers.base import GainError


def discrete_lqr_gain(Ad: Any, Bd: Any, Q: Any = None, R: Any = None) -> np.ndarray:
    r"""Discrete-time LQR gain in the convention :math:`u_k = K x_k`.

    ``S`` solves the discrete algebraic Riccati equation
    :math:`S = A_d^T S A_d - A_d^T S B_d (R + B_d^T S B_d)^{-1} B_d^T S A_d + Q`
    (:func:`scipy.linalg.solve_discrete_are`) and :math:`K = -(R + B_d^T S B_d)^{-1} B_d^T S A_d`.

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
        If the Riccati equation has no stabilizing solution.
    """
    Ad = np.asarray(Ad, dtype=np.float64)
    Bd = np.asarray(Bd, dtype=np.float64)
    n, m = Bd.shape
    Q = np.eye(n) if Q is None else np.asarray(Q, dtype=np.float64)
    R = np.eye(m) if R is None else np.asarray(R, dtype=np.float64)
    try:
        S = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise GainError(f"discrete_lqr_gain: no stabilizing Riccati solution for Ad={Ad.tolist()}: {exc}") from exc
    return -np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
