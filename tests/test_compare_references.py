"""The reference rows of ``fts-gym compare`` (tuned expert, LQR, oracle) and the ratio to the physical limit.

One tiny-budget comparison (1 PPO seed x 256 steps, 3 paired episodes, ``conftest.smoke_ids``): every
episode's bracket has ``lower <= upper``, no policy that keeps the constraints settles
before the lower bound, and the oracle settles exactly at the upper bound.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import pytest
from conftest import smoke_ids, write_tiny_hyperparams

pytest.importorskip("stable_baselines3")

from fts_gym.evaluation.comparison import learner_kinds
from fts_gym.evaluation.limits import LIMITS_COLUMNS, LIMITS_FILE, below_limit, read_limits
from fts_gym.tasks.tuned_gains import read_tuned_gains
from fts_gym.training.compare import plan_comparison, reference_policies, run_jobs, write_results

EPISODES = 3
SMOKE_IDS = smoke_ids()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("references")
    write_tiny_hyperparams(root / "tiny", n_steps=64)
    plan = plan_comparison(
        envs=SMOKE_IDS,
        seeds=[0],
        episodes=EPISODES,
        timesteps=256,
        out=root / "results",
        models=root / "models",
        hyperparams_path=root / "tiny",
        algos=["ppo"],
    )
    runs = run_jobs(plan)
    messages: list[str] = []
    write_results(runs, plan.out, 1.0, [0], EPISODES, plan.eval_seed, log=messages.append)
    return {"plan": plan, "runs": runs, "messages": messages}


def test_every_env_has_its_reference_rows(tiny: dict[str, Any]) -> None:
    tuned = read_tuned_gains()  # a tuned row wherever the committed file has gains
    expected = {
        "fts_gym/LinearSystem-v0": ["expert", "expert_tuned", "exponential", "oracle"],
        "fts_gym/NIntegrator-v0": ["expert", "expert_tuned", "exponential", "oracle"],
        "fts_gym/ObstacleReaching-v0": ["expert", "expert_tuned", "exponential", "oracle"],
        "fts_gym/UnicycleTracking-v0": ["expert", "expert_tuned", "exponential", "oracle"],
        "fts_gym/ScalarTracking-v0": ["expert", "expert_tuned", "exponential"],
        "fts_gym/ScalarTrackingSaturated-v0": ["expert", "expert_tuned", "exponential", "oracle"],
        "fts_gym/MultiObstacleReaching-v0": ["expert", "expert_tuned", "exponential", "oracle"],
    }
    expected = {e: [p for p in ps if p != "expert_tuned" or e in tuned] for e, ps in expected.items()}
    assert len(tuned) >= 4
    assert {e: reference_policies(e) for e in SMOKE_IDS} == expected
    with open(tiny["plan"].out / "comparison.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for env_id, policies in expected.items():
        env_rows = [r for r in rows if r["env_id"] == env_id]
        order = list(dict.fromkeys(r["policy"] for r in env_rows))
        assert order == [*policies, "ppo_seed0"]  # table order, whatever order the jobs finished in
        kinds = {r["policy"]: r["kind"] for r in env_rows}
        assert kinds["expert"] == "expert" and {kinds[p] for p in policies[1:]} <= {"reference"}
    assert learner_kinds(tiny["runs"]) == ["ppo"]  # references are never learners


def test_brackets_bound_every_policy_and_the_oracle_achieves_the_upper_bound(tiny: dict[str, Any]) -> None:
    out = tiny["plan"].out
    with open(out / LIMITS_FILE, newline="") as fh:
        assert tuple(next(csv.reader(fh))) == LIMITS_COLUMNS
    stored = read_limits(out / LIMITS_FILE)
    assert len(stored) == len(SMOKE_IDS) * EPISODES
    limits: dict[str, dict[int, Any]] = {}
    for row in stored:
        limits.setdefault(row.env_id, {})[row.episode] = row
        if row.env_id == "fts_gym/ScalarTracking-v0":
            assert math.isnan(row.lower) and row.method.startswith("unsupported")
        else:
            assert 0 <= row.lower <= row.upper < math.inf, row
    assert below_limit(tiny["runs"], limits) == []
    for run in tiny["runs"]:
        for ep in run.episodes:
            limit = limits[run.env_id][ep.episode]
            assert limit.initial_state == tuple(ep.initial_state) and limit.seed == ep.seed
            if run.policy == "oracle":
                assert ep.time_to_goal == limit.upper and ep.cost == 0 and not ep.collision
    bracketed = [e for e in SMOKE_IDS if e != "fts_gym/ScalarTracking-v0"]
    assert sum("from the oracle run" in m for m in tiny["messages"]) == len(
        bracketed
    )  # no bracket computed twice


def test_markdown_shows_the_references_and_the_ratio_to_the_limit(tiny: dict[str, Any]) -> None:
    out: Path = tiny["plan"].out
    md = (out / "comparison.md").read_text()
    assert "ratio to the physical limit" in md
    linear = md.split("## fts_gym/LinearSystem-v0")[1].split("\n## ")[0]
    for label in (
        "| Expert |",
        "| Expert, tuned gains |",
        "| Exponential (alpha = 1 / LQR) |",
        "| Oracle (open-loop",
    ):
        assert label in linear
    oracle = next(line for line in linear.splitlines() if line.startswith("| Oracle"))
    assert "| 1 [1, 1] (3 episodes) |" in oracle  # exact brackets: the oracle is at the limit
    scalar = md.split("## fts_gym/ScalarTracking-v0")[1].split("\n## ")[0]
    assert "Physical limit: none" in scalar and "| Oracle" not in scalar
    assert "| Exponential (alpha = 1 / LQR) |" in scalar  # every env has its exponential row
    assert (out / "time_to_limit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_rerun_without_the_oracle_reuses_the_verified_cache(tiny: dict[str, Any]) -> None:
    plan = tiny["plan"]
    before = (plan.out / LIMITS_FILE).read_text()
    runs = [r for r in tiny["runs"] if r.policy != "oracle"]
    messages: list[str] = []
    write_results(runs, plan.out, 1.0, [0], EPISODES, plan.eval_seed, log=messages.append)
    assert sum("reused from" in m for m in messages) == len(SMOKE_IDS)
    assert (plan.out / LIMITS_FILE).read_text() == before
