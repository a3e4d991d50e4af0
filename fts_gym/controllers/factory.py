r"""``make_expert``: the paper's controller for an fts_gym environment, with the env's parameters bound.

Default gains, chosen by closed-loop runs over seeded default resets of the
registered envs at their frozen defaults (``dt = 0.05``, the envs' ``action_scale``
and episode lengths). Two different times are quoted below, and they must not be
confused:

* *time to goal* - the sampled, clipped env loop's time to enter ``goal_tolerance``
  (0.05) and stay (the benchmark's ``time_to_goal``); measured over 1000 seeded starts
  (sub-env ``i`` reset with seed ``i``; ``tests/test_closed_loop.py`` repeats it for 200);
* *exact settling time* - the continuous-time loop under the unclipped law reaching
  zero error exactly (:mod:`fts_gym.controllers.settling`), the quantity the theorems'
  ``settling_time_bound`` bounds; measured over seeds 0..199 with
  ``exact_settling_time(expert, obs, rtol=1e-9)`` (``tests/test_controllers_settling.py``
  checks 30+ of them against the bounds).

Per env:

* UnicycleTracking: ``k = 2, alpha = 0.7, k_omega = 5``. Time to goal <= 2.35 s for all
  1000, final error <= 4.9e-4. Exact settling time 1.07-2.65 s, 0.229-0.678 of the
  bound. ``alpha = 0.5`` keeps :math:`\omega` saturated in 30-40 % of the last 50 steps (the
  exact :math:`\dot\varphi_p` grows like :math:`\|r_e\|^{\alpha-1}` times the heading
  mismatch); ``k = 3, k_omega = 8`` saturates more and its time to goal exceeds the bound
  in 2 of 1000 starts.
* ObstacleReaching: ``k1 = 10, alpha = 0.7, epsilon = 1e4``. Time to goal <= 10.8 s for
  all, with zero cost steps; the closest approach to the obstacle is 5.24 (``d_c = 2``).
  Exact settling time 4.45-6.68 s (5.53 s from the origin). No computable bound
  (:func:`~fts_gym.controllers.barrier.paper_settling_time_bound` is vacuous, ~1e8 s).
  The gradient flow of ``B`` makes a wide detour (its denominator rewards distance
  from the obstacle), so ``k1 = 2`` does not arrive within the 15 s episode.
  ``epsilon`` has no measurable effect from the default starts (1e3, 1e4, 1e6 give
  identical runs): along the flow :math:`x_o \ge \|x-\tau\|^2/B(x_0)` keeps far from ``d_c``.
* NIntegrator (n = 4): ``k = 2, alpha = 0.95``. Time to goal <= 6.6 s for all, then the
  error stays at ~1e-10 (checked to 120 s). Exact settling time 13.3-14.2 s, 0.846-0.856
  of the corrected bound (from the origin 13.87 s against 16.31 s): with ``alpha = 0.95``
  going from error 0.05 to 0 takes about 8 s, which is why the time to goal (about 0.39
  of the bound) says little about the bound. The input bound of 20 makes larger gains
  unstable (``k = 3`` diverges from saturation). The expert gets the env's ``dt`` for the
  sampled-data singular-point rule of :mod:`fts_gym.controllers.canonical`; without it
  ``alpha`` near ``(n-1)/n`` excites the singular derivatives so that the sampled loop
  leaves the goal again (``k = 1, alpha = 0.85``: 11 of 200 starts end outside the
  tolerance, limit cycle up to 0.6; with it 0 of 200). For chains
  longer than 10 the default ``alpha`` is ``1 - 1/(2n)``, to stay inside Theorem LT FTS's
  ``((n-1)/n, 1)``.
* LinearSystem: ``K1`` = LQR (``Q = I, R = I``), ``alpha = 0.5``. Time to goal <= 1.15 s
  for all, never saturated. Exact settling time 0.59-1.58 s, 0.335-0.556 of the bound.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from fts_gym.controllers.barrier import BarrierExpert
from fts_gym.controllers.base import Expert
from fts_gym.controllers.canonical import CanonicalFormExpert
from fts_gym.controllers.exponential import LAWS, make_exponential_expert
from fts_gym.controllers.lti import LinearSystemExpert
from fts_gym.controllers.scalar import ScalarTrackingExpert
from fts_gym.controllers.tracking import TrackingExpert

#: Default gains per env class name.
DEFAULT_GAINS: dict[str, dict[str, Any]] = {
    "UnicycleTrackingEnv": {"k": 2.0, "alpha": 0.7, "k_omega": 5.0},
    "ObstacleReachingEnv": {"k1": 10.0, "alpha": 0.7, "epsilon": 1e4},
    "NIntegratorEnv": {"k": 2.0, "alpha": 0.95},
    "LinearSystemEnv": {"K1": None, "alpha": 0.5},
    "ScalarTrackingEnv": {"k": 2.0, "alpha": 0.5},
}
#: Gain names accepted by :func:`make_expert` per env class name (the paper's notation).
GAIN_NAMES: dict[str, tuple[str, ...]] = {name: tuple(g) for name, g in DEFAULT_GAINS.items()}


#: Class attribute by which an observation wrapper declares that it keeps the env's observation
#: coordinates (e.g. additive noise or a delay), so that an expert may still read them.
KEEPS_OBSERVATION_COORDINATES = "keeps_observation_coordinates"


def _refuse_observation_change(layer: Any) -> None:
    """Raise if ``layer`` changes observations (the paper's controllers need the env's own ones).

    Refused: Gymnasium ``ObservationWrapper`` / ``VectorObservationWrapper`` (e.g.
    ``NormalizeObservation``, ``TransformObservation``) unless their class sets
    ``keeps_observation_coordinates = True``, and SB3 ``VecNormalize`` with ``norm_obs``.
    """
    from gymnasium.vector import VectorObservationWrapper

    name = type(layer).__name__
    if getattr(layer, "norm_obs", False):  # SB3 VecNormalize
        raise ValueError(
            f"make_expert: {name} normalizes observations; the paper's controllers need the raw ones "
            "(build the expert from the env inside it, e.g. make_expert(venv.venv))"
        )
    changes = isinstance(layer, (gym.ObservationWrapper, VectorObservationWrapper))
    if changes and not getattr(type(layer), KEEPS_OBSERVATION_COORDINATES, False):
        raise ValueError(
            f"make_expert: {name} changes the observations, and the paper's controllers need the env's own "
            f"coordinates; build the expert from the env inside the wrapper and feed it the unwrapped "
            f"observations (or set {KEEPS_OBSERVATION_COORDINATES} = True on a wrapper that keeps them)"
        )


def _observation_space(layer: Any) -> Any:
    """One env's observation space at ``layer`` (single env, Gymnasium vector env or SB3 VecEnv)."""
    return getattr(layer, "single_observation_space", None) or getattr(layer, "observation_space", None)


