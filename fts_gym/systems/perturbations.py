r"""Perturbations of the plants: the configuration and the exact perturbed zero-order-hold steps.

A :class:`Perturbation` describes, in one frozen value, how the simulated plant
departs from the nominal model the experts are built from:

* an additive **disturbance** ``d`` (``"constant"``, ``"sinusoid"`` or
  ``"random"``), entering through the input (``channel="matched"``:
  :math:`\dot x = f(x, G(u + d))`) or on the state (``"unmatched"``:
  :math:`\dot x = f(x, G u) + d`). Like the input, ``d`` is held over each control
  period: the constant is constant, the sinusoid is sampled at the control
  instants, :math:`d_k = m \sin(\omega\, k\, dt)`, and the random disturbance is
  :math:`d_k \sim U([-m, m])` per component, drawn every step from the env's
  generator. A held ``d`` is just another held input, so every plant keeps its
  exact step: the augmented matrix exponential for the linear plants
  (:func:`perturbed_linear_coefficients`), ``x + dt G (u + d)`` or
  ``x + dt (G u + d)`` for the single integrator, and for the unicycle the exact arc
  with the disturbed speed and turn rate, plus ``dt (d_x, d_y)`` for an unmatched
  disturbance (:func:`perturbed_unicycle_step`; the arc is exact for any held
  speed and turn rate, and a held drift on the position integrates to
  ``dt d``). A continuous-time sinusoid (not held) is not simulated;
* **sensor noise** on the observation (``"gaussian"``: standard deviation
  ``noise_scale``; ``"uniform"``: :math:`U([-s, s])`), drawn from the env's
  generator every time an observation is made (reset and step);
* **model mismatch**: every plant parameter ``p`` (``A`` and ``B``; ``a`` and the
  input gain of NIntegrator and ScalarTracking; the single integrator's input
  gain per component; the unicycle's speed and turn-rate gains) is ``p (1 +
  delta)``: ``delta = mismatch`` for all of them, or, with
  ``randomize_mismatch=True``, drawn per parameter and per episode from
  :math:`U(-\text{mismatch}, \text{mismatch})` (domain randomization);
* an **input delay** of ``delay`` whole control periods: the plant receives the
  physical input commanded ``delay`` steps earlier (zero during the first
  ``delay`` steps of an episode).

Everything is off by default; an env given no perturbation (or one with every
part off) runs its nominal code, bit for bit.

Nothing here draws random numbers: the envs draw and pass the values
(:mod:`fts_gym.envs._perturbed`). Dependencies: NumPy, SciPy,
:mod:`fts_gym.core.validation` and this package.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from fts_gym.core.validation import (
    MAGNITUDE_LIMIT,
    boolean,
    bounded_array,
    bounded_nonnegative,
    dimension,
    is_real_scalar,
    step_coefficients,
)
from fts_gym.systems.linear import zoh_discretize
from fts_gym.systems.unicycle import unicycle_step

DISTURBANCES = ("constant", "sinusoid", "random")
CHANNELS = ("matched", "unmatched")
NOISES = ("gaussian", "uniform")
#: Largest relative mismatch: a parameter keeps its sign (``1 + delta > 0``).
MAX_MISMATCH = 0.95
#: Longest input delay, in control periods.
MAX_DELAY = 1000


@dataclass(frozen=True)
class Perturbation:
    """How the simulated plant departs from the nominal one (see the module docstring).

    Parameters
    ----------
    disturbance : {"constant", "sinusoid", "random"} or None
        The additive disturbance's time course (held over each control period).
    magnitude : float or tuple of float
        ``m``: the constant value, the sinusoid's amplitude or the random bound;
        one value for every component or one per component (``action_dim``
        components when matched, ``state_dim`` when unmatched). May be negative
        for a constant or a sinusoid; ``>= 0`` for ``"random"``.
    frequency : float
        The sinusoid's angular frequency in rad/s.
    channel : {"matched", "unmatched"}
        Whether ``d`` enters through the input or on the state derivative.
    noise : {"gaussian", "uniform"} or None
        Sensor noise on the observation.
    noise_scale : float
        Its standard deviation (gaussian) or bound (uniform), ``>= 0``.
    mismatch : float
        Relative parameter error, in ``[-0.95, 0.95]`` (``[0, 0.95]`` when randomized).
    randomize_mismatch : bool
        Draw each parameter's relative error per episode from ``U(-mismatch, mismatch)``.
    delay : int
        Input delay in whole control periods, ``0 .. 1000``.
    """

    disturbance: str | None = None
    magnitude: float | tuple[float, ...] = 0.0
    frequency: float = 1.0
    channel: str = "matched"
    noise: str | None = None
    noise_scale: float = 0.0
    mismatch: float = 0.0
    randomize_mismatch: bool = False
    delay: int = 0

    def __post_init__(self) -> None:
        owner = "Perturbation"
        _choice(owner, "disturbance", self.disturbance, DISTURBANCES, optional=True)
        _choice(owner, "channel", self.channel, CHANNELS)
        _choice(owner, "noise", self.noise, NOISES, optional=True)
        m = bounded_array(owner, "magnitude", self.magnitude)
        if m.ndim > 1 or m.size == 0:
            raise ValueError(
                f"{owner}: magnitude must be a number or a list of numbers, got {self.magnitude!r}"
            )
        if self.disturbance == "random" and np.any(m < 0.0):
            raise ValueError(
                f"{owner}: magnitude of a random disturbance must be >= 0, got {self.magnitude!r}"
            )
        object.__setattr__(self, "magnitude", float(m) if m.ndim == 0 else tuple(m.tolist()))
        freq = bounded_array(owner, "frequency", self.frequency, ())
        object.__setattr__(self, "frequency", float(freq))
        object.__setattr__(self, "noise_scale", bounded_nonnegative(owner, "noise_scale", self.noise_scale))
        if not is_real_scalar(self.mismatch) or not abs(float(self.mismatch)) <= MAX_MISMATCH:
            raise ValueError(
                f"{owner}: mismatch must be a number in [-{MAX_MISMATCH}, {MAX_MISMATCH}], got {self.mismatch!r}"
            )
        object.__setattr__(self, "mismatch", float(self.mismatch))
        object.__setattr__(
            self, "randomize_mismatch", boolean(owner, "randomize_mismatch", self.randomize_mismatch)
        )
        if self.randomize_mismatch and self.mismatch < 0.0:
            raise ValueError(
                f"{owner}: a randomized mismatch is a bound >= 0, got mismatch={self.mismatch!r}"
            )
        delay = dimension(owner, "delay", self.delay, 0)
        if delay > MAX_DELAY:
            raise ValueError(
                f"{owner}: delay must be at most {MAX_DELAY} control periods, got {self.delay!r}"
            )
        object.__setattr__(self, "delay", delay)

    # ------------------------------------------------------------------ which parts are on
    @property
    def has_disturbance(self) -> bool:
        """Whether a disturbance is applied (a kind is set and some component of ``magnitude`` is nonzero)."""
        return self.disturbance is not None and any(v != 0.0 for v in np.atleast_1d(self.magnitude))

    @property
    def has_noise(self) -> bool:
        """Whether the observation is noisy."""
        return self.noise is not None and self.noise_scale > 0.0

    @property
    def has_mismatch(self) -> bool:
        """Whether the plant's parameters differ from the nominal ones."""
        return self.mismatch != 0.0

    @property
    def changes_physics(self) -> bool:
        """Whether the plant's step differs from the nominal one (disturbance, mismatch or delay)."""
        return self.has_disturbance or self.has_mismatch or self.delay > 0

    @property
    def is_off(self) -> bool:
        """Whether nothing is perturbed (the env then runs its nominal code)."""
        return not (self.changes_physics or self.has_noise)

    def magnitudes(self, size: int, owner: str) -> list[float]:
        """``magnitude`` broadcast to ``size`` components (a list of that length must match)."""
        if isinstance(self.magnitude, float):
            return [self.magnitude] * size
        if len(self.magnitude) != size:
            raise ValueError(
                f"{owner}: perturbation magnitude must be a number or have {size} entries "
                f"(the {self.channel} disturbance's components), got {list(self.magnitude)!r}"
            )
        return list(self.magnitude)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict (``Perturbation(**p.to_dict()) == p``)."""
        out = asdict(self)
        if isinstance(out["magnitude"], tuple):
            out["magnitude"] = list(out["magnitude"])
        return out

    @classmethod
    def parse(cls, owner: str, value: Any) -> Perturbation | None:
        """A perturbation from ``None``, a :class:`Perturbation`, a dict of its fields, or a JSON object string.

        Raises
        ------
        ValueError
            Quoting the offending value: not JSON, not an object, an unknown field
            (the message lists the allowed ones) or a field out of range.
        """
        if value is None or isinstance(value, Perturbation):
            return value
        text = value
        if isinstance(value, str):
            try:
                value = json.loads(value)
            except json.JSONDecodeError:
                raise ValueError(f"{owner}: perturbation must be a JSON object, got {text!r}") from None
        if not isinstance(value, Mapping):
            raise ValueError(
                f"{owner}: perturbation must be a Perturbation, a dict of its fields or a JSON object, got {text!r}"
            )
        allowed = [f.name for f in fields(cls)]
        unknown = sorted(str(k) for k in value if k not in allowed)
        if unknown:
            raise ValueError(f"{owner}: unknown perturbation field(s) {unknown}; allowed: {allowed}")
        try:
            return cls(**{str(k): v for k, v in value.items()})
        except ValueError as exc:
            raise ValueError(f"{owner}: {exc}") from None


def _choice(owner: str, name: str, value: Any, allowed: tuple[str, ...], optional: bool = False) -> None:
    if optional and value is None:
        return
    if not isinstance(value, str) or value not in allowed:
        extra = " or None" if optional else ""
        raise ValueError(f"{owner}: {name} must be one of {list(allowed)}{extra}, got {value!r}")


def relative_errors(perturbation: Perturbation, count: int, uniform: Sequence[float] | None) -> list[float]:
    """The relative parameter errors ``delta`` of one episode, ``count`` of them.

    ``uniform`` are ``count`` draws of ``U(0, 1)`` (used only with
    ``randomize_mismatch``): ``delta = mismatch (2 U - 1)``.
    """
    m = perturbation.mismatch
    if not perturbation.randomize_mismatch:
        return [m] * count
    assert uniform is not None
    return [m * (2.0 * v - 1.0) for v in uniform]


def disturbance_at(
    perturbation: Perturbation, k: Any, dt: float, magnitudes: list[float], ops: Any
) -> list[Any]:
    """The held deterministic disturbance of step ``k`` (constant or sampled sinusoid), one entry per component.

    ``k`` is an int or an int array (steps of sub-envs); the sinusoid is
    :math:`d_k = m \\sin(\\omega\\, k\\, dt)` with ``ops.sin`` (bitwise equal on both back ends).
    """
    if perturbation.disturbance == "constant":
        return list(magnitudes)
    phase = ops.sin(perturbation.frequency * (k * dt))
    return [m * phase for m in magnitudes]


# ---------------------------------------------------------------------- exact perturbed steps
def perturbed_linear_coefficients(
    A: np.ndarray, B: np.ndarray, dt: float, unmatched: bool, owner: str
) -> list[float]:
    r"""The exact held-input step of :math:`\dot x = A x + B u + E d` as a flat list of coefficients.

    The exponential of the augmented matrix with the inputs ``[u, d]``
    (:func:`~fts_gym.systems.zoh_discretize` with ``[B E]``) gives
    :math:`x^+ = A_d x + B_d u + E_d d`; ``E = I`` for an unmatched disturbance,
    ``E = B`` (matched: :math:`B (u + d)`) otherwise. Returned row by row,
    ``[A_d | B_d | E_d]`` flattened (``n (n + 2m)`` or ``n (2n + m)`` entries),
    which :func:`dense_affine_step` evaluates.

    Raises
    ------
    ValueError
        If the step has a non-finite entry or one above
        :data:`~fts_gym.core.validation.MAGNITUDE_LIMIT`.
    """
    n = A.shape[0]
    E = np.eye(n) if unmatched else B
    with np.errstate(all="ignore"):
        Ad, BEd = zoh_discretize(A, np.hstack([B, E]), dt)
    block = np.hstack([Ad, BEd])
    if not np.all(np.isfinite(block)) or float(np.max(np.abs(block))) > MAGNITUDE_LIMIT:
        raise ValueError(
            f"{owner}: the perturbed plant's one-period step has entries beyond {MAGNITUDE_LIMIT:g} "
            f"(dt={dt!r}); use a smaller mismatch or dt"
        )
    return [float(v) for v in block.reshape(-1)]


def dense_affine_step(coefficients: Sequence[Any], values: Sequence[Any], rows: int) -> list[Any]:
    """``rows`` components of ``C v`` with ``C`` given row by row, summed left to right over every column.

    ``coefficients`` are floats (one plant) or arrays (one plant per sub-env,
    a per-episode mismatch); ``values`` are floats or arrays. The fixed order
    makes a batch and a single plant give the same bits.
    """
    width = len(values)
    out = []
    for i in range(rows):
        base = i * width
        total = coefficients[base] * values[0]
        for j in range(1, width):
            total = total + coefficients[base + j] * values[j]
        out.append(total)
    return out


def scalar_coefficients(a: float, b: float, dt: float, owner: str = "scalar_coefficients") -> list[float]:
    r"""``[e^{a dt}, b (e^{a dt} - 1)/a, (e^{a dt} - 1)/a]`` of :math:`\dot x = a x + b u + d` (exact, held inputs).

    The closed form of :class:`~fts_gym.systems.scalar.ScalarZOH` (``expm1``, and
    ``dt`` at ``a = 0``); the last entry multiplies an unmatched disturbance.

    Raises
    ------
    ValueError
        If a coefficient is not finite or exceeds :data:`~fts_gym.core.validation.MAGNITUDE_LIMIT`
        (:func:`~fts_gym.core.validation.step_coefficients`); the message starts with ``owner``.
    """
    if a * dt > 700.0:  # math.exp raises OverflowError past 709.8
        ad = integral = math.inf
    else:
        ad = math.exp(a * dt)
        integral = dt if a == 0.0 else math.expm1(a * dt) / a
    coefficients = [ad, b * integral, integral]
    step_coefficients(
        owner,
        f"the perturbed plant a = {a!r}, b = {b!r}, dt = {dt!r}",
        coefficients,
        "use a smaller mismatch, dt, a or b",
    )
    return coefficients


def perturbed_unicycle_step(
    state: Sequence[Any],
    u: Any,
    omega: Any,
    drift: Sequence[Any] | None,
    dt: float,
    ops: Any,
) -> list[Any]:
    r"""The exact unicycle step (eq. ``uni-sys``) with held inputs ``(u, omega)`` and a held drift ``d``.

    :math:`\dot x = u\cos\theta + d_x,\ \dot y = u\sin\theta + d_y,\ \dot\theta = \omega + d_\theta`
    with everything held over the period: the heading turns at the constant rate
    :math:`\omega + d_\theta`, so :func:`~fts_gym.systems.unicycle_step`'s arc is
    exact for it, and the constant drift adds :math:`dt\,(d_x, d_y)` to the
    position. ``u`` and ``omega`` already hold a matched disturbance and the
    speed and turn-rate gains; ``drift`` is ``None`` without an unmatched one.
    """
    if drift is not None:
        omega = omega + drift[2]
    out = unicycle_step(state[0], state[1], state[2], state[3], state[4], u, omega, dt, ops, False)
    if drift is not None:
        out[0] = out[0] + dt * drift[0]
        out[1] = out[1] + dt * drift[1]
    return out
