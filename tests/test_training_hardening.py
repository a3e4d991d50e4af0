"""Reproducers of hardening faults for training: no code run from data files, no stuck run directory,
finished runs as one verified unit, and the small ones (file modes, fsync, stale temporaries, SB3's
temporary folder, module names)."""

from __future__ import annotations

import inspect
import json
import os
import pickle
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from conftest import write_hyperparams_folder

import fts_gym
from fts_gym import cli
from fts_gym.core import io as _io
from fts_gym.training.hyperparams import interpret, parse_expression, raw_hyperparams
from fts_gym.training.predictor import load_predictor
from fts_gym.training.rundir import final_model, list_checkpoints, run_dir_for
from fts_gym.training.train import train
from fts_gym.training.vecnorm import VecNormalizeStats

LINEAR = "fts_gym/LinearSystem-v0"
TINY = {"n_envs": 2, "n_steps": 32, "batch_size": 32, "n_epochs": 1}


def _shell_payload(marker: Path) -> str:
    """The exploit: reach ``os.system`` through ``nn``."""
    return f"dict(_x=nn.init.torch.os.system('touch {marker}'))"


# ---------------------------------------------------------------------- item 5: no code from data files
@pytest.mark.parametrize(
    "text",
    [
        "dict(_x=nn.init.torch.os.system('true'))",
        "__import__('os').system('true')",
        "dict(a=open('/etc/passwd').read())",
        "nn.Module",
        "nn.Tanh.__subclasses__()",
        "dict(**{'a': 1})",
        "[x for x in (1, 2)]",
        "lambda: 0",
        "10 ** 10 ** 10",
        "dict(net_arch=[64",
        "[" * 100_000 + "]" * 100_000,
    ],
    ids=lambda text: text[:40],
)
def test_parser_refuses_everything_but_literals_dict_and_activations(text: str) -> None:
    with pytest.raises(ValueError, match="policy_kwargs"):
        parse_expression(text, "policy_kwargs")


def test_parser_accepts_rl_zoo3_strings_and_native_yaml_mappings() -> None:
    from torch import nn

    assert parse_expression("dict(net_arch=[64, 64], activation_fn=nn.Tanh)", "policy_kwargs") == {
        "net_arch": [64, 64],
        "activation_fn": nn.Tanh,
    }
    assert parse_expression("dict(net_arch=dict(pi=[8], vf=[8]), log_std_init=-1.5)", "k") == {
        "net_arch": {"pi": [8], "vf": [8]},
        "log_std_init": -1.5,
    }
    hp = interpret(
        {
            "n_timesteps": 10,
            "gamma": 0.9,
            "normalize": {"norm_obs": True, "norm_reward": False},
            "policy_kwargs": {"net_arch": [8], "activation_fn": "nn.ReLU"},
        }
    )
    assert hp.normalize == {"norm_obs": True, "norm_reward": False, "gamma": 0.9}
    assert hp.algo_kwargs["policy_kwargs"] == {"net_arch": [8], "activation_fn": nn.ReLU}
    with pytest.raises(ValueError, match="normalize"):
        interpret({"n_timesteps": 10, "normalize": "dict(venv=None)"})


