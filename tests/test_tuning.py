"""Tuned experts: search space = the experts' validated ranges, resumable seeded studies, the committed gains."""

from __future__ import annotations

import dataclasses
import json
import math
import shlex
import subprocess
import sys

import numpy as np
import pytest
from conftest import family

import fts_gym
from fts_gym import make_expert
from fts_gym.benchmark.tuning import (
    TUNING_SEED,
    TuneExpertArgs,
    best_feasible_trial,
    check_tuning_seeds,
    command_line,
    compare_gains,
    gains_from_params,
    load_tuned_gains,
    params_from_gains,
    ranked_feasible_trials,
    search_space,
    select_validated_trial,
    tune_expert,
)
from fts_gym.cli import build_parser
from fts_gym.controllers import GainError, lqr_gain
from fts_gym.tasks.tuned_gains import (
    read_tuned_gains,
    write_tuned_record,
)
from fts_gym.training.compare import DEFAULT_EPISODES, DEFAULT_SEEDS, EVAL_SEED

optuna = pytest.importorskip("optuna")

LINEAR = "fts_gym/LinearSystem-v0"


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


def _build(env_id: str, params: dict[str, float]) -> object:
    return make_expert(env_id, **gains_from_params(params, search_space(env_id)))


def _inside(env_id: str) -> dict[str, float]:
    """The paper's gains as search parameters (the point every other test perturbs)."""
    space = search_space(env_id)
    return params_from_gains(make_expert(env_id).gains(), space)


# ---------------------------------------------------------------------- search space
def test_search_space_bounds_lie_inside_the_admissible_intervals(env_id: str) -> None:
    space = search_space(env_id)
    paper = _inside(env_id)
    assert set(paper) == {r.name for r in space}
    for r in space:
        assert r.admissible_low < r.low < r.high < r.admissible_high, r
        assert math.isfinite(r.low) and math.isfinite(r.high)
        assert r.low <= paper[r.name] <= r.high, (r, paper[r.name])  # the paper's gains are searched
        if r.name.startswith("K1_"):
            continue  # the admissible K1 set is not a box: see the Hurwitz test
        for value in (r.low, r.high):  # each bound builds an expert (others at the paper's values)
            _build(env_id, {**paper, r.name: value})


def test_admissible_intervals_are_exactly_what_the_experts_validate(env_id: str) -> None:
    paper = _inside(env_id)
    for r in search_space(env_id):
        for bound, inward in ((r.admissible_low, 1.0), (r.admissible_high, -1.0)):
            if not math.isfinite(bound):
                continue
            just_inside = bound + inward * 1e-9 * max(1.0, abs(bound))
            _build(env_id, {**paper, r.name: just_inside})
            for outside in (bound, bound - inward * 0.5 * max(1.0, abs(bound))):
                with pytest.raises(ValueError):  # GainError (a ValueError), or epsilon <= 1/d_c
                    _build(env_id, {**paper, r.name: outside})


def test_linear_system_box_holds_lqr_and_rejects_non_hurwitz_k1() -> None:
    env = fts_gym.evaluation.make_env(LINEAR)
    A, B = env.unwrapped.A, env.unwrapped.B
    env.close()
    space = {r.name: r for r in search_space(LINEAR)}
    K = lqr_gain(A, B)
    for (i, j), v in np.ndenumerate(K):
        assert space[f"K1_{i}_{j}"].low < v < space[f"K1_{i}_{j}"].high
    assert np.any(np.linalg.eigvals(A).real >= 0)  # so K1 = 0 is not admissible
    zero = {f"K1_{i}_{j}": 0.0 for i in range(2) for j in range(2)}
    with pytest.raises(GainError, match="Hurwitz"):
        _build(LINEAR, {**zero, "alpha": 0.5})


def test_gain_parameter_round_trip() -> None:
    space = search_space("fts_gym/NIntegrator-v0")
    params = {r.name: 0.5 * (r.low + r.high) for r in space}
    gains = gains_from_params(params, space)
    assert len(gains["k"]) == 4 and set(gains) == {"k", "alpha"}
    assert params_from_gains(gains, space) == params
    lin = search_space(LINEAR)
    lp = {r.name: float(i) for i, r in enumerate(lin)}
    assert gains_from_params(lp, lin)["K1"] == [[0.0, 1.0], [2.0, 3.0]]


