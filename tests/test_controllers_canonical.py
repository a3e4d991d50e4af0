"""Theorem LT FTS: Taylor-mode derivatives vs symbolic differentiation, the proof's identities, the gain rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fts_gym.controllers import (
    CanonicalFormExpert,
    GainError,
    canonical_gain_lower_bound,
    canonical_lyapunov,
    corrected_gain_rule,
    paper_gain_rule,
    path_coupling_constant,
    series_sig_power,
)

sympy = pytest.importorskip("sympy")


def symbolic_control(
    err: np.ndarray, a: np.ndarray, x1d: float, k: np.ndarray, alpha: float
) -> tuple[float, list[float]]:
    """u of eq. LTI FTC with every d/dt x_i^d obtained by sympy differentiation along x_j' = x_{j+1}.

    The sign of each virtual error is fixed from its numerical value at the point
    (sig(s)^alpha = sgn (sgn s)^alpha there), so the expressions are smooth.
    """
    n = len(err)
    xs = sympy.symbols(f"x1:{n + 1}", real=True)
    point = {xs[0]: sympy.Float(err[0] + x1d, 40), **{xs[j]: sympy.Float(err[j], 40) for j in range(1, n)}}
    al = sympy.Float(alpha, 40)

    def ddt(expr):  # total time derivative; x_n never appears in x_i^d for i <= n-1 ... and u never does
        return sum(sympy.diff(expr, xs[j]) * xs[j + 1] for j in range(n - 1)) + (
            sympy.diff(expr, xs[n - 1]) * sympy.Symbol("u") if expr.has(xs[n - 1]) else 0
        )

    def sig(expr):
        sgn = 1 if float(expr.subs(point)) >= 0 else -1
        return sgn * (sgn * expr) ** al

    xd = sympy.Float(x1d, 40)
    errors = []
    for i in range(n - 1):
        e = xs[i] - xd
        errors.append(float(e.subs(point)))
        xd = -sympy.Float(k[i], 40) * sig(e) + ddt(xd)
    e_n = xs[n - 1] - xd
    errors.append(float(e_n.subs(point)))
    xnd_dot = ddt(xd)
    assert not xnd_dot.has(sympy.Symbol("u"))
    u = xnd_dot - sum(sympy.Float(a[i], 40) * xs[i] for i in range(n)) - sympy.Float(k[-1], 40) * sig(e_n)
    return float(u.subs(point).evalf(30)), errors


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_canonical_matches_symbolic_differentiation(n: int) -> None:
    rng = np.random.default_rng(10 + n)
    for _ in range(4 if n >= 4 else 8):
        a = rng.normal(size=n)
        x1d = float(rng.normal(0, 3))
        k = rng.uniform(0.5, 3.0, n)
        alpha = float(rng.uniform((n - 1) / n + 1e-3, 0.99))
        err = rng.normal(0, 1.5, n)
        ex = CanonicalFormExpert(a, [x1d] + [0.0] * (n - 1), k=k, alpha=alpha, action_scale=20.0)
        u_sym, e_sym = symbolic_control(err, a, x1d, k, alpha)
        u = float(ex.physical_action(err)[0])
        assert abs(u - u_sym) <= 1e-10 * max(1.0, abs(u_sym)), (n, err, u, u_sym)
        np.testing.assert_allclose(ex.virtual_errors(err), e_sym, rtol=1e-10, atol=1e-12)


def test_series_power_matches_symbolic_series() -> None:
    t = sympy.Symbol("t")
    rng = np.random.default_rng(20)
    for _ in range(10):
        m = int(rng.integers(1, 6))
        coeffs = rng.normal(size=m + 1)
        alpha = float(rng.uniform(0.05, 0.99))
        poly = sum(sympy.Float(c, 40) * t**q for q, c in enumerate(coeffs))
        sgn = 1 if coeffs[0] > 0 else -1
        series = sympy.series(sgn * (sgn * poly) ** sympy.Float(alpha, 40), t, 0, m + 1).removeO()
        want = [float(series.coeff(t, q)) for q in range(m + 1)]
        got = [float(w[0]) for w in series_sig_power([np.array([c]) for c in coeffs], alpha)]
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)


def test_series_power_singular_rule() -> None:
    """|s_0| <= threshold: higher coefficients are 0 (deliberate rule); just above it they are the exact ones."""
    s = [
        np.array([0.0, 1e-13, -1e-12, 2e-12]),
        np.array([1.0, 1.0, 1.0, 1.0]),
        np.array([0.5, 0.5, 0.5, 0.5]),
    ]
    w = series_sig_power(s, 0.9, threshold=1e-12)
    np.testing.assert_array_equal(w[1][:3], 0.0)
    np.testing.assert_array_equal(w[2][:3], 0.0)
    assert w[1][3] == pytest.approx(0.9 * (2e-12) ** -0.1, rel=1e-12)
    np.testing.assert_allclose(w[0], np.sign(s[0][:]) * np.abs(s[0]) ** 0.9)


def test_virtual_reference_derivatives_match_finite_differences_along_flow() -> None:
    """d/dt x_i^d = x_{i+1}^d + k_i sig(e_i)^alpha (eq. xid exp) against central differences along the chain's flow."""
    n, alpha, k = 4, 0.95, np.array([2.0, 1.5, 2.5, 1.0])
    ex = CanonicalFormExpert(np.zeros(n), [5.0, 0, 0, 0], k=k, alpha=alpha, action_scale=20.0)
    A = np.eye(n, k=1)
    rng = np.random.default_rng(21)
    h = 1e-5
    for _ in range(20):
        err = rng.normal(0, 1, n)
        u = float(ex.physical_action(err)[0])

        def flow(s: float) -> np.ndarray:  # exact motion of the chain with u held: a polynomial in s
            out, term = err.copy(), err.copy()
            for q in range(1, n + 1):
                term = A @ term + (np.eye(n)[-1] * u if q == 1 else 0.0)
                out = out + term * s**q / math.factorial(q)
            return out

        def xd(e: np.ndarray) -> np.ndarray:  # x_i^d in error coordinates: [0, x_2^d, ..., x_n^d]
            return e - ex.virtual_errors(e)

        fd = (xd(flow(h)) - xd(flow(-h))) / (2 * h)
        e = ex.virtual_errors(err)
        ref = xd(err)
        sig_e = k * np.sign(e) * np.abs(e) ** alpha
        # eq. xid exp: d/dt x_i^d = x_{i+1}^d + k_i sig(e_i)^alpha; eq. LTI FTC (a = 0): d/dt x_n^d = u + k_n sig(e_n)^alpha
        exact = np.r_[ref[1:] + sig_e[:-1], u + sig_e[-1]]
        np.testing.assert_allclose(fd, exact, rtol=1e-6, atol=1e-6)


