"""Figures: the paper's Simulations section, settling time against its bound, and a control-period sweep.

Everything is computed with :mod:`fts_gym.evaluation` on the registered envs
and the experts of :func:`fts_gym.make_expert`; nothing is hard-coded except
the scenarios of the paper. matplotlib (extra ``plot``) is imported lazily with
the non-interactive Agg back end. :func:`make_figures` is what
``fts-gym figures`` runs.

The paper's five figures (Garg & Panagou, section "Simulations"), and ``fig:BF Scene``
-------------------------------------------------------------------------------------
The paper states its laws in continuous time without input limits; the envs clip each
input component to ``action_scale``, which no theorem covers. Each reproduction therefore
draws the paper's law **unclipped** (solid; the env run with ``action_scale =``
:data:`UNCLIPPED_SCALE`, which no input reaches, checked per run, or for the obstacle the
continuous-time flow) beside the env's **clipped** loop (dashed), with the fraction of
saturated steps in the legend. The theorems say the unclipped continuous-time loop reaches
the goal in finite time (and, for the barrier controller, stays outside ``d_c``); they say
nothing about the clipped or the sampled loop, and the barrier bound's constant is vacuous
(:func:`fts_gym.controllers.barrier.paper_settling_time_bound`: 1.6e8 s or more from the
origin, against an exact 5.53 s).

``fig_tracking_error.png``
    Deviation ``x - x_g``, ``y - y_g`` from ``r_g(t) = [t, cos t]`` against time
    (paper Fig. "Deviation from Desired Trajectory with time").
``fig_tracking_trajectory.png``
    Actual and desired trajectories in the plane (Fig. "Actual and Desired Trajectories").
``fig_obstacle_distance.png``
    ``||x - tau||`` against time for ``tau = [10, 20]``, ``o = [4, 6]``, ``d_c = 2``, from
    :data:`OBSTACLE_START` and from :data:`OBSTACLE_NEAR_START`, 0.1 m outside the safe disc
    (Fig. "Distance of the vehicle from desired goal location").
``fig_obstacle_path.png``
    The paths around the obstacle (radius 1) with the safe-distance circle and each path's
    closest approach (Fig. "Vehicle Path in presence of Obstacle").
``fig_nintegrator_states.png``
    The four states of the canonical-form system steered from the origin to
    ``x_d = [5, 0, 0, 0]`` (Fig. "Time Evolution of the system states with time").
``fig_barrier_scene.png``
    The working domain and the excluded ray of Theorem ``BF FTS`` (fig. ``BF Scene``;
    :func:`fts_gym.benchmark.figures_scene.scene_figure`).

The paper gives no initial conditions (only the targets): the tracking start
:data:`TRACKING_START` (an offset of 2 m in each coordinate from ``r_g(0) = [0, 1]``, heading
along +x), the obstacle starts and the n-integrator's start at the origin are our choices.
``time_to_goal`` in the legends is the benchmark metric (sampled, clipped loop, time to stay
within ``goal_tolerance``); the exact settling time is the unclipped continuous-time loop's
time to zero error (:mod:`fts_gym.evaluation.settling`), the time the theorems bound.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.benchmark.figure_files import pyplot, save_figure
from fts_gym.benchmark.figures_scene import flow_solution, scene_figure
from fts_gym.benchmark.figures_sweep import SWEEP_DTS, dt_sweep, dt_sweep_figure
from fts_gym.envs.registry import get_task, task_ids
from fts_gym.evaluation import (
    EpisodeResult,
    Trajectory,
    evaluate,
    make_expert_env,
    run_episode,
    short_name,
)
from fts_gym.evaluation.settling import episode_settling_times, settling_summary
from fts_gym.tasks.experts import make_expert

TRACKING = "fts_gym/UnicycleTracking-v0"
OBSTACLE = "fts_gym/ObstacleReaching-v0"
NINTEGRATOR = "fts_gym/NIntegrator-v0"
LINEAR = "fts_gym/LinearSystem-v0"
SCALAR = "fts_gym/ScalarTracking-v0"

#: Initial ``(x, y, theta)`` of the tracking figures (the paper does not give one).
TRACKING_START = (-2.0, -1.0, 0.0)
#: Initial position of the obstacle figures (our choice: the paper gives no start).
OBSTACLE_START = (0.0, 0.0)
#: Second obstacle start, 0.1 m outside the safe disc, 20 degrees off the ray behind the obstacle.
OBSTACLE_NEAR_START = (3.883, 3.903)
#: Initial state of the canonical-form figure (our choice, the origin; the paper gives only the target).
NINTEGRATOR_START = (0.0, 0.0, 0.0, 0.0)
#: ``action_scale`` of the unclipped runs: so large that no input reaches it (checked per run).
UNCLIPPED_SCALE = 1e6

PAPER_FIGURES = (
    "fig_tracking_error.png",
    "fig_tracking_trajectory.png",
    "fig_obstacle_distance.png",
    "fig_obstacle_path.png",
    "fig_nintegrator_states.png",
)


def _trajectory(ep: EpisodeResult) -> Trajectory:
    """The recorded trajectory of an episode run with ``keep_trajectory=True``."""
    if ep.trajectory is None:
        raise ValueError("the episode was run without keep_trajectory=True")
    return ep.trajectory


def expert_rollout(
    env_id: str, initial_state: Sequence[float], env_kwargs: dict[str, Any] | None = None
) -> tuple[EpisodeResult, Any]:
    """One expert episode from ``initial_state`` with its trajectory; returns ``(result, unwrapped env)``."""
    env, expert = make_expert_env(env_id, env_kwargs)
    try:
        result = run_episode(expert, env, seed=0, initial_state=list(initial_state), keep_trajectory=True)
    finally:
        env.close()
    return result, env.unwrapped


def unclipped_rollout(env_id: str, initial_state: Sequence[float]) -> tuple[EpisodeResult, Any]:
    """:func:`expert_rollout` with ``action_scale = UNCLIPPED_SCALE``: the paper's law, sampled, never clipped.

    Raises
    ------
    RuntimeError
        If any step still saturated (the scale was not large enough).
    """
    ep, env = expert_rollout(env_id, initial_state, {"action_scale": UNCLIPPED_SCALE})
    if ep.saturation != 0.0:
        raise RuntimeError(f"unclipped_rollout: {env_id} saturated on {ep.saturation:.1%} of the steps")
    return ep, env


def _loop_labels(clipped: EpisodeResult, unclipped_settling: float) -> tuple[str, str]:
    """Legend entries of the paper's (unclipped) law and of the env's clipped loop."""
    return (
        f"paper's law, unclipped (exact settling {unclipped_settling:.2f} s)",
        f"env loop, clipped: {clipped.saturation:.1%} of steps saturated",
    )


def _exact_settling(env_id: str, ep: EpisodeResult) -> float:
    """Exact continuous-time settling time of the unclipped law from ``ep``'s start."""

    return float(episode_settling_times(env_id, [ep])[0][0])


