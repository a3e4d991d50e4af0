"""Statistics over episodes and training seeds, all from SciPy: bootstrap intervals, Wilson intervals, the IQM.

Which interval where
--------------------
* Median of a per-episode metric: **percentile** bootstrap
  (:func:`scipy.stats.bootstrap`, ``method="percentile"``). BCa is not used for
  the median: its acceleration is a jackknife estimate, and the jackknife is
  inconsistent for the median (a non-smooth statistic; the metrics here are
  also full of ties, e.g. times that are multiples of ``dt``).
* Mean of a per-episode metric: **BCa** bootstrap (``method="BCa"``; the mean
  is smooth, so the bias and skewness corrections are sound).
* Rates (success, violation = fraction of episodes with ``cost > 0``,
  collision): **Wilson score** intervals
  (``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``), which
  stay honest at 0/n and n/n (100/100 gives [0.963, 1], not [1, 1]).
* Across training seeds: the **interquartile mean** of a per-seed statistic
  (:func:`iqm`, ``scipy.stats.trim_mean(x, 0.25)``, Agarwal et al. 2021,
  "Deep RL at the edge of the statistical precipice") with a **stratified
  bootstrap** (:func:`stratified_iqm`): the episodes of each seed are
  resampled within that seed (``scipy.stats.bootstrap`` with one sample per
  seed and ``paired=False`` resamples every sample on its own, i.e. stratified
  by seed), the per-seed statistic and their IQM are recomputed, and the
  percentile interval is taken. This is rliable's ``StratifiedBootstrap`` with
  the seeds as strata; rliable itself is not used because its
  ``rliable.library`` cannot be imported with the installed ``arch`` 7.2 and
  pandas 3 (``TypeError`` in ``arch.univariate.base``), and SciPy does the same
  resampling.

Every resampling draws from one ``numpy.random.Generator`` seeded by the
caller, so every interval is reproducible. The statistics of a metric use its
finite values only; the episodes left out (NaN: never settled, no obstacle, no
bound) are counted as ``n_nan``.
"""

from __future__ import annotations

import functools
import inspect
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fts_gym.evaluation.metrics import METRICS, EpisodeResult

#: Bootstrap method of each per-episode statistic (see the module docstring).
BOOTSTRAP_METHODS: dict[str, str] = {"median": "percentile", "mean": "BCa"}

#: Metrics that are 0/1 per episode: their ``mean_ci`` is a Wilson interval.
RATE_METRICS = ("success", "collision")

#: Fraction trimmed from each end by the interquartile mean.
IQM_TRIM = 0.25

#: How :func:`summarize` computes its intervals (stored in every summary).
INTERVALS: dict[str, str] = {
    "median": "percentile bootstrap (scipy.stats.bootstrap)",
    "mean": "BCa bootstrap (scipy.stats.bootstrap)",
    "rates": "Wilson score (scipy.stats.binomtest(k, n).proportion_ci(method='wilson'))",
}


