"""Exact settling times beside time_to_goal (fts_gym.evaluation.settling) and their baseline columns."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fts_gym.benchmark.reporting import run_baseline
from fts_gym.evaluation import make_expert_env
from fts_gym.evaluation.settling import episode_settling_times, exact_settling_times, settling_summary

ROOT = Path(__file__).resolve().parents[1]


def _reset_obs(env_id: str, state: list[float]) -> tuple[object, np.ndarray]:
    env, expert = make_expert_env(env_id)
    try:
        obs, _ = env.reset(seed=0, options={"initial_state": state})
    finally:
        env.close()
    return expert, np.asarray(obs)


def test_nintegrator_from_origin_exact_and_bound() -> None:
    expert, obs = _reset_obs("fts_gym/NIntegrator-v0", [0.0, 0.0, 0.0, 0.0])
    exact, bound = exact_settling_times(expert, [obs])
    assert exact[0] == pytest.approx(13.8733463, rel=1e-6)
    assert bound[0] == pytest.approx(16.31, rel=1e-3)


def test_scalar_closed_form_equals_bound() -> None:
    expert, obs = _reset_obs("fts_gym/ScalarTracking-v0", [1.5])
    exact, bound = exact_settling_times(expert, [obs])
    k, alpha = expert.k, expert.alpha
    assert exact[0] == pytest.approx(abs(obs[0]) ** (1 - alpha) / (k * (1 - alpha)), rel=1e-12)
    assert exact[0] == pytest.approx(bound[0], rel=1e-12)


def test_tracking_needs_reference() -> None:
    env, expert = make_expert_env("fts_gym/UnicycleTracking-v0")
    obs, _ = env.reset(seed=0)
    env.close()
    with pytest.raises(ValueError, match="reference"):
        exact_settling_times(expert, [obs])


def test_settling_summary_ratio_and_above() -> None:
    s = settling_summary([1.0, 2.0, math.inf, 3.0], [2.0, 2.0, 2.0, math.nan])
    assert s["n"] == 3 and s["n_nan"] == 1 and s["median"] == 2.0
    assert s["ratio_to_bound"]["n"] == 2 and s["ratio_to_bound"]["median"] == 0.75
    assert s["above_bound"] == 0
    assert settling_summary([3.0], [2.0])["above_bound"] == 1
    with pytest.raises(ValueError, match="shape"):
        settling_summary([1.0], [1.0, 2.0])


def test_episode_settling_times_replay_matches_evaluation() -> None:
    from fts_gym.evaluation import evaluate

    env_id = "fts_gym/LinearSystem-v0"
    env, expert = make_expert_env(env_id)
    env.close()
    eps = evaluate(expert, env_id, 4, seed=3)
    exact, bound = episode_settling_times(env_id, eps)
    assert np.array_equal(bound, [ep.settling_time_bound for ep in eps])
    assert np.all((exact > 0) & (exact <= bound))


def test_run_baseline_writes_exact_column(tmp_path: Path) -> None:
    env_id = "fts_gym/UnicycleTracking-v0"
    _, summary = run_baseline(env_id, tmp_path, n_episodes=6, n_boot=50)
    rows = list(csv.DictReader(open(tmp_path / "episodes.csv", encoding="utf-8")))
    assert list(rows[0])[-1] == "exact_settling_time"
    for r in rows:
        t, b = float(r["exact_settling_time"]), float(r["settling_time_bound"])
        assert 0.0 <= t <= b
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["exact_settling_time"]["n"] == 6
    assert saved["exact_settling_time"] == summary["exact_settling_time"]


@pytest.mark.parametrize(
    "name", ["NIntegrator-v0", "LinearSystem-v0", "UnicycleTracking-v0", "ObstacleReaching-v0"]
)
def test_committed_baselines_have_exact_column(name: str) -> None:
    rows = list(
        csv.DictReader(open(ROOT / "baselines" / "results" / name / "episodes.csv", encoding="utf-8"))
    )
    assert len(rows) == 100
    for r in rows:
        t, b = float(r["exact_settling_time"]), float(r["settling_time_bound"])
        assert t >= 0.0 and math.isfinite(t)
        if math.isfinite(b):
            assert t <= b
    summary = json.loads((ROOT / "baselines" / "results" / name / "summary.json").read_text())
    if name == "NIntegrator-v0":
        assert 0.84 < summary["exact_settling_time"]["ratio_to_bound"]["median"] < 0.86
