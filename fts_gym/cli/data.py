"""``fts-gym`` commands of the experts as teachers: ``collect`` (a Minari dataset) and ``teachers`` (the study).

Each subcommand has one ``_add_<name>`` function that declares its arguments
and one ``_run_<name>`` function that parses them and calls
:mod:`fts_gym.datasets.collection` or :mod:`fts_gym.training.teachers`; the CLI does
parsing and dispatch only.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from fts_gym.cli._common import (
    UsageError,
    add_env_option,
    check_out_dir,
    env_ids_of,
    int_option,
    lock_out_dir,
    parse_json_object,
    resolve_env_ids,
    user_errors,
)
from fts_gym.cli.learn import compare_seeds
from fts_gym.core.paths import portable_path
from fts_gym.datasets.collection import collect_expert_dataset, dataset_id_for, open_dataset
from fts_gym.training.teacher_init import check_init
from fts_gym.training.teachers import StudyPlan, run_study, scratch_run_dir
from fts_gym.training.teachers_report import write_study
from fts_gym.training.train import stderr_log


# ---------------------------------------------------------------------- collect
def add_collect_parser(sub: Any) -> None:
    p = sub.add_parser(
        "collect",
        help="record expert episodes into a local Minari dataset (fts_gym/<env>/expert-v0)",
        description=(
            "Roll out the env's analytic expert (fts_gym.make_expert) for --episodes episodes, episode i reset "
            "with seed S + i, and write them as a Minari dataset with the id fts_gym/<Name>/expert-v0 under "
            "--out (Minari's datasets root: MINARI_DATASETS_PATH, else ~/.minari/datasets). The executed "
            "actions are recorded as actions, the expert's clean action in infos/expert_action (the label for "
            "behaviour cloning); --noise perturbs the executed actions (DART). The metadata holds the env "
            "spec, gains, seeds and the fts_gym version; minari.load_dataset and recover_environment work on "
            "it. Needs the 'data' extra."
        ),
    )
    add_env_option(p)
    p.add_argument(
        "--episodes",
        required=True,
        metavar="N",
        help="number of episodes (>= 1); with 'all', N[,ENV=N...] sets per-env exceptions",
    )
    p.add_argument("--seed", default="0", metavar="S", help="reset seed of the first episode (default 0)")
    p.add_argument(
        "--gains",
        default="paper",
        choices=("paper", "tuned"),
        help="the expert's gains: the paper's defaults or the tuned ones of fts_gym/data/tuned_gains.json",
    )
    p.add_argument(
        "--noise",
        default=None,
        metavar="SIGMA",
        help="std of Gaussian noise added to the executed action (normalized units; labels stay clean)",
    )
    p.add_argument(
        "--noise-seed", default=None, metavar="S", help="seed of the noise generator (default: --seed)"
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="Minari datasets root to write under (default: MINARI_DATASETS_PATH, else ~/.minari/datasets)",
    )
    p.add_argument(
        "--dataset-id", default=None, metavar="ID", help="Minari id (default fts_gym/<Name>/expert-v0)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset with the same id")
    p.add_argument(
        "--compact",
        action="store_true",
        help="keep only the label among the infos and gzip the arrays (the committed datasets' form)",
    )
    p.set_defaults(func=run_collect_command)


def _noise_option(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"--noise expects a number, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise UsageError(f"--noise must be finite and >= 0, got {text!r}")
    return value


def run_collect_command(args: argparse.Namespace) -> int:
    env_ids = env_ids_of(args)
    default, per_env = _dataset_episodes(args.episodes, "--episodes")
    if len(env_ids) > 1 and args.dataset_id is not None:
        raise UsageError("--dataset-id names one dataset; give one --env, not 'all'")
    if len(env_ids) == 1 and per_env and set(per_env) != set(env_ids):
        raise UsageError(f"--episodes {args.episodes!r} names envs other than {env_ids[0]}")
    seed = int_option("--seed", args.seed, 0)
    noise = _noise_option(args.noise)
    noise_seed = None if args.noise_seed is None else int_option("--noise-seed", args.noise_seed, 0)
    if args.out is not None:
        check_out_dir(args.out)
    try:
        import minari  # noqa: F401
    except ImportError:
        raise UsageError("collect needs Minari: pip install 'fts_gym[data]'") from None

    for env_id in env_ids:
        with user_errors():
            dataset = collect_expert_dataset(
                env_id,
                per_env.get(env_id, default),
                seed=seed,
                gains=args.gains,
                noise=noise,
                dataset_id=args.dataset_id,
                noise_seed=noise_seed,
                overwrite=args.overwrite,
                root=args.out,
                compact=args.compact,
            )
        print(
            f"{env_id}: wrote dataset {dataset.spec.dataset_id} ({dataset.total_episodes} episodes, "
            f"{dataset.total_steps} steps) to {dataset.spec.data_path}"
        )
    return 0


# ---------------------------------------------------------------------- teachers
def add_teachers_parser(sub: Any) -> None:
    p = sub.add_parser(
        "teachers",
        help="the experts as teachers: BC, DAgger, PPO from scratch and PPO from BC over seeds (train/results/teachers)",
        description=(
            "Per env and seed: behaviour cloning and DAgger on the env's committed expert dataset "
            "(--datasets), PPO from scratch (the finished runs of the comparison under --scratch-models, "
            "evaluated at every checkpoint, not retrained) and PPO warm-started from BC (fts-gym train --init, "
            "a tenth of the scratch budget, runs under OUT/models). Reports success, time to goal, safety, and "
            "env steps and wall time until 90% deterministic success; writes teachers.md, .csv and .json into "
            "--results. Needs the 'train' and 'data' extras."
        ),
    )
    add_env_option(p)
    p.add_argument("--seeds", default="0,1,2,3,4", metavar="LIST", help="training seeds (default 0,1,2,3,4)")
    p.add_argument(
        "--out",
        default="runs/teachers",
        metavar="DIR",
        help="the datasets' re-collections and the warm runs (default runs/teachers)",
    )
    p.add_argument(
        "--results",
        default="train/results/teachers",
        metavar="DIR",
        help="result tables (default train/results/teachers)",
    )
    p.add_argument(
        "--scratch-models",
        default="train/models",
        metavar="DIR",
        help="the comparison's PPO runs (<budget>steps-<hash>/<env>/seed_S; read only; default train/models)",
    )
    p.add_argument(
        "--datasets",
        default=None,
        metavar="DIR",
        help="Minari datasets root with each env's fts_gym/<Name>/expert-v0 (default: the committed ones, "
        "fts_gym/data/datasets); each is checked against a re-collection from its metadata",
    )
    p.add_argument("--episodes", default="100", metavar="N", help="final evaluation episodes (default 100)")
    p.add_argument(
        "--probe-episodes", default="50", metavar="N", help="episodes per checkpoint probe (default 50)"
    )
    p.add_argument(
        "--init-options",
        default=None,
        metavar="JSON",
        help="warm-start settings (fts-gym train --init-options)",
    )
    p.set_defaults(func=run_teachers_command)


def _dataset_episodes(text: str, option: str) -> tuple[int, dict[str, int]]:
    """``--episodes``: ``N[,ENV=N...]`` -> ``(N, {env id: N})``."""
    default, *rest = [part.strip() for part in text.split(",")]
    per_env = {}
    for part in rest:
        name, sep, count = part.partition("=")
        if not sep:
            raise UsageError(f"{option} expects N[,ENV=N...], got {text!r}")
        (env_id,) = resolve_env_ids(name)
        per_env[env_id] = int_option(option, count, 1)
    return int_option(option, default, 1), per_env


#: The options of ``fts-gym teachers`` that name files, recorded relative (:func:`portable_path`).
PATH_OPTIONS = ("out", "results", "scratch_models", "datasets")


def _teachers_command(args: argparse.Namespace) -> str:
    """The command line the study's report quotes: non-default options, paths relative to the checkout."""
    parts = ["fts-gym teachers"]
    if args.env != ["all"]:
        parts.append("--env " + " ".join(args.env))
    defaults = {
        "seeds": "0,1,2,3,4",
        "out": "runs/teachers",
        "results": "train/results/teachers",
        "scratch_models": "train/models",
        "datasets": None,
        "episodes": "100",
        "probe_episodes": "50",
        "init_options": None,
    }
    for name, default in defaults.items():
        value = getattr(args, name)
        if value != default:
            shown = f"'{value}'" if name == "init_options" else str(value)
            if name in PATH_OPTIONS:
                shown = portable_path(value)
            parts.append(f"--{name.replace('_', '-')} " + shown)
    return " ".join(parts)


