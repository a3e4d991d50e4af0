r"""PPO warm-started from a behaviour-cloned expert (:mod:`fts_gym.training.bc`).

:func:`warm_start_ppo` builds the env's PPO (the ``ppo`` entry of the task's hyperparameter file, ``make_vec_env``
of single envs seeded ``seed``, as ``fts-gym train`` builds them) as a :class:`PPOFromBC` whose

* **actor** is the BC policy's (``policy_net``, ``action_net`` copied);
* **initial** ``log_std`` is ``log(0.1)`` by default (exploration noise of 0.1 in
  normalized action units, against ``log_std_init`` -1 to -1.5, i.e. 0.37 to 0.22, from
  scratch), small so that the first rollouts stay near the teacher;
* **critic** is pre-fitted by regression (Adam, minibatches) on the expert's discounted
  returns over the dataset, :math:`G_t = \sum_{k \ge t} \gamma^{k-t} \tilde r_k` with PPO's
  ``gamma``, the rewards :math:`\tilde r` normalized as ``VecNormalize`` would with the
  dataset's statistics (raw where the entry does not normalize rewards), and, like SB3 at a
  time limit, the last reward of a truncated episode bootstrapped with
  :math:`\gamma V(s_T)` of the critic itself (``value_rounds`` rounds of fit and
  re-bootstrap; the first with :math:`V(s_T) = 0`);
* **observation normalization** (where the entry normalizes) starts from the dataset's
  statistics, with their count, and keeps updating during training as in ``fts-gym train``.

The decaying BC regularizer
---------------------------
PPO's loss on every minibatch becomes

.. math:: L = L^{\mathrm{PPO}} + \lambda_k \, L^{\mathrm{BC}}, \qquad \lambda_k = \lambda_0 \, d^{\,k},

with :math:`L^{\mathrm{BC}}` the BC loss (mean clip-aware negative log-likelihood of the
expert's labels, :func:`fts_gym.training.bc.policy_log_likelihood`) on a minibatch of
``bc_batch_size`` dataset samples drawn afresh for each PPO minibatch, and :math:`k` the
number of PPO updates (rollouts) done so far: :math:`\lambda_0` = ``bc_coef`` (default 10),
:math:`d` = ``bc_decay`` (default 0.97 per rollout: 7.4 after 10 rollouts, 2.2 after 50),
switched off once below ``bc_coef_min`` (1e-3). The defaults, here and in ``fts-gym train
--init``, are one set: :class:`fts_gym.training.teacher_init.WarmStartSettings` (measured in
``train/README.md``). This is DAPG's decaying demonstration term
(Rajeswaran et al. 2018, without its advantage weighting).

How it enters SB3's ``PPO.train`` without copying it: for the duration of each
``train()`` call, ``policy.optimizer.zero_grad`` is wrapped so that after zeroing it
back-propagates :math:`\lambda_k L^{\mathrm{BC}}`; SB3 then back-propagates its own loss into
the same gradients, clips the *sum* to ``max_grad_norm`` and steps, which is exactly one
optimizer step on :math:`L` above. ``zero_grad`` is called once per minibatch, only there.
``bc_coef_history`` records :math:`\lambda_k` per update (logged as ``train/bc_coef``, with
``train/bc_loss``).

Import cost: this module imports torch and stable-baselines3 (``import fts_gym.training``
does not import it).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO

from fts_gym.datasets.collection import Transitions, discounted_returns, load_transitions
from fts_gym.training.bc import BCResult, behaviour_cloning, policy_log_likelihood
from fts_gym.training.hyperparams import interpret, raw_hyperparams
from fts_gym.training.teacher_init import TeacherInit, WarmStartSettings
from fts_gym.training.vecnorm import VecNormalizeStats

#: The warm start's defaults (one set, shared with ``fts-gym train --init``).
DEFAULTS = WarmStartSettings()
#: Default initial exploration noise of the warm-started policy (normalized action units).
DEFAULT_INITIAL_STD = DEFAULTS.initial_std


class PPOFromBC(PPO):
    """SB3 PPO with the decaying BC regularizer of the module docstring.

    Parameters
    ----------
    policy, env
        As for :class:`stable_baselines3.PPO`.
    bc_coef : float
        :math:`\\lambda_0` (>= 0).
    bc_decay : float
        :math:`d` in ``[0, 1]``, per PPO update.
    bc_coef_min : float
        The term is dropped once :math:`\\lambda_k` falls below this.
    bc_batch_size : int
        Dataset samples per PPO minibatch.
    **kwargs
        Everything else :class:`stable_baselines3.PPO` takes.

    Attributes
    ----------
    bc_coef_history : list of float
        :math:`\\lambda_k` used by each ``train()`` call (0 once dropped).
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        *,
        bc_coef: float = DEFAULTS.bc_coef,
        bc_decay: float = DEFAULTS.bc_decay,
        bc_coef_min: float = DEFAULTS.bc_coef_min,
        bc_batch_size: int = 256,
        **kwargs: Any,
    ) -> None:
        for name, value, upper in (("bc_coef", bc_coef, math.inf), ("bc_decay", bc_decay, 1.0)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 <= value <= upper):
                raise ValueError(f"PPOFromBC: {name} must be a number in [0, {upper}], got {value!r}")
        if isinstance(bc_batch_size, bool) or not isinstance(bc_batch_size, int) or bc_batch_size < 1:
            raise ValueError(f"PPOFromBC: bc_batch_size must be an integer >= 1, got {bc_batch_size!r}")
        self.bc_coef = float(bc_coef)
        self.bc_decay = float(bc_decay)
        self.bc_coef_min = float(bc_coef_min)
        self.bc_batch_size = bc_batch_size
        self.bc_coef_history: list[float] = []
        self.bc_observations: np.ndarray | None = None
        self.bc_labels: np.ndarray | None = None
        #: Mean squared error of the critic's pre-fit, last epoch (set by :func:`warm_start_ppo`).
        self.value_prefit_loss = math.nan
        #: Seconds the critic's pre-fit took (set by :func:`initialize_from_teacher`; saved with the model).
        self.value_prefit_time = math.nan
        super().__init__(policy, env, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "bc_observations", "bc_labels", "bc_result"]

    def set_teacher_data(self, observations: np.ndarray, labels: np.ndarray) -> None:
        """Raw dataset observations ``(N, n)`` and the expert's labels ``(N, m)`` for the regularizer."""
        if len(observations) != len(labels) or len(observations) == 0:
            raise ValueError(
                f"PPOFromBC: need as many labels as observations (> 0), got {len(observations)} and {len(labels)}"
            )
        self.bc_observations = np.asarray(observations, dtype=np.float64)
        self.bc_labels = np.asarray(labels, dtype=np.float64)

    def current_bc_coef(self) -> float:
        """:math:`\\lambda_k` for the next update (0 below ``bc_coef_min`` or without teacher data)."""
        coef = self.bc_coef * self.bc_decay ** len(self.bc_coef_history)
        return coef if coef >= self.bc_coef_min and self.bc_observations is not None else 0.0

    def train(self) -> None:
        """SB3's PPO update with :math:`\\lambda_k L^{BC}` added to every minibatch's loss (module docstring)."""
        coef = self.current_bc_coef()
        self.bc_coef_history.append(coef)
        self.logger.record("train/bc_coef", coef)
        if coef == 0.0:
            super().train()
            return
        assert self.bc_observations is not None and self.bc_labels is not None
        vecnorm = self.get_vec_normalize_env()
        obs = vecnorm.normalize_obs(self.bc_observations) if vecnorm is not None else self.bc_observations
        x = th.as_tensor(obs, dtype=th.float32, device=self.device)
        y = th.as_tensor(self.bc_labels, dtype=th.float32, device=self.device)
        optimizer = self.policy.optimizer
        zero_grad = optimizer.zero_grad
        losses: list[float] = []

        def zero_grad_plus_bc(*args: Any, **kwargs: Any) -> None:
            zero_grad(*args, **kwargs)
            idx = th.randint(len(x), (self.bc_batch_size,), device=self.device)
            loss = -policy_log_likelihood(self.policy, x[idx], y[idx]).mean()
            (coef * loss).backward()
            losses.append(float(loss.item()))

        optimizer.zero_grad = zero_grad_plus_bc  # type: ignore[method-assign]
        try:
            super().train()
        finally:
            del optimizer.zero_grad  # back to the class's method
        if losses:
            self.logger.record("train/bc_loss", float(np.mean(losses)))


