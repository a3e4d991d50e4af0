"""PPO training: the rl-zoo3 hyperparameter file, checkpoints, SIGKILL-and-resume, the predictor, the job runner, CLI errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from conftest import write_hyperparams_folder

import fts_gym
from fts_gym import cli
from fts_gym.core import io as _io
from fts_gym.training.backends import make_runner
from fts_gym.training.hyperparams import (
    hyperparams_path_for,
    interpret,
    load_hyperparams_file,
    raw_hyperparams,
)
from fts_gym.training.jobs import LocalProcessRunner, SerialRunner
from fts_gym.training.predictor import NormalizedPredictor, load_predictor
from fts_gym.training.train import list_checkpoints, newest_checkpoint, run_dir_for, train
from fts_gym.training.vecnorm import VecNormalizeStats

REPO = Path(__file__).resolve().parents[1]
#: A tiny rollout (2 envs x 32 steps) so tests train in a second.
TINY = {"n_envs": 2, "n_steps": 32, "batch_size": 32, "n_epochs": 1}


def tiny_yml(tmp_path: Path) -> Path:
    """Every task's PPO entry shrunk to TINY (the other values stay as tuned), as a folder of task files."""
    entries = {env_id: {"ppo": {**raw_hyperparams(env_id), **TINY}} for env_id in fts_gym.ENV_IDS}
    return write_hyperparams_folder(tmp_path / "tiny", entries)


# ---------------------------------------------------------------------- hyperparameter file
def test_every_task_has_a_hyperparameter_file_in_the_package_with_a_ppo_entry() -> None:
    for env_id in fts_gym.ENV_IDS:
        path = hyperparams_path_for(env_id)
        assert path.parent == Path(fts_gym.__file__).parent / "data" / "hyperparams"
        assert "ppo" in load_hyperparams_file(env_id)


