"""Evaluation: one definition of every metric, used for experts and PPO alike.

What lives where
----------------
``metrics``
    One function per metric (:func:`time_to_goal`,
    ``success``, ``return``, ``cost``, ``min_clearance``, ``collision``,
    ``effort``, ``saturation``, ``chattering``, ``final_error``,
    ``residual_error``, ``settling_time_bound``), each with its meaning in the
    benchmark; :data:`METRICS`, :data:`CSV_COLUMNS`; :class:`EpisodeResult` and
    :func:`episode_result`, which applies them all to one episode's recorded
    :class:`EpisodeSamples`.
``rollouts``
    Policy adapters (:class:`CallablePolicy`, :func:`as_predictor`), one
    episode on a single env (:func:`run_episode`), paired evaluation of many
    (:func:`evaluate`, :func:`evaluate_expert`; single env or batched) and
    :class:`Trajectory` (samples kept for plots).
``environments``
    The envs an evaluation runs on: :func:`make_env`, :func:`make_vector_env`,
    :func:`make_expert_env`, :func:`default_horizon`, :func:`horizon_steps`.
``batched``
    The same episodes in lock step on the native vector env
    (``evaluate(..., batched=True)``; :func:`run_batch`, :func:`iter_batches`,
    :func:`make_vector_env`): one policy call per step for the whole batch, the
    same results bit for bit for the experts.
``statistics``
    All from SciPy: :func:`bootstrap_ci` (:func:`scipy.stats.bootstrap`;
    percentile for medians, BCa for means), :func:`wilson_ci` (Wilson score
    intervals of rates, ``scipy.stats.binomtest``), :func:`iqm`
    (``scipy.stats.trim_mean(x, 0.25)``), :func:`stratified_iqm` (the IQM across
    training seeds with a bootstrap that resamples episodes within each seed)
    and :func:`summarize` (success, violation and collision rates with Wilson
    intervals; per-metric median and mean with bootstrap intervals).
``comparison``
    The expert-versus-learner summaries and Markdown of ``fts-gym compare``: a
    row per training seed, the IQM across seeds (:func:`across_seeds`,
    :func:`comparison_summaries`, :func:`comparison_markdown`) and the paired
    time ratio (:func:`paired_time_ratio`).
``reporting``
    ``episodes.csv`` / ``summary.json`` writing and reading, the baseline runner
    (:func:`run_baseline`), the text table of ``fts-gym baseline``
    (:func:`format_table`), and the CSV and plots of ``fts-gym compare`` (it
    re-exports the ``comparison`` functions).

Pairing: episode ``i`` of :func:`evaluate` is reset with ``seed + i``, so two
policies evaluated with the same seed start every episode from the same state.

Imports
-------
Dependencies point one way: systems <- envs <- wrappers <- controllers <-
optimal/evaluation <- training <- cli. This package imports NumPy, the
low helpers :mod:`fts_gym.core.io` and :mod:`fts_gym.core.text`, and (inside functions)
gymnasium, the env registry and :func:`fts_gym.make_expert`; never
:mod:`fts_gym.training`, :mod:`fts_gym.benchmark.plots` or :mod:`fts_gym.cli`.
Inside it: environments, metrics <- rollouts <- batched (which ``evaluate``
imports when called), statistics <- comparison <- reporting. matplotlib is
imported only inside :func:`~fts_gym.benchmark.reporting.write_plots`.
"""

from __future__ import annotations

from fts_gym.core.text import short_name
from fts_gym.evaluation.batched import iter_batches, run_batch
from fts_gym.evaluation.comparison import across_seeds, comparison_summaries, paired_time_ratio
from fts_gym.evaluation.environments import (
    default_horizon,
    horizon_steps,
    make_env,
    make_expert_env,
    make_vector_env,
)
from fts_gym.evaluation.metrics import (
    CSV_COLUMNS,
    METRICS,
    EpisodeResult,
    EpisodeSamples,
    Trajectory,
    episode_result,
    residual_error,
    time_to_goal,
    total_variation_rate,
)
from fts_gym.evaluation.policies import CallablePolicy, as_predictor
from fts_gym.evaluation.rollouts import evaluate, evaluate_expert, run_episode
from fts_gym.evaluation.statistics import bootstrap_ci, iqm, stratified_iqm, summarize, wilson_ci

__all__ = [
    "METRICS",
    "CSV_COLUMNS",
    "CallablePolicy",
    "as_predictor",
    "Trajectory",
    "EpisodeResult",
    "EpisodeSamples",
    "episode_result",
    "time_to_goal",
    "total_variation_rate",
    "residual_error",
    "run_episode",
    "make_env",
    "default_horizon",
    "evaluate",
    "evaluate_expert",
    "iter_batches",
    "run_batch",
    "make_vector_env",
    "horizon_steps",
    "make_expert_env",
    "short_name",
    "bootstrap_ci",
    "wilson_ci",
    "iqm",
    "stratified_iqm",
    "summarize",
    "across_seeds",
    "comparison_summaries",
    "paired_time_ratio",
]
