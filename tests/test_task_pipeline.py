"""A task defined here, outside the package, registered at run time, runs the whole pipeline.

The task is the 1-D integrator ``x' = u`` with the input bounded by ``U``, driven to 0 by the
saturated finite-time law ``u = -k sig(x)^alpha`` (Theorem ``FTS Bhat``: the unclipped loop reaches
0 at ``|x_0|^(1-alpha) / (k (1-alpha))``). Its minimum time is known in closed form: full input
towards the goal, ``ceil((|x_0| - tol) / (U dt))`` periods. Nothing in the package is edited: the
env, its vector env, the expert, the bracket and the hyperparameter file are all in this file
(or written by it), and the record goes through the public ``register_task``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml

import fts_gym
from fts_gym.cli import main
from fts_gym.controllers.base import Expert
from fts_gym.envs.base import FiniteTimeEnv
from fts_gym.envs.registry import ExpertLaw, TaskRecord, get_task, register_task, unregister_task
from fts_gym.envs.vector import FiniteTimeVectorEnv
from fts_gym.evaluation import evaluate
from fts_gym.evaluation.settling import exact_settling_times
from fts_gym.optimal import minimum_time
from fts_gym.optimal.common import MinimumTime
from fts_gym.systems import norm

TASK_ID = "pipeline_test/Integrator-v0"


class IntegratorEnv(FiniteTimeEnv):
    """``x' = u``, ``|u| <= action_scale``, goal 0; observation ``(x,)``; start ``U(-2, 2)``."""

    state_dim = 1
    action_dim = 1
    obs_dim = 1
    state_doc = "x"

    def __init__(
        self,
        dt: float = 0.05,
        action_scale: float | Sequence[float] = 1.0,
        goal_tolerance: float = 0.05,
        render_mode: str | None = None,
    ) -> None:
        super().__init__(dt, action_scale, goal_tolerance, render_mode)

    def _advance(self, state: list[Any], k: Any, u: list[Any], ops: Any) -> list[Any]:
        return [state[0] + self._dt * u[0]]  # exact: the input is held over the period

    def _measure(self, state: list[Any], k: Any, ops: Any) -> tuple[list[Any], Any, Any, Any]:
        return [state[0]], norm([state[0]], ops), None, None

    def _sample_initial_states(self, streams: Any) -> np.ndarray:
        return 4.0 * streams.uniform(1) - 2.0


class IntegratorVectorEnv(FiniteTimeVectorEnv):
    """The native vector env of :class:`IntegratorEnv`."""

    env_class = IntegratorEnv


class SaturatedFiniteTimeExpert(Expert):
    """``u = -k sig(x)^alpha`` (clipped to the input box by ``predict``)."""

    def __init__(self, action_scale: np.ndarray, k: float = 2.0, alpha: float = 0.5) -> None:
        self.obs_dim, self.action_scale, self.k, self.alpha = 1, action_scale, float(k), float(alpha)

    def _physical_action(self, obs: np.ndarray) -> np.ndarray:
        x = obs[:, 0]
        return (-self.k * np.sign(x) * np.abs(x) ** self.alpha)[:, None]

    def exact_settling_time(self, observation: Any, **context: Any) -> float:
        x0 = abs(float(np.asarray(observation, dtype=np.float64).reshape(-1)[0]))
        return x0 ** (1.0 - self.alpha) / (self.k * (1.0 - self.alpha))

    def settling_time_bound(self, observation: Any) -> float | None | np.ndarray:
        obs, single = self._as_batch(observation)
        bound = np.abs(obs[:, 0]) ** (1.0 - self.alpha) / (self.k * (1.0 - self.alpha))
        return float(bound[0]) if single else bound


def _expert(env: Any, gains: dict[str, Any], overrides: Mapping[str, Any]) -> SaturatedFiniteTimeExpert:
    return SaturatedFiniteTimeExpert(np.array(env.action_scale, dtype=np.float64), **gains)


def _minimum_time(env: Any, x0: np.ndarray, horizon_steps: int, **_: Any) -> MinimumTime:
    """Full input towards 0; the last move lands inside the tolerance; then hold 0."""
    reach, tol = float(env.action_scale[0]) * env.dt, env.goal_tolerance
    distance = abs(float(x0[0]))
    steps = 0 if distance <= tol else math.ceil((distance - tol) / reach)
    actions = np.zeros((max(horizon_steps, steps), 1))
    remaining = distance
    for i in range(steps):
        move = min(remaining, reach)
        actions[i, 0] = -math.copysign(move / reach, x0[0])
        remaining -= move
    return MinimumTime(steps * env.dt, steps * env.dt, actions, env.dt, "closed form")


