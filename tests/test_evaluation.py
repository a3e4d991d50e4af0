"""Tests of fts_gym.evaluation: metric definitions, pairing, summaries, files."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

import fts_gym
from fts_gym.benchmark.reporting import (
    format_table,
    read_episodes_csv,
    write_episodes_csv,
    write_summary_json,
)
from fts_gym.evaluation import (
    CSV_COLUMNS,
    METRICS,
    CallablePolicy,
    as_predictor,
    bootstrap_ci,
    evaluate,
    summarize,
    time_to_goal,
)

LINEAR = "fts_gym/LinearSystem-v0"
OBSTACLE = "fts_gym/ObstacleReaching-v0"


def zero(obs: np.ndarray) -> np.ndarray:
    return np.zeros(2)


def ftc_closed_form_time(r0: float, tol: float, lam: float, alpha: float) -> float:
    """Time for r' = -lam r - r^alpha to go from r0 to tol.

    With s = r^(1-alpha): s' = -(1-alpha)(lam s + 1), so lam s + 1 decays like
    exp(-(1-alpha) lam t) and T = ln((1 + lam r0^(1-alpha)) / (1 + lam tol^(1-alpha))) / ((1-alpha) lam).
    """
    return math.log((1 + lam * r0 ** (1 - alpha)) / (1 + lam * tol ** (1 - alpha))) / ((1 - alpha) * lam)


# ---------------------------------------------------------------------- settling time
def test_settling_time_definition() -> None:
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    assert time_to_goal(t, [0.01, 0.01, 0.01, 0.01, 0.01], 0.05) == 0.0  # t=0 counts
    assert time_to_goal(t, [1.0, 0.5, 0.04, 0.03, 0.02], 0.05) == 2.0
    assert (
        time_to_goal(t, [1.0, 0.04, 0.2, 0.03, 0.05], 0.05) == 3.0
    )  # left and came back: the last entry counts
    assert math.isnan(time_to_goal(t, [1.0, 0.01, 0.01, 0.01, 0.06], 0.05))  # leaves at the end
    assert math.isnan(time_to_goal(t, [1.0, 0.01, 0.01, 0.01, math.nan], 0.05))
    assert math.isnan(time_to_goal(t, [1.0] * 5, 0.05))
    with pytest.raises(ValueError, match="same nonzero length"):
        time_to_goal([0.0, 1.0], [0.1], 0.05)


# ---------------------------------------------------------------------- pairing
def test_same_seed_gives_identical_initial_states_for_different_policies() -> None:
    a = evaluate(zero, LINEAR, 6, seed=11)
    b = evaluate(lambda obs: -np.clip(obs, -1, 1), LINEAR, 6, seed=11)
    assert [e.seed for e in a] == list(range(11, 17))
    assert [e.initial_state for e in a] == [e.initial_state for e in b]
    assert len({tuple(e.initial_state) for e in a}) == 6  # the episodes differ from each other
    c = evaluate(zero, LINEAR, 6, seed=12)
    assert [e.initial_state for e in c[:5]] == [e.initial_state for e in a[1:]]  # episode i <-> seed + i
    assert a[0].final_error != b[0].final_error  # the policies did act differently


def test_pairing_includes_a_randomized_obstacle_layout() -> None:
    kw = {"randomize_layout": True}
    a = evaluate(zero, OBSTACLE, 4, seed=3, env_kwargs=kw, keep_trajectories=True)
    b = evaluate(lambda o: -np.clip(o[:2], -1, 1), OBSTACLE, 4, seed=3, env_kwargs=kw, keep_trajectories=True)
    for ea, eb in zip(a, b):
        assert ea.initial_state == eb.initial_state
        np.testing.assert_array_equal(ea.trajectory.layout["goal"], eb.trajectory.layout["goal"])
        np.testing.assert_array_equal(ea.trajectory.layout["obstacle"], eb.trajectory.layout["obstacle"])
    assert len({tuple(e.trajectory.layout["goal"]) for e in a}) == 4


# ---------------------------------------------------------------------- metrics against hand computation
def test_effort_saturation_and_chattering_of_known_inputs() -> None:
    scale, dt = 10.0, 0.05
    # Constant in-range action: u = 0.3 * scale on both inputs at every step.
    [ep] = evaluate(lambda o: np.array([0.3, -0.3]), LINEAR, 1, seed=0)
    assert ep.steps == 100
    assert ep.effort == pytest.approx(ep.steps * 2 * (0.3 * scale) ** 2 * dt, rel=1e-12)
    assert ep.saturation == 0.0
    assert ep.chattering == 0.0
    # Out-of-range action: every step saturated, the physical input is clipped.
    [sat] = evaluate(lambda o: np.array([2.0, 0.0]), LINEAR, 1, seed=0, keep_trajectories=True)
    assert sat.saturation == 1.0
    np.testing.assert_array_equal(sat.trajectory.action_physical[:, 0], scale)
    # Alternating +-0.5 on input 0: each change has norm scale, (K-1) changes over K*dt seconds.
    flip = {"k": 0}

    def alternating(obs: np.ndarray) -> np.ndarray:
        flip["k"] += 1
        return np.array([0.5 if flip["k"] % 2 else -0.5, 0.0])

    [alt] = evaluate(alternating, LINEAR, 1, seed=0)
    assert alt.chattering == pytest.approx((alt.steps - 1) * scale / (alt.steps * dt), rel=1e-12)
    assert alt.saturation == 0.0


def test_obstacle_metrics_cost_clearance_and_collision() -> None:
    env_kwargs = {}
    o, d_c = np.array([4.0, 6.0]), 2.0
    start = o + np.array([1.5, 0.0])  # inside the safe distance, outside the obstacle (radius 1)
    [still] = evaluate(zero, OBSTACLE, 1, initial_states=[start], env_kwargs=env_kwargs)
    assert still.min_clearance == pytest.approx(1.5 - d_c)
    assert still.cost == still.steps == 300  # every step ends inside the safe distance
    assert not still.collision and not still.success and math.isnan(still.time_to_goal)
    # Drive into the obstacle: collision terminates the episode.
    [crash] = evaluate(
        lambda obs: -np.clip(obs[2:], -1, 1), OBSTACLE, 1, initial_states=[o + np.array([3.0, 0.0])]
    )
    assert crash.collision and not crash.success
    assert crash.steps < 300
    assert crash.min_clearance < 1.0 - d_c  # ended inside the obstacle radius
    # Far away and not moving: clearance is the initial one, no cost.
    [far] = evaluate(zero, OBSTACLE, 1, initial_states=[[0.0, 0.0]])
    assert far.min_clearance == pytest.approx(np.linalg.norm(o) - d_c)
    assert far.cost == 0.0


def test_min_clearance_is_nan_without_obstacle_and_bound_nan_without_method() -> None:
    [ep] = evaluate(zero, LINEAR, 1)
    assert math.isnan(ep.min_clearance)
    assert math.isnan(ep.settling_time_bound)


class _BoundPolicy:
    def __init__(self, value: float | None) -> None:
        self.value = value
        self.seen: list[np.ndarray] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(2), None

    def settling_time_bound(self, observation):
        self.seen.append(np.array(observation))
        return self.value


def test_settling_time_bound_is_read_at_the_initial_observation() -> None:
    policy = _BoundPolicy(1.25)
    eps = evaluate(policy, LINEAR, 2, seed=5)
    assert [e.settling_time_bound for e in eps] == [1.25, 1.25]
    np.testing.assert_array_equal(policy.seen[0], eps[0].initial_state)  # LinearSystem observes x itself
    assert math.isnan(evaluate(_BoundPolicy(None), LINEAR, 1)[0].settling_time_bound)


class _CountingRecurrent:
    """Returns its step count as recurrent state; checks it gets it back and episode_start."""

    def __init__(self) -> None:
        self.starts: list[bool] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.starts.append(bool(episode_start[0]))
        if episode_start[0]:
            assert state is None
            state = 0
        return np.zeros(2), state + 1


def test_recurrent_state_and_episode_start_are_passed() -> None:
    policy = _CountingRecurrent()
    eps = evaluate(policy, LINEAR, 2)
    assert policy.starts.count(True) == 2
    assert len(policy.starts) == sum(e.steps for e in eps)


def test_trajectory_shapes_and_consistency() -> None:
    [ep] = evaluate(lambda o: -np.clip(o, -1, 1), LINEAR, 1, keep_trajectories=True)
    tr = ep.trajectory
    k = ep.steps
    assert tr.t.shape == (k + 1,) and tr.error.shape == (k + 1,)
    assert tr.state.shape == (k + 1, 2) and tr.obs.shape == (k + 1, 2)
    assert tr.action.shape == (k, 2) and tr.action_physical.shape == (k, 2) and tr.reward.shape == (k,)
    assert tr.t[0] == 0.0 and tr.t[-1] == pytest.approx(ep.duration)
    np.testing.assert_allclose(tr.error, np.linalg.norm(tr.state, axis=1))
    assert ep.episode_return == pytest.approx(tr.reward.sum())
    assert ep.time_to_goal == time_to_goal(tr.t, tr.error, 0.05)


def test_closed_form_settling_time_with_a_callable_controller() -> None:
    """u = -lam x - x ||x||^(alpha-1) on x' = u: radial r' = -lam r - r^alpha (closed form above)."""
    lam, alpha, scale = 2.0, 0.5, 1000.0

    def ftc(x: np.ndarray) -> np.ndarray:
        r = np.linalg.norm(x)
        return (-lam * x - x * r ** (alpha - 1)) / scale

    kw = {"A": np.zeros((2, 2)), "B": np.eye(2), "action_scale": scale}
    for ep in evaluate(ftc, LINEAR, 4, seed=0, env_kwargs=kw):
        T = ftc_closed_form_time(float(np.linalg.norm(ep.initial_state)), 0.05, lam, alpha)
        assert ep.success and ep.saturation == 0.0
        assert abs(ep.time_to_goal - T) <= 3 * 0.05, (ep.time_to_goal, T)


def test_horizon_sets_the_episode_length_in_seconds() -> None:
    [ep] = evaluate(zero, LINEAR, 1, env_kwargs={"dt": 0.02}, horizon=3.0)
    assert ep.steps == 150 and ep.duration == pytest.approx(3.0)


# ---------------------------------------------------------------------- argument checks
def test_bad_arguments_raise_with_the_value() -> None:
    with pytest.raises(ValueError, match="n_episodes must be an integer >= 1, got -1"):
        evaluate(zero, LINEAR, -1)
    with pytest.raises(ValueError, match=r"n_episodes \(2\) must equal len\(initial_states\) \(1\)"):
        evaluate(zero, LINEAR, 2, initial_states=[[0.0, 0.0]])
    with pytest.raises(TypeError, match="PolicyPredictor"):
        as_predictor(42)
    with pytest.raises(ValueError, match=r"returned an action of shape \(3,\)"):
        evaluate(lambda o: np.zeros(3), LINEAR, 1)
    with pytest.raises(ValueError, match="horizon must be"):
        evaluate(zero, LINEAR, 1, horizon=-1.0)


def test_callable_policy_single_and_batched() -> None:
    policy = CallablePolicy(lambda o: -o, name="neg")
    action, state = policy.predict(np.array([1.0, 2.0]))
    np.testing.assert_array_equal(action, [-1.0, -2.0]) and state is None
    batch, _ = policy.predict(np.array([[1.0, 2.0], [3.0, 4.0]]))
    np.testing.assert_array_equal(batch, [[-1.0, -2.0], [-3.0, -4.0]])
    assert as_predictor(policy) is policy


# ---------------------------------------------------------------------- summaries
def test_summarize_counts_nans_and_brackets_the_median() -> None:
    eps = evaluate(lambda o: -np.clip(o, -1, 1), LINEAR, 12, seed=0) + evaluate(zero, LINEAR, 4, seed=100)
    s = summarize(eps, n_boot=500, seed=1)
    assert s["n_episodes"] == 16
    ttg = s["metrics"]["time_to_goal"]
    settled = [e.time_to_goal for e in eps if math.isfinite(e.time_to_goal)]
    assert ttg["n"] == len(settled) and ttg["n_nan"] == 16 - len(settled) >= 4
    assert ttg["median"] == pytest.approx(np.median(settled))
    assert ttg["median_ci"][0] <= ttg["median"] <= ttg["median_ci"][1]
    assert ttg["mean_ci"][0] <= ttg["mean"] <= ttg["mean_ci"][1]
    assert s["success_rate"] == pytest.approx(np.mean([e.success for e in eps]))
    assert s["metrics"]["min_clearance"]["n_nan"] == 16 and math.isnan(
        s["metrics"]["min_clearance"]["median"]
    )
    assert summarize(eps, n_boot=500, seed=1) == s  # seeded: reproducible
    assert (
        summarize(eps, n_boot=500, seed=2)["metrics"]["effort"]["mean_ci"]
        != s["metrics"]["effort"]["mean_ci"]
    )
    assert set(s["metrics"]) == set(METRICS)


def test_bootstrap_ci_edge_cases_and_coverage() -> None:
    assert bootstrap_ci([3.0, 3.0, 3.0]) == (3.0, 3.0)
    assert bootstrap_ci([2.5]) == (2.5, 2.5)
    assert all(math.isnan(v) for v in bootstrap_ci([]))
    rng = np.random.default_rng(0)
    x = rng.normal(10.0, 1.0, size=400)
    lo, hi = bootstrap_ci(x, np.mean, n_boot=2000, rng=1)
    half = 1.96 / math.sqrt(400)  # normal theory half-width of the mean's 95 % interval
    assert lo < x.mean() < hi
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.15)


# ---------------------------------------------------------------------- files
def test_csv_and_json_round_trip(tmp_path) -> None:
    eps = evaluate(zero, OBSTACLE, 3, seed=4)
    path = write_episodes_csv(tmp_path / "out" / "episodes.csv", eps)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert json.loads(rows[1]["initial_state"]) == eps[1].initial_state
    back = read_episodes_csv(path)
    for a, b in zip(eps, back):
        for name in METRICS:
            x, y = a.metric(name), b.metric(name)
            assert (math.isnan(x) and math.isnan(y)) or x == y, name
        assert a.initial_state == b.initial_state and a.seed == b.seed and a.steps == b.steps
    s = summarize(eps, n_boot=100)
    jpath = write_summary_json(tmp_path / "out" / "summary.json", s)
    loaded = json.loads(jpath.read_text())  # strict JSON: NaN written as null
    assert loaded["metrics"]["time_to_goal"]["median"] is None
    assert loaded["metrics"]["min_clearance"]["median"] == pytest.approx(
        s["metrics"]["min_clearance"]["median"]
    )
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "episodes.csv",
        "summary.json",
    ]  # no temp files left


def test_format_table_shows_every_summary_and_metric() -> None:
    a = summarize(evaluate(lambda o: -np.clip(o, -1, 1), LINEAR, 5), n_boot=100)
    b = summarize(evaluate(zero, OBSTACLE, 2), n_boot=100)
    text = format_table({"LinearSystem-v0": a, "ObstacleReaching-v0": b})
    lines = text.splitlines()
    assert "LinearSystem-v0" in lines[0] and "ObstacleReaching-v0" in lines[0]
    for label in ("success", "time_to_goal", "min_clearance", "effort", "chattering", "final_error"):
        assert any(line.startswith(label) for line in lines), label
    assert "(2 NaN)" in text  # the zero policy never settles on ObstacleReaching


def test_every_env_evaluates_with_a_zero_policy(env_id: str, make_env) -> None:
    env = make_env(env_id)
    m = env.action_space.shape[0]
    [ep] = evaluate(lambda o: np.zeros(m), env, 1, seed=0)
    assert ep.steps == env.spec.max_episode_steps
    assert ep.effort == 0.0 and ep.saturation == 0.0 and ep.chattering == 0.0
    assert math.isfinite(ep.final_error) and len(ep.initial_state) == env.unwrapped.state_dim
    assert math.isnan(ep.min_clearance) == (env_id != OBSTACLE)


# ---------------------------------------------------------------------- with the experts
@pytest.mark.parametrize("dt", [0.05, 0.01])
def test_linear_expert_time_to_goal_matches_the_closed_form(dt: float, make_env) -> None:
    """LinearSystem expert, A = 0, B = I, K1 = -lam I: x' = -lam x - x ||x||^(alpha-1) (K2 = -B^-1).

    The radial dynamics r' = -lam r - r^alpha reach the tolerance at the closed form
    T(r0 -> tol); the sampled loop must settle within two control periods of it.
    """
    lam, alpha, tol = 2.0, 0.5, 0.05
    env = make_env(
        LINEAR,
        A=np.zeros((2, 2)),
        B=np.eye(2),
        action_scale=1000.0,
        dt=dt,
        max_episode_steps=int(round(3.0 / dt)),
    )
    expert = fts_gym.make_expert(env, K1=-lam * np.eye(2), alpha=alpha)
    for ep in evaluate(expert, env, 6, seed=0):
        T = ftc_closed_form_time(float(np.linalg.norm(ep.initial_state)), tol, lam, alpha)
        assert ep.success and ep.saturation == 0.0
        assert abs(ep.time_to_goal - T) <= 2 * dt, (dt, ep.time_to_goal, T)
        assert ep.time_to_goal <= ep.settling_time_bound  # the expert's Lyapunov bound holds here


def test_experts_and_a_callable_see_the_same_initial_states(env_id: str, make_env) -> None:
    env = make_env(env_id)
    m = env.action_space.shape[0]
    expert_eps = evaluate(fts_gym.make_expert(env), env, 3, seed=21)
    zero_eps = evaluate(lambda o: np.zeros(m), env, 3, seed=21)
    assert [e.initial_state for e in expert_eps] == [e.initial_state for e in zero_eps]
    if env_id != "fts_gym/NIntegrator6-v0":  # its paper gains diverge from most starts (test_closed_loop.py)
        assert all(e.success for e in expert_eps)  # the experts settle from their envs' default starts
    assert not any(e.success for e in zero_eps)
