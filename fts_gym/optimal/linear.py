r"""Exact minimum time to goal for the linear envs (LinearSystem, NIntegrator) by LP feasibility.

Under the zero-order hold the env's state obeys :math:`x_{k+1} = A_d x_k + B_d S a_k`
(``A_d, B_d`` the env's own :class:`~fts_gym.systems.LinearZOH` matrices, ``S`` =
``diag(action_scale)``, ``a_k`` in the box ``[-1, 1]^m``), so the error at step ``k`` is
affine in the actions, :math:`e_k = x_k - x_d = (A_d^k x_0 - x_d) + \sum_{j<k} A_d^{k-1-j} B_d S a_j`.
The tolerance is the Euclidean ball :math:`\|e_k\| \le \varepsilon` (the envs'
``error_norm`` is the Euclidean norm of ``x - x_d`` over all ``n`` state components).

Two families of LPs in the actions ``a_0 .. a_{E-1}`` decide the bracket.

``G(N)`` (upper): :math:`\|e_k\| \le \varepsilon` for :math:`N \le k \le E = N + H` and
:math:`e_E = 0`. The goal is an equilibrium under an admissible constant action
:math:`a_{eq}` (:math:`B_d S a_{eq} = (I - A_d) x_d`, :math:`|a_{eq}| \le 1`; checked,
else ``ValueError``), so after :math:`E` the state stays at the goal forever under
:math:`a_{eq}`: a feasible ``G(N)`` proves that ``N`` steps suffice, and the same
argument (append one step of :math:`a_{eq}`) shows that ``G`` is monotone in ``N``,
which makes bisection valid.

``F(N; E)`` (lower): :math:`\|e_k\| \le \varepsilon` for :math:`N \le k \le E`, nothing
else. Any input that keeps the tolerance from step ``N`` on satisfies it, so ``F``
infeasible at ``N`` proves the minimum time exceeds ``N dt`` (``E`` is capped at the
episode's last step, so this holds for ``time_to_goal``, which asks for the tolerance
only until the episode ends, and a fortiori for staying forever); with ``E`` fixed, ``F`` is
monotone in ``N`` (fewer constraints as ``N`` grows), so ``F(N - 1; E)`` infeasible
proves the bound for every smaller ``N`` too.

The ball is handled by cutting planes (Kelley): each LP carries, per step, the
half-spaces :math:`c^T e_k \le \rho` of a polytope containing the ball of radius
``rho`` (the box to start, then the tangent plane at each violating solution's
direction). An outer polytope infeasible means the ball problem is infeasible; a
solution whose errors all lie in the ball solves the ball problem. So the
polytopes are only ever outer approximations, and the answer is exact on both
sides; the radii carry small margins for the LP's feasibility tolerance (``G``
uses :math:`\varepsilon (1 - 10^{-5})`, ``F`` :math:`\varepsilon (1 + 10^{-6})`), and the
upper bound reported is the settling step of the actual replay in the env.

The window ``H`` starts at ``2 n + 2`` steps and doubles while ``F`` and ``G``
disagree (up to ``max_window``); a remaining disagreement is the reported gap.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from fts_gym.controllers.lqr import discrete_lqr_gain
from fts_gym.optimal.common import MinimumTime, replay
from fts_gym.optimal.lp import INFEASIBLE, OPTIMAL, solve_lp

_UPPER_SHRINK = 1.0 - 1e-5
_UPPER_CHECK = 1.0 - 1e-6
_LOWER_GROW = 1.0 + 1e-6
_LOWER_CHECK = 1.0 + 1e-5


class CondensedPlant:
    r"""The error :math:`e_k = f_k + M_k a` of a linear ZOH plant as an affine map of the actions.

    Parameters
    ----------
    Ad, Bd : ndarray
        The env's exact zero-order-hold matrices.
    scale : ndarray, shape (m,)
        ``action_scale``: physical input per normalized action.
    x0, goal : ndarray, shape (n,)
    """

    def __init__(self, Ad: np.ndarray, Bd: np.ndarray, scale: np.ndarray, x0: np.ndarray, goal: np.ndarray):
        self.Ad = np.asarray(Ad, dtype=np.float64)
        self.Bs = np.asarray(Bd, dtype=np.float64) * np.asarray(scale, dtype=np.float64)[None, :]
        self.n, self.m = self.Bs.shape
        self.goal = np.asarray(goal, dtype=np.float64)
        self._impulse = [self.Bs]  # A_d^i B_d S
        self._states = [np.asarray(x0, dtype=np.float64)]  # A_d^k x_0

    def _extend(self, k: int) -> None:
        while len(self._impulse) <= k:
            self._impulse.append(self.Ad @ self._impulse[-1])
        while len(self._states) <= k:
            self._states.append(self.Ad @ self._states[-1])

    def rows(self, ks: np.ndarray, E: int) -> tuple[np.ndarray, np.ndarray]:
        """``(f, M)`` for steps ``ks`` and actions ``a_0..a_{E-1}``: ``f`` (len, n), ``M`` (len, n, E m)."""
        self._extend(int(ks.max(initial=0)) + 1)
        free = np.array([self._states[k] for k in ks]) - self.goal
        lag = ks[:, None] - 1 - np.arange(E)[None, :]
        impulse = np.array(self._impulse)[np.clip(lag, 0, None)] * (lag >= 0)[:, :, None, None]
        M = impulse.transpose(0, 2, 1, 3).reshape(len(ks), self.n, E * self.m)
        return free, M


def _ball_lp(
    plant: CondensedPlant,
    N: int,
    E: int,
    radius: float,
    check: float,
    terminal: bool,
    max_rounds: int,
    backend: str = "auto",
) -> tuple[bool, np.ndarray | None, int]:
    """Decide ``G(N)`` (``terminal``) or ``F(N; E)`` with cutting planes: ``(feasible, actions, LPs)``.

    An LP that HiGHS cannot finish counts as infeasible for ``G`` and feasible for
    ``F`` (the conservative side of each bound); so does running out of rounds.
    """
    last = E if not terminal else E - 1
    ks = np.arange(N, last + 1)
    free, M = plant.rows(np.append(ks, E), E)
    box = np.vstack([np.eye(plant.n), -np.eye(plant.n)])
    cuts = [box for _ in ks]
    a_eq: np.ndarray | None = None
    b_eq: np.ndarray | None = None
    if terminal:
        a_eq, b_eq = M[-1] / radius, -free[-1] / radius
    width = E * plant.m
    if width == 0:  # nothing to choose: the free response decides
        errors = free[: len(ks)]
        ok = bool(np.all(np.linalg.norm(errors, axis=1) <= check))
        if terminal:
            ok = ok and bool(np.all(np.abs(free[-1]) <= 1e-12))
        return ok, (np.zeros(0) if ok else None), 0
    # Variables (a, s): minimize s, the largest polytope gauge c^T e_k / rho over the
    # window, with s <= 1. The minimax objective centres the solution in the ball,
    # so that few cutting rounds are needed; infeasible means the ball problem is.
    objective = np.zeros(width + 1)
    objective[-1] = 1.0
    lower = np.concatenate([-np.ones(width), [0.0]])
    upper = np.ones(width + 1)
    if a_eq is not None:
        a_eq = np.hstack([a_eq, np.zeros((a_eq.shape[0], 1))])
    for rounds in range(1, max_rounds + 1):
        a_ub: np.ndarray | None = None
        b_ub: np.ndarray | None = None
        if len(ks):
            a_ub = np.vstack([c @ M[i] for i, c in enumerate(cuts)]) / radius
            a_ub = np.hstack([a_ub, -np.ones((a_ub.shape[0], 1))])
            b_ub = np.concatenate([-(c @ free[i]) / radius for i, c in enumerate(cuts)])
        status, sol = solve_lp(objective, a_ub, b_ub, a_eq, b_eq, lower, upper, backend)
        if status != OPTIMAL or sol is None:
            return (not terminal) and status != INFEASIBLE, None, rounds
        x = np.clip(sol[:width], -1.0, 1.0)
        errors = free[: len(ks)] + M[: len(ks)] @ x
        norms = np.linalg.norm(errors, axis=1)
        bad = np.flatnonzero(norms > check)
        if bad.size == 0:
            return True, x, rounds
        for i in bad:
            cuts[i] = np.vstack([cuts[i], errors[i] / norms[i]])
    return not terminal, None, max_rounds


def equilibrium_action(Ad: np.ndarray, Bs: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The constant normalized action holding ``goal``: ``Bs a = (I - Ad) goal``, ``|a| <= 1``.

    Raises
    ------
    ValueError
        If the goal is not an equilibrium under any admissible constant action.
    """
    rhs = goal - Ad @ goal
    a, *_ = np.linalg.lstsq(Bs, rhs, rcond=None)
    residual = float(np.linalg.norm(Bs @ a - rhs))
    if residual > 1e-9 * max(1.0, float(np.linalg.norm(goal))) or np.any(np.abs(a) > 1.0):
        raise ValueError(
            f"minimum_time: the goal {goal.tolist()} is not an equilibrium under an admissible constant input "
            f"(least-squares action {a.tolist()}, residual {residual:.3g}); 'and stay' needs one"
        )
    return a


