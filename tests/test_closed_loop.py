"""The experts in closed loop with the registered envs (sampled data, dt = 0.05, the envs' input bounds).

Settling times use the benchmark's own metric, :func:`fts_gym.evaluation.settling_time`
(reach ``goal_tolerance`` and stay until the episode ends; the reset sample counts).
Where the paper's continuous-time claims fail in the sampled-data loop the tests
say so with ``xfail(strict=True)`` and the measured numbers.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import family

import fts_gym
from fts_gym.evaluation import time_to_goal


def rollout(
    env: gym.Env, expert: Any, initial_state: Any, steps: int | None = None
) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Single-env episode from ``initial_state``; returns sample times, errors (reset included) and the infos."""
    obs, info = env.reset(options={"initial_state": initial_state})
    infos = [info]
    steps = steps or env.spec.max_episode_steps
    for _ in range(steps):
        action, _ = expert.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        infos.append(info)
        if terminated or truncated:
            break
    t = np.array([i["t"] for i in infos])
    return t, np.array([i["error_norm"] for i in infos]), infos


def vector_rollout(
    env_id: str, num_envs: int, seed: int = 0, gains: dict | None = None, **env_kwargs: Any
) -> dict[str, np.ndarray]:
    """``n`` seeded default resets (sub-env ``i`` has seed ``seed + i``, as a single env reset with it) over one episode."""
    n = num_envs
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **env_kwargs)
    try:
        expert = fts_gym.make_expert(venv, **(gains or {}))
        model = venv.unwrapped.unwrapped_model
        obs, info = venv.reset(seed=seed)
        obs0 = obs.copy()
        errors, costs, states = [info["error_norm"].copy()], [], [info["state"].copy()]
        terminated_any = np.zeros(n, dtype=bool)
        for _ in range(venv.unwrapped.max_episode_steps):
            action, _ = expert.predict(obs)
            obs, _, terminated, _, info = venv.step(action)
            errors.append(info["error_norm"].copy())
            costs.append(info["cost"].copy())
            states.append(info["state"].copy())
            terminated_any |= terminated
        errors_arr = np.array(errors)
        t = np.arange(len(errors)) * model.dt
        settle = np.array([time_to_goal(t, errors_arr[:, i], model.goal_tolerance) for i in range(n)])
        bound = expert.settling_time_bound(obs0)
        return {
            "settle": settle,
            "bound": np.asarray(bound, dtype=np.float64),
            "cost": np.array(costs).sum(axis=0),
            "terminated": terminated_any,
            "states": np.array(states),
            "final_error": errors_arr[-1],
        }
    finally:
        venv.close()


# ---------------------------------------------------------------------- the paper's scenarios
def test_tracking_sinusoid_from_origin_settles_to_1e_2_within_6_s(make_env) -> None:
    env = make_env("fts_gym/UnicycleTracking-v0")
    t, e, _ = rollout(env, fts_gym.make_expert(env), [0.0, 0.0, 0.0])
    assert t[-1] == pytest.approx(10.0)
    T = time_to_goal(t, e, 1e-2)
    assert T < 6.0, T  # measured: 1.35 s
    assert e[t >= T].max() <= 1e-2


def test_obstacle_from_origin_reaches_goal_with_zero_cost(make_env) -> None:
    env = make_env("fts_gym/ObstacleReaching-v0")
    u = env.unwrapped
    t, e, infos = rollout(env, fts_gym.make_expert(env), [0.0, 0.0])
    assert t[-1] == pytest.approx(15.0)  # no collision termination
    assert sum(i["cost"] for i in infos) == 0.0
    clearance = min(np.linalg.norm(i["state"] - u.obstacle) for i in infos)
    assert clearance > u.safe_distance  # measured: 7.21 (never inside d_c)
    assert not math.isnan(time_to_goal(t, e, u.goal_tolerance))  # measured: 9.95 s
    assert e[-1] <= u.goal_tolerance


def test_nintegrator_from_origin_settles_at_paper_target(make_env) -> None:
    env = make_env("fts_gym/NIntegrator-v0")
    t, e, infos = rollout(env, fts_gym.make_expert(env), np.zeros(4))
    T = time_to_goal(t, e, env.unwrapped.goal_tolerance)
    assert T < 10.0, T  # measured: 6.05 s
    np.testing.assert_allclose(infos[-1]["state"], [5.0, 0.0, 0.0, 0.0], atol=1e-6)


