"""Figures: the paper's Simulations section, settling time against its bound, and a control-period sweep.

Everything is computed with :mod:`fts_gym.evaluation` on the registered envs
and the experts of :func:`fts_gym.make_expert`; nothing is hard-coded except
the scenarios of the paper. matplotlib (extra ``plot``) is imported lazily with
the non-interactive Agg back end. :func:`make_figures` is what
``fts-gym figures`` runs.

The paper's five figures (Garg & Panagou, section "Simulations")
----------------------------------------------------------------
``fig_tracking_error.png``
    Deviation ``x - x_g``, ``y - y_g`` from ``r_g(t) = [t, cos t]`` against time
    (paper Fig. "Deviation from Desired Trajectory with time").
``fig_tracking_trajectory.png``
    Actual and desired trajectories in the plane (Fig. "Actual and Desired Trajectories").
``fig_obstacle_distance.png``
    ``||x - tau||`` against time for ``tau = [10, 20]``, ``o = [4, 6]``,
    ``d_c = 2``, from the origin (Fig. "Distance of the vehicle from desired goal location").
``fig_obstacle_path.png``
    The path around the obstacle (radius 1) with its safe-distance circle
    (Fig. "Vehicle Path in presence of Obstacle").
``fig_nintegrator_states.png``
    The four states of the canonical-form system steered from the origin to
    ``x_d = [5, 0, 0, 0]`` (Fig. "Time Evolution of the system states with time").

The paper does not state its initial conditions for the tracking example; we
start at :data:`TRACKING_START` (an offset of 2 m in each coordinate from
``r_g(0) = [0, 1]``, heading along +x).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.evaluation import (
    EpisodeResult,
    Trajectory,
    default_horizon,
    evaluate,
    make_expert_env,
    run_episode,
    short_name,
)

TRACKING = "fts_gym/UnicycleTracking-v0"
OBSTACLE = "fts_gym/ObstacleReaching-v0"
NINTEGRATOR = "fts_gym/NIntegrator-v0"
LINEAR = "fts_gym/LinearSystem-v0"

#: Initial ``(x, y, theta)`` of the tracking figures (the paper does not give one).
TRACKING_START = (-2.0, -1.0, 0.0)
#: Initial position of the obstacle figures (the paper's vehicle starts at the origin).
OBSTACLE_START = (0.0, 0.0)
#: Initial state of the canonical-form figure (the origin, target ``[5, 0, 0, 0]``).
NINTEGRATOR_START = (0.0, 0.0, 0.0, 0.0)
#: Control periods of the sweep (seconds).
SWEEP_DTS = (0.01, 0.02, 0.05, 0.1, 0.2)

PAPER_FIGURES = (
    "fig_tracking_error.png",
    "fig_tracking_trajectory.png",
    "fig_obstacle_distance.png",
    "fig_obstacle_path.png",
    "fig_nintegrator_states.png",
)

ENV_COLORS = {TRACKING: "tab:blue", OBSTACLE: "tab:red", NINTEGRATOR: "tab:green", LINEAR: "tab:purple"}


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - the plot extra is part of the test extra
        raise ImportError('matplotlib is not installed, run `pip install "fts_gym[plot]"`') from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    _pyplot().close(fig)
    return path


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


def _settle_line(ax: Any, ep: EpisodeResult) -> None:
    if math.isfinite(ep.time_to_goal):
        ax.axvline(
            ep.time_to_goal, color="0.4", ls=":", lw=1.2, label=f"settled at t = {ep.time_to_goal:.2f} s"
        )


# ---------------------------------------------------------------------- the paper's five figures
def fig_tracking(out_dir: Path) -> list[Path]:
    """Figures "Deviation from Desired Trajectory with time" and "Actual and Desired Trajectories"."""
    plt = _pyplot()
    ep, env = expert_rollout(TRACKING, TRACKING_START)
    tr = _trajectory(ep)
    ref = np.array([env.reference(t)[0] for t in tr.t])
    err = tr.state[:, :2] - ref

    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.plot(tr.t, err[:, 0], label=r"$x(t) - x_g(t)$")
    ax.plot(tr.t, err[:, 1], label=r"$y(t) - y_g(t)$")
    ax.axhline(0.0, color="k", lw=0.6)
    _settle_line(ax, ep)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("deviation [m]")
    ax.set_title(r"Deviation from desired trajectory $r_g(t) = [t, \cos t]$ (unicycle, Thm. PathUni)")
    ax.legend()
    ax.grid(alpha=0.3)
    paths = [_save(fig, out_dir / PAPER_FIGURES[0])]

    fig, ax = plt.subplots(figsize=(7, 4.2))
    fine = np.linspace(0.0, tr.t[-1], 400)
    desired = np.array([env.reference(t)[0] for t in fine])
    ax.plot(tr.state[:, 0], tr.state[:, 1], color="tab:blue", lw=3, alpha=0.8, label=r"actual $r(t)$")
    ax.plot(desired[:, 0], desired[:, 1], "k--", lw=1.3, label=r"desired $r_g(t) = [t, \cos t]$")
    ax.plot(*tr.state[0, :2], "o", color="tab:blue", label="start")
    ax.plot(*desired[0], "s", color="k", label=r"$r_g(0)$")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Actual and desired trajectories")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=4, fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out_dir / PAPER_FIGURES[1]))
    return paths


def fig_obstacle(out_dir: Path) -> list[Path]:
    """Figures "Distance of the vehicle from desired goal location" and "Vehicle Path in presence of Obstacle"."""
    plt = _pyplot()
    ep, env = expert_rollout(OBSTACLE, OBSTACLE_START)
    tr = _trajectory(ep)
    goal, obstacle = env.goal, env.obstacle

    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.plot(tr.t, tr.error, color="tab:red", label=r"$\|x(t) - \tau\|$")
    ax.axhline(0.0, color="k", lw=0.6)
    _settle_line(ax, ep)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("distance to goal [m]")
    ax.set_title(r"Distance from the goal $\tau = [10, 20]$ (barrier-function controller)")
    ax.legend()
    ax.grid(alpha=0.3)
    paths = [_save(fig, out_dir / PAPER_FIGURES[2])]

    fig, ax = plt.subplots(figsize=(5.5, 7))
    ax.add_patch(
        plt.Circle(
            obstacle,
            env.obstacle_radius,
            color="tab:red",
            alpha=0.8,
            label=f"obstacle (radius {env.obstacle_radius:g})",
        )
    )
    ax.add_patch(
        plt.Circle(
            obstacle,
            env.safe_distance,
            fill=False,
            ls="--",
            color="tab:orange",
            lw=1.5,
            label=f"safe distance $d_c = {env.safe_distance:g}$",
        )
    )
    ax.plot(tr.state[:, 0], tr.state[:, 1], color="tab:blue", lw=2, label="vehicle path")
    ax.plot(*tr.state[0], "o", color="tab:blue", label="start")
    ax.plot(*goal, "*", color="tab:green", ms=16, label=r"goal $\tau$")
    ax.plot(
        [tr.state[0, 0], goal[0]],
        [tr.state[0, 1], goal[1]],
        color="0.6",
        lw=0.8,
        ls=":",
        label="straight line",
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        f"Vehicle path around the obstacle\n(min clearance ||x-o|| - d_c = {ep.min_clearance:.3f} m)"
    )
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out_dir / PAPER_FIGURES[3]))
    return paths


def fig_nintegrator(out_dir: Path) -> list[Path]:
    """Figure "Time Evolution of the system states with time" (4 states, ``x_d = [5, 0, 0, 0]``)."""
    plt = _pyplot()
    ep, env = expert_rollout(NINTEGRATOR, NINTEGRATOR_START)
    tr = _trajectory(ep)
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for i in range(tr.state.shape[1]):
        line = ax.plot(tr.t, tr.state[:, i], lw=1.8, label=f"$x_{i + 1}$")[0]
        ax.axhline(env.target[i], color=line.get_color(), ls="--", lw=0.8, alpha=0.7)
    _settle_line(ax, ep)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("state")
    ax.set_title(r"States of the 4-state canonical system, $x_d = [5, 0, 0, 0]$ (dashed)")
    ax.legend(ncol=3, fontsize=8)
    ax.grid(alpha=0.3)
    return [_save(fig, out_dir / PAPER_FIGURES[4])]


def paper_figures(out_dir: str | Path) -> list[Path]:
    """The five figures of the paper's Simulations section (see the module docstring)."""
    out = Path(out_dir)
    return fig_tracking(out) + fig_obstacle(out) + fig_nintegrator(out)


