"""``fts-gym compare --pretrained`` (the committed policies against the experts), ``fts-gym export``, the summary.

``compare --pretrained`` evaluates the policies shipped in ``fts_gym/data/policies``
(:mod:`fts_gym.training.compare_pretrained`, no training, no torch) and prints
:func:`summary_lines`: per env, success, median time to goal and violation rate
of every policy, the reference rows included; learned policies below 90% success
are listed as "did not learn" and make the exit status 1. ``export`` writes the
finished runs of a models folder into that package folder
(:func:`fts_gym.training.export.export_models`).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from fts_gym.cli._common import (
    UsageError,
    add_checkpoint_option,
    add_env_option,
    compare_seeds,
    env_ids_of,
    int_option,
    lock_out_dir,
    user_errors,
)
from fts_gym.evaluation.comparison import kind_label
from fts_gym.training.algorithms import parse_learner
from fts_gym.training.compare_outputs import LEARNED_SUCCESS
from fts_gym.training.compare_pretrained import PRETRAINED_OUT, plan_pretrained, run_pretrained
from fts_gym.training.export import export_models
from fts_gym.training.train import stderr_log

#: Exit status of ``compare --pretrained`` when a committed policy did not learn.
EXIT_DID_NOT_LEARN = 1


def _percent(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100 * x:.0f}%"


def _seconds(x: float | None) -> str:
    return "never" if x is None or not math.isfinite(x) else f"{x:.3g} s"


def _row(label: str, success: float, time_to_goal: float | None, violation: float) -> str:
    return (
        f"  {label:24s} success {_percent(success):>4s}   median time to goal {_seconds(time_to_goal):>8s}   "
        f"violation rate {_percent(violation):>4s}"
    )


def _reference_row(name: str, s: Mapping[str, Any]) -> str:
    return _row(
        name,
        s["success_rate"],
        s["metrics"]["time_to_goal"]["median"],
        s["rates"]["violation"]["rate"],
    )


def _learner_row(kind: str, agg: Mapping[str, Any]) -> str:

    n = agg["success"]["n_groups"]
    row = _row(
        f"{kind_label(kind)} ({n} seed{'s' if n != 1 else ''}, IQM)",
        agg["success"]["iqm"],
        agg["time_to_goal_median"]["iqm"],
        agg["violation"]["iqm"],
    )
    worst = max(agg["violation"]["per_group"])
    if worst > agg["violation"]["iqm"]:  # the IQM trims the extreme seeds: name the worst one
        seed = agg["violation"]["seeds"][agg["violation"]["per_group"].index(worst)]
        row += f" (seed {seed}: {_percent(worst)})"
    return row


def below_threshold(
    summaries: Mapping[str, Any], learners: Sequence[str], threshold: float
) -> list[dict[str, Any]]:
    """Learner seeds in ``summaries`` whose success rate is below ``threshold`` (``fts-gym compare`` keeps them)."""
    out = []
    for env_id, per_policy in summaries.items():
        for kind, agg in per_policy.get("across_seeds", {}).items():
            if kind not in learners:
                continue
            for seed, rate in zip(agg["success"]["seeds"], agg["success"]["per_group"]):
                if rate < threshold:
                    out.append({"env_id": env_id, "policy": f"{kind}_seed{seed}", "success_rate": rate})
    return out


def summary_lines(
    summaries: Mapping[str, Any],
    learners: Sequence[str],
    did_not_learn: Sequence[Mapping[str, Any]],
    threshold: float,
) -> list[str]:
    """Per env: a row for the expert, each reference and each learner kind, then its "did not learn" seeds.

    A reference row is that policy's summary; a learner row is the interquartile mean over
    its seeds of the per-seed success, median time to goal and violation rate.
    """
    lines = []
    for env_id, per_policy in summaries.items():
        lines.append(env_id)
        for name, s in per_policy.items():
            if name not in ("across_seeds", "limit_ratio") and name not in learners and "_seed" not in name:
                lines.append(_reference_row(name, s))
        for kind in learners:
            if kind in per_policy.get("across_seeds", {}):
                lines.append(_learner_row(kind, per_policy["across_seeds"][kind]))
        failed = [d for d in did_not_learn if d["env_id"] == env_id]
        if failed:
            items = ", ".join(f"{d['policy']} ({_percent(d['success_rate'])})" for d in failed)
            lines.append(f"  did not learn (below {_percent(threshold)} success): {items}")
    return lines


def status_line(did_not_learn: Sequence[Mapping[str, Any]], n_learned: int, threshold: float) -> str:
    """The closing line: how many learned policies reached ``threshold`` success."""
    if not did_not_learn:
        return f"status: every learned policy ({n_learned}) reached {_percent(threshold)} success"
    return (
        f"status: {len(did_not_learn)} learned polic{'y' if len(did_not_learn) == 1 else 'ies'} did not learn "
        f"(below {_percent(threshold)} success), {n_learned} did"
    )


def learned_count(summaries: Mapping[str, Any]) -> int:
    return sum(
        agg["success"]["n_groups"]
        for per in summaries.values()
        for agg in per.get("across_seeds", {}).values()
    )


# ---------------------------------------------------------------------- compare --pretrained
#: compare options that only apply to training; refused with --pretrained.
TRAINING_OPTIONS = ("seeds", "timesteps", "models", "hyperparams")


def run_compare_pretrained(args: argparse.Namespace) -> int:
    """``fts-gym compare --pretrained``: evaluate the committed policies, print the summary, exit 1 if one did not learn."""

    given = [f"--{name}" for name in TRAINING_OPTIONS if getattr(args, name) is not None]
    given += [flag for flag, on in (("--quick", args.quick), ("--safety-filter", args.safety_filter)) if on]
    if args.algos is not None:
        given.append("--algos")
    if args.backend != "local":
        given.append("--backend")
    if args.checkpoint != "validation":
        raise UsageError(
            "--checkpoint does not apply to --pretrained: the committed policies are the checkpoints "
            '`fts-gym export` picked (each file\'s "checkpoint" block); export others with '
            "`fts-gym export --checkpoint final --out DIR`"
        )
    if given:
        raise UsageError(
            f"--pretrained evaluates the committed policies; {', '.join(given)} apply only to training"
        )
    envs = env_ids_of(args)
    episodes = None if args.episodes is None else int_option("--episodes", args.episodes, 1)
    jobs = int_option("--jobs", args.jobs, 1)
    out = args.out or PRETRAINED_OUT
    command = "fts-gym compare --pretrained" + "".join(
        f" --{flag} {value}"
        for flag, value in (
            ("env", " ".join(args.env)),
            ("episodes", args.episodes),
            ("jobs", args.jobs),
            ("out", args.out),
        )
        if value is not None
        and not (flag == "envs" and value == "all")
        and not (flag == "jobs" and value == "1")
    )
    every_task = args.env == ["all"] or args.env == "all"
    with user_errors():
        plan = plan_pretrained(None if every_task else envs, episodes, jobs, out, command=command)
    if plan.without_policies:
        names = ", ".join(e.split("/", 1)[1] for e in plan.without_policies)
        print(f"no committed policies yet (left out): {names}", file=sys.stderr)
    lock_out_dir(args, out)
    result = run_pretrained(plan, log=stderr_log)
    dropped = result["did_not_learn"]
    for line in summary_lines(result["summaries"], plan.learners, dropped, LEARNED_SUCCESS):
        print(line)
    for row in result["generalization"]:
        print(
            f"  {row['env_id'].split('/', 1)[1]} {row['policy']}: held-out layouts {100 * row['test_success']:.0f}% / "
            f"{row['test_median_time_to_goal']:.3g} s, training layouts {100 * row['train_success']:.0f}% / "
            f"{row['train_median_time_to_goal']:.3g} s"
        )
    print(f"wrote {out}/comparison.md ({result['wall_time'] / 60:.1f} min)")
    print(status_line(dropped, learned_count(result["summaries"]), LEARNED_SUCCESS))
    return EXIT_DID_NOT_LEARN if dropped else 0


# ---------------------------------------------------------------------- export
def add_export_parser(sub: Any) -> None:
    p = sub.add_parser(
        "export",
        help="export the finished runs of a models folder as weights-only policies (JSON + npz) for compare --pretrained",
        description=(
            "For every env, learner (--algos) and seed, take the finished run that `fts-gym compare` at the default "
            "budget would reuse (MODELS/<steps>steps-<hyperparameter digest>/...) and write its deterministic actor as "
            "<learner>_seed<k>.json + .npz into OUT/<EnvName>/ (default: the package's fts_gym/data/policies, read by "
            "`fts-gym compare --pretrained`): by default the checkpoint `fts-gym compare` evaluates (--checkpoint). "
            "The models are read without unpickling anything. Needs the 'train' extra."
        ),
    )
    p.add_argument(
        "--models", default="train/models", metavar="DIR", help="trained runs (default train/models)"
    )
    p.add_argument(
        "--out", default=None, metavar="DIR", help="policies folder (default fts_gym/data/policies)"
    )
    add_env_option(p)
    p.add_argument(
        "--algos",
        default="ppo,sac,ppo_lagrangian,ppo_pid_lagrangian,ppo+filter",  # fts_gym.training.compare.DEFAULT_ALGOS
        metavar="LIST",
        help="comma-separated learners (default ppo,sac,ppo_lagrangian,ppo_pid_lagrangian,ppo+filter: those of "
        "`fts-gym compare`; "
        "a learner without an entry or a finished run for an env is skipped there)",
    )
    p.add_argument("--seeds", default="0,1,2,3,4", metavar="LIST", help="training seeds (default 0,1,2,3,4)")
    add_checkpoint_option(p, "export")
    p.add_argument(
        "--hyperparams",
        default=None,
        metavar="YML",
        help="a task's hyperparameter file, or a folder of <Name>-v<k>.yml files (default: the task record's)",
    )
    p.set_defaults(func=run_export_command)


def run_export_command(args: argparse.Namespace) -> int:
    from pathlib import Path

    envs = env_ids_of(args)
    seeds = compare_seeds(args.seeds)
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    if not Path(args.models).is_dir():
        raise UsageError(f"--models {args.models!r} is not a directory")
    with user_errors():
        for a in algos:
            parse_learner(a)
    if args.out is not None:  # the default is the package's own policies folder
        lock_out_dir(args, args.out)
    with user_errors():
        written = export_models(
            args.models,
            args.out,
            envs,
            algos,
            seeds or [],
            args.hyperparams,
            log=print,
            checkpoint=args.checkpoint,
        )
    if not written:
        raise UsageError(f"no finished run in {args.models!r} matches the default budget and hyperparameters")
    print(f"exported {len(written)} policies")
    return 0