def test_lyapunov_derivative_identity_along_closed_loop() -> None:
    """Along the continuous closed loop V' = sum_{i<n} e_i e_{i+1} - sum_i k_i |e_i|^(1+alpha) (proof of Theorem LT FTS)."""
    n, alpha = 4, 0.9
    k = np.array([2.0, 1.0, 3.0, 1.5])
    a = np.array([0.3, -0.2, 0.1, -0.4])
    ex = CanonicalFormExpert(a, [5.0, 0, 0, 0], k=k, alpha=alpha, action_scale=1e9)
    A = np.eye(n, k=1)
    A[-1] = a
    target = np.array([5.0, 0, 0, 0])
    rng = np.random.default_rng(22)
    for _ in range(10):
        x0 = target + rng.normal(0, 1, n)

        def rhs(t: float, x: np.ndarray) -> np.ndarray:
            return A @ x + np.r_[0.0, 0.0, 0.0, ex.physical_action(x - target)[0]]

        h = 1e-4
        sol = solve_ivp(rhs, [-h, h], x0 - h * rhs(0, x0), rtol=1e-12, atol=1e-12, dense_output=True)
        # central difference of V through x(0) ~ x0 (start slightly before so that t = 0 is x0 to O(h^2))
        xm, x0c, xp = sol.sol(-h), sol.sol(0.0), sol.sol(h)
        dV = (canonical_lyapunov(xp - target, k, alpha) - canonical_lyapunov(xm - target, k, alpha)) / (2 * h)
        e = ex.virtual_errors(x0c - target)
        want = float(np.sum(e[:-1] * e[1:]) - np.sum(k * np.abs(e) ** (1 + alpha)))
        assert abs(dV - want) <= 1e-5 * (1 + abs(want)), (dV, want)


