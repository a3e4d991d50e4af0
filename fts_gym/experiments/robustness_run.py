"""``fts-gym robustness``: the policies of a sweep (experts, trained PPO runs) and its files.

:func:`run_robustness` builds, per env, the paper-gain and tuned experts (on the
nominal model) and loads the PPO runs found under the models folders
(:func:`~fts_gym.experiments.robustness.find_runs`: the nominal ``ppo`` run of the
lowest seed, and ``ppo_dr[<kind>]`` for a run trained on a perturbed env; of each run the
checkpoint ``fts-gym compare`` evaluates,
:func:`~fts_gym.training.checkpoint_eval.evaluated_checkpoint`, named in the policy's
description), runs
:func:`~fts_gym.experiments.robustness.sweep` for each kind, and writes
``<env>.csv``, ``<env>.json`` (rows, command, wall time, machine), ``<env>.md`` (a table per kind) and the
figure ``<env>.png`` (:func:`fts_gym.benchmark.figures_robustness.robustness_figure`).
"""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from fts_gym.benchmark.figures_robustness import robustness_figure
from fts_gym.core.io import atomic_write_json, atomic_write_text
from fts_gym.core.text import short_name
from fts_gym.evaluation.environments import make_env
from fts_gym.experiments.robustness import (
    find_runs,
    predicted_neighbourhood,
    sweep,
    sweep_markdown,
    write_sweep_csv,
)
from fts_gym.tasks.experts import make_expert
from fts_gym.training.checkpoint_eval import checkpoint_label, evaluated_checkpoint
from fts_gym.training.predictor import checkpoint_predictor


def sweep_policies(
    env_id: str, models: Sequence[str | os.PathLike[str]]
) -> tuple[dict[str, Any], dict[str, str]]:
    """``(name -> policy, name -> description)`` for ``env_id``: the two experts and the PPO runs found."""

    policies: dict[str, Any] = {
        "expert": make_expert(env_id, gains="paper"),
        "expert_tuned": make_expert(env_id, gains="tuned"),
    }
    described = {
        "expert": "make_expert(env, gains='paper') on the nominal model",
        "expert_tuned": "make_expert(env, gains='tuned') on the nominal model",
    }
    runs = find_runs(models, env_id)
    nominal = sorted((r for r in runs if r.perturbation is None), key=lambda r: r.seed)
    chosen = nominal[:1] + sorted(
        (r for r in runs if r.kind is not None), key=lambda r: (r.kind or "", r.seed)
    )
    for run in chosen:
        name = "ppo" if run.perturbation is None else f"ppo_dr[{run.kind}]"
        if name in policies:
            continue
        try:
            chosen, _ = evaluated_checkpoint(run.path)
        except ValueError:  # an unfinished run
            continue
        policies[name] = checkpoint_predictor(run.path, chosen, name)
        described[name] = (
            f"{run.path} {checkpoint_label(run.path, chosen)}, the one fts-gym compare evaluates "
            f"(seed {run.seed}; trained on perturbation {run.perturbation})"
        )
    return policies, described


def run_robustness(
    plan: Mapping[str, Mapping[str, Sequence[float]]],
    out: str | os.PathLike[str],
    models: Sequence[str | os.PathLike[str]] = ("train/models",),
    n_episodes: int = 100,
    seed: int = 0,
    n_boot: int = 1000,
    figures: bool = True,
    command: str = "",
    progress: Callable[[str], None] | None = None,
) -> dict[str, list[Path]]:
    """Run the sweep ``plan`` (env id -> kind -> levels) and write its files under ``out``; return them per env."""

    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: dict[str, list[Path]] = {}
    for env_id, kinds in plan.items():
        start = time.perf_counter()
        policies, described = sweep_policies(env_id, models)
        for policy, text in described.items():
            if progress is not None and policy not in ("expert", "expert_tuned"):
                progress(f"{env_id} {policy}: {text}")
        env = make_env(env_id)
        experts = {name: policies[name] for name in ("expert", "expert_tuned")}
        rows: list[dict[str, Any]] = []
        for kind, levels in kinds.items():
            rows += sweep(
                env_id,
                kind,
                levels,
                policies,
                n_episodes,
                seed,
                n_boot=n_boot,
                theory=_theory(env, experts, kind),
                progress=progress,
            )
        wall = time.perf_counter() - start
        name = short_name(env_id)
        paths = [write_sweep_csv(out_dir / f"{name}.csv", rows)]
        record = {
            "env_id": env_id,
            "command": command,
            "wall_time_s": round(wall, 1),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} "
            f"{platform.python_version()}",
            "n_episodes": n_episodes,
            "seed": seed,
            "goal_tolerance": float(env.unwrapped.goal_tolerance),
            "action_scale": [float(v) for v in env.unwrapped.action_scale],
            "policies": described,
            "rows": rows,
        }
        env.close()
        paths.append(atomic_write_json(out_dir / f"{name}.json", record, null_nonfinite=True))
        if figures:
            paths.append(robustness_figure(record, out_dir / f"{name}.png"))
        paths.append(atomic_write_text(out_dir / f"{name}.md", sweep_markdown(record) + "\n"))
        written[env_id] = paths
    return written


def _theory(env: Any, experts: Mapping[str, Any], kind: str) -> Callable[[str, float], float]:
    """``(policy, level) -> predicted neighbourhood`` for the experts (NaN for the learned policies)."""

    def predicted(name: str, level: float) -> float:
        if name not in experts:
            return math.nan
        return predicted_neighbourhood(env, experts[name], kind, level)

    return predicted
