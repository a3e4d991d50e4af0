"""Native NumPy vector envs: one batched implementation per env, on the single env's own physics.

``gym.make_vec("fts_gym/NIntegrator-v0", num_envs=4096)`` returns a
:class:`FiniteTimeVectorEnv`. It holds two instances of the single env class:

* a *batch model*, whose hooks (``_advance``, ``_measure``) and shared
  ``_transition`` run on the :data:`~fts_gym.systems.ARRAY` back end, one ufunc
  per operation over all sub-envs;
* a *sampler*, whose ``_draw_starts`` draws the starts of the sub-envs being
  reset, each from that sub-env's own ``numpy.random.Generator``
  (:class:`~fts_gym.envs._streams.Streams`: the same calls, so the same draws,
  as a single env's ``np_random``).

So physics, reward, info, validation and initial-state distributions have one
implementation. Sub-env ``i`` reset with ``seed`` uses ``seed + i``, exactly as
:class:`gymnasium.vector.SyncVectorEnv`, and elementwise float64 arithmetic in a
fixed order makes the two bitwise identical.
"""

from __future__ import annotations

import copy
import warnings
from typing import Any, ClassVar

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fts_gym.core.validation import (
    DIVERGENCE_LIMIT,
    MAX_NUM_ENVS,
    dimension,
    is_real_array_like,
    optional_integer,
    quote,
    vector_seeds,
)
from fts_gym.envs._streams import RandomBatch, Streams
from fts_gym.envs.base import INFO_KEYS, FiniteTimeEnv, TaskParameter, TaskParameterView
from fts_gym.envs.registry import env_class_named
from fts_gym.systems import ARRAY

_MASK_KEYS = tuple("_" + key for key in INFO_KEYS)


