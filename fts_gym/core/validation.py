"""Argument validation: the one set of checks used by systems, envs (single and vector) and controllers.

Every check raises ``ValueError`` naming the owner (the class or function
checking) and the parameter, and quoting the offending value. Numbers are
real numbers only: bools, numeric strings and complex values are refused, not
converted. Magnitudes are bounded (:data:`MAGNITUDE_LIMIT`) so that the envs
never overflow from finite input. This module imports only NumPy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Longest quoted value in an error message (characters of its ``repr``); the rest is cut.
QUOTE_LIMIT = 200


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` for an error message, cut to ``limit`` characters.

    A cut quote ends in ``...`` and the length of the full ``repr``, so a
    15 MB input gives a one-line message, not a 15 MB line. An object whose
    ``repr`` fails (or recurses without end) is named by its type.

    Examples
    --------
    >>> quote("x" * 300, limit=10)
    "'xxxxxxxxx... (302 characters)"
    """
    try:
        text = repr(value)
    except Exception:  # a broken __repr__ (RecursionError included) must not hide the real error
        return f"<{type(value).__name__} object>"
    if len(text) > limit:
        return f"{text[: limit - 1]}... ({len(text)} characters)"
    return text


def positive_float(owner: str, name: str, value: Any) -> float:
    """Return ``value`` as a finite float > 0, or raise ``ValueError`` quoting it.

    Only real numbers are numbers here: a bool, a string (``"0.05"``) or a
    complex number is refused, not converted.
    """
    if not is_real_scalar(value):
        raise ValueError(f"{owner}: {name} must be a positive number, got {quote(value)}")
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{owner}: {name} must be a finite number > 0, got {quote(value)}")
    return v


