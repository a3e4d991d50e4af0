"""fts_gym.analysis: the paper's scalar conditions (Theorems NC, NSC) and Haimo's settling-time function."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fts_gym.analysis import necessary_condition, settling_time_function, sufficient_condition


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
        r = settling_time_function(h, p)
        assert r.converged
        assert r.T == pytest.approx(abs(p) ** (1 - alpha) / (k * (1 - alpha)), rel=1e-9)
        assert r.tail_rate == pytest.approx(1 - alpha, rel=1e-6)
    assert settling_time_function(h, 0.0).T == 0.0


def test_scalar_only_callables_are_accepted() -> None:
    h = lambda x: -math.copysign(abs(x) ** 0.5, x)  # noqa: E731  (math: raises on arrays)
    assert necessary_condition(h).holds
    assert sufficient_condition(h).found
    assert settling_time_function(h, 4.0).T == pytest.approx(4.0, rel=1e-9)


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
    r = settling_time_function(h, 1.0)
    assert not r.converged and r.T == math.inf
    # the partial integral (L = ln(1/|y|) from 0 to ln(1e300)) is the closed form
    # int dL / (2 sqrt(ln x0 + L)) = sqrt(c + L_end) - sqrt(c)
    c = math.log(x0)
    L_end = math.log(1e300)
    assert r.partial == pytest.approx(math.sqrt(c + L_end) - math.sqrt(c), rel=1e-10)
    assert r.tail_power == pytest.approx(0.5, abs=2e-3)


def test_lipschitz_fields_fail_nc_and_nsc_and_diverge() -> None:
    for h in (
        lambda x: -np.asarray(x),
        lambda x: -3 * np.asarray(x) + np.asarray(x) ** 3,
        lambda x: -np.sin(x),
    ):
        assert not necessary_condition(h).holds
        assert not sufficient_condition(h).found
        r = settling_time_function(h, 0.5)
        assert not r.converged and r.T == math.inf


def test_one_sided_and_non_stable_fields() -> None:
    # finite-time from the right only: h = -sqrt(x) for x > 0, -x for x < 0
    h = lambda x: np.where(np.asarray(x) > 0, -np.sqrt(np.abs(x)), -np.asarray(x))  # noqa: E731
    nc = necessary_condition(h)
    assert nc.holds_right and not nc.holds_left and not nc.holds
    assert not sufficient_condition(h).found
    assert settling_time_function(h, 1.0).T == pytest.approx(2.0, rel=1e-9)
    assert settling_time_function(h, -1.0).T == math.inf
    # x h(x) > 0 somewhere: not even stable
    unstable = lambda x: np.where(np.asarray(x) > 0.5, 1.0, -np.sign(x) * np.abs(x) ** 0.5)  # noqa: E731
    nsc = sufficient_condition(unstable)
    assert not nsc.found and "x h(x) < 0 fails" in nsc.reason
    assert settling_time_function(unstable, 0.9).T == math.inf


def test_log_corrected_power_is_finite_time_and_nsc_needs_a_larger_exponent() -> None:
    """h = -sign(x)|x|^0.6 / ln(2/|x|): FTS (T finite) and sign(x)h <= -k|x|^alpha only for alpha > 0.6."""
    h = lambda x: -np.sign(x) * np.abs(x) ** 0.6 / np.log(2.0 / np.abs(x))  # noqa: E731
    nsc = sufficient_condition(h)
    # The ratio r(L) = |x|^-(alpha - 0.6) / ln(2/|x|) = exp(d L) / (L + ln 2), d = alpha - 0.6, has its
    # minimum at L* = 1/d - ln 2: the certificate is true only if k <= r(L*). (This test used to accept
    # alpha = 0.6 + 1e-6 with k taken on probes down to 1e-280, a certificate that fails near |x| = e^-1e6.)
    assert nsc.found and 0.6 < nsc.alpha < 0.61
    d = nsc.alpha - 0.6
    L_star = 1.0 / d - math.log(2.0)
    assert L_star < math.log(1e300)  # the minimum lies in the probed range
    assert nsc.k <= math.exp(d * L_star) / (L_star + math.log(2.0)) * (1 + 1e-9)
    assert nsc.k >= 0.999 * math.exp(d * L_star) / (L_star + math.log(2.0))  # and is not needlessly small
    x = np.geomspace(1.0, 1e-300, 20001)
    assert np.all(-h(x) >= nsc.k * x**nsc.alpha * (1 - 1e-12))
    r = settling_time_function(h, 1.0)
    # T = int_0^1 ln(2/y) y^-0.6 dy = (ln 2 / 0.4 + 1 / 0.4^2)
    assert r.converged and r.T == pytest.approx(math.log(2) / 0.4 + 1 / 0.16, rel=1e-8)


def test_argument_validation() -> None:
    h = power_field(1.0, 0.5)
    with pytest.raises(ValueError, match="radius"):
        necessary_condition(h, radius=-1.0)
    with pytest.raises(ValueError, match="decades"):
        sufficient_condition(h, decades=0)
    with pytest.raises(ValueError, match="finite"):
        settling_time_function(h, math.inf)


# ------------------------------------------------------------------------- the four counterexamples
def log_field(power: float, x0: float = 1.0):
    """h(y) = -y ln^power(x0/|y|): finite-time for power > 1 although slower than every |y|^alpha."""

    def h(y):
        y = np.asarray(y, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(y == 0.0, 0.0, -y * np.log(x0 / np.abs(y)) ** power)

    return h


@pytest.mark.parametrize("p", [0.5, 0.1, -0.5])
def test_log_squared_field_is_finite_time_with_exact_settling_time(p: float) -> None:
    """(1) h = -y ln^2(1/|y|): T = int_0^p dy / (y ln^2(1/y)) = 1/ln(1/p) (1.443 at 0.5, 0.434 at 0.1)."""
    r = settling_time_function(log_field(2.0), p)
    assert r.converged
    assert r.T == pytest.approx(1.0 / math.log(1.0 / abs(p)), rel=1e-10)
    assert r.tail_power == pytest.approx(2.0, rel=1e-9)
    assert 0.0 < r.tail < 0.01 * r.T  # the extrapolated part below 1e-300 is 1/ln(1e300)
    assert r.tail == pytest.approx(1.0 / math.log(1e300), rel=1e-9)


def test_log_power_1_5_field_is_finite_time_with_exact_settling_time() -> None:
    """(1) h = -y ln^1.5(1/|y|): T = int_0^p dy / (y ln^1.5(1/y)) = 2 / sqrt(ln(1/p)) = 2.40224 at p = 0.5."""
    r = settling_time_function(log_field(1.5), 0.5)
    assert r.converged
    assert r.T == pytest.approx(2.0 / math.sqrt(math.log(2.0)), rel=1e-10)
    assert r.T == pytest.approx(2.402, abs=5e-4)
    # a shifted logarithm is not of the model family: exact to the quadrature, extrapolated tail approximate
    shifted = settling_time_function(log_field(2.0, x0=2.0), 0.5)
    assert shifted.converged and shifted.T == pytest.approx(1.0 / math.log(4.0), rel=1e-4)
    # both are slower than every power law: Theorem NC holds, Theorem NSC finds no certificate
    for power in (1.5, 2.0):
        assert necessary_condition(log_field(power)).holds
        assert not sufficient_condition(log_field(power)).found


def oscillating(x):
    """h(x) = -sign(x)|x|^0.5 (2 + sin ln|x|): finite-time, with a quotient h/x that is not monotone."""
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(x == 0.0, 0.0, -np.sign(x) * np.abs(x) ** 0.5 * (2.0 + np.sin(np.log(np.abs(x)))))


def test_oscillating_field_settling_time_and_necessary_condition() -> None:
    """(2) T(1) = int_0^1 dx / (x^0.5 (2 + sin ln x)) = 1.38574; NC holds although h(x)/x is not monotone."""
    from scipy.integrate import quad

    # independent reference: x = u^2 gives 2 int_0^1 du / (2 + sin(2 ln u)), a bounded integrand
    ref = (
        2.0 * quad(lambda u: 1.0 / (2.0 + math.sin(2.0 * math.log(u))), 0.0, 1.0, limit=2000, epsabs=1e-13)[0]
    )
    assert ref == pytest.approx(1.38574, abs=5e-6)
    for p in (1.0, -1.0):
        r = settling_time_function(oscillating, p)
        assert r.converged and r.T == pytest.approx(ref, rel=1e-9)
    nc = necessary_condition(oscillating)
    assert not np.all(np.diff(nc.quotients_right) < 0)  # the quotient is not monotone ...
    assert nc.holds and nc.holds_left and nc.holds_right  # ... but tends to -inf


def test_oscillating_field_gets_a_true_sufficient_certificate() -> None:
    """(3) The true certificate is alpha = 0.5, k = 1 (min of 2 + sin); the old exponent extrapolation gave
    alpha = 0.3096, k = 7.2e-54, false below about 1e-280."""
    nsc = sufficient_condition(oscillating)
    assert nsc.found
    assert 0.5 <= nsc.alpha <= 0.5 + 1e-5
    # with alpha >= 0.5 the ratio (2 + sin ln x) x^(0.5 - alpha) has its infimum on (0, 1] at the first
    # minimum of sin, ln x = -pi/2: the certificate is true iff k <= that value
    inf_ratio = math.exp((nsc.alpha - 0.5) * math.pi / 2)
    assert 1.0 <= nsc.k <= inf_ratio * (1 + 1e-10)
    # and it holds, evaluated, on a dense log grid down to 1e-300 on both sides (not the probes it was found on)
    x = np.geomspace(1.0, 1e-300, 300_001)
    for s in (1.0, -1.0):
        assert np.all(-s * oscillating(s * x) >= nsc.k * x**nsc.alpha * (1 - 1e-12))


@pytest.mark.parametrize("p", [2e8, 1e12, -3.3e200, 1.7e308])
def test_settling_time_for_large_initial_conditions(p: float) -> None:
    """(4) The old code overflowed for |p| above about 1.8e8; T = 2 sqrt(|p|) for h = -sign(x)|x|^0.5."""
    r = settling_time_function(power_field(1.0, 0.5), p)
    assert r.converged and r.T == pytest.approx(2.0 * math.sqrt(abs(p)), rel=1e-12)


# ---------------------------------------------------------------- the remark after Theorem PathUni
def test_heading_error_of_the_tracking_expert_satisfies_both_scalar_conditions() -> None:
    """Remark after Theorem PathUni: under eq. path-w the heading error obeys theta_e' = h(theta_e) =
    -k_omega sign(theta_e)|theta_e|^alpha, which satisfies Theorem NC and Theorem NSC (k = k_omega).

    Checked on the real closed loop: the unicycle under the default TrackingExpert (unclipped, continuous
    time, solve_ivp) has theta_e(t) = sign(theta_e0)(|theta_e0|^(1-alpha) - k_omega (1-alpha) t)^(1/(1-alpha)),
    the solution of that scalar ODE; and fts_gym.analysis gives the field's verdicts and settling time.
    (The paper writes dh/dtheta_e = -k_omega sign(theta_e)|theta_e|^(alpha-1); the derivative is
    -alpha k_omega |theta_e|^(alpha-1), -> -inf from both sides. NC probes h(x)/x = -k_omega |x|^(alpha-1).)"""
    import gymnasium as gym
    from scipy.integrate import solve_ivp

    import fts_gym

    env = gym.make("fts_gym/UnicycleTracking-v0")
    expert = fts_gym.make_expert(env)
    k_w, alpha = expert.k_omega, expert.alpha
    reference = env.unwrapped.reference

    def obs(t: float, s: np.ndarray) -> np.ndarray:
        r, v, a = reference(t)
        return np.array([s[0] - r[0], s[1] - r[1], math.cos(s[2]), math.sin(s[2]), *v, *a])

    def rhs(t: float, s: np.ndarray) -> list[float]:
        u, omega = expert.physical_action(obs(t, s))
        return [u * math.cos(s[2]), u * math.sin(s[2]), omega]

    s0 = np.array([1.5, -0.5, 2.2])
    th0 = expert.heading_error(obs(0.0, s0))
    T = abs(th0) ** (1 - alpha) / (k_w * (1 - alpha))
    times = np.linspace(0.0, 0.95 * T, 15)
    sol = solve_ivp(rhs, (0.0, times[-1]), s0, t_eval=times, method="DOP853", rtol=1e-11, atol=1e-12)
    assert sol.success
    theta_e = np.array([expert.heading_error(obs(t, s)) for t, s in zip(times, sol.y.T)])
    closed_form = math.copysign(1.0, th0) * (abs(th0) ** (1 - alpha) - k_w * (1 - alpha) * times) ** (
        1 / (1 - alpha)
    )
    np.testing.assert_allclose(theta_e, closed_form, rtol=1e-6, atol=1e-9)

    h = power_field(k_w, alpha)
    nc = necessary_condition(h)
    assert nc.holds and nc.slope_left == pytest.approx(-k_w * nc.probes[-1] ** (alpha - 1), rel=1e-12)
    nsc = sufficient_condition(h)
    assert nsc.found and nsc.alpha == pytest.approx(alpha, abs=2e-6) and nsc.k == pytest.approx(k_w, rel=1e-5)
    assert settling_time_function(h, th0).T == pytest.approx(T, rel=1e-10)
