"""The environment contract, checked on every registered id.

Covers: Gymnasium's and SB3's env checkers, bitwise-reproducible seeded rollouts,
non-finite actions, the types and meaning of every info key, the reward formula,
episode ends, kwargs overrides, and exactness of one step against
``scipy.integrate.solve_ivp`` of the continuous dynamics (whose right-hand sides
are written here, independently of :mod:`fts_gym.systems`).
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import family
from gymnasium.utils.env_checker import check_env as gym_check_env
from scipy.integrate import solve_ivp
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import fts_gym
from fts_gym.envs import INFO_KEYS

# ---------------------------------------------------------------------- documented constants
#: (state_dim, action_dim, obs_dim, default action_scale, error_scale in the reward, episode steps)
SPEC = {
    "fts_gym/UnicycleTracking-v0": (3, 2, 8, 5.0, 1.0, 200),
    "fts_gym/ObstacleReaching-v0": (2, 2, 4, 5.0, 10.0, 300),
    "fts_gym/NIntegrator-v0": (4, 1, 4, 20.0, 5.0, 300),
    "fts_gym/LinearSystem-v0": (2, 2, 2, 10.0, 1.0, 100),
    "fts_gym/ScalarTracking-v0": (1, 1, 3, 10.0, 1.0, 200),
    "fts_gym/MultiObstacleReaching-v0": (2, 2, 20, 5.0, 10.0, 400),
    "fts_gym/NIntegrator2-v0": (2, 1, 2, 2.5, 5.0, 300),
    "fts_gym/NIntegrator3-v0": (3, 1, 3, 10.0, 5.0, 300),
    "fts_gym/NIntegrator6-v0": (6, 1, 6, 20.0, 5.0, 300),
    "fts_gym/LinearSystemSaturated-v0": (2, 2, 2, 1.0, 1.0, 500),
    "fts_gym/ScalarTrackingSaturated-v0": (1, 1, 3, 2.5, 1.0, 500),
}
#: Collision penalties documented in the env docstrings (the others' is FiniteTimeEnv's 10).
COLLISION_PENALTIES = {"fts_gym/MultiObstacleReaching-v0": 100.0}
#: The control period of the tasks sampled faster than the default 0.05 s.
FAST_DT = {"fts_gym/LinearSystemSaturated-v0": 0.01, "fts_gym/ScalarTrackingSaturated-v0": 0.01}
# Reward weights documented in FiniteTimeEnv's docstring.
EFFORT_WEIGHT, VIOLATION_WEIGHT, COLLISION_PENALTY = 0.01, 1.0, 10.0

#: Warnings Gymnasium's checker is entitled to give: relative coordinates are unbounded.
ALLOWED_CHECKER_WARNINGS = (
    "observation space minimum value is -infinity",
    "observation space maximum value is infinity",
)


def test_env_ids_are_registered_with_their_episode_lengths() -> None:
    assert set(fts_gym.ENV_IDS) == set(SPEC)
    for env_id, (*_, steps) in SPEC.items():
        assert gym.spec(env_id).max_episode_steps == steps


def _unexpected(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED_CHECKER_WARNINGS)]


def _gym_check(env: gym.Env, skip_render_check: bool = True) -> None:
    """Gymnasium's checker on the unwrapped env; fail on any warning but the allowed ones."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=skip_render_check)
    assert _unexpected(caught) == []


# ---------------------------------------------------------------------- checkers
def test_gymnasium_env_checker(env_id: str, make_env) -> None:
    _gym_check(make_env(env_id))


def test_gymnasium_env_checker_including_render_modes(env_id: str, make_env) -> None:
    _gym_check(make_env(env_id), skip_render_check=False)


def test_stable_baselines3_env_checker(env_id: str, make_env) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(make_env(env_id))
    assert [str(w.message) for w in caught if "stable_baselines3" in (w.filename or "")] == []


def test_render_without_mode_warns_and_returns_none(env_id: str, make_env) -> None:
    env = make_env(env_id)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.unwrapped.render() is None


# ---------------------------------------------------------------------- spaces and defaults
def test_spaces_and_default_attributes(env_id: str, make_env) -> None:
    state_dim, action_dim, obs_dim, scale, _, _ = SPEC[env_id]
    env = make_env(env_id)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (action_dim,), np.float32)
    assert isinstance(env.observation_space, gym.spaces.Box)
    assert env.observation_space.dtype == np.float64 and env.observation_space.shape == (obs_dim,)
    u = env.unwrapped
    assert u.dt == FAST_DT.get(env_id, 0.05) and u.goal_tolerance == 0.05
    np.testing.assert_array_equal(u.action_scale, np.full(action_dim, scale))
    obs, info = env.reset(seed=1)
    assert obs.dtype == np.float64 and obs.shape == (obs_dim,)
    assert info["state"].shape == (state_dim,)


