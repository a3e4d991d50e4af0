r"""PPO-Lagrangian: constrained PPO on an env's ``info["cost"]`` with a learned multiplier.

The constrained problem is :math:`\max_\pi J_r(\pi)` s.t. :math:`J_c(\pi) \le d`, with
:math:`J_c` the expected undiscounted episode cost (on ObstacleReaching the number
of steps ending inside the safe distance, ``info["cost"]``) and ``d`` the cost budget
(0 by default). Its Lagrangian relaxation :math:`\min_{\lambda \ge 0} \max_\pi
J_r - \lambda (J_c - d)` is solved by alternating, once per rollout,

1. the multiplier step (projected gradient descent on :math:`\lambda`)

   .. math:: \lambda \leftarrow \mathrm{clip}\big(\lambda + \eta_\lambda (\bar J_c - d),\ 0,\ \lambda_{\max}\big),

   with :math:`\bar J_c` the mean cost of the episodes that ended in the rollout
   (unchanged if none ended), **before** the policy update;
2. a PPO update of the policy on the combined advantage

   .. math:: A = \frac{A_r - \lambda A_c}{1 + \lambda},

   where :math:`A_r` is SB3's GAE reward advantage and :math:`A_c` the same GAE on the
   costs with a second value network :math:`V_c` (:func:`gae_advantages`, bitwise
   SB3's ``RolloutBuffer.compute_returns_and_advantage``), including SB3's bootstrap
   of truncated episodes (:math:`c \mathrel{+}= \gamma V_c(s_T)`);
3. regression of :math:`V_c` on its TD(:math:`\lambda`) returns (its own Adam
   optimizer; same epochs, minibatch size, learning rate and gradient clipping as PPO).

**What this follows.** The formulation of OmniSafe's ``PPOLag`` (PKU-Alignment/omnisafe,
``omnisafe/algorithms/on_policy/naive_lagrange/ppo_lag.py`` and
``omnisafe/common/lagrange.py``), which Safety-Gymnasium benchmarks: the multiplier is
updated first, from the mean episode cost, by gradient steps on
:math:`-\lambda (J_c - d)` clamped to :math:`[0, \lambda_{\max}]`; the surrogate advantage
is :math:`(A_r - \lambda A_c)/(1 + \lambda)`; with advantage normalization on, :math:`A_r`
is standardized over the whole rollout and :math:`A_c` only centred (OmniSafe's
``standardized_rew_adv`` / ``standardized_cost_adv``), and SB3's per-minibatch
normalization is switched off so the :math:`1/(1+\lambda)` scaling survives.
Differences, each an option: the multiplier's step is plain SGD (the rule above) unless
``lagrangian_optimizer="adam"`` (OmniSafe's default ``lambda_optimizer``, steps of about
:math:`\eta_\lambda` whatever the violation's size); it starts at ``lagrangian_init`` (0;
OmniSafe 0.001); the cost GAE uses the reward's ``gamma`` and ``gae_lambda`` unless
``cost_gae_lambda`` (OmniSafe's ``lam_c``; 1 removes the critic's bias from :math:`A_c`);
the costs are not normalized (OmniSafe's ``cost_normalize``). The code is written here
against SB3's ``PPO``, not copied.

With a budget of 0 the multiplier can only grow (:math:`\bar J_c \ge 0`): it stops
growing once the episodes are cost-free and then keeps weighting the cost term. On
ObstacleReaching the constraint binds the *stochastic* training policy, and a multiplier
fast enough to remove the violations there also kept the exploration noise from shrinking
and the policy from settling within the tolerance: what was measured and tried is in
the ``ppo_lagrangian`` entry of the task's hyperparameter file.

Infos: the training env must report the step's cost in ``info[cost_key]``; SB3's
``make_vec_env`` of single fts_gym envs does. Import cost: this module imports torch
and stable-baselines3 (``import fts_gym`` and ``import fts_gym.training`` do not).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.utils import obs_as_tensor

#: Default step size of the multiplier (OmniSafe's default ``lambda_lr``).
DEFAULT_LAGRANGIAN_LR = 0.035

#: The multiplier's optimizers (:class:`LagrangeMultiplier` ``optimizer``).
MULTIPLIER_OPTIMIZERS = ("sgd", "adam")


def nonnegative_setting(name: str, value: Any, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {value!r}")
    out = float(value)
    if not (np.isfinite(out) and out >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return out


class LagrangeMultiplier:
    r"""The multiplier :math:`\lambda \ge 0` of the cost constraint :math:`J_c \le d`.

    Parameters
    ----------
    budget : float
        The cost budget ``d`` (expected episode cost allowed), >= 0.
    lr : float
        Step size :math:`\eta_\lambda`, >= 0.
    init : float
        Initial value, >= 0.
    upper : float, optional
        Upper clamp :math:`\lambda_{\max}` (none by default).
    optimizer : {"sgd", "adam"}
        The step rule (:meth:`update`): plain gradient steps (default) or Adam, OmniSafe's
        default ``lambda_optimizer``.
    """

    def __init__(
        self,
        budget: float = 0.0,
        lr: float = DEFAULT_LAGRANGIAN_LR,
        init: float = 0.0,
        upper: float | None = None,
        optimizer: str = "sgd",
    ) -> None:
        if optimizer not in MULTIPLIER_OPTIMIZERS:
            raise ValueError(
                f"LagrangeMultiplier: optimizer must be one of {', '.join(MULTIPLIER_OPTIMIZERS)}, got {optimizer!r}"
            )
        self.optimizer = optimizer
        self.adam_state = [0.0, 0.0, 0.0]  # first and second moment, step count
        self.budget = nonnegative_setting("LagrangeMultiplier: budget", budget)
        self.lr = nonnegative_setting("LagrangeMultiplier: lr", lr)
        self.upper = nonnegative_setting("LagrangeMultiplier: upper", upper, allow_none=True)
        value = nonnegative_setting("LagrangeMultiplier: init", init)
        assert value is not None
        self.value = value if self.upper is None else min(value, self.upper)

    def update(self, mean_episode_cost: float) -> float:
        r"""One step on :math:`-\lambda (\bar J_c - d)`, clamped to :math:`[0, \lambda_{\max}]`; returns the new value.

        SGD: :math:`\lambda \leftarrow \lambda + \eta_\lambda (\bar J_c - d)`. Adam (torch's
        ``Adam`` with its defaults, :math:`\beta = (0.9, 0.999)`, :math:`\epsilon = 10^{-8}`), on
        the gradient :math:`g = -(\bar J_c - d)`: :math:`m \leftarrow \beta_1 m + (1 - \beta_1) g`,
        :math:`v \leftarrow \beta_2 v + (1 - \beta_2) g^2`, :math:`\lambda \leftarrow \lambda -
        \eta_\lambda \hat m / (\sqrt{\hat v} + \epsilon)` with the bias-corrected moments: a step
        of about :math:`\eta_\lambda` per update whatever the size of the violation.
        """
        cost = float(mean_episode_cost)
        if not np.isfinite(cost):
            raise ValueError(
                f"LagrangeMultiplier.update: mean_episode_cost must be finite, got {mean_episode_cost!r}"
            )
        assert self.budget is not None and self.lr is not None
        if self.optimizer == "sgd":
            value = max(0.0, self.value + self.lr * (cost - self.budget))
        else:
            grad = -(cost - self.budget)
            m, v, t = self.adam_state
            m, v, t = 0.9 * m + 0.1 * grad, 0.999 * v + 0.001 * grad * grad, t + 1.0
            self.adam_state = [m, v, t]
            m_hat, v_hat = m / (1.0 - 0.9**t), v / (1.0 - 0.999**t)
            value = max(0.0, self.value - self.lr * m_hat / (np.sqrt(v_hat) + 1e-8))
        self.value = value if self.upper is None else min(value, self.upper)
        return self.value

    def state(self) -> dict[str, float]:
        """The value and, for Adam, its moments and step count: what :meth:`restore` takes back."""
        out = {"multiplier": self.value}
        if self.optimizer == "adam":
            out.update(zip(("adam_m", "adam_v", "adam_t"), self.adam_state))
        return out

    def restore(self, state: dict[str, Any]) -> None:
        """Set the value (and Adam's moments, when present) from :meth:`state` or a ``multiplier_history`` entry."""
        self.value = float(state["multiplier"])
        if self.optimizer == "adam" and "adam_t" in state:
            self.adam_state = [float(state["adam_m"]), float(state["adam_v"]), float(state["adam_t"])]


def gae_advantages(
    rewards: np.ndarray,
    values: np.ndarray,
    episode_starts: np.ndarray,
    last_values: np.ndarray,
    last_dones: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> tuple[np.ndarray, np.ndarray]:
    r"""GAE(:math:`\lambda`) advantages and TD(:math:`\lambda`) returns, as SB3's ``RolloutBuffer`` computes them.

    .. math:: \delta_t = r_t + \gamma V_{t+1} (1 - s_{t+1}) - V_t, \qquad
              A_t = \delta_t + \gamma \lambda (1 - s_{t+1}) A_{t+1},

    with :math:`s_{t+1}` the next step's episode start (``last_dones`` after the last
    step) and :math:`V` after the last step ``last_values``. float32 throughout, in
    SB3's order of operations, so the result is bitwise SB3's.

    Parameters
    ----------
    rewards, values, episode_starts : ndarray, shape (n_steps, n_envs)
        Per-step signal (rewards or costs), value estimates and episode-start flags.
    last_values : ndarray, shape (n_envs,)
        Value of the observation after the last step.
    last_dones : ndarray of bool, shape (n_envs,)
        Whether the last step ended its episode.
    gamma, gae_lambda : float
        Discount and GAE parameter.

    Returns
    -------
    advantages, returns : ndarray of float32, shape (n_steps, n_envs)
    """
    rewards = np.asarray(rewards, dtype=np.float32)
    values = np.asarray(values, dtype=np.float32)
    starts = np.asarray(episode_starts, dtype=np.float32)
    last_values = np.asarray(last_values, dtype=np.float32).reshape(-1)
    advantages = np.zeros_like(rewards)
    running: Any = 0
    n = rewards.shape[0]
    for step in reversed(range(n)):
        if step == n - 1:
            next_non_terminal = 1.0 - np.asarray(last_dones).astype(np.float32)
            next_values = last_values
        else:
            next_non_terminal = 1.0 - starts[step + 1]
            next_values = values[step + 1]
        delta = rewards[step] + gamma * next_values * next_non_terminal - values[step]
        running = delta + gamma * gae_lambda * next_non_terminal * running
        advantages[step] = running
    return advantages, advantages + values


def combine_advantages(
    reward_advantages: np.ndarray,
    cost_advantages: np.ndarray,
    multiplier: float,
    normalize: bool = True,
) -> np.ndarray:
    r"""OmniSafe's PPO-Lag surrogate advantage :math:`(A_r - \lambda A_c) / (1 + \lambda)`.

    Parameters
    ----------
    reward_advantages, cost_advantages : ndarray
        :math:`A_r` and :math:`A_c`, same shape.
    multiplier : float
        :math:`\lambda \ge 0`.
    normalize : bool
        Standardize :math:`A_r` (mean 0, std 1, ``+1e-8`` as SB3) and centre :math:`A_c`
        over the whole array first.

    Returns
    -------
    ndarray of float32
    """
    adv_r = np.asarray(reward_advantages, dtype=np.float32)
    adv_c = np.asarray(cost_advantages, dtype=np.float32)
    if adv_r.shape != adv_c.shape:
        raise ValueError(
            f"combine_advantages: reward_advantages shape {adv_r.shape} != cost_advantages shape {adv_c.shape}"
        )
    if normalize:
        adv_r = (adv_r - adv_r.mean()) / (adv_r.std() + 1e-8)
        adv_c = adv_c - adv_c.mean()
    lam = np.float32(multiplier)
    return ((adv_r - lam * adv_c) / (1 + lam)).astype(np.float32)


class CostCritic(th.nn.Module):
    """The cost value network :math:`V_c`: an MLP on the flattened observation.

    Parameters
    ----------
    obs_dim : int
        Flattened observation size.
    hidden : sequence of int
        Hidden layer widths (PPO's value-branch ``net_arch``).
    activation : type of torch.nn.Module
        Activation between layers (the policy's ``activation_fn``).
    """

    def __init__(self, obs_dim: int, hidden: Sequence[int], activation: type[th.nn.Module]) -> None:
        super().__init__()
        layers: list[th.nn.Module] = []
        width = obs_dim
        for h in hidden:
            layers += [th.nn.Linear(width, int(h)), activation()]
            width = int(h)
        layers.append(th.nn.Linear(width, 1))
        self.net = th.nn.Sequential(*layers)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """Cost values, shape ``(batch,)``."""
        return self.net(obs.float().flatten(1)).squeeze(-1)


class PPOLagrangian(PPO):
    """Stable-baselines3 PPO with a cost constraint (module docstring).

    Parameters
    ----------
    policy, env
        As for :class:`stable_baselines3.PPO` (a ``Box`` observation space).
    cost_budget : float
        The budget ``d`` on the mean episode cost (default 0).
    lagrangian_lr : float
        The multiplier's step size (default 0.035).
    lagrangian_init : float
        The multiplier's initial value (default 0).
    lagrangian_upper : float, optional
        Upper clamp of the multiplier (none by default).
    lagrangian_optimizer : {"sgd", "adam"}
        The multiplier's step rule (:meth:`LagrangeMultiplier.update`; default ``"sgd"``).
    cost_key : str
        The info key holding the step cost (default ``"cost"``).
    cost_vf_learning_rate : float, optional
        Learning rate of the cost critic (default: PPO's initial learning rate).
    cost_gae_lambda : float, optional
        GAE parameter of the cost advantage, in [0, 1] (OmniSafe's ``lam_c``; default:
        PPO's ``gae_lambda``). 1 makes :math:`A_c` the discounted cost-to-go minus
        :math:`V_c(s)`, a state-only baseline, so errors of :math:`V_c` add variance but
        no bias to the policy gradient (module docstring).
    **kwargs
        Everything else :class:`stable_baselines3.PPO` takes.

    Attributes
    ----------
    multiplier : LagrangeMultiplier
        The learned multiplier (``multiplier.value``).
    multiplier_history : list of dict
        One entry per update: ``num_timesteps``, ``episode_cost`` (the :math:`\\bar J_c`
        used, NaN if no episode ended) and ``multiplier`` (after the update); with Adam also
        its moments and step count (``adam_m``, ``adam_v``, ``adam_t``), so a weights-only
        load (:mod:`fts_gym.training.safe_load`) resumes the multiplier exactly.

    Notes
    -----
    Logs ``train/lagrange_multiplier``, ``train/ep_cost_rollout`` (:math:`\\bar J_c`),
    ``train/cost_value_loss`` and ``rollout/ep_cost_mean`` (last 100 episodes).
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        *,
        cost_budget: float = 0.0,
        lagrangian_lr: float = DEFAULT_LAGRANGIAN_LR,
        lagrangian_init: float = 0.0,
        lagrangian_upper: float | None = None,
        lagrangian_optimizer: str = "sgd",
        cost_key: str = "cost",
        cost_vf_learning_rate: float | None = None,
        cost_gae_lambda: float | None = None,
        **kwargs: Any,
    ) -> None:
        if not isinstance(cost_key, str):
            raise TypeError(f"PPOLagrangian: cost_key must be a str, got {cost_key!r}")
        self.multiplier = LagrangeMultiplier(
            cost_budget, lagrangian_lr, lagrangian_init, lagrangian_upper, lagrangian_optimizer
        )
        self.cost_key = cost_key
        self.cost_vf_learning_rate = nonnegative_setting(
            "PPOLagrangian: cost_vf_learning_rate", cost_vf_learning_rate, allow_none=True
        )
        self.cost_gae_lambda = nonnegative_setting(
            "PPOLagrangian: cost_gae_lambda", cost_gae_lambda, allow_none=True
        )
        if self.cost_gae_lambda is not None and self.cost_gae_lambda > 1.0:
            raise ValueError(f"PPOLagrangian: cost_gae_lambda must be in [0, 1], got {cost_gae_lambda!r}")
        self.multiplier_history: list[dict[str, float]] = []
        super().__init__(policy, env, **kwargs)

    # ------------------------------------------------------------------ setup and saving
    def _setup_model(self) -> None:
        super()._setup_model()
        if not isinstance(self.observation_space, spaces.Box):
            raise TypeError(f"PPOLagrangian needs a Box observation space, got {self.observation_space!r}")
        arch = self.policy.net_arch
        hidden = arch.get("vf", []) if isinstance(arch, dict) else list(arch)
        self.cost_critic = CostCritic(
            int(np.prod(self.observation_space.shape)), hidden, self.policy.activation_fn
        ).to(self.device)
        lr = self.cost_vf_learning_rate if self.cost_vf_learning_rate is not None else self.lr_schedule(1.0)
        self.cost_critic_optimizer = th.optim.Adam(self.cost_critic.parameters(), lr=lr, eps=1e-5)
        self._step_costs = np.zeros((self.n_steps, self.n_envs), dtype=np.float32)
        self._episode_cost_sums = np.zeros(self.n_envs)
        self._rollout_episode_costs: list[float] = []
        self.ep_cost_buffer: deque[float] = deque(maxlen=self._stats_window_size)

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "cost_critic", "cost_critic_optimizer"], variables

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "_step_costs",
            "_episode_cost_sums",
            "_rollout_episode_costs",
            "ep_cost_buffer",
        ]

    # ------------------------------------------------------------------ rollout: record the costs
    def _cost_values(self, obs: Any) -> np.ndarray:
        with th.no_grad():
            return self.cost_critic(obs_as_tensor(np.asarray(obs), self.device)).cpu().numpy()

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        # SB3 calls this once per rollout step, after env.step and before rollout_buffer.add:
        # the buffer's position is this step's row.
        super()._update_info_buffer(infos, dones)
        if dones is None:  # (not a rollout step)
            return
        try:
            costs = np.array([float(info[self.cost_key]) for info in infos])
        except KeyError:
            raise KeyError(
                f"PPOLagrangian: the env's step info has no {self.cost_key!r} key (keys: {sorted(infos[0])}); "
                "train on an env that reports its cost, e.g. make_vec_env of single fts_gym envs "
                "(fts_gym.sb3.VecEnvAdapter passes only is_success)"
            ) from None
        self._episode_cost_sums += costs
        step_costs = costs.astype(np.float32)
        for idx in np.flatnonzero(dones):
            self._rollout_episode_costs.append(float(self._episode_cost_sums[idx]))
            self.ep_cost_buffer.append(float(self._episode_cost_sums[idx]))
            self._episode_cost_sums[idx] = 0.0
            info = infos[idx]
            if info.get("terminal_observation") is not None and info.get("TimeLimit.truncated", False):
                # The bootstrap SB3 applies to the reward of a truncated episode, on the cost.
                terminal = self._cost_values(np.asarray(info["terminal_observation"])[None])[0]
                step_costs[idx] += self.gamma * terminal
        self._step_costs[self.rollout_buffer.pos] = step_costs

    # ------------------------------------------------------------------ update
    def _prepare_cost_update(self) -> tuple[np.ndarray, np.ndarray]:
        """After a rollout: cost GAE, the multiplier step, the combined advantage in the buffer.

        Returns the flattened observations and cost returns for the critic's regression.
        """
        buffer = self.rollout_buffer
        obs = buffer.observations
        flat_obs = obs.reshape((-1, *obs.shape[2:]))
        cost_values = self._cost_values(flat_obs).reshape(self.n_steps, self.n_envs)
        assert self._last_obs is not None and self._last_episode_starts is not None
        cost_adv, cost_returns = gae_advantages(
            self._step_costs,
            cost_values,
            buffer.episode_starts,
            self._cost_values(self._last_obs),
            self._last_episode_starts,
            self.gamma,
            self.gae_lambda if self.cost_gae_lambda is None else self.cost_gae_lambda,
        )
        episode_cost = (
            float(np.mean(self._rollout_episode_costs)) if self._rollout_episode_costs else float("nan")
        )
        if self._rollout_episode_costs:
            self.multiplier.update(episode_cost)
        self._rollout_episode_costs = []
        self.multiplier_history.append(
            {
                "num_timesteps": float(self.num_timesteps),
                "episode_cost": episode_cost,
                **self.multiplier.state(),
            }
        )
        buffer.advantages = combine_advantages(
            buffer.advantages,
            cost_adv,
            self.multiplier.value,
            normalize=self.normalize_advantage,
        )
        self.logger.record("train/lagrange_multiplier", self.multiplier.value)
        self.logger.record("train/ep_cost_rollout", episode_cost)
        if self.ep_cost_buffer:
            self.logger.record("rollout/ep_cost_mean", float(np.mean(self.ep_cost_buffer)))
        return flat_obs, cost_returns.reshape(-1)

    def _train_cost_critic(self, obs: np.ndarray, returns: np.ndarray) -> float:
        """Minibatch regression of the cost critic on its returns; the last minibatch's loss."""
        self.cost_critic.train()
        targets = th.as_tensor(returns, device=self.device)
        inputs = th.as_tensor(obs, device=self.device)
        batch = self.batch_size or len(returns)
        loss = th.zeros(())
        for _ in range(self.n_epochs):
            order = np.random.permutation(len(returns))
            for start in range(0, len(returns), batch):
                idx = th.as_tensor(order[start : start + batch], device=self.device)
                loss = th.nn.functional.mse_loss(self.cost_critic(inputs[idx]), targets[idx])
                self.cost_critic_optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.cost_critic.parameters(), self.max_grad_norm)
                self.cost_critic_optimizer.step()
        return float(loss.item())

    def train(self) -> None:
        """Multiplier step and combined advantage, SB3's PPO update on it, then the cost critic's update."""
        obs, cost_returns = self._prepare_cost_update()
        normalize = self.normalize_advantage
        self.normalize_advantage = False  # already standardized over the rollout (module docstring)
        try:
            super().train()
        finally:
            self.normalize_advantage = normalize
        self.logger.record("train/cost_value_loss", self._train_cost_critic(obs, cost_returns))
