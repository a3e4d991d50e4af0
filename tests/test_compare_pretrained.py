"""``fts-gym compare --pretrained``: the committed policies against the experts, no training."""

from __future__ import annotations

import json
import shutil
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from fts_gym.cli import main
from fts_gym.cli.pretrained import summary_lines
from fts_gym.policies import PretrainedPolicy, policies_dir
from fts_gym.training.compare_outputs import LEARNED_SUCCESS
from fts_gym.training.compare_pretrained import compare_pretrained, split_learned

LINEAR = "fts_gym/LinearSystem-v0"


def _failing_copy(root: Path) -> Path:
    """A policies folder with one learned LinearSystem policy and one whose output is always +1 (never settles)."""
    src = policies_dir() / "LinearSystem-v0"
    dst = root / "LinearSystem-v0"
    dst.mkdir(parents=True)
    for suffix in (".json", ".npz"):
        shutil.copy(src / f"ppo_seed0{suffix}", dst / f"ppo_seed0{suffix}")
    spec = json.loads((src / "ppo_seed0.json").read_text())
    spec["network"] = {"layers": [{"weight": "w", "bias": "b", "activation": None}]}
    spec.update(seed=7, weights="ppo_seed7.npz")
    n, m = spec["observation"]["dim"], spec["action"]["dim"]
    np.savez(dst / "ppo_seed7.npz", w=np.zeros((m, n)), b=np.full(m, 5.0))
    import hashlib

    spec["weights_sha256"] = hashlib.sha256((dst / "ppo_seed7.npz").read_bytes()).hexdigest()
    (dst / "ppo_seed7.json").write_text(json.dumps(spec))
    assert PretrainedPolicy.load(dst / "ppo_seed7.json").predict(np.zeros(n))[0].tolist() == [1.0] * m
    return root


def test_a_policy_below_90_percent_is_left_out_and_listed(tmp_path: Path) -> None:
    root = _failing_copy(tmp_path / "policies")
    result = compare_pretrained([LINEAR], episodes=6, out=tmp_path / "out", root=root)
    assert [d["policy"] for d in result["did_not_learn"]] == ["ppo_seed7"]
    assert result["did_not_learn"][0]["success_rate"] < LEARNED_SUCCESS
    per_policy = result["summaries"][LINEAR]
    assert "ppo_seed7" not in per_policy and per_policy["ppo_seed0"]["success_rate"] >= LEARNED_SUCCESS
    assert per_policy["across_seeds"]["ppo"]["success"]["seeds"] == [0]
    saved = json.loads((tmp_path / "out" / "comparison.json").read_text())
    assert saved["did_not_learn"][0]["policy"] == "ppo_seed7"
    md = (tmp_path / "out" / "comparison.md").read_text()
    assert "## Did not learn" in md and "ppo_seed7" in md
    lines = summary_lines(result["summaries"], ["ppo"], result["did_not_learn"], LEARNED_SUCCESS)
    names = [line.split()[0] for line in lines[1:]]
    assert names[:4] == ["expert", "expert_tuned", "exponential", "oracle"] and names[4] == "PPO"
    assert all("violation rate" in line for line in lines[1:6])
    assert lines[-1].startswith("  did not learn") and "ppo_seed7 (0%)" in lines[-1]


def test_split_learned_keeps_references_whatever_their_success() -> None:
    from fts_gym.training.compare_jobs import PolicyRun

    class Ep:
        def __init__(self, success: bool) -> None:
            self.success = success

    runs = [
        PolicyRun(LINEAR, "expert", "expert", [Ep(False)]),
        PolicyRun(LINEAR, "ppo_seed0", "ppo", [Ep(True)] * 9 + [Ep(False)], train_seed=0),
        PolicyRun(LINEAR, "ppo_seed1", "ppo", [Ep(True)] * 8 + [Ep(False)] * 2, train_seed=1),
    ]
    kept, dropped = split_learned(runs)
    assert [r.policy for r in kept] == ["expert", "ppo_seed0"]  # 90% stays, 80% goes
    assert dropped == [
        {
            "env_id": LINEAR,
            "policy": "ppo_seed1",
            "kind": "ppo",
            "train_seed": 1,
            "success_rate": 0.8,
            "episodes": 10,
        }
    ]


def test_cli_compare_pretrained_prints_every_policy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        ["compare", "--pretrained", "--env", "ScalarTracking-v0", "--episodes", "4", "--out", str(tmp_path)]
    )  # every committed ScalarTracking policy learned (PPO and SAC, 5 seeds each)
    out = capsys.readouterr().out
    assert code == 0, out
    for name in ("expert ", "expert_tuned", "exponential", "PPO (5 seeds, IQM)", "SAC (5 seeds, IQM)"):
        assert name in out
    committed = files("fts_gym").joinpath("data", "policies", "ScalarTracking-v0")
    n_policies = sum(1 for entry in committed.iterdir() if entry.name.endswith(".json"))
    assert n_policies == 10
    assert f"status: every learned policy ({n_policies}) reached 90% success" in out
    assert (tmp_path / "comparison.md").is_file()


