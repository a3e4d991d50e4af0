"""Expert versus PPO on the same seeded initial states: ``fts-gym compare``.

For every env and training seed, a job trains PPO (or reuses a finished run
with the same hyperparameters and budget, or resumes an interrupted one) and
evaluates it deterministically through :class:`~fts_gym.training.predictor.NormalizedPredictor`;
another job evaluates the expert. Every policy is evaluated with
:func:`fts_gym.evaluation.evaluate` and the same ``eval_seed``, so episode ``i``
of every policy starts from the same initial state (reset seed ``eval_seed + i``)
and the metrics are those of :mod:`fts_gym.evaluation`, one definition for all.

Outputs in ``out``: ``comparison.csv`` (one row per env x policy x episode),
``comparison.json`` (summaries), ``comparison.md`` (a table per env, expert and
PPO side by side), ``time_to_goal.png`` and ``learning_curves.png``.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym._io import (
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    check_writable_dir,
    remove_stale_tmp,
)
from fts_gym.training.jobs import make_runner
from fts_gym.training.rundir import final_model, newest_checkpoint, round_to_rollouts, run_dir_for
from fts_gym.training.train import QUICK_TIMESTEPS, train

#: Seed of episode 0 of every evaluation (far from the training seeds' env seeds).
EVAL_SEED = 1_000_000
DEFAULT_SEEDS = (0, 1, 2, 3, 4)
DEFAULT_EPISODES = 100
QUICK_SEEDS = (0, 1)
QUICK_EPISODES = 10
#: Extra columns of comparison.csv before evaluation's CSV_COLUMNS.
ID_COLUMNS = ("env_id", "policy", "kind", "train_seed", "train_timesteps")


@dataclass
class PolicyRun:
    """Evaluated episodes of one policy on one env (and, for PPO, its training record)."""

    env_id: str
    policy: str
    kind: str
    episodes: list[Any]
    train_seed: int | None = None
    train_timesteps: int | None = None
    curve: list[dict[str, float]] = field(default_factory=list)
    train_wall_time: float | None = None
    run_dir: str | None = None
    #: Steps of the checkpoint this session resumed from (``None``: trained from scratch or reused).
    resumed_from: int | None = None
    #: The finished run was found on disk and only evaluated.
    reused: bool = False


# ---------------------------------------------------------------------- jobs (top-level: picklable)
def models_dir_for(models: str | os.PathLike[str], env_id: str, raw: dict[str, Any], total: int) -> Path:
    """Where compare keeps the runs of one env: keyed by budget and a hash of the hyperparameters.

    A finished run is reused only when it was trained with exactly these
    hyperparameters and this budget.
    """
    digest = hashlib.sha256(json.dumps(raw, sort_keys=True, default=str).encode()).hexdigest()[:8]
    return Path(models) / f"{total}steps-{digest}"


def _train_arguments(spec: dict[str, Any]) -> dict[str, Any]:
    """``train`` arguments of a job: resume when the run has a checkpoint, else (re)start it."""
    run_dir = run_dir_for(spec["models_out"], spec["env_id"], spec["seed"])
    return dict(
        timesteps=spec["total"],
        seed=spec["seed"],
        out=spec["models_out"],
        resume=newest_checkpoint(run_dir) is not None,
        hyperparams_path=spec.get("hyperparams_path"),
        progress_bar=False,
    )


def train_and_evaluate_job(spec: dict[str, Any]) -> PolicyRun:
    """Train (or reuse / resume / restart) one PPO seed, then evaluate it on the paired episodes."""
    import torch

    from fts_gym.evaluation import evaluate
    from fts_gym.training.predictor import load_predictor

    torch.set_num_threads(1)
    env_id, seed = spec["env_id"], spec["seed"]
    run_dir = run_dir_for(spec["models_out"], env_id, seed)
    done = final_model(run_dir)
    if done is not None and done.num_timesteps >= spec["total"]:
        curve = list(done.state.get("curve", []))
        wall, steps, resumed_from = float(done.state.get("wall_time", math.nan)), done.num_timesteps, None
    else:
        result = train(env_id, **_train_arguments(spec))
        curve, wall, steps, resumed_from = (
            result.curve,
            result.wall_time,
            result.num_timesteps,
            result.resumed_from,
        )
    predictor = load_predictor(run_dir, name=f"ppo_seed{seed}")
    episodes = evaluate(predictor, env_id, spec["episodes"], seed=spec["eval_seed"])
    run = PolicyRun(env_id, f"ppo_seed{seed}", "ppo", episodes, seed, steps, curve, wall, str(run_dir))
    run.resumed_from, run.reused = resumed_from, done is not None and resumed_from is None
    return run


def expert_job(spec: dict[str, Any]) -> PolicyRun:
    """Evaluate the expert of one env on the paired episodes."""
    from fts_gym.evaluation import evaluate_expert

    episodes = evaluate_expert(spec["env_id"], spec["episodes"], seed=spec["eval_seed"])
    return PolicyRun(spec["env_id"], "expert", "expert", episodes)


# ---------------------------------------------------------------------- compare: plan, run, write
@dataclass
class ComparePlan:
    """A checked comparison: its jobs and where the results go (see :func:`plan_comparison`)."""

    envs: list[str]
    seeds: list[int]
    episodes: int
    eval_seed: int
    jobs: int
    out: Path
    specs: list[dict[str, Any]]
    command: str | None = None


def _check_counts(seeds: list[int], episodes: Any, timesteps: Any, jobs: Any) -> None:
    if not seeds:
        raise ValueError("seeds must name at least one training seed")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    for name, value in (("episodes", episodes), ("timesteps", timesteps), ("jobs", jobs)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def _ppo_specs(
    env_id: str,
    seeds: list[int],
    common: dict[str, Any],
    timesteps: int | None,
    quick: bool,
    models: str | os.PathLike[str],
) -> list[dict[str, Any]]:
    """One job per seed; each is checked by :func:`~fts_gym.training.train.prepare` (which writes nothing)."""
    from fts_gym.training.hyperparams import interpret, raw_hyperparams
    from fts_gym.training.train import prepare

    raw = raw_hyperparams(env_id, common["hyperparams_path"])
    hp = interpret(raw, where=f"hyperparameters of {env_id}")
    requested = timesteps if timesteps is not None else (QUICK_TIMESTEPS if quick else hp.n_timesteps)
    total = round_to_rollouts(requested, hp.rollout_size)
    models_out = str(models_dir_for(models, env_id, raw, total))
    specs = [dict(common, env_id=env_id, seed=seed, total=total, models_out=models_out) for seed in seeds]
    for spec in specs:
        prepare(env_id, **{k: v for k, v in _train_arguments(spec).items() if k != "progress_bar"})
    return specs


def plan_comparison(
    envs: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    episodes: int | None = None,
    timesteps: int | None = None,
    jobs: int = 1,
    out: str | os.PathLike[str] = "train/results",
    models: str | os.PathLike[str] = "train/models",
    quick: bool = False,
    eval_seed: int = EVAL_SEED,
    hyperparams_path: str | os.PathLike[str] | None = None,
    command: str | None = None,
) -> ComparePlan:
    """Check every argument, output directory, hyperparameter file and run directory; write nothing.

    The parameters are those of :func:`compare`.

    Raises
    ------
    ValueError
        Any of them is wrong (the message names it).
    """
    from fts_gym import ENV_IDS

    envs = list(envs or ENV_IDS)
    for env_id in envs:
        if env_id not in ENV_IDS:
            raise ValueError(f"unknown env id {env_id!r}; choose one of: {', '.join(ENV_IDS)}")
    seeds = list(seeds if seeds is not None else (QUICK_SEEDS if quick else DEFAULT_SEEDS))
    episodes = episodes if episodes is not None else (QUICK_EPISODES if quick else DEFAULT_EPISODES)
    _check_counts(seeds, episodes, timesteps, jobs)
    check_writable_dir(out, "results directory")
    check_writable_dir(models, "models directory")
    common = dict(
        episodes=episodes,
        eval_seed=eval_seed,
        hyperparams_path=None if hyperparams_path is None else str(hyperparams_path),
    )
    specs = [spec for env_id in envs for spec in _ppo_specs(env_id, seeds, common, timesteps, quick, models)]
    # Longest jobs first so the pool stays busy; the cheap expert jobs fill the gaps at the end.
    specs.sort(key=lambda s: -s["total"])
    return ComparePlan(envs, seeds, episodes, eval_seed, jobs, Path(out), specs, command)


def _job_label(run: PolicyRun, label: str) -> str:
    if run.reused:
        return f"{label} (reused)"
    if run.resumed_from is not None:
        return f"{label} (resumed from {run.resumed_from} steps)"
    return label


def run_jobs(plan: ComparePlan, log: Callable[[str], None] | None = None) -> list[PolicyRun]:
    """Run every PPO and expert job of ``plan``; runs come back in table order.

    A ``KeyboardInterrupt`` (or a failing job) stops the runner at once
    (:meth:`~fts_gym.training.jobs.JobRunner.shutdown` with ``wait=False``);
    finished checkpoints stay on disk and the next call resumes from them.
    """
    say = log or (lambda message: None)
    started = time.perf_counter()
    runs: list[PolicyRun] = []
    with make_runner(plan.jobs) as runner:
        futures = {
            runner.submit(train_and_evaluate_job, spec): f"{spec['env_id']} ppo seed {spec['seed']}"
            for spec in plan.specs
        }
        for env_id in plan.envs:
            spec = dict(env_id=env_id, episodes=plan.episodes, eval_seed=plan.eval_seed)
            futures[runner.submit(expert_job, spec)] = f"{env_id} expert"
        for i, future in enumerate(runner.as_completed(futures), 1):
            run = future.result()
            runs.append(run)
            rate = float(np.mean([ep.success for ep in run.episodes]))
            say(
                f"[{i}/{len(futures)}] {_job_label(run, futures[future])}: success {100 * rate:.0f}% "
                f"({time.perf_counter() - started:.0f} s)"
            )
    order = {env_id: i for i, env_id in enumerate(plan.envs)}
    runs.sort(
        key=lambda r: (order[r.env_id], r.kind != "expert", -1 if r.train_seed is None else r.train_seed)
    )
    return runs


def run_comparison(plan: ComparePlan, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the jobs of a checked plan and write the result files (see :func:`compare`)."""
    started = time.perf_counter()
    runs = run_jobs(plan, log)
    return write_results(
        runs,
        plan.out,
        wall_time=time.perf_counter() - started,
        seeds=plan.seeds,
        episodes=plan.episodes,
        eval_seed=plan.eval_seed,
        command=plan.command,
        log=log,
    )


