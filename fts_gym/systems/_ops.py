"""Two arithmetic back ends for the one implementation of each system's physics.

Every physics function in :mod:`fts_gym.systems` is written once, against a
small namespace ``ops`` of elementwise operations. Components of a state are
passed separately (structure of arrays): Python floats for a single env, 1-D
float64 arrays of length ``num_envs`` for a vector env.

* :data:`SCALAR` works on Python floats with :mod:`math`; a single env step costs
  a few microseconds because no NumPy array is created on the hot path.
* :data:`ARRAY` works on NumPy arrays; a vector env steps thousands of systems
  with one ufunc call per operation.

Only operations that are correctly rounded (``+ - * /``, ``sqrt``) or that were
checked to agree bitwise between :mod:`math` and NumPy (``sin``, ``cos``) are
offered, so that a vector env and a loop of single envs produce identical bits.
``cos_given_sin`` is ``sqrt((1 - s)(1 + s))`` for ``|z| < pi/4`` (where it is
accurate to an ulp or two, and ten times cheaper than ``cos`` on arrays).
``pow``, ``exp`` and ``log`` are deliberately absent: NumPy's SIMD versions
differ from libm in the last ulp on some CPUs.

Where the two front ends need different code for the same quantity (an
indicator is a branch on floats and a cast on arrays), the difference is a
method of the back end, so the shared transition (:meth:`fts_gym.envs.base.FiniteTimeEnv._transition`)
never branches on which back end it runs on. The speed-motivated special
cases live here, each once, with its reason: the planar (two-component)
kernels below, and the unrolled clip of one or two action components.
One more trick is shared by the physics modules: a temporary that a line has
just created is updated with augmented assignments (``x += y``), which run in
place on arrays and are the plain operation on floats. The operations and
their order stay those of the formula (``a + b == b + a`` in IEEE 754), so the
bits do not change; at ``num_envs = 4096`` a fresh array can cost about as much
as the arithmetic filling it, so this is a large part of a vector step's speed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

QUARTER_TURN = math.pi / 4


class ScalarOps:
    """Elementwise operations on Python floats."""

    name = "scalar"
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    sqrt = staticmethod(math.sqrt)
    sqrt_owned = sqrt  # see ArrayOps.sqrt_owned

    @staticmethod
    def sinc(z: float) -> float:
        """Unnormalized sinc, ``sin(z) / z`` with the limit 1 at 0."""
        return 1.0 if z == 0.0 else math.sin(z) / z

    @staticmethod
    def sinc_given_sin(z: float, sin_z: float) -> float:
        """``sin(z) / z`` from a known ``sin(z)``, with the limit 1 at 0."""
        return 1.0 if z == 0.0 else sin_z / z

    @staticmethod
    def cos_given_sin(z: float, sin_z: float) -> float:
        """``cos(z)`` from ``sin(z)`` where that is accurate (``|z| < pi/4``), else ``cos(z)``."""
        if -QUARTER_TURN < z < QUARTER_TURN:
            return math.sqrt((1.0 - sin_z) * (1.0 + sin_z))
        return math.cos(z)

    @staticmethod
    def cos_given_small_sin(sin_z: float) -> float:
        """``cos(z)`` from ``sin(z)`` for a ``z`` known in advance to satisfy ``|z| < pi/4``."""
        return math.sqrt((1.0 - sin_z) * (1.0 + sin_z))

    @staticmethod
    def clip_scale(values: list[float], scale: tuple[float, ...]) -> tuple[float, list[float], bool]:
        """Clip each value to [-1, 1] and multiply by its scale.

        Returns ``(effort, scaled, whether clipping changed any)``, the effort being
        :func:`squared_norm` of the clipped values (the reward's ``||a||^2``).
        One and two components (every default env) are unrolled: this runs once per single-env step.
        """
        m = len(values)
        if m == 2:
            a, b = values
            ca = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
            cb = -1.0 if b < -1.0 else (1.0 if b > 1.0 else b)
            return ca * ca + cb * cb, [ca * scale[0], cb * scale[1]], ca != a or cb != b
        if m == 1:
            a = values[0]
            ca = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
            return ca * ca, [ca * scale[0]], ca != a
        clipped = [-1.0 if v < -1.0 else (1.0 if v > 1.0 else v) for v in values]
        return squared_norm(clipped), [c * s for c, s in zip(clipped, scale)], clipped != values

    @staticmethod
    def positive_part(v: float) -> float:
        """``max(0, v)`` as ``np.maximum(0.0, v)`` computes it (``-0.0`` gives ``0.0``, NaN stays NaN)."""
        return 0.0 if 0.0 >= v else v

    @staticmethod
    def indicators(a: bool, b: bool) -> tuple[float, float]:
        """``(1.0 if a else 0.0, 1.0 if b else 0.0)``: a step's cost and collision as numbers."""
        return (1.0 if a else 0.0), (1.0 if b else 0.0)

    @staticmethod
    def root(v: float, n: int) -> float:
        """``v ** (1 / n)``, as ``sqrt`` for ``n = 2`` (correctly rounded, so equal on both back ends)."""
        return math.sqrt(v) if n == 2 else v ** (1.0 / n)

    @staticmethod
    def minimum(values: list[float]) -> float:
        """The smallest of ``values`` (exact: a comparison, no rounding)."""
        return min(values)

    @staticmethod
    def ordered(keys: list[float], fields: list[list[float]]) -> list[list[float]]:
        """``fields`` reordered by increasing ``keys``; ties keep their order (a stable sort, as :meth:`ArrayOps.ordered`)."""
        return [fields[i] for i in sorted(range(len(keys)), key=keys.__getitem__)]


class ArrayOps:
    """Elementwise operations on NumPy float64 arrays of equal shape."""

    name = "array"
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def sqrt_owned(v: np.ndarray) -> np.ndarray:
        """``sqrt(v)`` written over ``v``, a temporary the caller owns (one allocation fewer)."""
        return np.sqrt(v, out=v)

    @staticmethod
    def sinc(z: np.ndarray) -> np.ndarray:
        """Unnormalized sinc, ``sin(z) / z`` with the limit 1 at 0."""
        return ArrayOps.sinc_given_sin(z, np.sin(z))

    @staticmethod
    def sinc_given_sin(z: np.ndarray, sin_z: np.ndarray) -> np.ndarray:
        """``sin(z) / z`` from a known ``sin(z)``, with the limit 1 at 0."""
        zero = z == 0.0
        if zero.any():
            return np.where(zero, 1.0, sin_z / np.where(zero, 1.0, z))
        return sin_z / z

    @staticmethod
    def cos_given_sin(z: np.ndarray, sin_z: np.ndarray) -> np.ndarray:
        """``cos(z)`` from ``sin(z)`` where that is accurate (``|z| < pi/4``), else ``cos(z)``."""
        out = ArrayOps.cos_given_small_sin(sin_z)
        wide = ~((z > -QUARTER_TURN) & (z < QUARTER_TURN))
        if wide.any():
            out[wide] = np.cos(z[wide])
        return out

    @staticmethod
    def cos_given_small_sin(sin_z: np.ndarray) -> np.ndarray:
        """``cos(z)`` from ``sin(z)`` for ``z`` known in advance to satisfy ``|z| < pi/4`` (no range test)."""
        out = 1.0 - sin_z  # then in place: the same operations as sqrt((1 - s)(1 + s)), one allocation
        out *= 1.0 + sin_z
        return np.sqrt(out, out=out)

    @staticmethod
    def clip_scale(
        values: list[np.ndarray] | np.ndarray, scale: tuple[float, ...]
    ) -> tuple[np.ndarray, Any, np.ndarray]:
        """Clip each component to [-1, 1] and multiply by its scale: as :meth:`ScalarOps.clip_scale`.

        ``values`` may be a list of rows or one 2-D array (a row per component),
        which clips and compares in one ufunc call each instead of one per component;
        then ``scaled`` is a 2-D array too (a row per component).
        """
        if isinstance(values, np.ndarray):
            # One pass, the same values as minimum(maximum(.)); the method has the least overhead.
            block = values.clip(-1.0, 1.0)
            scaled = np.empty_like(block)  # one block, so that the caller can report it without a copy
            for row, c, s in zip(scaled, block, scale):
                np.multiply(c, s, out=row)
            changed = block != values
            saturated = changed[0] | changed[1] if len(changed) == 2 else changed.any(axis=0)
            return squared_norm(block), scaled, saturated
        clipped = [np.minimum(np.maximum(v, -1.0), 1.0) for v in values]
        changed = clipped[0] != values[0]
        for c, v in zip(clipped[1:], values[1:]):
            changed = changed | (c != v)
        return squared_norm(clipped), [c * s for c, s in zip(clipped, scale)], changed

    @staticmethod
    def positive_part(v: np.ndarray) -> np.ndarray:
        """``max(0, v)`` elementwise."""
        return np.maximum(0.0, v)

    @staticmethod
    def indicators(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``a`` and ``b`` (bool arrays) as float64 0/1 arrays."""
        return a.astype(np.float64), b.astype(np.float64)

    @staticmethod
    def root(v: np.ndarray, n: int) -> np.ndarray:
        """``v ** (1 / n)``: ``sqrt`` for ``n = 2`` (bitwise equal to :meth:`ScalarOps.root`); NumPy's power
        otherwise, whose SIMD result need not match libm's ``pow`` (so callers keep ``n != 2`` on arrays)."""
        return np.sqrt(v) if n == 2 else v ** (1.0 / n)

    @staticmethod
    def minimum(values: list[np.ndarray]) -> np.ndarray:
        """The elementwise smallest of ``values`` (exact)."""
        return np.minimum.reduce(values)

    @staticmethod
    def ordered(keys: list[np.ndarray], fields: list[list[np.ndarray]]) -> list[list[np.ndarray]]:
        """Per element, ``fields`` reordered by increasing ``keys`` (a stable sort: the permutation :meth:`ScalarOps.ordered` takes)."""
        order = np.argsort(np.stack(np.broadcast_arrays(*keys)), axis=0, kind="stable")
        columns = [
            np.take_along_axis(np.stack(np.broadcast_arrays(*column)), order, axis=0)
            for column in zip(*fields)
        ]
        return [[column[j] for column in columns] for j in range(len(keys))]


SCALAR = ScalarOps()
ARRAY = ArrayOps()


# ---------------------------------------------------------------------- small-vector kernels
# Vectors are lists of components (floats or equal-length arrays). The planar case (two
# components: every default env) is unrolled here, and only here: a single-env step runs
# these a few times, and the unrolled form skips building an iterator and a list per call
# (about half the cost at n = 2). The unrolled and the general form do the same operations
# in the same order, so they give the same bits (tests/test_systems.py checks both).


def difference(a: Sequence[Any], b: Sequence[Any]) -> list[Any]:
    """Components of ``a - b``."""
    if len(a) == 2:
        return [a[0] - b[0], a[1] - b[1]]
    return [x - y for x, y in zip(a, b, strict=True)]


def add_scaled(x: Sequence[Any], s: Any, v: Sequence[Any]) -> list[Any]:
    """Components of ``x + s v`` (each ``x_i + s * v_i``; the planar case adds in place on arrays)."""
    if len(x) == 2:
        first, second = s * v[0], s * v[1]
        first += x[0]
        second += x[1]
        return [first, second]
    return [xi + s * vi for xi, vi in zip(x, v, strict=True)]


def subtract_scaled(x: Sequence[Any], s: Any, v: Sequence[Any]) -> list[Any]:
    """Components of ``x - s v`` (each ``x_i - s * v_i``)."""
    if len(x) == 2:
        return [x[0] - s * v[0], x[1] - s * v[1]]
    return [xi - s * vi for xi, vi in zip(x, v, strict=True)]


def dot(a: Sequence[Any], b: Sequence[Any]) -> Any:
    """``sum_i a_i b_i``, accumulated left to right (not BLAS: the same bits for any batch size)."""
    total = a[0] * b[0]  # a fresh value, so each += below runs in place on arrays
    if len(a) == 2:
        total += a[1] * b[1]
        return total
    for x, y in zip(a[1:], b[1:], strict=True):
        total += x * y
    return total


def squared_norm(components: Sequence[Any] | np.ndarray) -> Any:
    """Sum of squares of the components, accumulated left to right.

    A fixed order (not ``np.sum``, whose pairwise summation depends on the array
    layout) keeps single and vector envs bitwise identical.
    """
    total = components[0] * components[0]  # a fresh value, so each += below runs in place on arrays
    n = len(components)
    if n == 2:
        total += components[1] * components[1]
    elif n > 2:
        for c in components[1:]:
            total += c * c
    return total


def norm(components: Sequence[Any], ops: Any) -> Any:
    """Euclidean norm of a vector given by its components."""
    return ops.sqrt_owned(squared_norm(components))
