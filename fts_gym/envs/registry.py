"""Task records and the one registry of them: everything the benchmark knows about a task, one frozen record per id.

A :class:`TaskRecord` is to fts_gym what Gymnasium's ``EnvSpec`` is to an env: one frozen
record per id, written once beside the env it describes (``fts_gym/tasks/<task>.py``), and
registered here by :func:`register_task`, the one call that also registers the id with
Gymnasium. Every other module asks the registry (:func:`get_task`, :func:`task_of`,
:func:`task_ids`) instead of keeping a table or an ``if`` keyed by env ids.

The record holds callables rather than importing the layers above the envs: the expert laws
(controllers), the minimum-time bracket (optimal) and the hyperparameter file are given by the
record's own module, so that this module, and the layers below the records that need to look a
task up (the minimum-time dispatch, the env classes' lazy export), import nothing above the envs.

A task defined outside the package (in a test, or a user's code) registers through the same
public call and runs the whole pipeline::

    from fts_gym.envs.registry import ExpertLaw, TaskRecord, register_task
    register_task(TaskRecord(id="my_pkg/Integrator-v0", env_class=MyEnv, ...))
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from gymnasium.envs.registration import register, registry

from fts_gym.core.validation import quote

#: The law names of an expert family: the paper's finite-time law and its exponential baseline.
LAWS = ("finite_time", "exponential")


class UnknownTaskError(ValueError):
    """An env id, short name or env that no task record describes; the message lists the registered ids."""


@dataclass(frozen=True)
class ExpertLaw:
    """One controller family of a task: how to build it for an env, its default gains, its search box.

    Attributes
    ----------
    build : callable
        ``build(env, gains, overrides) -> Expert``: the controller for the unwrapped env
        ``env`` with the merged ``gains`` (defaults, tuned gains, then ``overrides``);
        ``overrides`` are the gains the caller named explicitly.
    default_gains : mapping
        The gains in the paper's notation; their names are the only ones accepted.
    search_space : callable, optional
        ``search_space(env) -> tuple of GainRange``: the box ``fts-gym tune-expert`` searches,
        inside the theorem's admissible set (:mod:`fts_gym.controllers.gain_space`).
    """

    build: Callable[[Any, dict[str, Any], Mapping[str, Any]], Any]
    default_gains: Mapping[str, Any]
    search_space: Callable[[Any], tuple[Any, ...]] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "default_gains", MappingProxyType(dict(self.default_gains)))

    @property
    def gain_names(self) -> tuple[str, ...]:
        """The gain names :func:`fts_gym.make_expert` accepts for this law."""
        return tuple(self.default_gains)


@dataclass(frozen=True)
class TaskRecord:
    """Everything the benchmark knows about one task (see the module docstring).

    Attributes
    ----------
    id : str
        The Gymnasium id, ``namespace/Name-vK``.
    env_class : type
        The single env, a :class:`~fts_gym.envs.base.FiniteTimeEnv` subclass (the entry point).
    vector_env_class : type, optional
        Its native vector env (the vector entry point), bitwise identical to a ``SyncVectorEnv``.
    max_episode_steps : int
        Episode length in steps at the env's default ``dt``.
    experts : mapping of str to ExpertLaw
        ``"finite_time"`` (the paper's expert, required) and ``"exponential"`` (its baseline).
    minimum_time : callable, optional
        ``minimum_time(env, initial_state, horizon_steps, hint=..., backend=...) -> MinimumTime``:
        the physical limit's bracket for one start (:mod:`fts_gym.optimal`); ``None`` where the
        plant has no bracket.
    exact_bracket : bool
        Whether the bracket is exact (``lower == upper``: an LP bisection), the cases ``fts-gym bench``
        times.
    hyperparams : path, optional
        The task's hyperparameter file (YAML, one entry per learner, rl-zoo3's keys): the default
        training budgets and hyperparameters. ``None``: no learner has an entry.
    robustness_sweep : mapping, optional
        The default grid of each perturbation kind for ``fts-gym robustness --default-sweep``.
    disturbance_neighbourhood : callable, optional
        ``disturbance_neighbourhood(env, expert, level) -> float``: the error neighbourhood the
        paper's analysis predicts under a matched disturbance bounded by ``level`` per input;
        ``None`` where the analysis gives none.
    constrained : bool
        Whether the task has a safety constraint (a nonzero ``cost``): constrained learners
        (PPO-Lagrangian) and the safety filter run only where it is ``True``.
    safety_filter : callable, optional
        ``safety_filter(env, **kwargs)``: the wrapper that shields the env (single env), for
        ``fts-gym train --safety-filter``.
    safety_filter_vector : callable, optional
        The same for the native vector env.
    baseline_episodes : int
        Episodes of ``fts-gym baseline`` when ``--episodes`` is not given (the committed expert
        study): 100, and 1000 for MultiObstacleReaching, whose expert's stall and collision
        rates are measured over 1000 held-out layouts.
    protocol_kwargs : mapping
        Env kwargs the benchmark scores with, beneath any the caller gives
        (:func:`fts_gym.evaluation.environments.make_env`): MultiObstacleReaching's held-out
        ``{"layouts": "test"}``, while training uses the env's defaults. Empty for most tasks.
    color : str
        The task's colour in the benchmark's figures.
    description : str
        One line for ``fts-gym envs`` and the docs.
    """

    id: str
    env_class: type
    max_episode_steps: int
    experts: Mapping[str, ExpertLaw]
    vector_env_class: type | None = None
    minimum_time: Callable[..., Any] | None = None
    exact_bracket: bool = False
    hyperparams: Path | None = None
    robustness_sweep: Mapping[str, Any] | None = None
    disturbance_neighbourhood: Callable[[Any, Any, float], float] | None = None
    constrained: bool = False
    safety_filter: Callable[..., Any] | None = None
    safety_filter_vector: Callable[..., Any] | None = None
    baseline_episodes: int = 100
    protocol_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    color: str = "tab:gray"
    description: str = ""

    def __post_init__(self) -> None:
        if not (isinstance(self.id, str) and "/" in self.id and "-v" in self.id):
            raise ValueError(f"TaskRecord: id must look like 'namespace/Name-v0', got {quote(self.id)}")
        if "finite_time" not in self.experts:
            raise ValueError(f"TaskRecord {self.id}: experts must have a 'finite_time' law")
        unknown = sorted(set(self.experts) - set(LAWS))
        if unknown:
            raise ValueError(f"TaskRecord {self.id}: unknown laws {unknown}; allowed: {list(LAWS)}")
        if not (isinstance(self.max_episode_steps, int) and self.max_episode_steps > 0):
            raise ValueError(
                f"TaskRecord {self.id}: max_episode_steps must be an int > 0, got {quote(self.max_episode_steps)}"
            )
        object.__setattr__(self, "experts", MappingProxyType(dict(self.experts)))
        object.__setattr__(self, "protocol_kwargs", MappingProxyType(dict(self.protocol_kwargs)))
        if self.robustness_sweep is not None:
            object.__setattr__(self, "robustness_sweep", MappingProxyType(dict(self.robustness_sweep)))

    @property
    def short_name(self) -> str:
        """The id without its namespace (``"NIntegrator-v0"``): directory names and table labels."""
        return self.id.split("/", 1)[1]

    def law(self, name: str) -> ExpertLaw:
        """The expert family ``name`` (:data:`LAWS`); ``ValueError`` naming the laws the task has."""
        if name not in LAWS:
            raise ValueError(f"law must be one of {list(LAWS)}, got {quote(name)}")
        if name not in self.experts:
            raise ValueError(f"{self.id} has no {name!r} expert; it has {sorted(self.experts)}")
        return self.experts[name]

    def replace(self, **changes: Any) -> TaskRecord:
        """A copy with ``changes`` (``dataclasses.replace``), for a variant registered under a new id."""
        return dataclasses.replace(self, **changes)


_TASKS: dict[str, TaskRecord] = {}


def register_task(record: TaskRecord, *, replace: bool = False) -> TaskRecord:
    """Add ``record`` to the registry and register its id with Gymnasium (entry points, episode length).

    Parameters
    ----------
    record : TaskRecord
    replace : bool
        Allow a record with an id already registered to replace it (tests).

    Returns
    -------
    TaskRecord
        ``record``.

    Raises
    ------
    ValueError
        The id is taken by another record (without ``replace``), or by a Gymnasium env that is
        not this record's.
    """
    if not isinstance(record, TaskRecord):
        raise TypeError(f"register_task: expected a TaskRecord, got {type(record).__name__}")
    if record.id in _TASKS and not replace and _TASKS[record.id] is not record:
        raise ValueError(f"register_task: {record.id!r} is already registered (pass replace=True)")
    if record.id in registry:
        if record.id not in _TASKS and not replace:
            raise ValueError(f"register_task: {record.id!r} is a Gymnasium id that is not an fts_gym task")
        del registry[record.id]
    _TASKS[record.id] = record
    register(
        id=record.id,
        entry_point=_import_path(record.env_class),
        vector_entry_point=None if record.vector_env_class is None else _import_path(record.vector_env_class),
        max_episode_steps=record.max_episode_steps,
    )
    return record


def _import_path(cls: type) -> str:
    """``module:Class``: Gymnasium's entry-point form, which its specs serialize (Minari stores them)."""
    return f"{cls.__module__}:{cls.__qualname__}"


