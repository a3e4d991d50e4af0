"""Potential-based reward shaping on the tracking penalty (Ng, Harada and Russell, ICML 1999).

A training-side wrapper, like ``gymnasium.wrappers.ClipReward``: it changes the
reward a learner sees, never the task (dynamics, goal, tolerance, bounds, horizon,
start distribution and safety rule stay those of the env, and evaluation runs on
the plain env). With the potential

.. math:: \\Phi(s) = -(w_e \\tilde e + w_p\\, p(\\tilde e)), \\qquad
          \\tilde e = \\min(e(s), e_{\\max}), \\qquad
          p(e) = e / \\text{error\\_scale} + e / (e + \\text{goal\\_tolerance}),

where ``e`` is the env's ``info["error_norm"]`` and ``p`` the error part of its reward
per second (:meth:`~fts_gym.envs.base.FiniteTimeEnv.tracking_penalty`), the shaped
reward is

.. math:: r' = r + \\gamma \\Phi(s') - \\Phi(s)

with :math:`\\Phi(s') = 0` when the step terminates. Ng et al. (Theorem 1) show
that every optimal policy of the discounted MDP under ``r'`` is optimal under
``r`` and conversely (the shaped values are :math:`Q'(s, a) = Q(s, a) - \\Phi(s)`),
provided ``gamma`` is the learner's discount, which is why the wrapper takes it.
A truncated step keeps :math:`\\gamma \\Phi(s')`, since the learner bootstraps
there. Wiewiora (2003) shows the same learning as starting the value estimate at
``Phi``: states nearer the goal start out better, so a learner whose critic is
nearly flat in the action far from the goal is pulled toward it from the first
update.

The two weights: ``error_weight`` (reward per unit of error) gives a progress
reward of the same size everywhere; ``penalty_weight`` is a time, and at
``dt / (1 - gamma)``, the discounted time of standing still, the shaped reward of
a step is ``w_p (p(e) - p(e'))`` less the effort, cost and collision terms, so the
critic learns only how much an action changes the error, not the large state
value of being far away (``p`` is steep inside the tolerance, so this weighs
settling most). The cap ``max_error`` keeps the potential bounded on divergent
episodes of the unstable plants (any bounded function of the state is a valid
potential).
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from fts_gym.core.validation import bounded_nonnegative, is_real_scalar, quote, real_float
from fts_gym.envs.base import FiniteTimeEnv


class PotentialShaping(gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    """Add ``gamma * Phi(s') - Phi(s)`` to the reward, ``Phi = -(w_e e~ + w_p p(e~))``, ``e~ = min(e, max_error)``.

    Parameters
    ----------
    env : gymnasium.Env
        An fts_gym env (its ``unwrapped`` is a :class:`~fts_gym.envs.base.FiniteTimeEnv`).
    gamma : float
        The learner's discount factor, in (0, 1]: the shaping keeps the optimal
        policies only for this discount.
    error_weight : float, optional
        ``w_e >= 0``, reward per unit of error (default 0).
    penalty_weight : float, optional
        ``w_p >= 0`` in seconds, on the env's tracking penalty per second ``p``
        (default 0). At least one weight must be positive.
    max_error : float, optional
        Errors above this count as ``max_error`` in the potential (default: no cap).

    Raises
    ------
    TypeError
        If ``env`` is not an fts_gym env.
    ValueError
        If ``gamma`` is outside (0, 1], a weight is negative or not finite, both
        weights are 0, or ``max_error`` is not positive.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        gamma: float,
        error_weight: float = 0.0,
        penalty_weight: float = 0.0,
        max_error: float = math.inf,
    ) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not isinstance(base, FiniteTimeEnv):
            raise TypeError(f"PotentialShaping: env must be an fts_gym env, got {type(base).__name__}")
        self._penalty = base.tracking_penalty
        gamma = real_float("PotentialShaping", "gamma", gamma)  # no NaN, bool or numeric string
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"PotentialShaping: gamma must lie in (0, 1], got {gamma!r}")
        self._gamma = gamma
        self._error_weight = bounded_nonnegative("PotentialShaping", "error_weight", error_weight)
        self._penalty_weight = bounded_nonnegative("PotentialShaping", "penalty_weight", penalty_weight)
        if self._error_weight == 0.0 and self._penalty_weight == 0.0:
            raise ValueError("PotentialShaping: error_weight or penalty_weight must be positive, got 0 and 0")
        if not (is_real_scalar(max_error) and float(max_error) > 0.0):  # +inf (no cap) is allowed, NaN is not
            raise ValueError(
                f"PotentialShaping: max_error must be a number > 0 (or inf), got {quote(max_error)}"
            )
        max_error = float(max_error)
        if not max_error > 0.0:
            raise ValueError(f"PotentialShaping: max_error must be positive, got {max_error!r}")
        self._max_error = max_error
        self._potential = 0.0

    @property
    def gamma(self) -> float:
        """The discount the shaping is exact for."""
        return self._gamma

    def potential(self, error_norm: float) -> float:
        """``Phi = -(error_weight * e~ + penalty_weight * p(e~))`` of one state, ``e~ = min(error_norm, max_error)``."""
        capped = min(float(error_norm), self._max_error)
        return -(self._error_weight * capped + self._penalty_weight * float(self._penalty(capped)))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._potential = self.potential(info["error_norm"])
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        following = 0.0 if terminated else self.potential(info["error_norm"])
        shaped = float(reward) + self._gamma * following - self._potential
        self._potential = following
        return obs, shaped, terminated, truncated, info
