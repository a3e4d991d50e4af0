"""The expert-versus-PPO comparison: a CI smoke run (a few hundred training steps per seed) and its files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import smoke_ids, write_tiny_hyperparams

pytest.importorskip("stable_baselines3")

from fts_gym import cli
from fts_gym.benchmark.reporting import ID_COLUMNS, paired_time_ratio
from fts_gym.evaluation import CSV_COLUMNS, EpisodeResult
from fts_gym.training.compare import PolicyRun, compare, reference_policies

SEEDS = (0, 1)
EPISODES = 3


SMOKE_IDS = smoke_ids()


@pytest.fixture(scope="module")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """``fts-gym compare`` on :data:`SMOKE_IDS`: 2 seeds x 256 steps, 3 paired episodes, 2 worker processes."""
    root = tmp_path_factory.mktemp("compare")
    yml = write_tiny_hyperparams(root / "tiny", n_steps=64)
    argv = [
        "compare",
        "--algos",
        "ppo",
        "--seeds",
        ",".join(map(str, SEEDS)),
        "--env",
        *SMOKE_IDS,
        "--episodes",
        str(EPISODES),
        "--timesteps",
        "256",
        "--jobs",
        "2",
        "--out",
        str(root / "results"),
        "--models",
        str(root / "models"),
        "--hyperparams",
        str(yml),
    ]
    assert cli.main(argv) == 0
    return root, {"argv": argv}


def _rows(root: Path) -> list[dict[str, str]]:
    with open(root / "results" / "comparison.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_csv_has_one_row_per_env_policy_episode_on_paired_initial_states(smoke: tuple[Path, dict]) -> None:
    root, _ = smoke
    rows = _rows(root)
    assert list(rows[0]) == [*ID_COLUMNS, *CSV_COLUMNS]
    n_policies = {e: len(reference_policies(e)) + len(SEEDS) for e in SMOKE_IDS}
    assert len(rows) == sum(n_policies.values()) * EPISODES
    for env_id in SMOKE_IDS:
        policies = [*reference_policies(env_id), *[f"ppo_seed{s}" for s in SEEDS]]
        env_rows = [r for r in rows if r["env_id"] == env_id]
        assert sorted({r["policy"] for r in env_rows}) == sorted(policies)
        for episode in range(EPISODES):
            same = [r for r in env_rows if int(r["episode"]) == episode]
            assert len(same) == len(policies)
            assert len({r["initial_state"] for r in same}) == 1  # every policy starts from the same state
            assert len({r["seed"] for r in same}) == 1
        for r in env_rows:
            if r["kind"] == "ppo":
                assert int(r["train_timesteps"]) == 256
            ttg = float(r["time_to_goal"])
            assert (np.isfinite(ttg) and ttg >= 0) == bool(int(r["success"])) or bool(int(r["collision"]))


def test_markdown_has_a_side_by_side_table_per_env(smoke: tuple[Path, dict]) -> None:
    root, _ = smoke
    md = (root / "results" / "comparison.md").read_text()
    for env_id in SMOKE_IDS:
        section = md.split(f"## {env_id}")[1].split("\n## ")[0]
        assert "| metric | Expert | PPO (2 seeds) |" in section
        for label in (
            "success rate",
            "time to goal",
            "violation rate",
            "min clearance",
            "collisions",
            "effort",
            "chattering",
        ):
            assert label in section, (env_id, label)
        assert "PPO / expert" in section
    summary = json.loads((root / "results" / "comparison.json").read_text())
    assert set(summary["summaries"]) == set(SMOKE_IDS)
    for per_policy in summary["summaries"].values():
        assert {"expert", "ppo", "ppo_seed0", "ppo_seed1"} <= set(per_policy)
        assert per_policy["ppo"]["n_episodes"] == EPISODES * len(SEEDS)


def test_plots_are_png(smoke: tuple[Path, dict]) -> None:
    root, _ = smoke
    for name in ("time_to_goal.png", "learning_curves.png"):
        assert (root / "results" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_second_run_reuses_the_trained_models(smoke: tuple[Path, dict]) -> None:
    root, info = smoke
    models = sorted((root / "models").rglob("model.zip"))
    assert len(models) >= len(SMOKE_IDS) * len(SEEDS)
    stamps = {p: p.stat().st_mtime_ns for p in models}
    first = _rows(root)
    argv = [a if a != "2" else "1" for a in info["argv"]]  # --jobs 1: the serial runner
    assert cli.main(argv) == 0
    assert {p: p.stat().st_mtime_ns for p in models} == stamps  # nothing retrained
    assert _rows(root) == first  # deterministic evaluation of the same models on the same states


def _episode(i: int, ttg: float, state: list[float]) -> EpisodeResult:
    nan = float("nan")
    return EpisodeResult(
        i,
        100 + i,
        ttg,
        np.isfinite(ttg),
        -1.0,
        0.0,
        nan,
        False,
        1.0,
        0.0,
        0.0,
        0.01,
        0.01,
        nan,
        10,
        0.5,
        state,
    )


def test_paired_ratio_uses_only_pairs_with_the_same_initial_state_that_both_settled() -> None:
    expert = PolicyRun(
        "e",
        "expert",
        "expert",
        [_episode(0, 2.0, [0.0]), _episode(1, 1.0, [1.0]), _episode(2, float("nan"), [2.0])],
    )
    ppo = PolicyRun(
        "e",
        "ppo_seed0",
        "ppo",
        [_episode(0, 1.0, [0.0]), _episode(1, 3.0, [9.0]), _episode(2, 1.0, [2.0])],
        0,
    )
    assert paired_time_ratio([ppo], expert) == [0.5]


def test_compare_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="unknown env id"):
        compare(["fts_gym/Nope-v0"])
    with pytest.raises(ValueError, match="distinct"):
        compare(seeds=[1, 1])
    with pytest.raises(ValueError, match="episodes"):
        compare(episodes=0)
