"""The exponential baselines (fts_gym.controllers.exponential): the paper's laws at alpha = 1 decay at the rates their gains imply."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fts_gym
from fts_gym import make_expert
from fts_gym.controllers import (
    ExponentialBarrierExpert,
    ExponentialScalarExpert,
    ExponentialTrackingExpert,
    GainError,
)
from fts_gym.controllers.lqr import LQRExpert
from fts_gym.controllers.settling import exact_settling_time
from fts_gym.controllers.tracking import wrap_angle
from fts_gym.evaluation import run_episode


def _reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """r_g(t) = [t, cos t] (the paper's tracking example), its velocity and acceleration."""
    return np.array([t, np.cos(t)]), np.array([1.0, -np.sin(t)]), np.array([0.0, -np.cos(t)])


def _tracking_obs(state: np.ndarray, t: float) -> np.ndarray:
    r_g, v_g, a_g = _reference(t)
    theta = state[2]
    return np.concatenate([state[:2] - r_g, [np.cos(theta), np.sin(theta)], v_g, a_g])


def test_tracking_heading_and_position_errors_decay_at_k_omega_and_k() -> None:
    """Unclipped continuous-time loop: theta_e(t) = theta_e0 e^{-k_omega t}; aligned, r_e(t) = r_e0 e^{-k t}."""
    k, k_omega = 1.5, 4.0
    expert = ExponentialTrackingExpert(k=k, k_omega=k_omega, action_scale=1e9)

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        u, omega = expert.physical_action(_tracking_obs(s, t))
        return np.array([u * np.cos(s[2]), u * np.sin(s[2]), omega])

    def theta_e(s: np.ndarray, t: float) -> float:
        return float(expert.heading_error(_tracking_obs(s, t)))

    times = np.linspace(0.0, 3.0, 13)
    s0 = np.array([-2.0, -1.0, 2.0])
    sol = solve_ivp(rhs, (0.0, 3.0), s0, t_eval=times, rtol=1e-11, atol=1e-12, method="DOP853")
    th = np.array([theta_e(sol.y[:, i], t) for i, t in enumerate(times)])
    np.testing.assert_allclose(th, th[0] * np.exp(-k_omega * times), rtol=1e-6, atol=1e-10)
    assert abs(th[0]) > 0.5 and np.all(np.abs(th) > 0)  # never exactly aligned: no finite settling

    # start aligned with the field: theta_e stays 0 and the position error is -k r_e exactly
    r0 = np.array([1.0, -0.5])
    F = _reference(0.0)[1] - k * (r0 - _reference(0.0)[0])
    s0 = np.array([*r0, np.arctan2(F[1], F[0])])
    sol = solve_ivp(rhs, (0.0, 3.0), s0, t_eval=times, rtol=1e-11, atol=1e-12, method="DOP853")
    err = np.array([np.linalg.norm(sol.y[:2, i] - _reference(t)[0]) for i, t in enumerate(times)])
    np.testing.assert_allclose(err, err[0] * np.exp(-k * times), rtol=1e-6)


def test_tracking_alpha_one_has_no_singular_point_at_zero_error() -> None:
    """At r_e = 0 the field's exact derivative -k r_e_dot enters phi_p_dot (the finite-time rule sets it to 0)."""
    expert = ExponentialTrackingExpert(k=2.0, k_omega=3.0)
    obs = np.array([0.0, 0.0, 1.0, 0.0, 1.0, 0.5, 0.2, -0.3])  # on the reference, heading along x
    F, phi, phi_dot = expert.field(obs)
    v, a = obs[4:6], obs[6:8]
    u = np.linalg.norm(v)
    F_dot = a - 2.0 * (u * obs[2:4] - v)  # d/dt (v_g - k r_e), r_e_dot = u [cos, sin] - v_g
    np.testing.assert_allclose(F, v)
    assert phi_dot == pytest.approx((F[0] * F_dot[1] - F[1] * F_dot[0]) / (F @ F), rel=1e-12)
    assert wrap_angle(np.array(phi - np.arctan2(v[1], v[0]))) == pytest.approx(0.0, abs=1e-15)


def test_scalar_error_obeys_e_dot_minus_k_e() -> None:
    """Lemma Sclr FT's law at alpha = 1 on the plant: e(t) = e0 e^{-k t} (continuous time, unclipped)."""
    a, b, k = 1.0, 2.0, 3.0
    expert = ExponentialScalarExpert(a, b, k=k, action_scale=1e9)

    def x_d(t: float) -> tuple[float, float]:
        return np.sin(2.0 * t), 2.0 * np.cos(2.0 * t)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        xd, xd_dot = x_d(t)
        u = expert.physical_action(np.array([x[0] - xd, xd, xd_dot]))[0]
        return np.array([a * x[0] + b * u])

    times = np.linspace(0.0, 4.0, 9)
    sol = solve_ivp(rhs, (0.0, 4.0), [1.5], t_eval=times, rtol=1e-12, atol=1e-14, method="DOP853")
    e = sol.y[0] - np.sin(2.0 * times)
    np.testing.assert_allclose(e, 1.5 * np.exp(-k * times), rtol=1e-7)
    # the finite-time law with the same k settles at |e0|^(1-alpha)/(k(1-alpha)); alpha = 1 does not
    finite = make_expert("fts_gym/ScalarTracking-v0", k=k, alpha=0.5)
    assert finite.settling_time_bound(np.array([1.5, 0.0, 2.0])) == pytest.approx(1.5**0.5 / (0.5 * k))
    assert exact_settling_time(expert, np.array([1.5, 0.0, 2.0])) == np.inf


def test_barrier_sampled_error_contracts_by_one_minus_k1_h_dt_near_the_goal() -> None:
    """Held over dt on the single integrator: ||e_{k+1}|| / ||e_k|| -> 1 - k1 h dt (h from the layout)."""
    env = gym.make("fts_gym/ObstacleReaching-v0")
    base = env.unwrapped
    expert = make_expert(env, law="exponential", k1=20.0)
    assert isinstance(expert, ExponentialBarrierExpert) and expert.gains() == {"k1": 20.0, "epsilon": 1e4}
    obs, _ = env.reset(seed=0, options={"initial_state": base.goal + np.array([0.3, -0.2])})
    rate = expert.goal_rate(obs)
    h = 2.0 / (np.linalg.norm(base.goal - base.obstacle) - base.safe_distance + 1e-4)
    assert rate == pytest.approx(20.0 * h, rel=1e-12)
    errors = []
    for _ in range(150):
        obs, *_ = env.step(expert.predict(obs)[0])
        errors.append(np.linalg.norm(obs[:2]))
    ratios = np.array(errors[1:]) / np.array(errors[:-1])
    assert np.all(ratios < 1.0) and errors[-1] > 0.0  # geometric decay, never exactly at the goal
    assert ratios[-1] == pytest.approx(1.0 - rate * base.dt, rel=1e-5)
    env.close()


def test_barrier_finite_time_law_settles_where_alpha_one_does_not() -> None:
    env = gym.make("fts_gym/ObstacleReaching-v0")
    obs, _ = env.reset(seed=3)
    finite = make_expert(env)
    assert np.isfinite(exact_settling_time(finite, obs, rtol=1e-9))
    assert exact_settling_time(make_expert(env, law="exponential"), obs) == np.inf
    env.close()


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: ExponentialTrackingExpert(k=0.0), "k"),
        (lambda: ExponentialTrackingExpert(k_omega=-1.0), "k_omega"),
        (lambda: ExponentialTrackingExpert(k=float("nan")), "k"),
        (lambda: ExponentialBarrierExpert(2.0, k1=-3.0), "k1"),
        (lambda: ExponentialScalarExpert(1.0, 1.0, k=0.0), "k"),
    ],
)
def test_gains_are_validated(build, match: str) -> None:
    with pytest.raises(GainError, match=match):
        build()


def test_make_expert_exponential_dispatch_and_errors() -> None:
    for env_id in fts_gym.ENV_IDS:
        expert = make_expert(env_id, law="exponential")
        assert getattr(expert, "alpha", 1.0) == 1.0
        assert expert.settling_time_bound(np.zeros(expert.obs_dim)) is None
    lqr = make_expert("fts_gym/NIntegrator-v0", law="exponential")
    assert isinstance(lqr, LQRExpert)
    with pytest.raises(ValueError, match=r"unknown gain\(s\) \['alpha'\].*allowed: \['k', 'k_omega'\]"):
        make_expert("fts_gym/UnicycleTracking-v0", law="exponential", alpha=0.5)
    with pytest.raises(ValueError, match="law must be one of"):
        make_expert("fts_gym/UnicycleTracking-v0", law="linear")


def test_exponential_laws_settle_in_their_envs_with_positive_final_error() -> None:
    for env_id in ("fts_gym/UnicycleTracking-v0", "fts_gym/ObstacleReaching-v0", "fts_gym/ScalarTracking-v0"):
        env = gym.make(env_id)
        result = run_episode(make_expert(env, law="exponential"), env, seed=1)
        assert result.success and result.cost == 0 and result.final_error > 0.0
        env.close()
