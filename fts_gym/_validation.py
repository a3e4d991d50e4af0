"""Argument validation shared by the envs (single and vector) and the reference trajectories."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def positive_float(owner: str, name: str, value: Any) -> float:
    """Return ``value`` as a finite float > 0, or raise ``ValueError`` quoting it."""
    try:
        v = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: {name} must be a positive number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{owner}: {name} must be a finite number > 0, got {value!r}")
    return v


def finite_array(owner: str, name: str, value: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Return ``value`` as a float64 array of ``shape`` with finite entries, or raise ``ValueError``."""
    if isinstance(value, bool):
        raise ValueError(f"{owner}: {name} must be a number or an array of numbers, got {value!r}")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: {name} must be an array of numbers, got {value!r}") from None
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{owner}: {name} must have shape {shape}, got shape {arr.shape}: {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}: {name} must be finite, got {value!r}")
    return arr


def action_scale_vector(owner: str, value: Any, action_dim: int) -> np.ndarray:
    """Broadcast ``action_scale`` (a scalar or one value per action component) to shape ``(m,)``."""
    arr = finite_array(owner, "action_scale", value)
    if arr.ndim == 0:
        arr = np.full(action_dim, float(arr))
    if arr.shape != (action_dim,):
        raise ValueError(
            f"{owner}: action_scale must be a scalar or have {action_dim} entries (one per action component), got {value!r}"
        )
    if np.any(arr <= 0.0):
        raise ValueError(f"{owner}: action_scale entries must be > 0, got {value!r}")
    return arr


def dimension(owner: str, name: str, value: Any, minimum: int) -> int:
    """Return ``value`` as an int >= ``minimum``, or raise ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{owner}: {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def reset_options(owner: str, options: Any) -> Any:
    """Return the ``initial_state`` option (or None); reject unknown option keys."""
    if options is None:
        return None
    if not isinstance(options, dict):
        raise ValueError(f"{owner}: reset options must be a dict, got {options!r}")
    unknown = set(options) - {"initial_state"}
    if unknown:
        raise ValueError(
            f"{owner}: unknown reset option(s) {sorted(unknown)}; the only option is 'initial_state'"
        )
    return options.get("initial_state")


# ---------------------------------------------------------------------- strict numbers (controllers)
# The checks below refuse what ``float()`` and ``np.array(..., dtype=float)`` would quietly convert:
# bools (``True`` is not a gain of 1) and strings (``"2"`` is not a number).
def _is_real_dtype(arr: np.ndarray) -> bool:
    """Whether ``arr`` holds integers or floats (not bools, strings, objects or complex numbers)."""
    return arr.dtype.kind in "iuf"


def _holds_bool(value: Any) -> bool:
    """Whether a (nested) list or tuple holds a bool, which NumPy would promote to a number silently."""
    if isinstance(value, (bool, np.bool_)):
        return True
    return isinstance(value, (list, tuple)) and any(_holds_bool(v) for v in value)


def real_float(owner: str, name: str, value: Any) -> float:
    """Return ``value`` as a finite float; refuse bools, strings and arrays with more than one entry.

    Raises
    ------
    ValueError
        Quoting ``value`` and naming ``name``.
    """
    arr = value if isinstance(value, np.ndarray) else None
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    if arr is not None:
        ok = arr.ndim == 0 and _is_real_dtype(arr)
    if not ok:
        raise ValueError(f"{owner}: {name} must be a real number (not a bool or a string), got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{owner}: {name} must be finite, got {value!r}")
    return v


def positive_real(owner: str, name: str, value: Any) -> float:
    """Return ``value`` as a finite float > 0 (:func:`real_float`, then the sign), or raise ``ValueError``."""
    v = real_float(owner, name, value)
    if v <= 0.0:
        raise ValueError(f"{owner}: {name} must be a finite number > 0, got {value!r}")
    return v


def real_array(owner: str, name: str, value: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Return ``value`` as a float64 array of finite numbers (optionally of ``shape``).

    Refuses bools, strings, complex numbers and ragged or object input, which
    :func:`finite_array` would convert or pass.

    Raises
    ------
    ValueError
        Quoting ``value`` and naming ``name``.
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raw = np.asarray(None)
    if not _is_real_dtype(raw) or _holds_bool(value):
        raise ValueError(f"{owner}: {name} must be a number or an array of real numbers, got {value!r}")
    arr = np.array(raw, dtype=np.float64)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{owner}: {name} must have shape {shape}, got shape {arr.shape}: {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}: {name} must be finite, got {value!r}")
    return arr
