"""Rollouts: policy adapters, one episode on a single env, paired evaluation of many.

Any object with Stable-Baselines3's ``PolicyPredictor`` protocol
(``predict(observation, state=None, episode_start=None, deterministic=True) ->
(action, state)``) can be evaluated: an expert from :func:`fts_gym.make_expert`,
an SB3 model, or a plain callable ``obs -> action`` wrapped by
:class:`CallablePolicy` (:func:`as_predictor` does this automatically).

Pairing: episode ``i`` of :func:`evaluate` is reset with ``seed + i``. The env
draws its initial state (and, for a randomized ObstacleReaching layout, its goal
and obstacle) from that seed only, so two policies evaluated with the same
``seed`` start every episode from exactly the same state and their per-episode
metrics can be compared pair by pair.

The metrics themselves are those of :mod:`fts_gym.evaluation.metrics`: a
rollout only records the samples.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from fts_gym.evaluation.batched import iter_batches
from fts_gym.evaluation.environments import make_env, make_expert_env, make_vector_env
from fts_gym.evaluation.metrics import (
    LAYOUT_KEYS,
    EpisodeResult,
    EpisodeSamples,
    Trajectory,
    episode_result,
    settling_time_bound,
)
from fts_gym.evaluation.policies import as_predictor


# ---------------------------------------------------------------------- one episode
def _layout(env: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in LAYOUT_KEYS:
        value = getattr(env, key, None)
        if value is not None:
            out[key] = np.array(value, dtype=np.float64) if np.ndim(value) else float(value)
    return out


def _obstacle(env: Any) -> tuple[np.ndarray | None, float | None]:
    """The unwrapped env's obstacle centre and safe distance (None, None without an obstacle)."""
    obstacle = getattr(env, "obstacle", None)
    safe = getattr(env, "safe_distance", None)
    if obstacle is None or safe is None:
        return None, None
    return np.array(obstacle, dtype=np.float64), float(safe)


def _checked_action(policy: Any, action: Any, shape: tuple[int, ...]) -> np.ndarray:
    action = np.asarray(action)
    if action.size != int(np.prod(shape)):
        raise ValueError(
            f"policy {policy!r} returned an action of shape {action.shape}; the env expects {shape}"
        )
    return action.reshape(shape)


def run_episode(
    policy: Any,
    env: Any,
    seed: int,
    episode: int = 0,
    initial_state: Any = None,
    deterministic: bool = True,
    keep_trajectory: bool = False,
) -> EpisodeResult:
    """Roll out ``policy`` for one episode of ``env`` (reset with ``seed``) and measure it.

    Parameters
    ----------
    policy : PolicyPredictor or callable
        Passed through :func:`as_predictor`.
    env : gymnasium.Env
        A (possibly wrapped) fts_gym env; it must end episodes by itself
        (``gym.make`` adds the registry's time limit).
    seed : int
        Seed of ``env.reset``.
    episode : int
        Index stored in the result.
    initial_state : array-like, optional
        Passed as ``options={"initial_state": ...}``.
    deterministic : bool
        Passed to ``predict``.
    keep_trajectory : bool
        Store the samples in ``result.trajectory``.

    Returns
    -------
    EpisodeResult
        The metrics of :func:`fts_gym.evaluation.metrics.episode_result`.
    """
    policy = as_predictor(policy)
    base = env.unwrapped
    options = None if initial_state is None else {"initial_state": initial_state}
    obs, info = env.reset(seed=int(seed), options=options)
    bound = settling_time_bound(policy, obs)
    ts, errors, states, observations = (
        [info["t"]],
        [info["error_norm"]],
        [np.array(info["state"])],
        [np.array(obs)],
    )
    actions: list[np.ndarray] = []
    inputs: list[np.ndarray] = []
    rewards: list[float] = []
    costs: list[float] = []
    flags: list[bool] = []
    recurrent_state: Any = None
    shape = env.action_space.shape
    terminated = truncated = False
    while not (terminated or truncated):
        action, recurrent_state = policy.predict(
            obs, state=recurrent_state, episode_start=np.array([not actions]), deterministic=deterministic
        )
        action = _checked_action(policy, action, shape)
        obs, reward, terminated, truncated, info = env.step(action)
        actions.append(np.array(action, dtype=np.float64))
        ts.append(info["t"])
        errors.append(info["error_norm"])
        states.append(np.array(info["state"]))
        inputs.append(np.array(info["action_physical"], dtype=np.float64))
        rewards.append(float(reward))
        costs.append(float(info["cost"]))
        flags.append(bool(info["saturated"]))
        if keep_trajectory:
            observations.append(np.array(obs))
    obstacle, safe = _obstacle(base)
    samples = EpisodeSamples(
        t=np.array(ts, dtype=np.float64),
        error=np.array(errors, dtype=np.float64),
        state=np.array(states),
        action=np.array(actions),
        action_physical=np.array(inputs),
        reward=np.array(rewards),
        cost=np.array(costs),
        env_saturated=np.array(flags, dtype=bool),
        terminated=bool(terminated),
        dt=float(base.dt),
        goal_tolerance=float(base.goal_tolerance),
        obstacle=obstacle,
        safe_distance=safe,
        bound=bound,
    )
    trajectory = None
    if keep_trajectory:
        trajectory = Trajectory(
            t=samples.t,
            state=samples.state,
            obs=np.array(observations),
            action=samples.action,
            action_physical=samples.action_physical,
            error=samples.error,
            reward=samples.reward,
            layout=_layout(base),
        )
    return episode_result(samples, episode, seed, trajectory)


