r"""PPO-PID-Lagrangian: PPO-Lagrangian whose multiplier is a PID controller on the cost error.

The learner is :class:`~fts_gym.training.lagrangian.PPOLagrangian` (same cost critic,
cost GAE and surrogate advantage :math:`(A_r - \lambda A_c)/(1 + \lambda)`) with the
multiplier's gradient step replaced by the PID rule of Stooke, Achiam and Abbeel,
"Responsive Safety in Reinforcement Learning by PID Lagrangian Methods" (ICML 2020).
Once per rollout, before the policy update, with :math:`\bar J_c` the mean cost of the
episodes that ended in the rollout (no update if none ended) and :math:`e = \bar J_c - d`
the cost error,

.. math::

   I &\leftarrow \mathrm{clip}(I + K_i e,\ 0,\ \lambda_{\max}), \\
   P &\leftarrow \alpha_p P + (1 - \alpha_p) e, \\
   C &\leftarrow \alpha_d C + (1 - \alpha_d) \bar J_c, \\
   \lambda &= \mathrm{clip}\big(K_p P + I + K_d \max(0, C - C_{-\tau}),\ 0,\ \lambda_{\max}\big),

where :math:`C_{-\tau}` is :math:`C` as it was :math:`\tau` (``pid_d_delay``) updates
earlier (0 before that). :math:`\alpha_p = \alpha_d = 0` use the raw error and cost.
The integral term is the plain multiplier's gradient step with step size :math:`K_i`
(with :math:`K_p = K_d = 0` the rule is :class:`~fts_gym.training.lagrangian.LagrangeMultiplier`
exactly); the proportional term raises the multiplier while episodes violate and lets it
fall back to :math:`I` once they stop, and the derivative term reacts to a rising cost
before the integral has accumulated it.

**What this follows.** OmniSafe's ``PIDLagrangian`` (PKU-Alignment/omnisafe,
``omnisafe/common/pid_lagrange.py``, used by ``CPPOPID``): EMA-smoothed proportional
error, integral clamped at 0, derivative of the EMA-smoothed cost against a delayed copy,
only its positive part. Differences: the integral and the output are also clamped at
``lagrangian_upper`` when one is given (OmniSafe's ``penalty_max``), and the integral
starts at ``lagrangian_init`` (0). The code is written here, not copied.

Import cost: this module imports torch and stable-baselines3.
"""

from __future__ import annotations

from collections import deque
from typing import Any

from fts_gym.training.lagrangian import (
    DEFAULT_LAGRANGIAN_LR,
    LagrangeMultiplier,
    PPOLagrangian,
    nonnegative_setting,
)

#: Defaults of the gains (:class:`PIDLagrangeMultiplier`); the integral gain is the plain step size.
DEFAULT_PID_KP = 1.0
DEFAULT_PID_KI = DEFAULT_LAGRANGIAN_LR
DEFAULT_PID_KD = 0.0
DEFAULT_PID_D_DELAY = 10


def _fraction(name: str, value: Any) -> float:
    out = nonnegative_setting(name, value)
    assert out is not None
    if out >= 1.0:
        raise ValueError(f"{name} must be in [0, 1), got {value!r}")
    return out


