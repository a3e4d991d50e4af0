"""The paper's claims about its controllers, checked on the continuous closed loops.

* Theorem LT FTS says "the controller u remains bounded": false when e_1 crosses 0 with e_2 != 0.
* Its gain rule k_i > V(x(0))^(1-alpha) / 2^beta can hold while V rises (the proof needs V' <= 0).
* The remark after Theorem PathUni: the heading error satisfies both scalar conditions (Theorems NC and NSC).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import fts_gym  # noqa: F401
from fts_gym import make_expert
from fts_gym.analysis import necessary_condition, settling_time_function, sufficient_condition
from fts_gym.controllers import CanonicalFormExpert, corrected_gain_rule, paper_gain_rule
from fts_gym.controllers.settling import canonical_cascade, canonical_errors_at, power_decay, power_decay_time


def _observation_from_errors(ex: CanonicalFormExpert, e: np.ndarray) -> np.ndarray:
    """n = 2: [x_1 - x_1^d, x_2] from the virtual errors, x_2 = e_2 + x_2^d = e_2 - k_1 sig(e_1)^alpha."""
    return np.array([e[0], e[1] - ex.k[0] * np.sign(e[0]) * abs(e[0]) ** ex.alpha])


def test_input_is_unbounded_where_e1_crosses_zero() -> None:
    """n = 2, alpha = 0.75: |u| ~ k_1 alpha |e_2(t_c)|^(3/4) |t - t_c|^(-1/4) as e_1 crosses 0 at t_c.

    Measured from x - x^d = (1, -3), k = 1: |u| = 4.28, 10.5, 30.6, 94.0 at t_c - 1e-2, -1e-4, -1e-6, -1e-8
    (1.6, 3.9, 11.2, 34.5 come from another, unstated start; the growth factor per
    factor 100 in |t - t_c| tends to 100^(1/4) = 3.16 in both).
    """
    ex = CanonicalFormExpert([0.0, 0.0], [0.0, 0.0], k=1.0, alpha=0.75)
    times, stages = canonical_cascade(ex, [1.0, -3.0], rtol=1e-12)
    t0, t1, sol, _ = stages[0]  # e_1 driven by e_2 while e_2 decays
    grid = np.linspace(t0, t1, 2001)
    e1 = sol(grid)[0]
    i = int(np.flatnonzero(np.sign(e1[:-1]) != np.sign(e1[1:]))[0])
    t_c = brentq(lambda t: sol(t)[0], grid[i], grid[i + 1], xtol=1e-15, rtol=1e-15)
    u = []
    for delta in (1e-2, 1e-4, 1e-6, 1e-8):
        e = canonical_errors_at(ex, stages, t_c - delta)
        u.append(abs(float(ex.physical_action(_observation_from_errors(ex, e))[0])))
    np.testing.assert_allclose(u, [4.28, 10.5, 30.6, 94.0], rtol=0.01)
    growth = np.array(u[1:]) / np.array(u[:-1])
    assert np.all(np.diff(growth) > 0) and growth[-1] == pytest.approx(100**0.25, rel=0.05)
    e2_c = canonical_errors_at(ex, stages, t_c)[1]
    assert u[-1] * 1e-8**0.25 == pytest.approx(ex.k[0] * 0.75 * abs(e2_c) ** 0.75, rel=0.02)


def test_paper_gain_rule_holds_while_V_rises() -> None:
    """n = 2, alpha = 0.6, e(0) = (0.1, 0.1), k = 0.1: the paper's rule holds, V rises from 0.0100 to 0.0210.

    (Two independent continuous-time integrations give 0.020990 at t = 2.97 s, not 0.0196.)
    The corrected rule (exponent 1 - beta) is not met, as it should not be.
    """
    ex = CanonicalFormExpert([0.0, 0.0], [0.0, 0.0], k=0.1, alpha=0.6)
    obs = _observation_from_errors(ex, np.array([0.1, 0.1]))
    V0 = ex.lyapunov(obs)
    assert V0 == pytest.approx(0.01)
    assert paper_gain_rule(V0, 0.6) < 0.1 < corrected_gain_rule(V0, 0.6, 2)
    times, stages = canonical_cascade(ex, obs)
    grid = np.linspace(0.0, times[0], 3001)
    V = np.array([0.5 * np.sum(canonical_errors_at(ex, stages, t) ** 2) for t in grid])
    assert V.max() == pytest.approx(0.020990, abs=2e-6) and grid[V.argmax()] == pytest.approx(2.97, abs=0.01)
    # independently: the expert's own law integrated in the state
    direct = solve_ivp(
        lambda t, x: [x[1], ex.physical_action(x)[0]],
        (0, 4),
        obs,
        method="DOP853",
        rtol=1e-11,
        atol=1e-14,
        dense_output=True,
    )
    V_direct = max(ex.lyapunov(direct.sol(t)) for t in np.linspace(2.9, 3.05, 151))
    assert V_direct == pytest.approx(V.max(), rel=1e-5)


def test_heading_error_satisfies_both_scalar_conditions() -> None:
    """Remark after Theorem PathUni: theta_e' = h(theta_e) = -k_w sig(theta_e)^alpha meets Theorems NC and NSC.

    Checked with fts_gym.analysis on the default tracking gains, and along the unicycle's closed loop
    (the expert's exact phi_p_dot makes the heading error follow h exactly).
    """
    env = gym.make("fts_gym/UnicycleTracking-v0")
    ex = make_expert(env)
    k_w, alpha = ex.k_omega, ex.alpha

    def h(theta: np.ndarray) -> np.ndarray:
        return -k_w * np.sign(theta) * np.abs(theta) ** alpha

    assert necessary_condition(h).holds  # dh/dtheta -> -inf at 0 (Theorem NC)
    cert = sufficient_condition(h, radius=math.pi)  # sign(x) h(x) <= -k |x|^alpha (Theorem NSC)
    assert (
        cert.found and cert.alpha == pytest.approx(alpha, abs=1e-5) and cert.k == pytest.approx(k_w, rel=1e-5)
    )
    for p in (0.3, -2.5):
        assert settling_time_function(h, p).T == pytest.approx(power_decay_time(p, k_w, alpha), rel=1e-9)

    ref = env.unwrapped.reference
    obs, _ = env.reset(seed=4)
    theta_e0 = float(ex.heading_error(obs))
    q0 = np.r_[obs[0:2] + ref(0.0)[0], math.atan2(obs[3], obs[2])]

    def observe(t: float, q: np.ndarray) -> np.ndarray:
        r, v, acc = ref(t)
        return np.r_[q[:2] - r, math.cos(q[2]), math.sin(q[2]), v, acc]

    def rhs(t: float, q: np.ndarray) -> np.ndarray:
        u, w = ex.physical_action(observe(t, q))
        return np.array([u * math.cos(q[2]), u * math.sin(q[2]), w])

    T_theta = power_decay_time(theta_e0, k_w, alpha)
    checks = np.linspace(0.1, 0.9, 5) * T_theta
    sol = solve_ivp(rhs, (0.0, checks[-1]), q0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=checks)
    got = [float(ex.heading_error(observe(t, q))) for t, q in zip(sol.t, sol.y.T)]
    np.testing.assert_allclose(got, power_decay(theta_e0, k_w, alpha, checks), rtol=1e-5, atol=1e-9)
