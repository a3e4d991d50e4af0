r"""The searched box of each expert's gains: the theorem's admissible ranges, made finite.

Search space (each task record's ``search_space``)
----------------------------------------------------
Each range is the one the expert validates, made finite where it is open or unbounded:

* a gain validated as :math:`g > 0` (``check_positive``: ``k``, ``k_omega``, ``k1``, the
  chain gains :math:`k_1..k_n` of Theorem ``LT FTS``, one parameter each) is searched
  log-uniformly over :math:`[g_0/10, 10 g_0]` around the paper's gain :math:`g_0`
  (its task record's ``default_gains``). The decade is a choice, not a
  bound of the theorem: the task records' notes already find failures inside it at both ends
  under the same input bounds (``k = 3`` diverges from saturation on NIntegrator,
  ``k1 = 2`` does not arrive within the episode on ObstacleReaching), so the optimum
  lies inside. Two exceptions, both measured on the 40 tuning seeds:

  - the barrier gain ``k1`` of ObstacleReaching is searched over :math:`[g_0/10, 100 g_0]`
    (:data:`BARRIER_K1_SPAN`): in the decade the tuned ``k1`` of both laws sat at the upper edge
    (98.9 finite-time, 99.9 at alpha = 1), and the theorem admits any ``k1 > 0``; with the other
    tuned gains fixed, the finite-time law still settles everywhere at ``k1 = 200`` and in no
    episode from 250 on, the alpha = 1 law up to 250 and in none at 300 (the clipped input
    chatters at saturation), so the optimum lies inside the wider box;
  - the scalar gain ``k`` of ScalarTracking keeps the decade, whose upper edge ``20`` is
    :math:`1/dt`: the held loop :math:`e_{k+1} \approx (1 - k\,dt)\,e_k` is dead-beat there,
    and larger gains are slower (finite-time law: median 0.15 s at ``k = 22`` and 25 against
    0.125 s at 20; alpha = 1 law: mean 0.129 s at 22 and median 0.15 s at 25 against 0.120 s and
    0.125 s at 20) and from ``k = 40`` on settle in none of the episodes. That edge is the sampled loop's
    optimum, not a bound of Lemma ``Sclr FT`` (which admits any ``k > 0``);

  3 x the tuned LinearSystem ``K1`` settles in none either;
* ``epsilon`` of Theorem ``BF FTS``, validated as :math:`\epsilon > 1/d_c`: the same
  decade around the default ``1e4``, which lies inside (its effect is nil from the default
  starts, see :mod:`fts_gym.controllers.barrier`);
* :math:`\alpha`, validated in the open interval :math:`(a, 1)` (:math:`a = 0`, or
  :math:`(n-1)/n` for Theorem ``LT FTS``): the closed interval shrunk by
  :data:`ALPHA_MARGIN` of its width at each end, because at :math:`\alpha = 1` the law
  is no longer finite-time and at :math:`\alpha = a` the theorem fails;
* :math:`K_1` of Theorem ``FTS Lin Sys``, validated as ":math:`A + BK_1` Hurwitz": each
  entry uniform in :math:`[-10 m, 10 m]`, :math:`m = \max_{ij}|K_{1,ij}^{lqr}|` (the default
  LQR gain); a sample that is not Hurwitz is rejected by the expert (``GainError``) and
  recorded as an infeasible trial, so the searched set is exactly the admissible set
  intersected with the box.

The exponential baselines (``law="exponential"``, :mod:`fts_gym.controllers.exponential`) are
the same laws at :math:`\alpha = 1`: their space is the same boxes without ``alpha``. For
LinearSystem and NIntegrator the exponential baseline is the discrete-time LQR
(:mod:`fts_gym.controllers.lqr`), and what is searched is its design: :math:`Q = \mathrm{diag}(q)`,
:math:`R = I` (``Q`` and ``R`` scaled together give the same gain, so ``R = I`` fixes only the
scale), each :math:`q_i` (Optuna names ``q_1 .. q_n``, the ``Q`` entry ``(i, i)``) log-uniform over
:data:`LQR_WEIGHT_BOX`. The admissible set is :math:`q_i > 0` (:math:`Q \succeq 0`; positive entries
also make the pair :math:`(A, Q^{1/2})` observable); the box is a choice, measured on the 40 tuning
seeds with ``Q = q I``: it holds the untuned design ``Q = I`` (trial 0), reaches designs too slow
for the episode at its lower end (``q = 1e-2``: median time to goal 2.78 s on LinearSystem against
1.9 s for ``Q = I``; 36 of 40 NIntegrator episodes unsettled after 15 s) and the cheap-control
limit under ``R = I`` at its upper end (the median no longer changes above ``q = 1e4`` on
LinearSystem, 0.15 s, and ``1e3`` on NIntegrator, 7.8 s); its relative weights let the search
trade the coordinates against each other (on NIntegrator some diagonal designs are faster than
any ``q I``, others diverge from saturation).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Factor of the log-uniform box around the paper's value for gains validated only as > 0.
GAIN_SPAN = 10.0
#: Fraction of the width of alpha's open interval left out at each end.
ALPHA_MARGIN = 0.02
#: Upper end of the ObstacleReaching ``k1`` box as a multiple of the paper's value (see the module docstring).
BARRIER_K1_SPAN = 100.0
#: Log-uniform box of each LQR state weight ``q_i`` (``Q = diag(q)``, ``R = I``), see the module docstring.
LQR_WEIGHT_BOX = (1e-2, 1e6)


@dataclass(frozen=True)
class GainRange:
    """One searched parameter: the box searched and the open admissible interval it lies in.

    Attributes
    ----------
    name : str
        Optuna parameter name (``"k"``, ``"k_2"`` for :math:`k_2`, ``"K1_0_1"`` for :math:`K_{1,01}`).
    low, high : float
        Searched closed box.
    log : bool
        Log-uniform search.
    admissible_low, admissible_high : float
        The open interval the expert validates (``-inf``/``inf`` when unbounded).
    gain : str
        The ``make_expert`` keyword it sets (``"k"``, ``"K1"``, ...).
    index : tuple of int
        Entry of that gain (``()`` for a scalar).
    """

    name: str
    low: float
    high: float
    log: bool
    admissible_low: float
    admissible_high: float
    gain: str = ""
    index: tuple[int, ...] = ()

    def stored(self) -> dict[str, Any]:
        """The fields a study records (and checks on resume)."""
        return {
            k: getattr(self, k) for k in ("name", "low", "high", "log", "admissible_low", "admissible_high")
        }


def positive_range(
    gain: str, default: float, index: tuple[int, ...] = (), up: float = GAIN_SPAN
) -> GainRange:
    """A gain validated only as ``> 0``: log-uniform over ``[default / GAIN_SPAN, default * up]``."""
    name = gain + "".join(f"_{i + 1}" for i in index)
    return GainRange(name, default / GAIN_SPAN, default * up, True, 0.0, math.inf, gain, index)


def alpha_range(low: float) -> GainRange:
    """The exponent ``alpha`` in its open interval ``(low, 1)``, :data:`ALPHA_MARGIN` of the width left out at each end."""
    pad = ALPHA_MARGIN * (1.0 - low)
    return GainRange("alpha", low + pad, 1.0 - pad, False, low, 1.0, "alpha")


def lqr_weight_ranges(state_dim: int) -> tuple[GainRange, ...]:
    """The LQR's state weights ``Q = diag(q)`` (``R = I``), each log-uniform over :data:`LQR_WEIGHT_BOX`."""
    low, high = LQR_WEIGHT_BOX
    return tuple(
        GainRange(f"q_{i + 1}", low, high, True, 0.0, math.inf, "Q", (i, i)) for i in range(state_dim)
    )


