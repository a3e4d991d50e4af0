"""The harder tasks: the NIntegrator levels and the saturated LinearSystem and ScalarTracking variants.

Their env contract, vector env, experts and brackets are covered by the tests parametrized over
``fts_gym.ENV_IDS``; here: the levels' defaults, the shell of starts, the exact scalar bracket
against a closed form and against admissible inputs, and the claim the tasks are made for, a
minimum time of at least 40 control steps on each of the protocol's 100 starts.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import fts_gym
from fts_gym.envs.linear import LinearSystemSaturatedEnv, NIntegrator2Env, NIntegrator3Env, NIntegrator6Env
from fts_gym.envs.registry import get_task, task_of
from fts_gym.envs.scalar_tracking import ScalarTrackingEnv, ScalarTrackingSaturatedEnv
from fts_gym.evaluation.protocol import initial_states
from fts_gym.optimal import minimum_time, minimum_times, replay
from fts_gym.optimal.scalar import scalar_bracket

NEW_IDS = (
    "fts_gym/NIntegrator2-v0",
    "fts_gym/NIntegrator3-v0",
    "fts_gym/NIntegrator6-v0",
    "fts_gym/LinearSystemSaturated-v0",
    "fts_gym/ScalarTrackingSaturated-v0",
)
MIN_STEPS = 40


def test_new_tasks_are_registered_with_their_own_records() -> None:
    assert set(NEW_IDS) <= set(fts_gym.ENV_IDS)
    for env_id in NEW_IDS:
        env = gym.make(env_id)
        assert task_of(env.unwrapped).id == env_id  # the subclass is its own task, not its parent's
        assert get_task(env_id).minimum_time is not None
        env.close()
    assert task_of(ScalarTrackingEnv()).id == "fts_gym/ScalarTracking-v0"
    assert get_task("fts_gym/ScalarTracking-v0").minimum_time is None  # the old task is unchanged


@pytest.mark.parametrize(
    ("cls", "n", "scale"), [(NIntegrator2Env, 2, 2.5), (NIntegrator3Env, 3, 10.0), (NIntegrator6Env, 6, 20.0)]
)
def test_levels_fix_the_chain_and_default_bound(cls: type, n: int, scale: float) -> None:
    env = cls()
    assert env.state_dim == n and env.action_scale.tolist() == [scale]
    assert env.target.tolist() == [5.0] + [0.0] * (n - 1)
    assert cls(action_scale=1.0).action_scale.tolist() == [1.0]


@pytest.mark.parametrize("cls", [LinearSystemSaturatedEnv, ScalarTrackingSaturatedEnv])
def test_shell_starts_lie_between_the_radii(cls: type) -> None:
    env = cls(start_radius=(0.5, 0.75))
    offset = env.reference(0.0)[0] if isinstance(env, ScalarTrackingEnv) else 0.0
    radii = []
    for seed in range(200):
        env.reset(seed=seed)
        radii.append(float(np.linalg.norm(np.asarray(env.state) - offset)))
    assert 0.5 <= min(radii) < 0.52 and 0.73 < max(radii) <= 0.75
    if isinstance(env, ScalarTrackingEnv):  # both signs
        signs = set()
        for seed in range(20):
            env.reset(seed=seed)
            signs.add(bool(env.state[0] > offset))
        assert signs == {True, False}


@pytest.mark.parametrize("bad", [(1.0, 0.5), (-0.1, 1.0), (0.0, 0.0), (1.0,), "wide", (1.0, math.inf)])
@pytest.mark.parametrize("cls", [LinearSystemSaturatedEnv, ScalarTrackingSaturatedEnv])
def test_bad_shell_is_refused_naming_it(cls: type, bad: object) -> None:
    with pytest.raises(ValueError, match="start_radius"):
        cls(start_radius=bad)


# ---------------------------------------------------------------------- the scalar bracket
@pytest.mark.parametrize("e0", [0.3, -0.3, 1.234, -2.0])
def test_scalar_bracket_of_an_integrator_at_a_set_point_is_distance_over_speed(e0: float) -> None:
    # x' = u, |u| <= U, constant x_d: the tolerance is first reached after ceil((|e0| - eps) / (U dt)) steps
    env = ScalarTrackingEnv(a=0.0, frequency=0.0, offset=0.7, action_scale=2.0, dt=0.05)
    result = scalar_bracket(env, np.array([0.7 + e0]), 200)
    expected = math.ceil((abs(e0) - env.goal_tolerance) / (2.0 * 0.05))
    assert result.lower_steps == result.upper_steps == expected


def test_scalar_bracket_is_achieved_and_not_beaten_by_admissible_inputs() -> None:
    env = ScalarTrackingSaturatedEnv()
    rng = np.random.default_rng(0)
    for x0 in (1.5, -1.3, 1.95):
        result = minimum_time(env, [x0])
        assert result.lower == result.upper and result.lower_steps >= MIN_STEPS
        run = replay(env, np.array([x0]), result.actions)
        assert run.settling_index(env.goal_tolerance) == result.upper_steps
        assert np.all(np.abs(result.actions) <= 1.0)
        # bang-bang toward the reference, then random switching: never settled before the bound
        for _ in range(20):
            actions = np.clip(result.actions + rng.normal(0.0, 0.3, result.actions.shape), -1.0, 1.0)
            settled = replay(env, np.array([x0]), actions).settling_index(env.goal_tolerance)
            assert settled is None or settled >= result.lower_steps


def test_scalar_bracket_reports_a_start_it_cannot_recover() -> None:
    result = minimum_time(ScalarTrackingSaturatedEnv(), [4.0])  # x' = x + u, |u| <= 2.5: lost
    assert math.isinf(result.upper)


# ---------------------------------------------------------------------- the 40-step claim
def _lower_steps(env_id: str, count: int) -> list[int]:
    return [r.lower_steps for r in minimum_times(env_id, initial_states(env_id, count))]


@pytest.mark.parametrize("env_id", [e for e in NEW_IDS if "NIntegrator6" not in e])
def test_minimum_time_is_at_least_40_steps_on_every_protocol_start(env_id: str) -> None:
    assert min(_lower_steps(env_id, 100)) >= MIN_STEPS


def test_minimum_time_of_the_longest_chain_on_its_first_protocol_starts() -> None:
    assert min(_lower_steps("fts_gym/NIntegrator6-v0", 3)) >= MIN_STEPS  # all 100: the slow test below


@pytest.mark.slow
def test_minimum_time_of_the_longest_chain_on_every_protocol_start() -> None:
    assert min(_lower_steps("fts_gym/NIntegrator6-v0", 100)) >= MIN_STEPS
