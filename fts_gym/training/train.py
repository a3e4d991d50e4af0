"""Train PPO, SAC or PPO-Lagrangian on an fts_gym env with crash-safe checkpoints and ``--resume``.

The algorithms: :mod:`fts_gym.training.algorithms` (one registry); each reads
the learner's entry of the task's hyperparameter file. ``safety_filter`` trains behind
:class:`fts_gym.wrappers.SafetyFilter` (ObstacleReaching only).

:func:`train` runs four steps, each a function of its own:

1. :func:`prepare` checks every argument, reads the run directory and the
   hyperparameters and returns a :class:`RunPlan`; it writes nothing.
2. :func:`fts_gym.training.session.start_or_resume` builds the envs and the
   model (fresh, or from the newest checkpoint) and only then writes ``config.json``.
3. :func:`fts_gym.training.session.run_segments` trains segment by segment, a
   checkpoint after each.
4. :func:`finish_run` turns the last checkpoint into the run's final files.

Training is cut into segments of ``checkpoint_every`` steps, and every segment
starts the way a resumed run does: the model and the ``VecNormalize`` statistics
are loaded from the checkpoint just written, fresh envs are seeded with
``seed + num_timesteps``, and the global random generators are reseeded with the
same number. A run resumed after a kill therefore continues bit for bit as the
uninterrupted run does, and gives the same model. Each segment ends on a whole
rollout, whose last value PPO bootstraps, so cutting episodes there costs
nothing but an unlogged partial episode (SAC: on a whole ``train_freq`` step,
with its replay buffer saved beside the model as plain arrays, so SAC resumes
bit for bit too). The learning-rate and clip schedules
run over the whole budget (not the segment).

The layout of a run directory and how completeness is checked: :mod:`fts_gym.training.rundir`.
SB3 ``.zip`` models hold pickled objects: load only runs you (or someone you trust) made.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.io import check_writable_dir
from fts_gym.envs.registry import task_ids
from fts_gym.training.algorithms import ALGOS, Learner, algorithm, check_filter_env
from fts_gym.training.hyperparams import interpret, raw_hyperparams
from fts_gym.training.plan import RunPlan, TrainResult
from fts_gym.training.rundir import (
    CURVE_FIELDS,
    Checkpoint,
    drop_replay_buffers,
    final_model,
    finish,
    list_checkpoints,
    newest_checkpoint,
    round_to_rollouts,
    run_dir_for,
    unverified_models,
)
from fts_gym.training.session import run_segments, start_or_resume
from fts_gym.training.teacher_init import (
    WARM_LEARNER,
    TeacherInit,
    check_init,
    parse_init,
    teacher_from_record,
)

__all__ = [
    "ALGOS",
    "CURVE_FIELDS",
    "Checkpoint",
    "NothingToResume",
    "RunPlan",
    "TrainResult",
    "final_model",
    "finish_run",
    "list_checkpoints",
    "newest_checkpoint",
    "prepare",
    "round_to_rollouts",
    "run_dir_for",
    "train",
]

#: Budget of ``--quick`` (env steps per run, rounded up to whole rollouts).
QUICK_TIMESTEPS = 60_000
#: Checkpoints per run when no interval is given.
DEFAULT_CHECKPOINTS = 10
#: Seeds passed to NumPy must be below this; env ``i`` of a segment starting at step ``k`` uses ``seed + k + i``.
SEED_LIMIT = 2**32


class NothingToResume(ValueError):
    """``resume=True`` but the run directory holds neither a checkpoint nor a configuration."""


def _check_whole(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be a whole number >= {minimum}, got {value!r}")


def _check_arguments(env_id: str, algo: str, timesteps: Any, seed: Any, checkpoint_every: Any) -> None:

    if env_id not in task_ids():
        raise ValueError(f"unknown env id {env_id!r}; choose one of: {', '.join(task_ids())}")
    algorithm(algo)
    _check_whole("seed", seed, 0)
    if timesteps is not None:
        _check_whole("timesteps", timesteps, 1)
    if checkpoint_every is not None:
        _check_whole("checkpoint_every", checkpoint_every, 1)


def _recorded_settings(run_dir: Path, algo: str) -> dict[str, Any]:
    """``config.json`` of a run of ``algo`` being resumed (its hyperparameters are parsed, never evaluated)."""
    import json

    try:
        config = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot resume {str(run_dir)!r}: config.json is unreadable ({exc})") from None
    if not isinstance(config, dict) or not isinstance(config.get("hyperparams"), dict):
        raise ValueError(f"cannot resume {str(run_dir)!r}: config.json has no 'hyperparams' mapping")
    if config.get("algo", "ppo") != algo:
        raise ValueError(
            f"cannot resume {str(run_dir)!r} with algo {algo!r}: it is a run of {config.get('algo')!r}"
        )
    return config


def _learner_name(algo: str, safety_filter: bool, init: str | None, options: dict[str, Any] | None) -> str:
    """The run's learner (its directory level): ``ppo+bc`` for a warm start (checked), else the algo's."""
    if init is None:
        return Learner(algo, safety_filter).name
    if algo != "ppo" or safety_filter:
        raise ValueError(
            f"init applies to PPO without the safety filter, got init={init!r} with algo={algo!r}, "
            f"safety_filter={safety_filter!r}"
        )
    check_init(init, options)
    return WARM_LEARNER


def _teacher(
    env_id: str, init: str | None, options: dict[str, Any] | None, recorded: dict[str, Any] | None
) -> TeacherInit | None:
    """The warm start of a run: read from ``init`` (fresh) or from the resumed run's ``config.json``."""
    if init is None:
        return None
    if recorded is not None:
        return teacher_from_record(recorded.get("init"), env_id, init)
    return parse_init(init, env_id, options)


