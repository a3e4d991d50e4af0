"""The expert-versus-learner comparison of ``fts-gym compare``: summaries per seed and across seeds.

Runs come in as :class:`PolicyRunLike` records (``fts_gym.training.compare.PolicyRun``):
one ``kind="expert"`` run per env and any number of learner runs (``kind="ppo"``,
``"sac"``, ...), one per training seed, all evaluated on the same paired
initial states. For every learner kind the tables show

* one row per training seed: success with its Wilson interval, median time to
  goal, the paired time ratio to the expert (:func:`paired_time_ratio` on that
  seed), violation rate with its Wilson interval, ... (from that seed's
  :func:`~fts_gym.evaluation.statistics.summarize`);
* one across-seed row: the interquartile mean of the per-seed statistics with
  a stratified bootstrap interval (episodes resampled within each seed,
  :func:`~fts_gym.evaluation.statistics.stratified_iqm`; :func:`across_seeds`).

The pooled summary of all seeds' episodes (``summaries[env][kind]``) is still
computed for ``comparison.json`` but not shown: pooling hides a seed that
never learns. Reference runs (``kind="reference"``: tuned expert, exponential
baseline, oracle; and the expert behind the safety filter, ``kind="expert+filter"``;
:data:`REFERENCE_KINDS`) are one run per env, summarized like the expert, never
as learners. The Markdown tables are built by
:mod:`fts_gym.benchmark.comparison_tables`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from fts_gym.evaluation.limits import limit_ratio_summary, ratios_to_limit
from fts_gym.evaluation.statistics import stratified_iqm, summarize

#: Display names of learner kinds (others are shown as given).
KIND_LABELS = {"ppo": "PPO", "sac": "SAC"}
#: Kind of the expert evaluated behind the safety filter (``fts_gym.training.compare_jobs.expert_job``).
EXPERT_FILTER = "expert+filter"
#: Kinds that are not learners: the paper-gain expert, the reference policies and the expert behind the
#: safety filter (one run per env each, summarized like the expert; no seeds, no IQM).
REFERENCE_KINDS = ("expert", "reference", EXPERT_FILTER)
#: Per env ``{episode: EpisodeLimit}`` (:func:`fts_gym.evaluation.limits.resolve_limits`).
Limits = Mapping[str, Mapping[int, Any]]


class PolicyRunLike(Protocol):
    """What the comparison reports read of one policy's run (``fts_gym.training.compare.PolicyRun``)."""

    env_id: str
    policy: str
    kind: str
    episodes: list[Any]
    train_seed: int | None
    train_timesteps: int | None
    curve: list[dict[str, float]]
    train_wall_time: float | None


def final_validation_success(eval_curve: Sequence[Mapping[str, Any]]) -> float | None:
    """Validation success of the most trained checkpoint of an evaluation curve (``None`` if it is empty).

    ``eval_curve`` is :func:`fts_gym.training.checkpoint_eval.checkpoint_success_curve`'s list.
    """
    if not eval_curve:
        return None
    return float(max(eval_curve, key=lambda row: int(row["num_timesteps"]))["success_rate"])


def paired_time_ratio(ppo_runs: Sequence[PolicyRunLike], expert: PolicyRunLike) -> list[float]:
    """Per-episode ``time_to_goal(learner) / time_to_goal(expert)`` over pairs where both settled in positive time."""
    by_episode = {ep.episode: ep for ep in expert.episodes}
    ratios = []
    for run in ppo_runs:
        for ep in run.episodes:
            ref = by_episode.get(ep.episode)
            if ref is None or ref.initial_state != ep.initial_state:
                continue
            if math.isfinite(ep.time_to_goal) and math.isfinite(ref.time_to_goal) and ref.time_to_goal > 0:
                ratios.append(ep.time_to_goal / ref.time_to_goal)
    return ratios


def kind_label(kind: str) -> str:
    """``"PPO"`` for ``"ppo"``, ``"SAC"`` for ``"sac"``, other kinds as given."""
    return KIND_LABELS.get(kind, kind)


def learner_kinds(runs: Sequence[PolicyRunLike]) -> list[str]:
    """The kinds other than :data:`REFERENCE_KINDS` (expert, references, expert+filter), in order of appearance."""
    return list(dict.fromkeys(r.kind for r in runs if r.kind not in REFERENCE_KINDS))


def reference_runs(runs: Sequence[PolicyRunLike]) -> list[PolicyRunLike]:
    """The runs of :data:`REFERENCE_KINDS` but the expert (tuned expert, LQR, oracle, expert+filter), in order."""
    return [r for r in runs if r.kind in REFERENCE_KINDS and r.kind != "expert"]


# ---------------------------------------------------------------------- across seeds
def _metric_values(name: str) -> Callable[[PolicyRunLike], list[float]]:
    return lambda run: [float(ep.metric(name)) for ep in run.episodes]


