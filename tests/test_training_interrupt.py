"""Interrupts of ``fts-gym train`` and ``fts-gym compare``: SIGINT and SIGKILL before the first checkpoint,
mid-run and during the final write; every rerun finishes with the results of an uninterrupted run.

The exact moments come from ``tests/_interrupt_helper.py`` (it signals the process from inside the write
step); one test sends a real Ctrl-C to ``compare --jobs 2`` from outside.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
from conftest import write_tiny_hyperparams

pytest.importorskip("stable_baselines3")

from fts_gym import cli
from fts_gym.training.rundir import final_model, list_checkpoints, run_dir_for
from fts_gym.training.train import train

REPO = Path(__file__).resolve().parents[1]
HELPER = REPO / "tests" / "_interrupt_helper.py"
ENV = "fts_gym/ObstacleReaching-v0"  # normalized observations and rewards: the statistics must resume too
TOTAL, EVERY = 1024, 256  # 2 envs x 32 steps per rollout: 16 rollouts, 4 checkpoints
SEEDS, EPISODES, COMPARE_STEPS = (0, 1), 2, 256  # 4 checkpoints per seed


@pytest.fixture(scope="module")
def yml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_hyperparams(tmp_path_factory.mktemp("hp") / "tiny", n_steps=32)


def _fingerprint(run_dir: Path) -> dict[str, object]:
    """What a finished run computed: network, optimizer and statistics bytes, step count and learning curve."""
    with zipfile.ZipFile(run_dir / "model.zip") as z:
        tensors = {n: z.read(n) for n in z.namelist() if n.endswith(".pth")}
    state = json.loads((run_dir / "state.json").read_text())
    stats = (run_dir / "vecnormalize.npz").read_bytes()
    return {"tensors": tensors, "stats": stats, "steps": state["num_timesteps"], "curve": state["curve"]}


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory, yml: Path) -> dict[str, object]:
    out = tmp_path_factory.mktemp("reference")
    result = train(ENV, timesteps=TOTAL, seed=0, out=out, hyperparams_path=yml, checkpoint_every=EVERY)
    return _fingerprint(result.run_dir)


def _train_argv(out: Path, yml: Path) -> list[str]:
    return [
        "train",
        "--env",
        ENV,
        "--timesteps",
        str(TOTAL),
        "--checkpoint-every",
        str(EVERY),
        "--out",
        str(out),
        "--hyperparams",
        str(yml),
        "--no-progress",
    ]


def _interrupted(moment: str, sig: str, argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(
        [sys.executable, str(HELPER), moment, sig, *argv],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
        env=env,
    )


def _check_stopped(proc: subprocess.CompletedProcess[str], sig: str, command: str) -> None:
    if sig == "SIGKILL":
        assert proc.returncode == -signal.SIGKILL, proc.stderr
        return
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith(f"fts-gym {command}: interrupted")


@pytest.mark.parametrize(
    "moment, sig, kept",
    [
        ("checkpoint1", "SIGINT", 0),  # before the first checkpoint: config.json only
        ("checkpoint1", "SIGKILL", 0),
        ("checkpoint3", "SIGINT", 2),  # mid-run
        ("checkpoint3", "SIGKILL", 2),
        ("final", "SIGINT", 4),  # during the final write
        ("final", "SIGKILL", 4),
    ],
)
def test_train_interrupted_then_rerun_equals_the_uninterrupted_run(
    tmp_path: Path, yml: Path, reference: dict[str, object], moment: str, sig: str, kept: int
) -> None:
    argv = _train_argv(tmp_path / "runs", yml)
    proc = _interrupted(moment, sig, argv, tmp_path)
    _check_stopped(proc, sig, "train")
    run = run_dir_for(tmp_path / "runs", ENV, 0)
    assert (run / "config.json").is_file()
    assert len(list_checkpoints(run)) == kept
    assert final_model(run) is None  # an interrupted run never looks finished
    # Before the fix a config without checkpoint blocked both the plain rerun and --resume.
    rerun = argv + (["--resume"] if kept else [])
    assert cli.main(rerun) == 0
    assert _fingerprint(run) == reference
    assert not [p for p in run.rglob("*") if p.name.startswith(".") and p.name.endswith(".tmp")]


def _compare_argv(root: Path, yml: Path, jobs: int) -> list[str]:
    return [
        "compare",
        "--algos",
        "ppo",
        "--quick",
        "--env",
        "ObstacleReaching-v0",
        "--seeds",
        ",".join(map(str, SEEDS)),
        "--episodes",
        str(EPISODES),
        "--timesteps",
        str(COMPARE_STEPS),
        "--jobs",
        str(jobs),
        "--out",
        str(root / "results"),
        "--models",
        str(root / "models"),
        "--hyperparams",
        str(yml),
    ]


@pytest.fixture(scope="module")
def compare_reference(tmp_path_factory: pytest.TempPathFactory, yml: Path) -> str:
    root = tmp_path_factory.mktemp("compare_reference")
    assert cli.main(_compare_argv(root, yml, 1)) == 0
    return (root / "results" / "comparison.csv").read_text()


def _training_record(root: Path) -> dict[int, tuple[int | None, bool]]:
    summary = json.loads((root / "results" / "comparison.json").read_text())
    return {t["train_seed"]: (t["resumed_from"], t["reused"]) for t in summary["training"]}


@pytest.mark.parametrize(
    "moment, sig",
    [
        ("checkpoint1", "SIGINT"),  # before the first checkpoint of seed 0
        ("checkpoint6", "SIGKILL"),  # mid-run: seed 0 finished, seed 1 with 1 of 4 checkpoints
        ("final", "SIGKILL"),  # while seed 0's final files are written
    ],
)
def test_compare_interrupted_then_rerun_resumes_and_equals_the_uninterrupted_run(
    tmp_path: Path, yml: Path, compare_reference: str, moment: str, sig: str
) -> None:
    argv = _compare_argv(tmp_path, yml, 1)
    proc = _interrupted(moment, sig, argv, tmp_path)
    _check_stopped(proc, sig, "compare")
    assert not (tmp_path / "results" / "comparison.csv").exists()
    assert cli.main(argv) == 0
    assert (tmp_path / "results" / "comparison.csv").read_text() == compare_reference
    record = _training_record(tmp_path)
    if moment == "checkpoint6":
        assert record[0] == (None, True) and record[1] == (64, False)
    elif moment == "final":
        assert record[0] == (COMPARE_STEPS, False)  # its last checkpoint was complete: finished again
    else:
        assert record[0] == (None, False)  # no checkpoint yet: started afresh


def test_ctrl_c_stops_compare_with_two_workers_at_once_and_the_rerun_resumes(
    tmp_path: Path, yml: Path, compare_reference: str
) -> None:
    """A terminal's Ctrl-C (SIGINT to the process group), twice: exit 130, no traceback, no worker left.

    No timing is assumed: the test waits for the first checkpoint file, sends both Ctrl-Cs, then
    waits for the end of stderr, which comes when every process of the group (the workers inherit
    the pipe) has exited. The timeouts only turn a hang into a failure.
    """
    import queue
    import threading

    argv = [sys.executable, "-m", "fts_gym", *_compare_argv(tmp_path, yml, 2)]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        argv, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env, start_new_session=True
    )
    lines: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.put(line)
        lines.put(None)  # end of the pipe: no process of the group holds it any more

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    err: list[str] = []
    try:
        deadline = time.monotonic() + 300
        while not list((tmp_path / "models").rglob("step_*")):  # a worker wrote its first checkpoint
            assert proc.poll() is None and time.monotonic() < deadline, "no checkpoint appeared"
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)
        try:  # the second Ctrl-C, while the first one is handled, must not hang or print tracebacks
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:  # pragma: no cover - the whole group already exited
            pass
        while (line := lines.get(timeout=120)) is not None:
            err.append(line)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = "".join(err)
    assert proc.returncode == 130, text
    assert "Traceback" not in text and text.strip().splitlines()[-1].startswith(
        "fts-gym compare: interrupted"
    )
    left = subprocess.run(
        ["ps", "-o", "pid=,stat=,args=", "-g", str(proc.pid)], capture_output=True, text=True
    )
    alive = [line for line in left.stdout.splitlines() if line.split()[1][0] != "Z"]
    assert not alive, left.stdout  # every worker of the group has exited
    assert not (tmp_path / "results" / "comparison.csv").exists()
    assert cli.main(_compare_argv(tmp_path, yml, 2)) == 0
    assert (tmp_path / "results" / "comparison.csv").read_text() == compare_reference
