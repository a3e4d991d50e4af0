"""Behaviour cloning, DAgger and PPO warm-started from BC (fts_gym.training.bc, fts_gym.training.warm_start)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("minari")
th = pytest.importorskip("torch")

from fts_gym.datasets.collection import collect_expert_dataset, load_transitions  # noqa: E402
from fts_gym.training.bc import (  # noqa: E402
    BCResult,
    behaviour_cloning,
    censored_log_likelihood,
    evaluate_bc,
)
from fts_gym.training.vecnorm import VecNormalizeStats  # noqa: E402

LINEAR = "fts_gym/LinearSystem-v0"
#: Small rollouts for the warm-start tests (2 envs x 64 steps).
SMALL = {"n_envs": 2, "n_steps": 64, "batch_size": 64}


@pytest.fixture(scope="module")
def linear_dataset(tmp_path_factory):
    """20 expert episodes of LinearSystem (2000 steps) in a module-wide Minari directory."""
    path = tmp_path_factory.mktemp("minari")
    mp = pytest.MonkeyPatch()
    mp.setenv("MINARI_DATASETS_PATH", str(path))
    yield collect_expert_dataset(LINEAR, 20, seed=0)
    mp.undo()


@pytest.fixture(scope="module")
def linear_bc(linear_dataset):
    return behaviour_cloning(linear_dataset, epochs=10, seed=0)


def test_import_training_and_bc_do_not_import_torch():
    code = (
        "import sys, fts_gym.training, fts_gym.training.bc, fts_gym.datasets.collection; "
        "print('torch' in sys.modules, 'stable_baselines3' in sys.modules, 'minari' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False", "False"]


def test_censored_likelihood_is_the_gaussian_inside_and_the_tail_mass_at_the_bounds():
    from torch.distributions import Normal

    mean = th.tensor([[0.2, 0.9], [1.5, -0.3]], dtype=th.float64)
    std = th.tensor([[0.1, 0.3], [0.2, 0.5]], dtype=th.float64)
    inside = th.tensor([[0.1, -0.5], [0.99, 0.0]], dtype=th.float64)
    assert th.allclose(censored_log_likelihood(mean, std, inside), Normal(mean, std).log_prob(inside).sum(-1))
    bounds = th.tensor([[1.0, -1.0], [1.0, 0.5]], dtype=th.float64)
    from scipy.stats import norm

    expected_0 = norm.logcdf((0.2 - 1.0) / 0.1) + norm.logcdf((-1.0 - 0.9) / 0.3)
    expected_1 = norm.logcdf((1.5 - 1.0) / 0.2) + norm.logpdf(0.5, loc=-0.3, scale=0.5)
    got = censored_log_likelihood(mean, std, bounds)
    assert got[0].item() == pytest.approx(expected_0, rel=1e-9)
    assert got[1].item() == pytest.approx(expected_1, rel=1e-9)
    # a saturated label keeps pushing the mean beyond the bound, never back to it
    mu = th.tensor([[1.2]], requires_grad=True)
    censored_log_likelihood(mu, th.tensor([[0.1]]), th.tensor([[1.0]])).sum().backward()
    assert mu.grad.item() > 0


def test_policy_likelihood_matches_evaluate_actions_inside_the_bounds(linear_bc, linear_dataset):
    from fts_gym.training.bc import policy_log_likelihood

    data = load_transitions(linear_dataset)
    policy = linear_bc.model.policy
    obs = th.as_tensor(data.observations[:200], dtype=th.float32)
    labels = th.as_tensor(np.clip(data.labels[:200], -0.999, 0.999), dtype=th.float32)
    _, log_prob, _ = policy.evaluate_actions(obs, labels)
    assert th.allclose(policy_log_likelihood(policy, obs, labels), log_prob, atol=1e-5)


def test_bc_on_linear_system_reaches_high_success(linear_bc):
    """20 expert episodes, 10 epochs: the cloned PPO MlpPolicy settles every evaluation episode."""
    losses = [h["loss"] for h in linear_bc.history]
    assert len(losses) == 10 and losses[-1] < losses[0]
    episodes = evaluate_bc(linear_bc, 20)
    assert np.mean([e.success for e in episodes]) >= 0.9


def test_bc_uses_the_ppo_network_of_the_env(linear_bc):
    policy = linear_bc.model.policy
    assert [m.out_features for m in policy.mlp_extractor.policy_net if hasattr(m, "out_features")] == [64, 64]
    assert linear_bc.normalization is None  # ppo.yml: normalize: false for LinearSystem


def test_save_and_load_round_trip(linear_bc, tmp_path):
    linear_bc.save(tmp_path / "bc")
    assert sorted(p.name for p in (tmp_path / "bc").iterdir()) == [
        "bc.json",
        "history.json",
        "model.zip",
    ]  # no vecnormalize.npz: LinearSystem does not normalize
    import cloudpickle

    def refuse(*args, **kwargs):
        raise AssertionError("BCResult.load unpickled an entry of model.zip")

    with pytest.MonkeyPatch.context() as mp:  # nothing of the zip is unpickled (safe_load)
        mp.setattr(cloudpickle, "loads", refuse)
        loaded = BCResult.load(tmp_path / "bc")
    assert loaded.hyperparams == linear_bc.hyperparams is not None
    obs = np.random.default_rng(0).normal(size=(16, 2))
    assert np.array_equal(loaded.predictor().predict(obs)[0], linear_bc.predictor().predict(obs)[0])
    assert loaded.history == json.loads((tmp_path / "bc" / "history.json").read_text())
    with pytest.raises(ValueError, match="no BC result"):
        BCResult.load(tmp_path)


def _assert_same_stats(a: VecNormalizeStats, b: VecNormalizeStats) -> None:
    for name in VecNormalizeStats.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_normalization_statistics_and_round_trip(tmp_path, monkeypatch):
    """ObstacleReaching normalizes: the statistics are those of the dataset, saved as a run's vecnormalize.npz."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = collect_expert_dataset("fts_gym/ObstacleReaching-v0", 2, seed=0)
    result = behaviour_cloning(dataset, epochs=1)
    data = load_transitions(dataset)
    norm = result.normalization
    assert isinstance(norm, VecNormalizeStats)
    assert norm.norm_obs and norm.norm_reward and norm.gamma == 0.99
    assert np.allclose(norm.obs_mean, data.observations.mean(0), rtol=1e-6)
    assert np.allclose(norm.obs_var, data.observations.var(0), rtol=1e-4)
    running = np.concatenate(
        [
            np.cumsum(data.rewards[s:e] * 0.99 ** -np.arange(e - s)) * 0.99 ** np.arange(e - s)
            for s, e in ((0, 300), (300, 600))
        ]
    )
    assert float(norm.ret_var) == pytest.approx(running.var(), rel=1e-4)
    assert float(norm.ret_mean) == pytest.approx(running.mean(), rel=1e-6)
    assert norm.obs_count == norm.ret_count == pytest.approx(600, abs=1e-3)  # RunningMeanStd starts at 1e-4
    vecnorm = result.vecnormalize()
    obs = data.observations[:5]
    expected = np.clip((obs - np.array(norm.obs_mean)) / np.sqrt(np.array(norm.obs_var) + 1e-8), -10, 10)
    assert np.allclose(vecnorm.normalize_obs(obs), expected, rtol=1e-6)  # VecNormalize returns float32
    np.testing.assert_array_equal(norm.normalize_obs(obs), vecnorm.normalize_obs(obs))
    rewards = np.array([5.0, -7.0, -300.0])
    scaled = norm.normalize_reward(rewards)
    assert scaled.dtype == np.float64  # VecNormalize's formula, without its cast to float32
    np.testing.assert_array_equal(scaled.astype(np.float32), vecnorm.normalize_reward(rewards))
    assert norm.normalize_reward(rewards)[2] == -10.0  # clipped to clip_reward
    result.save(tmp_path / "bc")
    assert sorted(p.name for p in (tmp_path / "bc").iterdir()) == [
        "bc.json",
        "history.json",
        "model.zip",
        "vecnormalize.npz",
    ]
    np.load(tmp_path / "bc" / "vecnormalize.npz", allow_pickle=False).close()  # plain arrays only
    _assert_same_stats(BCResult.load(tmp_path / "bc").normalization, norm)
    _assert_same_stats(VecNormalizeStats.load(tmp_path / "bc" / "vecnormalize.npz"), norm)
    # re-saving a result without normalization into the folder drops the stale statistics
    BCResult(result.model, None, result.env_id).save(tmp_path / "bc")
    assert not (tmp_path / "bc" / "vecnormalize.npz").exists()
    assert BCResult.load(tmp_path / "bc").normalization is None