@pytest.mark.parametrize(
    ("option", "message"),
    [
        (["--seeds", "0"], "--seeds apply only to training"),
        (["--checkpoint", "final"], "--checkpoint does not apply to --pretrained"),
    ],
)
def test_cli_compare_pretrained_refuses_options_that_do_not_apply(
    option: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["compare", "--pretrained", *option, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not any(tmp_path.iterdir())  # refused before anything is written


def test_learner_row_names_the_worst_seed_the_iqm_trims() -> None:
    from fts_gym.cli.pretrained import _learner_row

    def entry(values: list[float], iqm: float) -> dict:
        return {"iqm": iqm, "per_group": values, "seeds": [0, 1, 2, 3, 4], "n_groups": 5}

    agg = {
        "success": entry([1.0] * 5, 1.0),
        "time_to_goal_median": entry([4.0] * 5, 4.0),
        "violation": entry([0.0, 0.0, 0.0, 0.59, 0.0], 0.0),
    }
    row = _learner_row("ppo", agg)
    assert "PPO (5 seeds, IQM)" in row and "violation rate   0% (seed 3: 59%)" in row
    agg["violation"] = entry([0.0] * 5, 0.0)
    assert "seed" not in _learner_row("ppo", agg).split("IQM)")[1]


def test_oracle_chunks_merge_into_the_unchunked_run(tmp_path: Path) -> None:
    from fts_gym.training.compare_jobs import expert_job
    from fts_gym.training.compare_pretrained import _chunks, merge_oracle_chunks

    spec = dict(env_id=LINEAR, policy="oracle", episodes=5, eval_seed=1000)
    chunks = _chunks(spec, 2)
    assert [(c["episodes"], c["eval_seed"]) for c in chunks] == [(2, 1000), (3, 1002)]
    whole = expert_job(spec)
    (merged,) = merge_oracle_chunks([expert_job(c) for c in chunks], eval_seed=1000)
    assert [ep.episode for ep in merged.episodes] == [0, 1, 2, 3, 4] == [lim.episode for lim in merged.limits]
    assert [ep.as_row() for ep in merged.episodes] == [ep.as_row() for ep in whole.episodes]
    assert merged.limits == whole.limits


def test_pretrained_job_reports_the_exported_checkpoint(tmp_path: Path) -> None:
    from fts_gym.benchmark.comparison_tables import _checkpoint_cell
    from fts_gym.training.compare_pretrained import pretrained_job

    nint = "fts_gym/NIntegrator-v0"
    path = policies_dir() / "NIntegrator-v0" / "sac_seed2.json"  # validation picked 8e5 of its 2e6 steps
    spec = dict(env_id=nint, episodes=2, eval_seed=1_000_000, path=str(path))
    run = pretrained_job(spec)
    assert (run.evaluated_timesteps, run.train_timesteps) == (800_000, 2_000_000)
    assert _checkpoint_cell(run) == "800000 (best on validation; final model: 0% on validation)"
    old = json.loads(path.read_text())  # a file exported before the selection: its final model
    for key in ("trained_timesteps", "checkpoint"):
        del old[key]
    old["num_timesteps"] = 2_000_000
    shutil.copy(path.with_suffix(".npz"), tmp_path / "sac_seed2.npz")
    (tmp_path / "sac_seed2.json").write_text(json.dumps(old))
    run = pretrained_job(dict(spec, path=str(tmp_path / "sac_seed2.json")))
    assert (run.evaluated_timesteps, run.train_timesteps) == (2_000_000, 2_000_000)
    assert _checkpoint_cell(run) == "2000000 (final)"


def test_compare_command_records_a_non_default_checkpoint_selection() -> None:
    from fts_gym.cli import build_parser
    from fts_gym.cli.learn import compare_command

    parser = build_parser()
    assert "--checkpoint" not in compare_command(parser.parse_args(["compare"]))
    assert compare_command(parser.parse_args(["compare", "--checkpoint", "final"])).endswith(
        "--checkpoint final"
    )
    with pytest.raises(SystemExit):
        parser.parse_args(["compare", "--checkpoint", "best"])


def test_the_committed_safe_learner_holds_its_budget_on_every_seed() -> None:
    """PPO-PID-Lagrangian's five committed seeds, at their "safe" checkpoints: <= 1% violating episodes each."""
    from fts_gym.evaluation import evaluate
    from fts_gym.evaluation.environments import EVAL_EPISODES, EVAL_SEED

    obstacle = "fts_gym/ObstacleReaching-v0"
    folder = policies_dir() / "ObstacleReaching-v0"
    for seed in range(5):
        policy = PretrainedPolicy.load(folder / f"ppo_pid_lagrangian_seed{seed}.json")
        assert (policy.learner, policy.train_seed, policy.env_id) == ("ppo_pid_lagrangian", seed, obstacle)
        checkpoint = policy.spec["checkpoint"]
        assert checkpoint["selection"] == "safe"
        (picked,) = [r for r in checkpoint["eval_curve"] if r["num_timesteps"] == policy.num_timesteps]
        assert picked["episodes"] == 100 and picked["violation_rate"] == 0.0 and picked["success_rate"] == 1.0
        episodes = evaluate(policy, obstacle, EVAL_EPISODES, seed=EVAL_SEED, batched=True)
        assert np.mean([ep.cost > 0 for ep in episodes]) <= 0.01, seed
        assert np.mean([ep.success for ep in episodes]) >= LEARNED_SUCCESS, seed
    # PPO-Lagrangian stays beside it as the reference it improves on.
    assert len(list(folder.glob("ppo_lagrangian_seed*.json"))) == 5
