"""Tests of fts_gym.evaluation.metrics: each metric function on hand-made samples, and episode_result."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fts_gym.evaluation import evaluate
from fts_gym.evaluation.metrics import (
    CSV_COLUMNS,
    METRICS,
    EpisodeSamples,
    clearance,
    clearances,
    collision,
    effort,
    episode_result,
    episode_return,
    final_error,
    min_clearance,
    residual_error,
    safety_cost,
    saturation,
    settling_time_bound,
    success,
    total_variation_rate,
)


def test_success_needs_settling_and_no_collision() -> None:
    assert success(1.5, False) is True
    assert success(0.0, False) is True
    assert success(math.nan, False) is False
    assert success(1.5, True) is False


def test_return_cost_collision_final_error() -> None:
    assert episode_return(np.array([-1.0, -0.5, 0.25])) == -1.25
    assert safety_cost(np.array([0.0, 1.0, 1.0, 0.0])) == 2.0
    assert safety_cost([]) == 0.0
    assert collision(np.bool_(True)) is True and collision(False) is False
    assert final_error(np.array([3.0, 2.0, 0.01])) == 0.01


def test_clearance_and_min_clearance() -> None:
    o, d_c = np.array([4.0, 6.0]), 2.0
    # State (x, y, vx, vy): only the position part counts.
    assert clearance(np.array([4.0, 9.0, 100.0, 100.0]), o, d_c) == 1.0
    states = np.array([[0.0, 0.0], [4.0, 7.5], [4.0, 10.0]])
    assert min_clearance(states, o, d_c) == pytest.approx(-0.5)
    assert math.isnan(clearance(states[0], None, None))
    assert math.isnan(min_clearance(states, None, 2.0))


def test_clearances_of_many_states_equal_the_norm_of_each_bit_for_bit() -> None:
    """The vectorized clearances equal the project's clearance of each state exactly, and the norm to rounding.

    Bit for bit only between the project's own code paths (many states at once, one
    state at a time, the minimum); against ``np.linalg.norm`` to an ulp or two, since
    NumPy's rounding depends on the CPU and the BLAS build.
    """
    rng = np.random.default_rng(1)
    states = rng.normal(size=(20_000, 4)) * rng.uniform(0.01, 100.0, size=(20_000, 1))
    o, d_c = np.array([4.0, 6.0]), 2.0
    batch = clearances(states, o, d_c)
    one_at_a_time = np.array([clearances(x[None, :], o, d_c)[0] for x in states])
    np.testing.assert_array_equal(batch, one_at_a_time)
    np.testing.assert_array_equal(batch[:500], [clearance(x, o, d_c) for x in states[:500]])
    assert min_clearance(states, o, d_c) == batch.min()
    reference = np.array([np.linalg.norm(x[:2] - o) - d_c for x in states])
    np.testing.assert_allclose(batch, reference, rtol=1e-13, atol=1e-12)


def test_effort_and_chattering_of_known_inputs() -> None:
    u = np.array([[3.0, 4.0], [3.0, 4.0], [0.0, 0.0]])
    assert effort(u, 0.1) == pytest.approx((25 + 25 + 0) * 0.1, rel=1e-15)
    # Changes: 0 then ||(3, 4)|| = 5, over 0.3 s.
    assert total_variation_rate(u, 0.3) == pytest.approx(5 / 0.3, rel=1e-15)
    assert total_variation_rate(u[:1], 0.1) == 0.0
    assert total_variation_rate(u, 0.0) == 0.0


def test_saturation_counts_env_clipping_and_actions_at_the_limit() -> None:
    actions = np.array([[0.5, 0.0], [1.0, 0.0], [0.2, -1.0], [0.9, 0.9]])
    env_flags = np.array([False, False, False, True])  # the env clipped step 3 (an out-of-range action)
    assert saturation(actions, env_flags) == 3 / 4
    assert saturation(actions[:1], env_flags[:1]) == 0.0
    # An action just inside the limit does not count.
    assert saturation(np.array([[np.nextafter(1.0, 0.0)]]), np.array([False])) == 0.0


def test_residual_error_takes_the_last_fifth() -> None:
    t = np.arange(11.0)  # t_K = 10: the window is t >= 8
    e = np.array([9, 9, 9, 9, 9, 9, 9, 9, 0.3, 0.1, 0.2])
    assert residual_error(t, e) == 0.3
    assert residual_error(t, e, window=0.05) == 0.2


class _Bound:
    def __init__(self, value: float | None) -> None:
        self.value = value

    def settling_time_bound(self, obs: np.ndarray) -> float | None:
        return self.value


def test_settling_time_bound_reads_the_policy() -> None:
    assert settling_time_bound(_Bound(2.5), np.zeros(2)) == 2.5
    assert math.isnan(settling_time_bound(_Bound(None), np.zeros(2)))
    assert math.isnan(settling_time_bound(object(), np.zeros(2)))


def _samples(**changes: object) -> EpisodeSamples:
    base = dict(
        t=np.array([0.0, 0.1, 0.2, 0.3]),
        error=np.array([1.0, 0.5, 0.04, 0.03]),
        state=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.2]]),
        action=np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 0.0]]),
        action_physical=np.array([[2.0, 0.0], [1.0, 1.0], [0.0, 0.0]]),
        reward=np.array([-1.0, -0.5, -0.04]),
        cost=np.array([0.0, 1.0, 0.0]),
        env_saturated=np.array([False, False, False]),
        terminated=False,
        dt=0.1,
        goal_tolerance=0.05,
        obstacle=np.array([4.0, 0.0]),
        safe_distance=1.0,
        bound=0.7,
    )
    base.update(changes)
    return EpisodeSamples(**base)  # type: ignore[arg-type]


def test_episode_result_applies_every_metric() -> None:
    r = episode_result(_samples(), episode=3, seed=42)
    assert (r.episode, r.seed, r.steps) == (3, 42, 3)
    assert r.duration == pytest.approx(0.3)
    assert r.time_to_goal == 0.2 and r.success
    assert r.episode_return == pytest.approx(-1.54)
    assert r.cost == 1.0
    assert r.min_clearance == 2.0  # at state (1, 0), 3 from the obstacle
    assert not r.collision
    assert r.effort == pytest.approx((4 + 2) * 0.1)
    assert r.saturation == 1 / 3
    assert r.chattering == pytest.approx((math.sqrt(2) + math.sqrt(2)) / 0.3)
    assert (r.final_error, r.residual_error, r.settling_time_bound) == (0.03, 0.03, 0.7)
    assert r.initial_state == [0.0, 0.0]
    assert list(r.as_row()) == list(CSV_COLUMNS)
    assert [r.metric(m) for m in METRICS][:2] == [0.2, 1.0]
    crashed = episode_result(_samples(terminated=True), 0, 0)
    assert crashed.collision and not crashed.success and crashed.time_to_goal == 0.2


def test_run_episode_metrics_equal_episode_result_of_its_samples() -> None:
    """The rollout only records: the metrics of a real episode are episode_result of its trajectory."""
    [ep] = evaluate(
        lambda obs: np.clip(-obs[:2], -1, 1), "fts_gym/ObstacleReaching-v0", 1, keep_trajectories=True
    )
    tr = ep.trajectory
    assert tr is not None
    env_saturated = np.any(np.abs(tr.action) > 1.0, axis=1)
    samples = _samples(
        t=tr.t,
        error=tr.error,
        state=tr.state,
        action=tr.action,
        action_physical=tr.action_physical,
        reward=tr.reward,
        cost=np.array(
            [clearance(x, tr.layout["obstacle"], tr.layout["safe_distance"]) < 0 for x in tr.state[1:]]
        ),
        env_saturated=env_saturated,
        terminated=ep.collision,
        dt=tr.layout["dt"],
        goal_tolerance=tr.layout["goal_tolerance"],
        obstacle=tr.layout["obstacle"],
        safe_distance=tr.layout["safe_distance"],
        bound=ep.settling_time_bound,
    )
    again = episode_result(samples, ep.episode, ep.seed)
    assert again.as_row() == ep.as_row()
