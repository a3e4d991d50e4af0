"""Env groups of ``fts-gym bench``: wrapped single-env steps, native vector envs, batched streams."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from fts_gym.bench._core import Comparison, _time_steps, interleave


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
    return lambda: _time_steps(step, n_steps) / n_steps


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
    return lambda: env.num_envs * n_steps / _time_steps(step, n_steps)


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


def bench_streams(env_ids: Sequence[str], n: int, rounds: int) -> list[Comparison]:
    """What the batched PCG64 streams (:mod:`fts_gym.envs._streams`) buy a native vector env at size ``n``.

    Two copies of each env, one drawing its autoresets with the batched
    streams and one calling every sub-env's Generator; a round times full
    resets of all ``n`` sub-envs on each and blocks of steps (the fastest of each). The rate compared is
    episodes' env-steps per second, an episode being one reset plus the
    registered episode length of steps, so the ratio is what the streams add
    to the vector-env ratios.
    """
    from fts_gym.envs import _streams

    out = []
    default, never = _streams.ARRAY_DRAW_MIN, 1 << 62
    for env_id in env_ids:
        steps = gym.spec(env_id).max_episode_steps or 1000
        envs = {}
        for mode in (default, never):
            _streams.ARRAY_DRAW_MIN = mode
            envs[mode] = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
            envs[mode].reset(seed=0)
        _streams.ARRAY_DRAW_MIN = default
        actions = _box_actions(envs[default], np.random.default_rng(0))
        everyone = np.arange(n)

        def rate(mode: int, envs: dict[int, Any] = envs) -> Callable[[], float]:
            def run() -> float:
                _streams.ARRAY_DRAW_MIN = mode
                try:
                    # The fastest of three resets and of four blocks of steps: one reset is a few ms,
                    # which a busy machine's scheduler alone can double.
                    reset = min(
                        _time_steps(lambda: envs[mode]._reset_many(everyone, None), 1) for _ in range(3)
                    )
                    step = min(_time_steps(lambda: envs[mode].step(actions), 10) for _ in range(4)) / 10
                finally:
                    _streams.ARRAY_DRAW_MIN = default
                return n * steps / (reset + steps * step)

            return run

        c, r, ratio, lo, hi = interleave(rate(default), rate(never), rounds, higher_is_better=True)
        out.append(
            Comparison(
                "streams",
                env_id,
                "one Generator call per sub-env",
                n,
                "steps/s",
                c,
                r,
                ratio,
                lo,
                hi,
                ">= 1.15 to keep _streams",
                rounds,
            )
        )
    return out
