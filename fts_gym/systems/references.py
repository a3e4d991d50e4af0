"""Reference trajectories ``r_g(t)`` for the unicycle tracking task.

A reference is a callable ``reference(t) -> (r, r_dot, r_ddot)`` with arrays of
shape ``(2,)`` (paper eq. ``F-traj`` needs ``r_g`` and ``r_g_dot``; the exact
derivative of the field's angle needs ``r_g_ddot`` too). The built-ins also
expose :meth:`Reference.components`, which evaluates them on the arithmetic
back end of :mod:`fts_gym.systems._ops` without allocating arrays.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from fts_gym.core.validation import MAGNITUDE_LIMIT, bounded_array, bounded_positive
from fts_gym.systems._ops import SCALAR

ReferenceFn = Callable[[float], "tuple[Any, Any, Any]"]


def _point(owner: str, name: str, value: Any) -> tuple[float, float]:
    x, y = bounded_array(owner, name, value, (2,)).tolist()
    return x, y


class Reference:
    """Base class: a twice-differentiable planar trajectory.

    Subclasses implement :meth:`components`. ``speed_bound`` is
    ``sup_t ||r_g_dot(t)||`` when known (used by the tracking expert's
    settling-time bound), else ``None``.
    """

    name: str = "reference"
    speed_bound: float | None = None
    #: Whether the reference may be evaluated at instants no episode has reached yet
    #: (built-ins: pure and total; a user callable is called only where needed).
    tabulate_ahead: bool = True

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Seal every instance at the end of its class's ``__init__``: its parameters are fixed from then on."""
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")

        def sealed_init(self: Any, *args: Any, **kw: Any) -> None:
            if init is not None:
                init(self, *args, **kw)
            else:
                super(cls, self).__init__(*args, **kw)
            if type(self) is cls:
                object.__setattr__(self, "_sealed", True)

        sealed_init.__doc__ = init.__doc__ if init is not None else None
        cls.__init__ = sealed_init  # type: ignore[method-assign]

    def __setattr__(self, name: str, value: Any) -> None:
        # An env tabulates its reference at construction: a later change would be silently ignored.
        if self.__dict__.get("_sealed"):
            raise AttributeError(
                f"{type(self).__name__}.{name} is fixed at construction (an env tabulates the reference); "
                f"make a new reference instead"
            )
        object.__setattr__(self, name, value)

    def components(self, t: Any, ops: Any) -> tuple[Any, Any, Any, Any, Any, Any]:
        """Return ``(rx, ry, vx, vy, ax, ay)`` at time(s) ``t``."""
        raise NotImplementedError

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(r, r_dot, r_ddot)`` at time ``t``, each of shape ``(2,)``."""

        rx, ry, vx, vy, ax, ay = self.components(float(t), SCALAR)
        return np.array([rx, ry]), np.array([vx, vy]), np.array([ax, ay])

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Sinusoid(Reference):
    """The paper's reference ``r_g(t) = [t, cos t]`` (Simulations section)."""

    name = "sinusoid"
    speed_bound = math.sqrt(2.0)

    def components(self, t: Any, ops: Any) -> tuple[Any, Any, Any, Any, Any, Any]:
        c, s = ops.cos(t), ops.sin(t)
        return t, c, 1.0 + 0.0 * t, -s, 0.0 * t, -c


class Circle(Reference):
    """A circle of ``radius`` about ``center`` traversed at angular rate ``rate`` (rad/s)."""

    name = "circle"

    def __init__(
        self, radius: float = 2.0, rate: float = 0.5, center: tuple[float, float] = (0.0, 0.0)
    ) -> None:
        self.radius, self.rate = (
            bounded_positive("Circle", "radius", radius),
            float(bounded_array("Circle", "rate", rate, ())),
        )
        self.center = _point("Circle", "center", center)
        self.speed_bound = abs(self.radius * self.rate)

    def components(self, t: Any, ops: Any) -> tuple[Any, Any, Any, Any, Any, Any]:
        R, w = self.radius, self.rate
        c, s = ops.cos(w * t), ops.sin(w * t)
        return (
            self.center[0] + R * c,
            self.center[1] + R * s,
            -R * w * s,
            R * w * c,
            -R * w * w * c,
            -R * w * w * s,
        )

    def __repr__(self) -> str:
        return f"Circle(radius={self.radius}, rate={self.rate}, center={self.center})"


class FigureEight(Reference):
    """Lemniscate of Gerono ``r_g(t) = [a sin wt, (a/2) sin 2wt]``."""

    name = "figure_eight"

    def __init__(self, size: float = 2.0, rate: float = 0.5) -> None:
        self.size, self.rate = (
            bounded_positive("FigureEight", "size", size),
            float(bounded_array("FigureEight", "rate", rate, ())),
        )
        self.speed_bound = abs(self.size * self.rate) * math.sqrt(2.0)

    def components(self, t: Any, ops: Any) -> tuple[Any, Any, Any, Any, Any, Any]:
        a, w = self.size, self.rate
        s1, c1 = ops.sin(w * t), ops.cos(w * t)
        s2, c2 = ops.sin(2.0 * w * t), ops.cos(2.0 * w * t)
        return (
            a * s1,
            0.5 * a * s2,
            a * w * c1,
            a * w * c2,
            -a * w * w * s1,
            -2.0 * a * w * w * s2,
        )

    def __repr__(self) -> str:
        return f"FigureEight(size={self.size}, rate={self.rate})"


