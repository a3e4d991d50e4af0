"""stable-baselines3 glue: PPO training with crash-safe resume, the expert-versus-PPO comparison, a job runner.

Importing this package imports nothing heavy; :mod:`torch` and
:mod:`stable_baselines3` load when a function that needs them runs
(``import fts_gym`` never imports torch).

Modules: :mod:`~fts_gym.training.hyperparams` (the rl-zoo3 file, parsed without
``eval``), :mod:`~fts_gym.training.rundir` (checkpoints on disk),
:mod:`~fts_gym.training.vecnorm` (normalization statistics as arrays),
:mod:`~fts_gym.training.train` (``train``: prepare, start or resume, train,
finish), :mod:`~fts_gym.training.compare`, :mod:`~fts_gym.training.predictor`,
:mod:`~fts_gym.training.jobs`, :mod:`~fts_gym.training.safe_load` (SB3 zips loaded without
unpickling), :mod:`~fts_gym.training.export` (runs as weights-only policies),
:mod:`~fts_gym.training.compare_pretrained` (``compare --pretrained``),
:mod:`~fts_gym.training.checkpoint_eval` (evaluation learning curves). The training function is
``fts_gym.training.train.train``; the package does not re-export it, so that
``fts_gym.training.train`` is always the module.
"""

from fts_gym.training.backends import make_runner
from fts_gym.training.jobs import JobRunner, LocalProcessRunner, SerialRunner
from fts_gym.training.plan import TrainResult
from fts_gym.training.rundir import list_checkpoints, newest_checkpoint, run_dir_for

__all__ = [
    "JobRunner",
    "LocalProcessRunner",
    "SerialRunner",
    "TrainResult",
    "list_checkpoints",
    "make_runner",
    "newest_checkpoint",
    "run_dir_for",
]
