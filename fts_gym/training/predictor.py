"""A trained model (PPO, SAC, PPO-Lagrangian) as a policy that takes raw env observations, like the experts."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.training.algorithms import algorithm
from fts_gym.training.rundir import final_model
from fts_gym.training.safe_load import load_run_model
from fts_gym.training.vecnorm import VecNormalizeStats


class NormalizedPredictor:
    """SB3's ``PolicyPredictor`` protocol over a model trained behind ``VecNormalize``.

    ``predict`` normalizes the raw observation with the saved running statistics
    (``(obs - mean) / sqrt(var + eps)``, clipped to ``clip_obs``, exactly
    :meth:`VecNormalize.normalize_obs`) and passes it to ``model.predict``. The
    statistics are frozen: evaluation does not update them.

    Parameters
    ----------
    model : stable_baselines3.PPO, SAC or PPOLagrangian
        The trained model.
    vecnormalize : VecNormalizeStats, VecNormalize or None
        The statistics saved beside the model (``None`` if training did not
        normalize): anything with ``norm_obs`` and ``normalize_obs``.
    name : str
        Label used in result tables.
    algo : str
        The algorithm that trained it (:data:`fts_gym.training.algorithms.ALGORITHMS`).
    safety_filter : bool
        It was trained behind the safety filter (evaluate it behind the filter too).
    """

    def __init__(
        self,
        model: Any,
        vecnormalize: Any | None,
        name: str = "ppo",
        algo: str = "ppo",
        safety_filter: bool = False,
    ) -> None:
        self.model = model
        self.algo = algo
        self.safety_filter = safety_filter
        self.vecnormalize = vecnormalize
        if vecnormalize is not None and hasattr(vecnormalize, "training"):
            vecnormalize.training = False
        self.name = name

    def normalize(self, observation: Any) -> np.ndarray:
        """Raw observation(s) -> the model's input."""
        obs = np.asarray(observation, dtype=np.float64)
        if self.vecnormalize is None or not self.vecnormalize.norm_obs:
            return obs
        return self.vecnormalize.normalize_obs(obs)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Action(s) in ``[-1, 1]^m`` for raw observation(s), single ``(n,)`` or batched ``(k, n)``."""
        action, _ = self.model.predict(self.normalize(observation), deterministic=deterministic)
        return action, None

    def __call__(self, observation: Any) -> np.ndarray:
        return self.predict(observation)[0]

    def __repr__(self) -> str:
        return f"NormalizedPredictor({self.name!r})"


def load_predictor(run_dir: str | os.PathLike[str], name: str | None = None) -> NormalizedPredictor:
    """Load the finished model of a run directory (``model.zip`` + ``vecnormalize.npz``).

    The model class is the one of the algorithm the run's ``state.json`` records
    (``algo``, ``"ppo"`` for runs made before there was a choice), from
    :mod:`fts_gym.training.algorithms`: ``PPO``, ``SAC`` or ``PPOLagrangian``.

    The run must be complete: ``state.json`` says done and records the SHA-256
    of both files, which must match (so a model and statistics from different
    steps are never paired). The statistics are plain arrays; ``model.zip`` is
    SB3's format, whose cloudpickled entries are replaced by trusted objects
    (:func:`fts_gym.training.safe_load.load_run_model`): nothing in the folder is unpickled.

    Raises
    ------
    ValueError
        The directory holds no finished model, its files do not match, or it records an unknown algo.
    """

    path = Path(run_dir)
    done = final_model(path)
    if done is None:
        raise ValueError(
            f"no finished model in {str(path)!r} (model.zip with a state.json whose digests match; "
            "run or resume `fts-gym train` first)"
        )
    return checkpoint_predictor(path, done, name)


def checkpoint_predictor(
    run_dir: str | os.PathLike[str], checkpoint: Any, name: str | None = None
) -> NormalizedPredictor:
    """A verified checkpoint (:class:`~fts_gym.training.rundir.Checkpoint`) of ``run_dir`` as a predictor.

    ``checkpoint`` is one of :func:`~fts_gym.training.rundir.list_checkpoints` or
    :func:`~fts_gym.training.rundir.final_model` (digests already checked); the model is
    loaded with the run's ``config.json`` hyperparameters and env spaces, nothing unpickled.
    """
    import torch

    torch.set_num_threads(1)
    path = Path(run_dir)
    algo = checkpoint.state.get("algo", "ppo")
    try:
        algorithm(algo)
    except ValueError as exc:
        raise ValueError(f"run {str(path)!r}: {exc}") from None
    model = load_run_model(path, checkpoint.model_path)
    vecnorm_path = checkpoint.vecnormalize_path
    vecnorm = VecNormalizeStats.load(vecnorm_path) if vecnorm_path.is_file() else None
    filtered = bool(checkpoint.state.get("safety_filter", False))
    return NormalizedPredictor(model, vecnorm, name or f"{algo}[{path.name}]", algo, filtered)
