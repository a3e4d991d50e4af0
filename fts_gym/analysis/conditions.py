r"""Numerical checks of the paper's scalar finite-time results for :math:`\dot x = h(x)`.

* :func:`necessary_condition` - Theorem ``NC`` (label ``suf con``): an FTS origin needs
  :math:`\partial h/\partial x|_0 = -\infty`, checked from both sides.
* :func:`sufficient_condition` - Theorem ``NSC`` (label ``nec suf cond``): find
  :math:`k > 0`, :math:`0 < \alpha < 1` with :math:`\mathrm{sign}(x)h(x) \le -k|x|^\alpha` on a domain.
* :func:`settling_time_function` - Haimo's settling-time function :math:`T(p) = \int_p^0 dy/h(y)`,
  finite for every ``p`` exactly when the origin is finite-time stable (with :math:`x h(x) < 0`).

All three work in the log coordinate :math:`L = \ln(1/|x|)` and probe ``h`` over many
decades toward 0 (down to about ``1e-300``), because the behaviour at 0 is what
matters. They are numerical judgements, not proofs: ``h`` is a black box known only at
floating-point arguments, so a property that shows only below about ``1e-300`` is not
seen, and factors that vary like iterated logarithms cannot be told from constants.
Where a limit beyond the float range is needed (the tail of :math:`T(p)`, the trend of
a certificate's ratio) the module says which model it extrapolates with. Each result
is a small frozen dataclass that carries the evidence it was decided on.

``h`` may be vectorized (called once on an array) or scalar (then called per point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fts_gym.analysis.fields import ScalarField, evaluate_field, probe_points


# ---------------------------------------------------------------------- Theorem NC
@dataclass(frozen=True)
class NecessaryConditionResult:
    """Outcome of :func:`necessary_condition`.

    Attributes
    ----------
    holds : bool
        The difference quotient :math:`h(x)/x` tends to :math:`-\\infty` as
        :math:`x \\to 0` from both sides (numerically: its upper envelope keeps falling).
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
    r"""Whether ``q`` (ordered toward 0) tends to :math:`-\infty`, judged on its upper envelope.

    :math:`q \to -\infty` means :math:`E_j = \sup_{i \ge j} q_i` (the supremum of ``q`` on
    :math:`(0, x_j]`) falls without bound; ``q`` itself need not be monotone (e.g.
    :math:`-|x|^{-1/2}(2 + \sin\ln|x|)`). ``E`` is non-increasing by construction; it
    diverges when its drop over the last tenth of the probes is positive and at least
    ``decay_ratio`` times its drop over the first tenth. A finite limit
    :math:`q \to h'(0)` approached like :math:`|x|^\gamma` has drops that die out
    like :math:`10^{-\gamma j}`; an unbounded fall (power or logarithmic) does not.
    """
    if np.any(np.isnan(q)) or np.any(q == np.inf):
        return False
    if q[-1] == -np.inf:
        return True
    envelope = np.maximum.accumulate(q[::-1])[::-1]
    block = max(1, (len(q) - 1) // 10)
    first = envelope[0] - envelope[block]
    last = envelope[-1 - block] - envelope[-1]
    return bool(last > 0.0 and last >= decay_ratio * first)


def necessary_condition(
    h: ScalarField, radius: float = 1.0, decades: int = 60, decay_ratio: float = 1e-3
) -> NecessaryConditionResult:
    r"""Check Theorem ``NC`` (label ``suf con``): :math:`\partial h/\partial x \to -\infty` at 0, from both sides.

    With :math:`h(0) = 0` the slope at 0 is the limit of :math:`q(x) = h(x)/x`. ``q``
    is evaluated at ``x = +-radius * 10**-j`` (10 points per decade). A side passes
    when the upper envelope of ``q`` toward 0 keeps falling (see :func:`_diverges_down`):
    a differentiable ``h`` has :math:`q(x) = h'(0) + O(x^\gamma)`, which levels off,
    while :math:`-k|x|^{\alpha-1}` and the paper's counterexample's
    :math:`-2\sqrt{\ln(x_0/|x|)}` fall without bound. ``q`` need not be monotone.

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
    x = probe_points(radius, decades, 10)
    q_right = evaluate_field(h, x) / x
    q_left = evaluate_field(h, -x) / (-x)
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
        Whether a certificate :math:`k > 0`, :math:`0 < \alpha < 1` of
        :math:`\mathrm{sign}(x)h(x) \le -k|x|^\alpha` was found on the domain.
    k, alpha : float or None
        The certificate; ``None`` when none was found. The inequality holds at every
        probe (``k`` is the minimum of :math:`m(x)/|x|^\alpha` over them, refined between
        probes at its near-minimal points).
    domain : tuple of float
        ``(-radius, radius)``.
    reason : str
        Why none was found, or ``""``.
    window_exponents : ndarray
        Per side (rows: right, left) and per pair of adjacent windows in the deeper half
        of the probes (columns, toward 0): the smallest :math:`\alpha` for which the
        ratio's minimum over the deeper window is not below that over the window above.
    limit_exponent : float
        Their extrapolation to :math:`\ln(1/|x|) \to \infty` (the larger over both sides).
    """

    found: bool
    k: float | None
    alpha: float | None
    domain: tuple[float, float]
    reason: str = ""
    window_exponents: np.ndarray = field(default_factory=lambda: np.empty((2, 0)), repr=False)
    limit_exponent: float = math.nan


_NSC_WINDOWS = 28  # windows of decades/28 decades (10 at the default 280); the deeper 14 pairs are used


def _window_exponent(L_up: np.ndarray, lr_up: np.ndarray, L_down: np.ndarray, lr_down: np.ndarray) -> float:
    r"""Smallest :math:`\alpha \in [-1, 3]` with :math:`\min_{down}(\ln m + \alpha L) \ge \min_{up}(\ln m + \alpha L)`.

    The deeper window has the larger ``L = ln(1/|x|)`` everywhere, so the difference of
    the two minima is non-decreasing in :math:`\alpha` and bisection finds the threshold
    (``inf`` when even :math:`\alpha = 3` fails).
    """

    def gap(a: float) -> float:
        return float(np.min(lr_down + a * L_down) - np.min(lr_up + a * L_up))

    lo, hi = -1.0, 3.0
    if gap(lo) >= 0.0:
        return lo
    if gap(hi) < 0.0:
        return math.inf
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        if gap(mid) >= 0.0:
            hi = mid
        else:
            lo = mid
    return hi


def _side_exponents(L: np.ndarray, log_m: np.ndarray) -> tuple[np.ndarray, float]:
    r"""Window exponents of one side (toward 0) and their extrapolation to :math:`L \to \infty`.

    For :math:`m = C|x|^p L^c` the window exponent between windows meeting at depth
    :math:`\Lambda` is :math:`p - c/\Lambda` to second order, with :math:`\Lambda` the
    shared boundary when :math:`c < 0` (the ratio's valley sits there) and the
    logarithmic mean of the outer edges when :math:`c > 0` (its ends decide). A quadratic
    in :math:`1/\Lambda` is fitted and its intercept returned; a field without a trend
    returns about its exponents' common value.
    """
    idx = np.array_split(np.arange(len(L)), _NSC_WINDOWS)
    half = _NSC_WINDOWS // 2
    expo, boundary, logmean = [], [], []
    for up, down in zip(idx[half - 1 : -1], idx[half:], strict=True):
        expo.append(_window_exponent(L[up], log_m[up], L[down], log_m[down]))
        top, bottom = L[up[0]], L[down[-1]]
        boundary.append(L[down[0]])
        logmean.append((bottom - top) / math.log(bottom / top) if top > 0.0 else math.nan)
    e = np.array(expo)
    if not np.all(np.isfinite(e)) or not np.all(np.isfinite(logmean)) or min(boundary) <= 1.0:
        return e, float(e[-1])
    depth = np.array(logmean if e[-1] > e[0] else boundary)
    return e, float(np.polyfit(1.0 / depth, e, 2)[-1])


def _certificate_k(
    h: ScalarField, L: np.ndarray, sides: np.ndarray, log_m: np.ndarray, alpha: float
) -> float:
    r"""Largest ``k`` with :math:`m \ge k|x|^\alpha` at the probes, refined between probes near its minima.

    ``log r = ln m + alpha L`` is minimized over the probes; around each probe whose
    value is within ``1e-3`` of the minimum and is a local minimum along its side (at
    most 64 of them) the continuous minimum between the neighbouring probes is found
    with a bounded scalar search in ``L``.
    """
    from scipy.optimize import minimize_scalar

    log_r = log_m + alpha * L
    best = float(np.min(log_r))
    for s in (1.0, -1.0):
        order = np.flatnonzero(sides == s)
        order = order[np.argsort(L[order])]
        lr = log_r[order]
        inner = np.arange(1, len(order) - 1)
        local = inner[
            (lr[inner] <= lr[inner - 1]) & (lr[inner] <= lr[inner + 1]) & (lr[inner] <= best + 1e-3)
        ]
        for i in local[np.argsort(lr[local])][:64]:

            def log_ratio(ell: float, s: float = s) -> float:
                m = -s * float(evaluate_field(h, np.array([s * math.exp(-ell)]))[0])
                return math.log(m) + alpha * ell if m > 0.0 and math.isfinite(m) else -math.inf

            bounds = (float(L[order[i - 1]]), float(L[order[i + 1]]))
            res = minimize_scalar(log_ratio, bounds=bounds, method="bounded", options={"xatol": 1e-12})
            best = min(best, float(res.fun))
    return math.exp(best)


def sufficient_condition(
    h: ScalarField, radius: float = 1.0, decades: int = 280, exponent_tol: float = 1e-6
) -> SufficientConditionResult:
    r"""Search a certificate of Theorem ``NSC`` (label ``nec suf ineq``): :math:`\mathrm{sign}(x)h(x) \le -k|x|^\alpha`.

    The domain is ``[-radius, radius]``. With the margin :math:`m(x) = -\mathrm{sign}(x)h(x)`
    a pair :math:`(k, \alpha)` is a certificate on the domain exactly when the ratio
    :math:`r_\alpha = m/|x|^\alpha` has a positive infimum there, which is decided by its
    behaviour as :math:`x \to 0`. ``h`` is evaluated on both sides at 200 probes per
    decade over ``decades`` decades (and a uniform grid); in :math:`L = \ln(1/|x|)`:

    1. **Trend.** The deeper half of the probes is cut into adjacent windows of
       ``decades/28`` decades. For each pair the smallest :math:`\alpha` is found for
       which :math:`\min r_\alpha` over the deeper window is not below that over the window
       above (``window_exponents``): a smaller :math:`\alpha` makes the ratio fall toward 0.
       Taking minima over windows makes this indifferent to oscillating factors such as
       :math:`2 + \sin\ln|x|`, where local exponents swing and have no limit.
    2. **Log factors.** A factor :math:`\ln^c(1/|x|)` shifts the window exponents by
       :math:`-c/L`, a trend the float range cannot outrun (:math:`|x|\sqrt{\ln(x_0/|x|)}`, the
       paper's counterexample, looks like :math:`|x|^{0.9992}` at :math:`10^{-280}`). The
       window exponents are extrapolated to :math:`L \to \infty` (see
       :func:`_side_exponents`). The extrapolation may only *raise* the exponent.
    3. **Certificate.** :math:`\alpha = \max(\text{deepest window exponent}, \text{limit}) +`
       ``exponent_tol`` (the larger over both sides); none exists when that maximum is
       within ``exponent_tol`` of 1 or above. ``k`` is the minimum of :math:`r_\alpha`
       over all probes, refined between probes (:func:`_certificate_k`): the inequality is
       evaluated, not extrapolated, and holds at every probe.

    What is not seen: behaviour that first shows below ``radius * 10**-decades``, and
    iterated-log factors (they shift the exponents by less than the extrapolation resolves).

    Parameters
    ----------
    h : callable
    radius : float
        Half-width of the domain ``D``.
    decades : int
        Decades probed toward 0 (at most 290, and ``radius * 10**-decades >= 1e-300``).
    exponent_tol : float
        Margin added to the exponent, and the resolution of "below 1".

    Returns
    -------
    SufficientConditionResult
    """
    per_decade = 200
    geo = probe_points(radius, decades, per_decade)
    uni = np.linspace(radius, 0.0, 201)[1:-1]
    x = np.concatenate([geo, uni, -geo, -uni])
    sides = np.sign(x)
    margin = -sides * evaluate_field(h, x)  # must be >= k |x|^alpha > 0
    domain = (-float(radius), float(radius))
    ok = np.isfinite(margin) & (margin > 0.0)
    if not np.all(ok):
        bad = float(x[~ok][0])
        value = float(evaluate_field(h, np.array([bad]))[0])
        return SufficientConditionResult(
            False, None, None, domain, f"x h(x) < 0 fails at x = {bad!r} (h = {value!r})"
        )
    L, log_m = -np.log(np.abs(x)), np.log(margin)
    n = len(geo)
    right = _side_exponents(L[:n], log_m[:n])
    left = _side_exponents(L[n + len(uni) : 2 * n + len(uni)], log_m[n + len(uni) : 2 * n + len(uni)])
    windows = np.stack([right[0], left[0]])
    limit = max(right[1], left[1])
    exponent = max(float(windows[0, -1]), float(windows[1, -1]), limit)
    if not exponent < 1.0 - exponent_tol:
        return SufficientConditionResult(
            False,
            None,
            None,
            domain,
            f"the margin -sign(x) h(x) vanishes like |x|^p with p = {exponent:.9g} toward the origin, "
            f"not below 1 - {exponent_tol:g}: no alpha < 1 works",
            windows,
            limit,
        )
    alpha = max(exponent, 0.0) + exponent_tol
    k = _certificate_k(h, L, sides, log_m, alpha)
    return SufficientConditionResult(True, k, alpha, domain, "", windows, limit)