# ---------------------------------------------------------------------- many episodes
def episode_count(n_episodes: Any, initial_states: Sequence[Any] | None, seed: Any) -> int:
    """The number of episodes of :func:`evaluate`, checked (with ``seed``) before anything runs.

    Raises
    ------
    ValueError
        ``n_episodes`` is not an integer >= 1 or disagrees with ``initial_states``;
        ``seed`` is not an integer.
    """
    if initial_states is not None:
        if n_episodes is None:
            n_episodes = len(initial_states)
        elif n_episodes != len(initial_states):
            raise ValueError(
                f"n_episodes ({n_episodes}) must equal len(initial_states) ({len(initial_states)})"
            )
    if (
        n_episodes is None
        or isinstance(n_episodes, bool)
        or not isinstance(n_episodes, (int, np.integer))
        or n_episodes < 1
    ):
        raise ValueError(f"n_episodes must be an integer >= 1, got {n_episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    return int(n_episodes)


def _open_env(
    env: Any,
    n: int,
    env_kwargs: Mapping[str, Any] | None,
    horizon: float | None,
    batched: bool,
    batch_size: int | None,
) -> tuple[Any, bool]:
    """``(env, owned)``: the env of :func:`evaluate`, made from an id (then owned: closed by the caller)."""
    if batch_size is not None and (
        isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1
    ):
        raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
    if batch_size is not None and not batched:
        raise ValueError(f"batch_size applies only with batched=True, got batch_size={batch_size!r}")
    if not isinstance(env, str):
        if env_kwargs is not None or horizon is not None or batch_size is not None:
            raise ValueError(
                "env_kwargs, horizon and batch_size apply only when env is an id; got an env instance"
            )
        return env, False
    if not batched:
        return make_env(env, env_kwargs, horizon), True
    return make_vector_env(env, min(n, int(batch_size or n)), env_kwargs, horizon), True


def evaluate(
    policy: Any,
    env: Any,
    n_episodes: int | None = None,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    deterministic: bool = True,
    keep_trajectories: bool = False,
    initial_states: Sequence[Any] | None = None,
    horizon: float | None = None,
    progress: Callable[[EpisodeResult], None] | None = None,
    batched: bool = False,
    batch_size: int | None = None,
) -> list[EpisodeResult]:
    """Evaluate ``policy`` on ``n_episodes`` paired episodes, one after the other or in lock step.

    Parameters
    ----------
    policy : PolicyPredictor or callable
        An expert (:func:`fts_gym.make_expert`), an SB3 model or a callable
        ``obs -> action`` (wrapped by :func:`as_predictor`). An expert is built
        on an env instance; :func:`evaluate_expert` builds both for an id.
    env : str or gymnasium.Env or FiniteTimeVectorEnv
        An env id (made with :func:`make_env`, or with
        :func:`~fts_gym.evaluation.environments.make_vector_env` when ``batched``,
        and closed afterwards) or an env instance used as is (``env_kwargs``,
        ``horizon`` and ``batch_size`` must then be None): a single env, or with
        ``batched`` a native vector env with ``autoreset_mode=NEXT_STEP`` whose
        ``num_envs`` is the batch size.
    n_episodes : int, optional
        Number of episodes; default ``len(initial_states)``.
    seed : int
        Episode ``i`` is reset with seed ``seed + i``.
    env_kwargs : mapping, optional
        Constructor arguments when ``env`` is an id.
    deterministic : bool
        Passed to ``predict``. With ``False`` the actions come from the policy's
        own random generator, which ``evaluate`` does not seed (seed it yourself,
        e.g. ``model.set_random_seed``); the initial states are paired either way.
    keep_trajectories : bool
        Keep each episode's samples in ``result.trajectory``.
    initial_states : sequence, optional
        Episode ``i`` starts from ``initial_states[i]`` instead of a seeded draw.
    horizon : float, optional
        Episode length in seconds when ``env`` is an id (see :func:`make_env`).
    progress : callable, optional
        Called with each :class:`EpisodeResult`, in episode order, as it
        finishes (batched: as its batch finishes).
    batched : bool
        Run ``batch_size`` episodes at a time in lock step on the native vector
        env, one ``predict`` call per step for the whole batch
        (:mod:`fts_gym.evaluation.batched`); the policy must accept a batch of
        observations. The results are the same bit for bit when its batched
        ``predict`` acts on each row as on that observation alone (the experts).
    batch_size : int, optional
        Episodes per batch when ``env`` is an id (default: all in one batch).

    Returns
    -------
    list of EpisodeResult
    """
    starts = None if initial_states is None else list(initial_states)
    n = episode_count(n_episodes, starts, seed)
    env, owned = _open_env(env, n, env_kwargs, horizon, batched, batch_size)
    policy = as_predictor(policy)
    results = []
    try:
        if batched:
            episodes = iter_batches(policy, env, n, int(seed), starts, deterministic, keep_trajectories)
        else:
            episodes = (
                run_episode(
                    policy,
                    env,
                    int(seed) + i,
                    i,
                    None if starts is None else starts[i],
                    deterministic,
                    keep_trajectories,
                )
                for i in range(n)
            )
        for result in episodes:
            results.append(result)
            if progress is not None:
                progress(result)
    finally:
        if owned:
            env.close()
    return results


def evaluate_expert(
    env_id: str,
    n_episodes: int | None = None,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    gains: Mapping[str, Any] | None = None,
    **kwargs: Any,
) -> list[EpisodeResult]:
    """Evaluate the paper's controller for ``env_id``: ``make_expert(env, **gains)`` on ``make_env(env_id, ...)``.

    ``kwargs`` go to :func:`evaluate` (``keep_trajectories``, ``initial_states``,
    ``horizon``, ``progress``, ``batched``, ``batch_size``). With ``batched``
    the expert is built on the single env and run on the vector env.
    """
    horizon = kwargs.pop("horizon", None)
    env, expert = make_expert_env(env_id, env_kwargs, gains, horizon)
    if kwargs.get("batched"):
        env.close()
        return evaluate(expert, env_id, n_episodes, seed, env_kwargs, horizon=horizon, **kwargs)
    try:
        return evaluate(expert, env, n_episodes, seed=seed, **kwargs)
    finally:
        env.close()
