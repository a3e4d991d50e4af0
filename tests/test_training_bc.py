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

from fts_gym.datasets import collect_expert_dataset, load_transitions  # noqa: E402
from fts_gym.training.bc import (  # noqa: E402
    BCResult,
    Normalization,
    behaviour_cloning,
    censored_log_likelihood,
    evaluate_bc,
)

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
        "import sys, fts_gym.training, fts_gym.training.bc, fts_gym.datasets; "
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
        "history.json",
        "model.zip",
        "normalization.json",
    ]
    loaded = BCResult.load(tmp_path / "bc")
    obs = np.random.default_rng(0).normal(size=(16, 2))
    assert np.array_equal(loaded.predictor().predict(obs)[0], linear_bc.predictor().predict(obs)[0])
    assert loaded.history == json.loads((tmp_path / "bc" / "history.json").read_text())
    with pytest.raises(ValueError, match="no BC result"):
        BCResult.load(tmp_path)


def test_normalization_statistics_and_round_trip(tmp_path, monkeypatch):
    """ObstacleReaching normalizes: the statistics are those of the dataset, saved as JSON."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = collect_expert_dataset("fts_gym/ObstacleReaching-v0", 2, seed=0)
    result = behaviour_cloning(dataset, epochs=1)
    data = load_transitions(dataset)
    norm = result.normalization
    assert norm is not None and norm.norm_obs and norm.norm_reward
    assert np.allclose(norm.obs_mean, data.observations.mean(0), rtol=1e-6)
    assert np.allclose(norm.obs_var, data.observations.var(0), rtol=1e-4)
    running = np.concatenate(
        [
            np.cumsum(data.rewards[s:e] * 0.99 ** -np.arange(e - s)) * 0.99 ** np.arange(e - s)
            for s, e in ((0, 300), (300, 600))
        ]
    )
    assert norm.ret_var == pytest.approx(running.var(), rel=1e-4)
    vecnorm = result.vecnormalize()
    obs = data.observations[:5]
    expected = np.clip((obs - np.array(norm.obs_mean)) / np.sqrt(np.array(norm.obs_var) + 1e-8), -10, 10)
    assert np.allclose(vecnorm.normalize_obs(obs), expected, rtol=1e-6)  # VecNormalize returns float32
    result.save(tmp_path / "bc")
    assert BCResult.load(tmp_path / "bc").normalization == norm
    assert isinstance(norm, Normalization)


def test_dagger_aggregates_expert_labelled_rollouts(linear_dataset):
    result = behaviour_cloning(linear_dataset, epochs=2, dagger_rounds=2, dagger_episodes=3, seed=1)
    samples = sorted({(h["round"], h["samples"]) for h in result.history})
    # 2000 dataset steps, then 3 episodes of 100 steps per round
    assert samples == [(0, 2000.0), (1, 2300.0), (2, 2600.0)]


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
