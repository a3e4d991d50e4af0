"""The ``fts-gym`` command line.

Each subcommand has one ``_add_<name>`` function that declares its arguments
and one ``_run_<name>`` function that calls the library; no logic lives here.
Errors a user can cause (bad ids, malformed JSON, bad values, an output path
that cannot be written) are checked before any work starts and end with exit
code 2 and one line on stderr, never a traceback. Only :class:`UsageError` is
turned into that line: each ``_run_<name>`` converts the library's validation
errors of its own checking step (``prepare``, ``plan_comparison``, building the
env) into it, so a ``ValueError`` raised later, inside the work, is a bug and
keeps its traceback. Ctrl-C prints one line and exits 130.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from typing import Any


class UsageError(Exception):
    """A user error: reported as one line, exit code 2."""


def parse_json_object(text: str, what: str) -> dict[str, Any]:
    """Parse ``text`` as a JSON object for option ``what``, or raise :class:`UsageError`."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"{what} is not valid JSON ({exc.msg} at position {exc.pos}): {text!r}") from None
    if not isinstance(value, dict):
        raise UsageError(f"{what} must be a JSON object like '{{\"dt\": 0.02}}', got {text!r}")
    return value


def check_env_id(env_id: str) -> str:
    """Return ``env_id`` if it is a registered fts_gym id, else raise :class:`UsageError`."""
    from fts_gym import ENV_IDS

    if env_id not in ENV_IDS:
        raise UsageError(f"unknown env id {env_id!r}; choose one of: {', '.join(ENV_IDS)}")
    return env_id


def user_errors(what: str = "") -> Any:
    """Context manager: a ``ValueError``/``TypeError`` inside becomes a :class:`UsageError` (prefixed ``what``)."""
    import contextlib

    @contextlib.contextmanager
    def convert() -> Any:
        try:
            yield
        except (ValueError, TypeError) as exc:
            raise UsageError(f"{what}{exc}") from None

    return convert()


def check_out_dir(path: str, option: str = "--out") -> None:
    """:class:`UsageError` unless ``path`` is or can become a writable directory (nothing is created)."""
    from fts_gym._io import check_writable_dir

    with user_errors():
        check_writable_dir(path, option)


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


# ---------------------------------------------------------------------- envs
def _add_envs(sub: Any) -> None:
    p = sub.add_parser(
        "envs",
        help="list the registered environment ids",
        description="List the registered fts_gym environment ids, one per line.",
    )
    p.set_defaults(func=_run_envs)


def _run_envs(args: argparse.Namespace) -> int:
    from fts_gym import ENV_IDS

    for env_id in ENV_IDS:
        print(env_id)
    return 0


# ---------------------------------------------------------------------- rollout
def _add_rollout(sub: Any) -> None:
    p = sub.add_parser(
        "rollout",
        help="short random-policy rollout of each env (smoke test)",
        description="Roll out a uniformly random policy for one episode on each env and print a line per env.",
    )
    p.add_argument(
        "--seed", default="0", metavar="S", help="seed of the env reset and the action space (>= 0)"
    )
    p.add_argument("--steps", type=positive_int, default=100, help="maximum steps per env")
    p.set_defaults(func=_run_rollout)


