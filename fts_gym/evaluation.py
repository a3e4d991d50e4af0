"""Rollouts, per-episode metrics and summaries: one definition, used for experts and PPO alike.

Any object with Stable-Baselines3's ``PolicyPredictor`` protocol
(``predict(observation, state=None, episode_start=None, deterministic=True) ->
(action, state)``) can be evaluated: an expert from :func:`fts_gym.make_expert`,
an SB3 model, or a plain callable ``obs -> action`` wrapped by
:class:`CallablePolicy` (:func:`as_predictor` does this automatically).

Pairing
-------
Episode ``i`` of :func:`evaluate` is reset with ``seed + i``. The env draws its
initial state (and, for a randomized ObstacleReaching layout, its goal and
obstacle) from that seed only, so two policies evaluated with the same ``seed``
start every episode from exactly the same state and their per-episode metrics
can be compared pair by pair.

Metrics of one episode (all computed from the env's ``info`` dicts)
-------------------------------------------------------------------
Let ``t_0 = 0 < t_1 < ... < t_K`` be the sample times (``info["t"]`` of the reset
and of each of the ``K`` steps), ``e_k`` the ``info["error_norm"]`` values,
``u_k`` the physical inputs ``info["action_physical"]`` applied over
``[t_k, t_{k+1})`` and ``dt`` the control period.

``time_to_goal``
    Settling time ``t_j`` with ``j`` the smallest index such that
    ``e_k <= goal_tolerance`` for every ``k >= j`` (reach and stay until the
    episode ends). The reset sample counts: an episode that starts inside the
    tolerance and never leaves it has ``time_to_goal = 0``. NaN when the last
    sample is outside the tolerance (never settled). Only the samples are
    checked, the continuous motion between them is not.
``success``
    Settled (``time_to_goal`` is finite) and no collision.
``return``
    Sum of the rewards.
``cost``
    Sum of ``info["cost"]``: the number of steps that end in a safety violation
    (ObstacleReaching: closer than ``safe_distance`` to the obstacle).
``min_clearance``
    ObstacleReaching: ``min_k ||x_k - o|| - d_c`` over all samples, the initial
    state included (negative means the safe distance was violated). NaN for envs
    without an obstacle.
``collision``
    The episode was terminated (the only termination in fts_gym is a collision).
``effort``
    ``sum_k ||u_k||^2 dt``, the integral of the squared physical input under the
    zero-order hold.
``saturation``
    Fraction of steps whose input is at its limit: some action entry outside
    ``[-1, 1]`` (``info["saturated"]``) or exactly ``+-1``. Policies that clip
    before the env does (the experts' ``predict``, SB3's ``predict`` for Box
    actions) hand the env in-range actions, so ``info["saturated"]`` alone
    would miss their saturation.
``chattering``
    Total variation of the physical input per second,
    ``sum_{k>=1} ||u_k - u_{k-1}|| / t_K``.
``final_error``
    ``e_K``.
``residual_error``
    ``max e_k`` over the samples with ``t_k >= 0.8 t_K`` (the last fifth of the
    episode): the amplitude of the oscillation that sampling leaves around the goal.
``settling_time_bound``
    ``policy.settling_time_bound(obs_0)`` when the policy has that method and it
    returns a number (the experts, where the paper's proof gives computable
    constants); NaN otherwise.

Summaries (:func:`summarize`) give the success rate and, per metric, the
median, the mean and percentile-bootstrap 95 % intervals of both, over the
episodes where the metric is finite; the excluded (NaN) episodes are counted.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym._io import atomic_write_text

#: Per-episode metric names, in CSV column order (after ``episode`` and ``seed``).
METRICS: tuple[str, ...] = (
    "time_to_goal",
    "success",
    "return",
    "cost",
    "min_clearance",
    "collision",
    "effort",
    "saturation",
    "chattering",
    "final_error",
    "residual_error",
    "settling_time_bound",
)

#: Columns of ``episodes.csv`` written by :func:`write_episodes_csv`.
CSV_COLUMNS: tuple[str, ...] = ("episode", "seed", *METRICS, "steps", "duration", "initial_state")

#: Fraction of the episode (at its end) over which ``residual_error`` is taken.
RESIDUAL_WINDOW = 0.2


# ---------------------------------------------------------------------- policies
class CallablePolicy:
    """Wrap a callable ``obs -> action`` as a ``PolicyPredictor``.

    Parameters
    ----------
    fn : callable
        Maps one observation (1-D float64 array) to one action (array-like of
        shape ``(m,)``) in the env's normalized action units.
    name : str, optional
        Label used in reports; defaults to the callable's ``__name__``.

    Examples
    --------
    >>> zero = CallablePolicy(lambda obs: np.zeros(2), name="zero")
    >>> zero.predict(np.ones(8))[0]
    array([0., 0.])
    """

    def __init__(self, fn: Callable[[np.ndarray], Any], name: str | None = None) -> None:
        if not callable(fn):
            raise TypeError(f"CallablePolicy needs a callable obs -> action, got {fn!r}")
        self.fn = fn
        self.name = name or getattr(fn, "__name__", type(fn).__name__)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Return ``(action, None)`` for one observation or a batch (leading axis)."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim <= 1:
            return np.asarray(self.fn(obs), dtype=np.float64), None
        return np.stack([np.asarray(self.fn(o), dtype=np.float64) for o in obs]), None

    def __repr__(self) -> str:
        return f"CallablePolicy({self.name})"


def as_predictor(policy: Any) -> Any:
    """Return ``policy`` if it has a ``predict`` method, else wrap a callable in :class:`CallablePolicy`.

    Raises
    ------
    TypeError
        ``policy`` has no ``predict`` method and is not callable.
    """
    if callable(getattr(policy, "predict", None)):
        return policy
    if callable(policy):
        return CallablePolicy(policy)
    raise TypeError(
        f"policy must have a predict(obs, ...) method (PolicyPredictor) or be a callable obs -> action, got {policy!r}"
    )


# ---------------------------------------------------------------------- results
@dataclass
class Trajectory:
    """Samples of one episode, for plotting.

    Attributes
    ----------
    t : ndarray, shape (K+1,)
        Sample times, ``t[0] = 0``.
    state : ndarray, shape (K+1, n)
        Physical states ``info["state"]``.
    obs : ndarray, shape (K+1, obs_dim)
        Observations.
    action : ndarray, shape (K, m)
        The policy's actions (normalized units, before clipping).
    action_physical : ndarray, shape (K, m)
        Physical inputs ``info["action_physical"]`` held over ``[t_k, t_{k+1})``.
    error : ndarray, shape (K+1,)
        ``info["error_norm"]``.
    reward : ndarray, shape (K,)
    layout : dict
        Static task data read from the env after reset: ``goal`` / ``target``,
        ``obstacle``, ``obstacle_radius``, ``safe_distance`` where the env has them.
    """

    t: np.ndarray
    state: np.ndarray
    obs: np.ndarray
    action: np.ndarray
    action_physical: np.ndarray
    error: np.ndarray
    reward: np.ndarray
    layout: dict[str, Any] = field(default_factory=dict)


@dataclass
class EpisodeResult:
    """Metrics of one episode (see the module docstring for each definition).

    ``episode_return`` is written as the ``return`` column.
    """

    episode: int
    seed: int
    time_to_goal: float
    success: bool
    episode_return: float
    cost: float
    min_clearance: float
    collision: bool
    effort: float
    saturation: float
    chattering: float
    final_error: float
    residual_error: float
    settling_time_bound: float
    steps: int
    duration: float
    initial_state: list[float]
    trajectory: Trajectory | None = field(default=None, repr=False, compare=False)

    def metric(self, name: str) -> float:
        """Value of metric ``name`` (one of :data:`METRICS`) as a float (booleans as 0/1)."""
        if name not in METRICS:
            raise KeyError(f"unknown metric {name!r}; choose one of {METRICS}")
        return float(getattr(self, "episode_return" if name == "return" else name))

    def as_row(self) -> dict[str, Any]:
        """The CSV row: :data:`CSV_COLUMNS` -> value (``initial_state`` as a JSON list)."""
        row: dict[str, Any] = {"episode": self.episode, "seed": self.seed}
        for name in METRICS:
            value = getattr(self, "episode_return" if name == "return" else name)
            row[name] = int(value) if isinstance(value, (bool, np.bool_)) else float(value)
        row["steps"] = self.steps
        row["duration"] = self.duration
        row["initial_state"] = json.dumps([float(v) for v in self.initial_state])
        return row


# ---------------------------------------------------------------------- metric definitions
def settling_time(t: Sequence[float], error: Sequence[float], tolerance: float) -> float:
    """First sample time after which ``error <= tolerance`` holds until the last sample.

    Parameters
    ----------
    t, error : sequences of float, same length >= 1
        Sample times (increasing) and error norms.
    tolerance : float

    Returns
    -------
    float
        ``t[j]`` for the smallest ``j`` with ``error[k] <= tolerance`` for all
        ``k >= j`` (``t[0]`` counts); NaN if ``error[-1] > tolerance``.
    """
    e = np.asarray(error, dtype=np.float64)
    times = np.asarray(t, dtype=np.float64)
    if e.shape != times.shape or e.ndim != 1 or e.size == 0:
        raise ValueError(
            f"t and error must be 1-D of the same nonzero length, got shapes {times.shape} and {e.shape}"
        )
    inside = e <= tolerance  # NaN errors count as outside
    if not inside[-1]:
        return math.nan
    outside = np.flatnonzero(~inside)
    return float(times[0] if outside.size == 0 else times[outside[-1] + 1])


def total_variation_rate(u: np.ndarray, duration: float) -> float:
    """``sum_k ||u_k - u_{k-1}|| / duration`` for inputs ``u`` of shape ``(K, m)`` (0 for K < 2)."""
    u = np.asarray(u, dtype=np.float64)
    if len(u) < 2 or duration <= 0:
        return 0.0
    return float(np.linalg.norm(np.diff(u, axis=0), axis=1).sum() / duration)


def residual_error(t: np.ndarray, error: np.ndarray, window: float = RESIDUAL_WINDOW) -> float:
    """``max error[k]`` over the samples with ``t[k] >= (1 - window) * t[-1]``."""
    t = np.asarray(t, dtype=np.float64)
    error = np.asarray(error, dtype=np.float64)
    return float(np.max(error[t >= (1.0 - window) * t[-1]]))


def _layout(env: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("goal", "target", "obstacle", "obstacle_radius", "safe_distance", "goal_tolerance", "dt"):
        value = getattr(env, key, None)
        if value is not None:
            out[key] = np.array(value, dtype=np.float64) if np.ndim(value) else float(value)
    return out


def _clearance(env: Any, state: np.ndarray) -> float:
    """``||x - o|| - d_c`` for envs with an obstacle, else NaN."""
    obstacle = getattr(env, "obstacle", None)
    safe = getattr(env, "safe_distance", None)
    if obstacle is None or safe is None:
        return math.nan
    o = np.asarray(obstacle, dtype=np.float64)
    return float(np.linalg.norm(np.asarray(state, dtype=np.float64)[: o.size] - o) - safe)


def _bound(policy: Any, obs: np.ndarray) -> float:
    fn = getattr(policy, "settling_time_bound", None)
    if not callable(fn):
        return math.nan
    value = fn(obs)
    return math.nan if value is None else float(value)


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
    """
    policy = as_predictor(policy)
    base = env.unwrapped
    options = None if initial_state is None else {"initial_state": initial_state}
    obs, info = env.reset(seed=int(seed), options=options)
    tolerance = float(base.goal_tolerance)
    dt = float(base.dt)
    bound = _bound(policy, obs)
    ts, errors, states, observations = (
        [float(info["t"])],
        [float(info["error_norm"])],
        [np.array(info["state"])],
        [np.array(obs)],
    )
    clearances = [_clearance(base, info["state"])]
    actions: list[np.ndarray] = []
    inputs: list[np.ndarray] = []
    rewards: list[float] = []
    cost, saturated, collision = 0.0, 0, False
    recurrent_state: Any = None
    first = True
    shape = env.action_space.shape
    while True:
        action, recurrent_state = policy.predict(
            obs, state=recurrent_state, episode_start=np.array([first]), deterministic=deterministic
        )
        first = False
        action = np.asarray(action)
        if action.size != int(np.prod(shape)):
            raise ValueError(
                f"policy {policy!r} returned an action of shape {action.shape}; the env expects {shape}"
            )
        action = action.reshape(shape)
        obs, reward, terminated, truncated, info = env.step(action)
        ts.append(float(info["t"]))
        errors.append(float(info["error_norm"]))
        states.append(np.array(info["state"]))
        clearances.append(_clearance(base, info["state"]))
        inputs.append(np.array(info["action_physical"], dtype=np.float64))
        rewards.append(float(reward))
        cost += float(info["cost"])
        saturated += bool(info["saturated"]) or bool(np.any(np.abs(action) >= 1.0))
        if keep_trajectory:
            actions.append(np.array(action, dtype=np.float64))
            observations.append(np.array(obs))
        if terminated or truncated:
            collision = bool(terminated)
            break
    steps = len(inputs)
    duration = ts[-1] - ts[0]
    u = np.array(inputs)
    ttg = settling_time(ts, errors, tolerance)
    trajectory = None
    if keep_trajectory:
        trajectory = Trajectory(
            t=np.array(ts),
            state=np.array(states),
            obs=np.array(observations),
            action=np.array(actions),
            action_physical=u,
            error=np.array(errors),
            reward=np.array(rewards),
            layout=_layout(base),
        )
    return EpisodeResult(
        episode=int(episode),
        seed=int(seed),
        time_to_goal=ttg,
        success=bool(math.isfinite(ttg) and not collision),
        episode_return=float(np.sum(rewards)),
        cost=cost,
        min_clearance=float(np.min(clearances)) if not math.isnan(clearances[0]) else math.nan,
        collision=collision,
        effort=float(np.sum(u * u) * dt),
        saturation=saturated / steps,
        chattering=total_variation_rate(u, duration),
        final_error=errors[-1],
        residual_error=residual_error(np.array(ts), np.array(errors)),
        settling_time_bound=bound,
        steps=steps,
        duration=duration,
        initial_state=[float(v) for v in states[0]],
        trajectory=trajectory,
    )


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
    """
    import gymnasium as gym

    import fts_gym  # noqa: F401  (registers the ids)

    kwargs = dict(env_kwargs or {})
    env = gym.make(env_id, **kwargs)
    if horizon is None:
        return env
    if not (isinstance(horizon, (int, float)) and math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon must be a number of seconds > 0, got {horizon!r}")
    steps = max(1, int(round(horizon / env.unwrapped.dt)))
    env.close()
    return gym.make(env_id, max_episode_steps=steps, **kwargs)


def default_horizon(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> float:
    """Episode length in seconds of ``gym.make(env_id, **env_kwargs)``: registry steps times ``dt``."""
    env = make_env(env_id, env_kwargs)
    try:
        return float(env.spec.max_episode_steps * env.unwrapped.dt)
    finally:
        env.close()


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
) -> list[EpisodeResult]:
    """Evaluate ``policy`` on ``n_episodes`` paired episodes.

    Parameters
    ----------
    policy : PolicyPredictor or callable
        An expert (:func:`fts_gym.make_expert`), an SB3 model or a callable
        ``obs -> action`` (wrapped by :func:`as_predictor`). An expert is built
        on an env instance; :func:`evaluate_expert` builds both for an id.
    env : str or gymnasium.Env
        An env id (made with :func:`make_env` and closed afterwards) or an env
        instance (used as is; ``env_kwargs`` and ``horizon`` must then be None).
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
        Called with each :class:`EpisodeResult` as it finishes (progress bars).

    Returns
    -------
    list of EpisodeResult
    """
    if initial_states is not None:
        initial_states = list(initial_states)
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
    owned = isinstance(env, str)
    if owned:
        env = make_env(env, env_kwargs, horizon)
    elif env_kwargs is not None or horizon is not None:
        raise ValueError("env_kwargs and horizon apply only when env is an id; got an env instance")
    policy = as_predictor(policy)
    results = []
    try:
        for i in range(int(n_episodes)):
            result = run_episode(
                policy,
                env,
                seed=int(seed) + i,
                episode=i,
                initial_state=None if initial_states is None else initial_states[i],
                deterministic=deterministic,
                keep_trajectory=keep_trajectories,
            )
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
    ``horizon``, ``progress``).
    """
    env, expert = make_expert_env(env_id, env_kwargs, gains, kwargs.pop("horizon", None))
    try:
        return evaluate(expert, env, n_episodes, seed=seed, **kwargs)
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
    from fts_gym import make_expert

    env = make_env(env_id, env_kwargs, horizon)
    try:
        return env, make_expert(env, **dict(gains or {}))
    except BaseException:
        env.close()
        raise