# ---------------------------------------------------------------------- seeds
def test_tuning_seeds_are_disjoint_from_comparison_baseline_and_training_seeds() -> None:
    from fts_gym.training.hyperparams import load_hyperparams_file

    args = TuneExpertArgs()
    used = [r["seeds"]["n_episodes"] + r["seeds"]["n_validation"] for r in read_tuned_gains().values()]
    n = max(args.n_episodes + args.n_validation, *used)
    tuning = set(range(TUNING_SEED, TUNING_SEED + n))
    assert tuning.isdisjoint(range(EVAL_SEED, EVAL_SEED + DEFAULT_EPISODES))  # comparison
    assert tuning.isdisjoint(range(DEFAULT_EPISODES))  # fts-gym baseline: seed 0 + i
    # training env seeds: seed + sub-env index, and seed + num_timesteps + index on resume
    entries = [e for env_id in fts_gym.ENV_IDS for e in load_hyperparams_file(env_id).values()]
    top = max(DEFAULT_SEEDS) + max(float(e["n_timesteps"]) + e.get("n_envs", 1) for e in entries)
    assert top < TUNING_SEED
    for record in read_tuned_gains().values():
        assert record["seeds"]["tuning_seed"] == TUNING_SEED
    check_tuning_seeds(TUNING_SEED, n)
    with pytest.raises(ValueError, match="comparison"):
        check_tuning_seeds(EVAL_SEED - 5, 10)
    with pytest.raises(ValueError, match="baseline"):
        check_tuning_seeds(50, 4)


# ---------------------------------------------------------------------- studies
def _params(study: object) -> list[dict[str, float]]:
    return [t.params for t in study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))]


def _load(path, name: str = f"tune-expert:{LINEAR}") -> object:
    return optuna.load_study(study_name=name, storage=f"sqlite:///{path}")


def test_tiny_study_runs_resumes_and_reproduces(tmp_path) -> None:
    db = tmp_path / "studies.db"
    first = tune_expert(LINEAR, 3, db, n_episodes=4)
    assert first.n_trials == 3 and db.exists()
    study = _load(db)
    three = _params(study)
    assert three[0] == _inside(LINEAR)  # trial 0: the paper's gains
    again = tune_expert(LINEAR, 3, db, n_episodes=4)  # complete: nothing new
    assert len(_load(db).trials) == 3 and again.gains == first.gains
    resumed = tune_expert(LINEAR, 5, db, n_episodes=4)  # continues the same study
    five = _params(_load(db))
    assert resumed.n_trials == 5 and five[:3] == three
    # one go, in the same file under another name (a new SQLite file costs seconds): the same trials
    straight = tune_expert(LINEAR, 5, db, n_episodes=4, study_name="straight")
    assert _params(_load(db, "straight")) == five and straight.gains == resumed.gains
    other_seed = tune_expert(LINEAR, 3, db, n_episodes=4, sampler_seed=1, study_name="seed1")
    assert _params(_load(db, "seed1"))[1:] != three[1:]
    assert other_seed.n_trials == 3
    with pytest.raises(ValueError, match="settings"):  # resuming with other settings is refused
        tune_expert(LINEAR, 6, db, n_episodes=5)


def test_study_best_is_feasible_and_beats_nothing_feasible(tmp_path) -> None:
    result = tune_expert(LINEAR, 6, tmp_path / "s.db", n_episodes=4)
    trials = _load(tmp_path / "s.db").get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    best = next(t for t in trials if t.number == result.best_trial)
    assert best.user_attrs["violations"] == 0 and best.value == result.best_median_time_to_goal
    for t in trials:
        if t.user_attrs["violations"] == 0:
            assert t.value >= best.value
    assert result.n_feasible == sum(t.user_attrs["violations"] == 0 for t in trials)


def _trial(value: float, violations: float, mean: float) -> object:
    dist = {"x": optuna.distributions.FloatDistribution(0.0, 1.0)}
    attrs = {"violations": violations, "score": {"mean": mean}}
    return optuna.trial.create_trial(
        value=value, params={"x": value / 10}, distributions=dist, user_attrs=attrs
    )


