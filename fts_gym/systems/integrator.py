"""Single integrator ``x' = u`` (paper eq. ``sin int``) and its exact step."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from fts_gym.systems._ops import add_scaled


def single_integrator_step(position: Sequence[Any], velocity: Sequence[Any], dt: float) -> list[Any]:
    """Exact zero-order-hold step of eq. ``sin int``: ``x+ = x + dt * u``.

    Parameters
    ----------
    position, velocity : sequence of float or ndarray
        Components of ``x`` and of the held input ``u``.
    dt : float
        Control period in seconds.

    Returns
    -------
    list
        Components of ``x`` after ``dt``.
    """
    return add_scaled(position, dt, velocity)
