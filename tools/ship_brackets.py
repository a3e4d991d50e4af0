"""Recompute the protocol's minimum-time brackets of every task, compare them with the shipped files, write those that differ.

Usage (from the checkout)::

    python tools/ship_brackets.py [--env ENV ...] [--jobs N] [--check]

For every registered task of the ``fts_gym/`` namespace whose record has a ``minimum_time``
(or the ``--env`` ones), the brackets and oracle input sequences of the protocol's 100 starts
are computed afresh (:func:`fts_gym.evaluation.protocol.protocol_brackets`, in chunks of
episodes over ``--jobs`` worker processes) and compared bit for bit with the task's shipped
file in ``fts_gym/data/brackets`` (:mod:`fts_gym.evaluation.shipped_brackets`). A task whose
file is missing, stale (another key: protocol, env parameters, episode length, bracket code) or
different is written anew; with ``--check`` nothing is written and the exit status is 1 if any
file is not current. A new task gets its file by running this command, nothing else.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import fts_gym  # noqa: F401  (registers the tasks)
from fts_gym.envs.registry import get_task, task_ids
from fts_gym.evaluation.protocol import (
    PROTOCOL_EPISODES,
    protocol_brackets,
    ship_brackets,
    shipped_brackets_status,
)
from fts_gym.evaluation.shipped_brackets import identical, read_shipped
from fts_gym.training.backends import make_runner

#: Episodes per job: small enough to share the slow tasks' starts between the workers.
CHUNK = 10


def bracketed_tasks() -> list[str]:
    """The ``fts_gym/`` tasks with a minimum-time bracket, in registration order."""
    return [
        env_id for env_id in task_ids() if env_id.startswith("fts_gym/") and get_task(env_id).minimum_time
    ]


def differences(env_id: str, entries: list[tuple[int, int, tuple[float, ...], Any]]) -> str | None:
    """Why the shipped file of ``env_id`` is not ``entries`` (``None``: it is, and current)."""
    status = shipped_brackets_status(env_id)
    if status != "current":
        return status
    shipped = read_shipped(env_id)
    assert shipped is not None
    by_episode = {b.episode: b for b in shipped.episodes}
    changed = [e[0] for e in entries if not identical(by_episode[e[0]].result, e[3])]
    return f"brackets differ in episodes {changed}" if changed else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--env", action="append", help="a task id (repeatable; default every task with a bracket)"
    )
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--check", action="store_true", help="compare only; exit 1 if a file is not current")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    try:
        envs = [get_task(e).id for e in args.env] if args.env else bracketed_tasks()
    except ValueError as exc:
        parser.error(str(exc))
    missing = [e for e in envs if get_task(e).minimum_time is None]
    if missing:
        parser.error(f"no minimum-time bracket for {', '.join(missing)}")
    started = time.perf_counter()
    chunks = [
        (e, list(range(a, min(a + CHUNK, PROTOCOL_EPISODES))))
        for e in envs
        for a in range(0, PROTOCOL_EPISODES, CHUNK)
    ]
    results: dict[str, list[Any]] = {e: [] for e in envs}
    with make_runner(args.jobs) as runner:
        futures = {runner.submit(protocol_brackets, e, episodes): e for e, episodes in chunks}
        for future in runner.as_completed(futures):
            results[futures[future]] += future.result()
    stale = 0
    for env_id in envs:
        entries = sorted(results[env_id], key=lambda entry: entry[0])
        reason = differences(env_id, entries)
        if reason is None:
            print(f"{env_id}: current ({len(entries)} brackets recomputed, identical)")
            continue
        stale += 1
        if args.check:
            print(f"{env_id}: NOT CURRENT ({reason})")
        else:
            paths = ship_brackets(env_id, entries)
            print(f"{env_id}: written ({reason}): {', '.join(p.name for p in paths)}")
    print(f"{len(envs)} tasks in {time.perf_counter() - started:.0f} s")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
