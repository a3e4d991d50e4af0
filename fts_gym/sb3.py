"""Stable-Baselines3 adapter over the native vector envs.

Stable-Baselines3 consumes its own :class:`~stable_baselines3.common.vec_env.VecEnv`
API, not Gymnasium's ``VectorEnv``. :class:`VecEnvAdapter` runs a native
:class:`~fts_gym.envs.vector.FiniteTimeVectorEnv` in same-step autoreset mode
and translates: ``final_obs`` becomes ``info["terminal_observation"]``,
``TimeLimit.truncated`` is set for truncations, and ``is_success`` is passed
through so SB3's success-rate logging works. VecNormalize and VecMonitor work on top.

Importing this module imports stable-baselines3 (and so torch): it is part of
the ``train`` extra and is never imported by ``import fts_gym``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from fts_gym.envs.vector import FiniteTimeVectorEnv


class VecEnvAdapter(VecEnv):
    """Present a native fts_gym vector env as an SB3 ``VecEnv``.

    Parameters
    ----------
    vector_env : FiniteTimeVectorEnv
        Created with ``autoreset_mode=AutoresetMode.SAME_STEP`` (SB3 expects the
        reset observation in the same step as ``done``).

    Examples
    --------
    >>> from fts_gym.sb3 import make_sb3_vec_env
    >>> venv = make_sb3_vec_env("fts_gym/LinearSystem-v0", n_envs=8, seed=0)
    >>> obs = venv.reset()
    >>> obs.shape
    (8, 2)
    """

    def __init__(self, vector_env: FiniteTimeVectorEnv) -> None:
        base = getattr(vector_env, "unwrapped", vector_env)
        if not isinstance(base, FiniteTimeVectorEnv):
            raise TypeError(
                f"VecEnvAdapter needs an fts_gym native vector env (gym.make_vec(id, vectorization_mode='vector_entry_point')), got {vector_env!r}"
            )
        if base.autoreset_mode is not AutoresetMode.SAME_STEP:
            raise ValueError(
                f"VecEnvAdapter needs autoreset_mode=AutoresetMode.SAME_STEP, got {base.autoreset_mode}; "
                "use make_sb3_vec_env(env_id, n_envs) or gym.make_vec(..., autoreset_mode=AutoresetMode.SAME_STEP)"
            )
        self.vector_env = base
        # Reset and step the env as given, so vector wrappers (SafetyFilterVector) act; attributes come from the base.
        self._stepped: Any = vector_env
        super().__init__(base.num_envs, base.single_observation_space, base.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = [s for s in self._seeds] if any(s is not None for s in self._seeds) else None
        options = self._options[0] if self._options else {}
        if not all(
            o.keys() == options.keys() and all(np.array_equal(o[k], options[k]) for k in o)
            for o in self._options[1:]
        ):
            raise ValueError(
                "VecEnvAdapter: per-env reset options differ; pass one options dict (its initial_state may hold one row per env)"
            )
        obs, infos = self._stepped.reset(seed=seeds, options=options or None)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return np.ascontiguousarray(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async must be called before step_wait")
        obs, rewards, terminated, truncated, info = self._stepped.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        success = info["is_success"]
        infos: list[dict[str, Any]] = [
            {"is_success": bool(s), "cost": float(c)} for s, c in zip(success.tolist(), info["cost"].tolist())
        ]
        if dones.any():
            final_obs = info["final_obs"]
            final_success = info["final_info"]["is_success"]
            final_cost = info["final_info"]["cost"]  # the ended step's cost (PPO-Lagrangian reads it)
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = final_obs[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                infos[i]["is_success"] = bool(final_success[i])
                infos[i]["cost"] = float(final_cost[i])
        return np.ascontiguousarray(obs), rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self._stepped.close()

    # The attribute plumbing SB3 uses (VecNormalize, callbacks, evaluation helpers).
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of each sub-env in ``indices``.

        A task parameter redrawn per episode (ObstacleReaching's ``goal`` and
        ``obstacle`` with ``randomize_layout=True``) reads as one row per
        sub-env on the vector env; each index gets its own row. Everything
        else is shared by the sub-envs and repeated.
        """
        value = getattr(self.vector_env, attr_name)
        if self.vector_env.is_per_episode(attr_name):
            return [value[i] for i in self._indices(indices)]
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(
            f"VecEnvAdapter: sub-envs of a native vector env share their parameters; cannot set {attr_name!r} per env"
        )

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call ``method_name`` once on the shared task model (not the batch) and repeat its result per index.

        The sub-envs of a native vector env have no objects of their own: a
        method that would change one sub-env cannot be offered per index.
        """
        result = getattr(self.vector_env.unwrapped_model, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]


def make_sb3_vec_env(env_id: str, n_envs: int, seed: int | None = None, **env_kwargs: Any) -> VecEnvAdapter:
    """Build the native vector env of ``env_id`` with ``n_envs`` sub-envs as an SB3 ``VecEnv``.

    Parameters
    ----------
    env_id : str
        A registered fts_gym id.
    n_envs : int
        Number of parallel sub-envs.
    seed : int, optional
        Seed of the first reset (sub-env ``i`` gets ``seed + i``).
    **env_kwargs
        Constructor arguments of the env (and ``max_episode_steps``).
    """
    venv = gym.make_vec(
        env_id,
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
        **env_kwargs,
    )
    adapter = VecEnvAdapter(venv)  # type: ignore[arg-type]  # make_vec returns the registered FiniteTimeVectorEnv
    if seed is not None:
        adapter.seed(seed)
    return adapter
