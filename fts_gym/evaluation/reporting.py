"""Reports: episode CSV and summary JSON files, the baseline runner's output, text and Markdown tables, plots.

* ``episodes.csv`` / ``summary.json`` of one policy on one env
  (:func:`write_episodes_csv`, :func:`read_episodes_csv`, :func:`write_summary_json`),
  written by :func:`run_baseline` and printed side by side by :func:`format_table`;
* the expert-versus-PPO files of ``fts-gym compare`` (:func:`write_comparison_csv`,
  :func:`comparison_markdown`, :func:`write_plots`), which take the runs as
  :class:`PolicyRunLike` records (``fts_gym.training.compare.PolicyRun``).

Numbers are written by :func:`fts_gym._text.format_number`, JSON through
:func:`fts_gym._io.json_ready`. matplotlib is imported inside :func:`write_plots`.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import platform
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from fts_gym._io import atomic_write_bytes, atomic_write_json, atomic_write_text
from fts_gym._text import format_number, short_name
from fts_gym.evaluation.environments import make_expert_env
from fts_gym.evaluation.metrics import CSV_COLUMNS, EpisodeResult
from fts_gym.evaluation.rollouts import evaluate
from fts_gym.evaluation.statistics import bootstrap_ci, summarize

#: Extra columns of ``comparison.csv`` before :data:`~fts_gym.evaluation.metrics.CSV_COLUMNS`.
ID_COLUMNS = ("env_id", "policy", "kind", "train_seed", "train_timesteps")

#: Episodes per batch of :func:`run_baseline` (bounds the memory of the recorded samples).
BASELINE_BATCH = 1000

#: Metrics shown by :func:`format_table`, with their units.
TABLE_METRICS: tuple[tuple[str, str], ...] = (
    ("time_to_goal", "s"),
    ("settling_time_bound", "s"),
    ("final_error", ""),
    ("residual_error", ""),
    ("min_clearance", ""),
    ("cost", "steps"),
    ("effort", "u^2 s"),
    ("saturation", ""),
    ("chattering", "1/s"),
    ("return", ""),
)


# ---------------------------------------------------------------------- episodes.csv, summary.json
def _csv_row(ep: EpisodeResult) -> dict[str, Any]:
    """``ep.as_row()`` with floats written by ``repr`` (round trip exact, NaN as ``nan``)."""
    return {k: (repr(v) if isinstance(v, float) else v) for k, v in ep.as_row().items()}


def write_episodes_csv(path: str | os.PathLike[str], episodes: Iterable[EpisodeResult]) -> Path:
    """Write one row per episode with :data:`CSV_COLUMNS` (atomically: temp file + ``os.replace``).

    NaN is written as ``nan``; booleans as 0/1; ``initial_state`` as a JSON list.
    """
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(CSV_COLUMNS), lineterminator="\n")
    writer.writeheader()
    for ep in episodes:
        writer.writerow(_csv_row(ep))
    return atomic_write_text(path, buffer.getvalue())


def _parse_field(name: str, raw: str) -> Any:
    if name in ("episode", "seed", "steps"):
        return int(raw)
    if name in ("success", "collision"):
        return bool(int(raw))
    if name == "initial_state":
        return [float(v) for v in json.loads(raw)]
    return float(raw)


def read_episodes_csv(path: str | os.PathLike[str]) -> list[EpisodeResult]:
    """Read a file written by :func:`write_episodes_csv` back into :class:`EpisodeResult` objects."""
    names = [f.name for f in dataclasses.fields(EpisodeResult) if f.name != "trajectory"]
    out = []
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            values = {n: _parse_field(n, row["return" if n == "episode_return" else n]) for n in names}
            out.append(EpisodeResult(**values))
    return out


def write_summary_json(path: str | os.PathLike[str], summary: Mapping[str, Any]) -> Path:
    """Write ``summary`` as indented JSON (NaN and inf as ``null``, keys in their order), atomically."""
    return atomic_write_json(path, summary, sort_keys=False, null_nonfinite=True)


# ---------------------------------------------------------------------- baseline runs
def run_baseline(
    env_id: str,
    out_dir: str | os.PathLike[str] | None = None,
    n_episodes: int = 100,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    gains: Mapping[str, Any] | None = None,
    horizon: float | None = None,
    n_boot: int = 2000,
    progress: Callable[[EpisodeResult], None] | None = None,
) -> tuple[list[EpisodeResult], dict[str, Any]]:
    """Evaluate the expert of ``env_id`` and write ``episodes.csv`` and ``summary.json`` into ``out_dir``.

    The episodes run in lock step on the native vector env
    (``evaluate(..., batched=True)``, :data:`BASELINE_BATCH`
    at a time), with the same results as the single-env path.

    Parameters
    ----------
    env_id : str
        Registered id.
    out_dir : path, optional
        Output directory (created); nothing is written when None.
    n_episodes, seed, env_kwargs, gains, horizon, progress
        See :func:`~fts_gym.evaluation.rollouts.evaluate_expert`.
    n_boot : int
        Bootstrap resamples of :func:`~fts_gym.evaluation.statistics.summarize` (seeded with ``seed``).

    Returns
    -------
    episodes : list of EpisodeResult
    summary : dict
        :func:`~fts_gym.evaluation.statistics.summarize` output; ``metadata``
        records the id, kwargs, gains, seed, horizon and package version, so the
        run can be repeated.
    """
    from fts_gym import __version__

    env, expert = make_expert_env(env_id, env_kwargs, gains, horizon)  # checks the gains on the single env
    env.close()
    episodes = evaluate(
        expert,
        env_id,
        n_episodes,
        seed=seed,
        env_kwargs=env_kwargs,
        horizon=horizon,
        progress=progress,
        batched=True,
        batch_size=BASELINE_BATCH,
    )
    metadata = {
        "env_id": env_id,
        "policy": repr(expert),
        "env_kwargs": dict(env_kwargs or {}),
        "gains": dict(gains or {}),
        "seed": int(seed),
        "horizon": horizon,
        "fts_gym_version": __version__,
    }
    summary = summarize(episodes, n_boot=n_boot, seed=seed, metadata=metadata)
    if out_dir is not None:
        write_episodes_csv(Path(out_dir) / "episodes.csv", episodes)
        write_summary_json(Path(out_dir) / "summary.json", summary)
    return episodes, summary


# ---------------------------------------------------------------------- text table
def _table_number(x: float) -> str:
    return format_number(x, digits=3, digits_from_one=4)


def _success_text(summary: Mapping[str, Any], decimals: int = 0) -> str:
    """``rate% [lo, hi]`` of a summary's success rate and its interval."""
    lo, hi = summary["success_rate_ci"]
    return f"{100 * summary['success_rate']:.{decimals}f}% [{100 * lo:.0f}, {100 * hi:.0f}]"


