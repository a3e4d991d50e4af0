r"""A safety filter (shield) on the paper's safe set ``||x - o|| >= d_c``, exact in discrete time.

The obstacle scenario of the paper (section "Obstacle Avoidance Using Barrier
Function Based Controller", eq. ``sin int``: :math:`\dot x = u`) asks the state to
stay in the safe set

.. math:: S = \{x : \|x - o\| \ge d_c\}

(``d_c`` is the env's ``safe_distance``). The env holds each input over a period
``dt``, so the next sampled state is exactly :math:`x' = x + dt\,u`. The filter
replaces a policy's input :math:`u_0` by the nearest input (Euclidean distance in
physical units) in the env's box :math:`[-s, s]` (``s = action_scale``) whose next
state satisfies the half-space condition

.. math:: (x - o) \cdot (x' - o) \ge d_c \|x - o\|.                       \tag{H}

**(H) is sufficient for** :math:`x' \in S` (for :math:`x \ne o`). By Cauchy-Schwarz,

.. math:: \|x' - o\|\,\|x - o\| \ge (x - o) \cdot (x' - o) \ge d_c \|x - o\|,

and dividing by :math:`\|x - o\| > 0` gives :math:`\|x' - o\| \ge d_c`. Geometrically
(H) is the half-space beyond the plane tangent to the sphere of radius ``d_c`` at
the point nearest to ``x``; it is linear in ``u``:

.. math:: g \cdot u \ge b, \qquad g = x - o, \qquad b = \frac{d_c \|g\| - \|g\|^2}{dt}.

It is conservative: an input whose next state is safe but lies outside the
half-space (passing the obstacle sideways) is still moved onto it. From a safe
state (:math:`\|g\| \ge d_c`, so :math:`b \le 0`) ``u = 0`` satisfies (H), so the
problem is feasible and the safe set is forward invariant under the filter.

**The projection** :math:`\min \tfrac12\|u - u_0\|^2` s.t. :math:`g \cdot u \ge b`,
:math:`l \le u \le h` is solved exactly by its multiplier (:func:`project_halfspace_box`):
for a multiplier :math:`\lambda \ge 0` of the half-space, the minimizer over the box is
:math:`u(\lambda) = \mathrm{clip}(u_0 + \lambda g, l, h)`, and
:math:`\varphi(\lambda) = g \cdot u(\lambda)` is continuous, nondecreasing and piecewise
linear, with breakpoints where a component reaches a bound. The KKT conditions
(:math:`\lambda \ge 0`, :math:`\varphi(\lambda) \ge b`, :math:`\lambda(\varphi(\lambda) - b) = 0`)
give :math:`\lambda = 0` if :math:`u_0` already satisfies (H), else the smallest root of
:math:`\varphi(\lambda) = b`, found exactly by sorting the breakpoints, locating the
segment where :math:`\varphi` crosses ``b`` and solving the linear equation on it.

**Infeasible case.** If even :math:`\varphi(\infty) = \max_{l \le u \le h} g \cdot u < b`
(possible only from inside ``d_c + margin``: the state already unsafe, or within the margin), the filter returns
:math:`u(\infty)`: ``h_i`` where ``g_i > 0``, ``l_i`` where ``g_i < 0`` and the proposed
``u0_i`` where ``g_i = 0``, the input nearest to :math:`u_0` among those that maximize
:math:`g \cdot u` (move away from the obstacle as fast as the box allows). At
``x = o`` (``g = 0``, or closer than about 1e-154 m, where :math:`\|g\|^2` underflows:
inside the obstacle, where the episode has ended anyway) no direction is preferred
and the input is left unchanged. Both are flagged
``filter_infeasible``.

**Floating point.** Real arithmetic puts the projected next state on the boundary of
(H); the env's float64 step (``u / s * s``, ``x + dt u``, the clearance's square
root) may round it a few ulps inside. The filter therefore enforces (H) with
``d_c + margin`` (``margin = 1e-9`` m by default, an order of magnitude or more above
the rounding of positions up to about 1e5 m), so the true condition holds exactly as the env
computes it (with ``margin = 0`` about 40% of head-on projected steps end a few ulps
inside ``d_c``; the tests check both). "Safe" inputs, returned unchanged, are those meeting (H) with the margin.

**Information used.** The filter is a shield, not a policy: it reads the env's true
state (``env.unwrapped.state``) and the current episode's obstacle, safe distance,
``dt`` and ``action_scale`` from the unwrapped env. The observation holds the same
offset ``x - o``, so nothing is used that the policy could not see.

:class:`SafetyFilter` wraps a single env, :class:`SafetyFilterVector` the native
vector env (:mod:`fts_gym.envs.vector`); both call :func:`safe_input` (one
array-aware implementation, fixed-order sums), so a sub-env of the vector env
filters bitwise as a single env does.
"""