def box_reachable(plant: CondensedPlant, tol: float, end: int) -> np.ndarray:
    r"""Per step ``k = 0..end``: whether every error component can be within ``tol`` at step ``k``.

    With the box input, component ``i`` of :math:`e_k` ranges over
    :math:`f_{k,i} \pm \sum_j |(M_k)_{i,j}|`; the ball needs each within ``tol``. A
    ``False`` is a proof that :math:`\|e_k\| \le \varepsilon` is impossible at step ``k``.
    """
    plant._extend(end + 1)
    spread = np.cumsum(np.abs(np.array(plant._impulse[:end])).sum(axis=2), axis=0)  # sum_j |M_k[i, j]|
    free = np.array(plant._states[: end + 1]) - plant.goal
    ok = np.empty(end + 1, dtype=bool)
    ok[0] = bool(np.all(np.abs(free[0]) <= tol))
    ok[1:] = np.all(np.abs(free[1:]) - spread <= tol * (1.0 + 1e-9), axis=1)
    return ok


def _box_hint(ok: np.ndarray) -> int:
    """The first step from which :func:`box_reachable` holds to the end (only the search's start)."""
    bad = np.flatnonzero(~ok)
    return 0 if bad.size == 0 else min(int(bad[-1]) + 1, len(ok) - 1)


