r"""Barrier-function controller for reaching a goal around an obstacle (Theorem ``BF FTS``).

Single integrator :math:`\dot x = u` (eq. ``sin int``), goal :math:`\tau`, obstacle
:math:`o`, safe distance :math:`d_c`. The barrier function (eq. ``BF eq``) and the
control law (eq. ``u consens``):

.. math::
    B(x) = \frac{\|x-\tau\|^2}{\|x-o\| - d_c + 1/\epsilon},\qquad
    u = -k_1 \nabla B\,\|\nabla B\|^{\alpha-1},

with the analytic gradient from the proof of Lemma ``BF NZ``
(:math:`x_o = \|x-o\| - d_c + 1/\epsilon`):

.. math::
    \nabla B = \frac{2(x-\tau)}{x_o} - \frac{\|x-\tau\|^2}{x_o^2}\frac{x-o}{\|x-o\|}.

Singular points (deliberate rules)
----------------------------------
* :math:`\nabla B = 0` (the goal, and the saddle
  :math:`\tau + 2\frac{\|o-\tau\| + d_c - 1/\epsilon}{\|o-\tau\|}(o-\tau)` of Lemma
  ``BF NZ``): :math:`u = 0`, the continuous extension of
  :math:`\nabla B\|\nabla B\|^{\alpha-1}` (its norm is :math:`\|\nabla B\|^\alpha \to 0`).
  The saddle is an equilibrium of the closed loop: a start exactly on the ray
  beyond the obstacle stays on it and stops at the saddle (:func:`saddle_point`).
* :math:`x_o \le 0`, i.e. :math:`\|x-o\| \le d_c - 1/\epsilon`, already inside the
  unsafe disc, where :math:`B` has a pole and changes sign: the denominator is
  floored at :math:`x_o \ge 1/(2\epsilon)` (``denominator_floor``). The
  formula above is continuous in :math:`x_o`, so the gradient stays continuous; the
  floored "gradient" is dominated by the repulsive term and points out of the
  obstacle, i.e. the controller escapes at full speed. The floor is never active in
  the safe set :math:`\|x-o\| \ge d_c` (there :math:`x_o \ge 1/\epsilon`).
* :math:`x = o`: the direction :math:`(x-o)/\|x-o\|` is replaced by
  :math:`(\tau-o)/\|\tau-o\|` (escape toward the goal).

Settling time
-------------
The proof's constant :math:`c` of Lemma ``BF grad`` (a minimum of
:math:`\|\nabla B\|/\|x-\tau\|` over a compact domain) has no closed form, so
:meth:`BarrierExpert.settling_time_bound` returns ``None``. :func:`paper_settling_time_bound`
evaluates the proof's bound :math:`T \le B(x_0)^{1-\beta}/(K(1-\beta))`,
:math:`K = \epsilon^{-\beta}k_1c^{1+\alpha}`, with :math:`c` minimized on a grid of the
sublevel set :math:`\{B \le B(x_0)\}` (which the flow never leaves) outside the safe disc
and a band around the excluded ray. **The bound is vacuous**: from the origin of the
default env it is 1.6e8 s (ray band 0.5; 1.9e9 s for band 0.1) against the exact
settling time of 5.527 s (:func:`fts_gym.controllers.settling.barrier_settling_time`);
the factor :math:`\epsilon^{-\beta}` (Lemma ``BF B``'s :math:`B \le \epsilon\|x-\tau\|^2`,
4e-4 for :math:`\epsilon = 10^4`) and the small :math:`c` far from the goal
(:math:`\|\nabla B\| \sim` const while :math:`\|x-\tau\|` grows; :math:`c \approx 1.7\cdot10^{-3}`)
make it so. Measured by ``tests/test_controllers_settling.py::test_barrier_paper_bound_is_vacuous``.

Sampled-data caveats
--------------------
Along the continuous flow :math:`B` decreases, so
:math:`x_o \ge \|x-\tau\|^2 / B(x_0)`: from the default start region the path
stays far outside :math:`d_c`, and :math:`\epsilon` hardly matters. Held over ``dt``
and clipped per component by the env (which changes the direction of large
inputs; the defaults saturate in ~57 % of the steps, on the far part of the path),
:math:`B` need not decrease; measured over 1000 default starts the closest approach
was still 5.24 (``d_c = 2``) with zero cost steps. Near the goal the input has slope
:math:`\propto\|x-\tau\|^{\alpha-1}`: the error chatters at a scale
:math:`\sim (k_1 dt\, g^\alpha/2)^{1/(1-\alpha)}`, :math:`g = 2/(\|o-\tau\| - d_c + 1/\epsilon)`
(measured 9.5e-3 for ``k1 = 10, alpha = 0.5``, as predicted; 1.2e-4 for the default ``alpha = 0.7``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fts_gym.controllers.base import (
    Expert,
    check_action_scale,
    check_alpha,
    check_positive,
    row_exponent,
    safe_norm,
    scale_down,
    vector_power,
    wide_rows,
)
from fts_gym.core.validation import dimension


def barrier_value(
    to_goal: np.ndarray, to_obstacle: np.ndarray, safe_distance: float, epsilon: float
) -> np.ndarray:
    r"""Barrier function :math:`B` of eq. ``BF eq`` for a batch.

    Parameters
    ----------
    to_goal, to_obstacle : ndarray, shape (N, n)
        :math:`x - \tau` and :math:`x - o`.
    safe_distance : float
        :math:`d_c`.
    epsilon : float

    Returns
    -------
    ndarray, shape (N,)
        :math:`B(x)` (negative or infinite inside :math:`d_c - 1/\epsilon`, where it has a pole).
    """
    d_o = safe_norm(to_obstacle)[0]
    with np.errstate(divide="ignore"):
        return np.einsum("ij,ij->i", to_goal, to_goal) / (d_o - safe_distance + 1.0 / epsilon)


def _gradient_parts(
    to_goal: np.ndarray,
    to_obstacle: np.ndarray,
    safe_distance: Any,
    epsilon: float,
    inv_epsilon: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""``(rho, w)`` with :math:`\nabla B = \rho\, w`, :math:`\rho = \|x-\tau\|/x_o`, :math:`w = 2\hat e - \rho\hat n`.

    :math:`\hat e = (x-\tau)/\|x-\tau\|`, :math:`\hat n = (x-o)/\|x-o\|`; the factored form
    avoids squaring :math:`\|x-\tau\|`, so it neither overflows nor underflows. ``inv_epsilon``
    (one per row) replaces ``1 / epsilon`` on the wide-range path (lengths in units of ``2**E``).
    """
    d_o, n_hat = safe_norm(to_obstacle)
    at_obstacle = d_o == 0.0
    if np.any(at_obstacle):
        toward_goal = safe_norm(to_obstacle - to_goal)[1]  # tau - o
        n_hat = np.where(at_obstacle[:, None], toward_goal, n_hat)
    if inv_epsilon is None:
        x_o = np.maximum(d_o - safe_distance + 1.0 / epsilon, 0.5 / epsilon)
    else:
        x_o = np.maximum(d_o - safe_distance + inv_epsilon, 0.5 * inv_epsilon)
    a, e_hat = safe_norm(to_goal)
    rho = a / x_o
    return rho, 2.0 * e_hat - rho[:, None] * n_hat