def feedback_matrix_ranges(default: np.ndarray) -> tuple[GainRange, ...]:
    """Every entry of a feedback matrix ``K1`` uniform over ``+-GAIN_SPAN max|default|`` (admissible: unbounded)."""
    m = GAIN_SPAN * float(np.max(np.abs(default)))
    return tuple(
        GainRange(f"K1_{i}_{j}", -m, m, False, -math.inf, math.inf, "K1", (i, j))
        for i, j in np.ndindex(default.shape)
    )


def without_alpha(space: Sequence[GainRange]) -> tuple[GainRange, ...]:
    """The box of an exponential baseline: the finite-time law's box without its exponent."""
    return tuple(r for r in space if r.gain != "alpha")


def _shapes(space: Sequence[GainRange]) -> dict[str, tuple[int, ...]]:
    shapes: dict[str, tuple[int, ...]] = {}
    for r in space:
        shapes[r.gain] = tuple(
            max(a, b + 1) for a, b in zip(shapes.get(r.gain, (0,) * len(r.index)), r.index)
        )
    return shapes


def gains_from_params(params: Mapping[str, float], space: Sequence[GainRange]) -> dict[str, Any]:
    """``make_expert`` gains from Optuna parameters: ``k_1..k_n`` become the list ``k``, ``K1_i_j`` the matrix ``K1``."""
    gains: dict[str, Any] = {}
    for gain, shape in _shapes(space).items():
        value = np.zeros(shape)
        for r in space:
            if r.gain == gain:
                value[r.index] = float(params[r.name])
        gains[gain] = value.tolist() if shape else float(value)
    return gains


def params_from_gains(gains: Mapping[str, Any], space: Sequence[GainRange]) -> dict[str, float]:
    """Inverse of :func:`gains_from_params` (a scalar ``k`` fills ``k_1..k_n``)."""
    shapes = _shapes(space)
    return {
        r.name: float(np.broadcast_to(np.asarray(gains[r.gain], dtype=np.float64), shapes[r.gain])[r.index])
        for r in space
    }
