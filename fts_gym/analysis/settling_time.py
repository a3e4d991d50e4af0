r"""Haimo's settling-time function :math:`T(p) = \int_p^0 dy/h(y)` (re-exported by :mod:`fts_gym.analysis`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fts_gym.analysis.fields import ScalarField, evaluate_field


# ---------------------------------------------------------------------- Haimo's T(p)
@dataclass(frozen=True)
class SettlingTimeResult:
    r"""Outcome of :func:`settling_time_function`.

    Attributes
    ----------
    p : float
        Initial condition.
    T : float
        :math:`\int_p^0 dy/h(y)`, or ``inf`` when the integral diverges.
    converged : bool
        Whether the integral was judged convergent.
    partial : float
        The integral over the probed range :math:`|p| \ge |y| \ge` ``y_min`` (adaptive quadrature).
    tail : float
        The extrapolated rest below ``y_min`` (0 when divergent).
    tail_rate : float
        Exponential decay rate :math:`-d\ln g/dL` of the integrand over the last ten units of
        :math:`L = \ln(1/|y|)` (:math:`1-\alpha` for :math:`h = -k\,\mathrm{sign}(x)|x|^\alpha`,
        about :math:`\beta/L` for the logarithmic class).
    tail_power : float
        The tail model's local log-log slope :math:`\beta_{end} = -d\ln g/d\ln L` at the end of
        the range; the integral is judged convergent when it exceeds ``min_power``.
    reason : str
    """

    p: float
    T: float
    converged: bool
    partial: float
    tail: float
    tail_rate: float
    reason: str = ""
    tail_power: float = math.nan


@dataclass(frozen=True)
class _TailFit:
    r"""Least-squares model :math:`\ln g = a - \beta\ln L - \gamma L` of the integrand on an interval of ``L``.

    It holds exactly for power laws (:math:`\beta = 0`, :math:`\gamma = 1 - \alpha`) and the
    logarithmic class (:math:`\gamma = 0`), and is the family the tail is extrapolated with.
    """

    a: float
    beta: float
    gamma: float

    @staticmethod
    def fit(g: Callable[[np.ndarray], np.ndarray], lo: float, hi: float) -> _TailFit:
        """Fit on 4001 points of ``[lo, hi]``."""
        ell = np.linspace(lo, hi, 4001)
        design = np.stack([np.ones_like(ell), -np.log(ell), -ell], axis=1)
        a, beta, gamma = np.linalg.lstsq(design, np.log(g(ell)), rcond=None)[0]
        return _TailFit(float(a), float(beta), float(gamma))

    def slope_at(self, ell: float) -> float:
        r"""Local log-log slope :math:`-d\ln g/d\ln L = \beta + \gamma L`."""
        return self.beta + self.gamma * ell

    def tail(self, ell: float) -> float:
        r""":math:`\int_{L}^\infty g`: by quadrature of the model when :math:`\gamma > 0`, else (a pure power law
        in ``L``, :math:`\gamma` clipped to 0 with the slope at ``L`` kept) :math:`g(L)\,L/(\beta_L - 1)`."""
        from scipy.integrate import quad

        log_g = self.a - self.beta * math.log(ell) - self.gamma * ell
        if self.gamma > 0.0:
            return float(
                quad(
                    lambda u: math.exp(self.a - log_g - self.beta * math.log(u) - self.gamma * u),
                    ell,
                    math.inf,
                    epsabs=0.0,
                    epsrel=1e-12,
                    limit=200,
                )[0]
                * math.exp(log_g)
            )
        return math.exp(log_g) * ell / (self.slope_at(ell) - 1.0)


class _NotReached(Exception):
    """``y h(y) < 0`` fails at a point the quadrature asked for."""

    def __init__(self, y: float, hy: float) -> None:
        super().__init__(y, hy)
        self.y, self.hy = y, hy


def settling_time_function(
    h: ScalarField,
    p: float,
    y_min: float = 1e-300,
    rate_ratio: float = 0.9,
    min_power: float = 1.2,
) -> SettlingTimeResult:
    r"""Haimo's settling-time function :math:`T(p) = \int_p^0 dy/h(y)`, with divergence reported as ``inf``.

    In the log coordinate :math:`L = \ln(1/|y|)`, :math:`y = \mathrm{sign}(p) e^{-L}`,

    .. math:: T(p) = \int_{\ln(1/|p|)}^{\infty} g(L)\, dL, \qquad g(L) = \frac{|y|}{-\mathrm{sign}(y) h(y)},

    which removes the integrable singularity at 0 (:math:`g = e^{-(1-\alpha)L}/k` for
    :math:`h = -k\,\mathrm{sign}(y)|y|^\alpha`) and never forms :math:`|p| e^{-s}` (no
    overflow or underflow for any finite ``p``). :math:`g` is integrated with
    ``scipy.integrate.quad`` (relative tolerance ``1e-12``) on pieces of width 4 up to
    :math:`L_{end} = \ln(1/y_{min})`. Beyond, ``h`` cannot be evaluated, so the tail
    is extrapolated with the model :math:`\ln g = a - \beta\ln L - \gamma L` (least squares
    over the last half of the range, :class:`_TailFit`), which is exact for power laws
    (:math:`\beta = 0`, :math:`\gamma = 1 - \alpha`; a tail of order
    :math:`e^{-(1-\alpha)L_{end}}`) and for the logarithmic class
    :math:`h = -y\ln^b(1/|y|)` (:math:`g = L^{-b}`, :math:`\gamma = 0`, tail
    :math:`L_{end}^{1-b}/(b-1)`, :math:`T = \ln^{1-b}(1/|p|)/(b - 1)`). Other fields are
    integrated exactly down to ``y_min`` and only their tail is approximate (for
    :math:`-y\ln^2(2/|y|)`, whose logarithm is shifted, :math:`T` comes out 3e-5 low).

    The verdict uses the model's local log-log slope at the end,
    :math:`\beta_{end} = -d\ln g/d\ln L = \beta + \gamma L_{end}`: convergent when
    :math:`\beta_{end} >` ``min_power`` and :math:`\beta_{end} \ge` ``rate_ratio`` times
    the slope fitted on the quarter before (steadiness). Lipschitz :math:`h` have
    :math:`\beta_{end} = 0`, the paper's counterexample 1/2: divergent. Slopes in
    :math:`(1,` ``min_power`` :math:`]` are reported as divergent: at
    :math:`L \le 690` an iterated-log integrand such as :math:`1/(L\ln L)` (divergent)
    has slope 1.15 and cannot be told from :math:`L^{-1.15}` (convergent).

    Parameters
    ----------
    h : callable
    p : float
        Initial condition (any sign, any finite magnitude); ``T(0) = 0``.
    y_min : float
        Smallest ``|y|`` at which ``h`` is evaluated.
    rate_ratio : float
        Steadiness threshold of the tail slope.
    min_power : float
        Smallest tail slope accepted as convergent.

    Returns
    -------
    SettlingTimeResult
    """
    from scipy.integrate import quad

    p = float(p)
    if not math.isfinite(p):
        raise ValueError(f"settling_time_function: p must be finite, got {p!r}")
    if not (math.isfinite(y_min) and 0.0 < y_min < 1e-20):
        raise ValueError(
            f"settling_time_function: y_min must be a finite number in (0, 1e-20), got {y_min!r}"
        )
    if p == 0.0:
        return SettlingTimeResult(p, 0.0, True, 0.0, 0.0, math.inf)
    sign, L0, L_end = math.copysign(1.0, p), -math.log(abs(p)), -math.log(y_min)
    if L_end - L0 < 40.0:
        raise ValueError(
            f"settling_time_function: |p| = {abs(p)!r} is too close to y_min = {y_min!r} to judge the tail"
        )

    def g(ell: np.ndarray) -> np.ndarray:
        y = sign * np.exp(-ell)
        if ell.shape and ell[0] == L0:
            y[0] = p
        return np.abs(y) / (-sign * evaluate_field(h, y))

    def g_scalar(ell: float) -> float:
        value = float(g(np.array([ell]))[0])
        if not (math.isfinite(value) and value > 0.0):
            y = sign * math.exp(-ell)
            raise _NotReached(y, float(evaluate_field(h, np.array([y]))[0]))
        return value

    # a dense check first (vectorized), then the adaptive quadrature on pieces
    grid = np.linspace(L0, L_end, max(2000, int(40 * (L_end - L0))))
    values = g(grid)
    try:
        bad = np.flatnonzero(~(np.isfinite(values) & (values > 0.0)))
        if bad.size:
            raise _NotReached(float(sign * math.exp(-grid[bad[0]])), math.nan)
        edges = np.linspace(L0, L_end, math.ceil((L_end - L0) / 4.0) + 1)
        partial = math.fsum(
            quad(g_scalar, a, b, epsabs=0.0, epsrel=1e-12, limit=200)[0]
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        )
    except _NotReached as e:
        return SettlingTimeResult(
            p,
            math.inf,
            False,
            math.inf,
            0.0,
            0.0,
            f"y h(y) < 0 fails at y = {e.y!r}: the origin is not reached from p",
        )

    start = max(L0, 1.0)
    mid = _TailFit.fit(g, start + 0.25 * (L_end - start), start + 0.5 * (L_end - start))
    end = _TailFit.fit(g, start + 0.5 * (L_end - start), L_end)
    beta, beta_mid = end.slope_at(L_end), mid.slope_at(start + 0.5 * (L_end - start))
    last = np.array([L_end - 10.0, L_end])
    rate = float(-np.diff(np.log(g(last)))[0] / 10.0)
    if beta > min_power and beta >= rate_ratio * beta_mid:
        tail = end.tail(L_end)
        return SettlingTimeResult(p, partial + tail, True, partial, tail, rate, "", beta)
    return SettlingTimeResult(
        p,
        math.inf,
        False,
        partial,
        0.0,
        rate,
        f"the integrand g(L) ~ L^-beta decays too slowly in L = ln(1/|y|) (beta = {beta_mid:.3g} on the "
        f"third quarter of the range, {beta:.3g} on the last half; convergence needs beta > {min_power:g}): "
        "the integral diverges, the origin is not reached in finite time",
        beta,
    )
