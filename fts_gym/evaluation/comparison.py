"""The expert-versus-learner comparison of ``fts-gym compare``: summaries per seed and across seeds, Markdown.

Runs come in as :class:`PolicyRunLike` records (``fts_gym.training.compare.PolicyRun``):
one ``kind="expert"`` run per env and any number of learner runs (``kind="ppo"``,
``"sac"``, ...), one per training seed, all evaluated on the same paired
initial states. For every learner kind the tables show

* one row per training seed: success with its Wilson interval, median time to
  goal, the paired time ratio to the expert (:func:`paired_time_ratio` on that
  seed), violation rate with its Wilson interval, ... (from that seed's
  :func:`~fts_gym.evaluation.statistics.summarize`);
* one across-seed row: the interquartile mean of the per-seed statistics with
  a stratified bootstrap interval (episodes resampled within each seed,
  :func:`~fts_gym.evaluation.statistics.stratified_iqm`; :func:`across_seeds`).

The pooled summary of all seeds' episodes (``summaries[env][kind]``) is still
computed for ``comparison.json`` but not shown: pooling hides a seed that
never learns.
"""

from __future__ import annotations

import functools
import math
import os
import platform
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from fts_gym._text import format_number
from fts_gym.evaluation.statistics import INTERVALS, stratified_iqm, summarize

#: Display names of learner kinds (others are shown as given).
KIND_LABELS = {"ppo": "PPO", "sac": "SAC"}


class PolicyRunLike(Protocol):
    """What the comparison reports read of one policy's run (``fts_gym.training.compare.PolicyRun``)."""

    env_id: str
    policy: str
    kind: str
    episodes: list[Any]
    train_seed: int | None
    train_timesteps: int | None
    curve: list[dict[str, float]]
    train_wall_time: float | None


def paired_time_ratio(ppo_runs: Sequence[PolicyRunLike], expert: PolicyRunLike) -> list[float]:
    """Per-episode ``time_to_goal(learner) / time_to_goal(expert)`` over pairs where both settled in positive time."""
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


def kind_label(kind: str) -> str:
    """``"PPO"`` for ``"ppo"``, ``"SAC"`` for ``"sac"``, other kinds as given."""
    return KIND_LABELS.get(kind, kind)


def learner_kinds(runs: Sequence[PolicyRunLike]) -> list[str]:
    """The kinds other than ``"expert"``, in order of first appearance."""
    return list(dict.fromkeys(r.kind for r in runs if r.kind != "expert"))


# ---------------------------------------------------------------------- across seeds
def _metric_values(name: str) -> Callable[[PolicyRunLike], list[float]]:
    return lambda run: [float(ep.metric(name)) for ep in run.episodes]


#: Across-seed quantities: key -> (per-episode values of a run, per-seed statistic).
_MEDIAN_METRICS = (
    "time_to_goal",
    "min_clearance",
    "settling_time_bound",
    "effort",
    "chattering",
    "saturation",
    "final_error",
    "residual_error",
)
ACROSS_SEED_QUANTITIES: dict[str, tuple[Callable[[PolicyRunLike], list[float]], Callable[..., Any]]] = {
    "success": (lambda r: [float(ep.success) for ep in r.episodes], np.mean),
    "violation": (lambda r: [float(ep.cost > 0) for ep in r.episodes], np.mean),
    "collision": (lambda r: [float(ep.collision) for ep in r.episodes], np.mean),
    "cost_mean": (_metric_values("cost"), np.mean),
    "return_mean": (_metric_values("return"), np.mean),
    **{f"{name}_median": (_metric_values(name), np.nanmedian) for name in _MEDIAN_METRICS},
}


