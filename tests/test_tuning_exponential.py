"""Tuning the exponential baselines (alpha = 1 laws) the same way as the finite-time experts; their committed gains."""

from __future__ import annotations

import dataclasses
import json
import shlex

import numpy as np
import pytest

import fts_gym
from fts_gym import make_expert
from fts_gym.benchmark.tuning import (
    TUNING_SEED,
    TuneExpertArgs,
    command_line,
    compare_gains,
    gains_from_params,
    params_from_gains,
    search_space,
    tune_expert,
)
from fts_gym.cli import build_parser
from fts_gym.evaluation.environments import EVAL_SEED
from fts_gym.tasks.tuned_gains import load_tuned_gains, read_tuned_gains, write_tuned_record

optuna = pytest.importorskip("optuna")

SCALAR = "fts_gym/ScalarTracking-v0"
#: The envs whose exponential baseline is the expert's own law at alpha = 1; the linear ones use LQR.
ALPHA_ONE = ("fts_gym/UnicycleTracking-v0", "fts_gym/ObstacleReaching-v0", SCALAR)
#: The envs whose exponential baseline is the LQR, its weights Q = diag(q), R = I tuned.
LQR_ENVS = ("fts_gym/LinearSystem-v0", "fts_gym/NIntegrator-v0")
#: Every env has a tuned exponential baseline.
TUNED_EXPONENTIAL = (*ALPHA_ONE, *LQR_ENVS)


def _rerun_form(command: str) -> str:
    """``command`` parsed by today's ``fts-gym`` parser and written back by :func:`command_line`.

    A recorded command a user can rerun as it is equals its own rerun form; an old positional
    ``tune-expert ENV`` form does not parse (argparse exits).
    """
    words = shlex.split(command)
    assert words[:2] == ["fts-gym", "tune-expert"], command
    ns = build_parser().parse_args(words[1:])
    args = TuneExpertArgs(**{f.name: getattr(ns, f.name) for f in dataclasses.fields(TuneExpertArgs)})
    return command_line(ns.env, args)


def _made_by_this_or_an_earlier_version(version: str) -> bool:
    """A committed record names the fts_gym version that made it: a release, not newer than this one."""
    made = tuple(int(part) for part in version.split("."))
    return len(made) == 3 and made <= tuple(int(part) for part in fts_gym.__version__.split(".")[:3])


@pytest.mark.parametrize("env_id", ALPHA_ONE)
def test_exponential_space_is_the_finite_time_space_without_alpha(env_id: str) -> None:
    finite = search_space(env_id)
    exponential = search_space(env_id, law="exponential")
    assert [r.name for r in finite if r.name != "alpha"] == [r.name for r in exponential]
    assert all(r in finite for r in exponential)  # the same boxes
    paper = make_expert(env_id, law="exponential").gains()
    for r, value in params_from_gains(paper, exponential).items():
        box = next(g for g in exponential if g.name == r)
        assert box.low <= value <= box.high  # the default alpha = 1 gains are searched


@pytest.mark.parametrize("env_id", LQR_ENVS)
def test_lqr_space_is_the_diagonal_state_weight_holding_the_untuned_design(env_id: str) -> None:
    space = search_space(env_id, law="exponential")
    n = make_expert(env_id).obs_dim
    assert [r.name for r in space] == [f"q_{i + 1}" for i in range(n)]
    assert all(r.gain == "Q" and r.index == (i, i) and r.log for i, r in enumerate(space))
    assert all(0.0 == r.admissible_low < r.low <= 1.0 <= r.high < r.admissible_high for r in space)
    untuned = make_expert(env_id, law="exponential").gains()  # Q = I, R = I: trial 0 of the study
    assert params_from_gains(untuned, space) == {r.name: 1.0 for r in space}
    gains = gains_from_params({r.name: 10.0 ** (i - 1) for i, r in enumerate(space)}, space)
    np.testing.assert_array_equal(gains["Q"], np.diag([10.0 ** (i - 1) for i in range(n)]))
    expert = make_expert(env_id, law="exponential", **gains)  # R stays I
    np.testing.assert_array_equal(expert.R, np.eye(expert.R.shape[0]))


def test_exponential_space_errors() -> None:
    with pytest.raises(ValueError, match="law must be"):
        search_space(SCALAR, law="linear")