def run_teachers_command(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    envs = env_ids_of(args)
    seeds = compare_seeds(args.seeds)
    counts = {
        name: int_option(f"--{name.replace('_', '-')}", getattr(args, name), 1)
        for name in ("episodes", "probe_episodes")
    }
    options = {} if args.init_options is None else parse_json_object(args.init_options, "--init-options")
    check_out_dir(args.out)
    check_out_dir(args.results, "--results")

    plan = StudyPlan(
        envs,
        seeds or [0, 1, 2, 3, 4],
        Path(args.out),
        Path(args.results),
        Path(args.scratch_models),
        init_options=options,
        command=_teachers_command(args),
        episodes=counts["episodes"],
        probe_episodes=counts["probe_episodes"],
    )
    if args.datasets is not None:
        plan.datasets = Path(args.datasets)
    with user_errors():
        check_init("bc:dataset", options)
        for env_id in plan.envs:
            for seed in plan.seeds:
                scratch_run_dir(plan, env_id, seed)
            open_dataset(Path(plan.datasets) / dataset_id_for(env_id))  # each env's dataset is there
    lock_out_dir(args, args.out)
    if Path(args.results).resolve() != Path(args.out).resolve():
        lock_out_dir(args, args.results, "--results")
    started = time.perf_counter()
    records = run_study(plan, stderr_log, lambda done: write_study(plan, done, time.perf_counter() - started))
    paths = write_study(plan, records, time.perf_counter() - started)
    print(f"wrote {paths['md']} ({(time.perf_counter() - started) / 60:.1f} min)")
    return 0
