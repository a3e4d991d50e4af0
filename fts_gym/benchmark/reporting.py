"""Reports: episode CSV and summary JSON files, the baseline runner's output, text and Markdown tables, plots.

* ``episodes.csv`` / ``summary.json`` of one policy on one env
  (:func:`write_episodes_csv`, :func:`read_episodes_csv`, :func:`write_summary_json`),
  written by :func:`run_baseline` and printed side by side by :func:`format_table`;
* the files of ``fts-gym compare``: :func:`write_comparison_csv`,
  :func:`read_comparison` (the runs back from a results folder, to rebuild its
  tables without training) and :func:`write_plots` here; the summaries and Markdown tables
  (:func:`comparison_summaries`, :func:`across_seeds`, :func:`comparison_markdown`,
  :func:`paired_time_ratio`, :class:`PolicyRunLike`) live in
  :mod:`fts_gym.evaluation.comparison` and are re-exported here.

Numbers are written by :func:`fts_gym.core.text.format_number`, JSON through
:func:`fts_gym.core.io.json_ready`. matplotlib is imported inside :func:`write_plots`.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym._version import __version__
from fts_gym.benchmark.comparison_tables import comparison_markdown
from fts_gym.benchmark.figures_comparison import learning_curves_figure
from fts_gym.core.io import atomic_write_bytes, atomic_write_json, atomic_write_text
from fts_gym.core.text import format_number, short_name
from fts_gym.evaluation.comparison import (
    REFERENCE_KINDS,
    PolicyRunLike,
    across_seeds,
    comparison_summaries,
    kind_label,
    paired_time_ratio,
)
from fts_gym.evaluation.environments import make_expert_env
from fts_gym.evaluation.limits import limit_columns, limit_summary, ratios_to_limit
from fts_gym.evaluation.metrics import CSV_COLUMNS, EpisodeResult
from fts_gym.evaluation.rollouts import evaluate
from fts_gym.evaluation.settling import episode_settling_times, settling_summary
from fts_gym.evaluation.statistics import summarize

__all__ = [
    "ID_COLUMNS",
    "BASELINE_BATCH",
    "TABLE_METRICS",
    "PolicyRunLike",
    "across_seeds",
    "comparison_markdown",
    "comparison_summaries",
    "format_table",
    "paired_time_ratio",
    "read_comparison",
    "read_episodes_csv",
    "run_baseline",
    "write_comparison_csv",
    "write_episodes_csv",
    "write_plots",
    "write_summary_json",
]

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


def write_episodes_csv(
    path: str | os.PathLike[str],
    episodes: Iterable[EpisodeResult],
    extra_columns: Mapping[str, Sequence[float]] | None = None,
) -> Path:
    """Write one row per episode with :data:`CSV_COLUMNS` (atomically: temp file + ``os.replace``).

    NaN is written as ``nan``; booleans as 0/1; ``initial_state`` as a JSON list.
    ``extra_columns`` (name -> one float per episode) are appended after them
    (``exact_settling_time`` of :func:`run_baseline`); :func:`read_episodes_csv` ignores them.
    """
    rows = [_csv_row(ep) for ep in episodes]
    extra = dict(extra_columns or {})
    for name, values in extra.items():
        if name in CSV_COLUMNS or len(values) != len(rows):
            raise ValueError(
                f"extra column {name!r}: needs a new name and {len(rows)} values, got {len(values)}"
            )
        for row, v in zip(rows, values):
            row[name] = repr(float(v))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=[*CSV_COLUMNS, *extra], lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow(row)
    return atomic_write_text(path, buffer.getvalue())


def _parse_field(name: str, raw: str) -> Any:
    if name in ("episode", "seed", "steps"):
        return int(raw)
    if name in ("success", "collision"):
        return bool(int(raw))
    if name == "initial_state":
        return [float(v) for v in json.loads(raw)]
    return float(raw)


def _episode_from_row(row: Mapping[str, str]) -> EpisodeResult:
    names = [f.name for f in dataclasses.fields(EpisodeResult) if f.name != "trajectory"]
    return EpisodeResult(**{n: _parse_field(n, row["return" if n == "episode_return" else n]) for n in names})


def read_episodes_csv(path: str | os.PathLike[str]) -> list[EpisodeResult]:
    """Read a file written by :func:`write_episodes_csv` back into :class:`EpisodeResult` objects."""
    with open(path, newline="", encoding="utf-8") as fh:
        return [_episode_from_row(row) for row in csv.DictReader(fh)]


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
    limits: Mapping[int, Any] | None = None,
) -> tuple[list[EpisodeResult], dict[str, Any]]:
    """Evaluate the expert of ``env_id`` and write ``episodes.csv`` and ``summary.json`` into ``out_dir``.

    The episodes run in lock step on the native vector env
    (``evaluate(..., batched=True)``, :data:`BASELINE_BATCH`
    at a time), with the same results as the single-env path. Besides the
    metrics, each episode gets its ``exact_settling_time`` (last column of
    ``episodes.csv``): the continuous-time, unclipped loop's time to zero error from
    the episode's start (:mod:`fts_gym.evaluation.settling`), which is what
    ``settling_time_bound`` bounds, unlike ``time_to_goal`` (sampled, clipped loop, time
    to stay within ``goal_tolerance``).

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
    limits : mapping, optional
        ``{episode: EpisodeLimit}``, the minimum-time brackets of these episodes
        (:mod:`fts_gym.evaluation.limits`): adds the columns ``limit_lower``, ``limit_upper``
        and ``ratio_to_limit`` after ``exact_settling_time`` and ``ratio_to_limit``
        (:func:`~fts_gym.evaluation.limits.limit_ratio_summary`) to the summary.

    Returns
    -------
    episodes : list of EpisodeResult
    summary : dict
        :func:`~fts_gym.evaluation.statistics.summarize` output; ``metadata``
        records the id, kwargs, gains, seed, horizon and package version, so the
        run can be repeated; ``exact_settling_time`` is
        :func:`~fts_gym.evaluation.settling.settling_summary` (median, range, ratio to the bound).
    """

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
    exact, bound = episode_settling_times(env_id, episodes, env_kwargs, gains)  # unclipped, continuous time
    summary["exact_settling_time"] = settling_summary(exact, bound)
    columns: dict[str, list[float]] = {"exact_settling_time": list(exact)}
    if limits is not None:
        columns.update(limit_columns(episodes, limits))
        summary.update(limit_summary(episodes, limits, n_boot, seed))
    if out_dir is not None:
        write_episodes_csv(Path(out_dir) / "episodes.csv", episodes, columns)
        write_summary_json(Path(out_dir) / "summary.json", summary)
    return episodes, summary


# ---------------------------------------------------------------------- text table
def _table_number(x: float) -> str:
    return format_number(x, digits=3, digits_from_one=4)


def _rate_text(rate: Mapping[str, Any]) -> str:
    """``rate% [lo, hi]`` of a summary's rate entry and its Wilson interval (in percent, one decimal)."""
    lo, hi = rate["ci"]
    return f"{100 * rate['rate']:.0f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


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

    Rates (success; violation = episodes with ``cost > 0``) are ``rate% [lo, hi]``
    with Wilson intervals; every other cell is ``median [lo, hi]`` (median and
    its percentile-bootstrap interval); ``time_to_goal`` adds ``(k NaN)`` when
    k episodes never settled.
    """
    labels = list(summaries)
    rows: list[list[str]] = [["", *labels]]
    rows.append(["episodes", *[str(summaries[k]["n_episodes"]) for k in labels]])
    for rate in ("success", "violation", "stall"):
        rows.append([rate, *[_rate_text(summaries[k]["rates"][rate]) for k in labels]])
    for name, unit in TABLE_METRICS:
        cells = [_table_cell(summaries[k]["metrics"][name], name) for k in labels]
        rows.append([f"{name} ({unit})" if unit else name, *cells])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [
        "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
        for r in rows
    ]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines) + (
        "\nrates: % [95% Wilson interval]; metrics: median [95% percentile-bootstrap CI]; "
        "'-' = not defined for this env/policy\n"
    )


# ---------------------------------------------------------------------- expert versus learners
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


def read_comparison(results: str | os.PathLike[str]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Read back the runs of a ``fts-gym compare`` results folder (no training, no model files).

    Parameters
    ----------
    results : path-like
        Folder holding ``comparison.csv`` (:func:`write_comparison_csv`) and
        ``comparison.json`` (for the training records and the run's settings).

    Returns
    -------
    runs : list of dict
        Per env x policy, in file order, the fields of
        ``fts_gym.training.compare.PolicyRun`` (``env_id, policy, kind, episodes,
        train_seed, train_timesteps, curve, train_wall_time``, and for learners
        ``eval_curve, evaluated_timesteps``): ``PolicyRun(**run)``.
    settings : dict
        ``comparison.json`` without its summaries (``wall_time, seeds, episodes,
        eval_seed, command, training``).
    """
    folder = Path(results)
    settings = json.loads((folder / "comparison.json").read_text(encoding="utf-8"))
    settings.pop("summaries", None)
    training = {(t["env_id"], t["policy"]): t for t in settings.get("training", [])}
    runs: dict[tuple[str, str], dict[str, Any]] = {}
    with open(folder / "comparison.csv", newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            key = (row["env_id"], row["policy"])
            if key not in runs:
                record = training.get(key, {})
                runs[key] = {
                    "env_id": row["env_id"],
                    "policy": row["policy"],
                    "kind": row["kind"],
                    "episodes": [],
                    "train_seed": int(row["train_seed"]) if row["train_seed"] else None,
                    "train_timesteps": int(row["train_timesteps"]) if row["train_timesteps"] else None,
                    "curve": list(record.get("curve", [])),
                    "train_wall_time": record.get("train_wall_time"),
                }
                if record:  # a learner: its checkpoint evaluation and the checkpoint evaluated
                    runs[key]["eval_curve"] = list(record.get("eval_curve", []))
                    # Files written before the checkpoint selection evaluated the final model.
                    runs[key]["evaluated_timesteps"] = record.get(
                        "evaluated_timesteps", record.get("num_timesteps")
                    )
            runs[key]["episodes"].append(_episode_from_row(row))
    return list(runs.values()), settings


# ---------------------------------------------------------------------- plots
def _time_to_goal_boxes(ax: Any, env_id: str, env_runs: Sequence[PolicyRunLike]) -> None:
    data, labels = [], []
    for r in env_runs:
        ttg = [ep.time_to_goal for ep in r.episodes if math.isfinite(ep.time_to_goal)]
        missing = len(r.episodes) - len(ttg)
        data.append(ttg if ttg else [math.nan])
        labels.append(_plot_label(r) + (f"\n({missing} unsettled)" if missing else ""))
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=45, fontsize=7, ha="right")
    ax.set_title(short_name(env_id), fontsize=9)
    ax.set_ylabel("time to goal (s)")
    ax.grid(alpha=0.3)


