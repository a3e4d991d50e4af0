"""PPO-Lagrangian: the multiplier update, cost GAE equal to SB3's, the combined advantage, a tiny training run."""

from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from gymnasium import spaces  # noqa: E402
from stable_baselines3.common.buffers import RolloutBuffer  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.logger import configure  # noqa: E402

import fts_gym  # noqa: E402,F401
from fts_gym.training.lagrangian import (  # noqa: E402
    LagrangeMultiplier,
    PPOLagrangian,
    combine_advantages,
    gae_advantages,
)


# ---------------------------------------------------------------------- the multiplier
def test_multiplier_rises_above_budget_and_falls_to_zero_below():
    lam = LagrangeMultiplier(budget=1.0, lr=0.1)
    assert lam.value == 0.0
    rising = [lam.update(5.0) for _ in range(3)]  # cost 5 > budget 1: +0.4 per update
    np.testing.assert_allclose(rising, [0.4, 0.8, 1.2], rtol=1e-12)
    falling = [lam.update(0.0) for _ in range(15)]  # cost 0 < budget 1: -0.1 per update, clamped at 0
    assert all(b < a for a, b in zip([1.2, *falling], falling[:12]))
    np.testing.assert_allclose(falling[:3], [1.1, 1.0, 0.9], rtol=1e-12)
    assert falling[11] == pytest.approx(0.0, abs=1e-12) and falling[12:] == [0.0, 0.0, 0.0]
    assert lam.update(1.0) == 0.0  # at the budget: unchanged


def test_multiplier_with_zero_budget_only_grows_and_upper_clamps():
    lam = LagrangeMultiplier(budget=0.0, lr=0.5, init=0.25, upper=1.0)
    assert lam.update(0.0) == 0.25  # a cost-free rollout keeps it
    assert lam.update(1.0) == 0.75
    assert lam.update(3.0) == 1.0  # clamped at upper


def test_adam_multiplier_is_torch_adam_on_the_lagrange_loss():
    """optimizer="adam": torch.optim.Adam on -lambda (J_c - d), clamped at 0 after each step (as OmniSafe)."""
    import torch as th

    costs = [5.0, 3.0, 0.0, 0.0, 0.2, 2.5] + [0.0] * 40  # up, down, up, then down to the clamp
    lam = LagrangeMultiplier(budget=1.0, lr=0.1, init=0.05, optimizer="adam")
    param = th.nn.Parameter(th.tensor(0.05, dtype=th.float64))
    opt = th.optim.Adam([param], lr=0.1)
    for cost in costs:
        opt.zero_grad()
        (-param * (cost - 1.0)).backward()
        opt.step()
        param.data.clamp_(0.0)
        assert lam.update(cost) == pytest.approx(param.item(), rel=1e-12, abs=1e-15)
    assert lam.value == 0.0


def test_adam_multiplier_rises_above_budget_and_falls_below():
    lam = LagrangeMultiplier(budget=1.0, lr=0.1, optimizer="adam")
    rising = [lam.update(3.0) for _ in range(5)]  # lr per step while the cost stays above the budget
    np.testing.assert_allclose(np.diff([0.0, *rising]), 0.1, rtol=1e-6)
    big = np.diff([rising[-1], *[lam.update(50.0) for _ in range(3)]])
    assert np.all((big > 0) & (big <= 0.1 + 1e-12))  # at most lr per step, whatever the violation's size
    falling = [lam.update(0.0) for _ in range(150)]  # below the budget: momentum, then down to 0
    peak = int(np.argmax(falling))
    assert peak < 40 and all(b < a for a, b in zip(falling[peak:], falling[peak + 1 :]) if a > 0)
    assert falling[-1] == 0.0


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"budget": -1.0}, ValueError),
        ({"lr": float("nan")}, ValueError),
        ({"init": -0.1}, ValueError),
        ({"upper": True}, TypeError),
        ({"budget": "0"}, TypeError),
        ({"optimizer": "rmsprop"}, ValueError),
    ],
)
def test_multiplier_rejects_bad_arguments(kwargs, error):
    with pytest.raises(error, match=str(next(iter(kwargs)))):
        LagrangeMultiplier(**kwargs)


