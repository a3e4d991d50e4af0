"""Deterministic evaluation success of a run's saved checkpoints: the evaluation learning curve.

Training success (``curve.csv``) counts the stochastic training episodes;
:func:`checkpoint_success_curve` evaluates every complete checkpoint
(``checkpoints/step_*``, model and normalization statistics, digests verified)
deterministically on a fixed set of episodes, reset seeds ``CURVE_EVAL_SEED + i``,
disjoint from the comparison's (``EVAL_SEED + i``), the tuning's and the
training envs'. Unfiltered learners run batched on the native vector env.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

#: Reset seed of evaluation-curve episode 0 (far from EVAL_SEED = 1e6, the tuning seeds 5e8 and training seeds).
CURVE_EVAL_SEED = 900_000_000
#: Episodes per checkpoint.
CURVE_EPISODES = 20


def checkpoint_success_curve(
    run_dir: str | os.PathLike[str], episodes: int = CURVE_EPISODES, seed: int = CURVE_EVAL_SEED
) -> list[dict[str, Any]]:
    """``[{"num_timesteps", "success_rate", "episodes", "eval_seed"}, ...]``, one per checkpoint, oldest first.

    Raises
    ------
    ValueError
        ``episodes`` is not an integer >= 1, or a checkpoint cannot be loaded.
    """
    from fts_gym.evaluation import evaluate
    from fts_gym.training.compare_jobs import _evaluation_env
    from fts_gym.training.predictor import checkpoint_predictor
    from fts_gym.training.rundir import list_checkpoints
    from fts_gym.training.safe_load import run_config

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    path = Path(run_dir)
    env_id = run_config(path)["env_id"]
    rows = []
    for checkpoint in list_checkpoints(path):
        predictor = checkpoint_predictor(path, checkpoint)
        if predictor.safety_filter:
            env = _evaluation_env(env_id, True)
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
                "episodes": episodes,
                "eval_seed": seed,
            }
        )
    return rows