def test_tiny_exponential_study_tunes_the_alpha_one_law(tmp_path) -> None:
    db = tmp_path / "studies.db"
    result = tune_expert(SCALAR, 3, db, n_episodes=4, law="exponential")
    assert result.study_name == f"tune-expert:{SCALAR}:exponential" and set(result.gains) == {"k"}
    study = optuna.load_study(study_name=result.study_name, storage=f"sqlite:///{db}")
    assert study.trials[0].params == {"k": 2.0}  # trial 0: the default gains of the alpha = 1 law
    assert study.user_attrs["settings"]["law"] == "exponential"
    expert = make_expert(SCALAR, law="exponential", **result.gains)
    assert expert.alpha == 1.0 and expert.k == result.gains["k"]
    finite = tune_expert(SCALAR, 2, db, n_episodes=4)  # the finite-time study beside it, unaffected
    assert "law" not in finite.gains and "alpha" in finite.gains


def test_exponential_record_is_stored_beside_the_finite_time_one(tmp_path) -> None:
    records = read_tuned_gains()
    path = tmp_path / "g.json"
    finite = {k: v for k, v in records[SCALAR].items() if k != "exponential"}
    exponential = {**finite, "gains": {"k": 7.5}}
    with pytest.raises(ValueError, match="no finite-time record"):
        write_tuned_record(SCALAR, exponential, path, law="exponential")
    write_tuned_record(SCALAR, finite, path)
    write_tuned_record(SCALAR, exponential, path, law="exponential")
    assert load_tuned_gains(SCALAR, path, law="exponential") == {"k": 7.5}
    assert load_tuned_gains(SCALAR, path) == finite["gains"]
    write_tuned_record(SCALAR, finite, path)  # rewriting the finite-time record keeps the exponential one
    assert json.loads(path.read_text())[SCALAR]["exponential"]["gains"] == {"k": 7.5}
    with pytest.raises(ValueError, match=r"\[exponential\]: unknown gain 'alpha'"):
        write_tuned_record(SCALAR, {**finite, "gains": {"k": 1.0, "alpha": 0.5}}, path, law="exponential")
    with pytest.raises(ValueError, match="no tuned exponential gains"):
        load_tuned_gains("fts_gym/LinearSystem-v0", path, law="exponential")
    assert (
        make_expert(SCALAR, law="exponential", gains="tuned").k
        == load_tuned_gains(SCALAR, law="exponential")["k"]
    )


@pytest.mark.parametrize("env_id", TUNED_EXPONENTIAL)
def test_committed_exponential_gains_are_tuned_searched_and_not_slower(env_id: str) -> None:
    record = read_tuned_gains()[env_id]["exponential"]
    gains = load_tuned_gains(env_id, law="exponential")
    space = search_space(env_id, law="exponential")
    for name, value in params_from_gains(gains, space).items():
        box = next(r for r in space if r.name == name)
        assert box.low <= value <= box.high
    assert record["command"].startswith(f"fts-gym tune-expert --env {env_id} ")
    assert "--law exponential" in record["command"] and _rerun_form(record["command"]) == record["command"]
    assert "--output fts_gym/data/tuned_gains.json" in record["command"]  # the file the gains live in
    assert record["n_trials"] >= 100 and _made_by_this_or_an_earlier_version(record["fts_gym_version"])
    assert record["validation"]["violations"] == 0
    full = record["comparison"]  # 100 comparison episodes, the default gains against the tuned ones
    assert full["seeds"]["first"] == EVAL_SEED
    assert full["tuned"]["median"] <= full["paper"]["median"] and full["tuned"]["violations"] == 0
    score = compare_gains(env_id, gains, 20, EVAL_SEED, law="exponential")  # recomputed on 20 of them
    assert score["tuned"]["median"] <= score["paper"]["median"] and score["tuned"]["unsafe"] == 0


@pytest.mark.parametrize("env_id", LQR_ENVS)
def test_tuned_lqr_is_at_least_as_fast_as_the_identity_weights_on_the_tuning_seeds(env_id: str) -> None:
    record = read_tuned_gains()[env_id]["exponential"]
    seeds = record["seeds"]
    assert seeds["tuning_seed"] == TUNING_SEED and seeds["n_episodes"] == 40
    score = compare_gains(
        env_id, record["gains"], seeds["n_episodes"], seeds["tuning_seed"], law="exponential"
    )
    assert score["paper"]["violations"] == 0 and score["tuned"]["violations"] == 0
    assert score["tuned"]["median"] <= score["paper"]["median"]  # paper = Q = I, R = I, trial 0 of the study
    assert score["tuned"]["median"] == pytest.approx(record["best_median_time_to_goal"], abs=1e-12)
    expert = make_expert(env_id, law="exponential", gains="tuned")
    np.testing.assert_array_equal(expert.Q, np.asarray(record["gains"]["Q"]))
    assert not np.array_equal(expert.K, make_expert(env_id, law="exponential").K)
