"""The unicycle's certified lower bound (fts_gym.optimal.unicycle): every direction is a necessary condition."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import scipy.optimize

import fts_gym
from fts_gym.evaluation import run_episode
from fts_gym.optimal.unicycle import _objective, _reference, lower_bound_steps


def _setup(seed: int) -> tuple[object, np.ndarray, np.ndarray, float, float, float, float]:
    env = gym.make("fts_gym/UnicycleTracking-v0")
    env.reset(seed=seed)
    base = env.unwrapped
    V, W = (float(v) for v in base.action_scale)
    x0 = np.array(base.state, dtype=np.float64)
    return (
        env,
        x0,
        _reference(base, env.spec.max_episode_steps),
        float(base.dt),
        V,
        W,
        float(base.goal_tolerance),
    )


def test_more_directions_never_loosen_and_sometimes_tighten_the_bound() -> None:
    tighter = 0
    for seed in range(20):
        env, x0, ref, dt, V, W, tol = _setup(seed)
        target_only = lower_bound_steps(x0, ref, dt, V, W, tol, directions=0)
        both = lower_bound_steps(x0, ref, dt, V, W, tol)
        assert both >= target_only
        tighter += both > target_only
        env.close()
    assert tighter >= 3  # measured 33 of 100 default starts; 7 of these 20


def test_the_last_ruled_out_sample_cannot_be_reached_by_any_optimized_input() -> None:
    """Falsification: minimize the distance to r_g(t_k) at the last sample k the bound rules out, from several guesses."""
    checked = 0
    for seed in range(20):
        env, x0, ref, dt, V, W, tol = _setup(seed)
        k = lower_bound_steps(x0, ref, dt, V, W, tol) - 1
        if k < lower_bound_steps(x0, ref, dt, V, W, tol, directions=0) or checked == 3:
            env.close()
            continue  # only the starts where the sample is ruled out by the direction grid alone
        checked += 1
        rng = np.random.default_rng(seed)
        best = math.inf
        w = ref[k] - x0[:2]
        turn = math.remainder(math.atan2(w[1], w[0]) - x0[2], 2 * math.pi)
        straight = np.column_stack([np.ones(k), np.full(k, np.clip(turn / (W * dt * k), -1, 1))])
        for guess in [straight, -straight, *(rng.uniform(-1, 1, (k, 2)) for _ in range(4))]:
            res = scipy.optimize.minimize(
                _objective,
                guess.ravel(),
                args=(x0, ref[: k + 1], k, 0.0, V, W, dt),
                jac=True,
                method="L-BFGS-B",
                bounds=[(-1.0, 1.0)] * (2 * k),
                options={"maxiter": 500},
            )
            best = min(best, float(res.fun) ** 0.25)  # J = ||e_k||^4 with rho = 0
        assert best > tol, (seed, k, best)
        env.close()
    assert checked == 3


def test_no_controller_beats_the_unicycle_lower_bound() -> None:
    for seed in range(10):
        env, x0, ref, dt, V, W, tol = _setup(seed)
        lower = lower_bound_steps(x0, ref, dt, V, W, tol) * dt
        for law in ("finite_time", "exponential"):
            for gains in ("paper", "tuned"):
                result = run_episode(fts_gym.make_expert(env, law=law, gains=gains), env, seed=seed)
                assert result.time_to_goal >= lower - 1e-9, (seed, law, gains)
        env.close()
