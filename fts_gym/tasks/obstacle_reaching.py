r"""The ObstacleReaching task: the single integrator reaching a goal around a disc (Theorem ``BF FTS``).

Expert gains ``k1 = 10, alpha = 0.7, epsilon = 1e4``, chosen by closed-loop runs over seeded
default resets: time to goal <= 10.8 s for all of 1000 starts, with zero cost steps; the
closest approach to the obstacle is 5.24 (``d_c = 2``). Exact settling time 4.45-6.68 s
(5.53 s from the origin). No computable bound
(:func:`~fts_gym.controllers.barrier.paper_settling_time_bound` is vacuous, ~1e8 s). The
gradient flow of ``B`` makes a wide detour (its denominator rewards distance from the obstacle),
so ``k1 = 2`` does not arrive within the 15 s episode. ``epsilon`` has no measurable effect from
the default starts (1e3, 1e4, 1e6 give identical runs): along the flow
:math:`x_o \ge \|x-\tau\|^2/B(x_0)` keeps far from ``d_c``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from fts_gym.controllers.barrier import BarrierExpert
from fts_gym.controllers.exponential import ExponentialBarrierExpert
from fts_gym.controllers.gain_space import (
    BARRIER_K1_SPAN,
    GainRange,
    alpha_range,
    positive_range,
    without_alpha,
)
from fts_gym.core.data import data_path
from fts_gym.envs.obstacle_reaching import ObstacleReachingEnv, ObstacleReachingVectorEnv
from fts_gym.envs.registry import ExpertLaw, TaskRecord
from fts_gym.optimal.common import MinimumTime
from fts_gym.optimal.obstacle import obstacle_bracket
from fts_gym.wrappers.safety_filter import SafetyFilter, SafetyFilterVector

PAPER_GAINS = {"k1": 10.0, "alpha": 0.7, "epsilon": 1e4}


def paper_expert(env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]) -> BarrierExpert:
    """Theorem ``BF FTS``'s law with the env's safe distance, dimension and input bounds."""
    scale = np.array(env.action_scale, dtype=np.float64)
    return BarrierExpert(env.safe_distance, action_scale=scale, n=env.state_dim, **gains)


def exponential_expert(
    env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]
) -> ExponentialBarrierExpert:
    """The gradient flow ``u = -k1 grad B`` (``alpha = 1``)."""
    scale = np.array(env.action_scale, dtype=np.float64)
    return ExponentialBarrierExpert(env.safe_distance, action_scale=scale, n=env.state_dim, **gains)


def search_space(env: Any) -> tuple[GainRange, ...]:
    """``k1`` over ``[k1/10, 100 k1]``, ``alpha`` in ``(0, 1)``, ``epsilon`` above ``1 / d_c``."""
    g = PAPER_GAINS
    eps = dataclasses.replace(positive_range("epsilon", g["epsilon"]), admissible_low=1.0 / env.safe_distance)
    return (positive_range("k1", g["k1"], up=BARRIER_K1_SPAN), alpha_range(0.0), eps)


def minimum_time(env: Any, x0: np.ndarray, horizon_steps: int, **_: Any) -> MinimumTime:
    """The hull chain in the input-time norm and sequential LPs (planar envs)."""
    return obstacle_bracket(env, x0, horizon_steps)


def disturbance_neighbourhood(env: Any, expert: Any, level: float) -> float:
    r"""Near the goal :math:`u \approx -k_e e \|e\|^{\alpha-1}`, :math:`k_e = k_1 (2/x_o^\tau)^\alpha`: :math:`\|e\| \le (D\sqrt n / k_e)^{1/\alpha}`."""
    x_o = float(np.linalg.norm(env.goal - env.obstacle)) - env.safe_distance + 1.0 / expert.epsilon
    k_e = expert.k1 * (2.0 / x_o) ** expert.alpha
    return float((level * math.sqrt(env.state_dim) / k_e) ** (1.0 / expert.alpha))


TASK = TaskRecord(
    id="fts_gym/ObstacleReaching-v0",
    env_class=ObstacleReachingEnv,
    vector_env_class=ObstacleReachingVectorEnv,
    max_episode_steps=300,
    experts={
        "finite_time": ExpertLaw(paper_expert, PAPER_GAINS, search_space),
        "exponential": ExpertLaw(
            exponential_expert,
            {"k1": PAPER_GAINS["k1"], "epsilon": PAPER_GAINS["epsilon"]},
            lambda env: without_alpha(search_space(env)),
        ),
    },
    minimum_time=minimum_time,
    hyperparams=data_path("hyperparams", "ObstacleReaching-v0.yml"),
    robustness_sweep={
        "matched_constant": (0.0, 0.25, 0.5, 1.0, 2.5, 5.0),
        "matched_random": (0.0, 0.5, 1.0, 2.5, 5.0),
        "noise": (0.0, 0.01, 0.03, 0.1, 0.3),
        "mismatch_random": (0.0, 0.2, 0.4, 0.6, 0.8),
        "delay": (0.0, 1.0, 2.0, 3.0, 5.0),
    },
    disturbance_neighbourhood=disturbance_neighbourhood,
    constrained=True,
    safety_filter=SafetyFilter,
    safety_filter_vector=SafetyFilterVector,
    color="tab:red",
    description="single integrator reaching a goal around an obstacle (Theorem BF FTS)",
)
