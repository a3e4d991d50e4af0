"""The result files of ``fts-gym compare``: comparison.csv / .json / .md, limits.csv and the plots.

:func:`write_results` puts the runs in table order (:func:`table_order`) and writes every file;
:mod:`fts_gym.training.compare` (and ``compare --pretrained``) call it after their jobs.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from fts_gym.benchmark.figures_comparison import tradeoff_figure
from fts_gym.benchmark.reporting import (
    comparison_markdown,
    comparison_summaries,
    write_comparison_csv,
    write_plots,
)
from fts_gym.core.io import atomic_write_json, atomic_write_text, json_ready, remove_stale_tmp
from fts_gym.core.text import short_name
from fts_gym.evaluation.comparison import EXPERT_FILTER, REFERENCE_KINDS
from fts_gym.evaluation.limits import LIMITS_FILE, resolve_limits
from fts_gym.training.compare_jobs import REFERENCE_POLICIES, PolicyRun

#: The files a comparison writes into its results folder (checked before any work is done).
RESULT_FILES = (
    "comparison.md",
    "comparison.csv",
    "comparison.json",
    "limits.csv",
    "time_to_goal.png",
    "time_to_limit.png",
    "time_vs_safety.png",
    "learning_curves.png",
    "generalization.csv",
    "generalization.md",
)
#: Minimum success rate (on the comparison's episodes) of a learned baseline.
LEARNED_SUCCESS = 0.9


def table_order(runs: Sequence[PolicyRun]) -> list[PolicyRun]:
    """Per env (first appearance): expert, references (:data:`REFERENCE_POLICIES`), expert+filter, learner."""
    envs = {env_id: i for i, env_id in enumerate(dict.fromkeys(r.env_id for r in runs))}
    rank = {policy: i for i, policy in enumerate((*REFERENCE_POLICIES, EXPERT_FILTER))}

    def key(r: PolicyRun) -> tuple[int, int]:
        return envs[r.env_id], rank.get(r.policy, len(rank)) if r.kind in REFERENCE_KINDS else len(rank)

    return sorted(runs, key=key)


def write_results(
    runs: Sequence[PolicyRun],
    out: str | os.PathLike[str],
    wall_time: float,
    seeds: Sequence[int],
    episodes: int,
    eval_seed: int,
    command: str | None = None,
    log: Callable[[str], None] | None = None,
    backend: str = "local",
    address: str | None = None,
    dropped: Sequence[dict[str, Any]] | None = None,
    skipped: Sequence[tuple[str, str]] = (),
    checkpoint: str | None = None,
    runner: Any = None,
) -> dict[str, Any]:
    """Write comparison.csv / .json / .md, limits.csv and the plots; return the summaries.

    ``dropped`` (policies left out as not learned, see :func:`run_comparison`) is recorded
    as ``"did_not_learn"`` in comparison.json and listed at the end of comparison.md;
    ``skipped`` (``(env_id, learner)`` pairs of the default learners with no hyperparameter
    entry, :attr:`ComparePlan.skipped`) as ``"skipped_learners"`` and a note there too;
    ``checkpoint`` (:attr:`ComparePlan.checkpoint`, which checkpoint of each learner run was
    evaluated) as ``"checkpoint"``.

    The runs are put in table order first (per env: the expert, the references in the
    order of :data:`REFERENCE_POLICIES`, the expert behind the safety filter, then the
    learners as given), so the files do not depend on the order the jobs finished in.
    ``limits.csv`` holds the minimum-time bracket of every episode's start
    (:func:`fts_gym.evaluation.limits.resolve_limits`: the oracle runs' brackets, else
    the verified cache, else computed); the ratio to the limit is computed from it for
    the tables, so ``comparison.csv`` keeps its columns.

    With a ``runner`` (a :class:`~fts_gym.training.jobs.JobRunner`; the comparison's own) the
    summaries of each env (their bootstrap intervals, most of this function's time) are
    computed as one job per env while this process draws the plots; each env's summaries
    depend on its own runs only and every interval is seeded, so they are the same either way.
    """

    say = log or (lambda message: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_tmp(out)
    runs = table_order(runs)
    limits = resolve_limits(runs, out, fresh=[row for r in runs for row in r.limits], log=say)
    pending = (
        {}
        if runner is None
        else {
            env_id: runner.submit(
                comparison_summaries,
                [r for r in runs if r.env_id == env_id],
                eval_seed,
                limits={env_id: env_limits},
            )
            for env_id, env_limits in limits.items()
        }
    )
    csv_file = write_comparison_csv(out / "comparison.csv", runs)
    plots: list[Path] = []
    try:
        plots += write_plots(runs, out, limits)
        plots.append(tradeoff_figure(runs, out / "time_vs_safety.png"))
    except ImportError as exc:  # matplotlib is an optional extra
        say(f"plots skipped: {exc} (install fts_gym[plot])")
    if pending:
        summaries = {env_id: future.result()[env_id] for env_id, future in pending.items()}
    else:
        summaries = comparison_summaries(runs, eval_seed, limits=limits)
    files = [
        out / LIMITS_FILE,
        csv_file,
        atomic_write_json(
            out / "comparison.json",
            json_ready(
                {
                    "summaries": summaries,
                    "wall_time": wall_time,
                    "seeds": list(seeds),
                    "episodes": episodes,
                    "eval_seed": eval_seed,
                    "command": command,
                    "checkpoint": checkpoint,
                    **({} if dropped is None else {"did_not_learn": list(dropped)}),
                    "skipped_learners": [{"env_id": e, "learner": x} for e, x in skipped],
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
                            "eval_curve": r.eval_curve,
                            "evaluated_timesteps": r.evaluated_timesteps,
                        }
                        for r in runs
                        if r.train_seed is not None
                    ],
                }
            ),
            compact=True,  # the per-rollout learning curves make it megabytes
        ),
        atomic_write_text(
            out / "comparison.md",
            comparison_markdown(runs, summaries, wall_time, seeds, episodes, eval_seed, command, limits)
            + _skipped_note(skipped)
            + _dropped_note(dropped),
        ),
        *plots,
    ]
    for f in files:
        say(f"wrote {f}")
    return {"summaries": summaries, "wall_time": wall_time, "files": [str(f) for f in files]}


def _dropped_note(dropped: Sequence[dict[str, Any]] | None) -> str:

    return "" if dropped is None else did_not_learn_note(dropped)


def _skipped_note(skipped: Sequence[tuple[str, str]]) -> str:
    """A comparison.md section naming the default learners that have no hyperparameter entry for an env."""
    if not skipped:
        return ""

    by_learner: dict[str, list[str]] = {}
    for env_id, learner in skipped:
        by_learner.setdefault(learner, []).append(short_name(env_id))
    lines = [f"- **{learner}**: {', '.join(envs)}" for learner, envs in by_learner.items()]
    return (
        "\n## Learners left out\n\n"
        "These learners have no entry for these envs in their hyperparameter file "
        "(the task's hyperparameter file: no settled tuning, or no cost to constrain), so the comparison "
        "did not train them there:\n\n" + "\n".join(lines) + "\n"
    )


def did_not_learn_note(dropped: Sequence[dict[str, Any]], threshold: float = LEARNED_SUCCESS) -> str:
    """The closing Markdown section of ``compare --pretrained``: what the learned rows are, and who did not learn."""
    text = (
        "\n## Committed policies\n\nThe learned rows are the weights-only policies committed in "
        "`fts_gym/data/policies` (exported from finished training runs by `fts-gym export`), evaluated without "
        "training; the wall time above is evaluation only.\n"
    )
    if not dropped:
        return text + f"\nEvery one of them reached {100 * threshold:.0f}% success on these episodes.\n"
    items = ", ".join(f"{d['env_id']} {d['policy']} ({100 * d['success_rate']:.0f}%)" for d in dropped)
    return text + (
        f"\n## Did not learn\n\nBelow {100 * threshold:.0f}% success on these episodes, so not shown as learned "
        f"baselines (left out of the tables and the across-seed statistics): {items}.\n"
    )
