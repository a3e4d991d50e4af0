"""Native vector envs: bitwise equal to N single envs, Gymnasium's vector conventions, the SB3 adapter."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import assert_infos_equal
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import fts_gym
from fts_gym.envs.vector import FiniteTimeVectorEnv

# Variants: the registered defaults plus kwargs that exercise other code paths
# (randomized layouts redrawn at every reset, n = 3, a user-visible reference).
CASES = [(env_id, {}) for env_id in fts_gym.ENV_IDS] + [
    ("fts_gym/ObstacleReaching-v0", {"randomize_layout": True}),
    ("fts_gym/ObstacleReaching-v0", {"n": 3, "goal": [10, 20, 3], "obstacle": [4, 6, 1]}),
    ("fts_gym/UnicycleTracking-v0", {"reference": "figure_eight"}),
    ("fts_gym/NIntegrator-v0", {"a": [-1.0, -2.0, -1.0, 0.5]}),
    ("fts_gym/ScalarTracking-v0", {"a": -2.0, "b": 0.5, "amplitude": 2.0, "frequency": 3.0, "offset": 0.5}),
]


def _pair(env_id: str, n: int, mode: AutoresetMode, kwargs: dict, max_steps: int):
    native = gym.make_vec(
        env_id,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        max_episode_steps=max_steps,
        autoreset_mode=mode,
        **kwargs,
    )
    sync = SyncVectorEnv(
        [lambda: gym.make(env_id, max_episode_steps=max_steps, **kwargs) for _ in range(n)],
        autoreset_mode=mode,
    )
    return native, sync


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP], ids=lambda m: m.value)
@pytest.mark.parametrize("n", [1, 7, 131])  # the last: many sub-envs reset and autoreset together
@pytest.mark.parametrize(
    "env_id,kwargs", CASES, ids=lambda v: v if isinstance(v, str) else ",".join(v) or "default"
)
def test_vector_env_is_bitwise_equal_to_single_envs(
    env_id: str, kwargs: dict, n: int, mode: AutoresetMode
) -> None:
    """Same seeds and actions: identical observations, rewards, flags and infos, through several autoresets."""
    native, sync = _pair(env_id, n, mode, kwargs, max_steps=6)
    obs_a, info_a = native.reset(seed=11)
    obs_b, info_b = sync.reset(seed=11)
    assert np.array_equal(obs_a, obs_b)
    assert_infos_equal(info_a, info_b, "reset")
    rng = np.random.default_rng(5)
    ends = 0
    for k in range(25):
        # Saturating actions included, so clipping and 'saturated' are compared too.
        actions = rng.uniform(-1.5, 1.5, size=native.action_space.shape).astype(np.float32)
        out_a, out_b = native.step(actions), sync.step(actions)
        for x, y, name in zip(out_a[:4], out_b[:4], ("obs", "reward", "terminated", "truncated")):
            assert x.dtype == y.dtype and np.array_equal(x, y), (k, name, x, y)
        assert_infos_equal(out_a[4], out_b[4], f"step {k}")
        ends += int(np.sum(out_b[2] | out_b[3]))
    assert ends >= n * 3  # the comparison went through several autoresets
    # A second seeded reset restarts both identically.
    assert np.array_equal(native.reset(seed=3)[0], sync.reset(seed=3)[0])


def test_collision_terminates_and_autoresets_like_single_envs() -> None:
    """Drive every sub-env into the obstacle: termination (not truncation) and its reset match."""
    native, sync = _pair("fts_gym/ObstacleReaching-v0", 3, AutoresetMode.SAME_STEP, {}, max_steps=300)
    start = np.array([[1.5, 6.0], [4.0, 3.5], [6.5, 6.0]])  # just outside the safe distance, on three sides
    obstacle = np.array([4.0, 6.0])
    obs_a, _ = native.reset(seed=0, options={"initial_state": start})
    for i, env in enumerate(sync.envs):
        env.reset(seed=i, options={"initial_state": start[i]})
    toward = (obstacle - start) / np.linalg.norm(obstacle - start, axis=1, keepdims=True)
    for _ in range(10):
        out_a = native.step(toward.astype(np.float32))
        stepped = [env.step(toward[i].astype(np.float32)) for i, env in enumerate(sync.envs)]
        if out_a[2].any():
            break
    assert out_a[2].all() and not out_a[3].any()
    assert np.array_equal(out_a[4]["final_obs"][0], stepped[0][0])
    assert np.all(out_a[4]["final_info"]["cost"] == 1.0)
    assert np.all(out_a[1] == np.array([s[1] for s in stepped]))


def test_reset_options_per_env_and_broadcast() -> None:
    venv = gym.make_vec("fts_gym/LinearSystem-v0", num_envs=3, vectorization_mode="vector_entry_point")
    per_env = np.array([[1.0, 2.0], [0.0, 0.0], [-3.0, 0.5]])
    obs, info = venv.reset(seed=0, options={"initial_state": per_env})
    assert np.array_equal(obs, per_env) and np.array_equal(info["state"], per_env)
    obs, _ = venv.reset(options={"initial_state": [0.5, -0.5]})
    assert np.array_equal(obs, np.tile([0.5, -0.5], (3, 1)))
    with pytest.raises(ValueError, match=r"initial_state must have shape \(2,\) or \(3, 2\)"):
        venv.reset(options={"initial_state": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="unknown reset option"):
        venv.reset(options={"start": 1})
    obstacle = gym.make_vec(
        "fts_gym/ObstacleReaching-v0", num_envs=2, vectorization_mode="vector_entry_point"
    )
    with pytest.raises(ValueError, match="inside the obstacle"):
        obstacle.reset(options={"initial_state": [[0.0, 0.0], [4.2, 6.1]]})


def test_rejected_reset_changes_nothing() -> None:
    """A bad initial state is reported before anything is reseeded, drawn or written."""
    a = gym.make_vec("fts_gym/ObstacleReaching-v0", num_envs=3, vectorization_mode="vector_entry_point")
    b = gym.make_vec("fts_gym/ObstacleReaching-v0", num_envs=3, vectorization_mode="vector_entry_point")
    a.reset(seed=1)
    b.reset(seed=1)
    with pytest.raises(ValueError, match="inside the obstacle"):
        a.reset(seed=9, options={"initial_state": [[0.0, 0.0], [0.5, 0.5], [4.2, 6.1]]})
    actions = np.full((3, 2), 0.3, dtype=np.float32)
    assert np.array_equal(a.step(actions)[0], b.step(actions)[0])
    assert np.array_equal(a.reset()[0], b.reset()[0])  # the streams were not reseeded either


def test_vector_env_validates_like_the_single_env() -> None:
    with pytest.raises(ValueError, match="dt"):
        gym.make_vec("fts_gym/NIntegrator-v0", num_envs=2, vectorization_mode="vector_entry_point", dt=-1.0)
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec("fts_gym/NIntegrator-v0", num_envs=0, vectorization_mode="vector_entry_point")
    venv = gym.make_vec("fts_gym/UnicycleTracking-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"sub-env\(s\) \[1\]"):
        venv.step(np.array([[0.0, 0.0], [np.nan, 0.0]], dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 2), dtype=np.float32))


def test_make_vec_returns_the_native_env_with_spec_kwargs() -> None:
    venv = gym.make_vec("fts_gym/NIntegrator-v0", num_envs=4, vectorization_mode="vector_entry_point", n=3)
    assert isinstance(venv.unwrapped, FiniteTimeVectorEnv)
    assert venv.max_episode_steps == 300 and venv.single_observation_space.shape == (3,)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert venv.dt == 0.05 and np.array_equal(venv.target, [5.0, 0.0, 0.0])  # task parameters read through


def test_disabled_autoreset_with_reset_mask() -> None:
    venv = gym.make_vec(
        "fts_gym/LinearSystem-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        max_episode_steps=2,
        autoreset_mode=AutoresetMode.DISABLED,
    )
    venv.reset(seed=0)
    venv.step(np.zeros((3, 2), dtype=np.float32))
    *_, truncated, _ = venv.step(np.zeros((3, 2), dtype=np.float32))
    assert truncated.all()
    with pytest.raises(RuntimeError, match="reset them"):
        venv.step(np.zeros((3, 2), dtype=np.float32))
    obs, info = venv.reset(options={"reset_mask": np.array([True, False, True])})
    assert info["_t"].tolist() == [True, False, True]
    venv.reset(options={"reset_mask": np.array([False, True, False])})
    venv.step(np.zeros((3, 2), dtype=np.float32))


# ---------------------------------------------------------------------- SB3 adapter
def test_sb3_adapter_trains_ppo_with_vecnormalize_and_monitor() -> None:
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from fts_gym.sb3 import VecEnvAdapter, make_sb3_vec_env

    torch.set_num_threads(1)
    venv = VecNormalize(
        VecMonitor(make_sb3_vec_env("fts_gym/ObstacleReaching-v0", n_envs=8, seed=0, max_episode_steps=16))
    )
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(512)
    assert model.num_timesteps == 512
    assert len(model.ep_info_buffer) >= 8  # VecMonitor saw the truncations
    with pytest.raises(ValueError, match="SAME_STEP"):
        VecEnvAdapter(
            gym.make_vec("fts_gym/LinearSystem-v0", num_envs=2, vectorization_mode="vector_entry_point")
        )


def test_sb3_adapter_maps_final_obs_and_truncation() -> None:
    pytest.importorskip("stable_baselines3")
    from fts_gym.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("fts_gym/LinearSystem-v0", n_envs=2, seed=0, max_episode_steps=3)
    first = venv.reset()
    reference = gym.make("fts_gym/LinearSystem-v0", max_episode_steps=3)
    expected_obs, _ = reference.reset(seed=0)
    assert np.array_equal(first[0], expected_obs)
    action = np.full((2, 2), 0.3, dtype=np.float32)
    for _step in range(3):
        obs, rewards, dones, infos = venv.step(action)
        expected_obs, expected_reward, *_ = reference.step(action[0])
        assert rewards.dtype == np.float32 and rewards[0] == np.float32(expected_reward)
    assert dones.all()
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert np.array_equal(infos[0]["terminal_observation"], expected_obs)
    assert not np.array_equal(obs[0], expected_obs)  # the reset observation replaced it


# ---------------------------------------------------------------------- batched experts
@pytest.mark.parametrize("env_id", fts_gym.ENV_IDS)
def test_batched_expert_equals_per_observation_predict(env_id: str) -> None:
    """predict on a batch (array operations) gives each row's per-observation result."""
    venv = gym.make_vec(env_id, num_envs=64, vectorization_mode="vector_entry_point")
    expert = fts_gym.make_expert(gym.make(env_id))
    obs, _ = venv.reset(seed=0)
    for _ in range(30):  # visit states along the closed loop, not only initial ones
        obs, *_ = venv.step(expert.predict(obs)[0])
    batch_actions, _ = expert.predict(obs)
    batch_physical = expert.physical_action(obs)
    for i, row in enumerate(obs):
        np.testing.assert_array_equal(batch_actions[i], expert.predict(row)[0])
        np.testing.assert_allclose(batch_physical[i], expert.physical_action(row), rtol=1e-13, atol=0)


