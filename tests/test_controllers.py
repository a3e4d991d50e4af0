"""The paper's controllers against independent hand computations, and the expert protocol.

The reference formulas here are written per state with :mod:`math` and plain
Python lists, straight from the paper's equations, without using the
implementation's vectorized helpers.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import fts_gym
from fts_gym import make_expert
from fts_gym.controllers import (
    BarrierExpert,
    CanonicalFormExpert,
    GainError,
    LinearSystemExpert,
    TrackingExpert,
    barrier_gradient,
    barrier_value,
    lqr_gain,
    saddle_point,
)
from fts_gym.systems import Sinusoid

RTOL = 1e-10


def sig(s: float, alpha: float) -> float:
    return math.copysign(abs(s) ** alpha, s) if s != 0.0 else 0.0


def close(a: float, b: float, rtol: float = RTOL, atol: float = 1e-13) -> bool:
    return abs(a - b) <= atol + rtol * max(abs(a), abs(b))


# ---------------------------------------------------------------------- hand computations
def hand_tracking(obs: list[float], k: float, alpha: float, k_omega: float) -> tuple[float, float, float]:
    """Eqs. F-traj, path-u, path-w with phi_p_dot from the chain rule; returns (u, omega, phi_p_dot)."""
    rex, rey, c, s, vx, vy, ax, ay = obs
    r = math.hypot(rex, rey)
    Fx = -k * rex * r ** (alpha - 1) + vx
    Fy = -k * rey * r ** (alpha - 1) + vy
    u = math.hypot(Fx, Fy)
    phi = math.atan2(Fy, Fx)
    rdx, rdy = u * c - vx, u * s - vy  # r_e_dot
    dot = rex * rdx + rey * rdy
    Dx = r ** (alpha - 1) * rdx + (alpha - 1) * r ** (alpha - 3) * dot * rex
    Dy = r ** (alpha - 1) * rdy + (alpha - 1) * r ** (alpha - 3) * dot * rey
    Fdx, Fdy = -k * Dx + ax, -k * Dy + ay
    phi_dot = (Fx * Fdy - Fy * Fdx) / (Fx * Fx + Fy * Fy)
    d = math.atan2(s, c) - phi
    while d > math.pi:
        d -= 2 * math.pi
    while d <= -math.pi:
        d += 2 * math.pi
    return u, -k_omega * sig(d, alpha) + phi_dot, phi_dot


def hand_barrier(
    x_tau: list[float], x_o: list[float], d_c: float, eps: float, k1: float, alpha: float
) -> list[float]:
    """Eq. u consens with the gradient of eq. BF eq (proof of Lemma BF NZ)."""
    sq = sum(v * v for v in x_tau)
    dist = math.sqrt(sum(v * v for v in x_o))
    xo = dist - d_c + 1.0 / eps
    grad = [2 * a / xo - sq / xo**2 * b / dist for a, b in zip(x_tau, x_o)]
    gn = math.sqrt(sum(g * g for g in grad))
    return [-k1 * g * gn ** (alpha - 1) for g in grad]


def hand_lti(x: list[float], K1: list[list[float]], Binv: list[list[float]], alpha: float) -> list[float]:
    """Eq. u-FTS, u = K1 x - B^-1 x |x|^(alpha-1)."""
    nx = math.sqrt(sum(v * v for v in x))
    n = len(x)
    return [
        sum(K1[i][j] * x[j] for j in range(n)) - sum(Binv[i][j] * x[j] for j in range(n)) * nx ** (alpha - 1)
        for i in range(n)
    ]


def hand_canonical_3(err: list[float], a: list[float], x1d: float, k: list[float], alpha: float) -> float:
    """Eqs. xid exp / LTI FTC for n = 3, derivatives by hand.

    sigma(s) = sign(s)|s|^a, sigma'(s) = a|s|^(a-1), sigma''(s) = a(a-1) sign(s)|s|^(a-2).
    """
    e1, x2, x3 = err
    x1 = e1 + x1d

    def s1(v: float) -> float:
        return alpha * abs(v) ** (alpha - 1)

    def s2(v: float) -> float:
        return alpha * (alpha - 1) * math.copysign(abs(v) ** (alpha - 2), v)

    x2d = -k[0] * sig(e1, alpha)
    x2d_dot = -k[0] * s1(e1) * x2
    x2d_ddot = -k[0] * (s2(e1) * x2 * x2 + s1(e1) * x3)
    e2 = x2 - x2d
    e2_dot = x3 - x2d_dot
    x3d = -k[1] * sig(e2, alpha) + x2d_dot
    x3d_dot = -k[1] * s1(e2) * e2_dot + x2d_ddot
    e3 = x3 - x3d
    return x3d_dot - (a[0] * x1 + a[1] * x2 + a[2] * x3) - k[2] * sig(e3, alpha)


def hand_canonical_2(err: list[float], a: list[float], x1d: float, k: list[float], alpha: float) -> float:
    e1, x2 = err
    x2d = -k[0] * sig(e1, alpha)
    x2d_dot = -k[0] * alpha * abs(e1) ** (alpha - 1) * x2
    return x2d_dot - (a[0] * (e1 + x1d) + a[1] * x2) - k[1] * sig(x2 - x2d, alpha)


# ---------------------------------------------------------------------- formulas
def test_tracking_matches_hand_computation() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        k, alpha, kw = rng.uniform(0.2, 4.0), rng.uniform(0.05, 0.95), rng.uniform(0.2, 8.0)
        ex = TrackingExpert(k=k, alpha=alpha, k_omega=kw, action_scale=5.0)
        th = rng.uniform(-10, 10)
        obs = [*rng.normal(0, 2, 2), math.cos(th), math.sin(th), *rng.normal(0, 2, 4)]
        u, omega, phi_dot = hand_tracking(obs, k, alpha, kw)
        got = ex.physical_action(obs)
        assert close(got[0], u) and close(got[1], omega, atol=1e-12 * (1 + abs(phi_dot))), (
            obs,
            got,
            (u, omega),
        )
        assert close(ex.field(obs)[2], phi_dot)


def arc(x: float, y: float, th: float, u: float, omega: float, dt: float) -> tuple[float, float, float]:
    """Exact unicycle motion (eq. uni-sys) over ``dt`` with ``(u, omega)`` held."""
    if abs(omega * dt) < 1e-9:
        return x + u * dt * math.cos(th), y + u * dt * math.sin(th), th + omega * dt
    th1 = th + omega * dt
    return x + u / omega * (math.sin(th1) - math.sin(th)), y - u / omega * (math.cos(th1) - math.cos(th)), th1


def test_tracking_phi_dot_matches_finite_difference_along_motion() -> None:
    """phi_p_dot (exact) against a central difference of phi_p along the exact unicycle arc and reference."""
    ref = Sinusoid()
    rng = np.random.default_rng(2)
    ex = TrackingExpert(k=2.0, alpha=0.7, k_omega=5.0, action_scale=5.0)
    h = 1e-5
    for _ in range(50):
        t0 = rng.uniform(0, 10)
        r0 = ref(t0)[0]
        x, y, th = r0[0] + rng.normal(0, 1), r0[1] + rng.normal(0, 1), rng.uniform(-math.pi, math.pi)

        def obs_at(xx: float, yy: float, tt: float, t: float) -> list[float]:
            rr, vv, aa = ref(t)
            return [xx - rr[0], yy - rr[1], math.cos(tt), math.sin(tt), *vv, *aa]

        o = obs_at(x, y, th, t0)
        u, omega = ex.physical_action(o)
        plus, minus = arc(x, y, th, u, omega, h), arc(x, y, th, u, omega, -h)
        phi_p = ex.field(obs_at(*plus, t0 + h))[1]
        phi_m = ex.field(obs_at(*minus, t0 - h))[1]
        fd = math.remainder(phi_p - phi_m, 2 * math.pi) / (2 * h)
        exact = ex.field(o)[2]
        assert abs(fd - exact) <= 1e-5 * (1 + abs(exact)), (fd, exact)


def test_barrier_matches_hand_computation_and_gradient_is_exact() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(2, 4))
        d_c, eps = rng.uniform(0.5, 3.0), 10.0 ** rng.uniform(2, 6)
        k1, alpha = rng.uniform(0.5, 20.0), rng.uniform(0.05, 0.95)
        ex = BarrierExpert(d_c, k1=k1, alpha=alpha, epsilon=eps, action_scale=5.0, n=n)
        tau, o = rng.normal(0, 10, n), rng.normal(0, 10, n)
        x = o + (d_c + rng.uniform(0.01, 10)) * rng.normal(size=n) / 1.0
        if np.linalg.norm(x - o) <= d_c:
            continue
        obs = [*(x - tau), *(x - o)]
        want = hand_barrier(list(x - tau), list(x - o), d_c, eps, k1, alpha)
        got = ex.physical_action(obs)
        assert all(close(g, w) for g, w in zip(got, want)), (got, want)
        # the analytic gradient is the gradient of B (central differences, loose)
        grad = ex.gradient(obs)
        step = 1e-6 * max(1.0, float(np.linalg.norm(x - o)))
        for i in range(n):
            dx = np.zeros(n)
            dx[i] = step
            bp = barrier_value((x + dx - tau)[None], (x + dx - o)[None], d_c, eps)[0]
            bm = barrier_value((x - dx - tau)[None], (x - dx - o)[None], d_c, eps)[0]
            assert abs((bp - bm) / (2 * step) - grad[i]) <= 1e-5 * (1 + np.abs(grad).max())


def test_barrier_gradient_vanishes_at_goal_and_saddle() -> None:
    tau, o, d_c, eps = np.array([10.0, 20.0]), np.array([4.0, 6.0]), 2.0, 1e4
    s = saddle_point(tau, o, d_c, eps)
    # on the ray beyond the obstacle, at distance 2(|o - tau| + d_c - 1/eps) from tau (Lemma BF NZ)
    assert np.isclose(np.linalg.norm(s - tau), 2 * (np.linalg.norm(o - tau) + d_c - 1 / eps))
    assert np.isclose(np.dot(s - tau, o - tau), np.linalg.norm(s - tau) * np.linalg.norm(o - tau))
    g_s = barrier_gradient((s - tau)[None], (s - o)[None], d_c, eps)[0]
    scale = 2 * np.linalg.norm(s - tau) / (np.linalg.norm(s - o) - d_c + 1 / eps)
    assert np.linalg.norm(g_s) <= 1e-12 * scale
    ex = BarrierExpert(d_c, k1=10, alpha=0.7, epsilon=eps, action_scale=5.0)
    assert np.all(ex.physical_action(np.zeros(4) + [0, 0, *(tau - o)]) == 0.0)  # at the goal
    assert np.linalg.norm(ex.physical_action([*(s - tau), *(s - o)])) < 1e-6


def test_barrier_inside_pole_escapes_outward() -> None:
    """Inside d_c - 1/eps (B's pole) the floored gradient pushes straight out of the obstacle."""
    ex = BarrierExpert(2.0, k1=10, alpha=0.7, epsilon=1e4, action_scale=5.0)
    tau, o = np.array([10.0, 20.0]), np.array([4.0, 6.0])
    for x in ([4.5, 6.0], [4.0, 7.9], [3.0, 5.0], [4.0, 6.0]):
        x = np.array(x)
        u = ex.physical_action([*(x - tau), *(x - o)])
        assert np.all(np.isfinite(u))
        out = (x - o) if np.any(x != o) else (tau - o)
        assert np.dot(u, out) > 0.99 * np.linalg.norm(u) * np.linalg.norm(out)


def test_lti_matches_hand_computation() -> None:
    rng = np.random.default_rng(4)
    for _ in range(100):
        n = int(rng.integers(1, 5))
        A = rng.normal(size=(n, n))
        B = rng.normal(size=(n, n)) + 2 * np.eye(n)
        alpha = rng.uniform(0.05, 0.95)
        ex = LinearSystemExpert(A, B, alpha=alpha, action_scale=10.0)
        x = list(rng.normal(0, 3, n))
        want = hand_lti(x, ex.K1.tolist(), np.linalg.inv(B).tolist(), alpha)
        got = ex.physical_action(x)
        assert all(close(g, w, atol=1e-12) for g, w in zip(got, want)), (got, want)


def test_lqr_gain_convention_and_scalar_closed_form() -> None:
    # scalar LQR: S = (a + sqrt(a^2 + b^2 q / r)) r / b^2, K1 = -b S / r
    for a, b, q, r in [(1.0, 1.0, 1.0, 1.0), (-2.0, 0.5, 3.0, 0.2), (0.0, 2.0, 1.0, 4.0)]:
        S = (a + math.sqrt(a * a + b * b * q / r)) * r / (b * b)
        K1 = lqr_gain([[a]], [[b]], [[q]], [[r]])
        assert close(K1[0, 0], -b * S / r)
        assert a + b * K1[0, 0] < 0  # u = K1 x stabilizes
    assert np.allclose(lqr_gain(np.zeros((2, 2)), np.eye(2)), -np.eye(2))


def test_lti_rejects_non_hurwitz_and_singular_b() -> None:
    with pytest.raises(GainError, match="Hurwitz"):
        LinearSystemExpert(np.eye(2), np.eye(2), K1=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="invertible"):
        LinearSystemExpert(np.eye(2), [[1.0, 2.0], [2.0, 4.0]])
    with pytest.raises(GainError, match="alpha"):
        LinearSystemExpert(np.eye(2), np.eye(2), alpha=1.0)


@pytest.mark.parametrize("n", [2, 3])
def test_canonical_matches_hand_derivation(n: int) -> None:
    rng = np.random.default_rng(5 + n)
    hand = hand_canonical_2 if n == 2 else hand_canonical_3
    for _ in range(200):
        a = list(rng.normal(size=n))
        x1d = rng.normal(0, 3)
        k = list(rng.uniform(0.3, 4.0, n))
        alpha = rng.uniform((n - 1) / n + 1e-3, 0.999)
        ex = CanonicalFormExpert(a, [x1d] + [0.0] * (n - 1), k=k, alpha=alpha, action_scale=20.0)
        err = list(rng.normal(0, 2, n))
        want = hand(err, a, x1d, k, alpha)
        got = float(ex.physical_action(err)[0])
        assert close(got, want, atol=1e-11), (err, got, want)


# ---------------------------------------------------------------------- protocol
def test_predict_single_and_batch_shapes_dtype_and_clipping() -> None:
    ex = make_expert("fts_gym/ObstacleReaching-v0")
    rng = np.random.default_rng(6)
    batch = rng.normal(0, 20, (7, 4))
    actions, state = ex.predict(batch)
    assert state is None and actions.shape == (7, 2) and actions.dtype == np.float32
    assert np.all(np.abs(actions) <= 1.0)
    phys = ex.physical_action(batch)
    assert phys.shape == (7, 2) and phys.dtype == np.float64
    np.testing.assert_array_equal(actions, np.clip(phys / 5.0, -1, 1).astype(np.float32))
    single, _ = ex.predict(batch[3], state=None, episode_start=np.array([True]), deterministic=False)
    assert single.shape == (2,)
    np.testing.assert_array_equal(single, actions[3])
    called, called_state = ex(batch[3], None, np.array([True]))  # the (obs, state, episode_start) convention
    assert called_state is None
    np.testing.assert_array_equal(called, actions[3])


@pytest.mark.parametrize(
    "bad", [np.zeros(3), np.zeros((2, 5)), np.zeros((1, 1, 4)), "abc", [np.nan, 0, 0, 0]]
)
def test_predict_rejects_bad_observations(bad: object) -> None:
    ex = make_expert("fts_gym/ObstacleReaching-v0")
    with pytest.raises(ValueError, match="observation"):
        ex.predict(bad)


def test_make_expert_binds_env_parameters(make_env) -> None:
    env = make_env("fts_gym/NIntegrator-v0", n=3, a=[0.5, -1.0, 0.2], target=[2.0, 0, 0], action_scale=7.0)
    ex = make_expert(gym.wrappers.RecordEpisodeStatistics(env), k=[1.0, 2.0, 3.0], alpha=0.9)
    assert isinstance(ex, CanonicalFormExpert)
    np.testing.assert_array_equal(ex.a, [0.5, -1.0, 0.2])
    np.testing.assert_array_equal(ex.target, [2.0, 0, 0])
    np.testing.assert_array_equal(ex.action_scale, [7.0])
    np.testing.assert_array_equal(ex.k, [1.0, 2.0, 3.0])
    by_id = make_expert(
        "fts_gym/NIntegrator-v0",
        env_kwargs={"n": 3, "a": [0.5, -1.0, 0.2], "target": [2.0, 0, 0], "action_scale": 7.0},
        k=[1.0, 2.0, 3.0],
        alpha=0.9,
    )
    obs = np.random.default_rng(0).normal(size=(5, 3))
    np.testing.assert_array_equal(by_id.physical_action(obs), ex.physical_action(obs))

    obstacle = make_env("fts_gym/ObstacleReaching-v0", n=3, safe_distance=1.5, action_scale=[1.0, 2.0, 3.0])
    bex = make_expert(obstacle)
    assert bex.safe_distance == 1.5 and bex.n == 3
    np.testing.assert_array_equal(bex.action_scale, [1.0, 2.0, 3.0])

    lin = make_env("fts_gym/LinearSystem-v0", random_system_seed=3, n=3)
    lex = make_expert(lin, K1=None, alpha=0.6)
    np.testing.assert_array_equal(lex.A, lin.unwrapped.A)
    np.testing.assert_array_equal(lex.B, lin.unwrapped.B)

    track = make_env("fts_gym/UnicycleTracking-v0", reference="circle")
    assert make_expert(track).speed_bound == track.unwrapped.reference.speed_bound
    assert (
        make_expert(
            make_env(
                "fts_gym/UnicycleTracking-v0", reference=lambda t: (np.zeros(2), np.zeros(2), np.zeros(2))
            )
        ).settling_time_bound(np.r_[1.0, 0, 1, 0, 0, 0, 0, 0])
        is None
    )


def test_make_expert_accepts_vector_envs() -> None:
    venv = gym.make_vec("fts_gym/LinearSystem-v0", num_envs=3, vectorization_mode="vector_entry_point")
    try:
        ex = make_expert(venv)
        obs, _ = venv.reset(seed=0)
        assert ex.predict(obs)[0].shape == (3, 2)
    finally:
        venv.close()
    sync = gym.make_vec("fts_gym/UnicycleTracking-v0", num_envs=2, vectorization_mode="sync")
    try:
        assert isinstance(make_expert(sync), TrackingExpert)
    finally:
        sync.close()
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

    dummy = VecMonitor(DummyVecEnv([lambda: gym.make("fts_gym/ObstacleReaching-v0", safe_distance=1.5)]))
    try:
        assert make_expert(dummy).safe_distance == 1.5
        with pytest.raises(ValueError, match="normalizes observations"):
            make_expert(VecNormalize(dummy))
    finally:
        dummy.close()


def test_make_expert_errors(make_env) -> None:
    with pytest.raises(ValueError, match=r"unknown gain\(s\) \['k'\].*allowed: \['k1', 'alpha', 'epsilon'\]"):
        make_expert("fts_gym/ObstacleReaching-v0", k=1.0)
    with pytest.raises(ValueError, match="env_kwargs"):
        make_expert(make_env("fts_gym/LinearSystem-v0"), env_kwargs={"n": 3})
    with pytest.raises(ValueError, match="fts_gym env"):
        make_expert(gym.make("CartPole-v1"))
    with pytest.raises(GainError, match=r"0\.75 < alpha < 1.*0\.7"):
        make_expert("fts_gym/NIntegrator-v0", alpha=0.7)
    with pytest.raises(GainError, match="k must be"):
        make_expert("fts_gym/NIntegrator-v0", k=[1.0, -1.0, 1.0, 1.0])
    with pytest.raises(GainError, match="k_omega"):
        make_expert("fts_gym/UnicycleTracking-v0", k_omega=0.0)
    with pytest.raises(ValueError, match="target"):
        make_expert("fts_gym/NIntegrator-v0", env_kwargs={"target": [5.0, 1.0, 0.0, 0.0]})
    with pytest.raises(GainError, match="Hurwitz"):
        make_expert("fts_gym/LinearSystem-v0", K1=np.zeros((2, 2)))


def test_top_level_shim_is_the_factory() -> None:
    assert isinstance(fts_gym.make_expert("fts_gym/LinearSystem-v0"), LinearSystemExpert)


# ---------------------------------------------------------------------- numerics (hypothesis)
coord = st.one_of(
    st.just(0.0),
    st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False),
    st.floats(-1e-300, 1e-300, allow_nan=False, allow_infinity=False),
    st.sampled_from([1e-12, -1e-12, 1e-9, 5e-324, -5e-324]),
)


