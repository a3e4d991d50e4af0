"""``fts-gym`` commands that evaluate and draw: ``envs``, ``rollout``, ``baseline``, ``figures``.

Each subcommand has one ``_add_<name>`` function that declares its arguments
and one ``_run_<name>`` function that parses them and calls the library; the
CLI does parsing and dispatch only.
"""

from __future__ import annotations

import argparse
from typing import Any

from fts_gym.benchmark import plots
from fts_gym.benchmark.references import format_policy_table, reference_policies, run_baselines
from fts_gym.benchmark.reporting import format_table
from fts_gym.cli._common import (
    UsageError,
    add_env_kwargs_option,
    add_env_option,
    check_out_dir,
    env_ids_of,
    env_kwargs_of,
    horizon_option,
    int_option,
    lock_out_dir,
    parse_json_object,
    positive_int,
    progress_bar,
    user_errors,
)
from fts_gym.envs.registry import get_task, task_ids
from fts_gym.evaluation import make_expert_env, short_name


# ---------------------------------------------------------------------- envs
def add_envs_parser(sub: Any) -> None:
    p = sub.add_parser(
        "envs",
        help="list the registered environment ids",
        description="List the registered fts_gym environment ids, one per line.",
    )
    p.set_defaults(func=run_envs_command)


def run_envs_command(args: argparse.Namespace) -> int:

    for env_id in task_ids():
        print(env_id)
    return 0


# ---------------------------------------------------------------------- rollout
def add_rollout_parser(sub: Any) -> None:
    p = sub.add_parser(
        "rollout",
        help="short random-policy rollout of each env (smoke test)",
        description="Roll out a uniformly random policy for one episode on each env and print a line per env.",
    )
    p.add_argument(
        "--seed", default="0", metavar="S", help="seed of the env reset and the action space (>= 0)"
    )
    p.add_argument("--steps", type=positive_int, default=100, help="maximum steps per env")
    p.set_defaults(func=run_rollout_command)


def run_rollout_command(args: argparse.Namespace) -> int:
    import gymnasium as gym

    seed = int_option("--seed", args.seed, 0)
    for env_id in task_ids():
        env = gym.make(env_id)
        env.reset(seed=seed)
        env.action_space.seed(seed)
        total, steps, info = 0.0, 0, dict[str, Any]()
        for steps in range(1, args.steps + 1):  # noqa: B007 (read after the loop)
            _, reward, terminated, truncated, info = env.step(env.action_space.sample())
            total += float(reward)
            if terminated or truncated:
                break
        print(
            f"{env_id:32s} steps={steps:4d} return={total:9.3f} final error_norm={info['error_norm']:.3f} t={info['t']:.2f}s"
        )
        env.close()
    return 0


# ---------------------------------------------------------------------- baseline
def add_baseline_parser(sub: Any) -> None:
    p = sub.add_parser(
        "baseline",
        help="evaluate the paper's expert and its reference policies on an env (or all) with the physical limit",
        description=(
            "Run the analytic expert (fts_gym.make_expert) for N seeded episodes, print a table of the metrics "
            "(median [95% bootstrap CI]) and write episodes.csv and summary.json; then, on the same episodes, the "
            "tuned expert, the exponential baseline (the same law with alpha = 1, LQR for the linear envs) and the "
            "oracle (each episode's minimum-time inputs), each into DIR/<policy>/, with a table per env. Every "
            "episodes.csv has the episode's minimum-time bracket (limit_lower, limit_upper, also in limits.csv) "
            "and ratio_to_limit = time_to_goal / limit_lower. Episode i is reset with seed S+i, "
            "so any policy evaluated with the same seed sees the same initial states."
        ),
    )
    add_env_option(p)
    p.add_argument(
        "--episodes",
        default=None,
        metavar="N",
        help="episodes per env (default: the task's baseline_episodes, 100; 1000 for MultiObstacleReaching)",
    )
    p.add_argument("--seed", default="0", metavar="S", help="seed of episode 0 (default 0)")
    add_env_kwargs_option(p)
    p.add_argument(
        "--gains",
        default=None,
        metavar="JSON",
        help="expert gains for make_expert, e.g. '{\"alpha\": 0.8}' (single env only)",
    )
    p.add_argument(
        "--horizon",
        default=None,
        metavar="SECONDS",
        help="episode length in seconds (default: the registry's step count)",
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="output directory: DIR for one env (default baselines/results/<short id>), DIR/<short id> for all (default baselines/results)",
    )
    p.set_defaults(func=run_baseline_command)


