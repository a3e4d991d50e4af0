"""Batched rollouts: many paired episodes in lock step on the native vector env, one policy call per step.

``evaluate(..., batched=True)`` (:func:`~fts_gym.evaluation.rollouts.evaluate`)
runs here and gives the same :class:`~fts_gym.evaluation.metrics.EpisodeResult`
list as the single-env path, bit for bit, whenever the policy's batched
``predict`` gives each row the action it gives that observation alone (the
experts do: ``tests/test_evaluation_batched.py`` checks every env's; a neural
network's batched forward pass may differ in the last bits, and then so do the
trajectories). Why: sub-env ``j`` of a batch starting at episode ``b`` is reset
with ``seed + b + j`` (the vector env seeds sub-env ``j`` with ``seed + j``, as
``SyncVectorEnv`` does), the vector env is bitwise identical to the single env
under the same seeds and actions, and each episode's samples (contiguous
float64 copies) go through the same :func:`~fts_gym.evaluation.metrics.episode_result`.

An episode that terminates (a collision) stops being recorded at that step; the
others go on. The vector env runs with ``autoreset_mode=NEXT_STEP``: the ended
sub-env restarts on the next step and its rows are ignored from then on.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from fts_gym.evaluation.metrics import (
    LAYOUT_KEYS,
    EpisodeResult,
    EpisodeSamples,
    Trajectory,
    episode_result,
    settling_time_bound,
)
from fts_gym.evaluation.policies import as_predictor


class _Recorder:
    """The per-step samples of a batch, stacked after the last step: arrays of shape (steps, num_envs, ...)."""

    def __init__(self, obs: np.ndarray, info: Mapping[str, Any], keep_obs: bool) -> None:
        self.t = [np.array(info["t"], dtype=np.float64)]
        self.error = [np.array(info["error_norm"], dtype=np.float64)]
        self.state = [np.array(info["state"], dtype=np.float64)]
        self.obs = [np.array(obs)] if keep_obs else []
        self.action: list[np.ndarray] = []
        self.physical: list[np.ndarray] = []
        self.reward: list[np.ndarray] = []
        self.cost: list[np.ndarray] = []
        self.saturated: list[np.ndarray] = []

    def step(self, action: np.ndarray, obs: np.ndarray, reward: Any, info: Mapping[str, Any]) -> None:
        self.action.append(np.array(action, dtype=np.float64))
        self.t.append(np.array(info["t"], dtype=np.float64))
        self.error.append(np.array(info["error_norm"], dtype=np.float64))
        self.state.append(np.array(info["state"], dtype=np.float64))
        self.physical.append(np.array(info["action_physical"], dtype=np.float64))
        self.reward.append(np.array(reward, dtype=np.float64))
        self.cost.append(np.array(info["cost"], dtype=np.float64))
        self.saturated.append(np.array(info["saturated"], dtype=bool))
        if self.obs:
            self.obs.append(np.array(obs))

    def stacked(self) -> dict[str, np.ndarray]:
        names = ("t", "error", "state", "obs", "action", "physical", "reward", "cost", "saturated")
        return {name: np.array(getattr(self, name)) for name in names if getattr(self, name)}


def _row(value: Any, j: int) -> Any:
    """Sub-env ``j``'s value of a task parameter: its row when the vector env holds one per sub-env."""
    return np.array(value[j], dtype=np.float64) if np.ndim(value) == 2 else value


def _episode_samples(
    venv: Any, data: Mapping[str, np.ndarray], j: int, steps: int, terminated: bool, bound: float
) -> EpisodeSamples:
    """Sub-env ``j``'s first ``steps`` steps as one episode's samples (contiguous copies); ``venv`` unwrapped."""

    def take(name: str, n: int) -> np.ndarray:
        return np.ascontiguousarray(data[name][:n, j])

    obstacle = getattr(venv, "obstacle", None)
    safe: Any = getattr(venv, "safe_distance", None)
    has_obstacle = obstacle is not None and safe is not None
    return EpisodeSamples(
        t=take("t", steps + 1),
        error=take("error", steps + 1),
        state=take("state", steps + 1),
        action=take("action", steps),
        action_physical=take("physical", steps),
        reward=take("reward", steps),
        cost=take("cost", steps),
        env_saturated=take("saturated", steps),
        terminated=terminated,
        dt=float(venv.dt),
        goal_tolerance=float(venv.goal_tolerance),
        obstacle=np.array(_row(obstacle, j), dtype=np.float64) if has_obstacle else None,
        safe_distance=float(safe) if has_obstacle else None,
        bound=bound,
    )


def _trajectory(venv: Any, samples: EpisodeSamples, obs: np.ndarray, j: int) -> Trajectory:
    layout: dict[str, Any] = {}
    for key in LAYOUT_KEYS:
        value = getattr(venv, key, None)
        if value is not None:
            value = _row(value, j)
            layout[key] = np.array(value, dtype=np.float64) if np.ndim(value) else float(value)
    return Trajectory(
        t=samples.t,
        state=samples.state,
        obs=obs,
        action=samples.action,
        action_physical=samples.action_physical,
        error=samples.error,
        reward=samples.reward,
        layout=layout,
    )