def _assert_finite(ex, obs: np.ndarray) -> None:
    phys = ex.physical_action(obs)
    assert np.all(np.isfinite(phys)), (obs, phys)
    act, _ = ex.predict(obs)
    assert np.all(np.isfinite(act)) and np.all(np.abs(act) <= 1.0)


TRACKER = TrackingExpert(k=2.0, alpha=0.7, k_omega=5.0, action_scale=5.0, speed_bound=2.0)
TRACKER_LOW_ALPHA = TrackingExpert(k=2.0, alpha=0.05, k_omega=5.0, action_scale=5.0)


@given(
    re=arrays(np.float64, 2, elements=coord),
    theta=st.floats(-100, 100),
    ref=arrays(np.float64, 4, elements=coord),
)
def test_tracking_finite_everywhere(re: np.ndarray, theta: float, ref: np.ndarray) -> None:
    obs = np.r_[re, math.cos(theta), math.sin(theta), ref]
    for ex in (TRACKER, TRACKER_LOW_ALPHA):
        _assert_finite(ex, obs)
    bound = TRACKER.settling_time_bound(obs)
    assert bound is not None and bound >= 0.0


def test_tracking_singular_points() -> None:
    ex = TRACKER
    v = np.array([1.0, -0.5])
    # r_e = 0: field term 0, phi_p_dot = the reference's heading rate
    obs = np.r_[0.0, 0.0, 1.0, 0.0, v, 0.3, 0.2]
    u, omega = ex.physical_action(obs)
    assert close(u, float(np.linalg.norm(v)))
    heading = math.atan2(v[1], v[0])
    assert close(ex.field(obs)[2], (v[0] * 0.2 - v[1] * 0.3) / (v @ v))
    assert close(
        omega,
        -5.0 * sig(math.remainder(0.0 - heading, 2 * math.pi), 0.7) + (v[0] * 0.2 - v[1] * 0.3) / (v @ v),
    )
    # F_p = 0 (field cancels the reference velocity): stop and do not turn
    r_e = (np.linalg.norm(v) / 2.0) ** (1 / 0.7) * v / np.linalg.norm(v)
    u, omega = ex.physical_action(np.r_[r_e, 0.0, 1.0, v, 5.0, 5.0])
    assert abs(u) < 1e-12 and omega == 0.0
    # all-zero observation (cos = sin = 0 too)
    _assert_finite(ex, np.zeros(8))