def _run_rollout(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from fts_gym import ENV_IDS

    seed = _int_option("--seed", args.seed, 0)
    for env_id in ENV_IDS:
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
def _add_baseline(sub: Any) -> None:
    p = sub.add_parser(
        "baseline",
        help="evaluate the paper's expert controller on an env (or all) and write episodes.csv + summary.json",
        description=(
            "Run the analytic expert (fts_gym.make_expert) for N seeded episodes, print a table of the metrics "
            "(median [95% bootstrap CI]) and write episodes.csv and summary.json. Episode i is reset with seed S+i, "
            "so any policy evaluated with the same seed sees the same initial states."
        ),
    )
    p.add_argument(
        "env_id",
        nargs="?",
        default="all",
        help="registered id (or its short name, e.g. LinearSystem-v0), or 'all' (default)",
    )
    p.add_argument("--episodes", default="100", metavar="N", help="episodes per env (default 100)")
    p.add_argument("--seed", default="0", metavar="S", help="seed of episode 0 (default 0)")
    p.add_argument(
        "--env-kwargs",
        default=None,
        metavar="JSON",
        help="env constructor arguments, e.g. '{\"dt\": 0.02}' (single env only)",
    )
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
    p.set_defaults(func=_run_baseline)


def _int_option(name: str, text: str, minimum: int | None) -> int:
    try:
        value = int(text)
    except ValueError:
        raise UsageError(f"{name} expects a whole number, got {text!r}") from None
    if minimum is not None and value < minimum:
        raise UsageError(f"{name} must be >= {minimum}, got {value}")
    return value


def _resolve_env_ids(text: str) -> list[str]:
    from fts_gym import ENV_IDS

    if text == "all":
        return list(ENV_IDS)
    if text not in ENV_IDS and f"fts_gym/{text}" in ENV_IDS:
        text = f"fts_gym/{text}"
    return [check_env_id(text)]


#: Longest episode ``--horizon`` accepts: one day of simulated time.
MAX_HORIZON = 86_400.0


def _horizon_option(text: str | None) -> float | None:
    """``--horizon`` in seconds: a finite number > 0 and at most :data:`MAX_HORIZON` (``dt`` is checked per env)."""
    import math

    if text is None:
        return None
    try:
        horizon = float(text)
    except ValueError:
        raise UsageError(f"--horizon expects a number of seconds, got {text!r}") from None
    if not (math.isfinite(horizon) and horizon > 0):
        raise UsageError(f"--horizon must be > 0, got {text!r}")
    if horizon > MAX_HORIZON:
        raise UsageError(f"--horizon must be at most one day ({MAX_HORIZON:g} s), got {text!r}")
    return horizon


def _check_baseline_setup(
    env_ids: list[str],
    dirs: list[Any],
    env_kwargs: dict[str, Any] | None,
    gains: dict[str, Any] | None,
    horizon: float | None,
) -> None:
    """Before any episode: the output directories, the env kwargs and gains (by building each env and expert once), ``horizon >= dt``."""
    from fts_gym.evaluation import make_expert_env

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


def _run_baseline(args: argparse.Namespace) -> int:
    from pathlib import Path

    from fts_gym.evaluation import format_table, run_baseline, short_name

    env_ids = _resolve_env_ids(args.env_id)
    episodes = _int_option("--episodes", args.episodes, 1)
    seed = _int_option("--seed", args.seed, 0)
    env_kwargs = parse_json_object(args.env_kwargs, "--env-kwargs") if args.env_kwargs is not None else None
    gains = parse_json_object(args.gains, "--gains") if args.gains is not None else None
    if len(env_ids) > 1 and (env_kwargs or gains):
        raise UsageError("--env-kwargs and --gains apply to one env; give an ENV_ID instead of 'all'")
    horizon = _horizon_option(args.horizon)
    if len(env_ids) == 1:
        dirs = [Path(args.out) if args.out else Path("baselines/results") / short_name(env_ids[0])]
    else:
        root = Path(args.out or "baselines/results")
        dirs = [root / short_name(e) for e in env_ids]
    _check_baseline_setup(env_ids, dirs, env_kwargs, gains, horizon)
    bar = _progress_bar(len(env_ids) * episodes)
    summaries = {}
    try:
        for env_id, out in zip(env_ids, dirs):
            if bar is not None:
                bar.set_description(short_name(env_id))
            _, summary = run_baseline(
                env_id,
                out,
                episodes,
                seed=seed,
                env_kwargs=env_kwargs,
                gains=gains,
                horizon=horizon,
                progress=(lambda _r: bar.update(1)) if bar is not None else None,
            )
            summaries[short_name(env_id)] = summary
    finally:
        if bar is not None:
            bar.close()
    print(format_table(summaries), end="")
    for out in dirs:
        print(f"wrote {out / 'episodes.csv'} and {out / 'summary.json'}")
    return 0


def _progress_bar(total: int) -> Any:
    """A tqdm bar on stderr when it is a terminal, or for long runs (>= 1000 episodes); None without tqdm."""
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    tty = sys.stderr.isatty()
    if not tty and total < 1000:
        return None
    return tqdm(total=total, unit="ep", file=sys.stderr, mininterval=0.2 if tty else 10.0, leave=False)


# ---------------------------------------------------------------------- figures
def _add_figures(sub: Any) -> None:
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
    p.set_defaults(func=_run_figures)


def _run_figures(args: argparse.Namespace) -> int:
    episodes = _int_option("--episodes", args.episodes, 1)
    seed = _int_option("--seed", args.seed, 0)
    check_out_dir(args.out)
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        raise UsageError('matplotlib is not installed, run `pip install "fts_gym[plot]"`')
    from fts_gym import plots

    paths = plots.make_figures(args.out, which=args.only, n_episodes=episodes, seed=seed)
    for path in paths:
        print(f"wrote {path}")
    return 0


# ---------------------------------------------------------------------- train
def _add_train(sub: Any) -> None:
    p = sub.add_parser(
        "train",
        help="train PPO, SAC or PPO-Lagrangian on an env (checkpoints, VecNormalize statistics, --resume after a crash)",
        description=(
            "Train stable-baselines3 PPO (or --algo sac / ppo_lagrangian) on ENV_ID with the hyperparameters of "
            "train/hyperparams/<algo>.yml (rl-zoo3 format). "
            "The run goes to OUT/<env>/seed_<S> (other learners: OUT/<env>/<learner>/seed_<S>): model.zip beside vecnormalize.npz (plain arrays), periodic checkpoints, "
            "the learning curve. Every file is written atomically; --resume continues from the newest complete "
            "checkpoint after a kill, bit for bit as the uninterrupted run. SB3 .zip models contain pickled objects: "
            "resume or load only runs you trust. Needs the 'train' extra."
        ),
    )
    p.add_argument("env_id", help="registered id (or its short name, e.g. LinearSystem-v0)")
    p.add_argument(
        "--algo",
        default="ppo",
        help="algorithm: ppo, sac or ppo_lagrangian (hyperparameters from train/hyperparams/<algo>.yml)",
    )
    p.add_argument(
        "--safety-filter",
        action="store_true",
        help="train behind the safety filter (ObstacleReaching only); the run goes to OUT/<env>/<algo>+filter/seed_<S>",
    )
    p.add_argument(
        "--timesteps",
        default=None,
        metavar="N",
        help="total env steps (default: n_timesteps of the yml), rounded up to whole rollouts",
    )
    p.add_argument("--seed", default="0", metavar="S", help="seed of PPO and the training envs (default 0)")
    p.add_argument(
        "--out",
        default="train/models",
        metavar="DIR",
        help="parent directory of the run (default train/models)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run from its newest complete checkpoint",
    )
    p.add_argument("--quick", action="store_true", help="small budget (60k steps) for smoke tests")
    p.add_argument(
        "--hyperparams",
        default=None,
        metavar="YML",
        help="rl-zoo3 hyperparameter file, or a folder of <algo>.yml files (default train/hyperparams/<algo>.yml)",
    )
    p.add_argument(
        "--checkpoint-every",
        default=None,
        metavar="N",
        help="env steps between checkpoints (default: about 10 per run)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--vector",
        action="store_true",
        help="train on the native NumPy vector env (fts_gym.sb3 adapter) instead of make_vec_env",
    )
    p.set_defaults(func=_run_train)


def _run_train(args: argparse.Namespace) -> int:
    (env_id,) = _resolve_env_ids(args.env_id)
    from fts_gym.training.algorithms import ALGOS

    if args.algo not in ALGOS:
        raise UsageError(f"unknown --algo {args.algo!r}; choose one of: {', '.join(ALGOS)}")
    timesteps = None if args.timesteps is None else _int_option("--timesteps", args.timesteps, 1)
    seed = _int_option("--seed", args.seed, 0)
    every = (
        None if args.checkpoint_every is None else _int_option("--checkpoint-every", args.checkpoint_every, 1)
    )
    import torch

    from fts_gym.training.session import start_or_resume
    from fts_gym.training.train import prepare, stderr_log, train_planned

    torch.set_num_threads(1)
    with (
        user_errors()
    ):  # the checking steps: arguments, run directory, hyperparameters, building env and model
        plan = prepare(
            env_id,
            algo=args.algo,
            timesteps=timesteps,
            seed=seed,
            out=args.out,
            resume=args.resume,
            quick=args.quick,
            hyperparams_path=args.hyperparams,
            checkpoint_every=every,
            vector=args.vector,
            progress_bar=not args.no_progress and sys.stderr.isatty(),
            safety_filter=args.safety_filter,
        )
        session = None if plan.already_done else start_or_resume(plan, stderr_log)
    result = train_planned(plan, stderr_log, session)
    stats = (
        f" (VecNormalize: {result.vecnormalize_path})"
        if result.vecnormalize_path.is_file()
        else " (no normalization)"
    )
    print(f"{env_id} seed {seed}: {result.num_timesteps} steps; model {result.model_path}{stats}")
    return 0


# ---------------------------------------------------------------------- compare
def _compare_command(args: argparse.Namespace) -> str:
    """The ``fts-gym compare`` command line that reproduces ``args`` (recorded in comparison.md)."""
    parts = ["fts-gym compare"]
    if args.envs != ["all"]:
        parts.append("--envs " + " ".join(args.envs))
    for flag in (
        "algos",
        "seeds",
        "episodes",
        "timesteps",
        "jobs",
        "backend",
        "address",
        "out",
        "models",
        "hyperparams",
    ):
        value = getattr(args, flag)
        defaults = (
            ("runs/quick/results", "runs/quick/models") if args.quick else ("train/results", "train/models")
        )
        if (
            value is not None
            and not (flag == "jobs" and value == "1")
            and not (flag == "backend" and value == "local")
            and not (flag == "algos" and value == "ppo")
            and not (flag in ("out", "models") and value in defaults)
        ):
            parts.append(f"--{flag} {value}")
    if args.safety_filter:
        parts.append("--safety-filter")
    if args.quick:
        parts.append("--quick")
    return " ".join(parts)


def _add_compare(sub: Any) -> None:
    p = sub.add_parser(
        "compare",
        help="train learners (PPO, SAC, ...) over several seeds and compare them with the expert on the same initial states",
        description=(
            "For each env: train (or reuse) every --algos learner for each seed, evaluate the expert and every learner seed on the same seeded "
            "initial states, and write comparison.csv, comparison.json, comparison.md and plots into OUT. "
            "Jobs run in parallel over --jobs local processes, or as Ray tasks with --backend ray. An interrupted comparison (Ctrl-C, a kill) is resumed "
            "by running the same command again: finished runs are reused, interrupted ones resume from their newest "
            "checkpoint, and comparison.json says which. SB3 .zip models in --models contain pickled objects: "
            "use only model folders you trust. Needs the 'train' and 'plot' extras."
        ),
    )
    p.add_argument(
        "--envs", nargs="+", default=["all"], metavar="ENV_ID", help="env ids or short names (default all)"
    )
    p.add_argument(
        "--algos",
        default="ppo",
        metavar="LIST",
        help="comma-separated learners: ppo, sac, ppo_lagrangian, each optionally +filter, e.g. ppo,sac,ppo+filter "
        "(default ppo; +filter learners run on ObstacleReaching only)",
    )
    p.add_argument(
        "--safety-filter",
        action="store_true",
        help="add each learner's +filter variant, and the expert behind the filter (ObstacleReaching only)",
    )
    p.add_argument(
        "--seeds",
        default=None,
        metavar="LIST",
        help="comma-separated training seeds of every learner (default 0,1,2,3,4; 0,1 with --quick)",
    )
    p.add_argument(
        "--episodes",
        default=None,
        metavar="N",
        help="evaluation episodes per policy (default 100; 10 with --quick)",
    )
    p.add_argument(
        "--timesteps",
        default=None,
        metavar="N",
        help="training steps per run (default: each env's n_timesteps)",
    )
    p.add_argument("--jobs", default="1", metavar="J", help="parallel worker processes (default 1)")
    _add_backend_options(p)
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="results directory (default train/results; runs/quick/results with --quick, so a smoke run never overwrites the committed results)",
    )
    p.add_argument(
        "--models",
        default=None,
        metavar="DIR",
        help="trained runs, reused when budget and hyperparameters match (default train/models; runs/quick/models with --quick)",
    )
    p.add_argument(
        "--quick", action="store_true", help="small budget (60k steps, 2 seeds, 10 episodes) for smoke tests"
    )
    p.add_argument(
        "--hyperparams",
        default=None,
        metavar="YML",
        help="rl-zoo3 hyperparameter file, or a folder of <algo>.yml files (default train/hyperparams/<algo>.yml)",
    )
    p.set_defaults(func=_run_compare)


