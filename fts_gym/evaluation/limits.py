"""The physical limit of every evaluated episode: the minimum-time bracket of its initial state, cached.

For each env of a comparison and each episode ``i`` (reset seed ``eval_seed + i``),
:func:`fts_gym.optimal.minimum_time` gives a certified bracket ``lower <= T* <= upper``
on the least time after which any admissible input keeps the env inside its goal
tolerance (with the safety constraint). A policy's **ratio to the limit** on that
episode is ``time_to_goal / lower`` (:func:`ratios_to_limit`): 1 is as fast as
physically possible, and no policy that keeps the constraints can score below 1.

The brackets are read from the evaluated episodes' own ``initial_state`` (and
seed: a randomized ObstacleReaching layout is drawn from it) and kept in
``limits.csv`` beside ``comparison.csv`` (:data:`LIMITS_COLUMNS`). A rerun reuses
a stored row only after checking that its env, episode, seed and initial state
are exactly those of the episodes now evaluated (:func:`resolve_limits`); the ratio
is computed when the reports are built, so ``comparison.csv`` keeps its columns.

Envs without a bracket (ScalarTracking: :func:`~fts_gym.optimal.minimum_time`
raises ``TypeError``) get rows with ``lower = upper = nan`` and ``method``
``"unsupported: ..."``; their ratio cells stay empty.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.io import atomic_write_text
from fts_gym.envs.registry import get_task
from fts_gym.evaluation.environments import make_env
from fts_gym.evaluation.rollouts import evaluate, run_episode
from fts_gym.evaluation.shipped_brackets import matching, shipped_brackets
from fts_gym.evaluation.statistics import bootstrap_ci
from fts_gym.optimal import OraclePolicy, minimum_time

__all__ = [
    "LIMITS_COLUMNS",
    "LIMITS_FILE",
    "EpisodeLimit",
    "EpisodeOracles",
    "bracket_episodes",
    "bracket_stats",
    "limit_summary",
    "below_limit",
    "bracket_sentence",
    "episode_limit",
    "episode_ratio",
    "episode_starts",
    "limit_columns",
    "has_minimum_time",
    "limit_ratio_summary",
    "oracle_episodes",
    "read_limits",
    "ratios_to_limit",
    "resolve_limits",
    "write_limits",
]

#: File name of the cache in a results folder.
LIMITS_FILE = "limits.csv"
#: Columns of ``limits.csv`` (``initial_state`` a JSON list, floats written by ``repr``).
LIMITS_COLUMNS = ("env_id", "episode", "seed", "initial_state", "lower", "upper", "method")
#: Relative slack of :func:`below_limit` (times are multiples of ``dt`` up to rounding).
BELOW_TOLERANCE = 1e-9

#: ``{episode: (seed, initial_state)}`` of one env.
Starts = Mapping[int, tuple[int, tuple[float, ...]]]


@dataclass(frozen=True)
class EpisodeLimit:
    """The minimum-time bracket of one episode's initial state (a row of ``limits.csv``).

    Attributes
    ----------
    env_id : str
    episode, seed : int
        Episode index and its reset seed.
    initial_state : tuple of float
        The physical start the bracket is for.
    lower, upper : float
        Seconds (``nan`` when the env has no bracket).
    method : str
        :attr:`fts_gym.optimal.MinimumTime.method`, or ``"unsupported: ..."``.
    """

    env_id: str
    episode: int
    seed: int
    initial_state: tuple[float, ...]
    lower: float
    upper: float
    method: str

    def row(self) -> dict[str, Any]:
        """The CSV row (floats by ``repr``: the round trip is exact)."""
        return {
            "env_id": self.env_id,
            "episode": self.episode,
            "seed": self.seed,
            "initial_state": json.dumps(list(self.initial_state)),
            "lower": repr(self.lower),
            "upper": repr(self.upper),
            "method": self.method,
        }


class EpisodeOracles:
    """The oracles of a batch of episodes: row ``j`` replays episode ``j``'s own minimum-time sequence.

    The batched form of :class:`~fts_gym.optimal.OraclePolicy` for ``evaluate(..., batched=True)``:
    the step index of each row is the ``state`` passed back (reset by ``episode_start``), and past
    its end a sequence repeats its last action, as :class:`~fts_gym.optimal.OraclePolicy` does.
    The actions are float64 rows of the sequences, so the native vector env (bitwise the single
    env under the same actions) gives the episodes of :class:`~fts_gym.optimal.OraclePolicy`
    on the single env bit for bit.

    Parameters
    ----------
    results : sequence of MinimumTime
        One bracket per episode of the batch, in episode order.
    """

    def __init__(self, results: Sequence[Any]) -> None:
        self.actions = [np.asarray(r.actions, dtype=np.float64) for r in results]

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(actions, next step indices)`` for a batch of observations (one row per episode)."""
        n = np.shape(observation)[0]
        if n != len(self.actions):
            raise ValueError(f"EpisodeOracles: {len(self.actions)} sequences, a batch of {n} observations")
        ks = np.zeros(n, dtype=np.int64) if state is None else np.asarray(state, dtype=np.int64).reshape(n)
        if episode_start is not None:
            ks = np.where(np.asarray(episode_start, dtype=bool).reshape(n), 0, ks)
        rows = np.array([a[min(int(k), len(a) - 1)] for a, k in zip(self.actions, ks)], dtype=np.float64)
        return rows, ks + 1


