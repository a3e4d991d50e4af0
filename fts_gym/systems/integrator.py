"""Single integrator ``x' = u`` (paper eq. ``sin int``) and its exact step."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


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
    if len(position) == 2:  # the planar default unrolled: the same operations, once per single-env step
        return [position[0] + dt * velocity[0], position[1] + dt * velocity[1]]
    return [p + dt * v for p, v in zip(position, velocity)]