def _ttg_line(ax: Any, ep: EpisodeResult, color: str) -> None:
    if math.isfinite(ep.time_to_goal):
        ax.axvline(
            ep.time_to_goal, color=color, ls=":", lw=1.2, label=f"time_to_goal {ep.time_to_goal:.2f} s"
        )


# ---------------------------------------------------------------------- the paper's five figures
def fig_tracking(out_dir: Path) -> list[Path]:
    """Figures "Deviation from Desired Trajectory with time" and "Actual and Desired Trajectories".

    Solid: the paper's law unclipped (:func:`unclipped_rollout`); dashed: the env's clipped loop.
    """
    plt = pyplot()
    ep, env = expert_rollout(TRACKING, TRACKING_START)
    ep_u, _ = unclipped_rollout(TRACKING, TRACKING_START)
    lab_u, lab_c = _loop_labels(ep, _exact_settling(TRACKING, ep))
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for run, ls, tag in ((ep_u, "-", "unclipped"), (ep, "--", "clipped")):
        tr = _trajectory(run)
        err = tr.state[:, :2] - np.array([env.reference(t)[0] for t in tr.t])
        ax.plot(tr.t, err[:, 0], ls=ls, color="tab:blue", label=rf"$x - x_g$ ({tag})")
        ax.plot(tr.t, err[:, 1], ls=ls, color="tab:orange", label=rf"$y - y_g$ ({tag})")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.plot([], [], " ", label=lab_u)
    ax.plot([], [], " ", label=lab_c)
    _ttg_line(ax, ep, "0.4")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("deviation [m]")
    ax.set_title(
        r"Deviation from desired trajectory $r_g(t) = [t, \cos t]$ (unicycle, Thm. PathUni)", fontsize=10
    )
    ax.legend(fontsize=7.5, ncol=2)
    ax.grid(alpha=0.3)
    paths = [save_figure(fig, out_dir / PAPER_FIGURES[0])]

    fig, ax = plt.subplots(figsize=(7, 4.4))
    tr, tr_u = _trajectory(ep), _trajectory(ep_u)
    fine = np.linspace(0.0, tr.t[-1], 400)
    desired = np.array([env.reference(t)[0] for t in fine])
    ax.plot(tr_u.state[:, 0], tr_u.state[:, 1], color="tab:blue", lw=3, alpha=0.7, label=lab_u)
    ax.plot(tr.state[:, 0], tr.state[:, 1], color="tab:red", lw=1.5, ls="--", label=lab_c)
    ax.plot(desired[:, 0], desired[:, 1], "k:", lw=1.3, label=r"desired $r_g(t) = [t, \cos t]$")
    ax.plot(*tr.state[0, :2], "o", color="tab:blue", label="start")
    ax.plot(*desired[0], "s", color="k", label=r"$r_g(0)$")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Actual and desired trajectories")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(save_figure(fig, out_dir / PAPER_FIGURES[1]))
    return paths


