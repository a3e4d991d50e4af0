r"""Exact continuous-time settling times of the experts, beside ``time_to_goal``.

Two different times are reported for an expert episode:

``time_to_goal``
    The benchmark metric (:func:`fts_gym.evaluation.metrics.time_to_goal`): the first
    sample time after which the **sampled, clipped** loop of the env stays within
    ``goal_tolerance`` (0.05 by default). It does not measure the time to reach zero.
``exact_settling_time``
    The time at which the **continuous-time, unclipped** closed loop of the paper's law
    reaches zero error exactly, from the episode's initial observation. That is what the
    theorems' ``settling_time_bound`` bounds. It is computed by
    :func:`fts_gym.controllers.settling.exact_settling_time` (closed form for the last
    error of each cascade stage, ``solve_ivp`` with purely relative tolerances for the rest;
    see that module for each expert), and for the scalar tracking expert (Lemma ``Sclr FT``,
    where the error obeys :math:`\dot e = -k\,\mathrm{sig}(e)^\alpha` exactly) in closed form by
    :func:`~fts_gym.controllers.settling.power_decay_time`.

With ``alpha = 0.95`` the two differ a lot: going from error 0.05 to zero takes about 8 s
on the default NIntegrator, whose exact settling time from the origin is 13.87 s against a
bound of 16.31 s (``time_to_goal`` 6.05 s).

Functions: :func:`exact_settling_times` (one expert, a list of initial observations),
:func:`episode_settling_times` (the episodes of an evaluation, replayed to their first
observation) and :func:`settling_summary` (median, range and ratio to the bound).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from fts_gym.controllers.barrier import BarrierExpert
from fts_gym.controllers.canonical import CanonicalFormExpert
from fts_gym.controllers.lti import LinearSystemExpert
from fts_gym.controllers.scalar import ScalarTrackingExpert
from fts_gym.controllers.settling import exact_settling_time, power_decay_time
from fts_gym.controllers.tracking import TrackingExpert
from fts_gym.evaluation.environments import make_expert_env
from fts_gym.evaluation.metrics import EpisodeResult, settling_time_bound

#: Relative margin above the bound not counted as exceeding it (rounding, integration tolerance).
ABOVE_TOL = 1e-8

__all__ = ["episode_settling_times", "exact_settling_times", "settling_summary", "supports_exact_settling"]


def supports_exact_settling(expert: Any) -> bool:
    """Whether :func:`exact_settling_times` has a computation for ``expert`` (its class, or its own method)."""

    kinds = (BarrierExpert, CanonicalFormExpert, LinearSystemExpert, ScalarTrackingExpert, TrackingExpert)
    return isinstance(expert, kinds) or callable(getattr(expert, "exact_settling_time", None))


def _one_settling_time(
    expert: Any, obs: np.ndarray, reference: Callable[[float], Any] | None, t0: float, rtol: float
) -> float:

    if isinstance(expert, ScalarTrackingExpert):  # Lemma Sclr FT: e' = -k sig(e)^alpha exactly
        return power_decay_time(float(obs[0]), float(expert.k), float(expert.alpha))
    if isinstance(expert, TrackingExpert):
        if reference is None:
            raise ValueError("exact_settling_times: the tracking expert needs reference, got None")
        return exact_settling_time(expert, obs, reference=reference, t0=t0, rtol=rtol)
    return exact_settling_time(expert, obs, rtol=rtol)


def exact_settling_times(
    expert: Any,
    observations: Sequence[Any],
    reference: Callable[[float], Any] | None = None,
    t0: Sequence[float] | None = None,
    rtol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact settling times and bounds of ``expert``'s unclipped loop from each observation.

    Parameters
    ----------
    expert : Expert
        One of the paper's experts (paper or tuned gains; the time is that of its gains).
    observations : sequence of array_like
        Initial observations of the expert's env.
    reference : callable, optional
        ``reference(t) -> (r_g, r_g_dot, r_g_ddot)``; required for the tracking expert
        (the env's ``reference``).
    t0 : sequence of float, optional
        Start time of each observation on the reference's clock (default all 0).
    rtol : float
        Relative tolerance of the integrations.

    Returns
    -------
    exact : ndarray, shape (N,)
        Exact settling times (``inf`` when the loop does not settle; NaN when the expert
        has no computation, see :func:`supports_exact_settling`).
    bound : ndarray, shape (N,)
        ``expert.settling_time_bound`` of each observation (NaN where there is none).
    """
    obs_list = [np.asarray(o, dtype=np.float64) for o in observations]
    starts = [0.0] * len(obs_list) if t0 is None else [float(v) for v in t0]
    if len(starts) != len(obs_list):
        raise ValueError(
            f"exact_settling_times: t0 has {len(starts)} entries for {len(obs_list)} observations"
        )
    known = supports_exact_settling(expert)
    exact = np.array(
        [
            _one_settling_time(expert, o, reference, s, rtol) if known else math.nan
            for o, s in zip(obs_list, starts)
        ],
        dtype=np.float64,
    )
    bound = np.array([settling_time_bound(expert, o) for o in obs_list], dtype=np.float64)
    return exact, bound


