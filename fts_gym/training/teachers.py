"""The experts as teachers: BC, DAgger, PPO from scratch and PPO from BC on the same footing (``fts-gym teachers``).

For each env and training seed, :func:`run_study` measures four learners:

``bc``
    :func:`~fts_gym.training.bc.behaviour_cloning` of the env's expert dataset.
``dagger``
    The same with ``dagger_rounds`` DAgger rounds of 10 episodes (the expert relabels the
    learner's states), each refitting ``dagger_epochs`` epochs from the current weights.
``ppo``
    PPO from scratch: the runs of the committed comparison (``fts-gym compare``, read only from
    ``scratch_models``), not retrained; each of their checkpoints is probed, and the final
    episodes are those of the checkpoint ``fts-gym compare`` evaluates
    (:func:`~fts_gym.training.checkpoint_eval.evaluated_checkpoint`; its steps are the record's
    ``evaluated_timesteps``, the final model's whenever it is among the best on validation).
``ppo+bc``
    ``fts-gym train --init bc:<dataset>`` (:mod:`fts_gym.training.teacher_init`) for a tenth
    (``warm_fraction``) of the scratch budget, a checkpoint after every rollout; the clone it
    starts from (``bc/``) is its step 0; its final episodes are those of the checkpoint the
    same selection picks.

The learners are trained on the committed datasets (``datasets``, default
:data:`fts_gym.datasets.files.COMMITTED_ROOT`, ids ``fts_gym/<Name>/expert-v0``). The study
also re-collects each one into ``out/datasets`` from its own metadata (episode seeds, gains,
noise, compact form; :func:`fts_gym.datasets.collection.collect_expert_dataset`): that checks the
committed file is what its recorded collection produces (observations, labels, actions and
rewards equal, else ``ValueError``) and measures the collection's wall time, which counts in
the wall time to 90%.

Two evaluations, on disjoint seeds, both deterministic:

* **probe**: ``probe_episodes`` episodes reset with :data:`PROBE_SEED` ``+ i`` for every
  checkpoint; the first checkpoint with success >= :data:`TARGET` gives *steps to 90%* (PPO
  runs: a bracket ``(previous checkpoint, that checkpoint]``, as training is only observed at
  checkpoints; BC and DAgger: their env steps, the dataset's and DAgger's rollouts, when the final
  policy reaches the target) and *wall time to 90%* (training time up to that checkpoint, as
  recorded in its ``state.json``; BC and DAgger: collection plus fitting);
* **final**: ``episodes`` episodes reset with the comparison's seeds
  (:data:`fts_gym.evaluation.EVAL_SEED` ``+ i``) for the evaluated policy of each run (the
  clone, or the PPO run's checkpoint ``fts-gym compare`` evaluates): success, time to goal and,
  for ObstacleReaching, the violation rate (episodes with ``cost > 0``).

Env steps count every step taken in an env to produce the policy: for ``ppo+bc`` the
dataset's expert steps plus PPO's; for ``bc`` the dataset's; for ``dagger`` the dataset's plus
its rollouts'. The report (:mod:`fts_gym.training.teachers_report`) uses the project's
statistics (Wilson intervals for rates, IQM with stratified bootstrap across seeds).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.text import short_name
from fts_gym.datasets.collection import (
    GAIN_SOURCES,
    collect_expert_dataset,
    dataset_id_for,
    load_transitions,
    open_dataset,
)
from fts_gym.datasets.files import COMMITTED_ROOT
from fts_gym.evaluation import evaluate
from fts_gym.evaluation.environments import EVAL_SEED
from fts_gym.training.bc import BCResult, behaviour_cloning
from fts_gym.training.checkpoint_eval import evaluated_checkpoint
from fts_gym.training.hyperparams import interpret, raw_hyperparams
from fts_gym.training.predictor import checkpoint_predictor
from fts_gym.training.rundir import final_model, list_checkpoints, run_dir_for
from fts_gym.training.teacher_init import WARM_LEARNER, WarmStartSettings
from fts_gym.training.train import train

#: Success rate that counts as "learned".
TARGET = 0.9
#: First reset seed of the probe evaluations (disjoint from the comparison's ``EVAL_SEED + i``).
PROBE_SEED = 2_000_000
#: First reset seed of the expert datasets of the study.
DATASET_SEED = 0
#: The learners of the study, in table order.
METHODS = ("bc", "dagger", "ppo", "ppo+bc")


@dataclass
class StudyPlan:
    """What :func:`run_study` measures (defaults: the committed study of train/results/teachers)."""

    envs: Sequence[str]
    seeds: Sequence[int] = (0, 1, 2, 3, 4)
    out: Path = Path("runs/teachers")
    results: Path = Path("train/results/teachers")
    scratch_models: Path = Path("train/models")
    #: Minari datasets root holding each env's ``fts_gym/<Name>/expert-v0``.
    datasets: Path = COMMITTED_ROOT
    #: ``{env: (episodes, steps)}`` of each dataset, filled in by :func:`collect_datasets`.
    dataset_sizes: dict[str, tuple[int, int]] = field(default_factory=dict)
    episodes: int = 100
    probe_episodes: int = 50
    dagger_rounds: int = 3
    dagger_epochs: int = 10
    warm_fraction: float = 0.1
    init_options: dict[str, Any] = field(default_factory=dict)
    command: str = ""


@dataclass
class Record:
    """One learner on one env and seed: how it was obtained and how its final policy did."""

    env_id: str
    method: str
    seed: int
    episodes: list[Any]
    env_steps: int
    wall_time: float
    probes: list[tuple[int, float, float]]  # (env steps, success rate, wall time) per checkpoint
    dataset_steps: int = 0
    run_dir: str = ""
    #: Steps of the run's checkpoint whose episodes are ``episodes`` (``None``: not a PPO run).
    evaluated_timesteps: int | None = None

    def steps_to_target(self) -> tuple[int | None, int | None]:
        """``(lower, upper]`` env steps at which the probe success first reached :data:`TARGET` (``None``: never).

        ``lower == upper`` when the first probe is the policy's start (BC, DAgger, the clone of
        ``ppo+bc``): nothing came before it. PPO from scratch is first probed at its first
        checkpoint, so reaching there gives ``(0, first checkpoint]``.
        """
        previous = 0 if self.method == "ppo" else (self.probes[0][0] if self.probes else 0)
        for steps, rate, _ in self.probes:
            if rate >= TARGET:
                return (previous if steps > previous else steps), steps
            previous = steps
        return None, None

    def wall_to_target(self) -> float | None:
        """Training wall time up to the first probe at :data:`TARGET` (``None``: never)."""
        return next((wall for _, rate, wall in self.probes if rate >= TARGET), None)

    def min_after_target(self) -> float | None:
        """Lowest probe success from the first probe at :data:`TARGET` on (does it stay learned?)."""
        rates = [rate for _, rate, _ in self.probes]
        first = next((i for i, r in enumerate(rates) if r >= TARGET), None)
        return None if first is None else min(rates[first:])


def _probe(policy: Any, env_id: str, n: int) -> float:

    episodes = evaluate(policy, env_id, n, seed=PROBE_SEED, batched=True)
    return float(np.mean([ep.success for ep in episodes]))


def _final(policy: Any, env_id: str, n: int) -> list[Any]:

    return evaluate(policy, env_id, n, seed=EVAL_SEED, batched=True)


def _checkpoint_policy(run: Path, checkpoint: Any) -> Any:
    """A checkpoint of ``run`` as a predictor, nothing unpickled (:func:`~fts_gym.training.predictor.checkpoint_predictor`)."""

    return checkpoint_predictor(run, checkpoint)


# ---------------------------------------------------------------------- datasets
def _same_data(a: Any, b: Any) -> bool:
    return all(
        np.array_equal(getattr(a, name), getattr(b, name))
        for name in ("observations", "labels", "actions", "rewards", "episode_ends")
    )


def collect_datasets(plan: StudyPlan, log: Callable[[str], None]) -> dict[str, tuple[Path, int, float]]:
    """Each env's dataset under ``plan.datasets``, checked by re-collection: ``{env: (directory, steps, wall time)}``.

    Raises
    ------
    ValueError
        A dataset is missing, or differs from the collection its metadata records (module docstring).
    """

    found = {}
    for env_id in plan.envs:
        path = Path(plan.datasets) / dataset_id_for(env_id)
        committed = open_dataset(path)
        meta = committed.storage.metadata
        seeds = list(meta["episode_seeds"])
        started = time.perf_counter()
        again = collect_expert_dataset(
            env_id,
            len(seeds),
            seed=int(meta["seed"]),
            gains=meta["gains"] if meta["gains"] in GAIN_SOURCES else dict(meta["expert_gains"]),
            noise=float(meta["noise_std"]) or None,
            noise_seed=meta["noise_seed"],
            env_kwargs=meta.get("env_kwargs") or None,
            root=plan.out / "datasets",
            overwrite=True,
            compact=bool(meta.get("compact", False)),
        )
        wall = time.perf_counter() - started
        if seeds != [int(meta["seed"]) + i for i in range(len(seeds))] or not _same_data(
            load_transitions(committed), load_transitions(again)
        ):
            raise ValueError(
                f"dataset {str(path)!r} differs from the collection its metadata records; regenerate it "
                "with the collect command of train/README.md"
            )
        found[env_id] = (path, int(committed.total_steps), wall)
        plan.dataset_sizes[env_id] = (len(seeds), int(committed.total_steps))
        log(
            f"{env_id}: dataset {str(path)!r}, {len(seeds)} episodes ({committed.total_steps} steps), re-collected in {wall:.1f} s"
        )
    return found


# ---------------------------------------------------------------------- the learners
def clone_record(
    plan: StudyPlan,
    env_id: str,
    seed: int,
    dataset: tuple[Path, int, float],
    dagger: bool,
    result: Any = None,
) -> Record:
    """BC (or DAgger) on the env's dataset with ``seed``; ``result``: that BC already fitted.

    The study passes the clone a warm-started run starts from (its ``bc/``, the same
    :func:`~fts_gym.training.bc.behaviour_cloning` call: same dataset, seed, epochs and PPO entry)
    instead of fitting it twice.
    """

    path, steps, collect_wall = dataset
    if result is None:
        rounds = plan.dagger_rounds if dagger else 0
        epochs = WarmStartSettings.from_mapping(plan.init_options).bc_epochs  # the warm start's
        result = behaviour_cloning(
            str(path),
            env_id=env_id,
            epochs=epochs,
            seed=seed,
            dagger_rounds=rounds,
            dagger_epochs=plan.dagger_epochs,
        )
    wall = collect_wall + result.wall_time
    samples = int(max(h["samples"] for h in result.history))  # dataset plus DAgger's visited states
    policy = result.predictor()
    rate = _probe(policy, env_id, plan.probe_episodes)
    method = "dagger" if dagger else "bc"
    final = _final(policy, env_id, plan.episodes)
    return Record(env_id, method, seed, final, samples, wall, [(samples, rate, wall)], steps)


def scratch_run_dir(plan: StudyPlan, env_id: str, seed: int) -> Path:
    """The comparison's PPO run of ``env_id`` and ``seed`` under ``scratch_models`` (``<budget>steps-<hash>/<env>/seed_S``).

    Only the comparison's ``<budget>steps-<hash>`` folders are searched (other studies' runs
    beside them, e.g. ``dr_mismatch/``, are not PPO from scratch).

    Raises
    ------
    ValueError
        No such finished run, or more than one.
    """

    found = [
        p
        for p in sorted(plan.scratch_models.glob(f"*steps-*/{short_name(env_id)}/seed_{seed}"))
        if final_model(p)
    ]
    if len(found) != 1:
        raise ValueError(
            f"expected one finished PPO run of {env_id} seed {seed} under {str(plan.scratch_models)!r}, found {len(found)}"
        )
    return found[0]


def scratch_record(plan: StudyPlan, env_id: str, seed: int) -> Record:
    """PPO from scratch: every checkpoint of the comparison's run probed, its final model evaluated."""

    run = scratch_run_dir(plan, env_id, seed)
    probes = [
        (
            c.num_timesteps,
            _probe(_checkpoint_policy(run, c), env_id, plan.probe_episodes),
            float(c.state["wall_time"]),
        )
        for c in list_checkpoints(run)
    ]
    done = final_model(run)
    assert done is not None  # scratch_run_dir checked it
    chosen, _ = evaluated_checkpoint(run)
    episodes = _final(_checkpoint_policy(run, chosen), env_id, plan.episodes)
    return Record(
        env_id,
        "ppo",
        seed,
        episodes,
        done.num_timesteps,
        float(done.state["wall_time"]),
        probes,
        0,
        str(run),
        chosen.num_timesteps,
    )


