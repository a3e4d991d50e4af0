"""Theorem LT FTS held over ``dt``: the sampled-data singular-point rule keeps the NIntegrator expert at the goal."""

from __future__ import annotations

import numpy as np
import pytest

import fts_gym
from fts_gym.controllers import CanonicalFormExpert, series_sig_power
from fts_gym.controllers.canonical import hold_reach
from fts_gym.evaluation.rollouts import evaluate

ENV_ID = "fts_gym/NIntegrator-v0"
DT = 0.05  # the env's default control period


def _held_expert(gains: str) -> CanonicalFormExpert:
    """The task's expert with the sampled-data rule on (the hold period ``dt`` given to it)."""
    expert = fts_gym.make_expert(ENV_ID, gains=gains)
    assert isinstance(expert, CanonicalFormExpert)
    expert.dt = DT
    return expert


TOLERANCE = 0.05  # the env's goal_tolerance
#: A sample of the tuned expert from seed 3 (continuous-time rule only) at 27.1 s: e_1 = 5.5e-12
#: crosses zero 1e-4 s ahead (x_2 = -5.7e-8), and the exact derivatives command 12.9.
BURST_OBSERVATION = [
    5.45963274589667e-12,
    -5.6673535368200665e-08,
    4.390030956605947e-07,
    -9.351633930787528e-06,
]


def _bursts_and_final_errors(
    gains: str, seeds: int, continuous_rule_only: bool = False
) -> tuple[int, np.ndarray]:
    """Episodes of 60 s (seeds ``0..seeds-1``) that leave the tolerance after first reaching it, and final errors."""
    expert = _held_expert(gains)
    if continuous_rule_only:
        expert.dt = None
    episodes = evaluate(expert, ENV_ID, seeds, seed=0, horizon=60.0, batched=True, keep_trajectories=True)
    bursts = 0
    for result in episodes:
        assert result.trajectory is not None
        inside = result.trajectory.error <= TOLERANCE
        assert inside.any(), result.seed
        bursts += int(not inside[int(np.argmax(inside)) :].all())
    return bursts, np.array([r.final_error for r in episodes])


def test_hold_reach_is_the_series_bound_over_the_interval() -> None:
    s = [np.array([1.0, -2.0]), np.array([3.0, -1.0]), np.array([-4.0, 0.5]), np.array([2.0, 8.0])]
    np.testing.assert_allclose(
        hold_reach(s, 0.1), [3.0 * 0.1 + 4.0 * 0.01 + 2.0 * 0.001, 0.1 + 0.005 + 0.008]
    )


def test_zero_crossing_within_the_hold_drops_the_higher_coefficients() -> None:
    """|s_0| <= sum_k |s_k| dt^k: w_k = 0 for k >= 1; elsewhere the coefficients are the exact ones, bit for bit."""
    s = [
        np.array([5e-12, 5e-12, 1e-3, 2e-3, -2e-3]),
        np.array([-5e-8, 1e-14, 0.03, -0.01, 0.01]),
        np.array([0.0, 0.0, 0.0, 0.0, 0.0]),
        np.array([1e-7, 0.0, 0.0, 0.0, -20.0]),
    ]  # reach 2.5e-9 > |s_0|; 5e-16 <; 1.5e-3 >; 5e-4 <; 5e-4 + 20 dt^3 = 3e-3 > (the cubic term decides)
    exact = series_sig_power(s, 0.9)
    held = series_sig_power(s, 0.9, dt=0.05)
    singular = np.array([True, False, True, False, True])
    for k in range(1, 4):
        np.testing.assert_array_equal(held[k][singular], 0.0)
        np.testing.assert_array_equal(held[k][~singular], exact[k][~singular])
    assert abs(exact[1][0]) > 1e-7 and abs(exact[3][0]) > 0.5  # the exact ones there are large
    assert np.all(exact[1][~singular] != 0.0)
    np.testing.assert_array_equal(held[0], exact[0])


def test_the_hold_period_is_optional_and_checked() -> None:
    assert CanonicalFormExpert([0.0, 0.0], [1.0, 0.0], alpha=0.9, dt=0.1).dt == 0.1
    assert CanonicalFormExpert([0.0, 0.0], [1.0, 0.0], alpha=0.9).dt is None
    with pytest.raises(ValueError, match="dt"):
        CanonicalFormExpert([0.0, 0.0], [1.0, 0.0], alpha=0.9, dt=0.0)


def test_the_burst_sample_gets_a_small_input() -> None:
    expert = _held_expert("tuned")
    held = float(expert.physical_action(np.array(BURST_OBSERVATION))[0])
    expert.dt = None
    exact = float(expert.physical_action(np.array(BURST_OBSERVATION))[0])
    assert exact > 10.0 and abs(held) < 1e-3, (exact, held)


def test_wide_path_applies_the_same_rule() -> None:
    """The wide-range evaluation decides the sampled-data rule as the float64 one does (near-singular states too)."""
    rng = np.random.default_rng(7)
    obs = np.concatenate([rng.normal(size=(200, 4)), rng.normal(size=(200, 4)) * [1e-11, 1e-8, 1e-7, 1e-6]])
    obs = np.vstack([obs, BURST_OBSERVATION])
    for gains in ("paper", "tuned"):
        expert = _held_expert(gains)
        np.testing.assert_allclose(
            expert._wide_action(obs), expert._physical_action(obs)[:, 0], rtol=1e-10, atol=1e-12
        )


@pytest.mark.parametrize("gains", ["paper", "tuned"])
def test_no_bursts_over_60_s(gains: str) -> None:
    """40 of the baseline starts (12 of them burst with the tuned gains and the continuous-time rule only)."""
    bursts, final = _bursts_and_final_errors(gains, 40)
    assert bursts == 0
    before_bursts, before_final = _bursts_and_final_errors(gains, 40, continuous_rule_only=True)
    if gains == "tuned":
        assert before_bursts > 0  # the starts exercise the failure the rule removes
    else:
        assert np.median(final) <= 2.0 * np.median(before_final) and final.max() <= 2.0 * before_final.max()


@pytest.mark.parametrize("gains", ["paper", "tuned"])
def test_no_bursts_over_60_s_from_all_baseline_starts(gains: str) -> None:
    bursts, final = _bursts_and_final_errors(gains, 100)
    assert bursts == 0
    _, before_final = _bursts_and_final_errors(gains, 100, continuous_rule_only=True)
    if gains == "paper":  # the rule keeps the paper gains' final error (6.8e-11 median before)
        assert np.median(final) <= 2.0 * np.median(before_final) and np.median(final) < 1.4e-10
    else:
        assert final.max() < 1e-5
