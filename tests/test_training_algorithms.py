"""The learners beside PPO: SAC (exact resume with its replay buffer), PPO-Lagrangian, PPO + safety filter."""

from __future__ import annotations

import functools
import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from conftest import write_hyperparams_folder

import fts_gym
from fts_gym.training.algorithms import ALGOS, Learner, algorithm, parse_learner
from fts_gym.training.compare import plan_comparison, reference_policies, run_comparison
from fts_gym.training.hyperparams import interpret, load_hyperparams_file, raw_hyperparams
from fts_gym.training.predictor import checkpoint_predictor, load_predictor
from fts_gym.training.rundir import REPLAY_FILE, drop_replay_buffers, list_checkpoints, newest_checkpoint
from fts_gym.training.train import train


def _entries(algo: str) -> dict[str, dict]:
    """``{env_id: entry}`` of learner ``algo`` over the built-in tasks' hyperparameter files."""
    files = {env_id: load_hyperparams_file(env_id) for env_id in fts_gym.ENV_IDS}
    return {env_id: entries[algo] for env_id, entries in files.items() if algo in entries}


LINEAR = "fts_gym/LinearSystem-v0"
OBSTACLE = "fts_gym/ObstacleReaching-v0"
TINY_SAC = dict(
    n_envs=4, learning_starts=64, batch_size=32, buffer_size=2000, policy_kwargs="dict(net_arch=[16])"
)
TINY_PPO = dict(n_envs=2, n_steps=32, batch_size=32, n_epochs=1, policy_kwargs="dict(net_arch=[16])")


def _same_weights(a: object, b: object) -> bool:
    sa, sb = a.policy.state_dict(), b.policy.state_dict()  # type: ignore[attr-defined]
    return sa.keys() == sb.keys() and all(np.array_equal(sa[k].numpy(), sb[k].numpy()) for k in sa)


@pytest.mark.parametrize("algo", ALGOS)
def test_every_hyperparameter_file_is_accepted_and_ppo_covers_every_env(algo: str) -> None:
    from fts_gym import ENV_IDS

    data = _entries(algo)
    # PPO has an entry per env; SAC and PPO-Lagrangian only where settled (or where there is a cost).
    assert sorted(data) == sorted(ENV_IDS) if algo == "ppo" else data and set(data) <= set(ENV_IDS)
    for env_id, raw in data.items():
        hp = interpret(raw, where=env_id, algo=algo)
        assert hp.algo == algo and hp.rollout_size >= hp.n_envs
        if algo == "sac":  # rl-zoo3's sac.yml keys, policy_kwargs as a string
            assert {"buffer_size", "learning_starts", "train_freq", "gradient_steps"} <= set(raw)
            assert isinstance(raw["policy_kwargs"], str)
            assert hp.rollout_size == raw["train_freq"] * raw["n_envs"]


def test_parse_learner_and_registry_errors() -> None:
    assert parse_learner("ppo+filter") == Learner("ppo", True)
    assert parse_learner("sac").name == "sac"
    with pytest.raises(ValueError, match="unknown learner 'td3'"):
        parse_learner("td3")
    with pytest.raises(ValueError, match="unknown algo 'a2c'"):
        algorithm("a2c")
    with pytest.raises(ValueError, match="train_freq"):
        algorithm("sac").rollout_size({"train_freq": [4, "episode"]}, 2)


class _Killed(Exception):
    """Raised by a log callback to stop a run right after one of its checkpoints."""


def _kill_after(steps: int) -> Callable[[str], None]:
    def log(message: str) -> None:
        if message.startswith(f"checkpoint step_{steps:010d}"):
            raise _Killed(message)

    return log


def _buffers(run_dir: Path) -> dict[int, int]:
    """``{steps: bytes}`` of the replay buffer files anywhere in a run directory."""
    return {
        int(p.parent.name.split("_")[1]) if p.parent.name.startswith("step_") else -1: p.stat().st_size
        for p in run_dir.rglob(REPLAY_FILE)
    }


