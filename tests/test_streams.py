"""Per-sub-env streams: every draw is the sub-env's own Generator's, so vector envs draw a single env's starts."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

import fts_gym
from fts_gym.envs._streams import RandomBatch, Streams


def _generators(seeds: range) -> list[np.random.Generator]:
    return [seeding.np_random(s)[0] for s in seeds]


@pytest.mark.parametrize("n", [1, 7, 300])
def test_uniform_equals_generator_random_between_other_draws_and_a_reseed(n: int) -> None:
    """Batches of every stream and of some, normals from the Generators in between, a reseed: each Generator's own stream."""
    streams, reference = Streams(_generators(range(n))), _generators(range(n))
    everyone, some = np.arange(n), np.arange(0, n, 3)
    for count in (3, 1, 2):
        assert np.array_equal(
            streams.uniform(everyone, count), np.array([g.random(count) for g in reference])
        )
        assert np.array_equal(streams.uniform(some, 2), np.array([reference[i].random(2) for i in some]))
        normals = [g.normal(size=2) for g in streams.generators(some)]
        assert all(np.array_equal(x, reference[i].normal(size=2)) for x, i in zip(normals, some))
    streams.reseed(0, seeding.np_random(99)[0])
    reference[0] = seeding.np_random(99)[0]
    assert np.array_equal(streams.uniform(everyone, 4), np.array([g.random(4) for g in reference]))


def test_snapshot_and_restore_undo_draws_and_reseeds() -> None:
    streams = Streams(_generators(range(5)))
    streams.uniform(np.arange(5), 2)
    undo = streams.snapshot([1, 3])
    expected = streams.uniform([1, 3], 3)
    kept = streams.generators([1, 3])
    streams.reseed(3, seeding.np_random(42)[0])
    streams.uniform([1, 3], 1)
    streams.restore(undo)
    assert streams.generators([1, 3]) == kept
    assert np.array_equal(streams.uniform([1, 3], 3), expected)


def test_random_batch_subset_and_single_generator() -> None:
    streams, reference = Streams(_generators(range(40))), _generators(range(40))
    batch = RandomBatch(streams, np.arange(5, 40))
    assert len(batch) == 35
    assert np.array_equal(
        batch.subset([0, 2]).uniform(2), np.array([reference[5].random(2), reference[7].random(2)])
    )
    g, h = seeding.np_random(4)[0], seeding.np_random(4)[0]
    assert np.array_equal(RandomBatch.of(g).uniform(3)[0], h.random(3))
    assert RandomBatch.of(g).generators() == [g]


def test_other_bit_generators_are_drawn_like_pcg64() -> None:
    """A user-set np_random need not be PCG64: its Generator is called like any other."""
    n = 9
    streams = Streams([np.random.Generator(np.random.MT19937(s)) for s in range(n)])
    reference = [np.random.Generator(np.random.MT19937(s)) for s in range(n)]
    assert np.array_equal(streams.uniform(np.arange(n), 2), np.array([g.random(2) for g in reference]))
    with pytest.raises(TypeError, match="Generator"):
        streams.reseed(0, "not a generator")  # type: ignore[arg-type]


def test_single_env_accepts_a_non_pcg64_np_random() -> None:
    env = gym.make("fts_gym/UnicycleTracking-v0")
    env.unwrapped.np_random = np.random.Generator(np.random.MT19937(3))
    obs, _ = env.reset()
    assert np.isfinite(obs).all()


@pytest.mark.parametrize("env_id", fts_gym.ENV_IDS)
def test_vector_env_draws_the_starts_of_single_envs_seeded_alike(env_id: str) -> None:
    """Sub-env i reset with seed s starts where a single env reset with seed s + i does, twice in a row."""
    n, seed = 6, 123
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    singles = [gym.make(env_id) for _ in range(n)]
    venv.reset(seed=seed)
    for i, env in enumerate(singles):
        env.reset(seed=seed + i)
    assert np.array_equal(venv.unwrapped.state, np.array([env.unwrapped.state for env in singles]))
    venv.reset()
    for env in singles:
        env.reset()
    assert np.array_equal(venv.unwrapped.state, np.array([env.unwrapped.state for env in singles]))
