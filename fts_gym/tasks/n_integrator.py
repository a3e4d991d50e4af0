r"""The NIntegrator task: a chain of integrators in canonical form (Theorem ``LT FTS``).

Expert gains (``n = 4``) ``k = 2, alpha = 0.95``: time to goal <= 6.6 s for all of 1000 starts,
then the error stays at ~1e-10 (checked to 120 s). Exact settling time 13.3-14.2 s, 0.846-0.856
of the corrected bound (from the origin 13.87 s against 16.31 s): with ``alpha = 0.95`` going
from error 0.05 to 0 takes about 8 s, which is why the time to goal (about 0.39 of the bound)
says little about the bound. The input bound of 20 makes larger gains unstable (``k = 3``
diverges from saturation) and ``alpha`` near ``(n-1)/n`` excites the singular derivatives so
that the sampled loop leaves the goal again (``k = 1, alpha = 0.85``: 11 of 200 starts end
outside the tolerance, limit cycle up to 0.6). For long chains the default ``alpha`` is at
least ``1 - 1/(2n)``, to stay inside Theorem ``LT FTS``'s ``((n-1)/n, 1)``.

Levels (:data:`LEVELS`), each with this record's experts, LQR baseline and exact LP bracket:
``NIntegrator2-v0`` (``n = 2``, ``|u| <= 2.5``), ``NIntegrator3-v0`` (``n = 3``, ``|u| <= 10``) and
``NIntegrator6-v0`` (``n = 6``, ``|u| <= 20``). The bounds of the short chains are tightened so that
the minimum time is at least 40 control steps on each of the protocol's 100 starts: exact LP
bracket (``fts_gym.optimal.minimum_times`` on ``fts_gym.evaluation.protocol.initial_states``),
lower bounds n = 2: 45-69 steps (18-23 at ``|u| <= 20``), n = 3: 43-59 (35-46 at 20), n = 4: 54-73,
n = 6: 85-138 (99 of 100 exact).

Where the sampled-data loop of the paper's gains stops settling as ``n`` grows (100 protocol
starts, 300 steps, ``|u| <= 20``, ``dt = 0.05``): success 100% for n = 2, 3, 4, 81% for n = 5,
34% for n = 6 (final error median 3e4: the loop diverges), 6% for n = 7, 0% for n = 8. The cause
is the input bound, not the sampling: with ``action_scale = 1e6`` n = 6 settles on 97 of the 100
starts at ``dt = 0.05`` and on all 100 at ``dt = 0.01`` (15 s episodes), while ``dt = 0.01`` with
``|u| <= 20`` still settles on 35. The LQR baseline (``Q = I``) settles on 100% up to n = 5, 84%
at n = 6 (slow, not divergent: final errors 0.026-0.08 at 15 s), 22% at n = 7. Tuning does not
rescue n = 6: ``fts-gym tune-expert --env NIntegrator6-v0 --n-trials 30`` found trials that settle on
the 40 tuning episodes, but none of the 20 fastest settles on all 200 validation episodes, so the
level has no tuned gains (and no tuned row).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from fts_gym.controllers.canonical import CanonicalFormExpert
from fts_gym.controllers.gain_space import GainRange, alpha_range, lqr_weight_ranges, positive_range
from fts_gym.controllers.lqr import LQRExpert
from fts_gym.core.data import data_path
from fts_gym.envs.linear import (
    NIntegrator2Env,
    NIntegrator2VectorEnv,
    NIntegrator3Env,
    NIntegrator3VectorEnv,
    NIntegrator6Env,
    NIntegrator6VectorEnv,
    NIntegratorEnv,
    NIntegratorVectorEnv,
)
from fts_gym.envs.registry import ExpertLaw, TaskRecord
from fts_gym.optimal.linear import linear_bracket
from fts_gym.systems import canonical_form

PAPER_GAINS = {"k": 2.0, "alpha": 0.95}
#: The LQR baseline's weights (``None``: identities) and its discretization.
LQR_GAINS = {"Q": None, "R": None, "discrete": True}


def paper_expert(env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]) -> CanonicalFormExpert:
    """Theorem ``LT FTS``'s law for the env's chain, its target and input bounds."""
    scale = np.array(env.action_scale, dtype=np.float64)
    if "alpha" not in overrides:  # keep the default inside ((n-1)/n, 1) for long chains
        gains = {**gains, "alpha": max(gains["alpha"], 1.0 - 0.5 / env.state_dim)}
    return CanonicalFormExpert(env.a, env.target, action_scale=scale, dt=env.dt, **gains)


def lqr_expert(env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]) -> LQRExpert:
    """The discrete-time LQR of the canonical-form plant, on the error to the target."""
    scale = np.array(env.action_scale, dtype=np.float64)
    A, B = canonical_form(env.a)
    return LQRExpert(A, B, env.dt, env.target, "error", gains["Q"], gains["R"], gains["discrete"], scale)


def search_space(env: Any) -> tuple[GainRange, ...]:
    """The decade around each chain gain ``k_i``; ``alpha`` in ``((n-1)/n, 1)``."""
    n = env.state_dim
    return (*(positive_range("k", PAPER_GAINS["k"], (i,)) for i in range(n)), alpha_range((n - 1) / n))


TASK = TaskRecord(
    id="fts_gym/NIntegrator-v0",
    env_class=NIntegratorEnv,
    vector_env_class=NIntegratorVectorEnv,
    max_episode_steps=300,
    experts={
        "finite_time": ExpertLaw(paper_expert, PAPER_GAINS, search_space),
        "exponential": ExpertLaw(lqr_expert, LQR_GAINS, lambda env: lqr_weight_ranges(env.state_dim)),
    },
    minimum_time=linear_bracket,  # LP bisection on the step count: exact
    exact_bracket=True,
    hyperparams=data_path("hyperparams", "NIntegrator-v0.yml"),
    robustness_sweep={
        "matched_constant": (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0),
        "noise": (0.0, 0.001, 0.003, 0.01, 0.03),
        "mismatch_random": (0.0, 0.2, 0.4, 0.6, 0.8),
        "delay": (0.0, 1.0, 2.0, 3.0, 5.0),
    },
    color="tab:green",
    description="chain of n integrators in canonical form (Theorem LT FTS)",
)


def _level(env_class: type, vector_env_class: type, name: str, scale: float, description: str) -> TaskRecord:
    """NIntegrator-v0's record for a level: its own env classes, hyperparameters and input-scaled sweep."""
    sweep = dict(TASK.robustness_sweep or {})
    sweep["matched_constant"] = tuple(v * scale / 20.0 for v in sweep["matched_constant"])
    return TASK.replace(
        id=f"fts_gym/{name}-v0",
        env_class=env_class,
        vector_env_class=vector_env_class,
        hyperparams=data_path("hyperparams", f"{name}-v0.yml"),
        robustness_sweep=sweep,
        description=description,
    )


#: The difficulty levels beside NIntegrator-v0 (n = 4): chain lengths 2, 3 and 6.
LEVELS = (
    _level(
        NIntegrator2Env,
        NIntegrator2VectorEnv,
        "NIntegrator2",
        2.5,
        "double integrator, |u| <= 2.5 (level n = 2)",
    ),
    _level(
        NIntegrator3Env,
        NIntegrator3VectorEnv,
        "NIntegrator3",
        10.0,
        "triple integrator, |u| <= 10 (level n = 3)",
    ),
    _level(
        NIntegrator6Env, NIntegrator6VectorEnv, "NIntegrator6", 20.0, "chain of 6 integrators (level n = 6)"
    ),
)