def _starting_checkpoint(run_dir: Path, resume: bool) -> Checkpoint | None:
    """The checkpoint to continue from (``None``: fresh start), or the reason the directory cannot be used."""
    start = newest_checkpoint(run_dir)
    if start is not None and not resume:
        raise ValueError(
            f"run directory {str(run_dir)!r} already holds a run ({start.num_timesteps} steps); "
            "pass --resume to continue it or choose another --out"
        )
    leftovers = unverified_models(run_dir) if start is None else []
    if leftovers:
        raise ValueError(
            f"run directory {str(run_dir)!r} holds model files without matching digests ({leftovers[0].name}: "
            "a run of an older fts_gym, or damaged); delete the directory or choose another --out"
        )
    if resume and start is None and not (run_dir / "config.json").exists():
        raise NothingToResume(
            f"nothing to resume in {str(run_dir)!r}: no checkpoint and no config.json (train without --resume first)"
        )
    return start


def prepare(
    env_id: str,
    *,
    algo: str = "ppo",
    timesteps: int | None = None,
    seed: int = 0,
    out: str | os.PathLike[str] = "train/models",
    resume: bool = False,
    quick: bool = False,
    hyperparams_path: str | os.PathLike[str] | None = None,
    hyperparams: dict[str, Any] | None = None,
    checkpoint_every: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    vector: bool = False,
    progress_bar: bool = False,
    safety_filter: bool = False,
    init: str | None = None,
    init_options: dict[str, Any] | None = None,
    keep_replay_buffer: bool = False,
) -> RunPlan:
    """Check the arguments against the run directory and the hyperparameters; write nothing.

    A directory with a ``config.json`` but no complete checkpoint (a start that
    was killed or failed) is a fresh start, with or without ``resume``. The
    parameters are those of :func:`train`.

    Raises
    ------
    ValueError
        A bad argument, hyperparameter or seed range, an unwritable ``out``, or a
        directory that holds a run while ``resume`` is false.
    NothingToResume
        ``resume`` in a directory with no run at all.
    """
    _check_arguments(env_id, algo, timesteps, seed, checkpoint_every)
    for flag, value in (("safety_filter", safety_filter), ("keep_replay_buffer", keep_replay_buffer)):
        if not isinstance(value, bool):
            raise TypeError(f"{flag} must be a bool, got {value!r}")
    if safety_filter:
        check_filter_env(env_id, env_kwargs)
    learner = _learner_name(algo, safety_filter, init, init_options)
    run_dir = run_dir_for(out, env_id, seed, learner)
    check_writable_dir(run_dir, "run directory")
    start = _starting_checkpoint(run_dir, resume)
    recorded: dict[str, Any] = {}
    if start is not None:
        recorded = _recorded_settings(run_dir, algo)
        raw, env_kwargs = recorded["hyperparams"], recorded.get("env_kwargs") or env_kwargs
        vector = bool(recorded.get("vector", vector))
    else:
        raw = raw_hyperparams(env_id, hyperparams_path, algo)
        raw.update(hyperparams or {})
    teacher = _teacher(env_id, init, init_options, recorded if start is not None else None)
    hp = interpret(raw, where=f"{algo} hyperparameters of {env_id}", algo=algo)
    requested = timesteps or (
        QUICK_TIMESTEPS if quick else (start.state["total_timesteps"] if start else hp.n_timesteps)
    )
    total = round_to_rollouts(int(requested), hp.rollout_size)
    if start is not None and total > start.num_timesteps and not start.has_replay_buffer:
        if not algorithm(algo).on_policy:  # an empty buffer would not continue the run
            raise ValueError(
                f"cannot resume {str(run_dir)!r} from {start.num_timesteps} steps to {total}: that checkpoint's "
                "replay buffer was removed when the run finished (train with --keep-replay-buffer to extend a "
                "run later); choose another --out"
            )
    # A resumed run keeps its segment boundaries (they are part of what it computes).
    every = recorded.get("checkpoint_every") or checkpoint_every or max(1, total // DEFAULT_CHECKPOINTS)
    every = round_to_rollouts(int(every), hp.rollout_size)
    if total + hp.n_envs >= SEED_LIMIT:  # too long for any seed: the budget is at fault, not the seed
        raise ValueError(
            f"the run's budget of {total} steps (timesteps {requested!r}) must be below "
            f"{SEED_LIMIT - hp.n_envs} on {hp.n_envs} envs (env i of the segment at step k is seeded "
            f"seed + k + i < 2**32)"
        )
    if seed + total + hp.n_envs >= SEED_LIMIT:
        raise ValueError(
            f"seed must be < {SEED_LIMIT - total - hp.n_envs} for a run of {total} steps on {hp.n_envs} envs "
            f"(env i of the segment at step k is seeded seed + k + i < 2**32), got {seed!r}"
        )
    return RunPlan(
        env_id,
        algo,
        int(seed),
        run_dir,
        raw,
        hp,
        total,
        every,
        dict(env_kwargs or {}),
        vector,
        start,
        progress_bar,
        safety_filter,
        teacher,
        keep_replay_buffer,
    )


# ---------------------------------------------------------------------- 4. finish
def finish_run(plan: RunPlan, checkpoint: Checkpoint, resumed_from: int | None) -> TrainResult:
    """Write the final files from ``checkpoint`` (unless a verified final model of it exists) and report."""
    done = final_model(plan.run_dir)
    if done is None or done.num_timesteps != checkpoint.num_timesteps:
        done = finish(plan.run_dir, checkpoint, plan.base_state)
    return TrainResult(
        plan.run_dir,
        plan.env_id,
        plan.seed,
        done.num_timesteps,
        plan.total,
        float(done.state.get("wall_time", 0.0)),
        resumed_from,
        list(done.state.get("curve", [])),
    )


def train(
    env_id: str,
    *,
    algo: str = "ppo",
    timesteps: int | None = None,
    seed: int = 0,
    out: str | os.PathLike[str] = "train/models",
    resume: bool = False,
    quick: bool = False,
    hyperparams_path: str | os.PathLike[str] | None = None,
    hyperparams: dict[str, Any] | None = None,
    checkpoint_every: int | None = None,
    progress_bar: bool = False,
    env_kwargs: dict[str, Any] | None = None,
    log: Callable[[str], None] | None = None,
    vector: bool = False,
    safety_filter: bool = False,
    init: str | None = None,
    init_options: dict[str, Any] | None = None,
    keep_replay_buffer: bool = False,
) -> TrainResult:
    """Train (or resume training) a learner on ``env_id`` and save the model beside its VecNormalize statistics.

    Parameters
    ----------
    env_id : str
        A registered fts_gym id.
    algo : {"ppo", "sac", "ppo_lagrangian"}
        The algorithm (:data:`fts_gym.training.algorithms.ALGORITHMS`).
    timesteps : int, optional
        Total env steps; default ``n_timesteps`` of the hyperparameter file, or
        :data:`QUICK_TIMESTEPS` with ``quick``. Rounded up to whole rollouts
        (``n_steps * n_envs``).
    seed : int
        Seed of the algorithm and of the training envs (``0 <= seed``, and
        ``seed + timesteps + n_envs < 2**32``).
    out : path-like
        Parent directory; the run lives in ``out/<env name>/seed_<seed>`` (PPO) or
        ``out/<env name>/<learner>/seed_<seed>`` (``sac``, ``ppo+filter``, ...).
    resume : bool
        Continue from the newest complete checkpoint of an interrupted run
        (a finished run with the same total is returned as is; a directory with
        only a ``config.json`` starts afresh).
    quick : bool
        Small budget for smoke tests.
    hyperparams_path : path-like, optional
        A task's hyperparameter file or a folder of them (default: the task record's file).
    hyperparams : dict, optional
        Raw entry overriding single keys of the file's entry for ``env_id``.
    checkpoint_every : int, optional
        Env steps between checkpoints, rounded up to whole rollouts (default:
        about :data:`DEFAULT_CHECKPOINTS` per run).
    progress_bar : bool
        Show SB3's tqdm/rich progress bar.
    env_kwargs : dict, optional
        Keyword arguments for ``gym.make`` (the task's defaults otherwise).
    log : callable, optional
        Receives one-line progress messages.
    vector : bool
        Train on the native vector env (:mod:`fts_gym.sb3` adapter, with
        ``VecMonitor``) instead of ``make_vec_env`` of single envs. The same
        physics and seeds per sub-env; a resumed run keeps its choice.
    safety_filter : bool
        Train behind the safety filter (ObstacleReaching only; a ValueError elsewhere).
    init : str, optional
        ``"bc:<dataset>"``: start PPO from the expert cloned on a Minari dataset (id or
        directory), :mod:`fts_gym.training.teacher_init`; the run goes to
        ``out/<env name>/ppo+bc/seed_<seed>``.
    init_options : dict, optional
        :class:`~fts_gym.training.teacher_init.WarmStartSettings` fields (a resumed run keeps its own).
    keep_replay_buffer : bool
        An off-policy run keeps the replay buffer of its last checkpoint when finished, so that it
        can be resumed to a larger budget exactly; without it the finished run holds no replay
        buffer (also when this call finds the run already finished). Evaluation and export never
        need it.

    Returns
    -------
    TrainResult

    Raises
    ------
    ValueError
        Unknown env or algo, a bad budget or seed, hyperparameters PPO refuses,
        an existing run without ``resume``. Nothing is written then.
    NothingToResume
        ``resume`` with no run in the run directory.
    """
    import torch

    torch.set_num_threads(1)
    say = log or (lambda message: None)
    plan = prepare(
        env_id,
        algo=algo,
        timesteps=timesteps,
        seed=seed,
        out=out,
        resume=resume,
        quick=quick,
        hyperparams_path=hyperparams_path,
        hyperparams=hyperparams,
        checkpoint_every=checkpoint_every,
        env_kwargs=env_kwargs,
        vector=vector,
        progress_bar=progress_bar,
        safety_filter=safety_filter,
        init=init,
        init_options=init_options,
        keep_replay_buffer=keep_replay_buffer,
    )
    return train_planned(plan, say)


def train_planned(
    plan: RunPlan, log: Callable[[str], None] | None = None, session: Any = None
) -> TrainResult:
    """Steps 2-4 of :func:`train` for a plan from :func:`prepare` (or a session already started)."""

    say = log or (lambda message: None)
    if plan.already_done:
        assert plan.start is not None
        say(f"{plan.env_id} seed {plan.seed}: already trained for {plan.start.num_timesteps} steps")
        result = finish_run(plan, plan.start, plan.start.num_timesteps)
    else:
        session = session or start_or_resume(plan, say)
        last = run_segments(session, say)
        result = finish_run(plan, last, session.resumed_from)
        say(f"{plan.env_id} seed {plan.seed}: done, {result.num_timesteps} steps in {result.wall_time:.0f} s")
    if not algorithm(plan.algo).on_policy:
        freed = drop_replay_buffers(
            plan.run_dir, keep_steps=result.num_timesteps if plan.keep_replay_buffer else None
        )
        if freed:
            say(
                f"{plan.env_id} seed {plan.seed}: replay buffer removed ({freed / 1e6:.1f} MB; --keep-replay-buffer keeps it)"
            )
    return result


def stderr_log(message: str) -> None:
    """Default ``log`` of the CLI: one line on stderr."""
    print(message, file=sys.stderr, flush=True)
