"""Tests of fts_gym.evaluation.statistics: every interval equals SciPy's on the same data and generator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from fts_gym.evaluation import evaluate, summarize
from fts_gym.evaluation.statistics import (
    BOOTSTRAP_METHODS,
    INTERVALS,
    _iqm_columns,
    bootstrap_ci,
    episode_rates,
    iqm,
    rate_summary,
    stratified_iqm,
    wilson_ci,
)

LINEAR = "fts_gym/LinearSystem-v0"
OBSTACLE = "fts_gym/ObstacleReaching-v0"
DATA = np.random.default_rng(3).gamma(2.0, 1.5, size=60)  # skewed, like times to goal


def _scipy_ci(samples, statistic, method: str, seed: int, n: int = 2000) -> tuple[float, float]:
    res = stats.bootstrap(
        tuple(samples),
        statistic,
        n_resamples=n,
        confidence_level=0.95,
        method=method,
        paired=False,
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


@pytest.mark.parametrize(("statistic", "method"), [(np.median, "percentile"), (np.mean, "BCa")])
def test_bootstrap_ci_is_scipys(statistic, method: str) -> None:
    ours = bootstrap_ci(DATA, statistic, n_boot=2000, rng=11, method=method)
    assert ours == _scipy_ci([DATA], statistic, method, 11)
    assert ours[0] < statistic(DATA) < ours[1]
    assert bootstrap_ci(DATA, statistic, rng=11, method=method) == ours  # fixed seed: reproducible
    assert bootstrap_ci(DATA, statistic, rng=12, method=method) != ours


def test_bootstrap_ci_degenerate_and_bad_level() -> None:
    assert bootstrap_ci([4.0, 4.0], np.mean, method="BCa") == (4.0, 4.0)  # SciPy's BCa would give NaN
    with pytest.raises(ValueError, match="confidence must be in"):
        bootstrap_ci(DATA, confidence=1.0)


def test_summarize_uses_the_methods_it_names() -> None:
    eps = evaluate(lambda o: -np.clip(o, -1, 1), LINEAR, 30, seed=0)
    s = summarize(eps, n_boot=500, seed=5)
    assert s["intervals"] == INTERVALS and BOOTSTRAP_METHODS == {"median": "percentile", "mean": "BCa"}
    # The first metric of METRICS draws first from the seeded generator: replay it with SciPy directly.
    from fts_gym.evaluation.metrics import METRICS

    first = METRICS[0]
    values = np.array([ep.metric(first) for ep in eps])
    values = values[np.isfinite(values)]
    gen = np.random.default_rng(5)
    median_ci = stats.bootstrap((values,), np.median, n_resamples=500, method="percentile", rng=gen)
    assert s["metrics"][first]["median_ci"] == [
        median_ci.confidence_interval.low,
        median_ci.confidence_interval.high,
    ]
    mean_ci = stats.bootstrap((values,), np.mean, n_resamples=500, method="BCa", rng=gen)
    assert s["metrics"][first]["mean_ci"] == [
        mean_ci.confidence_interval.low,
        mean_ci.confidence_interval.high,
    ]


def test_wilson_interval_of_100_of_100_is_binomtests() -> None:
    lo, hi = wilson_ci(100, 100)
    assert lo < 1.0 and hi == 1.0
    ref = stats.binomtest(100, 100).proportion_ci(confidence_level=0.95, method="wilson")
    assert (lo, hi) == (ref.low, ref.high)
    assert lo == pytest.approx(0.96300650, abs=1e-8)
    lo0, hi0 = wilson_ci(0, 100)
    assert lo0 == 0.0 and hi0 > 0.0
    ref = stats.binomtest(37, 80).proportion_ci(confidence_level=0.9, method="wilson")
    assert wilson_ci(37, 80, 0.9) == (ref.low, ref.high)
    assert all(math.isnan(v) for v in wilson_ci(0, 0))
    with pytest.raises(ValueError, match="k must be in"):
        wilson_ci(5, 4)


def test_rates_of_a_summary_are_wilson() -> None:
    eps = evaluate(lambda o: -np.clip(o, -1, 1), LINEAR, 5, seed=0) + evaluate(
        lambda o: np.zeros(2), LINEAR, 3, seed=50
    )
    s = summarize(eps, n_boot=100)
    k = sum(ep.success for ep in eps)
    ref = stats.binomtest(k, len(eps)).proportion_ci(method="wilson")
    assert s["success_rate_ci"] == [ref.low, ref.high] == s["rates"]["success"]["ci"]
    assert s["metrics"]["success"]["mean_ci"] == [ref.low, ref.high]
    assert s["success_rate"] == k / len(eps) and s["rates"]["success"]["k"] == k
    assert set(s["rates"]) == {"success", "violation", "collision", "stall"}
    assert s["rates"]["stall"]["k"] == sum(not ep.success and not ep.collision for ep in eps)


def test_violation_rate_counts_episodes_with_cost() -> None:
    eps = evaluate(lambda o: np.array([0.3, 0.6]), OBSTACLE, 4, seed=0)  # straight at the obstacle
    rates = episode_rates(eps)
    k = sum(ep.cost > 0 for ep in eps)
    assert k > 0 and rates["violation"]["k"] == k and rates["violation"]["n"] == 4
    assert rate_summary([True, False, False, False]) == {
        "k": 1,
        "n": 4,
        "rate": 0.25,
        "ci": list(wilson_ci(1, 4)),
    }


def test_iqm_is_trim_mean() -> None:
    assert iqm(DATA) == stats.trim_mean(DATA, 0.25)
    x = np.array([5.0, 1.0, np.nan, 3.0, 100.0, 2.0])
    assert iqm(x) == stats.trim_mean(x[np.isfinite(x)], 0.25)
    assert math.isnan(iqm([np.nan]))
    stack = np.random.default_rng(0).normal(size=(7, 40))
    stack[np.random.default_rng(1).random(stack.shape) < 0.3] = np.nan
    np.testing.assert_allclose(_iqm_columns(stack), [iqm(c) for c in stack.T], rtol=1e-15)


def _groups() -> list[np.ndarray]:
    gen = np.random.default_rng(4)
    return [gen.normal(mu, 1.0, size=n) for mu, n in ((4.0, 50), (5.0, 40), (4.5, 60), (9.0, 50), (4.2, 30))]


def test_stratified_iqm_is_scipys_bootstrap_with_one_sample_per_seed() -> None:
    groups = _groups()
    out = stratified_iqm(groups, np.median, n_boot=1000, rng=9)
    assert out["per_group"] == [float(np.median(g)) for g in groups]
    assert out["iqm"] == stats.trim_mean([np.median(g) for g in groups], 0.25)

    def statistic(*samples, axis=-1):
        return stats.trim_mean(np.stack([np.median(s, axis=axis) for s in samples]), 0.25, axis=0)

    assert out["ci"] == list(_scipy_ci(groups, statistic, "percentile", 9, 1000))
    assert out["ci"][0] <= out["iqm"] <= out["ci"][1]
    assert stratified_iqm(groups, np.median, n_boot=1000, rng=9) == out  # fixed seed: reproducible


def test_stratified_bootstrap_resamples_within_seeds() -> None:
    # Constant seeds: resampling within a seed cannot move its mean, so the interval has zero width;
    # resampling the pooled episodes would mix the seeds and give a wide one.
    groups = [np.zeros(30), np.ones(30), np.full(30, 0.5), np.full(30, 0.25)]
    out = stratified_iqm(groups, np.mean, n_boot=200, rng=0)
    assert out["ci"] == [out["iqm"], out["iqm"]] == [0.375, 0.375]


def test_stratified_iqm_leaves_out_undefined_seeds_and_holds_single_episodes() -> None:
    groups = [*_groups()[:3], np.full(20, np.nan), np.array([7.0])]
    out = stratified_iqm(groups, np.nanmedian, n_boot=500, rng=1)
    assert out["n_groups"] == 4 and math.isnan(out["per_group"][3]) and out["per_group"][4] == 7.0
    assert out["iqm"] == stats.trim_mean([v for v in out["per_group"] if math.isfinite(v)], 0.25)
    assert out["ci"][0] <= out["iqm"] <= out["ci"][1]
    with pytest.raises(ValueError, match="non-empty"):
        stratified_iqm([np.ones(3), np.array([])], np.mean)
