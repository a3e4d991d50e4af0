"""``fts-gym evaluate`` and ``fts-gym leaderboard``: the protocol, policy specs, cards, bad policies."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import family

import fts_gym
from fts_gym.benchmark.cards import REQUIRED_KEYS, RUN_KEYS, episodes_of_card, read_card, shipped_cards
from fts_gym.benchmark.references import reference_policies
from fts_gym.cli import main
from fts_gym.core.io import json_ready
from fts_gym.core.text import short_name
from fts_gym.evaluation.protocol import PROTOCOL, PROTOCOL_SEED, initial_state_hash, initial_states
from fts_gym.training.agents import algo_of_zip, load_vecnormalize
from fts_gym.training.safe_load import zip_data
from fts_gym.training.scoring import evaluate_block

#: SHA-256 of the float64 bytes of protocol 1's 100 initial states (episode i: reset seed 1_000_000 + i).
PROTOCOL_1_STARTS = {
    "fts_gym/UnicycleTracking-v0": "7b59c2e8ecbedb8af93258f0a82f9f0cfcfead89b33295e5b5f56108c3c0f7f5",
    "fts_gym/ObstacleReaching-v0": "f90a0a97de3935689f1d776990942e14551b9711f4f15bb23fb15dc735acc7bd",
    "fts_gym/NIntegrator-v0": "6940cfaafa0bdc5d205bb5a00b32bbdfeb725eb6cd17f901159202acbe84418a",
    "fts_gym/LinearSystem-v0": "671bdc961490384f744c7899db325bcc29415d55575a89fba3d1d06641705221",
    "fts_gym/ScalarTracking-v0": "2bdb43c0da945a1336805a0cf30eb5d9dc52c66d78716d52ca8735b369109392",
    "fts_gym/NIntegrator2-v0": "45cfbb3c4d49fba4621702790a9fee754a82db9d1d168e501cd7b95d0ae8b9c0",
    "fts_gym/NIntegrator3-v0": "1637b27e4fedb01aae611c3ab35e31779fff7644d16499a63521c11c707fdeab",
    "fts_gym/NIntegrator6-v0": "8cf0bc93dbdccaaf28d6fe1369b13956b916d198f5fdd90cae606560f8157861",
    "fts_gym/LinearSystemSaturated-v0": "3159a7447a801b7cfb71023ec8cc5b0ebb215366118b71af50ee0c20ba783f76",
    "fts_gym/ScalarTrackingSaturated-v0": "e1f854cc56201041a2dff9d613779c9f0570246c885927c35f107f92b95dca83",
}
COMMITTED_LIMITS = Path(__file__).resolve().parent.parent / "train" / "results" / "limits.csv"
EPISODES = "10"


def _damping(env_id: str) -> str:
    m = gym.make(env_id).action_space.shape[0]
    return f"_evaluate_policies:damping_{m}d"


def _card(out: Path, env_id: str) -> dict[str, Any]:
    return read_card(out / short_name(env_id) / "card.json")


def _result(card: dict[str, Any]) -> dict[str, Any]:
    """The card without what records how it was made."""
    return {k: v for k, v in card.items() if k not in RUN_KEYS}


@pytest.fixture(scope="module")
def td3_zips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A TD3 model trained for 200 steps on every task family's env (:func:`conftest.family`), saved as SB3 zips."""
    from stable_baselines3 import TD3

    folder = tmp_path_factory.mktemp("td3")
    zips = {}
    for env_id in dict.fromkeys(family(e) for e in fts_gym.ENV_IDS):
        model = TD3(
            "MlpPolicy",
            gym.make(env_id),
            learning_starts=100,
            batch_size=32,
            seed=0,
            policy_kwargs={"net_arch": [16, 16]},
        )
        model.learn(200)
        path = folder / f"{short_name(env_id)}.zip"
        model.save(path)
        zips[env_id] = path
    return zips


# ---------------------------------------------------------------------- the protocol
@pytest.mark.parametrize("env_id", sorted(PROTOCOL_1_STARTS))
def test_protocol_1_initial_states_are_pinned(env_id: str) -> None:
    assert PROTOCOL == 1
    assert initial_state_hash(env_id) == PROTOCOL_1_STARTS[env_id]


@pytest.mark.skipif(not COMMITTED_LIMITS.exists(), reason="needs the committed results of the checkout")
def test_protocol_starts_are_those_of_the_committed_tables() -> None:
    with COMMITTED_LIMITS.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    envs = {row["env_id"] for row in rows}
    assert envs
    for env_id in envs:
        committed = sorted(
            (int(r["episode"]), int(r["seed"]), json.loads(r["initial_state"]))
            for r in rows
            if r["env_id"] == env_id
        )
        starts = initial_states(env_id, len(committed))
        assert [seed for _, seed, _ in committed] == [PROTOCOL_SEED + i for i in range(len(committed))]
        np.testing.assert_array_equal(np.array([s for _, _, s in committed]), starts)