def finite_array(owner: str, name: str, value: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Return ``value`` as a float64 array of ``shape`` with finite entries, or raise ``ValueError``.

    Integers and floats only: bools (also inside lists), strings, complex
    numbers and ragged or object input are refused, not converted.
    """
    if _holds_bool_or_text(value):
        kind = (
            "a number or an array of numbers"
            if isinstance(value, (bool, np.bool_))
            else "an array of numbers"
        )
        raise ValueError(f"{owner}: {name} must be {kind}, got {quote(value)}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: {name} must be an array of numbers, got {quote(value)}") from None
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{owner}: {name} must be an array of numbers, got {quote(value)}")
    arr = np.array(raw, dtype=np.float64)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{owner}: {name} must have shape {shape}, got shape {arr.shape}: {quote(value)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}: {name} must be finite, got {quote(value)}")
    return arr


def is_real_scalar(value: Any) -> bool:
    """Whether ``value`` is one int or float (a NumPy scalar or 0-d array too), not a bool, string or complex."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (int, float, np.integer, np.floating)):
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"


#: Deepest nesting of lists a number array may have (deeper input is refused, not recursed into).
MAX_NESTING = 32


def _holds_bool_or_text(value: Any) -> bool:
    """Whether ``value`` is or (nested in lists/tuples) holds a bool or a string, which NumPy would convert.

    A list that contains itself, or nesting deeper than :data:`MAX_NESTING`,
    counts as such a value too (it is no array of numbers): the walk is
    iterative, so no input raises ``RecursionError``.
    """
    # Depth-first with exit markers: ``ancestors`` holds the lists on the path to the current item.
    stack: list[tuple[Any, int, bool]] = [(value, 0, False)]
    ancestors: set[int] = set()
    while stack:
        item, depth, leaving = stack.pop()
        if leaving:
            ancestors.discard(id(item))
            continue
        if isinstance(item, (bool, np.bool_, str, bytes)):
            return True
        if isinstance(item, (list, tuple)):
            if depth > MAX_NESTING or id(item) in ancestors:
                return True
            ancestors.add(id(item))
            stack.append((item, depth, True))
            stack.extend((v, depth + 1, False) for v in item)
    return False


def action_scale_vector(owner: str, value: Any, action_dim: int) -> np.ndarray:
    """Broadcast ``action_scale`` (a scalar or one value per action component) to shape ``(m,)``."""
    arr = finite_array(owner, "action_scale", value)
    if arr.ndim == 0:
        arr = np.full(action_dim, float(arr))
    if arr.shape != (action_dim,):
        raise ValueError(
            f"{owner}: action_scale must be a scalar or have {action_dim} entries (one per action component), got {quote(value)}"
        )
    if np.any(arr <= 0.0):
        raise ValueError(f"{owner}: action_scale entries must be > 0, got {quote(value)}")
    _check_magnitude(owner, "action_scale", arr, value, MAGNITUDE_LIMIT)
    return arr


#: Largest state dimension of an env (the n-integrator's chain, a linear system's or the obstacle task's space).
MAX_STATE_DIM = 64
#: Most sub-envs of a native vector env (each holds its own random generator and state rows).
MAX_NUM_ENVS = 65_536


def dimension(owner: str, name: str, value: Any, minimum: int, maximum: int | None = None) -> int:
    """Return ``value`` as an int in ``[minimum, maximum]``, or raise ``ValueError`` quoting it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{owner}: {name} must be an integer >= {minimum}, got {quote(value)}")
    if maximum is not None and value > maximum:
        raise ValueError(
            f"{owner}: {name} must be at most {maximum} (a documented limit), got {quote(value)}"
        )
    return int(value)


# ---------------------------------------------------------------------- magnitudes, integers, flags, actions
#: The largest magnitude accepted for a user-given state, position, scale, period or tolerance.
#: Sums and products of a few such numbers, and squared norms of vectors of them, stay far inside
#: the float64 range (about 1.8e308), so the envs never compute an overflow from finite input;
#: an open loop that grows past :data:`DIVERGENCE_LIMIT` ends its episode first.
MAGNITUDE_LIMIT = 1e30
#: An episode whose error norm passes this ends (truncated, ``info["diverged"] = True``): one more
#: step from there with inputs bounded by :data:`MAGNITUDE_LIMIT` still gives finite values.
DIVERGENCE_LIMIT = 1e60


def _check_magnitude(owner: str, name: str, arr: np.ndarray, value: Any, limit: float) -> None:
    if arr.size and float(np.max(np.abs(arr))) > limit:
        raise ValueError(
            f"{owner}: {name} entries must be at most {limit:g} in magnitude, got {quote(value)}"
        )


def step_coefficients(owner: str, what: str, values: Any, hint: str) -> np.ndarray:
    """Check the coefficients of a plant's exact one-period step; return them as float64.

    A state at most :data:`DIVERGENCE_LIMIT` and inputs at most
    :data:`MAGNITUDE_LIMIT` in magnitude, multiplied by coefficients at most
    :data:`MAGNITUDE_LIMIT`, give a next state and squared norms far inside
    the float64 range: a plant whose step has larger (or non-finite)
    coefficients would return inf or NaN from finite input, so it is refused.

    Parameters
    ----------
    owner : str
        The class or function checking (starts the message).
    what : str
        The parameters the step comes from, with their values (``"a = 1.0, dt = 400.0"``).
    values : array_like
        The step's coefficients (non-finite entries are allowed here and refused).
    hint : str
        What to change, appended to the message.

    Returns
    -------
    numpy.ndarray
        ``values`` as a float64 array.

    Raises
    ------
    ValueError
        If an entry is not finite or exceeds :data:`MAGNITUDE_LIMIT` in magnitude.
    """
    with np.errstate(all="ignore"):
        arr = np.asarray(values, dtype=np.float64)
        finite = bool(np.all(np.isfinite(arr)))
        largest = float(np.max(np.abs(arr))) if finite and arr.size else 0.0
    if not finite or largest > MAGNITUDE_LIMIT:
        size = "non-finite entries" if not finite else f"entries up to {largest:.3g}"
        raise ValueError(
            f"{owner}: {what} give an exact one-period step with {size} "
            f"(at most {MAGNITUDE_LIMIT:g} allowed, or steps leave float64); {hint}"
        )
    return arr


def bounded_array(
    owner: str, name: str, value: Any, shape: tuple[int, ...] | None = None, limit: float = MAGNITUDE_LIMIT
) -> np.ndarray:
    """:func:`finite_array` whose entries are at most ``limit`` in magnitude (default :data:`MAGNITUDE_LIMIT`)."""
    arr = finite_array(owner, name, value, shape)
    _check_magnitude(owner, name, arr, value, limit)
    return arr


def bounded_positive(owner: str, name: str, value: Any, limit: float = MAGNITUDE_LIMIT) -> float:
    """:func:`positive_float` in ``[1 / limit, limit]`` (default :data:`MAGNITUDE_LIMIT`).

    The floor keeps the number's reciprocal (``1 / dt`` of a frame rate, a rate over a
    tolerance) as far inside float64 as the number itself: ``dt = 2e-311`` made ``1 / dt``
    infinite.
    """
    v = positive_float(owner, name, value)
    if v > limit:
        raise ValueError(f"{owner}: {name} must be at most {limit:g}, got {quote(value)}")
    if v < 1.0 / limit:
        raise ValueError(f"{owner}: {name} must be at least {1.0 / limit:g}, got {quote(value)}")
    return v


def bounded_nonnegative(owner: str, name: str, value: Any, limit: float = MAGNITUDE_LIMIT) -> float:
    """A real number in ``[0, limit]`` (no bool, no string), or raise ``ValueError`` quoting it."""
    if not is_real_scalar(value) or not 0.0 <= float(value) <= limit:
        raise ValueError(f"{owner}: {name} must be a number >= 0 and at most {limit:g}, got {quote(value)}")
    return float(value)


def optional_integer(owner: str, name: str, value: Any, minimum: int) -> int | None:
    """``None``, or :func:`dimension` (an int >= ``minimum``, not a bool)."""
    return None if value is None else dimension(owner, name, value, minimum)


def boolean(owner: str, name: str, value: Any) -> bool:
    """A Python or NumPy bool (not a number, not a string), or raise ``ValueError`` quoting it."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{owner}: {name} must be True or False, got {quote(value)}")
    return bool(value)


