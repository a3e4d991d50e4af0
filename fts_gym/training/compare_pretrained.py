"""``fts-gym compare --pretrained``: the committed policies against the experts, no training.

The policies shipped in ``fts_gym/data/policies`` (:mod:`fts_gym.policies`,
weights-only, evaluated in NumPy) are evaluated on the comparison's episodes
(reset seeds ``eval_seed + i``, the initial states every policy shares) beside
the paper-gain expert and the reference policies of
:func:`~fts_gym.training.compare_jobs.reference_policies` (tuned expert,
LQR baseline, oracle), and the result files are those of ``fts-gym compare``
(:func:`~fts_gym.training.compare.write_results`), written to
``runs/pretrained`` by default so the committed ``train/results`` stay as they are.

A learned policy whose success rate is below :data:`LEARNED_SUCCESS` is not a
learned baseline: it is left out of the tables and across-seed statistics and
listed under ``did_not_learn`` in ``comparison.json`` and in a note of
``comparison.md`` (:func:`split_learned`).
"""

from __future__ import annotations

import inspect
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.io import atomic_write_text, check_writable_dir
from fts_gym.envs.registry import get_task, task_ids
from fts_gym.evaluation import evaluate
from fts_gym.evaluation.comparison import REFERENCE_KINDS
from fts_gym.evaluation.environments import EVAL_EPISODES, EVAL_SEED
from fts_gym.evaluation.policies import CallablePolicy
from fts_gym.policies import PretrainedPolicy, shipped_policies
from fts_gym.training.algorithms import parse_learner
from fts_gym.training.compare import ComparePlan, check_counts, checked_envs, run_comparison
from fts_gym.training.compare_jobs import PolicyRun, filtered_vector_env, reference_policies
from fts_gym.training.compare_outputs import LEARNED_SUCCESS, RESULT_FILES

#: Output folder of the pretrained comparison.
PRETRAINED_OUT = "runs/pretrained"


def pretrained_job(spec: dict[str, Any]) -> PolicyRun:
    """Evaluate one shipped policy (``spec["path"]``, its JSON file) on the paired episodes.

    Unfiltered policies run batched on the native vector env (one NumPy forward pass
    per step for all episodes); a policy trained behind the safety filter runs in lock step
    behind :class:`~fts_gym.wrappers.SafetyFilterVector` with one forward pass per episode
    and step, which gives the episodes of the single env behind
    :class:`~fts_gym.wrappers.SafetyFilter` (as in ``fts-gym compare``) bit for bit.
    """

    policy = PretrainedPolicy.load(spec["path"])
    if policy.env_id != spec["env_id"]:
        raise ValueError(f"policy {spec['path']!r} is for {policy.env_id!r}, not {spec['env_id']!r}")
    env_kwargs = dict(spec.get("env_kwargs") or {})
    if env_kwargs:  # a training-split run: the same episodes on the layouts the policy was trained on
        episodes = evaluate(
            policy,
            policy.env_id,
            spec["episodes"],
            seed=spec["eval_seed"],
            env_kwargs=env_kwargs,
            batched=True,
        )
    elif policy.safety_filter:
        # In lock step behind the vector filter, but one forward pass per row (CallablePolicy):
        # a batched matrix product may round differently in the last bits than the single
        # row's, and the filtered policies' committed episodes are those of the single env.
        venv = filtered_vector_env(policy.env_id, spec["episodes"])
        try:
            row_by_row = CallablePolicy(policy, name=policy.name)
            episodes = evaluate(row_by_row, venv, spec["episodes"], seed=spec["eval_seed"], batched=True)
        finally:
            venv.close()
    else:
        episodes = evaluate(policy, policy.env_id, spec["episodes"], seed=spec["eval_seed"], batched=True)
    run = PolicyRun(
        policy.env_id, policy.name, policy.learner, episodes, policy.train_seed, policy.trained_timesteps
    )
    run.run_dir, run.evaluated_timesteps = str(spec["path"]), policy.num_timesteps
    run.eval_curve = list(policy.spec.get("checkpoint", {}).get("eval_curve", []))
    run.env_kwargs = env_kwargs
    return run


