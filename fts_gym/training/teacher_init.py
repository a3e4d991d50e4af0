"""``fts-gym train --init bc:<dataset>``: PPO started from the expert cloned on a dataset.

A run with ``init="bc:<dataset>"`` (:func:`fts_gym.training.train.prepare`) is a PPO run whose
model is built, at step 0, by

1. behaviour cloning of the dataset (:func:`fts_gym.training.bc.behaviour_cloning`, seeded with the
   run's seed, on the run's own PPO entry, so the network and normalization are the run's);
2. :func:`fts_gym.training.warm_start.initialize_from_teacher`: the cloned actor, a small initial
   ``log_std``, the critic pre-fitted on the expert's discounted returns, the observation (and
   reward) statistics of the dataset, and the decaying BC regularizer of
   :class:`~fts_gym.training.warm_start.PPOFromBC`.

Everything else is a plain ``fts-gym train`` run: the same segments and checkpoints, the same
``--resume``. The regularizer's state (the schedule and how many updates it has done,
``bc_coef_history``) is saved in every checkpoint's ``model.zip``; the dataset samples it draws
from are not (they are the dataset's), so each segment start, and a resume, re-reads them from the
dataset recorded in ``config.json`` (``init``). A resumed warm-started run is therefore the
uninterrupted one, bit for bit, as for plain runs. The cloned policy is saved beside the run in
``bc/`` (:meth:`fts_gym.training.bc.BCResult.save`), so the starting point can be evaluated.

The dataset is a local Minari id (under ``MINARI_DATASETS_PATH``, else one of the datasets
committed with the package, e.g. ``bc:fts_gym/ObstacleReaching/expert-v0``,
:mod:`fts_gym.datasets.files`) or a dataset directory (:func:`fts_gym.datasets.collection.open_dataset`). This module imports neither torch nor Minari at import.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fts_gym.datasets.collection import Transitions, load_transitions, open_dataset

#: Prefix of an ``init`` spec (the only kind so far).
INIT_PREFIX = "bc:"
#: Learner name (and run-directory level) of a warm-started PPO run.
WARM_LEARNER = "ppo+bc"


@dataclass(frozen=True)
class WarmStartSettings:
    """How the teacher initializes PPO (``--init-options`` JSON keys; defaults measured in train/README.md).

    Attributes
    ----------
    bc_epochs, bc_learning_rate, dagger_rounds
        Behaviour cloning (:func:`~fts_gym.training.bc.behaviour_cloning`).
    initial_std
        Initial exploration std of PPO's policy (normalized action units).
    bc_coef, bc_decay, bc_coef_min
        The decaying BC regularizer :math:`\\lambda_k = \\lambda_0 d^k` (:class:`~fts_gym.training.warm_start.PPOFromBC`).
    value_epochs, value_rounds
        The critic's pre-fit on the expert's returns.
    """

    bc_epochs: int = 100
    bc_learning_rate: float = 1e-3
    dagger_rounds: int = 0
    initial_std: float = 0.1
    bc_coef: float = 10.0
    bc_decay: float = 0.97
    bc_coef_min: float = 1e-3
    value_epochs: int = 30
    value_rounds: int = 3

    @classmethod
    def from_mapping(cls, options: dict[str, Any] | None) -> WarmStartSettings:
        """Settings from a mapping of some fields (the others default); checked.

        Raises
        ------
        ValueError
            An unknown key or a value of the wrong kind or range.
        """
        options = dict(options or {})
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(options) - set(names))
        if unknown:
            raise ValueError(f"unknown init option(s) {unknown}; allowed: {names}")
        settings = cls(**options)
        for name, whole, low, strict, high in _RANGES:
            value = getattr(settings, name)
            kinds = (int,) if whole else (int, float)
            if isinstance(value, bool) or not isinstance(value, kinds) or not math.isfinite(value):
                kind = "a whole number" if whole else "a finite number"
                raise ValueError(f"init option {name} must be {kind}, got {value!r}")
            if value < low or (strict and value == low) or value > high:
                bounds = f"{'>' if strict else '>='} {low}" + (f" and <= {high}" if high < math.inf else "")
                raise ValueError(f"init option {name} must be {bounds}, got {value!r}")
        return settings

    def as_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict."""
        return dataclasses.asdict(self)


