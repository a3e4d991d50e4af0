"""ScalarTracking: a scalar linear plant tracking a time-varying reference (paper Lemma ``Sclr FT``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from fts_gym.core.validation import bounded_array, bounded_positive, step_coefficients
from fts_gym.envs._perturbed import ScalarPlant
from fts_gym.envs._perturbed import install as install_perturbation
from fts_gym.envs._streams import RandomBatch
from fts_gym.envs.base import FiniteTimeEnv, TaskParameter
from fts_gym.envs.linear import shell_starts, start_shell
from fts_gym.envs.vector import FiniteTimeVectorEnv
from fts_gym.systems import SCALAR, norm
from fts_gym.systems.scalar import ScalarZOH, sinusoid_reference


def _bounded_float(owner: str, name: str, value: Any) -> float:
    """A real number of magnitude at most 1e30, as every env bounds its parameters."""
    return float(bounded_array(owner, name, value, ()))


class ScalarTrackingEnv(FiniteTimeEnv):
    r"""Make the scalar plant ``x' = a x + b u`` track a time-varying reference ``x_d(t)``.

    ## Description
    Lemma ``Sclr FT`` of Garg & Panagou: :math:`\dot x = a x + b u` with :math:`b \ne 0`
    converges in finite time to any :math:`C^1` trajectory :math:`x^d(t)` under
    eq. ``scrl u``. The reference is the sinusoid
    :math:`x^d(t) = \text{offset} + \text{amplitude}\,\sin(\text{frequency}\; t)`
    (default :math:`\sin t`; ``frequency = 0`` gives a constant set point). The
    default plant ``a = 1, b = 1`` is unstable. The input is held over each
    control period ``dt`` and the state advances by the exact solution
    :math:`x^+ = e^{a\,dt}x + b\,(e^{a\,dt}-1)/a\;u` (:class:`~fts_gym.systems.scalar.ScalarZOH`).

    ## Action Space
    ``Box(-1, 1, (1,), float32)``; the physical input is ``u = clip(a, -1, 1) * action_scale``.

    | Num | Action    | Unit          | Default scale |
    |-----|-----------|---------------|---------------|
    | 0   | input u   | state units/s | 10.0          |

    ## Observation Space
    ``Box(-inf, inf, (3,), float64)``:

    | Num | Observation                       | Unit          |
    |-----|-----------------------------------|---------------|
    | 0   | tracking error ``x - x_d(t)``     | state units   |
    | 1   | reference ``x_d(t)``              | state units   |
    | 2   | reference rate ``x_d_dot(t)``     | state units/s |

    Exactly what eq. ``scrl u`` needs: the error, the state ``x = e + x_d`` for the
    drift term ``-a x``, and the feed-forward ``x_d_dot``.

    ## Physical state
    ``(x,)``, in ``info["state"]``.

    ## Rewards
    See :class:`~fts_gym.envs.base.FiniteTimeEnv`, with ``e = |x - x_d(t)|`` and
    ``error_scale = 1``. No safety constraint (``cost`` is always 0).

    ## Starting State
    ``x_d(0) + U(-start_spread, start_spread)`` with ``start_spread = 2``, from
    ``self.np_random``; ``reset(options={"initial_state": [x]})`` starts from a given state.

    ## Rendering
    The ``(t, x)`` plane: the reference curve ``x_d`` from ``t - 6`` to ``t + 2`` s, the
    state's trail and the current point ``(t, x)``.

    ## Episode End
    Never terminates (settling is measured: reach and stay); truncated after
    ``max_episode_steps`` (200 steps = 10 s at the default ``dt``).

    ## Arguments
    ``gym.make("fts_gym/ScalarTracking-v0", a=1.0, b=1.0, amplitude=1.0, frequency=1.0,
    offset=0.0, dt=0.05, action_scale=10.0, goal_tolerance=0.05, start_spread=2.0,
    render_mode=None, perturbation=None)``; ``b`` must be nonzero, the others finite (``dt``,
    ``action_scale``, ``goal_tolerance``, ``start_spread`` positive).

    ## Perturbations
    ``perturbation`` (a :class:`~fts_gym.systems.perturbations.Perturbation`, a dict of its
    fields or a JSON string; off by default): matched ``x' = a x + b (u + d)`` or unmatched
    ``x' = a x + b u + d`` with ``d`` held over the period (exact closed form,
    :func:`~fts_gym.systems.perturbations.scalar_coefficients`); the mismatch scales ``a``
    and ``b``; sensor noise on ``x`` (the error; the reference terms are exact); input
    delay of whole periods. Infos: ``disturbance``, ``observation_noise``, ``mismatch``,
    ``applied_input``.

    ## Version History
    * v0: initial version (perturbations added as an option, off by default: the
      nominal task is bit for bit unchanged, so no version bump).
    """

    a = TaskParameter()
    b = TaskParameter()
    amplitude = TaskParameter()
    frequency = TaskParameter()
    offset = TaskParameter()
    start_spread = TaskParameter()

    # the values behind the task parameters (set through TaskParameter; read directly on the hot path)
    _a: float
    _b: float
    _amplitude: float
    _frequency: float
    _offset: float
    _dt: float

    state_dim = 1
    action_dim = 1
    obs_dim = 3
    error_scale = 1.0
    state_doc = "x"

    def __init__(
        self,
        a: float = 1.0,
        b: float = 1.0,
        amplitude: float = 1.0,
        frequency: float = 1.0,
        offset: float = 0.0,
        dt: float = 0.05,
        action_scale: float | Sequence[float] = 10.0,
        goal_tolerance: float = 0.05,
        start_spread: float = 2.0,
        render_mode: str | None = None,
        perturbation: Any = None,
    ) -> None:
        name = type(self).__name__
        self.a = _bounded_float(name, "a", a)
        b = _bounded_float(name, "b", b)
        if b == 0.0:
            raise ValueError(f"{name}: b must be nonzero (Lemma Sclr FT needs b != 0), got {b!r}")
        self.b = b
        self.amplitude = _bounded_float(name, "amplitude", amplitude)
        self.frequency = _bounded_float(name, "frequency", frequency)
        self.offset = _bounded_float(name, "offset", offset)
        self.start_spread = bounded_positive(name, "start_spread", start_spread)
        super().__init__(dt, action_scale, goal_tolerance, render_mode)
        # exp(a dt) overflows past a dt = 709.8; past MAGNITUDE_LIMIT the steps leave float64 (squared errors).
        if self._a * self._dt > 700.0:
            raise ValueError(f"{name}: exp(a * dt) overflows for a = {a!r}, dt = {dt!r}")
        self._zoh = ScalarZOH(self._a, self._b, self._dt)
        step_coefficients(
            name,
            f"a = {a!r}, b = {b!r}, dt = {dt!r}",
            [self._zoh.ad, self._zoh.bd],
            "use a smaller dt, a or b (exp(a * dt) overflows float64 steps)",
        )
        install_perturbation(self, perturbation, ScalarPlant)

    def reference(self, t: Any, ops: Any = SCALAR) -> tuple[Any, Any]:
        """``(x_d(t), x_d_dot(t))`` at time(s) ``t``."""
        return sinusoid_reference(t, self._amplitude, self._frequency, self._offset, ops)

    def _advance(self, state: list[Any], k: Any, u: list[Any], ops: Any) -> list[Any]:
        return [self._zoh.step(state[0], u[0])]

    def _measure(self, state: list[Any], k: Any, ops: Any) -> tuple[list[Any], Any, Any, Any]:
        x_d, x_d_dot = self.reference(k * self._dt, ops)
        error = state[0] - x_d
        return [error, x_d, x_d_dot], norm([error], ops), None, None  # no safety constraint

    def _sample_initial_states(self, streams: RandomBatch) -> np.ndarray:
        x_d = self.reference(0.0)[0]
        # U(-s, s) as s (2 U(0, 1) - 1): Generator.random is the draw a vector env batches.
        return x_d + self.start_spread * (2.0 * streams.uniform(1) - 1.0)

    def _trail_point(self) -> np.ndarray:
        return np.array([self.t, self._state[0]])

    def _scene(self) -> dict[str, Any]:
        t = self.t
        times = np.linspace(max(0.0, t - 6.0), t + 2.0, 80)
        return {
            "vehicle": np.array([t, self._state[0]]),
            "heading": None,
            "goal": np.array([t, self.reference(t)[0]]),
            "path": np.column_stack([times, self.reference(times, np)[0]]),
            "trail": np.array(self._trail),
            "obstacles": (),
            "text": f"t={t:5.2f}s  |x-x_d|={self._error_norm(self._state, self._step_index, SCALAR):.3f}",
        }


class ScalarTrackingVectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`ScalarTrackingEnv` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it."""

    env_class = ScalarTrackingEnv


