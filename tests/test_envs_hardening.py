"""Reproducers of hardening faults (envs and systems): each failed (or hung) before its fix.

Hangs are run in a subprocess with a deadline, so a regression fails the test
instead of stalling the suite.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tracemalloc
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import fts_gym
from fts_gym.envs import (
    LinearSystemEnv,
    LinearSystemVectorEnv,
    NIntegratorEnv,
    ObstacleReachingEnv,
    ObstacleReachingVectorEnv,
    UnicycleTrackingEnv,
    obstacle_reaching,
)
from fts_gym.envs.unicycle_tracking import REFERENCE_TABLE_STEPS

UNI = "fts_gym/UnicycleTracking-v0"
OBS = "fts_gym/ObstacleReaching-v0"
NINT = "fts_gym/NIntegrator-v0"
LIN = "fts_gym/LinearSystem-v0"
ALL = [UNI, OBS, NINT, LIN]
PACKAGE_ROOT = str(Path(fts_gym.__file__).resolve().parents[1])

# ---------------------------------------------------------------------- 11.1: resets that hung
HANGING = [
    ({"ray_clearance": 3.5}, "ray_clearance"),
    ({"randomize_layout": True, "start_radius": 30.0}, "start_radius"),
    ({"start_center": [2.2, 1.8], "start_radius": 0.1}, "ray_clearance"),
    ({"ray_clearance": 1e308}, "ray_clearance"),
]

_PROBE = """
import json, sys, gymnasium as gym, fts_gym
kwargs, vector = json.loads(sys.argv[1]), sys.argv[2] == "vector"
try:
    if vector:
        env = gym.make_vec("fts_gym/ObstacleReaching-v0", num_envs=4, vectorization_mode="vector_entry_point", **kwargs)
    else:
        env = gym.make("fts_gym/ObstacleReaching-v0", **kwargs)
    env.reset(seed=0)
    print(json.dumps({"outcome": "reset"}))
except ValueError as exc:
    print(json.dumps({"outcome": "ValueError", "message": str(exc)}))
