"""The comparison's jobs run in lock step on the vector env and give the single env's episodes bit for bit."""

from __future__ import annotations

import pytest

import fts_gym
from fts_gym.benchmark.references import reference_expert
from fts_gym.evaluation import evaluate
from fts_gym.evaluation.environments import make_env
from fts_gym.policies import PretrainedPolicy, policies_dir
from fts_gym.tasks.experts import make_expert
from fts_gym.training.compare_jobs import expert_job, reference_policies
from fts_gym.training.compare_pretrained import pretrained_job
from fts_gym.wrappers import SafetyFilter

OBSTACLE = "fts_gym/ObstacleReaching-v0"
EPISODES = 6
SEED = 1_000_000


def _rows(episodes: list) -> list[str]:
    return [repr(ep.as_row()) for ep in episodes]


def _single(policy_of_env, env_id: str, safety_filter: bool = False) -> list:
    """Episode by episode on the single env (behind the filter when asked): the reference path."""
    env = make_env(env_id)
    try:
        policy = policy_of_env(env)
        return evaluate(policy, SafetyFilter(env) if safety_filter else env, EPISODES, seed=SEED)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", fts_gym.ENV_IDS)
def test_reference_experts_batched_are_the_single_env_episodes(env_id: str) -> None:
    for policy in reference_policies(env_id):
        if policy == "oracle":
            continue
        run = expert_job(dict(env_id=env_id, policy=policy, episodes=EPISODES, eval_seed=SEED))
        if policy == "expert":
            expected = _single(make_expert, env_id)
        elif policy == "expert_tuned":
            expected = _single(lambda env: make_expert(env, gains="tuned"), env_id)
        else:
            expected = _single(lambda env: reference_expert(env, env_id, policy), env_id)
        assert _rows(run.episodes) == _rows(expected), f"{env_id} {policy}"


def test_the_filtered_expert_batched_is_the_single_env_episodes() -> None:
    run = expert_job(dict(env_id=OBSTACLE, episodes=EPISODES, eval_seed=SEED, safety_filter=True))
    assert run.kind == "expert+filter"
    assert _rows(run.episodes) == _rows(_single(make_expert, OBSTACLE, safety_filter=True))


def test_a_filtered_policy_batched_row_by_row_is_the_single_env_episodes() -> None:
    path = policies_dir() / "ObstacleReaching-v0" / "ppo+filter_seed0.json"
    policy = PretrainedPolicy.load(path)
    assert policy.safety_filter
    run = pretrained_job(dict(env_id=OBSTACLE, episodes=EPISODES, eval_seed=SEED, path=str(path)))
    expected = _single(lambda env: policy, OBSTACLE, safety_filter=True)
    assert _rows(run.episodes) == _rows(expected)
