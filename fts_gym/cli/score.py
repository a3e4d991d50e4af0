"""``fts-gym`` commands that score any agent: ``evaluate`` (benchmark cards) and ``leaderboard``.

Each subcommand has one ``add_<name>_parser`` function that declares its arguments and one
``run_<name>_command`` function that parses them and calls the library
(:mod:`fts_gym.training.scoring`, :mod:`fts_gym.benchmark.cards`); the CLI does parsing and
dispatch only.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from fts_gym.benchmark.cards import (
    leaderboard,
    leaderboard_html,
    leaderboard_markdown,
    read_card,
    shipped_cards,
)
from fts_gym.cli._common import (
    UsageError,
    add_env_kwargs_option,
    add_env_option,
    check_out_dir,
    env_ids_of,
    env_kwargs_of,
    lock_out_dir,
    positive_int,
    user_errors,
)
from fts_gym.core.io import atomic_write_text
from fts_gym.evaluation.protocol import PROTOCOL, PROTOCOL_EPISODES
from fts_gym.training.agents import ALGORITHM_CLASSES
from fts_gym.training.scoring import PolicyFault, reference_cards, score_envs

#: Default ``--out`` of ``fts-gym evaluate``.
CARDS_OUT = "runs/cards"


# ---------------------------------------------------------------------- evaluate
def add_evaluate_parser(sub: Any) -> None:
    p = sub.add_parser(
        "evaluate",
        help="score any agent under the benchmark protocol and write its benchmark card",
        description=(
            f"Score a policy on protocol {PROTOCOL}'s episodes (episode i reset with seed 1000000 + i, "
            f"{PROTOCOL_EPISODES} per env) and write OUT/<env>/card.json and card.md: success with its Wilson "
            "interval, time to goal, ratio to the minimum-time limit, paired differences against the paper "
            "expert and the tuned expert, safety, effort, chattering and the normalized score."
        ),
    )
    add_env_option(p)
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--references",
        action="store_true",
        help="write the cards of every built-in reference as OUT/<env>/<policy>.json (the shipped cards: "
        "--env all --references --out fts_gym/data/cards)",
    )
    which.add_argument(
        "--policy",
        metavar="SPEC",
        help="an SB3 model .zip, a weights-only .json, pretrained:NAME, an .onnx file, package.module:name "
        "(a callable obs -> action or an object with predict), or expert, expert_tuned, exponential, oracle",
    )
    p.add_argument(
        "--algo",
        default=None,
        choices=sorted(ALGORITHM_CLASSES),
        help="algorithm of an SB3 zip (default: read from the zip)",
    )
    p.add_argument(
        "--vecnormalize",
        default=None,
        metavar="PATH",
        help="observation statistics: vecnormalize.npz or SB3's vecnormalize.pkl",
    )
    add_env_kwargs_option(p)
    p.add_argument(
        "--episodes",
        type=positive_int,
        default=PROTOCOL_EPISODES,
        metavar="N",
        help=f"protocol episodes 0..N-1 (default {PROTOCOL_EPISODES}; cards rank only with cards of the same N)",
    )
    p.add_argument(
        "--out",
        default=CARDS_OUT,
        metavar="DIR",
        help=f"cards go to DIR/<env>/card.json (default {CARDS_OUT})",
    )
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=1,
        metavar="K",
        help="worker processes (the cards do not depend on it)",
    )
    p.add_argument(
        "--step-timeout", default="60", metavar="S", help="seconds one policy call may take (default 60)"
    )
    p.set_defaults(func=run_evaluate_command)


def _timeout(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"--step-timeout expects a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise UsageError(f"--step-timeout must be > 0, got {text!r}")
    return value


def run_evaluate_command(args: argparse.Namespace) -> int:
    env_ids = env_ids_of(args)
    kwargs = env_kwargs_of(args, env_ids)
    timeout = _timeout(args.step_timeout)
    check_out_dir(args.out)
    log = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
    if args.references and (kwargs or args.algo or args.vecnormalize):
        raise UsageError("--references takes the default env kwargs and no --algo or --vecnormalize")
    lock_out_dir(args, args.out)
    if args.references:
        reference_cards(env_ids, args.episodes, args.jobs, args.out, log=log)
        return 0
    try:
        cards = score_envs(
            args.policy,
            env_ids,
            args.episodes,
            kwargs,
            args.algo,
            args.vecnormalize,
            args.jobs,
            timeout,
            args.out,
            log=log,
        )
    except PolicyFault as exc:
        raise UsageError(str(exc)) from None
    except (ValueError, TypeError) as exc:  # a spec or file that cannot be loaded, found before any episode
        raise UsageError(str(exc)) from None
    for env_id, card in cards.items():
        score = card["normalized_score"]
        print(
            f"{env_id}: normalized score {'-' if score is None else f'{score:.1f}'}, "
            f"success {100 * card['success_rate']['rate']:.0f}%, median time to goal "
            f"{card['median_time_to_goal'] if card['median_time_to_goal'] is not None else '-'} s"
        )
    return 0


# ---------------------------------------------------------------------- leaderboard
def add_leaderboard_parser(sub: Any) -> None:
    p = sub.add_parser(
        "leaderboard",
        help="rank benchmark cards against the shipped reference cards",
        description=(
            "Rank cards of the same protocol, env, env kwargs and episode count by normalized score "
            "(then success, then median time to goal), against the reference cards shipped with fts_gym."
        ),
    )
    p.add_argument(
        "cards", nargs="*", metavar="CARD_OR_DIR", help="card.json files or folders searched for them"
    )
    p.add_argument(
        "--cards", dest="card_dirs", nargs="+", default=[], metavar="DIR", help="more cards or folders"
    )
    p.add_argument("--no-shipped", action="store_true", help="leave out the shipped reference cards")
    p.add_argument(
        "--out", default=None, metavar="DIR", help="also write DIR/leaderboard.md and leaderboard.html"
    )
    p.set_defaults(func=run_leaderboard_command)


def _card_files(texts: list[str]) -> list[Path]:
    files: list[Path] = []
    for text in texts:
        path = Path(text)
        if path.is_dir():
            found = sorted(path.rglob("card.json"))
            if not found:
                raise UsageError(f"--cards {text!r}: no card.json below it")
            files += found
        elif path.is_file():
            files.append(path)
        else:
            raise UsageError(f"card {text!r}: no such file or folder")
    return files


def run_leaderboard_command(args: argparse.Namespace) -> int:
    if args.out is not None:
        check_out_dir(args.out)
    cards = []
    with user_errors():
        for path in _card_files(list(args.cards) + list(args.card_dirs)):
            cards.append((str(path), read_card(path)))
        if not args.no_shipped:
            cards += [("shipped", read_card(path)) for path in shipped_cards()]
    if not cards:
        raise UsageError("no cards to rank")
    boards = leaderboard(cards)
    text = leaderboard_markdown(boards)
    print(text, end="")
    if args.out is not None:
        lock_out_dir(args, args.out)
        atomic_write_text(Path(args.out) / "leaderboard.md", text)
        atomic_write_text(Path(args.out) / "leaderboard.html", leaderboard_html(boards))
    return 0