def _table_cell(metric: Mapping[str, Any], name: str) -> str:
    cell = "-"
    if metric["n"]:
        lo, hi = metric["median_ci"]
        cell = f"{_table_number(metric['median'])} [{_table_number(lo)}, {_table_number(hi)}]"
    if name == "time_to_goal" and metric["n_nan"]:
        cell += f" ({metric['n_nan']} NaN)"
    return cell


def format_table(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """A plain-text table: one column per summary (labelled by its key), one row per metric.

    Each cell is ``median [lo, hi]`` (median and its bootstrap interval);
    ``time_to_goal`` adds ``(k NaN)`` when k episodes never settled.
    """
    labels = list(summaries)
    rows: list[list[str]] = [["", *labels]]
    rows.append(["episodes", *[str(summaries[k]["n_episodes"]) for k in labels]])
    rows.append(["success", *[_success_text(summaries[k]) for k in labels]])
    for name, unit in TABLE_METRICS:
        cells = [_table_cell(summaries[k]["metrics"][name], name) for k in labels]
        rows.append([f"{name} ({unit})" if unit else name, *cells])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [
        "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
        for r in rows
    ]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines) + "\nmedian [95% bootstrap CI]; '-' = not defined for this env/policy\n"


# ---------------------------------------------------------------------- expert versus PPO
class PolicyRunLike(Protocol):
    """What the comparison reports read of one policy's run (``fts_gym.training.compare.PolicyRun``)."""

    env_id: str
    policy: str
    kind: str
    episodes: list[Any]
    train_seed: int | None
    train_timesteps: int | None
    curve: list[dict[str, float]]
    train_wall_time: float | None


