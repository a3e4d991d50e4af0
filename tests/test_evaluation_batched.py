"""Batched evaluation on the native vector env against the single-env path: the same metrics, bit for bit.

Equality here is exact (``==`` on every field, NaN matching NaN): the vector env
is bitwise identical to the single env, the experts' batched ``predict`` gives
each row the action of the single observation, and both paths hand the same
samples (same float64 values, contiguous arrays, same summation order) to the
one ``episode_result``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import fts_gym
from fts_gym.benchmark.reporting import run_baseline
from fts_gym.evaluation import (
    CallablePolicy,
    EpisodeResult,
    evaluate,
    evaluate_expert,
    make_expert_env,
    make_vector_env,
    run_batch,
)

OBSTACLE = "fts_gym/ObstacleReaching-v0"
LINEAR = "fts_gym/LinearSystem-v0"


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return bool(a == b)


def assert_identical(single: list[EpisodeResult], batched: list[EpisodeResult]) -> None:
    assert len(single) == len(batched)
    for s, b in zip(single, batched):
        rs, rb = s.as_row(), b.as_row()
        bad = {k: (rs[k], rb[k]) for k in rs if not _same(rs[k], rb[k])}
        assert not bad, (s.episode, bad)
        if s.trajectory is not None:
            assert b.trajectory is not None
            for name in ("t", "state", "obs", "action", "action_physical", "error", "reward"):
                np.testing.assert_array_equal(getattr(s.trajectory, name), getattr(b.trajectory, name), name)
            assert s.trajectory.layout.keys() == b.trajectory.layout.keys()
            for key, value in s.trajectory.layout.items():
                np.testing.assert_array_equal(value, b.trajectory.layout[key], key)


def test_expert_episodes_of_every_env_are_identical(env_id: str) -> None:
    env, expert = make_expert_env(env_id)
    try:
        single = evaluate(expert, env, 6, seed=40, keep_trajectories=True)
    finally:
        env.close()
    batched = evaluate(expert, env_id, 6, seed=40, keep_trajectories=True, batched=True)
    assert [e.seed for e in batched] == list(range(40, 46)) and [e.episode for e in batched] == list(range(6))
    assert len({tuple(e.initial_state) for e in batched}) == 6
    assert_identical(single, batched)


def test_batches_and_padding_give_the_same_episodes() -> None:
    """7 episodes in batches of 3: the last batch runs 3 sub-envs and measures 1."""
    env, expert = make_expert_env(LINEAR)
    try:
        single = evaluate(expert, env, 7, seed=5)
    finally:
        env.close()
    seen: list[int] = []
    batched = evaluate(
        expert, LINEAR, 7, seed=5, batch_size=3, progress=lambda r: seen.append(r.episode), batched=True
    )
    assert seen == list(range(7))
    assert_identical(single, batched)


def test_collisions_end_episodes_while_the_others_go_on() -> None:
    """Drive at the obstacle when near it: those episodes end at different steps, the far ones run to the limit."""
    o = np.array([4.0, 6.0])
    starts = [o + [1.6, 0.0], o + [3.0, 0.0], [0.0, 0.0], o + [0.0, 4.5], o + [2.0, 2.0], [8.0, 0.0]]

    def into_obstacle(obs: np.ndarray) -> np.ndarray:
        to_obstacle = obs[2:]  # obstacle minus position
        return -np.clip(to_obstacle, -1, 1) if np.linalg.norm(to_obstacle) < 5.0 else np.zeros(2)

    policy = CallablePolicy(into_obstacle)
    single = evaluate(policy, OBSTACLE, seed=0, initial_states=starts, keep_trajectories=True)
    batched = evaluate(policy, OBSTACLE, seed=0, initial_states=starts, keep_trajectories=True, batched=True)
    assert_identical(single, batched)
    crashed = [e.steps for e in batched if e.collision]
    assert len(crashed) == 4 and len(set(crashed)) == 4, crashed
    assert [e.steps for e in batched if not e.collision] == [300, 300]


def test_randomized_layout_rows_are_per_episode() -> None:
    kw = {"randomize_layout": True}
    env, expert = make_expert_env(OBSTACLE, kw)
    try:
        single = evaluate(expert, env, 4, seed=3, keep_trajectories=True)
    finally:
        env.close()
    batched = evaluate(expert, OBSTACLE, 4, seed=3, env_kwargs=kw, keep_trajectories=True, batched=True)
    assert_identical(single, batched)
    assert len({tuple(e.trajectory.layout["obstacle"]) for e in batched}) == 4


def test_horizon_and_a_vector_env_instance() -> None:
    env, expert = make_expert_env(LINEAR, horizon=1.0)
    try:
        single = evaluate(expert, env, 3, seed=9)
    finally:
        env.close()
    assert {e.steps for e in single} == {20}
    assert_identical(single, evaluate(expert, LINEAR, 3, seed=9, horizon=1.0, batched=True))
    venv = make_vector_env(LINEAR, 2, horizon=1.0)
    try:
        assert_identical(single, evaluate(expert, venv, 3, seed=9, batched=True))
        assert_identical(single[1:3], run_batch(expert, venv, 9, first_episode=1))
    finally:
        venv.close()


def test_run_baseline_uses_the_batched_path_with_the_same_files(tmp_path) -> None:
    eps, summary = run_baseline(LINEAR, tmp_path, n_episodes=5, seed=2, n_boot=50)
    env, expert = make_expert_env(LINEAR)
    try:
        assert_identical(evaluate(expert, env, 5, seed=2), eps)
    finally:
        env.close()
    assert summary["metadata"]["policy"] == repr(expert)


def test_evaluate_expert_batched() -> None:
    kw = {"n": 3}
    single = evaluate_expert(
        "fts_gym/NIntegrator-v0", 3, seed=1, env_kwargs=kw, gains={"k": 1.5}, horizon=2.0
    )
    batched = evaluate_expert(
        "fts_gym/NIntegrator-v0", 3, seed=1, env_kwargs=kw, gains={"k": 1.5}, horizon=2.0, batched=True
    )
    assert {e.steps for e in batched} == {40} and {len(e.initial_state) for e in batched} == {3}
    assert_identical(single, batched)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="batch_size must be an integer >= 1, got 0"):
        evaluate(np.zeros, LINEAR, 2, batch_size=0, batched=True)
    with pytest.raises(ValueError, match="batch_size applies only with batched=True"):
        evaluate(np.zeros, LINEAR, 2, batch_size=2)
    with pytest.raises(ValueError, match="n_episodes must be an integer >= 1"):
        evaluate(np.zeros, LINEAR, 0, batched=True)
    venv = make_vector_env(LINEAR, 2)
    try:
        with pytest.raises(ValueError, match="apply only when env is an id"):
            evaluate(np.zeros, venv, 2, horizon=1.0, batched=True)
        with pytest.raises(ValueError, match=r"n_episodes must be in \[1, num_envs=2\], got 3"):
            run_batch(np.zeros, venv, 0, n_episodes=3)
        with pytest.raises(ValueError, match="returned actions of shape"):
            run_batch(CallablePolicy(lambda o: np.zeros(3)), venv, 0)
    finally:
        venv.close()
    assert fts_gym.ENV_IDS  # the ids the parametrized test covers