def _fit_critic(
    model: PPO, obs: np.ndarray, targets: np.ndarray, epochs: int, batch_size: int, lr: float, seed: int
) -> float:
    """Minibatch MSE regression of the critic (``value_net`` on ``mlp_extractor.value_net``); the final mean loss."""
    policy = model.policy
    params = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]
    if not policy.share_features_extractor:
        params.extend(policy.vf_features_extractor.parameters())
    optimizer = th.optim.Adam(params, lr=lr)
    x = th.as_tensor(obs, dtype=th.float32)
    y = th.as_tensor(targets, dtype=th.float32)
    rng = np.random.default_rng(seed)
    mean_loss = math.nan
    for _ in range(epochs):
        order = th.as_tensor(rng.permutation(len(x)))
        total = 0.0
        for start in range(0, len(x), batch_size):
            idx = order[start : start + batch_size]
            loss = th.nn.functional.mse_loss(policy.predict_values(x[idx]).flatten(), y[idx])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += float(loss.item()) * len(idx)
        mean_loss = total / len(x)
    return mean_loss


def value_targets(
    model: PPO,
    data: Transitions,
    normalization: VecNormalizeStats | None,
    gamma: float,
    normalize: Callable[[np.ndarray], Any],
) -> np.ndarray:
    """Discounted returns of the (normalized) rewards with SB3's bootstrap at truncation (module docstring)."""
    raw = data.rewards if normalization is None else normalization.normalize_reward(data.rewards)
    rewards = np.array(raw, dtype=np.float64)  # a copy: the bootstrap is added in place
    truncated = ~data.terminated
    if truncated.any():
        last = th.as_tensor(normalize(data.last_observations[truncated]), dtype=th.float32)
        with th.no_grad():
            bootstrap = model.policy.predict_values(last).flatten().numpy().astype(np.float64)
        rewards[data.episode_ends[truncated] - 1] += gamma * bootstrap
    return discounted_returns(rewards, data.episode_ends, gamma)


