r"""The paper's figure ``fig:BF Scene``: the working domain :math:`\mathcal D` and the excluded ray of Theorem ``BF FTS``.

The proof of Theorem ``BF FTS`` works on :math:`\mathcal D = D_o \setminus \bar D`, where
:math:`D_o = \{x : \|x - o\| > d_c\}` (Lemma ``BF B``) and
:math:`\bar D = \{x : \|x - p\| < r,\ p = \tau + \theta(o - \tau),\ \theta \ge 1\}`
(Lemma ``BF grad``) is a tube of radius ``r`` about the ray that leaves the obstacle
away from the goal. The ray carries the second zero of :math:`\nabla B`, the saddle of
Lemma ``BF NZ``; a start on it flows to the saddle, not to the goal. The paper leaves
the figure empty (``\includegraphics{ }``); :func:`scene_figure` draws it for the
ObstacleReaching env's layout, with the streamlines of the controller's direction
field :math:`-\nabla B` (eq. ``u consens`` has the direction of :math:`-\nabla B`) and
the continuous-time, unclipped paths of the expert from three starts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.benchmark.figure_files import pyplot, save_figure
from fts_gym.controllers import barrier_gradient, saddle_point
from fts_gym.evaluation import make_env
from fts_gym.tasks.experts import make_expert

#: File name of the figure in ``baselines/figures``.
SCENE_FIGURE = "fig_barrier_scene.png"


def flow_solution(
    expert: Any, goal: np.ndarray, obstacle: np.ndarray, start: np.ndarray, stop: np.ndarray, t_end: float
) -> tuple[np.ndarray, np.ndarray]:
    r"""Times and positions of the unclipped law in continuous time from ``start`` (``solve_ivp``).

    The single integrator :math:`\dot x = u` (eq. ``sin int``) under the expert's physical
    (unclipped) input, ending 1e-3 from ``stop``: the goal, or the saddle for a start on the
    ray (the exact flow stays on the ray; rounding would otherwise carry the integrator off
    the unstable saddle after it arrives).

    Returns
    -------
    t : ndarray, shape (K,)
    x : ndarray, shape (K, 2)
    """
    from scipy.integrate import solve_ivp

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        return np.asarray(expert.physical_action(np.concatenate([x - goal, x - obstacle])))

    def arrived(t: float, x: np.ndarray) -> float:
        return float(np.linalg.norm(x - stop) - 1e-3)

    arrived.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(rhs, (0.0, t_end), start, events=arrived, rtol=1e-10, atol=1e-10, max_step=0.05)
    return np.asarray(sol.t), np.asarray(sol.y.T)


def _flow_path(
    expert: Any, goal: np.ndarray, obstacle: np.ndarray, start: np.ndarray, stop: np.ndarray, t_end: float
) -> np.ndarray:
    """The positions of :func:`flow_solution`."""
    return flow_solution(expert, goal, obstacle, start, stop, t_end)[1]


def _tube(obstacle: np.ndarray, direction: np.ndarray, radius: float, length: float) -> np.ndarray:
    """Outline of ``{x : ||x - p|| < radius, p = o + s d, s >= 0}`` up to ``s = length`` (a half capsule)."""
    normal = np.array([-direction[1], direction[0]])
    angle0 = np.arctan2(normal[1], normal[0])
    cap = [obstacle + radius * np.array([np.cos(a), np.sin(a)]) for a in angle0 + np.linspace(0.0, np.pi, 40)]
    far = obstacle + length * direction
    return np.array([*cap, far - radius * normal, far + radius * normal])


def scene_figure(
    out_dir: str | Path,
    env_id: str,
    env_kwargs: dict[str, Any] | None = None,
    ray_radius: float | None = None,
) -> Path:
    r"""Draw ``fig:BF Scene`` for an ObstacleReaching layout and write ``fig_barrier_scene.png``.

    Parameters
    ----------
    out_dir : str or Path
        Directory of the PNG (created if needed).
    env_id : str
        The obstacle task's id (the paper's barrier scene).
    env_kwargs : dict, optional
        ObstacleReaching constructor arguments (default layout: :math:`\tau = [10, 20]`,
        :math:`o = [4, 6]`, :math:`d_c = 2`, obstacle radius 1; planar only).
    ray_radius : float, optional
        The tube radius ``r`` of Lemma ``BF grad`` (any ``r > 0``; default the env's
        ``ray_clearance``, 0.5, inside which the env draws no start).

    Returns
    -------
    Path
        The written file.
    """
    plt = pyplot()
    env = make_env(env_id, env_kwargs).unwrapped
    if env.state_dim != 2:
        raise ValueError(f"scene_figure: the scene is planar, got n = {env.state_dim}")
    expert: Any = make_expert(env)  # the barrier expert of the obstacle task
    goal, obstacle = np.asarray(env.goal, dtype=np.float64), np.asarray(env.obstacle, dtype=np.float64)
    d_c, eps = float(env.safe_distance), float(expert.epsilon)
    r = float(env.ray_clearance if ray_radius is None else ray_radius)
    if not r > 0.0:
        raise ValueError(f"scene_figure: ray_radius must be > 0, got {ray_radius!r}")
    saddle = saddle_point(goal, obstacle, d_c, eps)
    direction = (obstacle - goal) / np.linalg.norm(obstacle - goal)

    normal = np.array([-direction[1], direction[0]])
    starts = {  # label -> (start, where the exact flow ends)
        "the origin": (np.zeros(2), goal),
        r"$r$ beside the ray": (saddle + 3.0 * direction + r * normal, goal),
        "on the ray (ends at the saddle)": (saddle + 3.0 * direction, saddle),
    }
    paths = {
        label: _flow_path(expert, goal, obstacle, x0, stop, 60.0) for label, (x0, stop) in starts.items()
    }
    span = np.vstack([goal, obstacle, saddle, *paths.values()])
    lo, hi = span.min(axis=0) - 1.5, span.max(axis=0) + 1.5
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 240), np.linspace(lo[1], hi[1], 320))
    points = np.column_stack([gx.ravel(), gy.ravel()])
    grad = barrier_gradient(points - goal, points - obstacle, d_c, eps)
    inside = np.linalg.norm(points - obstacle, axis=1) <= d_c
    flow = -grad / np.maximum(np.linalg.norm(grad, axis=1), 1e-300)[:, None]
    flow[inside] = np.nan

    fig, ax = plt.subplots(figsize=(6.4, 8.2))
    ax.add_patch(plt.Rectangle(lo, *(hi - lo), color="tab:green", alpha=0.10, zorder=0))
    ax.streamplot(
        gx, gy, flow[:, 0].reshape(gx.shape), flow[:, 1].reshape(gx.shape),
        color="0.55", linewidth=0.6, density=1.3, arrowsize=0.7, zorder=1,
    )  # fmt: skip
    length = float(np.linalg.norm(hi - lo)) * 1.5
    ax.add_patch(
        plt.Polygon(
            _tube(obstacle, direction, r, length), closed=True, facecolor="0.8", edgecolor="0.3",
            hatch="///", lw=0.8, zorder=2, label=rf"excluded tube $\bar D$ about the ray ($r = {r:g}$)",
        )
    )  # fmt: skip
    ax.add_patch(
        plt.Circle(
            obstacle, d_c, facecolor="white", edgecolor="tab:orange", ls="--", lw=1.5, hatch="..", zorder=3,
            label=rf"$\|x - o\| \leq d_c = {d_c:g}$ (outside $D_o$)",
        )
    )  # fmt: skip
    ax.add_patch(
        plt.Circle(obstacle, env.obstacle_radius, color="tab:red", zorder=4, label=f"obstacle (radius {env.obstacle_radius:g})")
    )  # fmt: skip
    ray_end = obstacle + length * direction
    ax.plot(*np.column_stack([obstacle, ray_end]), color="k", ls="--", lw=1.0, zorder=5,
            label=r"ray $\tau + \theta(o - \tau)$, $\theta \geq 1$")  # fmt: skip

    for (label, path), color in zip(paths.items(), ("tab:blue", "tab:purple", "tab:brown"), strict=True):
        ax.plot(path[:, 0], path[:, 1], color=color, lw=2.0, zorder=6, label=f"expert path from {label}")
        ax.plot(*path[0], "o", color=color, ms=6, zorder=7)
    ax.plot(
        *goal,
        "*",
        color="tab:green",
        ms=18,
        mec="k",
        zorder=8,
        label=r"goal $\tau$ ($\nabla B = 0$, minimum)",
    )
    ax.plot(*saddle, "X", color="k", ms=11, zorder=8, label=r"saddle of $B$ (Lemma BF NZ, $\nabla B = 0$)")
    ax.plot(
        [],
        [],
        "s",
        color="tab:green",
        alpha=0.25,
        ms=12,
        label=r"working domain $\mathcal{D} = D_o \setminus \bar D$",
    )

    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        "Working domain of Theorem BF FTS (paper fig. BF Scene)\n"
        r"grey: streamlines of $-\nabla B$; paths: unclipped law, continuous time", fontsize=10,
    )  # fmt: skip
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=2, fontsize=7.2, frameon=False)
    return save_figure(fig, Path(out_dir) / SCENE_FIGURE)
