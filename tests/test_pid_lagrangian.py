"""PPO-PID-Lagrangian: the PID multiplier's update rule, its saved state, and a tiny training run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from fts_gym.training.lagrangian import LagrangeMultiplier
from fts_gym.training.pid_lagrangian import PIDLagrangeMultiplier, PPOPIDLagrangian
from fts_gym.training.predictor import load_predictor
from fts_gym.training.train import train

OBSTACLE = "fts_gym/ObstacleReaching-v0"
TINY_PPO = dict(n_envs=2, n_steps=32, batch_size=32, n_epochs=1, policy_kwargs="dict(net_arch=[16])")
COSTS = [4.0, 2.0, 0.0, 0.0, 3.0, 0.0]


def test_pid_update_on_a_fixed_cost_sequence() -> None:
    """Raw error (no EMA), delay 2, budget 1: the values worked out by hand."""
    pid = PIDLagrangeMultiplier(budget=1.0, kp=0.5, ki=0.1, kd=2.0, d_delay=2)
    # e = c - 1: 3, 1, -1, -1, 2, -1. I = max(0, I + 0.1 e): 0.3, 0.4, 0.3, 0.2, 0.4, 0.3.
    # C = c; the derivative compares C with C two updates earlier (0 before): 4-0, 2-0, 0-4, 0-2, 3-0, 0-0.
    expected = [
        0.5 * 3 + 0.3 + 2.0 * 4,
        0.5 * 1 + 0.4 + 2.0 * 2,
        max(0.0, 0.5 * -1 + 0.3),
        max(0.0, 0.5 * -1 + 0.2),
        0.5 * 2 + 0.4 + 2.0 * 3,
        max(0.0, 0.5 * -1 + 0.3),
    ]
    got = [pid.update(c) for c in COSTS]
    assert got == pytest.approx(expected)
    assert pid.integral == pytest.approx(0.3)


def test_pid_smoothing_and_upper_clamp() -> None:
    """EMA of the error and of the cost; the integral and the output clamped at ``upper``."""
    pid = PIDLagrangeMultiplier(
        kp=1.0, ki=1.0, kd=1.0, d_delay=1, p_ema_alpha=0.5, d_ema_alpha=0.5, upper=5.0
    )
    # c = 4: I = 4, P = 2, C = 2, D = 2 - 0 -> 8, clamped to 5.
    assert pid.update(4.0) == 5.0
    # c = 4: I = min(8, 5) = 5, P = 3, C = 3, D = 3 - 2 = 1 -> 9, clamped to 5.
    assert pid.update(4.0) == 5.0 and pid.integral == 5.0
    # c = 0: I = 5, P = 1.5, C = 1.5, D = max(0, 1.5 - 3) = 0 -> 6.5, clamped to 5.
    assert pid.update(0.0) == 5.0
    assert (pid.delta_p, pid.cost_d) == (pytest.approx(1.5), pytest.approx(1.5))


def test_pid_without_p_and_d_is_the_plain_multiplier() -> None:
    pid = PIDLagrangeMultiplier(budget=0.5, kp=0.0, ki=0.2, kd=0.0, init=0.1, upper=0.9)
    plain = LagrangeMultiplier(budget=0.5, lr=0.2, init=0.1, upper=0.9)
    assert [pid.update(c) for c in COSTS] == pytest.approx([plain.update(c) for c in COSTS])


def test_pid_state_restores_the_controller_exactly() -> None:
    pid = PIDLagrangeMultiplier(kp=0.7, ki=0.05, kd=0.3, d_delay=3, p_ema_alpha=0.9, d_ema_alpha=0.8)
    for c in COSTS[:4]:
        pid.update(c)
    twin = PIDLagrangeMultiplier(kp=0.7, ki=0.05, kd=0.3, d_delay=3, p_ema_alpha=0.9, d_ema_alpha=0.8)
    twin.restore(pid.state())
    assert [twin.update(c) for c in COSTS] == [pid.update(c) for c in COSTS]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(kp=-1.0), "kp must be finite and >= 0"),
        (dict(d_delay=0), "d_delay must be an integer >= 1"),
        (dict(p_ema_alpha=1.0), r"p_ema_alpha must be in \[0, 1\)"),
    ],
)
def test_pid_rejects_bad_settings(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PIDLagrangeMultiplier(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        PIDLagrangeMultiplier().update(float("nan"))


def test_ppo_pid_lagrangian_trains_and_reloads_its_controller(tmp_path: Path) -> None:
    """A tiny run of the registered algo: the loaded model has the PID multiplier in its last recorded state."""
    run = train(
        OBSTACLE,
        algo="ppo_pid_lagrangian",
        timesteps=128,
        out=tmp_path,
        vector=True,
        hyperparams=dict(TINY_PPO, pid_kp=2.0, pid_d_delay=3),
    )
    model = load_predictor(run.run_dir).model
    assert type(model) is PPOPIDLagrangian
    assert isinstance(model.multiplier, PIDLagrangeMultiplier)
    assert (model.multiplier.kp, model.multiplier.d_delay) == (2.0, 3)
    history = model.multiplier_history
    assert len(history) == 2  # 128 steps of 2 envs x 32 steps
    state = model.multiplier.state()
    assert {k: v for k, v in history[-1].items() if k in state} == state
    assert all(np.isfinite(h["multiplier"]) and h["multiplier"] >= 0 for h in history)


def test_ppo_pid_lagrangian_refuses_the_plain_step_size() -> None:
    with pytest.raises(TypeError, match="lagrangian_lr does not apply"):
        PPOPIDLagrangian("MlpPolicy", OBSTACLE, lagrangian_lr=0.1)


def _curve(rows: dict[int, tuple[float, float]]) -> list[dict[str, float]]:
    return [{"num_timesteps": k, "success_rate": s, "violation_rate": v} for k, (s, v) in rows.items()]


def test_safe_selection_takes_the_best_checkpoint_without_violations() -> None:
    from fts_gym.training.checkpoint_eval import select_checkpoint

    curve = _curve({10: (0.0, 0.0), 20: (1.0, 0.0), 30: (1.0, 0.05), 40: (0.9, 0.0), 50: (1.0, 0.5)})
    assert select_checkpoint(curve) == 50  # by success alone: the latest of the best
    assert select_checkpoint(curve, "safe") == 20
    # Every checkpoint violates: the fewest violations, then the best success.
    assert select_checkpoint(_curve({10: (1.0, 0.1), 20: (0.5, 0.05), 30: (1.0, 0.05)}), "safe") == 30
    # A curve without violation rates (older runs) is picked by success.
    assert select_checkpoint([{"num_timesteps": 10, "success_rate": 1.0}], "safe") == 10


def test_the_learner_default_selection_is_cost_aware_only_for_the_pid_learner(tmp_path: Path) -> None:
    import json

    from fts_gym.training.checkpoint_eval import learner_selection

    for algo, expected in (
        ("ppo_pid_lagrangian", "safe"),
        ("ppo_lagrangian", "validation"),
        ("ppo", "validation"),
    ):
        run = tmp_path / algo
        run.mkdir()
        (run / "config.json").write_text(json.dumps({"algo": algo, "hyperparams": {}}))
        assert learner_selection(run) == expected
        assert learner_selection(run, "final") == "final"


def test_only_the_cost_aware_learner_validates_on_more_episodes() -> None:
    from fts_gym.training.algorithms import ALGORITHMS
    from fts_gym.training.checkpoint_eval import CURVE_EPISODES

    for name, entry in ALGORITHMS.items():
        cost_aware = name == "ppo_pid_lagrangian"
        assert entry.checkpoint_selection == ("safe" if cost_aware else "validation")
        assert entry.validation_episodes == (100 if cost_aware else CURVE_EPISODES)