#: Across-seed quantities: key -> (per-episode values of a run, per-seed statistic).
_MEDIAN_METRICS = (
    "time_to_goal",
    "min_clearance",
    "settling_time_bound",
    "effort",
    "chattering",
    "saturation",
    "final_error",
    "residual_error",
)
ACROSS_SEED_QUANTITIES: dict[str, tuple[Callable[[PolicyRunLike], list[float]], Callable[..., Any]]] = {
    "success": (lambda r: [float(ep.success) for ep in r.episodes], np.mean),
    "violation": (lambda r: [float(ep.cost > 0) for ep in r.episodes], np.mean),
    "collision": (lambda r: [float(ep.collision) for ep in r.episodes], np.mean),
    "cost_mean": (_metric_values("cost"), np.mean),
    "return_mean": (_metric_values("return"), np.mean),
    **{f"{name}_median": (_metric_values(name), np.nanmedian) for name in _MEDIAN_METRICS},
}


def across_seeds(
    runs: Sequence[PolicyRunLike],
    expert: PolicyRunLike | None = None,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    limits: Mapping[int, Any] | None = None,
) -> dict[str, dict[str, Any]]:
    """IQM over the training seeds of every per-seed statistic, with stratified bootstrap intervals.

    Parameters
    ----------
    runs : sequence of PolicyRunLike
        One learner run per training seed (one kind, one env).
    expert : PolicyRunLike, optional
        The expert's run on the same initial states; adds ``"time_ratio_median"``
        (per seed: the median of :func:`paired_time_ratio` of that seed).
    n_boot, confidence : int, float
        Bootstrap resamples and level.
    seed : int
        Seed of the one generator used for all quantities (in order), so the
        result is reproducible.
    limits : mapping, optional
        ``{episode: EpisodeLimit}`` of the env; adds ``"limit_ratio_median"`` (per
        seed: the median of :func:`~fts_gym.evaluation.limits.ratios_to_limit`), drawn
        last so the other quantities do not change.

    Returns
    -------
    dict
        Key of :data:`ACROSS_SEED_QUANTITIES` (and ``"time_ratio_median"``) ->
        :func:`~fts_gym.evaluation.statistics.stratified_iqm` output
        (``iqm``, ``ci``, ``per_group`` in the order of ``runs``, ``n_groups``).
        Rates are fractions: success ``[1, 1]`` means every resample of every
        seed succeeded, read the per-seed Wilson intervals there.
    """
    if not runs:
        raise ValueError("across_seeds needs at least one run, got none")
    gen = np.random.default_rng(seed)
    out: dict[str, dict[str, Any]] = {}
    for key, (values, statistic) in ACROSS_SEED_QUANTITIES.items():
        out[key] = stratified_iqm([values(r) for r in runs], statistic, n_boot, confidence, gen)
    if expert is not None:
        groups = [paired_time_ratio([r], expert) or [math.nan] for r in runs]
        out["time_ratio_median"] = stratified_iqm(groups, np.nanmedian, n_boot, confidence, gen)
    if limits:
        groups = [ratios_to_limit(r, limits) or [math.nan] for r in runs]
        out["limit_ratio_median"] = stratified_iqm(groups, np.nanmedian, n_boot, confidence, gen)
    for entry in out.values():
        entry["seeds"] = [r.train_seed for r in runs]
    return out


def comparison_summaries(
    runs: Sequence[PolicyRunLike], eval_seed: int, n_boot: int = 2000, limits: Limits | None = None
) -> dict[str, dict[str, Any]]:
    """The summaries of ``comparison.json``: per env, the expert, the references, each learner kind pooled, each seed, across seeds.

    Parameters
    ----------
    runs : sequence of PolicyRunLike
    eval_seed : int
        Seed of every bootstrap.
    n_boot : int
        Bootstrap resamples.
    limits : mapping, optional
        Per env ``{episode: EpisodeLimit}``: adds ``"limit_ratio"`` (``{policy:
        limit_ratio_summary}``) per env and ``"limit_ratio_median"`` to the across-seed blocks.

    Returns
    -------
    dict
        ``{env_id: {"expert": summary, reference policy: summary, kind: pooled
        summary, policy: summary of that seed, ..., "across_seeds": {kind:
        across_seeds(...)}}}``; every summary is
        :func:`~fts_gym.evaluation.statistics.summarize` seeded with ``eval_seed``.
    """

    summaries: dict[str, dict[str, Any]] = {}
    for env_id in dict.fromkeys(r.env_id for r in runs):
        env_runs = [r for r in runs if r.env_id == env_id]
        env_limits = None if limits is None else limits.get(env_id)
        expert = next((r for r in env_runs if r.kind == "expert"), None)
        per_policy: dict[str, Any] = {}
        for r in ([] if expert is None else [expert]) + reference_runs(env_runs):
            per_policy[r.policy] = summarize(r.episodes, n_boot=n_boot, seed=eval_seed)
        across: dict[str, Any] = {}
        for kind in learner_kinds(env_runs):
            learners = [r for r in env_runs if r.kind == kind]
            pooled = [ep for r in learners for ep in r.episodes]
            per_policy[kind] = summarize(pooled, n_boot=n_boot, seed=eval_seed)
            for r in learners:
                per_policy[r.policy] = summarize(r.episodes, n_boot=n_boot, seed=eval_seed)
            across[kind] = across_seeds(learners, expert, n_boot=n_boot, seed=eval_seed, limits=env_limits)
        per_policy["across_seeds"] = across
        if env_limits is not None:
            per_policy["limit_ratio"] = {
                r.policy: limit_ratio_summary(r, env_limits, n_boot, eval_seed) for r in env_runs
            }
        summaries[env_id] = per_policy
    return summaries