# ---------------------------------------------------------------------- settling time vs bound
def settling_bound_figure(
    env_id: str, out_dir: str | Path, n_episodes: int = 64, seed: int = 0
) -> Path | None:
    """Scatter of measured ``time_to_goal`` against the expert's ``settling_time_bound`` over seeded initial states.

    Returns None (no figure) when the expert has no bound for any of the states.
    Episodes that never settle are drawn at the top edge as crosses.
    """
    plt = _pyplot()
    env, expert = make_expert_env(env_id)
    try:
        eps = evaluate(expert, env, n_episodes, seed=seed)
        horizon = env.spec.max_episode_steps * env.unwrapped.dt
        dt = env.unwrapped.dt
    finally:
        env.close()
    bound = np.array([e.settling_time_bound for e in eps])
    ttg = np.array([e.time_to_goal for e in eps])
    has = np.isfinite(bound)
    if not has.any():
        return None
    settled = has & np.isfinite(ttg)
    never = has & ~np.isfinite(ttg)
    fig, ax = plt.subplots(figsize=(5.5, 5))
    top = (
        max(float(np.nanmax(bound[has])), float(np.nanmax(ttg)) if np.isfinite(ttg).any() else 0.0, horizon)
        * 1.05
    )
    ax.plot([0, top], [0, top], "k--", lw=1, label="measured = bound")
    ax.scatter(
        bound[settled],
        ttg[settled],
        s=18,
        color=ENV_COLORS.get(env_id, "tab:blue"),
        label=f"settled ({settled.sum()})",
    )
    if never.any():
        ax.scatter(
            bound[never],
            np.full(never.sum(), horizon),
            marker="x",
            color="k",
            label=f"not settled within {horizon:g} s ({never.sum()})",
        )
    ax.axhline(horizon, color="0.6", lw=0.8, ls=":", label=f"episode end ({horizon:g} s)")
    above = int(np.sum(ttg[settled] > bound[settled]))
    ax.set_xlabel("theoretical settling-time bound at x(0) [s]")
    ax.set_ylabel("measured time_to_goal [s]")
    ax.set_title(
        f"{short_name(env_id)}: measured vs bound\n{settled.sum()} of {has.sum()} settled; "
        f"{above} above the bound (dt = {dt:g} s, tol = 0.05)",
        fontsize=10,
    )
    ax.set_xlim(0, top)
    ax.set_ylim(0, top)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    return _save(fig, Path(out_dir) / f"settling_vs_bound_{short_name(env_id)}.png")