def _obstacle_runs(env: Any) -> list[dict[str, Any]]:
    """Per start: the continuous-time unclipped path (times, positions) and the env's clipped episode."""

    expert = make_expert(env)
    goal, obstacle = np.asarray(env.goal, dtype=np.float64), np.asarray(env.obstacle, dtype=np.float64)
    runs = []
    for name, start in (("origin", OBSTACLE_START), ("near the safe disc", OBSTACLE_NEAR_START)):
        t, x = flow_solution(expert, goal, obstacle, np.asarray(start, dtype=np.float64), goal, 60.0)
        ep, _ = expert_rollout(OBSTACLE, start)
        flow_clear = float(np.min(np.linalg.norm(x - obstacle, axis=1)) - env.safe_distance)
        exact = _exact_settling(OBSTACLE, ep)
        runs.append({"name": name, "t": t, "x": x, "ep": ep, "flow_clearance": flow_clear, "exact": exact})
    return runs


def fig_obstacle(out_dir: Path) -> list[Path]:
    """Figures "Distance of the vehicle from desired goal location" and "Vehicle Path in presence of Obstacle".

    Two starts (:data:`OBSTACLE_START`, :data:`OBSTACLE_NEAR_START`); for each the paper's law
    unclipped in continuous time (:func:`fts_gym.benchmark.figures_scene.flow_solution`; the sampled
    unclipped loop is useless near the disc: its first step from clearance 0.1 jumps about
    13 m even at ``dt = 0.001``) and the env's clipped loop.
    """
    plt = pyplot()
    env = make_expert_env(OBSTACLE)[0].unwrapped
    goal, obstacle = env.goal, env.obstacle
    runs = _obstacle_runs(env)
    colors = ("tab:blue", "tab:purple")

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for run, color in zip(runs, colors, strict=True):
        ep = run["ep"]
        ax.plot(run["t"], np.linalg.norm(run["x"] - goal, axis=1), color=color,
                label=f"from {run['name']}: unclipped, continuous time (exact settling {run['exact']:.2f} s)")  # fmt: skip
        ax.plot(_trajectory(ep).t, _trajectory(ep).error, color=color, ls="--",
                label=f"from {run['name']}: env loop, clipped ({ep.saturation:.1%} of steps saturated)")  # fmt: skip
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(r"distance to goal $\|x(t) - \tau\|$ [m]")
    ax.set_title(r"Distance from the goal $\tau = [10, 20]$ (barrier-function controller)", fontsize=10)
    ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=1, frameon=False)
    ax.grid(alpha=0.3)
    paths = [save_figure(fig, out_dir / PAPER_FIGURES[2])]

    fig, ax = plt.subplots(figsize=(6.2, 8.2))
    ax.add_patch(plt.Circle(obstacle, env.obstacle_radius, color="tab:red", alpha=0.8,
                            label=f"obstacle (radius {env.obstacle_radius:g})"))  # fmt: skip
    ax.add_patch(plt.Circle(obstacle, env.safe_distance, fill=False, ls="--", color="tab:orange", lw=1.5,
                            label=f"safe distance $d_c = {env.safe_distance:g}$"))  # fmt: skip
    for run, color in zip(runs, colors, strict=True):
        ep = run["ep"]
        st = _trajectory(ep).state
        ax.plot(run["x"][:, 0], run["x"][:, 1], color=color, lw=2.5, alpha=0.7,
                label=f"from {run['name']}: unclipped (closest {run['flow_clearance']:.3f} m outside $d_c$)")  # fmt: skip
        ax.plot(st[:, 0], st[:, 1], color=color, lw=1.2, ls="--",
                label=f"from {run['name']}: clipped, {ep.saturation:.1%} saturated "
                f"(closest {ep.min_clearance:.3f} m)")  # fmt: skip
        ax.plot(*st[0], "o", color=color)
    ax.plot(*goal, "*", color="tab:green", ms=16, label=r"goal $\tau$")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        "Vehicle path around the obstacle\n(straight 45-degree segments: both inputs clipped)", fontsize=10
    )
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), fontsize=7.5, frameon=False)
    ax.grid(alpha=0.3)
    paths.append(save_figure(fig, out_dir / PAPER_FIGURES[3]))
    return paths


