"""``run_bench``: the arguments of ``fts-gym bench`` and the run over the groups."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from fts_gym.benchmark.bench._core import BenchReport, machine_info
from fts_gym.benchmark.bench.envs import bench_single, bench_vector
from fts_gym.benchmark.bench.policies import bench_evaluation, bench_experts, bench_limits, bench_ppo
from fts_gym.envs.registry import task_ids


@dataclass
class BenchArgs:
    """Arguments of ``fts-gym bench``."""

    groups: tuple[str, ...] = ("single", "vector", "expert", "limits", "ppo")
    """which parts to run"""
    envs: tuple[str, ...] = field(default_factory=task_ids)
    """env ids to measure"""
    sizes: tuple[int, ...] = (1, 64, 1024, 4096)
    """numbers of sub-envs for the vector comparison"""
    sync_sizes: tuple[int, ...] = (64, 4096)
    """sizes at which the native vector env is also compared with SyncVectorEnv"""
    rounds: int = 7
    """interleaved rounds per comparison (the median ratio is reported)"""
    single_steps: int = 20000
    """single-env steps per round"""
    vector_steps: int = 300
    """vector steps per round (at least one registered episode length; 4x that at N < 64)"""
    expert_batch: int = 4096
    """observations per batched predict call"""
    ppo_envs: int = 16
    """sub-envs for the PPO comparison"""
    ppo_timesteps: int = 8192
    """PPO timesteps per round"""


def run_bench(args: BenchArgs, log: Callable[[str], None] = print) -> BenchReport:
    """Run the selected benchmark groups and return the report."""
    report = BenchReport(machine_info())
    if "single" in args.groups:
        log("single-env step vs Pendulum-v1 ...")
        report.comparisons += bench_single(args.envs, args.rounds, args.single_steps)
    if "vector" in args.groups:
        log("native vector envs vs CartPoleVectorEnv and SyncVectorEnv ...")
        report.comparisons += bench_vector(
            args.envs, args.sizes, args.rounds, args.vector_steps, args.sync_sizes
        )
    if "expert" in args.groups:
        log("batched experts ...")
        report.comparisons += bench_experts(args.envs, args.expert_batch, args.rounds)
        report.comparisons += bench_evaluation(args.envs, 100, max(2, args.rounds // 3))
    if "limits" in args.groups:
        log("minimum-time brackets (LP cases) ...")
        report.comparisons += bench_limits(args.envs)
    if "ppo" in args.groups:
        log("PPO frames per second ...")
        report.comparisons += bench_ppo(
            args.envs, args.ppo_envs, args.ppo_timesteps, max(2, args.rounds // 3)
        )
    return report
