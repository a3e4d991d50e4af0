"""UnicycleTracking: follow a reference trajectory with a unicycle (paper section "Example: Trajectory Tracking")."""

from __future__ import annotations

import array
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from fts_gym.core.validation import bounded_positive
from fts_gym.envs._perturbed import UnicyclePlant
from fts_gym.envs._perturbed import install as install_perturbation
from fts_gym.envs._streams import RandomBatch
from fts_gym.envs.base import FiniteTimeEnv, TaskParameter
from fts_gym.envs.vector import FiniteTimeVectorEnv
from fts_gym.systems import ARRAY, SCALAR, Reference, make_reference, unicycle_step
from fts_gym.systems._ops import QUARTER_TURN


class UnicycleTrackingEnv(FiniteTimeEnv):
    r"""Track a planar reference ``r_g(t)`` with unicycle kinematics.

    ## Description
    The vehicle follows eq. ``uni-sys`` of Garg & Panagou,
    :math:`\dot x = u\cos\theta,\ \dot y = u\sin\theta,\ \dot\theta = \omega`,
    and must drive its position error :math:`r_e = r - r_g(t)` to zero and keep it
    there. The default reference is the paper's :math:`r_g(t) = [t, \cos t]`;
    ``"circle"``, ``"figure_eight"``, ``"line"`` and any callable
    ``t -> (r, r_dot, r_ddot)`` are also accepted. The inputs are held over each
    control period ``dt`` and the state advances along the exact arc.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``; the physical input is ``clip(a, -1, 1) * action_scale``.

    | Num | Action                     | Unit  | Default scale |
    |-----|----------------------------|-------|---------------|
    | 0   | linear speed ``u``         | m/s   | 5.0           |
    | 1   | angular velocity ``omega`` | rad/s | 5.0           |

    ## Observation Space
    ``Box(-inf, inf, (8,), float64)``:

    | Num | Observation                         | Unit   |
    |-----|-------------------------------------|--------|
    | 0-1 | position error ``r - r_g(t)``       | m      |
    | 2-3 | ``cos theta``, ``sin theta``        | -      |
    | 4-5 | reference velocity ``r_g_dot(t)``   | m/s    |
    | 6-7 | reference acceleration ``r_g_ddot`` | m/s^2  |

    This is exactly what the vector-field controller (eqs. ``F-traj``,
    ``path-u``, ``path-w``) needs, including the exact derivative of the field's angle.

    ## Physical state
    ``(x, y, theta)`` (``theta`` not wrapped), in ``info["state"]``.

    ## Rewards
    See :class:`~fts_gym.envs.base.FiniteTimeEnv`: ``e = ||r - r_g(t)||``,
    ``error_scale = 1``. No safety constraint (``cost`` is always 0).

    ## Starting State
    Position ``r_g(0) + U([-2, 2]^2)``, heading ``U(-pi, pi)``, from ``self.np_random``
    (``start_spread`` sets the 2).
    ``reset(options={"initial_state": [x, y, theta]})`` starts from a given state.

    ## Episode End
    Never terminates (settling is measured: reach and stay); truncated after
    ``max_episode_steps`` (200 steps = 10 s at the default ``dt``).

    ## Arguments
    ``gym.make("fts_gym/UnicycleTracking-v0", reference="sinusoid", dt=0.05,
    action_scale=5.0, goal_tolerance=0.05, start_spread=2.0, render_mode=None, perturbation=None)``

    ## Perturbations
    ``perturbation`` (a :class:`~fts_gym.systems.perturbations.Perturbation`, a dict of its
    fields or a JSON string; off by default). Matched disturbance ``(d_u, d_omega)`` on the
    inputs, unmatched ``(d_x, d_y, d_theta)`` on the state derivative; both held over the
    period, and the step stays exact (the arc for the disturbed turn rate, plus
    ``dt (d_x, d_y)``). Mismatch: the speed and turn-rate gains, ``u -> (1 + delta_u) u``,
    ``omega -> (1 + delta_omega) omega``. Sensor noise on ``x, y`` (the error) and the
    heading (rotating ``cos theta, sin theta``); the reference terms are exact. Input
    delay of whole periods. Infos: ``disturbance``, ``observation_noise``, ``mismatch``,
    ``applied_input`` (see :mod:`fts_gym.envs._perturbed`).

    ## Version History
    * v0: initial version (perturbations added as an option, off by default: the
      nominal task is bit for bit unchanged, so no version bump).
    """

    reference = TaskParameter()
    start_spread = TaskParameter()

    state_dim = 3
    hidden_dim = 2  # cos(theta), sin(theta), carried by the exact step
    action_dim = 2
    obs_dim = 8
    error_scale = 1.0
    state_doc = "x, y, theta"

    def __init__(
        self,
        reference: str | Reference | Any = "sinusoid",
        dt: float = 0.05,
        action_scale: float | Sequence[float] = 5.0,
        goal_tolerance: float = 0.05,
        start_spread: float = 2.0,
        render_mode: str | None = None,
        perturbation: Any = None,
    ) -> None:
        self.reference = make_reference(reference)
        self.start_spread = bounded_positive(type(self).__name__, "start_spread", start_spread)
        self._start_half_widths = np.array([self.start_spread, self.start_spread, math.pi])
        super().__init__(dt, action_scale, goal_tolerance, render_mode)
        self._reference_table = ReferenceTable(self.reference, self.dt)
        # |omega| <= action_scale[1] after clipping bounds the half-turn of every step.
        self._small_turn = 0.5 * (self._scale[1] * self.dt) < QUARTER_TURN
        install_perturbation(self, perturbation, UnicyclePlant)

    def _advance(self, state: list[Any], k: Any, u: list[Any], ops: Any) -> list[Any]:
        return unicycle_step(
            state[0], state[1], state[2], state[3], state[4], u[0], u[1], self._dt, ops, self._small_turn
        )

    def _augment(self, starts: np.ndarray) -> np.ndarray:
        heading = starts[:, 2]
        return np.column_stack([starts, np.cos(heading), np.sin(heading)])

    def _reference_at(self, k: Any, ops: Any) -> Sequence[Any]:
        """``(rx, ry, vx, vy, ax, ay)`` at the control instants ``t = k dt`` (see :class:`ReferenceTable`).

        ``k`` is an ``int`` for one env, or for a vector env whose sub-envs are
        all at step ``k`` (floats, shared by every sub-env), or an int array
        when they are at different steps (one gather).
        """
        table = self._reference_table
        if isinstance(k, int):
            if k < table._count:  # the common case, inlined (once per single-env step)
                i = 6 * k
                return table._rows[i : i + 6]
            return table.at(k)
        return table.gather(k)

    def _measure(self, state: list[Any], k: Any, ops: Any) -> tuple[list[Any], Any, Any, Any]:
        rx, ry, vx, vy, ax, ay = self._reference_at(k, ops)
        ex, ey = state[0] - rx, state[1] - ry
        squared = ex * ex
        squared += ey * ey  # in place on arrays
        obs = [ex, ey, state[3], state[4], vx, vy, ax, ay]
        return obs, ops.sqrt_owned(squared), None, None  # no safety constraint

    def _sample_initial_states(self, streams: RandomBatch) -> np.ndarray:
        rx, ry = self._reference_at(0, SCALAR)[:2]
        # U(-w, w) as w (2 U(0, 1) - 1): Generator.random is the draw a vector env batches.
        starts = (2.0 * streams.uniform(3) - 1.0) * self._start_half_widths
        starts[:, 0] += rx
        starts[:, 1] += ry
        return starts

    def _scene(self) -> dict[str, Any]:
        t = self.t
        r = self.reference(t)[0]
        past = np.array([self.reference(s)[0] for s in np.linspace(max(0.0, t - 6.0), t + 2.0, 80)])
        return {
            "vehicle": np.array(self._state[:2]),
            "heading": self._state[2],
            "goal": r,
            "path": past,
            "trail": np.array(self._trail),
            "obstacles": (),
            "text": f"t={t:5.2f}s  |r_e|={self._error_norm(self._state, self._step_index, SCALAR):.3f}",
        }


