"""Train PPO on an fts_gym env with crash-safe checkpoints and ``--resume``.

Run directory layout (``run_dir = out / <env name> / seed_<S>``)::

    config.json                 env id, algo, seed, total_timesteps, raw hyperparameters
    checkpoints/step_<N>/       model.zip, vecnormalize.pkl, state.json   (one per checkpoint)
    model.zip, vecnormalize.pkl the final model and its VecNormalize statistics
    state.json                  {"status": "done", "num_timesteps": ..., "curve": [...], ...}
    curve.csv                   learning curve: training-episode return and success per rollout
    tb/                         TensorBoard logs (only when tensorboard is installed)

Every file is written atomically (temporary file + ``os.replace``) and a
checkpoint directory appears under its final name only once all three files
are complete (it is built as ``.tmp_step_<N>`` and renamed), so a run killed at
any moment, even with ``SIGKILL``, leaves only complete checkpoints behind.
``state.json`` is written last and marks completion.

Checkpoints are taken at the start of a rollout, when the model has trained on
every step counted in ``num_timesteps``; resuming loads the newest one and calls
``learn(total - num_timesteps, reset_num_timesteps=False)``, so the step count,
the learning-rate schedule and the VecNormalize statistics continue where the
checkpoint left them.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import math
import os
import pickle
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym._io import atomic_write_bytes, atomic_write_json, atomic_write_text, fsync_dir
from fts_gym._text import short_name
from fts_gym.training.hyperparams import Hyperparams, interpret, raw_hyperparams

ALGOS = ("ppo",)
#: Budget of ``--quick`` (env steps per run, rounded up to whole rollouts).
QUICK_TIMESTEPS = 60_000
#: Checkpoints per run when no interval is given.
DEFAULT_CHECKPOINTS = 10
CURVE_FIELDS = ("num_timesteps", "episodes", "ep_return_mean", "ep_length_mean", "success_rate")


class NothingToResume(ValueError):
    """``resume=True`` but the run directory holds no complete checkpoint."""


def run_dir_for(out: str | os.PathLike[str], env_id: str, seed: int) -> Path:
    """The run directory of ``env_id`` and ``seed`` under ``out``."""
    return Path(out) / short_name(env_id) / f"seed_{seed}"


def round_to_rollouts(timesteps: int, rollout_size: int) -> int:
    """Smallest multiple of ``rollout_size`` that is >= ``timesteps`` (PPO only stops between rollouts)."""
    return max(1, math.ceil(timesteps / rollout_size)) * rollout_size


@dataclass
class Checkpoint:
    """A complete checkpoint (or the final model) on disk."""

    path: Path
    num_timesteps: int
    state: dict[str, Any]

    @property
    def model_path(self) -> Path:
        return self.path / "model.zip"

    @property
    def vecnormalize_path(self) -> Path:
        return self.path / "vecnormalize.pkl"


@dataclass
class TrainResult:
    """Outcome of :func:`train`."""

    run_dir: Path
    env_id: str
    seed: int
    num_timesteps: int
    total_timesteps: int
    wall_time: float
    resumed_from: int | None
    curve: list[dict[str, float]] = field(default_factory=list)

    @property
    def model_path(self) -> Path:
        return self.run_dir / "model.zip"

    @property
    def vecnormalize_path(self) -> Path:
        return self.run_dir / "vecnormalize.pkl"


# ---------------------------------------------------------------------- checkpoints on disk
def _read_state(path: Path) -> dict[str, Any] | None:
    import json

    try:
        state = json.loads((path / "state.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(state, dict) or not isinstance(state.get("num_timesteps"), int):
        return None
    if not (path / "model.zip").is_file():
        return None
    return state


def list_checkpoints(run_dir: str | os.PathLike[str]) -> list[Checkpoint]:
    """Complete checkpoints of a run (``checkpoints/step_*`` with a valid ``state.json``), oldest first."""
    root = Path(run_dir) / "checkpoints"
    found: list[Checkpoint] = []
    if root.is_dir():
        for path in root.iterdir():
            if not path.is_dir() or not path.name.startswith("step_"):
                continue
            state = _read_state(path)
            if state is not None:
                found.append(Checkpoint(path, state["num_timesteps"], state))
    return sorted(found, key=lambda c: c.num_timesteps)


def final_model(run_dir: str | os.PathLike[str]) -> Checkpoint | None:
    """The finished model of a run, or ``None`` if training has not completed."""
    state = _read_state(Path(run_dir))
    if state is None or state.get("status") != "done":
        return None
    return Checkpoint(Path(run_dir), state["num_timesteps"], state)


def newest_checkpoint(run_dir: str | os.PathLike[str]) -> Checkpoint | None:
    """The complete checkpoint or final model with the most steps, or ``None``."""
    candidates = list_checkpoints(run_dir)
    done = final_model(run_dir)
    if done is not None:
        candidates.append(done)
    return max(candidates, key=lambda c: c.num_timesteps) if candidates else None


def _model_bytes(model: Any) -> bytes:
    buffer = io.BytesIO()
    model.save(buffer)
    return buffer.getvalue()


def _write_model_files(directory: Path, model: Any, state: dict[str, Any]) -> None:
    atomic_write_bytes(directory / "model.zip", _model_bytes(model))
    vecnorm = model.get_vec_normalize_env()
    if vecnorm is not None:
        atomic_write_bytes(directory / "vecnormalize.pkl", pickle.dumps(vecnorm))
    atomic_write_json(directory / "state.json", state)


def save_checkpoint(run_dir: Path, model: Any, state: dict[str, Any]) -> Path:
    """Write ``checkpoints/step_<N>`` (built under a temporary name, then renamed)."""
    root = run_dir / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step_{model.num_timesteps:010d}"
    if final.exists():
        return final
    tmp = root / f".tmp_step_{model.num_timesteps:010d}_{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    _write_model_files(tmp, model, state)
    fsync_dir(tmp)
    os.rename(tmp, final)
    fsync_dir(root)
    return final


def write_curve_csv(path: Path, curve: list[dict[str, float]]) -> None:
    """Write the learning curve (one row per rollout) atomically."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=CURVE_FIELDS, lineterminator="\n")
    writer.writeheader()
    for row in curve:
        writer.writerow({k: row.get(k) for k in CURVE_FIELDS})
    atomic_write_text(path, text.getvalue())


