r"""Exact minimum time to goal of the scalar tracking plant with a box input, by interval arithmetic.

Under the zero-order hold the env's state obeys :math:`x_{k+1} = a_d x_k + b_d u_k` with
:math:`a_d = e^{a\,dt} > 0`, :math:`b_d` the env's own :class:`~fts_gym.systems.scalar.ScalarZOH`
coefficients and :math:`|u_k| \le U` (``action_scale``), so one step maps an interval of states
onto an interval: :math:`a_d [l, h] + [-c, c]` with :math:`c = |b_d| U`. Both sets the
minimum time needs are therefore intervals, computed exactly:

* the **reachable set** :math:`R_0 = \{x_0\}`, :math:`R_{k+1} = a_d R_k + [-c, c]`;
* the **viable set** of the tube :math:`T_k = [x^d(k\,dt) - \varepsilon, x^d(k\,dt) + \varepsilon]`
  over the episode's samples ``k <= K``: :math:`V_K = T_K`,
  :math:`V_k = T_k \cap \{x : (a_d x + [-c, c]) \cap V_{k+1} \ne \emptyset\} = T_k \cap [(l_{k+1} - c)/a_d, (h_{k+1} + c)/a_d]`,
  the states at sample ``k`` from which some input keeps the error within the tolerance at
  every sample up to the episode's end.

The minimum time to goal (reach and stay until the episode ends, as ``time_to_goal``
measures it) is the first ``N`` with :math:`R_N \cap V_N \ne \emptyset`: an input sequence
with :math:`|e_k| \le \varepsilon` for :math:`N' \le k \le K` puts :math:`x_{N'}` in both sets, and
conversely a point of the intersection is reached by a constant input (the ends of
:math:`R_N` are the constant inputs :math:`\pm U`, and :math:`x_N` is affine in a constant
input) and kept in the tube by a greedy choice inside :math:`V_{k+1}` at every later step.
The lower bound uses the tube grown by :math:`10^{-9}\varepsilon` (a proof for the true tube),
the constructed sequence the tube shrunk by :math:`10^{-6}\varepsilon` (margin for rounding),
and the upper bound reported is the settling step of the sequence replayed in the env; the
two agree unless a start lies within those margins of the boundary.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fts_gym.optimal.common import MinimumTime, replay

_LOWER_GROW = 1.0 + 1e-9
_UPPER_SHRINK = 1.0 - 1e-6


def _viable(centres: np.ndarray, radius: float, ad: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """Ends ``(lo, hi)`` of the viable intervals :math:`V_0..V_K` (``lo > hi``: empty)."""
    lo = centres - radius
    hi = centres + radius
    for k in range(len(centres) - 2, -1, -1):
        lo[k] = max(lo[k], (lo[k + 1] - c) / ad)
        hi[k] = min(hi[k], (hi[k + 1] + c) / ad)
    return lo, hi


def _first_meeting(
    x0: float, ad: float, c: float, lo: np.ndarray, hi: np.ndarray
) -> tuple[int | None, float, float]:
    """First ``N`` with :math:`R_N \\cap V_N \\ne \\emptyset` and the ends of that intersection."""
    r_lo = r_hi = x0
    for k in range(len(lo)):
        if k:
            r_lo, r_hi = ad * r_lo - c, ad * r_hi + c
        a, b = max(r_lo, lo[k]), min(r_hi, hi[k])
        if a <= b:
            return k, a, b
    return None, math.nan, math.nan


def scalar_bracket(
    env: Any,
    x0: np.ndarray,
    horizon_steps: int,
    hint: int | None = None,
    backend: str = "auto",
) -> MinimumTime:
    """Exact minimum time to goal of a ScalarTracking env from ``x0`` (see the module docstring).

    Parameters
    ----------
    env : ScalarTrackingEnv
        The env (its plant, reference, input bound and tolerance are read from it).
    x0 : ndarray, shape (1,)
        The physical start.
    horizon_steps : int
        Episode length ``K`` in steps: the tolerance is asked for at samples ``N..K``;
        :attr:`MinimumTime.actions` has ``K`` rows.
    hint, backend
        Accepted for the bracket interface; unused (the computation is one pass over the episode).

    Returns
    -------
    MinimumTime
        ``lower`` and ``upper`` in seconds (equal but for rounding margins), the actions, ``method``.
    """
    zoh = env._zoh
    ad, bd = float(zoh.ad), float(zoh.bd)
    scale = float(np.asarray(env.action_scale, dtype=np.float64).reshape(-1)[0])
    c = abs(bd) * scale
    tol = float(env.goal_tolerance)
    dt = float(env.dt)
    K = int(horizon_steps)
    start = float(np.asarray(x0, dtype=np.float64).reshape(-1)[0])
    centres = np.array([float(env.reference(k * dt)[0]) for k in range(K + 1)])

    n_low, _, _ = _first_meeting(start, ad, c, *_viable(centres, tol * _LOWER_GROW, ad, c))
    lo, hi = _viable(centres, tol * _UPPER_SHRINK, ad, c)
    n_up, a, b = _first_meeting(start, ad, c, lo, hi)
    if n_low is None or n_up is None:
        return MinimumTime(
            lower=0.0 if n_low is None else n_low * dt,
            upper=math.inf,
            actions=np.zeros((K, 1)),
            dt=dt,
            method="interval reachability (the tube cannot be reached and kept within the episode)",
        )
    actions = np.zeros(K)
    if n_up:
        # the point of R_N n V_N nearest the reference, reached by one constant input
        target = min(max(centres[n_up], a), b)
        gain = sum(ad**j for j in range(n_up)) * bd * scale
        actions[:n_up] = np.clip((target - ad**n_up * start) / gain, -1.0, 1.0)
    x = start
    for k in range(n_up):
        x = ad * x + bd * scale * actions[k]
    for k in range(n_up, K):
        # stay in V_{k+1}, as near the reference as the step allows
        step_lo, step_hi = ad * x - c, ad * x + c
        target = min(max(centres[k + 1], max(step_lo, lo[k + 1])), min(step_hi, hi[k + 1]))
        actions[k] = np.clip((target - ad * x) / (bd * scale), -1.0, 1.0)
        x = ad * x + bd * scale * actions[k]
    run = replay(env, np.array([start]), actions[:, None])
    settled = run.settling_index(tol)
    return MinimumTime(
        lower=n_low * dt,
        upper=math.inf if settled is None else settled * dt,
        actions=actions[:, None],
        dt=dt,
        method="interval reachability",
        diagnostics={"planned_steps": n_up, "final_error": float(run.errors[-1])},
    )
