"""Tests of fts_gym.benchmark.reporting: the expert-versus-PPO files built from runs (no training needed)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import pytest

from fts_gym.benchmark.reporting import (
    ID_COLUMNS,
    across_seeds,
    comparison_markdown,
    comparison_summaries,
    paired_time_ratio,
    read_comparison,
    write_comparison_csv,
    write_plots,
)
from fts_gym.evaluation import CSV_COLUMNS, evaluate, summarize
from fts_gym.training.compare import PolicyRun

LINEAR = "fts_gym/LinearSystem-v0"


Run = PolicyRun  # the record fts-gym compare hands to the reports


@pytest.fixture(scope="module")
def runs() -> list[Run]:
    """An 'expert' (a gain of 1) and two 'PPO seeds' (gains 0.5 and 2) on the same 4 seeded starts."""

    def gain(k: float):  # noqa: ANN202
        return lambda obs: [max(-1.0, min(1.0, -k * v)) for v in obs[:2]]

    curve = [
        {"num_timesteps": 100.0, "ep_return_mean": -5.0, "success_rate": 0.0},
        {"num_timesteps": 200.0, "ep_return_mean": -2.0, "success_rate": 1.0},
    ]
    return [
        Run(LINEAR, "expert", "expert", evaluate(gain(1.0), LINEAR, 4, seed=7)),
        Run(LINEAR, "ppo_seed0", "ppo", evaluate(gain(0.5), LINEAR, 4, seed=7), 0, 256, curve, 12.5),
        Run(LINEAR, "ppo_seed1", "ppo", evaluate(gain(2.0), LINEAR, 4, seed=7), 1, 256, curve, None),
    ]


def _summaries(runs: list[Run]) -> dict[str, dict[str, Any]]:
    ppo = [r for r in runs if r.kind == "ppo"]
    out = {
        "expert": summarize(runs[0].episodes, seed=7),
        "ppo": summarize([e for r in ppo for e in r.episodes], seed=7),
    }
    out.update({r.policy: summarize(r.episodes, seed=7) for r in ppo})
    return {LINEAR: out}


def test_comparison_csv_rows(tmp_path: Path, runs: list[Run]) -> None:
    path = write_comparison_csv(tmp_path / "c.csv", runs)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == [*ID_COLUMNS, *CSV_COLUMNS]
    assert len(rows) == 12
    assert [r["train_seed"] for r in rows[:5]] == ["", "", "", "", "0"]
    for r, ep in zip(rows[4:8], runs[1].episodes):
        assert float(r["time_to_goal"]) == ep.time_to_goal or math.isnan(ep.time_to_goal)
        assert float(r["effort"]) == ep.effort  # repr: exact round trip


def test_comparison_markdown_tables(runs: list[Run]) -> None:
    md = comparison_markdown(runs, _summaries(runs), 75.0, [0, 1], 4, 7, "fts-gym compare --quick")
    assert "Command: `fts-gym compare --quick`" in md and "wall time 75 s = 1.2 min" in md
    assert "| metric | Expert | PPO (2 seeds) | PPO seed 0 | PPO seed 1 |" in md
    safety = [line for line in md.splitlines() if line.startswith("| ") and "(reference)" in line]
    assert len(safety) == 1 and safety[0].startswith("| Expert | 100.0% [51.0, 100.0] |")  # Wilson, 4/4
    for r in runs[1:]:  # a row per training seed: success [Wilson], time to goal, ratio, violation rate
        s = summarize(r.episodes, seed=7)
        lo, hi = s["success_rate_ci"]
        row = next(line for line in md.splitlines() if line.startswith(f"| PPO seed {r.train_seed} |"))
        assert f"| {100 * s['success_rate']:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}] |" in row
        ratios = paired_time_ratio([r], runs[0])
        assert f"({len(ratios)} pairs)" in row and row.count("0 / 4") == 1
    assert "| **PPO IQM over 2 seeds** |" in md
    assert "Time to goal, PPO / expert" in md and "Worst PPO seed" in md
    assert "| training steps | - | - | 256 | 256 |" in md
    assert "| train wall time (s) | - | - | 12.5 | - |" in md  # unknown wall time is '-'
    assert md.endswith("deterministic policies).\n")


def test_markdown_is_the_same_from_stored_or_computed_across_seed_statistics(runs: list[Run]) -> None:
    stored = comparison_summaries(runs, eval_seed=7)
    assert set(stored[LINEAR]) == {"expert", "ppo", "ppo_seed0", "ppo_seed1", "across_seeds"}
    agg = stored[LINEAR]["across_seeds"]["ppo"]
    assert agg["success"]["seeds"] == [0, 1] and agg["time_ratio_median"]["n_groups"] == 2
    same = json.dumps(agg, sort_keys=True) == json.dumps(
        across_seeds(runs[1:], runs[0], seed=7), sort_keys=True
    )
    assert same and math.isnan(agg["min_clearance_median"]["iqm"])  # NaN: no obstacle
    args = (75.0, [0, 1], 4, 7, None)
    assert comparison_markdown(runs, stored, *args) == comparison_markdown(runs, _summaries(runs), *args)


def test_markdown_has_rows_for_every_learner_kind_and_seed(runs: list[Run]) -> None:
    sac = [Run(LINEAR, f"sac_seed{r.train_seed}", "sac", r.episodes, r.train_seed, 512) for r in runs[1:]]
    md = comparison_markdown([*runs, *sac], _summaries(runs), 1.0, [0, 1], 4, 7, None)
    for label in ("PPO", "SAC"):
        for seed in (0, 1):
            assert f"| {label} seed {seed} |" in md
        assert f"| **{label} IQM over 2 seeds** |" in md and f"{label} / expert" in md


def test_paired_ratio_needs_the_same_initial_state(runs: list[Run]) -> None:
    ratios = paired_time_ratio(runs[1:2], runs[0])
    for ratio, ep, ref in zip(ratios, runs[1].episodes, runs[0].episodes):
        assert ratio == ep.time_to_goal / ref.time_to_goal
    other = evaluate(lambda obs: [0.0, 0.0], LINEAR, 4, seed=100)  # other starts: no pair
    assert paired_time_ratio([Run(LINEAR, "p", "ppo", other)], runs[0]) == []


def test_plots_are_png(tmp_path: Path, runs: list[Run]) -> None:
    pytest.importorskip("matplotlib")
    files = write_plots(runs, tmp_path)
    assert [f.name for f in files] == ["time_to_goal.png", "learning_curves.png"]
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_read_comparison_gives_back_the_runs(tmp_path: Path, runs: list[Run]) -> None:
    write_comparison_csv(tmp_path / "comparison.csv", runs)
    training = [
        {"env_id": r.env_id, "policy": r.policy, "curve": r.curve, "train_wall_time": r.train_wall_time}
        for r in runs[1:]
    ]
    (tmp_path / "comparison.json").write_text(
        json.dumps({"summaries": {}, "eval_seed": 7, "training": training})
    )
    records, settings = read_comparison(tmp_path)
    assert settings == {"eval_seed": 7, "training": training}
    back = [Run(**r) for r in records]
    assert [(r.policy, r.kind, r.train_seed, r.train_timesteps) for r in back] == [
        (r.policy, r.kind, r.train_seed, r.train_timesteps) for r in runs
    ]
    assert back[1].curve == runs[1].curve and back[1].train_wall_time == 12.5 and back[0].curve == []
    assert [e.effort for e in back[2].episodes] == [e.effort for e in runs[2].episodes]
    write_comparison_csv(tmp_path / "again.csv", back)  # byte for byte the same file
    assert (tmp_path / "again.csv").read_bytes() == (tmp_path / "comparison.csv").read_bytes()


def test_read_comparison_keeps_the_evaluated_checkpoint(tmp_path: Path, runs: list[Run]) -> None:
    from fts_gym.benchmark.comparison_tables import _checkpoint_cell

    write_comparison_csv(tmp_path / "comparison.csv", runs)
    curve = [{"num_timesteps": 256, "success_rate": 1.0}, {"num_timesteps": 512, "success_rate": 0.25}]
    training = [
        {"env_id": LINEAR, "policy": runs[1].policy, "num_timesteps": 512, "evaluated_timesteps": 256, "eval_curve": curve},
        {"env_id": LINEAR, "policy": runs[2].policy, "num_timesteps": 512},  # written before the selection existed
    ]  # fmt: skip
    (tmp_path / "comparison.json").write_text(json.dumps({"summaries": {}, "training": training}))
    back = [Run(**r) for r in read_comparison(tmp_path)[0]]
    assert back[0].evaluated_timesteps is None and back[0].eval_curve == []  # the expert
    assert (back[1].evaluated_timesteps, back[1].eval_curve) == (256, curve)
    assert (back[2].evaluated_timesteps, back[2].eval_curve) == (512, [])
    back[1].train_timesteps = back[2].train_timesteps = 512
    assert _checkpoint_cell(back[0]) == "-"
    assert _checkpoint_cell(back[1]) == "256 (best on validation; final model: 25% on validation)"
    assert _checkpoint_cell(back[2]) == "512 (final)"
    back[2].evaluated_timesteps = 256  # an earlier checkpoint without a curve to quote
    assert _checkpoint_cell(back[2]) == "256 (best on validation)"