def compare(
    envs: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    episodes: int | None = None,
    timesteps: int | None = None,
    jobs: int = 1,
    out: str | os.PathLike[str] = "train/results",
    models: str | os.PathLike[str] = "train/models",
    quick: bool = False,
    eval_seed: int = EVAL_SEED,
    hyperparams_path: str | os.PathLike[str] | None = None,
    command: str | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the expert-versus-PPO comparison and write its files into ``out``.

    Parameters
    ----------
    envs : sequence of str, optional
        Env ids (default all of ``fts_gym.ENV_IDS``).
    seeds : sequence of int, optional
        PPO training seeds (default 0-4; 0-1 with ``quick``).
    episodes : int, optional
        Evaluation episodes per policy (default 100; 10 with ``quick``).
    timesteps : int, optional
        Training budget per run (default: each env's ``n_timesteps``;
        :data:`~fts_gym.training.train.QUICK_TIMESTEPS` with ``quick``).
    jobs : int
        Parallel worker processes.
    out : path-like
        Directory of the results.
    models : path-like
        Directory of the trained runs (reused across calls; an interrupted run
        is resumed from its newest checkpoint, one without a checkpoint restarted).
    quick : bool
        Small budget for smoke tests.
    eval_seed : int
        Reset seed of episode 0 (episode ``i`` uses ``eval_seed + i``) for every policy.
    hyperparams_path : path-like, optional
        rl-zoo3 YAML file (default ``train/hyperparams/ppo.yml``).
    command : str, optional
        The command line, recorded in comparison.md.
    log : callable, optional
        Receives one-line progress messages.

    Returns
    -------
    dict
        ``{"summaries": {env_id: {policy: summary}}, "wall_time": seconds, "files": [...]}``.
    """
    plan = plan_comparison(
        envs, seeds, episodes, timesteps, jobs, out, models, quick, eval_seed, hyperparams_path, command
    )
    return run_comparison(plan, log)


# ---------------------------------------------------------------------- outputs
def write_results(
    runs: Sequence[PolicyRun],
    out: str | os.PathLike[str],
    wall_time: float,
    seeds: Sequence[int],
    episodes: int,
    eval_seed: int,
    command: str | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Write comparison.csv / .json / .md and the plots; return the summaries."""
    from fts_gym.evaluation import summarize

    say = log or (lambda message: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_tmp(out)
    envs = list(dict.fromkeys(r.env_id for r in runs))
    summaries: dict[str, dict[str, Any]] = {}
    for env_id in envs:
        env_runs = [r for r in runs if r.env_id == env_id]
        expert = [r for r in env_runs if r.kind == "expert"]
        ppo = [r for r in env_runs if r.kind == "ppo"]
        summaries[env_id] = {}
        if expert:
            summaries[env_id]["expert"] = summarize(expert[0].episodes, seed=eval_seed)
        if ppo:
            summaries[env_id]["ppo"] = summarize([ep for r in ppo for ep in r.episodes], seed=eval_seed)
            for r in ppo:
                summaries[env_id][r.policy] = summarize(r.episodes, seed=eval_seed)
    files = [
        write_comparison_csv(out / "comparison.csv", runs),
        atomic_write_json(
            out / "comparison.json",
            _json_ready(
                {
                    "summaries": summaries,
                    "wall_time": wall_time,
                    "seeds": list(seeds),
                    "episodes": episodes,
                    "eval_seed": eval_seed,
                    "command": command,
                    "training": [
                        {
                            "env_id": r.env_id,
                            "policy": r.policy,
                            "train_seed": r.train_seed,
                            "num_timesteps": r.train_timesteps,
                            "train_wall_time": r.train_wall_time,
                            "resumed_from": r.resumed_from,
                            "reused": r.reused,
                            "curve": r.curve,
                        }
                        for r in runs
                        if r.kind == "ppo"
                    ],
                }
            ),
        ),
        atomic_write_text(
            out / "comparison.md",
            comparison_markdown(runs, summaries, wall_time, seeds, episodes, eval_seed, command),
        ),
    ]
    try:
        files += write_plots(runs, out)
    except ImportError as exc:  # matplotlib is an optional extra
        say(f"plots skipped: {exc} (install fts_gym[plot])")
    for f in files:
        say(f"wrote {f}")
    return {"summaries": summaries, "wall_time": wall_time, "files": [str(f) for f in files]}


def write_comparison_csv(path: Path, runs: Sequence[PolicyRun]) -> Path:
    """One row per env x policy x episode: :data:`ID_COLUMNS` then evaluation's ``CSV_COLUMNS``."""
    from fts_gym.evaluation import CSV_COLUMNS

    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=[*ID_COLUMNS, *CSV_COLUMNS], lineterminator="\n")
    writer.writeheader()
    for run in runs:
        ids = {
            "env_id": run.env_id,
            "policy": run.policy,
            "kind": run.kind,
            "train_seed": "" if run.train_seed is None else run.train_seed,
            "train_timesteps": "" if run.train_timesteps is None else run.train_timesteps,
        }
        for ep in run.episodes:
            row = {k: (repr(v) if isinstance(v, float) else v) for k, v in ep.as_row().items()}
            writer.writerow({**ids, **row})
    return atomic_write_text(path, text.getvalue())


def _json_ready(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    return value


def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    if x != 0 and (abs(x) >= 1e4 or abs(x) < 1e-3):
        return f"{x:.2e}"
    return f"{x:.{digits}g}"


def _cell(summary: dict[str, Any], name: str, stat: str = "median") -> str:
    m = summary["metrics"][name]
    if m["n"] == 0:
        return "-"
    lo, hi = m[f"{stat}_ci"]
    return f"{_fmt(m[stat])} [{_fmt(lo)}, {_fmt(hi)}]"


def paired_time_ratio(ppo_runs: Sequence[PolicyRun], expert: PolicyRun) -> list[float]:
    """Per-episode ``time_to_goal(PPO) / time_to_goal(expert)`` over pairs where both settled in positive time."""
    by_episode = {ep.episode: ep for ep in expert.episodes}
    ratios = []
    for run in ppo_runs:
        for ep in run.episodes:
            ref = by_episode.get(ep.episode)
            if ref is None or ref.initial_state != ep.initial_state:
                continue
            if math.isfinite(ep.time_to_goal) and math.isfinite(ref.time_to_goal) and ref.time_to_goal > 0:
                ratios.append(ep.time_to_goal / ref.time_to_goal)
    return ratios


def comparison_markdown(
    runs: Sequence[PolicyRun],
    summaries: dict[str, dict[str, Any]],
    wall_time: float,
    seeds: Sequence[int],
    episodes: int,
    eval_seed: int,
    command: str | None,
) -> str:
    """The tables of comparison.md: per env, expert and PPO (all seeds pooled) side by side."""
    from fts_gym.evaluation import bootstrap_ci

    lines = [
        "# Expert versus PPO",
        "",
        f"Command: `{command}`" if command else "Generated by `fts_gym.training.compare`.",
        "",
        f"Machine: {os.cpu_count()} CPU cores ({platform.machine()}, {platform.system()}), no GPU; "
        f"wall time {wall_time:.0f} s = {wall_time / 60:.1f} min (training and evaluation, as run).",
        "",
        f"Each policy ran {episodes} deterministic episodes; episode i of every policy starts from the same initial "
        f"state (reset seed {eval_seed} + i). PPO pools the {len(seeds)} training seeds {list(seeds)} "
        f"({len(seeds) * episodes} episodes). Cells: median [95% bootstrap CI] unless stated; "
        "time to goal = settling time (reach the goal tolerance and stay until the episode ends), over settled episodes.",
        "",
    ]
    for env_id, per_policy in summaries.items():
        env_runs = [r for r in runs if r.env_id == env_id]
        expert_run = next((r for r in env_runs if r.kind == "expert"), None)
        ppo_runs = [r for r in env_runs if r.kind == "ppo"]
        lines += [f"## {env_id}", ""]
        columns = [k for k in ("expert", "ppo") if k in per_policy]
        header = {"expert": "Expert", "ppo": f"PPO ({len(ppo_runs)} seeds)"}
        lines.append("| metric | " + " | ".join(header[c] for c in columns) + " |")
        lines.append("|---|" + "---|" * len(columns))

        def row(label: str, fn: Callable[[str], str]) -> None:
            lines.append(f"| {label} | " + " | ".join(fn(c) for c in columns) + " |")

        def success(c: str) -> str:
            s = per_policy[c]
            lo, hi = s["success_rate_ci"]
            return f"{100 * s['success_rate']:.1f}% [{100 * lo:.0f}, {100 * hi:.0f}]"

        def ttg(c: str) -> str:
            m = per_policy[c]["metrics"]["time_to_goal"]
            cell = _cell(per_policy[c], "time_to_goal")
            return cell + (f" ({m['n_nan']} not settled)" if m["n_nan"] else "")

        def group_episodes(c: str) -> list[Any]:
            chosen = [expert_run] if c == "expert" else ppo_runs
            return [ep for r in chosen if r is not None for ep in r.episodes]

        def violation_rate(c: str) -> str:
            eps = group_episodes(c)
            return f"{100 * np.mean([ep.cost > 0 for ep in eps]):.1f}%"

        def collisions(c: str) -> str:
            eps = group_episodes(c)
            return f"{sum(bool(ep.collision) for ep in eps)} / {len(eps)}"

        row("success rate [95% CI]", success)
        row("time to goal (s)", ttg)
        row("settling-time bound (s)", lambda c: _cell(per_policy[c], "settling_time_bound"))
        row("cost: violation steps, mean [CI]", lambda c: _cell(per_policy[c], "cost", "mean"))
        row("violation rate (episodes with cost > 0)", violation_rate)
        row("min clearance (distance to obstacle - d_c)", lambda c: _cell(per_policy[c], "min_clearance"))
        row("collisions", collisions)
        row("effort (integral of squared input over time)", lambda c: _cell(per_policy[c], "effort"))
        row("chattering (TV of u per s)", lambda c: _cell(per_policy[c], "chattering"))
        row("saturation (fraction of steps)", lambda c: _cell(per_policy[c], "saturation"))
        row("final error", lambda c: _cell(per_policy[c], "final_error"))
        row("residual error (last 20%)", lambda c: _cell(per_policy[c], "residual_error"))
        row("return, mean [CI]", lambda c: _cell(per_policy[c], "return", "mean"))
        lines.append("")
        if "expert" in per_policy and "ppo" in per_policy and expert_run is not None:
            e = per_policy["expert"]["metrics"]["time_to_goal"]["median"]
            p = per_policy["ppo"]["metrics"]["time_to_goal"]["median"]
            ratio_of_medians = p / e if math.isfinite(e) and math.isfinite(p) and e > 0 else math.nan
            ratios = paired_time_ratio(ppo_runs, expert_run)
            lo, hi = bootstrap_ci(ratios, np.median, rng=eval_seed) if ratios else (math.nan, math.nan)
            lines.append(
                f"Time to goal, PPO / expert: ratio of medians {_fmt(ratio_of_medians)}; "
                f"paired per-episode ratio median {_fmt(float(np.median(ratios)) if ratios else math.nan)} "
                f"[{_fmt(lo)}, {_fmt(hi)}] over {len(ratios)} episode pairs where both settled (< 1: PPO is faster)."
            )
            lines.append("")
        if ppo_runs:
            lines.append(
                "| PPO seed | steps | train wall time (s) | success | time to goal (s) | return, mean |"
            )
            lines.append("|---|---|---|---|---|---|")
            for r in ppo_runs:
                s = per_policy[r.policy]
                lines.append(
                    f"| {r.train_seed} | {r.train_timesteps} | {_fmt(r.train_wall_time)} | {100 * s['success_rate']:.0f}% | "
                    f"{_cell(s, 'time_to_goal')} | {_fmt(s['metrics']['return']['mean'])} |"
                )
            lines.append("")
    lines += [
        "Plots: `time_to_goal.png` (distributions over the paired episodes), `learning_curves.png` "
        "(mean return and end-of-episode success of the training episodes of each PPO seed, i.e. of the stochastic "
        "policy while it learns, with the expert's deterministic level as a dashed line; the tables above are for the "
        "deterministic policies).",
        "",
    ]
    return "\n".join(lines)


def write_plots(runs: Sequence[PolicyRun], out: Path) -> list[Path]:
    """``time_to_goal.png`` and ``learning_curves.png`` (matplotlib, Agg back end)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = list(dict.fromkeys(r.env_id for r in runs))
    files = []

    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.6), squeeze=False)
    for ax, env_id in zip(axes[0], envs):
        env_runs = [r for r in runs if r.env_id == env_id]
        data, labels = [], []
        for r in env_runs:
            ttg = [ep.time_to_goal for ep in r.episodes if math.isfinite(ep.time_to_goal)]
            missing = len(r.episodes) - len(ttg)
            data.append(ttg if ttg else [math.nan])
            label = "expert" if r.kind == "expert" else f"PPO s{r.train_seed}"
            labels.append(label + (f"\n({missing} unsettled)" if missing else ""))
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=45, fontsize=7, ha="right")
        ax.set_title(env_id.split("/")[-1], fontsize=9)
        ax.set_ylabel("time to goal (s)")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    files.append(_save_figure(fig, out / "time_to_goal.png"))
    plt.close(fig)

    fig, axes = plt.subplots(2, len(envs), figsize=(4.2 * len(envs), 6.4), squeeze=False)
    for j, env_id in enumerate(envs):
        env_runs = [r for r in runs if r.env_id == env_id]
        expert = next((r for r in env_runs if r.kind == "expert"), None)
        for r in env_runs:
            if r.kind != "ppo" or not r.curve:
                continue
            steps = [c["num_timesteps"] for c in r.curve]
            axes[0][j].plot(steps, [c["ep_return_mean"] for c in r.curve], lw=1, label=f"PPO s{r.train_seed}")
            axes[1][j].plot(steps, [c["success_rate"] for c in r.curve], lw=1)
        if expert is not None:
            axes[0][j].axhline(
                np.mean([ep.episode_return for ep in expert.episodes]),
                color="k",
                ls="--",
                lw=1.2,
                label="expert",
            )
            axes[1][j].axhline(np.mean([ep.success for ep in expert.episodes]), color="k", ls="--", lw=1.2)
        axes[0][j].set_title(env_id.split("/")[-1], fontsize=9)
        axes[0][j].set_yscale("symlog", linthresh=10.0)  # early divergent episodes reach -1e3 and below
        axes[0][j].set_ylabel("training episode return\n(mean of last 100, symlog)", fontsize=8)
        axes[1][j].set_ylabel("training episodes inside the\ntolerance at their end", fontsize=8)
        axes[1][j].set_xlabel("env steps")
        axes[1][j].set_ylim(-0.05, 1.05)
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
            ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        axes[0][j].legend(fontsize=7)
    fig.tight_layout()
    files.append(_save_figure(fig, out / "learning_curves.png"))
    plt.close(fig)
    return files


def _save_figure(fig: Any, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return atomic_write_bytes(path, buffer.getvalue())
