"""Figures of ``fts-gym compare``: learning curves and time to goal versus safety.

* :func:`learning_curves_figure` (``learning_curves.png``): per env, the training
  episode return and, below it, success against env steps for every learner
  kind and seed: the stochastic training episodes' success (thin) beside the
  deterministic evaluation success of each saved checkpoint (markers; the
  ``eval_curve`` of a run, :func:`fts_gym.training.checkpoint_eval.checkpoint_success_curve`),
  with a ring on the checkpoint evaluated when validation picked an earlier one than the last.
* :func:`tradeoff_figure` (``time_vs_safety.png``): per env, the median time to
  goal of each policy and seed against its violation rate (ObstacleReaching: the
  median minimum clearance ``min ||x - o|| - d_c``), experts, references and
  oracle marked.

matplotlib is imported inside the functions (the ``plot`` extra).
"""

from __future__ import annotations

import io
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.io import atomic_write_bytes
from fts_gym.core.text import short_name
from fts_gym.evaluation.comparison import REFERENCE_KINDS, kind_label, learner_kinds

#: Markers of the one-per-env policies (anything else of a reference kind: ``"P"``).
REFERENCE_MARKERS = {
    "expert": ("*", "k"),
    "expert_tuned": ("D", "0.35"),
    "exponential": ("s", "tab:brown"),
    "oracle": ("X", "tab:red"),
    "expert+filter": ("P", "tab:olive"),
}
#: Colours of learner kinds, in order of appearance.
LEARNER_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:cyan", "tab:pink")


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return atomic_write_bytes(path, buffer.getvalue())


def steps_label(x: float, _pos: Any = None) -> str:
    """Tick label of an env-step count: ``0``, ``250k``, ``1.5M``."""
    if x == 0:
        return "0"
    if abs(x) >= 1e6:
        return f"{x / 1e6:g}M"
    if abs(x) >= 1e3:
        return f"{x / 1e3:g}k"
    return f"{x:g}"


def _steps_axis(ax: Any) -> None:
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]))
    ax.xaxis.set_major_formatter(FuncFormatter(steps_label))


