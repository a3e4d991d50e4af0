"""MultiObstacleReaching: reach a goal through a random field of discs, with held-out layouts.

The single integrator of the paper's section "Obstacle Avoidance Using Barrier Function Based
Controller" (eq. ``sin int``) with several obstacles, their layout redrawn every episode by a
seeded generator (:func:`draw_layout`). Layouts of the ``"train"`` and ``"test"`` splits come
from disjoint seed streams, so a policy trained on one is scored on scenes it never saw.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar, NamedTuple

import numpy as np

from fts_gym.core.validation import (
    MAGNITUDE_LIMIT,
    bounded_nonnegative,
    bounded_positive,
    dimension,
    quote,
    real_values,
)
from fts_gym.envs._perturbed import DiscFieldPlant
from fts_gym.envs._perturbed import install as install_perturbation
from fts_gym.envs._streams import RandomBatch
from fts_gym.envs.base import FiniteTimeEnv, TaskParameter
from fts_gym.envs.vector import FiniteTimeVectorEnv
from fts_gym.systems import SCALAR, single_integrator_step, squared_norm
from fts_gym.systems._ops import add_scaled, difference

#: The documented range of ``num_obstacles``.
MAX_OBSTACLES = 12
#: The layout splits and the spawn key of each one's seed stream (disjoint streams).
LAYOUT_SPLITS = {"train": 0, "test": 1}
#: Attempts to place one obstacle before the layout is drawn again, and whole layouts tried.
PLACEMENT_ATTEMPTS = 100
LAYOUT_ATTEMPTS = 200
#: Layouts drawn at construction to refuse parameters under which layouts can hardly be drawn.
PROBE_LAYOUTS = 8
#: Where obstacle centres are drawn: a fraction of the way from the start centre to the goal, and
#: a lateral offset (metres) from that line, so that most layouts block the straight path.
ALONG_RANGE = (0.15, 0.85)
LATERAL_SPREAD = 5.0


class LayoutError(ValueError):
    """No layout could be drawn with the env's parameters; the message names them."""


class Layout(NamedTuple):
    """One scene: the goal, the obstacle centres and radii, and their safe distances (radius + margin)."""

    goal: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    safe_distances: np.ndarray


