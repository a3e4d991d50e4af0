"""stable-baselines3 glue: PPO training with crash-safe resume, the expert-versus-PPO comparison, a job runner.

Importing this package imports nothing heavy; :mod:`torch` and
:mod:`stable_baselines3` load when a function that needs them runs
(``import fts_gym`` never imports torch).
"""

from fts_gym.training.jobs import JobRunner, LocalProcessRunner, SerialRunner, make_runner
from fts_gym.training.train import TrainResult, list_checkpoints, newest_checkpoint, run_dir_for, train

__all__ = [
    "JobRunner",
    "LocalProcessRunner",
    "SerialRunner",
    "TrainResult",
    "list_checkpoints",
    "make_runner",
    "newest_checkpoint",
    "run_dir_for",
    "train",
]
