"""Shared pieces of the ``fts-gym`` command line: errors and option parsers.

:class:`UsageError` (a user error: one line on stderr, exit code 2),
:func:`user_errors` (turns a library ``ValueError``/``TypeError`` of a checking
step into one), :func:`check_out_dir`, the argparse types
(:func:`non_negative_int`, :func:`positive_int`), the output folder lock
(:func:`lock_out_dir`), the parsers of integer,
``--horizon`` and JSON options, env-id resolution, the progress bar and ``--checkpoint``. Like
the rest of :mod:`fts_gym.cli`, this does parsing and dispatch only; the work
lives in the library.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from fts_gym.core.io import check_writable_dir
from fts_gym.core.locks import folder_lock
from fts_gym.envs.registry import UnknownTaskError, get_task, task_ids
from fts_gym.training.checkpoint_eval import CHECKPOINT_SELECTIONS


class UsageError(Exception):
    """A user error: reported as one line, exit code 2."""


def parse_json_object(text: str, what: str) -> dict[str, Any]:
    """Parse ``text`` as a JSON object for option ``what``, or raise :class:`UsageError`."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"{what} is not valid JSON ({exc.msg} at position {exc.pos}): {text!r}") from None
    if not isinstance(value, dict):
        raise UsageError(f"{what} must be a JSON object like '{{\"dt\": 0.02}}', got {text!r}")
    return value


def check_env_id(env_id: str) -> str:
    """Return the registered fts_gym id ``env_id`` names (the id or its short name), else raise :class:`UsageError`."""
    try:
        return get_task(env_id).id  # the id or its short name, as every command takes it
    except UnknownTaskError as exc:
        raise UsageError(str(exc)) from None
    return env_id


def user_errors(what: str = "") -> Any:
    """Context manager: a ``ValueError``/``TypeError`` inside becomes a :class:`UsageError` (prefixed ``what``)."""
    import contextlib

    @contextlib.contextmanager
    def convert() -> Any:
        try:
            yield
        except (ValueError, TypeError) as exc:
            raise UsageError(f"{what}{exc}") from None

    return convert()


def check_out_dir(path: str, option: str = "--out") -> None:
    """:class:`UsageError` unless ``path`` is or can become a writable directory (nothing is created)."""

    with user_errors():
        check_writable_dir(path, option)


def lock_out_dir(args: argparse.Namespace, path: str, option: str = "--out") -> None:
    """Hold the lock of the output folder ``path`` until the command ends (:func:`fts_gym.core.locks.folder_lock`).

    Called once a command's options are checked, before its work: a second run on the same
    folder is refused with one line naming the first one's pid (:class:`UsageError`).
    :func:`fts_gym.cli.main` releases the lock when the command returns or raises.
    """
    try:
        args.held_locks.enter_context(folder_lock(path, option))
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def int_option(name: str, text: str, minimum: int | None) -> int:
    try:
        value = int(text)
    except ValueError:
        raise UsageError(f"{name} expects a whole number, got {text!r}") from None
    if minimum is not None and value < minimum:
        raise UsageError(f"{name} must be >= {minimum}, got {value}")
    return value


def resolve_env_ids(text: str) -> list[str]:
    """``'all'`` (every registered task) or one id or short name, as a list of registered ids."""
    if text == "all":
        return list(task_ids())
    return [check_env_id(text)]


#: Longest episode ``--horizon`` accepts: one day of simulated time.
MAX_HORIZON = 86_400.0


def horizon_option(text: str | None) -> float | None:
    """``--horizon`` in seconds: a finite number > 0 and at most :data:`MAX_HORIZON` (``dt`` is checked per env)."""
    import math

    if text is None:
        return None
    try:
        horizon = float(text)
    except ValueError:
        raise UsageError(f"--horizon expects a number of seconds, got {text!r}") from None
    if not (math.isfinite(horizon) and horizon > 0):
        raise UsageError(f"--horizon must be > 0, got {text!r}")
    if horizon > MAX_HORIZON:
        raise UsageError(f"--horizon must be at most one day ({MAX_HORIZON:g} s), got {text!r}")
    return horizon