def test_multiplier_rejects_non_finite_cost():
    with pytest.raises(ValueError, match="inf"):
        LagrangeMultiplier().update(float("inf"))


# ---------------------------------------------------------------------- GAE is SB3's
def test_cost_gae_is_bitwise_sb3_rollout_buffer():
    """gae_advantages on fixed data equals SB3's RolloutBuffer.compute_returns_and_advantage bit for bit."""
    import torch as th

    rng = np.random.default_rng(0)
    n_steps, n_envs = 37, 3
    obs_space = spaces.Box(-1, 1, (2,), np.float64)
    act_space = spaces.Box(-1, 1, (1,), np.float32)
    buffer = RolloutBuffer(n_steps, obs_space, act_space, gamma=0.97, gae_lambda=0.9, n_envs=n_envs)
    costs = (rng.random((n_steps, n_envs)) < 0.3).astype(np.float32) + rng.normal(0, 0.1, (n_steps, n_envs))
    values = rng.normal(size=(n_steps, n_envs)).astype(np.float32)
    starts = rng.random((n_steps, n_envs)) < 0.1
    starts[0] = True
    for t in range(n_steps):
        buffer.add(
            np.zeros((n_envs, 2)),
            np.zeros((n_envs, 1)),
            costs[t],
            starts[t],
            th.as_tensor(values[t]),
            th.zeros(n_envs),
        )
    last_values = rng.normal(size=n_envs).astype(np.float32)
    last_dones = np.array([True, False, True])
    buffer.compute_returns_and_advantage(th.as_tensor(last_values), last_dones)
    adv, ret = gae_advantages(costs, values, starts, last_values, last_dones, 0.97, 0.9)
    assert adv.dtype == buffer.advantages.dtype == np.float32
    assert adv.tobytes() == buffer.advantages.tobytes()
    assert ret.tobytes() == buffer.returns.tobytes()


def test_gae_by_hand_on_one_episode():
    """Three steps, one env, gamma = 0.5, lambda = 1: the advantages are discounted costs minus values."""
    adv, ret = gae_advantages(
        np.array([[1.0], [0.0], [2.0]]),
        np.zeros((3, 1)),
        np.array([[1], [0], [0]]),
        np.zeros(1),
        np.array([True]),
        0.5,
        1.0,
    )
    np.testing.assert_array_equal(adv[:, 0], [1.0 + 0.25 * 2.0, 0.5 * 2.0, 2.0])
    np.testing.assert_array_equal(ret, adv)


# ---------------------------------------------------------------------- the combined advantage
def test_combined_advantage_formula():
    adv_r = np.array([1.0, -2.0, 4.0], dtype=np.float32)
    adv_c = np.array([0.0, 3.0, 1.0], dtype=np.float32)
    np.testing.assert_allclose(
        combine_advantages(adv_r, adv_c, 2.0, normalize=False), (adv_r - 2 * adv_c) / 3
    )
    np.testing.assert_array_equal(combine_advantages(adv_r, adv_c, 0.0, normalize=False), adv_r)
    normed = combine_advantages(adv_r, adv_c, 0.5, normalize=True)
    zr = (adv_r - adv_r.mean()) / (adv_r.std() + 1e-8)
    np.testing.assert_allclose(normed, (zr - 0.5 * (adv_c - adv_c.mean())) / 1.5, rtol=1e-6)
    with pytest.raises(ValueError, match=r"\(3,\).*\(2,\)"):
        combine_advantages(adv_r, adv_c[:2], 1.0)


# ---------------------------------------------------------------------- training end to end
def _near_obstacle_env(n_envs: int = 2, seed: int = 0):
    """Short episodes starting next to the obstacle: an untrained policy enters d_c often."""
    return make_vec_env(
        "fts_gym/ObstacleReaching-v0",
        n_envs=n_envs,
        seed=seed,
        env_kwargs={
            "start_center": [4.0, 3.6],
            "start_radius": 1.0,
            "ray_clearance": 0.0,
            "max_episode_steps": 40,
        },
    )