def training_split_kwargs(env_id: str) -> dict[str, Any]:
    """The env's own defaults of the kwargs its task's protocol overrides: the layouts learners train on.

    ``{}`` for a task scored on its defaults; ``{"layouts": "train"}`` for MultiObstacleReaching.
    """
    task = get_task(env_id)
    parameters = inspect.signature(task.env_class).parameters
    return {name: parameters[name].default for name in task.protocol_kwargs}


def generalization_rows(runs: Sequence[PolicyRun]) -> list[dict[str, Any]]:
    """Per learned policy of a held-out-layout task: success and median time to goal on the held-out and the training layouts.

    ``runs`` holds both evaluations of each policy (the protocol's, and one with
    :func:`training_split_kwargs`), paired by env, policy and training seed.
    """
    by_key: dict[tuple[str, str], dict[str, PolicyRun]] = {}
    for run in runs:
        split = "train" if run.env_kwargs else "test"
        by_key.setdefault((run.env_id, run.policy), {})[split] = run
    rows = []
    for (env_id, policy), pair in by_key.items():
        if set(pair) != {"train", "test"}:
            continue
        row: dict[str, Any] = {
            "env_id": env_id,
            "policy": policy,
            "kind": pair["test"].kind,
            "train_seed": pair["test"].train_seed,
        }
        for split, run in (("test", pair["test"]), ("train", pair["train"])):
            times = [ep.time_to_goal for ep in run.episodes if ep.success]
            row[f"{split}_success"] = float(np.mean([ep.success for ep in run.episodes]))
            row[f"{split}_median_time_to_goal"] = float(np.median(times)) if times else math.nan
        rows.append(row)
    return rows


def write_generalization(out: str | os.PathLike[str], rows: Sequence[Mapping[str, Any]]) -> None:
    """``generalization.csv`` and ``generalization.md``: :func:`generalization_rows` as a table."""
    columns = [
        "env_id",
        "policy",
        "kind",
        "train_seed",
        "test_success",
        "test_median_time_to_goal",
        "train_success",
        "train_median_time_to_goal",
    ]
    lines = [",".join(columns)] + [",".join(str(row[c]) for c in columns) for row in rows]
    atomic_write_text(Path(out) / "generalization.csv", "\n".join(lines) + "\n")
    md = [
        "# Held-out and training layouts",
        "",
        'Each learned policy of a task scored on held-out layouts (MultiObstacleReaching: `layouts="test"`), '
        'evaluated again on the same episode seeds with the layouts it was trained on (`layouts="train"`). '
        "A policy that memorized its training scenes does better on the right-hand columns.",
        "",
        "| env | policy | held-out success | held-out median time to goal (s) | training success | training median time to goal (s) |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        md.append(
            f"| {row['env_id'].split('/', 1)[1]} | {row['policy']} | {100 * row['test_success']:.0f}% | "
            f"{row['test_median_time_to_goal']:.3g} | {100 * row['train_success']:.0f}% | {row['train_median_time_to_goal']:.3g} |"
        )
    atomic_write_text(Path(out) / "generalization.md", "\n".join(md) + "\n")


def pretrained_specs(
    envs: Sequence[str], episodes: int, eval_seed: int, root: str | os.PathLike[str] | None = None
) -> list[dict[str, Any]]:
    """One :func:`pretrained_job` spec per shipped policy of ``envs``; ``ValueError`` if an env has none."""

    specs = []
    for env_id in envs:
        paths = shipped_policies(env_id, root)
        if not paths:
            raise ValueError(f"no committed policies for {env_id} (run `fts-gym export` to add them)")
        for path in paths:
            policy = PretrainedPolicy.load(path)
            specs.append(
                dict(
                    env_id=env_id,
                    path=str(path),
                    seed=policy.train_seed,
                    algo=policy.algo,
                    safety_filter=policy.safety_filter,
                    episodes=episodes,
                    eval_seed=eval_seed,
                    total=0,
                )
            )
            split = training_split_kwargs(env_id)
            if split and not policy.safety_filter:
                specs.append(dict(specs[-1], env_kwargs=split))
    return specs


