"""``fts-gym train --init bc:<dataset>``: PPO from the cloned expert, its run directory, resume and errors."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import write_tiny_hyperparams

pytest.importorskip("minari")
pytest.importorskip("stable_baselines3")

from fts_gym import cli  # noqa: E402
from fts_gym.datasets.collection import collect_expert_dataset, load_transitions  # noqa: E402
from fts_gym.training.rundir import list_checkpoints, run_dir_for  # noqa: E402
from fts_gym.training.train import train  # noqa: E402

ENV = "fts_gym/ObstacleReaching-v0"  # normalized observations and rewards: the dataset's statistics start PPO
TOTAL, EVERY = 256, 64  # 2 envs x 32 steps per rollout: 4 rollouts, 4 checkpoints
OPTIONS = {"bc_epochs": 3, "value_epochs": 2, "value_rounds": 1, "bc_coef": 1.0, "bc_decay": 0.5}


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("warm")
    collect_expert_dataset(ENV, 3, seed=0, root=root / "datasets")
    yml = write_tiny_hyperparams(root / "tiny", n_steps=32)
    return {
        "root": root,
        "dataset": root / "datasets" / "fts_gym" / "ObstacleReaching" / "expert-v0",
        "yml": yml,
    }


def _train(setup: dict[str, Path], out: Path, resume: bool = False) -> object:
    return train(
        ENV,
        timesteps=TOTAL,
        checkpoint_every=EVERY,
        out=out,
        hyperparams_path=setup["yml"],
        init=f"bc:{setup['dataset']}",
        init_options=OPTIONS,
        resume=resume,
    )


def _fingerprint(run_dir: Path) -> dict[str, object]:
    with zipfile.ZipFile(run_dir / "model.zip") as z:
        tensors = {n: z.read(n) for n in z.namelist() if n.endswith(".pth")}
        data = json.loads(z.read("data"))
    state = json.loads((run_dir / "state.json").read_text())
    return {
        "tensors": tensors,
        "stats": (run_dir / "vecnormalize.npz").read_bytes(),
        "bc_coef_history": data["bc_coef_history"],
        "steps": state["num_timesteps"],
        "curve": state["curve"],
    }


@pytest.fixture(scope="module")
def reference(setup: dict[str, Path]) -> Path:
    return _train(setup, setup["root"] / "reference").run_dir  # type: ignore[attr-defined,no-any-return]


def test_warm_run_starts_from_the_clone_and_records_its_init(reference: Path, setup: dict[str, Path]) -> None:
    from stable_baselines3 import PPO

    from fts_gym.training.bc import BCResult

    assert reference == run_dir_for(setup["root"] / "reference", ENV, 0, "ppo+bc")
    config = json.loads((reference / "config.json").read_text())
    assert config["init"]["spec"] == f"bc:{setup['dataset']}"
    assert config["init"]["dataset_steps"] == 900 and config["init"]["settings"]["bc_epochs"] == 3
    clone = BCResult.load(reference / "bc")
    assert [h["epoch"] for h in clone.history] == [0, 1, 2]
    data = load_transitions(str(setup["dataset"]))
    # the decaying regularizer, one coefficient per PPO update, saved in the model
    final = PPO.load(str(reference / "model.zip"), device="cpu")
    assert final.bc_coef_history == [1.0, 0.5, 0.25, 0.125]
    # the first checkpoint's observation statistics continue the dataset's: count 900 + 2 resets + 64 steps
    stats = np.load(list_checkpoints(reference)[0].vecnormalize_path, allow_pickle=False)
    assert float(stats["obs_count"]) == pytest.approx(len(data) + 2 + 64, abs=1e-3)
    assert np.allclose(np.exp(final.policy.log_std.detach().numpy()), 0.1, rtol=0.5)  # from 0.1


def test_resumed_warm_run_equals_the_uninterrupted_one(reference: Path, setup: dict[str, Path]) -> None:
    """A kill after the first checkpoint (its later files removed), then --resume: the same run bit for bit."""
    out = setup["root"] / "killed"
    killed = run_dir_for(out, ENV, 0, "ppo+bc")
    shutil.copytree(reference, killed)
    for checkpoint in list_checkpoints(killed)[1:]:
        shutil.rmtree(checkpoint.path)
    for name in ("state.json", "model.zip", "vecnormalize.npz", "curve.csv"):
        (killed / name).unlink()
    shutil.rmtree(killed / "bc")  # not needed to resume
    result = _train(setup, out, resume=True)
    assert result.resumed_from == EVERY  # type: ignore[attr-defined]
    assert _fingerprint(killed) == _fingerprint(reference)


def test_cli_warm_start_and_its_errors(setup: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    out = setup["root"] / "cli"
    base = ["train", "--env", "ObstacleReaching-v0", "--timesteps", "64", "--out", str(out), "--hyperparams"]
    base.append(str(setup["yml"]))
    options = ["--init-options", json.dumps(OPTIONS), "--no-progress"]
    assert cli.main([*base, "--init", f"bc:{setup['dataset']}", *options]) == 0
    assert "ppo+bc/seed_0/model.zip" in capsys.readouterr().out
    bad = [
        (["--init", "dataset"], "init must be 'bc:<dataset id or directory>'"),
        (["--init", "bc:fts_gym/Nope/expert-v0"], "neither a Minari dataset directory"),
        (["--init", f"bc:{setup['dataset']}", "--algo", "sac"], "init applies to PPO"),
        (["--init-options", "{}"], "--init-options needs --init"),
        (["--init", f"bc:{setup['dataset']}", "--init-options", '{"bc_cof": 1}'], "unknown init option"),
        (
            ["--init", f"bc:{setup['dataset']}", "--init-options", '{"initial_std": 0}'],
            "initial_std must be > 0",
        ),
    ]
    base[base.index(str(out))] = str(setup["root"] / "cli_errors")  # a fresh run directory
    for extra, message in bad:
        assert cli.main([*base, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, (extra, err)
    other = setup["root"] / "datasets_linear"
    collect_expert_dataset("fts_gym/LinearSystem-v0", 1, root=other)
    linear = other / "fts_gym" / "LinearSystem" / "expert-v0"
    assert cli.main([*base, "--init", f"bc:{linear}"]) == 2
    assert "recorded on 'fts_gym/LinearSystem-v0'" in capsys.readouterr().err
    assert not (setup["root"] / "cli_errors").exists()  # the checks write nothing
