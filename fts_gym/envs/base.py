"""The machinery shared by the four environments.

An environment is a :class:`FiniteTimeEnv` subclass that supplies its physics as
a handful of small methods written against an arithmetic back end ``ops``
(:mod:`fts_gym.systems._ops`): Python floats for :class:`FiniteTimeEnv` itself,
NumPy arrays for the native vector env (:mod:`fts_gym.envs.vector`). The sampled-data
transition, the reward, the info values and all validation live here, once.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fts_gym.core.validation import (
    DIVERGENCE_LIMIT,
    MAGNITUDE_LIMIT,
    action_scale_vector,
    bounded_positive,
    is_real_array_like,
    quote,
    real_values,
    reset_options,
)
from fts_gym.envs._streams import RandomBatch
from fts_gym.envs._task_parameters import TaskParameter, TaskParameterView
from fts_gym.envs.rendering import Renderer
from fts_gym.systems import SCALAR

__all__ = ["INFO_KEYS", "FiniteTimeEnv", "TaskParameter", "TaskParameterView"]

INFO_KEYS = ("t", "state", "error_norm", "is_success", "cost", "action_physical", "saturated")


class _RenderModes(list[str]):
    """The render modes of ``metadata``, in which a non-string counts as listed.

    ``gymnasium.make`` looks a ``render_mode`` up in the class's modes before building the
    env and calls ``str`` methods on one it does not find (``render_mode=5`` was an
    ``AttributeError`` inside Gymnasium): a non-string is passed on to the env, whose own
    check names it. Strings are looked up as in a list, so ``"rgb_array_list"`` still gets
    Gymnasium's ``RenderCollection``.
    """

    def __contains__(self, item: object) -> bool:
        return not isinstance(item, str) or super().__contains__(item)


class FiniteTimeEnv(gym.Env[np.ndarray, np.ndarray]):
    """Base class of the fts_gym environments (see each subclass for its spec).

    Subclasses set ``state_dim``, ``action_dim``, ``obs_dim``, ``error_scale`` and
    implement ``_advance``, ``_measure``, ``_sample_initial_state`` and
    ``_check_initial_state``. Every method that
    takes ``ops`` works on a list of state components that are either Python
    floats or equal-length float64 arrays.

    Reward (all envs)::

        r = -dt * (e / error_scale + e / (e + goal_tolerance) + effort_weight * ||a||^2
                   + violation_weight * cost) - collision_penalty * collision

    with ``e`` = ``error_norm`` after the step and ``a`` the clipped normalized
    action. The first term pulls from far away, the second (bounded, slope
    ``1/goal_tolerance`` at 0) rewards settling inside the tolerance, which is
    what ``time_to_goal`` measures. Both only reshape the same task.

    Episode end (all envs, besides each env's own rules): an episode whose
    ``error_norm`` passes :data:`~fts_gym.core.validation.DIVERGENCE_LIMIT` (1e60; an
    open loop running away) is truncated, with ``info["diverged"] = True``, while
    every value is still finite (user-given magnitudes are at most 1e30).

    Perturbations (every env's ``perturbation`` argument, off by default):
    :mod:`fts_gym.envs._perturbed` (``_perturbed`` is its runtime, ``None`` when off).
    """

    metadata: dict[str, Any] = {"render_modes": _RenderModes(["human", "rgb_array"]), "render_fps": 20}

    _dt: float  # the task parameters' values, read directly on the hot path (set by TaskParameter)
    _action_scale: np.ndarray
    _goal_tolerance: float

    dt = TaskParameter()
    action_scale = TaskParameter()
    goal_tolerance = TaskParameter()
    perturbation = TaskParameter()  # the parsed Perturbation or None (fts_gym.envs._perturbed.install)

    state_dim: int
    #: Extra internal state components after the physical ones (carried, not reported).
    hidden_dim: int = 0
    action_dim: int
    error_scale: float = 1.0
    effort_weight: float = 0.01
    violation_weight: float = 1.0
    collision_penalty: float = 10.0
    _perturbed: Any = None

    def __init__(
        self,
        dt: float,
        action_scale: float | Sequence[float],
        goal_tolerance: float,
        render_mode: str | None,
    ) -> None:
        name = type(self).__name__
        self.dt = bounded_positive(name, "dt", dt)
        self.action_scale = action_scale_vector(name, action_scale, self.action_dim)
        self.goal_tolerance = bounded_positive(name, "goal_tolerance", goal_tolerance)
        modes = list(self.metadata["render_modes"])
        if render_mode is not None and (not isinstance(render_mode, str) or render_mode not in modes):
            raise ValueError(f"{name}: render_mode must be one of {modes} or None, got {quote(render_mode)}")
        self.render_mode = render_mode
        self._render_human = render_mode == "human"
        self._scale = tuple(float(s) for s in self.action_scale)
        self._action_shape = (self.action_dim,)
        self.action_space = spaces.Box(-1.0, 1.0, (self.action_dim,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float64)
        self._state: list[float] = [0.0] * (self.state_dim + self.hidden_dim)
        self._step_index = 0
        self._renderer: Any = None
        self._trail: list[np.ndarray] = []
        self.metadata = dict(self.metadata, render_fps=max(1, round(1.0 / self.dt)))

    # ------------------------------------------------------------------ physics hooks
    obs_dim: int

    def _advance(self, state: list[Any], k: Any, u: list[Any], ops: Any) -> list[Any]:
        """Exact zero-order-hold step of the physical state over ``[k dt, (k + 1) dt]``."""
        raise NotImplementedError

    def _measure(self, state: list[Any], k: Any, ops: Any) -> tuple[list[Any], Any, Any, Any]:
        """Everything read off a state at step ``k`` (time ``k dt``), in one pass.

        Returns ``(observation components, error_norm, violation, collision)``: the
        observation in relative coordinates, the distance to the goal or reference, whether
        a safety constraint is violated (``cost`` = 1), and whether the episode ends by
        collision (both ``None`` without a safety constraint). One hook, so that shared
        quantities (the reference at ``t``, the obstacle distance) are computed once per step.
        """
        raise NotImplementedError

    def _error_norm(self, state: list[Any], k: Any, ops: Any) -> Any:
        """Distance to the goal or reference at step ``k``."""
        return self._measure(state, k, ops)[1]

    def _sample_initial_states(self, streams: RandomBatch) -> np.ndarray:
        """Initial physical states, one row per stream (its own draws; a single env passes its ``np_random``)."""
        raise NotImplementedError

    def _check_initial_state(self, state: np.ndarray) -> None:
        """Raise ``ValueError`` if ``state`` may not start an episode (shape is checked already)."""

    def _new_episode(self, rng: np.random.Generator) -> None:
        """Per-episode randomization of task parameters (ObstacleReaching's goal and obstacle)."""

    #: Whether ``_new_episode`` redraws task parameters (then starts are drawn one episode at a time).
    randomizes_task: bool = False
    #: Public task parameters redrawn per episode -> the key of their components in ``_episode_parameters``.
    episode_parameter_names: ClassVar[dict[str, str]] = {}

    # ------------------------------------------------------------------ shared transition
    def _transition(
        self,
        state: Any,
        step_index: Any,
        action: Any,
        ops: Any,
        splice: Callable[..., tuple[Any, Any]] | None = None,
    ) -> tuple[Any, ...]:
        """One sampled-data step on back end ``ops`` (the single and the vector env both call this).

        ``splice(next_state, k_next) -> (next_state, k_next)``, if given, runs
        between the physics and the measurement: the vector env uses it to
        restart sub-envs in the same pass.

        ``step_index`` is an int, or for :data:`~fts_gym.systems.ARRAY` an int array when the
        sub-envs are at different steps. Returns ``(next_state, observation, t_next, u,
        saturated, error, success, cost, reward, terminated)``: Python scalars/lists for
        ``SCALAR``, arrays for ``ARRAY`` (``t_next`` is a float, and state-independent
        observation components may be floats, when ``step_index`` is an int).
        """
        effort, u, saturated = ops.clip_scale(action, self._scale)  # effort: ||clip(a)||^2
        dt = self._dt
        next_state = self._advance(state, step_index, u, ops)
        k_next = step_index + 1
        if splice is not None:
            next_state, k_next = splice(next_state, k_next)
        t_next = k_next * dt
        obs, error, violation, collision = self._measure(next_state, k_next, ops)
        # tracking penalty + effort_weight * effort (a + b == b + a in IEEE 754), with augmented assignments,
        # which run in place on arrays.
        penalty = self.tracking_penalty(error)
        effort *= self.effort_weight
        penalty += effort
        if violation is None:  # no safety constraint: cost 0, never terminates
            # 0.0 and False shaped as error, on either back end, without a call (error >= 0, finite).
            cost, collision = 0.0 * error, error < 0.0
            penalty *= -dt
            reward = penalty
        else:
            cost, hit = ops.indicators(violation, collision)
            penalty += self.violation_weight * cost
            penalty *= -dt
            reward = penalty
            reward -= self.collision_penalty * hit
        success = error <= self._goal_tolerance
        return next_state, obs, t_next, u, saturated, error, success, cost, reward, collision

    def tracking_penalty(self, error: Any) -> Any:
        """The reward's error terms per second, ``e / error_scale + e / (e + goal_tolerance)``.

        Parameters
        ----------
        error : float or numpy.ndarray
            ``error_norm`` values (float64, >= 0).

        Returns
        -------
        float or numpy.ndarray
            The penalty, of ``error``'s shape (a new array for an array).
        """
        penalty = error / (error + self._goal_tolerance)
        penalty += error if self.error_scale == 1.0 else error / self.error_scale  # e / 1 == e
        return penalty

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        initial = reset_options(type(self).__name__, options)
        # A rejected reset changes nothing: a given start is checked before reseeding, or,
        # when the episode's task is drawn first (a randomized layout), undone after.
        undo = None
        if initial is not None:
            if self.randomizes_task:
                undo = self._reset_undo()
            else:
                self.validate_initial_state(initial)
        super().reset(seed=seed)
        try:
            self._state, obs, info = self._start_episode(self.np_random, initial)
        except ValueError:
            if undo is not None:
                undo()
            raise
        self._step_index = 0
        self._trail = []
        if self.render_mode == "human":
            self.render()
        return np.array(obs), info

    def _reset_undo(self) -> Callable[[], None]:
        """A function that puts the generator and the per-episode task back as they are now."""
        rng, seed = self._np_random, self._np_random_seed
        rng_state = None if rng is None else rng.bit_generator.state
        task = self._episode_task()

        def undo() -> None:
            self._np_random, self._np_random_seed = rng, seed
            if rng is not None:
                rng.bit_generator.state = rng_state  # type: ignore[assignment]  # a saved state dict
            self._restore_episode_task(task)

        return undo

    def _episode_task(self) -> Any:
        """The per-episode task parameters, for :meth:`_restore_episode_task` (``None`` if the task is fixed)."""
        return None

    def _restore_episode_task(self, task: Any) -> None:
        """Put back the per-episode task parameters saved by :meth:`_episode_task`."""

    def _start_episode(
        self, rng: np.random.Generator, initial_state: Any
    ) -> tuple[list[float], list[float], dict[str, Any]]:
        """Draw (or validate) an episode's start: ``(state components, observation components, info)``."""
        state = self._draw_starts(RandomBatch.of(rng), [initial_state])[0][0].tolist()
        obs, error, violation, _ = self._measure(state, 0, SCALAR)
        info = self._reset_info(state, error, violation)
        if self._perturbed is not None:  # observation noise, infos
            self._perturbed.on_single_reset(obs, info)
        return state, obs, info

    def _draw_starts(
        self, streams: RandomBatch, initial_states: Sequence[Any] | None
    ) -> tuple[np.ndarray, list[dict[str, list[float]]]]:
        """:meth:`_draw_task_and_starts`, then a perturbation's per-episode draws (from the same streams)."""
        starts, params = self._draw_task_and_starts(streams, initial_states)
        if self._perturbed is not None:
            params = self._perturbed.draw_episodes(streams, params, len(streams))
        return starts, params

    def _draw_task_and_starts(
        self, streams: RandomBatch, initial_states: Sequence[Any] | None
    ) -> tuple[np.ndarray, list[dict[str, list[float]]]]:
        """Redraw task parameters and initial states for a batch of episodes.

        Returns the internal start states, one row per stream (given ``initial_states`` are
        validated, ``None`` entries or ``None`` alone are sampled), and each episode's task
        parameters (:meth:`_episode_parameters`). The single env calls this with one stream,
        the vector env with one per sub-env being reset: both draw identical episodes.
        """
        k = len(streams)
        params: list[dict[str, list[float]]] = []
        if initial_states is None and not self.randomizes_task:  # every row sampled (an autoreset)
            return self._augment(self._sample_initial_states(streams)), params
        if initial_states is None:
            initial_states = [None] * k
        if self.randomizes_task:
            starts = np.empty((k, self.state_dim))
            for i, (rng, given) in enumerate(zip(streams.generators(), initial_states)):
                self._new_episode(rng)
                starts[i] = (
                    self._sample_initial_states(streams.subset([i]))[0]
                    if given is None
                    else self.validate_initial_state(given)
                )
                params.append(self._episode_parameters())
            return self._augment(starts), params
        sampled = [i for i, given in enumerate(initial_states) if given is None]
        if len(sampled) == k:
            return self._augment(self._sample_initial_states(streams)), params
        starts = np.empty((k, self.state_dim))
        if sampled:
            starts[sampled] = self._sample_initial_states(streams.subset(sampled))
        for i, given in enumerate(initial_states):
            if given is not None:
                starts[i] = self.validate_initial_state(given)
        return self._augment(starts), params

    def _augment(self, starts: np.ndarray) -> np.ndarray:
        """Internal states from physical starts (rows; appends the ``hidden_dim`` carried components)."""
        return starts

    def _reset_info(self, state: list[float], error: float, violation: Any) -> dict[str, Any]:
        """The info of a single env's reset (the vector env builds rows of it: ``_reset_info_rows``)."""
        return {
            "t": 0.0,
            "state": np.array(state[: self.state_dim]),
            "error_norm": error,
            "is_success": error <= self.goal_tolerance,
            "cost": 1.0 if violation else 0.0,  # None (no constraint) counts as 0
            "action_physical": np.zeros(self.action_dim),
            "saturated": False,
        }

    def _reset_info_rows(self, states: np.ndarray, error: np.ndarray, violation: Any) -> dict[str, Any]:
        """The infos of resets of many sub-envs at once: :meth:`_reset_info` with one row per state."""
        rows = len(error)
        return {
            "t": np.zeros(rows),
            "state": states[:, : self.state_dim],
            "error_norm": error,
            "is_success": error <= self.goal_tolerance,
            "cost": np.zeros(rows) if violation is None else violation.astype(np.float64),
            "action_physical": np.zeros((rows, self.action_dim)),
            "saturated": np.zeros(rows, dtype=bool),
        }

    def _episode_parameters(self) -> dict[str, list[float]]:
        """Task parameters redrawn per episode, as component lists (attribute name -> values; empty if fixed)."""
        return {}

    def validate_initial_state(self, initial_state: Any) -> np.ndarray:
        """Check a user-given physical initial state; return it as float64.

        Raises
        ------
        ValueError
            Wrong shape, non-finite entries, or a state that may not start an episode.
        """
        name = type(self).__name__
        try:
            if not is_real_array_like(initial_state):
                raise ValueError
            state = (
                np.array(initial_state, dtype=np.float64).reshape(-1) if np.ndim(initial_state) <= 1 else None
            )
        except (TypeError, ValueError):
            raise ValueError(
                f"{name}: initial_state must be an array of {self.state_dim} numbers, got {quote(initial_state)}"
            ) from None
        if state is None or state.shape != (self.state_dim,):
            raise ValueError(
                f"{name}: initial_state must have shape ({self.state_dim},) ({self.state_doc}), got {quote(initial_state)}"
            )
        if not np.all(np.isfinite(state)):
            raise ValueError(f"{name}: initial_state must be finite, got {quote(initial_state)}")
        if np.max(np.abs(state)) > MAGNITUDE_LIMIT:
            raise ValueError(
                f"{name}: initial_state entries must be at most {MAGNITUDE_LIMIT:g} in magnitude, got {quote(initial_state)}"
            )
        self._check_initial_state(state)
        return state

    state_doc: str = "the physical state"

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if type(action) is np.ndarray and action.shape == self._action_shape and action.dtype.kind == "f":
            values = action.tolist()
        else:
            values = real_values(type(self).__name__, "action", action, self._action_shape).tolist()
        if not math.isfinite(
            sum(values)
        ):  # one check on the hot path; the sum of finite values overflows only past 1e308
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"{type(self).__name__}: action must be finite, got {quote(action)}")
        k = self._step_index
        state, obs, t, u, saturated, error, success, cost, reward, collision = self._transition(
            self._state, k, values, SCALAR
        )
        self._state = state
        self._step_index = k + 1
        info = {
            "t": t,
            "state": np.array(state[: self.state_dim] if self.hidden_dim else state),
            "error_norm": error,
            "is_success": success,
            "cost": cost,
            "action_physical": np.array(u),
            "saturated": saturated,
        }
        diverged = error > DIVERGENCE_LIMIT
        if diverged:  # an open loop running away: end the episode while every value is finite
            info["diverged"] = True
        if self._perturbed is not None:  # observation noise, infos
            self._perturbed.on_single_step(obs, info)
        if self._render_human:
            self.render()
        return np.array(obs), reward, collision, diverged, info

    @property
    def t(self) -> float:
        """Time since reset in seconds."""
        return self._step_index * self.dt

    @property
    def state(self) -> np.ndarray:
        """A copy of the physical state."""
        return np.array(self._state[: self.state_dim])

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                f"You are calling render method without specifying any render mode. "
                f'You can specify the render_mode at initialization, e.g. gym.make("{self.spec.id if self.spec else type(self).__name__}", render_mode="rgb_array")'
            )
            return None

        if self._renderer is None:
            self._renderer = Renderer(self.render_mode, self.metadata["render_fps"])
        self._trail.append(self._trail_point())
        return self._renderer.draw(self._scene())

    def _trail_point(self) -> np.ndarray:
        return np.array(self._state[:2])

    def _scene(self) -> dict[str, Any]:
        raise NotImplementedError

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
