"""Linear time-invariant systems ``x' = A x + B u`` and their exact discretization."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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

    The matrix exponential is computed once, at construction. The step
    ``Ad x + Bd u`` is compiled once into straight-line Python (the entries of
    ``Ad`` and ``Bd`` as float constants, exact zeros left out), which serves
    both back ends: for Python floats it costs one function call instead of
    nested loops, and for arrays it is one ufunc per nonzero entry. A fixed
    summation order (rather than BLAS, which picks its order by problem size)
    makes a batch of states and a single state give bitwise-identical results.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    dt : float
        Control period in seconds.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, dt: float) -> None:
        self.Ad, self.Bd = zoh_discretize(A, B, dt)
        self._step = _compile_affine_map(self.Ad, self.Bd)

    def __getstate__(self) -> dict[str, Any]:
        # The compiled step is a function made by exec, which pickle cannot store; it is rebuilt on load.
        return {"Ad": self.Ad, "Bd": self.Bd}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.Ad, self.Bd = state["Ad"], state["Bd"]
        self._step = _compile_affine_map(self.Ad, self.Bd)

    def step(self, state: Sequence[Any], control: Sequence[Any]) -> list[Any]:
        """Return the components of ``Ad x + Bd u``.

        Parameters
        ----------
        state : sequence of float or ndarray, length n
        control : sequence of float or ndarray, length m
        """
        return self._step(state, control)


def _compile_affine_map(Ad: np.ndarray, Bd: np.ndarray) -> Any:
    """Build ``f(x, u) -> [sum_j Ad[i, j] x_j + sum_k Bd[i, k] u_k for i]`` as straight-line code.

    Terms with an exactly zero coefficient are dropped: they add ``0 * v``,
    which changes nothing for finite ``v``. ``repr`` of a float round-trips
    exactly, so the compiled constants are the matrix entries bit for bit.
    """
    n, m = Bd.shape
    rows = []
    for i in range(n):
        terms = [f"{float(Ad[i, j])!r} * x[{j}]" for j in range(n) if Ad[i, j] != 0.0]
        terms += [f"{float(Bd[i, k])!r} * u[{k}]" for k in range(m) if Bd[i, k] != 0.0]
        rows.append(" + ".join(terms) if terms else "0.0 * x[0]")
    source = "def affine_map(x, u):\n    return [" + ", ".join(rows) + "]\n"
    namespace: dict[str, Any] = {}
    exec(compile(source, "<fts_gym.systems.linear affine map>", "exec"), namespace)  # noqa: S102 - generated from floats only
    return namespace["affine_map"]
