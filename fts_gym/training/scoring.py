"""Score any agent under the protocol: ``fts-gym evaluate`` and :func:`score`.

:func:`score` loads a policy spec (:mod:`fts_gym.training.agents`) and runs the protocol's
episodes (:mod:`fts_gym.evaluation.protocol`) behind :class:`~fts_gym.evaluation.guarded.CheckedPolicy`,
in blocks of :data:`BLOCK` episodes (episode ``i`` always in the same block, whatever the number of
workers, so ``--jobs`` never changes a number), then builds its card
(:func:`~fts_gym.benchmark.cards.build_card`) against the references on the same episodes:
the paper expert, the tuned expert and the oracle (whose brackets give each episode's
minimum-time lower bound). With the default env kwargs the references' episodes come from the
shipped cards when their records start from exactly the scored episodes' states; otherwise
they are rolled out here too.

Reference policies run as ``fts-gym compare`` runs them: built on the evaluation env, one
episode at a time (so the ``expert`` card's summary is the compare table's expert row), the
oracle per episode (:func:`~fts_gym.evaluation.limits.oracle_episodes`). A learned policy that
accepts a batch runs batched on the native vector env, one block per batch.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from fts_gym.benchmark.cards import (
    build_card,
    episodes_of_card,
    limits_of_card,
    read_card,
    shipped_cards,
    write_card,
)
from fts_gym.benchmark.references import reference_expert, reference_policies
from fts_gym.core.io import atomic_write_json, check_writable_dir
from fts_gym.core.text import short_name
from fts_gym.envs.registry import get_task
from fts_gym.evaluation.environments import make_env
from fts_gym.evaluation.guarded import CheckedPolicy, PolicyFault
from fts_gym.evaluation.limits import EpisodeLimit, oracle_episodes
from fts_gym.evaluation.metrics import EpisodeResult
from fts_gym.evaluation.protocol import PROTOCOL, PROTOCOL_EPISODES, PROTOCOL_SEED, check_episodes
from fts_gym.evaluation.rollouts import evaluate
from fts_gym.training.agents import check_policy_spec, load_policy
from fts_gym.training.backends import make_runner
from fts_gym.wrappers import SafetyFilter

__all__ = [
    "BLOCK",
    "PolicyFault",
    "blocks",
    "evaluate_block",
    "reference_cards",
    "reference_runs",
    "score",
    "score_envs",
]

#: Episodes per block: the unit of work of a worker and the batch of a batched policy.
BLOCK = 10
#: The references a card is paired with (those an env has: :func:`~fts_gym.benchmark.references.reference_policies`).
CARD_REFERENCES = ("expert", "expert_tuned", "oracle")


def blocks(episodes: int, jobs: int) -> list[list[tuple[int, int]]]:
    """Blocks ``(first, count)`` of :data:`BLOCK` episodes, dealt into at most ``jobs`` contiguous groups."""
    spans = [(first, min(BLOCK, episodes - first)) for first in range(0, episodes, BLOCK)]
    groups = max(1, min(jobs, len(spans)))
    size = math.ceil(len(spans) / groups)
    return [spans[i : i + size] for i in range(0, len(spans), size)]


def _renumbered(episodes: Sequence[EpisodeResult]) -> list[EpisodeResult]:
    """Episode indices ``seed - PROTOCOL_SEED`` (a block's evaluation numbers them from 0)."""
    return [dataclasses.replace(ep, episode=ep.seed - PROTOCOL_SEED) for ep in episodes]


def evaluate_block(job: Mapping[str, Any]) -> tuple[list[EpisodeResult], list[EpisodeLimit]]:
    """Run one worker's blocks of one policy on one env: ``(episodes, brackets)`` (brackets: oracle only).

    ``job`` holds ``spec``, ``env_id``, ``env_kwargs``, ``algo``, ``vecnormalize``,
    ``step_timeout`` and ``blocks`` (a list of ``(first, count)``). A top-level function with a
    picklable argument, for any job runner.
    """
    spec, env_id, kwargs = job["spec"], job["env_id"], job.get("env_kwargs") or None
    episodes: list[EpisodeResult] = []
    limits: list[EpisodeLimit] = []
    if spec == "oracle":
        for first, count in job["blocks"]:
            eps, rows = oracle_episodes(env_id, count, PROTOCOL_SEED + first, kwargs)
            episodes += _renumbered(eps)
            limits += [dataclasses.replace(r, episode=r.seed - PROTOCOL_SEED) for r in rows]
        return episodes, limits
    loaded = load_policy(spec, env_id, kwargs, job.get("algo"), job.get("vecnormalize"))
    label = f"policy {spec!r}"
    timeout = job.get("step_timeout")
    for first, count in job["blocks"]:
        seed = PROTOCOL_SEED + first
        if loaded.batched:
            env = make_env(env_id, kwargs)
            shape = env.action_space.shape
            env.close()
            guard = CheckedPolicy(loaded.predictor, shape, first, count, BLOCK, timeout, label)
            block = evaluate(guard, env_id, count, seed, kwargs, batched=True, batch_size=BLOCK)
        else:
            env = make_env(env_id, kwargs)
            try:
                predictor = loaded.predictor
                if predictor is None:  # a reference controller, built on the env it runs on
                    predictor = reference_expert(env, env_id, spec)
                run_env = SafetyFilter(env) if loaded.safety_filter else env
                guard = CheckedPolicy(predictor, env.action_space.shape, first, count, None, timeout, label)
                block = evaluate(guard, run_env, count, seed=seed)
            finally:
                env.close()
        episodes += _renumbered(block)
    return episodes, limits


def _run(
    runner: Any, spec: str, env_id: str, episodes: int, jobs: int, options: Mapping[str, Any]
) -> list[Any]:
    """Submit one policy's blocks; the futures, one per worker group."""
    return [
        runner.submit(evaluate_block, dict(options, spec=spec, env_id=env_id, blocks=group))
        for group in blocks(episodes, jobs)
    ]


def _collect(futures: Sequence[Any]) -> tuple[list[EpisodeResult], list[EpisodeLimit]]:
    episodes: list[EpisodeResult] = []
    limits: list[EpisodeLimit] = []
    for future in futures:
        eps, rows = future.result()
        episodes += eps
        limits += rows
    return sorted(episodes, key=lambda ep: ep.episode), sorted(limits, key=lambda r: r.episode)


def _same_starts(a: Sequence[EpisodeResult], b: Sequence[EpisodeResult]) -> bool:
    return len(a) == len(b) and all(
        x.episode == y.episode and x.seed == y.seed and list(x.initial_state) == list(y.initial_state)
        for x, y in zip(a, b)
    )


def reference_runs(
    env_id: str, episodes: int, env_kwargs: Mapping[str, Any] | None
) -> dict[str, tuple[list[EpisodeResult], dict[int, EpisodeLimit]]]:
    """The shipped cards' episodes of :data:`CARD_REFERENCES` for the first ``episodes`` protocol episodes.

    Only for the default env kwargs and the current protocol; ``{}`` where a card is missing
    or too short. Each value is ``(episodes, brackets)``.
    """
    if env_kwargs:
        return {}
    out: dict[str, tuple[list[EpisodeResult], dict[int, EpisodeLimit]]] = {}
    for path in shipped_cards(env_id):
        if path.stem not in CARD_REFERENCES:
            continue
        card = read_card(path)
        if card["protocol"] != PROTOCOL or card["env_kwargs"] or card["episodes"] < episodes:
            continue
        eps = episodes_of_card(card)[:episodes]
        limits = {k: v for k, v in limits_of_card(card).items() if k < episodes}
        out[path.stem] = (eps, limits)
    return out


def score_envs(
    spec: str,
    env_ids: Sequence[str],
    episodes: int = PROTOCOL_EPISODES,
    env_kwargs: Mapping[str, Any] | None = None,
    algo: str | None = None,
    vecnormalize: str | None = None,
    jobs: int = 1,
    step_timeout: float | None = None,
    out: str | Path | None = None,
    reuse_shipped: bool = True,
    log: Callable[[str], None] | None = None,
) -> dict[str, dict[str, Any]]:
    """Score ``spec`` on each env and return ``{env_id: card}``; write the cards into ``out``.

    Parameters
    ----------
    spec : str
        A policy spec (:mod:`fts_gym.training.agents`).
    env_ids : sequence of str
        Registered ids or short names.
    episodes : int
        Protocol episodes ``0 .. episodes - 1`` (default all :data:`PROTOCOL_EPISODES`).
    env_kwargs : mapping, optional
        Constructor arguments (one env only; cards with kwargs rank only with cards of the same kwargs).
    algo, vecnormalize : str, optional
        As for :func:`~fts_gym.training.agents.load_policy`.
    jobs : int
        Worker processes.
    step_timeout : float, optional
        Seconds one policy call may take.
    out : path, optional
        Cards go to ``out/<env short name>/card.json`` and ``card.md``, all after every env was
        scored (none is written when a policy fails).
    reuse_shipped : bool
        Take the references' episodes from the shipped cards where they fit.
    log : callable, optional
        One-line progress messages.

    Raises
    ------
    ValueError
        A bad argument or a policy that cannot be loaded (before anything runs).
    PolicyFault
        The policy raised, returned a bad action or took too long (nothing is written).
    """
    say = log or (lambda message: None)
    episodes = check_episodes(episodes)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    if step_timeout is not None and not (math.isfinite(step_timeout) and step_timeout > 0):
        raise ValueError(f"step_timeout must be a number of seconds > 0, got {step_timeout!r}")
    check_policy_spec(spec, algo, vecnormalize)
    envs = [get_task(e).id for e in env_ids]
    if env_kwargs and len(envs) != 1:
        raise ValueError(f"env_kwargs apply to one env; got {len(envs)} envs")
    if out is not None:
        check_writable_dir(out, "--out")
    for env_id in envs:  # load once up front: a bad spec fails before any episode runs
        load_policy(spec, env_id, dict(env_kwargs or {}) or None, algo, vecnormalize)
    options = dict(
        env_kwargs=dict(env_kwargs or {}), algo=algo, vecnormalize=vecnormalize, step_timeout=step_timeout
    )
    cards: dict[str, dict[str, Any]] = {}
    start = time.perf_counter()
    with make_runner(jobs) as runner:
        for env_id in envs:
            t0 = time.perf_counter()
            shipped = reference_runs(env_id, episodes, env_kwargs) if reuse_shipped else {}
            wanted = [p for p in reference_policies(env_id, env_kwargs) if p in CARD_REFERENCES]
            own = _run(runner, spec, env_id, episodes, jobs, options)
            fresh = {
                p: _run(runner, p, env_id, episodes, jobs, dict(options, algo=None, vecnormalize=None))
                for p in wanted
                if p not in shipped and p != spec
            }
            scored, own_limits = _collect(own)
            references: dict[str, list[EpisodeResult]] = {}
            limits: dict[int, EpisodeLimit] = {r.episode: r for r in own_limits}
            for policy in wanted:
                if policy == spec:
                    references[policy] = scored
                    continue
                if policy in shipped and _same_starts(shipped[policy][0], scored):
                    references[policy] = shipped[policy][0]
                    if policy == "oracle":
                        limits = dict(shipped[policy][1])
                    continue
                if policy not in fresh:  # shipped, but for other starts: roll it out after all
                    fresh[policy] = _run(
                        runner, policy, env_id, episodes, jobs, dict(options, algo=None, vecnormalize=None)
                    )
                eps, rows = _collect(fresh[policy])
                references[policy] = eps
                if policy == "oracle":
                    limits = {r.episode: r for r in rows}
            source = "shipped cards" if shipped else "rolled out"
            say(
                f"evaluate: {env_id}: {episodes} episodes scored, references from {source} "
                f"({time.perf_counter() - t0:.1f} s)"
            )
            loaded = load_policy(spec, env_id, dict(env_kwargs or {}) or None, algo, vecnormalize)
            run = {"wall_time_s": time.perf_counter() - t0, "jobs": jobs}
            cards[env_id] = build_card(
                env_id, env_kwargs, loaded.description, scored, references, limits or None, run
            )
    if out is not None:
        for card in cards.values():
            write_card(out, card)
        say(f"evaluate: {len(cards)} card(s) written to {out} ({time.perf_counter() - start:.1f} s)")
    return cards


def reference_cards(
    env_ids: Sequence[str],
    episodes: int = PROTOCOL_EPISODES,
    jobs: int = 1,
    out: str | Path | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Cards of every reference policy of each env (default kwargs): ``{env_id: {policy: card}}``.

    Each reference is rolled out once and paired with the others. With ``out`` the cards are
    written as ``out/<env short name>/<policy>.json``, the layout of the shipped cards
    (``fts-gym evaluate --env all --references --out fts_gym/data/cards`` regenerates them).
    """
    say = log or (lambda message: None)
    episodes = check_episodes(episodes)
    if out is not None:
        check_writable_dir(out, "--out")
    options: dict[str, Any] = dict(env_kwargs={}, algo=None, vecnormalize=None, step_timeout=None)
    cards: dict[str, dict[str, dict[str, Any]]] = {}
    with make_runner(jobs) as runner:
        for env_id in [get_task(e).id for e in env_ids]:
            t0 = time.perf_counter()
            policies = reference_policies(env_id, filtered=False)
            futures = {p: _run(runner, p, env_id, episodes, jobs, options) for p in policies}
            runs = {p: _collect(f) for p, f in futures.items()}
            limits = {r.episode: r for r in runs["oracle"][1]} if "oracle" in runs else None
            references = {p: runs[p][0] for p in policies if p in CARD_REFERENCES}
            run = {"wall_time_s": time.perf_counter() - t0, "jobs": jobs}
            cards[env_id] = {
                p: build_card(
                    env_id,
                    None,
                    {"spec": p, "name": p, "kind": "reference"},
                    runs[p][0],
                    references,
                    limits,
                    run,
                )
                for p in policies
            }
            say(
                f"evaluate: {env_id}: reference cards of {', '.join(policies)} ({time.perf_counter() - t0:.1f} s)"
            )
    if out is not None:
        for env_id, by_policy in cards.items():
            folder = Path(out) / short_name(env_id)
            folder.mkdir(parents=True, exist_ok=True)
            for policy, card in by_policy.items():
                atomic_write_json(folder / f"{policy}.json", card, null_nonfinite=True)
    return cards


def score(
    policy: str,
    env_id: str,
    episodes: int = PROTOCOL_EPISODES,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """The card of ``policy`` (a spec, :mod:`fts_gym.training.agents`) on ``env_id``, from a notebook.

    ``env_kwargs`` are the env's constructor arguments. Nothing is written; see
    :func:`score_envs` for workers, timeouts and output.
    """
    return score_envs(policy, [env_id], episodes, env_kwargs or None)[get_task(env_id).id]
