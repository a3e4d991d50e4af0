r"""Numerical checks of the paper's scalar finite-time results for :math:`\dot x = h(x)`.

* :func:`necessary_condition` - Theorem ``NC`` (label ``suf con``): an FTS origin needs
  :math:`\partial h/\partial x|_0 = -\infty`, checked from both sides.
* :func:`sufficient_condition` - Theorem ``NSC`` (label ``nec suf cond``): find
  :math:`k > 0`, :math:`0 < \alpha < 1` with :math:`\mathrm{sign}(x)h(x) \le -k|x|^\alpha` on a domain.
* :func:`settling_time` - Haimo's settling-time function :math:`T(p) = \int_p^0 dy/h(y)`,
  finite for every ``p`` exactly when the origin is finite-time stable (with :math:`x h(x) < 0`).

All three probe ``h`` on geometric grids that approach 0 over many decades
(``decades``, default 60) because the behaviour at 0 is what matters. They are
numerical judgements, not proofs: a property that shows only below
``radius * 10**-decades`` (or only in the last digits) is not seen. Each result
is a small frozen dataclass that carries the evidence it was decided on.

``h`` may be vectorized (called once on an array) or scalar (then called per point).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

ScalarField = Callable[[float], float]


def _evaluate(h: ScalarField, x: np.ndarray) -> np.ndarray:
    """``h`` at every point of ``x``: one vectorized call if ``h`` supports it, else a loop."""
    try:
        with np.errstate(all="ignore"):
            out = np.asarray(h(x), dtype=np.float64)  # type: ignore[arg-type]
        if out.shape == x.shape:
            return out
    except Exception:  # a scalar-only callable (math.*) raises on arrays; fall back to a loop
        pass
    return np.array([float(h(float(v))) for v in x])


def _probes(radius: float, decades: int, per_decade: int) -> np.ndarray:
    """Positive points ``radius * 10**(-j / per_decade)``, ``j = 0 .. decades * per_decade``, decreasing."""
    if not (math.isfinite(radius) and radius > 0.0):
        raise ValueError(f"radius must be a finite number > 0, got {radius!r}")
    if isinstance(decades, bool) or not isinstance(decades, int) or not 1 <= decades <= 290:
        raise ValueError(f"decades must be an integer in [1, 290], got {decades!r}")
    return radius * 10.0 ** (-np.arange(decades * per_decade + 1) / per_decade)


# ---------------------------------------------------------------------- Theorem NC
@dataclass(frozen=True)
class NecessaryConditionResult:
    """Outcome of :func:`necessary_condition`.

    Attributes
    ----------
    holds : bool
        The difference quotient :math:`h(x)/x` decreases without levelling off as
        :math:`x \\to 0` from both sides (numerically: slope :math:`\\to -\\infty`).
    holds_left, holds_right : bool
        The same per side.
    slope_left, slope_right : float
        :math:`h(x)/x` at the probe closest to 0 on each side.
    probes : ndarray
        The positive probe distances (the left side uses their negatives).
    quotients_left, quotients_right : ndarray
        :math:`h(x)/x` at the probes.
    """

    holds: bool
    holds_left: bool
    holds_right: bool
    slope_left: float
    slope_right: float
    probes: np.ndarray = field(repr=False)
    quotients_left: np.ndarray = field(repr=False)
    quotients_right: np.ndarray = field(repr=False)


def _diverges_down(q: np.ndarray, decay_ratio: float) -> bool:
    """``q`` (ordered toward 0) strictly decreases and its decrements do not die out geometrically."""
    if not np.all(np.isfinite(q)):
        return bool(np.all(np.isfinite(q[:-1])) and q[-1] == -np.inf)
    d = q[:-1] - q[1:]  # decrements, > 0 when decreasing toward 0
    if not np.all(d > 0.0):
        return False
    per_block = max(1, len(d) // 10)
    first, last = d[:per_block].mean(), d[-per_block:].mean()
    return bool(last >= decay_ratio * first)


def necessary_condition(
    h: ScalarField, radius: float = 1.0, decades: int = 60, decay_ratio: float = 1e-3
) -> NecessaryConditionResult:
    r"""Check Theorem ``NC``: :math:`\partial h/\partial x \to -\infty` at 0, from both sides.

    With :math:`h(0) = 0` the slope at 0 is the limit of :math:`q(x) = h(x)/x`. ``q``
    is evaluated at ``x = +-radius * 10**-j`` (10 points per decade). A side passes
    when ``q`` strictly decreases toward 0 and its decrements in the last tenth of
    the probes are at least ``decay_ratio`` times those in the first tenth: a
    differentiable ``h`` has :math:`q(x) = h'(0) + O(x^\gamma)` whose decrements
    shrink like :math:`10^{-\gamma j}`, while :math:`-k|x|^{\alpha-1}` grows and the
    paper's counterexample's :math:`-2\sqrt{\ln(x_0/|x|)}` decreases slowly without bound.

    Parameters
    ----------
    h : callable
        The scalar vector field.
    radius : float
        Largest probe distance.
    decades : int
        Number of decades probed below ``radius``.
    decay_ratio : float
        Threshold of the levelling-off test.

    Returns
    -------
    NecessaryConditionResult
    """
    x = _probes(radius, decades, 10)
    q_right = _evaluate(h, x) / x
    q_left = _evaluate(h, -x) / (-x)
    right, left = _diverges_down(q_right, decay_ratio), _diverges_down(q_left, decay_ratio)
    return NecessaryConditionResult(
        holds=left and right,
        holds_left=left,
        holds_right=right,
        slope_left=float(q_left[-1]),
        slope_right=float(q_right[-1]),
        probes=x,
        quotients_left=q_left,
        quotients_right=q_right,
    )


# ---------------------------------------------------------------------- Theorem NSC
@dataclass(frozen=True)
class SufficientConditionResult:
    r"""Outcome of :func:`sufficient_condition`.

    Attributes
    ----------
    found : bool
        Whether some :math:`k > 0`, :math:`0 < \alpha < 1` satisfy
        :math:`\mathrm{sign}(x)h(x) \le -k|x|^\alpha` at every probe of the domain.
    k, alpha : float or None
        The certificate: the smallest feasible :math:`\alpha` (to ``exponent_tol``)
        and the largest :math:`k` for it on the probes; ``None`` when none was found.
    domain : tuple of float
        ``(-radius, radius)``.
    reason : str
        Why none was found, or ``""``.
    """

    found: bool
    k: float | None
    alpha: float | None
    domain: tuple[float, float]
    reason: str = ""


def _limit_exponent(x: np.ndarray, m: np.ndarray, per_decade: int) -> float:
    r"""Extrapolated limit of the local exponent :math:`d\ln m / d\ln x` as :math:`x \to 0`.

    The exponent is taken per decade on the probes below ``radius * 10**-(decades/2)``
    and fitted as :math:`a + b/L + c/L^2`, :math:`L = \ln(1/x)`; ``a`` is returned. A pure
    power :math:`|x|^\alpha` gives ``alpha`` exactly; a logarithmic correction
    (:math:`|x|\sqrt{\ln(x_0/|x|)}`, the paper's counterexample) goes into the ``b, c`` terms.
    """
    xd, md = x[::per_decade], m[::per_decade]
    lx, lm = np.log(xd), np.log(md)
    expo = (lm[:-1] - lm[1:]) / (lx[:-1] - lx[1:])
    L = -0.5 * (lx[:-1] + lx[1:])
    half = len(expo) // 2
    design = np.stack([np.ones(len(expo) - half), 1.0 / L[half:], 1.0 / L[half:] ** 2], axis=1)
    coef = np.linalg.lstsq(design, expo[half:], rcond=None)[0]
    return float(coef[0])


def sufficient_condition(
    h: ScalarField, radius: float = 1.0, decades: int = 280, exponent_tol: float = 1e-6
) -> SufficientConditionResult:
    r"""Search a certificate of Theorem ``NSC``: :math:`\mathrm{sign}(x)h(x) \le -k|x|^\alpha` on ``[-radius, radius]``.

    Near 0 the inequality is decided by the exponent of the margin
    :math:`m(x) = -\mathrm{sign}(x)h(x)`: with :math:`m \approx |x|^{p}` it holds for
    :math:`\alpha \ge p` and fails for :math:`\alpha < p` (then :math:`m/|x|^\alpha \to 0`).
    The limit exponent :math:`p_\infty` is extrapolated from the local exponents
    over the probes (20 per decade, ``decades`` decades toward 0, both sides; see
    :func:`_limit_exponent`), so that slowly varying factors such as
    :math:`\sqrt{\ln(1/|x|)}` are not mistaken for a smaller exponent. A certificate
    exists when :math:`p_\infty < 1 -` ``exponent_tol``; it is
    :math:`\alpha = \max(p_\infty, 0) +` ``exponent_tol`` and the largest ``k`` that
    satisfies the inequality at every probe of the domain (a geometric grid toward 0
    and a uniform grid). Exponents within ``exponent_tol`` of 1 are reported as
    not found: within the float range they cannot be told from 1.

    Parameters
    ----------
    h : callable
    radius : float
        Half-width of the domain ``D``.
    decades : int
        Decades probed toward 0 (at most 290).
    exponent_tol : float
        Resolution on the exponent.

    Returns
    -------
    SufficientConditionResult
    """
    per_decade = 20
    geo = _probes(radius, decades, per_decade)
    x = np.concatenate([geo, np.linspace(radius, 0.0, 201)[1:-1]])
    x = np.concatenate([x, -x])
    margin = -np.sign(x) * _evaluate(h, x)  # must be >= k |x|^alpha > 0
    domain = (-float(radius), float(radius))
    ok = np.isfinite(margin) & (margin > 0.0)
    if not np.all(ok):
        bad = float(x[~ok][0])
        value = float(_evaluate(h, np.array([bad]))[0])
        return SufficientConditionResult(
            False, None, None, domain, f"x h(x) < 0 fails at x = {bad!r} (h = {value!r})"
        )
    n_geo, half = len(geo), len(x) // 2
    p_inf = max(
        _limit_exponent(geo, margin[:n_geo], per_decade),
        _limit_exponent(geo, margin[half : half + n_geo], per_decade),
    )
    if p_inf >= 1.0 - exponent_tol:
        return SufficientConditionResult(
            False,
            None,
            None,
            domain,
            f"the margin -sign(x) h(x) vanishes like |x|^p with p -> {p_inf:.9g} at the origin, not below 1 - {exponent_tol:g}: "
            "no alpha < 1 works",
        )
    alpha = max(p_inf, 0.0) + exponent_tol
    k = float(np.min(margin / np.abs(x) ** alpha))
    return SufficientConditionResult(True, k, alpha, domain)


# ---------------------------------------------------------------------- Haimo's T(p)
@dataclass(frozen=True)
class SettlingTimeResult:
    r"""Outcome of :func:`settling_time`.

    Attributes
    ----------
    p : float
        Initial condition.
    T : float
        :math:`\int_p^0 dy/h(y)`, or ``inf`` when the integral diverges.
    converged : bool
        Whether the integral was judged convergent.
    partial : float
        The integral over the probed range ``|y| >= |p| e^{-S}``.
    tail : float
        The estimated rest (0 when divergent).
    tail_rate : float
        Exponential decay rate of the integrand in :math:`s` at the end of the range
        (:math:`1-\alpha` for :math:`h = -k\,\mathrm{sign}(x)|x|^\alpha`).
    reason : str
    """

    p: float
    T: float
    converged: bool
    partial: float
    tail: float
    tail_rate: float
    reason: str = ""


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(20)


def settling_time(
    h: ScalarField, p: float, y_min: float = 1e-300, rate_ratio: float = 0.9
) -> SettlingTimeResult:
    r"""Haimo's settling-time function :math:`T(p) = \int_p^0 dy/h(y)`, with divergence reported as ``inf``.

    Substituting :math:`y = p e^{-s}`,

    .. math:: T(p) = \int_0^\infty \frac{p e^{-s}}{-h(p e^{-s})}\, ds,

    a positive integrand when :math:`y h(y) < 0`. It is integrated by 20-point
    Gauss-Legendre on unit intervals up to :math:`S = \ln(|p|/y_{min})` (where
    ``y`` reaches ``y_min``). The tail is judged from the integrand's local decay rate
    :math:`\gamma(s) = -d\ln f/ds` on the last ten units and ten units around
    :math:`S/2`: an exponential tail (:math:`\gamma` positive and steady,
    :math:`\gamma(S) \ge` ``rate_ratio`` :math:`\gamma(S/2)`) converges and adds
    :math:`f(S)/\gamma`; a decay rate that vanishes (:math:`\gamma \propto 1/s`, as for the paper's
    counterexample, whose integrand is :math:`1/(2\sqrt{\ln(x_0/p)+s})`) or is 0
    (Lipschitz :math:`h`) diverges. Integrands that decay slower than
    exponentially but still integrably (e.g. :math:`e^{-\sqrt s}`) are reported as
    divergent: beyond the float range the two cannot be told apart.

    Parameters
    ----------
    h : callable
    p : float
        Initial condition (any sign); ``T(0) = 0``.
    y_min : float
        Smallest ``|y|`` probed.
    rate_ratio : float
        Steadiness threshold of the tail test.

    Returns
    -------
    SettlingTimeResult
    """
    p = float(p)
    if not math.isfinite(p):
        raise ValueError(f"settling_time: p must be finite, got {p!r}")
    if p == 0.0:
        return SettlingTimeResult(p, 0.0, True, 0.0, 0.0, math.inf)
    S = math.ceil(math.log(abs(p) / y_min))
    if S < 40:
        raise ValueError(
            f"settling_time: |p| = {abs(p)!r} is too close to y_min = {y_min!r} to judge the tail"
        )
    s = (np.arange(S)[:, None] + 0.5 * (_GL_NODES[None, :] + 1.0)).ravel()
    y = p * np.exp(-s)
    hy = _evaluate(h, y)
    with np.errstate(all="ignore"):
        f = y / -hy
    if not np.all(np.isfinite(f)) or np.any(f <= 0.0):
        bad = y[~(np.isfinite(f) & (f > 0.0))][0]
        return SettlingTimeResult(
            p,
            math.inf,
            False,
            math.inf,
            0.0,
            0.0,
            f"y h(y) < 0 fails at y = {bad!r}: the origin is not reached from p",
        )
    pieces = (f.reshape(S, -1) * (0.5 * _GL_WEIGHTS)).sum(axis=1)
    partial = float(pieces.sum())

    def rate(s_end: float) -> float:
        ends = np.array([s_end - 10.0, s_end])
        fe = y_fn(ends)
        return float(-(math.log(fe[1]) - math.log(fe[0])) / 10.0)

    def y_fn(ss: np.ndarray) -> np.ndarray:
        yy = p * np.exp(-ss)
        return yy / -_evaluate(h, yy)

    gamma_end, gamma_mid = rate(float(S)), rate(0.5 * S)
    if gamma_end > 0.0 and gamma_end >= rate_ratio * gamma_mid:
        tail = float(y_fn(np.array([float(S)]))[0]) / gamma_end
        return SettlingTimeResult(p, partial + tail, True, partial, tail, gamma_end)
    return SettlingTimeResult(
        p,
        math.inf,
        False,
        partial,
        0.0,
        gamma_end,
        f"the integrand's decay rate in s vanishes (gamma = {gamma_mid:.3g} at s = {S / 2:.0f}, {gamma_end:.3g} at s = {S}): "
        "the integral diverges, the origin is not reached in finite time",
    )


__all__ = [
    "NecessaryConditionResult",
    "SufficientConditionResult",
    "SettlingTimeResult",
    "necessary_condition",
    "sufficient_condition",
    "settling_time",
]
