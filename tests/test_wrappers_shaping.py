"""Potential-based shaping (fts_gym.wrappers.shaping): telescoping, termination, errors, the hyperparams check."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import fts_gym  # noqa: F401  (registers the envs)
from fts_gym.training.hyperparams import interpret
from fts_gym.wrappers import PotentialShaping


@pytest.mark.parametrize(
    ("env_id", "gamma", "error_weight", "penalty_weight", "cap"),
    [
        ("fts_gym/ObstacleReaching-v0", 0.98, 0.2, 0.0, np.inf),
        ("fts_gym/NIntegrator-v0", 0.99, 0.5, 5.0, 2.0),  # random inputs drive the chain past the cap
        ("fts_gym/UnicycleTracking-v0", 0.97, 0.0, 1.0, np.inf),
    ],
)
def test_shaped_return_telescopes_to_the_plain_return(
    env_id: str, gamma: float, error_weight: float, penalty_weight: float, cap: float
) -> None:
    """sum_t g^t r'_t = sum_t g^t r_t + g^T Phi(s_T) - Phi(s_0): the shaping shifts every return by Phi(s_0) only."""
    shaped = PotentialShaping(gym.make(env_id), gamma, error_weight, penalty_weight, max_error=cap)
    plain = gym.make(env_id)
    rng = np.random.default_rng(3)
    _, info0 = plain.reset(seed=5)
    _, info1 = shaped.reset(seed=5)
    assert info0["error_norm"] == info1["error_norm"]
    plain_return = shaped_return = 0.0
    discount = 1.0
    for _ in range(120):
        action = rng.uniform(-1.0, 1.0, plain.action_space.shape)
        _, r, terminated, truncated, info = plain.step(action)
        _, r_shaped, terminated_s, truncated_s, _ = shaped.step(action)
        assert (terminated, truncated) == (terminated_s, truncated_s)
        plain_return += discount * float(r)
        shaped_return += discount * float(r_shaped)
        discount *= gamma
        if terminated or truncated:
            break
    penalty = plain.unwrapped.tracking_penalty  # e / error_scale + e / (e + goal_tolerance)

    def potential(error: float) -> float:
        capped = min(error, cap)
        return -(error_weight * capped + penalty_weight * penalty(capped))

    last = 0.0 if terminated else potential(info["error_norm"])
    first = potential(info0["error_norm"])
    assert shaped_return == pytest.approx(plain_return + discount * last - first, rel=1e-12, abs=1e-12)


def test_terminal_step_has_zero_potential() -> None:
    """A collision ends the episode: the step's shaping is -Phi(s), the plain reward otherwise untouched."""
    start = np.array([4.0, 3.5])  # 2.5 m below the obstacle at (4, 6), radius 1
    shaped = PotentialShaping(gym.make("fts_gym/ObstacleReaching-v0"), 0.98, penalty_weight=2.0)
    plain = gym.make("fts_gym/ObstacleReaching-v0")
    penalty = plain.unwrapped.tracking_penalty
    _, info = plain.reset(options={"initial_state": start})
    shaped.reset(options={"initial_state": start})
    up = np.array([0.0, 1.0])
    while True:
        before = penalty(info["error_norm"])
        _, r, terminated, _, info = plain.step(up)
        _, r_shaped, _, _, _ = shaped.step(up)
        if terminated:
            assert float(r_shaped) == pytest.approx(float(r) + 2.0 * before, rel=1e-12)
            return
        after = penalty(info["error_norm"])
        assert float(r_shaped) == pytest.approx(float(r) - 0.98 * 2.0 * after + 2.0 * before, rel=1e-12)


def test_standing_still_is_worth_nothing_at_the_natural_weight() -> None:
    """w = dt / (1 - gamma): the shaped reward is w (p(e) - p(e')), zero for a step that keeps the error."""
    env = PotentialShaping(gym.make("fts_gym/ObstacleReaching-v0"), 0.98, penalty_weight=0.05 / 0.02)
    env.reset(seed=1)
    for _ in range(3):
        _, r, *_ = env.step(np.zeros(2))
        assert float(r) == pytest.approx(0.0, abs=1e-12)


def test_only_fts_gym_envs() -> None:
    with pytest.raises(TypeError, match="fts_gym env"):
        PotentialShaping(gym.make("Pendulum-v1"), 0.9, 1.0)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gamma": 0.0, "error_weight": 1.0}, "gamma"),
        ({"gamma": 1.5, "error_weight": 1.0}, "gamma"),
        ({"gamma": 0.9, "error_weight": -1.0}, "error_weight"),
        ({"gamma": 0.9, "penalty_weight": float("nan")}, "penalty_weight"),
        ({"gamma": 0.9}, "error_weight or penalty_weight must be positive"),
        ({"gamma": 0.9, "error_weight": 1.0, "max_error": 0.0}, "max_error"),
    ],
)
def test_bad_arguments_are_named(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PotentialShaping(gym.make("fts_gym/LinearSystem-v0"), **kwargs)


def test_hyperparams_require_the_learners_discount() -> None:
    entry = {
        "n_timesteps": 10,
        "gamma": 0.98,
        "env_wrapper": [{"fts_gym.wrappers.PotentialShaping": {"gamma": 0.99, "error_weight": 0.2}}],
    }
    with pytest.raises(ValueError, match="gamma 0.99 must equal the entry's gamma 0.98"):
        interpret(entry, algo="sac")
    entry["env_wrapper"] = [{"fts_gym.wrappers.PotentialShaping": {"gamma": 0.98, "error_weight": 0.2}}]
    assert interpret(entry, algo="sac").env_wrappers == [
        ("fts_gym.wrappers.PotentialShaping", {"gamma": 0.98, "error_weight": 0.2})
    ]