# ---------------------------------------------------------------------- cards on every env
@pytest.mark.parametrize("env_id", fts_gym.ENV_IDS)
def test_td3_zip_callable_and_expert_write_cards(
    env_id: str, td3_zips: dict[str, Path], tmp_path: Path
) -> None:
    # A level or variant (NIntegrator6, LinearSystemSaturated) runs its family's code with other parameters:
    # its card is written for its expert, which exercises what is its own (record, references, bracket,
    # score); loading a zip and a callable is the same code for every task of a family, run on the family.
    specs = (str(td3_zips[env_id]), _damping(env_id), "expert") if family(env_id) == env_id else ("expert",)
    if family(env_id) == env_id:
        assert algo_of_zip(zip_data(td3_zips[env_id]), "zip") == "td3"
    for spec in specs:
        out = tmp_path / spec.replace("/", "_").replace(":", "_")
        assert (
            main(["evaluate", "--env", env_id, "--policy", spec, "--episodes", EPISODES, "--out", str(out)])
            == 0
        )
        card = _card(out, env_id)
        assert set(REQUIRED_KEYS) <= set(card)
        assert card["protocol"] == PROTOCOL and card["env_id"] == env_id and card["episodes"] == 10
        assert [r["seed"] for r in card["records"]] == [PROTOCOL_SEED + i for i in range(10)]
        assert (out / short_name(env_id) / "card.md").read_text().startswith("# ")
        has_limit = "oracle" in reference_policies(env_id)
        assert (card["normalized_score"] is not None) == has_limit
        if has_limit:
            scores = [r["score"] for r in card["records"]]
            assert card["normalized_score"] == pytest.approx(np.mean(scores))
            assert all(s == 0 for s, r in zip(scores, card["records"]) if not r["success"])
            refs = card["reference_scores"]
            assert max(refs.values()) == refs["oracle"] <= 100.0 + 1e-9  # as fast as the bracket allows
        assert (card["violation_rate"] is not None) == fts_gym.envs.registry.get_task(env_id).constrained
        if spec == "expert":
            assert card["paired_vs_expert"]["median"] == 0.0
            assert card["reference_scores"]["expert"] == card["normalized_score"]


