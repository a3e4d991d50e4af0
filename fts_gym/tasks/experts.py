"""``make_expert``: the one way to build an expert, the paper's controller or its baseline, for any task.

The task record of the env (:mod:`fts_gym.envs.registry`) says which controller the task has,
its default gains and how to bind the env's parameters; this module merges the gains (the
paper's, the tuned ones of ``fts_gym/data/tuned_gains.json``, then the caller's) and builds it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym

from fts_gym.controllers.base import Expert
from fts_gym.controllers.gain_space import GainRange
from fts_gym.envs.registry import LAWS, UnknownTaskError, get_task, task_of
from fts_gym.envs.unwrap import base_env
from fts_gym.tasks.tuned_gains import load_tuned_gains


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
        The base gains: ``"paper"`` (the task record's ``default_gains``) or ``"tuned"``, the
        gains ``fts-gym tune-expert`` found within the theorem's ranges for the env's default
        constructor arguments (``fts_gym/data/tuned_gains.json``, read by
        :func:`fts_gym.tasks.tuned_gains.load_tuned_gains`).
    law : {"finite_time", "exponential"}
        ``"finite_time"``: the paper's controller. ``"exponential"``: the exponential
        baseline beside it (:mod:`fts_gym.controllers.exponential`): the same law with
        ``alpha = 1`` for UnicycleTracking (gains ``k, k_omega``), ObstacleReaching
        (``k1, epsilon``) and ScalarTracking (``k``), the discrete-time LQR for
        LinearSystem and NIntegrator (``Q, R, discrete``); ``gains="paper"`` gives the
        paper's gains without ``alpha`` (the LQR's ``Q = I``, ``R = I``), ``"tuned"`` the gains
        ``fts-gym tune-expert --env ENV --law exponential`` found (for the LQR the weight
        ``Q = diag(q)``, with ``R = I``).
    **overrides
        The controller's gains in the paper's notation, overriding the defaults: tracking
        ``k, alpha, k_omega``; obstacle ``k1, alpha, epsilon``; linear system ``K1, alpha``;
        n-integrator ``k`` (scalar or length ``n``), ``alpha``; applied on top of ``gains``.

    Returns
    -------
    Expert
        The law's expert with ``action_scale`` (and ``safe_distance``, ``n``, ``a``, ``target``,
        ``A``, ``B``, ``dt``, the reference's ``speed_bound``) taken from the env.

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
            return expert_for(base_env(env), overrides, gains == "tuned", law)
        finally:
            env.close()
    if env_kwargs is not None:
        raise ValueError(
            "make_expert: env_kwargs is only allowed with an env id; got an env object and env_kwargs"
        )
    return expert_for(base_env(env_or_id), overrides, gains == "tuned", law)


def expert_for(env: Any, overrides: dict[str, Any], tuned: bool = False, law: str = "finite_time") -> Expert:
    """The expert of law ``law`` for the unwrapped env ``env`` of a registered task.

    ``overrides`` are the caller's gains (names checked against the law's); ``tuned`` starts
    from the tuned gains instead of the paper's.
    """
    try:
        record = task_of(env)
    except UnknownTaskError:
        raise ValueError(f"make_expert: expected an fts_gym env or env id, got {env!r}") from None
    family = record.law(law)
    unknown = sorted(set(overrides) - set(family.gain_names))
    if unknown:
        with_law = "" if law == "finite_time" else f" with law={law!r}"
        raise ValueError(
            f"make_expert: unknown gain(s) {unknown} for {type(env).__name__}{with_law}; "
            f"allowed: {list(family.gain_names)}"
        )
    base = dict(family.default_gains)
    if tuned:
        base.update(load_tuned_gains(record.id, law=law))
    return family.build(env, {**base, **overrides}, overrides)


def search_space(
    env_id: str, env_kwargs: Mapping[str, Any] | None = None, law: str = "finite_time"
) -> tuple[GainRange, ...]:
    """The box ``fts-gym tune-expert`` searches for ``env_id``'s expert of law ``law`` (its task record's).

    Parameters
    ----------
    env_id : str
        A registered id.
    env_kwargs : mapping, optional
        Constructor arguments (the chain length ``n``, the plant ``A``, ``B``, ``safe_distance``...).
    law : {"finite_time", "exponential"}

    Raises
    ------
    ValueError
        An unknown ``law``, or a task whose law has no search space.
    """
    record = get_task(env_id)
    family = record.law(law)
    if family.search_space is None:
        raise ValueError(f"{record.id}: the {law!r} expert has no search space in its task record")
    env = gym.make(record.id, **dict(env_kwargs or {}))
    try:
        return tuple(family.search_space(env.unwrapped))
    finally:
        env.close()
