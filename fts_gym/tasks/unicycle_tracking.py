r"""The UnicycleTracking task: the unicycle following a moving reference (Theorem ``PathUni``).

Expert gains ``k = 2, alpha = 0.7, k_omega = 5``, chosen by closed-loop runs over seeded default
resets (``dt = 0.05``): time to goal (the sampled, clipped loop entering ``goal_tolerance`` and
staying) <= 2.35 s for all of 1000 starts, final error <= 4.9e-4; exact settling time (the
continuous-time, unclipped loop reaching zero error, :mod:`fts_gym.controllers.settling`)
1.07-2.65 s, 0.229-0.678 of the bound. ``alpha = 0.5`` keeps :math:`\omega` saturated in 30-40 %
of the last 50 steps (the exact :math:`\dot\varphi_p` grows like :math:`\|r_e\|^{\alpha-1}` times
the heading mismatch); ``k = 3, k_omega = 8`` saturates more and its time to goal exceeds the bound
in 2 of 1000 starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from fts_gym.controllers.exponential import ExponentialTrackingExpert
from fts_gym.controllers.gain_space import GainRange, alpha_range, positive_range, without_alpha
from fts_gym.controllers.tracking import TrackingExpert
from fts_gym.core.data import data_path
from fts_gym.envs.registry import ExpertLaw, TaskRecord
from fts_gym.envs.unicycle_tracking import UnicycleTrackingEnv, UnicycleTrackingVectorEnv
from fts_gym.optimal.common import MinimumTime
from fts_gym.optimal.unicycle import unicycle_bracket

PAPER_GAINS = {"k": 2.0, "alpha": 0.7, "k_omega": 5.0}


def paper_expert(env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]) -> TrackingExpert:
    """Theorem ``PathUni``'s law with the env's input bounds and reference speed bound."""
    scale = np.array(env.action_scale, dtype=np.float64)
    return TrackingExpert(action_scale=scale, speed_bound=env.reference.speed_bound, **gains)


def exponential_expert(
    env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]
) -> ExponentialTrackingExpert:
    """The same law with ``alpha = 1``."""
    scale = np.array(env.action_scale, dtype=np.float64)
    return ExponentialTrackingExpert(action_scale=scale, speed_bound=env.reference.speed_bound, **gains)


def search_space(env: Any) -> tuple[GainRange, ...]:
    """The decade around each paper gain; ``alpha`` in ``(0, 1)``."""
    g = PAPER_GAINS
    return (positive_range("k", g["k"]), alpha_range(0.0), positive_range("k_omega", g["k_omega"]))


def minimum_time(env: Any, x0: np.ndarray, horizon_steps: int, **_: Any) -> MinimumTime:
    """The heading-and-speed lower bound and the direct-shooting upper bound, from the paper expert's loop."""
    expert = paper_expert(env, dict(PAPER_GAINS), {})
    return unicycle_bracket(env, x0, horizon_steps, expert)


TASK = TaskRecord(
    id="fts_gym/UnicycleTracking-v0",
    env_class=UnicycleTrackingEnv,
    vector_env_class=UnicycleTrackingVectorEnv,
    max_episode_steps=200,
    experts={
        "finite_time": ExpertLaw(paper_expert, PAPER_GAINS, search_space),
        "exponential": ExpertLaw(
            exponential_expert,
            {"k": PAPER_GAINS["k"], "k_omega": PAPER_GAINS["k_omega"]},
            lambda env: without_alpha(search_space(env)),
        ),
    },
    minimum_time=minimum_time,
    hyperparams=data_path("hyperparams", "UnicycleTracking-v0.yml"),
    robustness_sweep={
        "matched_constant": (0.0, 0.25, 0.5, 1.0, 2.5, 5.0),
        "noise": (0.0, 0.01, 0.03, 0.1, 0.3),
        "mismatch_random": (0.0, 0.2, 0.4, 0.6, 0.8),
        "delay": (0.0, 1.0, 2.0, 3.0, 5.0),
    },
    color="tab:blue",
    description="unicycle tracking a moving reference (Theorem PathUni)",
)