def test_paper_coupling_bound_fails_for_n3_and_the_sharp_constant_holds() -> None:
    # The paper bounds sum e_i e_{i+1} <= V = |e|^2/2; for n = 3 the eigenvector (1, sqrt 2, 1) gives sqrt 2 V.
    e = np.array([1.0, math.sqrt(2.0), 1.0])
    V = 0.5 * e @ e
    assert np.sum(e[:-1] * e[1:]) == pytest.approx(math.sqrt(2.0) * V)
    assert np.sum(e[:-1] * e[1:]) > V
    rng = np.random.default_rng(23)
    for n in range(1, 9):
        lam = path_coupling_constant(n)
        M = (np.eye(n, k=1) + np.eye(n, k=-1)) / 2.0
        assert lam == pytest.approx(2.0 * np.linalg.eigvalsh(M).max() if n > 1 else 0.0, abs=1e-12)
        for _ in range(200):
            e = rng.normal(size=n)
            assert np.sum(e[:-1] * e[1:]) <= lam * 0.5 * (e @ e) + 1e-12
    assert path_coupling_constant(2) == pytest.approx(1.0)  # the paper's constant is right for n = 2


@pytest.mark.parametrize("n,alpha", [(2, 0.7), (3, 0.8)])
def test_bound_dominates_continuous_time_settling(n: int, alpha: float) -> None:
    """The corrected bound against the continuous closed loop integrated to |x - x^d| <= 1e-6."""
    ex = CanonicalFormExpert(np.zeros(n), [1.0] + [0.0] * (n - 1), k=1.5, alpha=alpha, action_scale=1e9)
    A = np.eye(n, k=1)
    rng = np.random.default_rng(24 + n)
    checked = 0
    for _ in range(6):
        err0 = rng.normal(0, 1, n)
        bound = ex.settling_time_bound(err0)
        if bound is None:
            continue

        def reached(t: float, e: np.ndarray) -> float:
            return float(np.linalg.norm(e)) - 1e-6

        reached.terminal = True  # type: ignore[attr-defined]
        sol = solve_ivp(
            lambda t, e: A @ e + np.r_[np.zeros(n - 1), ex.physical_action(e)[0]],
            [0, 1.5 * bound + 1.0],
            err0,
            events=reached,
            rtol=1e-9,
            atol=1e-12,
            max_step=0.01,
            method="LSODA",
        )
        assert sol.t_events[0].size == 1, "did not converge"
        assert sol.t_events[0][0] <= bound, (err0, sol.t_events[0][0], bound)
        checked += 1
    assert checked >= 3


def test_gain_rules() -> None:
    alpha, n = 0.9, 4
    beta = 0.95
    assert paper_gain_rule(16.0, alpha) == pytest.approx(16.0**0.1 / 2**beta)
    assert corrected_gain_rule(16.0, alpha, n) == pytest.approx(
        2 * math.cos(math.pi / 5) * 16.0**0.05 / 2**beta
    )
    err = np.array([-5.0, 0.3, -0.2, 0.1])
    for rule, fn in (
        ("corrected", lambda V: corrected_gain_rule(V, alpha, n)),
        ("paper", lambda V: paper_gain_rule(V, alpha)),
    ):
        k = canonical_gain_lower_bound(err, alpha, rule=rule)
        assert fn(canonical_lyapunov(err, k, alpha)) == pytest.approx(k, rel=1e-6)
        assert fn(canonical_lyapunov(err, 0.99 * k, alpha)) > 0.99 * k  # a smaller gain violates the rule
        assert fn(canonical_lyapunov(err, 2.0 * k, alpha)) < 2.0 * k
    # at the corrected gain the settling-time bound exists (just); a bit above it, it is finite
    k = canonical_gain_lower_bound(err, alpha)
    ex = CanonicalFormExpert(np.zeros(n), [5.0, 0, 0, 0], k=1.01 * k, alpha=alpha)
    assert ex.settling_time_bound(err) is not None
    ex = CanonicalFormExpert(np.zeros(n), [5.0, 0, 0, 0], k=0.9 * k, alpha=alpha)
    assert ex.settling_time_bound(err) is None
    assert canonical_gain_lower_bound(np.zeros(n), alpha) == 0.0


def test_validation() -> None:
    with pytest.raises(GainError, match=r"\(n-1\)/n = 0\.666667 < alpha"):
        CanonicalFormExpert(np.zeros(3), [1.0, 0, 0], alpha=0.6)
    with pytest.raises(GainError, match="k must be"):
        CanonicalFormExpert(np.zeros(3), [1.0, 0, 0], k=[1.0, 0.0, 1.0], alpha=0.9)
    with pytest.raises(GainError, match="k must be"):
        CanonicalFormExpert(np.zeros(3), [1.0, 0, 0], k=[1.0, 1.0], alpha=0.9)
    with pytest.raises(ValueError, match="x_1\\^d, 0"):
        CanonicalFormExpert(np.zeros(3), [1.0, 0.5, 0], alpha=0.9)
