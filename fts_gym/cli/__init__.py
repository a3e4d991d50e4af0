"""The ``fts-gym`` command line: the parser, the command table and :func:`main`.

The CLI does parsing and dispatch only; the work lives in the library. The
subcommands are grouped by job: :mod:`fts_gym.cli.evaluate` (``envs``,
``rollout``, ``baseline``, ``figures``), :mod:`fts_gym.cli.robustness`
(``robustness``), :mod:`fts_gym.cli.learn` (``train``, ``compare``), :mod:`fts_gym.cli.pretrained`
(``export``), :mod:`fts_gym.cli.data` (``collect``, ``teachers``), :mod:`fts_gym.cli.tools`
(``bench``, ``tune-expert``) and :mod:`fts_gym.cli.score` (``evaluate``, ``leaderboard``), with the
shared errors and option parsers in :mod:`fts_gym.cli._common`; the names other
code imports from ``fts_gym.cli`` are re-exported here.

Each subcommand has one ``_add_<name>`` function that declares its arguments
and one ``_run_<name>`` function that calls the library; no logic lives here.
Errors a user can cause (bad ids, malformed JSON, bad values, an output path
that cannot be written) are checked before any work starts and end with exit
code 2 and one line on stderr, never a traceback. Only :class:`UsageError` is
turned into that line: each ``_run_<name>`` converts the library's validation
errors of its own checking step (``prepare``, ``plan_comparison``, building the
env) into it, so a ``ValueError`` raised later, inside the work, is a bug and
keeps its traceback. Ctrl-C prints one line and exits 130.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Sequence
from typing import Any

from fts_gym._version import __version__
from fts_gym.cli._common import (
    MAX_HORIZON,
    UsageError,
    check_env_id,
    check_out_dir,
    non_negative_int,
    parse_json_object,
    positive_int,
    user_errors,
)
from fts_gym.cli._common import horizon_option as horizon_option
from fts_gym.cli._common import int_option as int_option
from fts_gym.cli._common import progress_bar as progress_bar
from fts_gym.cli._common import resolve_env_ids as resolve_env_ids
from fts_gym.cli.data import add_collect_parser as add_collect_parser
from fts_gym.cli.data import add_teachers_parser as add_teachers_parser
from fts_gym.cli.data import run_collect_command as run_collect_command
from fts_gym.cli.data import run_teachers_command as run_teachers_command
from fts_gym.cli.evaluate import add_baseline_parser as add_baseline_parser
from fts_gym.cli.evaluate import add_envs_parser as add_envs_parser
from fts_gym.cli.evaluate import add_figures_parser as add_figures_parser
from fts_gym.cli.evaluate import add_rollout_parser as add_rollout_parser
from fts_gym.cli.evaluate import check_baseline_setup as check_baseline_setup
from fts_gym.cli.evaluate import run_baseline_command as run_baseline_command
from fts_gym.cli.evaluate import run_envs_command as run_envs_command
from fts_gym.cli.evaluate import run_figures_command as run_figures_command
from fts_gym.cli.evaluate import run_rollout_command as run_rollout_command
from fts_gym.cli.learn import add_backend_options as add_backend_options
from fts_gym.cli.learn import add_compare_parser as add_compare_parser
from fts_gym.cli.learn import add_train_parser as add_train_parser
from fts_gym.cli.learn import compare_command as compare_command
from fts_gym.cli.learn import run_compare_command as run_compare_command
from fts_gym.cli.learn import run_train_command as run_train_command
from fts_gym.cli.learn import runner_options as runner_options
from fts_gym.cli.pretrained import add_export_parser as add_export_parser
from fts_gym.cli.robustness import add_robustness_parser as add_robustness_parser
from fts_gym.cli.robustness import run_robustness_command as run_robustness_command
from fts_gym.cli.score import add_evaluate_parser as add_evaluate_parser
from fts_gym.cli.score import add_leaderboard_parser as add_leaderboard_parser
from fts_gym.cli.score import run_evaluate_command as run_evaluate_command
from fts_gym.cli.score import run_leaderboard_command as run_leaderboard_command
from fts_gym.cli.tools import add_bench_parser as add_bench_parser
from fts_gym.cli.tools import add_tune_expert_parser as add_tune_expert_parser
from fts_gym.cli.tools import run_bench_command as run_bench_command
from fts_gym.cli.tools import run_tune_expert_command as run_tune_expert_command

__all__ = [
    "COMMANDS",
    "MAX_HORIZON",
    "UsageError",
    "build_parser",
    "check_env_id",
    "check_out_dir",
    "main",
    "non_negative_int",
    "parse_json_object",
    "positive_int",
    "user_errors",
]

COMMANDS: list[Callable[[Any], None]] = [
    add_envs_parser,
    add_rollout_parser,
    add_baseline_parser,
    add_robustness_parser,
    add_figures_parser,
    add_train_parser,
    add_compare_parser,
    add_export_parser,
    add_collect_parser,
    add_teachers_parser,
    add_bench_parser,
    add_tune_expert_parser,
    add_evaluate_parser,
    add_leaderboard_parser,
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``fts-gym`` with every subcommand."""

    parser = argparse.ArgumentParser(
        prog="fts-gym",
        description="Finite-time control benchmarks (Garg & Panagou) as Gymnasium environments, with analytic experts and PPO.",
    )
    parser.add_argument("--version", action="version", version=f"fts_gym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``fts-gym`` and ``python -m fts_gym``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        # The output folder locks a command takes (lock_out_dir) are released when it ends.
        with contextlib.ExitStack() as args.held_locks:
            return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"fts-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C while exiting changes nothing
        hint = (
            " (finished checkpoints kept; run the same command again to resume)"
            if args.command
            in (
                "train",
                "compare",
            )
            else ""
        )
        print(f"fts-gym {args.command}: interrupted{hint}", file=sys.stderr, flush=True)
        return 130