def _model(tmp_path, **kwargs):
    model = PPOLagrangian(
        "MlpPolicy",
        _near_obstacle_env(),
        n_steps=128,
        batch_size=64,
        n_epochs=2,
        seed=0,
        device="cpu",
        lagrangian_lr=0.05,
        **kwargs,
    )
    model.set_logger(configure(str(tmp_path), ["csv"]))
    return model


def test_tiny_training_run_updates_and_logs_the_multiplier(tmp_path):
    model = _model(tmp_path, cost_budget=0.0)
    critic_before = [p.detach().clone() for p in model.cost_critic.parameters()]
    model.learn(total_timesteps=2048)
    history = model.multiplier_history
    assert len(history) == 2048 // (128 * 2)
    # Every logged value follows the update rule from the previous one and the rollout's episode cost.
    lam = 0.0
    for entry in history:
        if not np.isnan(entry["episode_cost"]):
            lam = max(0.0, lam + 0.05 * (entry["episode_cost"] - 0.0))
        assert entry["multiplier"] == pytest.approx(lam, rel=1e-12, abs=1e-15)
    costs = [e["episode_cost"] for e in history if not np.isnan(e["episode_cost"])]
    assert costs and max(costs) > 0  # the untrained policy violates, so the multiplier rose
    assert model.multiplier.value > 0 and model.multiplier.value == history[-1]["multiplier"]
    assert any((a != b.detach()).any() for a, b in zip(critic_before, model.cost_critic.parameters()))
    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    logged = [float(r["train/lagrange_multiplier"]) for r in rows if r.get("train/lagrange_multiplier")]
    assert logged and logged[-1] == pytest.approx(
        history[-2]["multiplier"], rel=1e-6
    )  # dumped before the last train
    assert any(r.get("train/cost_value_loss") for r in rows)


def test_multiplier_falls_when_the_budget_is_generous(tmp_path):
    """Budget far above any episode cost (40-step episodes): the multiplier falls from its start to 0."""
    model = _model(tmp_path, cost_budget=100.0, lagrangian_init=3.0)
    model.learn(total_timesteps=1024)
    values = [3.0] + [e["multiplier"] for e in model.multiplier_history]
    assert all(b <= a for a, b in zip(values, values[1:]))
    assert values[-1] == 0.0


@pytest.mark.parametrize("cost_gae_lambda", [None, 1.0, 0.5])
def test_combined_advantage_is_what_ppo_trains_on(tmp_path, cost_gae_lambda):
    """After a rollout, the buffer's advantages are combine_advantages(SB3's A_r, cost GAE, lambda).

    The cost GAE runs with ``cost_gae_lambda`` (PPO's ``gae_lambda`` when None).
    """
    model = _model(tmp_path, lagrangian_init=0.7, cost_gae_lambda=cost_gae_lambda)
    _, callback = model._setup_learn(128 * 2, None)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    adv_r = model.rollout_buffer.advantages.copy()
    model._prepare_cost_update()
    assert not np.array_equal(model.rollout_buffer.advantages, adv_r)
    obs = model.rollout_buffer.observations
    cost_values = model._cost_values(obs.reshape(-1, obs.shape[-1])).reshape(model.n_steps, model.n_envs)

    def cost_advantages(lambda_c: float) -> np.ndarray:
        adv_c, _ = gae_advantages(
            model._step_costs,
            cost_values,
            model.rollout_buffer.episode_starts,
            model._cost_values(model._last_obs),
            model._last_episode_starts,
            model.gamma,
            lambda_c,
        )
        return adv_c

    lam = model.multiplier.value
    expected = cost_advantages(model.gae_lambda if cost_gae_lambda is None else cost_gae_lambda)
    np.testing.assert_array_equal(model.rollout_buffer.advantages, combine_advantages(adv_r, expected, lam))
    if cost_gae_lambda is not None:  # and it is not the gae_lambda (0.95) one
        other = cost_advantages(model.gae_lambda)
        assert not np.array_equal(combine_advantages(adv_r, other, lam), model.rollout_buffer.advantages)


