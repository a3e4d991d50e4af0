"""``fts-gym`` tool commands: ``bench`` (throughput) and ``tune-expert`` (gain search).

Each subcommand has one ``_add_<name>`` function that declares its arguments
and one ``_run_<name>`` function that parses them and calls
:mod:`fts_gym.benchmark.bench` or :mod:`fts_gym.benchmark.tuning`; the CLI does parsing and
dispatch only.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from fts_gym.benchmark.bench import BenchArgs, run_bench
from fts_gym.benchmark.tuning import TuneExpertArgs, tune_expert_main
from fts_gym.cli._common import (
    UsageError,
    add_env_option,
    env_ids_of,
    int_option,
    positive_int,
    user_errors,
)
from fts_gym.core.io import atomic_write_text, check_writable_file


# ---------------------------------------------------------------------- bench
def add_bench_parser(sub: Any) -> None:

    defaults = BenchArgs()
    p = sub.add_parser(
        "bench",
        help="throughput benchmark: ratios against Pendulum-v1, CartPoleVectorEnv, SyncVectorEnv and make_vec_env",
        description="Measure env, vector-env, expert and PPO throughput against references in the same run "
        "(interleaved rounds, median ratio); print a table and write it as JSON.",
    )
    p.add_argument(
        "--groups",
        default=",".join(defaults.groups),
        help="comma-separated subset of single,vector,expert,limits,ppo",
    )
    add_env_option(p)
    p.add_argument(
        "--sizes", default=",".join(map(str, defaults.sizes)), help="comma-separated vector sizes N"
    )
    p.add_argument(
        "--rounds", type=positive_int, default=defaults.rounds, help="interleaved rounds per comparison"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="3 rounds, fewer steps, N up to 1024 (a smoke run, not for reporting)",
    )
    p.add_argument("--out", default="bench.json", help="JSON file to write")
    p.set_defaults(func=run_bench_command)


def run_bench_command(args: argparse.Namespace) -> int:

    groups = tuple(g for g in args.groups.split(",") if g)
    unknown = set(groups) - {"single", "vector", "expert", "limits", "ppo"}
    if unknown:
        raise UsageError(
            f"unknown --groups {sorted(unknown)}; choose from single, vector, expert, limits, ppo"
        )
    envs = tuple(env_ids_of(args))
    try:
        sizes = tuple(int(v) for v in args.sizes.split(",") if v)
    except ValueError:
        raise UsageError(f"--sizes must be comma-separated integers, got {args.sizes!r}") from None
    if not sizes or min(sizes) < 1:
        raise UsageError(f"--sizes must be integers >= 1, got {args.sizes!r}")

    with user_errors():
        check_writable_file(args.out, "--out")
    bench_args = BenchArgs(groups=groups, envs=envs, sizes=sizes, rounds=args.rounds)
    if args.quick:
        bench_args = BenchArgs(
            groups=groups,
            envs=envs,
            sizes=tuple(n for n in sizes if n <= 1024) or (64,),
            sync_sizes=(64,),
            rounds=3,
            single_steps=2000,
            vector_steps=100,
            expert_batch=1024,
            ppo_envs=4,
            ppo_timesteps=512,
        )
    report = run_bench(bench_args, log=lambda m: print(m, file=sys.stderr))
    print(report.table())
    atomic_write_text(args.out, report.to_json())
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------- tune-expert
def add_tune_expert_parser(sub: Any) -> None:
    import dataclasses

    p = sub.add_parser(
        "tune-expert",
        help="search the theorem's admissible gains for the fastest safe expert (Optuna, resumable SQLite study)",
        description=(
            "Tune an expert's gains within the ranges its theorem admits for the smallest median time to goal "
            "under the env's input bounds, with no unsettled episode and no safety violation allowed, on tuning "
            "seeds disjoint from the comparison's. The study is stored in SQLite and a rerun resumes it. "
            "Needs Optuna (extra 'tune')."
        ),
    )
    add_env_option(p, many=False)
    for f in dataclasses.fields(TuneExpertArgs):
        p.add_argument(
            "--" + f.name.replace("_", "-"),
            dest=f.name,
            default=str(f.default),
            metavar=f.name.split("_")[-1].upper(),
            help=f"{f.metadata['help']} (default {f.default!r})",
        )
    p.set_defaults(func=run_tune_expert_command)


def run_tune_expert_command(args: argparse.Namespace) -> int:
    import dataclasses
    import importlib.util

    (env_id,) = env_ids_of(args)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(TuneExpertArgs):
        text = getattr(args, f.name)
        option = "--" + f.name.replace("_", "-")
        values[f.name] = int_option(option, text, 0) if f.type in (int, "int") else text
    tune_args = TuneExpertArgs(**values)
    if "://" in tune_args.study_path or tune_args.study_path.startswith("sqlite:"):
        raise UsageError(
            f"--study-path is a file path for the SQLite study (not a URL), got {tune_args.study_path!r}"
        )
    with user_errors():
        check_writable_file(tune_args.study_path, "--study-path")
        if tune_args.output:
            check_writable_file(tune_args.output, "--output")
    if importlib.util.find_spec("optuna") is None:
        raise UsageError('Optuna is not installed, run `pip install "fts_gym[tune]"`')
    with user_errors():
        record = tune_expert_main(env_id, tune_args)
    print(json.dumps({k: v for k, v in record.items() if k != "trials"}, indent=2, default=str))
    return 0