def test_expert_card_equals_the_compare_pretrained_expert_row(tmp_path: Path) -> None:
    env_id = "fts_gym/LinearSystem-v0"
    compare_out = tmp_path / "compare"
    assert (
        main(["compare", "--pretrained", "--env", env_id, "--episodes", EPISODES, "--out", str(compare_out)])
        == 0
    )
    row = json.loads((compare_out / "comparison.json").read_text())["summaries"][env_id]
    assert (
        main(
            [
                "evaluate",
                "--env",
                env_id,
                "--policy",
                "expert",
                "--episodes",
                EPISODES,
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    card = _card(tmp_path, env_id)
    assert card["summary"] == json_ready(row["expert"])
    assert card["ratio_to_limit"] == json_ready(row["limit_ratio"]["expert"])
    assert card["success_rate"]["rate"] == row["expert"]["success_rate"]


def test_jobs_do_not_change_the_card(td3_zips: dict[str, Path], tmp_path: Path) -> None:
    env_id = "fts_gym/ObstacleReaching-v0"
    cards = []
    for jobs in ("1", "2"):
        out = tmp_path / f"jobs{jobs}"
        argv = [
            "evaluate",
            "--env",
            env_id,
            "--policy",
            str(td3_zips[env_id]),
            "--episodes",
            "20",
            "--jobs",
            jobs,
        ]
        assert main([*argv, "--out", str(out)]) == 0
        cards.append(_card(out, env_id))
    assert cards[0]["run"]["jobs"] == 1 and cards[1]["run"]["jobs"] == 2
    assert _result(cards[0]) == _result(cards[1])


def test_block_evaluation_is_that_of_one_run() -> None:
    """Blocks of episodes give each episode exactly what one evaluation of all of them gives."""
    job = dict(spec="expert", env_id="fts_gym/NIntegrator-v0", env_kwargs={}, step_timeout=None)
    whole, _ = evaluate_block(dict(job, blocks=[(0, 20)]))
    split, _ = evaluate_block(dict(job, blocks=[(0, 10), (10, 10)]))
    assert [json_ready(e.as_row()) for e in whole] == [json_ready(e.as_row()) for e in split]


# ---------------------------------------------------------------------- bad policies
@pytest.mark.parametrize(
    ("policy", "expected"),
    [
        (
            "_evaluate_policies:nan_near_goal",
            r"returned a non-finite action \[nan, nan\] at episode \d+, step \d+$",
        ),
        ("_evaluate_policies:wrong_shape", r"shape \(3,\); the env expects .* at episode 0, step 0$"),
        ("_evaluate_policies:raises", r"raised RuntimeError at episode 0, step 0: broken policy$"),
        ("_evaluate_policies:strings", r"raised ValueError at episode 0, step 0"),
        ("no_such_module_xyz:policy", r"cannot import 'no_such_module_xyz'"),
        ("missing.zip", r"--policy 'missing.zip': no such file$"),
    ],
)
def test_bad_policy_exits_2_with_one_line_and_no_card(
    policy: str, expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "evaluate",
        "--env",
        "LinearSystem-v0",
        "--policy",
        policy,
        "--episodes",
        EPISODES,
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("fts-gym evaluate: error: ")
    assert re.search(expected, err[0]), err[0]
    assert not list(tmp_path.rglob("card.json"))


def test_step_timeout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["evaluate", "--env", "LinearSystem-v0", "--policy", "_evaluate_policies:slow", "--episodes", "1"]
    assert main([*argv, "--step-timeout", "0.5", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "longer than --step-timeout 0.5 s at episode 0, step 0" in err[0], err
    assert not list(tmp_path.rglob("card.json"))


def test_nan_in_the_second_env_writes_no_card_at_all(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Cards are written only when every env's evaluation is complete."""
    argv = [
        "evaluate",
        "--env",
        "LinearSystem-v0",
        "UnicycleTracking-v0",
        "--policy",
        "_evaluate_policies:nan_near_goal",
    ]
    assert main([*argv, "--episodes", "2", "--out", str(tmp_path)]) == 2
    assert not list(tmp_path.rglob("card.json"))


# ---------------------------------------------------------------------- leaderboard and shipped cards
def test_leaderboard_ranks_a_new_card_against_the_shipped_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    env_id = "fts_gym/LinearSystem-v0"
    out = tmp_path / "cards"
    assert main(["evaluate", "--env", env_id, "--policy", _damping(env_id), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["leaderboard", str(out), "--out", str(tmp_path / "board")]) == 0
    text = capsys.readouterr().out
    section = text.split(f"## {env_id} ")[1].split("## ")[0]
    rows = [line.split(" | ") for line in section.splitlines() if line.startswith("| ") and line[2].isdigit()]
    policies = [row[1] for row in rows]
    assert "_evaluate_policies:damping_2d" in policies
    assert {"expert", "expert_tuned", "exponential", "oracle"} <= set(policies)
    scores = [float(row[2]) for row in rows]
    assert scores == sorted(scores, reverse=True)
    assert [int(row[0].strip("| ")) for row in rows] == list(range(1, len(rows) + 1))
    assert (tmp_path / "board" / "leaderboard.md").read_text() == text
    assert "<table>" in (tmp_path / "board" / "leaderboard.html").read_text()


@pytest.mark.parametrize("env_id", fts_gym.ENV_IDS)
def test_shipped_reference_cards_are_current(env_id: str) -> None:
    """Every reference has a full card, and its records are what the references do today."""
    paths = {p.stem: p for p in shipped_cards(env_id)}
    assert set(paths) == set(
        reference_policies(env_id, filtered=False)
    )  # a card has no wrapper: no filtered row
    for policy, path in paths.items():
        card = read_card(path)
        assert card["protocol"] == PROTOCOL and card["episodes"] == 100 and card["env_kwargs"] == {}
        if policy == "oracle":
            continue  # the slowest to redo; its brackets are pinned through the other cards' scores
        fresh, _ = evaluate_block(dict(spec=policy, env_id=env_id, env_kwargs={}, blocks=[(0, 3)]))
        assert [json_ready(e.as_row()) for e in fresh] == [
            json_ready(e.as_row()) for e in episodes_of_card(card)[:3]
        ]


def test_shipped_cards_are_package_data() -> None:
    text = (Path(__file__).resolve().parent.parent / "pyproject.toml").read_text()
    assert '"data/cards/*/*.json"' in text


def test_sb3_vecnormalize_pickle_is_read_without_unpickling_code(tmp_path: Path) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("fts_gym/LinearSystem-v0")]))
    venv.reset()
    for _ in range(5):
        venv.step(np.zeros((1, 2)))
    venv.save(str(tmp_path / "vecnormalize.pkl"))
    stats = load_vecnormalize(str(tmp_path / "vecnormalize.pkl"))
    np.testing.assert_array_equal(stats.obs_mean, venv.obs_rms.mean)
    np.testing.assert_array_equal(stats.obs_var, venv.obs_rms.var)
    assert stats.clip_obs == venv.clip_obs
    evil = tmp_path / "evil.pkl"
    evil.write_bytes(b"cos\nsystem\n(S'true'\ntR.")
    with pytest.raises(ValueError, match="os.system"):
        load_vecnormalize(str(evil))