def warm_budget(plan: StudyPlan, env_id: str, seed: int) -> int:
    """``warm_fraction`` of the scratch run's budget (``train`` rounds it up to whole rollouts)."""

    done = final_model(scratch_run_dir(plan, env_id, seed))
    assert done is not None
    return max(1, int(plan.warm_fraction * int(done.state["total_timesteps"])))


def warm_record(
    plan: StudyPlan, env_id: str, seed: int, dataset: tuple[Path, int, float], log: Callable[[str], None]
) -> Record:
    """PPO from BC: train (or reuse) the warm run, probe its clone and every checkpoint, evaluate its final model."""

    path, steps, collect_wall = dataset
    rollout = interpret(raw_hyperparams(env_id)).rollout_size
    models = plan.out / "models"
    run = run_dir_for(models, env_id, seed, WARM_LEARNER)
    result = train(
        env_id,
        timesteps=warm_budget(plan, env_id, seed),
        seed=seed,
        out=models,
        resume=(run / "config.json").is_file(),
        checkpoint_every=rollout,
        init=f"bc:{path}",
        init_options=plan.init_options,
        log=log,
    )
    clone = BCResult.load(run / "bc")  # step 0: the clone PPO starts from
    checkpoints = list_checkpoints(run)
    policies = [_checkpoint_policy(run, c) for c in checkpoints]
    # collection, cloning and the critic's pre-fit (recorded in the model), before PPO's first step
    prepared = collect_wall + clone.wall_time + float(policies[0].model.value_prefit_time)
    probes = [(steps, _probe(clone.predictor(), env_id, plan.probe_episodes), prepared)]
    probes += [
        (
            steps + c.num_timesteps,
            _probe(p, env_id, plan.probe_episodes),
            prepared + float(c.state["wall_time"]),
        )
        for c, p in zip(checkpoints, policies)
    ]
    chosen, _ = evaluated_checkpoint(run)
    episodes = _final(_checkpoint_policy(run, chosen), env_id, plan.episodes)
    return Record(
        env_id,
        WARM_LEARNER,
        seed,
        episodes,
        steps + result.num_timesteps,
        prepared + result.wall_time,
        probes,
        steps,
        str(run),
        chosen.num_timesteps,
    )


