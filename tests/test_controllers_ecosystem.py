"""make_expert on Gymnasium's AsyncVectorEnv, observation-changing wrappers refused, and the
(obs, state, episode_start) -> (actions, state) callable convention of imitation-learning libraries."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import fts_gym  # noqa: F401  (registers the envs)
from fts_gym import make_expert


@pytest.mark.parametrize("env_id", ["fts_gym/LinearSystem-v0", "fts_gym/NIntegrator-v0"])
def test_make_expert_accepts_async_vector_env(env_id: str) -> None:
    kwargs = {"n": 3} if "NIntegrator" in env_id else {"random_system_seed": 4}
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="async", **kwargs)
    try:
        expert = make_expert(venv)
        obs, _ = venv.reset(seed=0)
        single = make_expert(gym.make(env_id, **kwargs))
        np.testing.assert_array_equal(expert.predict(obs)[0], single.predict(obs)[0])
        assert expert.obs_dim == obs.shape[1]
    finally:
        venv.close()


@pytest.mark.parametrize(
    "wrap",
    [
        gym.wrappers.NormalizeObservation,
        lambda e: gym.wrappers.TransformObservation(e, lambda o: 2.0 * o, e.observation_space),
        gym.wrappers.FlattenObservation,
        lambda e: gym.wrappers.FrameStackObservation(e, 2),
        lambda e: gym.wrappers.RecordEpisodeStatistics(gym.wrappers.NormalizeObservation(e)),
    ],
)
def test_observation_changing_wrappers_are_refused(wrap) -> None:
    """NormalizeObservation gave a silently wrong policy (final error 128, success 0)."""
    env = wrap(gym.make("fts_gym/NIntegrator-v0"))
    with pytest.raises(ValueError, match="make_expert: .*(changes the observations|observation space)"):
        make_expert(env)


def test_vector_observation_wrappers_are_refused() -> None:
    venv = gym.make_vec("fts_gym/NIntegrator-v0", num_envs=2, vectorization_mode="sync")
    with pytest.raises(ValueError, match="NormalizeObservation changes the observations"):
        make_expert(gym.wrappers.vector.NormalizeObservation(venv))
    sub = gym.vector.SyncVectorEnv(
        [lambda: gym.wrappers.NormalizeObservation(gym.make("fts_gym/NIntegrator-v0"))] * 2
    )
    with pytest.raises(ValueError, match="NormalizeObservation changes the observations"):
        make_expert(sub)


class _Noise(gym.ObservationWrapper):
    """Additive observation noise: same coordinates, declared as such."""

    keeps_observation_coordinates = True

    def observation(self, observation):
        return observation + 1e-3


def test_wrapper_that_keeps_coordinates_is_allowed_and_plain_wrappers_pass() -> None:
    base = gym.make("fts_gym/NIntegrator-v0", n=3)
    assert make_expert(_Noise(base)).obs_dim == 3
    assert make_expert(gym.wrappers.RecordEpisodeStatistics(gym.wrappers.ClipAction(base))).obs_dim == 3


def test_expert_is_callable_like_an_imitation_policy() -> None:
    """imitation's rollout loop calls ``policy(obs, state, episode_start)`` and unpacks ``(actions, state)``."""
    venv = gym.make_vec("fts_gym/LinearSystem-v0", num_envs=3, vectorization_mode="vector_entry_point")
    try:
        policy = make_expert(venv)
        obs, _ = venv.reset(seed=1)
        state, dones = None, np.ones(3, dtype=bool)
        for _ in range(5):
            acts, state = policy(obs, state, dones)
            np.testing.assert_array_equal(acts, policy.predict(obs)[0])
            obs, _, term, trunc, _ = venv.step(acts)
            dones = term | trunc
        assert state is None and acts.shape == (3, 2)
    finally:
        venv.close()
