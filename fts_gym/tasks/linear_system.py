r"""The LinearSystem task: a multi-input linear system (Theorem ``FTS Lin Sys``).

Expert gains ``K1`` = LQR (``Q = I, R = I``), ``alpha = 0.5``: time to goal <= 1.15 s for all of
1000 starts, never saturated. Exact settling time 0.59-1.58 s, 0.335-0.556 of the bound.

``LinearSystemSaturated-v0`` (:data:`SATURATED_TASK`): the same plant with ``|u| <= 1``, ``dt = 0.01 s``
and starts on the shell ``1 <= ||x_0|| <= 1.25``. On the protocol's 100 starts (reset seeds
1000000 + i): exact LP bracket 51-164 steps (median 74), 100 of 100 exact; the paper's expert settles on
100% (median time to goal 1.01 s), the tuned expert (``fts-gym tune-expert --env LinearSystemSaturated-v0
--n-trials 40``) on 100% (0.745 s), the LQR baseline (``Q = I``) on 100% (1.84 s).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from fts_gym.controllers.gain_space import GainRange, alpha_range, feedback_matrix_ranges, lqr_weight_ranges
from fts_gym.controllers.lqr import LQRExpert
from fts_gym.controllers.lti import LinearSystemExpert, lqr_gain, ultimate_bound
from fts_gym.core.data import data_path
from fts_gym.envs.linear import (
    LinearSystemEnv,
    LinearSystemSaturatedEnv,
    LinearSystemSaturatedVectorEnv,
    LinearSystemVectorEnv,
)
from fts_gym.envs.registry import ExpertLaw, TaskRecord
from fts_gym.optimal.linear import linear_bracket

PAPER_GAINS = {"K1": None, "alpha": 0.5}
#: The LQR baseline's weights (``None``: identities) and its discretization.
LQR_GAINS = {"Q": None, "R": None, "discrete": True}


def paper_expert(env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]) -> LinearSystemExpert:
    """Theorem ``FTS Lin Sys``'s law for the env's ``(A, B)`` and input bounds (``K1 = None``: LQR)."""
    scale = np.array(env.action_scale, dtype=np.float64)
    return LinearSystemExpert(env.A, env.B, action_scale=scale, **gains)


def lqr_expert(env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]) -> LQRExpert:
    """The discrete-time LQR of ``(A, B)`` at the env's ``dt``, on the state."""
    scale = np.array(env.action_scale, dtype=np.float64)
    return LQRExpert(env.A, env.B, env.dt, None, "state", gains["Q"], gains["R"], gains["discrete"], scale)


def search_space(env: Any) -> tuple[GainRange, ...]:
    """Every entry of ``K1`` around the LQR gain (admissible: ``A + B K1`` Hurwitz); ``alpha`` in ``(0, 1)``."""
    return (*feedback_matrix_ranges(lqr_gain(env.A, env.B)), alpha_range(0.0))


def disturbance_neighbourhood(env: Any, expert: Any, level: float) -> float:
    """The Lyapunov ultimate bound of the law under ``||d|| <= level sqrt(m)``."""
    return ultimate_bound(expert, level * math.sqrt(env.action_dim))


TASK = TaskRecord(
    id="fts_gym/LinearSystem-v0",
    env_class=LinearSystemEnv,
    vector_env_class=LinearSystemVectorEnv,
    max_episode_steps=100,
    experts={
        "finite_time": ExpertLaw(paper_expert, PAPER_GAINS, search_space),
        "exponential": ExpertLaw(lqr_expert, LQR_GAINS, lambda env: lqr_weight_ranges(env.state_dim)),
    },
    minimum_time=linear_bracket,  # LP bisection on the step count: exact
    exact_bracket=True,
    hyperparams=data_path("hyperparams", "LinearSystem-v0.yml"),
    robustness_sweep={
        "matched_constant": (0.0, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0),
        "noise": (0.0, 0.01, 0.03, 0.1, 0.3),
        "mismatch_random": (0.0, 0.2, 0.4, 0.6, 0.8),
        "delay": (0.0, 1.0, 2.0, 3.0, 5.0),
    },
    disturbance_neighbourhood=disturbance_neighbourhood,
    color="tab:purple",
    description="multi-input linear system (Theorem FTS Lin Sys)",
)

#: LinearSystem-v0's plant with a tenth of its input bound, a 0.01 s period and a shell of starts.
SATURATED_TASK = TASK.replace(
    id="fts_gym/LinearSystemSaturated-v0",
    env_class=LinearSystemSaturatedEnv,
    vector_env_class=LinearSystemSaturatedVectorEnv,
    max_episode_steps=500,
    hyperparams=data_path("hyperparams", "LinearSystemSaturated-v0.yml"),
    robustness_sweep={
        "matched_constant": (0.0, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5),
        "noise": (0.0, 0.01, 0.03, 0.1, 0.3),
        "mismatch_random": (0.0, 0.2, 0.4, 0.6, 0.8),
        "delay": (0.0, 1.0, 2.0, 3.0, 5.0),
    },
    description="LinearSystem's saddle with |u| <= 1, dt = 0.01 s, starts at radius 1-1.25",
)
