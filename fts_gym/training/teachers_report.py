"""Tables of the teachers study (:mod:`fts_gym.training.teachers`): teachers.csv, teachers.json, teachers.md.

Per env and learner, across the training seeds: the success rate over all final episodes
(Wilson interval) and the IQM across seeds of each seed's success rate and median time to goal
(stratified bootstrap, :func:`fts_gym.evaluation.statistics.stratified_iqm`); for
ObstacleReaching the violation rate (episodes with ``cost > 0``, Wilson); the env steps and wall
time until the probe success first reached 90% per seed. The *tenth* check compares, seed by
seed, the warm-started run's total env steps to 90% (dataset plus PPO) with a tenth of the
scratch run's bracket ``(lower, upper]``: ``yes`` when below a tenth of ``lower`` (shown),
``bracket`` when only below a tenth of ``upper`` (the scratch run's checkpoints are too coarse to
tell), ``no`` otherwise or when the warm run never reached 90%.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.io import atomic_write_json, atomic_write_text
from fts_gym.core.paths import portable_path
from fts_gym.core.text import short_name
from fts_gym.datasets.files import COMMITTED_ROOT
from fts_gym.evaluation.statistics import rate_summary, stratified_iqm
from fts_gym.training.teachers import METHODS, TARGET, Record, StudyPlan

CSV_FIELDS = (
    "env_id",
    "method",
    "seed",
    "success_rate",
    "time_to_goal_median",
    "violation_rate",
    "env_steps",
    "dataset_steps",
    "wall_time",
    "steps_to_90_lower",
    "steps_to_90",
    "wall_to_90",
    "min_success_after_90",
    "final_probe_success",
    "run_dir",
    "evaluated_timesteps",
)


def record_row(r: Record) -> dict[str, Any]:
    """One CSV row of a record (NaN/empty where a quantity does not exist)."""
    lower, upper = r.steps_to_target()
    ttg = [ep.time_to_goal for ep in r.episodes]
    return {
        "env_id": r.env_id,
        "method": r.method,
        "seed": r.seed,
        "success_rate": float(np.mean([ep.success for ep in r.episodes])),
        "time_to_goal_median": float(np.nanmedian(ttg)) if np.isfinite(ttg).any() else math.nan,
        "violation_rate": float(np.mean([ep.cost > 0 for ep in r.episodes])),
        "env_steps": r.env_steps,
        "dataset_steps": r.dataset_steps,
        "wall_time": round(r.wall_time, 3),
        "steps_to_90_lower": "" if lower is None else lower,
        "steps_to_90": "" if upper is None else upper,
        "wall_to_90": "" if r.wall_to_target() is None else round(float(r.wall_to_target() or 0.0), 3),
        "min_success_after_90": "" if r.min_after_target() is None else r.min_after_target(),
        "final_probe_success": r.probes[-1][1] if r.probes else "",
        "run_dir": portable_path(r.run_dir) if r.run_dir else "",
        "evaluated_timesteps": "" if r.evaluated_timesteps is None else r.evaluated_timesteps,
    }


def _median_or_nan(values: Sequence[float]) -> float:
    return float(np.median(values)) if len(values) else math.nan


def _reach_summary(records: Sequence[Record]) -> dict[str, Any]:
    """Steps and wall time to 90% per seed, and their medians over the seeds that got there."""
    reached = [r.steps_to_target() for r in records]
    uppers = [u for _, u in reached if u is not None]
    walls = [w for w in (r.wall_to_target() for r in records) if w is not None]
    return {
        "seeds_reaching_90": len(uppers),
        "steps_to_90": [u for _, u in reached],
        "steps_to_90_lower": [lo for lo, _ in reached],
        "steps_to_90_median": _median_or_nan(uppers),
        "wall_to_90_median": _median_or_nan(walls),
        "env_steps_median": _median_or_nan([r.env_steps for r in records]),
    }


def _evaluated(records: Sequence[Record]) -> dict[str, Any]:
    """A PPO learner's evaluated checkpoint and PPO steps per seed (nothing for the clones)."""
    if all(r.evaluated_timesteps is None for r in records):
        return {}
    return {
        "evaluated_timesteps": [r.evaluated_timesteps for r in records],
        "trained_timesteps": [r.env_steps - r.dataset_steps for r in records],
    }


