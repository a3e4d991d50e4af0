"""The LQR baseline (fts_gym.controllers.lqr): Riccati identities, closed loops in the envs, errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg

import fts_gym
from fts_gym import make_expert
from fts_gym.controllers.base import GainError
from fts_gym.controllers.lqr import LQRExpert, check_lqr_weights, discrete_lqr_gain, dlqr
from fts_gym.controllers.lti import lqr_gain
from fts_gym.evaluation import run_episode
from fts_gym.systems import canonical_form, zoh_discretize


def test_discrete_gain_solves_the_riccati_equation_and_stabilizes() -> None:
    A, B = canonical_form([0.0, 0.0, 0.0])
    Ad, Bd = zoh_discretize(A, B, 0.05)
    Q, R = np.diag([1.0, 2.0, 3.0]), np.array([[0.5]])
    K = discrete_lqr_gain(Ad, Bd, Q, R)
    S = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    # the optimal gain makes the cost-to-go S satisfy the Bellman identity for the closed loop
    Acl = Ad + Bd @ K
    np.testing.assert_allclose(Acl.T @ S @ Acl + Q + K.T @ R @ K, S, rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(np.linalg.eigvals(Acl))) < 1.0


def test_discrete_gain_tends_to_the_continuous_one_as_dt_shrinks() -> None:
    A, B = np.array([[0.0, 1.0], [2.0, -1.0]]), np.array([[1.0, 0.0], [0.5, 1.0]])
    Kc = lqr_gain(A, B)
    errors = [np.abs(discrete_lqr_gain(*zoh_discretize(A, B, dt)) - Kc).max() for dt in (0.1, 0.01, 0.001)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 5e-3


@pytest.mark.parametrize("env_id", ["fts_gym/LinearSystem-v0", "fts_gym/NIntegrator-v0"])
@pytest.mark.parametrize("discrete", [True, False])
def test_closed_loop_settles_and_keeps_decaying(env_id: str, discrete: bool) -> None:
    env = gym.make(env_id)
    expert = make_expert(env, law="exponential", discrete=discrete)
    base = env.unwrapped
    Ad, Bd = base._zoh.Ad, base._zoh.Bd
    target = np.asarray(getattr(base, "target", np.zeros(base.state_dim)))
    closed = Ad + Bd @ expert.K  # the sampled closed loop, exact when the input is not saturated
    for seed in range(3):
        result = run_episode(expert, env, seed=seed, keep_trajectory=True)
        assert result.success
        assert result.final_error < 0.1 * base.goal_tolerance  # the decay goes on inside the tolerance
        e = result.trajectory.state[-11:] - target
        np.testing.assert_allclose(e[1:], e[:-1] @ closed.T, rtol=1e-6, atol=1e-12)
        assert np.all(np.diff(result.trajectory.error[-20:]) < 0.0)  # never settles exactly (exponential)
    env.close()


def test_nonzero_equilibrium_input_holds_the_target() -> None:
    # a_1 != 0: holding x_d = [2, 0, 0] needs u_eq = -a_1 * 2
    env = gym.make("fts_gym/NIntegrator-v0", n=3, a=[-1.5, 0.2, -0.3], target=[2.0, 0.0, 0.0])
    expert = make_expert(env, law="exponential")
    np.testing.assert_allclose(expert.u_eq, [3.0])
    np.testing.assert_allclose(expert.physical_action(np.zeros(3)), [3.0])
    result = run_episode(expert, env, seed=0)
    assert result.success and result.final_error < 0.01 * env.unwrapped.goal_tolerance
    env.close()


def test_predict_is_the_clipped_normalized_feedback() -> None:
    expert = make_expert("fts_gym/LinearSystem-v0", law="exponential")
    obs = np.array([[0.1, -0.2], [30.0, 40.0]])
    action, state = expert.predict(obs)
    assert state is None and action.shape == (2, 2) and action.dtype == np.float32
    np.testing.assert_allclose(action[0], obs[0] @ expert.K.T / 10.0, rtol=1e-6)
    assert np.all(np.abs(action[1]) == 1.0)  # saturated far away
    np.testing.assert_allclose(expert.predict(obs[0])[0], action[0])


def test_lqr_is_not_faster_than_the_physical_limit() -> None:
    from fts_gym.optimal import minimum_time

    env = gym.make("fts_gym/NIntegrator-v0")
    expert = make_expert(env, law="exponential")
    for seed in range(3):
        result = run_episode(expert, env, seed=seed)
        bracket = minimum_time(env, result.initial_state)
        assert bracket.lower <= result.time_to_goal
    env.close()


def test_errors_name_the_problem() -> None:
    with pytest.raises(ValueError, match="env_kwargs"):
        make_expert(gym.make("fts_gym/LinearSystem-v0"), env_kwargs={"n": 2}, law="exponential")
    with pytest.raises(GainError, match="holds target"):
        LQRExpert(np.zeros((2, 2)) + np.eye(2, k=1), [[0.0], [1.0]], 0.05, target=[0.0, 1.0])
    with pytest.raises(ValueError, match="dt"):
        LQRExpert(np.eye(2), np.eye(2), dt=0.0)
    with pytest.raises(ValueError, match="observation"):
        LQRExpert(np.eye(2), np.eye(2), dt=0.1, observation="obs")
    with pytest.raises(ValueError, match="Q"):
        LQRExpert(np.eye(2), np.eye(2), dt=0.1, Q=np.eye(3))
    with pytest.raises(GainError, match="Riccati"):  # uncontrollable unstable mode
        LQRExpert(np.diag([1.0, 2.0]), [[1.0], [0.0]], dt=0.1)


def _dare_residual(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Left minus right side of the discrete Riccati equation, written out (not scipy's solver)."""
    G = R + Bd.T @ S @ Bd
    return Ad.T @ S @ Ad - Ad.T @ S @ Bd @ np.linalg.solve(G, Bd.T @ S @ Ad) + Q - S


