"""Evaluation helpers shared by :mod:`fts_gym.analysis` and :mod:`fts_gym.analysis.settling_time` (scalar fields ``h``)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

ScalarField = Callable[[float], float]


def evaluate_field(h: ScalarField, x: np.ndarray) -> np.ndarray:
    """``h`` at every point of ``x``: one vectorized call if ``h`` supports it, else a loop."""
    try:
        with np.errstate(all="ignore"):
            out = np.asarray(h(x), dtype=np.float64)  # type: ignore[arg-type]
        if out.shape == x.shape:
            return out
    except Exception:  # a scalar-only callable (math.*) raises on arrays; fall back to a loop
        pass
    return np.array([float(h(float(v))) for v in x])


def probe_points(radius: float, decades: int, per_decade: int) -> np.ndarray:
    """Positive points ``radius * 10**(-j / per_decade)``, ``j = 0 .. decades * per_decade``, decreasing."""
    if not (math.isfinite(radius) and radius > 0.0):
        raise ValueError(f"radius must be a finite number > 0, got {radius!r}")
    if isinstance(decades, bool) or not isinstance(decades, int) or not 1 <= decades <= 290:
        raise ValueError(f"decades must be an integer in [1, 290], got {decades!r}")
    x = radius * 10.0 ** (-np.arange(decades * per_decade + 1) / per_decade)
    if x[-1] < 1e-300:
        raise ValueError(
            f"radius * 10**-decades must stay >= 1e-300 (normal floats), got radius = {radius!r}, "
            f"decades = {decades!r}"
        )
    return x
