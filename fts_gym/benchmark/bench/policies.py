"""Policy groups of ``fts-gym bench``: batched experts, batched evaluation, PPO frames, minimum-time brackets."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from fts_gym.benchmark.bench._core import Comparison, interleave, time_steps
from fts_gym.envs.registry import get_task
from fts_gym.evaluation import evaluate, make_expert_env
from fts_gym.optimal import bench_brackets
from fts_gym.tasks.experts import make_expert


# ---------------------------------------------------------------------- experts
def bench_experts(env_ids: Sequence[str], n_obs: int, rounds: int) -> list[Comparison]:
    """Batched expert ``predict`` throughput, against a per-observation loop of the same expert."""
    out = []
    for env_id in env_ids:
        venv = gym.make_vec(env_id, num_envs=n_obs, vectorization_mode="vector_entry_point")
        obs, _ = venv.reset(seed=0)
        expert = make_expert(gym.make(env_id))
        obs = np.ascontiguousarray(obs)
        loop_obs = obs[: max(1, n_obs // 64)]

        def batched() -> float:
            reps = 20
            return reps * len(obs) / time_steps(lambda: expert.predict(obs, deterministic=True), reps)

        def looped() -> float:
            def run() -> None:
                for row in loop_obs:
                    expert.predict(row, deterministic=True)

            return len(loop_obs) / time_steps(run, 1)

        c, r, ratio, lo, hi = interleave(batched, looped, rounds, higher_is_better=True)
        out.append(
            Comparison(
                "expert",
                f"{env_id} expert batched",
                "same expert, one obs per call",
                n_obs,
                "obs/s",
                c,
                r,
                ratio,
                lo,
                hi,
                ">= 1e6 obs/s",
                rounds,
            )
        )
    return out


# ---------------------------------------------------------------------- evaluation
def bench_evaluation(env_ids: Sequence[str], n_episodes: int, rounds: int) -> list[Comparison]:
    """``fts-gym baseline``'s evaluation: experts on ``n_episodes`` seeded episodes per env, batched vs single env.

    Candidate: ``fts_gym.evaluation.evaluate(..., batched=True)`` (all episodes of an env
    in lock step on the native vector env); reference:
    :func:`fts_gym.evaluation.evaluate` (one episode after the other on
    ``gym.make``). Both build their env and expert and compute every metric,
    and give the same episodes bit for bit (``tests/test_evaluation_batched.py``).
    """

    def run(batched: bool) -> float:
        t0 = time.perf_counter()
        for env_id in env_ids:
            env, expert = make_expert_env(env_id)
            if batched:
                env.close()
                evaluate(expert, env_id, n_episodes, seed=0, batched=True)
            else:
                evaluate(expert, env, n_episodes, seed=0)
                env.close()
        return n_episodes * len(env_ids) / (time.perf_counter() - t0)

    c, r, ratio, lo, hi = interleave(lambda: run(True), lambda: run(False), rounds, higher_is_better=True)
    label = f"{n_episodes} episodes x {len(env_ids)} envs"
    return [
        Comparison(
            "evaluation",
            f"baseline evaluation batched ({label})",
            "evaluate, one episode at a time",
            n_episodes,
            "episodes/s",
            c,
            r,
            ratio,
            lo,
            hi,
            ">= 20",
            rounds,
        )
    ]


# ---------------------------------------------------------------------- PPO
def bench_ppo(env_ids: Sequence[str], n_envs: int, timesteps: int, rounds: int) -> list[Comparison]:
    """SB3 PPO frames per second on the native adapter against make_vec_env."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from fts_gym.sb3 import make_sb3_vec_env

    torch.set_num_threads(1)
    out = []
    for env_id in env_ids:

        def fps(make: Callable[[], Any]) -> Callable[[], float]:
            def run() -> float:
                model = PPO(
                    "MlpPolicy",
                    make(),
                    n_steps=max(16, timesteps // n_envs // 2),
                    batch_size=64,
                    n_epochs=1,
                    seed=0,
                    device="cpu",
                )
                t0 = time.perf_counter()
                model.learn(timesteps)
                return model.num_timesteps / (time.perf_counter() - t0)

            return run

        adapter = fps(lambda: make_sb3_vec_env(env_id, n_envs=n_envs, seed=0))
        dummy = fps(lambda: make_vec_env(env_id, n_envs=n_envs, seed=0))
        c, r, ratio, lo, hi = interleave(adapter, dummy, rounds, higher_is_better=True)
        out.append(
            Comparison(
                "ppo",
                f"PPO on VecEnvAdapter({env_id.split('/')[-1]})",
                "PPO on make_vec_env",
                n_envs,
                "frames/s",
                c,
                r,
                ratio,
                lo,
                hi,
                "report",
                rounds,
            )
        )
    return out


# ---------------------------------------------------------------------- minimum-time brackets


def bench_limits(env_ids: Sequence[str], n_states: int = 40) -> list[Comparison]:
    """Initial states per CPU second of :func:`fts_gym.optimal.minimum_time` (LP cases), warm-started against cold.

    :func:`fts_gym.optimal.bench_brackets` on the default resets of seeds ``0 .. n_states - 1``:
    CPU time of this process, so the rates are per core (target: 20 states/s).
    """

    envs = [e for e in env_ids if get_task(e).exact_bracket]
    rates = bench_brackets(envs, n_states=n_states) if envs else {}
    out = []
    for env_id, r in rates.items():
        ratio = r["warm"] / r["cold"]
        out.append(
            Comparison(
                "limits",
                f"{env_id} minimum_time, warm (hint)",
                "same, cold search",
                n_states,
                "states/s",
                r["warm"],
                r["cold"],
                ratio,
                ratio,
                ratio,
                ">= 20 states/s per core",
                1,
            )
        )
    return out
