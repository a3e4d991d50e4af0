"""Deterministic evaluation success of a run's saved checkpoints: the evaluation learning curve.

Training success (``curve.csv``) counts the stochastic training episodes;
:func:`checkpoint_success_curve` evaluates every complete checkpoint
(``checkpoints/step_*``, model and normalization statistics, digests verified)
deterministically on a fixed set of episodes, reset seeds ``CURVE_EVAL_SEED + i``,
disjoint from the comparison's (``EVAL_SEED + i``), the tuning's and the
training envs'. Unfiltered learners run batched on the native vector env.

Each row also records the fraction of those episodes with a constraint violation
(``violation_rate``, episodes with ``cost > 0``), which the cost-aware selection uses.

These episodes are also the validation set of the comparison's model selection
(:func:`select_checkpoint`, rl-zoo3's "best model" convention): ``fts-gym compare``
and ``fts-gym export`` evaluate the latest checkpoint with the highest validation
success, which is the final model whenever the final model is among the best, and
the tables name the checkpoint and the final model's validation success beside it.
``checkpoint="final"`` evaluates the final model whatever its validation success;
``checkpoint="safe"`` (the default of cost-aware learners such as ``ppo_pid_lagrangian``,
:func:`learner_selection`) picks the same way among the checkpoints without a violating
validation episode. :func:`evaluated_checkpoint` is the pick of a run, which ``teachers`` and
``robustness`` load too.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.evaluation import evaluate, make_env
from fts_gym.training.algorithms import ALGORITHMS
from fts_gym.training.predictor import checkpoint_predictor
from fts_gym.training.rundir import final_model, list_checkpoints
from fts_gym.training.safe_load import run_config
from fts_gym.wrappers import SafetyFilter

#: Reset seed of evaluation-curve episode 0 (far from EVAL_SEED = 1e6, the tuning seeds 5e8 and training seeds).
CURVE_EVAL_SEED = 900_000_000
#: Episodes per checkpoint.
CURVE_EPISODES = 20
#: Which checkpoint of a run the comparison evaluates (:func:`select_checkpoint`).
CHECKPOINT_SELECTIONS = ("validation", "final", "safe")


def evaluation_env(env_id: str, safety_filter: bool) -> Any:
    """``make_env(env_id)``, behind :class:`~fts_gym.wrappers.SafetyFilter` when asked."""

    env = make_env(env_id)
    if not safety_filter:
        return env

    return SafetyFilter(env)


def checkpoint_success_curve(
    run_dir: str | os.PathLike[str], episodes: int | None = None, seed: int = CURVE_EVAL_SEED
) -> list[dict[str, Any]]:
    """``[{"num_timesteps", "success_rate", "violation_rate", "episodes", "eval_seed"}, ...]``, one per checkpoint, oldest first.

    ``episodes`` defaults to the run's algorithm's
    :attr:`~fts_gym.training.algorithms.Algorithm.validation_episodes` (:data:`CURVE_EPISODES`,
    100 for the cost-aware learners, enough to tell a checkpoint that violates in a few percent
    of the episodes from one that does not).

    In a finished run the curve ends with the final model: checkpoints past it (a resume to a
    larger budget that was interrupted) are left out, and the final model is evaluated as a row
    of its own when no intact checkpoint has its steps (its normally identical copy is missing
    or fails its digests), so :func:`select_checkpoint` always compares against the final model.

    Raises
    ------
    ValueError
        ``episodes`` is not an integer >= 1, or a checkpoint cannot be loaded.
    """

    if episodes is None:
        entry = ALGORITHMS.get(str(run_config(run_dir).get("algo", "ppo")))
        episodes = entry.validation_episodes if entry is not None else CURVE_EPISODES
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    path = Path(run_dir)
    env_id = run_config(path)["env_id"]
    candidates = list_checkpoints(path)
    done = final_model(path)
    if done is not None:
        candidates = [c for c in candidates if c.num_timesteps <= done.num_timesteps]
        if not candidates or candidates[-1].num_timesteps != done.num_timesteps:
            candidates.append(done)
    rows = []
    for checkpoint in candidates:
        predictor = checkpoint_predictor(path, checkpoint)
        if predictor.safety_filter:
            env = evaluation_env(env_id, True)
            try:
                results = evaluate(predictor, env, episodes, seed=seed)
            finally:
                env.close()
        else:
            results = evaluate(predictor, env_id, episodes, seed=seed, batched=True)
        rows.append(
            {
                "num_timesteps": checkpoint.num_timesteps,
                "success_rate": float(np.mean([ep.success for ep in results])),
                "violation_rate": float(np.mean([ep.cost > 0 for ep in results])),
                "episodes": episodes,
                "eval_seed": seed,
            }
        )
    return rows


def check_checkpoint_selection(selection: str) -> None:
    """``ValueError`` naming the value unless ``selection`` is one of :data:`CHECKPOINT_SELECTIONS`."""
    if selection not in CHECKPOINT_SELECTIONS:
        raise ValueError(f"checkpoint selection must be one of {CHECKPOINT_SELECTIONS}, got {selection!r}")


def select_checkpoint(eval_curve: Sequence[Mapping[str, Any]], selection: str = "validation") -> int | None:
    """Steps of the checkpoint to evaluate: the latest one with the highest validation success.

    ``eval_curve`` is :func:`checkpoint_success_curve`'s list (any order). Ties go to
    the most trained checkpoint, so a run whose final checkpoint is among the best keeps
    its final model. ``None`` (evaluate the final model) when the curve is empty or
    ``selection`` is ``"final"``.

    ``"safe"`` (cost-aware, the default of learners whose
    :attr:`~fts_gym.training.algorithms.Algorithm.checkpoint_selection` says so): the same
    pick among the checkpoints with no violating validation episode (``violation_rate`` 0);
    when every checkpoint violates, among those with the fewest violating episodes. Rows
    without a ``violation_rate`` count as violating; a curve with none is picked as by
    ``"validation"``.

    Raises
    ------
    ValueError
        ``selection`` is not one of :data:`CHECKPOINT_SELECTIONS`.
    """
    check_checkpoint_selection(selection)
    if selection == "final" or not eval_curve:
        return None
    rows = list(eval_curve)
    if selection == "safe" and any("violation_rate" in row for row in rows):
        violations = [float(row.get("violation_rate", np.inf)) for row in rows]
        rows = [row for row, v in zip(rows, violations, strict=True) if v == min(violations)]
    best = max(rows, key=lambda row: (float(row["success_rate"]), int(row["num_timesteps"])))
    return int(best["num_timesteps"])


def learner_selection(run_dir: str | os.PathLike[str], selection: str = "validation") -> str:
    """``selection``, except that ``"validation"`` becomes the run's algorithm's own rule.

    That rule is :attr:`~fts_gym.training.algorithms.Algorithm.checkpoint_selection` of the
    ``algo`` in the run's ``config.json``: ``"validation"`` for every algorithm but the
    cost-aware ones (``"safe"``).

    Raises
    ------
    ValueError
        ``selection`` is not one of :data:`CHECKPOINT_SELECTIONS`.
    """

    check_checkpoint_selection(selection)
    if selection != "validation":
        return selection
    entry = ALGORITHMS.get(str(run_config(run_dir).get("algo", "ppo")))
    return entry.checkpoint_selection if entry is not None else selection


def selected_checkpoint(
    run_dir: str | os.PathLike[str], eval_curve: Sequence[Mapping[str, Any]], selection: str = "validation"
) -> Any:
    """The :class:`~fts_gym.training.rundir.Checkpoint` of ``run_dir`` that :func:`select_checkpoint` picks.

    Rows past the final model's steps are ignored; ``"validation"`` is the run's algorithm's
    own rule (:func:`learner_selection`). The final model when the pick is the final
    step (the same weights as its last checkpoint), when nothing is picked, or when
    ``selection`` is ``"final"``.

    Raises
    ------
    ValueError
        The run has no finished model, or the picked checkpoint is no longer on disk intact.
    """

    done = final_model(run_dir)
    if done is None:
        raise ValueError(f"no finished model in {str(run_dir)!r}")
    rows = [row for row in eval_curve if int(row["num_timesteps"]) <= done.num_timesteps]
    steps = select_checkpoint(rows, learner_selection(run_dir, selection))
    if steps is None or steps == done.num_timesteps:
        return done
    for checkpoint in list_checkpoints(run_dir):
        if checkpoint.num_timesteps == steps:
            return checkpoint
    raise ValueError(
        f"checkpoint at {steps} steps of {str(run_dir)!r} is missing or its digests do not match"
    )


def evaluated_checkpoint(
    run_dir: str | os.PathLike[str], selection: str = "validation"
) -> tuple[Any, list[dict[str, Any]]]:
    """The checkpoint ``fts-gym compare`` evaluates for ``run_dir`` with ``selection``, and the curve that picked it.

    :func:`checkpoint_success_curve` (nothing to evaluate for ``"final"``), then
    :func:`selected_checkpoint`: the commands that load a trained run to evaluate it
    (``compare``, ``export``, ``teachers``, ``robustness``) go through these two calls.

    Raises
    ------
    ValueError
        ``selection`` is not one of :data:`CHECKPOINT_SELECTIONS`, the run has no finished
        model, or a checkpoint cannot be loaded.
    """

    check_checkpoint_selection(selection)  # before any evaluation
    if final_model(run_dir) is None:
        raise ValueError(f"no finished model in {str(run_dir)!r}")
    eval_curve = [] if selection == "final" else checkpoint_success_curve(run_dir)
    return selected_checkpoint(run_dir, eval_curve, selection), eval_curve


def checkpoint_label(run_dir: str | os.PathLike[str], checkpoint: Any) -> str:
    """Which model of a run ``checkpoint`` is, for a command's output: ``"final model (N steps)"`` or ``"checkpoint step_N of M steps"``."""

    done = final_model(run_dir)
    if done is not None and checkpoint.num_timesteps == done.num_timesteps:
        return f"final model ({done.num_timesteps} steps)"
    total = "" if done is None else f" of {done.num_timesteps}"
    return f"checkpoint {checkpoint.path.name}{total} steps"
