"""ScalarTracking-v0 and its expert (Lemma Sclr FT, eq. scrl u) beyond the contract tests run on every env.

The shared env, vector-env and expert tests (tests/test_envs.py, test_vector.py, test_controllers.py,
test_closed_loop.py) parametrize over fts_gym.ENV_IDS and cover this env too; here: the closed-form
ZOH step, the continuous-time closed loop against the lemma's exact settling time, the sampled-data
residual the expert's docstring quotes, and the expert's argument validation (the env's is in
tests/test_validation.py with the other envs').
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fts_gym
from fts_gym.analysis import settling_time_function
from fts_gym.controllers import GainError, ScalarTrackingExpert
from fts_gym.systems import zoh_discretize
from fts_gym.systems.scalar import ScalarZOH

ENV_ID = "fts_gym/ScalarTracking-v0"


@pytest.mark.parametrize("a", [1.0, -3.0, 0.0, 1e-9, 25.0])
@pytest.mark.parametrize("dt", [0.01, 0.05, 0.2])
def test_closed_form_step_equals_the_matrix_exponential(a: float, dt: float) -> None:
    zoh = ScalarZOH(a, -0.7, dt)
    Ad, Bd = zoh_discretize(np.array([[a]]), np.array([[-0.7]]), dt)
    assert zoh.ad == pytest.approx(Ad[0, 0], rel=1e-14)
    assert zoh.bd == pytest.approx(Bd[0, 0], rel=1e-13)
    x, u = np.array([0.3, -2.0]), np.array([1.5, 0.25])
    np.testing.assert_array_equal(zoh.step(x, u), [zoh.step(float(v), float(w)) for v, w in zip(x, u)])


def _obs(env: gym.Env, x: float, t: float) -> np.ndarray:
    x_d, x_d_dot = env.unwrapped.reference(t)
    return np.array([x - x_d, x_d, x_d_dot])


@pytest.mark.parametrize(
    "kwargs, x0, gains",
    [
        ({}, 1.7, {}),
        (
            {"a": -2.0, "b": 0.5, "amplitude": 2.0, "frequency": 3.0, "offset": 0.5},
            -1.0,
            {"k": 1.5, "alpha": 0.3},
        ),
        ({"a": 0.5, "b": -2.0, "frequency": 0.0, "offset": 1.0}, 3.0, {"k": 0.8, "alpha": 0.8}),
    ],
)
def test_continuous_closed_loop_error_follows_the_lemma_and_settles_at_the_bound(
    kwargs: dict, x0: float, gains: dict
) -> None:
    """x' = a x + b u(x, t) with the unclipped eq. scrl u: e' = -k sig(e)^alpha exactly, so
    e(t) = sign(e0) (|e0|^(1-alpha) - k (1-alpha) t)^(1/(1-alpha)) and e reaches 0 at the bound."""
    env = gym.make(ENV_ID, **kwargs)
    expert = fts_gym.make_expert(env, **gains)
    k, alpha = expert.k, expert.alpha
    e0 = float(_obs(env, x0, 0.0)[0])
    T = expert.settling_time_bound(_obs(env, x0, 0.0))
    assert T == pytest.approx(abs(e0) ** (1 - alpha) / (k * (1 - alpha)), rel=1e-14)
    # the same number from Haimo's integral of the error field (fts_gym.analysis), independently
    field = lambda e: -k * np.sign(e) * np.abs(e) ** alpha  # noqa: E731
    assert settling_time_function(field, e0).T == pytest.approx(T, rel=1e-10)

    a, b = env.unwrapped.a, env.unwrapped.b

    def rhs(t: float, s: np.ndarray) -> list[float]:
        u = expert.physical_action(_obs(env, float(s[0]), t))[0]
        return [a * s[0] + b * u]

    times = np.linspace(0.0, 0.95 * T, 20)
    sol = solve_ivp(rhs, (0.0, times[-1]), [x0], t_eval=times, method="DOP853", rtol=1e-11, atol=1e-13)
    assert sol.success
    errors = np.array([_obs(env, x, t)[0] for x, t in zip(sol.y[0], times)])
    closed_form = math.copysign(1.0, e0) * (abs(e0) ** (1 - alpha) - k * (1 - alpha) * times) ** (
        1 / (1 - alpha)
    )
    np.testing.assert_allclose(errors, closed_form, rtol=1e-7, atol=1e-10)
    assert abs(errors[-1]) < 0.02 * abs(e0) ** 1  # close to 0 just before T, not before


@pytest.mark.parametrize("dt", [0.05, 0.01])
def test_sampled_residual_is_one_to_two_times_the_held_law_two_cycle(dt: float) -> None:
    """The docstring of fts_gym.controllers.scalar: the largest error over the last 2 s of 10 s episodes
    (50 seeded default starts) is 1-2 times (k dt / 2)^(1/(1-alpha)), and the input never saturates."""
    steps = round(10.0 / dt)
    venv = gym.make_vec(
        ENV_ID, num_envs=50, vectorization_mode="vector_entry_point", dt=dt, max_episode_steps=steps
    )
    expert = fts_gym.make_expert(venv)
    obs, _ = venv.reset(seed=list(range(50)))
    errors, saturated = [], 0
    for _ in range(steps):
        obs, _, _, _, info = venv.step(expert.predict(obs)[0])
        errors.append(info["error_norm"])
        saturated += int(info["saturated"].sum())
    residual = np.max(errors[-round(2.0 / dt) :])
    two_cycle = (expert.k * dt / 2) ** (1 / (1 - expert.alpha))
    assert two_cycle <= residual <= 2.0 * two_cycle, residual / two_cycle
    assert saturated == 0
    venv.close()


def test_expert_arguments_are_validated() -> None:
    with pytest.raises(ValueError, match="b must be nonzero"):
        ScalarTrackingExpert(1.0, 0.0)
    with pytest.raises(ValueError, match="a must be finite"):
        ScalarTrackingExpert(math.inf, 1.0)
    with pytest.raises(ValueError, match="b must be a number"):
        ScalarTrackingExpert(1.0, True)
    with pytest.raises(GainError, match="k must be a finite number > 0"):
        ScalarTrackingExpert(1.0, 1.0, k=0.0)
    with pytest.raises(GainError, match="alpha must lie in"):
        ScalarTrackingExpert(1.0, 1.0, alpha=1.0)
    with pytest.raises(ValueError, match="unknown gain"):
        fts_gym.make_expert(ENV_ID, k_omega=1.0)


def test_expert_implements_eq_scrl_u_and_is_bound_to_the_env() -> None:
    expert = fts_gym.make_expert(ENV_ID, env_kwargs={"a": -0.5, "b": 4.0}, k=3.0, alpha=0.25)
    assert isinstance(expert, ScalarTrackingExpert)
    assert expert.gains() == {"a": -0.5, "b": 4.0, "k": 3.0, "alpha": 0.25}
    e, x_d, x_d_dot = -0.3, 1.2, 0.7
    x = e + x_d
    expected = (0.5 * x - 3.0 * math.copysign(abs(e) ** 0.25, e) + x_d_dot) / 4.0
    assert expert.physical_action([e, x_d, x_d_dot])[0] == pytest.approx(expected, rel=1e-15)
    assert expert.physical_action([0.0, x_d, x_d_dot])[0] == pytest.approx(
        (0.5 * x_d + x_d_dot) / 4.0, rel=1e-15
    )


@pytest.mark.parametrize("name", ["a", "b", "amplitude", "frequency", "offset", "start_spread"])
def test_parameters_are_bounded_like_every_env(name: str) -> None:
    with pytest.raises(ValueError, match=rf"{name} .*at most 1e\+30"):
        gym.make("fts_gym/ScalarTracking-v0", **{name: 1e300})