class PIDLagrangeMultiplier(LagrangeMultiplier):
    r"""The multiplier :math:`\lambda \ge 0` of :math:`J_c \le d` as a PID controller on :math:`\bar J_c - d`.

    The update rule is in the module docstring. ``lr`` of the base class is the integral
    gain ``ki``; the base's ``optimizer`` is unused (``"sgd"``).

    Parameters
    ----------
    budget : float
        The cost budget ``d``, >= 0.
    kp, ki, kd : float
        Proportional, integral and derivative gains, >= 0.
    d_delay : int
        :math:`\tau`, updates between the two smoothed costs the derivative compares, >= 1.
    p_ema_alpha, d_ema_alpha : float
        EMA factors :math:`\alpha_p, \alpha_d` in [0, 1) of the proportional error and of
        the cost the derivative uses (0: no smoothing).
    init : float
        Initial value of the integral term (and of the multiplier), >= 0.
    upper : float, optional
        Upper clamp :math:`\lambda_{\max}` of the integral and of the multiplier (none by default).
    """

    def __init__(
        self,
        budget: float = 0.0,
        kp: float = DEFAULT_PID_KP,
        ki: float = DEFAULT_PID_KI,
        kd: float = DEFAULT_PID_KD,
        d_delay: int = DEFAULT_PID_D_DELAY,
        p_ema_alpha: float = 0.0,
        d_ema_alpha: float = 0.0,
        init: float = 0.0,
        upper: float | None = None,
    ) -> None:
        super().__init__(budget, ki, init, upper, "sgd")
        kp_value = nonnegative_setting("PIDLagrangeMultiplier: kp", kp)
        kd_value = nonnegative_setting("PIDLagrangeMultiplier: kd", kd)
        assert kp_value is not None and kd_value is not None
        self.kp, self.kd = kp_value, kd_value
        if isinstance(d_delay, bool) or not isinstance(d_delay, int) or d_delay < 1:
            raise ValueError(f"PIDLagrangeMultiplier: d_delay must be an integer >= 1, got {d_delay!r}")
        self.d_delay = d_delay
        self.p_ema_alpha = _fraction("PIDLagrangeMultiplier: p_ema_alpha", p_ema_alpha)
        self.d_ema_alpha = _fraction("PIDLagrangeMultiplier: d_ema_alpha", d_ema_alpha)
        self.integral = self.value
        self.delta_p = 0.0
        self.cost_d = 0.0
        self.cost_ds: deque[float] = deque([0.0], maxlen=d_delay)

    @property
    def ki(self) -> float:
        """The integral gain (the base class's ``lr``)."""
        assert self.lr is not None
        return self.lr

    def _clamp(self, value: float) -> float:
        value = max(0.0, value)
        return value if self.upper is None else min(value, self.upper)

    def update(self, mean_episode_cost: float) -> float:
        """One PID step on the error ``mean_episode_cost - budget`` (module docstring); returns the new value.

        Raises
        ------
        ValueError
            ``mean_episode_cost`` is not finite.
        """
        cost = float(mean_episode_cost)
        if cost != cost or cost in (float("inf"), float("-inf")):
            raise ValueError(
                f"PIDLagrangeMultiplier.update: mean_episode_cost must be finite, got {mean_episode_cost!r}"
            )
        assert self.budget is not None
        error = cost - self.budget
        self.integral = self._clamp(self.integral + self.ki * error)
        self.delta_p = self.p_ema_alpha * self.delta_p + (1.0 - self.p_ema_alpha) * error
        self.cost_d = self.d_ema_alpha * self.cost_d + (1.0 - self.d_ema_alpha) * cost
        derivative = max(0.0, self.cost_d - self.cost_ds[0])
        self.value = self._clamp(self.kp * self.delta_p + self.integral + self.kd * derivative)
        self.cost_ds.append(self.cost_d)
        return self.value

    def state(self) -> dict[str, float]:
        """The value and the controller's state: what :meth:`restore` takes back.

        Keys ``multiplier``, ``pid_integral``, ``pid_delta_p``, ``pid_cost_d`` and
        ``pid_cost_ds_<j>`` (the delayed smoothed costs, oldest first).
        """
        out = {
            "multiplier": self.value,
            "pid_integral": self.integral,
            "pid_delta_p": self.delta_p,
            "pid_cost_d": self.cost_d,
        }
        out.update({f"pid_cost_ds_{j}": v for j, v in enumerate(self.cost_ds)})
        return out

    def restore(self, state: dict[str, Any]) -> None:
        """Set the value and, when present, the controller's state from :meth:`state` or a history entry."""
        self.value = float(state["multiplier"])
        if "pid_integral" not in state:
            self.integral = self.value
            return
        self.integral = float(state["pid_integral"])
        self.delta_p = float(state["pid_delta_p"])
        self.cost_d = float(state["pid_cost_d"])
        lagged: list[float] = []
        while f"pid_cost_ds_{len(lagged)}" in state:
            lagged.append(float(state[f"pid_cost_ds_{len(lagged)}"]))
        self.cost_ds = deque(lagged or [0.0], maxlen=self.d_delay)


