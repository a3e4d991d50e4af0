"""Fuzz every constructor kwarg, reset option and action of the four envs and their vector envs.

The only allowed outcomes: success with a finite observation, reward and info,
or a ``ValueError``/``TypeError`` whose message names the offending parameter.
A valid action (real, finite, of the action shape) must always succeed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fts_gym.envs import (
    LinearSystemEnv,
    LinearSystemVectorEnv,
    NIntegratorEnv,
    NIntegratorVectorEnv,
    ObstacleReachingEnv,
    ObstacleReachingVectorEnv,
    ScalarTrackingEnv,
    ScalarTrackingVectorEnv,
    UnicycleTrackingEnv,
    UnicycleTrackingVectorEnv,
)

UNI = "fts_gym/UnicycleTracking-v0"
OBS = "fts_gym/ObstacleReaching-v0"
NINT = "fts_gym/NIntegrator-v0"
LIN = "fts_gym/LinearSystem-v0"
SCAL = "fts_gym/ScalarTracking-v0"
CLASSES = {
    UNI: UnicycleTrackingEnv,
    OBS: ObstacleReachingEnv,
    NINT: NIntegratorEnv,
    LIN: LinearSystemEnv,
    SCAL: ScalarTrackingEnv,
}
VECTOR_CLASSES = {
    UNI: UnicycleTrackingVectorEnv,
    OBS: ObstacleReachingVectorEnv,
    NINT: NIntegratorVectorEnv,
    LIN: LinearSystemVectorEnv,
    SCAL: ScalarTrackingVectorEnv,
}

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
# Values a user might pass by mistake for any parameter.
NONSENSE = st.one_of(
    ANY_FLOAT,
    st.sampled_from([0, 1, 2, 3, -1, 600, 2**70]),
    st.booleans(),
    st.sampled_from(["0.05", "2", "abc", "", "sinusoid"]),
    st.lists(ANY_FLOAT, max_size=4),
    st.lists(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=3), min_size=1, max_size=3),
    st.none(),
    st.just(1 + 2j),
    st.just({"x": 1.0}),
)
POSITIVE = st.floats(1e-3, 10.0)
SMALL_VECTOR = st.lists(st.floats(-30.0, 30.0), min_size=1, max_size=4)


def _reference_fn(t: float) -> Any:
    return (t, 0.0), (1.0, 0.0), (0.0, 0.0)


def _bad_reference_fn(t: float) -> Any:
    return (t, math.nan), (1.0, 0.0), (0.0, 0.0)


# Per env: kwarg -> plausible values (so that successful episodes are explored, too).
PLAUSIBLE: dict[str, dict[str, st.SearchStrategy[Any]]] = {
    UNI: {
        "reference": st.sampled_from(
            ["sinusoid", "circle", "figure_eight", "line", "spiral", _reference_fn, _bad_reference_fn]
        ),
        "dt": POSITIVE,
        "action_scale": st.one_of(POSITIVE, st.lists(POSITIVE, min_size=1, max_size=3)),
        "goal_tolerance": POSITIVE,
        "start_spread": POSITIVE,
        "render_mode": st.sampled_from([None, "rgb_array", "video"]),
    },
    OBS: {
        "n": st.sampled_from([2, 3, 1]),
        "goal": SMALL_VECTOR,
        "obstacle": SMALL_VECTOR,
        "obstacle_radius": st.floats(0.1, 3.0),
        "safe_distance": st.floats(0.1, 4.0),
        "dt": POSITIVE,
        "action_scale": st.one_of(POSITIVE, st.lists(POSITIVE, min_size=1, max_size=3)),
        "goal_tolerance": POSITIVE,
        "randomize_layout": st.booleans(),
        "start_center": SMALL_VECTOR,
        "start_radius": st.floats(0.01, 40.0),
        "ray_clearance": st.floats(0.0, 5.0),
        "render_mode": st.sampled_from([None, "rgb_array", "video"]),
    },
    NINT: {
        "n": st.sampled_from([1, 2, 4, 0]),
        "a": SMALL_VECTOR,
        "target": SMALL_VECTOR,
        "dt": st.one_of(POSITIVE, st.floats(1.0, 1e12)),
        "action_scale": st.one_of(POSITIVE, st.lists(POSITIVE, min_size=1, max_size=2)),
        "goal_tolerance": POSITIVE,
        "start_spread": POSITIVE,
        "render_mode": st.sampled_from([None, "rgb_array", "video"]),
    },
    LIN: {
        "A": st.lists(st.lists(st.floats(-50.0, 50.0), min_size=2, max_size=2), min_size=2, max_size=2),
        "B": st.lists(st.lists(st.floats(-3.0, 3.0), min_size=2, max_size=2), min_size=2, max_size=2),
        "random_system_seed": st.sampled_from([None, 0, 7, -1]),
        "n": st.sampled_from([None, 2, 3]),
        "dt": st.one_of(POSITIVE, st.floats(1.0, 1e12)),
        "action_scale": st.one_of(POSITIVE, st.lists(POSITIVE, min_size=1, max_size=3)),
        "goal_tolerance": POSITIVE,
        "start_spread": POSITIVE,
        "render_mode": st.sampled_from([None, "rgb_array", "video"]),
    },
    SCAL: {
        "a": st.one_of(st.floats(-5.0, 5.0), st.floats(-1e6, 1e6)),
        "b": st.one_of(st.floats(-5.0, 5.0), st.just(0.0)),
        "amplitude": st.floats(-10.0, 10.0),
        "frequency": st.floats(-10.0, 10.0),
        "offset": st.floats(-50.0, 50.0),
        "dt": st.one_of(POSITIVE, st.floats(1.0, 1e12)),
        "action_scale": st.one_of(POSITIVE, st.lists(POSITIVE, min_size=1, max_size=2)),
        "goal_tolerance": POSITIVE,
        "start_spread": POSITIVE,
        "render_mode": st.sampled_from([None, "rgb_array", "video"]),
    },
}
VECTOR_KWARGS = {
    "max_episode_steps": st.one_of(st.sampled_from([None, 1, 5, 0, -3]), NONSENSE),
    "autoreset_mode": st.sampled_from(["next_step", "same_step", "disabled", "sometimes"]),
}


@st.composite
def kwargs_for(draw: Any, env_id: str, vector: bool) -> dict[str, Any]:
    """Some of the env's kwargs (each plausible or nonsense); the rest left at their defaults."""
    table = dict(PLAUSIBLE[env_id], **(VECTOR_KWARGS if vector else {}))
    names = draw(st.lists(st.sampled_from(sorted(table)), unique=True, max_size=4))
    return {name: draw(st.one_of(table[name], NONSENSE)) for name in names}