def test_hyperparams_file_cannot_run_a_shell_command(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    entry = {**raw_hyperparams(LINEAR), **TINY, "policy_kwargs": _shell_payload(marker)}
    yml = tmp_path / "evil.yml"
    yml.write_text(yaml.safe_dump({"ppo": entry}))
    with pytest.raises(ValueError, match="policy_kwargs"):
        train(LINEAR, timesteps=64, out=tmp_path / "runs", hyperparams_path=yml)
    assert not marker.exists()
    assert not (tmp_path / "runs").exists()  # nothing written


def test_resume_does_not_run_code_from_config_json(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    first = train(LINEAR, timesteps=128, out=tmp_path, hyperparams=TINY, checkpoint_every=64)
    config = json.loads((first.run_dir / "config.json").read_text())
    config["hyperparams"]["policy_kwargs"] = _shell_payload(marker)
    (first.run_dir / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="policy_kwargs"):
        train(LINEAR, timesteps=256, out=tmp_path, resume=True)
    assert not marker.exists()


class _Payload:
    """Unpickling this creates ``path`` (it stands for any code a pickle can run)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):  # noqa: ANN204
        return (Path.touch, (self.path,))


def test_runs_hold_no_pickle_and_a_planted_one_is_never_loaded(tmp_path: Path) -> None:
    result = train(
        "fts_gym/ObstacleReaching-v0", timesteps=128, out=tmp_path, hyperparams=dict(TINY, normalize=True)
    )
    run = result.run_dir
    assert not list(run.rglob("*.pkl"))
    np.load(run / "vecnormalize.npz", allow_pickle=False).close()  # plain arrays only
    marker = tmp_path / "pwned"
    for directory in [run, *(c.path for c in list_checkpoints(run))]:
        (directory / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    predictor = load_predictor(run)
    predictor.predict(np.zeros(4))
    train("fts_gym/ObstacleReaching-v0", timesteps=192, out=tmp_path, resume=True)
    assert not marker.exists()


def test_statistics_round_trip_exactly_and_normalize_as_vecnormalize_does() -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(
        make_vec_env("fts_gym/ObstacleReaching-v0", n_envs=2, seed=0), clip_obs=3.0, gamma=0.9
    )
    venv.reset()
    for _ in range(20):
        venv.step(np.ones((2, 2)))
    stats = VecNormalizeStats.from_vecnormalize(venv)
    path = Path(tempfile.mkdtemp()) / "s.npz"
    path.write_bytes(stats.to_bytes())
    loaded = VecNormalizeStats.load(path)
    np.testing.assert_array_equal(loaded.obs_mean, venv.obs_rms.mean)
    np.testing.assert_array_equal(loaded.obs_var, venv.obs_rms.var)
    assert (loaded.obs_count, loaded.ret_count) == (venv.obs_rms.count, venv.ret_rms.count)
    assert (loaded.clip_obs, loaded.gamma, loaded.norm_reward) == (3.0, 0.9, True)
    obs = np.array([[30.0, -4.0, 0.5, 2.0], [-1.0, 1.0, 0.0, 100.0]])
    np.testing.assert_array_equal(loaded.normalize_obs(obs), venv.normalize_obs(obs))
    rebuilt = loaded.wrap(make_vec_env("fts_gym/ObstacleReaching-v0", n_envs=2, seed=0))
    np.testing.assert_array_equal(rebuilt.normalize_obs(obs), venv.normalize_obs(obs))
    np.testing.assert_array_equal(
        rebuilt.normalize_reward(np.array([5.0, -7.0])), venv.normalize_reward(np.array([5.0, -7.0]))
    )
    bad = path.with_name("bad.npz")
    np.savez(bad, obs_mean=np.zeros(2))
    with pytest.raises(ValueError, match="expected"):
        VecNormalizeStats.load(bad)
    venv.close()
    rebuilt.close()


def test_reward_only_normalization_round_trips(tmp_path: Path) -> None:
    """``normalize: dict(norm_obs=False, norm_reward=True)``: SB3 keeps no obs_rms, the statistics still save."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(make_vec_env("fts_gym/LinearSystem-v0", n_envs=2, seed=0), norm_obs=False, gamma=0.9)
    venv.reset()
    for _ in range(10):
        venv.step(np.ones((2, 2)))
    stats = VecNormalizeStats.from_vecnormalize(venv)
    (tmp_path / "s.npz").write_bytes(stats.to_bytes())
    loaded = VecNormalizeStats.load(tmp_path / "s.npz")
    assert (loaded.norm_obs, loaded.norm_reward) == (False, True)
    obs = np.array([[3.0, -40.0], [0.5, 1.0]])
    np.testing.assert_array_equal(loaded.normalize_obs(obs), obs)
    rebuilt = loaded.wrap(make_vec_env("fts_gym/LinearSystem-v0", n_envs=2, seed=0))
    np.testing.assert_array_equal(rebuilt.normalize_obs(obs), venv.normalize_obs(obs))
    rewards = np.array([-0.5, -7.0])
    np.testing.assert_array_equal(rebuilt.normalize_reward(rewards), venv.normalize_reward(rewards))
    assert loaded.ret_count == venv.ret_rms.count > 1
    venv.close()
    rebuilt.close()


# ---------------------------------------------------------------------- item 6: a finished run is one unit
def test_final_files_from_different_steps_are_never_paired(tmp_path: Path) -> None:
    """What a kill while the final files were rewritten could leave: state and statistics of step 256,
    model of step 128. The loader refuses it and --resume finishes the run again from its newest checkpoint."""
    train(LINEAR, timesteps=128, out=tmp_path, hyperparams=dict(TINY, normalize=True), checkpoint_every=64)
    result = train(LINEAR, timesteps=256, out=tmp_path, resume=True)
    run = result.run_dir
    steps = {c.num_timesteps: c for c in list_checkpoints(run)}
    assert sorted(steps) == [64, 128, 192, 256]
    shutil.copy(steps[128].model_path, run / "model.zip")
    assert final_model(run) is None
    with pytest.raises(ValueError, match="no finished model"):
        load_predictor(run)
    again = train(LINEAR, timesteps=256, out=tmp_path, resume=True)
    assert again.num_timesteps == 256
    assert (run / "model.zip").read_bytes() == steps[256].model_path.read_bytes()
    assert (run / "vecnormalize.npz").read_bytes() == steps[256].vecnormalize_path.read_bytes()
    assert final_model(run) is not None and load_predictor(run) is not None


# ---------------------------------------------------------------------- item 3: no stuck run directory
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"seed": -1}, "seed must be a whole number >= 0"),
        ({"seed": 2**32}, "seed must be <"),
        ({"hyperparams": dict(TINY, batch_size=1)}, "rejected by PPO"),
        ({"hyperparams": dict(TINY, bogus=3)}, "rejected by PPO"),
        ({"env_kwargs": {"dt": -1.0}}, "dt"),
    ],
)
def test_a_bad_start_writes_nothing_and_the_good_one_then_runs(
    tmp_path: Path, kwargs: dict, message: str
) -> None:
    args = dict({"hyperparams": TINY}, **kwargs)
    with pytest.raises(ValueError, match=message):
        train(LINEAR, timesteps=64, out=tmp_path, **args)
    assert not list(tmp_path.rglob("*.json"))
    assert train(LINEAR, timesteps=64, out=tmp_path, hyperparams=TINY).num_timesteps == 64


