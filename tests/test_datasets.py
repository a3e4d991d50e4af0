"""Expert datasets in Minari's format (fts_gym.datasets.collection)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import fts_gym
from fts_gym.datasets.collection import (
    LABEL_KEY,
    _json_value,
    collect_expert_dataset,
    dataset_id_for,
    discounted_returns,
    load_transitions,
)

minari = pytest.importorskip("minari")


@pytest.fixture
def datasets_path(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    return tmp_path


def test_dataset_id_follows_minari_syntax():
    from minari.dataset.minari_dataset import parse_dataset_id

    assert dataset_id_for("fts_gym/NIntegrator-v0") == "fts_gym/NIntegrator/expert-v0"
    assert parse_dataset_id(dataset_id_for("fts_gym/LinearSystem-v0")) == (
        "fts_gym/LinearSystem",
        "expert",
        0,
    )
    with pytest.raises(ValueError, match="NIntegrator"):
        dataset_id_for("NIntegrator")


@pytest.mark.parametrize("env_id", ["fts_gym/LinearSystem-v0", "fts_gym/ObstacleReaching-v0"])
def test_replay_in_recovered_env_is_exact(datasets_path, env_id):
    """Load with minari.load_dataset, recover the env, replay the actions from the seeds: same obs and rewards."""
    collect_expert_dataset(env_id, 3, seed=11, noise=0.2)
    dataset = minari.load_dataset(dataset_id_for(env_id))
    assert (datasets_path / "fts_gym" / env_id.split("/")[1].split("-v")[0] / "expert-v0").is_dir()
    assert dataset.total_episodes == 3
    env = dataset.recover_environment()
    expert = fts_gym.make_expert(env)
    seeds = [m["seed"] for m in dataset.storage.get_episode_metadata(range(3))]
    assert seeds == [11, 12, 13] == dataset.storage.metadata["episode_seeds"]
    for episode, seed in zip(dataset.iterate_episodes(), seeds):
        obs, _ = env.reset(seed=seed)
        assert np.array_equal(obs, episode.observations[0])
        for t, action in enumerate(episode.actions):
            label = episode.infos[LABEL_KEY][t]
            assert np.array_equal(label, expert.predict(episode.observations[t])[0])
            obs, reward, terminated, truncated, _ = env.step(action)
            assert np.array_equal(obs, episode.observations[t + 1])
            assert reward == episode.rewards[t]
            assert terminated == episode.terminations[t] and truncated == episode.truncations[t]
        assert truncated or terminated
        # the noise perturbed the executed actions; the label is the clean expert action
        assert not np.array_equal(episode.actions, episode.infos[LABEL_KEY][:-1])
    env.close()


def test_metadata_and_noise_free_actions(datasets_path):
    dataset = collect_expert_dataset(
        "fts_gym/NIntegrator-v0", 2, seed=3, dataset_id="fts_gym/NIntegrator/clean-v1"
    )
    meta = dataset.storage.metadata
    assert meta["dataset_id"] == "fts_gym/NIntegrator/clean-v1"
    assert meta["fts_gym_version"] == fts_gym.__version__
    assert meta["gains"] == "paper" and meta["expert"] == "CanonicalFormExpert"
    assert meta["noise_std"] == 0.0 and meta["noise_seed"] is None
    assert meta["episode_seeds"] == [3, 4]
    assert '"fts_gym/NIntegrator-v0"' in meta["env_spec"]
    data = load_transitions(dataset)
    assert len(data) == dataset.total_steps == 600
    assert np.array_equal(data.labels, data.actions)
    assert np.array_equal(data.next_observations[:-1][:299], data.observations[1:300])
    assert data.episode_ends.tolist() == [300, 600] and not data.terminated.any()


def test_existing_id_and_bad_arguments(datasets_path):
    collect_expert_dataset("fts_gym/LinearSystem-v0", 1)
    with pytest.raises(ValueError, match="already exists"):
        collect_expert_dataset("fts_gym/LinearSystem-v0", 1)
    assert collect_expert_dataset("fts_gym/LinearSystem-v0", 2, overwrite=True).total_episodes == 2
    with pytest.raises(ValueError, match="n_episodes"):
        collect_expert_dataset("fts_gym/LinearSystem-v0", 0, overwrite=True)
    with pytest.raises(ValueError, match="noise"):
        collect_expert_dataset("fts_gym/LinearSystem-v0", 1, noise=-0.1, overwrite=True)
    with pytest.raises(ValueError, match="unknown env id"):
        collect_expert_dataset("fts_gym/Nope-v0", 1)
    with pytest.raises(ValueError, match="gains"):
        collect_expert_dataset("fts_gym/LinearSystem-v0", 1, gains="best", overwrite=True)


def test_discounted_returns():
    rewards = np.array([1.0, 2.0, 3.0, -1.0, 4.0])
    got = discounted_returns(rewards, np.array([3, 5]), 0.5)
    assert np.allclose(got, [1 + 0.5 * 2 + 0.25 * 3, 2 + 0.5 * 3, 3, -1 + 0.5 * 4, 4], rtol=0, atol=0)


def test_tuned_gains_are_recorded(datasets_path):
    from fts_gym.tasks.tuned_gains import load_tuned_gains

    dataset = collect_expert_dataset("fts_gym/LinearSystem-v0", 1, gains="tuned")
    meta = dataset.storage.metadata
    assert meta["gains"] == "tuned"
    tuned = load_tuned_gains("fts_gym/LinearSystem-v0")
    assert meta["expert_gains"] == json.loads(json.dumps(_json_value(tuned)))
    expert = fts_gym.make_expert("fts_gym/LinearSystem-v0", gains="tuned")
    episode = next(dataset.iterate_episodes())
    assert np.array_equal(episode.infos[LABEL_KEY][0], expert.predict(episode.observations[0])[0])


def test_cli_collect_then_minari_load_and_replay(tmp_path, monkeypatch, capsys):
    """`fts-gym collect` writes a dataset minari.load_dataset reads; replaying its actions gives its obs and rewards."""
    from fts_gym import cli

    root = tmp_path / "datasets"
    argv = ["collect", "--env", "ObstacleReaching-v0", "--episodes", "2", "--seed", "5", "--noise", "0.1"]
    assert cli.main([*argv, "--out", str(root)]) == 0
    assert "fts_gym/ObstacleReaching/expert-v0 (2 episodes, 600 steps)" in capsys.readouterr().out
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    dataset = minari.load_dataset("fts_gym/ObstacleReaching/expert-v0")
    meta = dataset.storage.metadata
    assert meta["env_id"] == "fts_gym/ObstacleReaching-v0" and meta["gains"] == "paper"
    assert meta["episode_seeds"] == [5, 6] and meta["noise_std"] == 0.1 and meta["noise_seed"] == 5
    assert meta["fts_gym_version"] == fts_gym.__version__
    assert '"fts_gym/ObstacleReaching-v0"' in meta["env_spec"]
    env = dataset.recover_environment()
    for episode, seed in zip(dataset.iterate_episodes(), meta["episode_seeds"]):
        obs, _ = env.reset(seed=seed)
        observations, rewards = [obs], []
        for action in episode.actions:
            obs, reward, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            rewards.append(reward)
        assert np.array_equal(np.asarray(observations), episode.observations)
        assert np.array_equal(np.asarray(rewards), episode.rewards)
    env.close()
    # the same command again refuses to overwrite (one line, exit 2); --overwrite replaces it
    assert cli.main([*argv, "--out", str(root)]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert (
        cli.main(
            ["collect", "--env", "ObstacleReaching-v0", "--episodes", "1", "--out", str(root), "--overwrite"]
        )
        == 0
    )
    assert minari.load_dataset("fts_gym/ObstacleReaching/expert-v0").total_episodes == 1


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--episodes", "0"], "--episodes must be >= 1"),
        (["--episodes", "2", "--noise", "-1"], "--noise must be finite and >= 0"),
        (["--episodes", "2", "--noise", "x"], "--noise expects a number"),
        (["--episodes", "2", "--seed", "-3"], "--seed must be >= 0"),
    ],
)
def test_cli_collect_bad_arguments_exit_2(tmp_path, capsys, extra, message):
    from fts_gym import cli

    assert cli.main(["collect", "--env", "LinearSystem-v0", *extra, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not any(tmp_path.iterdir())


def test_open_dataset_by_id_or_directory(tmp_path):
    from fts_gym.datasets.collection import open_dataset

    collect_expert_dataset("fts_gym/LinearSystem-v0", 2, root=tmp_path)
    by_id = open_dataset("fts_gym/LinearSystem/expert-v0", root=tmp_path)
    by_dir = open_dataset(tmp_path / "fts_gym" / "LinearSystem" / "expert-v0")
    assert by_id.total_steps == by_dir.total_steps == 200
    np.testing.assert_array_equal(load_transitions(by_dir).labels, load_transitions(by_id).labels)
    with pytest.raises(ValueError, match="neither a Minari dataset directory"):
        open_dataset("fts_gym/LinearSystem/other-v0", root=tmp_path)


def test_compact_dataset_keeps_the_data_and_only_the_label(tmp_path):
    """compact=True: the same observations, actions, labels and rewards, only the label among the infos, gzip arrays."""
    import h5py

    full = collect_expert_dataset("fts_gym/ObstacleReaching-v0", 2, seed=4, noise=0.2, root=tmp_path / "a")
    small = collect_expert_dataset(
        "fts_gym/ObstacleReaching-v0", 2, seed=4, noise=0.2, root=tmp_path / "b", compact=True
    )
    a, b = load_transitions(full), load_transitions(small)
    for name in ("observations", "labels", "actions", "rewards", "episode_ends", "terminated"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert small.storage.metadata["compact"] is True and full.storage.metadata["compact"] is False
    episode = next(small.iterate_episodes())
    assert set(episode.infos) == {LABEL_KEY} and episode.observations.dtype == np.float64
    files = [Path(d.spec.data_path) / "main_data.hdf5" for d in (full, small)]
    with h5py.File(files[1]) as f:
        assert f["episode_0/observations"].compression == "gzip"
    assert files[1].stat().st_size < files[0].stat().st_size / 2
    # the same collection writes the same bytes (no modification times)
    again = collect_expert_dataset(
        "fts_gym/ObstacleReaching-v0", 2, seed=4, noise=0.2, root=tmp_path / "c", compact=True
    )
    assert (Path(again.spec.data_path) / "main_data.hdf5").read_bytes() == files[1].read_bytes()


def test_committed_datasets_are_found_by_id_and_replay(tmp_path, monkeypatch):
    """Every env's committed dataset opens by its id with an empty MINARI_DATASETS_PATH, and replays exactly."""
    from fts_gym.datasets.collection import open_dataset
    from fts_gym.datasets.files import COMMITTED_ROOT

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    # The five paper tasks have committed datasets; a task added later has one once collected.
    committed = [e for e in fts_gym.ENV_IDS if (COMMITTED_ROOT / dataset_id_for(e)).is_dir()]
    assert set(fts_gym.ENV_IDS[:5]) <= set(committed)
    for env_id in committed:
        dataset = open_dataset(dataset_id_for(env_id))
        meta = dataset.storage.metadata
        assert meta["env_id"] == env_id and meta["compact"] is True and meta["noise_std"] >= 0.0
        assert Path(dataset.spec.data_path).is_relative_to(COMMITTED_ROOT)
        assert (Path(dataset.spec.data_path) / "main_data.hdf5").stat().st_size < 2_000_000
    env = dataset.recover_environment()
    episode = next(dataset.iterate_episodes())
    obs, _ = env.reset(seed=meta["episode_seeds"][0])
    for t, action in enumerate(episode.actions):
        assert np.array_equal(obs, episode.observations[t])
        obs, reward, *_ = env.step(action)
        assert reward == episode.rewards[t]
    env.close()


def test_cli_collect_all_with_per_env_episodes(tmp_path, capsys):
    from fts_gym import cli

    argv = [
        "collect",
        "--env",
        "all",
        "--episodes",
        "1,LinearSystem-v0=2",
        "--compact",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert out.count("wrote dataset") == len(fts_gym.ENV_IDS)
    assert "fts_gym/LinearSystem/expert-v0 (2 episodes, 200 steps)" in out
    assert "fts_gym/NIntegrator/expert-v0 (1 episodes, 300 steps)" in out
    assert (
        cli.main(
            ["collect", "--env", "all", "--episodes", "1", "--dataset-id", "x/y-v0", "--out", str(tmp_path)]
        )
        == 2
    )
    assert (
        cli.main(
            [
                "collect",
                "--env",
                "LinearSystem-v0",
                "--episodes",
                "1,NIntegrator-v0=2",
                "--out",
                str(tmp_path),
            ]
        )
        == 2
    )