class FiniteTimeVectorEnv(VectorEnv):
    """Batched front end of a :class:`~fts_gym.envs.base.FiniteTimeEnv` subclass.

    Parameters
    ----------
    num_envs : int
        Number of sub-environments.
    max_episode_steps : int, optional
        Truncation length (``gym.make_vec`` passes the registered value).
    autoreset_mode : AutoresetMode or str
        ``NEXT_STEP`` (default), ``SAME_STEP`` (the done sub-env is reset in the same
        step; ``info["final_obs"]`` and ``info["final_info"]`` hold its last step) or
        ``DISABLED`` (reset with ``options={"reset_mask": mask}``).
    render_mode : None
        Rendering is offered by the single env only.
    **kwargs
        The single env's constructor arguments, validated by it.

    Notes
    -----
    ``reset(options={"initial_state": x})`` takes one state for every sub-env (shape
    ``(state_dim,)``) or one per sub-env (``(num_envs, state_dim)``). Infos are dicts of
    arrays with ``_key`` masks (Gymnasium's vector convention).
    Observations (of ``reset`` and ``step``) are fresh ``(num_envs, obs_dim)`` arrays in
    Fortran order (one write per component; ``np.ascontiguousarray`` gives C order).

    A sub-env whose error norm passes :data:`~fts_gym.core.validation.DIVERGENCE_LIMIT` is
    truncated, with ``info["diverged"]`` True for it (the key is present on the steps where
    some sub-env diverged), while its values are still finite.
    Task parameters (``dt``, ``action_scale``, ``goal``, ``A``, ...) read as on the single
    env, fixed at construction; those redrawn every episode (a randomized layout) read as
    one row per sub-env, shape ``(num_envs, n)``, once reset. Perturbations: ``_perturbed``.
    """

    env_class: ClassVar[type[FiniteTimeEnv]]
    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "env_class" in cls.__dict__:
            for name in dir(cls.env_class):
                if isinstance(getattr(cls.env_class, name, None), TaskParameter):
                    view = TaskParameterView()
                    view.__set_name__(cls, name)
                    setattr(cls, name, view)

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        name = f"{type(self).__name__}"
        num_envs = dimension(name, "num_envs", num_envs, 1, MAX_NUM_ENVS)
        max_episode_steps = optional_integer(name, "max_episode_steps", max_episode_steps, 1)
        try:
            self.autoreset_mode = (
                AutoresetMode(autoreset_mode)
                if not isinstance(autoreset_mode, AutoresetMode)
                else autoreset_mode
            )
        except ValueError:
            raise ValueError(
                f"{name}: autoreset_mode must be one of {[m.value for m in AutoresetMode]}, got {autoreset_mode!r}"
            ) from None
        if render_mode is not None:
            raise ValueError(
                f"{name}: rendering is offered by the single env only; got render_mode={render_mode!r}"
            )
        self.render_mode = None
        self.metadata = dict(self.metadata, autoreset_mode=self.autoreset_mode)
        self.num_envs = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self._batch = self.env_class(**kwargs)
        self._sampler = self.env_class(**kwargs)
        self.single_action_space = self._batch.action_space
        self.single_observation_space = self._batch.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        n = self.num_envs
        self._state = [np.zeros(n) for _ in range(self._batch.state_dim + self._batch.hidden_dim)]
        # Steps since each sub-env's reset: one int while all sub-envs are in step
        # (they start together and, unless one terminates, end together), else an
        # int array. The int lets time-dependent hooks (the tracking reference)
        # look a value up once instead of gathering it per sub-env.
        self._step_index: int | np.ndarray = 0
        self._done = np.zeros(n, dtype=bool)
        self._any_done = False
        self._ended = np.zeros(0, dtype=np.intp)  # sub-envs restarted by the current step (NEXT_STEP)
        self._spliced_step_index: int | np.ndarray = 0
        self._streams = Streams([seeding.np_random(None)[0] for _ in range(n)])
        self._params: dict[str, list[np.ndarray]] = {}
        self._started = False

    @property
    def unwrapped_model(self) -> FiniteTimeEnv:
        """The single env instance holding the task parameters (``dt``, ``action_scale``, ...)."""
        return self._sampler

    @property
    def state(self) -> np.ndarray:
        """A copy of every sub-env's physical state, shape ``(num_envs, state_dim)``."""
        return np.array(self._state[: self._batch.state_dim]).T.copy()

    @property
    def t(self) -> np.ndarray:
        """Time since each sub-env's reset in seconds, shape ``(num_envs,)``."""
        return np.broadcast_to(self._step_index, (self.num_envs,)) * self._sampler.dt

    def __getattr__(self, name: str) -> Any:
        # Other public attributes (obs_dim, reference(t), ...) read like the single env's (not via __dict__: slower).
        if name.startswith("_"):
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return getattr(self._sampler, name)

    def is_per_episode(self, name: str) -> bool:
        """Whether the task parameter ``name`` currently reads as one row per sub-env (redrawn per episode)."""
        return self.env_class.episode_parameter_names.get(name) in self._params

    def _task_parameter(self, name: str) -> Any:
        per_episode = self.env_class.episode_parameter_names.get(name)
        if per_episode in self._params:
            rows = np.array(self._params[per_episode]).T
            rows.flags.writeable = False
            return rows
        return getattr(self._sampler, name)

    # ------------------------------------------------------------------ resets
    def _place_starts(
        self, indices: np.ndarray, initial_states: list[Any] | None, components: list[np.ndarray]
    ) -> list[dict[str, list[float]]]:
        """Draw the starts of sub-envs ``indices`` and write them into the state ``components``.

        The starts are drawn by the single env's ``_draw_starts``, each from the
        sub-env's own stream (so the draws equal a single env's). Per-episode task
        parameters (a randomized layout) are written into the batch model's
        per-sub-env arrays; their values for these sub-envs are returned.
        """
        given = None if initial_states is None else [initial_states[i] for i in indices]
        rows, params = self._sampler._draw_starts(RandomBatch(self._streams, indices), given)
        for j, component in enumerate(components):
            component[indices] = rows[:, j]
        for key in params[0] if params else ():
            values = np.array([p[key] for p in params])
            if key not in self._params:
                self._params[key] = [np.zeros(self.num_envs) for _ in range(values.shape[1])]
                setattr(self._batch, key, self._params[key])
            for full, column in zip(self._params[key], values.T):
                full[indices] = column
        return params

    def _restarted_step_index(self, step_index: int | np.ndarray, indices: np.ndarray) -> int | np.ndarray:
        """``step_index`` with the sub-envs ``indices`` back at 0 (an int again when all are)."""
        if len(indices) == self.num_envs:
            return 0
        if isinstance(step_index, int):
            step_index = np.full(self.num_envs, step_index, dtype=np.int64)
        step_index[indices] = 0
        return step_index

    def _reset_many(
        self, indices: np.ndarray, initial_states: list[Any] | None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the sub-envs ``indices``: observation rows and info rows for them, measured at once."""
        params = self._place_starts(indices, initial_states, self._state)
        self._step_index = self._restarted_step_index(self._step_index, indices)
        model = self._batch
        if params and params[0]:  # measure with these sub-envs' own layouts
            model = copy.copy(self._batch)
            for key in params[0]:
                setattr(model, key, [full[indices] for full in self._params[key]])
        columns = [component[indices] for component in self._state]
        obs_c, error, violation, _ = model._measure(columns, 0, ARRAY)
        rows = np.array(columns[: self._batch.state_dim]).T
        obs, info = _rows(obs_c, len(indices)), self._batch._reset_info_rows(rows, error, violation)
        if self._batch._perturbed is not None:  # observation noise, infos (fts_gym.envs._perturbed)
            self._batch._perturbed.on_vector_rows(self, obs, info, indices)
        return obs, info

    def _splice_restarts(
        self, next_state: list[np.ndarray], k_next: int | np.ndarray
    ) -> tuple[list[np.ndarray], int | np.ndarray]:
        """NEXT_STEP autoreset inside a step: sub-envs that ended last step restart here.

        Called by ``_transition`` between the physics and the measurement: the
        ended sub-envs' rows of the advanced state are replaced by fresh starts
        at step 0, so one measurement serves stepped and restarted sub-envs
        (a restart's observation, error and cost are the measured start's, as a
        single env's reset computes them).
        """
        ended = self._ended = np.flatnonzero(self._done)
        self._place_starts(ended, None, next_state)
        self._spliced_step_index = self._restarted_step_index(k_next, ended)
        return next_state, self._spliced_step_index

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        mask, initial = self._reset_request(options)
        n = self.num_envs
        indices = np.flatnonzero(mask)
        # Everything that can be rejected is checked before anything changes.
        per_env = self._split_initial_state(initial)
        if per_env is not None and not self._sampler.randomizes_task:
            for index in indices:
                self._sampler.validate_initial_state(per_env[index])
        reseeded = self._generators_for_seed(seed, indices)
        # A randomized layout is drawn before a given start can be checked against it: keep the streams to undo.
        undo = (
            self._streams.snapshot(indices) if per_env is not None and self._sampler.randomizes_task else None
        )
        for i, generator in reseeded.items():
            self._streams.reseed(i, generator)
        if self._started:  # sub-envs not reset keep their observation, a function of their state
            obs = _rows(self._batch._measure(self._state, self._step_index, ARRAY)[0], n)
        else:
            obs = np.zeros((n, self._batch.obs_dim), order="F")
        try:
            obs_rows, info_rows = self._reset_many(indices, per_env)
        except ValueError:
            if undo is not None:
                self._streams.restore(undo)
            raise
        obs[indices] = obs_rows
        infos: dict[str, Any] = {}
        for key, value in info_rows.items():
            infos[key] = np.zeros((n,) + value.shape[1:], dtype=value.dtype)
            infos[key][indices] = value
            infos["_" + key] = mask.copy()
        self._done[mask] = False
        self._any_done = bool(self._done.any())
        self._started = True
        return obs, infos

    def _reset_request(self, options: Any) -> tuple[np.ndarray, Any]:
        """The reset options checked: ``(mask of the sub-envs to reset, initial_state option or None)``."""
        name, n = type(self).__name__, self.num_envs
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"{name}: reset options must be a dict, got {quote(options)}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        initial = options.pop("initial_state", None)
        if options:
            raise ValueError(
                f"{name}: unknown reset option(s) {sorted(options)}; allowed: 'initial_state', 'reset_mask'"
            )
        if mask is None:
            return np.ones(n, dtype=bool), initial
        given = mask
        try:
            mask = np.asarray(mask)
        except ValueError:  # a ragged nested list: no array at all
            mask = None
        if mask is None or mask.shape != (n,) or mask.dtype != np.bool_:
            raise ValueError(f"{name}: reset_mask must be a bool array of shape ({n},), got {quote(given)}")
        if not mask.any():
            raise ValueError(f"{name}: reset_mask must have at least one True entry, got {quote(mask)}")
        if not self._started and not mask.all():
            raise ValueError(f"{name}: the first reset must reset every sub-env; got reset_mask={mask!r}")
        return mask, initial

    def _generators_for_seed(self, seed: Any, indices: np.ndarray) -> dict[int, np.random.Generator]:
        """The new generators of the sub-envs ``indices`` that ``seed`` reseeds (as each single env's ``reset(seed=...)``).

        ``seed`` is an int (sub-env ``i`` gets ``seed + i``), a list of ints or
        ``None`` per sub-env (``None`` keeps that sub-env's stream, as a single
        env's ``reset(seed=None)`` does), or ``None``.
        """
        seeds = vector_seeds(type(self).__name__, seed, self.num_envs)
        if seeds is None:
            return {}
        return {int(i): seeding.np_random(seeds[i])[0] for i in indices if seeds[i] is not None}

    def _split_initial_state(self, initial: Any) -> list[Any] | None:
        """One given start per sub-env, or ``None`` when every start is sampled."""
        n, d = self.num_envs, self._batch.state_dim
        if initial is None:
            return None
        try:
            if not is_real_array_like(initial):
                raise ValueError
            arr = np.asarray(initial, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"{type(self).__name__}: initial_state must be numbers of shape ({d},) or ({n}, {d}), got {quote(initial)}"
            ) from None
        if arr.shape == (d,):
            return [arr] * n
        if arr.shape == (n, d):
            return list(arr)
        raise ValueError(
            f"{type(self).__name__}: initial_state must have shape ({d},) or ({n}, {d}), got shape {arr.shape}: {quote(initial)}"
        )

    def _store_info(self, infos: dict[str, Any], info: dict[str, Any], i: int) -> None:
        """Write one sub-env's info into the batched info dict (Gymnasium's ``_key`` mask convention)."""
        n = self.num_envs
        for key, value in info.items():
            if key not in infos:
                arr = np.asarray(value)
                infos[key] = np.zeros((n,) + arr.shape, dtype=arr.dtype)
                infos["_" + key] = np.zeros(n, dtype=bool)
            infos[key][i] = value
            infos["_" + key][i] = True

    # ------------------------------------------------------------------ steps
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError(f"{type(self).__name__}: call reset() before step()")
        columns = self._action_columns(actions)
        n = self.num_envs
        if self.autoreset_mode is AutoresetMode.DISABLED and self._any_done:
            raise RuntimeError(
                f"{type(self).__name__}: sub-env(s) {np.flatnonzero(self._done).tolist()} ended; reset them with options={{'reset_mask': mask}}"
            )
        # NEXT_STEP: sub-envs that ended last step restart instead of stepping, spliced into this step.
        restarting = self.autoreset_mode is AutoresetMode.NEXT_STEP and self._any_done
        state, obs_c, t, u, saturated, error, success, cost, reward, terminated = self._batch._transition(
            self._state, self._step_index, columns, ARRAY, self._splice_restarts if restarting else None
        )
        self._state = state
        k = self._step_index = self._spliced_step_index if restarting else self._step_index + 1
        truncated, times = self._time_limit(k, t)
        obs = _rows(obs_c, n)
        infos: dict[str, Any] = {
            "t": times,
            "state": np.array(state[: self._batch.state_dim]).T,
            "error_norm": error,
            "is_success": success,
            "cost": cost,
            "action_physical": np.asarray(u).T,  # a fresh block from clip_scale, or a list of rows
            "saturated": saturated,
        }
        masks = np.ones((len(_MASK_KEYS) + 1, n), dtype=bool)  # a row per key (the last for "diverged")
        infos.update(zip(_MASK_KEYS, masks))
        if self._batch._perturbed is not None:  # observation noise, infos (fts_gym.envs._perturbed)
            self._batch._perturbed.on_vector_rows(self, obs, infos, None)
        reward = np.asarray(reward, dtype=np.float64)
        terminated = np.asarray(terminated, dtype=bool)

        if restarting:  # a restart's step: reward 0, not done, no action applied (as a single env's reset)
            ended = self._ended
            reward[ended] = 0.0
            terminated[ended] = False
            infos["action_physical"][ended] = 0.0
            infos["saturated"][ended] = False
        if error.max() > DIVERGENCE_LIMIT:  # an open loop running away: end it while values are finite
            diverged = error > DIVERGENCE_LIMIT
            truncated = truncated | diverged
            infos["diverged"], infos["_diverged"] = diverged, masks[-1]
        done = terminated | truncated
        any_done = bool(done.any())
        if self.autoreset_mode is AutoresetMode.SAME_STEP and any_done:
            self._same_step_autoreset(done, obs, infos)
        self._done, self._any_done = done, any_done
        return obs, reward, terminated, truncated, infos

    def _action_columns(self, actions: Any) -> np.ndarray:
        """The actions checked, as float64 with one contiguous row per action component (one copy)."""
        name = type(self).__name__
        try:
            a = np.asarray(actions)
        except ValueError:  # a ragged nesting of lists
            raise ValueError(f"{name}: actions must be an array of numbers, got {quote(actions)}") from None
        if a.shape != (self.num_envs, self._batch.action_dim):
            raise ValueError(
                f"{name}: actions must have shape {(self.num_envs, self._batch.action_dim)}, got shape {a.shape}"
            )
        if a.dtype.kind not in "fiu":
            raise ValueError(f"{name}: actions must be real numbers, got dtype {a.dtype}: {actions!r}")
        columns = a.T.astype(np.float64, order="C")
        if not np.isfinite(columns).all():
            bad = np.flatnonzero(~np.isfinite(columns).all(axis=0))
            raise ValueError(
                f"{name}: actions must be finite; sub-env(s) {bad.tolist()} got {a[bad].tolist()}"
            )
        return columns

    def _time_limit(self, k: int | np.ndarray, t: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(truncated, info["t"])`` of the sub-envs at step(s) ``k`` (one comparison when all are in step)."""
        n, limit = self.num_envs, self.max_episode_steps
        if isinstance(k, int):
            truncated = (
                np.ones(n, dtype=bool) if limit is not None and k >= limit else np.zeros(n, dtype=bool)
            )
            times = np.empty(n)
            times.fill(t)
            return truncated, times
        return (k >= limit if limit is not None else np.zeros(n, dtype=bool)), t

    def _same_step_autoreset(self, done: np.ndarray, obs: np.ndarray, infos: dict[str, Any]) -> None:
        """SAME_STEP: keep the ended sub-envs' last step in ``final_obs``/``final_info``, then reset them in place."""
        final_obs = np.full(self.num_envs, None, dtype=object)
        final_info: dict[str, Any] = {}
        ended = np.flatnonzero(done)
        keys = [key for key in infos if not key.startswith("_")]  # INFO_KEYS, diverged, perturbation's
        for i in ended:
            final_obs[i] = obs[i].copy()
            self._store_info(final_info, {key: infos[key][i] for key in keys}, int(i))
        self._write_resets(ended, obs, infos)
        infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
        infos["final_info"], infos["_final_info"] = final_info, done.copy()

    def _write_resets(self, indices: np.ndarray, obs: np.ndarray, infos: dict[str, Any]) -> None:
        """Reset ``indices`` and overwrite their rows of ``obs`` and ``infos`` in place."""
        obs_rows, info_rows = self._reset_many(indices, None)
        obs[indices] = obs_rows
        for key, value in info_rows.items():
            infos[key][indices] = value

    def close_extras(self, **kwargs: Any) -> None:
        self._sampler.close()


def _rows(components: list[Any], rows: int) -> np.ndarray:
    """Observation components (arrays, or floats shared by all rows) as a ``(rows, len(components))`` array.

    Filled column by column into a fresh block and returned in Fortran order:
    one write per component, no strided stack, and the caller owns the result.
    """
    block = np.empty((len(components), rows))
    for j, component in enumerate(components):
        block[j] = component
    return block.T


def __getattr__(name: str) -> Any:
    """Deprecated: a task's vector env class lives beside its env (``fts_gym.envs.<Name>VectorEnv``)."""
    try:
        cls = env_class_named(name)
    except AttributeError:
        raise AttributeError(f"module 'fts_gym.envs.vector' has no attribute {name!r}") from None
    warnings.warn(
        f"fts_gym.envs.vector.{name} moved to fts_gym.envs.{name} (beside its env)",
        DeprecationWarning,
        stacklevel=2,
    )
    return cls
