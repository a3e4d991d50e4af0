"""The Markdown of ``comparison.md``: per env a safety table (a row per policy and seed), a metric table, the ratios.

Built from the runs and the summaries of :mod:`fts_gym.evaluation.comparison`
(:func:`~fts_gym.evaluation.comparison.comparison_summaries`); rows for the paper-gain
expert, the reference policies (tuned expert, exponential baseline, oracle) and every
learner seed, the IQM across seeds, and the ratio to the physical limit
(:mod:`fts_gym.evaluation.limits`).
"""

from __future__ import annotations

import functools
import math
import os
import platform
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from fts_gym.core.text import format_number
from fts_gym.evaluation.comparison import (
    Limits,
    PolicyRunLike,
    across_seeds,
    final_validation_success,
    kind_label,
    learner_kinds,
    paired_time_ratio,
    reference_runs,
)
from fts_gym.evaluation.limits import bracket_sentence, limit_ratio_summary
from fts_gym.evaluation.statistics import INTERVALS, bootstrap_ci, summarize

__all__ = ["REFERENCE_LABELS", "REFERENCES_TEXT", "comparison_markdown"]

#: Display names of the reference policies (``kind="reference"``, ``"expert+filter"``; others are shown as given).
REFERENCE_LABELS = {
    "expert_tuned": "Expert, tuned gains",
    "exponential": "Exponential (alpha = 1 / LQR)",
    "oracle": "Oracle (open-loop minimum time)",
    "expert+filter": "Expert behind the safety filter",
}

#: The paragraph of comparison.md on the reference rows.
REFERENCES_TEXT = (
    "Reference rows, on the same episodes: **Expert** (the paper's gains), **Expert, tuned gains** "
    '(`make_expert(env, gains="tuned")`, `fts_gym/data/tuned_gains.json`, tuned on seeds disjoint from these), '
    "**Exponential (alpha = 1 / LQR)** (exponentially stabilizing, under the same input box: the expert's own law "
    "with alpha = 1 for UnicycleTracking, ObstacleReaching and ScalarTracking, a discrete-time LQR with weights "
    "Q = diag(q), R = I for LinearSystem and NIntegrator, its gains or weights tuned the same way, "
    '`make_expert(env, law="exponential", gains="tuned")`) and **Oracle** '
    "(each episode's own minimum-time input "
    "sequence from `fts_gym.optimal.minimum_time`, replayed open loop from that episode's start; none for "
    "ScalarTracking, which has no bracket). Ratio to the physical limit: per episode, time to goal divided by the "
    "certified lower bound on the minimum time from that start (`limits.csv`), median over settled episodes with "
    "its percentile-bootstrap interval; the oracle achieves the upper bound, so its ratio is upper / lower."
)


def _interval(value: float, ci: Sequence[float], scale: float = 1.0) -> str:
    if not math.isfinite(value):
        return "-"
    lo, hi = ci
    return f"{format_number(scale * value)} [{format_number(scale * lo)}, {format_number(scale * hi)}]"


def _rate(rate: Mapping[str, Any]) -> str:
    """``rate% [lo, hi]`` with the Wilson interval in percent, one decimal."""
    lo, hi = rate["ci"]
    return f"{100 * rate['rate']:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


def _stat(summary: Mapping[str, Any], name: str, stat: str = "median") -> str:
    m = summary["metrics"][name]
    return "-" if m["n"] == 0 else _interval(m[stat], m[f"{stat}_ci"])


def _time_to_goal(summary: Mapping[str, Any]) -> str:
    n_nan = summary["metrics"]["time_to_goal"]["n_nan"]
    return _stat(summary, "time_to_goal") + (f" ({n_nan} not settled)" if n_nan else "")


def _seed_ratio(run: PolicyRunLike, expert: PolicyRunLike | None, seed: int) -> str:

    ratios = paired_time_ratio([run], expert) if expert is not None else []
    if not ratios:
        return "-"
    ci = bootstrap_ci(ratios, np.median, rng=seed)
    return _interval(float(np.median(ratios)), ci) + f" ({len(ratios)} pairs)"


def _safety_row(label: str, s: Mapping[str, Any], ratio: str, limit: str = "-") -> str:
    rates = s["rates"]
    collisions = f"{rates['collision']['k']} / {rates['collision']['n']}"
    cells = [
        _rate(rates["success"]),
        _time_to_goal(s),
        ratio,
        limit,
        _rate(rates["violation"]),
        _stat(s, "cost", "mean"),
        _stat(s, "min_clearance"),
        collisions,
    ]
    return f"| {label} | " + " | ".join(cells) + " |"