def has_minimum_time(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> bool:
    """Whether :func:`fts_gym.optimal.minimum_time` brackets ``env_id`` (its task record has a ``minimum_time``)."""
    return get_task(env_id).minimum_time is not None


def episode_starts(runs: Sequence[Any]) -> dict[str, dict[int, tuple[int, tuple[float, ...]]]]:
    """Per env, ``{episode: (seed, initial_state)}`` read from the runs' evaluated episodes.

    Raises
    ------
    ValueError
        Two runs of one env disagree on an episode's seed or initial state (they
        were not evaluated on paired starts).
    """
    out: dict[str, dict[int, tuple[int, tuple[float, ...]]]] = {}
    for run in runs:
        starts = out.setdefault(run.env_id, {})
        for ep in run.episodes:
            start = (int(ep.seed), tuple(float(v) for v in ep.initial_state))
            known = starts.setdefault(int(ep.episode), start)
            if known != start:
                raise ValueError(
                    f"runs of {run.env_id} disagree on episode {ep.episode}: {run.policy} starts from "
                    f"seed {start[0]}, state {list(start[1])}; another run from seed {known[0]}, "
                    f"state {list(known[1])}"
                )
    return out


def bracket_episodes(
    env_id: str,
    starts: Starts,
    env_kwargs: Mapping[str, Any] | None = None,
    horizon: float | None = None,
    shipped: bool = True,
) -> list[tuple[EpisodeLimit, Any]]:
    """Bracket the minimum time of each episode's start: ``[(EpisodeLimit, MinimumTime or None), ...]``.

    The env is ``make_env(env_id, env_kwargs, horizon)`` (the episode length is the bracket's
    horizon). A start the task's shipped file holds for this env (same key, same seed, same
    initial state; :func:`~fts_gym.evaluation.shipped_brackets.shipped_brackets`) is read from
    it; any other is computed: the env is reset with the episode's seed first (so a randomized
    layout is that episode's), then :func:`fts_gym.optimal.minimum_time` runs from its
    ``initial_state``, each search hinted with the previous answer. ``shipped=False``
    computes every start. For an env without a bracket the rows hold ``nan`` and the second
    entries are ``None``.
    """

    env = make_env(env_id, env_kwargs, horizon)
    out: list[tuple[EpisodeLimit, Any]] = []
    hint: int | None = None
    try:
        known = shipped_brackets(env)[0] if shipped else None
        for episode in sorted(starts):
            seed, x0 = starts[episode]
            result = matching(known, seed, x0)
            if result is None:
                env.reset(seed=int(seed))
                try:
                    result = minimum_time(env, np.array(x0, dtype=np.float64), hint=hint)
                except TypeError as exc:  # no bracket for this env (ScalarTracking)
                    row = EpisodeLimit(env_id, episode, seed, x0, math.nan, math.nan, f"unsupported: {exc}")
                    out.append((row, None))
                    continue
            hint = result.upper_steps if math.isfinite(result.upper) else None
            row = EpisodeLimit(env_id, episode, seed, x0, result.lower, result.upper, result.method)
            out.append((row, result))
    finally:
        env.close()
    return out


def oracle_episodes(
    env_id: str,
    n_episodes: int,
    seed: int,
    env_kwargs: Mapping[str, Any] | None = None,
    horizon: float | None = None,
) -> tuple[list[Any], list[EpisodeLimit]]:
    """Replay each episode's own minimum-time input sequence from its start: one open-loop policy per episode.

    Episode ``i`` is reset with seed ``seed + i`` (as :func:`~fts_gym.evaluation.evaluate`
    does) on ``make_env(env_id, env_kwargs, horizon)``, its start bracketed by :func:`bracket_episodes`, and the
    :class:`~fts_gym.optimal.OraclePolicy` of that bracket run by
    :func:`~fts_gym.evaluation.run_episode` with the same seed (so the same start and layout).
    The replay of a computed sequence settles at its ``upper`` bound exactly; a shipped one that
    does not (the plant changed under an unchanged key) is computed again and replayed.

    Returns
    -------
    episodes : list of EpisodeResult
    limits : list of EpisodeLimit
        The brackets, one per episode.

    Raises
    ------
    ValueError
        ``env_id`` has no bracket (:func:`has_minimum_time`).
    """

    if not has_minimum_time(env_id, env_kwargs):
        raise ValueError(f"oracle_episodes: env_id {env_id!r} has no minimum-time bracket")
    env = make_env(env_id, env_kwargs, horizon)
    try:
        starts = {}
        for i in range(n_episodes):
            env.reset(seed=seed + i)
            starts[i] = (seed + i, tuple(float(v) for v in env.unwrapped.state))
        brackets = bracket_episodes(env_id, starts, env_kwargs, horizon)
        if get_task(env_id).vector_env_class is not None:  # all episodes in lock step, each its own sequence
            oracles = EpisodeOracles([result for _, result in brackets])
            episodes = evaluate(oracles, env_id, n_episodes, seed, env_kwargs, horizon=horizon, batched=True)
        else:
            episodes = [
                run_episode(OraclePolicy(result), env, row.seed, row.episode) for row, result in brackets
            ]
        known = shipped_brackets(env)[0]
        for i, ((row, _), ep) in enumerate(zip(brackets, episodes)):
            if ep.time_to_goal != row.upper and matching(known, row.seed, row.initial_state) is not None:
                start = {row.episode: starts[row.episode]}
                brackets[i] = bracket_episodes(env_id, start, env_kwargs, horizon, shipped=False)[0]
                episodes[i] = run_episode(OraclePolicy(brackets[i][1]), env, row.seed, row.episode)
    finally:
        env.close()
    return episodes, [row for row, _ in brackets]


def write_limits(path: str | os.PathLike[str], limits: Iterable[EpisodeLimit]) -> Path:
    """Write ``limits.csv`` (:data:`LIMITS_COLUMNS`), atomically."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(LIMITS_COLUMNS), lineterminator="\n")
    writer.writeheader()
    for limit in limits:
        writer.writerow(limit.row())
    return atomic_write_text(path, text.getvalue())


def read_limits(path: str | os.PathLike[str]) -> list[EpisodeLimit]:
    """Read a file written by :func:`write_limits` (plain parsing: numbers, a JSON list, text).

    Raises
    ------
    ValueError
        A missing column or a field that does not parse (the message names the row).
    """
    out = []
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None or list(reader.fieldnames) != list(LIMITS_COLUMNS):
            raise ValueError(f"{path}: columns must be {list(LIMITS_COLUMNS)}, got {reader.fieldnames}")
        for line, row in enumerate(reader, 2):
            try:
                state = json.loads(row["initial_state"])
                if not isinstance(state, list):
                    raise ValueError(f"initial_state must be a JSON list, got {row['initial_state']!r}")
                out.append(
                    EpisodeLimit(
                        row["env_id"],
                        int(row["episode"]),
                        int(row["seed"]),
                        tuple(float(v) for v in state),
                        float(row["lower"]),
                        float(row["upper"]),
                        row["method"],
                    )
                )
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path}, line {line}: {exc}") from exc
    return out


def _matching(rows: Iterable[EpisodeLimit], env_id: str, starts: Starts) -> dict[int, EpisodeLimit] | None:
    """The rows of ``env_id`` keyed by episode if they cover exactly ``starts`` (same seeds and states)."""
    by_episode = {r.episode: r for r in rows if r.env_id == env_id}
    if set(by_episode) != set(starts):
        return None
    for episode, (seed, x0) in starts.items():
        row = by_episode[episode]
        if row.seed != seed or row.initial_state != x0:
            return None
    return by_episode


def resolve_limits(
    runs: Sequence[Any],
    out: str | os.PathLike[str],
    fresh: Iterable[EpisodeLimit] = (),
    log: Callable[[str], None] | None = None,
) -> dict[str, dict[int, EpisodeLimit]]:
    """The bracket of every evaluated episode, from ``fresh`` rows, the cache in ``out``, or computed; write the cache.

    Parameters
    ----------
    runs : sequence of PolicyRunLike
        The evaluated runs (their episodes' seeds and initial states define what is needed).
    out : path-like
        Results folder; ``out/limits.csv`` is read if present and rewritten.
    fresh : iterable of EpisodeLimit
        Brackets computed in this run (the oracle jobs'); used for an env when they
        match its starts exactly.
    log : callable, optional
        Receives one line per env saying where its brackets came from.

    Returns
    -------
    dict
        ``{env_id: {episode: EpisodeLimit}}`` for every env of ``runs``.

    Notes
    -----
    The cache is verified, not trusted: an env's stored rows are used only when
    their episodes, seeds and initial states are exactly those of ``runs``
    (a different ``--episodes`` or ``eval_seed`` recomputes that env); an
    unreadable file is recomputed in full. The cache does not record the
    ``fts_gym`` version: delete ``limits.csv`` after changing :mod:`fts_gym.optimal`.
    """
    say = log or (lambda message: None)
    path = Path(out) / LIMITS_FILE
    fresh_rows = list(fresh)
    cached: list[EpisodeLimit] = []
    if path.exists():
        try:
            cached = read_limits(path)
        except (OSError, ValueError) as exc:
            say(f"limits: ignoring {path} ({exc}); recomputing")
    resolved: dict[str, dict[int, EpisodeLimit]] = {}
    for env_id, starts in episode_starts(runs).items():
        rows = _matching(fresh_rows, env_id, starts)
        source = "from the oracle run"
        if rows is None:
            rows, source = _matching(cached, env_id, starts), f"reused from {path}"
        if rows is None:
            rows = {r.episode: r for r, _ in bracket_episodes(env_id, starts)}
            source = (
                "computed" if any(math.isfinite(r.lower) for r in rows.values()) else "empty (no bracket)"
            )
        resolved[env_id] = rows
        say(f"limits: {env_id}: {len(rows)} brackets {source}")
    write_limits(path, [row for rows in resolved.values() for _, row in sorted(rows.items())])
    return resolved


def episode_limit(ep: Any, limits: Mapping[int, EpisodeLimit] | None) -> EpisodeLimit | None:
    """The bracket of episode ``ep`` in ``limits`` if it is for the same seed and initial state, else ``None``."""
    limit = (limits or {}).get(int(ep.episode))
    if limit is None or limit.seed != ep.seed or limit.initial_state != tuple(ep.initial_state):
        return None
    return limit


def episode_ratio(ep: Any, limits: Mapping[int, EpisodeLimit] | None) -> float:
    """``time_to_goal / lower`` of one episode; ``nan`` when it did not settle, has no matching bracket, or ``lower`` is 0 or ``nan``."""
    limit = episode_limit(ep, limits)
    if limit is None or not (
        math.isfinite(ep.time_to_goal) and math.isfinite(limit.lower) and limit.lower > 0
    ):
        return math.nan
    return float(ep.time_to_goal / limit.lower)


def ratios_to_limit(run: Any, limits: Mapping[int, EpisodeLimit] | None) -> list[float]:
    """Per episode ``time_to_goal / lower`` of ``run`` (:func:`episode_ratio`), over the episodes that have one.

    An episode counts only if its bracket is for the same seed and initial state;
    ``lower == 0`` (a start already inside the tolerance) and ``nan`` (no bracket)
    are left out.
    """
    ratios = [episode_ratio(ep, limits) for ep in run.episodes]
    return [r for r in ratios if math.isfinite(r)]


def limit_columns(
    episodes: Sequence[Any], limits: Mapping[int, EpisodeLimit] | None
) -> dict[str, list[float]]:
    """Per-episode columns ``limit_lower``, ``limit_upper`` (seconds) and ``ratio_to_limit`` (:func:`episode_ratio`); ``nan`` where undefined."""
    matched = [episode_limit(ep, limits) for ep in episodes]
    return {
        "limit_lower": [math.nan if m is None else m.lower for m in matched],
        "limit_upper": [math.nan if m is None else m.upper for m in matched],
        "ratio_to_limit": [episode_ratio(ep, limits) for ep in episodes],
    }


def below_limit(
    runs: Sequence[Any], limits: Mapping[str, Mapping[int, EpisodeLimit]], safe_only: bool = True
) -> list[dict[str, Any]]:
    """Episodes whose ``time_to_goal`` is below the bracket's ``lower`` (there should be none).

    Parameters
    ----------
    runs : sequence of PolicyRunLike
    limits : mapping
        :func:`resolve_limits` output.
    safe_only : bool
        Check only episodes with no safety cost and no collision: the bound holds for
        inputs that keep the constraint, a policy cutting through the safety margin
        may legitimately be faster.

    Returns
    -------
    list of dict
        ``env_id, policy, episode, time_to_goal, lower`` of each offending episode.
    """
    bad = []
    for run in runs:
        env_limits = limits.get(run.env_id, {})
        for ep in run.episodes:
            limit = episode_limit(ep, env_limits)
            if limit is None or not (math.isfinite(ep.time_to_goal) and math.isfinite(limit.lower)):
                continue
            if safe_only and (ep.cost > 0 or ep.collision):
                continue
            if ep.time_to_goal < limit.lower * (1.0 - BELOW_TOLERANCE):
                bad.append(
                    dict(
                        env_id=run.env_id,
                        policy=run.policy,
                        episode=ep.episode,
                        time_to_goal=ep.time_to_goal,
                        lower=limit.lower,
                    )
                )
    return bad


def limit_ratio_summary(
    run: Any, limits: Mapping[int, EpisodeLimit] | None, n_boot: int = 2000, seed: int = 0
) -> dict[str, Any]:
    """Median of :func:`ratios_to_limit` with its percentile-bootstrap interval: ``{"median", "ci", "n"}``.

    ``median`` is ``nan`` (and ``n`` 0) when no episode has a ratio.
    """

    ratios = ratios_to_limit(run, limits)
    if not ratios:
        return {"median": math.nan, "ci": [math.nan, math.nan], "n": 0}
    lo, hi = bootstrap_ci(ratios, np.median, n_boot=n_boot, rng=seed)
    return {"median": float(np.median(ratios)), "ci": [lo, hi], "n": len(ratios)}


def bracket_stats(limits: Mapping[int, EpisodeLimit] | None) -> dict[str, Any]:
    """An env's brackets in numbers: ``n``, ``exact`` (``lower == upper``), ``median_lower``, ``median_upper``, ``median_gap`` (relative to ``upper``), ``methods``."""
    rows = list((limits or {}).values())
    lower = np.array([r.lower for r in rows], dtype=np.float64)
    upper = np.array([r.upper for r in rows], dtype=np.float64)
    finite = np.isfinite(upper) & (upper > 0) & np.isfinite(lower)
    return {
        "n": len(rows),
        "n_bracketed": int(np.sum(np.isfinite(lower))),
        "exact": int(np.sum(lower == upper)),
        "median_lower": float(np.median(lower)) if rows else math.nan,
        "median_upper": float(np.median(upper)) if rows else math.nan,
        "median_gap": float(np.median((upper[finite] - lower[finite]) / upper[finite]))
        if finite.any()
        else math.nan,
        "methods": sorted({r.method for r in rows}),
    }


def limit_summary(
    episodes: Sequence[Any], limits: Mapping[int, EpisodeLimit] | None, n_boot: int = 2000, seed: int = 0
) -> dict[str, Any]:
    """What a policy's ``summary.json`` says about the physical limit of its episodes.

    Returns
    -------
    dict
        ``ratio_to_limit`` (:func:`limit_ratio_summary`), ``below_limit`` (the number of safe
        episodes faster than their certified lower bound, :func:`below_limit`: 0 unless a bound
        is wrong) and ``limits`` (:func:`bracket_stats` of the brackets).
    """
    from types import SimpleNamespace

    run = SimpleNamespace(env_id="", policy="", episodes=list(episodes))
    return {
        "ratio_to_limit": limit_ratio_summary(run, limits, n_boot, seed),
        "below_limit": len(below_limit([run], {"": limits or {}})),
        "limits": bracket_stats(limits),
    }


def bracket_sentence(limits: Mapping[int, EpisodeLimit] | None) -> str:
    """One line on an env's brackets for comparison.md: methods, median bounds, how many are exact."""
    rows = list((limits or {}).values())
    if not rows:
        return "Physical limit: not computed."
    if not any(math.isfinite(r.lower) for r in rows):
        return (
            f"Physical limit: none ({rows[0].method.removeprefix('unsupported: ')}); ratio cells are empty."
        )
    st = bracket_stats(limits)
    return (
        f"Physical limit (minimum-time bracket of each episode's start, `limits.csv`; {'; '.join(st['methods'])}): "
        f"median lower bound {st['median_lower']:.4g} s, median upper {st['median_upper']:.4g} s; "
        f"exact (lower = upper) in {st['exact']} of {st['n']} episodes, median relative gap {100 * st['median_gap']:.1f}%. "
        "time / limit = time to goal / lower bound per episode (>= 1 for any policy that keeps the constraints)."
    )