def test_cost_gae_lambda_one_is_the_discounted_cost_to_go_minus_the_baseline():
    """lambda_c = 1: A_c[t] = sum_k gamma^k c[t+k] (to the episode's end) - V_c(s_t), whatever V_c is."""
    rng = np.random.default_rng(1)
    costs = (rng.random((6, 1)) < 0.5).astype(np.float32)
    values = rng.normal(size=(6, 1)).astype(np.float32)
    starts = np.array([[1], [0], [0], [1], [0], [0]])
    adv, _ = gae_advantages(costs, values, starts, np.zeros(1), np.array([True]), 0.9, 1.0)
    to_go = np.zeros(6)
    for t in range(6):
        end = 3 if t < 3 else 6
        to_go[t] = sum(0.9 ** (k - t) * costs[k, 0] for k in range(t, end))
    np.testing.assert_allclose(adv[:, 0], to_go - values[:, 0], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("bad", [1.5, -0.1])
def test_cost_gae_lambda_outside_unit_interval_is_rejected(bad):
    env = gym.make("fts_gym/ObstacleReaching-v0")
    with pytest.raises(ValueError, match="cost_gae_lambda"):
        PPOLagrangian("MlpPolicy", env, cost_gae_lambda=bad)


def test_step_costs_are_the_env_costs(tmp_path):
    """The recorded per-step costs are the envs' info['cost'] (plus the truncation bootstrap)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Record(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.costs: list[list[float]] = []
            self.truncated: list[list[bool]] = []

        def _on_step(self) -> bool:
            infos = self.locals["infos"]
            self.costs.append([i["cost"] for i in infos])
            self.truncated.append([bool(i.get("TimeLimit.truncated", False)) for i in infos])
            return True

    model = _model(tmp_path)
    record = Record()
    _, callback = model._setup_learn(256, record)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    costs, truncated = np.array(record.costs), np.array(record.truncated)
    assert costs.sum() > 0
    np.testing.assert_array_equal(model._step_costs[~truncated], costs[~truncated].astype(np.float32))
    assert truncated.any() and np.all(model._step_costs[truncated] != costs[truncated])


def test_save_and_load_keep_the_multiplier_and_the_cost_critic(tmp_path):
    model = _model(tmp_path)
    model.learn(total_timesteps=512)
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = PPOLagrangian.load(path, env=_near_obstacle_env(), device="cpu")
    assert loaded.multiplier.value == model.multiplier.value
    assert loaded.multiplier_history == model.multiplier_history
    for a, b in zip(model.cost_critic.parameters(), loaded.cost_critic.parameters()):
        assert (a == b).all()
    loaded.learn(total_timesteps=256, reset_num_timesteps=False)  # and it trains on
    assert len(loaded.multiplier_history) == len(model.multiplier_history) + 1


def test_env_without_cost_is_a_clear_error(tmp_path):
    model = PPOLagrangian(
        "MlpPolicy", make_vec_env("Pendulum-v1", n_envs=1), n_steps=64, batch_size=64, device="cpu"
    )
    with pytest.raises(KeyError, match="'cost'"):
        model.learn(total_timesteps=64)


def test_bad_cost_key_type():
    env = gym.make("fts_gym/ObstacleReaching-v0")
    with pytest.raises(TypeError, match="cost_key"):
        PPOLagrangian("MlpPolicy", env, cost_key=3)


def test_adam_state_round_trips_through_the_history(tmp_path):
    """With Adam, the history's last entry restores the multiplier and its moments (the weights-only load)."""
    from fts_gym.training.safe_load import _multiplier

    model = _model(tmp_path, lagrangian_optimizer="adam")  # lagrangian_lr 0.05
    model.learn(total_timesteps=1024)
    entry = model.multiplier_history[-1]
    assert entry["adam_t"] >= 1 and entry["multiplier"] == model.multiplier.value > 0
    kwargs = {"lagrangian_optimizer": "adam", "lagrangian_lr": 0.05}
    restored = _multiplier({"multiplier_history": model.multiplier_history}, kwargs)
    assert restored.value == model.multiplier.value and restored.adam_state == model.multiplier.adam_state
    assert restored.update(2.0) == model.multiplier.update(2.0)  # and it continues identically
    sgd = _multiplier({"multiplier_history": [{"multiplier": 1.5}]}, {})
    assert sgd.value == 1.5 and sgd.optimizer == "sgd"