@st.composite
def reset_options(draw: Any, state_dim: int) -> Any:
    kind = draw(st.sampled_from(["none", "state", "state", "nonsense", "unknown key", "not a dict"]))
    if kind == "none":
        return None
    if kind == "state":
        return {
            "initial_state": draw(st.lists(st.floats(-50.0, 50.0), min_size=state_dim, max_size=state_dim))
        }
    if kind == "nonsense":
        return {"initial_state": draw(NONSENSE)}
    if kind == "unknown key":
        return {"start": [0.0] * state_dim}
    return draw(NONSENSE)


@st.composite
def actions(draw: Any, shape: tuple[int, ...]) -> tuple[Any, bool]:
    """An action and whether it is valid (real, finite, exactly ``shape``)."""
    kind = draw(
        st.sampled_from(["valid", "valid", "valid", "non-finite", "huge", "shape", "complex", "nonsense"])
    )
    size = int(np.prod(shape))
    if kind in ("valid", "huge", "non-finite"):
        elements = {
            "valid": st.floats(-3.0, 3.0),
            "huge": st.floats(-1e308, 1e308),
            "non-finite": st.sampled_from([math.nan, math.inf, -math.inf]),
        }[kind]
        values = np.array(draw(st.lists(elements, min_size=size, max_size=size))).reshape(shape)
        dtype = draw(st.sampled_from([np.float32, np.float64])) if kind == "valid" else np.float64
        return values.astype(dtype), kind != "non-finite"
    if kind == "shape":
        return np.zeros(draw(st.sampled_from([(1,) + shape, shape + (1,), (size + 1,), ()]))), False
    if kind == "complex":
        return np.zeros(shape, dtype=complex), False
    value = draw(NONSENSE)
    return value, _is_valid_action(value, shape)


