"""Shared pieces of the ``fts-gym`` command line: errors and option parsers.

:class:`UsageError` (a user error: one line on stderr, exit code 2),
:func:`user_errors` (turns a library ``ValueError``/``TypeError`` of a checking
step into one), :func:`check_out_dir`, the argparse types
(:func:`non_negative_int`, :func:`positive_int`), the parsers of integer,
``--horizon`` and JSON options, env-id resolution, the progress bar and ``--checkpoint``. Like
the rest of :mod:`fts_gym.cli`, this does parsing and dispatch only; the work
lives in the library.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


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
    """Return ``env_id`` if it is a registered fts_gym id, else raise :class:`UsageError`."""
    from fts_gym import ENV_IDS

    if env_id not in ENV_IDS:
        raise UsageError(f"unknown env id {env_id!r}; choose one of: {', '.join(ENV_IDS)}")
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
    from fts_gym._io import check_writable_dir

    with user_errors():
        check_writable_dir(path, option)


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


def _int_option(name: str, text: str, minimum: int | None) -> int:
    try:
        value = int(text)
    except ValueError:
        raise UsageError(f"{name} expects a whole number, got {text!r}") from None
    if minimum is not None and value < minimum:
        raise UsageError(f"{name} must be >= {minimum}, got {value}")
    return value


def _resolve_env_ids(text: str) -> list[str]:
    from fts_gym import ENV_IDS

    if text == "all":
        return list(ENV_IDS)
    if text not in ENV_IDS and f"fts_gym/{text}" in ENV_IDS:
        text = f"fts_gym/{text}"
    return [check_env_id(text)]


#: Longest episode ``--horizon`` accepts: one day of simulated time.
MAX_HORIZON = 86_400.0


def _horizon_option(text: str | None) -> float | None:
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


def _progress_bar(total: int) -> Any:
    """A tqdm bar on stderr when it is a terminal, or for long runs (>= 1000 episodes); None without tqdm."""
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    tty = sys.stderr.isatty()
    if not tty and total < 1000:
        return None
    return tqdm(total=total, unit="ep", file=sys.stderr, mininterval=0.2 if tty else 10.0, leave=False)


def _add_checkpoint_option(p: argparse.ArgumentParser, verb: str) -> None:
    """``--checkpoint`` of ``compare`` and ``export``: which checkpoint of each run (``checkpoint_eval.select_checkpoint``)."""
    from fts_gym.training.checkpoint_eval import CHECKPOINT_SELECTIONS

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
