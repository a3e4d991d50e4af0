"""The scoring protocol of ``fts-gym evaluate``: which episodes a policy is scored on and how.

Protocol 1 (:data:`PROTOCOL`) is the procedure of the committed comparison tables:

* **Episodes.** :data:`PROTOCOL_EPISODES` (100) per env; episode ``i`` is reset with seed
  ``PROTOCOL_SEED + i`` (``PROTOCOL_SEED = 1_000_000``,
  :data:`~fts_gym.evaluation.environments.EVAL_SEED`), on ``gym.make(env_id, **env_kwargs)``
  with the registry's episode length. The env draws its initial state (and a randomized
  layout) from that seed only, so every scored policy starts episode ``i`` from the same
  state as the experts in the tables. :func:`initial_states` lists them;
  :func:`initial_state_hash` is their SHA-256, pinned by the tests.
* **Metrics.** Those of :mod:`fts_gym.evaluation.metrics`, applied to the deterministic
  actions (``predict(obs, deterministic=True)``), summarized by
  :func:`~fts_gym.evaluation.statistics.summarize` with :data:`N_BOOT` resamples seeded with
  ``PROTOCOL_SEED`` (the summary of the tables).
* **Paired comparison.** Per episode, the difference of the times to goal of the scored
  policy and a reference on the same start (:func:`paired_difference`), over the episodes
  both settled, with percentile-bootstrap intervals of the median and the mean.
* **Normalized score.** Per episode ``100 * lower / time_to_goal`` with ``lower`` the
  episode's certified minimum-time lower bound (:mod:`fts_gym.evaluation.limits`), 0 for an
  episode that fails; averaged over the episodes (:func:`normalized_score`). 100 is the
  physical limit; a task without a bracket has no score.
* **Shipped brackets.** The brackets and oracle input sequences of the protocol's starts ship
  with the package (:mod:`fts_gym.evaluation.shipped_brackets`): :func:`protocol_brackets`
  computes them, :func:`ship_brackets` writes a task's file, :func:`shipped_brackets_status`
  says whether it is current (``python tools/ship_brackets.py`` does all three for every task).

Any change to the initial states, the episode length or a metric's definition is a new
protocol: :data:`PROTOCOL` goes up, and cards of different protocols are never ranked
together.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.envs.registry import get_task
from fts_gym.evaluation.environments import EVAL_EPISODES, EVAL_SEED, PROTOCOL, make_env
from fts_gym.evaluation.limits import EpisodeLimit, bracket_episodes, episode_limit
from fts_gym.evaluation.shipped_brackets import read_shipped, shipped_brackets, starts_digest, write_shipped
from fts_gym.evaluation.statistics import bootstrap_ci

__all__ = [
    "N_BOOT",
    "PROTOCOL",
    "PROTOCOL_EPISODES",
    "PROTOCOL_SEED",
    "check_episodes",
    "episode_scores",
    "episode_seeds",
    "initial_state_hash",
    "initial_states",
    "normalized_score",
    "paired_difference",
    "protocol_brackets",
    "ship_brackets",
    "shipped_brackets_status",
]

#: Reset seed of episode 0 (episode ``i``: ``PROTOCOL_SEED + i``), the committed tables' seed.
PROTOCOL_SEED = EVAL_SEED
#: Episodes per env of a full evaluation.
PROTOCOL_EPISODES = EVAL_EPISODES
#: Bootstrap resamples of every interval on a card (those of ``fts-gym compare``).
N_BOOT = 2000


def check_episodes(episodes: Any) -> int:
    """``episodes`` as an int >= 1, else ``ValueError`` naming the value."""
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    return int(episodes)


def episode_seeds(episodes: int = PROTOCOL_EPISODES) -> list[int]:
    """Reset seeds of episodes ``0 .. episodes - 1``: ``PROTOCOL_SEED + i``."""
    return [PROTOCOL_SEED + i for i in range(check_episodes(episodes))]


def initial_states(
    env_id: str, episodes: int = PROTOCOL_EPISODES, env_kwargs: Mapping[str, Any] | None = None
) -> np.ndarray:
    """The physical initial states of the protocol's episodes, shape ``(episodes, n)``, float64.

    Row ``i`` is ``env.unwrapped.state`` after ``env.reset(seed=PROTOCOL_SEED + i)``.
    """
    env = make_env(env_id, env_kwargs)
    try:
        rows = []
        for seed in episode_seeds(episodes):
            env.reset(seed=seed)
            rows.append(np.array(env.unwrapped.state, dtype=np.float64))
    finally:
        env.close()
    return np.array(rows, dtype=np.float64)


def initial_state_hash(
    env_id: str, episodes: int = PROTOCOL_EPISODES, env_kwargs: Mapping[str, Any] | None = None
) -> str:
    """SHA-256 (hex) of the float64 bytes (C order, little-endian) of :func:`initial_states`."""
    return starts_digest(initial_states(env_id, episodes, env_kwargs))


def protocol_brackets(
    env_id: str, episodes: Sequence[int] | None = None, shipped: bool = False
) -> list[tuple[int, int, tuple[float, ...], Any]]:
    """The minimum-time brackets of the protocol's starts: ``[(episode, seed, initial_state, MinimumTime), ...]``.

    Parameters
    ----------
    env_id : str
        A task with a bracket.
    episodes : sequence of int, optional
        Episode indices (default all :data:`PROTOCOL_EPISODES`).
    shipped : bool
        Read the starts the shipped file holds instead of computing them
        (:func:`~fts_gym.evaluation.limits.bracket_episodes`); by default every one is computed.

    Raises
    ------
    ValueError
        ``env_id`` has no bracket, or an episode index is outside the protocol.
    """
    if get_task(env_id).minimum_time is None:
        raise ValueError(f"{env_id} has no minimum-time bracket")
    chosen = list(range(PROTOCOL_EPISODES) if episodes is None else episodes)
    bad = [i for i in chosen if not (isinstance(i, int) and 0 <= i < PROTOCOL_EPISODES)]
    if bad:
        raise ValueError(f"episodes must be in [0, {PROTOCOL_EPISODES}), got {bad}")
    states = initial_states(env_id, max(chosen, default=0) + 1)
    starts = {i: (PROTOCOL_SEED + i, tuple(float(v) for v in states[i])) for i in chosen}
    rows = bracket_episodes(env_id, starts, shipped=shipped)
    return [(row.episode, row.seed, row.initial_state, result) for row, result in rows]


def ship_brackets(
    env_id: str,
    entries: Sequence[tuple[int, int, Sequence[float], Any]],
    root: str | os.PathLike[str] | None = None,
) -> tuple[Path, Path]:
    """Write the shipped file of ``env_id`` from the protocol's brackets (:func:`protocol_brackets` entries, all episodes).

    Raises
    ------
    ValueError
        ``entries`` are not the protocol's episodes and starts, in order.
    """
    states = initial_states(env_id)
    ordered = sorted(entries, key=lambda entry: entry[0])
    if [(e[0], e[1], tuple(e[2])) for e in ordered] != [
        (i, PROTOCOL_SEED + i, tuple(float(v) for v in states[i])) for i in range(PROTOCOL_EPISODES)
    ]:
        raise ValueError(
            f"ship_brackets: entries of {env_id} must be the protocol's {PROTOCOL_EPISODES} starts"
        )
    env = make_env(env_id)
    try:
        return write_shipped(env, ordered, starts_digest(states), root)
    finally:
        env.close()


def shipped_brackets_status(env_id: str, root: str | os.PathLike[str] | None = None) -> str:
    """``"current"`` when the task's shipped brackets are for the protocol's starts as the code now computes them.

    Current means: the file's key equals :func:`~fts_gym.evaluation.shipped_brackets.bracket_key`
    of ``gym.make(env_id)`` (the protocol version, the env's parameters and episode length, the
    digest of the bracket's code), and it holds the protocol's :data:`PROTOCOL_EPISODES`
    episodes, whose initial states are those of :func:`initial_states` (their digest is
    :func:`initial_state_hash`). Otherwise the reason, e.g. ``"no shipped file"`` or
    ``"stale: code_sha256 differs"``. Whether the brackets themselves are what the code
    computes is checked by recomputing them (``python tools/ship_brackets.py --check``).
    """
    env = make_env(env_id)
    try:
        known, reason = shipped_brackets(env, root)
    finally:
        env.close()
    if known is None:
        return reason
    shipped = read_shipped(env_id, root)
    assert shipped is not None  # shipped_brackets read it
    ordered = sorted(shipped.episodes, key=lambda b: b.episode)
    digest = initial_state_hash(env_id)
    if [(b.episode, b.seed) for b in ordered] != list(enumerate(episode_seeds())):
        return "stale: not the protocol's episodes"
    if shipped.starts_sha256 != digest or starts_digest([b.initial_state for b in ordered]) != digest:
        return "stale: the protocol's starts differ"
    return "current"


def episode_scores(episodes: Sequence[Any], limits: Mapping[int, EpisodeLimit] | None) -> list[float]:
    """Per episode ``100 * lower / time_to_goal``; 0 for a failed episode; NaN without a matching bracket.

    ``lower`` is the bracket's lower bound for that episode's seed and initial state
    (:func:`~fts_gym.evaluation.limits.episode_limit`). An episode that succeeds at
    ``time_to_goal == 0`` (it starts inside the tolerance and stays) scores 100.
    """
    scores = []
    for ep in episodes:
        limit = episode_limit(ep, limits)
        if limit is None or not math.isfinite(limit.lower):
            scores.append(math.nan)
        elif not ep.success:
            scores.append(0.0)
        elif ep.time_to_goal <= 0:
            scores.append(100.0)
        else:
            scores.append(100.0 * limit.lower / ep.time_to_goal)
    return scores


def normalized_score(episodes: Sequence[Any], limits: Mapping[int, EpisodeLimit] | None) -> float | None:
    """Mean of :func:`episode_scores`; ``None`` when some episode has no bracket (no score on that task)."""
    scores = episode_scores(episodes, limits)
    if not scores or not all(math.isfinite(s) for s in scores):
        return None
    return float(np.mean(scores))


def paired_difference(
    episodes: Sequence[Any], reference: Sequence[Any], n_boot: int = N_BOOT, seed: int = PROTOCOL_SEED
) -> dict[str, Any]:
    """Time to goal of ``episodes`` minus that of ``reference``, episode by episode on the same starts.

    Parameters
    ----------
    episodes, reference : sequences of EpisodeResult
        Paired by episode index; a pair counts only when both start from the same state and
        both settled (finite time to goal).
    n_boot : int
        Bootstrap resamples.
    seed : int
        Seed of the one generator (the median's interval first, then the mean's).

    Returns
    -------
    dict
        ``n_pairs``; ``median`` and ``median_ci`` (percentile bootstrap), ``mean`` and
        ``mean_ci`` (BCa) of the differences in seconds (negative: faster than the
        reference); ``median_ratio`` (median of the per-pair time ratios over pairs where the
        reference took positive time); ``only_policy_failed`` and ``only_reference_failed``
        (episodes only one of the two did not succeed).
    """
    by_episode = {ep.episode: ep for ep in reference}
    diffs, ratios = [], []
    only_policy, only_reference = 0, 0
    for ep in episodes:
        ref = by_episode.get(ep.episode)
        if ref is None or list(ref.initial_state) != list(ep.initial_state):
            continue
        only_policy += int(ref.success and not ep.success)
        only_reference += int(ep.success and not ref.success)
        if math.isfinite(ep.time_to_goal) and math.isfinite(ref.time_to_goal):
            diffs.append(ep.time_to_goal - ref.time_to_goal)
            if ref.time_to_goal > 0:
                ratios.append(ep.time_to_goal / ref.time_to_goal)
    gen = np.random.default_rng(seed)
    out: dict[str, Any] = {"n_pairs": len(diffs)}
    if diffs:
        out["median"] = float(np.median(diffs))
        out["median_ci"] = list(bootstrap_ci(diffs, np.median, n_boot, rng=gen, method="percentile"))
        out["mean"] = float(np.mean(diffs))
        out["mean_ci"] = list(bootstrap_ci(diffs, np.mean, n_boot, rng=gen, method="BCa"))
    else:
        out.update(
            median=math.nan, median_ci=[math.nan, math.nan], mean=math.nan, mean_ci=[math.nan, math.nan]
        )
    out["median_ratio"] = float(np.median(ratios)) if ratios else math.nan
    out["only_policy_failed"] = only_policy
    out["only_reference_failed"] = only_reference
    return out