def test_train_vector_runs_ppo_on_the_native_env_and_resumes(tmp_path) -> None:
    """`fts-gym train --vector`: PPO + VecNormalize on the adapter; a resumed run keeps the native env."""
    pytest.importorskip("stable_baselines3")
    import json

    from fts_gym.cli import main
    from fts_gym.training.train import train

    first = train(
        "fts_gym/ObstacleReaching-v0",
        timesteps=2048,
        out=tmp_path,
        vector=True,
        hyperparams={"n_envs": 4, "n_steps": 128, "batch_size": 128, "n_epochs": 1},
        checkpoint_every=512,
    )
    assert first.num_timesteps == 2048
    config = json.loads((first.run_dir / "config.json").read_text())
    assert (
        config["vector"] is True and first.vecnormalize_path is not None and first.vecnormalize_path.is_file()
    )
    # Resuming (here: extending the budget) keeps the native env without being told again.
    more = train("fts_gym/ObstacleReaching-v0", timesteps=3072, out=tmp_path, resume=True)
    assert more.num_timesteps == 3072
    assert json.loads((more.run_dir / "config.json").read_text())["vector"] is True
    assert (
        main(
            [
                "train",
                "--env",
                "LinearSystem-v0",
                "--vector",
                "--timesteps",
                "300",
                "--out",
                str(tmp_path),
                "--no-progress",
            ]
        )
        == 0
    )


