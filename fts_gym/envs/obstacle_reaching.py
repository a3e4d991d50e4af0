"""ObstacleReaching: reach a goal around a circular obstacle (paper section "Obstacle Avoidance Using Barrier Function Based Controller")."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from fts_gym.core.validation import (
    MAX_STATE_DIM,
    boolean,
    bounded_array,
    bounded_nonnegative,
    bounded_positive,
    dimension,
    real_values,
)
from fts_gym.envs._perturbed import IntegratorPlant
from fts_gym.envs._perturbed import install as install_perturbation
from fts_gym.envs._streams import RandomBatch
from fts_gym.envs.base import FiniteTimeEnv, TaskParameter
from fts_gym.envs.vector import FiniteTimeVectorEnv
from fts_gym.systems import ARRAY, SCALAR, single_integrator_step, squared_norm
from fts_gym.systems._ops import add_scaled, difference, dot, subtract_scaled

#: Draws after which a rejection loop (a start, a randomized layout) gives up with an error. The
#: construction probe refuses regions where under MIN_START_ACCEPTANCE of its draws are accepted,
#: so a region it lets through fails here only with a vanishing probability (about e^-100 at an
#: acceptance of 1e-3, e^-50 at half that).
MAX_DRAWS = 100_000
#: The start-region probe at construction: attempts per layout, and the smallest accepted fraction.
PROBE_DRAWS = 4096
MIN_START_ACCEPTANCE = 1e-3
#: Randomized layouts the probe draws, and how many of the accepted ones it tests starts on.
PROBE_LAYOUTS = 512
PROBE_LAYOUTS_USED = 8


class ObstacleReachingEnv(FiniteTimeEnv):
    r"""Drive a single integrator to a goal while keeping a safe distance from an obstacle.

    ## Description
    Single integrator :math:`\dot x = u`, :math:`x, u \in \mathbb R^n` (eq. ``sin int``),
    goal :math:`\tau = [10, 20]`, a spherical obstacle at :math:`o = [4, 6]` of radius
    1, a required margin of 1, so the safe distance is :math:`d_c = 2`, as in the
    paper's simulation. The straight line from the default start region to the
    goal passes within ``d_c`` of the obstacle: a policy must go around it. With
    ``randomize_layout=True`` the goal and obstacle are redrawn every episode,
    keeping the paper's assumption :math:`\|o - \tau\| > 2 d_c`.

    ## Action Space
    ``Box(-1, 1, (n,), float32)``; velocity ``u = clip(a, -1, 1) * action_scale`` (m/s,
    default scale 5.0 per component).

    ## Observation Space
    ``Box(-inf, inf, (2n,), float64)``:

    | Num      | Observation                  | Unit |
    |----------|------------------------------|------|
    | 0..n-1   | offset to goal ``x - tau``   | m    |
    | n..2n-1  | offset to obstacle ``x - o`` | m    |

    The barrier-function controller (eqs. ``BF eq``, ``u consens``) needs exactly
    these two offsets and the safe distance, so a randomized layout is fully observed.

    ## Rewards
    See :class:`~fts_gym.envs.base.FiniteTimeEnv`, with ``e = ||x - tau||``,
    ``error_scale = 10``, ``cost = 1`` on a step that ends with
    ``||x - o|| < safe_distance`` (weight 1 per second) and a penalty of 10 on collision.

    ## Starting State
    Uniform in the ball of radius ``start_radius`` (2) about ``start_center`` (the origin),
    redrawn while it lies within ``safe_distance`` of the obstacle or within
    ``ray_clearance`` (0.5) of the ray that continues from the obstacle away from the goal.
    On that ray the barrier's gradient has a saddle (Lemma ``BF NZ``): a start
    exactly on it converges to the saddle instead of the goal, and starts near it
    are slow. ``reset(options={"initial_state": x})`` may start anywhere outside
    the obstacle itself, on the ray included.

    ## Episode End
    Terminates on collision (``||x - o|| < obstacle_radius``); truncated after
    ``max_episode_steps`` (300 steps = 15 s). Reaching the goal does not end the episode.

    ## Arguments
    ``gym.make("fts_gym/ObstacleReaching-v0", n=2, goal=[10, 20], obstacle=[4, 6],
    obstacle_radius=1.0, safe_distance=2.0, dt=0.05, action_scale=5.0,
    goal_tolerance=0.05, randomize_layout=False, start_center=None, start_radius=2.0,
    ray_clearance=0.5, render_mode=None, perturbation=None)``

    ## Perturbations
    ``perturbation`` (a :class:`~fts_gym.systems.perturbations.Perturbation`, a dict of its
    fields or a JSON string; off by default): matched ``x' = G (u + d)`` or unmatched
    ``x' = G u + d`` with ``d`` held over the period (exact: ``x + dt G (u + d)``); the
    mismatch scales each component's input gain ``G``; sensor noise on the position
    (the same noise in both offsets); input delay of whole periods. Infos:
    ``disturbance``, ``observation_noise``, ``mismatch``, ``applied_input``.

    ## Version History
    * v0: initial version (perturbations added as an option, off by default: the
      nominal task is bit for bit unchanged, so no version bump).
    """

    _safe_distance: float
    _obstacle_radius: float
    _start_radius: float
    _ray_clearance: float

    goal = TaskParameter()
    obstacle = TaskParameter()
    obstacle_radius = TaskParameter()
    safe_distance = TaskParameter()
    randomize_layout = TaskParameter()
    start_center = TaskParameter()
    start_radius = TaskParameter()
    ray_clearance = TaskParameter()

    episode_parameter_names: ClassVar[dict[str, str]] = {"goal": "_goal_c", "obstacle": "_obstacle_c"}

    action_dim: int
    error_scale = 10.0
    state_doc = "the position x"

    def __init__(
        self,
        n: int = 2,
        goal: Sequence[float] | None = None,
        obstacle: Sequence[float] | None = None,
        obstacle_radius: float = 1.0,
        safe_distance: float = 2.0,
        dt: float = 0.05,
        action_scale: float | Sequence[float] = 5.0,
        goal_tolerance: float = 0.05,
        randomize_layout: bool = False,
        start_center: Sequence[float] | None = None,
        start_radius: float = 2.0,
        ray_clearance: float = 0.5,
        render_mode: str | None = None,
        perturbation: Any = None,
    ) -> None:
        name = type(self).__name__
        n = dimension(name, "n", n, 2, MAX_STATE_DIM)
        self.state_dim = self.action_dim = n
        self.obs_dim = 2 * n
        self.goal = bounded_array(name, "goal", _pad([10.0, 20.0], n) if goal is None else goal, (n,))
        self.obstacle = bounded_array(
            name, "obstacle", _pad([4.0, 6.0], n) if obstacle is None else obstacle, (n,)
        )
        self.obstacle_radius = bounded_positive(name, "obstacle_radius", obstacle_radius)
        self.safe_distance = bounded_positive(name, "safe_distance", safe_distance)
        if self.safe_distance < self.obstacle_radius:
            raise ValueError(
                f"{name}: safe_distance ({safe_distance!r}) must be at least obstacle_radius ({obstacle_radius!r})"
            )
        self.randomize_layout = boolean(name, "randomize_layout", randomize_layout)
        self.start_center = bounded_array(
            name, "start_center", np.zeros(n) if start_center is None else start_center, (n,)
        )
        self._start_center_c = self.start_center.tolist()
        self.start_radius = bounded_positive(name, "start_radius", start_radius)
        self.ray_clearance = bounded_nonnegative(name, "ray_clearance", ray_clearance)
        self._check_layout(self.goal, self.obstacle)
        if (
            not self.randomize_layout
            and np.linalg.norm(self.start_center - self.obstacle) <= self.safe_distance
        ):
            raise ValueError(
                f"{name}: start_center {start_center!r} lies within safe_distance of the obstacle"
            )
        self._set_layout(self.goal, self.obstacle)
        self._check_start_region()
        super().__init__(dt, action_scale, goal_tolerance, render_mode)
        install_perturbation(self, perturbation, IntegratorPlant)

    def _check_layout(self, goal: np.ndarray, obstacle: np.ndarray) -> None:
        gap = float(np.linalg.norm(obstacle - goal))
        if gap <= 2.0 * self.safe_distance:
            raise ValueError(
                f"{type(self).__name__}: the paper assumes ||obstacle - goal|| > 2 * safe_distance = "
                f"{2 * self.safe_distance}; got goal={goal.tolist()}, obstacle={obstacle.tolist()} ({gap:.3f} apart)"
            )

    def _set_layout(self, goal: np.ndarray, obstacle: np.ndarray) -> None:
        TaskParameter.redraw(self, "goal", np.array(goal, dtype=np.float64))
        TaskParameter.redraw(self, "obstacle", np.array(obstacle, dtype=np.float64))
        # Components read by the physics hooks: floats here, arrays in the vector env.
        self._goal_c: list[Any] = [float(v) for v in self.goal]
        axis = self.obstacle - self.goal
        # Direction of the saddle ray (Lemma BF NZ), as components for the start sampler.
        self._ray_axis_c = (axis / np.sqrt(squared_norm(list(axis)))).tolist()
        self._obstacle_c: list[Any] = [float(v) for v in self.obstacle]

    # ------------------------------------------------------------------ physics hooks
    def _advance(self, state: list[Any], k: Any, u: list[Any], ops: Any) -> list[Any]:
        return single_integrator_step(state, u, self._dt)

    def _measure(self, state: list[Any], k: Any, ops: Any) -> tuple[list[Any], Any, Any, Any]:
        to_goal = difference(state, self._goal_c)
        to_obstacle = difference(state, self._obstacle_c)
        clearance = ops.sqrt(squared_norm(to_obstacle))
        return (
            to_goal + to_obstacle,
            ops.sqrt(squared_norm(to_goal)),
            clearance < self._safe_distance,
            clearance < self._obstacle_radius,
        )

    # ------------------------------------------------------------------ episodes
    @property
    def randomizes_task(self) -> bool:  # type: ignore[override]
        return self.randomize_layout

    def _new_episode(self, rng: np.random.Generator) -> None:
        if not self.randomize_layout:
            return
        for _ in range(MAX_DRAWS):
            layout = self._layout_attempt(rng)
            if layout is not None:
                self._set_layout(*layout)
                return
        raise ValueError(
            f"{type(self).__name__}: randomize_layout=True drew {MAX_DRAWS} layouts and none keeps the obstacle "
            f"farther than safe_distance + start_radius = {self.safe_distance + self.start_radius:g} from "
            f"start_center and farther than 2 * safe_distance from the goal; use a smaller start_radius or safe_distance"
        )

    def _layout_attempt(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray] | None:
        """One draw of a randomized layout: ``(goal, obstacle)``, or ``None`` if it is rejected."""
        n = self.state_dim
        goal = self.start_center + _pad([10.0, 20.0], n) + rng.uniform(-5.0, 5.0, size=n)
        along = self.start_center + rng.uniform(0.25, 0.6) * (goal - self.start_center)
        obstacle = along + rng.uniform(-1.5, 1.5, size=n)
        clear_of_start = np.linalg.norm(obstacle - self.start_center) > self.safe_distance + self.start_radius
        if clear_of_start and np.linalg.norm(obstacle - goal) > 2.0 * self.safe_distance:
            return goal, obstacle
        return None

    def _check_start_region(self) -> None:
        """Refuse, at construction, a start region from which no (or almost no) start may be drawn.

        Exact cases first: the start ball lies within ``safe_distance`` of the
        obstacle, or within ``ray_clearance`` of the saddle ray (distance to a
        convex set is 1-Lipschitz, so the ball lies in the set when its centre's
        distance plus its radius is at most the set's width). Then a fixed
        probe (:data:`PROBE_DRAWS` attempts of the sampler, from a generator of
        its own, on each of up to :data:`PROBE_LAYOUTS` layouts): fewer than
        :data:`MIN_START_ACCEPTANCE` of them accepted means a start would take
        thousands of draws. The env's own random streams are not touched.
        """
        name = type(self).__name__
        region = f"start_center={self.start_center.tolist()}, start_radius={self.start_radius:g}"
        probe = np.random.default_rng(0)
        original = layouts = [(self.goal, self.obstacle)]
        if self.randomize_layout:
            drawn = [self._layout_attempt(probe) for _ in range(PROBE_LAYOUTS)]
            layouts = [layout for layout in drawn if layout is not None]
            if not layouts:
                raise ValueError(
                    f"{name}: randomize_layout=True with {region}, safe_distance={self.safe_distance:g}: none of "
                    f"{PROBE_LAYOUTS} drawn layouts keeps the obstacle farther than safe_distance + start_radius "
                    f"= {self.safe_distance + self.start_radius:g} from start_center and farther than "
                    f"2 * safe_distance from the goal; use a smaller start_radius or safe_distance"
                )
            layouts = layouts[:PROBE_LAYOUTS_USED]
        accepted = 0.0
        for goal, obstacle in layouts:
            self._set_layout(goal, obstacle)
            offset = self.start_center - self.obstacle
            if float(np.linalg.norm(offset)) + self.start_radius <= self.safe_distance:
                raise ValueError(
                    f"{name}: the start ball ({region}) lies within safe_distance={self.safe_distance:g} of the "
                    f"obstacle {self.obstacle.tolist()}: no start may be drawn"
                )
            ray = float(self._saddle_ray_distance(offset.tolist(), SCALAR))
            if self.ray_clearance > 0.0 and ray + self.start_radius <= self.ray_clearance:
                raise ValueError(
                    f"{name}: the start ball ({region}) lies within ray_clearance={self.ray_clearance:g} of the "
                    f"saddle ray behind the obstacle (its centre is {ray:.3g} from it): no start may be drawn; "
                    "use a smaller ray_clearance or move the start region"
                )
            directions = probe.standard_normal((self.state_dim, PROBE_DRAWS))
            accepted += float(
                np.mean(self._start_attempt(list(directions), probe.random(PROBE_DRAWS), ARRAY)[1])
            )
        self._set_layout(*original[0])
        if accepted / len(layouts) < MIN_START_ACCEPTANCE:
            raise ValueError(
                f"{name}: fewer than {MIN_START_ACCEPTANCE:g} of the start ball ({region}) lies farther than "
                f"safe_distance={self.safe_distance:g} from the obstacle and ray_clearance={self.ray_clearance:g} "
                "from the saddle ray: starts would take thousands of draws; enlarge the start region or lower "
                "safe_distance / ray_clearance"
            )

    def _episode_task(self) -> Any:
        return (self.goal.copy(), self.obstacle.copy())

    def _restore_episode_task(self, task: Any) -> None:
        self._set_layout(*task)

    def _episode_parameters(self) -> dict[str, list[float]]:
        if not self.randomize_layout:
            return {}
        return {"_goal_c": list(self._goal_c), "_obstacle_c": list(self._obstacle_c)}

    #: Rejection rounds with at least this many pending starts run on arrays; smaller
    #: remainders (most retries) are drawn one start at a time in Python floats.
    _ARRAY_ROUND_MIN = 24

    def _sample_initial_states(self, streams: RandomBatch) -> np.ndarray:
        # Rejection sampling: every pending start draws (direction, radius) from its
        # own generator, in the same order as alone, until accepted. Both back ends
        # run the same attempt (_start_attempt) with the same bits, so which one a
        # start takes depends only on speed. Only for n = 2 is the radius's root a
        # square root (NumPy's array ** 0.5 is sqrt); other roots need NumPy's
        # power, whose SIMD result need not match libm's pow, so they stay on arrays.
        n = self.state_dim
        rngs = streams.generators()
        out = np.empty((len(rngs), n))
        pending = np.arange(len(rngs))
        array_round_min = self._ARRAY_ROUND_MIN if n == 2 else 1
        rounds = 0
        while pending.size >= array_round_min and rounds < MAX_DRAWS:
            rounds += 1
            draws = np.empty((pending.size, n + 1))
            for i, row in zip(pending.tolist(), draws):
                # standard_normal into the row is normal(size=n) without the copy (0 + 1 z = z,
                # up to the sign of a zero, which the start does not see).
                rngs[i].standard_normal(out=row[:n])
                row[n] = rngs[i].random()
            x, accepted = self._start_attempt(list(draws[:, :n].T), draws[:, n], ARRAY)
            out[pending[accepted]] = np.array(x).T[accepted]
            pending = pending[~accepted]
        for i in pending.tolist():
            rng = rngs[i]
            for _ in range(rounds, MAX_DRAWS):
                direction = rng.standard_normal(n).tolist()
                x, accepted = self._start_attempt(direction, rng.random(), SCALAR)
                if accepted:
                    out[i] = x
                    break
            else:
                raise ValueError(
                    f"{type(self).__name__}: no start accepted in {MAX_DRAWS} draws from the start ball "
                    f"(start_center={self.start_center.tolist()}, start_radius={self.start_radius:g}) outside "
                    f"safe_distance={self.safe_distance:g} of the obstacle {self.obstacle.tolist()} and "
                    f"ray_clearance={self.ray_clearance:g} of the saddle ray"
                )
        return out

    def _start_attempt(self, direction: list[Any], fraction: Any, ops: Any) -> tuple[list[Any], Any]:
        """One attempt of the start sampler: a point uniform in the start ball, and whether it may start.

        ``direction`` (standard normal components) and ``fraction`` (uniform in
        [0, 1)) are the attempt's draws: floats (``SCALAR``) or arrays (``ARRAY``).
        """
        scale = self._start_radius * ops.root(fraction, self.state_dim) / ops.sqrt(squared_norm(direction))
        x = add_scaled(self._start_center_c, scale, direction)
        offset = difference(x, self._obstacle_c)
        accepted = ops.sqrt(squared_norm(offset)) > self._safe_distance
        if self._ray_clearance > 0.0:
            accepted = accepted & (self._saddle_ray_distance(offset, ops) >= self._ray_clearance)
        return x, accepted

    def distance_to_saddle_ray(self, x: Sequence[float]) -> float:
        """Distance from ``x`` to the ray ``{o + s (o - tau), s >= 0}`` that holds the barrier's saddle (Lemma BF NZ)."""
        point = real_values(type(self).__name__, "x", x, (self.state_dim,))
        offset = [float(v) - o for v, o in zip(point.tolist(), self._obstacle_c)]
        return float(self._saddle_ray_distance(offset, SCALAR))

    def _saddle_ray_distance(self, offset: list[Any], ops: Any) -> Any:
        """Distance to the saddle ray of a point given by its offset components ``x - o``."""
        axis = self._ray_axis_c
        along = ops.positive_part(dot(offset, axis))
        return ops.sqrt(squared_norm(subtract_scaled(offset, along, axis)))

    def _check_initial_state(self, state: np.ndarray) -> None:
        distance = float(np.linalg.norm(state - self.obstacle))
        if distance <= self.obstacle_radius:
            raise ValueError(
                f"{type(self).__name__}: initial_state {state.tolist()} is inside the obstacle "
                f"(distance {distance:.3f} <= obstacle_radius {self.obstacle_radius})"
            )

    def _scene(self) -> dict[str, Any]:
        return {
            "vehicle": np.array(self._state[:2]),
            "heading": None,
            "goal": self.goal[:2].copy(),
            "path": None,
            "trail": np.array(self._trail),
            "obstacles": [(self.obstacle[:2].copy(), self.obstacle_radius, self.safe_distance)],
            "text": f"t={self.t:5.2f}s  |x-tau|={self._error_norm(self._state, self._step_index, SCALAR):.3f}",
        }


def _pad(values: list[float], n: int) -> np.ndarray:
    out = np.zeros(n)
    out[: len(values)] = values
    return out


class ObstacleReachingVectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`ObstacleReachingEnv` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it."""

    env_class = ObstacleReachingEnv