def test_infeasible_trials_are_never_chosen_as_best() -> None:
    study = optuna.create_study(direction="minimize")
    study.add_trial(_trial(0.1, 3.0, 0.1))  # fastest, but 3 episodes unsettled or unsafe
    study.add_trial(_trial(0.5, 0.0, 0.9))
    study.add_trial(_trial(0.5, 0.0, 0.7))  # same median, smaller mean
    study.add_trial(_trial(0.2, 1.0, 0.2))
    best = best_feasible_trial(study)
    assert best.value == 0.5 and best.user_attrs["score"]["mean"] == 0.7
    empty = optuna.create_study(direction="minimize")
    empty.add_trial(_trial(0.1, 1.0, 0.1))
    with pytest.raises(ValueError, match="feasible"):
        best_feasible_trial(empty)


def test_validation_skips_trials_that_fail_on_the_validation_seeds() -> None:
    study = optuna.create_study(direction="minimize")
    for value in (0.3, 0.1, 0.2, 0.4):
        study.add_trial(_trial(value, 0.0, value))
    study.add_trial(_trial(0.05, 2.0, 0.05))  # infeasible: never validated, never chosen
    calls: list[float] = []

    def validate(trial):  # the two fastest fail validation
        calls.append(trial.value)
        return {"violations": 1.0 if trial.value < 0.25 else 0.0, "median": trial.value}

    chosen, score, rejected = select_validated_trial(study, validate, "k")
    assert chosen.value == 0.3 and score["violations"] == 0.0
    assert rejected == [1, 2] and calls == [0.1, 0.2, 0.3]
    again = select_validated_trial(study, validate, "k")  # cached in the study: no new evaluations
    assert again[0].number == chosen.number and calls == [0.1, 0.2, 0.3]
    select_validated_trial(study, validate, "other")  # another validation set is evaluated afresh
    assert calls == [0.1, 0.2, 0.3] * 2
    with pytest.raises(ValueError, match="validation"):
        select_validated_trial(study, validate, "few", candidates=2)


def test_tiny_study_with_validation_picks_a_validated_feasible_trial(tmp_path) -> None:
    result = tune_expert(LINEAR, 4, tmp_path / "s.db", n_episodes=4, n_validation=6)
    assert result.validation is not None and result.validation["violations"] == 0
    ranked = [t.number for t in ranked_feasible_trials(_load(tmp_path / "s.db"))]
    assert ranked.index(result.best_trial) == len(result.rejected_trials)
    assert ranked[: len(result.rejected_trials)] == result.rejected_trials


def test_tune_expert_rejects_bad_arguments(tmp_path) -> None:
    with pytest.raises(ValueError, match="n_trials"):
        tune_expert(LINEAR, 0, tmp_path / "s.db")
    with pytest.raises(ValueError, match="n_episodes"):
        tune_expert(LINEAR, 1, tmp_path / "s.db", n_episodes=True)
    with pytest.raises(ValueError, match="comparison"):
        tune_expert(LINEAR, 1, tmp_path / "s.db", tuning_seed=EVAL_SEED)


def test_arguments_have_help_and_make_the_command() -> None:
    args = TuneExpertArgs()
    for f in dataclasses.fields(args):
        assert f.metadata.get("help"), f.name
    cmd = command_line(LINEAR, dataclasses.replace(args, n_trials=7))
    assert cmd.startswith(f"fts-gym tune-expert --env {LINEAR} ") and "--n-trials 7" in cmd


# ---------------------------------------------------------------------- the committed gains
#: Tasks without tuned gains, and why (tune-expert found none; the benchmark shows no tuned row there).
UNTUNED = {
    "fts_gym/NIntegrator6-v0": "fts-gym tune-expert --env NIntegrator6-v0 --n-trials 30: none of the 20 fastest "
    "trials that settle on the 40 tuning episodes settles in all 200 validation episodes",
}


