"""Minimum time to goal per initial state: the physical limit every policy of the benchmark is measured against.

:func:`minimum_time` returns a certified bracket ``lower <= T* <= upper`` on the
least time after which an admissible input sequence keeps the env inside its
``goal_tolerance`` (and, for ObstacleReaching, never closer than ``safe_distance`` to
the obstacle): the same plant, sampling period, input box (``Box(-1, 1)`` times
``action_scale``), tolerance and safety constraint as the env, read from the env
itself. ``upper`` is achieved by the returned actions when replayed in the env, and
:class:`OraclePolicy` replays them as a policy.

=========================  ====================================================  ================================
env                        method                                                bracket (40 / 12 default starts)
=========================  ====================================================  ================================
LinearSystem, NIntegrator  LP bisection on the step count (:mod:`.linear`)       exact (``lower == upper``), 40/40
ObstacleReaching (n = 2)   hull chain in the input-time norm / sequential LPs    39/40 exact, largest gap 1.3 %
                           (:mod:`.obstacle`)
UnicycleTracking           heading and speed bound / direct shooting             seeds 0..99: 34/100 exact, gap 0
                           (:mod:`.unicycle`)                                    to 8 steps, median 17 % (24/100
                                                                                 and 21 % with the target
                                                                                 direction alone)
=========================  ====================================================  ================================

Times are sample times (multiples of ``dt``), as ``time_to_goal`` measures them.
No torch; the LPs run on HiGHS, through ``highspy`` when it is installed (the
``optimal`` extra) and :func:`scipy.optimize.linprog` otherwise.

Dependencies: NumPy, SciPy (HiGHS through ``linprog``; ``highspy`` when installed),
:mod:`fts_gym.systems`, :mod:`fts_gym.envs` and :mod:`fts_gym.controllers`; no torch. Which
bracket an env has is its task record's ``minimum_time`` (:mod:`fts_gym.envs.registry`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from fts_gym.envs.registry import task_of
from fts_gym.optimal.common import MinimumTime, Replay, check_initial_state, replay, resolve_env

__all__ = [
    "MinimumTime",
    "OraclePolicy",
    "Replay",
    "bench_brackets",
    "minimum_time",
    "minimum_times",
    "replay",
]


def minimum_time(
    env_or_id: Any, initial_state: Any, *, hint: int | None = None, backend: str = "auto", **env_kwargs: Any
) -> MinimumTime:
    """Certified bracket on the minimum time to goal from ``initial_state``.

    Parameters
    ----------
    env_or_id : gymnasium.Env or str
        An fts_gym env (wrapped or not; its current task, a randomized layout
        included, is used) or a registered id built with ``env_kwargs``.
    initial_state : array_like
        The physical start, as for ``reset(options={"initial_state": ...})``.
    hint : int, optional
        Linear envs: the step count to start the search from (the answer for a
        nearby start); it changes the cost only, never the result.
    backend : {"auto", "highspy", "scipy"}
        LP backend: ``highspy`` if installed (the ``optimal`` extra), else
        :func:`scipy.optimize.linprog`; both run HiGHS.
    **env_kwargs
        Constructor arguments, with an id only.

    Returns
    -------
    MinimumTime
        ``lower``, ``upper`` (seconds), ``actions`` (shape ``(steps, action_dim)``,
        at least the episode length, holding inputs included), ``method``, ``diagnostics``.

    Raises
    ------
    ValueError
        An invalid start (the env's own check), a linear goal that is not an
        equilibrium under an admissible constant input, or an ObstacleReaching start
        within ``safe_distance`` of the obstacle.
    NotImplementedError
        ObstacleReaching with ``n != 2``.

    Examples
    --------
    >>> from fts_gym.optimal import minimum_time
    >>> r = minimum_time("fts_gym/LinearSystem-v0", [1.0, -1.0])
    >>> r.lower == r.upper
    True
    """
    env, horizon = resolve_env(env_or_id, env_kwargs)
    x0 = check_initial_state(env, initial_state)
    bracket = task_of(env).minimum_time
    if bracket is None:
        raise TypeError(f"minimum_time: no bracket for {type(env).__name__}")
    return bracket(env, x0, horizon, hint=hint, backend=backend)


def minimum_times(
    env_or_id: Any, initial_states: Sequence[Any], *, backend: str = "auto", **env_kwargs: Any
) -> list[MinimumTime]:
    """:func:`minimum_time` for many starts of one env, each search starting from the last answer."""
    env, _ = resolve_env(env_or_id, env_kwargs)
    out: list[MinimumTime] = []
    hint: int | None = None
    for x in initial_states:
        result = minimum_time(env, x, hint=hint, backend=backend)
        out.append(result)
        hint = result.upper_steps if np.isfinite(result.upper) else None
    return out


class OraclePolicy:
    """An open-loop replay of a minimum-time action sequence, with SB3's ``predict`` interface.

    Parameters
    ----------
    result : MinimumTime
        The bracket whose ``actions`` are replayed.

    Notes
    -----
    Limits: the sequence is optimal only from the bracket's initial state (and, for a
    randomized layout, that episode's layout); it ignores observations, so from any
    other start, or under noise or delay, it is just a fixed input signal. The step
    index is ``state[0]`` when the caller passes back the returned ``state`` (as
    :func:`fts_gym.evaluation.run_episode` and SB3's ``evaluate_policy`` do), else an
    internal counter; ``episode_start`` true restarts it. Past the end of the
    sequence the last action is repeated (for the linear envs it is the hold input,
    for ObstacleReaching zero). :meth:`action_at` indexes by time (``info["t"]``).
    Actions are float64 (the env applies them unrounded; float32 rounding would move
    the replayed trajectory off the one certified).
    """

    def __init__(self, result: MinimumTime) -> None:
        if not isinstance(result, MinimumTime):
            raise TypeError(f"OraclePolicy: result must be a MinimumTime, got {result!r}")
        self.result = result
        self.actions = np.asarray(result.actions, dtype=np.float64)
        self._k = 0

    def action_at(self, t: float) -> np.ndarray:
        """The action applied over ``[t, t + dt)`` (``t = info["t"]``)."""
        return self._action(int(round(float(t) / self.result.dt)))

    def _action(self, k: int) -> np.ndarray:
        if k < 0:
            raise ValueError(f"OraclePolicy: step index must be >= 0, got {k}")
        return self.actions[min(k, len(self.actions) - 1)].copy()

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(action, next state)``; ``observation`` is ignored (open loop) except for its batch size.

        Parameters
        ----------
        observation : array_like, shape (d,) or (N, d)
            One observation or a batch (a vector env whose sub-envs all started
            from the bracket's initial state).
        state : array_like of int, shape (N,), optional
            The step index of each sub-env, as returned by the previous call.
        episode_start : array_like of bool, shape (N,), optional
            Sub-envs that were just reset restart at step 0.
        deterministic : bool
            Ignored.

        Returns
        -------
        action : ndarray of float64, shape (m,) or (N, m)
        state : ndarray of int, shape (N,)
            The next step index of each sub-env.
        """
        obs = np.asarray(observation)
        batched = obs.ndim == 2
        n = obs.shape[0] if batched else 1
        if state is None:
            ks = np.full(n, self._k, dtype=np.int64)
        else:
            ks = np.asarray(state, dtype=np.int64).reshape(-1)
            if ks.shape != (n,):
                raise ValueError(f"OraclePolicy: state must hold {n} step indices, got {state!r}")
        if episode_start is not None:
            ks = np.where(np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (n,)), 0, ks)
        if np.any(ks < 0):
            raise ValueError(f"OraclePolicy: step indices must be >= 0, got {ks.tolist()}")
        actions = self.actions[np.minimum(ks, len(self.actions) - 1)]
        self._k = int(ks[0]) + 1
        return (actions if batched else actions[0].copy()), ks + 1


def bench_brackets(
    env_ids: Sequence[str],
    n_states: int = 40,
    seed: int = 0,
    backend: str = "auto",
) -> dict[str, dict[str, float]]:
    """Bracket cost: initial states per CPU second for the exact LP cases.

    Starts are the env's default resets with seeds ``seed .. seed + n_states - 1``.
    ``cold`` runs each search from scratch, ``warm`` passes the previous answer as
    ``hint`` (as :func:`minimum_times` does). CPU time of this process
    (:func:`time.process_time`), so the rates are per core. ``backend`` as in
    :func:`minimum_time`.

    Returns
    -------
    dict
        ``env_id -> {"cold": states/s, "warm": states/s, "exact_fraction": ..., "mean_lp_solves": ...}``.
    """
    out: dict[str, dict[str, float]] = {}
    for env_id in env_ids:
        env, _ = resolve_env(env_id, {})
        starts = []
        for i in range(n_states):
            env.reset(seed=seed + i)
            starts.append(env.state)
        t0 = time.process_time()
        cold = [minimum_time(env, x, backend=backend) for x in starts]
        t1 = time.process_time()
        minimum_times(env, starts, backend=backend)
        t2 = time.process_time()
        out[env_id] = {
            "cold": n_states / (t1 - t0),
            "warm": n_states / (t2 - t1),
            "exact_fraction": float(np.mean([r.exact for r in cold])),
            "mean_lp_solves": float(np.mean([r.diagnostics.get("lp_solves", 0) for r in cold])),
        }
    return out