def test_dataset_statistics_are_the_running_statistics_of_its_episodes():
    """Two episodes by hand: obs statistics over all steps, returns restarted at each episode start."""
    obs = np.array([[0.0, 1.0], [2.0, 3.0], [4.0, -1.0], [6.0, 5.0]])
    rewards = np.array([1.0, 2.0, -1.0, 3.0])
    stats = VecNormalizeStats.from_dataset(obs, rewards, np.array([3, 4]), {"norm_reward": False}, 0.5)
    returns = np.array([1.0, 0.5 * 1.0 + 2.0, 0.5 * 2.5 - 1.0, 3.0])
    count = 4 + 1e-4
    # RunningMeanStd's prior: mean 0, var 1, count 1e-4, merged with the batch (Chan et al.)
    mean = obs.mean(0) * 4 / count
    var = (1e-4 + obs.var(0) * 4 + obs.mean(0) ** 2 * 1e-4 * 4 / count) / count
    np.testing.assert_allclose(stats.obs_mean, mean, rtol=1e-12)
    np.testing.assert_allclose(stats.obs_var, var, rtol=1e-12)
    assert float(stats.ret_mean) == pytest.approx(returns.mean() * 4 / count, rel=1e-12)
    assert stats.obs_count == stats.ret_count == count
    assert (stats.norm_obs, stats.norm_reward, stats.gamma) == (True, False, 0.5)
    assert (stats.clip_obs, stats.clip_reward, stats.epsilon) == (10.0, 10.0, 1e-8)
    np.testing.assert_array_equal(stats.normalize_reward(rewards), rewards)  # norm_reward off: unchanged


