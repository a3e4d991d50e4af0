r"""The exponential baselines: the paper's laws with the finite-time exponent replaced by ``alpha = 1``.

What the fractional powers buy is measured against the same law without them, under
the same input bounds (``Box(-1, 1)`` times ``action_scale``, clipped by :meth:`Expert.predict`):

* UnicycleTracking: the vector field and heading law of Theorem ``PathUni`` (eqs.
  ``F-traj``, ``path-u``, ``path-w``) with :math:`\alpha = 1`,

  .. math:: F_p = -k\,r_e + \dot r_g,\quad u = \|F_p\|,\quad
            \omega = -k_\omega(\theta - \varphi_p) + \dot\varphi_p;

  in continuous time :math:`\dot\theta_e = -k_\omega\theta_e` exactly, and once the
  heading is aligned :math:`\dot r_e = -k\,r_e`: exponential with rates :math:`k_\omega`
  and :math:`k` (:class:`ExponentialTrackingExpert`).
* ObstacleReaching: the barrier law of Theorem ``BF FTS`` (eqs. ``BF eq``, ``u consens``)
  with :math:`\alpha = 1`, the gradient flow :math:`u = -k_1\nabla B`. At the goal
  :math:`\nabla B = h\,(x - \tau) + O(\|x-\tau\|^2)` with
  :math:`h = 2/(\|\tau - o\| - d_c + 1/\epsilon)`, so the error decays like
  :math:`e^{-k_1 h t}` (:meth:`ExponentialBarrierExpert.goal_rate`); held over ``dt`` on the
  single integrator, :math:`x_{k+1} - \tau = (1 - k_1 h\,dt)(x_k - \tau) + O(\|x_k-\tau\|^2)`.
* ScalarTracking: eq. ``scrl u`` of Lemma ``Sclr FT`` with :math:`\alpha = 1`,
  :math:`u = (-a x - k e + \dot x^d)/b`, so :math:`\dot e = -k e` exactly
  (:class:`ExponentialScalarExpert`).
* LinearSystem and NIntegrator: the LQR state feedback of :mod:`fts_gym.controllers.lqr`
  (their finite-time laws have no single exponent whose value 1 gives a stabilizing linear law
  with the same structure; LQR is the standard exponential reference). Its default weights are
  ``Q = I``, ``R = I``; tuned, :math:`Q = \mathrm{diag}(q)` with ``R = I``
  (:func:`fts_gym.tasks.experts.search_space`).

None of them reaches its goal in finite time: from a nonzero error the continuous-time
error is positive at every time (:func:`fts_gym.controllers.settling.exact_settling_time`
returns ``inf``), which is the difference the benchmark measures. They report no
``settling_time_bound``.

``make_expert(env, law="exponential")`` builds one for an env from its task record; their
default gains are the paper's gains without ``alpha`` and
``gains="tuned"`` reads the gains ``fts-gym tune-expert --env ENV --law exponential`` found
(:func:`fts_gym.tasks.tuned_gains.load_tuned_gains` with ``law="exponential"``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fts_gym.controllers.barrier import BarrierExpert, MultiBarrierExpert
from fts_gym.controllers.base import Expert, safe_norm
from fts_gym.controllers.scalar import ScalarTrackingExpert
from fts_gym.controllers.tracking import SINGULAR_THRESHOLD, TrackingExpert


def _no_bound(expert: Expert, observation: Any) -> float | None | np.ndarray:
    """No finite settling time: ``None`` for one observation, ``nan`` for a batch."""
    return Expert.settling_time_bound(expert, observation)


class ExponentialTrackingExpert(TrackingExpert):
    r"""Theorem ``PathUni``'s law with :math:`\alpha = 1` (eqs. ``F-traj``, ``path-u``, ``path-w``): exponential tracking.

    :math:`F_p = -k r_e + \dot r_g`, :math:`u = \|F_p\|`,
    :math:`\omega = -k_\omega\theta_e + \dot\varphi_p` with the exact :math:`\dot\varphi_p` of
    :class:`~fts_gym.controllers.tracking.TrackingExpert` (at :math:`\alpha = 1` the field's
    derivative is :math:`-k\dot r_e` everywhere, no singular point at :math:`r_e = 0`).

    Parameters
    ----------
    k : float
        Field gain :math:`k > 0` (the position error's rate once aligned).
    k_omega : float
        Heading gain :math:`k_\omega > 0` (the heading error's rate).
    action_scale : float or array_like, shape (2,)
    speed_bound : float, optional
        Kept for the interface; there is no settling-time bound.
    singular_threshold : float
        For :math:`\|F_p\| \to 0` (see :mod:`fts_gym.controllers.tracking`).

    Raises
    ------
    GainError
        ``k`` or ``k_omega`` not a finite number > 0.
    """

    finite_time = False

    def __init__(
        self,
        k: float = 1.0,
        k_omega: float = 1.0,
        action_scale: Any = 1.0,
        speed_bound: float | None = None,
        singular_threshold: float = SINGULAR_THRESHOLD,
    ) -> None:
        super().__init__(k, 0.5, k_omega, action_scale, speed_bound, singular_threshold)
        self.alpha, self.beta = 1.0, 1.0

    def gains(self) -> dict[str, Any]:
        return {"k": self.k, "k_omega": self.k_omega}

    def settling_time_bound(self, observation: Any) -> float | None | np.ndarray:
        """None (a batch: ``nan``): the exponential law has no finite settling time."""
        return _no_bound(self, observation)


class ExponentialBarrierExpert(BarrierExpert):
    r"""Theorem ``BF FTS``'s law with :math:`\alpha = 1`: the gradient flow :math:`u = -k_1\nabla B` (eq. ``u consens``).

    Parameters
    ----------
    safe_distance : float
        :math:`d_c`.
    k1 : float
        Gain :math:`k_1 > 0`.
    epsilon : float
        :math:`\epsilon > 1/d_c` (eq. ``BF eq``).
    action_scale : float or array_like, shape (n,)
    n : int
        Dimension of the position.

    Raises
    ------
    GainError
        ``k1`` not a finite number > 0.
    ValueError
        ``epsilon <= 1 / safe_distance``.
    """

    finite_time = False

    def __init__(
        self,
        safe_distance: float,
        k1: float = 1.0,
        epsilon: float = 1e4,
        action_scale: Any = 1.0,
        n: int = 2,
    ) -> None:
        super().__init__(safe_distance, k1, 0.5, epsilon, action_scale, n)
        self.alpha = 1.0

    def gains(self) -> dict[str, Any]:
        return {"k1": self.k1, "epsilon": self.epsilon}

    def goal_rate(self, observation: Any) -> float | np.ndarray:
        r"""The exponential rate at the goal, :math:`k_1 h`, :math:`h = 2/(\|\tau - o\| - d_c + 1/\epsilon)`.

        :math:`h I` is the Hessian of :math:`B` at :math:`\tau`, so near the goal the
        continuous-time error decays like :math:`e^{-k_1 h t}` and the sampled one by the
        factor :math:`1 - k_1 h\,dt` per step (while unsaturated). The layout
        :math:`\tau - o = (x - o) - (x - \tau)` is read from the observation.
        """
        obs, single = self._as_batch(observation)
        to_goal, to_obstacle = self._split(obs)
        d = safe_norm(to_obstacle - to_goal)[0]  # ||tau - o||
        rate = 2.0 * self.k1 / (d - self.safe_distance + 1.0 / self.epsilon)
        return float(rate[0]) if single else rate


class ExponentialScalarExpert(ScalarTrackingExpert):
    r"""Lemma ``Sclr FT``'s law with :math:`\alpha = 1`: :math:`u = (-a x - k e + \dot x^d)/b`, so :math:`\dot e = -k e` (eq. ``scrl u``).

    Parameters
    ----------
    a, b : float
        The plant's coefficients (``b != 0``).
    k : float
        Rate :math:`k > 0`.
    action_scale : float or array_like, shape (1,)

    Raises
    ------
    ValueError
        Non-finite ``a`` or ``b``, ``b = 0``, or a bad ``action_scale``.
    GainError
        ``k`` not a finite number > 0.
    """

    finite_time = False

    def __init__(self, a: float, b: float, k: float = 2.0, action_scale: Any = 1.0) -> None:
        super().__init__(a, b, k, 0.5, action_scale)
        self.alpha = 1.0

    def gains(self) -> dict[str, Any]:
        return {"a": self.a, "b": self.b, "k": self.k}

    def settling_time_bound(self, observation: Any) -> float | None | np.ndarray:
        """None (a batch: ``nan``): the exponential law has no finite settling time."""
        return _no_bound(self, observation)


class ExponentialMultiBarrierExpert(MultiBarrierExpert):
    r""":class:`~fts_gym.controllers.barrier.MultiBarrierExpert` with :math:`\alpha = 1`: the gradient flow :math:`u = -k_1\nabla B`.

    Parameters
    ----------
    safety_margin : float
    num_obstacles : int
    k1 : float
    epsilon : float
    action_scale : float or array_like, shape (2,)
    """

    finite_time = False

    def __init__(
        self,
        safety_margin: float,
        num_obstacles: int,
        k1: float = 1.0,
        epsilon: float = 1e4,
        action_scale: Any = 1.0,
    ) -> None:
        super().__init__(safety_margin, num_obstacles, k1, 0.5, epsilon, action_scale)
        self.alpha = 1.0

    def gains(self) -> dict[str, Any]:
        return {"k1": self.k1, "epsilon": self.epsilon}

    def settling_time_bound(self, observation: Any) -> float | None | np.ndarray:
        """None (a batch: ``nan``): the exponential law has no finite settling time."""
        return _no_bound(self, observation)
