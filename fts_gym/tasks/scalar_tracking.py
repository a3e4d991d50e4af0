r"""The ScalarTracking task: a scalar plant tracking a sinusoid (Lemma ``Sclr FT``).

Expert gains ``k = 2, alpha = 0.5``. The plant has no minimum-time bracket.

``ScalarTrackingSaturated-v0`` (:data:`SATURATED_TASK`): the same plant and reference with ``|u| <= 2.5``,
``dt = 0.01 s`` and start errors 1.2-2, with the exact interval bracket of :mod:`fts_gym.optimal.scalar`.
On the protocol's 100 starts (reset seeds 1000000 + i): minimum time 45-191 steps (median 102), 100 of
100 exact; the paper's expert settles on 100% (median time to goal 1.31 s; the saturated law exceeds
the unsaturated bound, ``tests/test_closed_loop.py``), the tuned expert (``fts-gym tune-expert --env
ScalarTrackingSaturated-v0 --n-trials 40``) on 100% (1.02 s), the exponential baseline on 100% (2.03 s).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from fts_gym.controllers.exponential import ExponentialScalarExpert
from fts_gym.controllers.gain_space import GainRange, alpha_range, positive_range, without_alpha
from fts_gym.controllers.scalar import ScalarTrackingExpert
from fts_gym.core.data import data_path
from fts_gym.envs.registry import ExpertLaw, TaskRecord
from fts_gym.envs.scalar_tracking import (
    ScalarTrackingEnv,
    ScalarTrackingSaturatedEnv,
    ScalarTrackingSaturatedVectorEnv,
    ScalarTrackingVectorEnv,
)
from fts_gym.optimal.scalar import scalar_bracket

PAPER_GAINS = {"k": 2.0, "alpha": 0.5}


def paper_expert(env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]) -> ScalarTrackingExpert:
    """Lemma ``Sclr FT``'s law (eq. ``scrl u``) for the env's ``a``, ``b`` and input bound."""
    scale = np.array(env.action_scale, dtype=np.float64)
    return ScalarTrackingExpert(env.a, env.b, action_scale=scale, **gains)


def exponential_expert(
    env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]
) -> ExponentialScalarExpert:
    """The same law with ``alpha = 1``: ``e' = -k e`` exactly."""
    scale = np.array(env.action_scale, dtype=np.float64)
    return ExponentialScalarExpert(env.a, env.b, action_scale=scale, **gains)


def search_space(env: Any) -> tuple[GainRange, ...]:
    """The decade around ``k`` (its upper edge ``1 / dt`` is the dead-beat gain); ``alpha`` in ``(0, 1)``."""
    return (positive_range("k", PAPER_GAINS["k"]), alpha_range(0.0))


def disturbance_neighbourhood(env: Any, expert: Any, level: float) -> float:
    r"""With ``d`` through the input, :math:`|e| \le (|b| D / k)^{1/\alpha}`."""
    return float((abs(env.b) * level / expert.k) ** (1.0 / expert.alpha))


TASK = TaskRecord(
    id="fts_gym/ScalarTracking-v0",
    env_class=ScalarTrackingEnv,
    vector_env_class=ScalarTrackingVectorEnv,
    max_episode_steps=200,
    experts={
        "finite_time": ExpertLaw(paper_expert, PAPER_GAINS, search_space),
        "exponential": ExpertLaw(
            exponential_expert, {"k": PAPER_GAINS["k"]}, lambda env: without_alpha(search_space(env))
        ),
    },
    hyperparams=data_path("hyperparams", "ScalarTracking-v0.yml"),
    robustness_sweep={
        "matched_constant": (0.0, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5),
        "matched_random": (0.0, 0.5, 1.0, 2.5, 5.0, 10.0),
        "noise": (0.0, 0.01, 0.03, 0.1, 0.3),
        "mismatch_random": (0.0, 0.2, 0.4, 0.6, 0.8),
        "delay": (0.0, 1.0, 2.0, 3.0, 5.0),
    },
    disturbance_neighbourhood=disturbance_neighbourhood,
    color="tab:brown",
    description="scalar plant tracking a sinusoid (Lemma Sclr FT)",
)

#: ScalarTracking-v0's plant and reference with a quarter of its input bound, a 0.01 s period and starts
#: 1.2-2 away from the reference; the exact interval bracket of :mod:`fts_gym.optimal.scalar`.
SATURATED_TASK = TASK.replace(
    id="fts_gym/ScalarTrackingSaturated-v0",
    env_class=ScalarTrackingSaturatedEnv,
    vector_env_class=ScalarTrackingSaturatedVectorEnv,
    max_episode_steps=500,
    minimum_time=scalar_bracket,
    hyperparams=data_path("hyperparams", "ScalarTrackingSaturated-v0.yml"),
    robustness_sweep={
        "matched_constant": (0.0, 0.05, 0.1, 0.25, 0.5, 1.0),
        "matched_random": (0.0, 0.25, 0.5, 1.0, 2.5),
        "noise": (0.0, 0.01, 0.03, 0.1, 0.3),
        "mismatch_random": (0.0, 0.2, 0.4, 0.6, 0.8),
        "delay": (0.0, 1.0, 2.0, 3.0, 5.0),
    },
    description="ScalarTracking's sinusoid with |u| <= 2.5, dt = 0.01 s, start errors 1.2-2",
)