def settling_bound_figures(out_dir: str | Path, n_episodes: int = 64, seed: int = 0) -> list[Path]:
    """:func:`settling_bound_figure` for every env whose expert has a bound."""
    import fts_gym

    paths = [settling_bound_figure(e, out_dir, n_episodes, seed) for e in fts_gym.ENV_IDS]
    return [p for p in paths if p is not None]


# ---------------------------------------------------------------------- control-period sweep
def dt_sweep(
    dts: Sequence[float] = SWEEP_DTS,
    n_episodes: int = 32,
    seed: int = 0,
    env_ids: Sequence[str] | None = None,
) -> dict[str, list[dict[str, Any]]]:
    """Evaluate each expert at each control period with the default horizon in seconds.

    Returns ``{env_id: [{"dt", "success_rate", "time_to_goal", "time_to_goal_ci",
    "residual_error", "chattering", "saturation"}, ...]}`` (medians over the paired episodes;
    ``time_to_goal`` over the settled ones).
    """
    import fts_gym
    from fts_gym.evaluation import summarize

    out: dict[str, list[dict[str, Any]]] = {}
    for env_id in env_ids or fts_gym.ENV_IDS:
        horizon = default_horizon(env_id)
        rows = []
        for dt in dts:
            env, expert = make_expert_env(env_id, {"dt": dt}, horizon=horizon)
            try:
                eps = evaluate(expert, env, n_episodes, seed=seed)
            finally:
                env.close()
            s = summarize(eps, n_boot=500, seed=seed)
            m = s["metrics"]
            rows.append(
                {
                    "dt": dt,
                    "horizon": horizon,
                    "success_rate": s["success_rate"],
                    "time_to_goal": m["time_to_goal"]["median"],
                    "time_to_goal_ci": m["time_to_goal"]["median_ci"],
                    "residual_error": m["residual_error"]["median"],
                    "residual_error_ci": m["residual_error"]["median_ci"],
                    "chattering": m["chattering"]["median"],
                    "saturation": m["saturation"]["median"],
                }
            )
        out[env_id] = rows
    return out


