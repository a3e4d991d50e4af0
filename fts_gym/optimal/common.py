"""What every minimum-time bracket shares: the result type, the env it is computed for, and the replay."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from fts_gym.envs.base import FiniteTimeEnv
from fts_gym.envs.registry import task_of
from fts_gym.systems import SCALAR


@dataclass(frozen=True)
class MinimumTime:
    """A certified bracket on the minimum time to goal from one initial state.

    The minimum time is the least sample time ``N dt`` after which some admissible
    input sequence (the env's ``Box(-1, 1)`` times ``action_scale``, held over each
    period) keeps ``error_norm <= goal_tolerance`` at every later sample, with the
    env's safety constraint (ObstacleReaching: no step ending closer than
    ``safe_distance`` to the obstacle) kept at every step: the quantity that
    ``time_to_goal`` of :mod:`fts_gym.evaluation` measures for a policy.

    Attributes
    ----------
    lower, upper : float
        Seconds, ``lower <= minimum time <= upper``; ``lower`` is proven (see each
        method's docstring), ``upper`` is achieved by :attr:`actions`.
    actions : ndarray, shape (steps, action_dim), float64
        Normalized actions (entries in ``[-1, 1]``) that, replayed in the env from
        the initial state, enter the tolerance at ``upper`` and stay until the end
        (``steps`` is at least the episode length), holding inputs included.
    dt : float
        The env's control period.
    method : str
        How the bracket was computed.
    diagnostics : mapping
        Method-specific counts (LP solves, windows, candidate times).
    """

    lower: float
    upper: float
    actions: np.ndarray
    dt: float
    method: str
    diagnostics: Mapping[str, Any] = field(default_factory=dict)

    @property
    def lower_steps(self) -> int:
        """``lower`` in control periods."""
        return int(round(self.lower / self.dt))

    @property
    def upper_steps(self) -> int:
        """``upper`` in control periods."""
        return int(round(self.upper / self.dt))

    @property
    def gap(self) -> float:
        """``upper - lower`` in seconds."""
        return self.upper - self.lower

    @property
    def relative_gap(self) -> float:
        """``(upper - lower) / upper`` (0 when both are 0)."""
        return 0.0 if self.upper == 0.0 else self.gap / self.upper

    @property
    def exact(self) -> bool:
        """Whether the bracket pins the minimum time to one sample."""
        return self.lower_steps == self.upper_steps


@dataclass(frozen=True)
class Replay:
    """Samples of an open-loop replay: errors ``e_0..e_K``, cost per step, whether it collided."""

    errors: np.ndarray
    costs: np.ndarray
    collided: bool
    states: np.ndarray

    def settling_index(self, tolerance: float) -> int | None:
        """Smallest ``j`` with ``errors[k] <= tolerance`` for all ``k >= j`` (``None``: not settled or collided)."""
        inside = self.errors <= tolerance
        if self.collided or not inside[-1]:
            return None
        outside = np.flatnonzero(~inside)
        return 0 if outside.size == 0 else int(outside[-1] + 1)


def resolve_env(env_or_id: Any, env_kwargs: Mapping[str, Any]) -> tuple[Any, int]:
    """The base fts_gym env and its episode length in steps, from an env (wrapped or not) or an id.

    Parameters
    ----------
    env_or_id : gymnasium.Env or str
    env_kwargs : mapping
        Constructor arguments, only with an id.

    Returns
    -------
    env : FiniteTimeEnv
    horizon_steps : int
        ``spec.max_episode_steps`` of the env (its registry entry for an unregistered env).
    """
    if isinstance(env_or_id, str):
        wrapped = gym.make(env_or_id, **dict(env_kwargs))
        steps = wrapped.spec.max_episode_steps if wrapped.spec is not None else None
        env = wrapped.unwrapped
    else:
        if env_kwargs:
            raise ValueError(
                f"minimum_time: env_kwargs {sorted(env_kwargs)} are only allowed with an env id, not an env object"
            )
        env = getattr(env_or_id, "unwrapped", env_or_id)
        spec = getattr(env_or_id, "spec", None) or getattr(env, "spec", None)
        steps = getattr(spec, "max_episode_steps", None)
    if not isinstance(env, FiniteTimeEnv):
        raise TypeError(f"minimum_time: env_or_id must be an fts_gym env or env id, got {env_or_id!r}")
    if steps is None:
        steps = task_of(env).max_episode_steps
    return env, int(steps)


def replay(env: Any, initial_state: np.ndarray, actions: np.ndarray) -> Replay:
    """Step ``env``'s own sampled-data transition from ``initial_state`` under ``actions`` (no reset).

    The env's task (a randomized ObstacleReaching layout included) is left as it
    is, so the replay runs on the layout the bracket was computed for; the
    transition is the one :meth:`~fts_gym.envs.base.FiniteTimeEnv.step` runs.
    """
    state = env._augment(np.asarray(initial_state, dtype=np.float64)[None, :])[0].tolist()
    errors = [float(env._measure(state, 0, SCALAR)[1])]
    costs: list[float] = []
    states = [state[: env.state_dim]]
    collided = False
    for k, action in enumerate(np.asarray(actions, dtype=np.float64)):
        state, _, _, _, _, error, _, cost, _, collision = env._transition(state, k, action.tolist(), SCALAR)
        errors.append(float(error))
        costs.append(float(cost))
        states.append(state[: env.state_dim])
        if collision:
            collided = True
            break
    return Replay(np.array(errors), np.array(costs), collided, np.array(states))


def check_initial_state(env: Any, initial_state: Any) -> np.ndarray:
    """The env's own validation of a start (shape, finiteness, not inside the obstacle)."""
    return np.asarray(env.validate_initial_state(initial_state), dtype=np.float64)


def steps_to_time(steps: float, dt: float) -> float:
    """``steps * dt`` (``inf`` for ``inf``)."""
    return math.inf if math.isinf(steps) else steps * dt