"""


@pytest.mark.parametrize("front_end", ["single", "vector"])
@pytest.mark.parametrize("kwargs, parameter", HANGING, ids=lambda v: repr(v)[:40])
def test_impossible_start_regions_fail_at_construction(kwargs: dict, parameter: str, front_end: str) -> None:
    env = dict(os.environ, PYTHONPATH=PACKAGE_ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, json.dumps(kwargs), front_end],
            capture_output=True,
            text=True,
            timeout=60,
            env=env,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"ObstacleReaching({kwargs}) reset still hangs (no answer within 60 s)")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["outcome"] == "ValueError", result
    assert result["message"].startswith("ObstacleReachingEnv:") and parameter in result["message"], result


def test_a_start_loop_that_runs_out_of_draws_names_the_parameters(monkeypatch: pytest.MonkeyPatch) -> None:
    """The bound itself: with one draw allowed, a rejected first draw is an error, not a loop."""
    env = ObstacleReachingEnv(start_radius=4.0)  # a quarter of this ball is rejected
    monkeypatch.setattr(obstacle_reaching, "MAX_DRAWS", 1)
    with pytest.raises(ValueError, match="no start accepted in 1 draws") as excinfo:
        for seed in range(200):
            env.reset(seed=seed)
    for name in ("start_center", "start_radius", "safe_distance", "ray_clearance"):
        assert name in str(excinfo.value)


def test_a_layout_loop_that_runs_out_of_draws_names_the_parameters(monkeypatch: pytest.MonkeyPatch) -> None:
    env = ObstacleReachingEnv(randomize_layout=True, start_radius=8.0)  # most layouts are too close
    monkeypatch.setattr(obstacle_reaching, "MAX_DRAWS", 1)
    with pytest.raises(ValueError, match="randomize_layout=True drew 1 layouts") as excinfo:
        for seed in range(200):
            env.reset(seed=seed)
    assert "start_radius" in str(excinfo.value) and "safe_distance" in str(excinfo.value)


def test_the_start_region_check_keeps_possible_regions() -> None:
    """Narrow but possible regions still construct and reset (the check is not stricter than the sampler)."""
    for kwargs in (
        {"ray_clearance": 3.0},  # the ball's centre is 1.31 from the ray: a thin crescent remains
        {"start_center": [2.2, 1.8], "start_radius": 0.6},  # on the ray, but wider than the clearance
        {"randomize_layout": True, "start_radius": 10.0},
        {"n": 3, "ray_clearance": 1.0},
    ):
        env = ObstacleReachingEnv(**kwargs)
        env.reset(seed=0)
        assert env.distance_to_saddle_ray(env.state) >= env.ray_clearance


# ---------------------------------------------------------------------- 11.2: late NameError, exec
@pytest.mark.parametrize(
    "make, parameter",
    [
        (lambda: LinearSystemEnv(A=[[1e5, 0.0], [0.0, 1e5]], B=[[1.0, 0.0], [0.0, 1.0]]), "A and dt=0.05"),
        (lambda: LinearSystemEnv(dt=1e308), "dt"),
        (lambda: NIntegratorEnv(dt=1e308), "dt"),
        (lambda: NIntegratorEnv(dt=1e20), "A and dt=1e+20"),  # bounded, but e^(A dt) has dt^3/6 ~ 1.7e59
    ],
)
def test_a_step_that_cannot_be_finite_fails_at_construction(make, parameter: str) -> None:
    with pytest.raises(ValueError) as excinfo:
        make()
    assert parameter in str(excinfo.value)


def test_no_exec_or_eval_in_the_package() -> None:
    for path in Path(PACKAGE_ROOT, "fts_gym").rglob("*.py"):
        text = path.read_text()
        assert "exec(" not in text and "eval(compile" not in text, path


def test_linear_step_survives_pickling() -> None:
    import pickle

    env = LinearSystemEnv(random_system_seed=3, n=5)
    clone = pickle.loads(pickle.dumps(env))
    x = np.random.default_rng(0).normal(size=5).tolist()
    assert clone._zoh.step(x, [0.1] * 5) == env._zoh.step(x, [0.1] * 5)


# ---------------------------------------------------------------------- 11.8: NaN from finite input
@pytest.mark.parametrize(
    "env_id, kwargs, parameter",
    [
        (OBS, {"goal": [1e300, 1e300]}, "goal"),
        (UNI, {"start_spread": 1e300}, "start_spread"),
        (NINT, {"start_spread": 1e300}, "start_spread"),
        (LIN, {"start_spread": 1e300}, "start_spread"),
        (OBS, {"action_scale": 1e308}, "action_scale"),
        (UNI, {"action_scale": [1.0, 1e308]}, "action_scale"),
        (UNI, {"reference": "circle", "dt": 1e308}, "dt"),
        (NINT, {"target": [1e200, 0.0, 0.0, 0.0]}, "target"),
    ],
)
def test_huge_parameters_are_refused(env_id: str, kwargs: dict, parameter: str) -> None:
    with pytest.raises(ValueError) as excinfo:
        gym.make(env_id, **kwargs)
    assert parameter in str(excinfo.value) and "at most" in str(excinfo.value)


def test_a_huge_initial_state_is_refused() -> None:
    env = gym.make(OBS)
    with pytest.raises(ValueError, match="initial_state entries must be at most"):
        env.reset(seed=0, options={"initial_state": [2e154, 0.0]})


def _run_open_loop(env: gym.Env, steps: int) -> tuple[int, dict]:
    env.reset(seed=0, options={"initial_state": [1.0, 1.0]})
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for k in range(1, steps + 1):
        obs, reward, terminated, truncated, info = env.step(zero)
        assert np.all(np.isfinite(obs)) and math.isfinite(reward), (k, obs, reward)
        assert all(np.all(np.isfinite(info[key])) for key in ("error_norm", "cost", "state", "t"))
        if truncated:
            return k, info
    return -1, {}


def test_an_unstable_open_loop_is_truncated_before_values_overflow() -> None:
    """The default saddle without a time limit gave a NaN reward at step 7084; now it ends, flagged."""
    k, info = _run_open_loop(LinearSystemEnv(), 8000)
    assert 0 < k < 7084 and info.get("diverged") is True
    assert info["error_norm"] > fts_gym.core.validation.DIVERGENCE_LIMIT


def test_the_vector_env_truncates_a_diverging_sub_env() -> None:
    venv = LinearSystemVectorEnv(num_envs=3)
    venv.reset(seed=0, options={"initial_state": [[1.0, 1.0], [0.0, 0.0], [1.0, 1.0]]})
    for _ in range(8000):
        obs, reward, terminated, truncated, info = venv.step(np.zeros((3, 2)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        if truncated.any():
            break
    assert truncated.tolist() == [True, False, True]
    assert info["diverged"].tolist() == [True, False, True]


# ---------------------------------------------------------------------- 11.10: reference table
def test_unicycle_memory_stays_bounded_without_a_time_limit() -> None:
    env = UnicycleTrackingEnv(reference="line")
    env.reset(seed=0)
    action = np.array([0.3, 0.1], dtype=np.float32)
    for _ in range(1000):
        env.step(action)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for _ in range(40_000):
        obs, *_ = env.step(action)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert grown < 3_000_000, grown  # a tuple per step, doubling, grew about 10 MB here
    assert len(env._reference_table) == REFERENCE_TABLE_STEPS
    # Past the table the reference is evaluated directly, with the bits the table would hold.
    k = env._step_index
    r, r_dot, r_ddot = env.reference(k * env.dt)
    np.testing.assert_array_equal(obs[4:], np.concatenate([r_dot, r_ddot]))
    np.testing.assert_array_equal(obs[:2], np.array(env._state[:2]) - r)


def _defined_up_to_ten_seconds(t: float):
    if t > 10.0:
        raise RuntimeError(f"no reference after 10 s (t={t})")
    return (t, math.cos(t)), (1.0, -math.sin(t)), (0.0, -math.cos(t))


@pytest.mark.parametrize("vector", [False, True])
def test_a_callable_reference_is_evaluated_only_where_episodes_go(vector: bool) -> None:
    """A 10 s episode (200 steps of 0.05 s) needs the reference on [0, 10] only."""
    if vector:
        env = gym.make_vec(
            UNI, num_envs=3, vectorization_mode="vector_entry_point", reference=_defined_up_to_ten_seconds
        )
        actions = np.zeros((3, 2), dtype=np.float32)
    else:
        env = gym.make(UNI, reference=_defined_up_to_ten_seconds)
        actions = np.zeros(2, dtype=np.float32)
    env.reset(seed=0)
    for _ in range(200):
        *_, truncated, _ = env.step(actions)
    assert np.all(truncated)


def test_the_tabulated_reference_equals_a_direct_evaluation() -> None:
    env = UnicycleTrackingEnv(reference="figure_eight")
    table = env._reference_table
    ks = np.array([0, 5, 300, 299, 1000])
    columns = table.gather(ks)
    for j, k in enumerate(ks.tolist()):
        direct = env.reference.components(k * env.dt, fts_gym.systems.SCALAR)
        assert list(table.at(k)) == list(direct) == [float(c[j]) for c in columns]


# ---------------------------------------------------------------------- 11.11: smaller ones
@pytest.mark.parametrize(
    "env_id, kwargs, parameter",
    [
        (UNI, {"dt": "0.05"}, "dt"),
        (OBS, {"goal_tolerance": True}, "goal_tolerance"),
        (NINT, {"start_spread": "2"}, "start_spread"),
        (OBS, {"goal": ["10", 20.0]}, "goal"),
        (OBS, {"obstacle": [True, 6.0]}, "obstacle"),
        (LIN, {"A": [[0.0, 1.0], [2.0, 1j]]}, "A"),
        (UNI, {"action_scale": "5"}, "action_scale"),
        (NINT, {"a": [False, 0.0, 0.0, 0.0]}, "a"),
        (OBS, {"ray_clearance": True}, "ray_clearance"),
    ],
)
def test_strings_bools_and_complex_are_not_numbers(env_id: str, kwargs: dict, parameter: str) -> None:
    with pytest.raises(ValueError) as excinfo:
        gym.make(env_id, **kwargs)
    assert f"{parameter} must" in str(excinfo.value), str(excinfo.value)


@pytest.mark.parametrize(
    "action", [np.zeros((1, 2)), np.zeros((2, 1)), [[0.0, 0.0]], np.zeros(2, complex), [True, False]]
)
def test_actions_must_have_the_action_shape_and_be_real(action) -> None:
    env = gym.make(OBS).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must"):
        env.step(action)


def test_vector_actions_must_be_real() -> None:
    venv = ObstacleReachingVectorEnv(num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="actions must be real numbers"):
        venv.step(np.zeros((2, 2), dtype=complex) + 0.5j)
    with pytest.raises(ValueError, match="actions must have shape"):
        venv.step(np.zeros(4))


def test_distance_to_saddle_ray_refuses_the_wrong_length() -> None:
    env = ObstacleReachingEnv()
    for bad in ([1.0, 2.0, 3.0], [1.0], [[1.0, 2.0]]):
        with pytest.raises(ValueError, match=r"x must have shape \(2,\)"):
            env.distance_to_saddle_ray(bad)
    assert env.distance_to_saddle_ray([4.0, 6.0]) == 0.0


def test_sb3_get_attr_gives_each_index_its_own_layout() -> None:
    pytest.importorskip("stable_baselines3")
    from fts_gym.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(OBS, n_envs=3, seed=0, randomize_layout=True)
    venv.reset()
    goals = venv.get_attr("goal")
    assert [g.shape for g in goals] == [(2,)] * 3
    np.testing.assert_array_equal(np.array(goals), venv.vector_env.goal)
    np.testing.assert_array_equal(venv.get_attr("goal", [2])[0], venv.vector_env.goal[2])
    assert venv.get_attr("dt") == [0.05] * 3


# ---------------------------------------------------------------------- 11.12: observation layout
@pytest.mark.parametrize("env_id", ALL)
def test_vector_observations_are_fortran_order_as_documented(env_id: str) -> None:
    venv = gym.make_vec(env_id, num_envs=5, vectorization_mode="vector_entry_point")
    assert "Fortran order" in type(venv).__mro__[1].__doc__
    obs, _ = venv.reset(seed=0)
    assert obs.flags.f_contiguous
    obs, *_ = venv.step(np.zeros(venv.action_space.shape, dtype=np.float32))
    assert obs.flags.f_contiguous
    obs, _ = venv.reset(seed=1, options={"reset_mask": np.array([True, False, True, False, True])})
    assert obs.flags.f_contiguous


@pytest.mark.parametrize("seed", [True, "3", -1, [0, 1], [0, 1, "2"], [0, False, 1], 1.5])
def test_vector_seeds_are_checked(seed) -> None:
    venv = ObstacleReachingVectorEnv(num_envs=3)
    with pytest.raises(ValueError, match="seed must be an int >= 0 or a list of 3 ints"):
        venv.reset(seed=seed)


@pytest.mark.parametrize("initial_state", [["1.0", "2.0"], [True, 0.0], [1 + 0j, 0.0]])
def test_initial_states_must_be_real_numbers(initial_state) -> None:
    with pytest.raises(ValueError, match="initial_state must"):
        ObstacleReachingEnv().reset(seed=0, options={"initial_state": initial_state})
    with pytest.raises(ValueError, match="initial_state must"):
        ObstacleReachingVectorEnv(num_envs=2).reset(seed=0, options={"initial_state": initial_state})