def _add_backend_options(p: argparse.ArgumentParser) -> None:
    """``--backend`` and ``--address`` of every command that runs many jobs (see :func:`_runner_options`)."""
    from fts_gym.training.jobs import BACKENDS

    p.add_argument(
        "--backend",
        default="local",
        choices=BACKENDS,
        help="job runner: 'local' (--jobs local processes, default) or 'ray' (Ray tasks on a local Ray instance "
        "or the cluster at --address; needs the 'distributed' extra and output folders every node sees)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="Ray cluster address with --backend ray ('auto': the cluster 'ray start' runs on this node; "
        "default: start a local Ray instance)",
    )


def _runner_options(args: argparse.Namespace, jobs: int) -> dict[str, Any]:
    """``backend`` and ``address`` from ``args``, checked with ``jobs`` (exit 2 with one line when they clash)."""
    from fts_gym.training.jobs import check_backend

    options = dict(backend=args.backend, address=args.address)
    with user_errors():
        check_backend(jobs, **options)
    return options


def _run_compare(args: argparse.Namespace) -> int:
    envs: list[str] = []
    for text in args.envs:
        for name in text.split(","):
            if name:
                envs += [e for e in _resolve_env_ids(name) if e not in envs]
    seeds = None
    if args.seeds is not None:
        seeds = [_int_option("--seeds", s.strip(), 0) for s in args.seeds.split(",") if s.strip()]
        if not seeds:
            raise UsageError(f"--seeds expects a comma-separated list like 0,1,2, got {args.seeds!r}")
    episodes = None if args.episodes is None else _int_option("--episodes", args.episodes, 1)
    timesteps = None if args.timesteps is None else _int_option("--timesteps", args.timesteps, 1)
    jobs = _int_option("--jobs", args.jobs, 1)
    runner_options = _runner_options(args, jobs)
    if args.out is None:
        args.out = "runs/quick/results" if args.quick else "train/results"
    if args.models is None:
        args.models = "runs/quick/models" if args.quick else "train/models"
    from pathlib import Path

    from fts_gym.training.compare import plan_comparison, run_comparison
    from fts_gym.training.train import stderr_log

    with user_errors():
        plan = plan_comparison(
            envs,
            seeds=seeds,
            episodes=episodes,
            timesteps=timesteps,
            jobs=jobs,
            out=args.out,
            models=args.models,
            quick=args.quick,
            hyperparams_path=args.hyperparams,
            command=_compare_command(args),
            algos=[a.strip() for a in args.algos.split(",") if a.strip()],
            safety_filter=args.safety_filter,
        )
    plan.backend, plan.address = runner_options["backend"], runner_options["address"]
    result = run_comparison(plan, log=stderr_log)
    for env_id, per_policy in result["summaries"].items():
        cells = []
        for name in ("expert", "expert+filter", *plan.learners):
            if name in per_policy:
                s = per_policy[name]
                cells.append(
                    f"{name} success {100 * s['success_rate']:.0f}% time to goal {s['metrics']['time_to_goal']['median']:.3g} s"
                )
        print(f"{env_id:32s} " + "; ".join(cells))
    print(f"wrote {Path(args.out) / 'comparison.md'} ({result['wall_time'] / 60:.1f} min)")
    return 0


# ---------------------------------------------------------------------- bench
def _add_bench(sub: Any) -> None:
    from fts_gym.bench import BenchArgs

    defaults = BenchArgs()
    p = sub.add_parser(
        "bench",
        help="throughput benchmark: ratios against Pendulum-v1, CartPoleVectorEnv, SyncVectorEnv and make_vec_env",
        description="Measure env, vector-env, expert and PPO throughput against references in the same run "
        "(interleaved rounds, median ratio); print a table and write it as JSON.",
    )
    p.add_argument(
        "--groups",
        default=",".join(defaults.groups),
        help="comma-separated subset of single,vector,expert,limits,ppo",
    )
    p.add_argument("--envs", default=",".join(defaults.envs), help="comma-separated env ids")
    p.add_argument(
        "--sizes", default=",".join(map(str, defaults.sizes)), help="comma-separated vector sizes N"
    )
    p.add_argument(
        "--rounds", type=positive_int, default=defaults.rounds, help="interleaved rounds per comparison"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="3 rounds, fewer steps, N up to 1024 (a smoke run, not for reporting)",
    )
    p.add_argument("--out", default="bench.json", help="JSON file to write")
    p.set_defaults(func=_run_bench)


def _run_bench(args: argparse.Namespace) -> int:
    from fts_gym._io import atomic_write_text
    from fts_gym.bench import BenchArgs, run_bench

    groups = tuple(g for g in args.groups.split(",") if g)
    unknown = set(groups) - {"single", "vector", "expert", "limits", "ppo"}
    if unknown:
        raise UsageError(
            f"unknown --groups {sorted(unknown)}; choose from single, vector, expert, limits, ppo"
        )
    envs = tuple(check_env_id(e) for e in args.envs.split(",") if e)
    try:
        sizes = tuple(int(v) for v in args.sizes.split(",") if v)
    except ValueError:
        raise UsageError(f"--sizes must be comma-separated integers, got {args.sizes!r}") from None
    if not sizes or min(sizes) < 1:
        raise UsageError(f"--sizes must be integers >= 1, got {args.sizes!r}")
    from fts_gym._io import check_writable_file

    with user_errors():
        check_writable_file(args.out, "--out")
    bench_args = BenchArgs(groups=groups, envs=envs, sizes=sizes, rounds=args.rounds)
    if args.quick:
        bench_args = BenchArgs(
            groups=groups,
            envs=envs,
            sizes=tuple(n for n in sizes if n <= 1024) or (64,),
            sync_sizes=(64,),
            rounds=3,
            single_steps=2000,
            vector_steps=100,
            expert_batch=1024,
            ppo_envs=4,
            ppo_timesteps=512,
        )
    report = run_bench(bench_args, log=lambda m: print(m, file=sys.stderr))
    print(report.table())
    atomic_write_text(args.out, report.to_json())
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------- tune-expert
def _add_tune_expert(sub: Any) -> None:
    import dataclasses

    from fts_gym.tuning import TuneExpertArgs

    p = sub.add_parser(
        "tune-expert",
        help="search the theorem's admissible gains for the fastest safe expert (Optuna, resumable SQLite study)",
        description=(
            "Tune an expert's gains within the ranges its theorem admits for the smallest median time to goal "
            "under the env's input bounds, with no unsettled episode and no safety violation allowed, on tuning "
            "seeds disjoint from the comparison's. The study is stored in SQLite and a rerun resumes it. "
            "Needs Optuna (extra 'tune')."
        ),
    )
    p.add_argument("env_id", metavar="ENV_ID", help="a registered fts_gym env id")
    for f in dataclasses.fields(TuneExpertArgs):
        p.add_argument(
            "--" + f.name.replace("_", "-"),
            dest=f.name,
            default=str(f.default),
            metavar=f.name.split("_")[-1].upper(),
            help=f"{f.metadata['help']} (default {f.default!r})",
        )
    p.set_defaults(func=_run_tune_expert)


def _run_tune_expert(args: argparse.Namespace) -> int:
    import dataclasses
    import importlib.util

    from fts_gym.tuning import TuneExpertArgs, tune_expert_main

    env_id = check_env_id(args.env_id)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(TuneExpertArgs):
        text = getattr(args, f.name)
        option = "--" + f.name.replace("_", "-")
        values[f.name] = _int_option(option, text, 0) if f.type in (int, "int") else text
    tune_args = TuneExpertArgs(**values)
    if tune_args.output:
        with user_errors():
            from fts_gym._io import check_writable_file

            check_writable_file(tune_args.output, "--output")
    if importlib.util.find_spec("optuna") is None:
        raise UsageError('Optuna is not installed, run `pip install "fts_gym[tune]"`')
    with user_errors():
        record = tune_expert_main(env_id, tune_args)
    print(json.dumps({k: v for k, v in record.items() if k != "trials"}, indent=2, default=str))
    return 0


COMMANDS: list[Callable[[Any], None]] = [
    _add_envs,
    _add_rollout,
    _add_baseline,
    _add_figures,
    _add_train,
    _add_compare,
    _add_bench,
    _add_tune_expert,
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``fts-gym`` with every subcommand."""
    from fts_gym import __version__

    parser = argparse.ArgumentParser(
        prog="fts-gym",
        description="Finite-time control benchmarks (Garg & Panagou) as Gymnasium environments, with analytic experts and PPO.",
    )
    parser.add_argument("--version", action="version", version=f"fts_gym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``fts-gym`` and ``python -m fts_gym``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"fts-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C while exiting changes nothing
        hint = (
            " (finished checkpoints kept; run the same command again to resume)"
            if args.command
            in (
                "train",
                "compare",
            )
            else ""
        )
        print(f"fts-gym {args.command}: interrupted{hint}", file=sys.stderr, flush=True)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
