"""Batched PCG64 streams: bit-for-bit the draws of each sub-env's own Generator."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils import seeding

from fts_gym.envs._streams import ARRAY_DRAW_MIN, RandomBatch, Streams, pcg64_next_uint64


def _generators(seeds: range) -> list[np.random.Generator]:
    return [seeding.np_random(s)[0] for s in seeds]


def test_one_array_step_equals_numpy_random_raw() -> None:
    gens = _generators(range(50))
    states = [g.bit_generator.state["state"] for g in gens]
    low = (1 << 64) - 1
    hi = np.array([s["state"] >> 64 for s in states], dtype=np.uint64)
    lo = np.array([s["state"] & low for s in states], dtype=np.uint64)
    inc_hi = np.array([s["inc"] >> 64 for s in states], dtype=np.uint64)
    inc_lo = np.array([s["inc"] & low for s in states], dtype=np.uint64)
    for _ in range(3):
        raw, hi, lo = pcg64_next_uint64(hi, lo, inc_hi, inc_lo)
        assert np.array_equal(raw, np.array([g.bit_generator.random_raw() for g in gens], dtype=np.uint64))


@pytest.mark.parametrize("n", [1, ARRAY_DRAW_MIN - 1, ARRAY_DRAW_MIN, 300])
def test_uniform_equals_generator_random_through_path_changes(n: int) -> None:
    """Large and small batches, other draws from the Generators in between, a reseed: always the Generators' own stream."""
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


def test_other_bit_generators_are_called_directly() -> None:
    """A user-set np_random need not be PCG64: such streams are drawn from their Generator, never on arrays."""
    n = ARRAY_DRAW_MIN + 1
    streams = Streams([np.random.Generator(np.random.MT19937(s)) for s in range(n)])
    reference = [np.random.Generator(np.random.MT19937(s)) for s in range(n)]
    assert np.array_equal(streams.uniform(np.arange(n), 2), np.array([g.random(2) for g in reference]))
    with pytest.raises(TypeError, match="Generator"):
        streams.reseed(0, "not a generator")  # type: ignore[arg-type]


def test_single_env_accepts_a_non_pcg64_np_random() -> None:
    import gymnasium as gym

    env = gym.make("fts_gym/UnicycleTracking-v0")
    env.unwrapped.np_random = np.random.Generator(np.random.MT19937(3))
    obs, _ = env.reset()
    assert np.isfinite(obs).all()


def test_self_check_passes_on_this_numpy_and_fails_loudly_on_a_changed_pcg64(monkeypatch) -> None:
    """The import-time check compares the array PCG64 with NumPy's; a different step must raise."""
    from fts_gym.envs import _streams

    _streams.self_check()

    def off_by_one(state_hi, state_lo, inc_hi, inc_lo):
        raw, hi, lo = pcg64_next_uint64(state_hi, state_lo, inc_hi, inc_lo)
        return raw ^ np.uint64(1 << 40), hi, lo  # a bit the double keeps

    monkeypatch.setattr(_streams, "pcg64_next_uint64", off_by_one)
    with pytest.raises(RuntimeError, match="no longer matches NumPy"):
        _streams.self_check()
