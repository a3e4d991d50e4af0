"""Fuzz every constructor kwarg, reset option and action of every registered task's env and vector env.

The only allowed outcomes: success with a finite observation, reward and info,
or a ``ValueError``/``TypeError`` whose message names the offending parameter.
A valid action (real, finite, of the action shape) must always succeed.

The tasks are those registered when the module is imported (:func:`fts_gym.task_ids`), and the
kwargs those of each env class's signature: a kwarg without a hand-written strategy below is
drawn around its default (:func:`_around_default`), so a new task or a new kwarg is fuzzed too.
The number of examples is the hypothesis profile's (``tests/conftest.py``: ``ci`` by default,
``HYPOTHESIS_PROFILE=long`` for a long local run).
"""

from __future__ import annotations

import inspect
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import fts_gym
from fts_gym.envs.registry import get_task
from fts_gym.systems.perturbations import CHANNELS, DISTURBANCES, NOISES

UNI = "fts_gym/UnicycleTracking-v0"
OBS = "fts_gym/ObstacleReaching-v0"
NINT = "fts_gym/NIntegrator-v0"
LIN = "fts_gym/LinearSystem-v0"
SCAL = "fts_gym/ScalarTracking-v0"
#: Every registered task (the built-in ones and any other registered before this module is imported).
TASK_IDS = tuple(fts_gym.task_ids())
CLASSES = {env_id: get_task(env_id).env_class for env_id in TASK_IDS}
VECTOR_CLASSES = {
    env_id: get_task(env_id).vector_env_class
    for env_id in TASK_IDS
    if get_task(env_id).vector_env_class is not None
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


PERTURBATION_FIELDS: dict[str, st.SearchStrategy[Any]] = {
    "disturbance": st.sampled_from([None, *DISTURBANCES]),
    "magnitude": st.one_of(st.floats(-2.0, 2.0), st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=4)),
    "frequency": st.floats(0.0, 20.0),
    "channel": st.sampled_from(CHANNELS),
    "noise": st.sampled_from([None, *NOISES]),
    "noise_scale": st.floats(0.0, 1.0),
    "mismatch": st.floats(-0.95, 0.95),
    "randomize_mismatch": st.booleans(),
    "delay": st.integers(0, 5),
}


@st.composite
def perturbations(draw: Any) -> Any:
    """``perturbation=``: None, a dict of some fields (each plausible or nonsense), or nonsense."""
    kind = draw(st.sampled_from(["none", "dict", "dict", "nonsense"]))
    if kind == "none":
        return None
    if kind == "nonsense":
        return draw(NONSENSE)
    names = draw(st.lists(st.sampled_from(sorted(PERTURBATION_FIELDS)), unique=True, max_size=4))
    fields = {name: draw(st.one_of(PERTURBATION_FIELDS[name], NONSENSE)) for name in names}
    if draw(st.booleans()):
        fields["unknown_field"] = 1.0
    return fields


def _around_default(default: Any) -> st.SearchStrategy[Any]:
    """Plausible values of a kwarg known only by its default: same kind, nearby magnitude."""
    if default is None or default is inspect.Parameter.empty:
        return NONSENSE
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.integers(max(0, default - 2), default + 3)
    if isinstance(default, float):
        if default > 0:
            return st.floats(default / 10, default * 10)
        return st.floats(-10.0, 10.0)
    if isinstance(default, str):
        return st.just(default)
    if isinstance(default, (tuple, list)) and all(isinstance(x, (int, float)) for x in default):
        return st.lists(st.floats(-30.0, 30.0), min_size=len(default), max_size=len(default))
    return st.just(default)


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


def kwarg_table(env_id: str) -> dict[str, st.SearchStrategy[Any]]:
    """Every keyword of the env class's signature -> its plausible values (hand-written, else around the default)."""
    known = PLAUSIBLE.get(env_id, {})
    table = {}
    for name, parameter in inspect.signature(CLASSES[env_id]).parameters.items():
        if parameter.kind in (parameter.VAR_KEYWORD, parameter.VAR_POSITIONAL):
            continue
        if name == "perturbation":
            table[name] = perturbations()
        elif name == "render_mode":
            table[name] = st.sampled_from([None, "rgb_array", "video"])
        else:
            table[name] = known.get(name, _around_default(parameter.default))
    return table


VECTOR_KWARGS = {
    "max_episode_steps": st.one_of(st.sampled_from([None, 1, 5, 0, -3]), NONSENSE),
    "autoreset_mode": st.sampled_from(["next_step", "same_step", "disabled", "sometimes"]),
}


