r"""Minimum time to goal for MultiObstacleReaching (planar single integrator, box input, several safe discs).

As for ObstacleReaching (:mod:`fts_gym.optimal.obstacle`), the env checks samples only: step ``k``
costs when :math:`\|x_k - o_i\| < d_i` for some ``i``, and with :math:`x_{k+1} = x_k + dt\,S a_k`
(``S = diag(action_scale)``, :math:`|a_k| \le 1`) the minimum time is the least ``N dt`` with
:math:`\|x_N - \tau\| \le \varepsilon` and every sample :math:`x_1, \dots, x_N` outside every
safety disc (the goal is then held by :math:`a = 0`). Lengths are measured in the time norm
:math:`\tau(v) = \max_j |v_j| / U_j` (:func:`~fts_gym.optimal.obstacle.time_norm`): a step moves
at most :math:`dt` in it.

Lower bound
-----------
The larger of

* the obstacle-free bound: the first ``N`` whose reachable box :math:`x_0 + N dt [-U, U]` meets
  the goal ball (:func:`~fts_gym.optimal.obstacle.box_steps`; exact without obstacles), and
* for each disc alone, the hull bound of :mod:`fts_gym.optimal.obstacle` (a sampled path safe
  for all discs is safe for each one, so each single-disc bound holds).

Upper bound
-----------
A feasible path, timed exactly: each safety disc is replaced by a regular polygon with
:data:`POLYGON_SIDES` sides circumscribing the disc of radius :math:`d_i (1 + 10^{-6})` (its
edges touch that circle, so they stay outside :math:`d_i`), and the shortest path from
:math:`x_0` to :math:`\tau` in the visibility graph of the polygons' vertices (an edge is kept
when its segment stays at least :math:`d_i (1 + 5\cdot 10^{-7})` from every centre), weighted by
:math:`\tau`-length, is found by Dijkstra's algorithm (``scipy.sparse.csgraph``). The path is
walked at full speed in the time norm, one :math:`dt` of :math:`\tau`-length per step: each
step's chord has :math:`\tau`-length at most :math:`dt`, so its input is admissible, and every
sample lies on the path, outside every safety disc. The replay in the env (cost 0, no
collision) gives ``upper``. The layouts keep the safety discs disjoint with a gap, so such a
path exists (:func:`~fts_gym.envs.multi_obstacle.draw_layout`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra

from fts_gym.optimal.common import MinimumTime, replay
from fts_gym.optimal.obstacle import box_steps, hull_chain_time

#: Sides of the polygon that replaces each safety disc in the visibility graph.
POLYGON_SIDES = 32
#: Relative inflation of the discs the polygons circumscribe, and the clearance an edge must keep.
POLYGON_INFLATION = 1e-6
EDGE_CLEARANCE = 5e-7


def segment_clearances(a: np.ndarray, b: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Distance from every centre to every segment ``a[p] b[p]``, shape ``(P, K)``."""
    ab = b - a
    length2 = np.einsum("pj,pj->p", ab, ab)
    to_centre = centres[None, :, :] - a[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.einsum("pkj,pj->pk", to_centre, ab) / length2[:, None]
    s = np.clip(np.nan_to_num(s, nan=0.0), 0.0, 1.0)
    nearest = a[:, None, :] + s[..., None] * ab[:, None, :]
    return np.linalg.norm(centres[None, :, :] - nearest, axis=-1)


def shortest_safe_path(
    x0: np.ndarray, goal: np.ndarray, centres: np.ndarray, safe: np.ndarray, U: np.ndarray
) -> tuple[np.ndarray, float, dict[str, int]]:
    """The visibility-graph path of the module docstring: ``(points (P, 2), tau-length, counts)``.

    Raises
    ------
    ValueError
        No path (cannot happen on the env's layouts, whose safety discs are disjoint).
    """
    angles = 2.0 * math.pi * np.arange(POLYGON_SIDES) / POLYGON_SIDES
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1) / math.cos(math.pi / POLYGON_SIDES)
    corners = (centres[:, None, :] + (safe * (1.0 + POLYGON_INFLATION))[:, None, None] * ring[None]).reshape(
        -1, 2
    )
    outside = np.all(
        np.linalg.norm(corners[:, None, :] - centres[None], axis=-1) >= safe * (1.0 + EDGE_CLEARANCE), axis=1
    )
    nodes = np.vstack([x0[None], goal[None], corners[outside]])
    i, j = np.triu_indices(len(nodes), 1)
    clear = np.all(segment_clearances(nodes[i], nodes[j], centres) >= safe * (1.0 + EDGE_CLEARANCE), axis=1)
    i, j = i[clear], j[clear]
    weight = np.max(np.abs(nodes[j] - nodes[i]) / U, axis=1)
    graph = csr_array((weight, (i, j)), shape=(len(nodes), len(nodes)))
    distances, predecessors = dijkstra(graph, directed=False, indices=[0], return_predecessors=True)
    lengths, previous = distances[0], predecessors[0]
    if not math.isfinite(lengths[1]):
        raise ValueError("minimum_time: no safe path from the start to the goal in the visibility graph")
    order = [1]
    while order[-1] != 0:
        order.append(int(previous[order[-1]]))
    return nodes[order[::-1]], float(lengths[1]), {"graph_nodes": len(nodes), "graph_edges": int(clear.sum())}


