"""A training run on disk: checkpoints, the finished model, and how to tell them complete.

Run directory layout (``run_dir = out / <env name> / seed_<S>``)::

    config.json                 env id, algo, seed, total_timesteps, raw hyperparameters
    checkpoints/step_<N>/       model.zip, vecnormalize.npz, state.json   (one per checkpoint;
                                SAC's also replay_buffer.npz, its replay buffer as plain arrays)
    model.zip, vecnormalize.npz the final model and its VecNormalize statistics
    state.json                  {"status": "done", "num_timesteps": ..., "files": {name: sha256}, ...}
    curve.csv                   learning curve: training-episode return and success per rollout

An off-policy run keeps a replay buffer only where a resume can start: in its newest
checkpoint while it trains (each new checkpoint removes the previous one's,
:func:`drop_replay_buffers`), and in no checkpoint once it is finished, unless it was
trained with ``keep_replay_buffer`` (then its last checkpoint keeps it, so the run can be
extended to a larger budget exactly). Evaluation, checkpoint selection and export read only
the models and statistics. A checkpoint whose buffer was removed records
``"replay_buffer": "removed"`` in its ``state.json``, and an off-policy run is not resumed
from it. Measured with SAC's LinearSystem entry (80k steps, 10 checkpoints;
``fts-gym train --env LinearSystem-v0 --algo sac``): the finished run holds 2.95 MB (ten
checkpoints of about 0.25 MB of model each), against 25.9 MB when every checkpoint kept its buffer
(22.9 MB of buffers: 52 bytes a transition, 4.2 MB in the last checkpoint, the part
``keep_replay_buffer`` keeps); the final model's weights are the same either way.

Runs of other learners than plain PPO live in ``out / <env name> / <learner> / seed_<S>``
(``<learner>`` such as ``sac`` or ``ppo+filter``).

Every file is written atomically (temporary file, fsync, ``os.replace``). A
checkpoint is built as ``checkpoints/.tmp_step_<N>_<pid>`` and renamed when
complete. Each ``state.json`` (written last) records the SHA-256 of the model,
statistics and replay buffer beside it, and a checkpoint or final model counts only when those
digests match, so files from different steps (a kill while the final files are
copied) are never paired: such a run is simply not finished, and ``--resume``
finishes it again from its newest checkpoint.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fts_gym.core.io import (
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    fsync_dir,
    remove_stale_tmp,
)
from fts_gym.core.text import short_name
from fts_gym.training.hyperparams import hyperparams_digest
from fts_gym.training.vecnorm import STATS_FILE

CURVE_FIELDS = ("num_timesteps", "episodes", "ep_return_mean", "ep_length_mean", "success_rate")
#: Files of a finished run that a fresh start removes (a stale, unverifiable run).
#: An off-policy checkpoint's replay buffer (npz of plain arrays, never pickled; see ``session``).
REPLAY_FILE = "replay_buffer.npz"
#: Files of a finished run that a fresh start removes (a stale, unverifiable run).
FINAL_FILES = ("state.json", "model.zip", STATS_FILE, REPLAY_FILE, "curve.csv", "vecnormalize.pkl")
#: The files a ``state.json`` may vouch for.
DIGESTED_FILES = ("model.zip", STATS_FILE, REPLAY_FILE)
#: ``state.json`` key and value of a checkpoint whose replay buffer was removed (:func:`drop_replay_buffers`).
REPLAY_STATE_KEY, REPLAY_REMOVED = "replay_buffer", "removed"


def run_dir_for(out: str | os.PathLike[str], env_id: str, seed: int, learner: str = "ppo") -> Path:
    """The run directory of ``env_id``, ``seed`` and ``learner`` under ``out`` (PPO's without a learner level)."""
    base = Path(out) / short_name(env_id)
    return (base if learner == "ppo" else base / learner) / f"seed_{seed}"


def round_to_rollouts(timesteps: int, rollout_size: int) -> int:
    """Smallest multiple of ``rollout_size`` that is >= ``timesteps`` (PPO only stops between rollouts)."""
    return max(1, math.ceil(timesteps / rollout_size)) * rollout_size


def sha256(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


@dataclass
class Checkpoint:
    """A complete checkpoint (or the final model) on disk, its digests verified."""

    path: Path
    num_timesteps: int
    state: dict[str, Any]

    @property
    def model_path(self) -> Path:
        """``model.zip`` of this checkpoint."""
        return self.path / "model.zip"

    @property
    def vecnormalize_path(self) -> Path:
        """``vecnormalize.npz`` of this checkpoint (absent when training did not normalize)."""
        return self.path / STATS_FILE

    @property
    def replay_buffer_path(self) -> Path:
        """``replay_buffer.npz`` of an off-policy checkpoint (absent for PPO and in the final files)."""
        return self.path / REPLAY_FILE

    @property
    def has_replay_buffer(self) -> bool:
        """The checkpoint holds its replay buffer (not removed by :func:`drop_replay_buffers`)."""
        return self.state.get(REPLAY_STATE_KEY) != REPLAY_REMOVED and self.replay_buffer_path.is_file()


def read_verified_state(path: Path) -> dict[str, Any] | None:
    """``state.json`` of a checkpoint or run directory if it and every file it lists are intact, else ``None``."""
    try:
        state = json.loads((path / "state.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(state, dict) or not isinstance(state.get("num_timesteps"), int):
        return None
    files = state.get("files")
    if not isinstance(files, dict) or "model.zip" not in files:
        return None
    for name, digest in files.items():
        if name not in DIGESTED_FILES:
            return None
        try:
            if sha256((path / name).read_bytes()) != digest:
                return None
        except OSError:
            return None
    # A removed buffer's file may outlive the state.json that dropped it (a kill in between).
    unlisted = (STATS_FILE,) if state.get(REPLAY_STATE_KEY) == REPLAY_REMOVED else (STATS_FILE, REPLAY_FILE)
    if any(name not in files and (path / name).exists() for name in unlisted):
        return None
    return state


def list_checkpoints(run_dir: str | os.PathLike[str]) -> list[Checkpoint]:
    """Complete checkpoints of a run (``checkpoints/step_*`` with verified digests), oldest first."""
    root = Path(run_dir) / "checkpoints"
    found: list[Checkpoint] = []
    if root.is_dir():
        for path in root.iterdir():
            state = read_verified_state(path) if path.name.startswith("step_") else None
            if state is not None:
                found.append(Checkpoint(path, state["num_timesteps"], state))
    return sorted(found, key=lambda c: c.num_timesteps)


def final_model(run_dir: str | os.PathLike[str]) -> Checkpoint | None:
    """The finished model of a run, or ``None`` if training has not completed (or its files do not match)."""
    state = read_verified_state(Path(run_dir))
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


def _write_files(
    directory: Path,
    model_zip: bytes,
    stats: bytes | None,
    state: dict[str, Any],
    replay: bytes | None = None,
) -> None:
    """Model, statistics, replay buffer, then ``state.json`` with their digests (the last write marks completion)."""
    atomic_write_bytes(directory / "model.zip", model_zip)
    files = {"model.zip": sha256(model_zip)}
    for name, data in ((STATS_FILE, stats), (REPLAY_FILE, replay)):
        if data is not None:
            atomic_write_bytes(directory / name, data)
            files[name] = sha256(data)
        elif (directory / name).exists():
            (directory / name).unlink()
    atomic_write_json(directory / "state.json", dict(state, files=files))


def save_checkpoint(
    run_dir: Path,
    model_zip: bytes,
    stats: bytes | None,
    state: dict[str, Any],
    replay: bytes | None = None,
) -> Path:
    """Write ``checkpoints/step_<N>`` (built under a temporary name, then renamed into place)."""
    root = run_dir / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step_{state['num_timesteps']:010d}"
    tmp = root / f".tmp_step_{state['num_timesteps']:010d}_{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    _write_files(tmp, model_zip, stats, state, replay)
    fsync_dir(tmp)
    if final.exists():  # an unverifiable leftover of the same step (verified ones are never rewritten)
        shutil.rmtree(final)
    os.rename(tmp, final)
    fsync_dir(root)
    return final


def finish(run_dir: Path, checkpoint: Checkpoint, extra: dict[str, Any]) -> Checkpoint:
    """Copy a checkpoint to the run's final files; ``state.json`` (status done, digests) is removed first and written last.

    The final files never hold a replay buffer (evaluation does not need it; a resume continues
    from the checkpoint, whose buffer :func:`drop_replay_buffers` removes unless it is kept).
    """
    (run_dir / "state.json").unlink(missing_ok=True)
    fsync_dir(run_dir)
    stats = checkpoint.vecnormalize_path.read_bytes() if checkpoint.vecnormalize_path.is_file() else None
    write_curve_csv(run_dir / "curve.csv", list(checkpoint.state.get("curve", [])))
    state = dict(checkpoint.state, **extra, status="done", num_timesteps=checkpoint.num_timesteps)
    state.pop("files", None)
    state.pop(REPLAY_STATE_KEY, None)
    _write_files(run_dir, checkpoint.model_path.read_bytes(), stats, state)
    fsync_dir(run_dir)
    done = final_model(run_dir)
    if done is None:  # pragma: no cover - only if the disk changed the bytes under us
        raise OSError(f"the final files of {str(run_dir)!r} do not match their digests after writing")
    return done


def drop_replay_buffers(run_dir: str | os.PathLike[str], keep_steps: int | None = None) -> int:
    """Remove the replay buffers of a run's checkpoints, except the one at ``keep_steps`` steps; the bytes freed.

    Each checkpoint's ``state.json`` is rewritten first (without the buffer's digest, with
    ``"replay_buffer": "removed"``), then the file is deleted, so the checkpoint stays
    verified at every moment; a file a kill left between the two is deleted by the next call.
    """
    freed = 0
    for checkpoint in list_checkpoints(run_dir):
        path = checkpoint.replay_buffer_path
        if checkpoint.num_timesteps == keep_steps or not path.is_file():
            continue
        files = dict(checkpoint.state["files"])
        if files.pop(REPLAY_FILE, None) is not None:
            atomic_write_json(
                checkpoint.path / "state.json",
                dict(checkpoint.state, files=files, **{REPLAY_STATE_KEY: REPLAY_REMOVED}),
            )
        freed += path.stat().st_size
        path.unlink()
        fsync_dir(checkpoint.path)
    return freed


def unverified_models(run_dir: str | os.PathLike[str]) -> list[Path]:
    """Model files that no verified ``state.json`` vouches for (a run of an older version, or damaged files)."""
    root = Path(run_dir)
    found = [root / "model.zip"] if (root / "model.zip").exists() and final_model(root) is None else []
    verified = {c.path for c in list_checkpoints(root)}
    if (root / "checkpoints").is_dir():
        found += [p for p in sorted((root / "checkpoints").glob("step_*")) if p not in verified]
    return found


def clear_for_fresh_start(run_dir: Path) -> None:
    """Remove what an unfinished start left (config without checkpoint, partial files, temporary files)."""
    if (run_dir / "checkpoints").is_dir():
        shutil.rmtree(run_dir / "checkpoints")
    for name in FINAL_FILES:
        (run_dir / name).unlink(missing_ok=True)
    remove_stale_tmp(run_dir)


def remove_stale_partials(run_dir: Path) -> None:
    """Before resuming: delete the temporary files and half-built ``checkpoints/.tmp_step_*`` a kill left."""
    remove_stale_tmp(run_dir)
    root = run_dir / "checkpoints"
    if root.is_dir():
        for path in root.glob(".tmp_step_*"):
            shutil.rmtree(path, ignore_errors=True)


def write_curve_csv(path: Path, curve: list[dict[str, float]]) -> None:
    """Write the learning curve (one row per rollout) atomically."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=CURVE_FIELDS, lineterminator="\n")
    writer.writeheader()
    for row in curve:
        writer.writerow({k: row.get(k) for k in CURVE_FIELDS})
    atomic_write_text(path, text.getvalue())


def models_dir_for(models: str | os.PathLike[str], env_id: str, raw: dict[str, Any], total: int) -> Path:
    """Where compare keeps the runs of one env: keyed by budget and a hash of the hyperparameters.

    A finished run is reused only when it was trained with exactly these
    hyperparameters and this budget.
    """
    return Path(models) / f"{total}steps-{hyperparams_digest(raw)[:8]}"
