r"""Minimum time to goal for ObstacleReaching (planar single integrator, box input, a safe disc).

The env checks the samples only: step ``k`` costs when :math:`\|x_k - o\| < d_c`, and the
benchmark's safe runs have no such step; the error is :math:`\|x_k - \tau\|` (Euclidean).
With :math:`x_{k+1} = x_k + dt\,S a_k` (the env's exact step, ``S = diag(action_scale)``,
:math:`|a_k| \le 1`) the goal is held forever by :math:`a = 0`, so the minimum time is the
least ``N dt`` with :math:`\|x_N - \tau\| \le \varepsilon` and :math:`\|x_k - o\| \ge d_c`
for :math:`1 \le k \le N`.

Lower bound
-----------
Measure a displacement ``v`` by the time it needs at full input, the norm
:math:`\tau(v) = \max_i |v_i| / U_i`; every step moves at most :math:`\tau = dt`, so
``N dt`` is at least the :math:`\tau`-length of the polygon :math:`x_0 x_1 \dots x_N`. Two
bounds on that length:

* the box bound: the points reachable in ``N`` steps form the box
  :math:`x_0 + N dt [-U, U]`; ``N`` is at least the first ``N`` whose box meets the goal
  ball (exact without an obstacle);
* the hull bound: a chord of Euclidean length at most :math:`\delta = dt \|U\|_2` with
  both ends outside the disc of radius :math:`d_c` stays outside the disc of radius
  :math:`\rho = \sqrt{d_c^2 - \delta^2/4}`, so the polygon avoids that disc. If the
  segment :math:`x_0 \tau` crosses it, the closed curve polygon + segment encloses the
  part of the disc on one side of the segment (the winding number changes across the
  chord), so its convex hull contains that part, and since perimeter is monotone
  under inclusion of convex sets in any normed plane, the polygon is at least as long
  as the convex-hull chain (tangent, arc, tangent) on that side. The bound is the
  shorter side, minus :math:`\varepsilon / \min_i U_i` for ending anywhere in the goal ball.

Upper bound
-----------
For a fixed side and ``N``, replacing the disc by the tangent half-planes
:math:`n_k^T (x_k - o) \ge d_c` (:math:`n_k` the unit direction of a reference path's
``k``-th point from ``o``) and the goal ball by an inscribed 16-gon gives an LP whose
solutions are safe and reach the goal (conservative, inner). Sequential LPs re-center
the half-planes on the last solution (which stays feasible, so the goal miss never
grows). ``N`` increases from the lower bound until an LP solution reaches the goal;
the replay in the env (cost 0, no collision) gives ``upper``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fts_gym.optimal.common import MinimumTime, replay
from fts_gym.optimal.lp import OPTIMAL, solve_lp

_SIDES = 16  # goal polygon


def time_norm(v: np.ndarray, U: np.ndarray) -> float:
    """:math:`\\tau(v) = \\max_i |v_i| / U_i`: the time a displacement takes at full input."""
    return float(np.max(np.abs(v) / U))


def arc_time(radius: float, start: float, end: float, U: np.ndarray) -> float:
    r""":math:`\tau`-length of the circle arc from angle ``start`` to ``end`` (either direction).

    :math:`\int \rho \max(|\sin\varphi| / U_1, |\cos\varphi| / U_2)\,d\varphi`, integrated in
    closed form between the angles where the maximum or a sign changes.
    """
    a, b = min(start, end), max(start, end)
    switch = math.atan2(U[0], U[1])  # |sin| / U1 = |cos| / U2 at tan(phi) = U1 / U2
    marks = {a, b}
    for base in (0.0, math.pi / 2, switch, math.pi - switch):
        k0 = math.ceil((a - base) / math.pi)
        k1 = math.floor((b - base) / math.pi)
        marks.update(base + k * math.pi for k in range(k0, k1 + 1))
    points = sorted(p for p in marks if a <= p <= b)
    total = 0.0
    for lo, hi in zip(points[:-1], points[1:]):
        mid = 0.5 * (lo + hi)
        s, c = math.sin(mid), math.cos(mid)
        if abs(s) / U[0] >= abs(c) / U[1]:
            total += math.copysign(1.0, s) * (math.cos(lo) - math.cos(hi)) / U[0]
        else:
            total += math.copysign(1.0, c) * (math.sin(hi) - math.sin(lo)) / U[1]
    return radius * total


def _tangent_angle(p: np.ndarray, o: np.ndarray, radius: float, side: float, leaving: bool) -> float:
    """Angle of the tangent point from ``p`` for travel around ``o`` with orientation ``side`` (+1 CCW)."""
    d = p - o
    dist = float(np.hypot(*d))
    alpha = math.acos(min(1.0, radius / dist))
    base = math.atan2(d[1], d[0])
    for phi in (base + alpha, base - alpha):
        t = side * np.array([-math.sin(phi), math.cos(phi)])
        touch = o + radius * np.array([math.cos(phi), math.sin(phi)])
        along = (touch - p) @ t if leaving else (p - touch) @ t
        if along >= 0.0:
            return phi
    return base


def hull_chain_time(a: np.ndarray, b: np.ndarray, o: np.ndarray, radius: float, U: np.ndarray) -> float:
    """Shortest :math:`\\tau`-length from ``a`` to ``b`` around the disc ``(o, radius)`` (``a``, ``b`` outside it).

    The straight segment if it misses the disc, else the shorter convex-hull chain.
    """
    d = b - a
    s = float(np.clip((o - a) @ d / (d @ d), 0.0, 1.0)) if d @ d > 0 else 0.0
    if np.linalg.norm(a + s * d - o) >= radius:
        return time_norm(d, U)
    best = math.inf
    for side in (1.0, -1.0):
        p1 = _tangent_angle(a, o, radius, side, True)
        p2 = _tangent_angle(b, o, radius, side, False)
        sweep = (side * (p2 - p1)) % (2 * math.pi)
        t1 = o + radius * np.array([math.cos(p1), math.sin(p1)])
        t2 = o + radius * np.array([math.cos(p2), math.sin(p2)])
        length = time_norm(t1 - a, U) + arc_time(radius, p1, p1 + side * sweep, U) + time_norm(b - t2, U)
        best = min(best, length)
    return best


def box_steps(x0: np.ndarray, goal: np.ndarray, tol: float, step: np.ndarray) -> int:
    """Least ``N`` whose reachable box :math:`x_0 + N [-step, step]` meets the goal ball."""
    gap = np.abs(goal - x0)
    n = 0 if np.linalg.norm(gap) <= tol else int(max(0.0, np.min(np.floor((gap - tol) / step))))
    while np.linalg.norm(np.maximum(gap - n * step, 0.0)) > tol:
        n += 1
    return n


def _lp(
    x0: np.ndarray,
    goal: np.ndarray,
    o: np.ndarray,
    d_c: float,
    tol: float,
    step: np.ndarray,
    normals: list[np.ndarray],
) -> tuple[np.ndarray | None, float]:
    """One sequential LP: minimize the goal polygon gauge subject to the tangent half-planes."""
    N = len(normals)
    width = 2 * N + 1
    lower_tri = np.tril(np.ones((N, N)))  # x_k = x0 + sum_{j<k} step * a_j, k = 1..N
    rows, rhs = [], []
    for k in range(N):
        row = np.zeros(width)
        row[0 : 2 * (k + 1) : 2] = -normals[k][0] * step[0] * lower_tri[k, : k + 1]
        row[1 : 2 * (k + 1) : 2] = -normals[k][1] * step[1] * lower_tri[k, : k + 1]
        rows.append(row)
        rhs.append(normals[k] @ (x0 - o) - d_c)
    for j in range(_SIDES):
        c = np.array([math.cos(2 * math.pi * j / _SIDES), math.sin(2 * math.pi * j / _SIDES)])
        row = np.zeros(width)
        row[0 : 2 * N : 2] = c[0] * step[0]
        row[1 : 2 * N : 2] = c[1] * step[1]
        row[-1] = -1.0
        rows.append(row)
        rhs.append(-c @ (x0 - goal))
    objective = np.zeros(width)
    objective[-1] = 1.0
    lower = np.concatenate([-np.ones(2 * N), [0.0]])
    upper = np.concatenate([np.ones(2 * N), [np.inf]])
    status, x = solve_lp(objective, np.array(rows), np.array(rhs), None, None, lower, upper)
    if status != OPTIMAL or x is None:
        return None, math.inf
    return np.clip(x[: 2 * N].reshape(N, 2), -1.0, 1.0), float(x[-1])


def _guess_path(
    x0: np.ndarray, goal: np.ndarray, o: np.ndarray, radius: float, side: float, N: int, U: np.ndarray
) -> np.ndarray:
    """``N`` points of the taut path around ``(o, radius)`` on ``side``, evenly spaced in :math:`\tau`-length."""
    d = goal - x0
    frac = float(np.clip((o - x0) @ d / (d @ d), 0.0, 1.0)) if d @ d > 0 else 0.0
    if np.linalg.norm(x0 + frac * d - o) >= radius:  # the straight line is clear: no detour
        pts = np.vstack([x0, goal])
    else:
        p1 = _tangent_angle(x0, o, radius, side, True)
        p2 = _tangent_angle(goal, o, radius, side, False)
        sweep = (side * (p2 - p1)) % (2 * math.pi)
        arc = np.linspace(p1, p1 + side * sweep, 64)
        ring = o + radius * np.column_stack([np.cos(arc), np.sin(arc)])
        pts = np.vstack([x0, ring, goal])
    seg = np.max(np.abs(np.diff(pts, axis=0)) / U, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.linspace(0.0, s[-1], N + 1)[1:]
    return np.column_stack([np.interp(q, s, pts[:, 0]), np.interp(q, s, pts[:, 1])])


def _solve_side(
    x0: np.ndarray,
    goal: np.ndarray,
    o: np.ndarray,
    d_c: float,
    tol: float,
    step: np.ndarray,
    path: np.ndarray,
    iterations: int,
) -> tuple[np.ndarray | None, int]:
    """Sequential LPs on one side: an action plan reaching the goal polygon, or ``None``; and the LP count."""
    target = tol * math.cos(math.pi / _SIDES) * (1.0 - 1e-6)
    best_miss = math.inf
    lps = 0
    for _ in range(iterations):
        normals = [(p - o) / np.linalg.norm(p - o) for p in path]
        a, miss = _lp(x0, goal, o, d_c * (1.0 + 1e-7), tol, step, normals)
        lps += 1
        if a is None:
            break
        path = x0 + np.cumsum(a * step, axis=0)
        if miss <= target:
            return a, lps
        if miss > best_miss - 1e-9 * tol:
            break
        best_miss = miss
    return None, lps


def obstacle_bracket(
    env: Any, x0: np.ndarray, horizon_steps: int, iterations: int = 8, max_extra: int = 60
) -> MinimumTime:
    """Bracket for ObstacleReaching from ``x0`` (see the module docstring); planar envs only."""
    if env.state_dim != 2:
        raise NotImplementedError(
            f"minimum_time: ObstacleReaching brackets are planar only, got n={env.state_dim}"
        )
    U = np.asarray(env.action_scale, dtype=np.float64)
    dt, tol, d_c = float(env.dt), float(env.goal_tolerance), float(env.safe_distance)
    goal, o = np.asarray(env.goal, dtype=np.float64), np.asarray(env.obstacle, dtype=np.float64)
    if np.linalg.norm(x0 - o) < d_c:
        raise ValueError(
            f"minimum_time: initial_state {x0.tolist()} is within safe_distance {d_c} of the obstacle; "
            "a safe run cannot start there"
        )
    step = dt * U
    rho = math.sqrt(d_c**2 - 0.25 * float(step @ step))
    chain = hull_chain_time(x0, goal, o, rho, U) - tol / float(U.min())
    n_low = max(box_steps(x0, goal, tol, step), math.ceil(chain / dt - 1e-9))
    lps, found = 0, None
    for N in range(max(n_low, 1), max(n_low, 1) + max_extra):
        for side in (1.0, -1.0):
            path = _guess_path(x0, goal, o, d_c * 1.02, side, N, U)
            a, used = _solve_side(x0, goal, o, d_c, tol, step, path, iterations)
            lps += used
            if a is not None:
                found = a
                break
        if found is not None or n_low == 0:
            break
    if n_low == 0:
        found = np.zeros((0, 2))
    if found is None:
        return MinimumTime(
            n_low * dt,
            math.inf,
            np.zeros((horizon_steps, 2)),
            dt,
            "obstacle-scp (no plan)",
            {"lp_solves": lps},
        )
    actions = np.vstack([found, np.zeros((max(horizon_steps - len(found), 1), 2))])
    run = replay(env, x0, actions)
    settled = run.settling_index(tol)
    safe = not run.collided and float(run.costs.sum()) == 0.0
    upper = settled * dt if (settled is not None and safe) else math.inf
    return MinimumTime(
        lower=n_low * dt,
        upper=upper,
        actions=actions,
        dt=dt,
        method="obstacle: hull/box lower, sequential LP upper",
        diagnostics={
            "lp_solves": lps,
            "planned_steps": len(found),
            "hull_time": chain,
            "replay_cost": float(run.costs.sum()),
        },
    )
