"""Perturbations (fts_gym.systems.perturbations, fts_gym.envs._perturbed): off by default, exact, seeded, vectorized."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import scipy.integrate
from conftest import assert_infos_equal
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import fts_gym
from fts_gym.systems.perturbations import Perturbation

EVERYTHING = {
    "disturbance": "random",
    "magnitude": 0.5,
    "noise": "gaussian",
    "noise_scale": 0.02,
    "mismatch": 0.2,
    "randomize_mismatch": True,
    "delay": 2,
}
CASES = [(env_id, EVERYTHING) for env_id in fts_gym.ENV_IDS] + [
    (
        "fts_gym/ObstacleReaching-v0",
        {
            "disturbance": "sinusoid",
            "magnitude": [1.0, -0.5],
            "frequency": 2.0,
            "channel": "unmatched",
            "noise": "uniform",
            "noise_scale": 0.1,
        },
    ),
    (
        "fts_gym/UnicycleTracking-v0",
        {
            "disturbance": "random",
            "magnitude": [0.2, 0.1, 0.3],
            "channel": "unmatched",
            "noise": "uniform",
            "noise_scale": 0.05,
        },
    ),
    (
        "fts_gym/LinearSystem-v0",
        {"disturbance": "constant", "magnitude": 0.7, "channel": "unmatched", "mismatch": -0.3},
    ),
    (
        "fts_gym/ScalarTracking-v0",
        {
            "disturbance": "sinusoid",
            "magnitude": 2.0,
            "channel": "unmatched",
            "mismatch": 0.5,
            "randomize_mismatch": True,
        },
    ),
]


def _rollout(env, seed: int, steps: int, actions_seed: int = 3):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(actions_seed)
    out = [obs.copy()]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1.5, 1.5, env.action_space.shape))
        out += [obs.copy(), np.array([reward]), info["state"].copy()]
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize("env_id", fts_gym.ENV_IDS)
def test_off_by_default_and_an_all_off_perturbation_runs_the_nominal_code(env_id: str) -> None:
    nominal = gym.make(env_id)
    off = gym.make(env_id, perturbation={"disturbance": "constant", "magnitude": 0.0, "noise": "gaussian"})
    assert nominal.unwrapped._perturbed is None and off.unwrapped._perturbed is None
    assert nominal.unwrapped.perturbation is None and off.unwrapped.perturbation == Perturbation(
        disturbance="constant", noise="gaussian"
    )
    assert "_advance" not in vars(nominal.unwrapped) and "_advance" not in vars(off.unwrapped)
    for a, b in zip(_rollout(nominal, 4, 40), _rollout(off, 4, 40)):
        assert np.array_equal(a, b)
    # The nominal info has no perturbation keys.
    nominal.reset(seed=0)
    info = nominal.step(nominal.action_space.sample())[4]
    assert not {"disturbance", "observation_noise", "mismatch", "applied_input"} & set(info)


def test_constant_matched_disturbance_on_the_single_integrator_is_exactly_x_plus_dt_u_plus_d() -> None:
    d = [0.3, -1.25]
    env = gym.make("fts_gym/ObstacleReaching-v0", perturbation={"disturbance": "constant", "magnitude": d})
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = env.unwrapped.state
        action = rng.uniform(-1, 1, 2)
        info = env.step(action)[4]
        u = info["action_physical"]
        expected = [x[i] + 0.05 * (u[i] + d[i]) for i in range(2)]
        assert info["state"].tolist() == expected  # bitwise
        assert info["disturbance"].tolist() == d


@pytest.mark.parametrize("channel", ["matched", "unmatched"])
@pytest.mark.parametrize("env_id", ["fts_gym/LinearSystem-v0", "fts_gym/NIntegrator-v0"])
def test_linear_plant_with_a_constant_disturbance_matches_solve_ivp(env_id: str, channel: str) -> None:
    extra = {"a": [-0.5] * 4} if env_id == "fts_gym/NIntegrator-v0" else {}
    env = gym.make(
        env_id,
        perturbation={"disturbance": "constant", "magnitude": 0.8, "channel": channel, "mismatch": 0.1},
        **extra,
    )
    base = env.unwrapped
    # The mismatched plant: every parameter (A and B; NIntegrator's a and input gain) times 1 + 0.1.
    if hasattr(base, "A"):
        A, B = 1.1 * np.asarray(base.A), 1.1 * np.asarray(base.B)
    else:
        A, B = fts_gym.systems.canonical_form(1.1 * np.asarray(base.a))
        B = 1.1 * B
    env.reset(seed=2)
    x0 = base.state
    info = env.step(np.full(env.action_space.shape, 0.37))[4]
    u = info["action_physical"]
    d = np.full(x0.size if channel == "unmatched" else u.size, 0.8)
    drift = d if channel == "unmatched" else B @ d
    sol = scipy.integrate.solve_ivp(
        lambda t, x: A @ x + B @ u + drift, (0.0, base.dt), x0, rtol=1e-12, atol=1e-13, method="DOP853"
    )
    assert np.max(np.abs(info["state"] - sol.y[:, -1])) < 1e-8


@pytest.mark.parametrize("channel", ["matched", "unmatched"])
def test_unicycle_with_a_held_disturbance_matches_solve_ivp(channel: str) -> None:
    magnitude = [0.4, -0.7] if channel == "matched" else [0.3, -0.2, 0.5]
    env = gym.make(
        "fts_gym/UnicycleTracking-v0",
        perturbation={
            "disturbance": "constant",
            "magnitude": magnitude,
            "channel": channel,
            "mismatch": -0.2,
        },
    )
    env.reset(seed=5)
    x0 = env.unwrapped.state
    info = env.step(np.array([0.6, -0.9]))[4]
    u, w = 0.8 * info["action_physical"]
    if channel == "matched":
        u, w = 0.8 * (info["action_physical"] + magnitude)
        drift = np.zeros(3)
    else:
        drift = np.array(magnitude)

    def f(t, s):
        return [u * np.cos(s[2]) + drift[0], u * np.sin(s[2]) + drift[1], w + drift[2]]

    sol = scipy.integrate.solve_ivp(f, (0.0, 0.05), x0, rtol=1e-12, atol=1e-13, method="DOP853")
    assert np.max(np.abs(info["state"] - sol.y[:, -1])) < 1e-10


def test_scalar_plant_with_a_constant_unmatched_disturbance_matches_the_closed_form() -> None:
    env = gym.make(
        "fts_gym/ScalarTracking-v0",
        perturbation={"disturbance": "constant", "magnitude": 1.5, "channel": "unmatched", "mismatch": 0.5},
    )
    env.reset(seed=0)
    x0 = float(env.unwrapped.state[0])
    info = env.step(np.array([0.2]))[4]
    a, b, u = 1.5, 1.5, float(info["action_physical"][0])
    sol = scipy.integrate.solve_ivp(lambda t, x: a * x + b * u + 1.5, (0, 0.05), [x0], rtol=1e-12, atol=1e-13)
    assert abs(info["state"][0] - sol.y[0, -1]) < 1e-9


def test_delay_applies_the_input_commanded_whole_periods_earlier() -> None:
    env = gym.make("fts_gym/NIntegrator-v0", perturbation={"delay": 3})
    env.reset(seed=0)
    commanded = []
    for k in range(8):
        info = env.step(np.array([0.1 * (k + 1)]))[4]
        commanded.append(info["action_physical"].copy())
        expected = np.zeros(1) if k < 3 else commanded[k - 3]
        assert np.array_equal(info["applied_input"], expected)
    assert info["state"].shape == (4,)  # the queue is hidden
    # The nominal step of the delayed input: equal to a nominal env driven by the delayed inputs.
    nominal = gym.make("fts_gym/NIntegrator-v0")
    nominal.reset(seed=0)
    for k in range(8):
        state = nominal.step(np.array([0.0 if k < 3 else 0.1 * (k - 2)]))[4]["state"]
    assert np.allclose(state, info["state"], rtol=0, atol=1e-12)


def test_seeded_draws_are_reproducible_and_differ_across_seeds() -> None:
    kwargs = {"perturbation": EVERYTHING}
    a = _rollout(gym.make("fts_gym/LinearSystem-v0", **kwargs), 7, 30)
    b = _rollout(gym.make("fts_gym/LinearSystem-v0", **kwargs), 7, 30)
    c = _rollout(gym.make("fts_gym/LinearSystem-v0", **kwargs), 8, 30)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[-1], c[-1])


# Every case on 3 sub-envs in both autoreset modes; the cheap ones (no matrix exponential per episode)
# also on 130 sub-envs, so that many restart in the same step.
VECTOR_CASES = [
    (env_id, p, 3, mode) for env_id, p in CASES for mode in AutoresetMode if mode.value != "Disabled"
] + [
    (env_id, p, 130, AutoresetMode.NEXT_STEP)
    for env_id, p in CASES
    if "Linear" not in env_id and "NIntegrator" not in env_id
]


@pytest.mark.parametrize(
    "env_id,perturbation,n,mode", VECTOR_CASES, ids=lambda v: v if isinstance(v, str) else None
)
def test_vector_env_draws_and_steps_like_single_envs(
    env_id: str, perturbation: dict, n: int, mode: AutoresetMode
) -> None:
    """Random disturbance, noise, per-episode mismatch, delay: bitwise equal to SyncVectorEnv, through autoresets."""
    steps = 5
    native = gym.make_vec(
        env_id,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        max_episode_steps=steps,
        autoreset_mode=mode,
        perturbation=perturbation,
    )
    sync = SyncVectorEnv(
        [lambda: gym.make(env_id, max_episode_steps=steps, perturbation=perturbation) for _ in range(n)],
        autoreset_mode=mode,
    )
    obs_a, info_a = native.reset(seed=21)
    obs_b, info_b = sync.reset(seed=21)
    assert np.array_equal(obs_a, obs_b)
    assert_infos_equal(info_a, info_b, "reset")
    rng = np.random.default_rng(9)
    for k in range(13):
        actions = rng.uniform(-1.5, 1.5, size=native.action_space.shape)
        out_a, out_b = native.step(actions), sync.step(actions)
        for x, y, name in zip(out_a[:4], out_b[:4], ("obs", "reward", "terminated", "truncated")):
            assert x.dtype == y.dtype and np.array_equal(x, y), (k, name, x, y)
        assert_infos_equal(out_a[4], out_b[4], f"step {k}")


def test_the_expert_keeps_the_nominal_model() -> None:
    mismatched = gym.make("fts_gym/LinearSystem-v0", perturbation={"mismatch": 0.5})
    nominal = gym.make("fts_gym/LinearSystem-v0")
    assert np.array_equal(mismatched.unwrapped.A, nominal.unwrapped.A)
    obs = np.array([0.3, -1.2])
    assert np.array_equal(
        fts_gym.make_expert(mismatched).physical_action(obs),
        fts_gym.make_expert(nominal).physical_action(obs),
    )
    # ... while the plant is the mismatched one.
    mismatched.reset(seed=0, options={"initial_state": [1.0, 0.0]})
    nominal.reset(seed=0, options={"initial_state": [1.0, 0.0]})
    zero = np.zeros(2)
    assert not np.array_equal(mismatched.step(zero)[4]["state"], nominal.step(zero)[4]["state"])


@pytest.mark.parametrize(
    "value,match",
    [
        ({"disturbance": "gust"}, "disturbance must be one of .*'gust'"),
        ({"channel": "sideways"}, "channel must be one of .*'sideways'"),
        ({"noise": "gaussian", "noise_scale": -0.1}, "noise_scale .*-0.1"),
        ({"mismatch": 1.5}, r"mismatch .*1\.5"),
        ({"mismatch": -0.2, "randomize_mismatch": True}, r"bound >= 0.*-0\.2"),
        ({"randomize_mismatch": 1}, "randomize_mismatch must be True or False, got 1"),
        ({"delay": True}, "delay must be an integer >= 0, got True"),
        ({"delay": -1}, "delay must be an integer >= 0, got -1"),
        ({"disturbance": "random", "magnitude": -1.0}, r"must be >= 0, got -1\.0"),
        ({"magnitude": "big"}, "magnitude must be .*'big'"),
        ({"frequency": float("nan")}, "frequency must be finite"),
        ({"gust": 1}, r"unknown perturbation field\(s\) \['gust'\]"),
        ("{not json", "must be a JSON object, got '{not json'"),
        ([1, 2], r"must be a Perturbation, a dict .* got \[1, 2\]"),
        ({"disturbance": "constant", "magnitude": [1.0, 2.0, 3.0]}, r"have 2 entries .*\[1\.0, 2\.0, 3\.0\]"),
    ],
)
def test_invalid_perturbations_are_refused_quoting_the_value(value, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make("fts_gym/ObstacleReaching-v0", perturbation=value)
    with pytest.raises(ValueError, match=match):
        gym.make_vec(
            "fts_gym/ObstacleReaching-v0",
            num_envs=2,
            vectorization_mode="vector_entry_point",
            perturbation=value,
        )


def test_perturbation_parses_json_and_round_trips() -> None:
    p = Perturbation.parse("x", '{"disturbance": "sinusoid", "magnitude": [1, 2], "frequency": 3}')
    assert p == Perturbation(disturbance="sinusoid", magnitude=(1.0, 2.0), frequency=3.0)
    assert Perturbation(**p.to_dict()) == p
    env = gym.make("fts_gym/ObstacleReaching-v0", perturbation=p)
    assert env.unwrapped.perturbation is p


def test_the_perturbation_is_fixed_at_construction_and_reads_on_the_vector_env() -> None:
    env = gym.make("fts_gym/LinearSystem-v0", perturbation={"delay": 1}).unwrapped
    with pytest.raises(AttributeError, match="fixed at construction"):
        env.perturbation = None
    venv = gym.make_vec(
        "fts_gym/LinearSystem-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        perturbation='{"noise": "uniform", "noise_scale": 0.1}',
    )
    assert venv.perturbation == Perturbation(noise="uniform", noise_scale=0.1)