@pytest.mark.parametrize("dt,slack", [(0.05, 2 * 0.05), (0.001, None)])
def test_linear_system_reaches_tolerance_at_closed_form_time(
    make_env, dt: float, slack: float | None
) -> None:
    """A = 0, B = I, K1 = -lambda I: r' = -lambda r - r^alpha, T(r) = ln(1 + lambda r^(1-alpha)) / ((1-alpha) lambda)."""
    lam, alpha = 1.5, 0.5

    def T(r: float) -> float:
        return math.log(1.0 + lam * r ** (1 - alpha)) / ((1 - alpha) * lam)

    for x0 in ([2.0, 0.0], [1.5, -1.0], [3.0, 4.0]):
        env = make_env(
            "fts_gym/LinearSystem-v0",
            A=np.zeros((2, 2)),
            B=np.eye(2),
            dt=dt,
            action_scale=1e3,
            max_episode_steps=round(5 / dt),
        )
        expert = fts_gym.make_expert(env, K1=-lam * np.eye(2), alpha=alpha)
        tol = env.unwrapped.goal_tolerance
        t, e, infos = rollout(env, expert, x0)
        assert not any(i["saturated"] for i in infos)
        assert np.all(np.abs(np.array([i["action_physical"] for i in infos])) < 1e3)
        r0 = float(np.linalg.norm(x0))
        hit = t[np.argmax(e <= tol)]
        expected = T(r0) - T(tol)
        assert abs(hit - expected) <= (slack if slack is not None else 0.01 * expected), (x0, hit, expected)
        # the proof's bound, r0^(1-alpha)/(1-alpha) here (P = I/(2 lambda)), dominates the exact time to 0
        bound = expert.settling_time_bound(np.array(x0))
        assert bound == pytest.approx(r0 ** (1 - alpha) / (1 - alpha), rel=1e-12)
        assert T(r0) <= bound


# ---------------------------------------------------------------------- defaults from every default start
N_STARTS = 200
#: Tasks where the paper's claim fails under the input bound, measured on the 200 starts below.
CLAIM_FAILS = {
    "fts_gym/NIntegrator6-v0": "n = 6 with |u| <= 20: the sampled loop of the paper's gains "
    "leaves 125 of these 200 starts unsettled (it diverges: final errors up to 5e4 on the protocol's starts)",
    "fts_gym/ScalarTrackingSaturated-v0": "|u| <= 2.5 saturates the law from every start, so the time to goal "
    "exceeds the unsaturated continuous-time bound (by up to 0.98 s)",
}


@pytest.mark.parametrize(
    "env_id",
    [
        pytest.param(e, marks=pytest.mark.xfail(strict=True, raises=AssertionError, reason=CLAIM_FAILS[e]))
        if e in CLAIM_FAILS
        else e
        for e in fts_gym.ENV_IDS
    ],
)
def test_default_gains_settle_from_every_default_start(env_id: str) -> None:
    """200 seeded default resets: every episode reaches the tolerance and stays, and where the paper gives a bound
    that time to goal is within it. (A weak check: the bound is for reaching 0 exactly in continuous time;
    tests/test_controllers_settling.py checks the exact settling time against it.)"""
    r = vector_rollout(env_id, N_STARTS, seed=1000)
    settle = r["settle"]
    assert not np.any(np.isnan(settle)), f"{np.isnan(settle).sum()} episodes did not settle"
    assert not r["terminated"].any() and r["cost"].sum() == 0.0
    if family(env_id) == "fts_gym/ObstacleReaching-v0":
        model = gym.make(env_id).unwrapped
        clearance = np.linalg.norm(r["states"] - model.obstacle, axis=2).min()
        assert clearance >= model.safe_distance, clearance
        assert np.all(np.isnan(r["bound"]))  # Lemma BF grad's constant has no closed form
    elif family(env_id) == "fts_gym/MultiObstacleReaching-v0":
        assert np.all(np.isnan(r["bound"]))  # no bound either: several obstacles, and the proof's constant
    else:
        assert np.all(np.isfinite(r["bound"]))
        assert np.all(settle <= r["bound"]), (settle - r["bound"]).max()


def test_randomized_obstacle_layouts_are_safe_and_reached() -> None:
    r = vector_rollout("fts_gym/ObstacleReaching-v0", 100, seed=0, randomize_layout=True)
    assert r["cost"].sum() == 0.0 and not r["terminated"].any()
    assert not np.any(np.isnan(r["settle"])), np.isnan(r["settle"]).sum()