def test_dagger_aggregates_expert_labelled_rollouts(linear_dataset):
    result = behaviour_cloning(linear_dataset, epochs=2, dagger_rounds=2, dagger_episodes=3, seed=1)
    samples = sorted({(h["round"], h["samples"]) for h in result.history})
    # 2000 dataset steps, then 3 episodes of 100 steps per round
    assert samples == [(0, 2000.0), (1, 2300.0), (2, 2600.0)]
    short = behaviour_cloning(linear_dataset, epochs=2, dagger_rounds=2, dagger_episodes=1, dagger_epochs=1)
    assert [h["round"] for h in short.history] == [0, 0, 1, 2]  # each refit: dagger_epochs epochs


def test_bad_arguments(linear_dataset):
    with pytest.raises(ValueError, match="epochs"):
        behaviour_cloning(linear_dataset, epochs=0)
    with pytest.raises(ValueError, match="dagger_beta"):
        behaviour_cloning(linear_dataset, dagger_beta=1.5)


# ---------------------------------------------------------------------- warm start
@pytest.fixture(scope="module")
def warm_model(linear_bc, linear_dataset):
    from fts_gym.training.warm_start import warm_start_ppo

    return warm_start_ppo(
        LINEAR,
        linear_bc,
        linear_dataset,
        seed=0,
        bc_coef=2.0,
        bc_decay=0.5,
        value_epochs=5,
        hyperparams=SMALL,
    )


def test_warm_start_copies_the_actor_and_sets_a_small_std(warm_model, linear_bc, linear_dataset):
    obs = load_transitions(linear_dataset).observations[::7]
    assert np.array_equal(
        warm_model.predict(obs, deterministic=True)[0], linear_bc.model.predict(obs, deterministic=True)[0]
    )
    assert np.allclose(warm_model.policy.log_std.detach().numpy(), math.log(0.1))
    assert warm_model.value_prefit_loss < 0.05  # returns of LinearSystem's expert are O(1)


