"""What one training run is: its checked plan (:class:`RunPlan`) and its outcome (:class:`TrainResult`).

:func:`fts_gym.training.train.prepare` makes the plan, :mod:`fts_gym.training.session` runs it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fts_gym.training.algorithms import Learner
from fts_gym.training.hyperparams import Hyperparams
from fts_gym.training.rundir import Checkpoint
from fts_gym.training.teacher_init import TeacherInit
from fts_gym.training.vecnorm import STATS_FILE


@dataclass
class TrainResult:
    """Outcome of :func:`train`."""

    run_dir: Path
    env_id: str
    seed: int
    num_timesteps: int
    total_timesteps: int
    wall_time: float
    resumed_from: int | None
    curve: list[dict[str, float]] = field(default_factory=list)

    @property
    def model_path(self) -> Path:
        """The final ``model.zip``."""
        return self.run_dir / "model.zip"

    @property
    def vecnormalize_path(self) -> Path:
        """The final ``vecnormalize.npz`` (absent when training did not normalize)."""
        return self.run_dir / STATS_FILE


@dataclass
class RunPlan:
    """Everything :func:`prepare` checked: what to train, where, and from which checkpoint."""

    env_id: str
    algo: str
    seed: int
    run_dir: Path
    raw: dict[str, Any]
    hp: Hyperparams
    total: int
    every: int
    env_kwargs: dict[str, Any]
    vector: bool
    start: Checkpoint | None
    progress_bar: bool = False
    safety_filter: bool = False
    init: TeacherInit | None = None
    keep_replay_buffer: bool = False

    @property
    def learner(self) -> Learner:
        """The algorithm and whether the safety filter wraps the envs."""
        return Learner(self.algo, self.safety_filter)

    @property
    def base_state(self) -> dict[str, Any]:
        """The keys every ``state.json`` and ``config.json`` of the run carry."""
        return {
            "env_id": self.env_id,
            "algo": self.algo,
            "seed": self.seed,
            "total_timesteps": self.total,
            "env_kwargs": self.env_kwargs,
            "vector": self.vector,
            "checkpoint_every": self.every,
            "safety_filter": self.safety_filter,
            **({"init": self.init.record()} if self.init is not None else {}),
        }

    @property
    def already_done(self) -> bool:
        """The newest checkpoint already holds the whole budget."""
        return self.start is not None and self.start.num_timesteps >= self.total


# ---------------------------------------------------------------------- 1. prepare