def unregister_task(env_id: str) -> None:
    """Remove a task (and its Gymnasium id); for tasks registered at run time, such as a test's."""
    _TASKS.pop(env_id, None)
    if env_id in registry:
        del registry[env_id]


def task_ids() -> tuple[str, ...]:
    """The registered task ids, in registration order."""
    return tuple(_TASKS)


def tasks() -> tuple[TaskRecord, ...]:
    """The registered task records, in registration order."""
    return tuple(_TASKS.values())


def get_task(env_id: str) -> TaskRecord:
    """The record of ``env_id``: a registered id or its short name (``"LinearSystem-v0"``).

    Raises
    ------
    UnknownTaskError
        No task has that id; the message lists the registered ones.
    """
    if isinstance(env_id, str):
        if env_id in _TASKS:
            return _TASKS[env_id]
        matches = [r for r in _TASKS.values() if r.short_name == env_id]
        if len(matches) == 1:
            return matches[0]
    raise UnknownTaskError(f"unknown env id {quote(env_id)}; choose one of: {', '.join(_TASKS)}")


def task_of(env: Any) -> TaskRecord:
    """The record whose env class ``env`` (an unwrapped single env, or its class) is an instance of.

    The most derived registered class wins, so a subclass registered as its own task is found
    as itself.

    Raises
    ------
    UnknownTaskError
        ``env`` is not an env of a registered task.
    """
    cls = env if isinstance(env, type) else type(env)
    best: TaskRecord | None = None
    for record in _TASKS.values():
        if issubclass(cls, record.env_class) and (
            best is None or issubclass(record.env_class, best.env_class)
        ):
            best = record
    if best is None:
        raise UnknownTaskError(f"{cls.__name__} is not the env of a registered task ({', '.join(_TASKS)})")
    return best


def env_class_named(name: str) -> type:
    """The env or vector env class of a registered task by its class name (the lazy ``fts_gym.envs.<Name>``)."""
    for record in _TASKS.values():
        for cls in (record.env_class, record.vector_env_class):
            if cls is not None and cls.__name__ == name:
                return cls
    raise AttributeError(name)