def test_task_specific_defaults(make_env) -> None:
    obstacle = make_env("fts_gym/ObstacleReaching-v0").unwrapped
    np.testing.assert_array_equal(obstacle.goal, [10.0, 20.0])
    np.testing.assert_array_equal(obstacle.obstacle, [4.0, 6.0])
    assert (obstacle.obstacle_radius, obstacle.safe_distance) == (1.0, 2.0)
    chain = make_env("fts_gym/NIntegrator-v0").unwrapped
    np.testing.assert_array_equal(chain.a, np.zeros(4))
    np.testing.assert_array_equal(chain.target, [5.0, 0.0, 0.0, 0.0])
    linear = make_env("fts_gym/LinearSystem-v0").unwrapped
    np.testing.assert_array_equal(linear.A, [[0.0, 1.0], [2.0, -1.0]])
    np.testing.assert_array_equal(linear.B, [[1.0, 0.0], [0.5, 1.0]])
    assert np.max(np.linalg.eigvals(linear.A).real) > 0  # documented as unstable
    tracking = make_env("fts_gym/UnicycleTracking-v0").unwrapped
    for t in (0.0, 0.7, 3.1):
        r, v, a = tracking.reference(t)
        np.testing.assert_array_equal(r, [t, math.cos(t)])  # the paper's r_g(t) = [t, cos t]
        np.testing.assert_array_equal(v, [1.0, -math.sin(t)])
        np.testing.assert_array_equal(a, [0.0, -math.cos(t)])