def _base_env(env: Any) -> Any:
    """The single :class:`~fts_gym.envs.base.FiniteTimeEnv` holding the task parameters.

    Walks Gymnasium wrappers (``env``), SB3 ``VecEnvWrapper`` chains (``venv``) and
    :class:`fts_gym.sb3.VecEnvAdapter` (``vector_env``) down to the env, refusing layers
    that change observations (:func:`_refuse_observation_change`, and any layer whose
    observation space differs from the env's); then takes fts_gym's native vector env
    (``unwrapped_model``), sub-env 0 of Gymnasium's ``SyncVectorEnv`` / SB3's
    ``DummyVecEnv`` (``envs``), or, for Gymnasium's ``AsyncVectorEnv``, whose sub-envs
    live in other processes, a local copy built from ``env_fns[0]`` (as ``AsyncVectorEnv``
    itself does for its spaces) and closed again.
    """
    layers = []
    for _ in range(64):
        _refuse_observation_change(env)
        layers.append(env)
        inner = getattr(env, "venv", None) or getattr(env, "vector_env", None)
        if inner is None and isinstance(env, (gym.Wrapper, gym.vector.VectorWrapper)):
            inner = env.env
        if inner is None:
            break
        env = inner
    model = getattr(env, "unwrapped_model", None)  # fts_gym's native vector env
    if model is not None:
        base = model
    elif getattr(env, "envs", None):  # SyncVectorEnv, SB3 DummyVecEnv
        base = _base_env(env.envs[0])
    elif isinstance(env, gym.vector.AsyncVectorEnv):
        local = env.env_fns[0]()
        try:
            base = _base_env(local)
        finally:
            local.close()
    else:
        base = getattr(env, "unwrapped", env)
    space = getattr(base, "observation_space", None)
    for layer in layers:
        seen = _observation_space(layer)
        if space is not None and seen is not None and seen != space:
            raise ValueError(
                f"make_expert: {type(layer).__name__} has observation space {seen}, not the env's {space}; "
                "the paper's controllers need the env's own observations"
            )
    return base