def draw_layout(
    rng: np.random.Generator,
    num_obstacles: int,
    start_center: np.ndarray,
    start_radius: float,
    safety_margin: float,
    radius_range: tuple[float, float],
    goal_distance_range: tuple[float, float],
    obstacle_gap: float,
) -> Layout:
    r"""Draw one layout from ``rng`` that keeps the paper's assumptions, each by construction.

    The goal lies at a distance drawn from ``goal_distance_range`` from ``start_center`` in a
    uniformly drawn direction. Each obstacle's radius ``r`` is drawn from ``radius_range`` (its
    safe distance is ``d = r + safety_margin``) and its centre ``o`` near the segment from the
    start centre to the goal; a centre is redrawn until

    * ``||o - start_center|| > d + start_radius``: the whole start ball lies outside every
      safety disc, so every start is safe;
    * ``||o - goal|| > 2 d``: the paper's assumption :math:`\|o - \tau\| > 2 d_c` (the goal is
      outside every safety disc, with room);
    * ``||o - o'|| > d + d' + obstacle_gap`` for every obstacle placed before: the safety discs
      are pairwise disjoint with a gap, and the complement of finitely many disjoint closed
      discs in the plane is path-connected, so a collision-free path from every start to the
      goal exists (:func:`fts_gym.optimal.visibility.visibility_bracket` builds one).

    An obstacle that cannot be placed in :data:`PLACEMENT_ATTEMPTS` draws restarts the layout;
    after :data:`LAYOUT_ATTEMPTS` layouts :class:`LayoutError` is raised.
    """
    sx, sy = float(start_center[0]), float(start_center[1])
    # The draws in stream order: per layout the goal's angle and distance, then per candidate
    # centre its radius, position along the path and lateral offset. A block of them is drawn at
    # once (Generator.uniform(a, b) is a + (b - a) * random(), so the values are those of one call
    # per draw) and each obstacle's candidates are tested together; the first accepted one is kept.
    stream = _Draws(rng, 3 * PLACEMENT_ATTEMPTS)
    budget = 3 * PLACEMENT_ATTEMPTS
    for _ in range(LAYOUT_ATTEMPTS):
        first, second = stream.take(2).tolist()
        angle = 0.0 + (2.0 * math.pi - 0.0) * first
        distance = goal_distance_range[0] + (goal_distance_range[1] - goal_distance_range[0]) * second
        ax, ay = math.cos(angle), math.sin(angle)
        gx, gy = sx + distance * ax, sy + distance * ay
        placed: list[tuple[float, float, float, float]] = []  # (x, y, radius, safe distance)
        for _ in range(num_obstacles):
            draws = stream.take(budget).reshape(PLACEMENT_ATTEMPTS, 3)
            r = radius_range[0] + (radius_range[1] - radius_range[0]) * draws[:, 0]
            d = r + safety_margin
            along = (ALONG_RANGE[0] + (ALONG_RANGE[1] - ALONG_RANGE[0]) * draws[:, 1]) * distance
            lateral = -LATERAL_SPREAD + (LATERAL_SPREAD - -LATERAL_SPREAD) * draws[:, 2]
            ox, oy = sx + along * ax - lateral * ay, sy + along * ay + lateral * ax
            ok = (_distance(ox - sx, oy - sy) > d + start_radius) & (_distance(ox - gx, oy - gy) > 2.0 * d)
            for px, py, _, pd in placed:
                ok &= _distance(ox - px, oy - py) > d + pd + obstacle_gap
            if not ok.any():
                break
            k = int(np.argmax(ok))
            placed.append((float(ox[k]), float(oy[k]), float(r[k]), float(d[k])))
            stream.give_back(3 * (PLACEMENT_ATTEMPTS - k - 1))  # the candidates after the accepted one
        if len(placed) == num_obstacles:
            table = np.array(placed)
            return Layout(np.array([gx, gy]), table[:, :2].copy(), table[:, 2].copy(), table[:, 3].copy())
    raise LayoutError(
        f"MultiObstacleReachingEnv: no layout of {num_obstacles} obstacles (radius_range={list(radius_range)}, "
        f"safety_margin={safety_margin:g}, obstacle_gap={obstacle_gap:g}, goal_distance_range="
        f"{list(goal_distance_range)}, start_radius={start_radius:g}) in {LAYOUT_ATTEMPTS} attempts; "
        "use fewer or smaller obstacles, a smaller gap or a longer goal distance"
    )


class _Draws:
    """A generator's ``random()`` values in order, read in blocks; values read ahead can be given back."""

    def __init__(self, rng: np.random.Generator, chunk: int) -> None:
        self._rng, self._chunk = rng, chunk
        self._buffer = np.empty(0)
        self._next = 0

    def take(self, count: int) -> np.ndarray:
        if self._next + count > len(self._buffer):
            fresh = self._rng.random(max(count, self._chunk))
            self._buffer = np.concatenate([self._buffer[self._next :], fresh])
            self._next = 0
        out = self._buffer[self._next : self._next + count]
        self._next += count
        return out

    def give_back(self, count: int) -> None:
        self._next -= count


def _distance(dx: Any, dy: Any) -> Any:
    return np.sqrt(dx * dx + dy * dy)


def layout_generator(split: str, layout_seed: int) -> np.random.Generator:
    """The generator of layout ``layout_seed`` of ``split``: ``SeedSequence(layout_seed, spawn_key=(k,))``.

    The two splits' spawn keys differ, so their streams are disjoint for every pair of seeds.
    """
    return np.random.default_rng(np.random.SeedSequence(layout_seed, spawn_key=(LAYOUT_SPLITS[split],)))


