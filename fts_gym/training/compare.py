"""Expert versus learners (PPO, SAC, PPO-Lagrangian, ... + filter) on the same seeded initial states: ``fts-gym compare``.

For every env, learner and training seed, a job trains the learner (or reuses
a finished run with the same hyperparameters and budget, or resumes an
interrupted one) and evaluates it deterministically through
:class:`~fts_gym.training.predictor.NormalizedPredictor`; another job evaluates
the expert. A learner is an algorithm of :mod:`fts_gym.training.algorithms`
(``"ppo"``, ``"sac"``, ``"ppo_lagrangian"``), optionally with ``"+filter"``:
trained and evaluated behind :class:`fts_gym.wrappers.SafetyFilter`. Filtered
learners run only on the envs with the paper's obstacle (ObstacleReaching), and
there the expert is also evaluated behind the filter (kind ``"expert+filter"``). Every policy is evaluated with
:func:`fts_gym.evaluation.evaluate` and the same ``eval_seed``, so episode ``i``
of every policy starts from the same initial state (reset seed ``eval_seed + i``)
and the metrics are those of :mod:`fts_gym.evaluation`, one definition for all.

Beside the paper-gain expert, reference jobs (:data:`REFERENCE_POLICIES`,
:func:`reference_policies`) evaluate the tuned expert, the exponential baseline
(the law with alpha = 1, LQR for the linear envs) and the oracle (each episode's own
minimum-time input sequence, open loop) on the same episodes.

The jobs and :class:`PolicyRun`: :mod:`fts_gym.training.compare_jobs`; the result files:
:mod:`fts_gym.training.compare_outputs`; ``--pretrained``: :mod:`fts_gym.training.compare_pretrained`.

Outputs in ``out``: ``comparison.csv`` (one row per env x policy x episode),
``comparison.json`` (summaries), ``comparison.md`` (a table per env, expert,
references and PPO side by side, with the ratio to the physical limit),
``limits.csv`` (the minimum-time bracket of every episode's start,
:mod:`fts_gym.evaluation.limits`), ``time_to_goal.png``, ``learning_curves.png``
(with each checkpoint's deterministic success, :mod:`fts_gym.training.checkpoint_eval`),
``time_to_limit.png`` and ``time_vs_safety.png`` (:mod:`fts_gym.benchmark.figures_comparison`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.io import check_writable_dir
from fts_gym.envs.registry import task_ids
from fts_gym.evaluation.comparison import EXPERT_FILTER
from fts_gym.evaluation.environments import EVAL_EPISODES, EVAL_SEED
from fts_gym.training.algorithms import Learner, algorithm, parse_learner, supports_filter
from fts_gym.training.backends import check_backend, make_runner
from fts_gym.training.checkpoint_eval import check_checkpoint_selection
from fts_gym.training.compare_jobs import (
    REFERENCE_POLICIES,
    PolicyRun,
    expert_job,
    reference_policies,
    spec_learner,
    train_and_evaluate_job,
    train_arguments,
)
from fts_gym.training.compare_outputs import RESULT_FILES, table_order, write_results
from fts_gym.training.hyperparams import interpret, load_hyperparams_file, raw_hyperparams
from fts_gym.training.jobs import JobRunner
from fts_gym.training.rundir import models_dir_for, round_to_rollouts
from fts_gym.training.train import QUICK_TIMESTEPS, prepare

__all__ = [
    "DEFAULT_ALGOS",
    "DEFAULT_EPISODES",
    "DEFAULT_SEEDS",
    "EVAL_SEED",
    "REFERENCE_POLICIES",
    "ComparePlan",
    "PolicyRun",
    "compare",
    "expert_job",
    "plan_comparison",
    "reference_policies",
    "run_comparison",
    "run_jobs",
    "train_and_evaluate_job",
    "write_results",
]

DEFAULT_SEEDS = (0, 1, 2, 3, 4)
DEFAULT_EPISODES = EVAL_EPISODES
#: The learners of a comparison run without ``algos``: each on the envs its hyperparameter file has an entry
#: for (``+filter`` on the envs with an obstacle); see :func:`plan_comparison`.
DEFAULT_ALGOS = ("ppo", "sac", "ppo_lagrangian", "ppo_pid_lagrangian", "ppo+filter")
#: The learners of a ``quick`` smoke comparison without ``algos``.
QUICK_ALGOS = ("ppo",)
QUICK_SEEDS = (0, 1)
QUICK_EPISODES = 10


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
    #: Job runner backend and Ray address (see :func:`~fts_gym.training.backends.make_runner`).
    backend: str = "local"
    address: str | None = None
    #: Learner kinds in table order (``"ppo"``, ``"sac"``, ``"ppo+filter"``, ...).
    learners: list[str] = field(default_factory=lambda: list(DEFAULT_ALGOS))
    #: ``(env_id, learner)`` pairs of the default learners left out: no hyperparameter entry for that env.
    skipped: list[tuple[str, str]] = field(default_factory=list)
    #: Envs where the expert is also evaluated behind the safety filter.
    filter_envs: list[str] = field(default_factory=list)
    #: The expert and reference jobs (:func:`expert_job`), in table order.
    references: list[dict[str, Any]] = field(default_factory=list)
    #: The job run on each of ``specs`` (``compare --pretrained``: evaluate a committed policy instead).
    learner_job: Callable[[dict[str, Any]], PolicyRun] = train_and_evaluate_job
    #: Submit the reference jobs before the learner jobs (when evaluating is all the learners need).
    references_first: bool = False
    #: Which checkpoint of each learner run is evaluated (``select_checkpoint``; ``"exported"``: ``--pretrained``).
    checkpoint: str = "validation"
    #: ``--pretrained`` over every task: the tasks left out because no policy of theirs is committed.
    without_policies: list[str] = field(default_factory=list)


def check_counts(seeds: list[int], episodes: Any, timesteps: Any, jobs: Any) -> None:
    if not seeds:
        raise ValueError("seeds must name at least one training seed")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    for name, value in (("episodes", episodes), ("timesteps", timesteps), ("jobs", jobs)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def _learner_specs(
    env_id: str,
    learner: Learner,
    seeds: list[int],
    common: dict[str, Any],
    timesteps: int | None,
    quick: bool,
    models: str | os.PathLike[str],
) -> list[dict[str, Any]]:
    """One job per seed; each is checked by :func:`~fts_gym.training.train.prepare` (which writes nothing)."""

    raw = raw_hyperparams(env_id, common["hyperparams_path"], learner.algo)
    hp = interpret(raw, where=f"{learner.algo} hyperparameters of {env_id}", algo=learner.algo)
    requested = timesteps if timesteps is not None else (QUICK_TIMESTEPS if quick else hp.n_timesteps)
    total = round_to_rollouts(requested, hp.rollout_size)
    models_out = str(models_dir_for(models, env_id, raw, total))
    specs = [
        dict(
            common,
            env_id=env_id,
            seed=seed,
            total=total,
            models_out=models_out,
            algo=learner.algo,
            safety_filter=learner.safety_filter,
        )
        for seed in seeds
    ]
    for spec in specs:
        prepare(env_id, **{k: v for k, v in train_arguments(spec).items() if k != "progress_bar"})
    return specs


def checked_envs(envs: Sequence[str] | None) -> list[str]:

    out = list(envs or task_ids())
    for env_id in out:
        if env_id not in task_ids():
            raise ValueError(f"unknown env id {env_id!r}; choose one of: {', '.join(task_ids())}")
    return out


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
    algos: Sequence[str] | None = None,
    safety_filter: bool = False,
    checkpoint: str = "validation",
) -> ComparePlan:
    """Check every argument, output directory, hyperparameter file and run directory; write nothing.

    The parameters are those of :func:`compare`.

    Raises
    ------
    ValueError
        Any of them is wrong (the message names it).
    """
    envs = checked_envs(envs)
    seeds = list(seeds if seeds is not None else (QUICK_SEEDS if quick else DEFAULT_SEEDS))
    episodes = episodes if episodes is not None else (QUICK_EPISODES if quick else DEFAULT_EPISODES)
    check_counts(seeds, episodes, timesteps, jobs)
    check_checkpoint_selection(checkpoint)  # before any output is checked
    check_writable_dir(out, "results directory", RESULT_FILES)
    check_writable_dir(models, "models directory")
    common = dict(
        episodes=episodes,
        eval_seed=eval_seed,
        hyperparams_path=None if hyperparams_path is None else str(hyperparams_path),
        checkpoint=checkpoint,
    )
    learners, filtered, pairs, skipped = _learner_pairs(envs, algos, quick, safety_filter, hyperparams_path)
    specs = [
        spec
        for env_id, learner in pairs
        if (env_id, learner.name) not in skipped
        for spec in _learner_specs(env_id, learner, seeds, common, timesteps, quick, models)
    ]
    # Longest jobs first so the pool stays busy; the cheap expert jobs fill the gaps at the end.
    specs.sort(key=lambda s: -s["total"])
    references = [
        dict(env_id=env_id, policy=policy, episodes=episodes, eval_seed=eval_seed)
        for env_id in envs
        for policy in reference_policies(env_id)
    ]
    plan = ComparePlan(
        envs, seeds, episodes, eval_seed, jobs, Path(out), specs, command, references=references
    )
    plan.learners, plan.filter_envs, plan.skipped = [x.name for x in learners], filtered, skipped
    plan.checkpoint = checkpoint
    return plan


def _learner_pairs(
    envs: list[str],
    algos: Sequence[str] | None,
    quick: bool,
    safety_filter: bool,
    hyperparams_path: str | os.PathLike[str] | None,
) -> tuple[list[Learner], list[str], list[tuple[str, Learner]], list[tuple[str, str]]]:
    """``(learners, filter envs, (env, learner) pairs, skipped (env, learner name) pairs)`` of a comparison.

    Without ``algos`` the learners are :data:`DEFAULT_ALGOS` (:data:`QUICK_ALGOS` with ``quick``),
    each on the envs whose hyperparameter file has an entry for it; the pairs without one are
    returned as skipped.
    """
    learners = _learners(
        algos if algos is not None else (QUICK_ALGOS if quick else DEFAULT_ALGOS),
        safety_filter,
        hyperparams_path,
    )
    if algos is None and not any(supports_filter(e) for e in envs):  # no obstacle: no default +filter learner
        learners = [x for x in learners if not x.safety_filter]
    filtered = _filter_envs(envs, learners)
    pairs = [(e, x) for e in envs for x in learners if not x.safety_filter or e in filtered]
    # Without explicit algos a learner runs where its file has a (tuned) entry: an untuned SAC or a
    # PPO-Lagrangian on an env without a cost is left out, and the tables say so.
    skipped = (
        [] if algos is not None else [(e, x.name) for e, x in pairs if not _has_entry(e, x, hyperparams_path)]
    )
    return learners, filtered, pairs, skipped


def _has_entry(env_id: str, learner: Learner, hyperparams_path: str | os.PathLike[str] | None) -> bool:
    """Whether ``learner``'s hyperparameter file (``hyperparams_path`` or its default) has an entry for ``env_id``."""

    try:
        entries = load_hyperparams_file(env_id, hyperparams_path)
    except ValueError:  # a task without a hyperparameter file has no learner entries
        return False
    return algorithm(learner.algo).name in entries


