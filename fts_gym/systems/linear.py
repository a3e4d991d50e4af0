"""Linear time-invariant systems ``x' = A x + B u`` and their exact discretization."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg

from fts_gym.core.validation import MAGNITUDE_LIMIT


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
    coefficients = np.asarray(a, dtype=np.float64)
    n = coefficients.shape[0]
    A = np.eye(n, k=1)
    A[-1, :] = coefficients
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    return A, B


class LinearZOH:
    """Exact sampled-data step of a linear system, batch-aware.

    The matrix exponential is computed once, at construction, and each row of
    ``[Ad Bd]`` is kept as its nonzero coefficients with the index of the
    state or input component each multiplies. The step evaluates every row as
    ``c_1 v_1 + c_2 v_2 + ...``, left to right, which serves both back ends: for
    Python floats it is plain float arithmetic, for arrays one ufunc per
    nonzero entry. A fixed summation order (rather than BLAS, which picks its
    order by problem size) makes a batch of states and a single state give
    bitwise-identical results. Exact zeros are left out: they add ``0 * v``,
    which changes nothing for finite ``v``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    dt : float
        Control period in seconds.
    owner : str
        Named in the error message (the env that builds the step).

    Raises
    ------
    ValueError
        If ``Ad = e^{A dt}`` or ``Bd`` has an entry that is not finite or exceeds
        :data:`~fts_gym.core.validation.MAGNITUDE_LIMIT` (the plant grows too much
        within one period to be stepped in float64).
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, dt: float, owner: str = "LinearZOH") -> None:
        with np.errstate(all="ignore"):
            try:
                self.Ad, self.Bd = zoh_discretize(A, B, dt)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError):
                n, m = np.shape(B)
                self.Ad, self.Bd = np.full((n, n), np.nan), np.full((n, m), np.nan)
        for label, matrix in (("e^(A dt)", self.Ad), ("the input integral Bd", self.Bd)):
            finite = bool(np.all(np.isfinite(matrix)))
            largest = float(np.max(np.abs(matrix))) if finite and matrix.size else 0.0
            if not finite or largest > MAGNITUDE_LIMIT:
                raise ValueError(
                    f"{owner}: A and dt={dt!r} give a one-period step {label} with "
                    f"{'non-finite entries' if not finite else f'entries up to {largest:.3g}'} "
                    f"(at most {MAGNITUDE_LIMIT:g} allowed); use a smaller dt or a slower A"
                )
        self._rows = _affine_rows(self.Ad, self.Bd)

    def step(self, state: Sequence[Any], control: Sequence[Any]) -> list[Any]:
        """Return the components of ``Ad x + Bd u``.

        Parameters
        ----------
        state : sequence of float or ndarray, length n
        control : sequence of float or ndarray, length m
        """
        values = [*state, *control]
        out = []
        for c0, j0, rest in self._rows:
            total = c0 * values[j0]  # a fresh value: each += runs in place on arrays
            for c, j in rest:
                total += c * values[j]
            out.append(total)
        return out


def _affine_rows(Ad: np.ndarray, Bd: np.ndarray) -> list[tuple[float, int, list[tuple[float, int]]]]:
    """Each row of ``[Ad Bd]`` as ``(first coefficient, its index, [(coefficient, index), ...])``.

    Indices run over ``x`` then ``u`` (``u_k`` is ``n + k``); only nonzero
    coefficients are kept, in column order. An all-zero row keeps ``0 * x_0``
    (so it still has the shape and type of a component).
    """
    augmented = np.hstack([Ad, Bd])
    rows = []
    for row in augmented:
        nonzero = np.flatnonzero(row).tolist()
        terms = list(zip(row[nonzero].tolist(), nonzero)) or [(0.0, 0)]
        rows.append((terms[0][0], terms[0][1], terms[1:]))
    return rows