def run_batch(
    policy: Any,
    venv: Any,
    seed: int,
    first_episode: int = 0,
    n_episodes: int | None = None,
    initial_states: Sequence[Any] | None = None,
    deterministic: bool = True,
    keep_trajectories: bool = False,
) -> list[EpisodeResult]:
    """Episodes ``first_episode, ..., first_episode + n_episodes - 1`` in lock step on ``venv``.

    Parameters
    ----------
    policy : PolicyPredictor or callable
        Acts on the whole batch of observations at once.
    venv : FiniteTimeVectorEnv
        A native vector env (:func:`~fts_gym.evaluation.environments.make_vector_env`) with ``num_envs >= n_episodes``
        and ``autoreset_mode=NEXT_STEP``, or a vector wrapper of one (the safety filter,
        :class:`~fts_gym.wrappers.SafetyFilterVector`: the task parameters are read from
        ``venv.unwrapped``); sub-envs past ``n_episodes`` run but are not measured.
    seed : int
        Episode ``i`` (sub-env ``i - first_episode``) is reset with ``seed + i``.
    first_episode, n_episodes : int
        Episode indices of the batch (default: ``venv.num_envs`` episodes).
    initial_states : sequence, optional
        One start per episode of the batch.
    deterministic, keep_trajectories
        As in :func:`~fts_gym.evaluation.rollouts.evaluate`.
    """
    from gymnasium.vector import AutoresetMode

    policy = as_predictor(policy)
    n_envs = int(venv.num_envs)
    n = n_envs if n_episodes is None else int(n_episodes)
    if not 1 <= n <= n_envs:
        raise ValueError(f"n_episodes must be in [1, num_envs={n_envs}], got {n_episodes!r}")
    base = venv.unwrapped
    if base.autoreset_mode is not AutoresetMode.NEXT_STEP:
        raise ValueError(f"run_batch needs autoreset_mode NEXT_STEP, got {base.autoreset_mode!r}")
    options = None
    if initial_states is not None:
        starts = [np.asarray(s, dtype=np.float64) for s in initial_states]
        options = {"initial_state": np.array(starts + [starts[-1]] * (n_envs - n))}
    obs, info = venv.reset(seed=int(seed) + int(first_episode), options=options)
    bounds = [settling_time_bound(policy, np.ascontiguousarray(obs[j])) for j in range(n)]
    record = _Recorder(obs, info, keep_trajectories)
    steps = np.zeros(n_envs, dtype=np.int64)  # steps recorded per sub-env
    ended = np.zeros(n_envs, dtype=bool)
    ended[n:] = True  # padding sub-envs are never measured
    crashed = np.zeros(n_envs, dtype=bool)
    recurrent: Any = None
    starting = np.ones(n_envs, dtype=bool)
    shape = (n_envs, *venv.single_action_space.shape)
    while not ended.all():
        action, recurrent = policy.predict(
            obs, state=recurrent, episode_start=starting, deterministic=deterministic
        )
        action = np.asarray(action)
        if action.size != int(np.prod(shape)):
            raise ValueError(
                f"policy {policy!r} returned actions of shape {action.shape}; the env expects {shape}"
            )
        action = action.reshape(shape)
        obs, reward, terminated, truncated, info = venv.step(action)
        record.step(action, obs, reward, info)
        live = ~ended
        steps[live] += 1
        crashed[live] = terminated[live]
        starting = terminated | truncated  # these sub-envs restart on the next step (NEXT_STEP)
        ended |= starting
    data = record.stacked()
    results = []
    for j in range(n):
        samples = _episode_samples(base, data, j, int(steps[j]), bool(crashed[j]), bounds[j])
        trajectory = (
            _trajectory(base, samples, np.ascontiguousarray(data["obs"][: steps[j] + 1, j]), j)
            if keep_trajectories
            else None
        )
        results.append(episode_result(samples, first_episode + j, int(seed) + first_episode + j, trajectory))
    return results


def iter_batches(
    policy: Any,
    venv: Any,
    n_episodes: int,
    seed: int,
    initial_states: Sequence[Any] | None = None,
    deterministic: bool = True,
    keep_trajectories: bool = False,
) -> Iterator[EpisodeResult]:
    """Episodes ``0 .. n_episodes - 1`` in batches of ``venv.num_envs`` (:func:`run_batch`), in episode order.

    This is the loop of ``evaluate(..., batched=True)``; the last batch measures
    only the episodes that remain.
    """
    size = int(venv.num_envs)
    for first in range(0, n_episodes, size):
        count = min(size, n_episodes - first)
        starts = None if initial_states is None else initial_states[first : first + count]
        yield from run_batch(policy, venv, seed, first, count, starts, deterministic, keep_trajectories)