def test_sb3_adapter_passes_reset_options_and_returns_copies() -> None:
    pytest.importorskip("stable_baselines3")
    from fts_gym.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("fts_gym/LinearSystem-v0", n_envs=2, seed=0)
    venv.set_options({"initial_state": [[1.0, 0.0], [0.0, -1.0]]})
    assert np.array_equal(venv.reset(), [[1.0, 0.0], [0.0, -1.0]])
    assert venv.reset().tolist() != [[1.0, 0.0], [0.0, -1.0]]  # options apply to one reset, as in SB3
    assert venv.env_method("_error_norm", [3.0, 4.0], 0, fts_gym.systems.SCALAR) == [5.0, 5.0]


def test_vector_step_returns_an_array_it_does_not_keep() -> None:
    venv = gym.make_vec(
        "fts_gym/LinearSystem-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.DISABLED,
        max_episode_steps=1,
    )
    venv.reset(seed=0, options={"initial_state": [[1.0, 1.0], [2.0, 2.0]]})
    obs, *_, info = venv.step(np.zeros((2, 2), dtype=np.float32))
    kept = obs.copy()
    obs[:] = 99.0
    info["_t"][0] = False
    assert info["_state"][0]  # masks are separate arrays
    again, _ = venv.reset(options={"reset_mask": np.array([False, True])})
    assert np.array_equal(again[0], kept[0])  # the caller's edit did not leak into the env
    with pytest.raises(ValueError, match="reset options must be a dict"):
        venv.reset(options=5)
    with pytest.raises(ValueError, match="initial_state must be numbers"):
        venv.reset(seed=1, options={"initial_state": [[1.0], [2.0, 3.0]]})


