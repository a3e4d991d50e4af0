"""The reference policies beside the paper's expert, and ``fts-gym baseline``'s runs of them with the physical limit.

Reference policies (:data:`REFERENCE_POLICIES`, those of an env: :func:`reference_policies`),
on the same seeded episodes as the expert:

``expert``
    The paper's controller with its default gains (``make_expert(env)``).
``expert_tuned``
    The same controller with the gains ``fts-gym tune-expert`` found (``gains="tuned"``).
``exponential``
    The exponential baseline (``make_expert(env, law="exponential")``,
    :mod:`fts_gym.controllers.exponential`): the same law at ``alpha = 1`` with its tuned gains
    (UnicycleTracking, ObstacleReaching, ScalarTracking), the LQR with its tuned weights for
    LinearSystem and NIntegrator.
``oracle``
    Each episode's own minimum-time input sequence, replayed open loop
    (:func:`~fts_gym.evaluation.limits.oracle_episodes`); every env but ScalarTracking.
``expert_filtered``
    The paper's controller behind the task's safety filter (its record's ``safety_filter``):
    constrained tasks only (ObstacleReaching, MultiObstacleReaching).

:func:`run_baselines` is ``fts-gym baseline`` for one env: the oracle first (its brackets
are the episodes' physical limits), then the expert through
:func:`~fts_gym.benchmark.reporting.run_baseline` (``out/episodes.csv``,
``out/summary.json``) and each other policy into ``out/<policy>/``, every
``episodes.csv`` with the columns ``limit_lower``, ``limit_upper`` and ``ratio_to_limit``
(:func:`~fts_gym.evaluation.limits.limit_columns`), every ``summary.json`` with the median
ratio (:func:`~fts_gym.evaluation.limits.limit_summary`); the brackets are also written to
``out/limits.csv`` (:func:`~fts_gym.evaluation.limits.write_limits`).
:func:`format_policy_table` prints one table per env, a row per policy.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import fts_gym.benchmark.reporting as reporting  # its run_baseline, so that a patched one is used
from fts_gym._version import __version__
from fts_gym.benchmark.reporting import write_episodes_csv, write_summary_json
from fts_gym.core.text import format_number
from fts_gym.envs.registry import get_task
from fts_gym.evaluation.environments import make_env
from fts_gym.evaluation.limits import (
    has_minimum_time,
    limit_columns,
    limit_summary,
    oracle_episodes,
    write_limits,
)
from fts_gym.evaluation.metrics import EpisodeResult
from fts_gym.evaluation.rollouts import evaluate
from fts_gym.evaluation.statistics import summarize
from fts_gym.tasks.experts import make_expert
from fts_gym.tasks.tuned_gains import read_tuned_gains, tuned_record

__all__ = [
    "REFERENCE_POLICIES",
    "format_policy_table",
    "reference_expert",
    "reference_policies",
    "run_baselines",
]

#: The policies evaluated beside the expert, in table order.
REFERENCE_POLICIES = ("expert", "expert_tuned", "exponential", "oracle", "expert_filtered")


def reference_policies(
    env_id: str, env_kwargs: Mapping[str, Any] | None = None, filtered: bool = True
) -> list[str]:
    """The expert and the reference policies (:data:`REFERENCE_POLICIES`) of ``env_id``.

    ``filtered=False`` leaves out ``expert_filtered``: ``fts-gym compare`` runs the expert behind
    the filter as its own kind (``expert+filter``).

    ``expert_tuned`` where ``fts_gym/data/tuned_gains.json`` has a record; ``exponential``
    where the task record has that law (every built-in task); ``oracle`` where
    :func:`fts_gym.optimal.minimum_time` has a bracket (all but ScalarTracking).
    """

    policies = ["expert"]
    if env_id in read_tuned_gains():
        policies.append("expert_tuned")
    if "exponential" in get_task(env_id).experts:
        policies.append("exponential")
    if has_minimum_time(env_id, env_kwargs):
        policies.append("oracle")
    task = get_task(env_id)
    if filtered and task.constrained and task.safety_filter is not None:
        policies.append("expert_filtered")
    return policies


def reference_expert(env: Any, env_id: str, policy: str) -> Any:
    """The controller of ``policy`` (``"expert"``, ``"expert_tuned"`` or ``"exponential"``) built on ``env``.

    ``"expert_filtered"`` is the paper's controller (it runs behind the filter: :func:`run_baselines`).
    ``"exponential"`` takes the tuned exponential gains where ``fts_gym/data/tuned_gains.json``
    has them (the record's ``exponential`` entry) and the defaults otherwise (the LQR's ``Q = I, R = I``).

    Raises
    ------
    ValueError
        Another policy name.
    """

    if policy in ("expert", "expert_filtered"):
        return make_expert(env)
    if policy == "expert_tuned":
        return make_expert(env, gains="tuned")
    if policy == "exponential":
        tuned = tuned_record(env_id, law="exponential") is not None
        return make_expert(env, law="exponential", gains="tuned" if tuned else "paper")
    raise ValueError(f"policy must be 'expert', 'expert_tuned' or 'exponential', got {policy!r}")


def _write_policy(
    out: Path, episodes: list[EpisodeResult], summary: dict[str, Any], limits: Mapping[int, Any] | None
) -> None:

    out.mkdir(parents=True, exist_ok=True)
    write_episodes_csv(out / "episodes.csv", episodes, limit_columns(episodes, limits))
    write_summary_json(out / "summary.json", summary)


def run_baselines(
    env_id: str,
    out_dir: str | os.PathLike[str] | None,
    n_episodes: int = 100,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    gains: Mapping[str, Any] | None = None,
    horizon: float | None = None,
    n_boot: int = 2000,
    progress: Callable[[EpisodeResult], None] | None = None,
) -> dict[str, dict[str, Any]]:
    """``fts-gym baseline`` for one env: the expert and the reference policies on the same episodes, with the physical limit.

    Parameters
    ----------
    env_id : str
    out_dir : path-like, optional
        The expert's files go to ``out_dir`` (as :func:`~fts_gym.benchmark.reporting.run_baseline`
        writes them), each reference policy's to ``out_dir/<policy>/``, the brackets to
        ``out_dir/limits.csv``; nothing is written when None.
    n_episodes, seed, env_kwargs, horizon
        Episode ``i`` is reset with ``seed + i`` for every policy (paired starts).
    gains : mapping, optional
        The paper expert's gains (``make_expert(env, **gains)``); the references keep theirs.
    n_boot : int
        Bootstrap resamples of the summaries.
    progress : callable, optional
        Called after each evaluated episode of the closed-loop policies.

    Returns
    -------
    dict
        ``{policy: summary}`` in :data:`REFERENCE_POLICIES` order (see
        :func:`reference_policies`); each summary has ``ratio_to_limit``, ``below_limit``
        and ``limits`` (:func:`~fts_gym.evaluation.limits.limit_summary`).
    """

    policies = reference_policies(env_id, env_kwargs)
    limits: dict[int, Any] | None = None
    oracle: list[EpisodeResult] = []
    if "oracle" in policies:
        oracle, rows = oracle_episodes(env_id, n_episodes, seed, env_kwargs, horizon)
        limits = {row.episode: row for row in rows}
        if out_dir is not None:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            write_limits(Path(out_dir) / "limits.csv", rows)
    summaries: dict[str, dict[str, Any]] = {}
    _, summaries["expert"] = reporting.run_baseline(
        env_id, out_dir, n_episodes, seed, env_kwargs, gains, horizon, n_boot, progress, limits or {}
    )
    for policy in policies[1:]:
        if policy == "oracle":
            episodes = oracle
            name = "OraclePolicy(per-episode minimum-time actions)"
        else:
            env = make_env(env_id, env_kwargs, horizon)
            try:
                expert = reference_expert(env, env_id, policy)
            finally:
                env.close()
            shield = get_task(env_id).safety_filter
            if policy == "expert_filtered" and shield is not None:  # reference_policies lists it only then
                shielded = shield(make_env(env_id, env_kwargs, horizon))
                try:
                    episodes = evaluate(expert, shielded, n_episodes, seed, progress=progress)
                finally:
                    shielded.close()
                name = f"{type(shielded).__name__}({expert!r})"
            else:
                episodes = evaluate(
                    expert,
                    env_id,
                    n_episodes,
                    seed,
                    env_kwargs,
                    horizon=horizon,
                    progress=progress,
                    batched=True,
                )
                name = repr(expert)
        metadata = {
            "env_id": env_id,
            "policy": policy,
            "controller": name,
            "env_kwargs": dict(env_kwargs or {}),
            "seed": int(seed),
            "horizon": horizon,
            "fts_gym_version": __version__,
        }
        summary = summarize(episodes, n_boot=n_boot, seed=seed, metadata=metadata)
        summary.update(limit_summary(episodes, limits, n_boot, seed))
        summaries[policy] = summary
        if out_dir is not None:
            _write_policy(Path(out_dir) / policy, episodes, summary, limits)
    return summaries


#: Columns of :func:`format_policy_table`: (header, metric of ``summary["metrics"]`` or a special key).
_POLICY_COLUMNS = (
    ("success", "success"),
    ("time_to_goal (s)", "time_to_goal"),
    ("time / limit", "ratio_to_limit"),
    ("final_error", "final_error"),
    ("residual_error", "residual_error"),
    ("chattering (1/s)", "chattering"),
    ("effort (u^2 s)", "effort"),
    ("saturation", "saturation"),
    ("cost (steps)", "cost"),
)


def _policy_cell(summary: Mapping[str, Any], key: str) -> str:

    if key == "success":
        rate = summary["rates"]["success"]
        return f"{100 * rate['rate']:.0f}%"
    entry = summary.get("ratio_to_limit") if key == "ratio_to_limit" else summary["metrics"][key]
    median = math.nan if entry is None else entry["median"]
    if not math.isfinite(median):
        return "-"
    text = format_number(median, digits=3, digits_from_one=4)
    if key == "time_to_goal" and summary["metrics"][key]["n_nan"]:
        text += f" ({summary['metrics'][key]['n_nan']} NaN)"
    return text


def format_policy_table(env_label: str, summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """One env's policies side by side: a row per policy, medians over the episodes (``-``: not defined)."""
    rows = [[env_label, *(h for h, _ in _POLICY_COLUMNS)]]
    for policy, summary in summaries.items():
        rows.append([policy, *(_policy_cell(summary, key) for _, key in _POLICY_COLUMNS)])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [
        "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
        for r in rows
    ]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines) + "\n"