def test_sac_resumes_bit_for_bit_with_its_replay_buffer(tmp_path: Path) -> None:
    kwargs = dict(algo="sac", timesteps=256, checkpoint_every=64, hyperparams=TINY_SAC)
    whole = train(LINEAR, out=tmp_path / "a", **kwargs)  # type: ignore[arg-type]
    assert whole.run_dir == tmp_path / "a" / "LinearSystem-v0" / "sac" / "seed_0"
    checkpoints = list_checkpoints(whole.run_dir)
    assert [c.num_timesteps for c in checkpoints] == [64, 128, 192, 256]
    # Finished: no replay buffer left, every checkpoint verified and marked.
    assert _buffers(whole.run_dir) == {}
    assert all(REPLAY_FILE not in c.state["files"] and not c.has_replay_buffer for c in checkpoints)
    # A kill right after the second checkpoint: only the newest checkpoint holds its buffer.
    with pytest.raises(_Killed):
        train(LINEAR, out=tmp_path / "b", log=_kill_after(128), **kwargs)  # type: ignore[arg-type]
    run_dir = tmp_path / "b" / "LinearSystem-v0" / "sac" / "seed_0"
    assert set(_buffers(run_dir)) == {128}
    (newest,) = [c for c in list_checkpoints(run_dir) if c.num_timesteps == 128]
    assert REPLAY_FILE in newest.state["files"] and newest.has_replay_buffer
    with np.load(newest.replay_buffer_path, allow_pickle=False) as data:  # plain arrays, no pickle
        assert int(data["pos"]) == 128 // 4 and data["observations"].shape == (128 // 4, 4, 2)
    resumed = train(LINEAR, algo="sac", out=tmp_path / "b", resume=True)
    assert resumed.resumed_from == 128 and resumed.num_timesteps == 256
    a, b = load_predictor(whole.run_dir), load_predictor(resumed.run_dir)
    assert type(a.model).__name__ == "SAC" and a.algo == "sac"
    assert _same_weights(a.model, b.model)
    assert resumed.curve == whole.curve
    assert _buffers(resumed.run_dir) == {}


def test_a_finished_sac_run_keeps_its_replay_buffer_only_when_asked(tmp_path: Path) -> None:
    kwargs = dict(algo="sac", checkpoint_every=64, hyperparams=TINY_SAC, out=tmp_path)
    kept = train(LINEAR, timesteps=128, keep_replay_buffer=True, **kwargs)  # type: ignore[arg-type]
    assert set(_buffers(kept.run_dir)) == {128}  # the last checkpoint's, never the final files'
    # Kept: the run can be extended; the extension ends without a buffer again.
    longer = train(LINEAR, timesteps=192, resume=True, **kwargs)  # type: ignore[arg-type]
    assert longer.resumed_from == 128 and longer.num_timesteps == 192
    assert _buffers(longer.run_dir) == {}
    # Not kept: extending is refused before any work, naming the option.
    with pytest.raises(ValueError, match="replay buffer was removed.*--keep-replay-buffer"):
        train(LINEAR, timesteps=256, resume=True, **kwargs)  # type: ignore[arg-type]
    assert newest_checkpoint(longer.run_dir).num_timesteps == 192  # type: ignore[union-attr]
    # The export and the evaluation of every checkpoint need no buffer.
    for checkpoint in list_checkpoints(longer.run_dir):
        obs = np.zeros((3, 2))
        assert checkpoint_predictor(longer.run_dir, checkpoint).predict(obs)[0].shape == (3, 2)
    with pytest.raises(TypeError, match="keep_replay_buffer"):
        train(LINEAR, timesteps=64, keep_replay_buffer=1, **kwargs)  # type: ignore[arg-type]


