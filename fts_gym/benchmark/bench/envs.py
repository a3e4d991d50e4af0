"""Env groups of ``fts-gym bench``: wrapped single-env steps and native vector envs."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from fts_gym.benchmark.bench._core import Comparison, interleave, time_steps


# ---------------------------------------------------------------------- single env
def _single_step_timer(env_id: str, n_steps: int, seed: int = 0) -> Callable[[], float]:
    env = gym.make(env_id)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    shape = env.action_space.shape or ()
    actions = rng.uniform(-1.2, 1.2, size=(1024, *shape)).astype(env.action_space.dtype)
    state = {"i": 0}

    def step() -> None:
        i = state["i"] = (state["i"] + 1) & 1023
        _, _, terminated, truncated, _ = env.step(actions[i])
        if terminated or truncated:
            env.reset()

    for _ in range(100):
        step()
    return lambda: time_steps(step, n_steps) / n_steps


def bench_single(env_ids: Sequence[str], rounds: int, n_steps: int) -> list[Comparison]:
    """Seconds per wrapped single-env step against Pendulum-v1."""
    out = []
    for env_id in env_ids:
        cand = _single_step_timer(env_id, n_steps)
        ref = _single_step_timer("Pendulum-v1", n_steps)
        c, r, ratio, lo, hi = interleave(cand, ref, rounds, higher_is_better=False)
        out.append(
            Comparison("single", env_id, "Pendulum-v1", 1, "s/step", c, r, ratio, lo, hi, "<= 0.5", rounds)
        )
    return out


# ---------------------------------------------------------------------- vector env
def _vector_rate(
    make: Callable[[], Any], action_fn: Callable[[Any, np.random.Generator], np.ndarray], n_steps: int
) -> Callable[[], float]:
    env = make()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = [action_fn(env, rng) for _ in range(16)]
    state = {"i": 0}

    def step() -> None:
        state["i"] = (state["i"] + 1) & 15
        env.step(actions[state["i"]])

    for _ in range(5):
        step()
    return lambda: env.num_envs * n_steps / time_steps(step, n_steps)


def _box_actions(env: Any, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1.2, 1.2, size=env.action_space.shape).astype(np.float32)


def _discrete_actions(env: Any, rng: np.random.Generator) -> np.ndarray:
    return rng.integers(0, 2, size=env.num_envs)


def bench_vector(
    env_ids: Sequence[str], sizes: Sequence[int], rounds: int, steps_per_round: int, sync_sizes: Sequence[int]
) -> list[Comparison]:
    """Env-steps per second of the native vector envs against CartPoleVectorEnv and SyncVectorEnv."""
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    out = []
    for n in sizes:
        # Whole episodes per round, so that autoresets weigh in as they do in training.
        steps = steps_per_round if n >= 64 else steps_per_round * 4
        for env_id in env_ids:
            native = _vector_rate(
                lambda: gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point"),
                _box_actions,
                steps,
            )
            cartpole = _vector_rate(lambda: CartPoleVectorEnv(num_envs=n), _discrete_actions, steps)
            c, r, ratio, lo, hi = interleave(native, cartpole, rounds, higher_is_better=True)
            out.append(
                Comparison(
                    "vector",
                    env_id,
                    "CartPoleVectorEnv",
                    n,
                    "steps/s",
                    c,
                    r,
                    ratio,
                    lo,
                    hi,
                    ">= 1.0 at N=4096",
                    rounds,
                )
            )
            if n in sync_sizes:
                # The same steps per round on both sides, so both include the same autoresets.
                native_again = _vector_rate(
                    lambda: gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point"),
                    _box_actions,
                    steps,
                )
                sync = _vector_rate(
                    lambda: gym.make_vec(env_id, num_envs=n, vectorization_mode="sync"), _box_actions, steps
                )
                c, r, ratio, lo, hi = interleave(
                    native_again, sync, max(2, rounds // 4), higher_is_better=True
                )
                out.append(
                    Comparison(
                        "vector",
                        env_id,
                        f"SyncVectorEnv({env_id.split('/')[-1]})",
                        n,
                        "steps/s",
                        c,
                        r,
                        ratio,
                        lo,
                        hi,
                        ">= 20",
                        max(2, rounds // 4),
                    )
                )
    return out
