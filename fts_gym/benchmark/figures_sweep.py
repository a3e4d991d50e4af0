"""The control-period sweep figure of ``fts-gym figures`` (``dt_sweep.png``, ``dt_sweep.json``).

Each expert evaluated at each control period of :data:`SWEEP_DTS` with the default horizon
in seconds (re-exported by :mod:`fts_gym.benchmark.plots`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.benchmark.figure_files import pyplot, save_figure
from fts_gym.benchmark.reporting import write_summary_json
from fts_gym.envs.registry import get_task, task_ids
from fts_gym.evaluation import default_horizon, evaluate, make_expert_env, short_name, summarize

#: Control periods of the sweep (seconds).
SWEEP_DTS = (0.01, 0.02, 0.05, 0.1, 0.2)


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

    out: dict[str, list[dict[str, Any]]] = {}
    for env_id in env_ids or task_ids():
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
    plt = pyplot()
    data = dt_sweep(dts, n_episodes, seed)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5), sharex=True)
    (a_succ, a_ttg), (a_res, a_chat) = axes
    for env_id, rows in data.items():
        dt = np.array([r["dt"] for r in rows])
        kw = {"color": get_task(env_id).color, "marker": "o", "label": short_name(env_id)}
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

    write_summary_json(
        Path(out_dir) / "dt_sweep.json", {"n_episodes": n_episodes, "seed": seed, "results": data}
    )
    return save_figure(fig, Path(out_dir) / "dt_sweep.png")