@pytest.mark.parametrize("env_id", fts_gym.ENV_IDS)
def test_yml_values_are_accepted_by_sb3_ppo(env_id: str) -> None:
    """Interpret the entry as rl-zoo3 does and build PPO with it (no learning)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    raw = raw_hyperparams(env_id, algo="ppo")
    hp = interpret(raw)
    assert (
        10_000 <= hp.n_timesteps <= 2_000_000
    )  # the full 4 envs x 5 seeds comparison stays well under an hour on 2 cores
    assert isinstance(raw["policy_kwargs"], str)  # rl-zoo3 evaluates the string
    venv = make_vec_env(env_id, n_envs=hp.n_envs, seed=0)
    if hp.normalize is not None:
        assert hp.normalize["gamma"] == raw.get("gamma", 0.99)  # rl-zoo3 passes the algorithm's gamma
        venv = VecNormalize(venv, **hp.normalize)
    model = PPO(env=venv, seed=0, device="cpu", **hp.algo_kwargs)
    assert model.n_envs == hp.n_envs
    assert model.n_steps * model.n_envs == hp.rollout_size
    assert hp.rollout_size % model.batch_size == 0  # whole minibatches
    assert model.gamma == raw.get("gamma", 0.99)
    venv.close()


def test_interpret_follows_rl_zoo3_conventions() -> None:
    hp = interpret(
        {
            "n_timesteps": 1e5,
            "learning_rate": "lin_3e-4",
            "normalize": "dict(norm_obs=False)",
            "gamma": 0.98,
            "policy_kwargs": "dict(net_arch=[8], activation_fn=nn.ReLU)",
        }
    )
    from torch import nn

    assert hp.n_timesteps == 100_000 and hp.n_envs == 1
    assert hp.normalize == {"norm_obs": False, "gamma": 0.98}
    assert hp.algo_kwargs["policy_kwargs"] == {"net_arch": [8], "activation_fn": nn.ReLU}
    assert hp.algo_kwargs["learning_rate"](1.0) == pytest.approx(3e-4)
    assert hp.algo_kwargs["learning_rate"](0.25) == pytest.approx(7.5e-5)
    assert interpret({"n_timesteps": 10, "normalize": False}).normalize is None
    assert interpret({"n_timesteps": 10, "normalize": True}).normalize == {}
    with pytest.raises(ValueError, match="env_wrapper"):
        interpret({"n_timesteps": 10, "env_wrapper": "x"})
    with pytest.raises(
        ValueError, match="env_wrapper"
    ):  # only whitelisted wrappers, never an arbitrary import
        interpret({"n_timesteps": 10, "env_wrapper": [{"os.system": {"command": "true"}}]})
    with pytest.raises(ValueError, match="min_reward"):
        interpret(
            {"n_timesteps": 10, "env_wrapper": [{"gymnasium.wrappers.ClipReward": {"min_reward": "-1"}}]}
        )
    clip = interpret(
        {"n_timesteps": 10, "env_wrapper": [{"gymnasium.wrappers.ClipReward": {"min_reward": -0.3}}]}
    )
    assert clip.env_wrappers == [("gymnasium.wrappers.ClipReward", {"min_reward": -0.3})]
    assert "env_wrapper" not in clip.algo_kwargs
    with pytest.raises(ValueError, match="learning_rate"):
        interpret({"n_timesteps": 10, "learning_rate": "exp_0.1"})
    with pytest.raises(ValueError, match="policy_kwargs"):
        interpret({"n_timesteps": 10, "policy_kwargs": "dict(net_arch=[64"})


def test_env_wrapper_clips_the_training_reward_only(tmp_path: Path) -> None:
    from fts_gym.training.session import _make_env
    from fts_gym.training.train import prepare

    wrapped = {"env_wrapper": [{"gymnasium.wrappers.ClipReward": {"min_reward": -0.3}}]}
    rewards = {}
    for name, extra in (("raw", {"env_wrapper": []}), ("clipped", wrapped)):  # raw: not the entry's clip
        plan = prepare(
            "fts_gym/ScalarTracking-v0", out=tmp_path / name, hyperparams=dict(TINY, normalize=False, **extra)
        )
        venv = _make_env(plan, 0, None)
        venv.reset()
        collected = []
        for _ in range(60):  # no input: the unstable plant x' = x runs away (|e| >> 1 after 3 s)
            _, reward, _, infos = venv.step(np.zeros((plan.hp.n_envs, 1), dtype=np.float32))
            collected.append(reward)
        rewards[name] = np.array(collected)
        assert infos[0]["error_norm"] > 10.0
        venv.close()
    assert rewards["raw"].min() < -0.3  # the env's own reward
    assert rewards["clipped"].min() == pytest.approx(-0.3)  # what the learner sees
    small = rewards["raw"] > -0.3
    np.testing.assert_array_equal(
        rewards["clipped"][small], rewards["raw"][small]
    )  # unchanged below the clip
    with pytest.raises(ValueError, match="env_wrapper"):
        _make_env(
            prepare(
                "fts_gym/ScalarTracking-v0",
                out=tmp_path / "v",
                hyperparams=dict(TINY, **wrapped),
                vector=True,
            ),
            0,
            None,
        )


# ---------------------------------------------------------------------- atomic writes
def test_atomic_write_keeps_the_old_file_when_the_write_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "f.json"
    _io.atomic_write_json(target, {"v": 1})

    def boom(src: str, dst: str) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        _io.atomic_write_json(target, {"v": 2})
    assert json.loads(target.read_text()) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["f.json"]  # no temp file left behind


# ---------------------------------------------------------------------- train, checkpoints, predictor
def test_train_writes_model_statistics_checkpoints_and_curve(tmp_path: Path) -> None:
    result = train(
        "fts_gym/LinearSystem-v0",
        timesteps=300,
        seed=1,
        out=tmp_path,
        hyperparams=dict(TINY, normalize=True),
        checkpoint_every=128,
    )
    run = run_dir_for(tmp_path, "fts_gym/LinearSystem-v0", 1)
    assert result.run_dir == run
    assert result.total_timesteps == result.num_timesteps == 320  # rounded up to whole rollouts of 64
    steps = [c.num_timesteps for c in list_checkpoints(run)]
    assert steps == [128, 256, 320]
    for name in ("model.zip", "vecnormalize.npz", "state.json", "curve.csv", "config.json"):
        assert (run / name).is_file(), name
    state = json.loads((run / "state.json").read_text())
    assert state["status"] == "done" and state["num_timesteps"] == 320
    assert [c["num_timesteps"] for c in state["curve"]] == [64, 128, 192, 256, 320]
    assert not [p for p in (run / "checkpoints").iterdir() if p.name.startswith(".tmp")]
    with pytest.raises(ValueError, match="already holds a run"):
        train("fts_gym/LinearSystem-v0", timesteps=300, seed=1, out=tmp_path, hyperparams=TINY)


def test_predictor_normalizes_raw_observations_with_saved_statistics(tmp_path: Path) -> None:
    train("fts_gym/UnicycleTracking-v0", timesteps=64, out=tmp_path, hyperparams=dict(TINY, normalize=True))
    run = run_dir_for(tmp_path, "fts_gym/UnicycleTracking-v0", 0)
    predictor = load_predictor(run)
    vecnorm = VecNormalizeStats.load(run / "vecnormalize.npz")
    assert not np.allclose(vecnorm.obs_mean, 0.0)  # statistics were learned, so normalization matters
    env = gym.make("fts_gym/UnicycleTracking-v0")
    obs, _ = env.reset(seed=3)
    normalized = np.clip(
        (obs - vecnorm.obs_mean) / np.sqrt(vecnorm.obs_var + vecnorm.epsilon),
        -vecnorm.clip_obs,
        vecnorm.clip_obs,
    )
    expected, _ = predictor.model.predict(normalized, deterministic=True)
    action, state = predictor.predict(obs)
    assert state is None and action.shape == (2,)
    np.testing.assert_allclose(action, expected)
    batch, _ = predictor.predict(np.stack([obs, obs]))
    np.testing.assert_allclose(batch, np.stack([expected, expected]), atol=1e-6)  # float32 batched vs single
    unnormalized, _ = predictor.model.predict(obs, deterministic=True)
    assert not np.allclose(action, unnormalized)
    assert np.all(np.abs(action) <= 1.0)
    env.close()


def test_run_without_normalization_has_no_statistics_and_predicts_from_raw_obs(tmp_path: Path) -> None:
    result = train(
        "fts_gym/LinearSystem-v0", timesteps=64, out=tmp_path, hyperparams=dict(TINY, normalize=False)
    )
    assert not result.vecnormalize_path.exists()
    predictor = load_predictor(result.run_dir)
    obs = np.array([0.5, -1.5])
    np.testing.assert_allclose(predictor.predict(obs)[0], predictor.model.predict(obs, deterministic=True)[0])


def test_predictor_without_statistics_passes_observations_through() -> None:
    class Model:
        def predict(self, obs, deterministic=True):  # noqa: ANN001, ANN202
            return np.asarray(obs) * 2.0, None

    p = NormalizedPredictor(Model(), None)
    np.testing.assert_allclose(p.predict(np.array([1.0, -0.5]))[0], [2.0, -1.0])


def _wait_for_checkpoint(run: Path, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if list_checkpoints(run):
            return
        if proc.poll() is not None:
            raise AssertionError(
                f"training ended (rc={proc.returncode}) before it could be killed: {proc.stderr.read() if proc.stderr else ''}"
            )
        time.sleep(0.02)
    raise AssertionError("no checkpoint appeared")


def test_sigkill_then_resume_loses_no_checkpoint_and_counts_steps_exactly(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    yml = tiny_yml(tmp_path)
    total = 64 * 60  # a multiple of the 64-step rollout
    cmd = [
        sys.executable,
        "-m",
        "fts_gym",
        "train",
        "--env",
        "ObstacleReaching-v0",
        "--timesteps",
        str(total),
        "--out",
        str(tmp_path / "runs"),
        "--hyperparams",
        str(yml),
        "--checkpoint-every",
        "256",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    run = run_dir_for(tmp_path / "runs", "fts_gym/ObstacleReaching-v0", 0)
    assert interpret(raw_hyperparams("fts_gym/ObstacleReaching-v0", yml)).normalize is not None
    try:
        _wait_for_checkpoint(run, proc)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert (
        not (run / "state.json").exists() or json.loads((run / "state.json").read_text())["status"] != "done"
    )
    before = list_checkpoints(run)
    assert before and before[-1].num_timesteps < total
    for ckpt in before:  # every checkpoint on disk after the kill is complete and loadable
        model = PPO.load(str(ckpt.model_path), device="cpu")
        assert model.num_timesteps == ckpt.num_timesteps == ckpt.state["num_timesteps"]
        assert VecNormalizeStats.load(ckpt.vecnormalize_path).ret_count > 1  # statistics were being learned
    resumed_from = newest_checkpoint(run).num_timesteps

    done = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"resuming from step_{resumed_from:010d}" in done.stderr
    after = {c.num_timesteps for c in list_checkpoints(run)}
    assert {c.num_timesteps for c in before} <= after  # no finished checkpoint lost
    state = json.loads((run / "state.json").read_text())
    assert state["status"] == "done" and state["num_timesteps"] == total
    final = PPO.load(str(run / "model.zip"), device="cpu")
    assert final.num_timesteps == total
    curve_steps = [c["num_timesteps"] for c in state["curve"]]
    assert curve_steps == list(
        range(64, total + 1, 64)
    )  # one point per rollout, none duplicated by the restart


def test_resume_of_a_finished_run_returns_it_unchanged(tmp_path: Path) -> None:
    first = train("fts_gym/LinearSystem-v0", timesteps=128, out=tmp_path, hyperparams=TINY)
    mtime = (first.run_dir / "model.zip").stat().st_mtime_ns
    again = train("fts_gym/LinearSystem-v0", out=tmp_path, resume=True)
    assert again.num_timesteps == 128
    assert (first.run_dir / "model.zip").stat().st_mtime_ns == mtime


# ---------------------------------------------------------------------- job runner
def test_job_runners_return_results_in_order_and_propagate_errors() -> None:
    with make_runner(1) as serial:
        assert isinstance(serial, SerialRunner)
        assert serial.map(abs, [-1, 2, -3]) == [1, 2, 3]
        future = serial.submit(int, "not a number")
        with pytest.raises(ValueError):
            future.result()
    with make_runner(2) as pool:
        assert isinstance(pool, LocalProcessRunner)
        assert pool.map(abs, [-4, 5, -6]) == [4, 5, 6]
    with pytest.raises(ValueError, match="jobs"):
        make_runner(0)


# ---------------------------------------------------------------------- CLI errors
@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--env", "Nope-v0"], "unknown env id 'Nope-v0'"),
        (["train", "--env", "LinearSystem-v0", "--timesteps", "-5"], "--timesteps must be >= 1, got -5"),
        (["train", "--env", "LinearSystem-v0", "--timesteps", "lots"], "--timesteps expects a whole number"),
        (["train", "--env", "LinearSystem-v0", "--algo", "td3"], "unknown --algo 'td3'"),
        (["compare", "--env", "Nope-v0"], "unknown env id 'Nope-v0'"),
        (["compare", "--jobs", "0"], "--jobs must be >= 1"),
        (["compare", "--seeds", "0,x"], "--seeds expects a whole number"),
    ],
)
def test_cli_bad_arguments_exit_2_with_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_cli_resume_with_nothing_to_resume(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["train", "--env", "LinearSystem-v0", "--resume", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nothing to resume" in err


def test_import_fts_gym_does_not_import_torch() -> None:
    code = "import sys, fts_gym, fts_gym.cli, fts_gym.training; assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
