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
* ``streams`` (run with ``vector``): episodes' env-steps per second of a native
  vector env at the largest N with the batched PCG64 streams over the same env
  calling each sub-env's Generator (issue 10: kept while it buys >= 15%).
* ``expert``: observations per second of each expert's batched ``predict`` at
  N = 4096 (target >= 1e6), and its speed-up over a per-observation loop.
* ``ppo``: SB3 PPO frames per second on :class:`fts_gym.sb3.VecEnvAdapter`
  over PPO on ``make_vec_env`` (a ``DummyVecEnv`` of single envs).
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import fts_gym
from fts_gym._text import format_number


@dataclass
class Comparison:
    """One candidate against one reference, from interleaved rounds."""

    group: str
    candidate: str
    reference: str
    size: int
    unit: str
    candidate_rate: float
    reference_rate: float
    ratio: float
    ratio_min: float
    ratio_max: float
    target: str
    rounds: int


@dataclass
class BenchReport:
    """All comparisons of one run, with the machine they ran on."""

    machine: dict[str, Any]
    comparisons: list[Comparison] = field(default_factory=list)

    def to_json(self) -> str:
        return json.dumps(
            {"machine": self.machine, "comparisons": [asdict(c) for c in self.comparisons]}, indent=2
        )

    def table(self) -> str:
        """A Markdown table of the comparisons."""
        lines = [
            "| group | candidate | reference | N | candidate | reference | ratio (min-max) | target |",
            "|---|---|---|---:|---:|---:|---:|---|",
        ]
        for c in self.comparisons:
            lines.append(
                f"| {c.group} | {c.candidate} | {c.reference} | {c.size} | {format_number(c.candidate_rate, si=True)} {c.unit} | "
                f"{format_number(c.reference_rate, si=True)} {c.unit} | {c.ratio:.3g} ({c.ratio_min:.3g}-{c.ratio_max:.3g}) | {c.target} |"
            )
        return "\n".join(lines)


def machine_info() -> dict[str, Any]:
    """Python, NumPy and CPU facts for the report."""
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "fts_gym": fts_gym.__version__,
        "cpu_count": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "platform": platform.platform(),
    }


def interleave(
    candidate: Callable[[], float], reference: Callable[[], float], rounds: int, higher_is_better: bool
) -> tuple[float, float, float, float, float]:
    """Alternate ``reference()`` and ``candidate()`` (each returns a rate or a time) ``rounds`` times.

    Returns
    -------
    tuple
        Median candidate value, median reference value, and the median, min and
        max of the per-round ratios ``candidate / reference``.
    """
    cand, ref, ratios = [], [], []
    for _ in range(rounds):
        r = reference()
        c = candidate()
        cand.append(c)
        ref.append(r)
        ratios.append(c / r)
    return (
        statistics.median(cand),
        statistics.median(ref),
        statistics.median(ratios),
        min(ratios),
        max(ratios),
    )


def _time_steps(step: Callable[[], Any], n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        step()
    return time.perf_counter() - t0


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


# ---------------------------------------------------------------------- experts
def bench_experts(env_ids: Sequence[str], n_obs: int, rounds: int) -> list[Comparison]:
    """Batched expert ``predict`` throughput, against a per-observation loop of the same expert."""
    out = []
    for env_id in env_ids:
        venv = gym.make_vec(env_id, num_envs=n_obs, vectorization_mode="vector_entry_point")
        obs, _ = venv.reset(seed=0)
        expert = fts_gym.make_expert(gym.make(env_id))
        obs = np.ascontiguousarray(obs)
        loop_obs = obs[: max(1, n_obs // 64)]

        def batched() -> float:
            reps = 20
            return reps * len(obs) / _time_steps(lambda: expert.predict(obs, deterministic=True), reps)

        def looped() -> float:
            def run() -> None:
                for row in loop_obs:
                    expert.predict(row, deterministic=True)

            return len(loop_obs) / _time_steps(run, 1)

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
    from fts_gym.evaluation import evaluate, make_expert_env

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
#: The envs whose bracket is an exact LP bisection (:mod:`fts_gym.optimal`), the cases with a cost target.
LP_ENVS = ("fts_gym/LinearSystem-v0", "fts_gym/NIntegrator-v0")


def bench_limits(env_ids: Sequence[str], n_states: int = 40) -> list[Comparison]:
    """Initial states per CPU second of :func:`fts_gym.optimal.minimum_time` (LP cases), warm-started against cold.

    :func:`fts_gym.optimal.bench_brackets` on the default resets of seeds ``0 .. n_states - 1``:
    CPU time of this process, so the rates are per core (target: issue 13's 20 states/s).
    """
    from fts_gym.optimal import bench_brackets

    envs = [e for e in env_ids if e in LP_ENVS]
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


@dataclass
class BenchArgs:
    """Arguments of ``fts-gym bench``."""

    groups: tuple[str, ...] = ("single", "vector", "expert", "limits", "ppo")
    """which parts to run"""
    envs: tuple[str, ...] = fts_gym.ENV_IDS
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
        report.comparisons += bench_streams(args.envs, max(args.sizes), args.rounds)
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
