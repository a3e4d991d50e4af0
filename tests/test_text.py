"""Tests of fts_gym.core.text: the env-name helper and the number formatter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fts_gym import ENV_IDS
from fts_gym.core.text import format_number, short_name


def test_short_name_drops_the_namespace_only() -> None:
    assert short_name("fts_gym/NIntegrator-v0") == "NIntegrator-v0"
    assert short_name("Pendulum-v1") == "Pendulum-v1"
    assert len({short_name(e) for e in ENV_IDS}) == len(ENV_IDS)


@pytest.mark.parametrize("x", [None, math.nan, math.inf, -math.inf, np.float64("nan")])
def test_not_a_finite_number_is_a_dash(x: float | None) -> None:
    assert format_number(x) == "-"
    assert format_number(x, si=True) == "-"


@pytest.mark.parametrize(
    "x, text",
    [
        (0.0, "0"),
        (0.5, "0.5"),
        (0.012345, "0.0123"),
        (0.001, "0.001"),  # the boundary is still plain
        (0.00099, "9.90e-04"),  # below 1e-3: scientific
        (-2.5e-7, "-2.50e-07"),
        (1.0, "1"),
        (12.345, "12.3"),
        (1234.5, "1.23e+03"),  # 3 significant digits need an exponent from 1000
        (999.7, "1.00e+03"),  # rounds up to 1000: all 3 digits kept
        (9999.0, "1.00e+04"),
        (10000.0, "1.00e+04"),  # from 1e4: scientific
        (-123456.0, "-1.23e+05"),
        (np.float32(0.25), "0.25"),
    ],
)
def test_plain_format(x: float, text: str) -> None:
    assert format_number(x) == text


def test_digits_and_digits_from_one() -> None:
    assert format_number(12.345, digits_from_one=4) == "12.35"
    assert format_number(0.12345, digits_from_one=4) == "0.123"  # below one: digits
    assert format_number(9.575, digits_from_one=4) == "9.575"
    assert format_number(3.14159, digits=5) == "3.1416"
    assert format_number(1234.5, digits_from_one=4) == "1234"  # no exponent needed with 4 digits
    assert format_number(9999.7, digits_from_one=4) == "1.000e+04"


@pytest.mark.parametrize(
    "x, text",
    [
        (24.54e6, "24.5M"),
        (22_800.0, "22.8k"),
        (1234.5, "1.23k"),
        (12.0, "12"),
        (0.5, "500m"),
        (3.8e-6, "3.8u"),
        (4.25e-9, "0.00425u"),
        (0.0, "0"),
        (-2.0e6, "-2M"),
        (999.7, "1.00e+03"),  # rounds to 1000 with 3 digits: exponent, all digits kept
    ],
)
def test_si_format(x: float, text: str) -> None:
    assert format_number(x, si=True) == text