def test_a_config_without_checkpoint_is_a_fresh_start_with_or_without_resume(tmp_path: Path) -> None:
    run = run_dir_for(tmp_path, LINEAR, 0)
    for resume in (False, True):
        run.mkdir(parents=True, exist_ok=True)
        (run / "config.json").write_text(json.dumps({"env_id": LINEAR, "hyperparams": {"n_timesteps": "x"}}))
        (run / ".state.json.abc123.tmp").write_text("{")  # a temporary file an atomic write left behind
        (run / "checkpoints" / ".tmp_step_0000000064_99").mkdir(parents=True)
        result = train(LINEAR, timesteps=64, out=tmp_path, hyperparams=TINY, resume=resume)
        assert result.num_timesteps == 64 and result.resumed_from is None
        assert not list(run.rglob(".*tmp*"))
        shutil.rmtree(run)


def test_resume_removes_what_a_kill_left_half_written(tmp_path: Path) -> None:
    first = train(LINEAR, timesteps=128, out=tmp_path, hyperparams=TINY, checkpoint_every=64)
    stale = [
        first.run_dir / ".model.zip.x1y2.tmp",
        first.run_dir / "checkpoints" / ".tmp_step_0000000192_4242",
    ]
    stale[0].write_bytes(b"partial")
    stale[1].mkdir()
    (stale[1] / "model.zip").write_bytes(b"partial")
    assert train(LINEAR, timesteps=256, out=tmp_path, resume=True).resumed_from == 128
    assert not any(p.exists() for p in stale)


def test_model_files_without_digests_are_never_overwritten_silently(tmp_path: Path) -> None:
    """An older run (pickled statistics, no digests) is neither loaded nor wiped by a fresh start."""
    run = run_dir_for(tmp_path, LINEAR, 0)
    (run / "checkpoints" / "step_0000000064").mkdir(parents=True)
    for directory in (run, run / "checkpoints" / "step_0000000064"):
        (directory / "model.zip").write_bytes(b"old")
        (directory / "vecnormalize.pkl").write_bytes(b"old")
        (directory / "state.json").write_text(json.dumps({"status": "done", "num_timesteps": 64}))
    for resume in (False, True):
        with pytest.raises(ValueError, match="without matching digests"):
            train(LINEAR, timesteps=64, out=tmp_path, hyperparams=TINY, resume=resume)
    assert (run / "model.zip").read_bytes() == b"old"
    with pytest.raises(ValueError, match="no finished model"):
        load_predictor(run)


def test_resume_with_no_run_at_all_is_still_an_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="nothing to resume"):
        train(LINEAR, out=tmp_path, resume=True)
    assert not tmp_path.joinpath("LinearSystem-v0").exists()