def test_a_resume_of_a_finished_run_removes_a_kept_buffer(tmp_path: Path) -> None:
    kwargs = dict(algo="sac", timesteps=128, checkpoint_every=64, hyperparams=TINY_SAC, out=tmp_path)
    run = train(LINEAR, keep_replay_buffer=True, **kwargs)  # type: ignore[arg-type]
    size = _buffers(run.run_dir)[128]
    messages: list[str] = []
    again = train(LINEAR, resume=True, log=messages.append, **kwargs)  # type: ignore[arg-type]
    assert again.resumed_from == 128 and _buffers(run.run_dir) == {}
    assert any(f"replay buffer removed ({size / 1e6:.1f} MB" in m for m in messages), messages
    assert [c.num_timesteps for c in list_checkpoints(run.run_dir)] == [64, 128]


def test_cli_train_keep_replay_buffer(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from fts_gym.cli import main

    entry = dict(raw_hyperparams(LINEAR, algo="sac"), **TINY_SAC)
    folder = write_hyperparams_folder(tmp_path / "hp", {LINEAR: {"sac": entry}})
    args = ["train", "--env", "LinearSystem-v0", "--algo", "sac", "--timesteps", "128", "--no-progress"]
    args += ["--checkpoint-every", "64", "--hyperparams", str(folder)]
    assert main([*args, "--out", str(tmp_path / "kept"), "--keep-replay-buffer"]) == 0
    assert main([*args, "--out", str(tmp_path / "default")]) == 0
    assert "replay buffer removed" in capsys.readouterr().err
    assert set(_buffers(tmp_path / "kept")) == {128} and _buffers(tmp_path / "default") == {}


def test_removing_a_buffer_keeps_the_checkpoint_verified_at_every_moment(tmp_path: Path) -> None:
    """A kill between the rewritten state.json and the file's deletion: still verified, cleaned next time."""
    run = train(  # type: ignore[arg-type]
        LINEAR,
        algo="sac",
        timesteps=128,
        checkpoint_every=64,
        hyperparams=TINY_SAC,
        out=tmp_path,
        keep_replay_buffer=True,
    )
    (checkpoint,) = [c for c in list_checkpoints(run.run_dir) if c.num_timesteps == 128]
    size = checkpoint.replay_buffer_path.stat().st_size
    files = {k: v for k, v in checkpoint.state["files"].items() if k != REPLAY_FILE}
    (checkpoint.path / "state.json").write_text(
        json.dumps(dict(checkpoint.state, files=files, replay_buffer="removed"))
    )
    (left,) = [c for c in list_checkpoints(run.run_dir) if c.num_timesteps == 128]
    assert left.replay_buffer_path.is_file() and not left.has_replay_buffer
    assert drop_replay_buffers(run.run_dir) == size and _buffers(run.run_dir) == {}
    assert [c.num_timesteps for c in list_checkpoints(run.run_dir)] == [64, 128]
    # An unlisted buffer without the mark is still a foreign file: the checkpoint does not count.
    shutil.copy(run.run_dir / "model.zip", checkpoint.path / REPLAY_FILE)
    (checkpoint.path / "state.json").write_text(json.dumps(dict(checkpoint.state, files=files)))
    assert [c.num_timesteps for c in list_checkpoints(run.run_dir)] == [64]


def test_a_damaged_replay_buffer_invalidates_its_checkpoint(tmp_path: Path) -> None:
    run = train(
        LINEAR,
        algo="sac",
        timesteps=128,
        checkpoint_every=64,
        hyperparams=TINY_SAC,
        out=tmp_path,
        keep_replay_buffer=True,
    )
    path = run.run_dir / "checkpoints" / f"step_{128:010d}" / REPLAY_FILE
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    assert [c.num_timesteps for c in list_checkpoints(run.run_dir)] == [64]


def test_resume_with_another_algo_is_refused(tmp_path: Path) -> None:
    train(LINEAR, algo="sac", timesteps=64, hyperparams=TINY_SAC, out=tmp_path)
    config = json.loads((tmp_path / "LinearSystem-v0" / "sac" / "seed_0" / "config.json").read_text())
    assert config["algo"] == "sac" and config["safety_filter"] is False
    # Another algo's run lives elsewhere; the same directory under another algo is refused.
    shutil.copytree(
        tmp_path / "LinearSystem-v0" / "sac" / "seed_0", tmp_path / "x" / "LinearSystem-v0" / "seed_0"
    )
    with pytest.raises(ValueError, match="with algo 'ppo': it is a run of 'sac'"):
        train(LINEAR, algo="ppo", out=tmp_path / "x", resume=True)


def test_vec_env_adapter_passes_the_cost_also_on_done_steps() -> None:
    from fts_gym.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(OBSTACLE, n_envs=3, seed=5)
    obs = venv.reset()
    base = venv.vector_env.unwrapped
    costs, done_costs = [], []
    for _ in range(400):
        # Head for the obstacle: the offset to it is in the state (x - o).
        toward = -(base.state - base.obstacle)
        action = np.clip(toward / (np.abs(toward).max(axis=1, keepdims=True) + 1e-12), -1, 1)
        expected = np.linalg.norm(base.state + base.dt * action * base.action_scale - base.obstacle, axis=1)
        obs, _, dones, infos = venv.step(action)
        assert all("cost" in info for info in infos)
        step_cost = np.array([info["cost"] for info in infos])
        np.testing.assert_array_equal(step_cost, (expected < base.safe_distance).astype(float))
        costs.append(step_cost)
        done_costs += [infos[i]["cost"] for i in np.flatnonzero(dones)]
    assert np.sum(costs) > 0 and done_costs  # violations seen, and episodes ended
    venv.close()


def test_ppo_lagrangian_trains_through_the_sb3_adapter_on_the_cost() -> None:
    """Through the adapter it sees the costs single envs report: the same multiplier, rollout by rollout."""
    from stable_baselines3.common.env_util import make_vec_env

    from fts_gym.sb3 import make_sb3_vec_env
    from fts_gym.training.lagrangian import PPOLagrangian

    # A short episode, a strong input and a wide safe distance: violations within a few rollouts.
    kw = dict(max_episode_steps=32, action_scale=20.0, safe_distance=4.0)
    histories = []
    for venv in (
        make_sb3_vec_env(OBSTACLE, n_envs=4, seed=0, **kw),
        make_vec_env(OBSTACLE, n_envs=4, seed=0, env_kwargs=kw),
    ):
        model = PPOLagrangian(
            "MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=1, seed=0, device="cpu", lagrangian_lr=1.0
        )
        model.learn(total_timesteps=4 * 64 * 4)
        histories.append(model.multiplier_history)
        venv.close()
    adapter, single = histories
    assert adapter == single
    ended = [h["episode_cost"] for h in adapter if np.isfinite(h["episode_cost"])]
    assert any(c > 0 for c in ended)
    # Budget 0, lr 1: the multiplier is the running sum of the rollouts' mean episode costs.
    assert adapter[-1]["multiplier"] == pytest.approx(sum(ended))


def test_ppo_lagrangian_runs_and_load_predictor_picks_each_class(tmp_path: Path) -> None:
    from stable_baselines3 import PPO, SAC

    from fts_gym.training.lagrangian import PPOLagrangian

    classes = {"ppo": PPO, "sac": SAC, "ppo_lagrangian": PPOLagrangian}
    for algo, cls in classes.items():
        run = train(
            LINEAR if algo == "sac" else OBSTACLE,  # sac.yml's LinearSystem entry, as before
            algo=algo,
            timesteps=64,
            out=tmp_path,
            vector=True,
            hyperparams=dict(TINY_SAC, env_wrapper=[]) if algo == "sac" else TINY_PPO,  # vector: no wrappers
        )
        predictor = load_predictor(run.run_dir)
        assert type(predictor.model) is cls and predictor.algo == algo
    lagrangian = load_predictor(tmp_path / "ObstacleReaching-v0" / "ppo_lagrangian" / "seed_0").model
    assert lagrangian.multiplier_history  # the multiplier's record survives saving


def test_the_filter_is_refused_on_envs_without_an_obstacle(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="only to envs with the paper's obstacle"):
        train(LINEAR, safety_filter=True, timesteps=64, out=tmp_path, hyperparams=TINY_PPO)
    with pytest.raises(ValueError, match="none of envs"):
        plan_comparison(
            [LINEAR], seeds=[0], episodes=1, out=tmp_path / "r", models=tmp_path / "m", algos=["ppo+filter"]
        )
    assert not (tmp_path / "LinearSystem-v0").exists()


def _tiny_hyperparams(root: Path, lagrangian: bool = False, sac_on_obstacle: bool = True) -> Path:
    """PPO's committed entries and SAC's LinearSystem entry (on both envs), shrunk, as a folder of task files."""
    entries: dict[str, dict[str, dict]] = {env_id: {} for env_id in fts_gym.ENV_IDS}
    for env_id, entry in _entries("ppo").items():
        entries[env_id]["ppo"] = {**entry, **TINY_PPO}
    for env_id in (LINEAR, OBSTACLE) if sac_on_obstacle else (LINEAR,):
        entries[env_id]["sac"] = {**_entries("sac")[LINEAR], **TINY_SAC}
    if lagrangian:
        for env_id, entry in _entries("ppo_lagrangian").items():
            entries[env_id]["ppo_lagrangian"] = entry
    return write_hyperparams_folder(root / "hp", entries)


def test_default_learners_run_where_their_file_has_an_entry(tmp_path: Path) -> None:
    folder = _tiny_hyperparams(tmp_path, lagrangian=True, sac_on_obstacle=False)
    plan = plan_comparison(
        [LINEAR, OBSTACLE], seeds=[0], out=tmp_path / "r", models=tmp_path / "m", hyperparams_path=folder
    )
    jobs = {(s["env_id"], s["algo"], s["safety_filter"]) for s in plan.specs}
    assert jobs == {
        (LINEAR, "ppo", False),
        (LINEAR, "sac", False),
        (OBSTACLE, "ppo", False),
        (OBSTACLE, "ppo", True),
        (OBSTACLE, "ppo_lagrangian", False),
    }
    assert sorted(plan.skipped) == [
        (LINEAR, "ppo_lagrangian"),
        (LINEAR, "ppo_pid_lagrangian"),
        (OBSTACLE, "ppo_pid_lagrangian"),  # the tiny files have no entry for it
        (OBSTACLE, "sac"),
    ]
    from fts_gym.training.compare_outputs import _skipped_note

    note = _skipped_note(plan.skipped)
    assert "**sac**: ObstacleReaching-v0" in note and "**ppo_lagrangian**: LinearSystem-v0" in note
    # Asked for explicitly, a learner without an entry is an error naming the file's entries.
    with pytest.raises(ValueError, match="no 'sac' hyperparameters for"):
        plan_comparison(
            [OBSTACLE],
            seeds=[0],
            out=tmp_path / "r",
            models=tmp_path / "m",
            hyperparams_path=folder,
            algos=["sac"],
        )


def test_compare_ppo_sac_and_filtered_rows(tmp_path: Path) -> None:
    plan = plan_comparison(
        [LINEAR, OBSTACLE],
        seeds=[0],
        episodes=3,
        timesteps=128,
        out=tmp_path / "results",
        models=tmp_path / "models",
        hyperparams_path=_tiny_hyperparams(tmp_path),
        algos=["ppo", "sac", "ppo+filter"],
    )
    assert plan.filter_envs == [OBSTACLE] and plan.learners == ["ppo", "sac", "ppo+filter"]
    result = run_comparison(plan)
    rows = (tmp_path / "results" / "comparison.csv").read_text().splitlines()
    header = rows[0].split(",")
    kinds: dict[tuple[str, str], list[dict[str, str]]] = {}
    for line in rows[1:]:
        row = dict(zip(header, line.split(",")))
        kinds.setdefault((row["env_id"], row["kind"]), []).append(row)
    assert set(kinds) == {
        (LINEAR, "expert"),
        (LINEAR, "reference"),
        (LINEAR, "ppo"),
        (LINEAR, "sac"),
        (OBSTACLE, "expert"),
        (OBSTACLE, "reference"),
        (OBSTACLE, "expert+filter"),
        (OBSTACLE, "ppo"),
        (OBSTACLE, "sac"),
        (OBSTACLE, "ppo+filter"),
    }
    # Every policy (each reference, each learner seed) ran the 3 episodes.
    policies: dict[tuple[str, str], int] = {}
    for rows_of_kind in kinds.values():
        for row in rows_of_kind:
            policies[(row["env_id"], row["policy"])] = policies.get((row["env_id"], row["policy"]), 0) + 1
    assert set(policies.values()) == {3}
    for env_id in (LINEAR, OBSTACLE):
        assert {row["policy"] for row in kinds[(env_id, "reference")]} == set(reference_policies(env_id)[1:])
    summaries = result["summaries"]
    assert {"sac", "sac_seed0", "ppo+filter_seed0"} <= set(summaries[OBSTACLE])
    # Behind the filter no episode enters the safe distance (an untrained PPO and the expert alike).
    for kind in ("ppo+filter", "expert+filter"):
        for row in kinds[(OBSTACLE, kind)]:
            assert float(row["cost"]) == 0 and float(row["min_clearance"]) >= 0, (kind, row)


@pytest.mark.parametrize("algo", ["sac", "ppo_lagrangian"])
def test_committed_entries_build_their_models(algo: str) -> None:
    from stable_baselines3.common.env_util import make_vec_env

    from fts_gym.training.hyperparams import apply_env_wrappers

    for env_id, raw in _entries(algo).items():
        hp = interpret(raw, where=env_id, algo=algo)
        wrap = functools.partial(apply_env_wrappers, wrappers=hp.env_wrappers)  # e.g. the reward shaping
        venv = make_vec_env(env_id, n_envs=hp.n_envs, seed=0, wrapper_class=wrap)
        model = algorithm(algo).training_class()(env=venv, seed=0, device="cpu", **hp.algo_kwargs)
        assert model.n_envs == hp.n_envs
        venv.reset()
        _, rewards, _, _ = venv.step(np.zeros((hp.n_envs, *venv.action_space.shape), dtype=np.float32))
        assert np.isfinite(rewards).all()
        venv.close()


def test_the_evaluation_env_of_filtered_learners_removes_every_violation() -> None:
    from fts_gym.evaluation import evaluate
    from fts_gym.training.checkpoint_eval import evaluation_env

    results = {}
    for filtered in (False, True):
        env = evaluation_env(OBSTACLE, filtered)
        base = env.unwrapped

        def ram(obs: np.ndarray) -> np.ndarray:  # full input straight at the obstacle's centre
            toward = base.obstacle - base.state
            return toward / np.abs(toward).max()

        results[filtered] = evaluate(ram, env, 10, seed=1_000_000)
        env.close()
    assert all(ep.cost > 0 for ep in results[False])  # the ram does violate without the filter
    assert all(ep.cost == 0 and ep.min_clearance >= 0 and not ep.collision for ep in results[True])


def test_training_behind_the_filter_on_the_native_vector_env_steps_through_it(tmp_path: Path) -> None:
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    from fts_gym.sb3 import VecEnvAdapter
    from fts_gym.wrappers import SafetyFilterVector

    native = gym.make_vec(
        OBSTACLE, num_envs=3, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.SAME_STEP
    )
    venv = VecEnvAdapter(SafetyFilterVector(native))
    venv.seed(0)
    venv.reset()
    base = venv.vector_env
    for _ in range(300):  # ram the obstacle: behind the filter no step ends inside the safe distance
        toward = base.obstacle - base.state
        _, _, _, infos = venv.step(toward / np.abs(toward).max(axis=1, keepdims=True))
        assert all(info["cost"] == 0 for info in infos)
    venv.close()
    run = train(OBSTACLE, safety_filter=True, vector=True, timesteps=64, out=tmp_path, hyperparams=TINY_PPO)
    assert run.run_dir == tmp_path / "ObstacleReaching-v0" / "ppo+filter" / "seed_0"
    assert load_predictor(run.run_dir).safety_filter
