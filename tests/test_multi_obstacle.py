"""MultiObstacleReaching: layouts and their guarantees, the observation, the expert, the filter and the bracket.

The registry-parametrized suites (env checkers, vector env against SyncVectorEnv, rollouts)
cover the env as every other task; this file checks what is particular to it.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import fts_gym
from fts_gym.envs.multi_obstacle import (
    LAYOUT_SPLITS,
    MAX_OBSTACLES,
    LayoutError,
    MultiObstacleReachingEnv,
    draw_layout,
    layout_generator,
)
from fts_gym.optimal import minimum_time
from fts_gym.wrappers.safety_filter import project_halfplanes_box, safe_input_many

ENV_ID = "fts_gym/MultiObstacleReaching-v0"


def _layout_bytes(env: MultiObstacleReachingEnv, split: str, seed: int) -> bytes:
    layout = draw_layout(
        layout_generator(split, seed),
        env.num_obstacles,
        env.start_center,
        env.start_radius,
        env.safety_margin,
        env.radius_range,
        env.goal_distance_range,
        env.obstacle_gap,
    )
    return b"".join(np.ascontiguousarray(part).tobytes() for part in layout)


def test_train_and_test_layouts_never_coincide_on_10000_seeds() -> None:
    env = MultiObstacleReachingEnv()
    train = {_layout_bytes(env, "train", seed) for seed in range(10_000)}
    test = {_layout_bytes(env, "test", seed) for seed in range(10_000)}
    assert len(train) == len(test) == 10_000  # and within a split no two seeds give one layout
    assert not train & test


@pytest.mark.parametrize("split", sorted(LAYOUT_SPLITS))
def test_every_layout_keeps_the_papers_assumptions(split: str) -> None:
    env = gym.make(ENV_ID, layouts=split).unwrapped
    for seed in range(300):
        env.reset(seed=seed)
        centres, safe, radii = env.obstacles, env.safe_distances, env.obstacle_radii
        assert env.goal.shape == (2,) and centres.shape == (6, 2) and radii.shape == safe.shape == (6,)
        np.testing.assert_array_equal(safe, radii + env.safety_margin)
        assert np.all((0.5 <= radii) & (radii <= 1.5))
        # the whole start ball is outside every safety disc
        assert np.all(np.linalg.norm(centres - env.start_center, axis=1) > safe + env.start_radius)
        # the paper's ||o - tau|| > 2 d_c, for every obstacle
        assert np.all(np.linalg.norm(centres - env.goal, axis=1) > 2.0 * safe)
        # disjoint safety discs with the gap: a collision-free path exists
        gaps = np.linalg.norm(centres[:, None] - centres[None], axis=-1) - safe[:, None] - safe[None]
        assert np.all(gaps[~np.eye(6, dtype=bool)] > env.obstacle_gap)
        assert 18.0 <= np.linalg.norm(env.goal - env.start_center) <= 24.0


def test_the_layout_is_a_function_of_its_seed_and_split() -> None:
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=7)
    seed, goal, centres = env.layout_seed, env.goal.copy(), env.obstacles.copy()
    other = gym.make(ENV_ID).unwrapped
    other.reset(seed=7)
    assert other.layout_seed == seed
    np.testing.assert_array_equal(other.goal, goal)
    np.testing.assert_array_equal(other.obstacles, centres)
    test = gym.make(ENV_ID, layouts="test").unwrapped
    test.reset(seed=7)
    assert test.layout_seed == seed and not np.array_equal(test.obstacles, centres)
    assert _layout_bytes(env, "train", seed) == b"".join(
        np.ascontiguousarray(p).tobytes() for p in (goal, centres, env.obstacle_radii, env.safe_distances)
    )


def test_the_observation_lists_the_obstacles_nearest_first() -> None:
    env = gym.make(ENV_ID).unwrapped
    obs, info = env.reset(seed=3)
    for _ in range(40):
        x = info["state"]
        np.testing.assert_array_equal(obs[:2], x - env.goal)
        fields = obs[2:].reshape(env.num_obstacles, 3)
        clearance = np.linalg.norm(fields[:, :2], axis=1) - (fields[:, 2] + env.safety_margin)
        assert np.all(np.diff(clearance) >= 0.0)
        # the same obstacles as the layout, in another order
        order = [
            int(np.flatnonzero(np.all(np.isclose(x - env.obstacles, f[:2], rtol=0, atol=1e-12), axis=1))[0])
            for f in fields
        ]
        assert sorted(order) == list(range(env.num_obstacles))
        np.testing.assert_array_equal(fields[:, 2], env.obstacle_radii[order])
        obs, _, _, _, info = env.step(np.array([0.3, 0.8], dtype=np.float32))


def test_cost_inside_any_safety_disc_and_termination_inside_any_obstacle() -> None:
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    o, r, d = env.obstacles[2], env.obstacle_radii[2], env.safe_distances[2]
    direction = (env.start_center - o) / np.linalg.norm(env.start_center - o)
    env.reset(seed=0, options={"initial_state": o + (d + 0.1) * direction})
    # one step toward the centre: ends inside the safety disc but outside the obstacle
    _, reward, terminated, _, info = env.step(
        (-direction * (0.5 * (d - r) + 0.1) / (env.dt * 5.0)).astype(np.float32)
    )
    assert info["cost"] == 1.0 and not terminated
    assert np.min(env.clearances(info["state"])) < 0.0
    env.reset(seed=0, options={"initial_state": o + (r + 0.1) * direction})
    _, reward, terminated, _, info = env.step((-direction).astype(np.float32))
    assert terminated and info["cost"] == 1.0 and reward < -100.0
    with pytest.raises(ValueError, match="inside obstacle 2"):
        env.reset(seed=0, options={"initial_state": o})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"num_obstacles": 0}, "num_obstacles"),
        ({"num_obstacles": MAX_OBSTACLES + 1}, "num_obstacles"),
        ({"layouts": "validation"}, "layouts must be one of"),
        ({"layouts": 1}, "layouts must be one of"),
        ({"radius_range": (1.5, 0.5)}, "radius_range"),
        ({"radius_range": (0.5, float("nan"))}, "radius_range"),
        ({"goal_distance_range": (0.0, 5.0)}, "goal_distance_range"),
        ({"obstacle_gap": -1.0}, "obstacle_gap"),
        ({"safety_margin": float("inf")}, "safety_margin"),
    ],
)
def test_bad_kwargs_are_refused_naming_the_value(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make(ENV_ID, **kwargs)


def test_parameters_under_which_no_layout_fits_are_refused_at_construction() -> None:
    with pytest.raises(LayoutError, match="no layout of 12 obstacles"):
        MultiObstacleReachingEnv(num_obstacles=12, radius_range=(4.0, 5.0), goal_distance_range=(18.0, 18.0))


def test_the_expert_settles_and_the_filtered_expert_never_violates() -> None:
    venv = gym.make_vec(ENV_ID, num_envs=32, vectorization_mode="vector_entry_point", layouts="test")
    filtered = fts_gym.wrappers.SafetyFilterVector(
        gym.make_vec(ENV_ID, num_envs=32, vectorization_mode="vector_entry_point", layouts="test")
    )
    expert = fts_gym.make_expert(venv.unwrapped_model)
    for env in (venv, filtered):
        obs, _ = env.reset(seed=11)
        cost = np.zeros(32)
        for _ in range(400):
            obs, _, terminated, truncated, info = env.step(expert.predict(obs)[0])
            cost += info["cost"]
            assert not terminated.any()
        assert np.all(info["error_norm"] <= 0.05)
    assert np.all(cost == 0.0)


def test_the_multi_constraint_projection_is_the_nearest_feasible_input() -> None:
    rng = np.random.default_rng(5)
    R, K = 200, 5
    g = rng.normal(size=(R, K, 2))
    b = -np.abs(rng.normal(size=(R, K)))  # 0 is feasible, as from a safe state
    bound = np.array([1.0, 2.0])
    u0 = rng.uniform(-1.0, 1.0, size=(R, 2)) * bound
    u, feasible = project_halfplanes_box(u0, g, b, bound)
    assert feasible.all()
    slack = 1e-9
    assert np.all(np.einsum("rkj,rj->rk", g, u) >= b - slack) and np.all(np.abs(u) <= bound + slack)
    # no feasible point of a dense sample is nearer to u0 than the projection
    grid = np.stack(np.meshgrid(np.linspace(-1, 1, 201), np.linspace(-2, 2, 401)), axis=-1).reshape(-1, 2)
    for row in range(0, R, 20):
        ok = np.all(grid @ g[row].T >= b[row], axis=1)
        nearest = np.min(np.linalg.norm(grid[ok] - u0[row], axis=1))
        assert np.linalg.norm(u[row] - u0[row]) <= nearest + 1e-12


def test_the_filter_with_one_disc_is_the_single_obstacle_filter_bit_for_bit() -> None:
    from fts_gym.wrappers.safety_filter import safe_input

    rng = np.random.default_rng(2)
    x = rng.normal(size=(50, 2)) * 4.0
    u0 = rng.uniform(-5.0, 5.0, size=(50, 2))
    o = np.array([1.0, 1.5])
    one = safe_input(u0, x, o, 2.0, 0.05, np.array([5.0, 5.0]))
    many = safe_input_many(
        u0, x, np.broadcast_to(o, (50, 1, 2)), np.full((50, 1), 2.0), 0.05, np.array([5.0, 5.0])
    )
    np.testing.assert_array_equal(one.u, many.u)
    np.testing.assert_array_equal(one.active, many.active)


def test_the_filter_keeps_random_actions_safe_in_the_vector_env() -> None:
    env = fts_gym.wrappers.SafetyFilterVector(
        gym.make_vec(ENV_ID, num_envs=64, vectorization_mode="vector_entry_point")
    )
    env.reset(seed=4)
    rng = np.random.default_rng(4)
    active = 0
    for _ in range(200):
        # a bias toward the goal drives into the discs on the way
        toward = -np.asarray(env.unwrapped.state - env.unwrapped.goal)
        actions = np.clip(
            toward / np.abs(toward).max(axis=1, keepdims=True) + rng.normal(0, 0.3, (64, 2)), -1, 1
        )
        _, _, terminated, _, info = env.step(actions.astype(np.float32))
        assert np.all(info["cost"] == 0.0) and not terminated.any()
        active += int(info["filter_active"].sum())
    assert active > 0  # the filter did act


def test_the_minimum_time_is_at_least_40_steps_on_every_protocol_start() -> None:
    """The shipped brackets of the 100 protocol starts (tests/test_shipped_brackets.py keeps them current)."""
    from fts_gym.evaluation.shipped_brackets import read_shipped

    shipped = read_shipped(ENV_ID)
    assert shipped is not None and len(shipped.episodes) == 100
    assert min(b.result.lower_steps for b in shipped.episodes) >= 40
    assert max(b.result.upper / b.result.lower for b in shipped.episodes) <= 1.1


def test_the_bracket_on_the_protocol_starts() -> None:
    """Lower bound at least 40 steps, the upper bound a safe replay, at most 10% above the lower."""
    from fts_gym.evaluation.protocol import episode_seeds

    env = gym.make(ENV_ID, layouts="test")
    for seed in episode_seeds()[:10]:
        _, info = env.reset(seed=seed)
        bracket = minimum_time(env, info["state"])
        assert bracket.lower_steps >= 40
        assert bracket.lower <= bracket.upper <= 1.1 * bracket.lower
        assert bracket.diagnostics["replay_cost"] == 0.0
        assert np.all(np.abs(bracket.actions) <= 1.0)


def test_evaluation_envs_score_on_the_held_out_layouts_unless_told_otherwise() -> None:
    from fts_gym.evaluation.environments import make_env, make_vector_env, protocol_env_kwargs

    assert protocol_env_kwargs(ENV_ID) == {"layouts": "test"}
    assert protocol_env_kwargs(ENV_ID, {"layouts": "train", "num_obstacles": 3}) == {
        "layouts": "train",
        "num_obstacles": 3,
    }
    assert protocol_env_kwargs("fts_gym/ObstacleReaching-v0") == {}
    assert make_env(ENV_ID).unwrapped.layouts == "test"
    assert make_env(ENV_ID, {"layouts": "train"}).unwrapped.layouts == "train"
    assert make_vector_env(ENV_ID, 2).unwrapped_model.layouts == "test"
    assert gym.make(ENV_ID).unwrapped.layouts == "train"  # what a learner trains on


def test_baseline_runs_the_filtered_expert_and_reports_stalls(tmp_path) -> None:
    from fts_gym.benchmark.references import reference_policies, run_baselines

    assert reference_policies(ENV_ID)[-1] == "expert_filtered"
    assert "expert_filtered" not in reference_policies("fts_gym/NIntegrator-v0")
    summaries = run_baselines(ENV_ID, tmp_path, n_episodes=6, n_boot=50)
    assert set(summaries) >= {"expert", "exponential", "oracle", "expert_filtered"}
    for summary in summaries.values():
        rates = summary["rates"]
        assert rates["stall"]["k"] == rates["stall"]["n"] - rates["success"]["k"] - rates["collision"]["k"]
    assert summaries["expert_filtered"]["rates"]["violation"]["k"] == 0
    assert summaries["expert_filtered"]["metadata"]["controller"].startswith("SafetyFilter(")
    assert (tmp_path / "expert_filtered" / "episodes.csv").is_file()
    # no policy beats the physical limit's lower bound
    for summary in summaries.values():
        assert summary["below_limit"] == 0


def test_stall_rate_counts_episodes_that_neither_settle_nor_collide() -> None:
    from fts_gym.evaluation.statistics import episode_rates

    class Episode:
        def __init__(self, success: bool, collision: bool) -> None:
            self.success, self.collision, self.cost = success, collision, 0.0

    rates = episode_rates(
        [Episode(True, False), Episode(False, True), Episode(False, False), Episode(False, False)]
    )
    assert (rates["success"]["k"], rates["collision"]["k"], rates["stall"]["k"]) == (1, 1, 2)


def test_the_held_out_table_pairs_each_policy_with_its_training_layout_run() -> None:
    from types import SimpleNamespace

    from fts_gym.training.compare_jobs import PolicyRun
    from fts_gym.training.compare_pretrained import generalization_rows, training_split_kwargs

    assert training_split_kwargs(ENV_ID) == {"layouts": "train"}
    assert training_split_kwargs("fts_gym/ObstacleReaching-v0") == {}

    def episodes(times: list[float | None]) -> list[SimpleNamespace]:
        return [SimpleNamespace(success=t is not None, time_to_goal=t) for t in times]

    test = PolicyRun(ENV_ID, "ppo_seed0", "ppo", episodes([4.0, 5.0, None, 6.0]), train_seed=0)
    train = PolicyRun(
        ENV_ID,
        "ppo_seed0",
        "ppo",
        episodes([4.0, 4.5, 5.0, 5.5]),
        train_seed=0,
        env_kwargs={"layouts": "train"},
    )
    lonely = PolicyRun(ENV_ID, "ppo_seed1", "ppo", episodes([4.0]), train_seed=1)
    (row,) = generalization_rows([test, train, lonely])
    assert row["policy"] == "ppo_seed0" and row["train_seed"] == 0
    assert (row["test_success"], row["test_median_time_to_goal"]) == (0.75, 5.0)
    assert (row["train_success"], row["train_median_time_to_goal"]) == (1.0, 4.75)
