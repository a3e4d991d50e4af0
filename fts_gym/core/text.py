"""Labels and numbers as text: the one env-name helper and the one number formatter.

Used by the evaluation reports, training's run directories and the bench
tables. Standard library only; it sits below every other fts_gym module.
"""

from __future__ import annotations

import math

#: SI prefixes of :func:`format_number` with ``si=True``, largest first.
_SI_PREFIXES: tuple[tuple[float, str], ...] = ((1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "u"))


def short_name(env_id: str) -> str:
    """The env id without its namespace, for directory names and table labels.

    Examples
    --------
    >>> short_name("fts_gym/LinearSystem-v0")
    'LinearSystem-v0'
    >>> short_name("Pendulum-v1")
    'Pendulum-v1'
    """
    return env_id.split("/")[-1]


def format_number(
    x: float | None, digits: int = 3, *, digits_from_one: int | None = None, si: bool = False
) -> str:
    """A number for a table cell: ``digits`` significant digits, ``-`` when it is not a finite number.

    Parameters
    ----------
    x : float or None
        The number; ``None``, NaN and +-inf are written ``-`` (not defined).
    digits : int
        Significant digits (``g`` format).
    digits_from_one : int, optional
        Significant digits for ``|x| >= 1`` (default ``digits``): tables of
        times keep ``12.35`` apart from ``12.3``.
    si : bool
        Scale by an SI prefix (``M``, ``k``, none, ``m``, ``u``) so that the
        mantissa lies in ``[1, 1000)`` (rates, times per step). Without it,
        numbers with ``|x| >= 1e4`` or ``0 < |x| < 1e-3`` are written in
        scientific notation with three significant digits, and so are those
        that ``digits`` significant digits cannot write without an exponent
        (``1234.5`` with 3 digits is ``1.23e+03``).

    Examples
    --------
    >>> format_number(0.0123), format_number(12.345, digits_from_one=4), format_number(2.5e-7)
    ('0.0123', '12.35', '2.50e-07')
    >>> format_number(float("nan")), format_number(24.54e6, si=True), format_number(3.8e-6, si=True)
    ('-', '24.5M', '3.8u')
    """
    if x is None or not math.isfinite(x):
        return "-"
    if si:
        if x == 0:
            return "0"
        scale, prefix = next(((s, p) for s, p in _SI_PREFIXES if abs(x) >= s), _SI_PREFIXES[-1])
        return _significant(x / scale, digits) + prefix
    if x != 0 and (abs(x) >= 1e4 or abs(x) < 1e-3):
        return f"{x:.2e}"
    return _significant(x, digits_from_one if abs(x) >= 1 and digits_from_one is not None else digits)


def _significant(x: float, digits: int) -> str:
    """``x`` with ``digits`` significant digits (``g``); where ``g`` needs an exponent, all digits are kept."""
    text = f"{x:.{digits}g}"
    return f"{x:.{digits - 1}e}" if "e" in text else text
