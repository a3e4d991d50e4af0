"""The Ray backend of the job runner: ``compare --backend ray`` equals the local pool, and a job whose Ray
worker is SIGKILLed mid-training is retried, resumes from its checkpoint and ends as an uninterrupted run.

One local Ray instance (2 CPUs, no dashboard) is shared by the module; skipped when ray is not installed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path
from typing import Any

import pytest
from conftest import write_tiny_hyperparams

from fts_gym import cli
from fts_gym.training.backends import make_runner
from fts_gym.training.compare import PolicyRun, plan_comparison, train_and_evaluate_job
from fts_gym.training.ray_runner import RayRunner  # imports ray only when a RayRunner is built
from fts_gym.training.rundir import list_checkpoints, newest_checkpoint, run_dir_for

pytest.importorskip("stable_baselines3")
ray = pytest.importorskip("ray")


ENVS = ("fts_gym/ObstacleReaching-v0", "fts_gym/ScalarTracking-v0")
KILL_ENV = (
    "fts_gym/ObstacleReaching-v0"  # normalized observations and rewards: the statistics must resume too
)


@pytest.fixture(scope="module")
def ray_instance() -> Any:
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    # The killing job below lives in this test module, which Ray workers cannot import: ship it by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield ray
    ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    ray.shutdown()


@pytest.fixture(scope="module")
def yml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_hyperparams(tmp_path_factory.mktemp("hp") / "tiny", n_steps=32)


def _compare_argv(root: Path, yml: Path, *backend: str) -> list[str]:
    return [
        "compare",
        "--algos",
        "ppo",
        "--quick",
        "--env",
        *ENVS,
        "--episodes",
        "3",
        "--timesteps",
        "256",
        "--out",
        str(root / "results"),
        "--models",
        str(root / "models"),
        "--hyperparams",
        str(yml),
        *backend,
    ]


def test_import_fts_gym_does_not_import_ray() -> None:
    code = "import sys, fts_gym, fts_gym.cli, fts_gym.training, fts_gym.training.jobs; print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_compare_on_ray_writes_the_csv_of_the_local_pool(
    ray_instance: Any, tmp_path: Path, yml: Path
) -> None:
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert cli.main(_compare_argv(local, yml, "--jobs", "2")) == 0
    assert cli.main(_compare_argv(remote, yml, "--backend", "ray")) == 0
    csv_local = (local / "results" / "comparison.csv").read_bytes()
    assert (remote / "results" / "comparison.csv").read_bytes() == csv_local
    from fts_gym.training.compare import reference_policies

    # header + per env (expert and its reference rows, 2 PPO seeds) x 3 episodes
    policies = sum(len(reference_policies(env_id)) + 2 for env_id in ENVS)
    assert len(csv_local.splitlines()) == 1 + policies * 3
    recorded = json.loads((remote / "results" / "comparison.json").read_text())["command"]
    assert "--backend ray" in recorded


def test_backend_options_are_checked(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["compare", "--quick", "--backend", "ray", "--jobs", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "leave jobs at 1, got 2" in err
    assert cli.main(["compare", "--quick", "--address", "auto"]) == 2
    assert "address is for backend 'ray' only, got address='auto'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="backend must be one of local, ray, got 'dask'"):
        make_runner(1, "dask")
    with pytest.raises(ValueError, match="num_cpus must be an integer >= 1, got 0"):
        RayRunner(num_cpus=0)


def _job_killed_after_first_checkpoint(spec: dict[str, Any], marker: str) -> tuple[PolicyRun, int]:
    """``train_and_evaluate_job``; on the first attempt (no ``marker`` yet) the worker SIGKILLs itself
    as soon as the run's first checkpoint is on disk. Returns the run and this attempt's pid."""
    if not os.path.exists(marker):
        run_dir = run_dir_for(spec["models_out"], spec["env_id"], spec["seed"])

        def kill_after_first_checkpoint() -> None:
            while newest_checkpoint(run_dir) is None:
                time.sleep(0.002)
            Path(marker).write_text(
                json.dumps({"pid": os.getpid(), "checkpoints": len(list_checkpoints(run_dir))})
            )
            os.kill(os.getpid(), signal.SIGKILL)

        threading.Thread(target=kill_after_first_checkpoint, daemon=True).start()
    return train_and_evaluate_job(spec), os.getpid()


def _fingerprint(run: PolicyRun) -> dict[str, object]:
    """What a finished job computed: network, optimizer and statistics bytes, steps, curve and episodes."""
    run_dir = Path(run.run_dir or "")
    with zipfile.ZipFile(run_dir / "model.zip") as z:
        tensors = {n: z.read(n) for n in z.namelist() if n.endswith(".pth")}
    state = json.loads((run_dir / "state.json").read_text())
    return {
        "tensors": tensors,
        "stats": (run_dir / "vecnormalize.npz").read_bytes(),
        "steps": run.train_timesteps,
        "curve": state["curve"],
        "episodes": [repr(ep) for ep in run.episodes],  # repr: nan == nan
    }


def test_killed_worker_is_retried_and_resumes_from_its_checkpoint(
    ray_instance: Any, tmp_path: Path, yml: Path
) -> None:
    specs = {}
    for name in ("killed", "clean"):
        plan = plan_comparison(
            [KILL_ENV],
            seeds=[0],
            episodes=2,
            timesteps=512,
            models=tmp_path / name,
            hyperparams_path=yml,
            algos=["ppo"],
        )
        specs[name] = plan.specs[0]
    marker = tmp_path / "killed-once.json"
    with RayRunner(max_retries=2, progress=True) as runner:
        futures = {
            runner.submit(_job_killed_after_first_checkpoint, specs["killed"], str(marker)): "killed",
            runner.submit(train_and_evaluate_job, specs["clean"]): "clean",
        }
        results = {futures[f]: f.result() for f in runner.as_completed(futures)}
    assert sorted(results) == ["clean", "killed"]  # one result per job: the dead attempt left none
    (killed, retry_pid), clean = results["killed"], results["clean"]
    first = json.loads(marker.read_text())
    assert first["pid"] != retry_pid  # the first attempt's worker died; another one ran the retry
    assert first["checkpoints"] >= 1
    assert killed.resumed_from is not None and killed.resumed_from > 0  # resumed, not restarted
    assert clean.resumed_from is None
    assert _fingerprint(killed) == _fingerprint(clean)
