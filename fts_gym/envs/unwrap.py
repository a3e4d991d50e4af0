"""The env inside wrappers and vector envs: what an expert, a bracket or a filter reads its parameters from.

:func:`base_env` walks Gymnasium wrappers, Gymnasium and SB3 vector envs and their wrappers
down to the single :class:`~fts_gym.envs.base.FiniteTimeEnv` that holds the task's
parameters, refusing layers that change the observations (the paper's controllers read
the env's own coordinates).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.vector import VectorObservationWrapper

#: Class attribute by which an observation wrapper declares that it keeps the env's observation
#: coordinates (e.g. additive noise or a delay), so that an expert may still read them.
KEEPS_OBSERVATION_COORDINATES = "keeps_observation_coordinates"


def refuse_observation_change(layer: Any, owner: str = "make_expert") -> None:
    """Raise if ``layer`` changes observations (the paper's controllers need the env's own ones).

    Refused: Gymnasium ``ObservationWrapper`` / ``VectorObservationWrapper`` (e.g.
    ``NormalizeObservation``, ``TransformObservation``) unless their class sets
    ``keeps_observation_coordinates = True``, and SB3 ``VecNormalize`` with ``norm_obs``.
    """
    name = type(layer).__name__
    if getattr(layer, "norm_obs", False):  # SB3 VecNormalize
        raise ValueError(
            f"{owner}: {name} normalizes observations; the paper's controllers need the raw ones "
            "(build the expert from the env inside it, e.g. make_expert(venv.venv))"
        )
    changes = isinstance(layer, (gym.ObservationWrapper, VectorObservationWrapper))
    if changes and not getattr(type(layer), KEEPS_OBSERVATION_COORDINATES, False):
        raise ValueError(
            f"{owner}: {name} changes the observations, and the paper's controllers need the env's own "
            f"coordinates; build the expert from the env inside the wrapper and feed it the unwrapped "
            f"observations (or set {KEEPS_OBSERVATION_COORDINATES} = True on a wrapper that keeps them)"
        )


def observation_space_of(layer: Any) -> Any:
    """One env's observation space at ``layer`` (single env, Gymnasium vector env or SB3 VecEnv)."""
    return getattr(layer, "single_observation_space", None) or getattr(layer, "observation_space", None)


def base_env(env: Any, owner: str = "make_expert") -> Any:
    """The single :class:`~fts_gym.envs.base.FiniteTimeEnv` holding the task parameters.

    Walks Gymnasium wrappers (``env``), SB3 ``VecEnvWrapper`` chains (``venv``) and
    :class:`fts_gym.sb3.VecEnvAdapter` (``vector_env``) down to the env, refusing layers
    that change observations (:func:`refuse_observation_change`, and any layer whose
    observation space differs from the env's); then takes fts_gym's native vector env
    (``unwrapped_model``), sub-env 0 of Gymnasium's ``SyncVectorEnv`` / SB3's
    ``DummyVecEnv`` (``envs``), or, for Gymnasium's ``AsyncVectorEnv``, whose sub-envs
    live in other processes, a local copy built from ``env_fns[0]`` (as ``AsyncVectorEnv``
    itself does for its spaces) and closed again.
    """
    layers = []
    for _ in range(64):
        refuse_observation_change(env, owner)
        layers.append(env)
        inner = getattr(env, "venv", None) or getattr(env, "vector_env", None)
        if inner is None and isinstance(env, (gym.Wrapper, gym.vector.VectorWrapper)):
            inner = env.env
        if inner is None:
            break
        env = inner
    model = getattr(env, "unwrapped_model", None)  # fts_gym's native vector env
    if model is not None:
        base = model
    elif getattr(env, "envs", None):  # SyncVectorEnv, SB3 DummyVecEnv
        base = base_env(env.envs[0], owner)
    elif isinstance(env, gym.vector.AsyncVectorEnv):
        local = env.env_fns[0]()
        try:
            base = base_env(local, owner)
        finally:
            local.close()
    else:
        base = getattr(env, "unwrapped", env)
    space = getattr(base, "observation_space", None)
    for layer in layers:
        seen = observation_space_of(layer)
        if space is not None and seen is not None and seen != space:
            raise ValueError(
                f"{owner}: {type(layer).__name__} has observation space {seen}, not the env's {space}; "
                "the paper's controllers need the env's own observations"
            )
    return base
