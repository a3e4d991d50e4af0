r"""Finite-time controller for linear systems in controllable canonical form (Theorem ``LT FTS``).

The plant is eq. ``lin-sys`` / ``n-int``: :math:`\dot x_i = x_{i+1}` for
:math:`i < n`, :math:`\dot x_n = \sum_i a_i x_i + u`. The desired state is
:math:`x^d = [x_1^d, 0, \dots, 0]` with :math:`x_1^d` constant. The paper's
backstepping recursion (eq. ``xid exp``)

.. math::
    x_{i+1}^d = -k_i\,\mathrm{sig}(x_i - x_i^d)^\alpha + \dot x_i^d, \qquad i = 1..n-1,

with :math:`\mathrm{sig}(s)^\alpha = \mathrm{sign}(s)|s|^\alpha`, and the control law (eq. ``LTI FTC``)

.. math::
    u = \dot x_n^d - \sum_i a_i x_i - k_n\,\mathrm{sig}(x_n - x_n^d)^\alpha .

Exact time derivatives (Taylor mode)
------------------------------------
Every :math:`\dot x_i^d` is a total time derivative along the closed loop. It is
computed *exactly* by propagating truncated Taylor series in :math:`t` (Taylor-mode
automatic differentiation), never by finite differences. Along the chain the
series of :math:`x_j` is known from the state itself to order :math:`n-j`
(:math:`x_j^{(k)} = x_{j+k}`), so :math:`e_1 = x_1 - x_1^d` is known to order
:math:`n-1`, :math:`x_2^d` to order :math:`n-1`, :math:`e_2` to order
:math:`n-2`, ..., :math:`x_n^d` to order 1; the input :math:`u` never enters.
The fractional power of a series :math:`w = \mathrm{sig}(s)^\alpha` follows from
:math:`s\,\dot w = \alpha\,\dot s\, w` (valid for both signs of :math:`s_0`):

.. math::
    w_0 = \mathrm{sig}(s_0)^\alpha,\qquad
    w_k = \frac{1}{k\,s_0}\sum_{j=1}^{k}\big((\alpha+1)j - k\big)\, s_j\, w_{k-j},

with normalized coefficients :math:`s_k = s^{(k)}/k!` (:func:`series_sig_power`).

Singular points (deliberate rule)
---------------------------------
At :math:`s_0 = 0` the exact derivatives of :math:`\mathrm{sig}(s)^\alpha` are
infinite whenever :math:`\dot s \ne 0` (slope :math:`\alpha|s|^{\alpha-1}`).
The paper's claim that the controller stays bounded (its last paragraph) only
holds along motions with :math:`\dot e_i = -k_i \mathrm{sig}(e_i)^\alpha`; it does
not hold when an error component crosses zero with a nonzero rate. The rule here
has two parts; where either holds, all higher coefficients :math:`w_k, k \ge 1` are
set to 0, i.e. the derivative of the fractional power is taken to be the one of the
settled motion :math:`s \equiv 0`:

* continuous time: :math:`|s_0| \le` ``singular_threshold`` (default ``1e-12``,
  absolute, in the state's units);
* sampled data (when the expert is given the hold interval ``dt``, as the NIntegrator
  task record does with the env's ``dt``): the truncated series may vanish
  within one hold interval (:func:`hold_reach`),

  .. math:: |s_0| \le \sum_{k=1}^{m} |s_k|\, dt^k .

  The reason: the time derivatives :math:`\dot x_i^d` of the virtual references of
  eq. ``xid exp`` (and :math:`\dot x_n^d` in eq. ``LTI FTC``) act as their rates over
  the next ``dt``, while the Taylor series of :math:`\mathrm{sig}(s(t))^\alpha` about
  the sample converges at most up to the nearest zero of :math:`s(t)`; so when that
  zero lies within the hold interval the exact coefficients
  (:math:`w_k \sim s_1^k |s_0|^{\alpha-k}`, unbounded as :math:`s_0 \to 0`) describe
  the cusp at the crossing, not the motion over ``dt``. The test is scale-free (both
  sides are in the state's units) and, along the settled motion
  :math:`\dot s = -k_i \mathrm{sig}(s)^\alpha`, it reads
  :math:`|s_0| \le (k_i\,dt)^{1/(1-\alpha)}` to first order, a threshold that scales
  with the gains and ``dt`` by itself. It does not touch the transient (on the 100
  baseline starts no stage is switched while the error exceeds the 0.05 tolerance
  with the paper gains, 0.04 % of those samples in the last stage with the tuned ones).

Otherwise the exact (possibly very large) derivatives are used; they are finite,
and the env's ``action_scale`` saturates them. The Taylor coefficients are
polynomials of degree up to ``n`` in the state, so for large states their float64
products overflow (``inf - inf = nan`` from entries near 1e108 for ``n = 4``); such rows are evaluated again in wide-range arithmetic
(:class:`~fts_gym.controllers._wide.Wide`, the same recurrence, with the same two
rules), which matches sympy at 1e200 to 1e-9 relative
(``tests/test_controllers_range.py``). Measured: random states with entries up
to 1e306 give finite inputs for ``n = 2, 4, 6``; at 1.7e308 some are ``+-inf``
(their exact value exceeds the float range), none NaN.

Settling-time bound (and a slip in the paper's proof)
-----------------------------------------------------
With the virtual errors :math:`e_i = x_i - x_i^d(x)` and
:math:`V = \frac12\|e\|^2` the proof obtains
:math:`\dot V = \sum_{i<n} e_i e_{i+1} - \sum_i k_i |e_i|^{1+\alpha}`. The paper
bounds :math:`\sum_{i<n} e_i e_{i+1} \le V`; that holds for :math:`n \le 2` only.
The sharp bound is the largest eigenvalue of the path-graph quadratic form,
:math:`\sum_{i<n} e_i e_{i+1} \le \cos(\pi/(n+1))\|e\|^2 = \lambda V` with
:math:`\lambda = 2\cos(\pi/(n+1))` (``lambda = 1`` for ``n = 2``, ``sqrt 2`` for
``n = 3``, ``1.618`` for ``n = 4``). With :math:`\|e\|_{1+\alpha} \ge \|e\|_2`,
:math:`\dot V \le \lambda V - c V^\beta`, :math:`c = \min_i k_i\, 2^\beta`,
:math:`\beta = (1+\alpha)/2`. For :math:`w = V^{1-\beta}`,
:math:`\dot w \le (1-\beta)(\lambda w - c)`, so when :math:`\lambda w_0 < c`

.. math:: T \le -\frac{\ln(1 - \lambda w_0 / c)}{\lambda (1-\beta)},

and no bound follows otherwise (:meth:`CanonicalFormExpert.settling_time_bound`
returns ``None``). The paper's region :math:`V^{1-\alpha} < c` and gain rule
:math:`k_i > V(x(0))^{1-\alpha}/2^\beta` use the exponent :math:`1-\alpha` where
the comparison lemma gives :math:`1-\beta`, and miss :math:`\lambda`; both rules
are offered (:func:`paper_gain_rule`, :func:`corrected_gain_rule`). Note that
:math:`V(x(0))` depends on the gains through :math:`x_i^d`, so the rules are
implicit in ``k``: :func:`canonical_gain_lower_bound` solves them for a uniform gain.

Sampled-data caveats
--------------------
The bound is for the continuous-time closed loop. With the input held over
``dt`` the virtual errors never vanish exactly; near the goal the higher
derivatives :math:`\propto |e_i|^{\alpha - k}` become large, and the origin of the
sampled loop is not stable for every admissible ``alpha`` without the sampled-data
rule above. Measured on the 4-state env (``dt = 0.05``, input bound 20, paired seeds
``0..N-1``; a burst is an episode that leaves the 0.05 tolerance after first reaching it):

* continuous-time rule only (``dt=None``): ``k = 1, alpha = 0.85`` reaches ~1e-7 and then
  leaves the goal on a limit cycle (11 of 200 starts end the 15 s episode outside the
  tolerance); the tuned gains (``gains="tuned"``, ``alpha = 0.916``), run for 60 s from the
  100 baseline starts, give 32 bursts (none with the paper's gains), each from a sample
  where ``|e_1|`` is between 1.3e-12 and 3.4e-9, just above ``singular_threshold``, and the
  exact higher derivatives of :math:`\mathrm{sig}(e_1)^\alpha` command an input of 1 to 20
  after the loop has settled to ~1e-7 (e.g. seed 3 at 27.1 s: :math:`e_1 = 5.5\cdot 10^{-12}`,
  :math:`\dot e_1 = x_2 = -5.7\cdot 10^{-8}`, a zero crossing 1e-4 s ahead, input 12.9).
  Raising the threshold to ``1e-9`` removes these bursts but raises the paper gains'
  final error at 60 s from 6.8e-11 to 2.5e-8 (median), since it drops the derivatives
  in every settled sample, crossing or not.
* with the sampled-data rule (``dt = 0.05``): 0 bursts in 100 episodes of 60 s for both the
  paper and the tuned gains; final error at 60 s (median / max) paper 6.6e-11 / 1.0e-10
  (6.8e-11 / 1.6e-10 before), tuned 2.7e-7 / 1.2e-6 (5.1e-6 / 2.6e-3 before). Also 0 bursts
  from 500 further starts (seeds 100..599) over 120 s with either gain set (244 before with
  the tuned gains), ``k = 1, alpha = 0.85`` ends all 200 starts inside the tolerance
  (final error <= 5.1e-6), and at ``dt = 0.1`` the tuned gains burst in 0 of 100 episodes of
  60 s (98 before, one of them growing to 1e6). In the 15 s protocol episodes the paper
  gains' time to goal is unchanged in all 100 episodes (final error 7.2e-11 median, 7.1e-11
  before); the tuned gains' changes in the 4 episodes that had a burst (seeds 34, 56, 91,
  93: 10.95 s, never, 12.35 s, 9.95 s before; 5.4, 5.35, 5.15, 5.2 s now), and their final
  error falls from 6.6e-6 to 2.4e-7 (median; max 5.9e-2 to 1.1e-6).

Saturation destabilizes the chain with either rule: ``k = 3`` diverges from the default
starts (92 of 100 end above 1e3; 93 with the continuous-time rule only), and from
``start_spread = 3`` the defaults end 3 of 300 episodes outside the tolerance (8 with the
continuous-time rule only).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fts_gym.controllers._wide import Wide, abs_of, regular_inverse, sig_power_of, stack_columns
from fts_gym.controllers.base import Expert, GainError, check_action_scale, check_positive
from fts_gym.core.validation import positive_real, real_array, real_float

#: Default threshold of the singular-point rule (see the module docstring).
SINGULAR_THRESHOLD = 1e-12


def hold_reach(s: list[Any], dt: float) -> Any:
    r"""Bound :math:`\sum_{k=1}^{m} |s_k|\, dt^k` on :math:`|s(t) - s_0|` over ``[0, dt]`` for the truncated series.

    If the truncated series vanishes at some :math:`\tau \in [0, dt]` then
    :math:`|s_0| = |\sum_{k \ge 1} s_k \tau^k| \le` this bound; so where
    :math:`|s_0|` exceeds it the series keeps its sign over the hold interval
    (the sampled-data rule of the module docstring).

    Parameters
    ----------
    s : list of ndarray (or of :class:`~fts_gym.controllers._wide.Wide`)
        Normalized Taylor coefficients ``s_0..s_m`` (``m >= 1``), each of shape ``(N,)``.
    dt : float
        Hold interval (the env's control period), > 0.

    Returns
    -------
    ndarray or Wide, shape (N,)
    """
    reach = abs_of(s[1]) * dt
    for k in range(2, len(s)):
        reach = reach + abs_of(s[k]) * dt**k
    return reach


def series_sig_power(
    s: list[Any], alpha: float, threshold: float = SINGULAR_THRESHOLD, dt: float | None = None
) -> list[Any]:
    r"""Truncated Taylor series of :math:`\mathrm{sig}(s(t))^\alpha` from the series of ``s``.

    Parameters
    ----------
    s : list of ndarray (or of :class:`~fts_gym.controllers._wide.Wide`)
        Normalized Taylor coefficients ``s_k = s^(k)(0) / k!``, ``k = 0..m``, each of shape ``(N,)``.
    alpha : float
        Exponent in (0, 1).
    threshold : float
        Where ``|s_0| <= threshold`` the coefficients of order >= 1 are set to 0
        (the singular-point rule of the module docstring).
    dt : float, optional
        Hold interval of the sampled loop. When given, the coefficients of order >= 1
        are also set to 0 where ``|s_0| <= sum_k |s_k| dt^k`` (:func:`hold_reach`: the
        truncated series may cross 0 within one hold interval; the sampled-data rule
        of the module docstring). ``None``: the continuous-time rule only.

    Returns
    -------
    list of ndarray
        Coefficients ``w_0..w_m`` of ``w = sign(s)|s|^alpha``, by the recurrence
        :math:`w_k = \frac{1}{k s_0}\sum_{j=1}^k ((\alpha+1) j - k) s_j w_{k-j}`.
    """
    s0 = s[0]
    w = [sig_power_of(s0, alpha)]
    if len(s) == 1:
        return w
    # Singular-point rules (module docstring): |s_0| <= threshold, or (sampled loop, eq. ``xid exp``)
    # a zero of the truncated series within the hold interval, |s_0| <= sum_k |s_k| dt^k.
    inv_s0, _ = regular_inverse(s0, threshold, None if dt is None else hold_reach(s, dt))
    for k in range(1, len(s)):
        acc = ((alpha + 1.0) - k) * s[1] * w[k - 1]
        for j in range(2, k + 1):
            acc = acc + ((alpha + 1.0) * j - k) * s[j] * w[k - j]
        w.append(acc * (inv_s0 / k))
    return w


def virtual_errors(
    error: Any, k: np.ndarray, alpha: float, threshold: float = SINGULAR_THRESHOLD, dt: float | None = None
) -> tuple[Any, Any]:
    r"""Virtual errors :math:`e_i = x_i - x_i^d` and :math:`\dot x_n^d` of eq. ``xid exp``.

    Parameters
    ----------
    error : ndarray or :class:`~fts_gym.controllers._wide.Wide`, shape (N, n)
        ``x - x^d`` with ``x^d = [x_1^d, 0, ..., 0]``: the first entry is
        ``x_1 - x_1^d``, the others are the states ``x_2..x_n`` themselves.
    k : ndarray, shape (n,)
        Gains ``k_1..k_n`` (``k_n`` is not used here).
    alpha : float
    threshold : float
        Singular-point threshold of :func:`series_sig_power`.
    dt : float, optional
        Hold interval of :func:`series_sig_power`'s sampled-data rule (``None``: off).

    Returns
    -------
    e : ndarray, shape (N, n)
        Virtual errors ``e_1..e_n``.
    xnd_dot : ndarray, shape (N,)
        Exact :math:`\dot x_n^d` along the dynamics.
    """
    N, n = error.shape
    # Taylor series (normalized coefficients) of x_j, j >= 2: x_j^(k) = x_{j+k}.
    inv_fact = [1.0 / math.factorial(q) for q in range(n)]
    # e_1 = x_1 - x_1^d, known to order n-1.
    e_series = [error[:, q] * inv_fact[q] for q in range(n)]
    zero = np.zeros(N)
    xd_series: list[np.ndarray] = [zero] * (n + 1)  # x_1^d is constant: all derivatives 0
    e_out = [e_series[0]]
    for i in range(1, n):  # 0-based i: build x_{i+1}^d from e_i (1-based names)
        m = n - i  # e_i is known to order m; so is x_{i+1}^d; x_i^d is known to order m + 1
        w = series_sig_power(e_series, alpha, threshold, dt)
        # x_{i+1}^d = -k_i sig(e_i)^alpha + d/dt x_i^d, with (d/dt c)_q = (q + 1) c_{q+1}
        xd_series = [-k[i - 1] * w[q] + (q + 1) * xd_series[q + 1] for q in range(m + 1)]
        # e_{i+1} = x_{i+1} - x_{i+1}^d, known to order m - 1
        e_series = [error[:, i + q] * inv_fact[q] - xd_series[q] for q in range(m)]
        e_out.append(e_series[0])
    xnd_dot = xd_series[1] if n > 1 else np.zeros(N)
    return stack_columns(e_out), xnd_dot


def path_coupling_constant(n: int) -> float:
    r"""Sharp constant :math:`\lambda = 2\cos(\pi/(n+1))` of :math:`\sum_{i<n} e_i e_{i+1} \le \lambda V`, :math:`V = \|e\|^2/2`.

    It is twice the largest eigenvalue of the ``n x n`` tridiagonal matrix with
    ``1/2`` off the diagonal (the path graph's adjacency matrix over 2). The
    paper uses 1, which is right for ``n <= 2`` only (``n = 1``: the sum is empty, 0).
    """
    return 0.0 if n == 1 else 2.0 * math.cos(math.pi / (n + 1))


def paper_gain_rule(V0: float | np.ndarray, alpha: float) -> float | np.ndarray:
    r"""The paper's gain rule of Theorem ``LT FTS``: :math:`k_i > V(x(0))^{1-\alpha} / 2^\beta`."""
    beta = 0.5 * (1.0 + alpha)
    return np.asarray(V0, dtype=np.float64) ** (1.0 - alpha) / 2.0**beta


def corrected_gain_rule(V0: float | np.ndarray, alpha: float, n: int) -> float | np.ndarray:
    r"""Corrected gain rule: :math:`k_i > \lambda V(x(0))^{1-\beta} / 2^\beta`, :math:`\lambda = 2\cos(\pi/(n+1))`.

    It makes :math:`\lambda V_0^{1-\beta} < c = \min_i k_i 2^\beta`, the condition
    under which :math:`\dot V \le \lambda V - c V^\beta` yields finite-time
    convergence from ``V0`` (see the module docstring).
    """
    beta = 0.5 * (1.0 + alpha)
    return path_coupling_constant(n) * np.asarray(V0, dtype=np.float64) ** (1.0 - beta) / 2.0**beta


def canonical_lyapunov(error: Any, k: Any, alpha: float, threshold: float = SINGULAR_THRESHOLD) -> np.ndarray:
    r"""The proof's Lyapunov function :math:`V = \frac12 \sum_i (x_i - x_i^d(x))^2` (virtual errors).

    Parameters
    ----------
    error : array_like, shape (n,) or (N, n)
        ``x - x^d`` (the NIntegrator observation).
    k : float or array_like, shape (n,)
    alpha : float

    Returns
    -------
    ndarray, shape () or (N,)
    """
    e = np.asarray(error, dtype=np.float64)
    batch = np.atleast_2d(e)
    kv = np.broadcast_to(np.asarray(k, dtype=np.float64), (batch.shape[1],))
    virt, _ = virtual_errors(batch, kv, alpha, threshold)
    V = 0.5 * np.einsum("ij,ij->i", virt, virt)
    return V[0] if e.ndim == 1 else V


def canonical_gain_lower_bound(error: Any, alpha: float, rule: str = "corrected", tol: float = 1e-9) -> float:
    r"""Smallest uniform gain ``k`` (all ``k_i = k``) that satisfies a gain rule from ``error``.

    The rules compare ``k`` with a function of :math:`V(x(0))`, and :math:`V` itself
    depends on ``k`` through the virtual errors. Solves ``k = rule(V(x(0); k))``
    by bisection: for :math:`\alpha > (n-1)/n` the right-hand side grows
    sublinearly in ``k`` (:math:`e_i \sim k^{i-1}`, so
    :math:`V^{1-\beta} \sim k^{(n-1)(1-\alpha)}`), so a root exists; every ``k``
    above it satisfies the rule as well when the right-hand side stays below ``k``
    (checked on a grid up to 1e6 ``k``).

    Parameters
    ----------
    error : array_like, shape (n,)
        Initial ``x - x^d``.
    alpha : float
        In ((n-1)/n, 1).
    rule : {"corrected", "paper"}
        :func:`corrected_gain_rule` or :func:`paper_gain_rule`.
    tol : float
        Relative tolerance of the bisection.

    Returns
    -------
    float
        The least ``k`` with ``k >= rule(V(x(0); k))`` (0 at the goal).
    """
    e = real_array("canonical_gain_lower_bound", "error", error).reshape(-1)
    n = e.shape[0]
    tol = positive_real("canonical_gain_lower_bound", "tol", tol)
    alpha = check_canonical_alpha("canonical_gain_lower_bound", alpha, n)
    if rule == "corrected":

        def rhs(k: float) -> float:
            return float(corrected_gain_rule(canonical_lyapunov(e, k, alpha), alpha, n))
    elif rule == "paper":

        def rhs(k: float) -> float:
            return float(paper_gain_rule(canonical_lyapunov(e, k, alpha), alpha))
    else:
        raise ValueError(f"canonical_gain_lower_bound: rule must be 'corrected' or 'paper', got {rule!r}")
    if rhs(1e-300) == 0.0 and not np.any(e):
        return 0.0
    lo, hi = 0.0, 1.0
    while rhs(hi) > hi:
        lo, hi = hi, 2.0 * hi
        if hi > 1e300:
            raise GainError(
                f"canonical_gain_lower_bound: no uniform gain satisfies the {rule} rule from {e.tolist()}"
            )
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        if rhs(mid) > mid:
            lo = mid
        else:
            hi = mid
    return hi


def check_canonical_alpha(owner: str, alpha: Any, n: int) -> float:
    """Return ``alpha`` if ``(n-1)/n < alpha < 1`` (Theorem ``LT FTS``), else raise :class:`GainError`."""
    try:
        a = real_float(owner, "alpha", alpha)
    except ValueError as exc:
        raise GainError(f"{exc}; Theorem LT FTS needs a number in ({n - 1}/{n}, 1)") from None
    if not ((n - 1) / n < a < 1.0):
        raise GainError(
            f"{owner}: Theorem LT FTS needs (n-1)/n = {(n - 1) / n:.6g} < alpha < 1 for n = {n}, got alpha={alpha!r}"
        )
    return a


class CanonicalFormExpert(Expert):
    r"""Theorem ``LT FTS``: finite-time control of a canonical-form system (eqs. ``xid exp``, ``LTI FTC``).

    :math:`u = \dot x_n^d - \sum_i a_i x_i - k_n\,\mathrm{sig}(x_n - x_n^d)^\alpha`
    with the virtual references :math:`x_{i+1}^d` of eq. ``xid exp`` and their exact
    time derivatives (Taylor mode; see the module docstring for the singular-point
    rule, the settling-time bound and the paper's slip in its proof).

    Parameters
    ----------
    a : array_like, shape (n,)
        Last-row coefficients of eq. ``lin-sys`` (the env's ``a``).
    target : array_like, shape (n,)
        Desired state :math:`x^d = [x_1^d, 0, ..., 0]` (the env's ``target``).
    k : float or array_like, shape (n,)
        Gains :math:`k_1..k_n > 0`.
    alpha : float
        :math:`(n-1)/n < \alpha < 1`.
    action_scale : float or array_like, shape (1,)
        Physical input per unit normalized action.
    singular_threshold : float
        See the module docstring (default ``1e-12``).
    dt : float, optional
        Control period over which the input is held (the env's ``dt``). It switches on the
        sampled-data singular-point rule of the module docstring; ``None`` (default)
        keeps the continuous-time rule only.

    Observation: ``x - x^d``, shape ``(n,)`` (the NIntegrator env's).
    """

    def __init__(
        self,
        a: Any,
        target: Any,
        k: Any = 1.0,
        alpha: float = 0.9,
        action_scale: Any = 1.0,
        singular_threshold: float = SINGULAR_THRESHOLD,
        dt: float | None = None,
    ) -> None:
        name = type(self).__name__
        a_arr = real_array(name, "a", a).reshape(-1)
        n = a_arr.shape[0]
        if n < 1:
            raise ValueError(f"{name}: a must be n >= 1 finite numbers, got {a!r}")
        tgt = real_array(name, "target", target).reshape(-1)
        if tgt.shape != (n,):
            raise ValueError(f"{name}: target must be {n} finite numbers, got {target!r}")
        if np.any(tgt[1:] != 0.0):
            raise ValueError(
                f"{name}: Theorem LT FTS steers to x^d = [x_1^d, 0, ..., 0] (the only equilibria of the chain), got target={tgt.tolist()}"
            )
        try:
            k_arr = real_array(name, "k", k)
        except ValueError as exc:
            raise GainError(f"{exc} (k_1..k_n > 0)") from None
        if k_arr.ndim == 0:
            k_arr = np.full(n, float(k_arr))
        if k_arr.shape != (n,) or np.any(k_arr <= 0.0):
            raise GainError(
                f"{name}: k must be a positive number or {n} positive numbers (k_1..k_n > 0), got {k!r}"
            )
        self.n = self.obs_dim = n
        self.a = a_arr
        self.target = tgt
        self.k = k_arr
        self.alpha = check_canonical_alpha(name, alpha, n)
        self.beta = 0.5 * (1.0 + self.alpha)
        self.singular_threshold = check_positive(name, "singular_threshold", singular_threshold)
        self.dt = None if dt is None else positive_real(name, "dt", dt)
        self.action_scale = check_action_scale(name, action_scale, 1)
        self._a_col = a_arr[:, None]
        self._target_col = tgt

    def gains(self) -> dict[str, Any]:
        return {"k": self.k.tolist(), "alpha": self.alpha}

    def virtual_errors(self, observation: Any) -> np.ndarray:
        """Virtual errors :math:`e_i = x_i - x_i^d(x)` of eq. ``xid exp`` at ``observation``."""
        obs, single = self._as_batch(observation)
        e, _ = virtual_errors(obs, self.k, self.alpha, self.singular_threshold)
        return e[0] if single else e

    def _physical_action(self, obs: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            e, xnd_dot = virtual_errors(obs, self.k, self.alpha, self.singular_threshold, self.dt)
            en = e[:, -1]
            drift = (obs + self._target_col) @ self._a_col  # sum_i a_i x_i, x = obs + x^d
            # eq. LTI FTC
            u = xnd_dot - drift[:, 0] - self.k[-1] * np.sign(en) * np.abs(en) ** self.alpha
        bad = ~np.isfinite(u)
        if bad.any():  # intermediate overflow (inf - inf): redo those rows in wide range
            u[bad] = self._wide_action(obs[bad])
        return u[:, None]

    def _wide_action(self, obs: np.ndarray) -> np.ndarray:
        """Eq. ``LTI FTC`` in :class:`~fts_gym.controllers._wide.Wide` arithmetic (no intermediate overflow)."""
        x = Wide.of(obs)
        e, xnd_dot = virtual_errors(x, self.k, self.alpha, self.singular_threshold, self.dt)
        drift: Any = 0.0
        for i in range(self.n):  # sum_i a_i x_i, x = obs + x^d
            drift = drift + float(self.a[i]) * (x[:, i] + float(self.target[i]))
        u = xnd_dot - drift - float(self.k[-1]) * e[:, -1].sig_power(self.alpha)
        return Wide.of(u).to_float()

    def lyapunov(self, observation: Any) -> float | np.ndarray:
        """The proof's :math:`V = \\frac12\\|e\\|^2` over the virtual errors."""
        obs, single = self._as_batch(observation)
        V = canonical_lyapunov(obs, self.k, self.alpha, self.singular_threshold)
        return float(V[0]) if single else V

    def settling_time_bound(self, observation: Any) -> float | None | np.ndarray:
        r"""Corrected bound :math:`T \le -\ln(1 - \lambda V_0^{1-\beta}/c) / (\lambda(1-\beta))`.

        :math:`c = \min_i k_i 2^\beta`, :math:`\lambda = 2\cos(\pi/(n+1))`; for
        ``n = 1`` (no coupling) it is Theorem ``FTS Bhat``'s
        :math:`V_0^{1-\beta}/(c(1-\beta))`. ``None`` (``nan`` in a batch) where
        :math:`\lambda V_0^{1-\beta} \ge c`: the proof then gives no bound. Bounds the
        time for the continuous-time closed loop to reach :math:`x^d` exactly.
        """
        obs, single = self._as_batch(observation)
        V0 = canonical_lyapunov(obs, self.k, self.alpha, self.singular_threshold)
        c = float(np.min(self.k)) * 2.0**self.beta
        lam = path_coupling_constant(self.n)
        w0 = V0 ** (1.0 - self.beta)
        if lam == 0.0:
            bounds = w0 / (c * (1.0 - self.beta))
        else:
            ratio = lam * w0 / c
            with np.errstate(invalid="ignore", divide="ignore"):
                bounds = np.where(
                    ratio < 1.0, -np.log1p(-np.minimum(ratio, 1.0)) / (lam * (1.0 - self.beta)), np.nan
                )
        return self._bounds_out(bounds, single)