from __future__ import annotations

from typing import Any, NamedTuple, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorActionWrapper, VectorEnv

from fts_gym.core.validation import MAGNITUDE_LIMIT, quote, real_values
from fts_gym.envs.registry import UnknownTaskError, task_of
from fts_gym.envs.vector import FiniteTimeVectorEnv

#: Default backoff (metres) added to ``d_c`` in the half-space, against float64 rounding of the env's step.
DEFAULT_MARGIN = 1e-9


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sum_i a[..., i] * b[..., i]`` in a fixed order (the same bits for any batch shape)."""
    out = a[..., 0] * b[..., 0]
    for i in range(1, a.shape[-1]):
        out = out + a[..., i] * b[..., i]
    return out


def project_halfspace_box(
    u0: Any, g: Any, b: Any, lower: Any, upper: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Euclidean projection of ``u0`` onto ``{u : g . u >= b} ∩ [lower, upper]``, exactly.

    Solves :math:`\min_u \tfrac12 \|u - u_0\|^2` s.t. :math:`g \cdot u \ge b`,
    ``lower <= u <= upper`` through its multiplier: ``u = clip(u0 + lam * g)``
    with ``lam`` the smallest root of the piecewise-linear nondecreasing
    :math:`\varphi(\lambda) = g \cdot \mathrm{clip}(u_0 + \lambda g)` on ``[0, inf)``
    (``lam = 0`` if ``u0`` already satisfies the half-space), computed from the
    sorted breakpoints (module docstring). Broadcasts over leading axes.

    Parameters
    ----------
    u0, g : array_like, shape (..., n)
        The point to project and the half-space's normal.
    b : array_like, shape (...)
        The half-space's offset.
    lower, upper : array_like, broadcastable to (..., n)
        The box, ``lower <= upper`` componentwise.

    Returns
    -------
    u : ndarray, shape (..., n)
        The projection; where the intersection is empty, ``clip(u0 + lam g)`` with
        ``lam`` the largest breakpoint: the box point nearest ``u0`` among those
        maximizing ``g . u``.
    lam : ndarray, shape (...)
        The multiplier (the largest breakpoint where infeasible).
    feasible : ndarray of bool, shape (...)
        Whether the intersection is non-empty.
    """
    u0 = np.asarray(u0, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    shape = np.broadcast_shapes(u0.shape, g.shape, lo.shape, hi.shape)
    u0, g, lo, hi = (np.broadcast_to(v, shape) for v in (u0, g, lo, hi))
    b = np.broadcast_to(np.asarray(b, dtype=np.float64), shape[:-1])
    # Breakpoints: where u0_i + lam g_i meets a bound (for u0 in the box, one per component with g_i != 0).
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        hits = np.concatenate([(lo - u0) / g, (hi - u0) / g], axis=-1)
    hits = np.where(np.isfinite(hits) & (hits > 0.0), hits, 0.0)
    lams = np.sort(np.concatenate([np.zeros(shape[:-1] + (1,)), hits], axis=-1), axis=-1)
    # phi at every breakpoint: shape (..., 2n + 1).
    u_at = np.clip(
        u0[..., None, :] + lams[..., :, None] * g[..., None, :], lo[..., None, :], hi[..., None, :]
    )
    phi = _dot(g[..., None, :], u_at)
    reached = phi >= b[..., None]
    feasible = reached[..., -1]
    k = np.argmax(reached, axis=-1)[..., None]  # first breakpoint with phi >= b (0 if none)
    k_prev = np.maximum(k - 1, 0)
    lam_k, lam_p = (np.take_along_axis(lams, i, axis=-1)[..., 0] for i in (k, k_prev))
    phi_k, phi_p = (np.take_along_axis(phi, i, axis=-1)[..., 0] for i in (k, k_prev))
    k = k[..., 0]
    # On [lam_p, lam_k] phi is linear and phi_p < b <= phi_k (so phi_k > phi_p): solve phi(lam) = b on it.
    with np.errstate(divide="ignore", invalid="ignore"):
        root = lam_p + (b - phi_p) * ((lam_k - lam_p) / (phi_k - phi_p))
    root = np.clip(np.where(k > 0, root, 0.0), lam_p, lam_k)
    lam = np.where(feasible, root, lams[..., -1])
    u = np.clip(u0 + lam[..., None] * g, lo, hi)
    return u, lam, feasible


def barrier_halfspace(x: Any, obstacle: Any, safe_distance: Any, dt: float) -> tuple[np.ndarray, np.ndarray]:
    r"""The half-space (H) of the module docstring as ``g . u >= b``.

    :math:`(x - o) \cdot (x + dt\,u - o) \ge d_c \|x - o\|` rearranges to
    :math:`g \cdot u \ge b` with :math:`g = x - o` and
    :math:`b = (d_c \|g\| - \|g\|^2) / dt`.

    Parameters
    ----------
    x, obstacle : array_like, shape (..., n)
        Positions of the integrator and the obstacle centre.
    safe_distance : float or array_like, shape (...)
        ``d_c`` (the filter passes ``d_c + margin``).
    dt : float
        Control period.

    Returns
    -------
    g : ndarray, shape (..., n)
    b : ndarray, shape (...)
    """
    g = np.asarray(x, dtype=np.float64) - np.asarray(obstacle, dtype=np.float64)
    gg = _dot(g, g)
    return g, (np.asarray(safe_distance, dtype=np.float64) * np.sqrt(gg) - gg) / dt


class FilterResult(NamedTuple):
    """What :func:`safe_input` returns (arrays with the batch shape of its inputs)."""

    #: The filtered physical input, shape ``(..., n)`` (the proposed one where not ``active``).
    u: np.ndarray
    #: Where the proposed input violated (H) and was replaced.
    active: np.ndarray
    #: Where no box input satisfies (H) (state inside ``d_c``, or at the obstacle centre).
    infeasible: np.ndarray
    #: The multiplier of the half-space (0 where not active).
    multiplier: np.ndarray


def safe_input(
    u0: Any,
    x: Any,
    obstacle: Any,
    safe_distance: float | np.ndarray,
    dt: float,
    bound: Any,
    margin: float = DEFAULT_MARGIN,
) -> FilterResult:
    """The nearest input in the box ``[-bound, bound]`` whose next state ``x + dt u`` satisfies (H).

    Parameters
    ----------
    u0 : array_like, shape (..., n)
        Proposed physical input, already in the box (the env's ``clip(a, -1, 1) * action_scale``).
    x, obstacle : array_like, shape (..., n)
        State and obstacle centre (per row, or one obstacle for all).
    safe_distance : float or ndarray, shape (...)
        ``d_c`` (per row, or one for all).
    dt : float
        Control period.
    bound : array_like, broadcastable to (..., n)
        The env's ``action_scale``.
    margin : float
        Backoff added to ``d_c`` (module docstring, "Floating point").

    Returns
    -------
    FilterResult
    """
    u0 = np.asarray(u0, dtype=np.float64)
    bound = np.asarray(bound, dtype=np.float64)
    g, b = barrier_halfspace(x, obstacle, safe_distance + margin, dt)
    g = np.broadcast_to(g, np.broadcast_shapes(g.shape, u0.shape))
    shape, n = g.shape[:-1], g.shape[-1]
    u0 = np.broadcast_to(u0, g.shape)
    at_centre = np.asarray(~(_dot(g, g) > 0.0))  # x = o, or so close that ||x - o||^2 underflows to 0
    active = np.asarray(~(_dot(g, u0) >= b) & ~at_centre).reshape(-1)
    u = np.array(u0).reshape(-1, n)
    infeasible = np.array(at_centre).reshape(-1)
    lam = np.zeros(active.size)
    if active.any():  # project only the rows that need it (the result is row by row either way)
        box = np.broadcast_to(bound, g.shape).reshape(-1, n)[active]
        u[active], lam[active], feasible = project_halfspace_box(
            u[active], g.reshape(-1, n)[active], np.broadcast_to(b, shape).reshape(-1)[active], -box, box
        )
        infeasible[active] = ~feasible
    return FilterResult(
        u.reshape(g.shape), active.reshape(shape), infeasible.reshape(shape), lam.reshape(shape)
    )


def project_halfplanes_box(
    u0: np.ndarray, g: np.ndarray, b: np.ndarray, bound: np.ndarray, tolerance: float = 1e-12
) -> tuple[np.ndarray, np.ndarray]:
    r"""Euclidean projection of planar inputs onto ``{u : g_i . u >= b_i for all i} ∩ [-bound, bound]``, exactly.

    The feasible set is a convex polygon. If ``u0`` lies outside it, the projection lies on its
    boundary: either the projection of ``u0`` onto one of its edges' lines, or one of its
    vertices, the intersection of two lines. Every such candidate (the ``K + 4`` lines of the
    half-planes and the box, and their pairwise intersections) is formed and the feasible one
    nearest ``u0`` is returned: the KKT point of :math:`\min \tfrac12\|u - u_0\|^2`, in closed form.

    Parameters
    ----------
    u0 : ndarray, shape (R, 2)
        Proposed inputs, in the box.
    g : ndarray, shape (R, K, 2)
        The half-planes' normals.
    b : ndarray, shape (R, K)
        Their offsets.
    bound : ndarray, shape (2,) or (R, 2)
        The box's half-widths.
    tolerance : float
        Relative slack of the feasibility test of a candidate (rounding of its own line); the
        filter's ``margin`` covers it.

    Returns
    -------
    u : ndarray, shape (R, 2)
        The projections (``u0`` where no candidate is feasible).
    feasible : ndarray of bool, shape (R,)
    """
    R, K = b.shape
    h = np.broadcast_to(np.asarray(bound, dtype=np.float64), (R, 2))
    eye = np.eye(2)
    # Lines a . u >= c: the K half-planes, then u_j >= -h_j and -u_j >= -h_j.
    a = np.concatenate([g, np.broadcast_to(eye, (R, 2, 2)), np.broadcast_to(-eye, (R, 2, 2))], axis=1)
    c = np.concatenate([b, -h, -h], axis=1)
    norm2 = a[..., 0] * a[..., 0] + a[..., 1] * a[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        along = (c - (a[..., 0] * u0[:, None, 0] + a[..., 1] * u0[:, None, 1])) / norm2
        onto_lines = u0[:, None, :] + along[..., None] * a
        i, j = np.triu_indices(a.shape[1], 1)
        ai, aj, ci, cj = a[:, i], a[:, j], c[:, i], c[:, j]
        det = ai[..., 0] * aj[..., 1] - ai[..., 1] * aj[..., 0]
        vertices = np.stack(
            [(ci * aj[..., 1] - cj * ai[..., 1]) / det, (ai[..., 0] * cj - aj[..., 0] * ci) / det], axis=-1
        )
    candidates = np.concatenate([u0[:, None, :], onto_lines, vertices], axis=1)  # (R, C, 2)
    with np.errstate(invalid="ignore", over="ignore"):  # parallel lines give infinite vertices: not feasible
        value = a[:, None, :, 0] * candidates[..., 0, None] + a[:, None, :, 1] * candidates[..., 1, None]
        slack = tolerance * (
            np.abs(c)[:, None, :] + np.sqrt(norm2)[:, None, :] * np.abs(candidates).max(axis=-1)[..., None]
        )
        ok = np.all(value >= c[:, None, :] - slack, axis=-1) & np.all(np.isfinite(candidates), axis=-1)
        distance = np.where(ok, np.sum((candidates - u0[:, None, :]) ** 2, axis=-1), np.inf)
    best = np.argmin(distance, axis=1)
    feasible = ok[np.arange(R), best]
    u = np.where(feasible[:, None], candidates[np.arange(R), best], u0)
    return u, feasible


def safe_input_many(
    u0: Any,
    x: Any,
    obstacles: Any,
    safe_distances: Any,
    dt: float,
    bound: Any,
    margin: float = DEFAULT_MARGIN,
) -> FilterResult:
    """:func:`safe_input` for several discs: the nearest box input meeting (H) for every obstacle at once.

    With one obstacle this is :func:`safe_input` itself (the same bits). With several (planar
    states only) the input is projected onto the intersection of their half-spaces and the box
    by :func:`project_halfplanes_box`. From a safe state ``u = 0`` meets every (H) (each
    ``b_i <= 0``), so the problem is feasible and the safe set is forward invariant; from a
    state inside some ``d_i`` it may be infeasible, and the input is then :func:`safe_input`'s
    for the obstacle with the least clearance (move away from it as fast as the box allows).

    Parameters
    ----------
    u0 : array_like, shape (N, n)
        Proposed physical inputs, in the box.
    x : array_like, shape (N, n)
        States.
    obstacles : array_like, shape (N, K, n)
        Obstacle centres per row.
    safe_distances : array_like, shape (N, K)
        Their safe distances ``d_i``.
    dt : float
    bound : array_like, shape (n,)
        The env's ``action_scale``.
    margin : float
        Backoff added to every ``d_i`` (module docstring, "Floating point").

    Returns
    -------
    FilterResult
        ``multiplier`` is 0 (several constraints have no single multiplier).
    """
    u0 = np.asarray(u0, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    obstacles = np.asarray(obstacles, dtype=np.float64)
    safe = np.asarray(safe_distances, dtype=np.float64)
    rows, K = safe.shape
    if K == 1:
        return safe_input(u0, x, obstacles[:, 0], safe[:, 0], dt, bound, margin)
    g, b = barrier_halfspace(x[:, None, :], obstacles, safe + margin, dt)
    active = ~np.all(_dot(g, u0[:, None, :]) >= b, axis=1)
    u = np.array(u0)
    infeasible = np.zeros(rows, dtype=bool)
    if active.any():
        projected, feasible = project_halfplanes_box(
            u0[active], g[active], b[active], np.asarray(bound, dtype=np.float64)
        )
        u[active] = projected
        if not feasible.all():
            stuck = np.flatnonzero(active)[~feasible]
            nearest = np.argmin(np.sqrt(_dot(g[stuck], g[stuck])) - safe[stuck], axis=1)
            escape = safe_input(
                u0[stuck], x[stuck], obstacles[stuck, nearest], safe[stuck, nearest], dt, bound, margin
            )
            u[stuck] = escape.u
            infeasible[stuck] = True
    return FilterResult(u, active, infeasible, np.zeros(rows))


def _check_margin(name: str, margin: Any) -> float:
    if isinstance(margin, bool) or not isinstance(margin, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name}: margin must be a number (metres), got {quote(margin)}")
    value = float(margin)
    if not (np.isfinite(value) and 0.0 <= value <= MAGNITUDE_LIMIT):
        raise ValueError(
            f"{name}: margin must be finite, >= 0 and at most {MAGNITUDE_LIMIT:g} (metres), got {quote(margin)}"
        )
    return value


def _discs(env: Any, num_envs: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The current episode's discs ``(centres, safe distances)`` of a single env (``(K, n)``, ``(K,)``) or of a
    native vector env (``num_envs`` rows: ``(N, K, n)``, ``(N, K)``).

    An env with several obstacles has ``obstacles`` and ``safe_distances``; the paper's task has
    one ``obstacle`` and its ``safe_distance``. Per-episode values read as one row per sub-env.
    """
    several = hasattr(env, "safe_distances")
    names = ("obstacles", "safe_distances") if several else ("obstacle", "safe_distance")
    centres, safe = (np.asarray(getattr(env, name), dtype=np.float64) for name in names)
    if num_envs is None:
        return centres.reshape(-1, env.state_dim), safe.reshape(-1)
    per_episode = [env.is_per_episode(name) for name in names]
    centres = centres.reshape(num_envs if per_episode[0] else 1, -1, env.state_dim)
    safe = safe.reshape(num_envs if per_episode[1] else 1, -1)
    return (
        np.broadcast_to(centres, (num_envs, *centres.shape[1:])),
        np.broadcast_to(safe, (num_envs, *safe.shape[1:])),
    )


def _shielded_by(model: Any, field: str, wrapper: type) -> bool:
    """Whether the task record of ``model`` names ``wrapper`` as its safety filter (``field``)."""
    try:
        return getattr(task_of(model), field) is wrapper
    except UnknownTaskError:
        return False


class SafetyFilter(gym.ActionWrapper[np.ndarray, np.ndarray, np.ndarray]):
    """Shield an ObstacleReaching env: every action is replaced by the nearest safe one (module docstring).

    Parameters
    ----------
    env : gymnasium.Env
        An :class:`~fts_gym.envs.ObstacleReachingEnv`, possibly wrapped (``gym.make`` output).
    margin : float
        Backoff in metres added to ``d_c`` against rounding (default ``1e-9``).

    Notes
    -----
    An action meeting (H) is passed to the env unchanged (the same object). Otherwise
    the env receives the float64 action ``u / action_scale`` (in ``[-1, 1]``) of the
    projected input ``u``. ``step`` adds ``info["filter_active"]`` (the action was
    replaced) and ``info["filter_infeasible"]`` (no box input satisfies (H): the
    state was already inside ``d_c``; the input then maximizes the clearance's growth).
    """

    def __init__(self, env: gym.Env[Any, Any], margin: float = DEFAULT_MARGIN) -> None:
        super().__init__(env)
        model: Any = env.unwrapped
        if not _shielded_by(model, "safety_filter", SafetyFilter):
            raise TypeError(
                "SafetyFilter: env must be an ObstacleReaching env (single integrator, spherical obstacle); "
                f"got {type(model).__name__}"
            )
        self._model = model  # an env of a task that names this filter: the paper's obstacle task
        self.margin = _check_margin("SafetyFilter", margin)
        self._scale = np.asarray(model.action_scale, dtype=np.float64)
        self.last_result: FilterResult | None = None

    def action(self, action: Any) -> Any:
        """The action the env receives: ``action`` itself if it meets (H), else the projected one."""
        model = self._model
        a = real_values("SafetyFilter", "action", action, (model.action_dim,))  # no str, bool or complex
        if not np.all(np.isfinite(a)):
            raise ValueError(
                f"SafetyFilter: action must be {model.action_dim} finite numbers, got {quote(action)}"
            )
        centres, safe = _discs(model)
        rows = safe_input_many(
            (np.clip(a, -1.0, 1.0) * self._scale)[None],
            model.state[None],
            centres[None],
            safe[None],
            model.dt,
            self._scale,
            self.margin,
        )
        result = self.last_result = FilterResult(*(value[0] for value in rows))
        return result.u / self._scale if result.active else action

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        assert self.last_result is not None
        info["filter_active"] = bool(self.last_result.active)
        info["filter_infeasible"] = bool(self.last_result.infeasible)
        return obs, reward, terminated, truncated, info


class SafetyFilterVector(VectorActionWrapper):
    """:class:`SafetyFilter` for the native ObstacleReaching vector env, row by row with the same function.

    Parameters
    ----------
    env : gymnasium.vector.VectorEnv
        A :class:`~fts_gym.envs.vector.ObstacleReachingVectorEnv` (``gym.make_vec`` output), possibly wrapped.
    margin : float
        As for :class:`SafetyFilter`.

    Notes
    -----
    Rows meeting (H) pass bitwise unchanged; ``step`` adds ``filter_active`` and
    ``filter_infeasible`` bool arrays with their ``_key`` masks (all True). With
    ``NEXT_STEP`` autoreset a sub-env that ended last step discards its action
    (it restarts); its flags then describe the filter's view of the ended state.
    """

    def __init__(self, env: VectorEnv[Any, Any, Any], margin: float = DEFAULT_MARGIN) -> None:
        super().__init__(env)
        venv = env.unwrapped
        if not (
            isinstance(venv, FiniteTimeVectorEnv)
            and _shielded_by(venv.unwrapped_model, "safety_filter_vector", SafetyFilterVector)
        ):
            raise TypeError(
                "SafetyFilterVector: env must be the native vector env of a task whose record has this filter "
                f"(ObstacleReaching, gym.make_vec(..., vectorization_mode='vector_entry_point')); got {type(venv).__name__}"
            )
        self._venv = venv
        self.margin = _check_margin("SafetyFilterVector", margin)
        model: Any = venv.unwrapped_model
        self._dim = model.action_dim
        self._scale = np.asarray(model.action_scale, dtype=np.float64)
        self._dt = model.dt
        self.last_result: FilterResult | None = None

    def actions(self, actions: Any) -> Any:
        """The actions the env receives: rows meeting (H) as given, the others projected."""
        n = self._venv.num_envs
        a = real_values("SafetyFilterVector", "actions", actions, (n, self._dim))  # no str, bool or complex
        if not np.all(np.isfinite(a)):
            raise ValueError(
                f"SafetyFilterVector: actions must be finite with shape {(n, self._dim)}, got {quote(actions)}"
            )
        centres, safe = _discs(self._venv, n)
        result = safe_input_many(
            np.clip(a, -1.0, 1.0) * self._scale,
            self._venv.state,
            centres,
            safe,
            self._dt,
            self._scale,
            self.margin,
        )
        self.last_result = result
        if not result.active.any():
            return actions
        out = np.array(a)
        out[result.active] = result.u[result.active] / self._scale
        return out

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, infos = self.env.step(self.actions(actions))
        assert self.last_result is not None
        mask = np.ones(self._venv.num_envs, dtype=bool)
        for key, value in (
            ("filter_active", self.last_result.active),
            ("filter_infeasible", self.last_result.infeasible),
        ):
            infos[key], infos["_" + key] = np.array(value, dtype=bool), mask.copy()
        return obs, reward, terminated, truncated, infos