class ScalarTrackingSaturatedEnv(ScalarTrackingEnv):
    r"""Track ScalarTracking-v0's sinusoid with a quarter of its input, from starts away from the reference.

    ## Description
    The plant and reference of :class:`ScalarTrackingEnv` (Lemma ``Sclr FT``; ``x' = x + u``,
    ``x_d = sin t`` by default) with three changes that make the minimum time at least 45 control
    steps from every start (exact interval bracket, :mod:`fts_gym.optimal.scalar`): the input
    bound is 2.5 instead of 10 (the reference alone needs ``|cos t - sin t| <= 1.41``), the
    control period 0.01 s instead of 0.05 s, and the start error ``|x_0 - x_d(0)|`` lies in
    ``[1.2, 2]`` (a random sign) instead of ``[0, 2]``. No start set of the 0.05 s task reaches
    40 steps: the unstable plant is recoverable only while ``|x| < 2.5``-ish, and from an error
    ``r`` the full input needs about ``ln(U / (U - r))`` s, 2 s (40 steps) only for
    ``r >= 0.86 U``, the edge of what the input can recover.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``; ``u = clip(a, -1, 1) * action_scale`` (default 2.5).

    ## Observation Space
    ``Box(-inf, inf, (3,), float64)``: tracking error ``x - x_d(t)``, reference ``x_d(t)``,
    reference rate ``x_d_dot(t)``, as :class:`ScalarTrackingEnv`.

    ## Physical state
    ``(x,)``, in ``info["state"]``.

    ## Rewards
    See :class:`~fts_gym.envs.base.FiniteTimeEnv`, with ``e = |x - x_d(t)|`` and
    ``error_scale = 1``. No safety constraint.

    ## Starting State
    ``x_d(0) + s r`` with ``s = +-1`` and ``r ~ U(start_radius)``, ``start_radius = (1.2, 2.0)``
    (:func:`~fts_gym.envs.linear.shell_starts`); or ``reset(options={"initial_state": [x]})``.

    ## Episode End
    Never terminates; truncated after ``max_episode_steps`` (500 steps = 5 s).

    ## Arguments
    ``gym.make("fts_gym/ScalarTrackingSaturated-v0", a=1.0, b=1.0, amplitude=1.0, frequency=1.0,
    offset=0.0, dt=0.01, action_scale=2.5, goal_tolerance=0.05, start_radius=(1.2, 2.0),
    render_mode=None, perturbation=None)``; the others as :class:`ScalarTrackingEnv`.

    ## Perturbations
    As :class:`ScalarTrackingEnv`.

    ## Version History
    * v0: initial version.
    """

    start_radius = TaskParameter()
    _start_radius: tuple[float, float]  # the value behind start_radius (set through TaskParameter)

    def __init__(
        self,
        a: float = 1.0,
        b: float = 1.0,
        amplitude: float = 1.0,
        frequency: float = 1.0,
        offset: float = 0.0,
        dt: float = 0.01,
        action_scale: float | Sequence[float] = 2.5,
        goal_tolerance: float = 0.05,
        start_radius: Sequence[float] = (1.2, 2.0),
        render_mode: str | None = None,
        perturbation: Any = None,
    ) -> None:
        inner, outer = start_shell(type(self).__name__, start_radius)
        self.start_radius = (inner, outer)
        super().__init__(
            a=a,
            b=b,
            amplitude=amplitude,
            frequency=frequency,
            offset=offset,
            dt=dt,
            action_scale=action_scale,
            goal_tolerance=goal_tolerance,
            start_spread=outer,
            render_mode=render_mode,
            perturbation=perturbation,
        )

    def _sample_initial_states(self, streams: RandomBatch) -> np.ndarray:
        inner, outer = self._start_radius
        return self.reference(0.0)[0] + shell_starts(streams, 1, inner, outer)


class ScalarTrackingSaturatedVectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`ScalarTrackingSaturatedEnv` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it."""

    env_class = ScalarTrackingSaturatedEnv