def make_expert(
    env_or_id: Any,
    *,
    env_kwargs: dict[str, Any] | None = None,
    gains: str = "paper",
    law: str = "finite_time",
    **overrides: Any,
) -> Expert:
    """Return the paper's controller for an fts_gym env, with the env's parameters bound.

    Parameters
    ----------
    env_or_id : gymnasium.Env, vector env, or str
        An fts_gym env, wrapped or not; a vector env of one (fts_gym's own,
        Gymnasium's ``SyncVectorEnv`` or ``AsyncVectorEnv``, SB3's ``DummyVecEnv`` and
        its wrappers); or a registered id such as ``"fts_gym/NIntegrator-v0"``, built
        with ``gymnasium.make(env_or_id, **env_kwargs)`` to read its parameters.
        Rule for wrappers: the expert reads the env's own observations, so a layer that
        changes them (``NormalizeObservation`` or any other ``ObservationWrapper``,
        SB3 ``VecNormalize(norm_obs=True)``, a changed observation space) is refused
        with a ``ValueError``; a wrapper whose observations keep the env's coordinates
        (noise, delay) says so with the class attribute
        ``keeps_observation_coordinates = True``.
    env_kwargs : dict, optional
        Constructor arguments for an id (e.g. ``{"n": 3}``); not allowed with an env.
    gains : {"paper", "tuned"}
        The base gains: ``"paper"`` (:data:`DEFAULT_GAINS`) or ``"tuned"``, the gains
        ``fts-gym tune-expert`` found within the theorem's ranges for the env's default
        constructor arguments (``fts_gym/data/tuned_gains.json``, read by
        :func:`fts_gym.tuned_gains.load_tuned_gains`).
    law : {"finite_time", "exponential"}
        ``"finite_time"``: the paper's controller. ``"exponential"``: the exponential
        baseline beside it (:mod:`fts_gym.controllers.exponential`): the same law with
        ``alpha = 1`` for UnicycleTracking (gains ``k, k_omega``), ObstacleReaching
        (``k1, epsilon``) and ScalarTracking (``k``), the discrete-time LQR for
        LinearSystem and NIntegrator (``Q, R, discrete``); ``gains="paper"`` gives the
        paper's gains without ``alpha`` (:data:`~fts_gym.controllers.exponential.EXPONENTIAL_GAINS`;
        the LQR's ``Q = I``, ``R = I``), ``"tuned"`` the gains ``fts-gym tune-expert ENV_ID --law
        exponential`` found (for the LQR the weight ``Q = diag(q)``, with ``R = I``).
    **overrides
        The controller's gains in the paper's notation, overriding the defaults of
        :data:`DEFAULT_GAINS`: tracking ``k, alpha, k_omega``; obstacle ``k1, alpha,
        epsilon``; linear system ``K1, alpha``; n-integrator ``k`` (scalar or length
        ``n``), ``alpha``; applied on top of ``gains``.

    Returns
    -------
    Expert
        With ``law="finite_time"``: :class:`TrackingExpert`, :class:`BarrierExpert`,
        :class:`LinearSystemExpert`, :class:`CanonicalFormExpert` or :class:`ScalarTrackingExpert`;
        with ``law="exponential"``: :class:`~fts_gym.controllers.exponential.ExponentialTrackingExpert`,
        :class:`~fts_gym.controllers.exponential.ExponentialBarrierExpert`,
        :class:`~fts_gym.controllers.exponential.ExponentialScalarExpert` or
        :class:`~fts_gym.controllers.lqr.LQRExpert`; with ``action_scale`` (and ``safe_distance``,
        ``n``, ``a``, ``target``, ``A``, ``B``, ``dt``, the reference's ``speed_bound``) taken from the env.

    Raises
    ------
    ValueError
        Unknown gain name (the message lists the allowed ones), ``env_kwargs`` with an
        env object, an env that is not an fts_gym env, or a wrapper that changes the
        observations (see the rule above).
    GainError
        A gain outside its theorem's range.

    Examples
    --------
    >>> import gymnasium as gym, fts_gym
    >>> expert = fts_gym.make_expert("fts_gym/NIntegrator-v0", env_kwargs={"n": 3}, k=2.0, alpha=0.9)
    >>> env = gym.make("fts_gym/LinearSystem-v0")
    >>> action, _ = fts_gym.make_expert(env).predict(env.reset(seed=0)[0])
    """
    if gains not in ("paper", "tuned"):
        raise ValueError(f"make_expert: gains must be 'paper' or 'tuned', got {gains!r}")
    if law not in LAWS:
        raise ValueError(f"make_expert: law must be one of {list(LAWS)}, got {law!r}")
    if isinstance(env_or_id, str):
        env = gym.make(env_or_id, **(env_kwargs or {}))
        try:
            return _expert_for(_base_env(env), overrides, gains == "tuned", law)
        finally:
            env.close()
    if env_kwargs is not None:
        raise ValueError(
            "make_expert: env_kwargs is only allowed with an env id; got an env object and env_kwargs"
        )
    return _expert_for(_base_env(env_or_id), overrides, gains == "tuned", law)


