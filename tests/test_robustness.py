"""fts-gym robustness: kinds, the predicted neighbourhood against the measured one, the CLI end to end."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import fts_gym
from fts_gym.cli import main
from fts_gym.evaluation import evaluate
from fts_gym.experiments.robustness import (
    KINDS,
    find_runs,
    kind_of,
    perturbation_for,
    point_statistics,
    predicted_neighbourhood,
)


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_kind_builds_a_perturbation_and_is_recognised_again(kind: str) -> None:
    p = perturbation_for(kind, 2.0 if kind == "delay" else 0.3)
    assert not p.is_off
    assert kind_of(p.to_dict()) == kind
    assert kind_of(None) is None and kind_of({}) is None


def test_perturbation_for_refuses_bad_kinds_and_levels() -> None:
    with pytest.raises(ValueError, match="unknown perturbation kind 'gust'"):
        perturbation_for("gust", 1.0)
    with pytest.raises(ValueError, match=r"whole control periods, got 1\.5"):
        perturbation_for("delay", 1.5)
    with pytest.raises(ValueError, match=r"mismatch .*1\.2"):
        perturbation_for("mismatch", 1.2)


def test_default_sweep_covers_every_env_with_two_kinds_of_five_levels() -> None:
    sweeps = {env_id: fts_gym.envs.registry.get_task(env_id).robustness_sweep for env_id in fts_gym.ENV_IDS}
    assert all(sweep is not None for sweep in sweeps.values())
    for kinds in sweeps.values():
        assert len(kinds) >= 2 and all(len(levels) >= 5 for levels in kinds.values())
        for kind, levels in kinds.items():
            for level in levels:
                perturbation_for(kind, level)


def test_scalar_law_holds_the_error_in_the_predicted_neighbourhood() -> None:
    """Lemma Sclr FT under a constant matched d: |e| -> (|b| d / k)^(1/alpha); the sampled loop agrees."""
    env = gym.make("fts_gym/ScalarTracking-v0")
    expert = fts_gym.make_expert(env)
    for d in (0.5, 1.0, 2.0):
        predicted = predicted_neighbourhood(env, expert, "matched_constant", d)
        assert predicted == pytest.approx((d / expert.k) ** (1 / expert.alpha))
        kwargs = {"perturbation": perturbation_for("matched_constant", d).to_dict()}
        episodes = evaluate(expert, "fts_gym/ScalarTracking-v0", 10, 0, kwargs, batched=True)
        residual = np.median([ep.residual_error for ep in episodes])
        assert 0.8 * predicted < residual < 1.25 * predicted, (d, predicted, residual)
    assert math.isnan(predicted_neighbourhood(env, expert, "noise", 0.1))


def test_point_statistics_rates_and_medians() -> None:
    env_id = "fts_gym/ObstacleReaching-v0"
    episodes = evaluate(fts_gym.make_expert(env_id), env_id, 8, 0, batched=True)
    stats = point_statistics(episodes, n_boot=50)
    assert stats["n"] == 8 and stats["success_rate"] == 1.0 and stats["violation_rate"] == 0.0
    lo, hi = stats["success_ci"]
    assert lo < 1.0 <= hi
    assert stats["time_to_goal_ci"][0] <= stats["time_to_goal"] <= stats["time_to_goal_ci"][1]


def test_find_runs_reads_configs_and_classifies_perturbed_runs(tmp_path) -> None:
    for name, kwargs in (
        ("a", {}),
        ("b", {"perturbation": {"mismatch": 0.5, "randomize_mismatch": True}}),
        ("c", {"dt": 0.1}),
    ):
        run = tmp_path / name / "seed_0"
        run.mkdir(parents=True)
        (run / "config.json").write_text(
            json.dumps({"env_id": "fts_gym/LinearSystem-v0", "env_kwargs": kwargs})
        )
        (run / "model.zip").write_bytes(b"")
    runs = find_runs([tmp_path], "fts_gym/LinearSystem-v0")
    assert [(r.path.parent.name, r.kind) for r in runs] == [("a", None), ("b", "mismatch_random")]
    assert find_runs([tmp_path], "fts_gym/NIntegrator-v0") == []


def test_cli_end_to_end_on_a_tiny_sweep(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    (tmp_path / "none").mkdir()  # a models folder without runs: the experts only
    code = main(
        [
            "robustness",
            "--env",
            "ObstacleReaching-v0",
            "--kind",
            "matched_random",
            "--levels",
            "0",
            "2",
            "--episodes",
            "4",
            "--bootstrap",
            "20",
            "--models",
            str(tmp_path / "none"),
            "--out",
            str(out),
        ]
    )
    assert code == 0
    record = json.loads((out / "ObstacleReaching-v0.json").read_text())
    rows = record["rows"]
    assert [(r["level"], r["policy"]) for r in rows] == [
        (0.0, "expert"),
        (0.0, "expert_tuned"),
        (2.0, "expert"),
        (2.0, "expert_tuned"),
    ]
    assert rows[0]["n"] == 4 and rows[0]["success_rate"] == 1.0
    assert rows[2]["predicted_neighbourhood"] > 0.0 and rows[0]["predicted_neighbourhood"] == 0.0
    csv_lines = (out / "ObstacleReaching-v0.csv").read_text().splitlines()
    assert len(csv_lines) == 5 and csv_lines[0].startswith("env_id,kind,level,policy")
    assert (out / "ObstacleReaching-v0.png").stat().st_size > 1000
    # The same episodes as an evaluation of the perturbed env with the same seeds.
    expert = fts_gym.make_expert("fts_gym/ObstacleReaching-v0")
    kwargs = {"perturbation": perturbation_for("matched_random", 2.0).to_dict()}
    episodes = evaluate(expert, "fts_gym/ObstacleReaching-v0", 4, 0, kwargs, batched=True)
    assert rows[2]["residual_error"] == pytest.approx(float(np.median([e.residual_error for e in episodes])))


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--kind", "gust", "--levels", "1"], "unknown --kind 'gust'"),
        (["--kind", "noise", "--levels", "x"], "--levels expects numbers, got 'x'"),
        (["--kind", "noise", "--levels", "-1"], "noise_scale .*-1"),
        (["--kind", "noise"], "give --kind KIND and --levels"),
        (["--default-sweep", "--kind", "noise", "--levels", "1"], "either --default-sweep"),
        (["--kind", "noise", "--levels", "1", "--episodes", "0"], "--episodes must be >= 1, got 0"),
    ],
)
def test_cli_errors_exit_2_with_one_line(argv, message: str, capsys, tmp_path) -> None:
    assert main(["robustness", "--env", "LinearSystem-v0", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    import re

    assert re.search(message, err), err


def test_train_with_a_perturbation_records_it_and_the_sweep_finds_the_run(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    from conftest import write_tiny_hyperparams

    from fts_gym.experiments.robustness_run import sweep_policies

    yml = write_tiny_hyperparams(tmp_path / "tiny", n_steps=32)
    models = tmp_path / "models"
    perturbation = '{"mismatch": 0.3, "randomize_mismatch": true}'
    argv = [
        "train",
        "--env",
        "ScalarTracking-v0",
        "--env-kwargs",
        '{"perturbation": ' + perturbation + "}",
        "--timesteps",
        "64",
        "--hyperparams",
        str(yml),
        "--out",
        str(models),
        "--no-progress",
    ]
    assert main(argv) == 0
    (config_path,) = models.glob("**/seed_0/config.json")
    config = json.loads(config_path.read_text())
    assert config["env_kwargs"]["perturbation"]["mismatch"] == 0.3
    policies, described = sweep_policies("fts_gym/ScalarTracking-v0", [models])
    assert sorted(policies) == ["expert", "expert_tuned", "ppo_dr[mismatch_random]"]
    assert (
        main(
            [
                "train",
                "--env",
                "ScalarTracking-v0",
                "--env-kwargs",
                '{"perturbation": {"delay": -1}}',
                "--out",
                str(models),
            ]
        )
        == 2
    )


def test_linear_law_stays_inside_its_lyapunov_ultimate_bound() -> None:
    """Theorem FTS Lin Sys's law under a constant matched d: the held error is inside the (conservative) bound."""
    env_id = "fts_gym/LinearSystem-v0"
    env = gym.make(env_id)
    expert = fts_gym.make_expert(env)
    bounds = [predicted_neighbourhood(env, expert, "matched_constant", d) for d in (0.0, 0.25, 0.5, 1.0)]
    assert bounds[0] == 0.0 and bounds == sorted(bounds)
    for d, bound in zip((0.25, 0.5, 1.0), bounds[1:]):
        kwargs = {"perturbation": perturbation_for("matched_constant", d).to_dict()}
        episodes = evaluate(expert, env_id, 10, 0, kwargs, batched=True)
        assert max(ep.residual_error for ep in episodes) <= bound, d
