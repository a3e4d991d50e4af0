"""Gymnasium front ends of the fts_gym systems.

What lives here: one module per env (spaces, initial states, reward, info, validation,
rendering, and its native vector env), :mod:`~fts_gym.envs.base` (the shared single-env
implementation), :mod:`~fts_gym.envs.vector` (the batched front end running the same code),
:mod:`~fts_gym.envs.registry` (the task records and their registry) and
:mod:`~fts_gym.envs.unwrap` (finding the env inside wrappers and vector envs).

The env classes of the registered tasks are attributes of this package
(``from fts_gym.envs import NIntegratorEnv``), looked up in the registry.

Dependencies: gymnasium, NumPy, :mod:`fts_gym.systems` and :mod:`fts_gym.core`;
nothing from controllers, evaluation or training.
"""

from typing import Any

from fts_gym.envs.base import INFO_KEYS, FiniteTimeEnv
from fts_gym.envs.registry import env_class_named
from fts_gym.envs.vector import FiniteTimeVectorEnv


def __getattr__(name: str) -> Any:
    """The env class ``name`` of a registered task (``fts_gym.envs.LinearSystemEnv``)."""
    try:
        return env_class_named(name)
    except AttributeError:
        raise AttributeError(f"module 'fts_gym.envs' has no attribute {name!r}") from None


__all__ = ["INFO_KEYS", "FiniteTimeEnv", "FiniteTimeVectorEnv"]