def _summary(records: Sequence[Record]) -> dict[str, Any]:
    episodes = [ep for r in records for ep in r.episodes]
    return {
        "seeds": [r.seed for r in records],
        "success": rate_summary([ep.success for ep in episodes]),
        "success_iqm": stratified_iqm([[float(ep.success) for ep in r.episodes] for r in records], np.mean),
        "time_to_goal_iqm": stratified_iqm(
            [[ep.time_to_goal for ep in r.episodes] for r in records], np.nanmedian
        ),
        "violation": rate_summary([ep.cost > 0 for ep in episodes]),
        **_reach_summary(records),
        **_evaluated(records),
    }


def tenth_check(warm: Record, scratch: Record, count_dataset: bool = True) -> str:
    """``yes``, ``bracket`` or ``no`` (module docstring); ``count_dataset=False``: PPO's own steps only."""
    _, warm_steps = warm.steps_to_target()
    if warm_steps is not None and not count_dataset:
        warm_steps -= warm.dataset_steps
    lower, upper = scratch.steps_to_target()
    if warm_steps is None:
        return "no"
    if lower is None:  # scratch never reached 90%: its whole budget is a lower bound
        return "yes" if warm_steps <= scratch.env_steps / 10 else "no"
    if warm_steps <= lower / 10:
        return "yes"
    return "bracket" if upper is not None and warm_steps <= upper / 10 else "no"


def summarize_study(records: Sequence[Record]) -> dict[str, Any]:
    """``{env: {"methods": {method: summary}, "tenth": {seed: check}}}``."""
    out: dict[str, Any] = {}
    for env_id in dict.fromkeys(r.env_id for r in records):
        rows = [r for r in records if r.env_id == env_id]
        methods = {
            m: _summary([r for r in rows if r.method == m])
            for m in METHODS
            if any(r.method == m for r in rows)
        }
        by_seed = {(r.method, r.seed): r for r in rows}
        pairs = [
            (str(seed), by_seed[("ppo+bc", seed)], by_seed[("ppo", seed)])
            for seed in sorted({r.seed for r in rows})
            if ("ppo+bc", seed) in by_seed and ("ppo", seed) in by_seed
        ]
        tenth = {seed: tenth_check(warm, scratch) for seed, warm, scratch in pairs}
        tenth_ppo = {seed: tenth_check(warm, scratch, count_dataset=False) for seed, warm, scratch in pairs}
        out[env_id] = {"methods": methods, "tenth": tenth, "tenth_ppo_steps_only": tenth_ppo}
    return out


def _pct(rate: dict[str, Any]) -> str:
    lo, hi = rate["ci"]
    return f"{100 * rate['rate']:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]"


def _iqm(entry: dict[str, Any], scale: float = 1.0, digits: str = ".3g") -> str:
    if not math.isfinite(entry["iqm"]):
        return "-"
    lo, hi = entry["ci"]
    return f"{scale * entry['iqm']:{digits}} [{scale * lo:{digits}}, {scale * hi:{digits}}]"


def _steps(summary: dict[str, Any]) -> str:
    cells = []
    for lo, up in zip(summary["steps_to_90_lower"], summary["steps_to_90"]):
        cells.append("never" if up is None else (f"{up}" if lo == up else f"({lo}, {up}]"))
    return "; ".join(cells)


def _where(path: Path) -> str:
    """``path``, relative to the package's parent where it lies inside it (the committed datasets)."""

    try:
        return str(Path(path).resolve().relative_to(COMMITTED_ROOT.parents[2]))
    except ValueError:
        return str(path)


def _datasets(plan: StudyPlan) -> str:
    sizes = [f"{short_name(e)} {n} episodes ({steps} steps)" for e, (n, steps) in plan.dataset_sizes.items()]
    return ", ".join(sizes) if sizes else "none read"


