"""The ``fts-gym`` command line.

Each subcommand has one ``_add_<name>`` function that declares its arguments
and one ``_run_<name>`` function that calls the library; no logic lives here.
Errors a user can cause (bad ids, malformed JSON, bad values) end with exit
code 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Callable, Sequence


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


# ---------------------------------------------------------------------- envs
def _add_envs(sub: Any) -> None:
    p = sub.add_parser("envs", help="list the registered environment ids", description="List the registered fts_gym environment ids, one per line.")
    p.set_defaults(func=_run_envs)


def _run_envs(args: argparse.Namespace) -> int:
    from fts_gym import ENV_IDS

    for env_id in ENV_IDS:
        print(env_id)
    return 0


# ---------------------------------------------------------------------- rollout
def _add_rollout(sub: Any) -> None:
    p = sub.add_parser(
        "rollout",
        help="short random-policy rollout of each env (smoke test)",
        description="Roll out a uniformly random policy for one episode on each env and print a line per env.",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the env reset and the action space")
    p.add_argument("--steps", type=positive_int, default=100, help="maximum steps per env")
    p.set_defaults(func=_run_rollout)


def _run_rollout(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from fts_gym import ENV_IDS

    for env_id in ENV_IDS:
        env = gym.make(env_id)
        env.reset(seed=args.seed)
        env.action_space.seed(args.seed)
        total, steps, info = 0.0, 0, {}
        for steps in range(1, args.steps + 1):
            _, reward, terminated, truncated, info = env.step(env.action_space.sample())
            total += reward
            if terminated or truncated:
                break
        print(f"{env_id:32s} steps={steps:4d} return={total:9.3f} final error_norm={info['error_norm']:.3f} t={info['t']:.2f}s")
        env.close()
    return 0


COMMANDS: list[Callable[[Any], None]] = [_add_envs, _add_rollout]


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
    except (ValueError, TypeError) as exc:
        # Validation errors from the library quote the bad value; show them as one line.
        print(f"fts-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"fts-gym {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
