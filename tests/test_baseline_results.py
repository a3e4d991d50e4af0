"""The committed ``baselines/results`` (``fts-gym baseline all``): every policy is bounded by the certified physical limit."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import gymnasium as gym
import pytest

import fts_gym
from fts_gym.controllers.lqr import LQRExpert
from fts_gym.envs.registry import get_task
from fts_gym.evaluation.limits import read_limits
from fts_gym.tasks.experts import make_expert
from fts_gym.tasks.tuned_gains import read_tuned_gains

RESULTS = Path(__file__).resolve().parent.parent / "baselines" / "results"
BRACKETED = [e for e in fts_gym.ENV_IDS if get_task(e).minimum_time is not None]


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _policy_files(env_id: str) -> dict[str, Path]:
    folder = RESULTS / env_id.split("/")[1]
    files = {"expert": folder / "episodes.csv"}
    files.update({p.parent.name: p for p in sorted(folder.glob("*/episodes.csv"))})
    return files


@pytest.mark.parametrize("env_id", fts_gym.ENV_IDS)
def test_every_env_has_the_expert_tuned_and_exponential_rows(env_id: str) -> None:
    files = _policy_files(env_id)
    expected = {"expert", "exponential"} | ({"oracle"} if env_id in BRACKETED else set())
    if env_id in read_tuned_gains():  # every task but NIntegrator6 (no gains found: test_tuning.UNTUNED)
        expected.add("expert_tuned")
    if get_task(env_id).constrained:
        expected.add("expert_filtered")
    assert set(files) == expected
    starts = {p: [r["initial_state"] for r in _rows(f)] for p, f in files.items()}
    assert len({tuple(s) for s in starts.values()}) == 1  # paired episodes
    assert len(starts["expert"]) == get_task(env_id).baseline_episodes
    exponential = json.loads((files["exponential"].parent / "summary.json").read_text())
    law = (
        "LQRExpert"
        if isinstance(make_expert(gym.make(env_id), law="exponential"), LQRExpert)
        else "Exponential"
    )
    assert exponential["metadata"]["controller"].startswith(law)


@pytest.mark.parametrize("env_id", BRACKETED)
def test_no_policy_is_faster_than_the_certified_lower_bound(env_id: str) -> None:
    limits = {r.episode: r for r in read_limits(RESULTS / env_id.split("/")[1] / "limits.csv")}
    assert len(limits) == get_task(env_id).baseline_episodes and all(
        0.0 <= r.lower <= r.upper for r in limits.values()
    )
    for policy, path in _policy_files(env_id).items():
        for row in _rows(path):
            limit = limits[int(row["episode"])]
            lower, upper, ratio = (float(row[c]) for c in ("limit_lower", "limit_upper", "ratio_to_limit"))
            assert (lower, upper) == (limit.lower, limit.upper) and 0.0 < lower <= upper
            assert json.loads(row["initial_state"]) == list(limit.initial_state)
            t = float(row["time_to_goal"])
            if not math.isfinite(t):
                assert math.isnan(ratio)
                continue
            assert ratio == t / lower and ratio >= 1.0 - 1e-9, (policy, row["episode"], t, lower)
            if policy == "oracle":
                assert t == pytest.approx(upper, abs=1e-9)  # the replayed sequence achieves the upper bound
        summary = json.loads((path.parent / "summary.json").read_text())
        assert summary["below_limit"] == 0 and summary["ratio_to_limit"]["median"] >= 1.0


def test_scalar_tracking_has_no_bracket_and_empty_ratios() -> None:
    for path in _policy_files("fts_gym/ScalarTracking-v0").values():
        rows = _rows(path)
        assert all(math.isnan(float(r[c])) for r in rows for c in ("limit_lower", "ratio_to_limit"))
