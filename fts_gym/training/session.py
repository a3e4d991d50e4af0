"""Steps 2 and 3 of :func:`fts_gym.training.train.train`: build the model, then train it segment by segment.

Every segment after the first starts from the checkpoint just written, exactly
as ``--resume`` does (:func:`model_from_checkpoint`), so an interrupted and
resumed run is the uninterrupted run bit for bit. The model class comes from
:mod:`fts_gym.training.algorithms`; an off-policy model's replay buffer is saved
with each checkpoint as plain arrays (:func:`replay_buffer_bytes`, never pickled)
and restored at the next segment, which is what makes SAC's resume exact; only the
newest checkpoint keeps it (:func:`fts_gym.training.rundir.drop_replay_buffers`).
"""

from __future__ import annotations

import functools
import importlib.util
import io
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fts_gym.core.io import atomic_write_json
from fts_gym.training.algorithms import algorithm, budget_class
from fts_gym.training.hyperparams import apply_env_wrappers
from fts_gym.training.plan import RunPlan
from fts_gym.training.rundir import (
    Checkpoint,
    clear_for_fresh_start,
    drop_replay_buffers,
    remove_stale_partials,
    save_checkpoint,
)
from fts_gym.training.safe_load import load_model
from fts_gym.training.vecnorm import VecNormalizeStats
from fts_gym.wrappers import SafetyFilter, SafetyFilterVector


# ---------------------------------------------------------------------- 2. start or resume
def _training_class(plan: RunPlan) -> Any:
    """The plan's algorithm, with schedules that see the whole budget while ``learn`` runs one segment.

    A warm-started run (``plan.init``) trains :class:`fts_gym.training.warm_start.PPOFromBC`.
    """
    if plan.init is not None:
        return budget_class("fts_gym.training.warm_start", "PPOFromBC")
    return algorithm(plan.algo).training_class()


def _native_vec_env(plan: RunPlan, seed: int) -> Any:
    """The native vector env as an SB3 VecEnv (behind ``SafetyFilterVector`` when planned), seeded ``seed``."""
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode
    from stable_baselines3.common.vec_env import VecMonitor

    from fts_gym.sb3 import VecEnvAdapter, make_sb3_vec_env

    if not plan.safety_filter:
        return VecMonitor(make_sb3_vec_env(plan.env_id, n_envs=plan.hp.n_envs, seed=seed, **plan.env_kwargs))

    native: Any = gym.make_vec(
        plan.env_id,
        num_envs=plan.hp.n_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
        **plan.env_kwargs,
    )
    filtered: Any = SafetyFilterVector(native)  # the adapter steps the wrapper, checks its base
    adapter = VecEnvAdapter(filtered)
    adapter.seed(seed)
    return VecMonitor(adapter)


def _wrap_training_env(env: Any, safety_filter: bool, wrappers: list[tuple[str, dict[str, Any]]]) -> Any:
    """One training env behind the safety filter (when planned) and the entry's ``env_wrapper`` list."""

    if safety_filter:
        env = SafetyFilter(env)
    return apply_env_wrappers(env, wrappers)


def _make_env(plan: RunPlan, seed: int, stats: VecNormalizeStats | None) -> Any:
    """SB3 training envs seeded ``seed``: ``make_vec_env`` of single envs or the native vector env, normalized as planned."""
    venv: Any
    if plan.vector:
        if plan.hp.env_wrappers:
            raise ValueError(
                f"env_wrapper {plan.hp.env_wrappers!r} applies to single envs; train without vector"
            )
        venv = _native_vec_env(plan, seed)
    else:
        from stable_baselines3.common.env_util import make_vec_env

        wrapper: Any = None
        if plan.safety_filter or plan.hp.env_wrappers:
            wrapper = functools.partial(
                _wrap_training_env, safety_filter=plan.safety_filter, wrappers=plan.hp.env_wrappers
            )
        venv = make_vec_env(
            plan.env_id,
            n_envs=plan.hp.n_envs,
            seed=seed,
            env_kwargs=plan.env_kwargs or None,
            wrapper_class=wrapper,
        )
    if stats is not None:
        return stats.wrap(venv)
    if plan.hp.normalize is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        return VecNormalize(venv, **plan.hp.normalize)
    return venv


def _quiet_logger(model: Any, plan: RunPlan) -> None:
    """TensorBoard under ``run_dir/tb`` when installed; otherwise no logger output (and no ``SB3-*`` folder in the temporary directory)."""
    from stable_baselines3.common.logger import Logger, configure

    if importlib.util.find_spec("tensorboard") is not None:
        model.set_logger(configure(str(plan.run_dir / "tb" / plan.algo), ["tensorboard"]))
    else:
        model.set_logger(Logger(folder=None, output_formats=[]))


