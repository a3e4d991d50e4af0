"""fts-gym tune-expert: argument errors exit 2 before any work; a tiny study writes its record."""

from __future__ import annotations

import json

import pytest

from fts_gym.cli import main

pytest.importorskip("optuna")


def test_unknown_env_and_bad_counts_exit_2(tmp_path, capsys) -> None:
    assert main(["tune-expert", "--env", "fts_gym/Nope-v0"]) == 2
    assert "unknown env id" in capsys.readouterr().err
    assert main(["tune-expert", "--env", "fts_gym/LinearSystem-v0", "--n-trials", "many"]) == 2
    assert "--n-trials expects a whole number" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = blocker / "gains.json"
    assert main(["tune-expert", "--env", "fts_gym/LinearSystem-v0", "--output", str(out)]) == 2
    assert "--output" in capsys.readouterr().err


def test_tiny_study_writes_a_record_and_resumes(tmp_path, capsys) -> None:
    out = tmp_path / "tuned.json"
    argv = [
        "tune-expert",
        "--env",
        "fts_gym/LinearSystem-v0",
        "--n-trials",
        "2",
        "--n-episodes",
        "2",
        "--n-validation",
        "0",
        "--verify-episodes",
        "0",
        "--study-path",
        str(tmp_path / "study.db"),
        "--output",
        str(out),
    ]
    assert main(argv) == 0
    record = json.loads(out.read_text())["fts_gym/LinearSystem-v0"]
    assert record["n_trials"] == 2 and set(record["gains"]) == {"K1", "alpha"}
    capsys.readouterr()
    assert main(argv) == 0  # the study already holds 2 trials: nothing new runs, same gains
    assert json.loads(out.read_text())["fts_gym/LinearSystem-v0"]["gains"] == record["gains"]
