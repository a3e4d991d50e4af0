"""The ``fts-gym`` command line: the parser, the command table and :func:`main`.

The CLI does parsing and dispatch only; the work lives in the library. The
subcommands are grouped by job: :mod:`fts_gym.cli.evaluate` (``envs``,
``rollout``, ``baseline``, ``figures``), :mod:`fts_gym.cli.robustness`
(``robustness``), :mod:`fts_gym.cli.learn` (``train``, ``compare``), :mod:`fts_gym.cli.pretrained`
(``export``), :mod:`fts_gym.cli.data` (``collect``, ``teachers``) and :mod:`fts_gym.cli.tools`
(``bench``, ``tune-expert``), with the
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
import sys
from collections.abc import Callable, Sequence
from typing import Any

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
from fts_gym.cli._common import _horizon_option as _horizon_option
from fts_gym.cli._common import _int_option as _int_option
from fts_gym.cli._common import _progress_bar as _progress_bar
from fts_gym.cli._common import _resolve_env_ids as _resolve_env_ids
from fts_gym.cli.data import _add_collect as _add_collect
from fts_gym.cli.data import _add_teachers as _add_teachers
from fts_gym.cli.data import _run_collect as _run_collect
from fts_gym.cli.data import _run_teachers as _run_teachers
from fts_gym.cli.evaluate import _add_baseline as _add_baseline
from fts_gym.cli.evaluate import _add_envs as _add_envs
from fts_gym.cli.evaluate import _add_figures as _add_figures
from fts_gym.cli.evaluate import _add_rollout as _add_rollout
from fts_gym.cli.evaluate import _check_baseline_setup as _check_baseline_setup
from fts_gym.cli.evaluate import _run_baseline as _run_baseline
from fts_gym.cli.evaluate import _run_envs as _run_envs
from fts_gym.cli.evaluate import _run_figures as _run_figures
from fts_gym.cli.evaluate import _run_rollout as _run_rollout
from fts_gym.cli.learn import _add_backend_options as _add_backend_options
from fts_gym.cli.learn import _add_compare as _add_compare
from fts_gym.cli.learn import _add_train as _add_train
from fts_gym.cli.learn import _compare_command as _compare_command
from fts_gym.cli.learn import _run_compare as _run_compare
from fts_gym.cli.learn import _run_train as _run_train
from fts_gym.cli.learn import _runner_options as _runner_options
from fts_gym.cli.pretrained import _add_export as _add_export
from fts_gym.cli.robustness import _add_robustness as _add_robustness
from fts_gym.cli.robustness import _run_robustness as _run_robustness
from fts_gym.cli.tools import _add_bench as _add_bench
from fts_gym.cli.tools import _add_tune_expert as _add_tune_expert
from fts_gym.cli.tools import _run_bench as _run_bench
from fts_gym.cli.tools import _run_tune_expert as _run_tune_expert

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
    _add_envs,
    _add_rollout,
    _add_baseline,
    _add_robustness,
    _add_figures,
    _add_train,
    _add_compare,
    _add_export,
    _add_collect,
    _add_teachers,
    _add_bench,
    _add_tune_expert,
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``fts-gym`` with every subcommand."""
    from fts_gym import __version__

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
