"""Every bad constructor argument and reset option raises ValueError with a message a user understands.

Each case checks that the message names the env, the parameter and the offending
value (or what is allowed), so the user can fix the call without reading the source.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import fts_gym
from fts_gym.envs.registry import get_task

UNI, OBS, NINT, LIN, SCAL = fts_gym.ENV_IDS[:5]  # the first five tasks (the later ones are their variants)
#: Each env's errors start with its class name.
CLASS = {env_id: get_task(env_id).env_class.__name__ for env_id in fts_gym.ENV_IDS}


def _bad_reference_arity(t):
    return [0.0, 0.0], [0.0, 0.0]


def _bad_reference_shape(t):
    return [0.0, 0.0, 0.0], [0.0, 0.0], [0.0, 0.0]


def _bad_reference_nan(t):
    return [math.nan, 0.0], [0.0, 0.0], [0.0, 0.0]


def _bad_reference_raises(t):
    raise RuntimeError("no trajectory here")


# (env id, kwargs, substrings the message must contain); the env's class name is checked too,
# except for reference errors, which come from the reference layer and name the reference instead.
COMMON_CASES = [
    ({"dt": 0}, ["dt", "got 0"]),
    ({"dt": -0.05}, ["dt", "-0.05"]),
    ({"dt": math.nan}, ["dt", "nan"]),
    ({"dt": math.inf}, ["dt", "inf"]),
    ({"dt": "fast"}, ["dt", "'fast'"]),
    ({"action_scale": 0.0}, ["action_scale", "> 0", "0.0"]),
    ({"action_scale": -5}, ["action_scale", "-5"]),
    ({"action_scale": math.nan}, ["action_scale", "finite", "nan"]),
    ({"action_scale": "big"}, ["action_scale", "'big'"]),
    (
        {"action_scale": [1.0] * 7},
        ["action_scale", "one per action component", "[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]"],
    ),
    ({"goal_tolerance": 0.0}, ["goal_tolerance", "0.0"]),
    ({"goal_tolerance": -1}, ["goal_tolerance", "-1"]),
    ({"render_mode": "video"}, ["render_mode", "'video'", "human", "rgb_array"]),
]

SPECIFIC_CASES = [
    # UnicycleTracking
    (UNI, {"action_scale": [5.0, -1.0]}, ["action_scale", "> 0", "[5.0, -1.0]"]),
    (UNI, {"action_scale": [5.0, math.inf]}, ["action_scale", "finite", "inf"]),
    (UNI, {"start_spread": 0}, ["start_spread", "0"]),
    # ObstacleReaching
    (OBS, {"goal": [5.0, 7.0]}, ["2 * safe_distance", "goal=[5.0, 7.0]", "obstacle=[4.0, 6.0]"]),
    (
        OBS,
        {"goal": [4.0, 9.9]},
        ["2 * safe_distance = 4.0", "goal=[4.0, 9.9]"],
    ),  # 3.9 apart: outside d_c, inside 2 d_c
    (OBS, {"obstacle": [8.0, 18.0]}, ["2 * safe_distance", "obstacle=[8.0, 18.0]"]),
    (OBS, {"safe_distance": 4.0, "goal": [4.0, 13.0]}, ["2 * safe_distance = 8.0", "goal=[4.0, 13.0]"]),
    (OBS, {"safe_distance": 0.5}, ["safe_distance", "0.5", "obstacle_radius", "1.0"]),
    (OBS, {"obstacle_radius": 3.0}, ["safe_distance", "obstacle_radius", "3.0"]),
    (OBS, {"obstacle_radius": -1.0}, ["obstacle_radius", "-1.0"]),
    (OBS, {"obstacle_radius": math.nan}, ["obstacle_radius", "nan"]),
    (OBS, {"safe_distance": 0.0}, ["safe_distance", "0.0"]),
    (OBS, {"goal": [10.0, 20.0, 0.0]}, ["goal", "shape (2,)", "[10.0, 20.0, 0.0]"]),
    (OBS, {"goal": [[10.0, 20.0]]}, ["goal", "shape (2,)", "(1, 2)"]),
    (OBS, {"goal": [10.0, math.nan]}, ["goal", "finite", "nan"]),
    (OBS, {"goal": "north"}, ["goal", "'north'"]),
    (OBS, {"obstacle": [4.0]}, ["obstacle", "shape (2,)", "[4.0]"]),
    (OBS, {"obstacle": [4.0, math.inf]}, ["obstacle", "finite", "inf"]),
    (OBS, {"n": 3, "goal": [10.0, 20.0]}, ["goal", "shape (3,)", "[10.0, 20.0]"]),
    (OBS, {"n": 1}, ["n", ">= 2", "got 1"]),
    (OBS, {"n": 2.5}, ["n", "integer", "2.5"]),
    (OBS, {"n": "3"}, ["n", "integer", "'3'"]),
    (OBS, {"n": True}, ["n", "integer", "True"]),
    (OBS, {"action_scale": [5.0, 5.0, 5.0]}, ["action_scale", "2 entries", "[5.0, 5.0, 5.0]"]),
    (OBS, {"randomize_layout": "yes"}, ["randomize_layout", "True or False", "'yes'"]),
    (OBS, {"start_center": [4.0, 5.0]}, ["start_center", "[4.0, 5.0]", "safe_distance"]),
    (OBS, {"start_center": [0.0]}, ["start_center", "shape (2,)"]),
    (OBS, {"start_radius": -2}, ["start_radius", "-2"]),
    (OBS, {"ray_clearance": -1}, ["ray_clearance", ">= 0", "-1"]),
    # NIntegrator
    (NINT, {"a": [1.0, 2.0, 3.0]}, ["a must have shape (4,)", "[1.0, 2.0, 3.0]"]),
    (NINT, {"n": 3, "a": [-1.0, -2.0, -1.0, 0.5]}, ["a must have shape (3,)", "[-1.0, -2.0, -1.0, 0.5]"]),
    (NINT, {"a": [0.0, math.nan, 0.0, 0.0]}, ["a must be finite", "nan"]),
    (NINT, {"a": "abc"}, ["a must be an array of numbers", "'abc'"]),
    (NINT, {"target": [5.0, 0.0]}, ["target", "shape (4,)", "[5.0, 0.0]"]),
    (NINT, {"target": [5.0, 0.0, math.inf, 0.0]}, ["target", "finite", "inf"]),
    (NINT, {"n": 0}, ["n", ">= 1", "got 0"]),
    (NINT, {"n": 4.0}, ["n", "integer", "4.0"]),
    (NINT, {"action_scale": [20.0, 20.0]}, ["action_scale", "1 entries", "[20.0, 20.0]"]),
    (NINT, {"start_spread": -1.0}, ["start_spread", "-1.0"]),
    # LinearSystem
    (
        LIN,
        {"A": [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]},
        ["A must be a square matrix", "(2, 3)", "[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]"],
    ),
    (LIN, {"A": [1.0, 2.0]}, ["A must be a square matrix", "(2,)"]),
    (LIN, {"A": [[1.0, math.inf], [0.0, 1.0]]}, ["A must be finite", "inf"]),
    (LIN, {"A": "identity"}, ["A must be an array of numbers", "'identity'"]),
    (LIN, {"B": [[1.0, 2.0], [2.0, 4.0]]}, ["B must be full rank", "singular", "[[1.0, 2.0], [2.0, 4.0]]"]),
    (LIN, {"B": [[0.0, 0.0], [0.0, 0.0]]}, ["B must be full rank", "[[0.0, 0.0], [0.0, 0.0]]"]),
    (LIN, {"B": np.eye(3)}, ["B must be square with the shape of A (2, 2)", "(3, 3)"]),
    (LIN, {"B": [[1.0], [1.0]]}, ["B must be square", "(2, 1)"]),
    (LIN, {"A": np.eye(3), "B": np.eye(2)}, ["B must be square with the shape of A (3, 3)", "(2, 2)"]),
    (LIN, {"B": [[1.0, math.nan], [0.0, 1.0]]}, ["B must be finite", "nan"]),
    (LIN, {"random_system_seed": 1, "A": np.eye(2)}, ["random_system_seed", "not both"]),
    (LIN, {"random_system_seed": 1.5}, ["random_system_seed", "integer", "1.5"]),
    (LIN, {"random_system_seed": -1}, ["random_system_seed", "-1"]),
    (LIN, {"random_system_seed": 1, "n": 0}, ["n", ">= 1", "got 0"]),
    (LIN, {"action_scale": [10.0, 10.0, 10.0]}, ["action_scale", "2 entries", "[10.0, 10.0, 10.0]"]),
    # ScalarTracking
    (SCAL, {"b": 0.0}, ["b must be nonzero", "Lemma Sclr FT", "0.0"]),
    (SCAL, {"a": math.nan}, ["a must be finite", "nan"]),
    (SCAL, {"amplitude": "big"}, ["amplitude must be an array of numbers", "'big'"]),
    (SCAL, {"frequency": True}, ["frequency must be a number", "True"]),
    (SCAL, {"offset": [1.0, 2.0]}, ["offset must have shape ()", "[1.0, 2.0]"]),
    (SCAL, {"start_spread": -1.0}, ["start_spread", "-1.0"]),
    (SCAL, {"a": 1e4, "dt": 0.2}, ["exp(a * dt) overflows", "10000.0", "0.2"]),
    (SCAL, {"action_scale": [10.0, 10.0]}, ["action_scale", "1 entries", "[10.0, 10.0]"]),
]

REFERENCE_CASES = [
    ("spiral", ["unknown reference 'spiral'", "circle", "figure_eight", "line", "sinusoid", "callable"]),
    (5, ["reference must be a name", "callable", "got 5"]),
    (_bad_reference_arity, ["must return (r, r_dot, r_ddot)", "shape (2,)", "_bad_reference_arity"]),
    (_bad_reference_shape, ["shape (2,)", "(3,)", "_bad_reference_shape"]),
    (_bad_reference_nan, ["non-finite", "nan", "_bad_reference_nan"]),
    (_bad_reference_raises, ["failed at t=0", "no trajectory here", "_bad_reference_raises"]),
]


def _raises_with(env_id: str, kwargs: dict, parts: list[str], name_env: bool = True) -> None:
    with warnings.catch_warnings():
        # gym.make itself warns about an unknown render_mode before the env rejects it.
        warnings.filterwarnings("ignore", message=".*render_mode.*")
        with pytest.raises(ValueError) as excinfo:
            gym.make(env_id, **kwargs)
    message = str(excinfo.value)
    if name_env:
        assert message.startswith(CLASS[env_id] + ":"), message
    for part in parts:
        assert part in message, f"{part!r} not in {message!r}"


@pytest.mark.parametrize("kwargs, parts", COMMON_CASES, ids=lambda v: repr(v)[:40])
def test_bad_common_kwargs(env_id: str, kwargs: dict, parts: list[str]) -> None:
    _raises_with(env_id, kwargs, parts)


@pytest.mark.parametrize("env_id, kwargs, parts", SPECIFIC_CASES, ids=lambda v: repr(v)[:50])
def test_bad_env_specific_kwargs(env_id: str, kwargs: dict, parts: list[str]) -> None:
    _raises_with(env_id, kwargs, parts)


def _case_id(value: object) -> str:
    """A test id that is the same in every process (pytest-xdist compares them): a function by its name."""
    return getattr(value, "__name__", None) or repr(value)[:40]


@pytest.mark.parametrize("reference, parts", REFERENCE_CASES, ids=_case_id)
def test_bad_reference(reference, parts: list[str]) -> None:
    _raises_with(UNI, {"reference": reference}, parts, name_env=False)


def test_valid_edge_values_are_accepted() -> None:
    """The checks are not stricter than documented."""
    gym.make(OBS, safe_distance=1.0)  # d_c == obstacle radius: no margin, but allowed
    gym.make(OBS, goal=[4.0, 14.1])  # 8.1 apart > 2 d_c = 4
    gym.make(OBS, ray_clearance=0.0)
    gym.make(NINT, n=1)
    gym.make(LIN, A=np.zeros((1, 1)), B=[[2.0]])
    gym.make(LIN, B=[[0.0, 1.0], [1.0, 0.0]])  # full rank with zero diagonal
    gym.make(UNI, action_scale=np.array([1.0, 2.0], dtype=np.float32))
    gym.make(UNI, reference=lambda t: ((t, 0.0), (1.0, 0.0), (0.0, 0.0)))  # tuples are arrays enough


# ---------------------------------------------------------------------- reset options
def _bad_states(env_id: str, state_dim: int) -> list[tuple[object, list[str]]]:
    too_short = [] if state_dim == 1 else [([1.0], ["initial_state", f"shape ({state_dim},)", "[1.0]"])]
    return too_short + [
        ([1.0] * (state_dim + 1), ["initial_state", f"shape ({state_dim},)", str([1.0] * (state_dim + 1))]),
        (np.zeros((state_dim, 2)), ["initial_state", f"shape ({state_dim},)"]),
        ([math.nan] + [0.0] * (state_dim - 1), ["initial_state", "finite", "nan"]),
        ([0.0] * (state_dim - 1) + [math.inf], ["initial_state", "finite", "inf"]),
        ("origin", ["initial_state", f"{state_dim} numbers", "'origin'"]),
        ({"x": 1.0}, ["initial_state", f"{state_dim} numbers"]),
    ]


def test_bad_initial_states(env_id: str, make_env) -> None:
    env = make_env(env_id)
    state_dim = env.unwrapped.state_dim
    for state, parts in _bad_states(env_id, state_dim):
        with pytest.raises(ValueError) as excinfo:
            env.reset(seed=0, options={"initial_state": state})
        message = str(excinfo.value)
        assert message.startswith(CLASS[env_id] + ":"), message
        for part in parts:
            assert part in message, f"{part!r} not in {message!r}"
    # The env is still usable after a rejected reset.
    obs, info = env.reset(seed=0)
    assert np.all(np.isfinite(obs))


def test_unicycle_initial_state_names_its_components(make_env) -> None:
    with pytest.raises(ValueError, match=r"shape \(3,\) \(x, y, theta\)"):
        make_env(UNI).reset(options={"initial_state": [0.0, 0.0]})


@pytest.mark.parametrize(
    "state, distance",
    [([4.5, 6.0], "0.500"), ([4.0, 6.0], "0.000"), ([4.0, 5.0], "1.000")],  # centre, inside, on the boundary
)
def test_initial_state_inside_the_obstacle(make_env, state: list[float], distance: str) -> None:
    env = make_env(OBS)
    with pytest.raises(ValueError) as excinfo:
        env.reset(options={"initial_state": state})
    message = str(excinfo.value)
    for part in [
        "ObstacleReachingEnv",
        "initial_state",
        str(state),
        "inside the obstacle",
        distance,
        "obstacle_radius 1.0",
    ]:
        assert part in message, f"{part!r} not in {message!r}"


def test_initial_state_inside_a_moved_obstacle(make_env) -> None:
    env = make_env(
        OBS,
        n=3,
        obstacle=[1.0, 1.0, 1.0],
        obstacle_radius=0.5,
        safe_distance=0.6,
        start_center=[-3.0, 0.0, 0.0],
    )
    with pytest.raises(ValueError, match=r"inside the obstacle"):
        env.reset(options={"initial_state": [1.0, 1.2, 0.9]})
    _, info = env.reset(
        options={"initial_state": [1.0, 1.0, 1.55]}
    )  # between radius and safe distance: allowed
    assert info["cost"] == 1.0


@pytest.mark.parametrize(
    "options, parts",
    [
        ({"init_state": [0.0, 0.0]}, ["unknown reset option", "'init_state'", "'initial_state'"]),
        ({"initial_state": [0.0, 0.0], "seed": 3}, ["unknown reset option", "'seed'"]),
        ([1.0, 2.0], ["reset options must be a dict", "[1.0, 2.0]"]),
        ("initial_state", ["reset options must be a dict", "'initial_state'"]),
    ],
)
def test_bad_reset_options(env_id: str, make_env, options: object, parts: list[str]) -> None:
    env = make_env(env_id)
    with pytest.raises(ValueError) as excinfo:
        env.reset(seed=0, options=options)
    message = str(excinfo.value)
    assert message.startswith(CLASS[env_id] + ":"), message
    for part in parts:
        assert part in message, f"{part!r} not in {message!r}"


def test_empty_options_are_fine(env_id: str, make_env) -> None:
    env = make_env(env_id)
    a = env.reset(seed=5, options={})[1]["state"]
    b = env.reset(seed=5, options=None)[1]["state"]
    np.testing.assert_array_equal(a, b)


def test_linear_system_n_must_match_the_plant() -> None:
    """n sizes only a random plant; with the default or a given A it must agree (it used to be ignored)."""
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"n=3 does not match the plant \(2 states\)"):
        gym.make("fts_gym/LinearSystem-v0", n=3)
    with pytest.raises(ValueError, match=r"n=2 does not match the plant \(3 states\)"):
        gym.make("fts_gym/LinearSystem-v0", A=np.eye(3), B=np.eye(3), n=2)
    assert gym.make("fts_gym/LinearSystem-v0", random_system_seed=4, n=3).unwrapped.A.shape == (3, 3)