@st.composite
def kwargs_for(draw: Any, env_id: str, vector: bool) -> dict[str, Any]:
    """Some of the env's kwargs (each plausible or nonsense); the rest left at their defaults."""
    table = dict(kwarg_table(env_id), **(VECTOR_KWARGS if vector else {}))
    names = draw(st.lists(st.sampled_from(sorted(table)), unique=True, max_size=4))
    return {name: draw(st.one_of(table[name], NONSENSE)) for name in names}


@st.composite
def reset_options(draw: Any, state_dim: int, num_envs: int | None = None) -> Any:
    """A reset's options: ``initial_state`` (one state, or one per sub-env), ``reset_mask`` (vector envs), nonsense."""
    kinds = ["none", "state", "state", "nonsense", "unknown key", "not a dict"]
    if num_envs is not None:
        kinds += ["states", "mask", "mask"]
    kind = draw(st.sampled_from(kinds))
    if kind == "none":
        return None
    if kind == "states":
        row = st.lists(st.floats(-50.0, 50.0), min_size=state_dim, max_size=state_dim)
        return {"initial_state": draw(st.lists(row, min_size=num_envs, max_size=num_envs))}
    if kind == "mask":
        mask = draw(st.one_of(st.lists(st.booleans(), min_size=num_envs, max_size=num_envs), NONSENSE))
        options = {"reset_mask": mask}
        if draw(st.booleans()):
            options["initial_state"] = draw(
                st.lists(st.floats(-50.0, 50.0), min_size=state_dim, max_size=state_dim)
            )
        return options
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
    # The env classes themselves: gym.make's passive checker crashes on the first step after a
    # first reset that raised, which is Gymnasium's, not the envs'.
    if vector:
        return VECTOR_CLASSES[env_id](num_envs=num_envs, **kwargs)
    return CLASSES[env_id](**kwargs)


def _episode(env: Any, data: Any, vector: bool, num_envs: int) -> None:
    state_dim = (env.unwrapped_model if vector else env).state_dim
    action_shape = env.action_space.shape
    options = data.draw(reset_options(state_dim, num_envs if vector else None), label="options")
    try:
        obs, info = env.reset(seed=data.draw(st.integers(0, 2**31), label="seed"), options=options)
    except (ValueError, TypeError) as exc:
        assert _names_a_parameter(exc, ["initial_state", "option", "reset_mask"]), exc
        obs, info = env.reset(seed=0)  # a rejected reset changes nothing; a plain one must work
    _assert_finite(obs, np.zeros(1), info)
    for _ in range(data.draw(st.integers(1, 6), label="steps")):
        action, valid = data.draw(actions(action_shape), label="action")
        if not valid:
            with pytest.raises((ValueError, TypeError)) as excinfo:
                env.step(action)
            assert _names_a_parameter(excinfo.value, ["action"]), excinfo.value
            continue
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except ValueError as exc:  # a DISABLED-autoreset vector env refuses to step ended sub-envs
            assert vector and "reset them with options={'reset_mask'" in str(exc), exc
            break
        _assert_finite(obs, reward, info)
        if np.any(terminated | truncated) and not vector:
            env.reset()


def _fuzz(env_id: str, vector: bool, data: Any) -> None:
    kwargs = data.draw(kwargs_for(env_id, vector), label="kwargs")
    num_envs = data.draw(st.integers(1, 3), label="num_envs") if vector else 1
    try:
        env = _construct(env_id, kwargs, vector, num_envs)
    except (ValueError, TypeError) as exc:
        names = list(kwargs) + (list(PERTURBATION_FIELDS) if "perturbation" in kwargs else [])
        assert _names_a_parameter(exc, names), (kwargs, exc)
        return
    try:
        _episode(env, data, vector, num_envs)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", TASK_IDS)
@given(data=st.data())
def test_fuzz_single_env(env_id: str, data: Any) -> None:
    _fuzz(env_id, False, data)


@pytest.mark.parametrize("env_id", sorted(VECTOR_CLASSES))
@given(data=st.data())
def test_fuzz_vector_env(env_id: str, data: Any) -> None:
    _fuzz(env_id, True, data)


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_every_kwarg_of_every_task_is_fuzzed(env_id: str) -> None:
    """The fuzz draws every keyword of the env's signature, the built-in tasks' from hand-written strategies."""
    parameters = [
        name
        for name, p in inspect.signature(CLASSES[env_id]).parameters.items()
        if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)
    ]
    assert sorted(kwarg_table(env_id)) == sorted(parameters)
    if env_id in PLAUSIBLE:  # a kwarg added to a built-in env gets its own strategy here
        assert set(parameters) - {"perturbation", "render_mode"} <= set(PLAUSIBLE[env_id]), env_id
