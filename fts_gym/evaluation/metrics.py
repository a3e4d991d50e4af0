"""The benchmark's metrics: one function each, used for experts and PPO, single and batched rollouts alike.

Notation (all from the env's ``info`` dicts): ``t_0 = 0 < t_1 < ... < t_K`` are
the sample times (``info["t"]`` of the reset and of each of the ``K`` steps),
``e_k`` the error norms ``info["error_norm"]``, ``x_k`` the states
``info["state"]``, ``u_k`` the physical inputs ``info["action_physical"]``
held over ``[t_k, t_{k+1})``, ``a_k`` the policy's actions (normalized units),
``r_k`` the rewards and ``dt`` the control period.

A rollout records these samples in an :class:`EpisodeSamples`;
:func:`episode_result` applies every metric to it and returns the
:class:`EpisodeResult`. Nothing here steps an env.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

#: Static task data copied into :attr:`Trajectory.layout`.
LAYOUT_KEYS = ("goal", "target", "obstacle", "obstacle_radius", "safe_distance", "goal_tolerance", "dt")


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

#: Columns of ``episodes.csv`` (:func:`fts_gym.evaluation.write_episodes_csv`).
CSV_COLUMNS: tuple[str, ...] = ("episode", "seed", *METRICS, "steps", "duration", "initial_state")

#: Fraction of the episode (at its end) over which ``residual_error`` is taken.
RESIDUAL_WINDOW = 0.2


# ---------------------------------------------------------------------- one function per metric
def time_to_goal(t: ArrayLike, error: ArrayLike, tolerance: float) -> float:
    """``time_to_goal``: the first sample time after which ``e_k <= tolerance`` holds until the episode ends.

    Reach and stay: ``t_j`` for the smallest ``j`` with ``e_k <= tolerance`` for
    every ``k >= j``. The reset sample counts, so an episode that starts inside
    the tolerance and never leaves it has ``time_to_goal = 0``. Only the samples
    are checked, not the continuous motion between them.

    Parameters
    ----------
    t, error : sequences of float, same length >= 1
        Sample times (increasing) and error norms.
    tolerance : float
        The env's ``goal_tolerance``.

    Returns
    -------
    float
        ``t[j]``; NaN if ``error[-1] > tolerance`` (never settled). NaN errors count as outside.
    """
    e = np.asarray(error, dtype=np.float64)
    times = np.asarray(t, dtype=np.float64)
    if e.shape != times.shape or e.ndim != 1 or e.size == 0:
        raise ValueError(
            f"t and error must be 1-D of the same nonzero length, got shapes {times.shape} and {e.shape}"
        )
    inside = e <= tolerance
    if not inside[-1]:
        return math.nan
    outside = np.flatnonzero(~inside)
    return float(times[0] if outside.size == 0 else times[outside[-1] + 1])


def success(time_to_goal: float, collision: bool) -> bool:
    """``success``: the episode settled (finite ``time_to_goal``) and did not collide."""
    return bool(math.isfinite(time_to_goal) and not collision)


def episode_return(rewards: np.ndarray) -> float:
    """``return``: ``sum_k r_k``, the undiscounted sum of the rewards (NumPy's pairwise sum)."""
    return float(np.sum(rewards))


def safety_cost(costs: ArrayLike) -> float:
    """``cost``: ``sum_k info["cost"]_k``, the number of steps that end in a safety violation.

    ObstacleReaching: steps that end closer than ``safe_distance`` to the
    obstacle; 0 for the other envs. Summed exactly (``math.fsum``).
    """
    return math.fsum(np.asarray(costs, dtype=np.float64).tolist())


def clearances(states: np.ndarray, obstacle: Any, safe_distance: float) -> np.ndarray:
    """``||x_k - o|| - d_c`` for each row ``x_k`` of ``states`` (the first ``len(o)`` entries are the position).

    The norm is ``sqrt(d . d)`` with NumPy's dot kernel on each row, the same
    arithmetic as ``np.linalg.norm`` of one row (``np.vecdot`` runs that kernel
    row by row; NumPy < 2 loops over the rows).
    """
    o = np.asarray(obstacle, dtype=np.float64)
    d = np.asarray(states, dtype=np.float64).reshape(-1, np.shape(states)[-1])[:, : o.size] - o
    vecdot = getattr(np, "vecdot", None)
    squared = vecdot(d, d) if vecdot is not None else np.array([row.dot(row) for row in d])
    return np.sqrt(squared) - safe_distance


def clearance(state: np.ndarray, obstacle: Any, safe_distance: Any) -> float:
    """``||x - o|| - d_c`` for the position part of one state, NaN for an env without an obstacle.

    Parameters
    ----------
    state : array
        One physical state; its first ``len(obstacle)`` entries are the position.
    obstacle : array or None
        Obstacle centre ``o``.
    safe_distance : float or None
        ``d_c``.
    """
    if obstacle is None or safe_distance is None:
        return math.nan
    return float(clearances(np.asarray(state)[None], obstacle, safe_distance)[0])


def min_clearance(states: np.ndarray, obstacle: Any, safe_distance: Any) -> float:
    """``min_clearance``: ``min_k ||x_k - o|| - d_c`` over all samples, the initial state included.

    Negative means the safe distance was violated; NaN for envs without an
    obstacle. The per-sample values are :func:`clearances`.
    """
    if obstacle is None or safe_distance is None:
        return math.nan
    return float(np.min(clearances(states, obstacle, safe_distance)))


def collision(terminated: bool) -> bool:
    """``collision``: the episode was terminated (the only termination in fts_gym is a collision)."""
    return bool(terminated)


def effort(u: np.ndarray, dt: float) -> float:
    """``effort``: ``sum_k ||u_k||^2 dt``, the integral of the squared physical input under the zero-order hold."""
    u = np.asarray(u, dtype=np.float64)
    return float(np.sum(u * u) * dt)


def saturation(actions: np.ndarray, env_saturated: np.ndarray) -> float:
    """``saturation``: the fraction of steps whose input is at its limit.

    A step counts when the env clipped the action (``info["saturated"]``: some
    entry outside ``[-1, 1]``) or some action entry is exactly ``+-1``: policies
    that clip before the env does (the experts' ``predict``, SB3's ``predict``
    for Box actions) hand the env in-range actions, so ``info["saturated"]``
    alone would miss their saturation.

    Parameters
    ----------
    actions : array, shape (K, m)
        The policy's actions ``a_k`` (normalized units).
    env_saturated : array of bool, shape (K,)
        ``info["saturated"]`` of each step.
    """
    a = np.asarray(actions, dtype=np.float64)
    at_limit = np.asarray(env_saturated, dtype=bool) | np.any(np.abs(a) >= 1.0, axis=1)
    return int(np.count_nonzero(at_limit)) / len(at_limit)


def total_variation_rate(u: np.ndarray, duration: float) -> float:
    """``chattering``: ``sum_{k>=1} ||u_k - u_{k-1}|| / t_K``, the total variation of the input per second.

    ``u`` has shape ``(K, m)``; 0 for ``K < 2`` or a zero duration.
    """
    u = np.asarray(u, dtype=np.float64)
    if len(u) < 2 or duration <= 0:
        return 0.0
    return float(np.linalg.norm(np.diff(u, axis=0), axis=1).sum() / duration)


def final_error(error: ArrayLike) -> float:
    """``final_error``: ``e_K``, the error norm at the end of the episode."""
    return float(np.asarray(error, dtype=np.float64)[-1])


def residual_error(t: np.ndarray, error: np.ndarray, window: float = RESIDUAL_WINDOW) -> float:
    """``residual_error``: ``max e_k`` over the samples with ``t_k >= (1 - window) t_K``.

    With the default window, the last fifth of the episode: the amplitude of
    the oscillation that sampling leaves around the goal (the finite-time
    controllers reach it exactly only in continuous time).
    """
    t = np.asarray(t, dtype=np.float64)
    error = np.asarray(error, dtype=np.float64)
    return float(np.max(error[t >= (1.0 - window) * t[-1]]))


def settling_time_bound(policy: Any, observation: np.ndarray) -> float:
    """``settling_time_bound``: the paper's bound on the settling time from the first observation.

    ``policy.settling_time_bound(obs_0)`` when the policy has that method and it
    returns a number (the experts, where the paper's proof gives computable
    constants: ``T <= ...`` of the theorem each expert implements); NaN otherwise.
    """
    fn = getattr(policy, "settling_time_bound", None)
    if not callable(fn):
        return math.nan
    value = fn(observation)
    return math.nan if value is None else float(value)


# ---------------------------------------------------------------------- one episode
@dataclass
class EpisodeSamples:
    """What a rollout records of one episode: the inputs of :func:`episode_result`.

    Attributes
    ----------
    t, error : ndarray, shape (K+1,)
        Sample times and error norms, the reset sample first.
    state : ndarray, shape (K+1, n)
        Physical states.
    action : ndarray, shape (K, m)
        The policy's actions (normalized units, before the env clips them).
    action_physical : ndarray, shape (K, m)
        Physical inputs held over each step.
    reward, cost : ndarray, shape (K,)
        Rewards and ``info["cost"]`` of each step.
    env_saturated : ndarray of bool, shape (K,)
        ``info["saturated"]`` of each step.
    terminated : bool
        The episode ended by termination (collision), not by the time limit.
    dt, goal_tolerance : float
        The env's control period and tolerance.
    obstacle : ndarray or None
        The episode's obstacle centre (None without an obstacle).
    safe_distance : float or None
    bound : float
        :func:`settling_time_bound` of the first observation.
    """

    t: np.ndarray
    error: np.ndarray
    state: np.ndarray
    action: np.ndarray
    action_physical: np.ndarray
    reward: np.ndarray
    cost: np.ndarray
    env_saturated: np.ndarray
    terminated: bool
    dt: float
    goal_tolerance: float
    obstacle: np.ndarray | None = None
    safe_distance: float | None = None
    bound: float = math.nan


@dataclass
class EpisodeResult:
    """Metrics of one episode (each defined by the function of the same name in this module).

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


def episode_result(
    samples: EpisodeSamples, episode: int, seed: int, trajectory: Trajectory | None = None
) -> EpisodeResult:
    """Apply every metric of this module to one episode's samples.

    Parameters
    ----------
    samples : EpisodeSamples
        The recorded episode (at least one step).
    episode, seed : int
        Index and reset seed, stored in the result.
    trajectory : Trajectory, optional
        Stored in ``result.trajectory`` (plots).
    """
    s = samples
    duration = float(s.t[-1] - s.t[0])
    ttg = time_to_goal(s.t, s.error, s.goal_tolerance)
    crashed = collision(s.terminated)
    return EpisodeResult(
        episode=int(episode),
        seed=int(seed),
        time_to_goal=ttg,
        success=success(ttg, crashed),
        episode_return=episode_return(s.reward),
        cost=safety_cost(s.cost),
        min_clearance=min_clearance(s.state, s.obstacle, s.safe_distance),
        collision=crashed,
        effort=effort(s.action_physical, s.dt),
        saturation=saturation(s.action, s.env_saturated),
        chattering=total_variation_rate(s.action_physical, duration),
        final_error=final_error(s.error),
        residual_error=residual_error(s.t, s.error),
        settling_time_bound=float(s.bound),
        steps=len(s.reward),
        duration=duration,
        initial_state=[float(v) for v in s.state[0]],
        trajectory=trajectory,
    )