def plan_pretrained(
    envs: Sequence[str] | None = None,
    episodes: int | None = None,
    jobs: int = 1,
    out: str | os.PathLike[str] = PRETRAINED_OUT,
    root: str | os.PathLike[str] | None = None,
    eval_seed: int = EVAL_SEED,
    command: str | None = None,
) -> Any:
    """A :class:`~fts_gym.training.compare.ComparePlan` whose learner jobs are :func:`pretrained_job`.

    ``envs=None`` is every task with committed policies (``plan.without_policies`` names the
    others); a task named in ``envs`` must have some.

    Raises
    ------
    ValueError
        A bad argument, an unwritable ``out``, or a named env without committed policies.
    """

    without_policies: list[str] = []
    if envs is None:  # every task that has committed policies; the others are named in the plan
        without_policies = [e for e in task_ids() if not shipped_policies(e, root)]
        envs = [e for e in task_ids() if e not in without_policies]
    envs = checked_envs(envs)
    episodes = EVAL_EPISODES if episodes is None else episodes
    check_counts([0], episodes, None, jobs)
    check_writable_dir(out, "results directory", RESULT_FILES)
    specs = pretrained_specs(envs, episodes, eval_seed, root)
    learners = list(
        dict.fromkeys(
            parse_learner(s["algo"] + ("+filter" if s["safety_filter"] else "")).name for s in specs
        )
    )
    references = [
        dict(env_id=env_id, policy=policy, episodes=episodes, eval_seed=eval_seed)
        for env_id in envs
        for policy in reference_policies(env_id)
    ]
    seeds = sorted({s["seed"] for s in specs})
    plan = ComparePlan(
        envs, seeds, episodes, eval_seed, jobs, Path(out), specs, command, references=references
    )
    plan.learners, plan.checkpoint = learners, "exported"  # each policy file records its own selection
    plan.filter_envs = sorted({s["env_id"] for s in specs if s["safety_filter"]}, key=envs.index)
    plan.learner_job = pretrained_job
    plan.without_policies = list(without_policies)
    plan.references_first = True
    # The oracles (a minimum-time program per episode) are the longest jobs: split each into one
    # chunk of episodes per worker and start them first (merge_oracle_chunks joins them again).
    oracles = [spec for spec in references if spec["policy"] == "oracle"]
    plan.references = [chunk for spec in oracles for chunk in _chunks(spec, jobs)] + [
        spec for spec in references if spec["policy"] != "oracle"
    ]
    return plan


