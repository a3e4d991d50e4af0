"""Tests of ``fts-gym baseline`` and ``fts-gym figures``."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import pytest

from fts_gym import cli
from fts_gym.evaluation import CSV_COLUMNS, METRICS

LINEAR = "fts_gym/LinearSystem-v0"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["baseline", "--env", "fts_gym/Nope-v0"], "unknown env id 'fts_gym/Nope-v0'"),
        (["baseline", "--env", LINEAR, "--env-kwargs", "{dt: 0.1"], "--env-kwargs is not valid JSON"),
        (["baseline", "--env", LINEAR, "--env-kwargs", "[1, 2]"], "--env-kwargs must be a JSON object"),
        (["baseline", "--env", LINEAR, "--gains", "{'k': 1}"], "--gains is not valid JSON"),
        (["baseline", "--env", LINEAR, "--episodes", "-3"], "--episodes must be >= 1, got -3"),
        (["baseline", "--env", LINEAR, "--episodes", "0"], "--episodes must be >= 1, got 0"),
        (
            ["baseline", "--env", LINEAR, "--episodes", "many"],
            "--episodes expects a whole number, got 'many'",
        ),
        (["baseline", "--env", LINEAR, "--seed", "1.5"], "--seed expects a whole number, got '1.5'"),
        (["baseline", "--env", LINEAR, "--horizon", "-1"], "--horizon must be > 0"),
        (
            ["baseline", "--env", LINEAR, "--env-kwargs", '{"dt": -0.1}'],
            "dt must be a finite number > 0, got -0.1",
        ),
        (["baseline", "--env", LINEAR, "--env-kwargs", '{"speed": 3}'], "speed"),
        (["baseline", "--env", "all", "--gains", '{"alpha": 0.5}'], "apply to one env"),
        (["baseline", "--env", LINEAR, "--gains", '{"lambda": 2}'], "lambda"),
        (["baseline", "--env", LINEAR, "--gains", '{"alpha": 1.5}'], "alpha"),
        (["figures", "--episodes", "-1"], "--episodes must be >= 1, got -1"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(capsys, tmp_path, argv: list[str], message: str) -> None:
    code, out, err = run(capsys, *argv, *(["--out", str(tmp_path)] if argv[0] == "baseline" else []))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert message in lines[0] and "Traceback" not in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_unknown_env_id_in_a_real_process_has_no_traceback(tmp_path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "fts_gym", "baseline", "--env", "Nope-v0", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "unknown env id" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_help_of_both_subcommands(capsys) -> None:
    for name in ("baseline", "figures"):
        with pytest.raises(SystemExit) as exc:
            cli.main([name, "--help"])
        assert exc.value.code == 0
        assert "--out" in capsys.readouterr().out


def test_baseline_writes_both_files_with_every_column(capsys, tmp_path) -> None:
    code, out, err = run(
        capsys,
        "baseline",
        "--env",
        "LinearSystem-v0",
        "--episodes",
        "3",
        "--seed",
        "7",
        "--out",
        str(tmp_path),
    )
    assert code == 0, err
    with open(tmp_path / "episodes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    limit_columns = ("limit_lower", "limit_upper", "ratio_to_limit")
    assert len(rows) == 3 and tuple(rows[0]) == (*CSV_COLUMNS, "exact_settling_time", *limit_columns)
    assert all(0.0 < float(r["exact_settling_time"]) <= float(r["settling_time_bound"]) for r in rows)
    assert [int(r["seed"]) for r in rows] == [7, 8, 9]
    assert all(r["success"] == "1" and math.isfinite(float(r["settling_time_bound"])) for r in rows)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["n_episodes"] == 3 and summary["success_rate"] == 1.0
    assert set(summary["metrics"]) == set(METRICS)
    assert summary["metadata"]["env_id"] == LINEAR and summary["metadata"]["seed"] == 7
    assert "LinearSystemExpert" in summary["metadata"]["policy"]
    assert "LinearSystem-v0" in out.splitlines()[0] and "time_to_goal" in out and "summary.json" in out
    # the reference policies on the same episodes, each with the bracket and the ratio to its lower bound
    for policy in ("expert_tuned", "exponential", "oracle"):
        with open(tmp_path / policy / "episodes.csv", newline="") as fh:
            ref = list(csv.DictReader(fh))
        assert [r["initial_state"] for r in ref] == [r["initial_state"] for r in rows]
        assert [r[c] for r in ref for c in limit_columns[:2]] == [
            r[c] for r in rows for c in limit_columns[:2]
        ]
        for r in ref:
            lower, upper, ratio = (float(r[c]) for c in limit_columns)
            assert 0.0 < lower <= upper and ratio == float(r["time_to_goal"]) / lower and ratio >= 1.0
        ref_summary = json.loads((tmp_path / policy / "summary.json").read_text())
        assert ref_summary["metadata"]["policy"] == policy and ref_summary["below_limit"] == 0
        assert ref_summary["ratio_to_limit"]["n"] == 3
    oracle = json.loads((tmp_path / "oracle" / "summary.json").read_text())
    assert oracle["ratio_to_limit"]["median"] == 1.0  # LP brackets are exact: the oracle meets the limit
    assert (
        "LQRExpert"
        in json.loads((tmp_path / "exponential" / "summary.json").read_text())["metadata"]["controller"]
    )
    assert "time / limit" in out and "exponential" in out


def test_baseline_gains_and_env_kwargs_reach_the_run(capsys, tmp_path) -> None:
    code, _, err = run(
        capsys,
        "baseline",
        "--env",
        LINEAR,
        "--episodes",
        "2",
        "--out",
        str(tmp_path),
        "--env-kwargs",
        '{"dt": 0.02}',
        "--gains",
        '{"alpha": 0.8}',
        "--horizon",
        "2",
    )
    assert code == 0, err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["metadata"]["env_kwargs"] == {"dt": 0.02} and summary["metadata"]["gains"] == {
        "alpha": 0.8
    }
    assert "alpha=0.8" in summary["metadata"]["policy"]
    with open(tmp_path / "episodes.csv", newline="") as fh:
        assert {int(r["steps"]) for r in csv.DictReader(fh)} == {100}  # 2 s at dt = 0.02
    with open(tmp_path / "limits.csv", newline="") as fh:  # the brackets are for the same env (dt = 0.02)
        lower = [float(r["lower"]) for r in csv.DictReader(fh)]
    assert len(lower) == 2 and all(abs(t / 0.02 - round(t / 0.02)) < 1e-9 for t in lower)
    exponential = json.loads((tmp_path / "exponential" / "summary.json").read_text())
    assert exponential["metadata"]["env_kwargs"] == {"dt": 0.02} and exponential["n_episodes"] == 2


def test_baseline_all_writes_one_directory_per_env(capsys, tmp_path) -> None:
    code, out, err = run(capsys, "baseline", "--env", "all", "--episodes", "1", "--out", str(tmp_path))
    assert code == 0, err
    import fts_gym

    for env_id in fts_gym.ENV_IDS:
        short = env_id.split("/")[1]
        assert (tmp_path / short / "episodes.csv").is_file() and (tmp_path / short / "summary.json").is_file()
        assert short in out.splitlines()[0]


def test_figures_command_writes_every_png(capsys, tmp_path) -> None:
    from fts_gym.benchmark.plots import PAPER_FIGURES

    code, out, err = run(capsys, "figures", "--episodes", "2", "--out", str(tmp_path))
    assert code == 0, err
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert set(PAPER_FIGURES) <= set(names)
    assert "dt_sweep.png" in names
    sweep = json.loads((tmp_path / "dt_sweep.json").read_text())
    import fts_gym

    assert set(sweep["results"]) == set(fts_gym.ENV_IDS)
    assert [row["dt"] for row in sweep["results"][LINEAR]] == [0.01, 0.02, 0.05, 0.1, 0.2]
    assert all(
        row["horizon"] == pytest.approx(5.0) for row in sweep["results"][LINEAR]
    )  # same seconds at every dt
    assert {"settling_vs_bound_LinearSystem-v0.png", "settling_vs_bound_NIntegrator-v0.png"} <= set(names)
    for name in names:
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert out.count("wrote ") == len(names)


def test_progress_bar_only_on_a_terminal_or_for_long_runs() -> None:
    assert cli.progress_bar(100) is None  # pytest's stderr is not a terminal
    bar = cli.progress_bar(5000)
    assert bar is not None and bar.total == 5000
    bar.close()