def walk_actions(path: np.ndarray, U: np.ndarray, dt: float) -> np.ndarray:
    """Normalized actions that follow ``path`` at one ``dt`` of time-norm length per step, ending at its last point."""
    legs = np.diff(path, axis=0)
    leg_time = np.max(np.abs(legs) / U, axis=1)
    total = float(leg_time.sum())
    arrival = np.concatenate([[0.0], np.cumsum(leg_time)])
    steps = math.ceil(total / dt - 1e-12)
    times = np.minimum(np.arange(steps + 1) * dt, total)
    leg = np.clip(np.searchsorted(arrival, times, side="right") - 1, 0, len(legs) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        fraction = np.nan_to_num((times - arrival[leg]) / leg_time[leg], nan=0.0)
    points = path[leg] + np.clip(fraction, 0.0, 1.0)[:, None] * legs[leg]
    points[-1] = path[-1]
    return np.clip(np.diff(points, axis=0) / (dt * U), -1.0, 1.0)


def visibility_bracket(env: Any, x0: np.ndarray, horizon_steps: int) -> MinimumTime:
    """Bracket for MultiObstacleReaching from ``x0`` on the env's current layout (module docstring)."""
    U = np.asarray(env.action_scale, dtype=np.float64)
    dt, tol = float(env.dt), float(env.goal_tolerance)
    goal = np.asarray(env.goal, dtype=np.float64)
    centres = np.asarray(env.obstacles, dtype=np.float64)
    safe = np.asarray(env.safe_distances, dtype=np.float64)
    x0 = np.asarray(x0, dtype=np.float64)
    inside = np.linalg.norm(x0[None] - centres, axis=1) < safe
    if inside.any():
        raise ValueError(
            f"minimum_time: initial_state {x0.tolist()} is within the safe distance of obstacle "
            f"{int(np.flatnonzero(inside)[0])}; a safe run cannot start there"
        )
    step = dt * U
    n_low = box_steps(x0, goal, tol, step)
    half_step2 = 0.25 * float(step @ step)
    for o, d in zip(centres, safe):
        if d * d > half_step2:
            chain = hull_chain_time(x0, goal, o, math.sqrt(d * d - half_step2), U) - tol / float(U.min())
            n_low = max(n_low, math.ceil(chain / dt - 1e-9))
    path, path_time, counts = shortest_safe_path(x0, goal, centres, safe, U)
    plan = walk_actions(path, U, dt)
    actions = np.vstack([plan, np.zeros((max(horizon_steps - len(plan), 1), 2))])
    run = replay(env, x0, actions)
    settled = run.settling_index(tol)
    safe_run = not run.collided and float(run.costs.sum()) == 0.0
    upper = settled * dt if (settled is not None and safe_run) else math.inf
    return MinimumTime(
        lower=n_low * dt,
        upper=upper,
        actions=actions,
        dt=dt,
        method="multi-obstacle: box/hull lower, visibility-graph upper",
        diagnostics={
            **counts,
            "path_time": path_time,
            "path_corners": len(path),
            "replay_cost": float(run.costs.sum()),
        },
    )