def _iqm_cell(entry: Mapping[str, Any], scale: float = 1.0, suffix: str = "") -> str:
    cell = _interval(entry["iqm"], entry["ci"], scale)
    if cell == "-":
        return cell
    if suffix:
        lo, hi = entry["ci"]
        cell = f"{scale * entry['iqm']:.1f}{suffix} [{scale * lo:.1f}, {scale * hi:.1f}]"
    missing = len(entry["per_group"]) - entry["n_groups"]
    return cell + (f" (over {entry['n_groups']} seeds)" if missing else "")


def _prefixed(prefix: str, cell: str) -> str:
    return cell if cell == "-" else prefix + cell


def _iqm_safety_row(label: str, agg: Mapping[str, Any], n_runs: int) -> str:
    cells = [
        _iqm_cell(agg["success"], 100, "%"),
        _iqm_cell(agg["time_to_goal_median"]),
        _iqm_cell(agg["time_ratio_median"]) if "time_ratio_median" in agg else "-",
        _iqm_cell(agg["limit_ratio_median"]) if "limit_ratio_median" in agg else "-",
        _iqm_cell(agg["violation"], 100, "%"),
        _iqm_cell(agg["cost_mean"]),
        _iqm_cell(agg["min_clearance_median"]),
        _iqm_cell(agg["collision"], 100, "%"),
    ]
    return f"| **{label} IQM over {n_runs} seeds** | " + " | ".join(cells) + " |"


#: Rows of the per-env metric table: label, metric, statistic.
_METRIC_ROWS: tuple[tuple[str, str, str], ...] = (
    ("settling-time bound (s)", "settling_time_bound", "median"),
    ("effort (integral of squared input over time)", "effort", "median"),
    ("chattering (TV of u per s)", "chattering", "median"),
    ("saturation (fraction of steps)", "saturation", "median"),
    ("final error", "final_error", "median"),
    ("residual error (last 20%)", "residual_error", "median"),
    ("return, mean [CI]", "return", "mean"),
)


class _EnvView:
    """The runs and summaries of one env, with the summaries a caller did not pass computed on the fly."""

    def __init__(
        self,
        runs: Sequence[PolicyRunLike],
        per_policy: Mapping[str, Any],
        eval_seed: int,
        limits: Mapping[int, Any] | None = None,
    ) -> None:
        self.runs, self.per_policy, self.eval_seed, self.limits = runs, per_policy, eval_seed, limits
        self.expert = next((r for r in runs if r.kind == "expert"), None)
        self.references = reference_runs(runs)

    def limit_cell(self, run: PolicyRunLike) -> str:
        """Median per-episode time to goal / lower bound of ``run`` with its interval (``-`` without limits)."""

        if not self.limits:
            return "-"
        stored = self.per_policy.get("limit_ratio", {}).get(run.policy)
        entry = stored if stored is not None else limit_ratio_summary(run, self.limits, seed=self.eval_seed)
        cell = _interval(entry["median"], entry["ci"])
        return cell if cell == "-" else f"{cell} ({entry['n']} episodes)"

    def summary(self, run: PolicyRunLike) -> Mapping[str, Any]:
        s = self.per_policy.get(run.policy)
        return s if s is not None else summarize(run.episodes, seed=self.eval_seed)

    def learners(self, kind: str) -> list[PolicyRunLike]:
        return [r for r in self.runs if r.kind == kind]

    def across(self, kind: str) -> Mapping[str, Any]:
        stored = self.per_policy.get("across_seeds", {}).get(kind)
        return (
            stored
            if stored is not None
            else across_seeds(self.learners(kind), self.expert, seed=self.eval_seed, limits=self.limits)
        )


