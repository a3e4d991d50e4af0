"""The controllers check their arguments with fts_gym/core/validation.py: bools and numeric strings are refused."""

from __future__ import annotations

import numpy as np
import pytest

from fts_gym import make_expert
from fts_gym.controllers import (
    BarrierExpert,
    CanonicalFormExpert,
    GainError,
    LinearSystemExpert,
    TrackingExpert,
    canonical_gain_lower_bound,
    lqr_gain,
)
from fts_gym.core.validation import positive_real, real_array, real_float


@pytest.mark.parametrize("value", [True, np.bool_(False), "2", b"2", None, [1.0], np.array([1.0]), 1 + 0j])
def test_real_float_refuses_non_numbers(value: object) -> None:
    with pytest.raises(ValueError, match="gain_x must be a real number"):
        real_float("owner", "gain_x", value)


@pytest.mark.parametrize("value", [2, 2.5, np.float32(0.25), np.int64(3), np.array(4.0)])
def test_real_float_accepts_numbers(value: object) -> None:
    assert real_float("owner", "gain_x", value) == float(value)  # type: ignore[arg-type]


def test_positive_real_and_real_array() -> None:
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="gain_x"):
            positive_real("owner", "gain_x", bad)
    for bad in (["1", "2"], [True, 1.0], [[1.0, 2.0], [3.0, False]], [[1.0], [1.0, 2.0]], [1j], [1.0, None]):
        with pytest.raises(ValueError, match="arr must be (a number or )?an array of numbers"):
            real_array("owner", "arr", bad)
    with pytest.raises(ValueError, match=r"arr must have shape \(2,\)"):
        real_array("owner", "arr", [1.0, 2.0, 3.0], shape=(2,))
    np.testing.assert_array_equal(real_array("owner", "arr", [[1, 2], [3, 4.5]]), [[1.0, 2.0], [3.0, 4.5]])


@pytest.mark.parametrize(
    "env_id,gains,name",
    [
        ("fts_gym/NIntegrator-v0", {"k": "2"}, "k"),
        ("fts_gym/NIntegrator-v0", {"k": True}, "k"),
        ("fts_gym/NIntegrator-v0", {"k": [1.0, True, 1.0, 1.0]}, "k"),
        ("fts_gym/NIntegrator-v0", {"alpha": "0.95"}, "alpha"),
        ("fts_gym/ObstacleReaching-v0", {"k1": True}, "k1"),
        ("fts_gym/ObstacleReaching-v0", {"epsilon": "1e4"}, "epsilon"),
        ("fts_gym/ObstacleReaching-v0", {"alpha": True}, "alpha"),
        ("fts_gym/UnicycleTracking-v0", {"k": "2"}, "k"),
        ("fts_gym/UnicycleTracking-v0", {"k_omega": True}, "k_omega"),
        ("fts_gym/LinearSystem-v0", {"K1": [["-1", "0"], ["0", "-1"]]}, "K1"),
        ("fts_gym/LinearSystem-v0", {"alpha": "0.5"}, "alpha"),
    ],
)
def test_make_expert_refuses_bools_and_strings(env_id: str, gains: dict, name: str) -> None:
    """``make_expert(..., k="2")`` and ``k1=True`` are refused (they were once accepted)."""
    with pytest.raises(ValueError, match=rf"\b{name} must be"):
        make_expert(env_id, **gains)


def test_gain_type_errors_are_gain_errors() -> None:
    with pytest.raises(GainError):
        make_expert("fts_gym/NIntegrator-v0", k="2")
    with pytest.raises(GainError):
        make_expert("fts_gym/ObstacleReaching-v0", k1=True)


def test_constructors_refuse_strings_and_bools() -> None:
    with pytest.raises(ValueError, match="action_scale"):
        TrackingExpert(action_scale="5")
    with pytest.raises(ValueError, match="speed_bound"):
        TrackingExpert(speed_bound="1")
    with pytest.raises(ValueError, match="safe_distance"):
        BarrierExpert(True)
    with pytest.raises(ValueError, match="n must be an integer"):
        BarrierExpert(2.0, n=True)
    with pytest.raises(ValueError, match=r"\bA must be"):
        LinearSystemExpert([["0", "1"], ["1", "0"]], np.eye(2))
    with pytest.raises(ValueError, match=r"\bB must be"):
        lqr_gain(np.zeros((2, 2)), [[True, False], [False, True]])
    with pytest.raises(ValueError, match=r"\ba must be"):
        CanonicalFormExpert(["0", "0"], [1.0, 0.0], alpha=0.9)
    with pytest.raises(ValueError, match="target must be"):
        CanonicalFormExpert([0.0, 0.0], [True, 0.0], alpha=0.9)
    with pytest.raises(ValueError, match="singular_threshold"):
        CanonicalFormExpert([0.0, 0.0], [1.0, 0.0], alpha=0.9, singular_threshold="1e-12")
    with pytest.raises(ValueError, match="error must be"):
        canonical_gain_lower_bound(["1", "0"], 0.9)


@pytest.mark.parametrize("bad", [["1", "2", "3", "4"], [True, False, True, False], [1j, 0, 0, 0]])
def test_observations_must_be_real_numbers(bad: object) -> None:
    ex = make_expert("fts_gym/NIntegrator-v0")
    with pytest.raises(ValueError, match="observation must be an array of real numbers"):
        ex.predict(bad)
