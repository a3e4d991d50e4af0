"""Gymnasium front ends of the fts_gym systems."""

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