def write_comparison_csv(path: Path, runs: Sequence[PolicyRunLike]) -> Path:
    """One row per env x policy x episode: :data:`ID_COLUMNS` then :data:`CSV_COLUMNS`."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=[*ID_COLUMNS, *CSV_COLUMNS], lineterminator="\n")
    writer.writeheader()
    for run in runs:
        ids = {
            "env_id": run.env_id,
            "policy": run.policy,
            "kind": run.kind,
            "train_seed": "" if run.train_seed is None else run.train_seed,
            "train_timesteps": "" if run.train_timesteps is None else run.train_timesteps,
        }
        for ep in run.episodes:
            writer.writerow({**ids, **_csv_row(ep)})
    return atomic_write_text(path, text.getvalue())


def _cell(summary: Mapping[str, Any], name: str, stat: str = "median") -> str:
    """``stat [lo, hi]`` of metric ``name`` in a summary, ``-`` when no episode defines it."""
    m = summary["metrics"][name]
    if m["n"] == 0:
        return "-"
    lo, hi = m[f"{stat}_ci"]
    return f"{format_number(m[stat])} [{format_number(lo)}, {format_number(hi)}]"


def paired_time_ratio(ppo_runs: Sequence[PolicyRunLike], expert: PolicyRunLike) -> list[float]:
    """Per-episode ``time_to_goal(PPO) / time_to_goal(expert)`` over pairs where both settled in positive time."""
    by_episode = {ep.episode: ep for ep in expert.episodes}
    ratios = []
    for run in ppo_runs:
        for ep in run.episodes:
            ref = by_episode.get(ep.episode)
            if ref is None or ref.initial_state != ep.initial_state:
                continue
            if math.isfinite(ep.time_to_goal) and math.isfinite(ref.time_to_goal) and ref.time_to_goal > 0:
                ratios.append(ep.time_to_goal / ref.time_to_goal)
    return ratios


#: Rows of the per-env Markdown table that are one summary cell: label, metric, statistic.
_SUMMARY_ROWS: tuple[tuple[str, str, str], ...] = (
    ("settling-time bound (s)", "settling_time_bound", "median"),
    ("cost: violation steps, mean [CI]", "cost", "mean"),
)
_TAIL_ROWS: tuple[tuple[str, str, str], ...] = (
    ("effort (integral of squared input over time)", "effort", "median"),
    ("chattering (TV of u per s)", "chattering", "median"),
    ("saturation (fraction of steps)", "saturation", "median"),
    ("final error", "final_error", "median"),
    ("residual error (last 20%)", "residual_error", "median"),
    ("return, mean [CI]", "return", "mean"),
)


def _metrics_table(
    per_policy: Mapping[str, Any], expert_run: PolicyRunLike | None, ppo_runs: Sequence[PolicyRunLike]
) -> list[str]:
    """The side-by-side table of one env: a column per policy group (expert, PPO pooled)."""
    columns = [k for k in ("expert", "ppo") if k in per_policy]
    header = {"expert": "Expert", "ppo": f"PPO ({len(ppo_runs)} seeds)"}
    groups = {"expert": list(expert_run.episodes) if expert_run is not None else []}
    groups["ppo"] = [ep for r in ppo_runs for ep in r.episodes]

    def stat(name: str, statistic: str = "median") -> Callable[[str], str]:
        return lambda c: _cell(per_policy[c], name, statistic)

    def ttg(c: str) -> str:
        n_nan = per_policy[c]["metrics"]["time_to_goal"]["n_nan"]
        return _cell(per_policy[c], "time_to_goal") + (f" ({n_nan} not settled)" if n_nan else "")

    def violation_rate(c: str) -> str:
        return f"{100 * np.mean([ep.cost > 0 for ep in groups[c]]):.1f}%"

    def collisions(c: str) -> str:
        return f"{sum(bool(ep.collision) for ep in groups[c])} / {len(groups[c])}"

    cells: list[tuple[str, Callable[[str], str]]] = [
        ("success rate [95% CI]", lambda c: _success_text(per_policy[c], 1)),
        ("time to goal (s)", ttg),
        *[(label, stat(name, statistic)) for label, name, statistic in _SUMMARY_ROWS],
        ("violation rate (episodes with cost > 0)", violation_rate),
        ("min clearance (distance to obstacle - d_c)", stat("min_clearance")),
        ("collisions", collisions),
        *[(label, stat(name, statistic)) for label, name, statistic in _TAIL_ROWS],
    ]
    lines = ["| metric | " + " | ".join(header[c] for c in columns) + " |", "|---|" + "---|" * len(columns)]
    lines += [f"| {label} | " + " | ".join(fn(c) for c in columns) + " |" for label, fn in cells]
    return lines + [""]


def _ratio_lines(
    per_policy: Mapping[str, Any],
    expert_run: PolicyRunLike,
    ppo_runs: Sequence[PolicyRunLike],
    eval_seed: int,
) -> list[str]:
    """PPO / expert time to goal: the ratio of the medians and the paired per-episode ratio."""
    e = per_policy["expert"]["metrics"]["time_to_goal"]["median"]
    p = per_policy["ppo"]["metrics"]["time_to_goal"]["median"]
    ratio_of_medians = p / e if math.isfinite(e) and math.isfinite(p) and e > 0 else math.nan
    ratios = paired_time_ratio(ppo_runs, expert_run)
    lo, hi = bootstrap_ci(ratios, np.median, rng=eval_seed) if ratios else (math.nan, math.nan)
    median = float(np.median(ratios)) if ratios else math.nan
    return [
        f"Time to goal, PPO / expert: ratio of medians {format_number(ratio_of_medians)}; "
        f"paired per-episode ratio median {format_number(median)} "
        f"[{format_number(lo)}, {format_number(hi)}] over {len(ratios)} episode pairs where both settled (< 1: PPO is faster).",
        "",
    ]


def _seed_table(per_policy: Mapping[str, Any], ppo_runs: Sequence[PolicyRunLike]) -> list[str]:
    """One row per PPO training seed."""
    lines = [
        "| PPO seed | steps | train wall time (s) | success | time to goal (s) | return, mean |",
        "|---|---|---|---|---|---|",
    ]
    for r in ppo_runs:
        s = per_policy[r.policy]
        lines.append(
            f"| {r.train_seed} | {r.train_timesteps} | {format_number(r.train_wall_time)} | {100 * s['success_rate']:.0f}% | "
            f"{_cell(s, 'time_to_goal')} | {format_number(s['metrics']['return']['mean'])} |"
        )
    return lines + [""]


def _env_section(
    env_id: str, per_policy: Mapping[str, Any], runs: Sequence[PolicyRunLike], eval_seed: int
) -> list[str]:
    env_runs = [r for r in runs if r.env_id == env_id]
    expert_run = next((r for r in env_runs if r.kind == "expert"), None)
    ppo_runs = [r for r in env_runs if r.kind == "ppo"]
    lines = [f"## {env_id}", "", *_metrics_table(per_policy, expert_run, ppo_runs)]
    if "expert" in per_policy and "ppo" in per_policy and expert_run is not None:
        lines += _ratio_lines(per_policy, expert_run, ppo_runs, eval_seed)
    if ppo_runs:
        lines += _seed_table(per_policy, ppo_runs)
    return lines


def comparison_markdown(
    runs: Sequence[PolicyRunLike],
    summaries: Mapping[str, Mapping[str, Any]],
    wall_time: float,
    seeds: Sequence[int],
    episodes: int,
    eval_seed: int,
    command: str | None,
) -> str:
    """The tables of comparison.md: per env, expert and PPO (all seeds pooled) side by side."""
    lines = [
        "# Expert versus PPO",
        "",
        f"Command: `{command}`" if command else "Generated by `fts_gym.training.compare`.",
        "",
        f"Machine: {os.cpu_count()} CPU cores ({platform.machine()}, {platform.system()}), no GPU; "
        f"wall time {wall_time:.0f} s = {wall_time / 60:.1f} min (training and evaluation, as run).",
        "",
        f"Each policy ran {episodes} deterministic episodes; episode i of every policy starts from the same initial "
        f"state (reset seed {eval_seed} + i). PPO pools the {len(seeds)} training seeds {list(seeds)} "
        f"({len(seeds) * episodes} episodes). Cells: median [95% bootstrap CI] unless stated; "
        "time to goal = settling time (reach the goal tolerance and stay until the episode ends), over settled episodes.",
        "",
    ]
    for env_id, per_policy in summaries.items():
        lines += _env_section(env_id, per_policy, runs, eval_seed)
    lines += [
        "Plots: `time_to_goal.png` (distributions over the paired episodes), `learning_curves.png` "
        "(mean return and end-of-episode success of the training episodes of each PPO seed, i.e. of the stochastic "
        "policy while it learns, with the expert's deterministic level as a dashed line; the tables above are for the "
        "deterministic policies).",
        "",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------- plots
def _time_to_goal_boxes(ax: Any, env_id: str, env_runs: Sequence[PolicyRunLike]) -> None:
    data, labels = [], []
    for r in env_runs:
        ttg = [ep.time_to_goal for ep in r.episodes if math.isfinite(ep.time_to_goal)]
        missing = len(r.episodes) - len(ttg)
        data.append(ttg if ttg else [math.nan])
        label = "expert" if r.kind == "expert" else f"PPO s{r.train_seed}"
        labels.append(label + (f"\n({missing} unsettled)" if missing else ""))
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=45, fontsize=7, ha="right")
    ax.set_title(short_name(env_id), fontsize=9)
    ax.set_ylabel("time to goal (s)")
    ax.grid(alpha=0.3)


def _learning_curves(top: Any, bottom: Any, env_id: str, env_runs: Sequence[PolicyRunLike]) -> None:
    expert = next((r for r in env_runs if r.kind == "expert"), None)
    for r in env_runs:
        if r.kind != "ppo" or not r.curve:
            continue
        steps = [c["num_timesteps"] for c in r.curve]
        top.plot(steps, [c["ep_return_mean"] for c in r.curve], lw=1, label=f"PPO s{r.train_seed}")
        bottom.plot(steps, [c["success_rate"] for c in r.curve], lw=1)
    if expert is not None:
        top.axhline(
            np.mean([ep.episode_return for ep in expert.episodes]), color="k", ls="--", lw=1.2, label="expert"
        )
        bottom.axhline(np.mean([ep.success for ep in expert.episodes]), color="k", ls="--", lw=1.2)
    top.set_title(short_name(env_id), fontsize=9)
    top.set_yscale("symlog", linthresh=10.0)  # early divergent episodes reach -1e3 and below
    top.set_ylabel("training episode return\n(mean of last 100, symlog)", fontsize=8)
    bottom.set_ylabel("training episodes inside the\ntolerance at their end", fontsize=8)
    bottom.set_xlabel("env steps")
    bottom.set_ylim(-0.05, 1.05)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    top.legend(fontsize=7)


def write_plots(runs: Sequence[PolicyRunLike], out: Path) -> list[Path]:
    """``time_to_goal.png`` and ``learning_curves.png`` (matplotlib, Agg back end)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = list(dict.fromkeys(r.env_id for r in runs))
    files = []
    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.6), squeeze=False)
    for ax, env_id in zip(axes[0], envs):
        _time_to_goal_boxes(ax, env_id, [r for r in runs if r.env_id == env_id])
    fig.tight_layout()
    files.append(_save_figure(fig, out / "time_to_goal.png"))
    plt.close(fig)

    fig, axes = plt.subplots(2, len(envs), figsize=(4.2 * len(envs), 6.4), squeeze=False)
    for j, env_id in enumerate(envs):
        _learning_curves(axes[0][j], axes[1][j], env_id, [r for r in runs if r.env_id == env_id])
    fig.tight_layout()
    files.append(_save_figure(fig, out / "learning_curves.png"))
    plt.close(fig)
    return files


def _save_figure(fig: Any, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return atomic_write_bytes(path, buffer.getvalue())