def _fresh_model(plan: RunPlan) -> Any:
    """Envs and PPO for step 0; any complaint about the env kwargs or hyperparameters is a ValueError."""
    from fts_gym.training.warm_start import warm_model

    if plan.init is not None:
        return warm_model(plan, _training_class(plan), lambda stats: _make_env(plan, plan.seed, stats))
    try:
        venv = _make_env(plan, plan.seed, None)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"env {plan.env_id} with env_kwargs {plan.env_kwargs!r}: {exc}") from None
    try:
        model = _training_class(plan)(
            env=venv, seed=plan.seed, verbose=0, device="cpu", **plan.hp.algo_kwargs
        )
    except (ValueError, TypeError, AssertionError) as exc:
        venv.close()
        raise ValueError(
            f"hyperparameters of {plan.env_id} rejected by {algorithm(plan.algo).class_name}: {exc}"
        ) from None
    return model


#: The arrays of an SB3 ``ReplayBuffer`` saved with an off-policy checkpoint (rows ``[:pos]`` unless full).
REPLAY_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def replay_buffer_bytes(buffer: Any) -> bytes:
    """An SB3 ``ReplayBuffer`` as an uncompressed npz of plain arrays (its filled rows, ``pos`` and ``full``)."""
    rows = buffer.buffer_size if buffer.full else buffer.pos
    arrays: dict[str, Any] = {
        name: np.ascontiguousarray(getattr(buffer, name)[:rows]) for name in REPLAY_ARRAYS
    }
    arrays.update(pos=np.int64(buffer.pos), full=np.bool_(buffer.full))
    out = io.BytesIO()
    np.savez(out, **arrays)
    return out.getvalue()


def restore_replay_buffer(buffer: Any, path: Any) -> None:
    """Fill a fresh SB3 ``ReplayBuffer`` from :func:`replay_buffer_bytes`' file (``allow_pickle=False``).

    Raises
    ------
    ValueError
        The file's arrays do not fit the buffer (another buffer size, space or env count).
    """
    with np.load(path, allow_pickle=False) as data:
        pos, full = int(data["pos"]), bool(data["full"])
        rows = buffer.buffer_size if full else pos
        for name in REPLAY_ARRAYS:
            target, saved = getattr(buffer, name), data[name]
            if saved.shape != (rows, *target.shape[1:]) or saved.dtype != target.dtype:
                raise ValueError(
                    f"replay buffer {str(path)!r}: {name} has shape {saved.shape} {saved.dtype}, "
                    f"expected {(rows, *target.shape[1:])} {target.dtype}"
                )
            target[:rows] = saved
    buffer.pos, buffer.full = pos, full


def model_from_checkpoint(plan: RunPlan, checkpoint: Checkpoint) -> Any:
    """Load a checkpoint the same way at every segment start and on ``--resume``."""
    stats = (
        VecNormalizeStats.load(checkpoint.vecnormalize_path)
        if checkpoint.vecnormalize_path.is_file()
        else None
    )
    segment_seed = plan.seed + checkpoint.num_timesteps
    venv = _make_env(plan, segment_seed, stats)
    model = load_model(  # every cloudpickled entry of the zip replaced by a trusted one (never unpickled)
        checkpoint.model_path,
        plan.algo,
        plan.hp,
        venv.observation_space,
        venv.action_space,
        model_class=_training_class(plan),
        env=venv,
    )
    if plan.init is not None:  # the regularizer's samples are the dataset's, not saved with the model
        model.set_teacher_data(plan.init.transitions.observations, plan.init.transitions.labels)
    if checkpoint.has_replay_buffer and getattr(model, "replay_buffer", None) is not None:
        restore_replay_buffer(model.replay_buffer, checkpoint.replay_buffer_path)
    model.num_timesteps = checkpoint.num_timesteps
    model.set_random_seed(segment_seed)
    window = model._stats_window_size
    model.ep_info_buffer = deque(checkpoint.state.get("ep_info_buffer", []), maxlen=window)
    model.ep_success_buffer = deque(checkpoint.state.get("ep_success_buffer", []), maxlen=window)
    return model


@dataclass
class Session:
    """A model ready to train, with the record a checkpoint carries."""

    plan: RunPlan
    model: Any
    curve: list[dict[str, float]]
    wall_time: float
    resumed_from: int | None


def _ready(session: Session) -> Session:
    session.model.budget = session.plan.total
    _quiet_logger(session.model, session.plan)
    return session