# ---------------------------------------------------------------------- where the paper's claims fail in sampled data
@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="saturation: LinearSystem with start_spread=30 (|u| demanded >> action_scale 10) leaves 129 of 300 "
    "episodes diverging (|x| = 4.6e7 .. 1.1e10 after 20 s: the saddle's unstable mode wins), although the proof's "
    "bound is finite for all",
)
def test_lti_bound_under_saturation() -> None:
    r = vector_rollout("fts_gym/LinearSystem-v0", 300, start_spread=30.0, max_episode_steps=400)
    assert np.all(np.isfinite(r["bound"]))
    assert not np.any(np.isnan(r["settle"])), f"{np.isnan(r['settle']).sum()} of 300 unsettled"
    assert np.all(r["settle"] <= r["bound"])


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="chattering with a large period: UnicycleTracking at dt=0.2 exceeds the bound in 300 of 300 episodes "
    "(10 never settle within 20 s; worst excess 16.7 s): omega's -k_omega sig(theta_e)^alpha and the exact phi_p_dot "
    "overshoot when held for 0.2 s",
)
def test_tracking_bound_with_large_dt() -> None:
    r = vector_rollout("fts_gym/UnicycleTracking-v0", 300, dt=0.2, max_episode_steps=100)
    exceed = ~(r["settle"] <= r["bound"])
    assert not exceed.any(), (
        f"{exceed.sum()} of 300 exceed, {np.isnan(r['settle']).sum()} unsettled, worst {np.nanmax(r['settle'] - r['bound']):.2f} s"
    )


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="saturation: UnicycleTracking with k=3, alpha=0.6, k_omega=8 saturates omega; the measured settling time "
    "exceeds the bound in 2 of 1000 episodes (by up to 0.16 s)",
)
def test_tracking_bound_with_saturating_gains() -> None:
    r = vector_rollout("fts_gym/UnicycleTracking-v0", 1000, gains={"k": 3.0, "alpha": 0.6, "k_omega": 8.0})
    exceed = ~(r["settle"] <= r["bound"])
    assert not exceed.any(), (
        f"{exceed.sum()} of 1000 exceed, worst {np.nanmax(r['settle'] - r['bound']):.3f} s"
    )


def test_nintegrator_alpha_near_lower_limit_stays_at_goal() -> None:
    """alpha = 0.85 (inside (3/4, 1)): with the continuous-time singular-point rule only, the sampled loop
    reaches ~1e-7 and leaves the goal again (11 of 200 starts end outside the tolerance); the task's expert
    uses the sampled-data rule (``dt`` of the env), which keeps all 200 inside."""
    r = vector_rollout("fts_gym/NIntegrator-v0", 200, gains={"k": 1.0, "alpha": 0.85})
    assert not np.any(np.isnan(r["settle"])), (
        f"{np.isnan(r['settle']).sum()} of 200 unsettled, final errors up to {r['final_error'].max():.3f}"
    )


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="saturation: NIntegrator with start_spread=3 needs |u| >> 20; 7 of 300 episodes diverge (errors 2e4 .. 7e4 "
    "after 30 s) and 9 exceed the corrected bound",
)
def test_nintegrator_bound_under_saturation() -> None:
    r = vector_rollout("fts_gym/NIntegrator-v0", 300, start_spread=3.0, max_episode_steps=600)
    ok = np.isfinite(r["bound"])
    exceed = ~(r["settle"][ok] <= r["bound"][ok])
    assert not exceed.any(), (
        f"{np.isnan(r['settle']).sum()} of 300 unsettled, {exceed.sum()} exceed the bound"
    )


@pytest.mark.parametrize("dt,measured,heading", [(0.05, 7.50e-4, 4.27e-2), (0.01, 5.43e-5, 1.26e-4)])
def test_tracking_sampled_residual_floor(dt: float, measured: float, heading: float) -> None:
    """The position error's floor in the sampled loop (max over the last 10 s of a 20 s episode).

    Measured (20 seeds give the same value to 3 digits): 7.50e-4 at dt = 0.05, 1.46e-4 at 0.02,
    5.43e-5 at 0.01, i.e. about dt^1.4..1.6; the old docstring's (k dt / 2)^(1/(1-alpha)) is 16x
    (dt = 0.05) to 250x (dt = 0.01) smaller (controllers/tracking.py). The heading error's floor:
    4.27e-2 at dt = 0.05, 1.86e-3 at 0.02, 1.26e-4 at 0.01 (44x to 28x the old (k_omega dt / 2)^(1/(1-alpha))).
    """
    steps = int(round(20.0 / dt))
    env = gym.make("fts_gym/UnicycleTracking-v0", dt=dt, max_episode_steps=steps)
    expert = fts_gym.make_expert(env)
    obs, _ = env.reset(seed=0)
    late, late_heading = [], []
    for i in range(steps):
        obs, *_ = env.step(expert.predict(obs)[0])
        if i >= steps // 2:
            late.append(float(np.linalg.norm(obs[:2])))
            late_heading.append(abs(float(expert.heading_error(obs))))
    floor = max(late)
    assert floor == pytest.approx(measured, rel=0.02)
    assert max(late_heading) == pytest.approx(heading, rel=0.02)
    assert floor > 10.0 * (expert.k * dt / 2.0) ** (1.0 / (1.0 - expert.alpha))
