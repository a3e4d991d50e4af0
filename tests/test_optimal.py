"""Minimum-time brackets (fts_gym.optimal): closed forms, replays in the env, the oracle policy, errors."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import family

import fts_gym
from fts_gym.evaluation import run_episode
from fts_gym.optimal import MinimumTime, OraclePolicy, bench_brackets, minimum_time, minimum_times
from fts_gym.optimal.obstacle import arc_time, hull_chain_time, time_norm
from fts_gym.optimal.unicycle import _objective, _reference, lower_bound_steps


def _default_start(env_id: str, seed: int, **kwargs: object) -> np.ndarray:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    state = np.array(env.unwrapped.state)
    env.close()
    return state


# ---------------------------------------------------------------------- closed forms
def _double_integrator_steps(D: float, U: float, dt: float) -> int:
    """Least N with a rest-to-rest move of D in N ZOH steps: the bang-bang reach is U dt^2 floor(N^2 / 4)."""
    N = 0
    while U * dt * dt * (N * N // 4) < D:
        N += 1
    return N


@pytest.mark.parametrize("dt", [0.05, 0.01, 0.002])
def test_double_integrator_rest_to_rest_converges_to_closed_form(dt: float) -> None:
    D, U, eps = 1.0, 20.0, 1e-4
    r = minimum_time(
        "fts_gym/NIntegrator-v0",
        [0.0, 0.0],
        n=2,
        a=[0.0, 0.0],
        target=[D, 0.0],
        dt=dt,
        action_scale=U,
        goal_tolerance=eps,
    )
    continuous = 2.0 * math.sqrt(D / U)
    # Reaching the eps-ball in (position, velocity) needs at least 2 sqrt((D - eps)/U) - eps/U
    # (brake from speed eps in eps/U to rest at D - eps + eps^2/(2U) or beyond); a ZOH input is
    # an admissible continuous input, so no sampled time is shorter.
    with_tolerance = 2.0 * math.sqrt((D - eps) / U) - eps / U
    assert r.exact
    assert with_tolerance - 1e-12 <= r.lower <= r.upper
    assert r.upper <= _double_integrator_steps(D, U, dt) * dt + 1e-12  # tolerance 0 already needs no more
    assert abs(r.upper - continuous) <= dt + 1e-9


def test_double_integrator_bracket_error_shrinks_with_dt() -> None:
    errors = []
    for dt in (0.05, 0.01, 0.002):
        r = minimum_time(
            "fts_gym/NIntegrator-v0",
            [0.0, 0.0],
            n=2,
            a=[0.0, 0.0],
            target=[1.0, 0.0],
            dt=dt,
            action_scale=20.0,
            goal_tolerance=1e-4,
        )
        errors.append(abs(r.upper - 2.0 * math.sqrt(1.0 / 20.0)))
    assert errors[2] < errors[0]
    assert errors[2] <= 0.002


@pytest.mark.parametrize("scale", [5.0, [5.0, 2.0]])
def test_single_integrator_without_obstacle_in_the_way_is_the_box_time(scale: object) -> None:
    goal, x0 = np.array([3.0, 1.0]), np.array([0.0, 0.0])
    r = minimum_time(
        "fts_gym/ObstacleReaching-v0",
        x0,
        goal=goal,
        obstacle=[-6.0, -6.0],
        start_center=[0.0, 0.0],
        action_scale=scale,
    )
    U = np.broadcast_to(np.asarray(scale, dtype=float), (2,))
    assert r.exact
    assert abs(r.upper - float(np.max(np.abs(goal - x0) / U))) <= r.dt


def _diagonal_chain(a: float, b: float, R: float, U: float) -> float:
    """Shortest time around the disc (0, R) from -a(1,1) to b(1,1) with |u_i| <= U (taut path, L-inf time)."""
    d0, d1 = a * math.sqrt(2.0), b * math.sqrt(2.0)
    al0, al1 = math.acos(R / d0), math.acos(R / d1)
    p1, p2 = math.radians(225.0) + al0, math.radians(405.0) - al1
    t1 = R * np.array([math.cos(p1), math.sin(p1)])
    t2 = R * np.array([math.cos(p2), math.sin(p2)])
    phi = np.linspace(p1, p2, 200001)
    speed = R * np.maximum(np.abs(np.sin(phi)), np.abs(np.cos(phi))) / U
    arc = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(phi)))
    return float(np.max(np.abs(t1 + a))) / U + arc + float(np.max(np.abs(b - t2))) / U


def test_start_behind_the_obstacle_needs_the_path_around_the_safe_disc() -> None:
    a, b, U, d_c = 2.5, 8.0, 5.0, 2.0
    r = minimum_time(
        "fts_gym/ObstacleReaching-v0",
        [-a, -a],
        goal=[b, b],
        obstacle=[0.0, 0.0],
        start_center=[-3.0, -3.0],
        action_scale=U,
        safe_distance=d_c,
    )
    chain = _diagonal_chain(a, b, d_c, U)
    straight = (a + b) / U
    assert chain > 1.05 * straight  # the obstacle costs time here
    assert r.lower <= r.upper
    assert r.relative_gap <= 0.02
    assert abs(r.lower - chain) <= 0.02 * chain
    assert abs(r.upper - chain) <= 0.02 * chain + r.dt


def test_hull_chain_and_arc_time_match_quadrature() -> None:
    U = np.array([5.0, 2.0])
    phi = np.linspace(0.3, 4.0, 400001)
    speed = 1.7 * np.maximum(np.abs(np.sin(phi)) / U[0], np.abs(np.cos(phi)) / U[1])
    numeric = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(phi)))
    assert arc_time(1.7, 0.3, 4.0, U) == pytest.approx(numeric, rel=1e-8)
    assert arc_time(1.7, 4.0, 0.3, U) == pytest.approx(numeric, rel=1e-8)
    # symmetric diagonal case: both sides equal the closed form above
    assert hull_chain_time(
        np.array([-2.5, -2.5]), np.array([8.0, 8.0]), np.zeros(2), 2.0, np.array([5.0, 5.0])
    ) == (pytest.approx(_diagonal_chain(2.5, 8.0, 2.0, 5.0), rel=1e-6))
    # a segment that misses the disc is the straight time
    assert hull_chain_time(np.array([3.0, 0.0]), np.array([3.0, 9.0]), np.zeros(2), 2.0, U) == time_norm(
        np.array([0.0, 9.0]), U
    )


# ---------------------------------------------------------------------- replays
@pytest.mark.parametrize(
    "env_id, seed",
    [
        ("fts_gym/LinearSystem-v0", 0),
        ("fts_gym/LinearSystem-v0", 1),
        ("fts_gym/NIntegrator-v0", 0),
        ("fts_gym/ObstacleReaching-v0", 2),
        ("fts_gym/UnicycleTracking-v0", 1),
    ],
)
def test_upper_sequence_replayed_in_env_reaches_and_holds_at_upper(env_id: str, seed: int) -> None:
    x0 = _default_start(env_id, seed)
    r = minimum_time(env_id, x0)
    env = gym.make(env_id)  # the default episode length
    horizon = env.spec.max_episode_steps
    assert r.actions.shape[0] >= horizon and r.actions.shape[1] == env.action_space.shape[0]
    assert np.all(np.abs(r.actions) <= 1.0)
    result = run_episode(OraclePolicy(r), env, seed=seed, initial_state=x0)
    env.close()
    assert result.steps == horizon
    assert result.time_to_goal == r.upper  # reaches at upper and stays to the episode's end
    assert r.lower <= result.time_to_goal
    assert result.cost == 0.0 and not result.collision
    if family(env_id) != "fts_gym/UnicycleTracking-v0":
        assert r.exact or r.relative_gap <= 0.02


def test_linear_exact_on_random_unstable_plants() -> None:
    for seed in range(3):
        kwargs = {"random_system_seed": seed, "n": 3}
        x0 = _default_start("fts_gym/LinearSystem-v0", seed, **kwargs)
        r = minimum_time("fts_gym/LinearSystem-v0", x0, **kwargs)
        assert r.exact
        env = gym.make("fts_gym/LinearSystem-v0", **kwargs)
        assert run_episode(OraclePolicy(r), env, seed=0, initial_state=x0).time_to_goal == r.upper
        env.close()


def test_actions_cover_the_env_episode_length() -> None:
    from fts_gym.evaluation import make_env

    env = make_env("fts_gym/LinearSystem-v0", horizon=12.0)  # 240 steps instead of 100
    r = minimum_time(env, [1.0, -1.5])
    assert r.actions.shape == (240, 2)
    assert run_episode(OraclePolicy(r), env, seed=0, initial_state=[1.0, -1.5]).time_to_goal == r.upper
    env.close()


def test_start_inside_tolerance_is_zero() -> None:
    r = minimum_time("fts_gym/LinearSystem-v0", [0.01, -0.01])
    assert r.lower == r.upper == 0.0


def test_hint_changes_cost_not_result() -> None:
    starts = [_default_start("fts_gym/NIntegrator-v0", s) for s in range(4)]
    cold = [minimum_time("fts_gym/NIntegrator-v0", x) for x in starts]
    for far in (0, 200):
        assert [minimum_time("fts_gym/NIntegrator-v0", x, hint=far).upper for x in starts] == [
            c.upper for c in cold
        ]
    assert [w.upper for w in minimum_times("fts_gym/NIntegrator-v0", starts)] == [c.upper for c in cold]


def test_backends_agree() -> None:
    pytest.importorskip("highspy")
    for seed in range(3):
        x0 = _default_start("fts_gym/NIntegrator-v0", seed)
        a = minimum_time("fts_gym/NIntegrator-v0", x0, backend="scipy")
        b = minimum_time("fts_gym/NIntegrator-v0", x0, backend="highspy")
        assert (a.lower, a.upper) == (b.lower, b.upper)


def test_randomized_layout_uses_the_envs_current_layout() -> None:
    env = gym.make("fts_gym/ObstacleReaching-v0", randomize_layout=True)
    env.reset(seed=3)
    x0 = env.unwrapped.state
    r = minimum_time(env, x0)
    assert r.lower <= r.upper < math.inf
    # the bracket's actions replayed by stepping this env from its reset state
    obs_errors = []
    for a in r.actions[: env.spec.max_episode_steps]:
        _, _, terminated, _, info = env.step(a)
        obs_errors.append(info["error_norm"])
        assert info["cost"] == 0.0 and not terminated
    assert obs_errors[-1] <= env.unwrapped.goal_tolerance
    env.close()


@pytest.mark.parametrize(
    "env_id", ["fts_gym/LinearSystem-v0", "fts_gym/NIntegrator-v0", "fts_gym/ObstacleReaching-v0"]
)
def test_no_expert_beats_the_lower_bound(env_id: str) -> None:
    env = gym.make(env_id)
    expert = fts_gym.make_expert(env)
    for seed in range(3):
        result = run_episode(expert, env, seed=seed)
        bracket = minimum_time(env, result.initial_state)
        assert bracket.lower <= bracket.upper <= result.time_to_goal
    env.close()


# ---------------------------------------------------------------------- unicycle
def test_unicycle_lower_bound_counts_heading_and_reference_motion() -> None:
    env = gym.make("fts_gym/UnicycleTracking-v0").unwrapped
    ref = _reference(env, 200)
    dt, V, W, tol = 0.05, 5.0, 5.0, 0.05
    # on the reference (r_g(0) = (0, 1)), heading anywhere: nothing is forced
    assert lower_bound_steps(np.array([0.0, 1.0, 2.0]), ref, dt, V, W, tol) == 0
    # 3 m below it, heading along x: the reference must be reached across, so the heading turns
    # by about pi/2 first; with an instant turn the speed bound alone allows less
    x0 = np.array([0.0, -2.0, 0.0])
    turning = lower_bound_steps(x0, ref, dt, V, W, tol)
    instant = lower_bound_steps(x0, ref, dt, V, 1e9, tol)
    facing = lower_bound_steps(np.array([0.0, -2.0, math.pi / 2]), ref, dt, V, W, tol)
    assert turning > instant == facing
    # the speed bound alone: ||r_g(t) - r_0|| - tol <= V t first holds at the computed step
    k = np.arange(201)
    reach = np.linalg.norm(ref - x0[:2], axis=1) - tol <= V * k * dt
    assert instant == int(np.flatnonzero(~reach)[-1] + 1)


def test_unicycle_adjoint_gradient_matches_central_differences() -> None:
    env = gym.make("fts_gym/UnicycleTracking-v0").unwrapped
    rng = np.random.default_rng(0)
    a = rng.uniform(-1.0, 1.0, 40)
    s0, ref = np.array([0.3, -0.5, 1.0]), _reference(env, 20)
    J, g = _objective(a, s0, ref, 4, 0.04, 5.0, 5.0, 0.05)
    assert J > 0.0
    step = 1e-6
    for i in (0, 7, 21, 39):
        e = np.zeros_like(a)
        e[i] = step
        numeric = (
            _objective(a + e, s0, ref, 4, 0.04, 5.0, 5.0, 0.05)[0]
            - _objective(a - e, s0, ref, 4, 0.04, 5.0, 5.0, 0.05)[0]
        ) / (2 * step)
        assert g[i] == pytest.approx(numeric, rel=1e-5, abs=1e-8 * abs(J))


# ---------------------------------------------------------------------- oracle, errors, bench
def test_oracle_policy_indexing() -> None:
    actions = np.arange(6.0).reshape(3, 2) / 10.0
    r = MinimumTime(lower=0.1, upper=0.1, actions=actions, dt=0.05, method="test")
    oracle = OraclePolicy(r)
    a0, s = oracle.predict(np.zeros(8), episode_start=np.array([True]))
    np.testing.assert_array_equal(a0, actions[0])
    a1, s = oracle.predict(np.zeros(8), state=s, episode_start=np.array([False]))
    np.testing.assert_array_equal(a1, actions[1])
    np.testing.assert_array_equal(oracle.predict(np.zeros(8))[0], actions[2])  # internal counter
    np.testing.assert_array_equal(oracle.predict(np.zeros(8))[0], actions[2])  # past the end: the last
    np.testing.assert_array_equal(oracle.predict(np.zeros(8), episode_start=[True])[0], actions[0])
    np.testing.assert_array_equal(oracle.action_at(0.05), actions[1])
    # a batch: one index per sub-env, reset where episode_start is true
    batch, s = oracle.predict(np.zeros((2, 8)), state=np.array([1, 2]), episode_start=np.array([False, True]))
    np.testing.assert_array_equal(batch, actions[[1, 0]])
    np.testing.assert_array_equal(s, [2, 1])
    with pytest.raises(ValueError, match="state"):
        oracle.predict(np.zeros((2, 8)), state=np.array([1, 2, 3]))
    with pytest.raises(TypeError, match="MinimumTime"):
        OraclePolicy(actions)  # type: ignore[arg-type]


def test_errors_name_the_problem() -> None:
    with pytest.raises(ValueError, match="initial_state"):
        minimum_time("fts_gym/LinearSystem-v0", [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="env_kwargs"):
        minimum_time(gym.make("fts_gym/LinearSystem-v0"), [1.0, 2.0], n=2)
    with pytest.raises(ValueError, match="not an equilibrium"):
        minimum_time("fts_gym/NIntegrator-v0", [0.0, 0.0], n=2, target=[5.0, 1.0])
    with pytest.raises(ValueError, match="safe_distance"):
        minimum_time("fts_gym/ObstacleReaching-v0", [4.0, 7.5])
    with pytest.raises(TypeError, match="fts_gym env"):
        minimum_time(gym.make("CartPole-v1"), [0.0, 0.0, 0.0, 0.0])
    with pytest.raises(NotImplementedError, match="planar"):
        minimum_time("fts_gym/ObstacleReaching-v0", [0.0, 0.0, 0.0], n=3)
    with pytest.raises(ValueError, match="backend"):
        minimum_time("fts_gym/LinearSystem-v0", [1.0, 1.0], backend="cplex")


def test_bench_brackets_reports_rates() -> None:
    out = bench_brackets(("fts_gym/LinearSystem-v0",), n_states=2)
    row = out["fts_gym/LinearSystem-v0"]
    assert row["cold"] > 0.0 and row["warm"] > 0.0 and row["exact_fraction"] == 1.0


def test_import_fts_gym_does_not_import_optimal_dependencies() -> None:
    import subprocess
    import sys

    code = "import sys, fts_gym; print('highspy' in sys.modules, 'torch' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["False", "False"]
    assert fts_gym.__version__