def test_cli_bad_hyperparams_then_good_ones_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    entry = {**raw_hyperparams(LINEAR), **TINY}
    good = tmp_path / "good.yml"
    good.write_text(yaml.safe_dump({"ppo": entry}))
    bad = tmp_path / "bad.yml"
    bad.write_text(yaml.safe_dump({"ppo": {**entry, "batch_size": 1}}))
    base = [
        "train",
        "--env",
        "LinearSystem-v0",
        "--timesteps",
        "64",
        "--out",
        str(tmp_path / "runs"),
        "--no-progress",
    ]
    assert cli.main([*base, "--hyperparams", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "batch_size" in err
    assert cli.main([*base, "--hyperparams", str(good)]) == 0


# ---------------------------------------------------------------------- item 11/12: small ones
def test_import_of_the_train_module_gives_the_module() -> None:
    import fts_gym.training.train as module

    assert inspect.ismodule(module) and callable(module.train)


def test_sb3_is_a_lazy_attribute_of_the_package() -> None:
    code = (
        "import sys, fts_gym\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
        "assert callable(fts_gym.sb3.make_sb3_vec_env)\n"
        "assert 'stable_baselines3' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120, cwd=Path(__file__).parents[1])


def test_result_files_get_the_usual_mode_and_existing_modes_are_kept(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    try:
        fresh = _io.atomic_write_text(tmp_path / "a.json", "{}")
        assert stat.S_IMODE(fresh.stat().st_mode) == 0o644  # was 0o600 (mkstemp)
        kept = tmp_path / "b.json"
        kept.write_text("")
        kept.chmod(0o640)
        _io.atomic_write_text(kept, "{}")
        assert stat.S_IMODE(kept.stat().st_mode) == 0o640
    finally:
        os.umask(mask)


def test_atomic_write_fsyncs_the_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    synced: list[str] = []
    monkeypatch.setattr(_io, "fsync_dir", lambda path: synced.append(str(path)))
    _io.atomic_write_bytes(tmp_path / "x.bin", b"1")
    assert synced == [str(tmp_path)]


def test_remove_stale_tmp_only_removes_atomic_write_temporaries(tmp_path: Path) -> None:
    (tmp_path / ".comparison.csv.k2j3.tmp").write_text("partial")
    (tmp_path / "keep.tmp").write_text("not ours")
    (tmp_path / "comparison.csv").write_text("done")
    assert [p.name for p in _io.remove_stale_tmp(tmp_path)] == [".comparison.csv.k2j3.tmp"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["comparison.csv", "keep.tmp"]


def test_training_leaves_no_sb3_folder_in_the_temp_dir(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    train(LINEAR, timesteps=128, out=tmp_path / "runs", hyperparams=TINY, checkpoint_every=64)
    assert not [p.name for p in temp.iterdir() if p.name.startswith("SB3-")]


# ---------------------------------------------------------------------- the steps on their own
def test_prepare_and_plan_comparison_check_everything_and_write_nothing(tmp_path: Path) -> None:
    from fts_gym.training.compare import plan_comparison
    from fts_gym.training.train import prepare

    plan = prepare(LINEAR, timesteps=100, out=tmp_path / "runs", hyperparams=TINY)
    assert (plan.total, plan.every, plan.start, plan.hp.n_envs) == (128, 64, None, 2)
    assert plan.base_state["checkpoint_every"] == 64 and not plan.already_done
    yml = write_hyperparams_folder(
        tmp_path / "tiny",
        {env_id: {"ppo": {**raw_hyperparams(env_id), **TINY}} for env_id in fts_gym.ENV_IDS},
    )
    compare_plan = plan_comparison(
        ["fts_gym/LinearSystem-v0", "fts_gym/NIntegrator-v0"],
        seeds=[3, 4],
        episodes=2,
        timesteps=100,
        out=tmp_path / "results",
        models=tmp_path / "models",
        hyperparams_path=yml,
    )
    assert [(s["env_id"], s["seed"], s["total"]) for s in compare_plan.specs] == [
        ("fts_gym/LinearSystem-v0", 3, 128),
        ("fts_gym/LinearSystem-v0", 4, 128),
        ("fts_gym/NIntegrator-v0", 3, 128),
        ("fts_gym/NIntegrator-v0", 4, 128),
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny"]
    with pytest.raises(ValueError, match="seed must be"):
        plan_comparison(["fts_gym/LinearSystem-v0"], seeds=[2**32 - 10], timesteps=100, models=tmp_path / "m")
