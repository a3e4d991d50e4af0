"""``teachers``, ``robustness`` and ``export`` load the checkpoint ``fts-gym compare`` evaluates, and say which."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from conftest import write_tiny_hyperparams

from fts_gym.evaluation import evaluate
from fts_gym.evaluation.environments import EVAL_SEED
from fts_gym.training import checkpoint_eval, compare_jobs
from fts_gym.training.checkpoint_eval import checkpoint_label, evaluated_checkpoint
from fts_gym.training.predictor import checkpoint_predictor, load_predictor
from fts_gym.training.rundir import final_model, list_checkpoints

ENV = "fts_gym/ScalarTracking-v0"


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny PPO run with two checkpoints, in a comparison's ``<budget>steps-<hash>`` folder."""
    from fts_gym.training.train import train

    root = tmp_path_factory.mktemp("evaluated")
    yml = write_tiny_hyperparams(root / "tiny", n_steps=32)
    train(
        ENV,
        timesteps=128,
        seed=0,
        out=root / "models" / "128steps-test",
        hyperparams_path=yml,
        checkpoint_every=64,
    )
    return root / "models"


def _run(scratch: Path) -> Path:
    return scratch / "128steps-test" / "ScalarTracking-v0" / "seed_0"


def _prefer_first(monkeypatch: pytest.MonkeyPatch, run: Path) -> int:
    """A validation curve that favours the first checkpoint, seen by compare and by the shared selection alike."""
    first, last = [c.num_timesteps for c in list_checkpoints(run)]
    rows = [
        {"num_timesteps": steps, "success_rate": rate, "episodes": 20, "eval_seed": 0}
        for steps, rate in ((first, 1.0), (last, 0.0))
    ]
    for module in (checkpoint_eval, compare_jobs):
        monkeypatch.setattr(module, "checkpoint_success_curve", lambda run_dir, *a, **k: rows)
    return first


def _compare_pick(scratch: Path, episodes: int) -> object:
    """The comparison's own job on the finished run: it evaluates, it does not retrain."""
    spec = dict(
        env_id=ENV,
        seed=0,
        algo="ppo",
        models_out=str(scratch / "128steps-test"),
        total=128,
        episodes=episodes,
        eval_seed=EVAL_SEED,
    )
    return compare_jobs.train_and_evaluate_job(spec)


def _same_actions(a: object, b: object) -> bool:
    obs = np.random.default_rng(0).normal(size=(50, 3)) * 2.0
    return np.array_equal(a.predict(obs)[0], b.predict(obs)[0])  # type: ignore[attr-defined]


def test_the_shared_selection_is_compares_on_the_real_curve(scratch: Path) -> None:
    run = _run(scratch)
    chosen, curve = evaluated_checkpoint(run)
    assert [row["num_timesteps"] for row in curve] == [64, 128]
    assert chosen.num_timesteps == _compare_pick(scratch, 2).evaluated_timesteps
    final, none = evaluated_checkpoint(run, "final")
    assert final.path == run and none == []
    with pytest.raises(ValueError, match="'best'"):
        evaluated_checkpoint(run, "best")
    with pytest.raises(ValueError, match="no finished model"):
        evaluated_checkpoint(scratch)


def test_teachers_final_episodes_are_of_the_compared_checkpoint(
    scratch: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fts_gym.training.teachers import StudyPlan, scratch_record
    from fts_gym.training.teachers_report import record_row, study_markdown, summarize_study

    run = _run(scratch)
    first = _prefer_first(monkeypatch, run)
    compared = _compare_pick(scratch, 3)
    assert compared.evaluated_timesteps == first  # not the final model
    plan = StudyPlan(envs=[ENV], seeds=[0], scratch_models=scratch, episodes=3, probe_episodes=2)
    record = scratch_record(plan, ENV, 0)
    assert record.evaluated_timesteps == first and record.env_steps == 128
    (checkpoint,) = [c for c in list_checkpoints(run) if c.num_timesteps == first]
    rows = [e.as_row() for e in record.episodes]
    assert rows == [
        e.as_row()
        for e in evaluate(checkpoint_predictor(run, checkpoint), ENV, 3, seed=EVAL_SEED, batched=True)
    ]
    assert rows != [e.as_row() for e in evaluate(load_predictor(run), ENV, 3, seed=EVAL_SEED, batched=True)]
    np.testing.assert_allclose(  # compare's own rollouts (one env at a time) of the same checkpoint
        [e.final_error for e in record.episodes], [e.final_error for e in compared.episodes], rtol=1e-6
    )
    assert record_row(record)["evaluated_timesteps"] == first
    summary = summarize_study([record])
    assert summary[ENV]["methods"]["ppo"]["evaluated_timesteps"] == [first]
    assert f"Evaluated checkpoints (steps of the run's PPO steps, per seed): ppo {first} of 128." in (
        study_markdown(plan, summary, 1.0)
    )


def test_robustness_sweeps_the_compared_checkpoint_and_names_it(
    scratch: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fts_gym.experiments.robustness_run import sweep_policies

    run = _run(scratch)
    first = _prefer_first(monkeypatch, run)
    policies, described = sweep_policies(ENV, [scratch])
    (checkpoint,) = [c for c in list_checkpoints(run) if c.num_timesteps == first]
    assert _same_actions(policies["ppo"], checkpoint_predictor(run, checkpoint))
    assert not _same_actions(policies["ppo"], load_predictor(run))  # the final model is another policy
    assert f"checkpoint step_{first:010d} of 128 steps, the one fts-gym compare evaluates" in described["ppo"]
    monkeypatch.undo()
    done = final_model(run)
    assert checkpoint_label(run, done) == "final model (128 steps)"