@pytest.mark.parametrize("env_id", ["fts_gym/LinearSystem-v0", "fts_gym/NIntegrator-v0"])
@pytest.mark.parametrize("gains", ["paper", "tuned"])
def test_dlqr_of_the_env_designs_solves_the_riccati_equation(env_id: str, gains: str) -> None:
    expert = fts_gym.make_expert(env_id, law="exponential", gains=gains)
    Ad, Bd = zoh_discretize(expert.A, expert.B, expert.dt)
    K, S, E = dlqr(Ad, Bd, expert.Q, expert.R)
    assert all(isinstance(a, np.ndarray) for a in (K, S, E))
    scale = max(1.0, float(np.abs(S).max()))
    np.testing.assert_allclose(_dare_residual(Ad, Bd, expert.Q, expert.R, S), 0.0, atol=1e-9 * scale)
    np.testing.assert_allclose(S, S.T, atol=1e-9 * scale)
    assert np.linalg.eigvalsh(0.5 * (S + S.T))[0] > 0.0  # Q > 0: the cost-to-go is positive definite
    np.testing.assert_array_equal(K, expert.K)  # the expert runs this design
    np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(np.linalg.eigvals(Ad + Bd @ K)))
    assert np.max(np.abs(E)) < 1.0
    # optimality: K minimizes the one-step Bellman right-hand side (its gradient in u vanishes)
    np.testing.assert_allclose((expert.R + Bd.T @ S @ Bd) @ K + Bd.T @ S @ Ad, 0.0, atol=1e-9 * scale)


@pytest.mark.parametrize(
    ("Q", "R", "match"),
    [
        (
            np.array([[1.0, 0.5], [0.0, 1.0]]),
            None,
            r"Q must be symmetric, got \[\[1\.0, 0\.5\], \[0\.0, 1\.0\]\]",
        ),
        (
            np.diag([1.0, -2.0]),
            None,
            r"Q must be positive semidefinite, got \[\[1\.0, 0\.0\], \[0\.0, -2\.0\]\] \(smallest eigenvalue -2\.0\)",
        ),
        (
            None,
            np.zeros((2, 2)),
            r"R must be positive definite, got \[\[0\.0, 0\.0\], \[0\.0, 0\.0\]\] \(smallest eigenvalue 0\.0\)",
        ),
        (
            None,
            np.diag([1.0, -1e-3]),
            r"R must be positive definite, got \[\[1\.0, 0\.0\], \[0\.0, -0\.001\]\]",
        ),
        (
            None,
            [[1.0, 2.0], [2.0, 1.0]],
            r"R must be positive definite, got \[\[1\.0, 2\.0\], \[2\.0, 1\.0\]\]",
        ),
    ],
)
def test_bad_weights_raise_a_gain_error_quoting_the_value(Q, R, match: str) -> None:
    with pytest.raises(GainError, match=match):
        check_lqr_weights("owner", Q, R, 2, 2)
    with pytest.raises(GainError, match=match):
        LQRExpert(np.eye(2), np.eye(2), dt=0.1, Q=Q, R=R)
    with pytest.raises(GainError, match=match):
        fts_gym.make_expert("fts_gym/LinearSystem-v0", law="exponential", Q=Q, R=R)


def test_weights_of_wrong_shape_or_not_finite_raise_a_value_error_naming_them() -> None:
    with pytest.raises(ValueError, match=r"dlqr: Q must be a finite array of shape \(2, 2\), got \[\[nan"):
        dlqr(np.eye(2), np.eye(2), [[float("nan"), 0.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match=r"R must be a finite array of shape \(1, 1\), got \[1.0, 2.0\]"):
        fts_gym.make_expert("fts_gym/NIntegrator-v0", law="exponential", R=[1.0, 2.0])
    # a semidefinite Q is an LQR weight (zero weight on a coordinate) and is accepted
    Q, R = check_lqr_weights("owner", np.diag([1.0, 0.0]), None, 2, 1)
    np.testing.assert_array_equal(R, np.eye(1))