def _safety_table(view: _EnvView) -> list[str]:
    lines = [
        "| policy | success rate [95% Wilson] | time to goal (s) | time / expert, paired median | "
        "ratio to the physical limit (time to goal / lower bound, median) | "
        "violation rate (episodes with cost > 0) [Wilson] | violation steps, mean | "
        "min clearance (distance to obstacle - d_c) | collisions |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    if view.expert is not None:
        expert = view.expert
        lines.append(_safety_row("Expert", view.summary(expert), "1 (reference)", view.limit_cell(expert)))
    for r in view.references:
        ratio = _seed_ratio(r, view.expert, view.eval_seed)
        label = REFERENCE_LABELS.get(r.policy, r.policy)
        lines.append(_safety_row(label, view.summary(r), ratio, view.limit_cell(r)))
    for kind in learner_kinds(view.runs):
        label, learners = kind_label(kind), view.learners(kind)
        for r in learners:
            ratio = _seed_ratio(r, view.expert, view.eval_seed)
            lines.append(
                _safety_row(f"{label} seed {r.train_seed}", view.summary(r), ratio, view.limit_cell(r))
            )
        lines.append(_iqm_safety_row(label, view.across(kind), len(learners)))
    return lines + [""]


def _iqm_metric_cell(agg: Mapping[str, Any], name: str, stat: str) -> str:
    return _prefixed("IQM ", _iqm_cell(agg[f"{name}_{stat}"]))


def _metric_table(view: _EnvView) -> list[str]:
    """A row per metric; columns: the expert, then per learner kind its IQM and each seed."""
    headers: list[str] = []
    cells: list[Callable[[str, str], str]] = []
    runs: list[PolicyRunLike | None] = []  # the seed behind each column (None: expert, IQM)
    if view.expert is not None:
        expert_summary = view.summary(view.expert)
        headers.append("Expert")
        cells.append(functools.partial(_stat, expert_summary))
        runs.append(None)
    for kind in learner_kinds(view.runs):
        learners, agg = view.learners(kind), view.across(kind)
        headers.append(f"{kind_label(kind)} ({len(learners)} seeds)")
        cells.append(functools.partial(_iqm_metric_cell, agg))
        runs.append(None)
        for r in learners:
            s = view.summary(r)
            headers.append(f"{kind_label(kind)} seed {r.train_seed}")
            cells.append(functools.partial(_stat, s))
            runs.append(r)
    for r in view.references:  # after the learners: the expert-versus-learner columns stay first
        headers.append(REFERENCE_LABELS.get(r.policy, r.policy))
        cells.append(functools.partial(_stat, view.summary(r)))
        runs.append(None)
    lines = ["| metric | " + " | ".join(headers) + " |", "|---|" + "---|" * len(headers)]
    lines += [
        f"| {label} | " + " | ".join(fn(name, stat) for fn in cells) + " |"
        for label, name, stat in _METRIC_ROWS
    ]
    training: tuple[tuple[str, Callable[[PolicyRunLike], str]], ...] = (
        ("training steps", lambda r: "-" if r.train_timesteps is None else str(r.train_timesteps)),
        ("evaluated checkpoint (steps)", _checkpoint_cell),
        ("train wall time (s)", lambda r: format_number(r.train_wall_time)),
    )
    for label, fn in training:
        lines.append(f"| {label} | " + " | ".join("-" if r is None else fn(r) for r in runs) + " |")
    return lines + [""]


#: How the evaluated checkpoint of a learner seed was picked (``fts_gym.training.checkpoint_eval.select_checkpoint``).
CHECKPOINT_TEXT = (
    "Each learner seed is evaluated at the checkpoint its row *evaluated checkpoint (steps)* names. By default "
    "(`--checkpoint validation`, rl-zoo3's best model) that is the latest saved checkpoint with the highest "
    "deterministic success on 20 validation episodes (the learning curve's, reset seeds disjoint from the "
    "episodes above); it is the final model whenever the final model is among the best, and otherwise the row "
    "gives the final model's validation success too. With `--checkpoint final` it is the final model. "
    "Cost-aware learners (ppo_pid_lagrangian) validate every checkpoint on 100 such episodes and take the "
    "latest with the highest success among those where no validation episode violates the constraint "
    "(`--checkpoint safe`)."
)


def _checkpoint_cell(run: PolicyRunLike) -> str:
    """The evaluated checkpoint's steps; when it is not the final model, the final model's validation success too."""
    evaluated = getattr(run, "evaluated_timesteps", None)
    if evaluated is None:
        return "-"
    if evaluated == run.train_timesteps:
        return f"{evaluated} (final)"
    final = final_validation_success(getattr(run, "eval_curve", None) or [])
    final_text = "" if final is None else f"; final model: {100 * final:.0f}% on validation"
    return f"{evaluated} (best on validation{final_text})"


def _ratio_lines(view: _EnvView) -> list[str]:
    """One sentence per learner kind: the IQM over seeds of the paired time ratio to the expert."""
    lines = []
    for kind in learner_kinds(view.runs):
        label, across = kind_label(kind), view.across(kind)
        agg = across.get("time_ratio_median")
        if agg is not None:
            lines += [
                f"Time to goal, {label} / expert (paired per-episode ratio, median per seed, IQM over seeds): "
                f"{_iqm_cell(agg)} (< 1: {label} is faster).",
                "",
            ]
        lines += [_worst_seed_line(label, across), ""]
    return lines


def _worst_seed_line(label: str, across: Mapping[str, Any]) -> str:
    """The IQM drops the best and worst quarter of the seeds: name the worst seed's success and violation rate."""

    def worst(entry: Mapping[str, Any], pick: Callable[..., Any]) -> str:
        values = entry["per_group"]
        i = int(pick(values))
        every = all(v == values[i] for v in values)
        return f"{100 * values[i]:.1f}% ({'every seed' if every else 'seed ' + str(entry['seeds'][i])})"

    return (
        f"Worst {label} seed (the IQM leaves out the lowest and highest quarter of the seeds): success "
        f"{worst(across['success'], np.argmin)}; violation rate {worst(across['violation'], np.argmax)}."
    )


def _env_section(
    env_id: str,
    per_policy: Mapping[str, Any],
    runs: Sequence[PolicyRunLike],
    eval_seed: int,
    limits: Limits | None = None,
) -> list[str]:

    env_limits = None if limits is None else limits.get(env_id)
    view = _EnvView([r for r in runs if r.env_id == env_id], per_policy, eval_seed, env_limits)
    bracket = [] if limits is None else [bracket_sentence(env_limits), ""]
    return [f"## {env_id}", "", *bracket, *_safety_table(view), *_ratio_lines(view), *_metric_table(view)]


def comparison_markdown(
    runs: Sequence[PolicyRunLike],
    summaries: Mapping[str, Mapping[str, Any]],
    wall_time: float,
    seeds: Sequence[int],
    episodes: int,
    eval_seed: int,
    command: str | None,
    limits: Limits | None = None,
) -> str:
    """The tables of comparison.md: per env, a row per policy and seed, and the IQM across seeds.

    ``summaries`` is ``{env_id: {"expert": ..., policy: ..., "across_seeds": ...}}``
    (:func:`comparison_summaries`); a per-seed summary or across-seed block it
    lacks is computed here with the same seed (``eval_seed``), so the tables
    are the same either way. ``limits`` (per env ``{episode: EpisodeLimit}``)
    fills the "ratio to the physical limit" column; without it the column is ``-``.
    """
    lines = [
        "# Expert versus learned policies",
        "",
        f"Command: `{command}`" if command else "Generated by `fts_gym.training.compare`.",
        "",
        f"Machine: {os.cpu_count()} CPU cores ({platform.machine()}, {platform.system()}), no GPU; "
        f"wall time {wall_time:.0f} s = {wall_time / 60:.1f} min (training and evaluation, as run).",
        "",
        f"Each policy ran {episodes} deterministic episodes; episode i of every policy starts from the same initial "
        f"state (reset seed {eval_seed} + i). Every learner is shown per training seed ({list(seeds)}) and "
        "across seeds. Intervals are 95%: rates (success, violation, collisions) "
        f"{INTERVALS['rates']}; medians {INTERVALS['median']}; means {INTERVALS['mean']}. "
        "Across seeds (**IQM** rows and columns): the interquartile mean of the per-seed values "
        "(scipy.stats.trim_mean(x, 0.25), Agarwal et al. 2021) with a stratified bootstrap: the episodes of each "
        "seed are resampled within that seed and the IQM recomputed (percentile interval; a rate whose every "
        "episode succeeded has a zero-width bootstrap interval, read its per-seed Wilson intervals). "
        "Time to goal = settling time (reach the goal tolerance and stay until the episode ends), over settled "
        "episodes; time / expert = median over the episodes where both settled of the paired per-episode "
        "ratio (< 1: faster than the expert).",
        "",
        CHECKPOINT_TEXT,
        "",
    ]
    if any(r.kind == "reference" for r in runs):
        lines += [REFERENCES_TEXT, ""]
    for env_id, per_policy in summaries.items():
        lines += _env_section(env_id, per_policy, runs, eval_seed, limits)
    lines += [
        "Plots: `time_to_goal.png` (distributions over the paired episodes), `time_vs_safety.png` (per policy and "
        "seed, median time to goal against the violation rate, or the median minimum clearance on ObstacleReaching), "
        "`learning_curves.png` (absent when no learner was trained in this run: mean return and end-of-episode "
        "success of the training episodes of each learner seed, i.e. of the stochastic policy while it learns, beside "
        "the success of each saved checkpoint on 20 episodes disjoint from these, with the expert's deterministic "
        "level as a dashed line; the tables above are for the deterministic policies).",
        *(
            ["", "`time_to_limit.png`: per env, each policy's per-episode time to goal / lower bound."]
            if limits
            else []
        ),
        "",
    ]
    return "\n".join(lines)
