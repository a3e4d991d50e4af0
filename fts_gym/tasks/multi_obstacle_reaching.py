r"""The MultiObstacleReaching task: the single integrator through a random field of discs (Theorem ``BF FTS``, several obstacles).

Expert gains ``k1 = 4, alpha = 0.7, epsilon = 1e4`` (the paper's ``alpha`` and ``epsilon``; its
``k1 = 10`` of the one-obstacle task puts the sampled loop into a period-2 cycle of amplitude
0.05-0.08 around the goal on about a fifth of the layouts, because the sum over six obstacle
terms raises the gain near the goal: with ``k1 = 4`` the loop settles). On the 1000 held-out
layouts of ``fts-gym baseline`` (reset seeds 0-999): the expert settles on all 1000 (median time
to goal 8.2 s, 2.09 times the lower bracket), with no stall, no collision and no step inside a
safety disc; behind the safety filter the same; the exponential baseline 8.05 s, the tuned gains
7.7 s, the oracle 3.925 s. The protocol scores on the held-out ``"test"`` layouts
(:attr:`~fts_gym.envs.registry.TaskRecord.protocol_kwargs`); training uses the env's default
``"train"`` layouts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from fts_gym.controllers.barrier import MultiBarrierExpert
from fts_gym.controllers.exponential import ExponentialMultiBarrierExpert
from fts_gym.controllers.gain_space import (
    BARRIER_K1_SPAN,
    GainRange,
    alpha_range,
    positive_range,
    without_alpha,
)
from fts_gym.core.data import data_path
from fts_gym.envs.multi_obstacle import MultiObstacleReachingEnv, MultiObstacleReachingVectorEnv
from fts_gym.envs.registry import ExpertLaw, TaskRecord
from fts_gym.optimal.common import MinimumTime
from fts_gym.optimal.visibility import visibility_bracket
from fts_gym.wrappers.safety_filter import SafetyFilter, SafetyFilterVector

PAPER_GAINS = {"k1": 4.0, "alpha": 0.7, "epsilon": 1e4}


def paper_expert(env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]) -> MultiBarrierExpert:
    """The barrier law over the env's obstacles, with its safety margin and input bounds."""
    scale = np.array(env.action_scale, dtype=np.float64)
    return MultiBarrierExpert(env.safety_margin, env.num_obstacles, action_scale=scale, **gains)


def exponential_expert(
    env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]
) -> ExponentialMultiBarrierExpert:
    """The gradient flow ``u = -k1 grad B`` (``alpha = 1``) of the same barrier."""
    scale = np.array(env.action_scale, dtype=np.float64)
    return ExponentialMultiBarrierExpert(env.safety_margin, env.num_obstacles, action_scale=scale, **gains)


def search_space(env: Any) -> tuple[GainRange, ...]:
    """``k1`` over ``[k1/10, 100 k1]``, ``alpha`` in ``(0, 1)``, ``epsilon`` above ``1 / safety_margin``."""
    g = PAPER_GAINS
    low = 1.0 / env.safety_margin if env.safety_margin > 0 else 0.0
    eps = dataclasses.replace(positive_range("epsilon", g["epsilon"]), admissible_low=low)
    return (positive_range("k1", g["k1"], up=BARRIER_K1_SPAN), alpha_range(0.0), eps)


def minimum_time(env: Any, x0: np.ndarray, horizon_steps: int, **_: Any) -> MinimumTime:
    """The obstacle-free box bound (and each disc's hull bound) below, a visibility-graph path above."""
    return visibility_bracket(env, x0, horizon_steps)


TASK = TaskRecord(
    id="fts_gym/MultiObstacleReaching-v0",
    env_class=MultiObstacleReachingEnv,
    vector_env_class=MultiObstacleReachingVectorEnv,
    max_episode_steps=400,
    experts={
        "finite_time": ExpertLaw(paper_expert, PAPER_GAINS, search_space),
        "exponential": ExpertLaw(
            exponential_expert,
            {"k1": PAPER_GAINS["k1"], "epsilon": PAPER_GAINS["epsilon"]},
            lambda env: without_alpha(search_space(env)),
        ),
    },
    minimum_time=minimum_time,
    hyperparams=data_path("hyperparams", "MultiObstacleReaching-v0.yml"),
    robustness_sweep={
        "matched_constant": (0.0, 0.25, 0.5, 1.0, 2.5, 5.0),
        "noise": (0.0, 0.01, 0.03, 0.1, 0.3),
        "delay": (0.0, 1.0, 2.0, 3.0, 5.0),
    },
    constrained=True,
    safety_filter=SafetyFilter,
    safety_filter_vector=SafetyFilterVector,
    baseline_episodes=1000,
    protocol_kwargs={"layouts": "test"},
    color="tab:purple",
    description="single integrator through a random field of discs, held-out test layouts (Theorem BF FTS)",
)
