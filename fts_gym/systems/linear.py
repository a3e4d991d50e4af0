"""Linear time-invariant systems ``x' = A x + B u`` and their exact discretization."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import scipy.linalg


def zoh_discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Exact zero-order-hold discretization of ``x' = A x + B u``.

    The exponential of the augmented matrix gives both blocks at once:

    .. math::
        \exp\left(\begin{bmatrix} A & B \\ 0 & 0 \end{bmatrix} dt\right)
        = \begin{bmatrix} A_d & B_d \\ 0 & I \end{bmatrix},\quad
        A_d = e^{A dt},\ B_d = \int_0^{dt} e^{A s} ds\, B.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    dt : float
        Control period in seconds.

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, m)
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    n, m = B.shape
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = A
    augmented[:n, n:] = B
    transition = scipy.linalg.expm(augmented * dt)
    return transition[:n, :n].copy(), transition[:n, n:].copy()


def canonical_form(a: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Controllable canonical form of paper eq. ``lin-sys``.

    Parameters
    ----------
    a : sequence of float, length n
        Last-row coefficients ``a_1 .. a_n``.

    Returns
    -------
    A : ndarray, shape (n, n)
        Ones on the superdiagonal, ``a`` in the last row.
    B : ndarray, shape (n, 1)
        The last unit vector.
    """
    a = np.asarray(a, dtype=np.float64)
    n = a.shape[0]
    A = np.eye(n, k=1)
    A[-1, :] = a
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    return A, B


class LinearZOH:
    """Exact sampled-data step of a linear system, batch-aware.

    The matrix exponential is computed once, at construction. The step is the
    matrix-vector product written as a fixed-order sum over columns, so that a
    batch of states and a single state give bitwise-identical results (BLAS
    kernels choose their summation order by problem size).

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    dt : float
        Control period in seconds.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, dt: float) -> None:
        self.Ad, self.Bd = zoh_discretize(A, B, dt)
        # Python floats: the scalar back end multiplies floats, the array back end
        # multiplies a float by an array; both are the same IEEE operation.
        self._ad_rows = tuple(tuple(float(v) for v in row) for row in self.Ad)
        self._bd_rows = tuple(tuple(float(v) for v in row) for row in self.Bd)

    def step(self, state: Sequence[Any], control: Sequence[Any]) -> list[Any]:
        """Return the components of ``Ad x + Bd u``.

        Parameters
        ----------
        state : sequence of float or ndarray, length n
        control : sequence of float or ndarray, length m
        """
        out = []
        for ad_row, bd_row in zip(self._ad_rows, self._bd_rows):
            acc = ad_row[0] * state[0]
            for coeff, xj in zip(ad_row[1:], state[1:]):
                acc = acc + coeff * xj
            for coeff, uk in zip(bd_row, control):
                acc = acc + coeff * uk
            out.append(acc)
        return out