def real_values(owner: str, name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as float64 of exactly ``shape``: real numbers only, no reshaping, no complex cast.

    For actions, whose shape is part of the contract: ``(1, 2)`` is not an
    action of shape ``(2,)``. Non-finite entries are left to the caller.

    Raises
    ------
    ValueError
        For bools, strings, complex numbers or objects, and for any other shape.
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: {name} must be numbers of shape {shape}, got {quote(value)}") from None
    if raw.dtype.kind not in "iuf" or _holds_bool_or_text(value):
        raise ValueError(
            f"{owner}: {name} must be real numbers (dtype {raw.dtype} refused), got {quote(value)}"
        )
    if raw.shape != shape:
        raise ValueError(f"{owner}: {name} must have shape {shape}, got shape {raw.shape}: {quote(value)}")
    return raw.astype(np.float64, copy=False)


def is_real_array_like(value: Any) -> bool:
    """Whether ``value`` is a number or a (nested) sequence/array of ints and floats only.

    Bools (also inside lists), strings, complex numbers and objects are not:
    NumPy would convert them to float silently.
    """
    if _holds_bool_or_text(value):
        return False
    try:
        return np.asarray(value).dtype.kind in "iuf"
    except (TypeError, ValueError):  # ragged input
        return False


def vector_seeds(owner: str, seed: Any, num_envs: int) -> list[int | None] | None:
    """The per-sub-env seeds of a vector env's ``reset(seed=...)``.

    ``seed`` is ``None``, an int >= 0 (sub-env ``i`` gets ``seed + i``, as
    :class:`gymnasium.vector.SyncVectorEnv`) or a list of ``num_envs`` ints >= 0
    or ``None``; bools and strings are refused.
    """
    message = (
        f"{owner}: seed must be an int >= 0 or a list of {num_envs} ints >= 0 (or None), got {quote(seed)}"
    )
    if seed is None:
        return None
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)) and seed >= 0:
        return [int(seed) + i for i in range(num_envs)]
    if isinstance(seed, (list, tuple)) and len(seed) == num_envs:
        if all(
            s is None or (isinstance(s, (int, np.integer)) and not isinstance(s, (bool, np.bool_)) and s >= 0)
            for s in seed
        ):
            return [None if s is None else int(s) for s in seed]
    raise ValueError(message)


def reset_options(owner: str, options: Any) -> Any:
    """Return the ``initial_state`` option (or None); reject unknown option keys."""
    if options is None:
        return None
    if not isinstance(options, dict):
        raise ValueError(f"{owner}: reset options must be a dict, got {quote(options)}")
    unknown = set(options) - {"initial_state"}
    if unknown:
        raise ValueError(
            f"{owner}: unknown reset option(s) {sorted(unknown)}; the only option is 'initial_state'"
        )
    return options.get("initial_state")


# ---------------------------------------------------------------------- names the controllers use
def real_float(owner: str, name: str, value: Any) -> float:
    """Return ``value`` as a finite float; refuse bools, strings, complex numbers and arrays of more than one entry.

    Raises
    ------
    ValueError
        Quoting ``value`` and naming ``name``.
    """
    if not is_real_scalar(value):
        raise ValueError(
            f"{owner}: {name} must be a real number (not a bool or a string), got {quote(value)}"
        )
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{owner}: {name} must be finite, got {quote(value)}")
    return v


#: A finite float > 0 (the same check the envs use).
positive_real = positive_float
#: A float64 array of finite real numbers, optionally of a given shape (the same check the envs use).
real_array = finite_array
