"""The envs an evaluation runs on: ``gym.make`` and ``gym.make_vec`` of an id, with an episode length in seconds.

:func:`make_env` (single env), :func:`make_vector_env` (the native vector env
of the batched path), :func:`make_expert_env` (an env and the paper's
controller for it), :func:`default_horizon` and :func:`horizon_steps`. gymnasium
and the env registry are imported inside the functions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from fts_gym.envs.registry import UnknownTaskError, get_task
from fts_gym.tasks.experts import make_expert

#: Reset seed of episode 0 of the comparison's evaluations: episode i of every policy starts from
#: ``EVAL_SEED + i`` (far from the training seeds' env seeds and the baselines' ``0 + i``).
EVAL_SEED = 1_000_000
#: Evaluation episodes per policy in the committed comparison.
EVAL_EPISODES = 100
#: Version of the scoring protocol (:mod:`fts_gym.evaluation.protocol`), written on every card and
#: in the key of the shipped brackets (:mod:`fts_gym.evaluation.shipped_brackets`).
PROTOCOL = 1


def make_env(env_id: str, env_kwargs: Mapping[str, Any] | None = None, horizon: float | None = None) -> Any:
    """``gym.make(env_id, **env_kwargs)``, optionally with an episode length of ``horizon`` seconds.

    Parameters
    ----------
    env_id : str
        A registered id (``fts_gym.ENV_IDS``).
    env_kwargs : mapping, optional
        Constructor arguments.
    horizon : float, optional
        Episode length in seconds: ``max_episode_steps = round(horizon / dt)``
        with the env's ``dt``. Default: the registry's step count (its length in
        seconds then scales with ``dt``).

    Notes
    -----
    The task's :attr:`~fts_gym.envs.registry.TaskRecord.protocol_kwargs` (MultiObstacleReaching's
    held-out ``layouts="test"``) apply beneath ``env_kwargs``: every evaluation scores on the
    protocol's envs unless the caller names another value (``{"layouts": "train"}``).
    """
    import gymnasium as gym

    kwargs = protocol_env_kwargs(env_id, env_kwargs)
    env: Any = gym.make(env_id, **kwargs)
    if horizon is None:
        return env
    steps = horizon_steps(horizon, env.unwrapped.dt)
    env.close()
    return gym.make(env_id, max_episode_steps=steps, **kwargs)


def protocol_env_kwargs(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``env_kwargs`` over the task's protocol kwargs (:attr:`~fts_gym.envs.registry.TaskRecord.protocol_kwargs`)."""
    try:
        base = dict(get_task(env_id).protocol_kwargs)
    except UnknownTaskError:  # gym.make reports an unknown id in its own words
        base = {}
    return {**base, **dict(env_kwargs or {})}


def horizon_steps(horizon: Any, dt: float) -> int:
    """``max(1, round(horizon / dt))``: the step count of an episode of ``horizon`` seconds.

    Raises
    ------
    ValueError
        ``horizon`` is not a finite number of seconds > 0.
    """
    if not (isinstance(horizon, (int, float)) and math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon must be a number of seconds > 0, got {horizon!r}")
    return max(1, int(round(horizon / dt)))


def default_horizon(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> float:
    """Episode length in seconds of ``gym.make(env_id, **env_kwargs)``: registry steps times ``dt``."""
    env = make_env(env_id, env_kwargs)
    try:
        return float(env.spec.max_episode_steps * env.unwrapped.dt)
    finally:
        env.close()


def make_expert_env(
    env_id: str,
    env_kwargs: Mapping[str, Any] | None = None,
    gains: Mapping[str, Any] | None = None,
    horizon: float | None = None,
) -> tuple[Any, Any]:
    """Return ``(env, expert)``: :func:`make_env` and ``fts_gym.make_expert(env, **gains)`` on it.

    The env is closed again if the expert cannot be built (bad gains).
    """

    env = make_env(env_id, env_kwargs, horizon)
    try:
        return env, make_expert(env, **dict(gains or {}))
    except BaseException:
        env.close()
        raise


def make_vector_env(
    env_id: str, num_envs: int, env_kwargs: Mapping[str, Any] | None = None, horizon: float | None = None
) -> Any:
    """``gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point", **env_kwargs)``.

    ``horizon`` (seconds) sets ``max_episode_steps = round(horizon / dt)`` as
    :func:`make_env` does for the single env, and the task's protocol kwargs apply as there.
    """
    import gymnasium as gym

    kwargs = protocol_env_kwargs(env_id, env_kwargs)
    venv: Any = gym.make_vec(
        env_id, num_envs=int(num_envs), vectorization_mode="vector_entry_point", **kwargs
    )
    if horizon is None:
        return venv
    steps = horizon_steps(horizon, venv.dt)
    venv.close()
    return gym.make_vec(
        env_id,
        num_envs=int(num_envs),
        vectorization_mode="vector_entry_point",
        max_episode_steps=steps,
        **kwargs,
    )
