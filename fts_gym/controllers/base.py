"""The expert-policy protocol shared by the paper's controllers, and their common numerics.

Every controller of :mod:`fts_gym.controllers` is an :class:`Expert`: it maps a
batch of observations to the physical input of its env in one vectorized NumPy
pass (:meth:`Expert._physical_action`), and the public methods add the shape
handling and the normalization that every policy of the benchmark goes through.

The fractional powers of the paper (``sig(s)^alpha = sign(s)|s|^alpha`` and
``x ||x||^(alpha-1)``) are evaluated by :func:`sig_power` and
:func:`vector_power`. Both are exact, finite and continuous for every finite
input: ``vector_power`` works with the direction ``x / ||x||`` and the magnitude
``||x||^alpha`` (computed with a scaled norm, so that neither subnormal nor very
large components underflow or overflow), and returns ``0`` at ``x = 0``, which is
the continuous extension since ``||x||^alpha -> 0``. Their *derivatives* have
infinite slope at 0; each controller documents how it treats them.

Range: for every finite observation :meth:`Expert.predict` returns a
finite action in ``[-1, 1]`` and :meth:`Expert.physical_action` never returns NaN;
a physical input is ``+-inf`` only where its exact value exceeds the float64 range
(e.g. a canonical-form input from states near 1e308, a barrier input at the
obstacle's centre with the goal 1e250 away). Measured by
``tests/test_controllers_range.py`` (hypothesis over the whole float64 range, all
four experts, no RuntimeWarning escapes). How: rows whose entries exceed
:data:`WIDE_ABOVE` (2**1000), or whose float64 result is not finite, are evaluated
again without overflowing intermediates - the LTI, tracking and barrier laws in
units of a power of two per row (:func:`row_exponent`, exact scaling), the
canonical-form law in wide-range arithmetic (:mod:`fts_gym.controllers._wide`).
Ordinary observations never take those paths, so their results are the float64
ones bit for bit. The other public methods (``virtual_errors``, ``lyapunov``,
``settling_time_bound``) make no such promise.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from fts_gym.core.validation import positive_real, real_array, real_float


class GainError(ValueError):
    """A controller gain or parameter outside the range the paper's theorem allows."""


