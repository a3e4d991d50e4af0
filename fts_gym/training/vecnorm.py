"""``VecNormalize`` statistics as plain arrays (``vecnormalize.npz``), never a pickle.

SB3's ``VecNormalize.save`` pickles the whole wrapper, and loading a pickle runs
whatever code it names. A run directory instead holds the numbers that define
the normalization: the running mean, variance and count of the observations
(``obs_rms``) and of the discounted returns (``ret_rms``), the clip limits,
``gamma``, ``epsilon`` and the two switches. They are written with
:func:`numpy.savez` and read with ``np.load(allow_pickle=False)``, and a
``VecNormalize`` is rebuilt from them around a fresh env.

The statistics come either from a live ``VecNormalize`` after training
(:meth:`VecNormalizeStats.from_vecnormalize`) or from an expert dataset, as the
values ``VecNormalize`` would hold after seeing its episodes
(:meth:`VecNormalizeStats.from_dataset`, used by behaviour cloning).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: File name of the statistics inside a checkpoint or run directory.
STATS_FILE = "vecnormalize.npz"
_ARRAYS = ("obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var", "ret_count")
_SCALARS = ("clip_obs", "clip_reward", "gamma", "epsilon")
_FLAGS = ("norm_obs", "norm_reward")
#: ``VecNormalize`` defaults (SB3 2.9) used when an entry's ``normalize`` keywords do not set them.
VECNORMALIZE_DEFAULTS = {"clip_obs": 10.0, "clip_reward": 10.0, "epsilon": 1e-8}


@dataclass(frozen=True)
class VecNormalizeStats:
    """The state of a ``VecNormalize`` wrapper that training and evaluation need.

    Attributes
    ----------
    obs_mean, obs_var : numpy.ndarray
        Running mean and variance of the observations (float64).
    obs_count : float
        Their sample count.
    ret_mean, ret_var : numpy.ndarray
        Running mean and variance of the discounted return (shape ``()``).
    ret_count : float
        Its sample count.
    clip_obs, clip_reward, gamma, epsilon : float
        ``VecNormalize`` parameters.
    norm_obs, norm_reward : bool
        Whether observations and rewards are normalized.
    """

    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_count: float
    ret_mean: np.ndarray
    ret_var: np.ndarray
    ret_count: float
    clip_obs: float
    clip_reward: float
    gamma: float
    epsilon: float
    norm_obs: bool
    norm_reward: bool

    @classmethod
    def from_vecnormalize(cls, vecnorm: Any) -> VecNormalizeStats:
        """Copy the statistics of a live ``VecNormalize`` (Box observations only)."""
        obs_rms = getattr(vecnorm, "obs_rms", None)
        if obs_rms is None:
            # norm_obs=False: SB3 keeps no observation statistics; store the unused identity ones
            # (RunningMeanStd's initial values) so every file has the same fields.
            from stable_baselines3.common.running_mean_std import RunningMeanStd

            obs_rms = RunningMeanStd(shape=vecnorm.observation_space.shape)
        if not isinstance(obs_rms.mean, np.ndarray):
            raise TypeError("VecNormalize statistics of dict observations are not supported")
        return cls(
            obs_mean=np.array(obs_rms.mean, dtype=np.float64),
            obs_var=np.array(obs_rms.var, dtype=np.float64),
            obs_count=float(obs_rms.count),
            ret_mean=np.array(vecnorm.ret_rms.mean, dtype=np.float64),
            ret_var=np.array(vecnorm.ret_rms.var, dtype=np.float64),
            ret_count=float(vecnorm.ret_rms.count),
            clip_obs=float(vecnorm.clip_obs),
            clip_reward=float(vecnorm.clip_reward),
            gamma=float(vecnorm.gamma),
            epsilon=float(vecnorm.epsilon),
            norm_obs=bool(vecnorm.norm_obs),
            norm_reward=bool(vecnorm.norm_reward),
        )

    @classmethod
    def from_dataset(
        cls,
        observations: np.ndarray,
        rewards: np.ndarray,
        episode_ends: np.ndarray,
        kwargs: dict[str, Any],
        gamma: float,
    ) -> VecNormalizeStats:
        r"""The statistics ``VecNormalize(gamma=gamma, **kwargs)`` would have after a dataset's episodes.

        SB3's ``RunningMeanStd`` updated once with every observation an episode's steps
        start from (the reset one included, the final one not: ``VecNormalize`` never
        counts terminal observations), and once with the running discounted returns
        :math:`R_t = \gamma R_{t-1} + r_t` (reset at episode starts) that ``VecNormalize``
        tracks for reward scaling.

        Parameters
        ----------
        observations : numpy.ndarray, shape (N, n)
            The observation of every step, episodes concatenated.
        rewards : numpy.ndarray, shape (N,)
            The reward of every step.
        episode_ends : numpy.ndarray of int
            One past the last step of each episode (increasing, the last one ``N``).
        kwargs : dict
            ``VecNormalize`` keywords (the ``normalize`` of a ``ppo.yml`` entry); unset clip
            limits and ``epsilon`` take :data:`VECNORMALIZE_DEFAULTS`, unset switches ``True``.
        gamma : float
            Discount of the running returns.

        Returns
        -------
        VecNormalizeStats
        """
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        options = {**VECNORMALIZE_DEFAULTS, **kwargs}
        obs_rms = RunningMeanStd(shape=observations.shape[1:])
        obs_rms.update(observations)
        ret_rms = RunningMeanStd(shape=())
        running, start = [], 0
        for end in episode_ends:
            acc = 0.0
            for r in rewards[start:end]:
                acc = acc * gamma + float(r)
                running.append(acc)
            start = int(end)
        ret_rms.update(np.asarray(running))
        return cls(
            obs_mean=np.array(obs_rms.mean, dtype=np.float64),
            obs_var=np.array(obs_rms.var, dtype=np.float64),
            obs_count=float(obs_rms.count),
            ret_mean=np.array(ret_rms.mean, dtype=np.float64),
            ret_var=np.array(ret_rms.var, dtype=np.float64),
            ret_count=float(ret_rms.count),
            clip_obs=float(options["clip_obs"]),
            clip_reward=float(options["clip_reward"]),
            gamma=float(gamma),
            epsilon=float(options["epsilon"]),
            norm_obs=bool(options.get("norm_obs", True)),
            norm_reward=bool(options.get("norm_reward", True)),
        )

    def to_bytes(self) -> bytes:
        """The ``.npz`` content (no object arrays, so it loads with ``allow_pickle=False``)."""
        buffer = io.BytesIO()
        values = {name: np.asarray(getattr(self, name), dtype=np.float64) for name in _ARRAYS + _SCALARS}
        values.update({name: np.asarray(getattr(self, name), dtype=np.bool_) for name in _FLAGS})
        np.savez(buffer, **values)  # type: ignore[arg-type]
        return buffer.getvalue()

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> VecNormalizeStats:
        """Read a ``vecnormalize.npz`` written by :meth:`to_bytes`.

        Raises
        ------
        ValueError
            The file is not such an archive (missing or extra arrays, wrong types).
        """
        try:
            with np.load(Path(path), allow_pickle=False) as data:
                names = set(data.files)
                arrays = {name: data[name] for name in names}
        except (OSError, ValueError) as exc:
            raise ValueError(f"{str(path)!r} is not a VecNormalize statistics file ({exc})") from None
        expected = set(_ARRAYS + _SCALARS + _FLAGS)
        if names != expected:
            raise ValueError(f"{str(path)!r} holds arrays {sorted(names)}, expected {sorted(expected)}")
        if arrays["obs_mean"].shape != arrays["obs_var"].shape or any(
            arrays[n].shape != () for n in ("obs_count", "ret_count", *_SCALARS, *_FLAGS)
        ):
            raise ValueError(f"{str(path)!r}: statistics of inconsistent shapes")
        return cls(
            obs_mean=np.array(arrays["obs_mean"], dtype=np.float64),
            obs_var=np.array(arrays["obs_var"], dtype=np.float64),
            obs_count=float(arrays["obs_count"]),
            ret_mean=np.array(arrays["ret_mean"], dtype=np.float64),
            ret_var=np.array(arrays["ret_var"], dtype=np.float64),
            ret_count=float(arrays["ret_count"]),
            clip_obs=float(arrays["clip_obs"]),
            clip_reward=float(arrays["clip_reward"]),
            gamma=float(arrays["gamma"]),
            epsilon=float(arrays["epsilon"]),
            norm_obs=bool(arrays["norm_obs"]),
            norm_reward=bool(arrays["norm_reward"]),
        )

    def wrap(self, venv: Any, training: bool = True) -> Any:
        """A ``VecNormalize`` around ``venv`` carrying these statistics (its running return starts at 0)."""
        from stable_baselines3.common.vec_env import VecNormalize

        shape = venv.observation_space.shape
        if self.obs_mean.shape != shape:
            raise ValueError(f"statistics of observations {self.obs_mean.shape} do not fit the env's {shape}")
        vecnorm: Any = VecNormalize(
            venv,
            training=training,
            norm_obs=self.norm_obs,
            norm_reward=self.norm_reward,
            clip_obs=self.clip_obs,
            clip_reward=self.clip_reward,
            gamma=self.gamma,
            epsilon=self.epsilon,
        )
        if self.norm_obs:  # with norm_obs=False, VecNormalize has no obs_rms
            vecnorm.obs_rms.mean, vecnorm.obs_rms.var = self.obs_mean.copy(), self.obs_var.copy()
            vecnorm.obs_rms.count = self.obs_count
        vecnorm.ret_rms.mean, vecnorm.ret_rms.var = self.ret_mean.copy(), self.ret_var.copy()
        vecnorm.ret_rms.count = self.ret_count
        return vecnorm

    def normalize_obs(self, obs: Any) -> np.ndarray:
        """``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` as float32, as ``VecNormalize.normalize_obs``."""
        obs = np.asarray(obs, dtype=np.float64)
        if not self.norm_obs:
            return obs
        scaled = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(scaled, -self.clip_obs, self.clip_obs).astype(np.float32)

    def normalize_reward(self, rewards: Any) -> np.ndarray:
        """``clip(r / sqrt(ret_var + epsilon), -clip_reward, clip_reward)``, the formula of ``VecNormalize.normalize_reward``.

        Kept in float64 (``VecNormalize`` casts its result to float32); the rewards unchanged
        (as float64) without ``norm_reward``.
        """
        r = np.asarray(rewards, dtype=np.float64)
        if not self.norm_reward:
            return r
        return np.clip(r / np.sqrt(self.ret_var + self.epsilon), -self.clip_reward, self.clip_reward)