def _filter_envs(envs: list[str], learners: list[Learner]) -> list[str]:
    """The envs the filtered learners run on (those with an obstacle); ValueError if they have none."""
    names = [x.name for x in learners if x.safety_filter]
    if not names:
        return []
    filtered = [env_id for env_id in envs if supports_filter(env_id)]
    if not filtered:
        raise ValueError(
            f"the safety filter (learners {names}) applies only to envs with the paper's obstacle "
            f"(ObstacleReaching); none of envs {envs} has one"
        )
    return filtered


def _learners(
    algos: Sequence[str], safety_filter: bool, hyperparams_path: str | os.PathLike[str] | None
) -> list[Learner]:
    """The learners of ``algos`` (``safety_filter`` adds each one's filtered variant), distinct, in order."""
    if isinstance(algos, str) or not algos:
        raise ValueError(f"algos must be a non-empty sequence of learner names, got {algos!r}")
    learners = [parse_learner(a) for a in algos]
    if safety_filter:
        learners += [Learner(x.algo, True) for x in learners]
    learners = list(dict.fromkeys(learners))
    several = len({x.algo for x in learners}) > 1
    if hyperparams_path is not None and several and not Path(hyperparams_path).is_dir():
        raise ValueError(
            f"hyperparams_path {str(hyperparams_path)!r} is one algorithm's file; with several algos "
            f"({[x.name for x in learners]}) pass a folder of <algo>.yml files"
        )
    return learners


