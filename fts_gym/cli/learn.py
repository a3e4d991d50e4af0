"""``fts-gym`` commands that train: ``train`` (one learner, one seed) and ``compare`` (learners against the expert).

Each subcommand has one ``_add_<name>`` function that declares its arguments
and one ``_run_<name>`` function that parses them and calls
:mod:`fts_gym.training`; the CLI does parsing and dispatch only. ``compare``
runs in small steps: parse and check the options, plan the comparison, run it,
print the summary.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from fts_gym.cli._common import (
    UsageError,
    add_checkpoint_option,
    add_env_kwargs_option,
    add_env_option,
    compare_seeds,
    env_ids_of,
    env_kwargs_of,
    int_option,
    lock_out_dir,
    parse_json_object,
    user_errors,
)
from fts_gym.cli.pretrained import (
    below_threshold,
    learned_count,
    run_compare_pretrained,
    status_line,
    summary_lines,
)
from fts_gym.systems.perturbations import Perturbation
from fts_gym.training.algorithms import ALGOS
from fts_gym.training.backends import BACKENDS, check_backend, check_cluster
from fts_gym.training.compare import plan_comparison, run_comparison
from fts_gym.training.compare_outputs import LEARNED_SUCCESS
from fts_gym.training.session import start_or_resume
from fts_gym.training.train import prepare, stderr_log, train_planned


# ---------------------------------------------------------------------- train
def add_train_parser(sub: Any) -> None:
    p = sub.add_parser(
        "train",
        help="train PPO, SAC or PPO-Lagrangian on an env (checkpoints, VecNormalize statistics, --resume after a crash)",
        description=(
            "Train stable-baselines3 PPO (or --algo sac / ppo_lagrangian) on ENV_ID with the hyperparameters of "
            "the task's hyperparameter file (fts_gym/data/hyperparams/<Name>-v<k>.yml, rl-zoo3's keys). "
            "The run goes to OUT/<env>/seed_<S> (other learners: OUT/<env>/<learner>/seed_<S>): model.zip beside vecnormalize.npz (plain arrays), periodic checkpoints, "
            "the learning curve. Every file is written atomically; --resume continues from the newest complete "
            "checkpoint after a kill, bit for bit as the uninterrupted run. SB3 .zip models are loaded without unpickling "
            "their serialized entries (fts_gym.training.safe_load). Needs the 'train' extra."
        ),
    )
    add_env_option(p, many=False)
    add_env_kwargs_option(p)
    p.add_argument(
        "--algo",
        default="ppo",
        help="algorithm: ppo, sac, ppo_lagrangian or ppo_pid_lagrangian (hyperparameters: the learner's entry of the task's file)",
    )
    p.add_argument(
        "--safety-filter",
        action="store_true",
        help="train behind the safety filter (ObstacleReaching only); the run goes to OUT/<env>/<algo>+filter/seed_<S>",
    )
    p.add_argument(
        "--timesteps",
        default=None,
        metavar="N",
        help="total env steps (default: n_timesteps of the yml), rounded up to whole rollouts",
    )
    p.add_argument("--seed", default="0", metavar="S", help="seed of PPO and the training envs (default 0)")
    p.add_argument(
        "--out",
        default="train/models",
        metavar="DIR",
        help="parent directory of the run (default train/models)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run from its newest complete checkpoint",
    )
    p.add_argument("--quick", action="store_true", help="small budget (60k steps) for smoke tests")
    p.add_argument(
        "--hyperparams",
        default=None,
        metavar="YML",
        help="a task's hyperparameter file (one entry per learner, rl-zoo3's keys), or a folder of <Name>-v<k>.yml files (default: the task record's, fts_gym/data/hyperparams)",
    )
    p.add_argument(
        "--checkpoint-every",
        default=None,
        metavar="N",
        help="env steps between checkpoints (default: about 10 per run)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--keep-replay-buffer",
        action="store_true",
        help="SAC: keep the last checkpoint's replay buffer when the run is finished, to extend it later "
        "with --resume --timesteps (default: a finished run holds no replay buffer, also after a --resume "
        "that finds it finished)",
    )
    p.add_argument(
        "--vector",
        action="store_true",
        help="train on the native NumPy vector env (fts_gym.sb3 adapter) instead of make_vec_env",
    )
    p.add_argument(
        "--init",
        default=None,
        metavar="bc:DATASET",
        help="start PPO from the expert cloned on a Minari dataset (an id such as "
        "fts_gym/LinearSystem/expert-v0: a local Minari dataset, else the one committed in "
        "fts_gym/data/datasets; or a dataset directory): the cloned actor, a critic pre-fitted on "
        "the expert's returns, a small initial std and a decaying BC regularizer; the run goes to "
        "OUT/<env>/ppo+bc/seed_<S> (needs the 'data' extra)",
    )
    p.add_argument(
        "--init-options",
        default=None,
        metavar="JSON",
        help="with --init: settings of the warm start as a JSON object, e.g. '{\"bc_coef\": 2.0}' "
        "(keys: fts_gym.training.teacher_init.WarmStartSettings)",
    )
    p.set_defaults(func=run_train_command)


def run_train_command(args: argparse.Namespace) -> int:
    (env_id,) = env_ids_of(args)

    if args.algo not in ALGOS:
        raise UsageError(f"unknown --algo {args.algo!r}; choose one of: {', '.join(ALGOS)}")
    timesteps = None if args.timesteps is None else int_option("--timesteps", args.timesteps, 1)
    seed = int_option("--seed", args.seed, 0)
    every = (
        None if args.checkpoint_every is None else int_option("--checkpoint-every", args.checkpoint_every, 1)
    )
    env_kwargs = env_kwargs_of(args, [env_id])
    if env_kwargs is not None and env_kwargs.get("perturbation") is not None:
        with user_errors("--env-kwargs perturbation: "):  # domain randomization, recorded as its fields
            perturbation = Perturbation.parse("train", env_kwargs["perturbation"])
        env_kwargs["perturbation"] = None if perturbation is None else perturbation.to_dict()
    if args.init_options is not None and args.init is None:
        raise UsageError("--init-options needs --init bc:DATASET")
    init_options = (
        None if args.init_options is None else parse_json_object(args.init_options, "--init-options")
    )
    import torch

    torch.set_num_threads(1)
    with (
        user_errors()
    ):  # the checking steps: arguments, run directory, hyperparameters, building env and model
        plan = prepare(
            env_id,
            algo=args.algo,
            timesteps=timesteps,
            seed=seed,
            out=args.out,
            resume=args.resume,
            quick=args.quick,
            hyperparams_path=args.hyperparams,
            checkpoint_every=every,
            vector=args.vector,
            progress_bar=not args.no_progress and sys.stderr.isatty(),
            safety_filter=args.safety_filter,
            env_kwargs=env_kwargs,
            init=args.init,
            init_options=init_options,
            keep_replay_buffer=args.keep_replay_buffer,
        )
        # Two trainings of one run would mix their checkpoints.
        lock_out_dir(args, str(plan.run_dir), "run directory")
        session = None if plan.already_done else start_or_resume(plan, stderr_log)
    result = train_planned(plan, stderr_log, session)
    stats = (
        f" (VecNormalize: {result.vecnormalize_path})"
        if result.vecnormalize_path.is_file()
        else " (no normalization)"
    )
    print(f"{env_id} seed {seed}: {result.num_timesteps} steps; model {result.model_path}{stats}")
    return 0


# ---------------------------------------------------------------------- compare
def compare_command(args: argparse.Namespace) -> str:
    """The ``fts-gym compare`` command line that reproduces ``args`` (recorded in comparison.md)."""
    parts = ["fts-gym compare"]
    if args.env != ["all"]:
        parts.append("--env " + " ".join(args.env))
    for flag in (
        "algos",
        "seeds",
        "episodes",
        "timesteps",
        "jobs",
        "backend",
        "address",
        "out",
        "models",
        "hyperparams",
    ):
        value = getattr(args, flag)
        defaults = (
            ("runs/quick/results", "runs/quick/models") if args.quick else ("train/results", "train/models")
        )
        if (
            value is not None
            and not (flag == "jobs" and value == "1")
            and not (flag == "backend" and value == "local")
            and not (flag in ("out", "models") and value in defaults)
        ):
            parts.append(f"--{flag} {value}")
    if args.safety_filter:
        parts.append("--safety-filter")
    if args.checkpoint != "validation":
        parts.append(f"--checkpoint {args.checkpoint}")
    if args.quick:
        parts.append("--quick")
    return " ".join(parts)


def add_compare_parser(sub: Any) -> None:
    p = sub.add_parser(
        "compare",
        help="train learners (PPO, SAC, ...) over several seeds and compare them with the expert on the same initial states",
        description=(
            "For each env: train (or reuse) every --algos learner for each seed, evaluate the expert and every learner seed on the same seeded "
            "initial states, and write comparison.csv, comparison.json, comparison.md and plots into OUT. "
            "Jobs run in parallel over --jobs local processes, or as Ray tasks with --backend ray. An interrupted comparison (Ctrl-C, a kill) is resumed "
            "by running the same command again: finished runs are reused, interrupted ones resume from their newest "
            "checkpoint, and comparison.json says which. SB3 .zip models in --models are loaded without unpickling their serialized entries. "
            "--pretrained evaluates the committed weights-only policies instead of training (a few minutes; needs only the 'plot' extra). Training needs the 'train' and 'plot' extras."
        ),
    )
    add_env_option(p)
    p.add_argument(
        "--algos",
        default=None,
        metavar="LIST",
        help="comma-separated learners: ppo, sac, ppo_lagrangian, ppo_pid_lagrangian, each optionally +filter, e.g. "
        "ppo,sac,ppo+filter (+filter learners run on ObstacleReaching only; default "
        "ppo,sac,ppo_lagrangian,ppo_pid_lagrangian,ppo+filter, each on the envs "
        "its hyperparameter file has an entry for; ppo with --quick)",
    )
    p.add_argument(
        "--safety-filter",
        action="store_true",
        help="add each learner's +filter variant, and the expert behind the filter (ObstacleReaching only)",
    )
    p.add_argument(
        "--seeds",
        default=None,
        metavar="LIST",
        help="comma-separated training seeds of every learner (default 0,1,2,3,4; 0,1 with --quick)",
    )
    add_checkpoint_option(p, "evaluate")
    p.add_argument(
        "--episodes",
        default=None,
        metavar="N",
        help="evaluation episodes per policy (default 100; 10 with --quick)",
    )
    p.add_argument(
        "--timesteps",
        default=None,
        metavar="N",
        help="training steps per run (default: each env's n_timesteps)",
    )
    p.add_argument("--jobs", default="1", metavar="J", help="parallel worker processes (default 1)")
    add_backend_options(p)
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="results directory (default train/results; runs/quick/results with --quick, so a smoke run never overwrites the committed results)",
    )
    p.add_argument(
        "--models",
        default=None,
        metavar="DIR",
        help="trained runs, reused when budget and hyperparameters match (default train/models; runs/quick/models with --quick)",
    )
    p.add_argument(
        "--quick", action="store_true", help="small budget (60k steps, 2 seeds, 10 episodes) for smoke tests"
    )
    p.add_argument(
        "--pretrained",
        action="store_true",
        help="no training: evaluate the policies committed in fts_gym/data/policies against the experts "
        "(results in runs/pretrained unless --out; exit status 1 if a committed policy is below 90%% success)",
    )
    p.add_argument(
        "--hyperparams",
        default=None,
        metavar="YML",
        help="a task's hyperparameter file (one entry per learner, rl-zoo3's keys), or a folder of <Name>-v<k>.yml files (default: the task record's, fts_gym/data/hyperparams)",
    )
    p.set_defaults(func=run_compare_command)


def add_backend_options(p: argparse.ArgumentParser) -> None:
    """``--backend`` and ``--address`` of every command that runs many jobs (see :func:`runner_options`)."""

    p.add_argument(
        "--backend",
        default="local",
        choices=BACKENDS,
        help="job runner: 'local' (--jobs local processes, default) or 'ray' (Ray tasks on a local Ray instance "
        "or the cluster at --address; needs the 'distributed' extra and output folders every node sees)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="Ray cluster address with --backend ray ('auto': the cluster 'ray start' runs on this node; "
        "default: start a local Ray instance)",
    )


def runner_options(args: argparse.Namespace, jobs: int) -> dict[str, Any]:
    """``backend`` and ``address`` from ``args``, checked with ``jobs`` (exit 2 with one line when they clash)."""

    options = dict(backend=args.backend, address=args.address)
    with user_errors():
        check_backend(jobs, **options)
        check_cluster(**options)  # an unreachable --address: one line within RAY_CONNECT_TIMEOUT, not a hang
    return options


def _compare_options(args: argparse.Namespace) -> dict[str, Any]:
    """Every ``compare`` option parsed and checked (:class:`UsageError` on the first bad one).

    Fills the default ``args.out`` and ``args.models`` (they depend on ``--quick``)
    so that the recorded command line names the folders used.
    """
    options: dict[str, Any] = dict(envs=env_ids_of(args), seeds=compare_seeds(args.seeds))
    options["episodes"] = None if args.episodes is None else int_option("--episodes", args.episodes, 1)
    options["timesteps"] = None if args.timesteps is None else int_option("--timesteps", args.timesteps, 1)
    options["jobs"] = int_option("--jobs", args.jobs, 1)
    options["runner"] = runner_options(args, options["jobs"])
    if args.out is None:
        args.out = "runs/quick/results" if args.quick else "train/results"
    if args.models is None:
        args.models = "runs/quick/models" if args.quick else "train/models"
    return options


def _plan_compare(args: argparse.Namespace, options: dict[str, Any]) -> Any:
    """The :func:`fts_gym.training.compare.plan_comparison` plan of ``args`` (its errors become :class:`UsageError`)."""

    with user_errors():
        plan = plan_comparison(
            options["envs"],
            seeds=options["seeds"],
            episodes=options["episodes"],
            timesteps=options["timesteps"],
            jobs=options["jobs"],
            out=args.out,
            models=args.models,
            quick=args.quick,
            hyperparams_path=args.hyperparams,
            command=compare_command(args),
            algos=None if args.algos is None else [a.strip() for a in args.algos.split(",") if a.strip()],
            safety_filter=args.safety_filter,
            checkpoint=args.checkpoint,
        )
    plan.backend, plan.address = options["runner"]["backend"], options["runner"]["address"]
    return plan


def _print_compare_summary(result: dict[str, Any], learners: Sequence[str], out: str) -> None:
    """Per env: success, median time to goal and violation rate of every policy (:func:`~fts_gym.cli.pretrained.summary_lines`)."""
    from pathlib import Path

    failed = below_threshold(result["summaries"], learners, LEARNED_SUCCESS)
    for line in summary_lines(result["summaries"], learners, failed, LEARNED_SUCCESS):
        print(line)
    print(f"wrote {Path(out) / 'comparison.md'} ({result['wall_time'] / 60:.1f} min)")
    print(status_line(failed, learned_count(result["summaries"]) - len(failed), LEARNED_SUCCESS))


def run_compare_command(args: argparse.Namespace) -> int:
    if args.pretrained:
        return run_compare_pretrained(args)
    options = _compare_options(args)
    plan = _plan_compare(args, options)
    lock_out_dir(args, args.out)  # a second compare on the same --out is refused, not crashed into
    result = run_comparison(plan, log=stderr_log)
    _print_compare_summary(result, plan.learners, args.out)
    return 0
