"""The learners ``fts-gym train`` and ``fts-gym compare`` know, in one place.

An :class:`Algorithm` names its stable-baselines3 class, its hyperparameter
entry (the ``<name>`` entry of the task's hyperparameter file, rl-zoo3's keys) and how many env steps
one of its rollouts (the unit training stops on) takes. :data:`ALGORITHMS` is
the registry; :func:`algorithm` looks a name up with a clear error.

A *learner* is an algorithm, optionally trained and evaluated behind the
safety filter (:class:`fts_gym.wrappers.SafetyFilter`): ``"ppo"``, ``"sac"``,
``"ppo_lagrangian"``, ``"ppo+filter"``, ... (:func:`parse_learner`). The
filter exists only for envs with the paper's obstacle (ObstacleReaching):
:func:`check_filter_env` refuses the others.

The classes are imported inside the functions (torch and stable-baselines3 are
the ``train`` extra).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

from fts_gym.envs.registry import get_task, task_of
from fts_gym.evaluation.environments import make_env

#: Suffix of a learner trained and evaluated behind the safety filter.
FILTER_SUFFIX = "+filter"


@dataclass(frozen=True)
class Algorithm:
    """One trainable algorithm.

    Attributes
    ----------
    name : str
        Registry key, ``--algo`` value and ``kind`` of its compare rows.
    on_policy : bool
        PPO-like (rollouts of ``n_steps`` per env) rather than SAC-like
        (``train_freq`` steps per env between updates, a replay buffer).
    module, class_name : str
        Where the stable-baselines3 (or fts_gym) class lives.
    checkpoint_selection : {"validation", "safe"}
        The checkpoint ``fts-gym compare`` and ``fts-gym export`` evaluate by default
        (:func:`fts_gym.training.checkpoint_eval.select_checkpoint`): the best validation
        success, or (``"safe"``, the cost-aware learners) the best validation success among
        the checkpoints without a violating validation episode.
    validation_episodes : int
        Validation episodes per checkpoint of its evaluation curve
        (:func:`fts_gym.training.checkpoint_eval.checkpoint_success_curve`; 20, the curve's
        ``CURVE_EPISODES``, except for the cost-aware learners).
    """

    name: str
    on_policy: bool
    module: str
    class_name: str
    checkpoint_selection: str = "validation"
    validation_episodes: int = 20

    def model_class(self) -> Any:
        """The class that loads a saved model (``PPO``, ``SAC``, ``PPOLagrangian``)."""
        import importlib

        return getattr(importlib.import_module(self.module), self.class_name)

    def training_class(self) -> Any:
        """:meth:`model_class` whose schedules run over the whole budget while ``learn`` runs one segment."""
        return budget_class(self.module, self.class_name)

    def rollout_size(self, raw: dict[str, Any], n_envs: int) -> int:
        """Env steps (summed over the envs) of one rollout, the unit training stops on.

        PPO: ``n_steps * n_envs`` (``n_steps`` 2048 by default). SAC: ``train_freq * n_envs``
        (``train_freq`` 1 by default; a number of steps, or ``[k, "step"]``).
        """
        if self.on_policy:
            return int(raw.get("n_steps", 2048)) * n_envs
        freq = raw.get("train_freq", 1)
        if isinstance(freq, (list, tuple)):
            if len(freq) != 2 or freq[1] != "step":
                raise ValueError(f"train_freq must be a number of steps or [k, 'step'], got {freq!r}")
            freq = freq[0]
        if isinstance(freq, bool) or not isinstance(freq, int) or freq < 1:
            raise ValueError(f"train_freq must be an integer >= 1, got {freq!r}")
        return freq * n_envs


ALGORITHMS: dict[str, Algorithm] = {
    "ppo": Algorithm("ppo", True, "stable_baselines3", "PPO"),
    "sac": Algorithm("sac", False, "stable_baselines3", "SAC"),
    "ppo_lagrangian": Algorithm("ppo_lagrangian", True, "fts_gym.training.lagrangian", "PPOLagrangian"),
    "ppo_pid_lagrangian": Algorithm(
        "ppo_pid_lagrangian", True, "fts_gym.training.pid_lagrangian", "PPOPIDLagrangian", "safe", 100
    ),
}
#: The algorithm names, in registry order.
ALGOS = tuple(ALGORITHMS)


def algorithm(name: Any) -> Algorithm:
    """The registry entry of ``name``; ``ValueError`` naming the choices otherwise."""
    if not isinstance(name, str) or name not in ALGORITHMS:
        raise ValueError(f"unknown algo {name!r}; choose one of: {', '.join(ALGOS)}")
    return ALGORITHMS[name]


@functools.cache
def budget_class(module: str, class_name: str) -> Any:
    import importlib

    base = getattr(importlib.import_module(module), class_name)

    class Budgeted(base):  # type: ignore[misc, valid-type]
        budget: int | None = None

        def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
            super()._update_current_progress_remaining(num_timesteps, self.budget or total_timesteps)

        def _excluded_save_params(self) -> list[str]:
            return [*super()._excluded_save_params(), "budget"]

    Budgeted.__name__ = Budgeted.__qualname__ = f"Budget{class_name}"
    return Budgeted


@dataclass(frozen=True)
class Learner:
    """An algorithm, with or without the safety filter around its envs (training and evaluation)."""

    algo: str
    safety_filter: bool = False

    @property
    def name(self) -> str:
        """``algo`` or ``algo+filter``: the ``kind`` of its compare rows."""
        return self.algo + (FILTER_SUFFIX if self.safety_filter else "")


def parse_learner(text: Any) -> Learner:
    """``"sac"`` -> ``Learner("sac")``, ``"ppo+filter"`` -> ``Learner("ppo", True)``; ``ValueError`` otherwise."""
    if not isinstance(text, str):
        raise ValueError(f"learner must be a string such as 'ppo' or 'ppo+filter', got {text!r}")
    base, filtered = (text[: -len(FILTER_SUFFIX)], True) if text.endswith(FILTER_SUFFIX) else (text, False)
    if base not in ALGORITHMS:
        raise ValueError(
            f"unknown learner {text!r}; choose one of: {', '.join(ALGOS)}, each optionally with {FILTER_SUFFIX!r}"
        )
    return Learner(base, filtered)


def supports_filter(env_id: str, env_kwargs: dict[str, Any] | None = None) -> bool:
    """Whether ``env_id``'s task record has a safety filter (the paper's obstacle)."""
    get_task(env_id)  # an unknown id is refused by name
    env = make_env(env_id, env_kwargs)
    try:
        return task_of(env.unwrapped).safety_filter is not None
    finally:
        env.close()


def check_filter_env(env_id: str, env_kwargs: dict[str, Any] | None = None) -> None:
    """``ValueError`` unless the safety filter applies to ``env_id``."""
    if not supports_filter(env_id, env_kwargs):
        raise ValueError(
            f"safety_filter applies only to envs with the paper's obstacle (ObstacleReaching), got {env_id!r}"
        )