def dt_sweep_figure(
    out_dir: str | Path, dts: Sequence[float] = SWEEP_DTS, n_episodes: int = 32, seed: int = 0
) -> Path:
    """Four panels against ``dt``: success rate, median settling time, median residual error, median chattering.

    The numbers behind the figure go to ``dt_sweep.json`` next to it.
    """
    plt = _pyplot()
    data = dt_sweep(dts, n_episodes, seed)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5), sharex=True)
    (a_succ, a_ttg), (a_res, a_chat) = axes
    for env_id, rows in data.items():
        dt = np.array([r["dt"] for r in rows])
        kw = {"color": ENV_COLORS.get(env_id), "marker": "o", "label": short_name(env_id)}
        a_succ.plot(dt, [100 * r["success_rate"] for r in rows], **kw)
        ttg = np.array([r["time_to_goal"] for r in rows])
        ci = np.array([r["time_to_goal_ci"] for r in rows], dtype=float)
        a_ttg.errorbar(dt, ttg, yerr=[ttg - ci[:, 0], ci[:, 1] - ttg], capsize=3, **kw)
        a_res.plot(dt, [r["residual_error"] for r in rows], **kw)
        a_chat.plot(dt, [max(r["chattering"], 1e-12) for r in rows], **kw)
    tol_line = a_res.axhline(0.05, color="k", ls="--", lw=1, label="goal_tolerance 0.05")
    a_succ.set_ylabel("success rate [%] (settled, no collision)")
    a_succ.set_ylim(-5, 105)
    a_ttg.set_ylabel("median time_to_goal [s] (settled episodes)")
    a_res.set_ylabel("median residual error (max over last 20 %)")
    a_res.set_yscale("log")
    a_chat.set_ylabel("median chattering [input TV per s]")
    a_chat.set_yscale("log")
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    a_chat.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    a_chat.yaxis.set_major_formatter(ScalarFormatter())
    a_chat.yaxis.set_minor_formatter(NullFormatter())
    for ax in axes.flat:
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("control period dt [s] (same horizon in seconds)")
    a_succ.legend(fontsize=8)
    a_res.legend(handles=[tol_line], fontsize=8, loc="upper left")
    fig.suptitle(f"Experts under sampling: {n_episodes} paired initial states per point (seed {seed})")
    fig.tight_layout()
    from fts_gym.evaluation import write_summary_json

    write_summary_json(
        Path(out_dir) / "dt_sweep.json", {"n_episodes": n_episodes, "seed": seed, "results": data}
    )
    return _save(fig, Path(out_dir) / "dt_sweep.png")


# ---------------------------------------------------------------------- everything
def make_figures(
    out_dir: str | Path = "baselines/figures", which: str = "all", n_episodes: int = 64, seed: int = 0
) -> list[Path]:
    """Draw the figure groups ``"paper"``, ``"bounds"``, ``"sweep"`` (or ``"all"``) into ``out_dir``.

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