def test_committed_tuned_gains_are_valid_admissible_and_searched(env_id: str) -> None:
    records = read_tuned_gains()
    assert set(records) == set(fts_gym.ENV_IDS) - set(UNTUNED)
    if env_id in UNTUNED:
        pytest.skip(UNTUNED[env_id])
    record = records[env_id]
    gains = load_tuned_gains(env_id)
    assert gains == load_tuned_gains(fts_gym.envs.registry.get_task(env_id).env_class.__name__)
    make_expert(env_id, **gains)  # inside the theorem's ranges (the expert validates)
    for r in search_space(env_id):
        assert r.low <= params_from_gains(gains, search_space(env_id))[r.name] <= r.high
    assert record["command"].startswith(f"fts-gym tune-expert --env {env_id} ")
    assert _rerun_form(record["command"]) == record["command"]
    assert "--output fts_gym/data/tuned_gains.json" in record["command"]  # the file the gains live in
    # A searched study: the built-in tasks 100-400 trials, the harder tasks added later 40 (their
    # trials cost up to 10x more); the record says which, and the tuned expert must still beat the
    # paper's on the comparison seeds (the next test).
    assert record["n_trials"] >= 40 and _made_by_this_or_an_earlier_version(record["fts_gym_version"])


def test_tuned_experts_are_at_least_as_fast_and_as_safe_on_comparison_seeds(env_id: str) -> None:
    """The first 50 comparison episodes (EVAL_SEED + i), recomputed; the 100-episode numbers are in the record."""
    if env_id in UNTUNED:
        pytest.skip(UNTUNED[env_id])
    score = compare_gains(env_id, load_tuned_gains(env_id), 50, EVAL_SEED)
    paper, tuned = score["paper"], score["tuned"]
    assert tuned["median"] <= paper["median"]
    assert tuned["cost"] <= paper["cost"] and tuned["collisions"] <= paper["collisions"]
    assert tuned["unsettled"] <= paper["unsettled"] and tuned["success"] >= paper["success"]
    if family(env_id) == "fts_gym/ObstacleReaching-v0":
        assert tuned["cost"] == 0
    full = read_tuned_gains()[env_id]["comparison"]
    assert full["seeds"] == {"first": EVAL_SEED, "n_episodes": DEFAULT_EPISODES}
    assert full["tuned"]["median"] <= full["paper"]["median"]
    assert full["tuned"]["unsafe"] <= full["paper"]["unsafe"]
    assert full["tuned"]["unsettled"] <= full["paper"]["unsettled"]


# ---------------------------------------------------------------------- the file as data
def test_tuned_gains_file_is_validated(tmp_path) -> None:
    good = read_tuned_gains()[LINEAR]
    path = tmp_path / "g.json"

    def load(data: object) -> None:
        path.write_text(json.dumps(data))
        load_tuned_gains(LINEAR, path)

    load({LINEAR: good})
    for bad, match in (
        ({"nope": good}, "env ids"),
        ({LINEAR: {**good, "gains": {"k": 1.0}}}, "unknown gain"),
        ({LINEAR: {**good, "gains": {"alpha": "0.5"}}}, "finite number"),
        ({LINEAR: {k: v for k, v in good.items() if k != "command"}}, "misses"),
        ({LINEAR: {**good, "n_trials": 0}}, "n_trials"),
        ([good], "JSON object"),
    ):
        with pytest.raises(ValueError, match=match):
            load(bad)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_tuned_gains(LINEAR, path)
    with pytest.raises(FileNotFoundError):
        load_tuned_gains(LINEAR, tmp_path / "missing.json")
    with pytest.raises(ValueError, match="no tuned gains"):
        write_tuned_record(
            "fts_gym/NIntegrator-v0",
            read_tuned_gains()["fts_gym/NIntegrator-v0"],
            path2 := tmp_path / "h.json",
        )
        load_tuned_gains(LINEAR, path2)
    assert set(json.loads(path2.read_text())) == {"fts_gym/NIntegrator-v0"}
    write_tuned_record(LINEAR, good, path2)  # adds, keeps the other record
    assert set(json.loads(path2.read_text())) == {"fts_gym/NIntegrator-v0", LINEAR}


def test_import_pulls_neither_optuna_nor_torch() -> None:
    code = "import sys, fts_gym.benchmark.tuning, fts_gym.tasks.tuned_gains; print(sorted({'optuna', 'torch'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