#: At most this many control instants are tabulated per env (two copies of 6 float64 each, about
#: 1.5 MB); an episode that runs longer evaluates the reference directly at the later instants.
REFERENCE_TABLE_STEPS = 1 << 14


class ReferenceTable:
    """The reference at the control instants ``t_k = k dt``, tabulated lazily in float64 arrays.

    The reference is only ever needed at ``t_k``, so each instant is evaluated
    once and looked up afterwards. The table grows only as episodes reach new
    instants: a built-in reference (a total, cheap function) is evaluated in
    blocks a little ahead (at least 256 instants, doubling), a user callable
    only at the instants reached, so one that is defined only on the episode's
    horizon is never called past it. The table stops at
    :data:`REFERENCE_TABLE_STEPS` instants; later ones are evaluated directly.
    A direct evaluation gives the same bits as the table: the table is filled
    by the same ``components`` on the array back end, whose ``sin``/``cos``
    agree bitwise with :mod:`math` (:mod:`fts_gym.systems._ops`).

    Two copies are kept, both arrays: a row-major :class:`array.array` (one
    slice gives a row of Python floats, the cheapest lookup for a single env)
    and a ``(6, capacity)`` NumPy array (one gather for a vector env).

    Parameters
    ----------
    reference : Reference
    dt : float
        Control period in seconds.
    """

    def __init__(self, reference: Reference, dt: float, limit: int = REFERENCE_TABLE_STEPS) -> None:
        self.reference, self.dt, self.limit = reference, dt, limit
        self._ahead = reference.tabulate_ahead
        self._rows = array.array("d")
        self._columns = np.empty((6, 0))
        self._count = 0

    def __len__(self) -> int:
        return self._count

    def at(self, k: int) -> Sequence[float]:
        """The six components at instant ``k``, as Python floats."""
        if k >= self._count:
            if k >= self.limit:
                return self.reference.components(k * self.dt, SCALAR)
            self._extend(k)
        i = 6 * k
        return self._rows[i : i + 6]

    def gather(self, k: np.ndarray) -> tuple[np.ndarray, ...]:
        """The six components at the instants ``k`` (an int array), one array each."""
        top = int(k.max(initial=0))
        if top >= self._count:
            if top >= self.limit:
                return tuple(
                    np.broadcast_to(np.asarray(c, dtype=np.float64), k.shape)
                    for c in self.reference.components(k * self.dt, ARRAY)
                )
            self._extend(top)
        return tuple(self._columns[:, k])

    def _extend(self, k: int) -> None:
        """Tabulate up to instant ``k`` at least (further ahead for a built-in reference)."""
        old = self._count
        new = min(max(2 * old, k + 1, 256), self.limit) if self._ahead else k + 1
        times = np.arange(old, new) * self.dt
        block = np.empty((6, new - old))
        for j, c in enumerate(self.reference.components(times, ARRAY)):
            block[j] = c
        if new > self._columns.shape[1]:
            capacity = min(max(2 * self._columns.shape[1], new), self.limit)
            grown = np.empty((6, capacity))
            grown[:, :old] = self._columns[:, :old]
            self._columns = grown
        self._columns[:, old:new] = block
        self._rows.frombytes(np.ascontiguousarray(block.T).tobytes())
        self._count = new


class UnicycleTrackingVectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`UnicycleTrackingEnv` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it."""

    env_class = UnicycleTrackingEnv