def across_seeds(
    runs: Sequence[PolicyRunLike],
    expert: PolicyRunLike | None = None,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> dict[str, dict[str, Any]]:
    """IQM over the training seeds of every per-seed statistic, with stratified bootstrap intervals.

    Parameters
    ----------
    runs : sequence of PolicyRunLike
        One learner run per training seed (one kind, one env).
    expert : PolicyRunLike, optional
        The expert's run on the same initial states; adds ``"time_ratio_median"``
        (per seed: the median of :func:`paired_time_ratio` of that seed).
    n_boot, confidence : int, float
        Bootstrap resamples and level.
    seed : int
        Seed of the one generator used for all quantities (in order), so the
        result is reproducible.

    Returns
    -------
    dict
        Key of :data:`ACROSS_SEED_QUANTITIES` (and ``"time_ratio_median"``) ->
        :func:`~fts_gym.evaluation.statistics.stratified_iqm` output
        (``iqm``, ``ci``, ``per_group`` in the order of ``runs``, ``n_groups``).
        Rates are fractions: success ``[1, 1]`` means every resample of every
        seed succeeded, read the per-seed Wilson intervals there.
    """
    if not runs:
        raise ValueError("across_seeds needs at least one run, got none")
    gen = np.random.default_rng(seed)
    out: dict[str, dict[str, Any]] = {}
    for key, (values, statistic) in ACROSS_SEED_QUANTITIES.items():
        out[key] = stratified_iqm([values(r) for r in runs], statistic, n_boot, confidence, gen)
    if expert is not None:
        groups = [paired_time_ratio([r], expert) or [math.nan] for r in runs]
        out["time_ratio_median"] = stratified_iqm(groups, np.nanmedian, n_boot, confidence, gen)
    for entry in out.values():
        entry["seeds"] = [r.train_seed for r in runs]
    return out


def comparison_summaries(
    runs: Sequence[PolicyRunLike], eval_seed: int, n_boot: int = 2000
) -> dict[str, dict[str, Any]]:
    """The summaries of ``comparison.json``: per env, the expert, each learner kind pooled, each seed, across seeds.

    Returns
    -------
    dict
        ``{env_id: {"expert": summary, kind: pooled summary, policy: summary of
        that seed, ..., "across_seeds": {kind: across_seeds(...)}}}``; every
        summary is :func:`~fts_gym.evaluation.statistics.summarize` seeded with
        ``eval_seed``.
    """
    summaries: dict[str, dict[str, Any]] = {}
    for env_id in dict.fromkeys(r.env_id for r in runs):
        env_runs = [r for r in runs if r.env_id == env_id]
        expert = next((r for r in env_runs if r.kind == "expert"), None)
        per_policy: dict[str, Any] = {}
        if expert is not None:
            per_policy["expert"] = summarize(expert.episodes, n_boot=n_boot, seed=eval_seed)
        across: dict[str, Any] = {}
        for kind in learner_kinds(env_runs):
            learners = [r for r in env_runs if r.kind == kind]
            pooled = [ep for r in learners for ep in r.episodes]
            per_policy[kind] = summarize(pooled, n_boot=n_boot, seed=eval_seed)
            for r in learners:
                per_policy[r.policy] = summarize(r.episodes, n_boot=n_boot, seed=eval_seed)
            across[kind] = across_seeds(learners, expert, n_boot=n_boot, seed=eval_seed)
        per_policy["across_seeds"] = across
        summaries[env_id] = per_policy
    return summaries


# ---------------------------------------------------------------------- Markdown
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
    from fts_gym.evaluation.statistics import bootstrap_ci

    ratios = paired_time_ratio([run], expert) if expert is not None else []
    if not ratios:
        return "-"
    ci = bootstrap_ci(ratios, np.median, rng=seed)
    return _interval(float(np.median(ratios)), ci) + f" ({len(ratios)} pairs)"


def _safety_row(label: str, s: Mapping[str, Any], ratio: str) -> str:
    rates = s["rates"]
    collisions = f"{rates['collision']['k']} / {rates['collision']['n']}"
    cells = [
        _rate(rates["success"]),
        _time_to_goal(s),
        ratio,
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

    def __init__(self, runs: Sequence[PolicyRunLike], per_policy: Mapping[str, Any], eval_seed: int) -> None:
        self.runs, self.per_policy, self.eval_seed = runs, per_policy, eval_seed
        self.expert = next((r for r in runs if r.kind == "expert"), None)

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
            else across_seeds(self.learners(kind), self.expert, seed=self.eval_seed)
        )


def _safety_table(view: _EnvView) -> list[str]:
    lines = [
        "| policy | success rate [95% Wilson] | time to goal (s) | time / expert, paired median | "
        "violation rate (episodes with cost > 0) [Wilson] | violation steps, mean | "
        "min clearance (distance to obstacle - d_c) | collisions |",
        "|---|---|---|---|---|---|---|---|",
    ]
    if view.expert is not None:
        lines.append(_safety_row("Expert", view.summary(view.expert), "1 (reference)"))
    for kind in learner_kinds(view.runs):
        label, learners = kind_label(kind), view.learners(kind)
        for r in learners:
            ratio = _seed_ratio(r, view.expert, view.eval_seed)
            lines.append(_safety_row(f"{label} seed {r.train_seed}", view.summary(r), ratio))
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
    lines = ["| metric | " + " | ".join(headers) + " |", "|---|" + "---|" * len(headers)]
    lines += [
        f"| {label} | " + " | ".join(fn(name, stat) for fn in cells) + " |"
        for label, name, stat in _METRIC_ROWS
    ]
    training: tuple[tuple[str, Callable[[PolicyRunLike], str]], ...] = (
        ("training steps", lambda r: "-" if r.train_timesteps is None else str(r.train_timesteps)),
        ("train wall time (s)", lambda r: format_number(r.train_wall_time)),
    )
    for label, fn in training:
        lines.append(f"| {label} | " + " | ".join("-" if r is None else fn(r) for r in runs) + " |")
    return lines + [""]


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
    env_id: str, per_policy: Mapping[str, Any], runs: Sequence[PolicyRunLike], eval_seed: int
) -> list[str]:
    view = _EnvView([r for r in runs if r.env_id == env_id], per_policy, eval_seed)
    return [f"## {env_id}", "", *_safety_table(view), *_ratio_lines(view), *_metric_table(view)]


def comparison_markdown(
    runs: Sequence[PolicyRunLike],
    summaries: Mapping[str, Mapping[str, Any]],
    wall_time: float,
    seeds: Sequence[int],
    episodes: int,
    eval_seed: int,
    command: str | None,
) -> str:
    """The tables of comparison.md: per env, a row per policy and seed, and the IQM across seeds.

    ``summaries`` is ``{env_id: {"expert": ..., policy: ..., "across_seeds": ...}}``
    (:func:`comparison_summaries`); a per-seed summary or across-seed block it
    lacks is computed here with the same seed (``eval_seed``), so the tables
    are the same either way.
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
    ]
    for env_id, per_policy in summaries.items():
        lines += _env_section(env_id, per_policy, runs, eval_seed)
    lines += [
        "Plots: `time_to_goal.png` (distributions over the paired episodes), `learning_curves.png` "
        "(mean return and end-of-episode success of the training episodes of each PPO seed, i.e. of the stochastic "
        "policy while it learns, with the expert's deterministic level as a dashed line; the tables above are for the "
        "deterministic policies).",
        "",
    ]
    return "\n".join(lines)
