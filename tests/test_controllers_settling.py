"""Exact continuous-time settling times (fts_gym/controllers/settling.py) against closed forms, direct
integration of each expert's own law, and the settling-time bounds."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fts_gym  # noqa: F401
from fts_gym import make_expert
from fts_gym.controllers import CanonicalFormExpert, LinearSystemExpert
from fts_gym.controllers.settling import (
    barrier_settling_time,
    canonical_cascade,
    canonical_errors_at,
    canonical_settling_time,
    exact_settling_time,
    lti_settling_time,
    power_decay,
    power_decay_time,
    tracking_settling_time,
)


def _default_ratios(env_id: str, starts: int, **context_fn) -> np.ndarray:
    env = gym.make(env_id)
    expert = make_expert(env)
    ratios = []
    for seed in range(starts):
        obs, _ = env.reset(seed=seed)
        context = {"reference": env.unwrapped.reference} if "Unicycle" in env_id else {}
        T = exact_settling_time(expert, obs, rtol=1e-9, **context)
        bound = expert.settling_time_bound(obs)
        assert bound is not None and math.isfinite(T)
        ratios.append(T / bound)
    return np.array(ratios)


def test_nintegrator_default_exact_settling_time_below_bound_over_32_starts() -> None:
    """The default n = 4, alpha = 0.95 chain, exact settling time / corrected bound < 1.

    Measured over seeds 0..31: 0.8461 to 0.8552 (64 starts: the same range).
    """
    ratios = _default_ratios("fts_gym/NIntegrator-v0", 32)
    assert np.all(ratios < 1.0)
    assert 0.84 < ratios.min() and ratios.max() < 0.86, (ratios.min(), ratios.max())


@pytest.mark.parametrize(
    "env_id,low,high",
    # measured over seeds 0..29: LinearSystem 0.350-0.489, UnicycleTracking 0.267-0.611
    [("fts_gym/LinearSystem-v0", 0.34, 0.50), ("fts_gym/UnicycleTracking-v0", 0.26, 0.62)],
)
def test_other_experts_exact_settling_time_below_bound(env_id: str, low: float, high: float) -> None:
    ratios = _default_ratios(env_id, 30)
    assert np.all(ratios < 1.0)
    assert low < ratios.min() and ratios.max() < high, (ratios.min(), ratios.max())


def test_nintegrator_from_origin_and_tolerance_independence() -> None:
    """From the origin: 13.8733 s exact against the bound 16.31 s; the result does not move with rtol."""
    expert = make_expert("fts_gym/NIntegrator-v0")
    obs = np.array([-5.0, 0.0, 0.0, 0.0])
    times = [canonical_settling_time(expert, obs, rtol=r) for r in (1e-7, 1e-9, 1e-11)]
    assert times[0] == pytest.approx(times[2], rel=1e-7) and times[1] == pytest.approx(times[2], rel=1e-9)
    assert times[2] == pytest.approx(13.8733462, abs=1e-6)
    assert expert.settling_time_bound(obs) == pytest.approx(16.3101, abs=1e-3)


def test_power_decay_closed_form() -> None:
    e0, k, alpha = -0.7, 1.3, 0.6
    T = power_decay_time(e0, k, alpha)
    sol = solve_ivp(
        lambda t, e: -k * np.sign(e) * np.abs(e) ** alpha, (0, 0.9 * T), [e0], rtol=1e-12, atol=1e-14
    )
    assert power_decay(e0, k, alpha, sol.t[-1]) == pytest.approx(sol.y[0, -1], rel=1e-8)
    assert power_decay(e0, k, alpha, T) == 0.0 and power_decay(e0, k, alpha, 2 * T) == 0.0
    ex = CanonicalFormExpert([0.3], [2.0], k=k, alpha=alpha)  # n = 1: the closed form itself
    assert canonical_settling_time(ex, [e0]) == pytest.approx(T, rel=1e-14)


@pytest.mark.parametrize("n,alpha", [(2, 0.7), (3, 0.8), (4, 0.9)])
def test_cascade_trajectory_matches_direct_integration_of_the_law(n: int, alpha: float) -> None:
    """The error cascade is the expert's own closed loop: integrate x' = A x + B u(x) directly and compare."""
    rng = np.random.default_rng(50 + n)
    a = rng.normal(0, 0.5, n)
    ex = CanonicalFormExpert(a, [1.0] + [0.0] * (n - 1), k=rng.uniform(1.0, 2.0, n), alpha=alpha)
    A = np.eye(n, k=1)
    A[-1] = a
    target = np.r_[1.0, np.zeros(n - 1)]
    obs = rng.normal(0, 1, n)
    times, stages = canonical_cascade(ex, obs)
    assert np.all(np.diff(times) <= 0.0)  # e_n settles first, e_1 last

    def rhs(t: float, err: np.ndarray) -> np.ndarray:
        return A @ (err + target) + np.r_[np.zeros(n - 1), ex.physical_action(err)[0]]

    checks = np.linspace(0.0, 0.8 * times[0], 9)[1:]
    sol = solve_ivp(rhs, (0.0, checks[-1]), obs, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=checks)
    for t, x in zip(sol.t, sol.y.T):
        np.testing.assert_allclose(
            canonical_errors_at(ex, stages, t), ex.virtual_errors(x), rtol=1e-5, atol=1e-8
        )


def test_lti_closed_form_and_direct_integration() -> None:
    lam, alpha = 2.0, 0.5
    ex = LinearSystemExpert(np.zeros((2, 2)), np.eye(2), K1=-lam * np.eye(2), alpha=alpha)
    x0 = np.array([3.0, -1.0])
    r0 = float(np.linalg.norm(x0))
    exact = math.log1p(lam * r0 ** (1 - alpha)) / (lam * (1 - alpha))
    assert lti_settling_time(ex, x0) == pytest.approx(exact, rel=1e-10)
    # a general plant: integrate the expert's own law to |x| = r, then the remaining time from r,
    # where the linear part is negligible: r^(1-alpha)/(1-alpha) up to a factor 1 + O(r^(1-alpha))
    env = gym.make("fts_gym/LinearSystem-v0", random_system_seed=5, n=3)
    ex = make_expert(env)
    A, B = ex.A, ex.B
    x0 = env.reset(seed=2)[0]
    r = 1e-8 * float(np.linalg.norm(x0))

    def small(t: float, x: np.ndarray) -> float:
        return float(np.linalg.norm(x)) - r

    small.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(
        lambda t, x: A @ x + B @ ex.physical_action(x), (0, 50), x0, events=small, rtol=1e-11, atol=1e-20
    )
    direct = float(sol.t_events[0][0]) + r ** (1 - ex.alpha) / (1 - ex.alpha)
    assert lti_settling_time(ex, x0) == pytest.approx(direct, rel=1e-5)


def test_barrier_exact_time_matches_direct_integration() -> None:
    """From the origin the unclipped obstacle loop settles at 5.5267 s (5.52 s to two decimals)."""
    env = gym.make("fts_gym/ObstacleReaching-v0")
    ex = make_expert(env)
    obs, _ = env.reset(seed=0, options={"initial_state": [0.0, 0.0]})
    T = barrier_settling_time(ex, obs)
    assert T == pytest.approx(5.526677, abs=1e-5)
    assert barrier_settling_time(ex, obs, rtol=1e-7) == pytest.approx(T, rel=1e-7)
    a0 = float(np.linalg.norm(obs[:2]))
    r = 1e-6 * a0

    def near(t: float, y: np.ndarray) -> float:
        return float(np.linalg.norm(y[:2])) - r

    near.terminal = True  # type: ignore[attr-defined]
    offset = obs[:2] - obs[2:]  # o - tau
    sol = solve_ivp(
        lambda t, y: ex.physical_action(np.r_[y, y - offset]),
        (0, 30),
        obs[:2],
        events=near,
        rtol=1e-11,
        atol=1e-16,
    )
    # near the goal u ~ -k1 (h r)^alpha r_hat, h = 2 / x_o(tau): the rest takes (h r)^(1-alpha) / (k1 h (1-alpha))
    h = 2.0 / (np.linalg.norm(offset) - ex.safe_distance + 1.0 / ex.epsilon)
    tail = (h * r) ** (1 - ex.alpha) / (ex.k1 * h * (1 - ex.alpha))
    assert float(sol.t_events[0][0]) + tail == pytest.approx(T, rel=1e-4)


def test_tracking_exact_time_matches_direct_integration_of_the_unicycle() -> None:
    env = gym.make("fts_gym/UnicycleTracking-v0")
    ex = make_expert(env)
    ref = env.unwrapped.reference
    obs, _ = env.reset(seed=3)
    T = tracking_settling_time(ex, obs, ref)
    r_g0 = ref(0.0)[0]
    q0 = np.r_[obs[0:2] + r_g0, math.atan2(obs[3], obs[2])]

    def observe(t: float, q: np.ndarray) -> np.ndarray:
        r, v, acc = ref(t)
        return np.r_[q[:2] - r, math.cos(q[2]), math.sin(q[2]), v, acc]

    def rhs(t: float, q: np.ndarray) -> np.ndarray:
        u, w = ex.physical_action(observe(t, q))
        return np.array([u * math.cos(q[2]), u * math.sin(q[2]), w])

    sol = solve_ivp(rhs, (0.0, 0.95 * T), q0, method="DOP853", rtol=1e-9, atol=1e-12, dense_output=True)
    err = [float(np.linalg.norm(observe(t, sol.sol(t))[:2])) for t in (0.9 * T, 0.95 * T)]
    # after T_theta, |r_e| follows Lemma FT exactly: |r_e(t)| = (k (1-alpha) (T - t))^(1/(1-alpha))
    want = [(ex.k * (1 - ex.alpha) * (T - t)) ** (1 / (1 - ex.alpha)) for t in (0.9 * T, 0.95 * T)]
    np.testing.assert_allclose(err, want, rtol=1e-5)


def test_barrier_paper_bound_is_vacuous() -> None:
    """The proof's bound from the origin is ~1.6e8 s against the exact 5.527 s."""
    from fts_gym.controllers.barrier import paper_settling_time_bound

    env = gym.make("fts_gym/ObstacleReaching-v0")
    ex = make_expert(env)
    obs, _ = env.reset(seed=0, options={"initial_state": [0.0, 0.0]})
    bound, c = paper_settling_time_bound(ex, obs)
    assert 1e8 < bound < 3e8 and 1e-3 < c < 3e-3, (bound, c)
    assert (
        paper_settling_time_bound(ex, obs, ray_band=0.1)[0] > bound
    )  # a thinner band: smaller c, larger bound
    assert bound > 1e7 * barrier_settling_time(ex, obs)
