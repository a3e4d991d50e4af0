"""Exact Gymnasium wrappers around the fts_gym envs.

What lives here: wrappers that change what a policy's action does or what it
sees, without touching the physics, e.g. the safety filter
(:mod:`fts_gym.wrappers.safety_filter`: the nearest input whose next sampled
state stays in the paper's safe set ``||x - o|| >= d_c``), for the single env and
the native vector env, and potential-based reward shaping for training
(:mod:`fts_gym.wrappers.shaping`, which keeps the optimal policies).

Dependencies: this package may import only :mod:`fts_gym.systems`,
:mod:`fts_gym.envs` (and gymnasium, numpy, scipy). It sits above the envs and below
the controllers, evaluation and training in the layering of ``DESIGN.md``, so it
never imports those.
"""

from fts_gym.wrappers.safety_filter import (
    FilterResult,
    SafetyFilter,
    SafetyFilterVector,
    barrier_halfspace,
    project_halfspace_box,
    safe_input,
)
from fts_gym.wrappers.shaping import PotentialShaping

__all__ = [
    "FilterResult",
    "PotentialShaping",
    "SafetyFilter",
    "SafetyFilterVector",
    "barrier_halfspace",
    "project_halfspace_box",
    "safe_input",
]
