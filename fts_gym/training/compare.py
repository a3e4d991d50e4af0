"""Expert versus PPO on the same seeded initial states: ``fts-gym compare``.

For every env and training seed, a job trains PPO (or reuses a finished run
with the same hyperparameters and budget, or resumes an interrupted one) and
evaluates it deterministically through :class:`~fts_gym.training.predictor.NormalizedPredictor`;
another job evaluates the expert. Every policy is evaluated with
:func:`fts_gym.evaluation.evaluate` and the same ``eval_seed``, so episode ``i``
of every policy starts from the same initial state (reset seed ``eval_seed + i``)
and the metrics are those of :mod:`fts_gym.evaluation`, one definition for all.

Beside the paper-gain expert, reference jobs (:data:`REFERENCE_POLICIES`,
:func:`reference_policies`) evaluate the tuned expert, the LQR baseline (linear
envs) and the oracle (each episode's own minimum-time input sequence, open loop)
on the same episodes.

Outputs in ``out``: ``comparison.csv`` (one row per env x policy x episode),
``comparison.json`` (summaries), ``comparison.md`` (a table per env, expert,
references and PPO side by side, with the ratio to the physical limit),
``limits.csv`` (the minimum-time bracket of every episode's start,
:mod:`fts_gym.evaluation.limits`), ``time_to_goal.png``, ``learning_curves.png``
and ``time_to_limit.png``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym._io import (
    atomic_write_json,
    atomic_write_text,
    check_writable_dir,
    json_ready,
    remove_stale_tmp,
)
from fts_gym.evaluation.reporting import (
    comparison_markdown,
    comparison_summaries,
    write_comparison_csv,
    write_plots,
)
from fts_gym.training.jobs import make_runner
from fts_gym.training.rundir import final_model, newest_checkpoint, round_to_rollouts, run_dir_for
from fts_gym.training.train import QUICK_TIMESTEPS, train

#: The expert (kind ``"expert"``) and the reference policies (kind ``"reference"``), in table order.
REFERENCE_POLICIES = ("expert", "expert_tuned", "exponential", "oracle")
#: Seed of episode 0 of every evaluation (far from the training seeds' env seeds).
EVAL_SEED = 1_000_000
DEFAULT_SEEDS = (0, 1, 2, 3, 4)
DEFAULT_EPISODES = 100
QUICK_SEEDS = (0, 1)
QUICK_EPISODES = 10


@dataclass
class PolicyRun:
    """Evaluated episodes of one policy on one env (and, for PPO, its training record)."""

    env_id: str
    policy: str
    kind: str
    episodes: list[Any]
    train_seed: int | None = None
    train_timesteps: int | None = None
    curve: list[dict[str, float]] = field(default_factory=list)
    train_wall_time: float | None = None
    run_dir: str | None = None
    #: Steps of the checkpoint this session resumed from (``None``: trained from scratch or reused).
    resumed_from: int | None = None
    #: The finished run was found on disk and only evaluated.
    reused: bool = False
    #: The oracle's minimum-time brackets (:class:`~fts_gym.evaluation.limits.EpisodeLimit`), one per episode.
    limits: list[Any] = field(default_factory=list)


# ---------------------------------------------------------------------- jobs (top-level: picklable)
def models_dir_for(models: str | os.PathLike[str], env_id: str, raw: dict[str, Any], total: int) -> Path:
    """Where compare keeps the runs of one env: keyed by budget and a hash of the hyperparameters.

    A finished run is reused only when it was trained with exactly these
    hyperparameters and this budget.
    """
    digest = hashlib.sha256(json.dumps(raw, sort_keys=True, default=str).encode()).hexdigest()[:8]
    return Path(models) / f"{total}steps-{digest}"


def _train_arguments(spec: dict[str, Any]) -> dict[str, Any]:
    """``train`` arguments of a job: resume when the run has a checkpoint, else (re)start it."""
    run_dir = run_dir_for(spec["models_out"], spec["env_id"], spec["seed"])
    return dict(
        timesteps=spec["total"],
        seed=spec["seed"],
        out=spec["models_out"],
        resume=newest_checkpoint(run_dir) is not None,
        hyperparams_path=spec.get("hyperparams_path"),
        progress_bar=False,
    )


def train_and_evaluate_job(spec: dict[str, Any]) -> PolicyRun:
    """Train (or reuse / resume / restart) one PPO seed, then evaluate it on the paired episodes."""
    import torch

    from fts_gym.evaluation import evaluate
    from fts_gym.training.predictor import load_predictor

    torch.set_num_threads(1)
    env_id, seed = spec["env_id"], spec["seed"]
    run_dir = run_dir_for(spec["models_out"], env_id, seed)
    done = final_model(run_dir)
    if done is not None and done.num_timesteps >= spec["total"]:
        curve = list(done.state.get("curve", []))
        wall, steps, resumed_from = float(done.state.get("wall_time", math.nan)), done.num_timesteps, None
    else:
        result = train(env_id, **_train_arguments(spec))
        curve, wall, steps, resumed_from = (
            result.curve,
            result.wall_time,
            result.num_timesteps,
            result.resumed_from,
        )
    predictor = load_predictor(run_dir, name=f"ppo_seed{seed}")
    episodes = evaluate(predictor, env_id, spec["episodes"], seed=spec["eval_seed"])
    run = PolicyRun(env_id, f"ppo_seed{seed}", "ppo", episodes, seed, steps, curve, wall, str(run_dir))
    run.resumed_from, run.reused = resumed_from, done is not None and resumed_from is None
    return run


def expert_job(spec: dict[str, Any]) -> PolicyRun:
    """Evaluate the expert or a reference policy (``spec["policy"]``, :data:`REFERENCE_POLICIES`) of one env.

    ``"expert"`` (the paper's gains, kind ``"expert"``), ``"expert_tuned"``
    (``make_expert(env, gains="tuned")``) and ``"exponential"`` (the LQR baseline,
    :func:`~fts_gym.controllers.lqr.make_lqr_expert`) run through
    :func:`fts_gym.evaluation.evaluate` on seeds ``eval_seed + i``; ``"oracle"``
    replays each episode's own minimum-time sequence
    (:func:`fts_gym.evaluation.limits.oracle_episodes`) and keeps its brackets in
    :attr:`PolicyRun.limits`. The references have kind ``"reference"``.
    """
    from fts_gym.evaluation import evaluate, evaluate_expert, make_env

    env_id, policy = spec["env_id"], spec.get("policy", "expert")
    if policy == "oracle":
        from fts_gym.evaluation.limits import oracle_episodes

        episodes, limits = oracle_episodes(env_id, spec["episodes"], spec["eval_seed"])
        run = PolicyRun(env_id, policy, "reference", episodes)
        run.limits = limits
        return run
    if policy == "exponential":
        from fts_gym.controllers.lqr import make_lqr_expert

        env = make_env(env_id)
        try:
            episodes = evaluate(make_lqr_expert(env), env, spec["episodes"], seed=spec["eval_seed"])
        finally:
            env.close()
    else:
        gains = {"gains": "tuned"} if policy == "expert_tuned" else None
        episodes = evaluate_expert(env_id, spec["episodes"], seed=spec["eval_seed"], gains=gains)
    return PolicyRun(env_id, policy, "expert" if policy == "expert" else "reference", episodes)


# ---------------------------------------------------------------------- compare: plan, run, write
@dataclass
class ComparePlan:
    """A checked comparison: its jobs and where the results go (see :func:`plan_comparison`)."""

    envs: list[str]
    seeds: list[int]
    episodes: int
    eval_seed: int
    jobs: int
    out: Path
    specs: list[dict[str, Any]]
    command: str | None = None
    #: The expert and reference jobs (:func:`expert_job`), in table order.
    references: list[dict[str, Any]] = field(default_factory=list)


def _check_counts(seeds: list[int], episodes: Any, timesteps: Any, jobs: Any) -> None:
    if not seeds:
        raise ValueError("seeds must name at least one training seed")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    for name, value in (("episodes", episodes), ("timesteps", timesteps), ("jobs", jobs)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def _ppo_specs(
    env_id: str,
    seeds: list[int],
    common: dict[str, Any],
    timesteps: int | None,
    quick: bool,
    models: str | os.PathLike[str],
) -> list[dict[str, Any]]:
    """One job per seed; each is checked by :func:`~fts_gym.training.train.prepare` (which writes nothing)."""
    from fts_gym.training.hyperparams import interpret, raw_hyperparams
    from fts_gym.training.train import prepare

    raw = raw_hyperparams(env_id, common["hyperparams_path"])
    hp = interpret(raw, where=f"hyperparameters of {env_id}")
    requested = timesteps if timesteps is not None else (QUICK_TIMESTEPS if quick else hp.n_timesteps)
    total = round_to_rollouts(requested, hp.rollout_size)
    models_out = str(models_dir_for(models, env_id, raw, total))
    specs = [dict(common, env_id=env_id, seed=seed, total=total, models_out=models_out) for seed in seeds]
    for spec in specs:
        prepare(env_id, **{k: v for k, v in _train_arguments(spec).items() if k != "progress_bar"})
    return specs


def reference_policies(env_id: str) -> list[str]:
    """The expert and the reference policies :func:`plan_comparison` runs on ``env_id`` (:data:`REFERENCE_POLICIES`).

    ``expert_tuned`` where ``baselines/tuned_gains.json`` has a record, ``exponential``
    (LQR) for LinearSystem and NIntegrator, ``oracle`` where
    :func:`fts_gym.optimal.minimum_time` has a bracket (all but ScalarTracking). The
    alpha = 1 vector-field and barrier laws for the unicycle and the obstacle task
    are not implemented, so those envs have no exponential row.
    """
    from fts_gym import _REGISTRATIONS
    from fts_gym.evaluation.limits import has_minimum_time
    from fts_gym.tuned_gains import read_tuned_gains

    policies = ["expert"]
    if env_id in read_tuned_gains():
        policies.append("expert_tuned")
    if _REGISTRATIONS[env_id][0] in ("LinearSystemEnv", "NIntegratorEnv"):
        policies.append("exponential")
    if has_minimum_time(env_id):
        policies.append("oracle")
    return policies


def plan_comparison(
    envs: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    episodes: int | None = None,
    timesteps: int | None = None,
    jobs: int = 1,
    out: str | os.PathLike[str] = "train/results",
    models: str | os.PathLike[str] = "train/models",
    quick: bool = False,
    eval_seed: int = EVAL_SEED,
    hyperparams_path: str | os.PathLike[str] | None = None,
    command: str | None = None,
) -> ComparePlan:
    """Check every argument, output directory, hyperparameter file and run directory; write nothing.

    The parameters are those of :func:`compare`.

    Raises
    ------
    ValueError
        Any of them is wrong (the message names it).
    """
    from fts_gym import ENV_IDS

    envs = list(envs or ENV_IDS)
    for env_id in envs:
        if env_id not in ENV_IDS:
            raise ValueError(f"unknown env id {env_id!r}; choose one of: {', '.join(ENV_IDS)}")
    seeds = list(seeds if seeds is not None else (QUICK_SEEDS if quick else DEFAULT_SEEDS))
    episodes = episodes if episodes is not None else (QUICK_EPISODES if quick else DEFAULT_EPISODES)
    _check_counts(seeds, episodes, timesteps, jobs)
    check_writable_dir(out, "results directory")
    check_writable_dir(models, "models directory")
    common = dict(
        episodes=episodes,
        eval_seed=eval_seed,
        hyperparams_path=None if hyperparams_path is None else str(hyperparams_path),
    )
    specs = [spec for env_id in envs for spec in _ppo_specs(env_id, seeds, common, timesteps, quick, models)]
    # Longest jobs first so the pool stays busy; the cheap expert jobs fill the gaps at the end.
    specs.sort(key=lambda s: -s["total"])
    references = [
        dict(env_id=env_id, policy=policy, episodes=episodes, eval_seed=eval_seed)
        for env_id in envs
        for policy in reference_policies(env_id)
    ]
    return ComparePlan(envs, seeds, episodes, eval_seed, jobs, Path(out), specs, command, references)


def _job_label(run: PolicyRun, label: str) -> str:
    if run.reused:
        return f"{label} (reused)"
    if run.resumed_from is not None:
        return f"{label} (resumed from {run.resumed_from} steps)"
    return label


def run_jobs(plan: ComparePlan, log: Callable[[str], None] | None = None) -> list[PolicyRun]:
    """Run every PPO and expert job of ``plan``; runs come back in table order.

    A ``KeyboardInterrupt`` (or a failing job) stops the runner at once
    (:meth:`~fts_gym.training.jobs.JobRunner.shutdown` with ``wait=False``);
    finished checkpoints stay on disk and the next call resumes from them.
    """
    say = log or (lambda message: None)
    started = time.perf_counter()
    runs: list[PolicyRun] = []
    with make_runner(plan.jobs) as runner:
        futures = {
            runner.submit(train_and_evaluate_job, spec): f"{spec['env_id']} ppo seed {spec['seed']}"
            for spec in plan.specs
        }
        for spec in plan.references:
            futures[runner.submit(expert_job, spec)] = f"{spec['env_id']} {spec['policy']}"
        for i, future in enumerate(runner.as_completed(futures), 1):
            run = future.result()
            runs.append(run)
            rate = float(np.mean([ep.success for ep in run.episodes]))
            say(
                f"[{i}/{len(futures)}] {_job_label(run, futures[future])}: success {100 * rate:.0f}% "
                f"({time.perf_counter() - started:.0f} s)"
            )
    order = {env_id: i for i, env_id in enumerate(plan.envs)}
    runs.sort(
        key=lambda r: (order[r.env_id], r.kind != "expert", -1 if r.train_seed is None else r.train_seed)
    )
    return runs


def run_comparison(plan: ComparePlan, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the jobs of a checked plan and write the result files (see :func:`compare`)."""
    started = time.perf_counter()
    runs = run_jobs(plan, log)
    return write_results(
        runs,
        plan.out,
        wall_time=time.perf_counter() - started,
        seeds=plan.seeds,
        episodes=plan.episodes,
        eval_seed=plan.eval_seed,
        command=plan.command,
        log=log,
    )


def compare(
    envs: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    episodes: int | None = None,
    timesteps: int | None = None,
    jobs: int = 1,
    out: str | os.PathLike[str] = "train/results",
    models: str | os.PathLike[str] = "train/models",
    quick: bool = False,
    eval_seed: int = EVAL_SEED,
    hyperparams_path: str | os.PathLike[str] | None = None,
    command: str | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the expert-versus-PPO comparison and write its files into ``out``.

    Parameters
    ----------
    envs : sequence of str, optional
        Env ids (default all of ``fts_gym.ENV_IDS``).
    seeds : sequence of int, optional
        PPO training seeds (default 0-4; 0-1 with ``quick``).
    episodes : int, optional
        Evaluation episodes per policy (default 100; 10 with ``quick``).
    timesteps : int, optional
        Training budget per run (default: each env's ``n_timesteps``;
        :data:`~fts_gym.training.train.QUICK_TIMESTEPS` with ``quick``).
    jobs : int
        Parallel worker processes.
    out : path-like
        Directory of the results.
    models : path-like
        Directory of the trained runs (reused across calls; an interrupted run
        is resumed from its newest checkpoint, one without a checkpoint restarted).
    quick : bool
        Small budget for smoke tests.
    eval_seed : int
        Reset seed of episode 0 (episode ``i`` uses ``eval_seed + i``) for every policy.
    hyperparams_path : path-like, optional
        rl-zoo3 YAML file (default ``train/hyperparams/ppo.yml``).
    command : str, optional
        The command line, recorded in comparison.md.
    log : callable, optional
        Receives one-line progress messages.

    Returns
    -------
    dict
        ``{"summaries": {env_id: {policy: summary}}, "wall_time": seconds, "files": [...]}``.
    """
    plan = plan_comparison(
        envs, seeds, episodes, timesteps, jobs, out, models, quick, eval_seed, hyperparams_path, command
    )
    return run_comparison(plan, log)


# ---------------------------------------------------------------------- outputs
def _table_order(runs: Sequence[PolicyRun]) -> list[PolicyRun]:
    """Per env (in order of first appearance): expert, references (:data:`REFERENCE_POLICIES`), learners as given."""
    envs = {env_id: i for i, env_id in enumerate(dict.fromkeys(r.env_id for r in runs))}
    rank = {policy: i for i, policy in enumerate(REFERENCE_POLICIES)}

    def key(r: PolicyRun) -> tuple[int, int]:
        return envs[r.env_id], rank.get(r.policy, len(rank)) if r.kind in ("expert", "reference") else len(
            rank
        )

    return sorted(runs, key=key)


def write_results(
    runs: Sequence[PolicyRun],
    out: str | os.PathLike[str],
    wall_time: float,
    seeds: Sequence[int],
    episodes: int,
    eval_seed: int,
    command: str | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Write comparison.csv / .json / .md, limits.csv and the plots; return the summaries.

    The runs are put in table order first (per env: the expert, the references in the
    order of :data:`REFERENCE_POLICIES`, then the learners as given), so the files do not
    depend on the order the jobs finished in. ``limits.csv`` holds the minimum-time
    bracket of every episode's start (:func:`fts_gym.evaluation.limits.resolve_limits`:
    the oracle runs' brackets, else the verified cache, else computed); the ratio to the
    limit is computed from it for the tables, so ``comparison.csv`` keeps its columns.
    """
    from fts_gym.evaluation.limits import LIMITS_FILE, resolve_limits

    say = log or (lambda message: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_tmp(out)
    runs = _table_order(runs)
    limits = resolve_limits(runs, out, fresh=[row for r in runs for row in r.limits], log=say)
    summaries = comparison_summaries(runs, eval_seed, limits=limits)
    files = [
        out / LIMITS_FILE,
        write_comparison_csv(out / "comparison.csv", runs),
        atomic_write_json(
            out / "comparison.json",
            json_ready(
                {
                    "summaries": summaries,
                    "wall_time": wall_time,
                    "seeds": list(seeds),
                    "episodes": episodes,
                    "eval_seed": eval_seed,
                    "command": command,
                    "training": [
                        {
                            "env_id": r.env_id,
                            "policy": r.policy,
                            "train_seed": r.train_seed,
                            "num_timesteps": r.train_timesteps,
                            "train_wall_time": r.train_wall_time,
                            "resumed_from": r.resumed_from,
                            "reused": r.reused,
                            "curve": r.curve,
                        }
                        for r in runs
                        if r.kind == "ppo"
                    ],
                }
            ),
        ),
        atomic_write_text(
            out / "comparison.md",
            comparison_markdown(runs, summaries, wall_time, seeds, episodes, eval_seed, command, limits),
        ),
    ]
    try:
        files += write_plots(runs, out, limits)
    except ImportError as exc:  # matplotlib is an optional extra
        say(f"plots skipped: {exc} (install fts_gym[plot])")
    for f in files:
        say(f"wrote {f}")
    return {"summaries": summaries, "wall_time": wall_time, "files": [str(f) for f in files]}