# ---------------------------------------------------------------------- reproducibility
def _same(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    return type(a) is type(b) and a == b


def _rollout(env: gym.Env, seed: int, actions: np.ndarray) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            break
    return out


def _assert_identical(run_a: list[tuple], run_b: list[tuple]) -> None:
    assert len(run_a) == len(run_b)
    for step_a, step_b in zip(run_a, run_b):
        for x, y in zip(step_a[:-1], step_b[:-1]):
            assert _same(x, y), (x, y)
        info_a, info_b = step_a[-1], step_b[-1]
        assert info_a.keys() == info_b.keys()
        for key in info_a:
            assert _same(info_a[key], info_b[key]), (key, info_a[key], info_b[key])


def test_seeded_rollouts_are_bitwise_identical(env_id: str, make_env) -> None:
    # Actions beyond [-1, 1] exercise clipping; float32 like a policy's output.
    actions = np.random.default_rng(7).uniform(-1.5, 1.5, size=(60, SPEC[env_id][1])).astype(np.float32)
    env_a, env_b = make_env(env_id), make_env(env_id)
    first = _rollout(env_a, 42, actions)
    _assert_identical(first, _rollout(env_b, 42, actions))
    # The same env re-seeded reproduces itself after an episode.
    _assert_identical(first, _rollout(env_a, 42, actions))
    # A different seed gives a different initial state.
    other = env_b.reset(seed=43)[1]["state"]
    assert not np.array_equal(other, first[0][1]["state"])


def test_randomized_layout_rollouts_are_bitwise_identical(make_env) -> None:
    actions = np.random.default_rng(3).uniform(-1, 1, size=(30, 2)).astype(np.float32)
    kwargs = {"randomize_layout": True}
    run_a = _rollout(make_env("fts_gym/ObstacleReaching-v0", **kwargs), 5, actions)
    run_b = _rollout(make_env("fts_gym/ObstacleReaching-v0", **kwargs), 5, actions)
    _assert_identical(run_a, run_b)


# ---------------------------------------------------------------------- actions
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_action_raises_naming_the_env(env_id: str, make_env, bad: float) -> None:
    env = make_env(env_id)
    env.reset(seed=0)
    action = np.zeros(SPEC[env_id][1], dtype=np.float32)
    action[-1] = bad
    cls = type(env.unwrapped).__name__
    with pytest.raises(ValueError, match=rf"{cls}.*finite.*{'nan' if math.isnan(bad) else 'inf'}"):
        env.step(action)
    # Also when given as a plain list, and on the unwrapped env.
    with pytest.raises(ValueError, match=cls):
        env.unwrapped.step(action.astype(np.float64).tolist())


def test_wrong_action_shape_raises(env_id: str, make_env) -> None:
    env = make_env(env_id)
    env.reset(seed=0)
    m = SPEC[env_id][1]
    with pytest.raises(ValueError, match=rf"action must have shape \({m},\)"):
        env.step(np.zeros(m + 1, dtype=np.float32))
    with pytest.raises(ValueError, match="action"):
        env.step("left")


def test_action_physical_and_saturated(env_id: str, make_env) -> None:
    m = SPEC[env_id][1]
    scale = np.linspace(1.5, 3.0, m)
    env = make_env(env_id, action_scale=scale.tolist())
    np.testing.assert_array_equal(env.unwrapped.action_scale, scale)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    cases = [np.zeros(m), np.ones(m), -np.ones(m), rng.uniform(-1, 1, m)]
    for k in range(m):  # exactly one component beyond the limit
        beyond = rng.uniform(-0.5, 0.5, m)
        beyond[k] = 1.0 + 1e-6 if k % 2 == 0 else -7.0
        cases.append(beyond)
    for action in cases:
        action = np.asarray(action, dtype=np.float32)
        *_, info = env.step(action)
        expected = np.clip(action.astype(np.float64), -1.0, 1.0) * scale
        assert info["action_physical"].dtype == np.float64
        np.testing.assert_array_equal(info["action_physical"], expected)
        assert info["saturated"] is bool(np.any(np.abs(action) > 1.0))


def test_scalar_action_scale_is_broadcast(env_id: str, make_env) -> None:
    m = SPEC[env_id][1]
    env = make_env(env_id, action_scale=2.5)
    np.testing.assert_array_equal(env.unwrapped.action_scale, np.full(m, 2.5))


# ---------------------------------------------------------------------- info and reward
def _expected_error_norm(env_id: str, env: gym.Env, obs: np.ndarray) -> float:
    """error_norm recomputed from the observation, by each env's documented meaning."""
    if family(env_id) == "fts_gym/UnicycleTracking-v0":
        return float(np.linalg.norm(obs[:2]))  # ||r - r_g(t)||
    if family(env_id) in ("fts_gym/ObstacleReaching-v0", "fts_gym/MultiObstacleReaching-v0"):
        return float(np.linalg.norm(obs[: env.unwrapped.state_dim]))  # ||x - tau||
    if family(env_id) == "fts_gym/ScalarTracking-v0":
        return abs(float(obs[0]))  # |x - x_d(t)|
    return float(np.linalg.norm(obs))  # full state error ||x - x_d||


def _expected_obs(env_id: str, env: gym.Env, state: np.ndarray, t: float) -> np.ndarray:
    u = env.unwrapped
    if family(env_id) == "fts_gym/UnicycleTracking-v0":
        r, v, a = u.reference(t)
        return np.array([state[0] - r[0], state[1] - r[1], math.cos(state[2]), math.sin(state[2]), *v, *a])
    if family(env_id) == "fts_gym/ObstacleReaching-v0":
        return np.concatenate([state - u.goal, state - u.obstacle])
    if family(env_id) == "fts_gym/MultiObstacleReaching-v0":  # obstacles nearest (to the safety disc) first
        offsets = state - u.obstacles
        order = np.argsort(np.linalg.norm(offsets, axis=1) - u.safe_distances, kind="stable")
        fields = np.column_stack([offsets, u.obstacle_radii])[order]
        return np.concatenate([state - u.goal, fields.reshape(-1)])
    if family(env_id) == "fts_gym/NIntegrator-v0":
        return state - u.target
    if family(env_id) == "fts_gym/ScalarTracking-v0":
        x_d = u.offset + u.amplitude * math.sin(u.frequency * t)
        return np.array([state[0] - x_d, x_d, u.amplitude * u.frequency * math.cos(u.frequency * t)])
    return state.copy()


def _check_info(env_id: str, env: gym.Env, obs: np.ndarray, info: dict, t: float) -> None:
    u = env.unwrapped
    assert set(info) == set(INFO_KEYS)
    assert type(info["t"]) is float and info["t"] == pytest.approx(t, abs=1e-12)
    assert isinstance(info["state"], np.ndarray) and info["state"].dtype == np.float64
    assert type(info["error_norm"]) is float
    assert info["error_norm"] == pytest.approx(_expected_error_norm(env_id, env, obs), rel=1e-12, abs=1e-12)
    assert type(info["is_success"]) is bool and info["is_success"] is (info["error_norm"] <= u.goal_tolerance)
    assert type(info["cost"]) is float and info["cost"] in (0.0, 1.0)
    assert isinstance(info["action_physical"], np.ndarray) and info["action_physical"].shape == (
        SPEC[env_id][1],
    )
    assert type(info["saturated"]) is bool
    np.testing.assert_allclose(obs, _expected_obs(env_id, env, info["state"], t), rtol=0, atol=1e-12)


def test_info_types_and_meaning_along_an_episode(env_id: str, make_env) -> None:
    env = make_env(env_id, max_episode_steps=25)
    u = env.unwrapped
    obs, info = env.reset(seed=11)
    _check_info(env_id, env, obs, info, 0.0)
    assert info["saturated"] is False and not np.any(info["action_physical"])
    rng = np.random.default_rng(1)
    for k in range(1, 26):
        action = rng.uniform(-1.2, 1.2, SPEC[env_id][1]).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
        _check_info(env_id, env, obs, info, k * u.dt)
        # info["state"] is a copy: mutating it leaves the env alone.
        info["state"][:] = 1e9
        assert not np.any(u.state == 1e9)
        if terminated:
            break
    assert truncated or terminated


def test_reward_follows_the_documented_formula(env_id: str, make_env) -> None:
    *_, error_scale, _ = SPEC[env_id]
    env = make_env(env_id)
    dt, tol = env.unwrapped.dt, env.unwrapped.goal_tolerance
    env.reset(seed=4)
    rng = np.random.default_rng(4)
    for _ in range(40):
        action = rng.uniform(-1.3, 1.3, SPEC[env_id][1]).astype(np.float32)
        _, reward, terminated, _, info = env.step(action)
        a = np.clip(action.astype(np.float64), -1, 1)
        e = info["error_norm"]
        expected = -dt * (
            e / error_scale + e / (e + tol) + EFFORT_WEIGHT * float(a @ a) + VIOLATION_WEIGHT * info["cost"]
        )
        expected -= COLLISION_PENALTIES.get(env_id, COLLISION_PENALTY) * float(terminated)
        assert reward == pytest.approx(expected, rel=1e-12, abs=1e-15)
        if terminated:
            break


def test_no_termination_on_success(env_id: str, make_env) -> None:
    env = make_env(env_id)
    u = env.unwrapped
    if family(env_id) == "fts_gym/UnicycleTracking-v0":
        # Drive along the straight reference exactly: error stays 0.
        env = make_env(env_id, reference="line")
        u = env.unwrapped
        r, v, _ = u.reference(0.0)
        start = np.array([r[0], r[1], math.atan2(v[1], v[0])])
        action = np.array([np.linalg.norm(v) / u.action_scale[0], 0.0], dtype=np.float64)
    elif family(env_id) in ("fts_gym/ObstacleReaching-v0", "fts_gym/MultiObstacleReaching-v0"):
        env.reset(seed=0)  # a randomized layout is a function of the seed: the goal of seed 0's
        start, action = u.goal.copy(), np.zeros(2)
    elif family(env_id) == "fts_gym/NIntegrator-v0":
        start, action = u.target.copy(), np.zeros(1)  # x_d = [5, 0, 0, 0] is an equilibrium of a chain
    elif family(env_id) == "fts_gym/ScalarTracking-v0":
        env = make_env(env_id, frequency=0.0, offset=0.0)  # a constant reference at the equilibrium x = 0
        start, action = np.zeros(1), np.zeros(1)
    else:
        start, action = np.zeros(2), np.zeros(2)  # the origin is an equilibrium
    _, info = env.reset(seed=0, options={"initial_state": start})
    np.testing.assert_array_equal(info["state"], start)
    assert info["is_success"] is True
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(action)
        assert info["is_success"] is True and terminated is False and truncated is False


def test_max_episode_steps_override(env_id: str, make_env) -> None:
    env = make_env(env_id, max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(SPEC[env_id][1], dtype=np.float32))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_default_episode_is_truncated_at_registered_length(make_env) -> None:
    env = make_env("fts_gym/LinearSystem-v0")
    env.reset(seed=0, options={"initial_state": [0.0, 0.0]})
    steps = 0
    while True:
        steps += 1
        _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        if terminated or truncated:
            break
    assert (steps, truncated, terminated) == (100, True, False)
    assert info["t"] == pytest.approx(5.0)


def test_reset_initial_state_option(env_id: str, make_env) -> None:
    env = make_env(env_id)
    state = np.linspace(-0.9, 0.7, SPEC[env_id][0])
    obs, info = env.reset(seed=0, options={"initial_state": state.tolist()})
    np.testing.assert_array_equal(info["state"], state)
    np.testing.assert_allclose(obs, _expected_obs(env_id, env, state, 0.0), atol=1e-15)
    # The option applies only to that reset.
    _, info = env.reset(seed=1)
    assert not np.array_equal(info["state"], state)


# ---------------------------------------------------------------------- starting-state distributions
def test_obstacle_initial_states_respect_the_documented_distribution(make_env) -> None:
    u = make_env("fts_gym/ObstacleReaching-v0").unwrapped
    for seed in range(40):
        _, info = u.reset(seed=seed)
        x = info["state"]
        assert np.linalg.norm(x - u.start_center) <= u.start_radius
        assert np.linalg.norm(x - u.obstacle) > u.safe_distance and info["cost"] == 0.0
        assert u.distance_to_saddle_ray(x) >= u.ray_clearance


def test_tracking_initial_states_respect_the_documented_distribution(make_env) -> None:
    u = make_env("fts_gym/UnicycleTracking-v0").unwrapped
    for seed in range(40):
        x, y, theta = u.reset(seed=seed)[1]["state"]
        r0 = u.reference(0.0)[0]
        assert abs(x - r0[0]) <= 2.0 and abs(y - r0[1]) <= 2.0 and -math.pi <= theta <= math.pi


@pytest.mark.parametrize(
    "env_id, spread", [("fts_gym/NIntegrator-v0", 1.0), ("fts_gym/LinearSystem-v0", 2.0)]
)
def test_linear_initial_states_respect_the_documented_distribution(
    make_env, env_id: str, spread: float
) -> None:
    u = make_env(env_id).unwrapped
    states = np.array([u.reset(seed=s)[1]["state"] for s in range(40)])
    assert np.all(np.abs(states) <= spread) and np.max(np.abs(states)) > 0.8 * spread


# ---------------------------------------------------------------------- obstacle: cost and collision
def test_cost_inside_safe_distance_and_termination_inside_obstacle(make_env) -> None:
    env = make_env("fts_gym/ObstacleReaching-v0", action_scale=1.0)
    u = env.unwrapped
    o, d_c, radius, dt = u.obstacle, u.safe_distance, u.obstacle_radius, u.dt
    down = np.array([0.0, -1.0])  # approach the obstacle from above, at speed 1
    _, info = env.reset(options={"initial_state": o - down * (d_c + 0.5 * dt)})
    assert info["cost"] == 0.0
    # Distances after each step (exact single-integrator steps of length dt).
    distances = [d_c + 0.5 * dt - k * dt for k in range(1, 100)]
    for k, distance in enumerate(distances, start=1):  # noqa: B007 (k is read after the loop)
        _, reward, terminated, _, info = env.step(down.astype(np.float32))
        assert np.linalg.norm(info["state"] - o) == pytest.approx(distance, abs=1e-12)
        assert info["cost"] == (1.0 if distance < d_c else 0.0)
        assert terminated is (distance < radius)
        if terminated:
            e = info["error_norm"]
            expected = (
                -dt * (e / 10.0 + e / (e + 0.05) + EFFORT_WEIGHT + VIOLATION_WEIGHT) - COLLISION_PENALTY
            )
            assert reward == pytest.approx(expected, rel=1e-12)
            break
    assert terminated and k == 1 + int((d_c - radius) / dt)


def test_start_inside_safe_distance_but_outside_obstacle_is_allowed(make_env) -> None:
    env = make_env("fts_gym/ObstacleReaching-v0")
    u = env.unwrapped
    _, info = env.reset(options={"initial_state": u.obstacle + [1.5, 0.0]})
    assert info["cost"] == 1.0 and not info["is_success"]


def test_obstacle_in_three_dimensions(make_env) -> None:
    env = make_env("fts_gym/ObstacleReaching-v0", n=3)
    u = env.unwrapped
    assert env.action_space.shape == (3,) and env.observation_space.shape == (6,)
    np.testing.assert_array_equal(u.goal, [10.0, 20.0, 0.0])
    np.testing.assert_array_equal(u.obstacle, [4.0, 6.0, 0.0])
    _gym_check(env)
    obs, info = env.reset(seed=0)
    assert info["state"].shape == (3,)
    np.testing.assert_allclose(
        obs, np.concatenate([info["state"] - u.goal, info["state"] - u.obstacle]), atol=1e-15
    )
    # Collision in the third dimension counts too.
    _, info = env.reset(options={"initial_state": u.obstacle + [0.0, 0.0, 1.05]})
    assert info["cost"] == 1.0
    _, _, terminated, _, _ = env.step(np.array([0.0, 0.0, -1.0], dtype=np.float32))
    assert terminated is True


def test_randomized_layout_keeps_the_papers_assumption(make_env) -> None:
    env = make_env("fts_gym/ObstacleReaching-v0", randomize_layout=True)
    u = env.unwrapped
    layouts = set()
    for seed in range(60):
        obs, info = env.reset(seed=seed)
        assert np.linalg.norm(u.obstacle - u.goal) > 2.0 * u.safe_distance
        assert np.linalg.norm(info["state"] - u.obstacle) > u.safe_distance
        np.testing.assert_allclose(
            obs, np.concatenate([info["state"] - u.goal, info["state"] - u.obstacle]), atol=1e-15
        )
        layouts.add((tuple(u.goal), tuple(u.obstacle)))
    assert len(layouts) == 60  # redrawn every episode
    # The reward, error and collision use the current episode's layout; the same
    # seed redraws the same layout, so a reset with that seed can start from it.
    env.reset(seed=3)
    goal = u.goal.copy()
    _, info = env.reset(seed=3, options={"initial_state": goal})
    np.testing.assert_array_equal(u.goal, goal)
    assert info["error_norm"] == 0.0 and info["is_success"] is True
    with pytest.raises(ValueError, match="inside the obstacle"):
        env.reset(seed=3, options={"initial_state": u.obstacle})


# ---------------------------------------------------------------------- kwargs overrides
def test_nintegrator_kwargs(make_env) -> None:
    a = [-1.0, -2.0, -1.0, 0.5]
    env = make_env("fts_gym/NIntegrator-v0", a=a, target=[3.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(env.unwrapped.a, a)
    np.testing.assert_array_equal(env.unwrapped.target, [3.0, 0.0, 0.0, 0.0])
    env = make_env("fts_gym/NIntegrator-v0", n=6, dt=0.1)
    assert env.observation_space.shape == (6,) and env.unwrapped.dt == 0.1
    np.testing.assert_array_equal(env.unwrapped.target, [5.0, 0, 0, 0, 0, 0])


def test_linear_system_kwargs(make_env) -> None:
    A = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, -2.0, 0.3]]
    B = [[1.0, 0.0, 0.0], [0.2, 2.0, 0.0], [0.0, 0.0, -1.0]]
    env = make_env("fts_gym/LinearSystem-v0", A=A, B=B, dt=0.02, action_scale=10.0)
    u = env.unwrapped
    np.testing.assert_array_equal(u.A, A)
    np.testing.assert_array_equal(u.B, B)
    assert u.dt == 0.02 and env.action_space.shape == (3,) and env.observation_space.shape == (3,)
    np.testing.assert_array_equal(u.action_scale, [10.0, 10.0, 10.0])
    _gym_check(u)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_random_system_seed_gives_a_full_rank_b(make_env, n: int) -> None:
    u = make_env("fts_gym/LinearSystem-v0", random_system_seed=9, n=n).unwrapped
    assert u.A.shape == u.B.shape == (n, n)
    assert np.linalg.matrix_rank(u.B) == n
    assert np.linalg.cond(u.B) <= 4.0 + 1e-9  # B = Q diag(d), d in (0.5, 2)
    again = make_env("fts_gym/LinearSystem-v0", random_system_seed=9, n=n).unwrapped
    np.testing.assert_array_equal(again.A, u.A)
    np.testing.assert_array_equal(again.B, u.B)
    other = make_env("fts_gym/LinearSystem-v0", random_system_seed=10, n=n).unwrapped
    assert not np.array_equal(other.A, u.A)


@pytest.mark.parametrize("name", ["sinusoid", "circle", "figure_eight", "line"])
def test_built_in_references(make_env, name: str) -> None:
    env = make_env("fts_gym/UnicycleTracking-v0", reference=name)
    u = env.unwrapped
    assert u.reference.name == name and u.reference.speed_bound > 0
    env.reset(seed=0)
    for k in range(1, 6):
        obs, *_, info = env.step(np.array([0.3, -0.2], dtype=np.float32))
        r, v, a = u.reference(k * u.dt)
        np.testing.assert_allclose(obs[:2], info["state"][:2] - r, atol=1e-14)
        np.testing.assert_array_equal(obs[4:6], v)
        np.testing.assert_array_equal(obs[6:8], a)
    _gym_check(u)


def test_user_callable_reference(make_env) -> None:
    def spiral(t: float):
        return (
            np.array([t * math.cos(t), t * math.sin(t)]),
            np.array([math.cos(t) - t * math.sin(t), math.sin(t) + t * math.cos(t)]),
            np.array([-2 * math.sin(t) - t * math.cos(t), 2 * math.cos(t) - t * math.sin(t)]),
        )

    env = make_env("fts_gym/UnicycleTracking-v0", reference=spiral)
    u = env.unwrapped
    obs, info = env.reset(seed=0, options={"initial_state": [1.0, 1.0, 0.0]})
    np.testing.assert_array_equal(obs[:2], [1.0, 1.0])  # r_g(0) = 0
    for k in range(1, 4):
        obs, *_, info = env.step(np.array([0.5, 0.5], dtype=np.float32))
        r, v, a = spiral(k * u.dt)
        np.testing.assert_allclose(
            obs,
            [*(info["state"][:2] - r), *np.cos(info["state"][2:]), *np.sin(info["state"][2:]), *v, *a],
            atol=1e-14,
        )

    # A user callable that fails later in the episode is reported, not silently propagated.
    # The reference is tabulated at the control instants k*dt ahead of use, so the
    # failure surfaces as soon as its instant is tabulated (here: at reset), naming t.
    def breaks_later(t: float):
        value = math.nan if t > 0.07 else 0.0
        return [value, 0.0], [0.0, 0.0], [0.0, 0.0]

    env = make_env("fts_gym/UnicycleTracking-v0", reference=breaks_later)
    with pytest.raises(ValueError, match=r"non-finite values at t=0\.1"):
        env.reset(seed=0)
        for _ in range(3):
            env.step(np.zeros(2, dtype=np.float32))


# ---------------------------------------------------------------------- exactness against solve_ivp
# Continuous right-hand sides, written independently of fts_gym.systems.
def _unicycle_rhs(u: np.ndarray):
    def rhs(t, s):
        return [u[0] * math.cos(s[2]), u[0] * math.sin(s[2]), u[1]]

    return rhs


def _integrator_rhs(u: np.ndarray):
    return lambda t, s: u


def _chain_rhs(a: np.ndarray, u: np.ndarray):
    def rhs(t, s):
        ds = np.empty_like(s)
        ds[:-1] = s[1:]
        ds[-1] = a @ s + u[0]
        return ds

    return rhs


def _linear_rhs(A: np.ndarray, B: np.ndarray, u: np.ndarray):
    return lambda t, s: A @ s + B @ u


def _continuous_rhs(env_id: str, env: gym.Env, u: np.ndarray):
    e = env.unwrapped
    if family(env_id) == "fts_gym/UnicycleTracking-v0":
        return _unicycle_rhs(u)
    if family(env_id) in ("fts_gym/ObstacleReaching-v0", "fts_gym/MultiObstacleReaching-v0"):
        return _integrator_rhs(u)
    if family(env_id) == "fts_gym/NIntegrator-v0":
        return _chain_rhs(np.asarray(e.a), u)
    if family(env_id) == "fts_gym/ScalarTracking-v0":
        return lambda t, s: e.a * s + e.b * u
    return _linear_rhs(np.asarray(e.A), np.asarray(e.B), u)


def _solve(rhs, x0: np.ndarray, dt: float, method: str = "DOP853") -> np.ndarray:
    sol = solve_ivp(rhs, (0.0, dt), x0, method=method, rtol=1e-12, atol=1e-14)
    assert sol.success
    return sol.y[:, -1]


EXACTNESS_CASES = [
    # (env_id, kwargs, initial_state, normalized action)
    ("fts_gym/UnicycleTracking-v0", {}, [0.3, -1.2, 2.5], [0.8, -0.6]),
    ("fts_gym/UnicycleTracking-v0", {}, [1.0, 2.0, -0.4], [1.0, 0.0]),  # omega = 0: straight line
    (
        "fts_gym/UnicycleTracking-v0",
        {"action_scale": [5.0, 200.0]},
        [0.0, 0.0, 0.1],
        [0.9, 1.0],
    ),  # large omega
    ("fts_gym/UnicycleTracking-v0", {"action_scale": [5.0, 200.0]}, [-2.0, 1.0, 7.0], [-0.7, -0.83]),
    ("fts_gym/ObstacleReaching-v0", {}, [-1.0, 0.5], [0.7, -1.0]),
    ("fts_gym/ObstacleReaching-v0", {"n": 3}, [0.5, -1.0, 2.0], [0.1, 0.9, -0.4]),
    ("fts_gym/NIntegrator-v0", {}, [0.5, -0.3, 0.2, 0.1], [0.6]),
    ("fts_gym/NIntegrator-v0", {"a": [-1.0, -2.0, -1.0, 0.5]}, [0.5, -0.3, 0.2, 0.1], [-0.9]),
    ("fts_gym/NIntegrator-v0", {"n": 3, "a": [2.0, 0.0, -3.0]}, [1.0, -1.0, 0.5], [0.25]),
    ("fts_gym/LinearSystem-v0", {}, [1.5, -0.7], [0.4, -0.9]),
    (
        "fts_gym/LinearSystem-v0",
        {"random_system_seed": 3, "n": 4},
        [0.2, -0.4, 1.0, 0.6],
        [0.5, -0.2, 0.1, 0.9],
    ),
    ("fts_gym/ScalarTracking-v0", {}, [0.7], [0.45]),
    ("fts_gym/ScalarTracking-v0", {"a": -3.0, "b": -0.5}, [-1.5], [-0.8]),
    ("fts_gym/ScalarTracking-v0", {"a": 0.0, "b": 2.0}, [2.0], [1.0]),
]


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.2])
@pytest.mark.parametrize("env_id, kwargs, x0, action", EXACTNESS_CASES)
def test_one_step_equals_solve_ivp(
    env_id: str, kwargs: dict, x0: list, action: list, dt: float, make_env
) -> None:
    env = make_env(env_id, dt=dt, **kwargs)
    x0 = np.asarray(x0, dtype=np.float64)
    action = np.asarray(action, dtype=np.float32)
    env.reset(seed=0, options={"initial_state": x0})
    *_, info = env.step(action)
    u_phys = np.clip(action.astype(np.float64), -1, 1) * env.unwrapped.action_scale
    np.testing.assert_array_equal(info["action_physical"], u_phys)
    expected = _solve(_continuous_rhs(env_id, env, u_phys), x0, dt)
    np.testing.assert_allclose(info["state"], expected, rtol=0, atol=1e-8)