class MultiObstacleReachingEnv(FiniteTimeEnv):
    r"""Drive a single integrator to a goal through a random field of discs, keeping a safe distance from each.

    ## Description
    Single integrator :math:`\dot x = u`, :math:`x, u \in \mathbb R^2` (eq. ``sin int``), with
    ``num_obstacles`` discs (default 6, range 1-12) of radius :math:`r_i` drawn from
    ``radius_range`` (0.5-1.5 m) and safe distance :math:`d_i = r_i + ` ``safety_margin`` (1 m,
    the paper's margin). Every episode draws a new layout (goal and discs) with
    :func:`draw_layout`: the goal 18-24 m from the start centre in a uniform direction, the discs
    near the straight path, so that most layouts block it. Each layout keeps the paper's
    assumptions (start and goal outside every safety disc, the goal farther than :math:`2 d_i`
    from every obstacle) and a collision-free path exists (the safety discs are disjoint, with a
    gap of ``obstacle_gap``); :func:`draw_layout` says how each is guaranteed.

    ``layouts`` picks the split the layouts come from: ``"train"`` (default) or ``"test"``.
    Each reset draws a layout seed from ``np_random`` and builds the layout from the split's own
    seed stream (:func:`layout_generator`), so the two splits never share a layout: train on
    ``"train"``, score on ``"test"``. The current layout's seed is ``env.layout_seed``.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``; velocity ``u = clip(a, -1, 1) * action_scale`` (m/s, default
    5.0 per component).

    ## Observation Space
    ``Box(-inf, inf, (2 + 3 K,), float64)``, ``K = num_obstacles``:

    | Num            | Observation                                            | Unit |
    |----------------|--------------------------------------------------------|------|
    | 0, 1           | offset to goal ``x - tau``                             | m    |
    | 2 + 3j, 3 + 3j | offset ``x - o`` to the ``j``-th nearest obstacle      | m    |
    | 4 + 3j         | radius ``r`` of the ``j``-th nearest obstacle          | m    |

    Obstacles are sorted by clearance :math:`\|x - o_i\| - d_i` to their safety disc, nearest
    first (ties keep the layout's order). With the margin (a constant of the env), these are
    all the multi-obstacle barrier law (:class:`~fts_gym.controllers.barrier.MultiBarrierExpert`)
    needs, so the layout is fully observed.

    ## Rewards
    See :class:`~fts_gym.envs.base.FiniteTimeEnv`, with ``e = ||x - tau||``, ``error_scale = 10``,
    ``cost = 1`` on a step that ends inside any safety disc (:math:`\|x - o_i\| < d_i`; weight
    1 per second) and a penalty of 100 on collision. The penalty is ten times ObstacleReaching's
    because the episode is longer and the goal farther: an episode that never reaches the goal
    loses up to about 70, so with a penalty of 10 ending it early on a disc would pay (a PPO
    learner found that: 0% success at 7e5 steps, half its episodes ended by collision).

    ## Starting State
    Uniform in the ball of radius ``start_radius`` (1 m) about the origin, which lies outside
    every safety disc by construction. ``reset(options={"initial_state": x})`` may start
    anywhere outside the obstacles themselves (checked against the episode's new layout).

    ## Episode End
    Terminates on collision (:math:`\|x - o_i\| < r_i` for some ``i``); truncated after
    ``max_episode_steps`` (400 steps = 20 s). Reaching the goal does not end the episode.

    ## Arguments
    ``gym.make("fts_gym/MultiObstacleReaching-v0", num_obstacles=6, layouts="train",
    radius_range=(0.5, 1.5), safety_margin=1.0, obstacle_gap=1.0, goal_distance_range=(18, 24),
    start_radius=1.0, dt=0.05, action_scale=5.0, goal_tolerance=0.05, render_mode=None,
    perturbation=None)``

    ## Perturbations
    ``perturbation`` (off by default), as ObstacleReaching's: a matched or unmatched disturbance
    held over the period, an input-gain mismatch per component, sensor noise on the position (the
    same noise in the goal offset and every obstacle offset; the obstacles are sorted by the true
    position), input delay.

    ## Version History
    * v0: initial version.
    """

    _num_obstacles: int
    _start_radius: float
    _safety_margin: float

    num_obstacles = TaskParameter()
    layouts = TaskParameter()
    radius_range = TaskParameter()
    safety_margin = TaskParameter()
    obstacle_gap = TaskParameter()
    goal_distance_range = TaskParameter()
    start_center = TaskParameter()
    start_radius = TaskParameter()
    goal = TaskParameter()
    obstacles = TaskParameter()
    obstacle_radii = TaskParameter()
    safe_distances = TaskParameter()

    episode_parameter_names: ClassVar[dict[str, str]] = {
        "goal": "_goal_c",
        "obstacles": "_obstacle_c",
        "obstacle_radii": "_radius_c",
        "safe_distances": "_safe_c",
    }
    randomizes_task = True

    state_dim = 2
    action_dim = 2
    error_scale = 10.0
    collision_penalty = 100.0
    state_doc = "the position x"

    def __init__(
        self,
        num_obstacles: int = 6,
        layouts: str = "train",
        radius_range: Sequence[float] = (0.5, 1.5),
        safety_margin: float = 1.0,
        obstacle_gap: float = 1.0,
        goal_distance_range: Sequence[float] = (18.0, 24.0),
        start_radius: float = 1.0,
        dt: float = 0.05,
        action_scale: float | Sequence[float] = 5.0,
        goal_tolerance: float = 0.05,
        render_mode: str | None = None,
        perturbation: Any = None,
    ) -> None:
        name = type(self).__name__
        self.num_obstacles = dimension(name, "num_obstacles", num_obstacles, 1, MAX_OBSTACLES)
        if not isinstance(layouts, str) or layouts not in LAYOUT_SPLITS:
            raise ValueError(f"{name}: layouts must be one of {list(LAYOUT_SPLITS)}, got {quote(layouts)}")
        self.layouts = layouts
        self.radius_range = _interval(name, "radius_range", radius_range)
        self.safety_margin = bounded_nonnegative(name, "safety_margin", safety_margin)
        self.obstacle_gap = bounded_positive(name, "obstacle_gap", obstacle_gap)
        self.goal_distance_range = _interval(name, "goal_distance_range", goal_distance_range)
        self.start_radius = bounded_positive(name, "start_radius", start_radius)
        self.start_center = np.zeros(2)
        self.obs_dim = 2 + 3 * self.num_obstacles
        self._layout_seed = 0
        # A first layout, so that the task parameters read before the first reset; the probe
        # also refuses parameters under which layouts can hardly be drawn (LayoutError).
        for seed in range(1, PROBE_LAYOUTS):
            self._draw(seed)
        self._set_layout(self._draw(0))
        super().__init__(dt, action_scale, goal_tolerance, render_mode)
        install_perturbation(self, perturbation, DiscFieldPlant)

    def _draw(self, layout_seed: int) -> Layout:
        return draw_layout(
            layout_generator(self.layouts, layout_seed),
            self._num_obstacles,
            self.start_center,
            self._start_radius,
            self._safety_margin,
            self.radius_range,
            self.goal_distance_range,
            self.obstacle_gap,
        )

    def _set_layout(self, layout: Layout) -> None:
        TaskParameter.redraw(self, "goal", np.array(layout.goal, dtype=np.float64))
        TaskParameter.redraw(self, "obstacles", np.array(layout.centres, dtype=np.float64))
        TaskParameter.redraw(self, "obstacle_radii", np.array(layout.radii, dtype=np.float64))
        TaskParameter.redraw(self, "safe_distances", np.array(layout.safe_distances, dtype=np.float64))
        # Components read by the physics hooks: floats here, arrays (one per sub-env) in the vector env.
        self._goal_c: list[Any] = self.goal.tolist()
        self._obstacle_c: list[Any] = self.obstacles.reshape(-1).tolist()
        self._radius_c: list[Any] = self.obstacle_radii.tolist()
        self._safe_c: list[Any] = self.safe_distances.tolist()

    @property
    def layout_seed(self) -> int:
        """The seed of the current episode's layout in its split (:func:`layout_generator`)."""
        return self._layout_seed

    # ------------------------------------------------------------------ physics hooks
    def _advance(self, state: list[Any], k: Any, u: list[Any], ops: Any) -> list[Any]:
        return single_integrator_step(state, u, self._dt)

    def _measure(self, state: list[Any], k: Any, ops: Any) -> tuple[list[Any], Any, Any, Any]:
        to_goal = difference(state, self._goal_c)
        centres, radii, safe = self._obstacle_c, self._radius_c, self._safe_c
        clearances, surface, fields = [], [], []
        for i in range(self._num_obstacles):
            offset = [state[0] - centres[2 * i], state[1] - centres[2 * i + 1]]
            distance = ops.sqrt(squared_norm(offset))
            # a - b < 0 exactly when a < b in IEEE 754 (no overflow here), so the cost is ||x - o|| < d.
            clearances.append(distance - safe[i])
            surface.append(distance - radii[i])
            fields.append([offset[0], offset[1], radii[i]])
        obs = list(to_goal)
        for offset_x, offset_y, radius in ops.ordered(clearances, fields):
            obs += [offset_x, offset_y, radius]
        return (
            obs,
            ops.sqrt(squared_norm(to_goal)),
            ops.minimum(clearances) < 0.0,
            ops.minimum(surface) < 0.0,
        )

    # ------------------------------------------------------------------ episodes
    def _new_episode(self, rng: np.random.Generator) -> None:
        self._layout_seed = int(rng.integers(0, 2**62))
        self._set_layout(self._draw(self._layout_seed))

    def _sample_initial_states(self, streams: RandomBatch) -> np.ndarray:
        rngs = streams.generators()
        out = np.empty((len(rngs), 2))
        for row, rng in zip(out, rngs):
            direction = rng.standard_normal(2).tolist()
            scale = self._start_radius * math.sqrt(rng.random()) / math.sqrt(squared_norm(direction))
            row[:] = add_scaled(self.start_center.tolist(), scale, direction)
        return out

    def _check_initial_state(self, state: np.ndarray) -> None:
        distance = np.linalg.norm(state[None, :] - self.obstacles, axis=1)
        inside = np.flatnonzero(distance <= self.obstacle_radii)
        if inside.size:
            i = int(inside[0])
            raise ValueError(
                f"{type(self).__name__}: initial_state {state.tolist()} is inside obstacle {i} at "
                f"{self.obstacles[i].tolist()} (distance {distance[i]:.3f} <= radius {self.obstacle_radii[i]:.3f})"
            )

    def _episode_task(self) -> Any:
        return (
            self._layout_seed,
            Layout(
                self.goal.copy(),
                self.obstacles.copy(),
                self.obstacle_radii.copy(),
                self.safe_distances.copy(),
            ),
        )

    def _restore_episode_task(self, task: Any) -> None:
        self._layout_seed, layout = task
        self._set_layout(layout)

    def _episode_parameters(self) -> dict[str, list[float]]:
        return {
            "_goal_c": list(self._goal_c),
            "_obstacle_c": list(self._obstacle_c),
            "_radius_c": list(self._radius_c),
            "_safe_c": list(self._safe_c),
        }

    def clearances(self, x: Sequence[float]) -> np.ndarray:
        """``||x - o_i|| - d_i`` for every obstacle ``i`` of the current layout (negative: inside a safety disc)."""
        point = real_values(type(self).__name__, "x", x, (2,))
        return np.linalg.norm(point[None, :] - self.obstacles, axis=1) - self.safe_distances

    def _scene(self) -> dict[str, Any]:
        return {
            "vehicle": np.array(self._state[:2]),
            "heading": None,
            "goal": self.goal.copy(),
            "path": None,
            "trail": np.array(self._trail),
            "obstacles": [
                (centre.copy(), float(r), float(d))
                for centre, r, d in zip(self.obstacles, self.obstacle_radii, self.safe_distances)
            ],
            "text": f"t={self.t:5.2f}s  |x-tau|={self._error_norm(self._state, self._step_index, SCALAR):.3f}",
        }


def _interval(owner: str, name: str, value: Any) -> tuple[float, float]:
    """A pair ``(low, high)`` with ``0 < low <= high <= MAGNITUDE_LIMIT``, or ``ValueError`` quoting it."""
    pair = real_values(owner, name, value, (2,))
    low, high = float(pair[0]), float(pair[1])
    if not (0.0 < low <= high <= MAGNITUDE_LIMIT):
        raise ValueError(f"{owner}: {name} must be (low, high) with 0 < low <= high, got {quote(value)}")
    return low, high


class MultiObstacleReachingVectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`MultiObstacleReachingEnv` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it.

    The per-episode task parameters read as one row per sub-env: ``goal`` ``(num_envs, 2)``,
    ``obstacles`` ``(num_envs, 2 K)`` (the centres, flattened), ``obstacle_radii`` and
    ``safe_distances`` ``(num_envs, K)``.
    """

    env_class = MultiObstacleReachingEnv