def fig_nintegrator(out_dir: Path) -> list[Path]:
    """Figure "Time Evolution of the system states with time" (4 states, ``x_d = [5, 0, 0, 0]``).

    Solid: the paper's law unclipped (:func:`unclipped_rollout`); dashed: the env's clipped loop.
    """
    plt = pyplot()
    ep, env = expert_rollout(NINTEGRATOR, NINTEGRATOR_START)
    ep_u, _ = unclipped_rollout(NINTEGRATOR, NINTEGRATOR_START)
    exact = _exact_settling(NINTEGRATOR, ep)
    lab_u, lab_c = _loop_labels(ep, exact)
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    tr, tr_u = _trajectory(ep), _trajectory(ep_u)
    for i in range(tr.state.shape[1]):
        line = ax.plot(tr_u.t, tr_u.state[:, i], lw=1.8, label=f"$x_{i + 1}$")[0]
        ax.plot(tr.t, tr.state[:, i], lw=1.0, ls="--", color=line.get_color())
    ax.plot([], [], "k-", label=lab_u)
    ax.plot([], [], "k--", label=lab_c)
    ax.axvline(exact, color="k", ls="-.", lw=1.0, label=f"exact settling time {exact:.2f} s (error = 0)")
    _ttg_line(ax, ep, "0.4")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("state")
    ax.set_title(r"States of the 4-state canonical system, target $x_d = [5, 0, 0, 0]$", fontsize=10)
    ax.legend(ncol=2, fontsize=7.5)
    ax.grid(alpha=0.3)
    return [save_figure(fig, out_dir / PAPER_FIGURES[4])]


def paper_figures(out_dir: str | Path) -> list[Path]:
    """The five figures of the paper's Simulations section and ``fig:BF Scene`` (see the module docstring)."""

    out = Path(out_dir)
    return fig_tracking(out) + fig_obstacle(out) + fig_nintegrator(out) + [scene_figure(out, OBSTACLE)]