def test_vector_task_parameters_read_like_the_single_env_and_are_fixed() -> None:
    venv = gym.make_vec("fts_gym/NIntegrator-v0", num_envs=3, vectorization_mode="vector_entry_point", dt=0.1)
    assert venv.dt == 0.1 and np.array_equal(venv.target, gym.make("fts_gym/NIntegrator-v0").unwrapped.target)
    with pytest.raises(AttributeError, match="dt is fixed at construction"):
        venv.dt = 0.2
    assert venv.dt == 0.1


def test_randomized_layout_reads_one_row_per_sub_env() -> None:
    """With the layout redrawn per episode, goal and obstacle are each sub-env's own (as its single env has them)."""
    n = 4
    venv = gym.make_vec(
        "fts_gym/ObstacleReaching-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        randomize_layout=True,
        max_episode_steps=3,
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    singles = [
        gym.make("fts_gym/ObstacleReaching-v0", randomize_layout=True, max_episode_steps=3) for _ in range(n)
    ]
    venv.reset(seed=5)
    for i, env in enumerate(singles):
        env.reset(seed=5 + i)
    actions = np.zeros((n, 2), dtype=np.float32)
    for _step in range(7):  # through two autoresets, which redraw the layouts
        assert venv.goal.shape == (n, 2) and venv.obstacle.shape == (n, 2)
        assert np.array_equal(venv.goal, np.array([e.unwrapped.goal for e in singles]))
        assert np.array_equal(venv.obstacle, np.array([e.unwrapped.obstacle for e in singles]))
        venv.step(actions)
        for env in singles:
            _, _, terminated, truncated, _ = env.step(actions[0])
            if terminated or truncated:
                env.reset()


def test_seed_list_with_none_keeps_those_streams_like_sync() -> None:
    native, sync = _pair("fts_gym/LinearSystem-v0", 4, AutoresetMode.NEXT_STEP, {}, 5)
    native.reset(seed=1)
    sync.reset(seed=1)
    a, b = native.reset(seed=[None, 5, None, 6]), sync.reset(seed=[None, 5, None, 6])
    assert np.array_equal(a[0], b[0])
    assert_infos_equal(a[1], b[1], "reset")


@pytest.mark.parametrize("kwargs", [{}, {"randomize_layout": True}])
def test_rejected_seeds_and_starts_change_no_stream(kwargs: dict) -> None:
    """Bad seeds, or a start inside a (randomized) obstacle, fail before any sub-env is reseeded or drawn from."""
    a = gym.make_vec(
        "fts_gym/ObstacleReaching-v0", num_envs=3, vectorization_mode="vector_entry_point", **kwargs
    )
    b = gym.make_vec(
        "fts_gym/ObstacleReaching-v0", num_envs=3, vectorization_mode="vector_entry_point", **kwargs
    )
    a.reset(seed=1)
    b.reset(seed=1)
    with pytest.raises(ValueError, match=r"seed must be an int >= 0 or a list of 3 ints.*\[1, 2, -3\]"):
        a.reset(seed=[1, 2, -3])
    # The obstacle centre that sub-env 2 draws with seed 9 + 2 (the fixed one without a randomized layout).
    inside = gym.make("fts_gym/ObstacleReaching-v0", **kwargs).unwrapped
    inside.reset(seed=11)
    inside = inside.obstacle
    with pytest.raises(ValueError, match="inside the obstacle"):
        a.reset(seed=9, options={"initial_state": np.array([[0.0, 0.0], [0.5, 0.5], inside])})
    assert np.array_equal(a.reset()[0], b.reset()[0])
    with pytest.raises(ValueError, match="at least one True"):
        a.reset(options={"reset_mask": np.zeros(3, dtype=bool)})


def test_first_reset_must_reset_every_sub_env() -> None:
    venv = gym.make_vec(
        "fts_gym/NIntegrator-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.DISABLED,
    )
    with pytest.raises(ValueError, match="first reset must reset every sub-env"):
        venv.reset(options={"reset_mask": np.array([True, False, True])})
    venv.reset(seed=0)
    venv.reset(options={"reset_mask": np.array([True, False, True])})  # later partial resets are fine


def test_vector_state_and_time_are_per_sub_env() -> None:
    native, sync = _pair("fts_gym/ObstacleReaching-v0", 3, AutoresetMode.NEXT_STEP, {}, 50)
    native.reset(seed=0)
    sync.reset(seed=0)
    assert native.t.tolist() == [0.0, 0.0, 0.0]
    actions = np.full((3, 2), 0.2, dtype=np.float32)
    for _ in range(4):
        native.step(actions)
        sync.step(actions)
    assert np.array_equal(native.state, np.array([e.unwrapped.state for e in sync.envs]))
    assert np.array_equal(native.t, np.array([e.unwrapped.t for e in sync.envs]))