def study_markdown(plan: StudyPlan, summary: dict[str, Any], wall_time: float) -> str:
    """teachers.md: one table per env, then the tenth check."""
    lines = [
        "# The experts as teachers: BC, DAgger, PPO from scratch, PPO from BC",
        "",
        f"Command: `{plan.command}` ({wall_time / 60:.1f} min). Seeds {', '.join(map(str, plan.seeds))}; "
        f"final evaluation: {plan.episodes} deterministic episodes per seed on the comparison's seeds "
        f"(1_000_000 + i); steps to 90%: first checkpoint whose {plan.probe_episodes} deterministic probe "
        f"episodes (seeds 2_000_000 + i) reach {100 * TARGET:.0f}% success. Datasets (`{_where(plan.datasets)}`, checked against "
        f"a re-collection from their metadata): {_datasets(plan)}. "
        "PPO from scratch = the committed comparison's runs (train/models), evaluated, not retrained; "
        "its steps to 90% are brackets (previous checkpoint, checkpoint] at its ~10% checkpoint spacing. "
        "PPO from BC: fts-gym train --init bc:<dataset> for a tenth of the scratch budget, a checkpoint "
        "per rollout; its step 0 is the clone; its env steps include the dataset's. The final evaluation of a "
        "PPO run is of the checkpoint `fts-gym compare` evaluates (the latest with the highest validation "
        "success), listed below each table.",
        "",
    ]
    for env_id, entry in summary.items():
        lines += [
            f"## {short_name(env_id)}",
            "",
            "| learner | success (all episodes, Wilson) | success IQM over seeds | time to goal (s), IQM of seed medians "
            "| violation rate | seeds at 90% | env steps to 90% per seed | median wall to 90% (s) | env steps used (median) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for method, s in entry["methods"].items():
            violation = _pct(s["violation"]) if "Obstacle" in env_id else "-"
            lines.append(
                f"| {method} | {_pct(s['success'])} | {_iqm(s['success_iqm'], 100, '.0f')} "
                f"| {_iqm(s['time_to_goal_iqm'])} | {violation} | {s['seeds_reaching_90']}/{len(s['seeds'])} "
                f"| {_steps(s)} | {s['wall_to_90_median']:.1f} | {s['env_steps_median']:.0f} |"
            )
        tenth = ", ".join(f"seed {k}: {v}" for k, v in entry["tenth"].items())
        only = ", ".join(f"seed {k}: {v}" for k, v in entry["tenth_ppo_steps_only"].items())
        evaluated = "; ".join(
            f"{method} "
            + ", ".join(f"{e} of {t}" for e, t in zip(s["evaluated_timesteps"], s["trained_timesteps"]))
            for method, s in entry["methods"].items()
            if "evaluated_timesteps" in s
        )
        lines += [
            "",
            f"PPO from BC at 90% within a tenth of PPO from scratch's steps, the dataset's steps counted: {tenth}; "
            f"PPO's own steps only: {only}.",
            "",
        ]
        if evaluated:
            lines += [f"Evaluated checkpoints (steps of the run's PPO steps, per seed): {evaluated}.", ""]
    return "\n".join(lines) + "\n"


def write_study(plan: StudyPlan, records: Sequence[Record], wall_time: float) -> dict[str, Path]:
    """Write teachers.csv, teachers.json and teachers.md into ``plan.results``; return their paths."""
    summary = summarize_study(records)
    out = Path(plan.results)
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=CSV_FIELDS, lineterminator="\n")
    writer.writeheader()
    for r in records:
        writer.writerow(record_row(r))
    paths = {"csv": out / "teachers.csv", "json": out / "teachers.json", "md": out / "teachers.md"}
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(paths["csv"], text.getvalue())
    atomic_write_json(
        paths["json"],
        {
            "command": plan.command,
            "wall_time": wall_time,
            "settings": {
                "seeds": list(plan.seeds),
                "datasets": _where(plan.datasets),
                "dataset_sizes": {env: list(size) for env, size in plan.dataset_sizes.items()},
                "episodes": plan.episodes,
                "probe_episodes": plan.probe_episodes,
                "dagger_rounds": plan.dagger_rounds,
                "dagger_epochs": plan.dagger_epochs,
                "warm_fraction": plan.warm_fraction,
                "init_options": plan.init_options,
                "target": TARGET,
            },
            "summary": summary,
            "probes": [
                {
                    "env_id": r.env_id,
                    "method": r.method,
                    "seed": r.seed,
                    "probes": [list(p) for p in r.probes],
                }
                for r in records
            ],
        },
    )
    atomic_write_text(paths["md"], study_markdown(plan, summary, wall_time))
    return paths