def check_baseline_setup(
    env_ids: list[str],
    dirs: list[Any],
    env_kwargs: dict[str, Any] | None,
    gains: dict[str, Any] | None,
    horizon: float | None,
) -> None:
    """Before any episode: the output directories, the env kwargs and gains (by building each env and expert once), ``horizon >= dt``."""

    for out in dirs:
        check_out_dir(str(out))
    for env_id in env_ids:
        with user_errors():
            env, _ = make_expert_env(env_id, env_kwargs, gains)
        dt = float(env.unwrapped.dt)
        env.close()
        if horizon is not None and horizon < dt:
            raise UsageError(
                f"--horizon must be at least one step dt = {dt:g} s of {env_id}, got {horizon:g}"
            )


def _baseline_dirs(env_ids: list[str], out: str | None) -> list[Any]:
    """``--out`` for one env, or ``--out/<short id>`` per env (default ``baselines/results``)."""
    from pathlib import Path

    if len(env_ids) == 1:
        return [Path(out) if out else Path("baselines/results") / short_name(env_ids[0])]
    return [Path(out or "baselines/results") / short_name(e) for e in env_ids]


def _print_baselines(summaries: dict[str, dict[str, Any]], dirs: list[Any]) -> None:
    """The expert's table across envs, then a policy table per env, then what was written."""

    print(format_table({name: s["expert"] for name, s in summaries.items()}), end="")
    for name, by_policy in summaries.items():
        print("\n" + format_policy_table(name, by_policy), end="")
    print(
        "policy tables: medians over the episodes; time / limit = time_to_goal / minimum-time lower bound "
        "(limits.csv); '-' = not defined"
    )
    for out in dirs:
        files = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir())
        print(f"wrote {out}: {', '.join(files)}")


def run_baseline_command(args: argparse.Namespace) -> int:

    env_ids = env_ids_of(args)
    episodes = None if args.episodes is None else int_option("--episodes", args.episodes, 1)
    per_env = {e: get_task(e).baseline_episodes if episodes is None else episodes for e in env_ids}
    seed = int_option("--seed", args.seed, 0)
    env_kwargs = env_kwargs_of(args, env_ids)
    gains = parse_json_object(args.gains, "--gains") if args.gains is not None else None
    if len(env_ids) > 1 and gains:
        raise UsageError("--gains: gains apply to one env; give one --env instead of 'all'")
    horizon = horizon_option(args.horizon)
    dirs = _baseline_dirs(env_ids, args.out)
    check_baseline_setup(env_ids, dirs, env_kwargs, gains, horizon)
    for out in dirs:
        lock_out_dir(args, str(out))
    bar = progress_bar(
        sum(
            per_env[e] * len([p for p in reference_policies(e, env_kwargs) if p != "oracle"]) for e in env_ids
        )
    )
    summaries = {}
    try:
        for env_id, out in zip(env_ids, dirs):
            if bar is not None:
                bar.set_description(short_name(env_id))
            summaries[short_name(env_id)] = run_baselines(
                env_id,
                out,
                per_env[env_id],
                seed=seed,
                env_kwargs=env_kwargs,
                gains=gains,
                horizon=horizon,
                progress=(lambda _r: bar.update(1)) if bar is not None else None,
            )
    finally:
        if bar is not None:
            bar.close()
    _print_baselines(summaries, dirs)
    return 0


# ---------------------------------------------------------------------- figures
def add_figures_parser(sub: Any) -> None:
    p = sub.add_parser(
        "figures",
        help="draw the paper's simulation figures, exact settling time vs bound, and a control-period sweep (PNG)",
        description=(
            "Reproduce the figures of the paper's Simulations section (unclipped law beside the clipped env loop) and "
            "fig. BF Scene, plus one figure per env of exact settling time against the theoretical bound and a "
            "control-period (dt) sweep. "
            "Needs matplotlib (extra 'plot')."
        ),
    )
    p.add_argument(
        "--out",
        default="baselines/figures",
        metavar="DIR",
        help="output directory (default baselines/figures)",
    )
    p.add_argument(
        "--episodes",
        default="64",
        metavar="N",
        help="initial states per env for the bound and sweep figures (default 64)",
    )
    p.add_argument("--seed", default="0", metavar="S", help="seed of the sampled initial states (default 0)")
    p.add_argument(
        "--only",
        default="all",
        choices=["all", "paper", "bounds", "sweep"],
        help="draw only one group of figures (default all)",
    )
    p.set_defaults(func=run_figures_command)


def run_figures_command(args: argparse.Namespace) -> int:
    episodes = int_option("--episodes", args.episodes, 1)
    seed = int_option("--seed", args.seed, 0)
    check_out_dir(args.out)
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        raise UsageError('matplotlib is not installed, run `pip install "fts_gym[plot]"`')
    lock_out_dir(args, args.out)
    paths = plots.make_figures(args.out, which=args.only, n_episodes=episodes, seed=seed)
    for path in paths:
        print(f"wrote {path}")
    return 0
