"""One LP call for the brackets: HiGHS through ``highspy`` when it is installed, else :func:`scipy.optimize.linprog`.

Both run the same HiGHS dual simplex with the same options (presolve off, feasibility
tolerances 1e-9). ``highspy`` (the ``optimal`` extra; cvxpy installs it too) skips
scipy's per-call option checking, which took about 60 % of the time of these small
dense LPs (measured on NIntegrator: 8.3 ms per call through ``linprog``, 3 ms of it in HiGHS).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.optimize

OPTIMAL, INFEASIBLE, OTHER = 0, 2, 4
_OPTIONS = {"presolve": False, "primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9}


_SOLVER: list[Any] = []  # one reused highspy.Highs (passModel replaces its model on every call)


def _highspy() -> Any:
    try:
        import highspy
    except ImportError:  # optional: fall back to scipy
        return None
    return highspy


def _solver(hs: Any) -> Any:
    """The shared ``Highs`` instance; its C++ banner is kept off this process's stdout."""
    if not _SOLVER:
        import os
        import sys

        sys.stdout.flush()
        saved = os.dup(1)
        try:
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 1)
                h = hs.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        h.setOptionValue("output_flag", False)
        for key, value in _OPTIONS.items():
            h.setOptionValue(key, "off" if value is False else value)
        _SOLVER.append(h)
    return _SOLVER[0]


def solve_lp(
    c: np.ndarray,
    a_ub: np.ndarray | None,
    b_ub: np.ndarray | None,
    a_eq: np.ndarray | None,
    b_eq: np.ndarray | None,
    lower: np.ndarray,
    upper: np.ndarray,
    backend: str = "auto",
) -> tuple[int, np.ndarray | None]:
    """Minimize ``c @ x`` s.t. ``a_ub x <= b_ub``, ``a_eq x = b_eq``, ``lower <= x <= upper``.

    Parameters
    ----------
    backend : {"auto", "highspy", "scipy"}
        ``auto`` uses ``highspy`` when importable.

    Returns
    -------
    status : int
        ``OPTIMAL`` (0), ``INFEASIBLE`` (2) or ``OTHER`` (4), as :func:`scipy.optimize.linprog` numbers them.
    x : ndarray or None
        The solution when ``status == OPTIMAL``.
    """
    if backend not in ("auto", "highspy", "scipy"):
        raise ValueError(f"solve_lp: backend must be 'auto', 'highspy' or 'scipy', got {backend!r}")
    hs = None if backend == "scipy" else _highspy()
    if hs is None:
        if backend == "highspy":
            raise ImportError("solve_lp: backend='highspy' needs the highspy package (pip install highspy)")
        bounds = [(float(lo), float(hi)) for lo, hi in zip(lower, upper)]
        res = scipy.optimize.linprog(  # type: ignore[call-overload]  # the stubs reject ndarray | None
            c, a_ub, b_ub, a_eq, b_eq, bounds=bounds, method="highs", options=_OPTIONS
        )
        if res.status == 0:
            return OPTIMAL, np.asarray(res.x)
        return (INFEASIBLE if res.status == 2 else OTHER), None
    return _solve_highspy(hs, c, a_ub, b_ub, a_eq, b_eq, lower, upper)


def _solve_highspy(
    hs: Any,
    c: np.ndarray,
    a_ub: np.ndarray | None,
    b_ub: np.ndarray | None,
    a_eq: np.ndarray | None,
    b_eq: np.ndarray | None,
    lower: np.ndarray,
    upper: np.ndarray,
) -> tuple[int, np.ndarray | None]:
    n = len(c)
    blocks, lo, hi = [], [], []
    if a_ub is not None and b_ub is not None:
        blocks.append(a_ub)
        lo.append(np.full(len(b_ub), -np.inf))
        hi.append(b_ub)
    if a_eq is not None and b_eq is not None:
        blocks.append(a_eq)
        lo.append(b_eq)
        hi.append(b_eq)
    A = np.vstack(blocks) if blocks else np.zeros((0, n))
    h = _solver(hs)
    lp = hs.HighsLp()
    lp.num_col_, lp.num_row_ = n, A.shape[0]
    lp.col_cost_ = np.asarray(c, dtype=np.float64)
    lp.col_lower_ = np.asarray(lower, dtype=np.float64)
    lp.col_upper_ = np.asarray(upper, dtype=np.float64)
    lp.row_lower_ = np.concatenate(lo) if lo else np.zeros(0)
    lp.row_upper_ = np.concatenate(hi) if hi else np.zeros(0)
    rows, cols = np.nonzero(A)
    lp.a_matrix_.format_ = hs.MatrixFormat.kRowwise
    lp.a_matrix_.start_ = np.searchsorted(rows, np.arange(A.shape[0] + 1)).astype(np.int32)
    lp.a_matrix_.index_ = cols.astype(np.int32)
    lp.a_matrix_.value_ = A[rows, cols]
    h.passModel(lp)
    h.run()
    status = h.getModelStatus()
    if status == hs.HighsModelStatus.kOptimal:
        return OPTIMAL, np.array(h.getSolution().col_value)
    if status == hs.HighsModelStatus.kInfeasible:
        return INFEASIBLE, None
    return OTHER, None