def _job_label(run: PolicyRun, label: str) -> str:
    if run.reused:
        return f"{label} (reused)"
    if run.resumed_from is not None:
        return f"{label} (resumed from {run.resumed_from} steps)"
    return label


def run_jobs(
    plan: ComparePlan, log: Callable[[str], None] | None = None, runner: JobRunner | None = None
) -> list[PolicyRun]:
    """Run every learner and expert job of ``plan``; runs come back in table order.

    ``runner``: an open runner to use (default: one made for ``plan`` and shut down after).
    A ``KeyboardInterrupt`` (or a failing job) stops the runner at once
    (:meth:`~fts_gym.training.jobs.JobRunner.shutdown` with ``wait=False``);
    finished checkpoints stay on disk and the next call resumes from them.
    """
    if runner is None:
        with make_runner(plan.jobs, plan.backend, plan.address) as own:
            return run_jobs(plan, log, own)
    say = log or (lambda message: None)
    started = time.perf_counter()
    runs: list[PolicyRun] = []
    futures: dict[Any, str] = {}
    if plan.references_first:  # the reference jobs are the long ones (compare --pretrained)
        for spec in plan.references:
            futures[runner.submit(expert_job, spec)] = f"{spec['env_id']} {spec['policy']}"
    for spec in plan.specs:
        label = f"{spec['env_id']} {spec_learner(spec).name} seed {spec['seed']}"
        futures[runner.submit(plan.learner_job, spec)] = label
    if not plan.references_first:  # the expert and the reference policies, unfiltered
        for spec in plan.references:
            futures[runner.submit(expert_job, spec)] = f"{spec['env_id']} {spec['policy']}"
    for env_id in plan.filter_envs:
        spec = dict(env_id=env_id, episodes=plan.episodes, eval_seed=plan.eval_seed, safety_filter=True)
        futures[runner.submit(expert_job, spec)] = f"{env_id} {EXPERT_FILTER}"
    for i, future in enumerate(runner.as_completed(futures), 1):
        run = future.result()
        runs.append(run)
        rate = float(np.mean([ep.success for ep in run.episodes]))
        say(
            f"[{i}/{len(futures)}] {_job_label(run, futures[future])}: success {100 * rate:.0f}% "
            f"({time.perf_counter() - started:.0f} s)"
        )
    order = {env_id: i for i, env_id in enumerate(plan.envs)}
    kinds = {kind: i for i, kind in enumerate(["expert", "reference", EXPERT_FILTER, *plan.learners])}
    runs.sort(
        key=lambda r: (
            order[r.env_id],
            kinds.get(r.kind, len(kinds)),
            -1 if r.train_seed is None else r.train_seed,
        )
    )
    return table_order(runs)