class StraightLine(Reference):
    """Constant-velocity line ``r_g(t) = origin + velocity * t``."""

    name = "line"

    def __init__(
        self, velocity: tuple[float, float] = (1.0, 0.5), origin: tuple[float, float] = (0.0, 0.0)
    ) -> None:
        self.velocity = _point("StraightLine", "velocity", velocity)
        self.origin = _point("StraightLine", "origin", origin)
        self.speed_bound = math.hypot(*self.velocity)

    def components(self, t: Any, ops: Any) -> tuple[Any, Any, Any, Any, Any, Any]:
        vx, vy = self.velocity
        zero = 0.0 * t
        return self.origin[0] + vx * t, self.origin[1] + vy * t, vx + zero, vy + zero, zero, zero

    def __repr__(self) -> str:
        return f"StraightLine(velocity={self.velocity}, origin={self.origin})"


class CallableReference(Reference):
    """Wrap a user callable ``t -> (r, r_dot, r_ddot)``.

    The callable is checked once at ``t = 0``: three finite arrays of shape
    ``(2,)``. For a batch of times it is called once per time.

    Parameters
    ----------
    fn : callable
        ``fn(t) -> (r, r_dot, r_ddot)``.
    speed_bound : float, optional
        ``sup_t ||r_dot(t)||`` if known.
    """

    name = "callable"
    tabulate_ahead = False

    def __init__(self, fn: ReferenceFn, speed_bound: float | None = None) -> None:
        if not callable(fn):
            raise ValueError(
                f"reference must be a name in {sorted(REFERENCES)} or a callable t -> (r, r_dot, r_ddot); got {fn!r}"
            )
        self.fn = fn
        if (
            speed_bound is not None
            and float(bounded_array("CallableReference", "speed_bound", speed_bound, ())) < 0.0
        ):
            raise ValueError(f"CallableReference: speed_bound must be >= 0 or None, got {speed_bound!r}")
        self.speed_bound = None if speed_bound is None else float(speed_bound)
        self._evaluate(0.0)

    def _evaluate(self, t: float) -> tuple[float, float, float, float, float, float]:
        try:
            parts = self.fn(t)
            arrays = [np.asarray(p, dtype=np.float64) for p in parts]
        except Exception as exc:  # a user callable may raise anything
            raise ValueError(f"reference callable {self.fn!r} failed at t={t}: {exc}") from exc
        if len(arrays) != 3 or any(a.shape != (2,) for a in arrays):
            raise ValueError(
                f"reference callable {self.fn!r} must return (r, r_dot, r_ddot), each of shape (2,); "
                f"got shapes {[a.shape for a in arrays]} at t={t}"
            )
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise ValueError(f"reference callable {self.fn!r} returned non-finite values at t={t}: {arrays}")
        if any(np.max(np.abs(a)) > MAGNITUDE_LIMIT for a in arrays):
            raise ValueError(
                f"reference callable {self.fn!r} returned values above {MAGNITUDE_LIMIT:g} in magnitude "
                f"at t={t}: {arrays}"
            )
        r, v, a = arrays
        return float(r[0]), float(r[1]), float(v[0]), float(v[1]), float(a[0]), float(a[1])

    def components(self, t: Any, ops: Any) -> tuple[Any, Any, Any, Any, Any, Any]:
        if np.ndim(t) == 0:
            return self._evaluate(float(t))
        values = np.array([self._evaluate(float(ti)) for ti in np.asarray(t)])
        return tuple(values[:, j] for j in range(6))  # type: ignore[return-value]

    def __repr__(self) -> str:
        return f"CallableReference({self.fn!r})"


REFERENCES: dict[str, type[Reference]] = {
    "sinusoid": Sinusoid,
    "circle": Circle,
    "figure_eight": FigureEight,
    "line": StraightLine,
}


def make_reference(spec: str | Reference | ReferenceFn) -> Reference:
    """Build a :class:`Reference` from a built-in name, an instance, or a callable.

    Raises
    ------
    ValueError
        For an unknown name.
    """
    if isinstance(spec, Reference):
        return spec
    if isinstance(spec, str):
        if spec not in REFERENCES:
            raise ValueError(
                f"unknown reference {spec!r}; built-ins are {sorted(REFERENCES)}, or pass a callable t -> (r, r_dot, r_ddot)"
            )
        return REFERENCES[spec]()
    return CallableReference(spec)