# ---------------------------------------------------------------------- summaries
def bootstrap_ci(
    values: Sequence[float],
    statistic: Callable[[np.ndarray], Any] = np.median,
    n_boot: int = 2000,
    confidence: float = 0.95,
    rng: np.random.Generator | int | None = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``statistic`` over finite ``values``.

    Resamples the values with replacement ``n_boot`` times (with ``rng``),
    computes ``statistic`` on each resample (along ``axis=1``) and returns the
    ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles. One value
    gives ``(v, v)``; none gives ``(nan, nan)``.
    """
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return math.nan, math.nan
    if x.size == 1:
        return float(x[0]), float(x[0])
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    samples = x[gen.integers(0, x.size, size=(int(n_boot), x.size))]
    stats = statistic(samples, axis=1)
    lo, hi = np.quantile(stats, [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0])
    return float(lo), float(hi)


def summarize(
    episodes: Sequence[EpisodeResult],
    n_boot: int = 2000,
    seed: int = 0,
    confidence: float = 0.95,
    metadata: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Success rate and per-metric median, mean and bootstrap intervals.

    Parameters
    ----------
    episodes : sequence of EpisodeResult
    n_boot : int
        Bootstrap resamples per interval.
    seed : int
        Seed of the bootstrap generator (one generator, metrics in :data:`METRICS` order).
    confidence : float
        Interval level.
    metadata : mapping, optional
        Stored under ``"metadata"`` (env id, kwargs, gains, ...).

    Returns
    -------
    dict
        ``{"n_episodes", "confidence", "n_boot", "success_rate",
        "success_rate_ci": [lo, hi], "metrics": {name: {"n", "n_nan", "median",
        "median_ci": [lo, hi], "mean", "mean_ci": [lo, hi], "min", "max"}},
        "metadata"}``. Each metric's statistics use its finite values only;
        ``n_nan`` counts the episodes left out (for ``time_to_goal``: the episodes
        that never settled; for ``min_clearance`` and ``settling_time_bound``: all
        episodes when the env has no obstacle or the policy no bound).
    """
    if len(episodes) == 0:
        raise ValueError("summarize needs at least one episode, got none")
    rng = np.random.default_rng(seed)
    metrics: dict[str, Any] = {}
    for name in METRICS:
        values = np.array([ep.metric(name) for ep in episodes], dtype=np.float64)
        finite = values[np.isfinite(values)]
        entry: dict[str, Any] = {"n": int(finite.size), "n_nan": int(values.size - finite.size)}
        if finite.size:
            entry.update(
                median=float(np.median(finite)),
                median_ci=list(bootstrap_ci(finite, np.median, n_boot, confidence, rng)),
                mean=float(np.mean(finite)),
                mean_ci=list(bootstrap_ci(finite, np.mean, n_boot, confidence, rng)),
                min=float(np.min(finite)),
                max=float(np.max(finite)),
            )
        else:
            entry.update(
                median=math.nan,
                median_ci=[math.nan, math.nan],
                mean=math.nan,
                mean_ci=[math.nan, math.nan],
                min=math.nan,
                max=math.nan,
            )
        metrics[name] = entry
    return {
        "n_episodes": len(episodes),
        "confidence": confidence,
        "n_boot": int(n_boot),
        "success_rate": metrics["success"]["mean"],
        "success_rate_ci": metrics["success"]["mean_ci"],
        "metrics": metrics,
        "metadata": dict(metadata or {}),
    }


# ---------------------------------------------------------------------- files
def write_episodes_csv(path: str | os.PathLike[str], episodes: Iterable[EpisodeResult]) -> Path:
    """Write one row per episode with :data:`CSV_COLUMNS` (atomically: temp file + ``os.replace``).

    NaN is written as ``nan``; booleans as 0/1; ``initial_state`` as a JSON list.
    """
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(CSV_COLUMNS), lineterminator="\n")
    writer.writeheader()
    for ep in episodes:
        writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in ep.as_row().items()})
    return atomic_write_text(path, buffer.getvalue())


