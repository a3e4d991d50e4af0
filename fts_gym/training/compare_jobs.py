"""The jobs of ``fts-gym compare`` (top-level functions with picklable arguments, for any job runner).

:func:`train_and_evaluate_job` trains (or reuses / resumes) one learner seed and
evaluates it; :func:`expert_job` evaluates the expert (behind the safety filter
when its spec asks) or a reference policy (:data:`REFERENCE_POLICIES`, those of
an env: :func:`reference_policies`). Both return a :class:`PolicyRun`. The plan
that makes the specs and the result files: :mod:`fts_gym.training.compare`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from fts_gym.benchmark import references
from fts_gym.benchmark.references import REFERENCE_POLICIES, reference_expert
from fts_gym.evaluation import evaluate, evaluate_expert
from fts_gym.evaluation.comparison import EXPERT_FILTER
from fts_gym.evaluation.environments import make_vector_env
from fts_gym.evaluation.limits import oracle_episodes
from fts_gym.tasks.experts import make_expert
from fts_gym.training.algorithms import Learner
from fts_gym.training.checkpoint_eval import checkpoint_success_curve, evaluation_env, selected_checkpoint
from fts_gym.training.predictor import checkpoint_predictor
from fts_gym.training.rundir import final_model, newest_checkpoint, run_dir_for
from fts_gym.training.train import train
from fts_gym.wrappers import SafetyFilterVector

__all__ = ["REFERENCE_POLICIES", "PolicyRun", "expert_job", "reference_policies", "train_and_evaluate_job"]


def reference_policies(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> list[str]:
    """The references ``fts-gym compare`` evaluates: :func:`fts_gym.benchmark.references.reference_policies`
    but the expert behind the filter, which compare runs as its own kind (``expert+filter``)."""
    return references.reference_policies(env_id, env_kwargs, filtered=False)


@dataclass
class PolicyRun:
    """Evaluated episodes of one policy on one env (and, for PPO, its training record)."""

    env_id: str
    policy: str
    kind: str
    episodes: list[Any]
    train_seed: int | None = None
    train_timesteps: int | None = None
    curve: list[dict[str, float]] = field(default_factory=list)
    train_wall_time: float | None = None
    run_dir: str | None = None
    #: Steps of the checkpoint this run resumed from (``None``: trained from scratch or reused).
    resumed_from: int | None = None
    #: The finished run was found on disk and only evaluated.
    reused: bool = False
    #: The oracle's minimum-time brackets (:class:`~fts_gym.evaluation.limits.EpisodeLimit`), one per episode.
    limits: list[Any] = field(default_factory=list)
    #: Deterministic success of each saved checkpoint (:func:`~fts_gym.training.checkpoint_eval.checkpoint_success_curve`).
    eval_curve: list[dict[str, Any]] = field(default_factory=list)
    #: Steps of the checkpoint evaluated (:func:`~fts_gym.training.checkpoint_eval.select_checkpoint`; ``None``: not a learner).
    evaluated_timesteps: int | None = None
    #: Env kwargs over the protocol's (a held-out-layout task scored on its training layouts); empty: the protocol's envs.
    env_kwargs: dict[str, Any] = field(default_factory=dict)


def spec_learner(spec: dict[str, Any]) -> Learner:
    return Learner(spec.get("algo", "ppo"), bool(spec.get("safety_filter", False)))


def train_arguments(spec: dict[str, Any]) -> dict[str, Any]:
    """``train`` arguments of a job: resume when the run has a checkpoint, else (re)start it."""
    learner = spec_learner(spec)
    run_dir = run_dir_for(spec["models_out"], spec["env_id"], spec["seed"], learner.name)
    return dict(
        algo=learner.algo,
        safety_filter=learner.safety_filter,
        timesteps=spec["total"],
        seed=spec["seed"],
        out=spec["models_out"],
        resume=newest_checkpoint(run_dir) is not None,
        hyperparams_path=spec.get("hyperparams_path"),
        progress_bar=False,
    )


def train_and_evaluate_job(spec: dict[str, Any]) -> PolicyRun:
    """Train (or reuse / resume / restart) one learner seed, then evaluate it on the paired episodes.

    The checkpoint evaluated is ``spec["checkpoint"]``'s pick (default ``"validation"``: the
    latest with the highest success on the evaluation curve's episodes, which are disjoint from
    the paired ones; :func:`~fts_gym.training.checkpoint_eval.select_checkpoint`).
    """
    import torch

    torch.set_num_threads(1)
    env_id, seed = spec["env_id"], spec["seed"]
    learner = spec_learner(spec)
    run_dir = run_dir_for(spec["models_out"], env_id, seed, learner.name)
    done = final_model(run_dir)
    if done is not None and done.num_timesteps >= spec["total"]:
        curve = list(done.state.get("curve", []))
        wall, steps, resumed_from = float(done.state.get("wall_time", math.nan)), done.num_timesteps, None
    else:
        result = train(env_id, **train_arguments(spec))
        curve, wall, steps, resumed_from = (
            result.curve,
            result.wall_time,
            result.num_timesteps,
            result.resumed_from,
        )
    name = f"{learner.name}_seed{seed}"
    eval_curve = checkpoint_success_curve(run_dir)
    chosen = selected_checkpoint(run_dir, eval_curve, spec.get("checkpoint", "validation"))
    predictor = checkpoint_predictor(run_dir, chosen, name=name)
    env = evaluation_env(env_id, learner.safety_filter)
    try:
        episodes = evaluate(predictor, env, spec["episodes"], seed=spec["eval_seed"])
    finally:
        env.close()
    run = PolicyRun(env_id, name, learner.name, episodes, seed, steps, curve, wall, str(run_dir))
    run.resumed_from, run.reused = resumed_from, done is not None and resumed_from is None
    run.eval_curve, run.evaluated_timesteps = eval_curve, chosen.num_timesteps
    return run


def expert_job(spec: dict[str, Any]) -> PolicyRun:
    """Evaluate the expert or a reference policy of one env on the paired episodes.

    With ``spec["safety_filter"]`` the paper-gain expert runs behind
    :class:`~fts_gym.wrappers.SafetyFilter` (kind ``"expert+filter"``). Otherwise
    ``spec["policy"]`` (:data:`REFERENCE_POLICIES`, default
    ``"expert"``): ``"expert"`` (the paper's gains, kind ``"expert"``),
    ``"expert_tuned"`` (``make_expert(env, gains="tuned")``) and ``"exponential"``
    (``make_expert(env, law="exponential")``: the law at alpha = 1 with its tuned gains, LQR for
    the linear envs; :func:`~fts_gym.benchmark.references.reference_expert`) run through
    :func:`fts_gym.evaluation.evaluate` on seeds ``eval_seed + i``; ``"oracle"``
    replays each episode's own minimum-time sequence
    (:func:`fts_gym.evaluation.limits.oracle_episodes`) and keeps its brackets in
    :attr:`PolicyRun.limits`. The references have kind ``"reference"``.
    """
    if spec.get("safety_filter"):
        return _filtered_expert(spec)

    env_id, policy = spec["env_id"], spec.get("policy", "expert")
    if policy == "oracle":
        episodes, limits = oracle_episodes(env_id, spec["episodes"], spec["eval_seed"])
        run = PolicyRun(env_id, policy, "reference", episodes)
        run.limits = limits
        return run
    # The experts act on each row of a batch as on that observation alone, so the batched
    # episodes are those of the single env bit for bit (tests/test_evaluation_batched.py).
    if policy == "exponential":
        env = evaluation_env(env_id, False)
        try:
            expert = reference_expert(env, env_id, policy)
        finally:
            env.close()
        episodes = evaluate(expert, env_id, spec["episodes"], seed=spec["eval_seed"], batched=True)
    else:
        gains = {"gains": "tuned"} if policy == "expert_tuned" else None
        episodes = evaluate_expert(
            env_id, spec["episodes"], seed=spec["eval_seed"], gains=gains, batched=True
        )
    return PolicyRun(env_id, policy, "expert" if policy == "expert" else "reference", episodes)


def filtered_vector_env(env_id: str, num_envs: int) -> Any:
    """The native vector env of ``env_id`` behind :class:`~fts_gym.wrappers.SafetyFilterVector`.

    A sub-env filters bitwise as the single env behind :class:`~fts_gym.wrappers.SafetyFilter`
    does, so a policy that acts on each row as on that observation alone gives the same
    episodes on it as on the single env.
    """
    return SafetyFilterVector(make_vector_env(env_id, num_envs))


def _filtered_expert(spec: dict[str, Any]) -> PolicyRun:
    """The paper-gain expert of ``spec["env_id"]`` behind the safety filter (kind ``"expert+filter"``), batched."""

    env = evaluation_env(spec["env_id"], False)
    try:
        expert = make_expert(env)  # built on the env itself; the filter only changes what reaches it
    finally:
        env.close()
    venv = filtered_vector_env(spec["env_id"], spec["episodes"])
    try:
        episodes = evaluate(expert, venv, spec["episodes"], seed=spec["eval_seed"], batched=True)
    finally:
        venv.close()
    return PolicyRun(spec["env_id"], EXPERT_FILTER, EXPERT_FILTER, episodes)
