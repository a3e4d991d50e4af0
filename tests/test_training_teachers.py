"""The teachers study (fts_gym.training.teachers, teachers_report, ``fts-gym teachers``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from conftest import write_tiny_hyperparams

pytest.importorskip("minari")
pytest.importorskip("stable_baselines3")

from fts_gym import cli  # noqa: E402
from fts_gym.training.teachers import Record  # noqa: E402
from fts_gym.training.teachers_report import tenth_check  # noqa: E402

ENV = "fts_gym/LinearSystem-v0"


def _record(method: str, probes: list[tuple[int, float, float]], env_steps: int = 0) -> Record:
    return Record(ENV, method, 0, [], env_steps, 0.0, probes)


def test_steps_to_target_brackets_run_dirs_and_not_the_clone() -> None:
    scratch = _record("ppo", [(100, 0.2, 1.0), (200, 0.95, 2.0), (300, 0.5, 3.0)])
    assert scratch.steps_to_target() == (100, 200)
    assert scratch.wall_to_target() == 2.0 and scratch.min_after_target() == 0.5
    first = _record("ppo", [(100, 0.9, 1.0)])
    assert first.steps_to_target() == (0, 100)  # it may have learned before its first checkpoint
    warm = _record("ppo+bc", [(50, 0.92, 0.5), (80, 0.1, 0.6)])
    assert warm.steps_to_target() == (50, 50)  # the clone at step 0 (the dataset's 50 steps) is observed
    never = _record("bc", [(50, 0.89, 0.5)])
    assert never.steps_to_target() == (None, None) and never.wall_to_target() is None


def test_tenth_check() -> None:
    scratch = _record("ppo", [(1000, 0.0, 1.0), (2000, 0.9, 2.0)], env_steps=3000)
    assert tenth_check(_record("ppo+bc", [(100, 0.9, 0.0)]), scratch) == "yes"  # <= 1000 / 10
    assert tenth_check(_record("ppo+bc", [(150, 0.9, 0.0)]), scratch) == "bracket"  # <= 2000 / 10 only
    assert tenth_check(_record("ppo+bc", [(250, 0.9, 0.0)]), scratch) == "no"
    assert tenth_check(_record("ppo+bc", [(10, 0.5, 0.0)]), scratch) == "no"  # never reached
    with_dataset = Record(ENV, "ppo+bc", 0, [], 0, 0.0, [(150, 0.9, 0.0)], dataset_steps=60)
    assert tenth_check(with_dataset, scratch) == "bracket"
    assert tenth_check(with_dataset, scratch, count_dataset=False) == "yes"  # 90 PPO steps <= 1000 / 10
    never = _record("ppo", [(1000, 0.0, 1.0)], env_steps=3000)
    assert (
        tenth_check(_record("ppo+bc", [(300, 0.9, 0.0)]), never) == "yes"
    )  # scratch's budget bounds it below


def test_teachers_command_end_to_end(tmp_path: Path) -> None:
    """Tiny scratch runs, then the study over them: every learner gets a row and the tables agree."""
    from fts_gym.training.train import train

    yml = write_tiny_hyperparams(tmp_path / "tiny", n_steps=32)
    scratch = tmp_path / "scratch" / "640steps-test"
    train(ENV, timesteps=640, seed=0, out=scratch, hyperparams_path=yml, checkpoint_every=320)
    datasets = tmp_path / "datasets"
    assert (
        cli.main(
            ["collect", "--env", "LinearSystem-v0", "--episodes", "3", "--compact", "--out", str(datasets)]
        )
        == 0
    )
    argv = [
        "teachers",
        "--env",
        "LinearSystem-v0",
        "--seeds",
        "0",
        "--out",
        str(tmp_path / "runs"),
        "--results",
        str(tmp_path / "results"),
        "--scratch-models",
        str(tmp_path / "scratch"),
        "--datasets",
        str(datasets),
        "--episodes",
        "4",
        "--probe-episodes",
        "4",
        "--init-options",
        '{"bc_epochs": 2, "value_epochs": 1, "value_rounds": 1}',
    ]
    assert cli.main(argv) == 0
    rows = list(csv.DictReader((tmp_path / "results" / "teachers.csv").open()))
    assert [(r["method"], r["seed"]) for r in rows] == [
        ("bc", "0"),
        ("dagger", "0"),
        ("ppo", "0"),
        ("ppo+bc", "0"),
    ]
    by = {r["method"]: r for r in rows}
    assert by["bc"]["env_steps"] == by["bc"]["dataset_steps"] == "300"
    assert int(by["dagger"]["env_steps"]) == 300 + 3 * 10 * 100  # 3 DAgger rounds of 10 episodes of 100 steps
    assert by["ppo"]["env_steps"] == "640" and by["ppo"]["run_dir"].endswith("seed_0")
    assert int(by["ppo+bc"]["env_steps"]) == 300 + 2048  # a tenth of 640 steps: one default rollout (8 x 256)
    summary = json.loads((tmp_path / "results" / "teachers.json").read_text())["summary"][ENV]
    assert set(summary["methods"]) == {"bc", "dagger", "ppo", "ppo+bc"}
    assert summary["methods"]["bc"]["success"]["n"] == 4
    assert "## LinearSystem-v0" in (tmp_path / "results" / "teachers.md").read_text()
    summary_meta = json.loads((tmp_path / "results" / "teachers.json").read_text())
    assert summary_meta["settings"]["dataset_sizes"] == {ENV: [3, 300]}
    # a missing scratch run, or a missing dataset, is a one-line error before any work
    assert cli.main([*argv[:4], "1", *argv[5:]]) == 2
    assert cli.main([*argv, "--datasets", str(tmp_path / "none")]) == 2


def test_study_checks_each_dataset_against_its_recollection(tmp_path: Path) -> None:
    """The study re-collects a dataset from its metadata: equal data passes, an edited file is refused."""
    import h5py

    from fts_gym.datasets.collection import collect_expert_dataset
    from fts_gym.training.teachers import StudyPlan, collect_datasets

    root = tmp_path / "datasets"
    collect_expert_dataset(ENV, 3, seed=7, noise=0.1, root=root, compact=True)
    plan = StudyPlan([ENV], out=tmp_path / "runs", datasets=root)
    (path, steps, wall), *_ = collect_datasets(plan, lambda m: None).values()
    assert path == root / "fts_gym/LinearSystem/expert-v0" and steps == 300 and wall > 0
    assert plan.dataset_sizes == {ENV: (3, 300)}
    with h5py.File(path / "data" / "main_data.hdf5", "r+") as f:
        f["episode_1/rewards"][0] += 1.0
    with pytest.raises(ValueError, match="differs from the collection"):
        collect_datasets(plan, lambda m: None)


def test_dataset_episodes_option() -> None:
    from fts_gym.cli import UsageError
    from fts_gym.cli.data import _dataset_episodes

    assert _dataset_episodes("50", "--episodes") == (50, {})
    assert _dataset_episodes("50,ObstacleReaching-v0=100", "--episodes") == (
        50,
        {"fts_gym/ObstacleReaching-v0": 100},
    )
    for bad in ("50,ObstacleReaching-v0", "x", "50,Nope-v0=3", "50,LinearSystem-v0=0"):
        with pytest.raises(UsageError):
            _dataset_episodes(bad, "--episodes")