def run_comparison(
    plan: ComparePlan,
    log: Callable[[str], None] | None = None,
    keep: Callable[[list[PolicyRun]], tuple[list[PolicyRun], list[dict[str, Any]]]] | None = None,
) -> dict[str, Any]:
    """Run the jobs of a checked plan and write the result files (see :func:`compare`).

    ``keep`` (``compare --pretrained``: :func:`~fts_gym.training.compare_pretrained.split_learned`)
    returns the runs to report and records of those left out (``"did_not_learn"`` in
    ``comparison.json``, a note in ``comparison.md`` and in the returned dict).
    """
    started = time.perf_counter()
    with make_runner(plan.jobs, plan.backend, plan.address) as runner:
        runs = run_jobs(plan, log, runner)
        dropped: list[dict[str, Any]] = []
        if keep is not None:
            runs, dropped = keep(runs)
        result = write_results(
            runs,
            plan.out,
            wall_time=time.perf_counter() - started,
            seeds=plan.seeds,
            episodes=plan.episodes,
            eval_seed=plan.eval_seed,
            command=plan.command,
            log=log,
            dropped=dropped if keep is not None else None,
            skipped=plan.skipped,
            checkpoint=plan.checkpoint,
            runner=runner,  # the summaries' bootstraps run on the same workers
        )
    result["did_not_learn"] = dropped
    return result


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
    backend: str = "local",
    address: str | None = None,
    algos: Sequence[str] | None = None,
    safety_filter: bool = False,
    checkpoint: str = "validation",
) -> dict[str, Any]:
    """Run the expert-versus-learners comparison and write its files into ``out``.

    Parameters
    ----------
    envs : sequence of str, optional
        Env ids (default all of ``fts_gym.ENV_IDS``).
    seeds : sequence of int, optional
        Training seeds of every learner (default 0-4; 0-1 with ``quick``).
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
        rl-zoo3 YAML file (only with a single algo), or a folder of ``<algo>.yml`` files
        (default: each task record's hyperparameter file).
    command : str, optional
        The command line, recorded in comparison.md.
    log : callable, optional
        Receives one-line progress messages.
    backend : {"local", "ray"}
        Job runner (see :func:`~fts_gym.training.backends.make_runner`); ``"ray"``
        needs ``jobs=1`` and output paths every Ray node sees.
    address : str, optional
        Ray cluster address (``"auto"``; default: start a local Ray instance).
    algos : sequence of str, optional
        Learners (:func:`~fts_gym.training.algorithms.parse_learner`): ``"ppo"``, ``"sac"``,
        ``"ppo_lagrangian"``, each optionally ``"+filter"``; every one runs on every env (an
        env its file has no entry for is an error). Default :data:`DEFAULT_ALGOS`, each on
        the envs its hyperparameter file has an entry for (the rest are listed as skipped);
        :data:`QUICK_ALGOS` with ``quick`` or with one given (PPO) hyperparameter file.
    safety_filter : bool
        Add each learner's ``+filter`` variant. Filtered learners run on the envs with an
        obstacle only (a ValueError if there is none); there the expert is also evaluated
        behind the filter (``"expert+filter"``).
    checkpoint : {"validation", "final"}
        Which checkpoint of each learner run is evaluated
        (:func:`~fts_gym.training.checkpoint_eval.select_checkpoint`): ``"validation"``, the
        latest with the highest deterministic success on the evaluation curve's episodes
        (disjoint from the compared ones; the final model when it is among the best), or
        ``"final"``, the final model.

    Returns
    -------
    dict
        ``{"summaries": {env_id: {policy: summary}}, "wall_time": seconds, "files": [...]}``.
    """
    plan = plan_comparison(
        envs,
        seeds,
        episodes,
        timesteps,
        jobs,
        out,
        models,
        quick,
        eval_seed,
        hyperparams_path,
        command,
        algos,
        safety_filter,
        checkpoint,
    )
    check_backend(jobs, backend, address)
    plan.backend, plan.address = backend, address
    return run_comparison(plan, log)