def warm_start_ppo(
    env_id: str,
    bc_result: BCResult,
    dataset: Any,
    *,
    seed: int = 0,
    initial_std: float = DEFAULT_INITIAL_STD,
    bc_coef: float = DEFAULTS.bc_coef,
    bc_decay: float = DEFAULTS.bc_decay,
    bc_coef_min: float = DEFAULTS.bc_coef_min,
    value_epochs: int = DEFAULTS.value_epochs,
    value_rounds: int = DEFAULTS.value_rounds,
    hyperparams_path: str | os.PathLike[str] | None = None,
    hyperparams: Mapping[str, Any] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
) -> PPOFromBC:
    """The env's PPO with the BC actor, a pre-fitted critic, a small ``log_std`` and the BC regularizer.

    Parameters
    ----------
    env_id : str
        The env (``bc_result.env_id`` must match).
    bc_result : BCResult
        From :func:`fts_gym.training.bc.behaviour_cloning` (or :meth:`BCResult.load`).
    dataset : minari.MinariDataset, str or Transitions
        The expert dataset: critic targets and the regularizer's samples.
    seed : int
        PPO's seed and that of the training envs (as ``fts-gym train --seed``).
    initial_std : float
        Initial exploration std; ``log_std`` is set to ``log(initial_std)``.
    bc_coef, bc_decay, bc_coef_min : float
        The regularizer's schedule (:class:`PPOFromBC`).
    value_epochs, value_rounds : int
        Critic pre-fit: epochs per round, rounds of re-bootstrapping truncated episodes.
    hyperparams_path, hyperparams : optional
        The rl-zoo3 file and single-key overrides, as for :func:`fts_gym.training.train.train`.
    env_kwargs : mapping, optional
        Constructor arguments of the training envs.

    Returns
    -------
    PPOFromBC
        Ready for ``model.learn(...)``.

    Raises
    ------
    ValueError
        Mismatched env ids, a non-positive ``initial_std``, bad counts.
    """
    from stable_baselines3.common.env_util import make_vec_env

    if bc_result.env_id != env_id:
        raise ValueError(f"bc_result was cloned on {bc_result.env_id!r}, not env_id={env_id!r}")
    if isinstance(initial_std, bool) or not isinstance(initial_std, (int, float)) or not initial_std > 0:
        raise ValueError(f"initial_std must be a number > 0, got {initial_std!r}")
    for name, value in (("value_epochs", value_epochs), ("value_rounds", value_rounds)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    data = dataset if isinstance(dataset, Transitions) else load_transitions(dataset)
    th.set_num_threads(1)
    raw = raw_hyperparams(env_id, hyperparams_path)
    raw.update(hyperparams or {})
    hp = interpret(raw, where=f"hyperparameters of {env_id}")
    venv: Any = make_vec_env(env_id, n_envs=hp.n_envs, seed=seed, env_kwargs=dict(env_kwargs or {}) or None)
    norm = bc_result.normalization
    if norm is not None:
        venv = norm.wrap(venv, training=True)
    model = PPOFromBC(
        env=venv,
        seed=seed,
        device="cpu",
        verbose=0,
        bc_coef=bc_coef,
        bc_decay=bc_decay,
        bc_coef_min=bc_coef_min,
        **hp.algo_kwargs,
    )
    return initialize_from_teacher(model, bc_result, data, seed, initial_std, value_epochs, value_rounds)


def initialize_from_teacher(
    model: PPOFromBC,
    bc_result: BCResult,
    data: Transitions,
    seed: int,
    initial_std: float = DEFAULT_INITIAL_STD,
    value_epochs: int = DEFAULTS.value_epochs,
    value_rounds: int = DEFAULTS.value_rounds,
) -> PPOFromBC:
    """Copy the BC policy into ``model``, set ``log_std``, hand it the teacher data and pre-fit its critic.

    ``model`` is a freshly built :class:`PPOFromBC` (or a subclass, e.g. the budgeted class of
    ``fts-gym train``) on envs normalized with ``bc_result.normalization`` where it has one; the
    steps are those of the module docstring. Returns ``model``.
    """
    norm = bc_result.normalization
    model.policy.load_state_dict(bc_result.model.policy.state_dict())
    with th.no_grad():
        model.policy.log_std.fill_(math.log(float(initial_std)))
    model.set_teacher_data(data.observations, data.labels)
    vecnorm = model.get_vec_normalize_env()

    def normalize(obs: np.ndarray) -> Any:
        return vecnorm.normalize_obs(obs) if vecnorm is not None else obs

    gamma = float(model.gamma)
    inputs = normalize(data.observations)
    started = time.perf_counter()
    for round_index in range(value_rounds):
        targets = value_targets(model, data, norm, gamma, normalize)
        model.value_prefit_loss = _fit_critic(
            model, inputs, targets, value_epochs, int(model.batch_size), 1e-3, seed + round_index
        )
    model.value_prefit_time = time.perf_counter() - started
    return model


def warm_model(plan: Any, model_class: Any, make_env: Any) -> Any:
    """Step 0 of a warm-started run: clone, build ``model_class`` on ``make_env(stats)``, initialize (module docstring).

    ``plan`` is the run's :class:`~fts_gym.training.train.RunPlan` (``plan.init`` set);
    ``make_env(stats)`` builds the training envs seeded ``plan.seed`` around the dataset's
    ``VecNormalize`` statistics (or none). The clone is kept as ``model.bc_result`` (not saved
    with the model).
    """
    teacher: TeacherInit = plan.init
    s = teacher.settings
    bc = behaviour_cloning(
        teacher.transitions,
        env_id=plan.env_id,
        epochs=s.bc_epochs,
        learning_rate=s.bc_learning_rate,
        seed=plan.seed,
        dagger_rounds=s.dagger_rounds,
        entry=plan.raw,
    )
    venv = make_env(bc.normalization)
    model = model_class(
        env=venv,
        seed=plan.seed,
        verbose=0,
        device="cpu",
        bc_coef=s.bc_coef,
        bc_decay=s.bc_decay,
        bc_coef_min=s.bc_coef_min,
        **plan.hp.algo_kwargs,
    )
    initialize_from_teacher(
        model, bc, teacher.transitions, plan.seed, s.initial_std, s.value_epochs, s.value_rounds
    )
    model.bc_result = bc
    return model