def _chunks(spec: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """``spec``'s episodes in up to ``n`` consecutive chunks (episodes ``eval_seed + offset + i``)."""
    bounds = np.linspace(0, spec["episodes"], min(n, spec["episodes"]) + 1).round().astype(int)
    return [
        dict(spec, episodes=int(b - a), eval_seed=spec["eval_seed"] + int(a))
        for a, b in zip(bounds, bounds[1:])
    ]


def merge_oracle_chunks(runs: Sequence[PolicyRun], eval_seed: int) -> list[PolicyRun]:
    """One run per env and reference policy: chunks joined, episode ``i`` renumbered to ``seed - eval_seed``."""
    import dataclasses

    merged: dict[tuple[str, str], PolicyRun] = {}
    out: list[PolicyRun] = []
    for run in runs:
        if run.kind != "reference":
            out.append(run)
            continue
        episodes = [dataclasses.replace(ep, episode=ep.seed - eval_seed) for ep in run.episodes]
        limits = [dataclasses.replace(lim, episode=lim.seed - eval_seed) for lim in run.limits]
        key = (run.env_id, run.policy)
        if key in merged:
            merged[key].episodes += episodes
            merged[key].limits += limits
        else:
            merged[key] = dataclasses.replace(run, episodes=episodes, limits=limits)
            out.append(merged[key])
    for run in merged.values():
        run.episodes.sort(key=lambda ep: ep.episode)
        run.limits.sort(key=lambda lim: lim.episode)
    return out


def finish_pretrained(runs: list[PolicyRun], eval_seed: int) -> tuple[list[PolicyRun], list[dict[str, Any]]]:
    return split_learned(merge_oracle_chunks(runs, eval_seed))


def split_learned(
    runs: Sequence[PolicyRun], threshold: float = LEARNED_SUCCESS
) -> tuple[list[PolicyRun], list[dict[str, Any]]]:
    """``(kept, did_not_learn)``: learner runs below ``threshold`` success moved out, with a record each.

    Reference runs (expert, references, expert+filter) are always kept.
    """

    kept, dropped = [], []
    for run in runs:
        rate = float(np.mean([ep.success for ep in run.episodes])) if run.episodes else 0.0
        if run.kind in REFERENCE_KINDS or rate >= threshold:
            kept.append(run)
        else:
            dropped.append(
                {
                    "env_id": run.env_id,
                    "policy": run.policy,
                    "kind": run.kind,
                    "train_seed": run.train_seed,
                    "success_rate": rate,
                    "episodes": len(run.episodes),
                }
            )
    return kept, dropped


def compare_pretrained(
    envs: Sequence[str] | None = None,
    episodes: int | None = None,
    jobs: int = 1,
    out: str | os.PathLike[str] = PRETRAINED_OUT,
    root: str | os.PathLike[str] | None = None,
    eval_seed: int = EVAL_SEED,
    command: str | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Evaluate the committed policies against the experts and write the comparison files into ``out``.

    Parameters
    ----------
    envs : sequence of str, optional
        Env ids (default all).
    episodes : int, optional
        Episodes per policy (default :data:`~fts_gym.evaluation.environments.EVAL_EPISODES`).
    jobs : int
        Parallel worker processes.
    out : path-like
        Results folder (default ``runs/pretrained``).
    root : path-like, optional
        Folder of the policies (default the package's, :func:`fts_gym.policies.policies_dir`).
    eval_seed : int
        Reset seed of episode 0.
    command : str, optional
        The command line, recorded in the results.
    log : callable, optional
        Receives one-line progress messages.

    Returns
    -------
    dict
        That of :func:`~fts_gym.training.compare.write_results`, plus ``"did_not_learn"``
        (:func:`split_learned`) and ``"learners"`` (the learner kinds).
    """
    plan = plan_pretrained(envs, episodes, jobs, out, root, eval_seed, command)
    return run_pretrained(plan, log)


def run_pretrained(plan: Any, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run a :func:`plan_pretrained` plan and write its files: the comparison, and the held-out/training table.

    Returns :func:`~fts_gym.training.compare.run_comparison`'s result with ``"learners"`` and
    ``"generalization"`` (:func:`generalization_rows`; empty without a held-out-layout task).
    """
    paired: list[PolicyRun] = []

    def keep(runs: list[PolicyRun]) -> tuple[list[PolicyRun], list[dict[str, Any]]]:
        # The training-split runs go to their own table; the comparison holds the protocol's runs.
        held_out = [r for r in runs if r.kind not in REFERENCE_KINDS and training_split_kwargs(r.env_id)]
        paired.extend(held_out)
        return finish_pretrained([r for r in runs if not r.env_kwargs], plan.eval_seed)

    result = run_comparison(plan, log, keep=keep)
    result["learners"] = plan.learners
    result["generalization"] = rows = generalization_rows(paired)
    if rows:
        write_generalization(plan.out, rows)
    return result