class Expert:
    """Base class of the paper's controllers: SB3's ``PolicyPredictor`` protocol.

    Subclasses set :attr:`obs_dim`, :attr:`action_scale` and implement
    :meth:`_physical_action` (and :meth:`settling_time_bound` where the paper's
    proof gives computable constants).

    Attributes
    ----------
    obs_dim : int
        Length of one observation.
    action_scale : ndarray, shape (m,)
        Physical input per unit of normalized action (the env's ``action_scale``).
    finite_time : bool
        Class attribute: ``True`` for the paper's finite-time laws, ``False`` for the
        exponential baselines, which never reach zero error from a nonzero one.
    """

    obs_dim: int
    action_scale: np.ndarray
    finite_time: ClassVar[bool] = True

    # ------------------------------------------------------------------ public API
    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Return the normalized action for one observation or a batch (SB3 ``PolicyPredictor``).

        Parameters
        ----------
        observation : array_like, shape (d,) or (N, d)
            One observation or a batch along the leading axis.
        state, episode_start, deterministic
            Accepted for SB3 compatibility and ignored: the controllers are
            deterministic, memoryless state feedback.

        Returns
        -------
        action : ndarray of float32, shape (m,) or (N, m)
            ``clip(physical_action(observation) / action_scale, -1, 1)``: the same
            saturation every policy of the benchmark goes through.
        state : None
        """
        obs, single = self._as_batch(observation)
        with np.errstate(over="ignore"):
            action = np.clip(self._physical_action(obs) / self.action_scale, -1.0, 1.0).astype(np.float32)
        return (action[0] if single else action), None

    def physical_action(self, observation: Any) -> np.ndarray:
        """Return the unclipped physical input of the paper's control law.

        Parameters
        ----------
        observation : array_like, shape (d,) or (N, d)

        Returns
        -------
        ndarray of float64, shape (m,) or (N, m)
        """
        obs, single = self._as_batch(observation)
        u = self._physical_action(obs)
        return u[0] if single else u

    def settling_time_bound(self, observation: Any) -> float | None | np.ndarray:
        """Upper bound on the continuous-time settling time from ``observation``.

        Returns ``None`` (one observation) or an all-``nan`` array (a batch) when the
        paper gives no computable bound; subclasses override.
        """
        obs, single = self._as_batch(observation)
        return None if single else np.full(obs.shape[0], np.nan)

    def __call__(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Same as :meth:`predict`: ``expert(obs, state, episode_start) -> (action, state)``.

        This is how imitation-learning libraries call a policy given as a callable
        (``imitation``'s ``PolicyCallable``: ``(obs, state, episode_start) -> (actions,
        state)``), so an expert can be passed to them directly. It returns the pair, not
        the bare action; use ``expert.predict(obs)[0]`` for the action alone.
        """
        return self.predict(observation, state, episode_start, deterministic)

    # ------------------------------------------------------------------ to implement
    def _physical_action(self, obs: np.ndarray) -> np.ndarray:
        """Physical input for a batch ``obs`` of shape ``(N, obs_dim)``; returns ``(N, m)``."""
        raise NotImplementedError

    # ------------------------------------------------------------------ helpers
    def _as_batch(self, observation: Any) -> tuple[np.ndarray, bool]:
        """Return ``(obs of shape (N, d) float64, was_single)`` or raise ``ValueError``."""
        try:
            obs = np.asarray(observation)
        except (TypeError, ValueError):  # ragged input
            obs = np.asarray(None)
        if obs.dtype.kind not in "iuf":  # not bools, strings, complex numbers or objects
            raise ValueError(
                f"{type(self).__name__}: observation must be an array of real numbers, got {observation!r}"
            )
        obs = obs.astype(np.float64, copy=False)
        d = self.obs_dim
        if obs.ndim == 1 and obs.shape[0] == d:
            obs, single = obs[None, :], True
        elif obs.ndim == 2 and obs.shape[1] == d:
            single = False
        else:
            raise ValueError(
                f"{type(self).__name__}: observation must have shape ({d},) or (N, {d}), got shape {obs.shape}"
            )
        if not np.isfinite(obs).all():
            raise ValueError(f"{type(self).__name__}: observation must be finite, got {observation!r}")
        return obs, single

    def _bounds_out(self, bounds: np.ndarray, single: bool) -> float | None | np.ndarray:
        """Return a batch of bounds (``nan`` = none) as an array, or one bound as float/None."""
        if not single:
            return bounds
        value = float(bounds[0])
        return None if math.isnan(value) else value

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.gains().items())
        return f"{type(self).__name__}({params})"

    def gains(self) -> dict[str, Any]:
        """The controller's gains by their paper names."""
        return {}


# ---------------------------------------------------------------------- numerics
def sig_power(s: np.ndarray, alpha: float) -> np.ndarray:
    """``sign(s) |s|^alpha`` elementwise (the paper's ``sign(s)|s|^alpha``); 0 at ``s = 0``."""
    return np.sign(s) * np.abs(s) ** alpha