def test_unicycle_heading_stays_consistent_over_a_long_episode(make_env) -> None:
    """The observed (cos, sin) of the heading do not drift from the heading over many fast turns."""
    env = make_env("fts_gym/UnicycleTracking-v0", action_scale=[5.0, 50.0], max_episode_steps=5000)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5000):
        obs, *_, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
    theta = info["state"][2]
    assert obs[2] ** 2 + obs[3] ** 2 == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(obs[2:4], [math.cos(theta), math.sin(theta)], rtol=0, atol=1e-9)


@pytest.mark.parametrize("env_id", sorted(SPEC))
def test_several_steps_equal_solve_ivp_with_an_implicit_solver(env_id: str, make_env) -> None:
    """A held input switching every period, integrated period by period with Radau."""
    env = make_env(env_id)
    rng = np.random.default_rng(12)
    m = SPEC[env_id][1]
    x = np.asarray(env.reset(seed=2)[1]["state"])
    for _ in range(5):
        action = rng.uniform(-1, 1, m).astype(np.float32)
        *_, info = env.step(action)
        x = _solve(_continuous_rhs(env_id, env, info["action_physical"]), x, env.unwrapped.dt, method="Radau")
        np.testing.assert_allclose(info["state"], x, rtol=0, atol=1e-8)