def barrier_gradient(
    to_goal: np.ndarray, to_obstacle: np.ndarray, safe_distance: float, epsilon: float
) -> np.ndarray:
    r"""Analytic :math:`\nabla B` (proof of Lemma ``BF NZ``) with the rules of the module docstring.

    :math:`\nabla B = 2(x-\tau)/x_o - \|x-\tau\|^2/x_o^2\,(x-o)/\|x-o\| = \rho\,(2\hat e - \rho\hat n)`
    with :math:`\rho = \|x-\tau\|/x_o`.

    Parameters
    ----------
    to_goal, to_obstacle : ndarray, shape (N, n)
        :math:`x - \tau` and :math:`x - o`.
    safe_distance : float
    epsilon : float

    Returns
    -------
    ndarray, shape (N, n)
    """
    rho, w = _gradient_parts(to_goal, to_obstacle, safe_distance, epsilon)
    return rho[:, None] * w


def saddle_point(goal: Any, obstacle: Any, safe_distance: float, epsilon: float) -> np.ndarray:
    r"""The saddle of :math:`B` of Lemma ``BF NZ``: :math:`\tau + 2\frac{\|o-\tau\| + d_c - 1/\epsilon}{\|o-\tau\|}(o-\tau)`."""
    tau = np.asarray(goal, dtype=np.float64)
    o_tau = np.asarray(obstacle, dtype=np.float64) - tau
    c = float(np.linalg.norm(o_tau))
    return tau + 2.0 * (c + safe_distance - 1.0 / epsilon) / c * o_tau


