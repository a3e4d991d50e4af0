"""``fts-gym robustness``: experts and learned policies under growing perturbations (parsing and printing only).

The work is :func:`fts_gym.experiments.robustness_run.run_robustness`; the kinds and the
default sweep are :data:`fts_gym.experiments.robustness.KINDS` and
each task record's ``robustness_sweep``.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
from typing import Any

from fts_gym.cli._common import (
    UsageError,
    add_env_option,
    check_out_dir,
    env_ids_of,
    int_option,
    lock_out_dir,
    user_errors,
)
from fts_gym.core.validation import quote
from fts_gym.envs.registry import get_task
from fts_gym.experiments.robustness import KINDS, perturbation_for
from fts_gym.experiments.robustness_run import run_robustness


def add_robustness_parser(sub: Any) -> None:

    p = sub.add_parser(
        "robustness",
        help="sweep a perturbation (disturbance, noise, mismatch, delay) over levels: experts and PPO",
        description=(
            "For each level of the perturbation KIND, evaluate the paper-gain and tuned experts (built on the "
            "nominal model) and the PPO runs found under --models (the nominal run of the lowest seed as 'ppo', "
            "runs trained on a perturbed env, --env-kwargs '{\"perturbation\": ...}', as 'ppo_dr[<kind>]') on the same paired episodes and perturbation "
            "draws, batched on the native vector env. Writes OUT/<env>.csv, OUT/<env>.json and OUT/<env>.png "
            "(success, time to goal, residual error with the theory's neighbourhood, violation rate). "
            f"Kinds: {', '.join(KINDS)}."
        ),
    )
    add_env_option(p)
    p.add_argument("--kind", metavar="KIND", default=None, help="perturbation kind (see above)")
    p.add_argument("--levels", nargs="+", metavar="L", default=None, help="levels of the kind (numbers)")
    p.add_argument(
        "--default-sweep",
        action="store_true",
        help="the committed sweep: each task record's robustness_sweep (instead of --kind and --levels)",
    )
    p.add_argument("--episodes", default="100", metavar="N", help="paired episodes per point (default 100)")
    p.add_argument("--seed", default="0", metavar="S", help="episode i is reset with seed S + i (default 0)")
    p.add_argument(
        "--models",
        action="append",
        default=None,
        metavar="DIR",
        help="folder of trained runs, searched recursively (repeatable; default train/models)",
    )
    p.add_argument("--bootstrap", default="1000", metavar="B", help="bootstrap resamples per interval")
    p.add_argument("--out", default="baselines/robustness", metavar="DIR", help="output folder")
    p.add_argument("--no-figures", action="store_true", help="skip the figures (no matplotlib needed)")
    p.set_defaults(func=run_robustness_command)


def _levels(texts: list[str]) -> list[float]:
    levels = []
    for text in texts:
        try:
            value = float(text)
        except ValueError:
            raise UsageError(f"--levels expects numbers, got {text!r}") from None
        if not math.isfinite(value):
            raise UsageError(f"--levels must be finite, got {text!r}")
        levels.append(value)
    return levels


def _plan(args: argparse.Namespace, env_ids: list[str]) -> dict[str, dict[str, list[float]]]:

    if args.default_sweep:
        if args.kind is not None or args.levels is not None:
            raise UsageError("give either --default-sweep or --kind KIND --levels ..., not both")
        return {
            env_id: {k: list(v) for k, v in (get_task(env_id).robustness_sweep or {}).items()}
            for env_id in env_ids
        }
    if args.kind is None or args.levels is None:
        raise UsageError("give --kind KIND and --levels L [L ...] (or --default-sweep)")
    if args.kind not in KINDS:
        raise UsageError(f"unknown --kind {args.kind!r}; choose one of: {', '.join(KINDS)}")
    levels = _levels(args.levels)
    with user_errors("--levels: "):
        for level in levels:
            perturbation_for(args.kind, level)
    return {env_id: {args.kind: levels} for env_id in env_ids}


def run_robustness_command(args: argparse.Namespace) -> int:
    env_ids = env_ids_of(args)
    plan = _plan(args, env_ids)
    episodes = int_option("--episodes", args.episodes, 1)
    seed = int_option("--seed", args.seed, 0)
    n_boot = int_option("--bootstrap", args.bootstrap, 10)
    check_out_dir(args.out)
    for folder in args.models or []:  # a folder given explicitly must exist (the default may be absent)
        if not os.path.isdir(folder):
            raise UsageError(f"--models {quote(folder)} is not a directory of trained runs")
    if not args.no_figures:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise UsageError(
                "the figures need matplotlib (pip install 'fts_gym[plot]'), or pass --no-figures"
            ) from None

    lock_out_dir(args, args.out)
    command = (
        "fts-gym robustness " + " ".join(shlex.quote(a) for a in sys.argv[1:][1:]) if sys.argv[1:] else ""
    )
    written = run_robustness(
        plan,
        args.out,
        models=args.models or ["train/models"],
        n_episodes=episodes,
        seed=seed,
        n_boot=n_boot,
        figures=not args.no_figures,
        command=command,
        progress=lambda line: print(line, flush=True),
    )
    for env_id, paths in written.items():
        print(f"{env_id}: " + ", ".join(str(p) for p in paths))
    return 0