def test_regularizer_decays_per_schedule(warm_model, tmp_path):
    rollout = warm_model.n_steps * warm_model.n_envs
    warm_model.learn(3 * rollout)
    assert warm_model.bc_coef_history == [2.0, 1.0, 0.5]
    assert warm_model.current_bc_coef() == 0.25
    # SB3's save/load (what fts-gym train checkpoints): a plain PPO.load gives the same policy
    from stable_baselines3 import PPO

    warm_model.save(tmp_path / "warm.zip")
    obs = np.random.default_rng(1).normal(size=(8, 2))
    loaded = PPO.load(tmp_path / "warm.zip", device="cpu")
    assert np.array_equal(
        loaded.predict(obs, deterministic=True)[0], warm_model.predict(obs, deterministic=True)[0]
    )
    warm_model.bc_coef_history.extend([0.0] * 8)  # 2 * 0.5**11 < bc_coef_min = 1e-3: dropped
    assert warm_model.current_bc_coef() == 0.0


def test_regularizer_keeps_the_policy_near_the_teacher(linear_bc, linear_dataset):
    """Same seed and rollouts budget: a strong BC term leaves the actions closer to the BC policy's."""
    from fts_gym.training.warm_start import warm_start_ppo

    obs = load_transitions(linear_dataset).observations[::5]
    teacher = linear_bc.model.predict(obs, deterministic=True)[0]
    drift = {}
    for coef in (0.0, 10.0):
        model = warm_start_ppo(
            LINEAR,
            linear_bc,
            linear_dataset,
            seed=3,
            bc_coef=coef,
            bc_decay=1.0,
            value_epochs=2,
            hyperparams=SMALL,
        )
        model.learn(4 * model.n_steps * model.n_envs)
        drift[coef] = float(np.abs(model.predict(obs, deterministic=True)[0] - teacher).mean())
    assert drift[10.0] < drift[0.0], drift


def test_bc_reads_a_dataset_directory_given_relative_to_the_cwd(tmp_path, monkeypatch):
    collect_expert_dataset(LINEAR, 1, root=tmp_path / "datasets")
    monkeypatch.chdir(tmp_path)
    result = behaviour_cloning("datasets/fts_gym/LinearSystem/expert-v0", epochs=1)
    assert result.env_id == LINEAR and result.history[0]["samples"] == 100.0


def test_warm_start_defaults_are_those_of_train_init():
    """One set of defaults: warm_start_ppo, PPOFromBC and fts-gym train --init (WarmStartSettings)."""
    import inspect

    from fts_gym.training.teacher_init import WarmStartSettings
    from fts_gym.training.warm_start import PPOFromBC, warm_start_ppo

    settings = WarmStartSettings()
    assert (settings.bc_coef, settings.bc_decay) == (10.0, 0.97)
    for function, names in (
        (
            warm_start_ppo,
            ("initial_std", "bc_coef", "bc_decay", "bc_coef_min", "value_epochs", "value_rounds"),
        ),
        (PPOFromBC.__init__, ("bc_coef", "bc_decay", "bc_coef_min")),
    ):
        parameters = inspect.signature(function).parameters
        for name in names:
            assert parameters[name].default == getattr(settings, name), (function.__name__, name)


@pytest.mark.parametrize(
    "env_id",
    [
        LINEAR,
        "fts_gym/ObstacleReaching-v0",
        "fts_gym/UnicycleTracking-v0",
        "fts_gym/NIntegrator-v0",
        "fts_gym/ScalarTracking-v0",
    ],
)
def test_bc_on_the_committed_dataset_reaches_90_percent(env_id):
    """The committed dataset (fts_gym/data/datasets), default BC settings: >= 90% of 20 evaluation episodes."""
    from fts_gym.datasets.collection import dataset_id_for
    from fts_gym.datasets.files import COMMITTED_ROOT

    result = behaviour_cloning(COMMITTED_ROOT / dataset_id_for(env_id), seed=1)
    assert result.env_id == env_id and len(result.history) == 100  # the default epochs
    assert np.mean([e.success for e in evaluate_bc(result, 20)]) >= 0.9