def _is_valid_action(value: Any, shape: tuple[int, ...]) -> bool:
    """Whether a drawn value happens to be a valid action after all (e.g. ``[[0.0]]`` for one sub-env, one input)."""
    if isinstance(value, (bool, str, dict)) or value is None:
        return False
    try:
        arr = np.asarray(value)
    except ValueError:
        return False
    return arr.dtype.kind in "iuf" and arr.shape == shape and bool(np.all(np.isfinite(arr)))


def _names_a_parameter(exc: Exception, names: list[str]) -> bool:
    message = str(exc)
    return any(name in message for name in names)


def _assert_finite(obs: Any, reward: Any, info: dict[str, Any]) -> None:
    assert np.all(np.isfinite(obs)), obs
    assert np.all(np.isfinite(reward)), reward
    for key, value in info.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        assert np.all(np.isfinite(np.asarray(value, dtype=np.float64))), (key, value)


def _construct(env_id: str, kwargs: dict[str, Any], vector: bool, num_envs: int) -> Any:
    # The env classes themselves: gym.make has quirks of its own (a non-string render_mode is an
    # AttributeError inside gymnasium.make; its passive checker crashes on the first step after a
    # first reset that raised), which are Gymnasium's, not the envs'.
    if vector:
        return VECTOR_CLASSES[env_id](num_envs=num_envs, **kwargs)
    return CLASSES[env_id](**kwargs)


def _episode(env: Any, data: Any, vector: bool, num_envs: int) -> None:
    state_dim = (env.unwrapped_model if vector else env).state_dim
    action_shape = env.action_space.shape
    options = data.draw(reset_options(state_dim), label="options")
    try:
        obs, info = env.reset(seed=data.draw(st.integers(0, 2**31), label="seed"), options=options)
    except (ValueError, TypeError) as exc:
        assert _names_a_parameter(exc, ["initial_state", "option"]), exc
        obs, info = env.reset(seed=0)  # a rejected reset changes nothing; a plain one must work
    _assert_finite(obs, np.zeros(1), info)
    for _ in range(data.draw(st.integers(1, 6), label="steps")):
        action, valid = data.draw(actions(action_shape), label="action")
        if not valid:
            with pytest.raises((ValueError, TypeError)) as excinfo:
                env.step(action)
            assert _names_a_parameter(excinfo.value, ["action"]), excinfo.value
            continue
        obs, reward, terminated, truncated, info = env.step(action)
        _assert_finite(obs, reward, info)
        if np.any(terminated | truncated) and not vector:
            env.reset()


def _fuzz(env_id: str, vector: bool, data: Any) -> None:
    kwargs = data.draw(kwargs_for(env_id, vector), label="kwargs")
    num_envs = data.draw(st.integers(1, 3), label="num_envs") if vector else 1
    try:
        env = _construct(env_id, kwargs, vector, num_envs)
    except (ValueError, TypeError) as exc:
        assert _names_a_parameter(exc, list(kwargs)), (kwargs, exc)
        return
    try:
        _episode(env, data, vector, num_envs)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", [UNI, OBS, NINT, LIN, SCAL])
@settings(max_examples=40)
@given(data=st.data())
def test_fuzz_single_env(env_id: str, data: Any) -> None:
    _fuzz(env_id, False, data)


@pytest.mark.parametrize("env_id", [UNI, OBS, NINT, LIN, SCAL])
@settings(max_examples=40)
@given(data=st.data())
def test_fuzz_vector_env(env_id: str, data: Any) -> None:
    _fuzz(env_id, True, data)