BARRIER = BarrierExpert(2.0, k1=10.0, alpha=0.7, epsilon=1e4, action_scale=5.0)
BARRIER_LOW_ALPHA = BarrierExpert(2.0, k1=10.0, alpha=0.05, epsilon=1e6, action_scale=5.0)


@given(x_tau=arrays(np.float64, 2, elements=coord), x_o=arrays(np.float64, 2, elements=coord))
def test_barrier_finite_everywhere(x_tau: np.ndarray, x_o: np.ndarray) -> None:
    for ex in (BARRIER, BARRIER_LOW_ALPHA):
        _assert_finite(ex, np.r_[x_tau, x_o])
    assert BARRIER.settling_time_bound(np.r_[x_tau, x_o]) is None


LTI = LinearSystemExpert([[0.0, 1.0], [2.0, -1.0]], [[1.0, 0.0], [0.5, 1.0]], alpha=0.5, action_scale=10.0)
LTI_LOW_ALPHA = LinearSystemExpert(
    [[0.0, 1.0], [2.0, -1.0]], [[1.0, 0.0], [0.5, 1.0]], alpha=0.01, action_scale=10.0
)


@given(x=arrays(np.float64, 2, elements=coord))
def test_lti_finite_everywhere(x: np.ndarray) -> None:
    for ex in (LTI, LTI_LOW_ALPHA):
        _assert_finite(ex, x)
    assert np.isfinite(LTI.settling_time_bound(x))
    if not np.any(x):
        assert np.all(LTI.physical_action(x) == 0.0) and LTI.settling_time_bound(x) == 0.0