def safe_norm(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Euclidean norm over the last axis without underflow or overflow, and the unit vector.

    Parameters
    ----------
    v : ndarray, shape (N, n)

    Returns
    -------
    norm : ndarray, shape (N,)
    unit : ndarray, shape (N, n)
        ``v / ||v||``, and ``0`` where ``v = 0``.
    """
    scale = np.max(np.abs(v), axis=-1)
    nonzero = scale > 0.0
    safe_scale = np.where(nonzero, scale, 1.0)
    scaled = v / safe_scale[:, None]
    rel = np.sqrt(np.einsum("ij,ij->i", scaled, scaled))
    norm = scale * rel
    unit = scaled / np.where(nonzero, rel, 1.0)[:, None]
    return norm, unit


def vector_power(v: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``v ||v||^(alpha-1)`` row-wise (eq. ``x-a``), continuous with value 0 at ``v = 0``.

    Parameters
    ----------
    v : ndarray, shape (N, n)
    alpha : float

    Returns
    -------
    power : ndarray, shape (N, n)
        ``unit(v) * ||v||^alpha``.
    norm : ndarray, shape (N,)
    unit : ndarray, shape (N, n)
    """
    norm, unit = safe_norm(v)
    return unit * (norm**alpha)[:, None], norm, unit


#: Entries above this magnitude go through an expert's scaled (wide-range) path: 2**1000 ~ 1.07e301.
WIDE_ABOVE = 2.0**1000


def wide_rows(parts: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Rows to recompute in scaled form: an entry of ``parts`` above :data:`WIDE_ABOVE`, or ``u`` not finite.

    Parameters
    ----------
    parts : ndarray, shape (N, d)
        The observation entries that carry the scale (positions, velocities).
    u : ndarray, shape (N, m)
        The float64 result.

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    if np.isfinite(u).all() and not (np.abs(parts).max(initial=0.0) > WIDE_ABOVE):  # the usual case, cheaply
        return np.zeros(u.shape[0], dtype=bool)
    return (np.max(np.abs(parts), axis=1) > WIDE_ABOVE) | ~np.all(np.isfinite(u), axis=1)


def row_exponent(parts: np.ndarray, top: int = -2) -> np.ndarray:
    """Per row the integer ``E`` with ``max|parts| * 2**-E`` in ``[2**(top-1), 2**top)`` (0 for an all-zero row).

    Dividing by the power of two ``2**E`` is exact (no rounding), so a scaled
    evaluation differs from the float64 one only where the law is not homogeneous.
    """
    top_abs = np.max(np.abs(parts), axis=1)
    return np.where(top_abs > 0.0, np.frexp(top_abs)[1] - top, 0).astype(np.int64)


def scale_down(x: np.ndarray, E: np.ndarray) -> np.ndarray:
    """``x * 2**-E`` row-wise (exact; ``E`` from :func:`row_exponent`)."""
    return np.ldexp(x, -E.astype(np.int32)[:, None])


def scale_up(x: np.ndarray, E: np.ndarray) -> np.ndarray:
    """``x * 2**E`` row-wise: ``+-inf`` where the exact value exceeds the float64 range, never NaN."""
    with np.errstate(over="ignore"):
        return np.ldexp(x, E.astype(np.int32)[:, None])


def _as_gain_error(exc: ValueError) -> GainError:
    return GainError(str(exc))


def check_alpha(owner: str, alpha: Any, low: float = 0.0) -> float:
    """Return ``alpha`` as a float in ``(low, 1)`` or raise :class:`GainError` quoting it.

    ``alpha`` must be a real number (:func:`fts_gym.core.validation.real_float`: no bool, no string).
    """
    try:
        a = real_float(owner, "alpha", alpha)
    except ValueError as exc:
        raise _as_gain_error(exc) from None
    if not (low < a < 1.0):
        raise GainError(f"{owner}: alpha must lie in ({low:g}, 1), got {alpha!r}")
    return a


def check_positive(owner: str, name: str, value: Any) -> float:
    """Return ``value`` as a finite float > 0 or raise :class:`GainError` quoting it.

    :func:`fts_gym.core.validation.positive_real` (no bool, no string), as a :class:`GainError`.
    """
    try:
        return positive_real(owner, name, value)
    except ValueError as exc:
        raise _as_gain_error(exc) from None


def check_action_scale(owner: str, action_scale: Any, m: int) -> np.ndarray:
    """Broadcast ``action_scale`` to a positive float array of shape ``(m,)``.

    :func:`fts_gym.core.validation.real_array` (no bool, no string), then the shape and the sign.
    """
    arr = real_array(owner, "action_scale", action_scale)
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.shape != (m,) or np.any(arr <= 0.0):
        raise ValueError(
            f"{owner}: action_scale must be a positive scalar or {m} positive numbers, got {action_scale!r}"
        )
    return arr


def bhat_settling_time(V0: np.ndarray, c: float | np.ndarray, beta: float) -> np.ndarray:
    r"""Settling-time bound of Theorem ``FTS Bhat``: :math:`T \le V_0^{1-\beta} / (c (1-\beta))`.

    From :math:`\dot V \le -c V^\beta`, :math:`\frac{d}{dt} V^{1-\beta} \le -c(1-\beta)`.
    """
    return np.asarray(V0, dtype=np.float64) ** (1.0 - beta) / (c * (1.0 - beta))
