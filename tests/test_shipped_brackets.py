"""The protocol's brackets shipped as package data: current for every task, what the code computes, never used stale."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fts_gym
from fts_gym.envs.registry import get_task, task_ids
from fts_gym.evaluation import limits as limits_module
from fts_gym.evaluation.environments import make_env
from fts_gym.evaluation.limits import EpisodeOracles, bracket_episodes, oracle_episodes
from fts_gym.evaluation.protocol import (
    PROTOCOL_EPISODES,
    PROTOCOL_SEED,
    initial_state_hash,
    protocol_brackets,
    ship_brackets,
    shipped_brackets_status,
)
from fts_gym.evaluation.rollouts import run_episode
from fts_gym.evaluation.shipped_brackets import (
    bracket_key,
    brackets_dir,
    identical,
    read_shipped,
    shipped_brackets,
    shipped_files,
    write_shipped,
)
from fts_gym.optimal import MinimumTime, OraclePolicy

#: Every task of the package with a bracket, as registered by ``import fts_gym`` (and any added later).
BRACKETED = [e for e in task_ids() if e.startswith("fts_gym/") and get_task(e).minimum_time is not None]
LINEAR = "fts_gym/LinearSystem-v0"
COMMAND = "python tools/ship_brackets.py --jobs 2"


def test_the_built_in_tasks_with_a_bracket_are_covered() -> None:
    assert set(BRACKETED) >= {e for e in fts_gym.ENV_IDS if get_task(e).minimum_time is not None}
    assert "fts_gym/ScalarTracking-v0" not in BRACKETED  # no bracket, no file


@pytest.mark.parametrize("env_id", BRACKETED)
def test_every_task_with_a_bracket_has_a_current_shipped_file(env_id: str) -> None:
    status = shipped_brackets_status(env_id)
    assert status == "current", f"{env_id}: shipped brackets {status}; run `{COMMAND}` and commit the files"


@pytest.mark.parametrize("env_id", BRACKETED)
def test_shipped_brackets_are_what_the_code_computes(env_id: str) -> None:
    shipped = read_shipped(env_id)
    assert shipped is not None
    by_episode = {b.episode: b for b in shipped.episodes}
    episodes = [0, 1, PROTOCOL_EPISODES - 1]  # computed here without hints, shipped with them
    for episode, seed, x0, result in protocol_brackets(env_id, episodes):
        entry = by_episode[episode]
        assert (entry.seed, entry.initial_state) == (seed, x0) == (PROTOCOL_SEED + episode, x0)
        assert identical(entry.result, result), f"{env_id} episode {episode}: shipped bracket differs"


def _copy_linear(root: Path) -> Path:
    for path in shipped_files(LINEAR):
        shutil.copy(path, root / path.name)
    return root


def _edit_key(root: Path, **changes: Any) -> None:
    path = shipped_files(LINEAR, root)[0]
    document = json.loads(path.read_text())
    document["key"].update(changes)
    path.write_text(json.dumps(document))


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"code_sha256": "0" * 64}, "stale: code_sha256 differs"),
        ({"protocol": 0}, "stale: protocol differs"),
        ({"horizon_steps": 99}, "stale: horizon_steps differs"),
    ],
)
def test_a_stale_file_is_not_used(tmp_path: Path, change: dict[str, Any], reason: str) -> None:
    root = _copy_linear(tmp_path)
    env = make_env(LINEAR)
    try:
        assert shipped_brackets(env, root)[1] == "shipped"
        _edit_key(root, **change)
        assert shipped_brackets(env, root) == (None, reason)
    finally:
        env.close()
    assert shipped_brackets_status(LINEAR, root) == reason


def test_other_env_parameters_or_episode_length_do_not_match_the_shipped_key() -> None:
    default = make_env(LINEAR)
    other = make_env(LINEAR, {"goal_tolerance": 0.1})
    shorter = make_env(LINEAR, horizon=2.0)
    try:
        key = bracket_key(default)
        assert (
            bracket_key(other)["env_parameters"]["goal_tolerance"]
            == 0.1
            != key["env_parameters"]["goal_tolerance"]
        )
        assert shipped_brackets(other) == (None, "stale: env_parameters differs")
        assert bracket_key(shorter)["horizon_steps"] == 40 != key["horizon_steps"]
        assert shipped_brackets(shorter) == (None, "stale: horizon_steps differs")
        assert shipped_brackets(default)[1] == "shipped"
    finally:
        for env in (default, other, shorter):
            env.close()
    # Under other parameters every start is computed: the same as computing without the file.
    env = make_env(LINEAR)
    env.reset(seed=PROTOCOL_SEED)
    starts = {0: (PROTOCOL_SEED, tuple(float(v) for v in env.unwrapped.state))}
    env.close()
    read = bracket_episodes(LINEAR, starts, {"goal_tolerance": 0.1})
    fresh = bracket_episodes(LINEAR, starts, {"goal_tolerance": 0.1}, shipped=False)
    assert identical(read[0][1], fresh[0][1])


def test_a_file_whose_npz_does_not_match_its_digest_is_refused(tmp_path: Path) -> None:
    root = _copy_linear(tmp_path)
    npz = shipped_files(LINEAR, root)[1]
    data = bytearray(npz.read_bytes())
    data[len(data) // 2] ^= 0xFF
    npz.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"LinearSystem-v0\.json.*does not match its digest"):
        read_shipped(LINEAR, root)
    env = make_env(LINEAR)
    try:
        known, reason = shipped_brackets(env, root)
    finally:
        env.close()
    assert known is None and reason.startswith("unreadable: ")


def test_a_task_without_a_file_has_none(tmp_path: Path) -> None:
    assert read_shipped(LINEAR, tmp_path) is None
    assert shipped_brackets_status(LINEAR, tmp_path) == "no shipped file"


def test_written_files_read_back_bit_for_bit_and_do_not_depend_on_when(tmp_path: Path) -> None:
    entries = protocol_brackets(LINEAR, [0, 1, 2])
    env = make_env(LINEAR)
    try:
        first = [p.read_bytes() for p in write_shipped(env, entries, "digest", tmp_path / "a")]
        second = [p.read_bytes() for p in write_shipped(env, entries, "digest", tmp_path / "b")]
    finally:
        env.close()
    assert first == second
    shipped = read_shipped(LINEAR, tmp_path / "a")
    assert shipped is not None and shipped.starts_sha256 == "digest"
    assert [(b.episode, b.seed, b.initial_state) for b in shipped.episodes] == [e[:3] for e in entries]
    assert all(identical(b.result, e[3]) for b, e in zip(shipped.episodes, entries))
    # A partial file is not the protocol's: it is not current (and ship_brackets refuses to write one).
    assert shipped_brackets_status(LINEAR, tmp_path / "a") == "stale: not the protocol's episodes"
    with pytest.raises(ValueError, match="must be the protocol's 100 starts"):
        ship_brackets(LINEAR, entries, tmp_path / "c")


def test_identical_tells_one_bit_apart() -> None:
    result = protocol_brackets(LINEAR, [0])[0][3]
    actions = np.array(result.actions)
    actions[-1, 0] = np.nextafter(actions[-1, 0], np.inf)
    other = MinimumTime(result.lower, result.upper, actions, result.dt, result.method, result.diagnostics)
    assert identical(result, result) and not identical(result, other)
    zero = MinimumTime(0.0, 0.0, np.zeros((2, 1)), 0.05, "m", {})
    negative_zero = MinimumTime(0.0, 0.0, np.array([[0.0], [-0.0]]), 0.05, "m", {})
    assert not identical(zero, negative_zero)  # equal as numbers, not as bits


def test_the_protocol_starts_digest_is_the_one_in_the_files() -> None:
    for env_id in BRACKETED:
        shipped = read_shipped(env_id)
        assert shipped is not None and shipped.starts_sha256 == initial_state_hash(env_id)


def test_a_shipped_sequence_that_does_not_settle_at_its_bound_is_recomputed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fresh_episodes, fresh_limits = oracle_episodes(LINEAR, 2, PROTOCOL_SEED)
    real = limits_module.shipped_brackets

    def tampered(env: Any, root: Any = None) -> Any:
        known, reason = real(env, root)
        if known is None:
            return known, reason
        entry = known[PROTOCOL_SEED + 1]
        zero = MinimumTime(
            entry.result.lower,
            entry.result.upper,
            np.zeros_like(entry.result.actions),
            entry.result.dt,
            "x",
            {},
        )
        known[PROTOCOL_SEED + 1] = type(entry)(entry.episode, entry.seed, entry.initial_state, zero)
        return known, reason

    monkeypatch.setattr(limits_module, "shipped_brackets", tampered)
    episodes, rows = oracle_episodes(LINEAR, 2, PROTOCOL_SEED)
    assert [ep.as_row() for ep in episodes] == [ep.as_row() for ep in fresh_episodes]
    assert rows == fresh_limits


@pytest.mark.parametrize("env_id", BRACKETED)
def test_the_batched_oracles_replay_as_the_single_env_does(env_id: str) -> None:
    shipped = read_shipped(env_id)
    assert shipped is not None
    entries = sorted(shipped.episodes, key=lambda b: b.episode)[:4]
    env = make_env(env_id)
    try:
        single = [run_episode(OraclePolicy(b.result), env, b.seed, b.episode) for b in entries]
    finally:
        env.close()
    from fts_gym.evaluation import evaluate

    batched = evaluate(EpisodeOracles([b.result for b in entries]), env_id, 4, PROTOCOL_SEED, batched=True)
    assert [repr(ep.as_row()) for ep in batched] == [repr(ep.as_row()) for ep in single]
    assert [ep.time_to_goal for ep in batched] == [b.result.upper for b in entries]


def test_the_shipped_folder_holds_only_task_files() -> None:
    names = {p.name for p in brackets_dir().iterdir()}
    expected = {p.name for env_id in BRACKETED for p in shipped_files(env_id)}
    assert names == expected


def test_the_code_of_a_bracket_given_as_a_partial_is_that_of_its_function() -> None:
    import functools

    from fts_gym.evaluation.shipped_brackets import bracket_code_files

    record = get_task(LINEAR)
    wrapped = record.replace(minimum_time=functools.partial(record.minimum_time))
    files = bracket_code_files(record)
    assert "fts_gym/optimal/linear.py" in files and "fts_gym/envs/linear.py" in files
    assert bracket_code_files(wrapped) == files