#: ``(name, whole number, lower bound, strict, upper bound)`` of each setting.
_RANGES = (
    ("bc_epochs", True, 1, False, math.inf),
    ("bc_learning_rate", False, 0.0, True, math.inf),
    ("dagger_rounds", True, 0, False, math.inf),
    ("initial_std", False, 0.0, True, math.inf),
    ("bc_coef", False, 0.0, False, math.inf),
    ("bc_decay", False, 0.0, False, 1.0),
    ("bc_coef_min", False, 0.0, False, math.inf),
    ("value_epochs", True, 1, False, math.inf),
    ("value_rounds", True, 1, False, math.inf),
)


@dataclass
class TeacherInit:
    """A checked ``init`` of a run: the dataset, its transitions and the settings."""

    spec: str
    data_path: str
    settings: WarmStartSettings
    transitions: Transitions = field(repr=False)

    def record(self) -> dict[str, Any]:
        """What ``config.json`` and every ``state.json`` record under ``init``."""
        return {
            "spec": self.spec,
            "dataset_path": self.data_path,
            "dataset_steps": len(self.transitions),
            "settings": self.settings.as_dict(),
        }


def check_init(spec: Any, options: dict[str, Any] | None = None) -> WarmStartSettings:
    """The form of ``spec`` (``"bc:<dataset>"``) and the settings ``options``, without reading the dataset.

    Raises
    ------
    ValueError
        Not a ``bc:`` spec, or bad ``options``.
    """
    if not isinstance(spec, str) or not spec.startswith(INIT_PREFIX) or len(spec) == len(INIT_PREFIX):
        raise ValueError(f"init must be 'bc:<dataset id or directory>', got {spec!r}")
    return WarmStartSettings.from_mapping(options)


def parse_init(spec: Any, env_id: str, options: dict[str, Any] | None = None) -> TeacherInit:
    """Check ``spec`` (``"bc:<dataset id or directory>"``) against ``env_id`` and read the dataset.

    Raises
    ------
    ValueError
        Not a ``bc:`` spec, no such dataset (or Minari missing), a dataset of another env,
        or bad ``options``.
    """
    settings = check_init(spec, options)
    try:
        import minari  # noqa: F401
    except ImportError:
        raise ValueError("init 'bc:...' needs Minari: pip install 'fts_gym[data]'") from None

    dataset = open_dataset(spec[len(INIT_PREFIX) :])
    recorded = dataset.storage.metadata.get("env_id")
    if recorded != env_id:
        raise ValueError(f"init {spec!r}: the dataset was recorded on {recorded!r}, not on {env_id!r}")
    path = str(Path(dataset.spec.data_path).resolve())
    return TeacherInit(spec, path, settings, load_transitions(dataset))


def teacher_from_record(record: Any, env_id: str, spec: str) -> TeacherInit:
    """The ``init`` recorded in a run's ``config.json``, re-read for ``--resume`` (``spec`` must be the recorded one).

    Raises
    ------
    ValueError
        The run was not warm-started from ``spec``, or its dataset is gone.
    """
    if not isinstance(record, dict) or record.get("spec") != spec:
        got = record.get("spec") if isinstance(record, dict) else None
        raise ValueError(f"cannot resume with init {spec!r}: the run was started with init {got!r}")
    teacher = parse_init(INIT_PREFIX + str(record.get("dataset_path")), env_id, record.get("settings"))
    if len(teacher.transitions) != record.get("dataset_steps"):
        raise ValueError(
            f"cannot resume: the dataset {record.get('dataset_path')!r} has {len(teacher.transitions)} steps, "
            f"the run was started on {record.get('dataset_steps')}"
        )
    return TeacherInit(spec, teacher.data_path, teacher.settings, teacher.transitions)
