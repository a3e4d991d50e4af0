"""fts_gym.analysis: the paper's scalar conditions (Theorems NC, NSC) and Haimo's settling-time function."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fts_gym.analysis import necessary_condition, settling_time, sufficient_condition


def power_field(k: float, alpha: float):
    """h(x) = -k sign(x)|x|^alpha (Lemma FT, scalar case)."""
    return lambda x: -k * np.sign(x) * np.abs(x) ** alpha


def counterexample(x0: float):
    """The paper's x(t) = x0 exp(-t^2): x' = -2 t x with t = sqrt(ln(x0/|x|)), i.e. h(x) = -2 x sqrt(ln(x0/|x|))."""

    def h(x):
        x = np.asarray(x, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(x == 0.0, 0.0, -2.0 * x * np.sqrt(np.log(x0 / np.abs(x))))

    return h


@pytest.mark.parametrize("k,alpha", [(1.0, 0.5), (2.5, 0.1), (0.3, 0.9), (1.7, 0.99)])
def test_power_field_satisfies_both_conditions_with_exact_settling_time(k: float, alpha: float) -> None:
    h = power_field(k, alpha)
    nc = necessary_condition(h)
    assert nc.holds and nc.holds_left and nc.holds_right
    assert nc.slope_right == pytest.approx(-k * nc.probes[-1] ** (alpha - 1), rel=1e-12)
    nsc = sufficient_condition(h)
    assert nsc.found
    assert nsc.alpha == pytest.approx(alpha, abs=2e-6) and nsc.alpha >= alpha
    assert nsc.k == pytest.approx(k, rel=1e-5) and nsc.k <= k
    for p in (2.5, 1.0, 1e-3, -0.7, -40.0):
        r = settling_time(h, p)
        assert r.converged
        assert r.T == pytest.approx(abs(p) ** (1 - alpha) / (k * (1 - alpha)), rel=1e-9)
        assert r.tail_rate == pytest.approx(1 - alpha, rel=1e-6)
    assert settling_time(h, 0.0).T == 0.0


def test_scalar_only_callables_are_accepted() -> None:
    h = lambda x: -math.copysign(abs(x) ** 0.5, x)  # noqa: E731  (math: raises on arrays)
    assert necessary_condition(h).holds
    assert sufficient_condition(h).found
    assert settling_time(h, 4.0).T == pytest.approx(4.0, rel=1e-9)


@pytest.mark.parametrize("x0", [1.5, 2.0, 10.0])
def test_paper_counterexample_satisfies_nc_but_is_not_finite_time(x0: float) -> None:
    h = counterexample(x0)
    # sanity: h is the vector field of x0 exp(-t^2) (x' = -2 t x)
    t = 0.7
    x = x0 * math.exp(-t * t)
    assert float(h(x)) == pytest.approx(-2 * t * x, rel=1e-12)
    nc = necessary_condition(h)
    assert nc.holds, "slope -> -inf at 0 (Theorem NC is necessary only)"
    # the quotient h(x)/x = -2 sqrt(ln(x0/|x|)) at the smallest probe; it grows without bound, slowly
    assert nc.slope_right == pytest.approx(-2 * math.sqrt(math.log(x0 / nc.probes[-1])), rel=1e-12)
    assert np.all(np.diff(nc.quotients_left) < 0)
    nsc = sufficient_condition(h)
    assert not nsc.found and nsc.k is None and nsc.alpha is None
    r = settling_time(h, 1.0)
    assert not r.converged and r.T == math.inf
    # the partial integral is the closed form int_0^S ds / (2 sqrt(ln(x0/p) + s)) = sqrt(c + S) - sqrt(c)
    c = math.log(x0)
    S = math.ceil(math.log(1.0 / 1e-300))
    assert r.partial == pytest.approx(math.sqrt(c + S) - math.sqrt(c), rel=1e-8)


def test_lipschitz_fields_fail_nc_and_nsc_and_diverge() -> None:
    for h in (
        lambda x: -np.asarray(x),
        lambda x: -3 * np.asarray(x) + np.asarray(x) ** 3,
        lambda x: -np.sin(x),
    ):
        assert not necessary_condition(h).holds
        assert not sufficient_condition(h).found
        r = settling_time(h, 0.5)
        assert not r.converged and r.T == math.inf


def test_one_sided_and_non_stable_fields() -> None:
    # finite-time from the right only: h = -sqrt(x) for x > 0, -x for x < 0
    h = lambda x: np.where(np.asarray(x) > 0, -np.sqrt(np.abs(x)), -np.asarray(x))  # noqa: E731
    nc = necessary_condition(h)
    assert nc.holds_right and not nc.holds_left and not nc.holds
    assert not sufficient_condition(h).found
    assert settling_time(h, 1.0).T == pytest.approx(2.0, rel=1e-9)
    assert settling_time(h, -1.0).T == math.inf
    # x h(x) > 0 somewhere: not even stable
    unstable = lambda x: np.where(np.asarray(x) > 0.5, 1.0, -np.sign(x) * np.abs(x) ** 0.5)  # noqa: E731
    nsc = sufficient_condition(unstable)
    assert not nsc.found and "x h(x) < 0 fails" in nsc.reason
    assert settling_time(unstable, 0.9).T == math.inf


def test_log_corrected_power_is_finite_time_and_nsc_needs_a_larger_exponent() -> None:
    """h = -sign(x)|x|^0.6 / ln(2/|x|): FTS (T finite) and sign(x)h <= -k|x|^alpha only for alpha > 0.6."""
    h = lambda x: -np.sign(x) * np.abs(x) ** 0.6 / np.log(2.0 / np.abs(x))  # noqa: E731
    nsc = sufficient_condition(h)
    assert nsc.found and nsc.alpha > 0.6 and nsc.alpha == pytest.approx(0.6, abs=1e-4)
    x = np.geomspace(1.0, 1e-250, 2000)
    assert np.all(-h(x) >= nsc.k * x**nsc.alpha * (1 - 1e-12))
    r = settling_time(h, 1.0)
    # T = int_0^1 ln(2/y) y^-0.6 dy = (ln 2 / 0.4 + 1 / 0.4^2)
    assert r.converged and r.T == pytest.approx(math.log(2) / 0.4 + 1 / 0.16, rel=1e-8)


def test_argument_validation() -> None:
    h = power_field(1.0, 0.5)
    with pytest.raises(ValueError, match="radius"):
        necessary_condition(h, radius=-1.0)
    with pytest.raises(ValueError, match="decades"):
        sufficient_condition(h, decades=0)
    with pytest.raises(ValueError, match="finite"):
        settling_time(h, math.inf)