CANONICAL = {
    n: CanonicalFormExpert(
        np.linspace(-1, 1, n), [5.0] + [0.0] * (n - 1), k=2.0, alpha=(n - 0.5) / n, action_scale=20.0
    )
    for n in (1, 2, 4, 6)
}


@given(n=st.sampled_from([1, 2, 4, 6]), data=st.data())
def test_canonical_finite_everywhere(n: int, data: st.DataObject) -> None:
    coord_small = st.one_of(
        st.just(0.0),
        st.floats(-1e6, 1e6, allow_nan=False),
        st.floats(-1e-300, 1e-300, allow_nan=False),
        st.sampled_from([1e-12, -1e-12, 2e-12, 1e-9, 5e-324]),
    )
    err = data.draw(arrays(np.float64, n, elements=coord_small))
    _assert_finite(CANONICAL[n], err)


def test_canonical_finite_at_goal_and_exact_zeros() -> None:
    for n, ex in CANONICAL.items():
        assert np.all(
            ex.physical_action(np.zeros(n)) == -ex.a[0] * 5.0
        )  # holds x_1 = 5 against the drift a_1 x_1
        for i in range(n):
            e = np.ones(n)
            e[i] = 0.0
            _assert_finite(ex, e)


@pytest.mark.parametrize("env_id", fts_gym.ENV_IDS)
def test_evaluate_policy_runs_for_every_env(env_id: str, make_env) -> None:
    from stable_baselines3.common.evaluation import evaluate_policy

    env = make_env(env_id, max_episode_steps=20)
    expert = make_expert(env)
    rewards, lengths = evaluate_policy(
        expert, env, n_eval_episodes=2, warn=False, return_episode_rewards=True
    )
    assert lengths == [20, 20] and all(np.isfinite(rewards))


def test_extreme_magnitudes_stay_finite() -> None:
    """Tracking and LTI: finite physical inputs up to 1e300; barrier up to 1e200 and finite actions up to 1e300.

    (At the obstacle's centre with the goal 1e300 away the barrier's true input exceeds the float range:
    it overflows to +-inf, which predict clips, but never becomes NaN.)
    """
    rng = np.random.default_rng(7)
    with np.errstate(over="ignore"):
        for p in (1e-300, 1e-100, 1e100, 1e200, 1e300):
            X = rng.normal(size=(500, 8)) * p * np.where(rng.random((500, 8)) < 0.2, 0.0, 1.0)
            th = rng.uniform(-math.pi, math.pi, 500)
            X[:, 2], X[:, 3] = np.cos(th), np.sin(th)
            assert np.all(np.isfinite(TRACKER.physical_action(np.clip(X, -1e308, 1e308))))
            assert np.all(np.isfinite(LTI.physical_action(X[:, :2])))
            assert p > 1e200 or np.all(np.isfinite(BARRIER.physical_action(X[:, 4:8])))
            assert not np.any(np.isnan(BARRIER.physical_action(X[:, 4:8])))
            assert np.all(np.isfinite(BARRIER.predict(X[:, 4:8])[0]))