def start_or_resume(plan: RunPlan, log: Callable[[str], None] | None = None) -> Session:
    """Build the model (fresh or from ``plan.start``), then write ``config.json``: nothing is written if building fails."""
    say = log or (lambda message: None)
    start = plan.start
    if start is None:
        model = _fresh_model(plan)
        clear_for_fresh_start(plan.run_dir)
        plan.run_dir.mkdir(parents=True, exist_ok=True)
        if getattr(model, "bc_result", None) is not None:  # a warm start: its starting point, for evaluation
            model.bc_result.save(plan.run_dir / "bc")
        atomic_write_json(plan.run_dir / "config.json", dict(plan.base_state, hyperparams=plan.raw))
        say(
            f"{plan.env_id} seed {plan.seed}: training for {plan.total} steps ({plan.hp.n_envs} envs) into {plan.run_dir}"
        )
        return _ready(Session(plan, model, [], 0.0, None))
    model = model_from_checkpoint(plan, start)
    remove_stale_partials(plan.run_dir)
    atomic_write_json(plan.run_dir / "config.json", dict(plan.base_state, hyperparams=plan.raw))
    say(
        f"{plan.env_id} seed {plan.seed}: resuming from {start.path.name} ({start.num_timesteps} of {plan.total} steps)"
    )
    session = Session(
        plan,
        model,
        list(start.state.get("curve", [])),
        float(start.state.get("wall_time", 0.0)),
        start.num_timesteps,
    )
    return _ready(session)


# ---------------------------------------------------------------------- 3. train
#: Env steps between learning-curve rows of an off-policy learner (PPO: one row per rollout).
OFF_POLICY_CURVE_INTERVAL = 2048


def _curve_callback(curve: list[dict[str, float]], interval: int = 1) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class _Curve(BaseCallback):
        """Record the training episodes' mean return, length and success at a rollout end every ``interval`` steps."""

        def _on_rollout_end(self) -> None:
            steps = int(self.model.num_timesteps)
            if curve and steps // interval <= int(curve[-1]["num_timesteps"]) // interval:
                return
            infos = list(self.model.ep_info_buffer or [])
            successes = list(self.model.ep_success_buffer or [])
            curve.append(
                {
                    "num_timesteps": int(self.model.num_timesteps),
                    "episodes": len(infos),
                    "ep_return_mean": float(np.mean([e["r"] for e in infos])) if infos else float("nan"),
                    "ep_length_mean": float(np.mean([e["l"] for e in infos])) if infos else float("nan"),
                    "success_rate": float(np.mean(successes)) if successes else float("nan"),
                }
            )

        def _on_step(self) -> bool:
            return True

    return _Curve()


def _checkpoint_state(session: Session) -> dict[str, Any]:
    model = session.model
    return dict(
        session.plan.base_state,
        status="checkpoint",
        num_timesteps=int(model.num_timesteps),
        curve=list(session.curve),
        wall_time=session.wall_time,
        ep_info_buffer=[{k: float(v) for k, v in e.items()} for e in (model.ep_info_buffer or [])],
        ep_success_buffer=[bool(s) for s in (model.ep_success_buffer or [])],
    )


def _save(session: Session) -> Checkpoint:
    buffer = io.BytesIO()
    session.model.save(buffer)
    vecnorm = session.model.get_vec_normalize_env()
    stats = VecNormalizeStats.from_vecnormalize(vecnorm).to_bytes() if vecnorm is not None else None
    replay = getattr(session.model, "replay_buffer", None)
    state = _checkpoint_state(session)
    path = save_checkpoint(
        session.plan.run_dir,
        buffer.getvalue(),
        stats,
        state,
        None if replay is None else replay_buffer_bytes(replay),
    )
    return Checkpoint(path, state["num_timesteps"], dict(state))


def run_segments(session: Session, log: Callable[[str], None] | None = None) -> Checkpoint:
    """Train to the budget, one segment (``plan.every`` steps) at a time; return the last checkpoint."""
    say = log or (lambda message: None)
    plan = session.plan
    while True:
        done = int(session.model.num_timesteps)
        end = min(plan.total, (done // plan.every + 1) * plan.every)
        started = time.perf_counter()
        session.model.learn(
            total_timesteps=end - done,
            callback=_curve_callback(
                session.curve, 1 if algorithm(plan.algo).on_policy else OFF_POLICY_CURVE_INTERVAL
            ),
            reset_num_timesteps=False,
            progress_bar=plan.progress_bar,
            tb_log_name=plan.algo,
        )
        session.wall_time += time.perf_counter() - started
        checkpoint = _save(session)
        if getattr(session.model, "replay_buffer", None) is not None:  # a resume starts from the newest only
            drop_replay_buffers(plan.run_dir, keep_steps=checkpoint.num_timesteps)
        say(f"checkpoint {checkpoint.path.name} ({checkpoint.num_timesteps} steps)")
        session.model.get_env().close()
        if checkpoint.num_timesteps >= plan.total:
            return checkpoint
        session.model = model_from_checkpoint(plan, checkpoint)
        _ready(session)