@pytest.fixture(scope="module")
def task(tmp_path_factory: pytest.TempPathFactory) -> TaskRecord:
    hyperparams = tmp_path_factory.mktemp("hp") / "Integrator-v0.yml"
    ppo = {
        "n_envs": 2,
        "n_timesteps": 256,
        "policy": "MlpPolicy",
        "n_steps": 64,
        "batch_size": 64,
        "n_epochs": 1,
    }
    hyperparams.write_text(yaml.safe_dump({"ppo": ppo}))
    record = register_task(
        TaskRecord(
            id=TASK_ID,
            env_class=IntegratorEnv,
            vector_env_class=IntegratorVectorEnv,
            max_episode_steps=100,
            experts={"finite_time": ExpertLaw(_expert, {"k": 2.0, "alpha": 0.5})},
            minimum_time=_minimum_time,
            exact_bracket=True,
            hyperparams=hyperparams,
            description="1-D integrator with a saturated finite-time law",
        )
    )
    yield record
    unregister_task(TASK_ID)


def test_the_registry_knows_the_task(task: TaskRecord) -> None:
    assert get_task(TASK_ID) is task and get_task("Integrator-v0") is task
    assert TASK_ID in fts_gym.task_ids() and TASK_ID not in fts_gym.ENV_IDS
    with pytest.raises(ValueError, match="already registered"):
        register_task(task.replace(max_episode_steps=50))


def test_gym_make_and_the_env_checkers(task: TaskRecord) -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(TASK_ID)
    assert env.spec is not None and env.spec.max_episode_steps == 100
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(IntegratorEnv(), warn=True)
    env.close()


def test_the_vector_env_equals_a_sync_vector_env_bit_for_bit(task: TaskRecord) -> None:
    native = gym.make_vec(TASK_ID, num_envs=3, vectorization_mode="vector_entry_point")
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(TASK_ID) for _ in range(3)])
    obs_n, _ = native.reset(seed=7)
    obs_s, _ = sync.reset(seed=7)
    assert np.array_equal(obs_n, obs_s)
    rng = np.random.default_rng(0)
    for _ in range(20):
        action = rng.uniform(-1, 1, (3, 1)).astype(np.float32)
        out_n, out_s = native.step(action), sync.step(action)
        for a, b in zip(out_n[:4], out_s[:4]):
            assert np.array_equal(a, b)
    native.close()
    sync.close()


def test_the_expert_settles_its_exact_time_within_its_bound_and_no_policy_beats_the_bracket(
    task: TaskRecord,
) -> None:
    expert = fts_gym.make_expert(TASK_ID)
    assert isinstance(expert, SaturatedFiniteTimeExpert)
    episodes = evaluate(expert, TASK_ID, 10, seed=0)
    assert all(e.success for e in episodes)
    env = gym.make(TASK_ID).unwrapped
    observations, starts = [], []
    for i in range(10):
        obs, _ = env.reset(seed=i)
        observations.append(obs)
        starts.append(env.state)
    exact, bound = exact_settling_times(expert, observations)
    np.testing.assert_allclose(exact, bound)
    for episode, x0 in zip(episodes, starts):
        bracket = minimum_time(env, x0)
        assert bracket.exact and bracket.lower <= episode.time_to_goal


def test_the_baseline_command_writes_the_expert_and_oracle_rows(task: TaskRecord, tmp_path: Path) -> None:
    out = tmp_path / "baseline"
    assert main(["baseline", "--env", TASK_ID, "--episodes", "5", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_episodes"] == 5
    oracle = json.loads((out / "oracle" / "summary.json").read_text())
    assert oracle["ratio_to_limit"]["median"] == pytest.approx(1.0)
    assert (out / "limits.csv").is_file()


def test_a_short_training_run_from_the_records_hyperparameters(task: TaskRecord, tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    runs = tmp_path / "runs"
    args = ["train", "--env", TASK_ID, "--timesteps", "128", "--out", str(runs), "--no-progress"]
    assert main(args) == 0
    assert any(runs.rglob("model.zip"))