def run_study(
    plan: StudyPlan,
    log: Callable[[str], None] | None = None,
    env_done: Callable[[list[Record]], object] | None = None,
) -> list[Record]:
    """Every learner on every env and seed (module docstring); the records in env, method, seed order.

    ``env_done`` receives the records so far after each env (the CLI writes the tables then, so
    an interrupted study keeps its finished envs).
    """
    import torch

    torch.set_num_threads(1)
    say = log or (lambda message: None)
    for env_id in plan.envs:  # fail before any work if a scratch run is missing
        for seed in plan.seeds:
            scratch_run_dir(plan, env_id, seed)
    datasets = collect_datasets(plan, say)
    records = []
    for env_id in plan.envs:
        for seed in plan.seeds:
            started = time.perf_counter()
            warm = warm_record(plan, env_id, seed, datasets[env_id], lambda m: None)
            clone = BCResult.load(Path(warm.run_dir) / "bc")
            records.append(clone_record(plan, env_id, seed, datasets[env_id], dagger=False, result=clone))
            records.append(clone_record(plan, env_id, seed, datasets[env_id], dagger=True))
            records.append(scratch_record(plan, env_id, seed))
            records.append(warm)
            say(f"{env_id} seed {seed}: 4 learners in {time.perf_counter() - started:.0f} s")
        if env_done is not None:
            env_done(_ordered(plan, records))
    return _ordered(plan, records)


def _ordered(plan: StudyPlan, records: list[Record]) -> list[Record]:
    order = {m: i for i, m in enumerate(METHODS)}
    return sorted(records, key=lambda r: (list(plan.envs).index(r.env_id), order[r.method], r.seed))