def _plot_label(run: PolicyRunLike) -> str:
    """``expert``, a reference policy's name, or ``PPO s0`` / ``SAC s1`` for a learner seed."""

    return run.policy if run.kind in REFERENCE_KINDS else f"{kind_label(run.kind)} s{run.train_seed}"


def _limit_ratio_strips(ax: Any, env_id: str, env_runs: Sequence[PolicyRunLike], limits: Any) -> None:
    """Per policy, the per-episode time to goal / lower bound (box and jittered points; 1 = the limit)."""

    data = [ratios_to_limit(r, limits) for r in env_runs]
    ax.boxplot([d if d else [math.nan] for d in data], showfliers=False)
    gen = np.random.default_rng(0)
    for i, d in enumerate(data, 1):
        ax.plot(i + gen.uniform(-0.15, 0.15, len(d)), d, ".", ms=3, alpha=0.5, color="C0")
    ax.axhline(1.0, color="k", ls="--", lw=1)
    ax.set_xticks(
        range(1, len(env_runs) + 1), [_plot_label(r) for r in env_runs], rotation=45, fontsize=7, ha="right"
    )
    ax.set_title(short_name(env_id) + ("" if any(data) else " (no bracket)"), fontsize=9)
    ax.set_ylabel("time to goal / minimum-time lower bound")
    if any(data):
        ax.set_yscale("log")
    ax.grid(alpha=0.3)