# ---------------------------------------------------------------------- the callback
def _make_callback(
    run_dir: Path,
    every: int,
    next_at: int,
    curve: list[dict[str, float]],
    base_state: dict[str, Any],
    wall_offset: float,
    log: Callable[[str], None],
) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class _CheckpointAndCurve(BaseCallback):
        """Checkpoint at rollout start (the model has trained on all counted steps); record the curve at rollout end."""

        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.next_at = next_at
            self.started = time.perf_counter()

        def state(self) -> dict[str, Any]:
            return dict(
                base_state,
                num_timesteps=int(self.model.num_timesteps),
                curve=list(curve),
                wall_time=wall_offset + time.perf_counter() - self.started,
            )

        def _on_rollout_start(self) -> None:
            if self.model.num_timesteps >= self.next_at and self.model.num_timesteps > 0:
                path = save_checkpoint(run_dir, self.model, dict(self.state(), status="checkpoint"))
                write_curve_csv(run_dir / "curve.csv", curve)
                log(f"checkpoint {path.name} ({self.model.num_timesteps} steps)")
                while self.next_at <= self.model.num_timesteps:
                    self.next_at += every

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

    return _CheckpointAndCurve()


# ---------------------------------------------------------------------- train
def _make_env(
    env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any] | None, vector: bool = False
) -> Any:
    """SB3 training envs: ``make_vec_env`` of single envs, or the native vector env through the adapter."""
    if vector:
        from stable_baselines3.common.vec_env import VecMonitor

        from fts_gym.sb3 import make_sb3_vec_env

        return VecMonitor(make_sb3_vec_env(env_id, n_envs=n_envs, seed=seed, **(env_kwargs or {})))
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs or None)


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
) -> TrainResult:
    """Train (or resume training) PPO on ``env_id`` and save the model beside its VecNormalize statistics.

    Parameters
    ----------
    env_id : str
        A registered fts_gym id.
    algo : {"ppo"}
        The algorithm (only PPO is configured).
    timesteps : int, optional
        Total env steps; default ``n_timesteps`` of the hyperparameter file, or
        :data:`QUICK_TIMESTEPS` with ``quick``. Rounded up to whole rollouts
        (``n_steps * n_envs``).
    seed : int
        Seed of PPO and of the training envs.
    out : path-like
        Parent directory; the run lives in ``out/<env name>/seed_<seed>``.
    resume : bool
        Continue from the newest complete checkpoint of an interrupted run
        (a finished run with the same total is returned as is).
    quick : bool
        Small budget for smoke tests.
    hyperparams_path : path-like, optional
        The rl-zoo3 YAML file (default ``train/hyperparams/ppo.yml``).
    hyperparams : dict, optional
        Raw entry overriding single keys of the file's entry for ``env_id``.
    checkpoint_every : int, optional
        Env steps between checkpoints (default: about :data:`DEFAULT_CHECKPOINTS` per run).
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

    Returns
    -------
    TrainResult

    Raises
    ------
    ValueError
        Unknown env or algo, a bad budget, an existing run without ``resume``.
    NothingToResume
        ``resume`` with no complete checkpoint in the run directory.
    """
    import torch

    from fts_gym import ENV_IDS

    say = log or (lambda message: None)
    if env_id not in ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; choose one of: {', '.join(ENV_IDS)}")
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose one of: {', '.join(ALGOS)}")
    if timesteps is not None and (
        isinstance(timesteps, bool) or not isinstance(timesteps, (int, np.integer)) or timesteps < 1
    ):
        raise ValueError(f"timesteps must be a whole number >= 1, got {timesteps!r}")
    if checkpoint_every is not None and checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be >= 1, got {checkpoint_every!r}")
    torch.set_num_threads(1)
    run_dir = run_dir_for(out, env_id, seed)

    start: Checkpoint | None = None
    if resume:
        start = newest_checkpoint(run_dir)
        if start is None:
            raise NothingToResume(
                f"nothing to resume in {str(run_dir)!r}: no complete checkpoint (train without --resume first)"
            )
        import json

        config = json.loads((run_dir / "config.json").read_text())
        raw = config["hyperparams"]
    else:
        if (run_dir / "config.json").exists() or list_checkpoints(run_dir):
            raise ValueError(
                f"run directory {str(run_dir)!r} already holds a run; pass --resume to continue it or choose another --out"
            )
        raw = raw_hyperparams(env_id, hyperparams_path)
        raw.update(hyperparams or {})
    hp: Hyperparams = interpret(raw, where=f"hyperparameters of {env_id}")
    requested = (
        timesteps
        if timesteps is not None
        else (QUICK_TIMESTEPS if quick else (start.state["total_timesteps"] if start else hp.n_timesteps))
    )
    total = round_to_rollouts(int(requested), hp.rollout_size)
    every = checkpoint_every or max(
        hp.rollout_size, round_to_rollouts(total // DEFAULT_CHECKPOINTS, hp.rollout_size)
    )

    if start is not None:
        vector = bool(start.state.get("vector", vector))
    base_state = {
        "env_id": env_id,
        "algo": algo,
        "seed": seed,
        "total_timesteps": total,
        "env_kwargs": env_kwargs or {},
        "vector": vector,
    }
    if start is not None and start.num_timesteps >= total:
        if final_model(run_dir) is None or final_model(run_dir).num_timesteps != start.num_timesteps:  # type: ignore[union-attr]
            _finish(run_dir, start, base_state)
        say(f"{env_id} seed {seed}: already trained for {start.num_timesteps} steps")
        return TrainResult(
            run_dir,
            env_id,
            seed,
            start.num_timesteps,
            total,
            float(start.state.get("wall_time", 0.0)),
            start.num_timesteps,
            list(start.state.get("curve", [])),
        )

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    tensorboard_log = str(run_dir / "tb") if importlib.util.find_spec("tensorboard") is not None else None
    if start is None:
        run_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_json(run_dir / "config.json", dict(base_state, hyperparams=raw, total_timesteps=total))
        venv = _make_env(env_id, hp.n_envs, seed, env_kwargs, vector)
        if hp.normalize is not None:
            venv = VecNormalize(venv, **hp.normalize)
        model = PPO(
            env=venv, seed=seed, verbose=0, device="cpu", tensorboard_log=tensorboard_log, **hp.algo_kwargs
        )
        curve: list[dict[str, float]] = []
        wall_offset, done_steps = 0.0, 0
        say(f"{env_id} seed {seed}: training for {total} steps ({hp.n_envs} envs) into {run_dir}")
    else:
        # Fresh env seeds on resume (the checkpoint's step count makes them reproducible).
        venv = _make_env(
            env_id, hp.n_envs, seed + start.num_timesteps, start.state.get("env_kwargs") or env_kwargs, vector
        )
        if start.vecnormalize_path.is_file():
            venv = VecNormalize.load(str(start.vecnormalize_path), venv)
            venv.training = True
        model = PPO.load(str(start.model_path), env=venv, device="cpu", tensorboard_log=tensorboard_log)
        model.num_timesteps = start.num_timesteps
        curve = list(start.state.get("curve", []))
        wall_offset, done_steps = float(start.state.get("wall_time", 0.0)), start.num_timesteps
        atomic_write_json(run_dir / "config.json", dict(base_state, hyperparams=raw))
        say(f"{env_id} seed {seed}: resuming from {start.path.name} ({start.num_timesteps} of {total} steps)")

    next_at = (done_steps // every + 1) * every
    callback = _make_callback(run_dir, every, next_at, curve, base_state, wall_offset, say)
    model.learn(
        total_timesteps=total - done_steps,
        callback=callback,
        reset_num_timesteps=start is None,
        progress_bar=progress_bar,
        tb_log_name="ppo",
    )
    state = dict(callback.state(), status="checkpoint")
    path = save_checkpoint(run_dir, model, state)
    final = Checkpoint(path, int(model.num_timesteps), state)
    _finish(run_dir, final, base_state)
    venv.close()
    say(f"{env_id} seed {seed}: done, {model.num_timesteps} steps in {state['wall_time']:.0f} s")
    return TrainResult(
        run_dir,
        env_id,
        seed,
        int(model.num_timesteps),
        total,
        float(state["wall_time"]),
        start.num_timesteps if start else None,
        curve,
    )


def _finish(run_dir: Path, checkpoint: Checkpoint, base_state: dict[str, Any]) -> None:
    """Copy a checkpoint to the run's final files (model and statistics first, ``state.json`` last)."""
    atomic_write_bytes(run_dir / "model.zip", checkpoint.model_path.read_bytes())
    if checkpoint.vecnormalize_path.is_file():
        atomic_write_bytes(run_dir / "vecnormalize.pkl", checkpoint.vecnormalize_path.read_bytes())
    write_curve_csv(run_dir / "curve.csv", list(checkpoint.state.get("curve", [])))
    atomic_write_json(
        run_dir / "state.json",
        dict(checkpoint.state, **base_state, status="done", num_timesteps=checkpoint.num_timesteps),
    )


def stderr_log(message: str) -> None:
    """Default ``log`` of the CLI: one line on stderr."""
    print(message, file=sys.stderr, flush=True)