def pid_multiplier_from_hyperparams(kwargs: dict[str, Any]) -> PIDLagrangeMultiplier:
    """The :class:`PIDLagrangeMultiplier` a :class:`PPOPIDLagrangian` with these constructor arguments builds."""
    return PIDLagrangeMultiplier(
        kwargs.get("cost_budget", 0.0),
        kwargs.get("pid_kp", DEFAULT_PID_KP),
        kwargs.get("pid_ki", DEFAULT_PID_KI),
        kwargs.get("pid_kd", DEFAULT_PID_KD),
        kwargs.get("pid_d_delay", DEFAULT_PID_D_DELAY),
        kwargs.get("pid_p_ema_alpha", 0.0),
        kwargs.get("pid_d_ema_alpha", 0.0),
        kwargs.get("lagrangian_init", 0.0),
        kwargs.get("lagrangian_upper"),
    )


class PPOPIDLagrangian(PPOLagrangian):
    """:class:`~fts_gym.training.lagrangian.PPOLagrangian` with the PID multiplier (module docstring).

    Parameters
    ----------
    policy, env
        As for :class:`stable_baselines3.PPO` (a ``Box`` observation space).
    cost_budget : float
        The budget ``d`` on the mean episode cost (default 0).
    pid_kp, pid_ki, pid_kd : float
        The gains (defaults 1, 0.035, 0).
    pid_d_delay : int
        Updates between the smoothed costs the derivative compares (default 10).
    pid_p_ema_alpha, pid_d_ema_alpha : float
        EMA factors in [0, 1) of the proportional error and of the derivative's cost (default 0).
    lagrangian_init : float
        Initial integral term (default 0).
    lagrangian_upper : float, optional
        Upper clamp of the integral term and of the multiplier (none by default).
    **kwargs
        Everything else :class:`~fts_gym.training.lagrangian.PPOLagrangian` takes
        (``cost_key``, ``cost_vf_learning_rate``, ``cost_gae_lambda``) and PPO's arguments.

    Attributes
    ----------
    multiplier : PIDLagrangeMultiplier
    multiplier_history : list of dict
        One entry per update, as for PPO-Lagrangian, with the controller's state
        (:meth:`PIDLagrangeMultiplier.state`), so a weights-only load resumes it exactly.
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        *,
        cost_budget: float = 0.0,
        pid_kp: float = DEFAULT_PID_KP,
        pid_ki: float = DEFAULT_PID_KI,
        pid_kd: float = DEFAULT_PID_KD,
        pid_d_delay: int = DEFAULT_PID_D_DELAY,
        pid_p_ema_alpha: float = 0.0,
        pid_d_ema_alpha: float = 0.0,
        lagrangian_init: float = 0.0,
        lagrangian_upper: float | None = None,
        **kwargs: Any,
    ) -> None:
        for name in ("lagrangian_lr", "lagrangian_optimizer"):
            if name in kwargs:
                raise TypeError(
                    f"PPOPIDLagrangian: {name} does not apply (the PID gains pid_kp, pid_ki, pid_kd do)"
                )
        multiplier = PIDLagrangeMultiplier(
            cost_budget,
            pid_kp,
            pid_ki,
            pid_kd,
            pid_d_delay,
            pid_p_ema_alpha,
            pid_d_ema_alpha,
            lagrangian_init,
            lagrangian_upper,
        )
        super().__init__(
            policy,
            env,
            cost_budget=cost_budget,
            lagrangian_init=lagrangian_init,
            lagrangian_upper=lagrangian_upper,
            **kwargs,
        )
        self.multiplier = multiplier
