r"""Wide-range floats: ``m * 2**e`` with a float64 mantissa and an unbounded exponent.

The canonical-form expert's Taylor coefficients are polynomials of degree up to
``n`` in the state (:mod:`fts_gym.controllers.canonical`), so for large states
their products leave the float64 range although the input they add up to may
not (or does, but has a definite sign): the plain float64 evaluation then gives
``inf - inf = nan``. :class:`Wide` evaluates the same recurrence with the
exponent kept apart (:func:`numpy.frexp` normalization: ``0.5 <= |m| < 1``, or
``m = 0``), so no intermediate overflows or underflows; :meth:`Wide.to_float`
rounds the result back, to ``+-inf`` only where the exact value exceeds the
float64 range. Sums, products and quotients carry the float64 relative error of
their mantissas; :meth:`Wide.sig_power` splits :math:`\alpha e` into an integer
and a fraction, so its relative error grows with ``|e|`` (``|e| <= 4096``
gives <= 1e-12).

It is used only where the float64 evaluation is not finite, so results for
ordinary inputs are the float64 ones, bit for bit. The helpers :func:`sig_power_of`,
:func:`regular_inverse` and :func:`stack_columns` dispatch between ndarrays (the
float64 expressions, unchanged) and :class:`Wide`, so that the recurrence is
written once.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Exponent stored for zeros (far below every real exponent; kept finite so that differences stay finite).
_ZERO_EXP = -1e300
#: Shifts beyond this many binary digits make a mantissa 0 (float64 has 1074 below 1).
_MAX_SHIFT = 2200


class Wide:
    """An array of numbers ``m * 2**e`` (``0.5 <= |m| < 1`` or ``m = 0``) closed under ``+ - * /``.

    Parameters
    ----------
    m, e : ndarray
        Mantissas and (integer-valued float64) exponents; normalized on construction.
    """

    __array_ufunc__ = None  # NumPy binary operators defer to Wide's reflected methods
    __slots__ = ("m", "e")

    def __init__(self, m: np.ndarray, e: np.ndarray) -> None:
        mant, de = np.frexp(np.asarray(m, dtype=np.float64))
        self.m = mant
        self.e = np.where(mant == 0.0, _ZERO_EXP, np.asarray(e, dtype=np.float64) + de)

    @classmethod
    def of(cls, x: Any) -> Wide:
        """``x`` (a Wide, an array or a number) as a :class:`Wide`."""
        if isinstance(x, Wide):
            return x
        return cls(np.asarray(x, dtype=np.float64), np.zeros(np.shape(x)))

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.m.shape)

    def __getitem__(self, index: Any) -> Wide:
        return Wide(self.m[index], self.e[index])

    def __neg__(self) -> Wide:
        return Wide(-self.m, self.e)

    def __add__(self, other: Any) -> Wide:
        b = Wide.of(other)
        top = np.maximum(self.e, b.e)
        shift_a = np.clip(self.e - top, -_MAX_SHIFT, 0.0).astype(np.int32)
        shift_b = np.clip(b.e - top, -_MAX_SHIFT, 0.0).astype(np.int32)
        return Wide(np.ldexp(self.m, shift_a) + np.ldexp(b.m, shift_b), top)

    __radd__ = __add__

    def __sub__(self, other: Any) -> Wide:
        return self + (-Wide.of(other))

    def __rsub__(self, other: Any) -> Wide:
        return Wide.of(other) + (-self)

    def __mul__(self, other: Any) -> Wide:
        b = Wide.of(other)
        return Wide(self.m * b.m, self.e + b.e)

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> Wide:
        b = Wide.of(other)
        return Wide(self.m / b.m, self.e - b.e)

    def __rtruediv__(self, other: Any) -> Wide:
        return Wide.of(other) / self

    def sig_power(self, alpha: float) -> Wide:
        r""":math:`\mathrm{sign}(x)|x|^\alpha` for ``alpha > 0``: :math:`|m|^\alpha\, 2^{f}\, 2^{I}`, :math:`\alpha e = I + f`."""
        scaled = alpha * self.e
        whole = np.floor(scaled)
        mant = np.sign(self.m) * np.abs(self.m) ** alpha * np.exp2(scaled - whole)
        return Wide(mant, np.where(self.m == 0.0, 0.0, whole))

    def to_float(self) -> np.ndarray:
        """Round to float64: ``+-inf`` where the value exceeds the range, 0 below it; never NaN."""
        with np.errstate(over="ignore", under="ignore"):
            return np.ldexp(self.m, np.clip(self.e, -_MAX_SHIFT, _MAX_SHIFT).astype(np.int32))

    @staticmethod
    def where(condition: np.ndarray, a: Any, b: Any) -> Wide:
        """Elementwise ``a`` where ``condition`` else ``b``."""
        wa, wb = Wide.of(a), Wide.of(b)
        return Wide(np.where(condition, wa.m, wb.m), np.where(condition, wa.e, wb.e))


def sig_power_of(s: Any, alpha: float) -> Any:
    """``sign(s)|s|^alpha`` of an ndarray (the float64 expression) or of a :class:`Wide`."""
    if isinstance(s, Wide):
        return s.sig_power(alpha)
    return np.sign(s) * np.abs(s) ** alpha


def abs_of(s: Any) -> Any:
    """``|s|`` of an ndarray or of a :class:`Wide`."""
    if isinstance(s, Wide):
        return Wide(np.abs(s.m), s.e)
    return np.abs(s)


def regular_inverse(s: Any, threshold: float, reach: Any = None) -> tuple[Any, np.ndarray]:
    """``(1/s where regular else 0, the mask regular)`` for an ndarray or a :class:`Wide`.

    Regular means ``|s| > threshold`` and, when ``reach`` (an ndarray or a :class:`Wide`
    of the shape of ``s``) is given, also ``|s| > reach``.
    """
    if isinstance(s, Wide):
        regular = np.abs(s.to_float()) > threshold
        if reach is not None:  # the sign of |s| - reach, without rounding either to float64
            regular &= (abs_of(s) - Wide.of(reach)).m > 0.0
        return Wide.where(regular, 1.0 / Wide.where(regular, s, 1.0), 0.0), regular
    regular = np.abs(s) > threshold
    if reach is not None:
        regular &= np.abs(s) > reach
    return np.where(regular, 1.0 / np.where(regular, s, 1.0), 0.0), regular


def stack_columns(columns: list[Any]) -> Any:
    """``np.stack(columns, axis=1)`` for ndarrays or :class:`Wide` columns."""
    if any(isinstance(c, Wide) for c in columns):
        wide = [Wide.of(c) for c in columns]
        return Wide(np.stack([c.m for c in wide], axis=1), np.stack([c.e for c in wide], axis=1))
    return np.stack(columns, axis=1)