def write_plots(
    runs: Sequence[PolicyRunLike], out: Path, limits: Mapping[str, Any] | None = None
) -> list[Path]:
    """``time_to_goal.png``, ``learning_curves.png`` and, with ``limits``, ``time_to_limit.png`` (matplotlib, Agg).

    ``learning_curves.png`` (:func:`fts_gym.benchmark.figures_comparison.learning_curves_figure`) is
    left out when no run has a training curve (``compare --pretrained``).

    ``limits`` is per env ``{episode: EpisodeLimit}``
    (:func:`fts_gym.evaluation.limits.resolve_limits`); ``time_to_limit.png`` has a
    panel per env with each policy's per-episode ratio to the physical limit.
    """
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

    curves = learning_curves_figure(runs, out / "learning_curves.png")
    files += [] if curves is None else [curves]

    if limits is not None:
        fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.8), squeeze=False)
        for ax, env_id in zip(axes[0], envs):
            env_runs = [r for r in runs if r.env_id == env_id]
            _limit_ratio_strips(ax, env_id, env_runs, limits.get(env_id))
        fig.tight_layout()
        files.append(_save_figure(fig, out / "time_to_limit.png"))
        plt.close(fig)
    return files


def _save_figure(fig: Any, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return atomic_write_bytes(path, buffer.getvalue())