def read_episodes_csv(path: str | os.PathLike[str]) -> list[EpisodeResult]:
    """Read a file written by :func:`write_episodes_csv` back into :class:`EpisodeResult` objects."""
    out = []
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            values: dict[str, Any] = {}
            for f in dataclasses.fields(EpisodeResult):
                column = "return" if f.name == "episode_return" else f.name
                if f.name == "trajectory":
                    continue
                raw = row[column]
                if f.name in ("episode", "seed", "steps"):
                    values[f.name] = int(raw)
                elif f.name in ("success", "collision"):
                    values[f.name] = bool(int(raw))
                elif f.name == "initial_state":
                    values[f.name] = [float(v) for v in json.loads(raw)]
                else:
                    values[f.name] = float(raw)
            out.append(EpisodeResult(**values))
    return out


def _json_safe(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else float(value)
    return value


def write_summary_json(path: str | os.PathLike[str], summary: Mapping[str, Any]) -> Path:
    """Write ``summary`` as indented JSON (NaN and inf as ``null``), atomically."""
    text = json.dumps(_json_safe(summary), indent=2, allow_nan=False) + "\n"
    return atomic_write_text(path, text)


# ---------------------------------------------------------------------- baseline runs
def short_name(env_id: str) -> str:
    """``"fts_gym/LinearSystem-v0"`` -> ``"LinearSystem-v0"`` (directory and column labels)."""
    return env_id.split("/")[-1]


def run_baseline(
    env_id: str,
    out_dir: str | os.PathLike[str] | None = None,
    n_episodes: int = 100,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    gains: Mapping[str, Any] | None = None,
    horizon: float | None = None,
    n_boot: int = 2000,
    progress: Callable[[EpisodeResult], None] | None = None,
) -> tuple[list[EpisodeResult], dict[str, Any]]:
    """Evaluate the expert of ``env_id`` and write ``episodes.csv`` and ``summary.json`` into ``out_dir``.

    Parameters
    ----------
    env_id : str
        Registered id.
    out_dir : path, optional
        Output directory (created); nothing is written when None.
    n_episodes, seed, env_kwargs, gains, horizon, progress
        See :func:`evaluate_expert`.
    n_boot : int
        Bootstrap resamples of :func:`summarize` (seeded with ``seed``).

    Returns
    -------
    episodes : list of EpisodeResult
    summary : dict
        :func:`summarize` output; ``metadata`` records the id, kwargs, gains,
        seed, horizon and package version, so the run can be repeated.
    """
    from fts_gym import __version__

    env, expert = make_expert_env(env_id, env_kwargs, gains, horizon)
    try:
        episodes = evaluate(expert, env, n_episodes, seed=seed, progress=progress)
    finally:
        env.close()
    metadata = {
        "env_id": env_id,
        "policy": repr(expert),
        "env_kwargs": dict(env_kwargs or {}),
        "gains": dict(gains or {}),
        "seed": int(seed),
        "horizon": horizon,
        "fts_gym_version": __version__,
    }
    summary = summarize(episodes, n_boot=n_boot, seed=seed, metadata=metadata)
    if out_dir is not None:
        write_episodes_csv(Path(out_dir) / "episodes.csv", episodes)
        write_summary_json(Path(out_dir) / "summary.json", summary)
    return episodes, summary


# ---------------------------------------------------------------------- reporting
#: Metrics shown by :func:`format_table`, with their units.
TABLE_METRICS: tuple[tuple[str, str], ...] = (
    ("time_to_goal", "s"),
    ("settling_time_bound", "s"),
    ("final_error", ""),
    ("residual_error", ""),
    ("min_clearance", ""),
    ("cost", "steps"),
    ("effort", "u^2 s"),
    ("saturation", ""),
    ("chattering", "1/s"),
    ("return", ""),
)


def _fmt(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    if x != 0 and (abs(x) >= 1e4 or abs(x) < 1e-3):
        return f"{x:.2e}"
    return f"{x:.3g}" if abs(x) < 1 else f"{x:.4g}"


def format_table(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """A plain-text table: one column per summary (labelled by its key), one row per metric.

    Each cell is ``median [lo, hi]`` (median and its bootstrap interval);
    ``time_to_goal`` adds ``(k NaN)`` when k episodes never settled.
    """
    labels = list(summaries)
    rows: list[list[str]] = [["", *labels]]
    rows.append(["episodes", *[str(summaries[k]["n_episodes"]) for k in labels]])
    cells = []
    for k in labels:
        s = summaries[k]
        lo, hi = s["success_rate_ci"]
        cells.append(f"{100 * s['success_rate']:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]")
    rows.append(["success", *cells])
    for name, unit in TABLE_METRICS:
        cells = []
        for k in labels:
            m = summaries[k]["metrics"][name]
            if m["n"] == 0:
                cell = "-"
            else:
                cell = f"{_fmt(m['median'])} [{_fmt(m['median_ci'][0])}, {_fmt(m['median_ci'][1])}]"
            if name == "time_to_goal" and m["n_nan"]:
                cell += f" ({m['n_nan']} NaN)"
            cells.append(cell)
        rows.append([f"{name} ({unit})" if unit else name, *cells])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [
        "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
        for r in rows
    ]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines) + "\nmedian [95% bootstrap CI]; '-' = not defined for this env/policy\n"


__all__ = [
    "METRICS",
    "CSV_COLUMNS",
    "CallablePolicy",
    "as_predictor",
    "Trajectory",
    "EpisodeResult",
    "settling_time",
    "total_variation_rate",
    "residual_error",
    "run_episode",
    "make_env",
    "default_horizon",
    "evaluate",
    "evaluate_expert",
    "make_expert_env",
    "run_baseline",
    "short_name",
    "bootstrap_ci",
    "summarize",
    "write_episodes_csv",
    "read_episodes_csv",
    "write_summary_json",
    "format_table",
]