class BarrierExpert(Expert):
    r"""Theorem ``BF FTS``: :math:`u = -k_1\nabla B\|\nabla B\|^{\alpha-1}` (eqs. ``BF eq``, ``u consens``).

    Parameters
    ----------
    safe_distance : float
        :math:`d_c` (the env's ``safe_distance``).
    k1 : float
        Gain :math:`k_1 > 0`.
    alpha : float
        :math:`0 < \alpha < 1`.
    epsilon : float
        :math:`\epsilon \gg 1`; must exceed :math:`1/d_c` so that the floor
        :math:`1/(2\epsilon)` lies inside the unsafe disc.
    action_scale : float or array_like, shape (n,)
    n : int
        Dimension of the position.

    Observation: ``[x - tau (n), x - o (n)]`` (the ObstacleReaching env's).
    """

    def __init__(
        self,
        safe_distance: float,
        k1: float = 1.0,
        alpha: float = 0.5,
        epsilon: float = 1e4,
        action_scale: Any = 1.0,
        n: int = 2,
    ) -> None:
        name = type(self).__name__
        self.safe_distance = check_positive(name, "safe_distance", safe_distance)
        self.k1 = check_positive(name, "k1", k1)
        self.alpha = check_alpha(name, alpha)
        self.epsilon = check_positive(name, "epsilon", epsilon)
        if self.epsilon * self.safe_distance <= 1.0:
            raise ValueError(
                f"{name}: epsilon must exceed 1 / safe_distance = {1.0 / self.safe_distance:g} (epsilon >> 1), got {epsilon!r}"
            )
        self.n = dimension(name, "n", n, 1)
        self.obs_dim = 2 * self.n
        self.action_scale = check_action_scale(name, action_scale, self.n)

    def gains(self) -> dict[str, Any]:
        return {"k1": self.k1, "alpha": self.alpha, "epsilon": self.epsilon}

    def _split(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return obs[:, : self.n], obs[:, self.n :]

    def barrier(self, observation: Any) -> float | np.ndarray:
        """:math:`B(x)` of eq. ``BF eq`` at ``observation``."""
        obs, single = self._as_batch(observation)
        B = barrier_value(*self._split(obs), self.safe_distance, self.epsilon)
        return float(B[0]) if single else B

    def gradient(self, observation: Any) -> np.ndarray:
        r""":math:`\nabla B` at ``observation`` (with the rules of the module docstring)."""
        obs, single = self._as_batch(observation)
        g = barrier_gradient(*self._split(obs), self.safe_distance, self.epsilon)
        return g[0] if single else g

    def _physical_action(self, obs: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            u = self._action(obs)
        wide = wide_rows(obs, u)
        if wide.any():
            u[wide] = self._scaled_action(obs[wide])
        return u

    def _action(self, obs: np.ndarray, E: np.ndarray | None = None) -> np.ndarray:
        """Eq. ``u consens``; with ``E`` the lengths of ``obs`` are in units of ``2**E`` (one per row)."""
        if E is None:
            rho, w = _gradient_parts(*self._split(obs), self.safe_distance, self.epsilon)
        else:
            d_c = np.ldexp(self.safe_distance, -E.astype(np.int32))
            inv_eps = np.ldexp(1.0 / self.epsilon, -E.astype(np.int32))
            rho, w = _gradient_parts(*self._split(obs), d_c, self.epsilon, inv_eps)
        # eq. u consens: -k1 grad ||grad||^(alpha-1) = -k1 w_hat (rho ||w||)^alpha, grad = rho w
        w_pow, _, _ = vector_power(w, self.alpha)
        return (-self.k1 * rho**self.alpha)[:, None] * w_pow

    def _scaled_action(self, obs: np.ndarray) -> np.ndarray:
        r"""Eq. ``u consens`` for huge positions, in units of a power of two ``s = 2**E`` per row.

        :math:`\rho = \|x-\tau\|/x_o` and :math:`w` do not change when :math:`x-\tau`,
        :math:`x-o`, :math:`d_c` and :math:`1/\epsilon` (all lengths) are divided by ``s``, so
        this is the same law without overflowing norms. Where even :math:`\rho` exceeds the
        float range (inside the obstacle, the goal more than ~1e300 away) the limit
        :math:`\rho\to\infty` is returned: :math:`w/\rho \to -\hat n`, so
        :math:`u_j = +\infty\,\mathrm{sign}(\hat n_j)`, and where :math:`\hat n_j = 0`,
        :math:`u_j \approx -2k_1\hat e_j\rho^{2\alpha-1}` (``-inf sign(e_j)``, ``0`` or
        :math:`-2k_1\hat e_j` for :math:`\alpha` above, below or at 1/2).
        """
        # largest length ~2**900: the norms stay in range and d_c, 1/epsilon stay normal numbers
        E = np.maximum(row_exponent(obs, top=900), 0)
        scaled = scale_down(obs, E)
        with np.errstate(over="ignore", invalid="ignore"):
            u = self._action(scaled, E)
        lost = np.isnan(u).any(axis=1)  # rho overflowed: w = 2 e_hat - rho n_hat is inf - inf
        if lost.any():
            to_goal, to_obstacle = self._split(scaled[lost])
            d_o, n_hat = safe_norm(to_obstacle)
            e_hat = safe_norm(to_goal)[1]
            n_hat = np.where((d_o == 0.0)[:, None], -e_hat, n_hat)  # at o: toward the goal (module rules)
            if self.alpha > 0.5:
                along = np.where(e_hat == 0.0, 0.0, np.copysign(np.inf, -e_hat))
            elif self.alpha < 0.5:
                along = np.zeros_like(e_hat)
            else:
                along = -2.0 * self.k1 * e_hat
            u[lost] = np.where(n_hat != 0.0, np.where(n_hat > 0.0, np.inf, -np.inf), along)
        return u


def paper_settling_time_bound(
    expert: BarrierExpert, observation: Any, ray_band: float = 0.5, grid: int = 801
) -> tuple[float, float]:
    r"""The proof of Theorem ``BF FTS``'s bound :math:`B(x_0)^{1-\beta}/(K(1-\beta))`, :math:`K = \epsilon^{-\beta}k_1c^{1+\alpha}`.

    :math:`c = \min\|\nabla B\|/\|x-\tau\|` (Lemma ``BF grad``) is taken on a ``grid x grid``
    lattice over the box holding the sublevel set :math:`\{B \le B(x_0)\}` (two dimensions),
    restricted to that set, to :math:`\|x-o\| \ge d_c` and to distance ``ray_band`` or more
    from the ray :math:`\tau + s(o-\tau)`, :math:`s \ge 1`. A grid minimum is at least the true
    minimum, so the returned bound is at most the proof's. See the module docstring: it is vacuous.

    Returns
    -------
    bound : float
        Seconds.
    c : float
        The grid estimate of Lemma ``BF grad``'s constant.
    """
    obs, _ = expert._as_batch(observation)
    if expert.n != 2:
        raise ValueError(f"paper_settling_time_bound: only for n = 2 positions, got n = {expert.n}")
    x_tau, x_o = obs[:, :2], obs[:, 2:]
    o_tau = (x_tau - x_o)[0]  # o - tau
    B0 = float(barrier_value(x_tau, x_o, expert.safe_distance, expert.epsilon)[0])
    c0 = float(np.linalg.norm(o_tau)) - expert.safe_distance + 1.0 / expert.epsilon
    R = 0.5 * (B0 + np.sqrt(B0**2 + 4.0 * B0 * c0))  # ||x - tau||^2 <= B0 x_o <= B0 (||x - tau|| + c0)
    g = np.linspace(-R, R, grid)
    P = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)  # x - tau
    to_o = P - o_tau
    B = barrier_value(P, to_o, expert.safe_distance, expert.epsilon)
    G = np.linalg.norm(barrier_gradient(P, to_o, expert.safe_distance, expert.epsilon), axis=1)
    dist = np.linalg.norm(P, axis=1)
    L = float(np.linalg.norm(o_tau))
    along = np.clip(P @ (o_tau / L), L, None)
    to_ray = np.linalg.norm(P - along[:, None] * (o_tau / L), axis=1)
    keep = (
        (B <= B0) & (np.linalg.norm(to_o, axis=1) >= expert.safe_distance) & (to_ray >= ray_band) & (dist > 0)
    )
    c = float(np.min(G[keep] / dist[keep]))
    beta = 0.5 * (1.0 + expert.alpha)
    K = expert.epsilon ** (-beta) * expert.k1 * c ** (1.0 + expert.alpha)
    return B0 ** (1.0 - beta) / (K * (1.0 - beta)), c


def multi_barrier_parts(
    to_goal: np.ndarray, to_obstacles: np.ndarray, safe_distances: np.ndarray, epsilon: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""``(a, w, S)`` with :math:`\nabla B = a\,w` for the multi-obstacle barrier (:class:`MultiBarrierExpert`).

    :math:`B(x) = \|x-\tau\|^2 \sum_i 1/x_i`, :math:`x_i = \|x-o_i\| - d_i + 1/\epsilon` (each
    floored at :math:`1/(2\epsilon)`, as :func:`barrier_gradient`), so

    .. math::
        \nabla B = 2(x-\tau) S - \|x-\tau\|^2 \sum_i \frac{\hat n_i}{x_i^2},\qquad S = \sum_i \frac1{x_i},

    returned as :math:`a = \|x-\tau\|` and :math:`w = 2\hat e S - a\sum_i \hat n_i/x_i^2`.

    Parameters
    ----------
    to_goal : ndarray, shape (N, n)
    to_obstacles : ndarray, shape (N, K, n)
    safe_distances : ndarray, shape (N, K)
    epsilon : float

    Returns
    -------
    a : ndarray, shape (N,)
    w : ndarray, shape (N, n)
    S : ndarray, shape (N,)
        :math:`\sum_i 1/x_i` (so :math:`B = a^2 S`).
    """
    N, K, n = to_obstacles.shape
    d_o, n_hat = safe_norm(to_obstacles.reshape(N * K, n))
    x_i = np.maximum(d_o.reshape(N, K) - safe_distances + 1.0 / epsilon, 0.5 / epsilon)
    a, e_hat = safe_norm(to_goal)
    S = np.sum(1.0 / x_i, axis=1)
    pull = np.einsum("nk,nkd->nd", 1.0 / (x_i * x_i), n_hat.reshape(N, K, n))
    return a, 2.0 * S[:, None] * e_hat - a[:, None] * pull, S


class MultiBarrierExpert(Expert):
    r"""Theorem ``BF FTS``'s law on a barrier for several obstacles (MultiObstacleReaching).

    The barrier of eq. ``BF eq`` with the obstacle term replaced by a sum over the obstacles,

    .. math::
        B(x) = \|x-\tau\|^2 \sum_{i=1}^K \frac{1}{\|x-o_i\| - d_i + 1/\epsilon},\qquad
        u = -k_1 \nabla B\,\|\nabla B\|^{\alpha-1}\quad\text{(eq. ``u consens``)},

    which is the paper's :math:`B` for ``K = 1``. What of Theorem ``BF FTS`` still holds:

    * **Safety** (Lemma ``BF B``'s argument): along the continuous flow
      :math:`\dot B = -k_1\|\nabla B\|^{1+\alpha} \le 0`, so each term obeys
      :math:`1/x_i \le B(x_0)/\|x-\tau\|^2`; near obstacle ``i``,
      :math:`\|x-\tau\| \ge \|o_i-\tau\| - d_i > d_i` (the layouts keep :math:`\|o_i - \tau\| > 2 d_i`),
      so :math:`x_i \ge d_i^2/B(x_0)` and the flow stays outside :math:`d_i` whenever
      :math:`\epsilon \ge B(x_0)/d_i^2`.
    * **Finite-time convergence near the goal**: :math:`B` is smooth there with
      :math:`\nabla B \approx 2 S(\tau)(x-\tau)`, so Lemma ``BF grad``'s bound holds on a
      neighbourhood of :math:`\tau` and a trajectory that enters it settles in finite time.

    What does not: Lemma ``BF NZ`` (the gradient vanishes only at the goal and one saddle per
    obstacle) fails with several obstacles. :math:`\nabla B` has further zeros between
    obstacles (saddles, and local minima where two discs form a pocket facing the start), so
    the flow can stall short of the goal; the benchmark measures how often
    (``fts-gym baseline --env MultiObstacleReaching-v0``: on its 1000 held-out layouts, whose
    safety discs keep a gap of 1 m, none stalled, none collided and no step entered a safety disc).
    Sampled and clipped, the law may also cut into a safety disc;
    :class:`~fts_gym.wrappers.SafetyFilter` removes every violation.

    Parameters
    ----------
    safety_margin : float
        The env's ``safety_margin`` (``d_i = r_i + safety_margin``; the observation holds ``r_i``).
    num_obstacles : int
        ``K``.
    k1 : float
        Gain :math:`k_1 > 0`.
    alpha : float
        :math:`0 < \alpha < 1`.
    epsilon : float
        :math:`\epsilon > 0`; with ``safety_margin > 0`` it must exceed ``1 / safety_margin`` so that
        the floor :math:`1/(2\epsilon)` lies inside every unsafe disc.
    action_scale : float or array_like, shape (2,)

    Observation: ``[x - tau (2), (x - o_j (2), r_j) for each obstacle]`` (the
    MultiObstacleReaching env's; the order of the obstacles does not matter).
    """

    def __init__(
        self,
        safety_margin: float,
        num_obstacles: int,
        k1: float = 1.0,
        alpha: float = 0.5,
        epsilon: float = 1e4,
        action_scale: Any = 1.0,
    ) -> None:
        name = type(self).__name__
        self.safety_margin = (
            float(check_positive(name, "safety_margin", safety_margin)) if safety_margin else 0.0
        )
        self.num_obstacles = dimension(name, "num_obstacles", num_obstacles, 1)
        self.k1 = check_positive(name, "k1", k1)
        self.alpha = check_alpha(name, alpha)
        self.epsilon = check_positive(name, "epsilon", epsilon)
        if self.safety_margin > 0.0 and self.epsilon * self.safety_margin <= 1.0:
            raise ValueError(
                f"{name}: epsilon must exceed 1 / safety_margin = {1.0 / self.safety_margin:g}, got {epsilon!r}"
            )
        self.obs_dim = 2 + 3 * self.num_obstacles
        self.action_scale = check_action_scale(name, action_scale, 2)

    def gains(self) -> dict[str, Any]:
        return {"k1": self.k1, "alpha": self.alpha, "epsilon": self.epsilon}

    def _parts(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        fields = obs[:, 2:].reshape(len(obs), self.num_obstacles, 3)
        return multi_barrier_parts(
            obs[:, :2], fields[..., :2], fields[..., 2] + self.safety_margin, self.epsilon
        )

    def barrier(self, observation: Any) -> float | np.ndarray:
        """:math:`B(x)` at ``observation``."""
        obs, single = self._as_batch(observation)
        a, _, S = self._parts(obs)
        B = a * a * S
        return float(B[0]) if single else B

    def gradient(self, observation: Any) -> np.ndarray:
        r""":math:`\nabla B` at ``observation``."""
        obs, single = self._as_batch(observation)
        a, w, _ = self._parts(obs)
        g = a[:, None] * w
        return g[0] if single else g

    def _physical_action(self, obs: np.ndarray) -> np.ndarray:
        # eq. u consens: -k1 grad ||grad||^(alpha-1) = -k1 a^alpha w ||w||^(alpha-1), grad = a w
        with np.errstate(over="ignore", invalid="ignore"):
            a, w, _ = self._parts(obs)
            w_pow, _, unit = vector_power(w, self.alpha)
            u = (-self.k1 * a**self.alpha)[:, None] * w_pow
        lost = ~np.all(np.isfinite(u), axis=1)
        if lost.any():  # a huge offset: the direction of w, at a magnitude past any input bound
            u[lost] = np.where(unit[lost] == 0.0, 0.0, -np.copysign(np.inf, unit[lost]))
        return u