def progress_bar(total: int) -> Any:
    """A tqdm bar on stderr when it is a terminal, or for long runs (>= 1000 episodes); None without tqdm."""
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    tty = sys.stderr.isatty()
    if not tty and total < 1000:
        return None
    return tqdm(total=total, unit="ep", file=sys.stderr, mininterval=0.2 if tty else 10.0, leave=False)


def add_checkpoint_option(p: argparse.ArgumentParser, verb: str) -> None:
    """``--checkpoint`` of ``compare`` and ``export``: which checkpoint of each run (``checkpoint_eval.select_checkpoint``)."""

    p.add_argument(
        "--checkpoint",
        default="validation",
        choices=CHECKPOINT_SELECTIONS,
        help=f"which checkpoint of each learner run to {verb}: 'validation' (default; the latest with the highest "
        "deterministic success on the learning curve's 20 validation episodes, disjoint from the compared ones; "
        "the final model when it is among the best; cost-aware learners such as ppo_pid_lagrangian use 'safe'), "
        "'final' (the final model) or 'safe' (the same pick among the checkpoints without a violating validation "
        "episode)",
    )


def compare_envs(texts: list[str]) -> list[str]:
    """``--env``: ids or short names, space- or comma-separated, 'all'; duplicates dropped, order kept."""
    envs: list[str] = []
    for text in texts:
        for name in text.split(","):
            if name:
                envs += [e for e in resolve_env_ids(name) if e not in envs]
    return envs


def compare_seeds(text: str | None) -> list[int] | None:
    """``--seeds``: a comma-separated list of integers >= 0, or None for the default."""
    if text is None:
        return None
    seeds = [int_option("--seeds", s.strip(), 0) for s in text.split(",") if s.strip()]
    if not seeds:
        raise UsageError(f"--seeds expects a comma-separated list like 0,1,2, got {text!r}")
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:  # one seed's run (or committed policy) would count as several seeds
        raise UsageError(f"--seeds lists {', '.join(map(str, repeated))} more than once, got {text!r}")
    return seeds


def add_env_option(parser: Any, many: bool = True) -> None:
    """``--env``: the one way every subcommand takes its envs.

    ``many``: ``--env ENV [ENV ...]`` (registered ids or short names, space- or comma-separated,
    or ``all``, the default); otherwise ``--env ENV``, exactly one, required.
    """
    if many:
        parser.add_argument(
            "--env",
            nargs="+",
            default=["all"],
            metavar="ENV",
            help="registered ids or short names (e.g. LinearSystem-v0), space- or comma-separated, or 'all' (default)",
        )
    else:
        parser.add_argument(
            "--env",
            required=True,
            metavar="ENV",
            help="a registered id or its short name, e.g. LinearSystem-v0",
        )


def env_ids_of(args: argparse.Namespace) -> list[str]:
    """The registered ids ``--env`` names (:func:`add_env_option`), duplicates dropped, order kept."""
    return compare_envs(args.env) if isinstance(args.env, list) else [check_env_id(args.env)]


def add_env_kwargs_option(parser: Any) -> None:
    """``--env-kwargs JSON``: constructor arguments of the env, wherever an env is built."""
    parser.add_argument(
        "--env-kwargs",
        default=None,
        metavar="JSON",
        help="env constructor arguments as a JSON object, e.g. '{\"dt\": 0.02}' (one env only)",
    )


def env_kwargs_of(args: argparse.Namespace, env_ids: list[str]) -> dict[str, Any] | None:
    """``--env-kwargs`` parsed (``None`` when not given); refused with more than one env."""
    if args.env_kwargs is None:
        return None
    if len(env_ids) != 1:
        raise UsageError(f"--env-kwargs: constructor arguments apply to one env; --env names {len(env_ids)}")
    return parse_json_object(args.env_kwargs, "--env-kwargs")