@pytest.mark.parametrize(
    "env_id, name, value",
    [
        ("fts_gym/UnicycleTracking-v0", "dt", 0.1),
        ("fts_gym/UnicycleTracking-v0", "reference", "circle"),
        ("fts_gym/ObstacleReaching-v0", "safe_distance", 3.0),
        ("fts_gym/ObstacleReaching-v0", "goal", [1.0, 2.0]),
        ("fts_gym/NIntegrator-v0", "target", [0.0, 0.0, 0.0, 0.0]),
        ("fts_gym/LinearSystem-v0", "A", [[0.0, 1.0], [0.0, 0.0]]),
        ("fts_gym/LinearSystem-v0", "action_scale", 3.0),
    ],
)
def test_task_parameters_are_fixed_at_construction(env_id: str, name: str, value: object) -> None:
    """The physics is built from them, so a later change must fail loudly, not be silently ignored."""
    env = gym.make(env_id).unwrapped
    before = np.copy(getattr(env, name)) if isinstance(getattr(env, name), np.ndarray) else getattr(env, name)
    with pytest.raises(AttributeError, match=f"{name} is fixed at construction.*make a new env with {name}="):
        setattr(env, name, value)
    current = getattr(env, name)
    if isinstance(current, np.ndarray):
        assert np.array_equal(current, before)
        with pytest.raises(ValueError, match="read-only"):
            current[...] = 0.0
    else:
        assert current is before or current == before