def _gallop(test: Any, start: int, cap: int) -> int | None:
    """Smallest ``N`` in ``[0, cap]`` with ``test(N)`` for a monotone ``test``, searched outward from ``start``.

    Steps of 1, 2, 4, ... away from ``start`` (upward at least a quarter of the
    current value) find a bracket, bisection closes it, so
    a good ``start`` costs about two tests and a bad one twice the logarithm of the miss.
    ``None`` if ``test(cap)`` fails.
    """
    if test(start):
        hi, step = start, 1
        while hi > 0:
            probe = max(hi - step, 0)
            if not test(probe):
                return _first_feasible(test, probe, hi)
            hi, step = probe, 2 * step
        return 0
    lo, step = start, 1
    while lo < cap:
        probe = min(lo + max(step, lo // 4), cap)  # at least 25 % up: large answers take few probes
        if test(probe):
            return _first_feasible(test, lo, probe)
        lo, step = probe, 2 * step
    return None


def _first_feasible(test: Any, lo: int, hi: int) -> int:
    """Smallest ``N`` in ``(lo, hi]`` with ``test(N)``, given ``test`` monotone and ``test(hi)`` true."""
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if test(mid):
            hi = mid
        else:
            lo = mid
    return hi


def linear_bracket(
    env: Any,
    x0: np.ndarray,
    horizon_steps: int,
    window: int | None = None,
    max_window: int = 64,
    max_rounds: int = 40,
    max_steps: int | None = None,
    hint: int | None = None,
    backend: str = "auto",
) -> MinimumTime:
    """Exact minimum time to goal of a linear env from ``x0`` (see the module docstring).

    Parameters
    ----------
    env : LinearSystemEnv or NIntegratorEnv
    x0 : ndarray, shape (n,)
    horizon_steps : int
        Episode length; :attr:`MinimumTime.actions` covers at least this many steps.
    window : int, optional
        First hold window ``H`` (default ``2 n + 2``).
    max_window : int
        Largest ``H`` tried while the bounds disagree.
    max_rounds : int
        Cutting-plane rounds per decision.
    max_steps : int, optional
        Largest ``N`` searched (default ``8 * horizon_steps``); beyond, ``upper`` is ``inf``.
    hint : int, optional
        Where the search starts (e.g. the answer for a nearby start); it changes the
        cost, never the result (the search is exact for any start).
    backend : {"auto", "highspy", "scipy"}
        LP backend (:func:`~fts_gym.optimal.lp.solve_lp`).
    """
    zoh, scale, tol = env._zoh, np.asarray(env.action_scale, dtype=np.float64), float(env.goal_tolerance)
    goal = np.array(env._target_c, dtype=np.float64)
    plant = CondensedPlant(zoh.Ad, zoh.Bd, scale, x0, goal)
    a_eq = equilibrium_action(plant.Ad, plant.Bs, goal)
    H = 2 * plant.n + 2 if window is None else int(window)
    cap = 8 * horizon_steps if max_steps is None else int(max_steps)
    stats: dict[str, Any] = {"lp_solves": 0, "windows": []}
    solutions: dict[tuple[int, int], np.ndarray] = {}

    reach = [box_reachable(plant, tol, min(128, cap + max_window))]

    def upper_ok(N: int) -> bool:
        while len(reach[0]) <= N + H and len(reach[0]) <= cap + max_window:
            reach[0] = box_reachable(plant, tol, min(2 * len(reach[0]), cap + max_window))
        if not reach[0][N : N + H + 1].all():  # some step of the window cannot be in the ball
            return False
        ok, x, lps = _ball_lp(
            plant, N, N + H, tol * _UPPER_SHRINK, tol * _UPPER_CHECK, True, max_rounds, backend
        )
        stats["lp_solves"] += lps
        if ok and x is not None:
            solutions[(N, H)] = x
        return ok

    def lower_feasible(N: int, E: int) -> bool:
        ok, _, lps = _ball_lp(plant, N, E, tol * _LOWER_GROW, tol * _LOWER_CHECK, False, max_rounds, backend)
        stats["lp_solves"] += lps
        return ok

    start = _box_hint(reach[0]) if hint is None else min(max(int(hint), 0), cap)
    while True:
        stats["windows"].append(H)
        n_up = _gallop(upper_ok, start, cap)
        if n_up is None:
            return _unreachable(env, x0, horizon_steps, stats)
        # F's window ends at most at the episode's last sample, so that the lower bound also
        # holds for time_to_goal, which asks the tolerance only until the episode ends.
        E = max(min(n_up + H, horizon_steps), n_up - 1)
        if n_up == 0 or not lower_feasible(n_up - 1, E):
            n_low = n_up
            break
        if 2 * H > max_window:  # settle for the best lower bound this window proves
            n_low = _first_feasible(lambda N: lower_feasible(N, E), -1, n_up - 1)
            break
        H, start = 2 * H, n_up - 1  # a longer window can only lower G's answer and raise F's
    x = solutions[(n_up, H)].reshape(n_up + H, plant.m)
    return finish_pretrained(env, x0, x, a_eq, plant, horizon_steps, n_low, n_up, stats)


def hold_gain(plant: CondensedPlant) -> np.ndarray:
    """Discrete LQR gain (``Q = I``, ``R = I`` in normalized actions) that holds the goal against rounding."""
    return _cached_gain(plant.Ad.tobytes(), plant.Bs.tobytes(), plant.n, plant.m).copy()


@functools.lru_cache(maxsize=32)
def _cached_gain(Ad: bytes, Bs: bytes, n: int, m: int) -> np.ndarray:

    return discrete_lqr_gain(np.frombuffer(Ad).reshape(n, n), np.frombuffer(Bs).reshape(n, m))


def finish_pretrained(
    env: Any,
    x0: np.ndarray,
    planned: np.ndarray,
    a_eq: np.ndarray,
    plant: CondensedPlant,
    horizon_steps: int,
    n_low: int,
    n_up: int,
    stats: dict[str, Any],
) -> MinimumTime:
    """Append holding actions (``a_eq`` plus LQR feedback on the replayed state), replay, report."""
    total = max(horizon_steps, len(planned) + 1)
    K = hold_gain(plant)
    E = len(planned)
    free, M = plant.rows(np.array([E]), E)
    state = plant.goal + free[0] + M[0] @ planned.ravel()  # x_E as the LP predicts it
    hold = []
    for _ in range(total - E):  # the feedback only picks the inputs; the replay below is the env's own
        a = np.clip(a_eq + K @ (state - plant.goal), -1.0, 1.0)
        hold.append(a)
        state = plant.Ad @ state + plant.Bs @ a
    actions = np.vstack([planned, np.array(hold).reshape(-1, plant.m)])
    run = replay(env, x0, actions)
    settled = run.settling_index(float(env.goal_tolerance))
    upper = math.inf if settled is None else settled * env.dt
    return MinimumTime(
        lower=n_low * env.dt,
        upper=upper,
        actions=actions,
        dt=float(env.dt),
        method="lp-bisection",
        diagnostics={**stats, "planned_steps": n_up, "final_error": float(run.errors[-1])},
    )


def _unreachable(env: Any, x0: np.ndarray, horizon_steps: int, stats: dict[str, Any]) -> MinimumTime:
    return MinimumTime(
        lower=0.0,
        upper=math.inf,
        actions=np.zeros((horizon_steps, env.action_dim)),
        dt=float(env.dt),
        method="lp-bisection (no feasible N within max_steps)",
        diagnostics=stats,
    )