def _return_axis(ax: Any, values: Sequence[float]) -> None:
    """Symlog axis with at most ~5 labelled decades (``-1e4`` as ``-10k``)."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    ax.set_yscale("symlog", linthresh=10.0)
    finite = [v for v in values if math.isfinite(v)]
    if finite:
        lo, hi = min(finite), max(finite)
        decades = [d for d in range(1, 9) if 10**d <= max(abs(lo), abs(hi)) * 10]
        step = max(1, math.ceil(len(decades) / 4))
        ticks = sorted({0.0, *(-(10.0**d) for d in decades[::step] if -(10.0**d) >= lo * 10)})
        ticks += [10.0**d for d in decades[::step] if 10.0**d <= hi * 10]
        ax.set_yticks(sorted(set(ticks)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _p: steps_label(y)))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _learner_colors(runs: Sequence[Any]) -> dict[str, str]:

    return {kind: LEARNER_COLORS[i % len(LEARNER_COLORS)] for i, kind in enumerate(learner_kinds(runs))}


def _column(rows: Sequence[dict[str, Any]], key: str) -> list[float]:
    """``rows[i][key]`` as floats, NaN where missing (a rollout in which no episode ended)."""
    return [math.nan if row.get(key) is None else float(row[key]) for row in rows]


def _evaluated_earlier(run: Any) -> dict[str, Any] | None:
    """The evaluation-curve row of the checkpoint the comparison evaluated, if it is not the last one."""
    evals = getattr(run, "eval_curve", None) or []
    evaluated = getattr(run, "evaluated_timesteps", None)
    if not evals or evaluated is None:
        return None
    final = getattr(run, "train_timesteps", None) or max(int(row["num_timesteps"]) for row in evals)
    if evaluated == final:
        return None
    return next((row for row in evals if int(row["num_timesteps"]) == evaluated), None)


def _mark_earlier_checkpoint(ax: Any, run: Any, color: str) -> None:
    """Ring the checkpoint the comparison evaluated when it is not the last one (validation selection)."""
    row = _evaluated_earlier(run)
    if row is not None:
        ax.plot(
            [row["num_timesteps"]], [float(row["success_rate"])], "o", ms=9, mfc="none", mew=1.5, color=color
        )


def _curve_panels(
    top: Any, bottom: Any, env_id: str, env_runs: Sequence[Any], colors: dict[str, str]
) -> None:

    returns: list[float] = []
    seen: set[str] = set()
    for r in env_runs:
        if r.kind in REFERENCE_KINDS:
            continue
        color = colors[r.kind]
        label = None if r.kind in seen else kind_label(r.kind)
        seen.add(r.kind)
        if r.curve:
            steps = _column(r.curve, "num_timesteps")
            ret = _column(r.curve, "ep_return_mean")
            returns += ret
            top.plot(steps, ret, lw=1, color=color, alpha=0.8, label=label)
            bottom.plot(steps, _column(r.curve, "success_rate"), lw=0.8, color=color, alpha=0.35)
        evals = getattr(r, "eval_curve", None) or []
        if evals:
            bottom.plot(
                _column(evals, "num_timesteps"),
                _column(evals, "success_rate"),
                "o-",
                ms=3,
                lw=1.2,
                color=color,
            )
            _mark_earlier_checkpoint(bottom, r, color)
    expert = next((r for r in env_runs if r.kind == "expert"), None)
    if expert is not None:
        expert_return = float(np.mean([ep.episode_return for ep in expert.episodes]))
        returns.append(expert_return)
        top.axhline(expert_return, color="k", ls="--", lw=1.2, label="expert")
        bottom.axhline(np.mean([ep.success for ep in expert.episodes]), color="k", ls="--", lw=1.2)
    top.set_title(short_name(env_id), fontsize=10)
    _return_axis(top, returns)
    bottom.set_ylim(-0.05, 1.05)
    bottom.set_xlabel("env steps")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        _steps_axis(ax)
        ax.tick_params(labelsize=8)
    top.legend(fontsize=7, loc="best")


def learning_curves_figure(runs: Sequence[Any], path: Path) -> Path | None:
    """``learning_curves.png`` (see the module docstring); ``None`` when no run has a curve (``--pretrained``)."""
    from matplotlib.lines import Line2D

    envs = [e for e in dict.fromkeys(r.env_id for r in runs) if any(r.curve for r in runs if r.env_id == e)]
    if not envs:
        return None
    plt = _pyplot()
    colors = _learner_colors(runs)
    fig, axes = plt.subplots(2, len(envs), figsize=(3.6 * len(envs) + 0.8, 6.0), squeeze=False)
    for j, env_id in enumerate(envs):
        _curve_panels(axes[0][j], axes[1][j], env_id, [r for r in runs if r.env_id == env_id], colors)
    axes[0][0].set_ylabel("training episode return\n(mean of last 100, symlog)", fontsize=9)
    axes[1][0].set_ylabel("success rate", fontsize=9)
    handles = [
        Line2D([], [], color="0.4", lw=0.8, alpha=0.5, label="training episodes (stochastic actions)"),
        Line2D([], [], color="0.4", marker="o", ms=3, lw=1.2, label="checkpoint evaluation (deterministic)"),
        Line2D([], [], color="k", ls="--", lw=1.2, label="expert"),
    ]
    if any(_evaluated_earlier(r) for r in runs):
        handles.append(
            Line2D(
                [], [], color="0.4", marker="o", ms=9, mfc="none", mew=1.5, ls="none",
                label="evaluated checkpoint, when not the last (best on validation)",
            )
        )  # fmt: skip
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    written = _save(fig, path)
    plt.close(fig)
    return written


def _safety_x(env_id: str, episodes: Sequence[Any]) -> float:
    if "ObstacleReaching" in env_id:
        return float(np.nanmedian([ep.min_clearance for ep in episodes]))
    return float(np.mean([ep.cost > 0 for ep in episodes]))


def _median_time(episodes: Sequence[Any]) -> float:
    times = [ep.time_to_goal for ep in episodes if math.isfinite(ep.time_to_goal)]
    return float(np.median(times)) if times else math.nan


def _run_list(runs: Sequence[Any]) -> str:
    """``"oracle, PPO seeds 0, 4"``: reference policies by name, learner seeds grouped by kind."""

    names = [r.policy for r in runs if r.kind in REFERENCE_KINDS]
    kinds = dict.fromkeys(r.kind for r in runs if r.kind not in REFERENCE_KINDS)
    for kind in kinds:
        seeds = [str(r.train_seed) for r in runs if r.kind == kind]
        names.append(f"{kind_label(kind)} seed{'s' if len(seeds) > 1 else ''} {', '.join(seeds)}")
    return ", ".join(names)


def _tradeoff_panel(ax: Any, env_id: str, env_runs: Sequence[Any], colors: dict[str, str]) -> None:

    never = []
    seen: set[str] = set()
    for r in env_runs:
        x, y = _safety_x(env_id, r.episodes), _median_time(r.episodes)
        if not math.isfinite(y):
            never.append(r)
            continue
        if r.kind in REFERENCE_KINDS:
            marker, color = REFERENCE_MARKERS.get(r.policy, ("P", "0.5"))
            ax.scatter(
                [x], [y], marker=marker, s=110, color=color, edgecolor="k", lw=0.5, zorder=2, label=r.policy
            )
        else:
            label = None if r.kind in seen else kind_label(r.kind)
            seen.add(r.kind)
            ax.scatter(
                [x],
                [y],
                marker="o",
                s=26,
                color=colors[r.kind],
                edgecolor="w",
                lw=0.5,
                alpha=0.85,
                zorder=3,
                label=label,
            )
    obstacle = "ObstacleReaching" in env_id
    if obstacle:
        ax.axvline(0.0, color="tab:red", ls=":", lw=1)
        ax.set_xlabel(
            "median minimum clearance  min ||x - o|| - d_c\n(< 0: inside the safe distance)", fontsize=8
        )
    else:
        ax.set_xlabel("violation rate (episodes with cost > 0)", fontsize=8)
        ax.set_xlim(-0.05, 1.05)
        if not any(ep.cost > 0 for r in env_runs for ep in r.episodes):
            ax.text(
                0.5,
                0.5,
                "no policy violates\nthe constraint",
                transform=ax.transAxes,
                ha="center",
                color="0.4",
            )
    title = short_name(env_id)
    if never:
        title += "\n" + textwrap.shorten("never settle: " + _run_list(never), width=48, placeholder=" ...")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=8)
    ax.legend(fontsize=7, loc="best")


def tradeoff_figure(runs: Sequence[Any], path: Path) -> Path:
    """``time_vs_safety.png``: per env, median time to goal against safety, one point per policy and seed."""
    plt = _pyplot()
    envs = list(dict.fromkeys(r.env_id for r in runs))
    colors = _learner_colors(runs)
    fig, axes = plt.subplots(1, len(envs), figsize=(3.6 * len(envs) + 0.8, 3.9), squeeze=False)
    for ax, env_id in zip(axes[0], envs):
        _tradeoff_panel(ax, env_id, [r for r in runs if r.env_id == env_id], colors)
    axes[0][0].set_ylabel("median time to goal (s)", fontsize=9)
    fig.tight_layout()
    written = _save(fig, path)
    plt.close(fig)
    return written
