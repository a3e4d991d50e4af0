"""make_expert(env, gains="tuned") builds the expert from the committed tuned gains."""

from __future__ import annotations

import numpy as np
import pytest

import fts_gym
from fts_gym.tasks.tuned_gains import load_tuned_gains


@pytest.mark.parametrize(
    "env_id", ["fts_gym/NIntegrator-v0", "fts_gym/LinearSystem-v0", "fts_gym/ObstacleReaching-v0"]
)
def test_tuned_expert_uses_the_committed_gains(env_id: str) -> None:
    tuned = load_tuned_gains(env_id)
    expert = fts_gym.make_expert(env_id, gains="tuned")
    paper = fts_gym.make_expert(env_id)
    got = expert.gains()
    for name, value in tuned.items():
        np.testing.assert_allclose(np.asarray(got[name], dtype=float), np.asarray(value, dtype=float))
    assert got != paper.gains()


def test_overrides_apply_on_top_of_tuned_gains() -> None:
    expert = fts_gym.make_expert("fts_gym/NIntegrator-v0", gains="tuned", alpha=0.9)
    assert expert.gains()["alpha"] == 0.9


def test_unknown_gain_set_is_refused() -> None:
    with pytest.raises(ValueError, match="'paper' or 'tuned'.*'best'"):
        fts_gym.make_expert("fts_gym/NIntegrator-v0", gains="best")
