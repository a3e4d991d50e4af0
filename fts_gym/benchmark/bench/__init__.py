"""Throughput benchmark: every figure is a ratio against a reference measured in the same run.

Run with ``fts-gym bench``. Candidates and references are measured in
alternating rounds (reference, candidate, reference, candidate, ...), and the
ratio reported is the median of the per-round ratios, so background load on
the machine affects both sides alike. Nothing here is a test: the numbers are
printed and written as JSON, never asserted.

Measured:

* ``single``: seconds per wrapped ``gym.make`` step of each env over Gymnasium's
  ``Pendulum-v1`` (target <= 0.5).
* ``vector``: env-steps per second of each native vector env over Gymnasium's
  ``CartPoleVectorEnv`` (target >= 1.0 at N = 4096) and over a
  ``SyncVectorEnv`` of the same env (target >= 20).
* ``expert``: observations per second of each expert's batched ``predict`` at
  N = 4096 (target >= 1e6), and its speed-up over a per-observation loop.
* ``ppo``: SB3 PPO frames per second on :class:`fts_gym.sb3.VecEnvAdapter`
  over PPO on ``make_vec_env`` (a ``DummyVecEnv`` of single envs).

Dependencies: everything below the CLI (envs, controllers, evaluation, optimal); torch
and SB3 only inside the ``ppo`` group.
"""

from fts_gym.benchmark.bench._core import BenchReport, Comparison, interleave, machine_info
from fts_gym.benchmark.bench.envs import bench_single, bench_vector
from fts_gym.benchmark.bench.policies import bench_evaluation, bench_experts, bench_limits, bench_ppo
from fts_gym.benchmark.bench.runner import BenchArgs, run_bench

__all__ = [
    "BenchArgs",
    "BenchReport",
    "Comparison",
    "bench_evaluation",
    "bench_experts",
    "bench_limits",
    "bench_ppo",
    "bench_single",
    "bench_vector",
    "interleave",
    "machine_info",
    "run_bench",
]