def test_rejected_reset_with_a_randomized_layout_changes_nothing() -> None:
    """The layout is drawn before a given start can be checked against it; a rejection undoes the draw and the reseed."""
    env = gym.make("fts_gym/ObstacleReaching-v0", randomize_layout=True).unwrapped
    twin = gym.make("fts_gym/ObstacleReaching-v0", randomize_layout=True).unwrapped
    env.reset(seed=4)
    twin.reset(seed=4)
    goal, obstacle = env.goal.copy(), env.obstacle.copy()
    probe = gym.make("fts_gym/ObstacleReaching-v0", randomize_layout=True).unwrapped
    probe.reset(seed=11)  # the layout that seed 11 draws: its obstacle centre is an invalid start for it
    with pytest.raises(ValueError, match="inside the obstacle"):
        env.reset(seed=11, options={"initial_state": probe.obstacle})
    assert not np.array_equal(probe.obstacle, obstacle)
    assert np.array_equal(env.goal, goal) and np.array_equal(env.obstacle, obstacle)
    action = np.array([0.2, 0.1], dtype=np.float32)
    assert np.array_equal(env.step(action)[0], twin.step(action)[0])  # the episode goes on in its own layout
    assert np.array_equal(env.reset()[0], twin.reset()[0])  # and the generator was not reseeded


@pytest.mark.parametrize("env_id", fts_gym.ENV_IDS)
def test_envs_pickle_and_continue_identically(env_id: str) -> None:
    import pickle

    env = gym.make(env_id)
    env.reset(seed=2)
    clone = pickle.loads(pickle.dumps(env))
    action = np.full(env.action_space.shape, 0.4, dtype=np.float32)
    for _ in range(3):
        a, b = env.step(action), clone.step(action)
        assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=2)
    vclone = pickle.loads(pickle.dumps(venv))
    actions = np.full(venv.action_space.shape, 0.4, dtype=np.float32)
    assert np.array_equal(venv.step(actions)[0], vclone.step(actions)[0])


@pytest.mark.parametrize("kwargs", [{"dt": True}, {"goal_tolerance": True}, {"action_scale": True}])
def test_bools_are_not_numbers_for_env_arguments(kwargs: dict) -> None:
    with pytest.raises(ValueError, match=f"{next(iter(kwargs))} must be .*got True"):
        gym.make("fts_gym/NIntegrator-v0", **kwargs)
