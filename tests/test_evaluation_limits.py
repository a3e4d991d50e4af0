"""Tests of fts_gym.evaluation.limits: per-episode minimum-time brackets, their verified cache, the ratio to the limit.

The last test checks the committed comparison (train/results) when it has the limits file.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from fts_gym.evaluation import evaluate, evaluate_expert
from fts_gym.evaluation import limits as L
from fts_gym.training.compare import PolicyRun

LINEAR = "fts_gym/LinearSystem-v0"
SCALAR = "fts_gym/ScalarTracking-v0"
SEED = 1_000_000
RESULTS = Path(__file__).resolve().parent.parent / "train" / "results"


@pytest.fixture(scope="module")
def expert() -> PolicyRun:
    return PolicyRun(LINEAR, "expert", "expert", evaluate_expert(LINEAR, 4, seed=SEED))


def test_brackets_are_for_the_episodes_starts_and_bound_the_expert(expert: PolicyRun) -> None:
    starts = L.episode_starts([expert])[LINEAR]
    assert sorted(starts) == [0, 1, 2, 3]
    rows = L.bracket_episodes(LINEAR, starts)
    for (row, result), ep in zip(rows, expert.episodes):
        assert row.seed == ep.seed == SEED + ep.episode and row.initial_state == tuple(ep.initial_state)
        assert 0 <= row.lower <= row.upper and row.method == result.method
        assert ep.time_to_goal >= row.lower  # the paper expert keeps the input box: never below the limit
    ratios = L.ratios_to_limit(expert, {r.episode: r for r, _ in rows})
    assert len(ratios) == 4 and min(ratios) >= 1.0


def test_cache_is_reused_only_when_the_initial_states_match(
    tmp_path: Path, expert: PolicyRun, monkeypatch: pytest.MonkeyPatch
) -> None:
    messages: list[str] = []
    first = L.resolve_limits([expert], tmp_path, log=messages.append)
    assert "computed" in messages[-1]
    stored = L.read_limits(tmp_path / L.LIMITS_FILE)
    assert stored == [first[LINEAR][i] for i in range(4)]  # exact round trip (repr floats, JSON states)

    def no_compute(*args: object) -> None:
        raise AssertionError("the cache should have been used")

    monkeypatch.setattr(L, "bracket_episodes", no_compute)
    assert L.resolve_limits([expert], tmp_path, log=messages.append) == first
    assert "reused" in messages[-1]
    monkeypatch.undo()

    # the same episodes from other starts (eval seed 7): the stored rows must not be used
    other = PolicyRun(LINEAR, "expert", "expert", evaluate_expert(LINEAR, 4, seed=7))
    again = L.resolve_limits([other], tmp_path, log=messages.append)
    assert "computed" in messages[-1]
    assert [again[LINEAR][i].initial_state for i in range(4)] == [
        tuple(e.initial_state) for e in other.episodes
    ]
    # one changed digit of one stored state is enough to recompute
    text = (tmp_path / L.LIMITS_FILE).read_text()
    x = repr(other.episodes[2].initial_state[0])
    (tmp_path / L.LIMITS_FILE).write_text(text.replace(x, repr(float(x) + 1e-12), 1))
    L.resolve_limits([other], tmp_path, log=messages.append)
    assert "computed" in messages[-1]


def test_an_unreadable_cache_is_recomputed(tmp_path: Path, expert: PolicyRun) -> None:
    (tmp_path / L.LIMITS_FILE).write_text("env_id,lower\nx,1\n")
    with pytest.raises(ValueError, match="columns must be"):
        L.read_limits(tmp_path / L.LIMITS_FILE)
    messages: list[str] = []
    out = L.resolve_limits([expert], tmp_path, log=messages.append)
    assert "ignoring" in messages[0] and len(out[LINEAR]) == 4
    assert len(L.read_limits(tmp_path / L.LIMITS_FILE)) == 4


def test_fresh_rows_are_used_only_for_matching_starts(tmp_path: Path, expert: PolicyRun) -> None:
    rows = [r for r, _ in L.bracket_episodes(LINEAR, L.episode_starts([expert])[LINEAR])]
    fake = [dataclasses.replace(r, lower=0.0, method="fake") for r in rows]
    messages: list[str] = []
    assert L.resolve_limits([expert], tmp_path, fresh=fake, log=messages.append)[LINEAR][0].method == "fake"
    moved = [dataclasses.replace(r, seed=r.seed + 1) for r in fake]
    out = L.resolve_limits([expert], tmp_path / "b", fresh=moved, log=messages.append)
    assert out[LINEAR][0].method != "fake" and "computed" in messages[-1]


def test_scalar_tracking_has_no_bracket_and_no_ratio() -> None:
    run = PolicyRun(SCALAR, "expert", "expert", evaluate_expert(SCALAR, 2, seed=SEED))
    rows = L.bracket_episodes(SCALAR, L.episode_starts([run])[SCALAR])
    assert all(
        result is None and math.isnan(r.lower) and r.method.startswith("unsupported") for r, result in rows
    )
    assert L.ratios_to_limit(run, {r.episode: r for r, _ in rows}) == []
    assert "none" in L.bracket_sentence({r.episode: r for r, _ in rows})
    assert not L.has_minimum_time(SCALAR) and L.has_minimum_time(LINEAR)
    with pytest.raises(ValueError, match="ScalarTracking-v0' has no minimum-time bracket"):
        L.oracle_episodes(SCALAR, 2, SEED)


def test_the_oracle_replays_each_episodes_own_sequence_and_settles_at_the_upper_bound(
    expert: PolicyRun,
) -> None:
    episodes, rows = L.oracle_episodes(LINEAR, 4, SEED)
    assert [r.initial_state for r in rows] == [tuple(ep.initial_state) for ep in expert.episodes]
    assert [ep.time_to_goal for ep in episodes] == [r.upper for r in rows]
    assert all(ep.success for ep in episodes)


def test_unpaired_runs_and_too_fast_episodes_are_reported(expert: PolicyRun) -> None:
    other = PolicyRun(LINEAR, "p", "ppo", evaluate(lambda obs: [0.0, 0.0], LINEAR, 4, seed=7))
    with pytest.raises(ValueError, match="disagree on episode 0"):
        L.episode_starts([expert, other])
    limits = {
        LINEAR: {r.episode: r for r, _ in L.bracket_episodes(LINEAR, L.episode_starts([expert])[LINEAR])}
    }
    assert L.below_limit([expert], limits) == []
    ep = expert.episodes[1]
    lower = limits[LINEAR][1].lower
    cheat = PolicyRun(LINEAR, "cheat", "ppo", [dataclasses.replace(ep, time_to_goal=lower - 0.05)])
    assert [b["policy"] for b in L.below_limit([cheat], limits)] == ["cheat"]
    unsafe = PolicyRun(LINEAR, "u", "ppo", [dataclasses.replace(ep, time_to_goal=lower - 0.05, cost=1.0)])
    assert (
        L.below_limit([unsafe], limits) == [] and len(L.below_limit([unsafe], limits, safe_only=False)) == 1
    )


def _committed() -> tuple[list[dict[str, str]], dict[tuple[str, int], dict[str, str]]]:
    if not (RESULTS / L.LIMITS_FILE).exists():
        pytest.skip(f"no {L.LIMITS_FILE} in {RESULTS} yet: rerun `fts-gym compare` to commit the limits")
    with open(RESULTS / "comparison.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not any(r["policy"] == "oracle" for r in rows):
        pytest.skip(f"{RESULTS}/comparison.csv has no reference rows yet (written before the limits)")
    with open(RESULTS / L.LIMITS_FILE, newline="") as fh:
        limits = {(r["env_id"], int(r["episode"])): r for r in csv.DictReader(fh)}
    return rows, limits


def test_committed_comparison_respects_the_physical_limit() -> None:
    rows, limits = _committed()
    for (env_id, episode), lim in limits.items():
        lower, upper = float(lim["lower"]), float(lim["upper"])
        assert (math.isnan(lower) and lim["method"].startswith("unsupported")) or lower <= upper, (
            env_id,
            episode,
        )
    checked = 0
    for r in rows:
        lim = limits[(r["env_id"], int(r["episode"]))]
        assert lim["initial_state"] == r["initial_state"] and int(lim["seed"]) == int(r["seed"])
        ttg, lower = float(r["time_to_goal"]), float(lim["lower"])
        safe = float(r["cost"]) == 0 and not int(r["collision"])
        if np.isfinite(ttg) and np.isfinite(lower) and safe:
            assert ttg >= lower * (1 - L.BELOW_TOLERANCE), (
                r["env_id"],
                r["policy"],
                r["episode"],
                ttg,
                lower,
            )
            checked += 1
        if r["policy"] == "oracle" and math.isfinite(float(lim["upper"])):
            assert ttg == float(lim["upper"])  # the replayed sequence achieves the bracket's upper bound
    assert checked > 0