def _check_confidence(confidence: float) -> None:
    if not (isinstance(confidence, (int, float)) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")


def _generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


@functools.cache
def _rng_keyword() -> str:
    """SciPy >= 1.15 calls the bootstrap's generator ``rng``; older versions ``random_state``."""
    from scipy import stats

    return "rng" if "rng" in inspect.signature(stats.bootstrap).parameters else "random_state"


def _scipy_bootstrap(
    samples: Sequence[np.ndarray],
    statistic: Callable[..., Any],
    n_boot: int,
    confidence: float,
    gen: np.random.Generator,
    method: str,
) -> tuple[float, float]:
    """``scipy.stats.bootstrap`` over independent samples (vectorized ``statistic(*samples, axis=-1)``)."""
    from scipy import stats

    bootstrap: Any = stats.bootstrap  # the generator's keyword depends on the SciPy version
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # nan-aware statistics on all-NaN resamples
        res = bootstrap(
            tuple(samples),
            statistic,
            n_resamples=int(n_boot),
            confidence_level=confidence,
            method=method,
            paired=False,
            vectorized=True,
            **{_rng_keyword(): gen},
        )
    ci = res.confidence_interval
    return float(ci.low), float(ci.high)


def bootstrap_ci(
    values: ArrayLike,
    statistic: Callable[..., Any] = np.median,
    n_boot: int = 2000,
    confidence: float = 0.95,
    rng: np.random.Generator | int | None = 0,
    method: str = "percentile",
) -> tuple[float, float]:
    """Bootstrap interval of ``statistic`` over ``values`` by :func:`scipy.stats.bootstrap`.

    Parameters
    ----------
    values : array_like
        One sample (1-D).
    statistic : callable
        Vectorized statistic, called as ``statistic(x, axis=-1)`` (``np.median``, ``np.mean``, ...).
    n_boot : int
        Resamples.
    confidence : float
        Interval level in (0, 1).
    rng : Generator, int or None
        Generator (or its seed) of the resampling; a fixed seed makes the interval reproducible.
    method : {"percentile", "basic", "BCa"}
        SciPy's interval method: ``"percentile"`` for the median, ``"BCa"`` for the
        mean (see the module docstring).

    Returns
    -------
    (lo, hi) : tuple of float
        ``(v, v)`` when every value equals ``v`` (one value included; SciPy
        calls such data degenerate); ``(nan, nan)`` for no values.
    """
    _check_confidence(confidence)
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0:
        return math.nan, math.nan
    if np.all(x == x[0]):
        return float(x[0]), float(x[0])
    return _scipy_bootstrap([x], statistic, n_boot, confidence, _generator(rng), method)


def wilson_ci(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a rate ``k / n`` (``scipy.stats.binomtest(k, n).proportion_ci``).

    Unlike a bootstrap, it has positive width at ``k = 0`` and ``k = n``
    (100/100 at 95%: [0.9630, 1]). ``n = 0`` gives ``(nan, nan)``.
    """
    from scipy import stats

    _check_confidence(confidence)
    k, n = int(k), int(n)
    if n == 0:
        return math.nan, math.nan
    if not 0 <= k <= n:
        raise ValueError(f"k must be in [0, n] = [0, {n}], got {k}")
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def rate_summary(flags: ArrayLike, confidence: float = 0.95) -> dict[str, Any]:
    """``{"k", "n", "rate", "ci"}`` of 0/1 ``flags`` with the :func:`wilson_ci` interval."""
    x = np.asarray(flags, dtype=bool).ravel()
    k, n = int(x.sum()), int(x.size)
    return {"k": k, "n": n, "rate": k / n if n else math.nan, "ci": list(wilson_ci(k, n, confidence))}


def episode_rates(episodes: Sequence[EpisodeResult], confidence: float = 0.95) -> dict[str, dict[str, Any]]:
    """Success, violation (episodes with ``cost > 0``), collision and stall rates with Wilson intervals.

    A stalled episode ends neither settled nor by a collision: the policy stopped short of the
    goal (a saddle or local minimum of a barrier law) or never settled inside the tolerance.
    """
    return {
        "success": rate_summary([ep.success for ep in episodes], confidence),
        "violation": rate_summary([ep.cost > 0 for ep in episodes], confidence),
        "collision": rate_summary([ep.collision for ep in episodes], confidence),
        "stall": rate_summary([not ep.success and not ep.collision for ep in episodes], confidence),
    }


def iqm(values: ArrayLike) -> float:
    """Interquartile mean of the finite ``values``: ``scipy.stats.trim_mean(x, 0.25)`` (NaN if none)."""
    from scipy import stats

    x = np.asarray(values, dtype=np.float64).ravel()
    x = x[np.isfinite(x)]
    return float(stats.trim_mean(x, IQM_TRIM)) if x.size else math.nan


def _iqm_columns(stack: np.ndarray) -> np.ndarray:
    """IQM over axis 0 of ``stack`` (groups x resamples), each column over its finite entries."""
    from scipy import stats

    if np.all(np.isfinite(stack)):
        return np.asarray(stats.trim_mean(stack, IQM_TRIM, axis=0))
    # The same cut as trim_mean (int(0.25 m) from each end) over the m finite entries of each column.
    ordered = np.sort(np.where(np.isfinite(stack), stack, np.inf), axis=0)
    m = np.isfinite(stack).sum(axis=0)
    cut = (IQM_TRIM * m).astype(np.int64)
    rank = np.arange(stack.shape[0])[:, None]
    keep = (rank >= cut) & (rank < m - cut)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(keep, ordered, 0.0).sum(axis=0) / keep.sum(axis=0)


def stratified_iqm(
    groups: Sequence[ArrayLike],
    per_group: Callable[..., Any],
    n_boot: int = 2000,
    confidence: float = 0.95,
    rng: np.random.Generator | int | None = 0,
) -> dict[str, Any]:
    """IQM across groups (training seeds) of a per-group statistic, with a stratified bootstrap interval.

    Parameters
    ----------
    groups : sequence of array_like
        Per-episode values of each group (seed); lengths may differ; NaN allowed
        (e.g. ``time_to_goal`` of an episode that never settled).
    per_group : callable
        Vectorized per-group statistic ``per_group(x, axis=-1)``, NaN-aware where
        needed (``np.nanmedian``, ``np.mean``). Groups whose statistic is not
        finite are left out of the IQM.
    n_boot, confidence, rng
        As in :func:`bootstrap_ci`.

    Returns
    -------
    dict
        ``{"iqm", "ci": [lo, hi], "per_group": [...], "n_groups", "method"}``:
        ``iqm`` is :func:`iqm` of ``per_group`` over the groups; ``ci`` the
        percentile interval of that IQM when the episodes of every group are
        resampled within the group (:func:`scipy.stats.bootstrap` with one
        sample per group, ``paired=False``). Groups of one episode are held
        fixed (resampling one value returns it).
    """
    _check_confidence(confidence)
    arrays = [np.asarray(g, dtype=np.float64).ravel() for g in groups]
    if not arrays or any(a.size == 0 for a in arrays):
        raise ValueError(f"groups must be non-empty, got sizes {[a.size for a in arrays]}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        stats_per_group = [float(per_group(a, axis=-1)) for a in arrays]
    point = iqm(stats_per_group)
    out: dict[str, Any] = {
        "iqm": point,
        "per_group": stats_per_group,
        "n_groups": int(np.isfinite(stats_per_group).sum()),
        "method": "IQM (trim_mean 0.25) over seeds; percentile bootstrap, episodes resampled within each seed",
    }
    resampled = [i for i, a in enumerate(arrays) if a.size > 1]
    if not math.isfinite(point) or not resampled:
        out["ci"] = [point, point]
        return out
    fixed = {i: stats_per_group[i] for i in range(len(arrays)) if i not in resampled}

    def statistic(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        shape = np.shape(per_group(samples[0], axis=axis))
        rows = [np.full(shape, fixed[i]) for i in fixed]
        rows += [np.asarray(per_group(s, axis=axis), dtype=np.float64) for s in samples]
        stack = np.stack(rows)
        return _iqm_columns(stack.reshape(len(rows), -1)).reshape(shape)

    samples = [arrays[i] for i in resampled]
    out["ci"] = list(_scipy_bootstrap(samples, statistic, n_boot, confidence, _generator(rng), "percentile"))
    return out


def _metric_entry(
    name: str, values: np.ndarray, n_boot: int, confidence: float, gen: np.random.Generator
) -> dict[str, Any]:
    finite = values[np.isfinite(values)]
    entry: dict[str, Any] = {"n": int(finite.size), "n_nan": int(values.size - finite.size)}
    if not finite.size:
        nan2 = [math.nan, math.nan]
        entry.update(median=math.nan, median_ci=nan2, mean=math.nan, mean_ci=list(nan2))
        return {**entry, "min": math.nan, "max": math.nan}
    median_ci = bootstrap_ci(finite, np.median, n_boot, confidence, gen, BOOTSTRAP_METHODS["median"])
    if name in RATE_METRICS:
        mean_ci = wilson_ci(int(np.count_nonzero(finite)), finite.size, confidence)
    else:
        mean_ci = bootstrap_ci(finite, np.mean, n_boot, confidence, gen, BOOTSTRAP_METHODS["mean"])
    return {
        **entry,
        "median": float(np.median(finite)),
        "median_ci": list(median_ci),
        "mean": float(np.mean(finite)),
        "mean_ci": list(mean_ci),
        "min": float(np.min(finite)),
        "max": float(np.max(finite)),
    }


def summarize(
    episodes: Sequence[EpisodeResult],
    n_boot: int = 2000,
    seed: int = 0,
    confidence: float = 0.95,
    metadata: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Rates with Wilson intervals and per-metric median and mean with bootstrap intervals.

    Parameters
    ----------
    episodes : sequence of EpisodeResult
    n_boot : int
        Bootstrap resamples per interval.
    seed : int
        Seed of the one bootstrap generator (metrics in :data:`METRICS` order).
    confidence : float
        Interval level.
    metadata : mapping, optional
        Stored under ``"metadata"`` (env id, kwargs, gains, ...).

    Returns
    -------
    dict
        ``{"n_episodes", "confidence", "n_boot", "intervals", "success_rate",
        "success_rate_ci": [lo, hi], "rates": {"success" | "violation" | "stall" |
        "collision": {"k", "n", "rate", "ci"}}, "metrics": {name: {"n",
        "n_nan", "median", "median_ci", "mean", "mean_ci", "min", "max"}},
        "metadata"}``. ``success_rate_ci`` and the ``mean_ci`` of
        :data:`RATE_METRICS` are Wilson intervals; ``median_ci`` is a
        percentile bootstrap and the other ``mean_ci`` BCa (:data:`INTERVALS`).
        Each metric's statistics use its finite values only; ``n_nan`` counts
        the episodes left out (for ``time_to_goal``: the episodes that never
        settled; for ``min_clearance`` and ``settling_time_bound``: all
        episodes when the env has no obstacle or the policy no bound).
    """
    if len(episodes) == 0:
        raise ValueError("summarize needs at least one episode, got none")
    _check_confidence(confidence)
    gen = np.random.default_rng(seed)
    metrics = {
        name: _metric_entry(
            name, np.array([ep.metric(name) for ep in episodes], dtype=np.float64), n_boot, confidence, gen
        )
        for name in METRICS
    }
    rates = episode_rates(episodes, confidence)
    return {
        "n_episodes": len(episodes),
        "confidence": confidence,
        "n_boot": int(n_boot),
        "intervals": dict(INTERVALS),
        "success_rate": rates["success"]["rate"],
        "success_rate_ci": rates["success"]["ci"],
        "rates": rates,
        "metrics": metrics,
        "metadata": dict(metadata or {}),
    }
