"""Steps 2 and 3 of :func:`fts_gym.training.train.train`: build the model, then train it segment by segment.

Every segment after the first starts from the checkpoint just written, exactly
as ``--resume`` does (:func:`model_from_checkpoint`), so an interrupted and
resumed run is the uninterrupted run bit for bit.
"""

from __future__ import annotations

import functools
import importlib.util
import io
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fts_gym._io import atomic_write_json
from fts_gym.training.rundir import Checkpoint, clear_for_fresh_start, remove_stale_partials, save_checkpoint
from fts_gym.training.vecnorm import VecNormalizeStats

if TYPE_CHECKING:
    from fts_gym.training.train import RunPlan


# ---------------------------------------------------------------------- 2. start or resume
@functools.lru_cache(maxsize=1)
def _ppo_class() -> Any:
    """PPO whose schedules see the whole budget while ``learn`` runs one segment."""
    from stable_baselines3 import PPO

    class BudgetPPO(PPO):
        budget: int | None = None

        def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
            super()._update_current_progress_remaining(num_timesteps, self.budget or total_timesteps)

        def _excluded_save_params(self) -> list[str]:
            return [*super()._excluded_save_params(), "budget"]

    return BudgetPPO


def _make_env(plan: RunPlan, seed: int, stats: VecNormalizeStats | None) -> Any:
    """SB3 training envs seeded ``seed``: ``make_vec_env`` of single envs or the native vector env, normalized as planned."""
    venv: Any
    if plan.vector:
        from stable_baselines3.common.vec_env import VecMonitor

        from fts_gym.sb3 import make_sb3_vec_env

        venv = VecMonitor(make_sb3_vec_env(plan.env_id, n_envs=plan.hp.n_envs, seed=seed, **plan.env_kwargs))
    else:
        from stable_baselines3.common.env_util import make_vec_env

        venv = make_vec_env(plan.env_id, n_envs=plan.hp.n_envs, seed=seed, env_kwargs=plan.env_kwargs or None)
    if stats is not None:
        return stats.wrap(venv)
    if plan.hp.normalize is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        return VecNormalize(venv, **plan.hp.normalize)
    return venv


def _quiet_logger(model: Any, plan: RunPlan) -> None:
    """TensorBoard under ``run_dir/tb`` when installed; otherwise no logger output (and no ``/tmp/SB3-*`` folder)."""
    from stable_baselines3.common.logger import Logger, configure

    if importlib.util.find_spec("tensorboard") is not None:
        model.set_logger(configure(str(plan.run_dir / "tb" / "ppo"), ["tensorboard"]))
    else:
        model.set_logger(Logger(folder=None, output_formats=[]))


def _fresh_model(plan: RunPlan) -> Any:
    """Envs and PPO for step 0; any complaint about the env kwargs or hyperparameters is a ValueError."""
    try:
        venv = _make_env(plan, plan.seed, None)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"env {plan.env_id} with env_kwargs {plan.env_kwargs!r}: {exc}") from None
    try:
        model = _ppo_class()(env=venv, seed=plan.seed, verbose=0, device="cpu", **plan.hp.algo_kwargs)
    except (ValueError, TypeError, AssertionError) as exc:
        venv.close()
        raise ValueError(f"hyperparameters of {plan.env_id} rejected by PPO: {exc}") from None
    return model


def model_from_checkpoint(plan: RunPlan, checkpoint: Checkpoint) -> Any:
    """Load a checkpoint the same way at every segment start and on ``--resume``."""
    stats = (
        VecNormalizeStats.load(checkpoint.vecnormalize_path)
        if checkpoint.vecnormalize_path.is_file()
        else None
    )
    segment_seed = plan.seed + checkpoint.num_timesteps
    venv = _make_env(plan, segment_seed, stats)
    model = _ppo_class().load(str(checkpoint.model_path), env=venv, device="cpu")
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
def _curve_callback(curve: list[dict[str, float]]) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class _Curve(BaseCallback):
        """Record the training episodes' mean return, length and success at each rollout end."""

        def _on_rollout_end(self) -> None:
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
    state = _checkpoint_state(session)
    path = save_checkpoint(session.plan.run_dir, buffer.getvalue(), stats, state)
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
            callback=_curve_callback(session.curve),
            reset_num_timesteps=False,
            progress_bar=plan.progress_bar,
            tb_log_name="ppo",
        )
        session.wall_time += time.perf_counter() - started
        checkpoint = _save(session)
        say(f"checkpoint {checkpoint.path.name} ({checkpoint.num_timesteps} steps)")
        session.model.get_env().close()
        if checkpoint.num_timesteps >= plan.total:
            return checkpoint
        session.model = model_from_checkpoint(plan, checkpoint)
        _ready(session)