# ---------------------------------------------------------------------- settling time vs bound
def settling_bound_figure(
    env_id: str, out_dir: str | Path, n_episodes: int = 64, seed: int = 0
) -> Path | None:
    """Exact settling time against the expert's ``settling_time_bound`` over seeded initial states.

    The exact settling time (:mod:`fts_gym.evaluation.settling`) is the continuous-time,
    unclipped loop's time to zero error: what the bound bounds. The benchmark's
    ``time_to_goal`` (sampled, clipped loop; time to stay within ``goal_tolerance``) is
    drawn beside it as hollow markers; it is not comparable with the bound.
    Returns None (no figure) when the expert has no bound for any of the states.
    """

    plt = pyplot()
    env, expert = make_expert_env(env_id)
    try:
        eps = evaluate(expert, env, n_episodes, seed=seed)
        dt = env.unwrapped.dt
        tol = env.unwrapped.goal_tolerance
    finally:
        env.close()
    if not np.isfinite([e.settling_time_bound for e in eps]).any():
        return None
    exact, bound = episode_settling_times(env_id, eps)
    ttg = np.array([e.time_to_goal for e in eps])
    has = np.isfinite(bound)
    ok = has & np.isfinite(exact)
    ratio = exact[ok] / bound[ok]
    fig, ax = plt.subplots(figsize=(5.8, 5.4))
    top = max(
        float(np.max(bound[has])),
        float(np.max(exact[ok], initial=0.0)),
        float(np.nanmax(ttg[has], initial=0.0)),
    )
    top *= 1.05
    ax.plot([0, top], [0, top], "k--", lw=1, label="= bound")
    color = get_task(env_id).color
    ax.scatter(
        bound[ok],
        exact[ok],
        s=20,
        color=color,
        label=f"exact settling time (median ratio {np.median(ratio):.3f}, max {ratio.max():.3f})",
    )
    settled = has & np.isfinite(ttg)
    ax.scatter(
        bound[settled],
        ttg[settled],
        s=20,
        facecolors="none",
        edgecolors="0.45",
        label=f"time_to_goal, within {tol:g} (median ratio {np.median(ttg[settled] / bound[settled]):.3f})",
    )
    above = settling_summary(exact, bound)["above_bound"]  # beyond the integrations' tolerance
    ax.set_xlabel("theoretical settling-time bound at x(0) [s]")
    ax.set_ylabel("time [s]")
    ax.set_title(
        f"{short_name(env_id)}: exact settling time vs bound\n{ok.sum()} of {has.sum()} starts; "
        f"{above} above the bound",
        fontsize=10,
    )
    ax.text(
        0.02,
        0.98,
        "exact: continuous time, unclipped law, error = 0\n"
        f"time_to_goal: sampled (dt = {dt:g} s), clipped,\nerror stays below {tol:g}",
        transform=ax.transAxes,
        va="top",
        fontsize=8,
        bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.8"},
    )
    ax.set_xlim(0, top)
    ax.set_ylim(0, top)
    ax.legend(fontsize=7.5, loc="lower right")
    ax.grid(alpha=0.3)
    return save_figure(fig, Path(out_dir) / f"settling_vs_bound_{short_name(env_id)}.png")


def settling_bound_figures(out_dir: str | Path, n_episodes: int = 64, seed: int = 0) -> list[Path]:
    """:func:`settling_bound_figure` for every env whose expert has a bound."""

    paths = [settling_bound_figure(e, out_dir, n_episodes, seed) for e in task_ids()]
    return [p for p in paths if p is not None]


# ---------------------------------------------------------------------- everything
def make_figures(
    out_dir: str | Path = "baselines/figures", which: str = "all", n_episodes: int = 64, seed: int = 0
) -> list[Path]:
    """Draw the figure groups ``"paper"`` (with ``fig:BF Scene``), ``"bounds"``, ``"sweep"`` (or ``"all"``) into ``out_dir``.

    ``n_episodes`` is the number of seeded initial states per env of the bound
    figures; the sweep uses half as many per control period (at least 1).
    """
    if which not in ("all", "paper", "bounds", "sweep"):
        raise ValueError(f"which must be 'all', 'paper', 'bounds' or 'sweep', got {which!r}")
    out = Path(out_dir)
    paths: list[Path] = []
    if which in ("all", "paper"):
        paths += paper_figures(out)
    if which in ("all", "bounds"):
        paths += settling_bound_figures(out, n_episodes, seed)
    if which in ("all", "sweep"):
        paths.append(dt_sweep_figure(out, n_episodes=max(1, n_episodes // 2), seed=seed))
    return paths


__all__ = [
    "PAPER_FIGURES",
    "TRACKING_START",
    "OBSTACLE_START",
    "OBSTACLE_NEAR_START",
    "UNCLIPPED_SCALE",
    "unclipped_rollout",
    "NINTEGRATOR_START",
    "SWEEP_DTS",
    "expert_rollout",
    "paper_figures",
    "settling_bound_figure",
    "settling_bound_figures",
    "dt_sweep",
    "dt_sweep_figure",
    "make_figures",
]
