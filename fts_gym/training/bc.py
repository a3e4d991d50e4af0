r"""Behaviour cloning (and DAgger) of the paper's experts into stable-baselines3 PPO policies.

:func:`behaviour_cloning` fits the policy PPO would train for the env (``MlpPolicy`` with the
env's ``policy_kwargs`` from the ``ppo`` entry of its hyperparameter file, built by constructing that PPO
model) to an expert dataset (:mod:`fts_gym.datasets.collection`) by maximum likelihood of the expert's
actions, so the weights can be handed to PPO unchanged (:mod:`fts_gym.training.warm_start`).

The likelihood is clip-aware
----------------------------
The labels are the expert's actions clipped to :math:`[-1, 1]` (the env clips every
action), while SB3's PPO samples an unclipped Gaussian :math:`a \sim N(\mu(s), \sigma^2)`
per dimension (``DiagGaussianDistribution``; ``predict`` with ``deterministic=True``
returns :math:`\mu`) and the env then clips it. The label is therefore a censored
observation of that Gaussian, and the log-likelihood per dimension is (Tobit)

.. math::

    \ell(a \mid \mu, \sigma) = \begin{cases}
        \log \Phi\big((\mu - 1)/\sigma\big) & a \ge 1 \quad (P[\mathrm{clip}(x) = 1]) \\
        \log \Phi\big((-1 - \mu)/\sigma\big) & a \le -1 \\
        \log N(a; \mu, \sigma^2) & \text{otherwise,}
    \end{cases}

summed over the action dimensions (:func:`censored_log_likelihood`). Inside the bounds it is
exactly ``policy.evaluate_actions``' log-probability; for a saturated label it asks only that
the clipped action saturate too, instead of pulling :math:`\mu` back to the bound. The fit
maximizes the mean of :math:`\ell` over the dataset (Adam, minibatches) over the actor's
parameters (``mlp_extractor.policy_net``, ``action_net``, ``log_std``); the critic is
untouched. The learning rate decays linearly from ``learning_rate`` to 0 over each fit (the
dataset's, and each DAgger refit), so the final weights do not hang on the last minibatches'
noise; its effect alone was not isolated. What made ObstacleReaching's clones precise enough
was the data (DART noise in the committed datasets, ``train/README.md``).

Observation normalization
-------------------------
Where the env's PPO entry normalizes (``normalize`` in ``ppo.yml``), the result holds the
statistics ``VecNormalize`` would have after seeing the dataset
(:meth:`fts_gym.training.vecnorm.VecNormalizeStats.from_dataset`: SB3's ``RunningMeanStd``
updated with every observation an episode's steps start from, the reset one included, the
final one not, and with the running discounted returns :math:`R_t = \gamma R_{t-1} + r_t`,
reset at episode starts, that ``VecNormalize`` tracks for reward scaling). The policy is fitted on
the normalized observations (``VecNormalizeStats.normalize_obs``, the formula of
``VecNormalize.normalize_obs``), and the result is a PPO-compatible
``(model, VecNormalize)`` pair, evaluated through
:class:`fts_gym.training.predictor.NormalizedPredictor` like a trained PPO run.

DAgger
------
With ``dagger_rounds = K``, after the fit on the dataset each round rolls out the mixture
policy (at every step the expert's action with probability :math:`\beta_i = \beta_0
\cdot \text{decay}^i`, else the learner's deterministic action), labels every visited
observation with the expert's action (``make_expert(env).predict(obs)``), adds them to the
training set and refits for ``dagger_epochs`` (default ``epochs``) more epochs from the current
weights (Ross et al. 2011). The normalization statistics stay those of the original dataset.

Saving: :meth:`BCResult.save` writes ``model.zip`` (``PPO.save``), ``vecnormalize.npz`` (the
statistics as plain arrays, the file format of a ``fts-gym train`` run; absent without
normalization), ``bc.json`` (the env id and the raw PPO entry) and ``history.json``;
:meth:`BCResult.load` reads them without unpickling anything (the model with
:func:`fts_gym.training.safe_load.load_model` on that entry, the statistics with
``allow_pickle=False``). torch and
stable-baselines3 are imported inside the functions.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fts_gym.core.io import atomic_write_bytes, atomic_write_json
from fts_gym.datasets.collection import Transitions, load_transitions, open_dataset
from fts_gym.evaluation import evaluate, make_env
from fts_gym.tasks.experts import make_expert
from fts_gym.training.hyperparams import Hyperparams, interpret, raw_hyperparams
from fts_gym.training.predictor import NormalizedPredictor
from fts_gym.training.safe_load import load_model
from fts_gym.training.vecnorm import STATS_FILE, VecNormalizeStats

#: File of a saved :class:`BCResult` naming its env.
META_FILE = "bc.json"


# ---------------------------------------------------------------------- the likelihood
def censored_log_likelihood(mean: Any, std: Any, target: Any) -> Any:
    """Per-sample log-likelihood of clipped labels under ``N(mean, std^2)`` then clipping (module docstring).

    Parameters
    ----------
    mean, std, target : torch.Tensor, shape (B, m)
        Gaussian means and standard deviations, and labels in ``[-1, 1]``.

    Returns
    -------
    torch.Tensor, shape (B,)
    """
    import torch as th
    from torch.distributions import Normal

    inner = Normal(mean, std).log_prob(target)
    upper = th.special.log_ndtr((mean - 1.0) / std)
    lower = th.special.log_ndtr((-1.0 - mean) / std)
    per_dim = th.where(target >= 1.0, upper, th.where(target <= -1.0, lower, inner))
    return per_dim.sum(dim=-1)


def policy_log_likelihood(policy: Any, obs: Any, target: Any) -> Any:
    """:func:`censored_log_likelihood` of ``target`` under an SB3 ``ActorCriticPolicy`` at (normalized) ``obs``."""
    dist = policy.get_distribution(obs).distribution
    return censored_log_likelihood(dist.mean, dist.stddev, target)


def actor_parameters(policy: Any) -> list[Any]:
    """The parameters of the actor of an SB3 ``ActorCriticPolicy`` (policy net, action net, ``log_std``)."""
    extractor = policy.mlp_extractor
    params = [*extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]
    if not policy.share_features_extractor:
        params.extend(policy.pi_features_extractor.parameters())
    return params


# ---------------------------------------------------------------------- the result
@dataclass
class BCResult:
    """A cloned policy: the SB3 PPO model, its normalization and the training history.

    Attributes
    ----------
    model : stable_baselines3.PPO
        Built with the env's hyperparameters; ``model.policy`` holds the fitted actor.
    normalization : VecNormalizeStats or None
        The dataset's ``VecNormalize`` statistics; ``None`` where the env's PPO entry does not normalize.
    env_id : str
    history : list of dict
        One entry per epoch: ``round`` (0 = the dataset, then DAgger rounds), ``epoch``,
        ``loss`` (mean negative log-likelihood per sample), ``samples``.
    wall_time : float
        Seconds the fit took (DAgger's rollouts included).
    hyperparams : dict or None
        The raw PPO entry the model was built with (saved in ``bc.json``; :meth:`load` rebuilds
        the model from it without unpickling anything). ``None``: the env's entry in
        the ``ppo`` entry of the task's hyperparameter file.
    """

    model: Any
    normalization: VecNormalizeStats | None
    env_id: str
    history: list[dict[str, float]] = field(default_factory=list)
    wall_time: float = 0.0
    hyperparams: dict[str, Any] | None = None

    def vecnormalize(self) -> Any | None:
        """A frozen ``VecNormalize`` with the dataset's statistics over one env (``None`` without normalization)."""
        if self.normalization is None:
            return None
        from stable_baselines3.common.vec_env import DummyVecEnv

        return self.normalization.wrap(DummyVecEnv([lambda: make_env(self.env_id)]), training=False)

    def predictor(self, name: str = "bc") -> Any:
        """The policy on raw observations: :class:`~fts_gym.training.predictor.NormalizedPredictor`."""

        return NormalizedPredictor(self.model, self.normalization, name)

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write ``model.zip``, ``vecnormalize.npz`` (only with normalization), ``bc.json`` and ``history.json``.

        A ``vecnormalize.npz`` left in ``directory`` by an earlier save is removed when this
        result has no normalization, so the directory never pairs the model with stale statistics.
        """

        path = Path(directory)
        path.mkdir(parents=True, exist_ok=True)
        self.model.save(str(path / "model.zip"))
        if self.normalization is not None:
            atomic_write_bytes(path / STATS_FILE, self.normalization.to_bytes())
        else:
            (path / STATS_FILE).unlink(missing_ok=True)
        meta = {"env_id": self.env_id, "wall_time": self.wall_time, "hyperparams": self.hyperparams}
        atomic_write_json(path / META_FILE, meta)
        atomic_write_json(path / "history.json", self.history)
        return path

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> BCResult:
        """Read a directory written by :meth:`save`.

        Raises
        ------
        ValueError
            The directory lacks ``model.zip`` or ``bc.json``, or its ``vecnormalize.npz`` is not
            a statistics file (:meth:`VecNormalizeStats.load`).
        """

        path = Path(directory)
        if not (path / "model.zip").is_file() or not (path / META_FILE).is_file():
            raise ValueError(f"no BC result in {str(path)!r} (expected model.zip and {META_FILE})")
        meta = json.loads((path / META_FILE).read_text())
        norm = VecNormalizeStats.load(path / STATS_FILE) if (path / STATS_FILE).is_file() else None
        history = json.loads((path / "history.json").read_text()) if (path / "history.json").is_file() else []
        env_id = str(meta["env_id"])
        raw = meta.get("hyperparams")
        raw = dict(raw) if isinstance(raw, dict) else raw_hyperparams(env_id)
        hp = interpret(raw, where=f"hyperparameters of the BC result in {str(path)!r}")
        env = make_env(env_id)
        try:  # nothing of the zip is unpickled (fts_gym.training.safe_load)
            model = load_model(path / "model.zip", "ppo", hp, env.observation_space, env.action_space)
        finally:
            env.close()
        return cls(model, norm, env_id, history, float(meta.get("wall_time", 0.0)), raw)


# ---------------------------------------------------------------------- fitting
def make_ppo(
    env_id: str, hp: Hyperparams, venv: Any, seed: int, **overrides: Any
) -> Any:  # the env's PPO, as fts-gym train builds it
    """``PPO(env=venv, seed=seed, device="cpu", **hp.algo_kwargs, **overrides)``."""
    from stable_baselines3 import PPO

    return PPO(env=venv, seed=seed, device="cpu", verbose=0, **{**hp.algo_kwargs, **overrides})


def _fit(
    result: BCResult,
    obs: np.ndarray,
    labels: np.ndarray,
    epochs: int,
    batch_size: int,
    optimizer: Any,
    rng: np.random.Generator,
    round_index: int,
    learning_rate: float,
) -> None:
    import torch as th

    policy = result.model.policy
    norm = result.normalization
    x = th.as_tensor(norm.normalize_obs(obs) if norm is not None else obs, dtype=th.float32)
    y = th.as_tensor(labels, dtype=th.float32)
    policy.set_training_mode(True)
    per_epoch = -(-len(x) // batch_size)
    total_steps, step = epochs * per_epoch, 0
    for epoch in range(epochs):
        order = th.as_tensor(rng.permutation(len(x)))
        total = 0.0
        for start in range(0, len(x), batch_size):
            idx = order[start : start + batch_size]
            loss = -policy_log_likelihood(policy, x[idx], y[idx]).mean()
            for group in optimizer.param_groups:  # linear decay to 0 over the fit (module docstring)
                group["lr"] = learning_rate * (1.0 - step / total_steps)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            step += 1
            total += float(loss.item()) * len(idx)
        result.history.append(
            {"round": round_index, "epoch": epoch, "loss": total / len(x), "samples": float(len(x))}
        )
    policy.set_training_mode(False)


def _dagger_rollouts(
    result: BCResult, n_episodes: int, beta: float, seed: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Roll out the beta-mixture of expert and learner; return the visited observations and the expert's labels."""

    env = make_env(result.env_id)
    expert = make_expert(env)
    learner = result.predictor()
    observations, labels = [], []
    try:
        for i in range(n_episodes):
            obs, _ = env.reset(seed=seed + i)
            done = False
            while not done:
                label = np.asarray(expert.predict(obs)[0], dtype=np.float64).reshape(env.action_space.shape)
                observations.append(np.asarray(obs, dtype=np.float64))
                labels.append(label)
                action = label if rng.random() < beta else learner.predict(obs)[0]
                obs, _, terminated, truncated, _ = env.step(np.asarray(action, dtype=np.float32))
                done = bool(terminated or truncated)
    finally:
        env.close()
    return np.asarray(observations), np.asarray(labels)


def _check_count(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def behaviour_cloning(
    dataset: Any,
    *,
    env_id: str | None = None,
    epochs: int = 100,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    seed: int = 0,
    dagger_rounds: int = 0,
    dagger_episodes: int = 10,
    dagger_epochs: int | None = None,
    dagger_beta: float = 0.5,
    dagger_decay: float = 0.5,
    hyperparams_path: str | os.PathLike[str] | None = None,
    entry: dict[str, Any] | None = None,
) -> BCResult:
    """Fit the env's PPO ``MlpPolicy`` to an expert dataset by clip-aware maximum likelihood (module docstring).

    Parameters
    ----------
    dataset : minari.MinariDataset, str, path-like or Transitions
        A dataset of :func:`fts_gym.datasets.collection.collect_expert_dataset` (or its id or directory,
        :func:`fts_gym.datasets.collection.open_dataset`), or its
        :class:`~fts_gym.datasets.collection.Transitions` (then ``env_id`` is required).
    env_id : str, optional
        Default: the dataset's ``env_id`` metadata.
    epochs, batch_size, learning_rate : int, int, float
        Adam over the actor's parameters, ``epochs`` passes per fit.
    seed : int
        Seeds the PPO model's initialization, the minibatch order and the DAgger rollouts
        (episode ``i`` of round ``k`` reset with ``10_000 * (k + 1) + seed + i``).
    dagger_rounds : int
        DAgger rounds after the fit (0 = plain behaviour cloning).
    dagger_episodes : int
        Episodes rolled out per round.
    dagger_epochs : int, optional
        Epochs of each round's refit (from the current weights); default ``epochs``.
    dagger_beta, dagger_decay : float
        Round ``i`` (from 0) takes the expert's action with probability ``beta * decay**i``.
    hyperparams_path : path-like, optional
        The task's hyperparameter file with its PPO entry (default: the task record's).
    entry : dict, optional
        The env's raw PPO entry itself (as a run's ``config.json`` records it), instead of reading
        ``hyperparams_path``.

    Returns
    -------
    BCResult

    Raises
    ------
    ValueError
        Bad counts or rates, a dataset without ``env_id`` and none given.
    """
    import torch as th
    from stable_baselines3.common.vec_env import DummyVecEnv

    epochs = _check_count("epochs", epochs, 1)
    batch_size = _check_count("batch_size", batch_size, 1)
    dagger_rounds = _check_count("dagger_rounds", dagger_rounds, 0)
    dagger_episodes = _check_count("dagger_episodes", dagger_episodes, 1)
    refit = epochs if dagger_epochs is None else _check_count("dagger_epochs", dagger_epochs, 1)
    for name, value, upper in (
        ("learning_rate", learning_rate, math.inf),
        ("dagger_beta", dagger_beta, 1.0),
        ("dagger_decay", dagger_decay, 1.0),
    ):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 <= value <= upper):
            raise ValueError(f"{name} must be a number in [0, {upper}], got {value!r}")
    if not isinstance(dataset, Transitions):
        if isinstance(dataset, (str, os.PathLike)):
            dataset = open_dataset(dataset)
        env_id = env_id or dataset.storage.metadata.get("env_id")
        dataset = load_transitions(dataset)
    if env_id is None:
        raise ValueError("env_id is required: the dataset's metadata has no env_id")
    started = time.perf_counter()
    th.set_num_threads(1)
    raw = dict(entry) if entry is not None else raw_hyperparams(env_id, hyperparams_path)
    hp = interpret(raw, where=f"hyperparameters of {env_id}")
    norm = None
    if hp.normalize is not None:
        gamma = float(hp.algo_kwargs.get("gamma", 0.99))
        norm = VecNormalizeStats.from_dataset(
            dataset.observations, dataset.rewards, dataset.episode_ends, hp.normalize, gamma
        )
    model = make_ppo(env_id, hp, DummyVecEnv([lambda: make_env(env_id)]), seed)
    result = BCResult(model, norm, env_id, hyperparams=raw)
    optimizer = th.optim.Adam(actor_parameters(model.policy), lr=learning_rate)
    rng = np.random.default_rng(seed)
    obs, labels = dataset.observations, dataset.labels
    _fit(result, obs, labels, epochs, batch_size, optimizer, rng, 0, learning_rate)
    for k in range(dagger_rounds):
        beta = dagger_beta * dagger_decay**k
        new_obs, new_labels = _dagger_rollouts(result, dagger_episodes, beta, 10_000 * (k + 1) + seed, rng)
        obs, labels = np.concatenate([obs, new_obs]), np.concatenate([labels, new_labels])
        _fit(result, obs, labels, refit, batch_size, optimizer, rng, k + 1, learning_rate)
    result.wall_time = time.perf_counter() - started
    return result


def evaluate_bc(result: BCResult, n_episodes: int = 100, seed: int = 1_000_000) -> list[Any]:
    """Deterministic episodes of the cloned policy with :func:`fts_gym.evaluation.evaluate` (default seeds: compare's)."""

    return evaluate(result.predictor(), result.env_id, n_episodes, seed=seed)