def _expert_for(env: Any, gains: dict[str, Any], tuned: bool = False, law: str = "finite_time") -> Expert:
    from fts_gym.envs import (
        LinearSystemEnv,
        NIntegratorEnv,
        ObstacleReachingEnv,
        ScalarTrackingEnv,
        UnicycleTrackingEnv,
    )

    classes = (UnicycleTrackingEnv, ObstacleReachingEnv, NIntegratorEnv, LinearSystemEnv, ScalarTrackingEnv)
    name = next((cls.__name__ for cls in classes if isinstance(env, cls)), None)
    if name is None:
        raise ValueError(f"make_expert: expected an fts_gym env or env id, got {env!r}")
    if law == "exponential":
        return make_exponential_expert(env, name, gains, tuned)
    unknown = sorted(set(gains) - set(GAIN_NAMES[name]))
    if unknown:
        raise ValueError(
            f"make_expert: unknown gain(s) {unknown} for {name}; allowed: {list(GAIN_NAMES[name])}"
        )
    base = DEFAULT_GAINS[name]
    if tuned:
        from fts_gym.tuned_gains import load_tuned_gains

        base = {**base, **load_tuned_gains(name)}
    g = {**base, **gains}
    scale = np.array(env.action_scale, dtype=np.float64)
    if name == "UnicycleTrackingEnv":
        return TrackingExpert(action_scale=scale, speed_bound=env.reference.speed_bound, **g)
    if name == "ObstacleReachingEnv":
        return BarrierExpert(env.safe_distance, action_scale=scale, n=env.state_dim, **g)
    if name == "NIntegratorEnv":
        if "alpha" not in gains:  # keep the default inside ((n-1)/n, 1) for long chains
            g["alpha"] = max(g["alpha"], 1.0 - 0.5 / env.state_dim)
        return CanonicalFormExpert(env.a, env.target, action_scale=scale, dt=env.dt, **g)
    if name == "ScalarTrackingEnv":
        return ScalarTrackingExpert(env.a, env.b, action_scale=scale, **g)
    return LinearSystemExpert(env.A, env.B, action_scale=scale, **g)
