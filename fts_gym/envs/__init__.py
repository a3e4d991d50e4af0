"""Gymnasium front ends of the fts_gym systems.

What lives here: one module per env (spaces, initial states, reward, info, validation,
rendering), :mod:`~fts_gym.envs.base` (the shared single-env implementation) and
:mod:`~fts_gym.envs.vector` (the batched front end running the same code).

Dependencies: gymnasium, NumPy, :mod:`fts_gym.systems` and :mod:`fts_gym._validation`;
nothing from controllers, evaluation or training.
"""

from fts_gym.envs.base import INFO_KEYS, FiniteTimeEnv
from fts_gym.envs.linear import LinearSystemEnv, NIntegratorEnv, random_controllable_pair
from fts_gym.envs.obstacle_reaching import ObstacleReachingEnv
from fts_gym.envs.scalar_tracking import ScalarTrackingEnv
from fts_gym.envs.unicycle_tracking import UnicycleTrackingEnv

__all__ = [
    "INFO_KEYS",
    "FiniteTimeEnv",
    "UnicycleTrackingEnv",
    "ObstacleReachingEnv",
    "NIntegratorEnv",
    "LinearSystemEnv",
    "ScalarTrackingEnv",
    "random_controllable_pair",
]