def episode_settling_times(
    env_id: str,
    episodes: Sequence[EpisodeResult],
    env_kwargs: Mapping[str, Any] | None = None,
    gains: Mapping[str, Any] | None = None,
    rtol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`exact_settling_times` from the first observation of each evaluated episode.

    Each episode's env is reset again with its ``seed`` and ``initial_state`` (as the
    rollout did), which gives the observation and start time the expert saw.

    Raises
    ------
    ValueError
        When the replayed reset does not give back the episode's recorded initial state.
    """
    env, expert = make_expert_env(env_id, env_kwargs, gains)
    try:
        observations, starts = [], []
        for ep in episodes:
            obs, info = env.reset(seed=int(ep.seed), options={"initial_state": list(ep.initial_state)})
            if not np.array_equal(np.asarray(info["state"], dtype=np.float64), np.asarray(ep.initial_state)):
                raise ValueError(
                    f"episode_settling_times: reset of episode {ep.episode} gave state {info['state']}, "
                    f"not the recorded initial_state {ep.initial_state}"
                )
            observations.append(np.array(obs))
            starts.append(float(info["t"]))
        reference = getattr(env.unwrapped, "reference", None)
    finally:
        env.close()
    return exact_settling_times(expert, observations, reference, starts, rtol)


def _stats(x: np.ndarray) -> dict[str, Any]:
    finite = x[np.isfinite(x)]
    if finite.size == 0:
        return {"n": 0, "n_nan": int(x.size), "median": math.nan, "min": math.nan, "max": math.nan}
    return {
        "n": int(finite.size),
        "n_nan": int(x.size - finite.size),
        "median": float(np.median(finite)),
        "min": float(finite.min()),
        "max": float(finite.max()),
    }


def settling_summary(exact: Any, bound: Any) -> dict[str, Any]:
    """Summary of exact settling times: their statistics and those of ``exact / bound``.

    Returns
    -------
    dict
        ``{"n", "n_nan", "median", "min", "max", "ratio_to_bound": {"n", "n_nan", "median",
        "min", "max"}, "above_bound": count}`` over the finite values (``above_bound``: ratios above
        ``1 + ABOVE_TOL``, the margin of the integrations' relative tolerance; the scalar
        expert's closed form equals its bound up to rounding) (``n_nan`` counts the
        others: loops that do not settle, experts without a computation or without a bound).
    """
    e = np.asarray(exact, dtype=np.float64)
    b = np.asarray(bound, dtype=np.float64)
    if e.shape != b.shape:
        raise ValueError(f"settling_summary: exact has shape {e.shape} but bound has shape {b.shape}")
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.isfinite(b) & (b > 0), e / b, math.nan)
    out = _stats(e)
    out["ratio_to_bound"] = _stats(ratio)
    out["above_bound"] = int(np.sum(np.isfinite(ratio) & (ratio > 1.0 + ABOVE_TOL)))
    return out
