"""Summaries over episodes: success rate and, per metric, median, mean and percentile-bootstrap intervals.

The statistics of a metric use its finite values only; the episodes left out
(NaN: never settled, no obstacle, no bound) are counted as ``n_nan``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fts_gym.evaluation.metrics import METRICS, EpisodeResult


def bootstrap_ci(
    values: ArrayLike,
    statistic: Callable[..., Any] = np.median,
    n_boot: int = 2000,
    confidence: float = 0.95,
    rng: np.random.Generator | int | None = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``statistic`` over finite ``values``.

    Resamples the values with replacement ``n_boot`` times (with ``rng``),
    computes ``statistic`` on each resample (along ``axis=1``) and returns the
    ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles. One value
    gives ``(v, v)``; none gives ``(nan, nan)``.
    """
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return math.nan, math.nan
    if x.size == 1:
        return float(x[0]), float(x[0])
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    samples = x[gen.integers(0, x.size, size=(int(n_boot), x.size))]
    stats = statistic(samples, axis=1)
    lo, hi = np.quantile(stats, [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0])
    return float(lo), float(hi)


def summarize(
    episodes: Sequence[EpisodeResult],
    n_boot: int = 2000,
    seed: int = 0,
    confidence: float = 0.95,
    metadata: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Success rate and per-metric median, mean and bootstrap intervals.

    Parameters
    ----------
    episodes : sequence of EpisodeResult
    n_boot : int
        Bootstrap resamples per interval.
    seed : int
        Seed of the bootstrap generator (one generator, metrics in :data:`METRICS` order).
    confidence : float
        Interval level.
    metadata : mapping, optional
        Stored under ``"metadata"`` (env id, kwargs, gains, ...).

    Returns
    -------
    dict
        ``{"n_episodes", "confidence", "n_boot", "success_rate",
        "success_rate_ci": [lo, hi], "metrics": {name: {"n", "n_nan", "median",
        "median_ci": [lo, hi], "mean", "mean_ci": [lo, hi], "min", "max"}},
        "metadata"}``. Each metric's statistics use its finite values only;
        ``n_nan`` counts the episodes left out (for ``time_to_goal``: the episodes
        that never settled; for ``min_clearance`` and ``settling_time_bound``: all
        episodes when the env has no obstacle or the policy no bound).
    """
    if len(episodes) == 0:
        raise ValueError("summarize needs at least one episode, got none")
    rng = np.random.default_rng(seed)
    metrics: dict[str, Any] = {}
    for name in METRICS:
        values = np.array([ep.metric(name) for ep in episodes], dtype=np.float64)
        finite = values[np.isfinite(values)]
        entry: dict[str, Any] = {"n": int(finite.size), "n_nan": int(values.size - finite.size)}
        if finite.size:
            entry.update(
                median=float(np.median(finite)),
                median_ci=list(bootstrap_ci(finite, np.median, n_boot, confidence, rng)),
                mean=float(np.mean(finite)),
                mean_ci=list(bootstrap_ci(finite, np.mean, n_boot, confidence, rng)),
                min=float(np.min(finite)),
                max=float(np.max(finite)),
            )
        else:
            entry.update(
                median=math.nan,
                median_ci=[math.nan, math.nan],
                mean=math.nan,
                mean_ci=[math.nan, math.nan],
                min=math.nan,
                max=math.nan,
            )
        metrics[name] = entry
    return {
        "n_episodes": len(episodes),
        "confidence": confidence,
        "n_boot": int(n_boot),
        "success_rate": metrics["success"]["mean"],
        "success_rate_ci": metrics["success"]["mean_ci"],
        "metrics": metrics,
        "metadata": dict(metadata or {}),
    }
