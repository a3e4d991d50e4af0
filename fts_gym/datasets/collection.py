"""Expert datasets in Minari's format: the paper's controllers as teachers for imitation and offline RL.

:func:`collect_expert_dataset` rolls out :func:`fts_gym.make_expert` in ``gym.make(env_id)``
and writes a local Minari dataset with the id
``fts_gym/<EnvName>/expert-v0`` (Minari's ``(namespace/)dataset_name-v(version)``
syntax: namespace ``fts_gym/<EnvName>``, dataset name ``expert``, version 0), so that
``minari.load_dataset("fts_gym/NIntegrator/expert-v0")`` and
``dataset.recover_environment()`` work. Datasets live under ``MINARI_DATASETS_PATH``
(Minari's default ``~/.minari/datasets`` otherwise).

What is recorded
----------------
Episode ``i`` is reset with seed ``seed + i`` (Minari stores it per episode, so the
episode replays from ``env.reset(seed=episode_seed)``). Per step:

* ``actions``: the action **executed** in the env (``float32`` in ``[-1, 1]``), so
  the recorded observations and rewards follow from replaying them;
* ``infos["expert_action"]``: the expert's **clean** action at each recorded observation
  (``infos`` are aligned with ``observations``: entry ``t`` belongs to observation
  ``t``, including the reset one), the label for behaviour cloning;
* the env's info keys (``t``, ``state``, ``error_norm``, ``is_success``, ``cost``,
  ``action_physical``, ``saturated``).

Without noise the two actions are equal. With ``noise=sigma`` the executed action is
``clip(a_expert + sigma * N(0, I), -1, 1)`` (DART-style perturbed expert: the
noise widens the states visited around the expert's trajectories while the label
stays the expert's clean action, Laskey et al. 2017). The noise comes from its own
generator, ``numpy.random.default_rng(noise_seed)`` (default ``noise_seed = seed``),
independent of the env's.

Dataset metadata (``dataset.storage.metadata``) holds, beside Minari's own keys
(``env_spec``, spaces, ``minari_version``): ``fts_gym_version``, ``env_id``,
``env_kwargs``, ``gains`` (``"paper"``, ``"tuned"`` or ``"custom"``), ``expert_gains``,
``expert``, ``seed``, ``episode_seeds``, ``noise_std``, ``noise_seed``,
``action_label`` and ``actions_recorded``.

How it is written: each episode becomes the ``minari.data_collector.EpisodeBuffer`` that
``minari.DataCollector`` builds (observations ``T + 1``, actions, rewards, terminations,
truncations ``T``, infos ``T + 1``, the reset seed) and the buffers go through
``minari.create_dataset_from_buffers``. ``DataCollector`` itself is not used because
its ``EpisodeBuffer.add_step_data`` imports ``jax.tree_util`` (Minari's ``create`` extra,
jaxlib ~85 MB) only to append to lists; the files written are the same format.

Minari is imported inside the functions (``pip install fts_gym[data]``).
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from fts_gym._version import __version__
from fts_gym.core.validation import quote
from fts_gym.datasets.files import committed_data_dir, compress_hdf5
from fts_gym.envs.registry import task_ids
from fts_gym.tasks.experts import make_expert
from fts_gym.tasks.tuned_gains import load_tuned_gains

#: Info key holding the expert's clean action at each recorded observation.
LABEL_KEY = "expert_action"
#: Gain sources accepted by :func:`collect_expert_dataset`.
GAIN_SOURCES = ("paper", "tuned")


def dataset_id_for(env_id: str, name: str = "expert", version: int = 0) -> str:
    """Minari id of an env's dataset: ``fts_gym/NIntegrator-v0`` -> ``fts_gym/NIntegrator/expert-v0``.

    Raises
    ------
    ValueError
        ``env_id`` is not of the form ``fts_gym/<Name>-v<k>``.
    """
    namespace, _, rest = str(env_id).partition("/")
    env_name, sep, env_version = rest.rpartition("-v")
    if namespace != "fts_gym" or not sep or not env_name or not env_version.isdigit():
        raise ValueError(f"env_id must be of the form 'fts_gym/<Name>-v<k>', got {env_id!r}")
    return f"fts_gym/{env_name}/{name}-v{int(version)}"


@contextlib.contextmanager
def datasets_root(path: str | os.PathLike[str] | None) -> Iterator[None]:
    """Within the block, Minari reads and writes datasets under ``path`` (``MINARI_DATASETS_PATH``; ``None``: unchanged)."""
    if path is None:
        yield
        return
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(path).resolve())
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


#: One part of a dataset id: Minari's grammar in ASCII (no '..', no empty part, no absolute path).
_ID_PART = r"[-_A-Za-z0-9]+"


def is_dataset_id(text: Any) -> bool:
    """Whether ``text`` is a Minari dataset id, ``(namespace/)name-v<version>`` (its folder stays inside a root)."""
    return (
        isinstance(text, str)
        and re.fullmatch(rf"(?:{_ID_PART}/)*{_ID_PART}-v[0-9]+", text, re.ASCII) is not None
    )


def open_dataset(spec: str | os.PathLike[str], root: str | os.PathLike[str] | None = None) -> Any:
    """A Minari dataset from its id (under ``root`` or ``MINARI_DATASETS_PATH``) or from its directory.

    Parameters
    ----------
    spec : str or path-like
        A local Minari id such as ``"fts_gym/NIntegrator/expert-v0"`` (looked up as an id first,
        so a folder of that name in the working directory does not shadow it), or the dataset's
        own directory (the one holding ``data/``, or ``data/`` itself), e.g.
        ``runs/datasets/fts_gym/NIntegrator/expert-v0``.
    root : path-like, optional
        Minari's datasets root for an id (default: ``MINARI_DATASETS_PATH``, else
        ``~/.minari/datasets``, then the datasets committed with the package,
        :data:`fts_gym.datasets.files.COMMITTED_ROOT`).

    Returns
    -------
    minari.MinariDataset

    Raises
    ------
    ValueError
        Neither a dataset directory nor a local dataset id.
    """
    import minari

    path, name = Path(spec), str(spec)
    where = os.environ.get("MINARI_DATASETS_PATH", "~/.minari/datasets") if root is None else str(root)
    # An id is looked up as an id first: a folder of that name in the working directory does not
    # shadow the dataset; a folder is opened only when no dataset has that id.
    if is_dataset_id(name):
        with datasets_root(root):
            if name in minari.list_local_datasets():
                return minari.load_dataset(name)
        if root is None and (committed := committed_data_dir(name)) is not None:
            return minari.MinariDataset(str(committed))
    if (path / "data").is_dir():
        return minari.MinariDataset(str(path / "data"))
    if path.name == "data" and (path / "metadata.json").is_file():  # the data directory itself
        return minari.MinariDataset(str(path))
    raise ValueError(
        f"dataset {str(spec)!r} is neither a Minari dataset directory (with data/) nor a local dataset id "
        f"under {where!r} (create one with 'fts-gym collect --env ENV --episodes N')"
    )


def resolve_gains(env_id: str, gains: str | Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """``(source, gains)`` for :func:`fts_gym.make_expert`: the paper's defaults, tuned ones or a mapping.

    Raises
    ------
    ValueError
        ``gains`` is an unknown string, or ``"tuned"`` without a tuned record for the env.
    TypeError
        ``gains`` is neither a string nor a mapping.
    """
    if isinstance(gains, Mapping):
        return "custom", dict(gains)
    if not isinstance(gains, str):
        raise TypeError(f"gains must be 'paper', 'tuned' or a mapping of gains, got {gains!r}")
    if gains == "paper":
        return "paper", {}
    if gains == "tuned":
        return "tuned", dict(load_tuned_gains(env_id))
    raise ValueError(f"gains must be one of {GAIN_SOURCES} or a mapping of gains, got {gains!r}")


def _json_value(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    return value


def _check_args(n_episodes: Any, seed: Any, noise: Any, noise_seed: Any) -> float:
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) or n_episodes < 1:
        raise ValueError(f"n_episodes must be an integer >= 1, got {n_episodes!r}")
    for name, value in (("seed", seed), ("noise_seed", noise_seed)):
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0
        ):
            raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
    if noise is None:
        return 0.0
    if isinstance(noise, bool) or not isinstance(noise, (int, float, np.integer, np.floating)):
        raise TypeError(
            f"noise must be a number (the Gaussian std in normalized action units) or None, got {noise!r}"
        )
    if not (math.isfinite(float(noise)) and float(noise) >= 0.0):
        raise ValueError(f"noise must be finite and >= 0, got {noise!r}")
    return float(noise)


def _record_episode(
    env: Any, expert: Any, index: int, seed: int, std: float, rng: np.random.Generator, compact: bool = False
) -> Any:
    """One episode as the ``minari.data_collector.EpisodeBuffer`` that ``DataCollector`` would build.

    ``compact``: of the infos, only the label is kept.
    """
    from minari.data_collector import EpisodeBuffer

    def label(obs: np.ndarray) -> np.ndarray:
        return np.asarray(expert.predict(obs, deterministic=True)[0], dtype=np.float32).reshape(
            env.action_space.shape
        )

    obs, info = env.reset(seed=seed)
    observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
    kept = () if compact else tuple(info)
    infos: dict[str, list[Any]] = {key: [info[key]] for key in kept}
    infos[LABEL_KEY] = [label(obs)]
    done = False
    while not done:
        action = infos[LABEL_KEY][-1].astype(np.float64)
        if std > 0.0:
            action = np.clip(action + std * rng.standard_normal(action.shape), -1.0, 1.0)
        action = action.astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        actions.append(action)
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
        for key in kept:
            infos[key].append(info[key])
        infos[LABEL_KEY].append(label(obs))
        done = bool(terminated or truncated)
    return EpisodeBuffer(
        id=index,
        seed=seed,
        observations=observations,
        actions=actions,
        rewards=rewards,
        terminations=terminations,
        truncations=truncations,
        infos=infos,
    )


def collect_expert_dataset(
    env_id: str,
    n_episodes: int,
    seed: int = 0,
    gains: str | Mapping[str, Any] = "paper",
    noise: float | None = None,
    dataset_id: str | None = None,
    *,
    noise_seed: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    overwrite: bool = False,
    description: str | None = None,
    root: str | os.PathLike[str] | None = None,
    compact: bool = False,
) -> Any:
    """Record expert episodes into a local Minari dataset (module docstring: what is recorded).

    Parameters
    ----------
    env_id : str
        A registered fts_gym id (``fts_gym.ENV_IDS``).
    n_episodes : int
        Number of episodes; episode ``i`` is reset with seed ``seed + i``.
    seed : int
        First reset seed.
    gains : {"paper", "tuned"} or mapping
        The expert's gains: the defaults of :func:`fts_gym.make_expert`, the tuned ones
        (:func:`fts_gym.tasks.tuned_gains.load_tuned_gains`), or explicit gains.
    noise : float, optional
        Standard deviation of the Gaussian perturbation of the executed action
        (normalized units; DART-style: the label stays the clean expert action).
    dataset_id : str, optional
        Minari id; default :func:`dataset_id_for` ``(env_id)``.
    noise_seed : int, optional
        Seed of the noise generator (default ``seed``).
    env_kwargs : mapping, optional
        Constructor arguments of the env (stored in the env spec).
    overwrite : bool
        Delete an existing local dataset with the same id first.
    description : str, optional
        Dataset description (a default one names the env, expert and noise).
    root : path-like, optional
        Minari's datasets root to write under (default: ``MINARI_DATASETS_PATH``, else
        ``~/.minari/datasets``); the dataset is ``root/<dataset_id>``.
    compact : bool
        Keep only the label among the infos and gzip the HDF5 arrays
        (:func:`fts_gym.datasets.files.compress_hdf5`): the form of the committed datasets.

    Returns
    -------
    minari.MinariDataset
        The written dataset (as ``minari.load_dataset(dataset_id)`` returns it).

    Raises
    ------
    ValueError
        Unknown env id, bad counts, seeds or noise, unavailable tuned gains, or an
        existing dataset id without ``overwrite``.
    """

    if env_id not in task_ids():
        raise ValueError(f"unknown env id {env_id!r}; choose one of: {', '.join(task_ids())}")
    std = _check_args(n_episodes, seed, noise, noise_seed)
    dataset_id = dataset_id if dataset_id is not None else dataset_id_for(env_id)
    if not is_dataset_id(dataset_id):
        raise ValueError(
            f"dataset_id must follow Minari's grammar (namespace/)name-v<version> with letters, digits, "
            f"'-' and '_' in each '/'-separated part, such as 'fts_gym/ScalarTracking/expert-v0'; "
            f"got {quote(dataset_id)}"
        )
    source, expert_gains = resolve_gains(env_id, gains)
    with datasets_root(root):
        return _write_dataset(
            env_id,
            n_episodes,
            seed,
            std,
            noise_seed,
            dataset_id,
            source,
            expert_gains,
            env_kwargs,
            overwrite,
            description,
            compact,
        )


def _write_dataset(
    env_id: str,
    n_episodes: int,
    seed: int,
    std: float,
    noise_seed: int | None,
    dataset_id: str,
    source: str,
    expert_gains: dict[str, Any],
    env_kwargs: Mapping[str, Any] | None,
    overwrite: bool,
    description: str | None,
    compact: bool = False,
) -> Any:
    import minari

    if dataset_id in minari.list_local_datasets():
        if not overwrite:
            raise ValueError(
                f"dataset_id {dataset_id!r} already exists locally; pass overwrite=True (fts-gym collect --overwrite) or choose another id"
            )
        minari.delete_dataset(dataset_id)
    env = gym.make(env_id, **dict(env_kwargs or {}))
    try:
        expert = make_expert(env, **expert_gains)
        rng = np.random.default_rng(seed if noise_seed is None else noise_seed)
        seeds = [int(seed) + i for i in range(int(n_episodes))]
        buffers = [_record_episode(env, expert, i, s, std, rng, compact) for i, s in enumerate(seeds)]
        metadata = {
            "fts_gym_version": __version__,
            "env_id": env_id,
            "env_kwargs": _json_value(dict(env_kwargs or {})),
            "gains": source,
            "expert_gains": _json_value(expert_gains),
            "expert": type(expert).__name__,
            "seed": int(seed),
            "episode_seeds": seeds,
            "noise_std": std,
            "noise_seed": None if std == 0.0 else int(seed if noise_seed is None else noise_seed),
            "action_label": f"infos/{LABEL_KEY}",
            "actions_recorded": "executed" if std > 0.0 else "executed (= expert action, no noise)",
            "compact": bool(compact),
        }
        text = description or (
            f"{n_episodes} episodes of fts_gym's {type(expert).__name__} ({source} gains) on {env_id}"
            + (
                f", executed actions perturbed by N(0, {std}^2) (DART; labels in infos/{LABEL_KEY})"
                if std
                else ""
            )
        )
        with warnings.catch_warnings():
            warnings.filterwarnings(
                "ignore", message=".*(code_permalink|author_email).*", category=UserWarning
            )
            dataset = minari.create_dataset_from_buffers(
                dataset_id=dataset_id,
                buffer=buffers,
                env=env.spec,
                eval_env=env.spec,
                algorithm_name=f"fts_gym.make_expert ({type(expert).__name__})",
                author="fts_gym",
                description=text,
                observation_space=env.observation_space,
                action_space=env.action_space,
            )
        if compact:
            metadata["dataset_size"] = round(compress_hdf5(dataset.spec.data_path) / 1e6, 1)
        dataset.storage.update_metadata(metadata)
    finally:
        env.close()
    return minari.load_dataset(dataset_id)


@dataclass
class Transitions:
    """A dataset flattened for supervised learning (one row per step).

    Attributes
    ----------
    observations : ndarray, shape (N, n)
        Observation ``t`` of each step (float64).
    labels : ndarray, shape (N, m)
        The expert's clean action at that observation (the BC target).
    actions : ndarray, shape (N, m)
        The executed action.
    rewards : ndarray, shape (N,)
    next_observations : ndarray, shape (N, n)
    episode_ends : ndarray of int
        Cumulative step counts: episode ``j`` is rows ``episode_ends[j-1]:episode_ends[j]``.
    terminated : ndarray of bool, shape (n_episodes,)
        Whether each episode ended by termination (else truncation).
    last_observations : ndarray, shape (n_episodes, n)
        The final observation of each episode.
    """

    observations: np.ndarray
    labels: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_observations: np.ndarray
    episode_ends: np.ndarray
    terminated: np.ndarray
    last_observations: np.ndarray

    def __len__(self) -> int:
        return int(self.observations.shape[0])


def load_transitions(dataset: Any) -> Transitions:
    """Flatten a Minari dataset (object, id or directory: :func:`open_dataset`) into :class:`Transitions`.

    The label is ``infos["expert_action"]`` when the dataset has it (datasets of
    :func:`collect_expert_dataset`), the recorded action otherwise.

    Raises
    ------
    ValueError
        The dataset has no episodes or non-flat (``Box``) observations or actions.
    """
    if isinstance(dataset, (str, os.PathLike)):
        dataset = open_dataset(dataset)
    obs, labels, actions, rewards, nxt, ends, term, last = [], [], [], [], [], [], [], []
    total = 0
    for episode in dataset.iterate_episodes():
        o = np.asarray(episode.observations, dtype=np.float64)
        a = np.asarray(episode.actions, dtype=np.float64)
        if o.ndim != 2 or a.ndim != 2:
            raise ValueError(f"dataset {dataset.id!r}: expected flat Box observations and actions")
        steps = len(episode)
        infos = episode.infos or {}
        label = np.asarray(infos[LABEL_KEY], dtype=np.float64)[:steps] if LABEL_KEY in infos else a
        obs.append(o[:steps])
        nxt.append(o[1 : steps + 1])
        labels.append(label)
        actions.append(a)
        rewards.append(np.asarray(episode.rewards, dtype=np.float64))
        total += steps
        ends.append(total)
        term.append(bool(np.asarray(episode.terminations)[-1]))
        last.append(o[steps])
    if not ends:
        raise ValueError(f"dataset {dataset.id!r} has no episodes")
    return Transitions(
        observations=np.concatenate(obs),
        labels=np.concatenate(labels),
        actions=np.concatenate(actions),
        rewards=np.concatenate(rewards),
        next_observations=np.concatenate(nxt),
        episode_ends=np.asarray(ends, dtype=np.int64),
        terminated=np.asarray(term, dtype=bool),
        last_observations=np.asarray(last),
    )


def discounted_returns(rewards: np.ndarray, episode_ends: np.ndarray, gamma: float) -> np.ndarray:
    """Per-step discounted return to the episode's end, ``G_t = r_t + gamma G_{t+1}`` (``G`` = 0 after the last step)."""
    out = np.empty_like(np.asarray(rewards, dtype=np.float64))
    start = 0
    for end in np.asarray(episode_ends):
        acc = 0.0
        for t in range(int(end) - 1, start - 1, -1):
            acc = float(rewards[t]) + gamma * acc
            out[t] = acc
        start = int(end)
    return out
