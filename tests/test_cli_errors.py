"""User errors of every subcommand fail up front with one line and exit 2, before any
episode or training step; errors from inside the work are not disguised as user errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import fts_gym.evaluation
from fts_gym import cli

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if a baseline episode would run."""

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("an episode ran before the arguments were checked")

    monkeypatch.setattr(fts_gym.benchmark.reporting, "run_baseline", refuse)


def _one_line_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err, err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["baseline", "--env", "LinearSystem-v0", "--seed", "-1"], "--seed must be >= 0, got -1"),
        (["rollout", "--seed", "-1"], "--seed must be >= 0, got -1"),
        (["figures", "--seed", "-2"], "--seed must be >= 0, got -2"),
        (["train", "--env", "LinearSystem-v0", "--seed", "-1"], "--seed must be >= 0, got -1"),
        (["baseline", "--env", "LinearSystem-v0", "--horizon", "1e6"], "at most one day"),
        (["baseline", "--env", "LinearSystem-v0", "--horizon", "0.01"], "at least one step dt = 0.05 s"),
        (
            ["baseline", "--env", "LinearSystem-v0", "--horizon", "0.1", "--env-kwargs", '{"dt": 0.2}'],
            "dt = 0.2 s",
        ),
        (["baseline", "--env", "all", "--horizon", "0.001"], "at least one step dt"),
    ],
)
def test_bad_seed_and_horizon(
    capsys: pytest.CaptureFixture[str], no_work: None, argv: list[str], message: str
) -> None:
    _one_line_exit_2(capsys, argv, message)


@pytest.mark.parametrize("command", ["baseline", "figures", "train", "compare", "bench"])
@pytest.mark.parametrize("case", ["existing file", "under a file", "missing mount"])
def test_unwritable_out_fails_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_work: None, command: str, case: str
) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me")
    out = {"existing file": a_file, "under a file": a_file / "sub", "missing mount": Path("/proc/x")}[case]
    if command == "bench":
        if case == "existing file":
            out = tmp_path  # a file option given a directory
        else:
            out = out / "bench.json"
    argv = {
        "baseline": ["baseline", "--env", "LinearSystem-v0", "--out", str(out)],
        "figures": ["figures", "--out", str(out)],
        "train": ["train", "--env", "LinearSystem-v0", "--out", str(out)],
        "compare": ["compare", "--env", "LinearSystem-v0", "--out", str(out)],
        "bench": ["bench", "--out", str(out)],
    }[command]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert str(out) in err or str(out.parent) in err
    assert a_file.read_text() == "keep me"


def test_baseline_help_prints_a_single_percent_sign(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["baseline", "--help"])
    out = capsys.readouterr().out
    assert "95% bootstrap" in out and "%%" not in out


def test_errors_inside_the_work_keep_their_traceback(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Only the checking step becomes a one-line error; a ValueError from inside a run is a bug to show."""

    def broken(*args: object, **kwargs: object) -> None:
        raise ValueError("internal bug")

    monkeypatch.setattr(fts_gym.benchmark.reporting, "run_baseline", broken)
    with pytest.raises(ValueError, match="internal bug"):
        cli.main(["baseline", "--env", "LinearSystem-v0", "--episodes", "1", "--out", str(tmp_path)])


def test_rollout_seed_error_in_a_real_process_is_one_line() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "fts_gym", "rollout", "--seed", "-1"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and proc.stdout == "", proc.stderr
